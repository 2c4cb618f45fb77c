"""The gel-pad tactile sensor: a penetration-depth image rendered from object surface meshes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from tactile_core.base.validation import require_positive
from tactile_core.sensing.render import AUTO, OrthoView, make_tactile_renderer
from tactile_core.sensing.surface import SensingSurface
from tactile_core.specs import TactileSensorSpec


def check_vertices(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """(N, 3) finite float64 array, or ValueError naming ``name``."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (N, 3) array of floats: {exc}") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {v.shape}")
    if not np.isfinite(v).all():
        bad = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
        raise ValueError(f"{name} must be finite; row {bad} is {v[bad].tolist()}")
    return v


def check_faces(name: str, value: ArrayLike, n_vertices: int) -> NDArray[np.int64]:
    """(F, 3) int64 array of indices in [0, n_vertices), or ValueError naming ``name``."""
    f = np.asarray(value)
    if f.size == 0:
        f = f.reshape(0, 3)  # an empty list of faces is fine, whatever its dtype
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"{name} must have shape (F, 3), got {f.shape}")
    if f.size and not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"{name} must hold integer vertex indices, got dtype {f.dtype}")
    f = f.astype(np.int64, copy=False)
    if f.size and (f.min() < 0 or f.max() >= n_vertices):
        raise ValueError(
            f"{name} must index vertices in [0, {n_vertices - 1}], got range [{f.min()}, {f.max()}]"
        )
    return f


def check_rng(name: str, rng: object) -> np.random.Generator | None:
    """None or a numpy Generator, or ValueError naming ``name``."""
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise ValueError(
            f"{name} must be a numpy.random.Generator or None, got {type(rng).__name__}"
        )
    return rng


