"""Pure-numpy z-buffer rasteriser: the reference renderer, and the fallback when no GL exists.

Everything is vectorised over triangles, then over (triangle, row) spans, then over pixels: no
Python loop runs per triangle or per pixel. Triangles that cannot touch the image (outside it, or
wholly nearer than the near limit or beyond the far limit) are culled before any per-pixel work.

Screen convention used internally: a pixel (row r, column c) has its centre at the continuous
coordinates (x = c, y = r). A pixel is covered by a triangle when its centre lies inside or on
the triangle (a tiny tolerance closes cracks on shared edges), which is the pixel-centre
sampling rule that OpenGL uses too, so both renderers agree away from edges.

Depth interpolation: for the orthographic pad view the depth z is affine in screen coordinates;
for the perspective camera 1/z is affine in screen coordinates (perspective-correct depth), so
each renderer interpolates the quantity that is exactly linear.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tactile_core.sensing.render import kernels

# Tolerance (in pixels) of the covered-pixel test: centres within this distance outside an edge
# count as covered, so two triangles sharing an edge never leave an unpainted pixel between them.
_EDGE_EPS_PX = 1e-6
# Triangles with a projected doubled area below this (pixels^2) are edge-on: they cover no pixel
# centre in OpenGL either, and dividing by their area would blow up.
_MIN_AREA2_PX = 1e-12
# Resolution of the packed depth+label key: depth is quantised to 2**44 steps of [near, far],
# times 256 labels stays below 2**53, so the key is exact in float64.
_DEPTH_LEVELS = float(2**44)


# Per-triangle reductions over the three corners, written out: numpy's reduce along a short
# last axis is ~30x slower than two elementwise operations (it dominated renders of surfaces
# with tens of thousands of small triangles), and these give the same numbers bit for bit
# (min and max are exact; the sum adds in numpy's order, corner 0 + 1, then 2).
def _min3(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


def _max3(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _sum3(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return a[:, 0] + a[:, 1] + a[:, 2]


@dataclass(frozen=True)
class OrthoView:
    """An orthographic view of a rectangle of the x-y plane, looking along +z.

    The rectangle is ``width_m`` (x) by ``length_m`` (y), centred at the origin; the image has
    ``rows`` along y and ``cols`` along x, row 0 at +y and column 0 at -x (the tactile pad image
    convention of :class:`tactile_core.specs.TactileSensorSpec`). Pixels tile the rectangle, so
    pixel centres sit half a pixel inside its edges. Only surface points with
    ``z_near_m <= z`` count; triangles wholly beyond ``z_far_m`` are skipped (they can only give
    a depth beyond the far limit).
    """

    rows: int
    cols: int
    width_m: float
    length_m: float
    z_near_m: float
    z_far_m: float

    @property
    def pixel_size_m(self) -> tuple[float, float]:
        """(dx, dy): pixel pitch along x and along y (m)."""
        return self.width_m / self.cols, self.length_m / self.rows

    def to_pixels(self, xy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Continuous (column, row) coordinates of (N, 2) points, pixel centres at integers."""
        dx, dy = self.pixel_size_m
        col = (xy[..., 0] + 0.5 * self.width_m) / dx - 0.5
        row = (0.5 * self.length_m - xy[..., 1]) / dy - 0.5
        return col, row

    def pixel_centers_m(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(x, y) of every pixel centre, each (rows, cols), in metres."""
        dx, dy = self.pixel_size_m
        xs = -0.5 * self.width_m + (np.arange(self.cols) + 0.5) * dx
        ys = 0.5 * self.length_m - (np.arange(self.rows) + 0.5) * dy
        x, y = np.meshgrid(xs, ys)
        return x, y


@dataclass(frozen=True)
class PinholeView:
    """A pinhole camera: OpenCV-style camera frame (x right, y down, z forward).

    ``world_to_camera`` maps world points into that frame; ``fx, fy, cx, cy`` are the
    intrinsics in pixels, with pixel (row r, column c) covering u in [c, c + 1) and v in
    [r, r + 1) (so its centre is at u = c + 0.5). Surfaces are clipped to
    ``near_m <= z <= far_m``.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near_m: float
    far_m: float
    world_to_camera: NDArray[np.float64]

    @property
    def intrinsics(self) -> NDArray[np.float64]:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_camera(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 3) world points in the camera frame."""
        m = self.world_to_camera
        return points @ m[:3, :3].T + m[:3, 3]


def scan_triangles(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    attr: NDArray[np.float64],
    rows: int,
    cols: int,
    image: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """Scan-convert triangles given in screen coordinates (pixel centres at integers).

    Args:
        px, py: (T, 3) column and row coordinates of each triangle's vertices.
        attr: (T, 3) a per-vertex quantity that is affine in screen space; it is interpolated
            to every covered pixel centre.
        rows, cols: image size; pixels outside it are never produced.
        image: (T,) optional index of the image (all of the same size) each triangle is drawn
            into; its pixels are then numbered ``image * rows * cols + flat``. Several images in
            one call give each the numbers it would get alone (every step is per triangle),
            for a fraction of the per-call cost.

    Returns:
        (flat pixel index, interpolated attribute, triangle index), one entry per covered
        (triangle, pixel) pair.
    """
    if len(px) == 0:
        return _empty_scan()
    # Corner by corner (three rows of T numbers): the same operations, in the same order, as
    # on (T, 3) arrays, but each over T numbers instead of an inner loop of three.
    return scan_corners(px.T, py.T, attr.T, rows, cols, image)


def _empty_scan() -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    return np.empty(0, np.int64), np.empty(0, np.float64), np.empty(0, np.int64)


def scan_corners(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    attr: NDArray[np.float64],
    rows: int,
    cols: int,
    image: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """:func:`scan_triangles` of (3, T) corner arrays (row k: every triangle's corner k), bit
    for bit the same result; the layout in which the scan runs."""
    if px.shape[1] == 0:
        return _empty_scan()
    return kernels.scan(px, py, attr, rows, cols, image)


def cull_depth_range(z_faces: NDArray[np.float64], near: float, far: float) -> NDArray[np.bool_]:
    """Mask of triangles (rows of per-vertex depths) that reach into [near, far]."""
    return (_max3(z_faces) >= near) & (_min3(z_faces) <= far)


def _cull_ortho(
    view: OrthoView,
    col: NDArray[np.float64],
    row: NDArray[np.float64],
    z: NDArray[np.float64],
    faces: NDArray[np.int64],
) -> NDArray[np.bool_]:
    """Mask of the faces that can give a depth: inside the depth range and over the image.

    Outcodes per vertex (one bit per side: nearer, further, left, right, above, below): a face
    whose three vertices share a bit lies wholly beyond that side. Exactly the faces that
    :func:`cull_depth_range` and the bounding-box test of :func:`scan_triangles` drop, so the
    image is the same bit for bit; but a pad sees a few hundred of an object's ~20,000
    triangles, and one byte per vertex and face is far cheaper than per-face float corners."""
    code = (z < view.z_near_m).astype(np.uint8)
    code |= (z > view.z_far_m).astype(np.uint8) << 1
    # Pixel centres span 0..cols-1 and 0..rows-1; a vertex beyond them by more than the edge
    # tolerance is outside every covered span (scan_triangles' ceil/floor bounds). Twice the
    # tolerance: rounding at the boundary can then only keep a face scan_triangles drops.
    margin = 2.0 * _EDGE_EPS_PX
    code |= (col < -margin).astype(np.uint8) << 2
    code |= (col > view.cols - 1.0 + margin).astype(np.uint8) << 3
    code |= (row < -margin).astype(np.uint8) << 4
    code |= (row > view.rows - 1.0 + margin).astype(np.uint8) << 5
    return (code[faces[:, 0]] & code[faces[:, 1]] & code[faces[:, 2]]) == 0


def ortho_depth(
    view: OrthoView, vertices: NDArray[np.float64], faces: NDArray[np.int64]
) -> NDArray[np.float64]:
    """Smallest z of the surface over every pixel centre, ignoring points with z < z_near.

    Returns a (rows, cols) float64 image, ``+inf`` where no surface lies over the pixel.
    """
    zbuf = np.full(view.rows * view.cols, np.inf)
    if len(faces):
        col, row = view.to_pixels(vertices[:, :2])
        keep = _cull_ortho(view, col, row, vertices[:, 2], faces)
        if keep.any():
            corners = faces[keep].T  # (3, F): the scan's layout
            fz = vertices[:, 2][corners]
            # Per-pixel near test: exactly what clipping at a near plane does for an
            # orthographic projection, so it matches the GL renderer's near plane.
            kernels.scan_depth_min(
                col[corners], row[corners], fz, view.rows, view.cols, None, view.z_near_m, zbuf
            )
    return zbuf.reshape(view.rows, view.cols)


# Margin (m) of the depth pre-cull of :func:`ortho_depth_frames`: its z is one dot product per
# vertex, which may differ from the full transform's z by a few ulps (~1e-16 m); a vertex is
# counted beyond the depth range only when it is further than this beyond it.
_PRECULL_MARGIN_M = 1e-9


_CORNERS: list[tuple[NDArray[np.int64], NDArray[np.int64]]] = []


def _corner_rows(faces: NDArray[np.int64]) -> NDArray[np.int64]:
    """``faces.T`` as a contiguous (3, F) array; kept for the last read-only ``faces`` seen
    that owns its data (a sensing surface's faces: the same array every step, and nothing
    can change it)."""
    if _CORNERS and _CORNERS[0][0] is faces:
        return _CORNERS[0][1]
    corners = np.ascontiguousarray(faces.T)
    if not faces.flags.writeable and faces.base is None:
        _CORNERS[:] = [(faces, corners)]
    return corners


def ortho_depth_frames(
    view: OrthoView,
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    to_view: list[NDArray[np.float64]],
) -> list[NDArray[np.float64]]:
    """:func:`ortho_depth` of one surface seen from several frames, bit for bit.

    ``vertices`` (N, 3) are in a common frame (the world) and ``to_view`` holds one (4, 4)
    rigid transform per view from that frame into the view's (e.g. the inverse of each pad's
    pose). Each image equals ``ortho_depth(view, vertices @ m[:3, :3].T + m[:3, 3], faces)``;
    the work is less: the faces wholly beyond the depth range of a view (most of an object)
    are dropped from one z per vertex and view first, so only the vertices of the rest are
    moved into that view, and every view's remaining triangles are scanned in one call."""
    if not to_view:
        return []
    if len(faces) == 0 or len(vertices) == 0:
        return [np.full((view.rows, view.cols), np.inf) for _ in to_view]
    mats = np.stack([np.asarray(m, dtype=np.float64) for m in to_view])
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    # z of every vertex in every view, used only to cull, with a margin: two bits per view
    # (nearer, further), as in _cull_ortho.
    near_m, far_m = view.z_near_m - _PRECULL_MARGIN_M, view.z_far_m + _PRECULL_MARGIN_M
    codes = kernels.precull_codes(vertices, mats, near_m, far_m)
    return _scan_views(view, codes, lambda rows: np.take(vertices, rows, axis=0), faces, mats)


def ortho_depth_frames_embedded(
    view: OrthoView,
    matrix: Any,
    nodes: NDArray[np.float64],
    faces: NDArray[np.int64],
    to_view: list[NDArray[np.float64]],
) -> list[NDArray[np.float64]]:
    """:func:`ortho_depth_frames` of the surface whose vertices are ``matrix @ nodes`` (a
    scipy CSR matrix (V, N) of weights, each row summing to 1, such as a sensing surface's
    map from tetrahedral nodes), bit for bit, without computing every vertex.

    The pre-cull's z of a vertex is the weighted sum of its nodes' z (the same number, to a
    few ulps, as the z of the computed vertex: well inside the pre-cull's margin, and the
    pre-cull only ever drops faces that the exact test drops too); then only the vertices of
    the faces left are computed, each with the same sums as the whole product."""
    if not to_view:
        return []
    if len(faces) == 0 or matrix.shape[0] == 0:
        return [np.full((view.rows, view.cols), np.inf) for _ in to_view]
    if np.shape(nodes)[1:] != (3,) or len(nodes) < matrix.shape[1]:
        raise ValueError(
            f"nodes has shape {np.shape(nodes)}; this surface needs ({matrix.shape[1]}, 3) "
            "or more rows (the object's tetrahedral nodes)"
        )
    mats = np.stack([np.asarray(m, dtype=np.float64) for m in to_view])
    nodes = np.ascontiguousarray(nodes[: matrix.shape[1]], dtype=np.float64)
    indptr, indices, data = matrix.indptr, matrix.indices, matrix.data
    near_m, far_m = view.z_near_m - _PRECULL_MARGIN_M, view.z_far_m + _PRECULL_MARGIN_M
    codes = kernels.embedded_precull_codes(indptr, indices, data, nodes, mats, near_m, far_m)

    def rows_of(rows: NDArray[np.int64]) -> NDArray[np.float64]:
        return kernels.csr_rows(indptr, indices, data, nodes, rows)

    return _scan_views(view, codes, rows_of, faces, mats)


def _scan_views(
    view: OrthoView,
    codes: NDArray[np.uint8],
    rows_of: Callable[[NDArray[np.int64]], NDArray[np.float64]],
    faces: NDArray[np.int64],
    mats: NDArray[np.float64],
) -> list[NDArray[np.float64]]:
    """The depth images of :func:`ortho_depth_frames`, from the vertices' pre-cull bits and
    ``rows_of(rows)``, the (len(rows), 3) positions of the listed vertices."""
    n, size = len(mats), view.rows * view.cols
    corners = _corner_rows(faces)
    shared = kernels.shared_codes(corners, codes)
    pxs, pys, zs, images = [], [], [], []
    for i in range(n):
        rows, near = kernels.near_faces(corners, shared, 3 << (2 * i), len(codes))
        if not near.shape[1]:
            continue
        m = mats[i]
        # The same numbers as moving every vertex (vertices @ R.T + t), on the rows needed;
        # the translation added column by column (the same sums).
        rotated = rows_of(rows) @ m[:3, :3].T
        x, y, z = (rotated[:, k] + m[k, 3] for k in range(3))
        # OrthoView.to_pixels and _cull_ortho, term for term, gathered into the scan's layout.
        px, py, pz = kernels.ortho_corners(
            x, y, z, near, view.rows, view.cols, view.width_m, view.length_m,
            view.z_near_m, view.z_far_m,
        )  # fmt: skip
        if px.shape[1]:
            pxs.append(px)
            pys.append(py)
            zs.append(pz)
            images.append(np.full(px.shape[1], i, np.int64))
    zbuf = np.full(n * size, np.inf)
    if pxs:
        kernels.scan_depth_min(
            np.concatenate(pxs, axis=1),
            np.concatenate(pys, axis=1),
            np.concatenate(zs, axis=1),
            view.rows,
            view.cols,
            np.concatenate(images),
            view.z_near_m,
            zbuf,
        )
    return [zbuf[i * size : (i + 1) * size].reshape(view.rows, view.cols) for i in range(n)]


def clip_near(
    tris: NDArray[np.float64], labels: NDArray[np.int64], near: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Clip camera-frame triangles (T, 3, 3) against the plane z = near, keeping z >= near.

    A triangle with one vertex in front becomes one smaller triangle; with two in front, two
    triangles (the clipped quad). This is what OpenGL's near-plane clipping does, so the numpy
    and GL images agree for geometry that crosses the near plane.
    """
    behind = tris[:, :, 2] < near
    if not behind.any():  # the usual case: everything in front, nothing to cut
        return tris, labels
    n_behind = _sum3(behind.astype(np.int64))
    out_t = [tris[n_behind == 0]]
    out_l = [labels[n_behind == 0]]

    def rotate(sel: NDArray[np.bool_], first: NDArray[np.int64]) -> NDArray[np.float64]:
        # Reorder each selected triangle's vertices cyclically so that vertex `first` leads.
        order = (first[:, None] + np.arange(3)) % 3
        return np.take_along_axis(tris[sel], order[:, :, None], axis=1)

    def cut(p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
        # Point on segment p-q at z = near (p and q are on opposite sides).
        s = (near - p[:, 2]) / (q[:, 2] - p[:, 2])
        out = p + (q - p) * s[:, None]
        out[:, 2] = near
        return out

    one = n_behind == 1
    if one.any():
        t = rotate(one, np.argmax(behind[one], axis=1))  # vertex 0 is behind
        pa, pb, pc = t[:, 0], t[:, 1], t[:, 2]
        pab, pac = cut(pa, pb), cut(pa, pc)
        out_t += [np.stack([pb, pc, pac], 1), np.stack([pb, pac, pab], 1)]
        out_l += [labels[one], labels[one]]
    two = n_behind == 2
    if two.any():
        t = rotate(two, np.argmin(behind[two], axis=1))  # vertex 0 is in front
        pa, pb, pc = t[:, 0], t[:, 1], t[:, 2]
        out_t.append(np.stack([pa, cut(pa, pb), cut(pa, pc)], 1))
        out_l.append(labels[two])
    return np.concatenate(out_t), np.concatenate(out_l)


def perspective_fragments(
    view: PinholeView,
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    face_ids: NDArray[np.int64],
    cull_back_faces: bool = False,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """Every (triangle, pixel) sample of a perspective view, before any depth test.

    Culls triangles outside [near, far], clips those crossing the near plane, projects them and
    scan-converts them with perspective-correct depth; samples beyond the far plane (or a hair
    nearer than the near plane) are dropped.

    Args:
        view: the camera.
        vertices: (N, 3) points in the frame that ``view.world_to_camera`` maps from.
        faces: (F, 3) triangles indexing ``vertices``.
        face_ids: (F,) an integer carried by each face (a label, or its own index); the
            pieces of a clipped face keep it.
        cull_back_faces: drop triangles whose front (counter-clockwise seen from outside)
            faces away from the camera. Exact for closed, outward-wound meshes seen from
            outside (a back face there is always behind a front face) and about halves the
            samples; leave it off for open or inconsistently wound geometry.

    Returns:
        (flat pixel index, depth z along the camera axis (m), id of the sampled face), one
        entry per covered (triangle, pixel) pair; all empty when nothing is in view.
    """
    empty = (np.empty(0, np.int64), np.empty(0, np.float64), np.empty(0, np.int64))
    projected = _projected_corners(view, vertices, faces, face_ids, cull_back_faces)
    if projected is None:
        return empty
    px, py, inv_z, ids = projected
    flat, inv_depth, tri = scan_corners(px, py, inv_z, view.height, view.width)
    z = 1.0 / inv_depth
    # Far plane per pixel (the surface beyond it is not drawn); the tolerance keeps points on
    # the near plane that rounding put a hair in front of it.
    ok = np.flatnonzero((z <= view.far_m) & (z >= view.near_m * (1.0 - 1e-9)))
    return np.take(flat, ok), np.take(z, ok), np.take(ids, np.take(tri, ok))


def _projected_corners(
    view: PinholeView,
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    face_ids: NDArray[np.int64],
    cull_back_faces: bool,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]] | None:
    """(px, py, 1/z) corner arrays (3, T) on the screen and the id of each triangle, after
    depth culling and near clipping (see :func:`perspective_fragments`); None if none."""
    if len(faces) == 0:
        return None
    # view.to_camera, with the translation added column by column (the same numbers; numpy
    # is slow on a last axis of three).
    m = view.world_to_camera
    rotated = vertices @ m[:3, :3].T
    cam_x, cam_y, cam_z = (rotated[:, k] + m[k, 3] for k in range(3))
    if not cull_back_faces:
        # The usual case in one compiled pass: nothing crosses the near plane.
        px, py, inv_z, ids, clip = kernels.perspective_corners(
            cam_x, cam_y, cam_z, _corner_rows(faces), np.ascontiguousarray(face_ids, np.int64),
            view.near_m, view.far_m, view.fx, view.fy, view.cx, view.cy,
        )  # fmt: skip
        if not clip:
            return (px, py, inv_z, ids) if len(ids) else None
    zc = cam_z[faces.T]  # (3, F)
    zmax = np.maximum(np.maximum(zc[0], zc[1]), zc[2])
    zmin = np.minimum(np.minimum(zc[0], zc[1]), zc[2])
    keep = np.flatnonzero((zmax >= view.near_m) & (zmin <= view.far_m))  # cull_depth_range
    if not len(keep):
        return None
    faces, ids = np.take(faces, keep, axis=0), np.take(face_ids, keep)
    if (np.take(zmin, keep) < view.near_m).any():
        # Some triangle crosses the near plane: clip, then project the pieces.
        cam = np.stack([cam_x, cam_y, cam_z], axis=1)
        tris, ids = clip_near(cam[faces], ids, view.near_m)
        tris = np.transpose(tris, (1, 0, 2))  # (3, T, 3): the scan's corner-major layout
        inv_z = 1.0 / tris[:, :, 2]
        # Screen coordinates, pixel centres at integers (u = c + 0.5 is column c's centre).
        px = view.fx * tris[:, :, 0] * inv_z + (view.cx - 0.5)
        py = view.fy * tris[:, :, 1] * inv_z + (view.cy - 0.5)
    else:
        # Nothing to clip: project each vertex once (surfaces share each vertex between about
        # six triangles), the same numbers as projecting the triangles' corners.
        with np.errstate(divide="ignore", invalid="ignore"):  # culled vertices may be at z=0
            inv_zv = 1.0 / cam_z
            pxv = view.fx * cam_x * inv_zv + (view.cx - 0.5)
            pyv = view.fy * cam_y * inv_zv + (view.cy - 0.5)
        corners = np.ascontiguousarray(faces.T)  # (3, T): the scan's layout
        inv_z, px, py = (np.take(v, corners) for v in (inv_zv, pxv, pyv))
    if cull_back_faces:
        # A front face (counter-clockwise seen from outside) gives area2 < 0 on this screen.
        area2 = (px[1] - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (py[1] - py[0])
        front = area2 < 0.0
        px, py, inv_z, ids = px[:, front], py[:, front], inv_z[:, front], ids[front]
    return px, py, inv_z, ids


def _depth_steps(view: PinholeView, z: NDArray[np.float64]) -> NDArray[np.float64]:
    # Depth quantised to _DEPTH_LEVELS steps of [near, far]: the leading part of a z-buffer key.
    t = np.clip((z - view.near_m) / (view.far_m - view.near_m), 0.0, 1.0)
    return np.floor(t * _DEPTH_LEVELS)


def perspective_labels(
    view: PinholeView,
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    face_labels: NDArray[np.int64],
) -> NDArray[np.uint8]:
    """Label of the nearest surface at every pixel centre (0 where none), (height, width)."""
    h, w = view.height, view.width
    projected = _projected_corners(view, vertices, faces, face_labels, False)
    if projected is None:
        return np.zeros((h, w), np.uint8)
    px, py, inv_z, labels = projected
    # One z-buffer pass for depth and label together: the packed key orders by depth first
    # (the samples of perspective_fragments, keyed as _depth_steps(z) * 256 + label).
    kbuf = np.full(h * w, np.inf)
    px, py, inv_z = (np.ascontiguousarray(a, dtype=np.float64) for a in (px, py, inv_z))
    labels = np.ascontiguousarray(labels, dtype=np.int64)
    kernels.scan_label_min(
        px, py, inv_z, h, w, labels, view.near_m, view.far_m, _DEPTH_LEVELS, kbuf
    )
    hit = np.isfinite(kbuf)
    out = np.zeros(h * w, np.uint8)
    out[hit] = np.mod(kbuf[hit], 256.0).astype(np.uint8)
    return out.reshape(h, w)


def perspective_surface(
    view: PinholeView,
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    cull_back_faces: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The nearest surface at every pixel centre: its depth and which face it is.

    Same sampling, clipping and depth test as :func:`perspective_labels` (depths equal to
    within 1 / 2**44 of the clip range tie, and the lower face index wins them, as the lower
    label does there), so a label image made from the returned face indices is the one
    :func:`perspective_labels` gives when face labels grow with the face index.

    Returns:
        (depth, face), each (height, width): ``depth`` is the z of the surface along the
        camera axis (m, float64, exact, in [near, far]; ``+inf`` where no surface is drawn);
        ``face`` indexes ``faces`` (int64, -1 where no surface is drawn).
    """
    h, w = view.height, view.width
    depth = np.full(h * w, np.inf)
    face = np.full(h * w, -1, np.int64)
    n = len(faces)
    flat, z, ids = perspective_fragments(
        view, vertices, faces, np.arange(n, dtype=np.int64), cull_back_faces
    )
    if len(flat) == 0:
        return depth.reshape(h, w), face.reshape(h, w)
    # Packed int64 key (depth step, face): exact for up to 2**18 faces with the depth steps of
    # perspective_labels; more faces share fewer, coarser steps (still nearest first).
    coarsen = max(1, -(-(n << 44) // (1 << 62)))
    key = (_depth_steps(view, z).astype(np.int64) // coarsen) * n + ids
    kbuf = np.full(h * w, np.iinfo(np.int64).max)
    np.minimum.at(kbuf, flat, key)
    # Each (pixel, face) pair is sampled once, so exactly one sample per covered pixel matches
    # its winning key: take the exact depth from it.
    won = kbuf[flat] == key
    depth[flat[won]] = z[won]
    face[flat[won]] = ids[won]
    return depth.reshape(h, w), face.reshape(h, w)


class NumpyTactileRenderer:
    """Orthographic pad depth with the numpy rasteriser (no GL, no state)."""

    name = "numpy"

    def __init__(self, view: OrthoView) -> None:
        self.view = view

    def depth(self, vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> NDArray[np.float64]:
        """Nearest surface z per pixel (+inf where none); see :func:`ortho_depth`."""
        return ortho_depth(self.view, vertices, faces)

    def depth_frames(
        self,
        vertices: NDArray[np.float64],
        faces: NDArray[np.int64],
        to_view: list[NDArray[np.float64]],
    ) -> list[NDArray[np.float64]]:
        """One depth image per frame of ``to_view``; see :func:`ortho_depth_frames`."""
        return ortho_depth_frames(self.view, vertices, faces, to_view)

    def depth_frames_embedded(
        self,
        matrix: Any,
        nodes: NDArray[np.float64],
        faces: NDArray[np.int64],
        to_view: list[NDArray[np.float64]],
    ) -> list[NDArray[np.float64]]:
        """:meth:`depth_frames` of the vertices ``matrix @ nodes``; see
        :func:`ortho_depth_frames_embedded`."""
        return ortho_depth_frames_embedded(self.view, matrix, nodes, faces, to_view)

    def close(self) -> None:
        """Nothing to release."""


class NumpyCameraRenderer:
    """Perspective label image with the numpy rasteriser (no GL, no state)."""

    name = "numpy"

    def __init__(self, view: PinholeView) -> None:
        self.view = view

    def labels(
        self, layers: list[tuple[int, NDArray[np.float64], NDArray[np.int64]]]
    ) -> NDArray[np.uint8]:
        """Nearest-wins label image of validated (label, vertices_world, faces) layers."""
        if not layers:
            return np.zeros((self.view.height, self.view.width), np.uint8)
        # Merge the layers into one triangle soup so that a single z-buffer pass resolves them.
        offsets = np.cumsum([0] + [len(v) for _, v, _ in layers[:-1]])
        vertices = np.concatenate([v for _, v, _ in layers])
        faces = np.concatenate([f + o for (_, _, f), o in zip(layers, offsets, strict=True)])
        face_labels = np.concatenate([np.full(len(f), lab, np.int64) for lab, _, f in layers])
        return perspective_labels(self.view, vertices, faces, face_labels)

    def close(self) -> None:
        """Nothing to release."""
