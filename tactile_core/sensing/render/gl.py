"""pyrender (OpenGL) renderers, headless through EGL.

Nothing here is imported by ``import tactile_core``: pyrender and PyOpenGL load inside
:func:`_pyrender`, on the first construction of a GL renderer. PyOpenGL chooses its platform
when it is first imported, from ``PYOPENGL_PLATFORM``; so that first construction calls
``os.environ.setdefault("PYOPENGL_PLATFORM", "egl")`` when no ``DISPLAY`` is set (a headless
machine), right before importing pyrender. Set ``PYOPENGL_PLATFORM`` yourself to override
this; if something imported PyOpenGL earlier with another platform, context creation may fail
and ``renderer="auto"`` falls back to numpy.

Both renderers keep one ``OffscreenRenderer`` (one GL context) and one scene for their lifetime
and upload a fresh mesh every frame. They render with ``RenderFlags.SEG``: that turns
multisampling off, so every pixel is sampled at its centre as the numpy rasteriser does, and
colours are exact label values.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tactile_core.sensing.render import RendererUnavailableError
from tactile_core.sensing.render.raster import OrthoView, PinholeView, cull_depth_range

# Distance (m) from the orthographic camera to the near plane. Any positive value works for an
# orthographic projection; a few millimetres keeps pyrender's perspective depth formula (which
# we invert) well conditioned in float32.
_ORTHO_NEAR_OFFSET_M = 0.002

# Flip from OpenCV camera axes (x right, y down, z forward) to OpenGL ones (x right, y up, z back).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def _pyrender() -> Any:
    """Import pyrender, choosing EGL first on a headless machine (see the module docstring)."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    try:
        import pyrender
    except Exception as exc:  # ImportError, or PyOpenGL failing to load its platform library
        raise RendererUnavailableError(f"cannot import pyrender: {exc}") from exc
    return pyrender


def _offscreen(pyrender: Any, width: int, height: int) -> Any:
    try:
        return pyrender.OffscreenRenderer(width, height)
    except Exception as exc:
        platform = os.environ.get("PYOPENGL_PLATFORM", "<unset>")
        raise RendererUnavailableError(
            f"cannot create an OpenGL context (PYOPENGL_PLATFORM={platform}): "
            f"{type(exc).__name__}: {exc}. Headless rendering needs EGL "
            "(Debian: libegl1 libegl-mesa0 libgl1-mesa-dri)"
        ) from exc


def _release(gl: Any) -> None:
    """Free one OffscreenRenderer without touching the others in this process.

    ``OffscreenRenderer.delete`` ends with ``eglTerminate`` on the EGL display, which every
    context on that device shares: it would break all other live renderers (EGL_BAD_DISPLAY).
    So free the GL objects and destroy only this context, and leave the display initialised.
    """
    if gl is None or getattr(gl, "_platform", None) is None:
        return
    platform = gl._platform
    display = getattr(platform, "_egl_display", None)
    context = getattr(platform, "_egl_context", None)
    if display is None or context is None:  # not EGL (e.g. a desktop GL window): plain delete
        gl.delete()
        return
    from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglDestroyContext, eglMakeCurrent

    platform.make_current()
    gl._renderer.delete()
    eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)
    eglDestroyContext(display, context)
    platform._egl_context = None
    platform._egl_display = None
    # The OffscreenRenderer's own __del__ would otherwise call delete() again, terminating EGL.
    gl._renderer = None
    gl._platform = None


