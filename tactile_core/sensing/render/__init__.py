"""Observation renderers: geometry in, depth or label images out, with no physics engine.

Two renderers give the same images (up to triangle edges):

- ``"numpy"`` (:mod:`tactile_core.sensing.render.raster`): a vectorised z-buffer rasteriser; always
  available.
- ``"pyrender"`` (:mod:`tactile_core.sensing.render.gl`): OpenGL through pyrender, headless via EGL.
  Imported lazily: ``import tactile_core`` never imports pyrender or PyOpenGL.

``"auto"`` tries pyrender and, when no GL context can be made, uses numpy and emits one
warning per process. A renderer is a :class:`RendererBackend` in :data:`RENDERERS`; to add
one, register factories for both views::

    RENDERERS.add("mine", RendererBackend(tactile=MyPadRenderer, camera=MyCameraRenderer))

A tactile renderer is built from an :class:`OrthoView` and has ``depth(vertices, faces)``
returning the smallest z per pixel (``+inf`` where nothing is over it), and may have
``depth_frames(vertices, faces, to_view)``, the same for one surface seen from several frames
(one image per (4, 4) transform; the numpy renderer draws them in one pass, and
:meth:`~tactile_core.sensors.tactile.TactileSensor.depth_m_frames` uses it where present); a
camera renderer is built from a :class:`PinholeView` and has ``labels(layers)`` returning a
uint8 label image. Both have ``close()``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from tactile_core.base.registry import Registry
from tactile_core.sensing.render.raster import (
    NumpyCameraRenderer,
    NumpyTactileRenderer,
    OrthoView,
    PinholeView,
)

Layer = tuple[int, NDArray[np.float64], NDArray[np.int64]]
"""(label, vertices (N, 3), faces (F, 3)): one labelled mesh of a segmentation scene."""

AUTO = "auto"


class RendererUnavailableError(RuntimeError):
    """A renderer was asked for but cannot run here (e.g. no OpenGL context can be made)."""


class TactileRenderer(Protocol):
    """Orthographic depth renderer of a pad (see :class:`OrthoView`)."""

    name: str

    def depth(
        self, vertices: NDArray[np.float64], faces: NDArray[np.int64]
    ) -> NDArray[np.float64]: ...

    def close(self) -> None: ...


class CameraRenderer(Protocol):
    """Perspective label renderer (see :class:`PinholeView`)."""

    name: str

    def labels(self, layers: list[Layer]) -> NDArray[np.uint8]: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class RendererBackend:
    """Factories of one renderer, for the tactile (orthographic) and camera (perspective) views.

    A factory may raise :class:`RendererUnavailableError` when it cannot run on this machine.
    """

    tactile: Callable[[OrthoView], TactileRenderer]
    camera: Callable[[PinholeView], CameraRenderer]


def _gl_tactile(view: OrthoView) -> TactileRenderer:
    from tactile_core.sensing.render.gl import (
        PyrenderTactileRenderer,  # lazy: keeps pyrender/OpenGL out of import time
    )

    return PyrenderTactileRenderer(view)


def _gl_camera(view: PinholeView) -> CameraRenderer:
    from tactile_core.sensing.render.gl import PyrenderCameraRenderer

    return PyrenderCameraRenderer(view)


RENDERERS: Registry[RendererBackend] = Registry(
    "renderer", RendererBackend, group="tactile_grasp.renderers"
)
RENDERERS.add("numpy", RendererBackend(tactile=NumpyTactileRenderer, camera=NumpyCameraRenderer))
RENDERERS.add("pyrender", RendererBackend(tactile=_gl_tactile, camera=_gl_camera))

# Why "auto" last fell back to numpy (None: GL has not failed). Remembered so that later
# sensors skip a context creation that is known to fail, and so that the warning is emitted once.
_gl_failure: str | None = None


def renderer_names() -> list[str]:
    """Valid ``renderer`` arguments: ``"auto"`` and every registered renderer."""
    return [AUTO, *RENDERERS.names()]


def _make(name: str, kind: str, view: Any) -> Any:
    global _gl_failure
    if not isinstance(name, str) or (name != AUTO and name not in RENDERERS):
        raise ValueError(f"unknown renderer {name!r}; valid names: {', '.join(renderer_names())}")
    if name != AUTO:
        return getattr(RENDERERS.get(name), kind)(view)
    if _gl_failure is None:
        try:
            return getattr(RENDERERS.get("pyrender"), kind)(view)
        except RendererUnavailableError as exc:
            _gl_failure = " ".join(str(exc).split())  # one line: GL errors print multi-line
            warnings.warn(
                f"pyrender/OpenGL unavailable, rendering with numpy instead ({_gl_failure})",
                RuntimeWarning,
                stacklevel=4,
            )
    return getattr(RENDERERS.get("numpy"), kind)(view)


def make_tactile_renderer(name: str, view: OrthoView) -> TactileRenderer:
    """Build the named renderer (or ``"auto"``) for an orthographic pad view.

    Raises:
        ValueError: unknown name (the message lists the valid ones).
        RendererUnavailableError: a renderer named explicitly cannot run here.
    """
    return _make(name, "tactile", view)


def make_camera_renderer(name: str, view: PinholeView) -> CameraRenderer:
    """Build the named renderer (or ``"auto"``) for a perspective camera view; see
    :func:`make_tactile_renderer`."""
    return _make(name, "camera", view)


__all__ = [
    "AUTO",
    "RENDERERS",
    "CameraRenderer",
    "Layer",
    "OrthoView",
    "PinholeView",
    "RendererBackend",
    "RendererUnavailableError",
    "TactileRenderer",
    "make_camera_renderer",
    "make_tactile_renderer",
    "renderer_names",
]