class TactileSensor:
    """Renders what a gel pad feels, from object surfaces given in the pad frame.

    Geometry (that of :class:`~tactile_core.specs.TactileSensorSpec`): the pad's rigid surface
    is the plane z = 0 of the pad frame, the gel faces +z. The image is an orthographic
    projection along z of the ``pad_size_m`` rectangle centred at the origin (width along x,
    length along y), ``resolution_px = (rows, cols)``; pixels tile the rectangle, so pixel
    centres lie half a pixel inside its edges. **Row 0 is the +y edge and column 0 the -x
    edge** (the pad seen from the object).

    Pixel value: ``clip((gel_depth_m - d) / gel_depth_m, 0, 1)`` where d is the z of the
    nearest object surface point over the pixel centre, i.e. the smallest z among surface
    points with ``z >= -max_penetration_m``. So 0 means no contact (nothing within the gel),
    1 means the object reaches the rigid surface; points pushed into the pad (z < 0) also
    give 1, and surfaces more than ``max_penetration_m`` behind the pad are ignored (they
    belong to geometry on the far side of the finger). With ``noise_std > 0``, Gaussian noise
    of that std is added and the result clipped to [0, 1] again.

    Args:
        spec: pad size, resolution, gel depth and noise.
        renderer: ``"auto"`` (pyrender/EGL if a GL context can be made, else numpy with one
            warning per process), ``"numpy"``, ``"pyrender"`` or any name registered in
            :data:`tactile_core.sensing.render.RENDERERS`. See
            :mod:`tactile_core.sensing.render.gl` for how
            the GL platform is chosen (``PYOPENGL_PLATFORM`` defaults to ``egl`` when no
            ``DISPLAY`` is set; the variable is only touched when a GL renderer is created).
        seed: seed of the sensor's own noise generator, used when ``render`` gets no ``rng``.
        max_penetration_m: how far behind the pad surface (m, > 0) an object surface still
            counts as touching; default 1 cm.
    """

    def __init__(
        self,
        spec: TactileSensorSpec,
        renderer: str = AUTO,
        *,
        seed: int | None = None,
        max_penetration_m: float = 0.01,
    ) -> None:
        if not isinstance(spec, TactileSensorSpec):
            raise ValueError(f"spec must be a TactileSensorSpec, got {type(spec).__name__}")
        require_positive("max_penetration_m", max_penetration_m)
        self.spec = spec
        rows, cols = spec.resolution_px
        self.view = OrthoView(
            rows=rows,
            cols=cols,
            width_m=spec.pad_size_m[0],
            length_m=spec.pad_size_m[1],
            z_near_m=-float(max_penetration_m),
            z_far_m=spec.gel_depth_m,
        )
        self._renderer = make_tactile_renderer(renderer, self.view)
        self.rng = np.random.default_rng(seed)

    @property
    def renderer_name(self) -> str:
        """The renderer in use (what ``"auto"`` resolved to)."""
        return self._renderer.name

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (rows, cols)."""
        return self.view.rows, self.view.cols

    def pixel_centers_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(x, y) pad-frame coordinates (m) of every pixel centre, each of shape (rows, cols)."""
        return self.view.pixel_centers_m()

    def render(
        self,
        meshes: Sequence[trimesh.Trimesh] | trimesh.Trimesh,
        rng: np.random.Generator | None = None,
    ) -> NDArray[np.float32]:
        """Tactile image (rows, cols) float32 in [0, 1] of surfaces given in the pad frame.

        Row 0 is the pad's +y edge, column 0 its -x edge. ``rng`` draws the noise (default:
        the sensor's own generator).
        """
        check_rng("rng", rng)
        if isinstance(meshes, trimesh.Trimesh):
            meshes = [meshes]
        vertices, faces, offset = [], [], 0
        for i, mesh in enumerate(meshes):
            if not isinstance(mesh, trimesh.Trimesh):
                raise ValueError(
                    f"meshes[{i}] must be a trimesh.Trimesh, got {type(mesh).__name__}"
                )
            v = check_vertices(f"meshes[{i}].vertices", mesh.vertices)
            f = check_faces(f"meshes[{i}].faces", mesh.faces, len(v))
            vertices.append(v)
            faces.append(f + offset)
            offset += len(v)
        if not vertices:
            vertices, faces = [np.empty((0, 3))], [np.empty((0, 3), np.int64)]
        return self._render_checked(np.concatenate(vertices), np.concatenate(faces), rng)

    def render_arrays(
        self,
        vertices_pad: ArrayLike,
        faces: ArrayLike,
        rng: np.random.Generator | None = None,
    ) -> NDArray[np.float32]:
        """Fast path of :meth:`render` for one surface: (N, 3) pad-frame vertices (m) and
        (F, 3) vertex indices, with no trimesh object built."""
        check_rng("rng", rng)
        v = check_vertices("vertices_pad", vertices_pad)
        f = check_faces("faces", faces, len(v))
        return self._render_checked(v, f, rng)

    def render_pair(
        self,
        left_vertices_pad: ArrayLike,
        right_vertices_pad: ArrayLike,
        faces: ArrayLike,
        rng: np.random.Generator | None = None,
    ) -> NDArray[np.float32]:
        """Both pads side by side, (rows, 2 * cols): the left pad's image in the left half.

        The same surface (``faces``) is given twice, once in each pad's frame (e.g. the
        object's deformed vertices transformed by each pad's inverse pose). Each half follows
        the single-pad orientation convention. Noise (if any) is drawn left half first.
        """
        check_rng("rng", rng)
        left = check_vertices("left_vertices_pad", left_vertices_pad)
        right = check_vertices("right_vertices_pad", right_vertices_pad)
        if len(left) != len(right):
            raise ValueError(
                f"left_vertices_pad and right_vertices_pad must have the same length, got "
                f"{len(left)} and {len(right)}"
            )
        f = check_faces("faces", faces, len(left))
        return np.hstack([self._render_checked(left, f, rng), self._render_checked(right, f, rng)])

    def depth_m(self, vertices_pad: NDArray[np.float64], faces: NDArray[np.int64]) -> NDArray:
        """Raw nearest-surface z per pixel (m, +inf where none) of checked pad-frame arrays:
        what :meth:`normalise` turns into the image (sensors share it between them)."""
        return self._renderer.depth(vertices_pad, faces)

    def depth_m_frames(
        self,
        vertices: NDArray[np.float64],
        faces: NDArray[np.int64],
        to_pad: Sequence[NDArray[np.float64]],
    ) -> list[NDArray[np.float64]]:
        """:meth:`depth_m` of one checked surface (``vertices`` in a common frame, e.g. the
        world) seen from several pads, ``to_pad`` holding each pad's (4, 4) transform from
        that frame (the inverse of its pose). The same images as moving the vertices into
        each pad and calling :meth:`depth_m`; renderers that can (the numpy one) do it in one
        pass over the surface."""
        frames = [np.asarray(m, dtype=np.float64) for m in to_pad]
        batched = getattr(self._renderer, "depth_frames", None)
        if batched is not None:
            return list(batched(vertices, faces, frames))
        return [self._renderer.depth(vertices @ m[:3, :3].T + m[:3, 3], faces) for m in frames]

    def depth_m_frames_of_surface(
        self,
        surface: SensingSurface,
        nodes: NDArray[np.float64],
        to_pad: Sequence[NDArray[np.float64]],
    ) -> list[NDArray[np.float64]]:
        """:meth:`depth_m_frames` of a sensing surface moved with the tetrahedral nodes
        ``nodes`` (N, 3; ``surface.vertices(nodes)``, its faces), the same images; the numpy
        renderer computes only the vertices near the pads."""
        if not self.renders_from_nodes or surface.follows_nodes:
            return self.depth_m_frames(surface.vertices(nodes), surface.faces, to_pad)
        frames = [np.asarray(m, dtype=np.float64) for m in to_pad]
        render = self._renderer.depth_frames_embedded  # type: ignore[attr-defined]  # numpy's
        return list(render(surface.matrix, nodes, surface.faces, frames))

    @property
    def renders_from_nodes(self) -> bool:
        """Whether :meth:`depth_m_frames_of_surface` renders from the nodes (the numpy
        renderer) rather than from every vertex."""
        return hasattr(self._renderer, "depth_frames_embedded")

    def normalise(
        self, depth_m: NDArray[np.float64], rng: np.random.Generator | None = None
    ) -> NDArray[np.float32]:
        """The image (values in [0, 1], noise added) of a :meth:`depth_m` result."""
        return self._finish(depth_m, rng)

    def close(self) -> None:
        """Release the renderer's resources (its GL context, if any)."""
        self._renderer.close()

    def _render_checked(
        self,
        vertices: NDArray[np.float64],
        faces: NDArray[np.int64],
        rng: np.random.Generator | None,
    ) -> NDArray[np.float32]:
        return self._finish(self._renderer.depth(vertices, faces), rng)

    def _finish(
        self, depth: NDArray[np.float64], rng: np.random.Generator | None
    ) -> NDArray[np.float32]:
        gel = self.spec.gel_depth_m
        # +inf (no surface) maps to -inf here and then to 0 by the clip.
        return self.add_noise(np.clip((gel - depth) / gel, 0.0, 1.0), rng)

    def add_noise(
        self, image: NDArray[np.float64], rng: np.random.Generator | None = None
    ) -> NDArray[np.float32]:
        """``image`` (values in [0, 1]) with the spec's noise added and clipped again, float32
        (``rng``: default the sensor's own generator)."""
        if self.spec.noise_std > 0.0:
            gen = self.rng if rng is None else rng
            image = np.clip(image + gen.normal(0.0, self.spec.noise_std, image.shape), 0.0, 1.0)
        return image.astype(np.float32)