def _primitive(pyrender: Any, vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> Any:
    # Surfaces must be seen whichever way they are wound (as by the numpy rasteriser): open or
    # locally inverted meshes are common in deformed FEM surfaces. pyrender's SEG and depth
    # passes always cull back faces, ignoring the material's doubleSided, so every triangle is
    # uploaded with both windings.
    indices = np.concatenate([faces, faces[:, ::-1]]).astype(np.uint32)
    prim = pyrender.Primitive(
        positions=np.ascontiguousarray(vertices, dtype=np.float32),
        indices=indices,
        material=pyrender.MetallicRoughnessMaterial(doubleSided=True),
    )
    return pyrender.Mesh([prim])


class _OwnsGLContext:
    """Releases the renderer's own GL context on close() or garbage collection."""

    _gl: Any = None

    def close(self) -> None:
        """Release the GL context (idempotent)."""
        _release(getattr(self, "_gl", None))
        self._gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: GL may already be gone
            pass


class PyrenderTactileRenderer(_OwnsGLContext):
    """Orthographic pad depth through pyrender.

    The camera sits below the pad surface at ``z_near - offset`` and looks along +z, so the
    GL depth test keeps the smallest z (the surface nearest the pad); its near plane is the
    pad's ``z_near`` limit. pyrender converts the depth buffer with the perspective formula
    even for an orthographic camera; :meth:`depth` undoes that conversion. Looking along +z
    with +y up mirrors x, so columns are flipped back to the pad convention (column 0 at -x).
    """

    name = "pyrender"

    def __init__(self, view: OrthoView) -> None:
        pyrender = _pyrender()
        self.view = view
        self._pr = pyrender
        self._znear = _ORTHO_NEAR_OFFSET_M
        # A hair beyond the far limit so that surfaces exactly at z_far are not clipped.
        depth_range = view.z_far_m - view.z_near_m
        self._zfar = _ORTHO_NEAR_OFFSET_M + depth_range * (1.0 + 1e-3)
        self._cam_z = view.z_near_m - _ORTHO_NEAR_OFFSET_M

        # pyrender ships no types: its camera class is a runtime value to mypy.
        ortho_base: Any = pyrender.OrthographicCamera

        class _ExactOrtho(ortho_base):
            # pyrender rescales xmag to the viewport's aspect ratio; the pad's pixels need not
            # be square, so keep both magnifications as given.
            def get_projection_matrix(self, width: Any = None, height: Any = None) -> Any:
                return super().get_projection_matrix(None, None)

        camera = _ExactOrtho(
            xmag=view.width_m / 2.0, ymag=view.length_m / 2.0, znear=self._znear, zfar=self._zfar
        )
        # Camera axes in the pad frame: x_cam = -x, y_cam = +y, z_cam = -z (it looks along +z).
        pose = np.diag([-1.0, 1.0, -1.0, 1.0])
        pose[2, 3] = self._cam_z
        self._scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 0.0))
        self._scene.add(camera, pose=pose)
        self._gl = _offscreen(pyrender, view.cols, view.rows)
        self._node: Any = None

    def depth(self, vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> NDArray[np.float64]:
        """Nearest surface z per pixel (+inf where none), like the numpy renderer."""
        view = self.view
        out = np.full((view.rows, view.cols), np.inf)
        if len(faces):
            # Cull on the CPU first: less to upload, and an empty mesh is never drawn.
            faces = faces[cull_depth_range(vertices[:, 2][faces], view.z_near_m, view.z_far_m)]
        if len(faces) == 0:
            return out
        node = self._scene.add(_primitive(self._pr, vertices, faces))
        try:
            _, d = self._gl.render(self._scene, self._pr.RenderFlags.SEG, {node: (255, 255, 255)})
        finally:
            self._scene.remove_node(node)
        d = np.asarray(d, dtype=np.float64)[:, ::-1]
        hit = d > 0.0  # pyrender writes 0 where nothing was drawn
        n, f = self._znear, self._zfar
        # pyrender returned D = 2nf / (f + n - zn (f - n)) for the NDC depth zn; an orthographic
        # camera has zn = (2 dist - (f + n)) / (f - n), so dist = f + n - n f / D.
        out[hit] = self._cam_z + (f + n) - n * f / d[hit]
        return out


class PyrenderCameraRenderer(_OwnsGLContext):
    """Perspective label image through pyrender: one flat-coloured node per layer.

    Labels are drawn as the grey colour (label, label, label) with ``RenderFlags.SEG`` and the
    red channel is read back; GL clips at the camera's near and far planes.
    """

    name = "pyrender"

    def __init__(self, view: PinholeView) -> None:
        pyrender = _pyrender()
        self.view = view
        self._pr = pyrender
        if view.width != view.height or abs(view.fx - view.fy) > 1e-9 * view.fx:
            raise RendererUnavailableError(
                "the pyrender camera renderer supports square images with square pixels only"
            )
        yfov = 2.0 * np.arctan(0.5 * view.height / view.fy)
        camera = pyrender.PerspectiveCamera(
            yfov=yfov, znear=view.near_m, zfar=view.far_m, aspectRatio=1.0
        )
        camera_to_world = np.linalg.inv(view.world_to_camera) @ _CV_TO_GL
        self._scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 0.0))
        self._scene.add(camera, pose=camera_to_world)
        self._gl = _offscreen(pyrender, view.width, view.height)

    def labels(
        self, layers: list[tuple[int, NDArray[np.float64], NDArray[np.int64]]]
    ) -> NDArray[np.uint8]:
        """Nearest-wins label image of validated (label, vertices_world, faces) layers."""
        nodes = {}
        for label, vertices, faces in layers:
            if len(faces):
                node = self._scene.add(_primitive(self._pr, vertices, faces))
                nodes[node] = (label, label, label)
        if not nodes:
            return np.zeros((self.view.height, self.view.width), np.uint8)
        try:
            color, _ = self._gl.render(self._scene, self._pr.RenderFlags.SEG, nodes)
        finally:
            for node in nodes:
                self._scene.remove_node(node)
        return np.ascontiguousarray(color[:, :, 0], dtype=np.uint8)
