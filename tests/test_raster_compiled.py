"""The compiled raster kernels against the vectorised numpy formulation they replace: the
same samples, in the same order, bit for bit, on random triangles and on the edge cases of the
scan (edge-on triangles, edges parallel to a pixel row, triangles off the image)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from tactile_core.sensing.render import kernels, raster
from tactile_core.sensing.render.kernels import EDGE_EPS_PX, MIN_AREA2_PX


def _empty() -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    return np.empty(0, np.int64), np.empty(0, np.float64), np.empty(0, np.int64)


def reference_scan(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    attr: NDArray[np.float64],
    rows: int,
    cols: int,
    image: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """The vectorised numpy scan (the kernels' specification)."""
    if px.shape[1] == 0:
        return _empty()
    x0, x1, x2 = px[0], px[1], px[2]
    y0, y1, y2 = py[0], py[1], py[2]
    # Bounding boxes of the covered pixel centres, clipped to the image; drop empty and edge-on
    # triangles before computing anything per triangle.
    ymin = np.maximum(np.ceil(np.minimum(np.minimum(y0, y1), y2) - EDGE_EPS_PX), 0.0)
    ymax = np.minimum(np.floor(np.maximum(np.maximum(y0, y1), y2) + EDGE_EPS_PX), rows - 1.0)
    xmin = np.maximum(np.ceil(np.minimum(np.minimum(x0, x1), x2) - EDGE_EPS_PX), 0.0)
    xmax = np.minimum(np.floor(np.maximum(np.maximum(x0, x1), x2) + EDGE_EPS_PX), cols - 1.0)
    area2 = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    keep = (ymin <= ymax) & (xmin <= xmax) & (np.abs(area2) > MIN_AREA2_PX)
    tri_ids = np.flatnonzero(keep)
    if len(tri_ids) == 0:
        return _empty()
    xs, ys, zs = [x0, x1, x2], [y0, y1, y2], [attr[0], attr[1], attr[2]]
    if len(tri_ids) < len(keep):
        xs, ys, zs = ([np.take(v, tri_ids) for v in group] for group in (xs, ys, zs))
        area2, ymin, ymax = np.take(area2, tri_ids), np.take(ymin, tri_ids), np.take(ymax, tri_ids)
        xmin, xmax = np.take(xmin, tri_ids), np.take(xmax, tri_ids)
        if image is not None:
            image = np.take(image, tri_ids)

    # Barycentric coordinate i is an affine function a_i x + b_i y + c_i, from the edge (j, k)
    # opposite vertex i, divided by the signed area so that "inside" is >= 0 for either winding.
    inv = 1.0 / area2
    a, b, c = [], [], []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        a.append((ys[j] - ys[k]) * inv)
        b.append((xs[k] - xs[j]) * inv)
        c.append(((ys[k] - ys[j]) * xs[j] - (xs[k] - xs[j]) * ys[j]) * inv)
    # Attribute plane attr(x, y) = A x + B y + C (sums in corner order 0 + 1, then 2).
    pa = a[0] * zs[0] + a[1] * zs[1] + a[2] * zs[2]
    pb = b[0] * zs[0] + b[1] * zs[1] + b[2] * zs[2]
    pc = c[0] * zs[0] + c[1] * zs[1] + c[2] * zs[2]

    # One span per (triangle, covered row): solve the three half-plane inequalities for x.
    nrows = (ymax - ymin).astype(np.int64) + 1
    span_tri = np.repeat(np.arange(len(nrows)), nrows)
    row_start = np.cumsum(nrows) - nrows
    y = np.take(ymin, span_tri) + (np.arange(len(span_tri)) - np.take(row_start, span_tri))
    lo = np.full(len(span_tri), -np.inf)
    hi = np.full(len(span_tri), np.inf)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        for i in range(3):
            sa = np.take(a[i], span_tri)
            rhs = -(np.take(b[i], span_tri) * y + np.take(c[i], span_tri))
            # a_i == 0 (edge parallel to x): a tiny positive a turns the constraint into
            # x >= -inf when it holds for the whole row and into x >= +inf (empty span) when
            # it fails, as it should.
            sa = np.where(sa == 0.0, 1e-300, sa)
            t = rhs / sa
            lo = np.maximum(lo, np.where(sa > 0.0, t, -np.inf))
            hi = np.minimum(hi, np.where(sa < 0.0, t, np.inf))
    # Clip in float before converting: the bounds may be +-inf (max then min: np.clip's
    # numbers without its overhead).
    xl = np.maximum(
        np.ceil(np.minimum(np.maximum(lo, -1.0), cols) - EDGE_EPS_PX), np.take(xmin, span_tri)
    )
    xr = np.minimum(
        np.floor(np.minimum(np.maximum(hi, -1.0), cols) + EDGE_EPS_PX), np.take(xmax, span_tri)
    )
    count = np.maximum(xr - xl + 1.0, 0.0).astype(np.int64)
    total = int(count.sum())
    if total == 0:
        return _empty()

    # Expand spans to pixels; the attribute steps by A per pixel along a row.
    step = np.take(pa, span_tri)
    base = step * xl + np.take(pb, span_tri) * y + np.take(pc, span_tri)
    start = (y * cols + xl).astype(np.int64)
    if image is not None:
        start += np.take(image, span_tri) * (rows * cols)
    span = np.repeat(np.arange(len(count)), count)
    local = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    flat = np.take(start, span) + local
    values = np.take(base, span) + np.take(step, span) * local
    return flat, values, np.take(tri_ids, np.take(span_tri, span))


def reference_precull(vertices, mats, near, far):  # type: ignore[no-untyped-def]
    """Two bits per view (nearer, further) of every vertex, vectorised."""
    code = np.zeros(len(vertices), np.uint8)
    for i in range(len(mats)):
        z = vertices @ mats[i, 2, :3] + mats[i, 2, 3]
        code |= (z < near).astype(np.uint8) << (2 * i)
        code |= (z > far).astype(np.uint8) << (2 * i + 1)
    return code


def _triangles(rng: np.random.Generator, n: int, rows: int, cols: int):  # type: ignore[no-untyped-def]
    """(3, n) corners over and around a rows x cols image: small and large triangles, some
    edge-on, some with an edge along a pixel row, some with corners on pixel centres."""
    centre = rng.uniform([-3, -3], [cols + 3, rows + 3], (n, 2))
    size = rng.choice([0.3, 2.0, 8.0, 40.0], n)[:, None]
    pts = centre[:, None, :] + rng.normal(size=(n, 3, 2)) * size[:, :, None]
    snap = rng.random(n) < 0.2  # corners on pixel centres: covered exactly on the edge
    pts[snap] = np.round(pts[snap])
    flat_edge = rng.random(n) < 0.15  # corners 0 and 1 on one row: an a_i of exactly zero
    pts[flat_edge, 1, 1] = pts[flat_edge, 0, 1]
    edge_on = rng.random(n) < 0.05  # three corners on a line: zero area
    pts[edge_on, 2] = 0.5 * (pts[edge_on, 0] + pts[edge_on, 1])
    px, py = pts[:, :, 0].T.copy(), pts[:, :, 1].T.copy()
    attr = rng.uniform(-0.01, 0.02, (3, n))
    return px, py, attr


@pytest.mark.parametrize("seed", range(6))
def test_scan_matches_numpy_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rows, cols = [(32, 16), (64, 64), (7, 13)][seed % 3]
    px, py, attr = _triangles(rng, 400, rows, cols)
    image = rng.integers(0, 3, 400) if seed % 2 else None
    got = kernels.scan(px, py, attr, rows, cols, image)
    want = reference_scan(px, py, attr, rows, cols, image)
    assert len(want[0]) > 100  # the case covers pixels
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype
        np.testing.assert_array_equal(g, w)
        assert g.tobytes() == w.tobytes()  # the same bits, signed zeros included
    # The public entry point runs the kernel.
    for g, w in zip(raster.scan_corners(px, py, attr, rows, cols, image), want, strict=True):
        np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("seed", range(4))
def test_depth_min_matches_numpy_zbuffer(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    rows, cols, images = 32, 16, 2
    px, py, attr = _triangles(rng, 300, rows, cols)
    image = rng.integers(0, images, 300)
    flat, z, _ = reference_scan(px, py, attr, rows, cols, image)
    near = float(np.sort(z)[len(z) // 4])  # a sample exactly at the near limit is kept
    zbuf = np.full(images * rows * cols, np.inf)
    kernels.scan_depth_min(px, py, attr, rows, cols, image, near, zbuf)
    want = np.full(images * rows * cols, np.inf)
    ok = z >= near
    np.minimum.at(want, flat[ok], z[ok])
    assert np.isfinite(want).sum() > 50 and (z < near).any()  # both branches of the test
    assert np.isin(near, want)
    assert zbuf.tobytes() == want.tobytes()


def test_precull_codes_match_numpy() -> None:
    rng = np.random.default_rng(7)
    vertices = rng.uniform(-0.05, 0.05, (2000, 3))
    mats = np.stack([np.eye(4) for _ in range(3)])
    for m in mats:
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        m[:3, :3], m[:3, 3] = q, rng.uniform(-0.01, 0.01, 3)
    got = kernels.precull_codes(vertices, mats, -0.01, 0.003)
    want = reference_precull(vertices, mats, -0.01, 0.003)
    assert len(np.unique(want)) > 10
    np.testing.assert_array_equal(got, want)


def test_empty_inputs() -> None:
    none = np.empty((3, 0))
    for g in kernels.scan(none, none, none, 8, 8):
        assert len(g) == 0
    # Every triangle off the image: no samples.
    px = np.array([[-5.0], [-4.0], [-5.0]])
    py = np.array([[1.0], [1.0], [3.0]])
    for g in kernels.scan(px, py, px, 8, 8):
        assert len(g) == 0


def _reference_labels(view, vertices, faces, face_labels):  # type: ignore[no-untyped-def]
    """perspective_labels as numpy does it: every sample listed, keyed, then np.minimum.at."""
    h, w = view.height, view.width
    flat, z, labels = raster.perspective_fragments(view, vertices, faces, face_labels)
    key = raster._depth_steps(view, z) * 256.0 + labels
    kbuf = np.full(h * w, np.inf)
    np.minimum.at(kbuf, flat, key)
    hit = np.isfinite(kbuf)
    out = np.zeros(h * w, np.uint8)
    out[hit] = np.mod(kbuf[hit], 256.0).astype(np.uint8)
    return out.reshape(h, w), kbuf


@pytest.mark.parametrize("seed", range(4))
def test_label_image_matches_numpy_zbuffer(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(200 + seed)
    view = raster.PinholeView(
        width=48, height=40, fx=40.0, fy=40.0, cx=24.0, cy=20.0, near_m=0.05, far_m=2.0,
        world_to_camera=np.eye(4),
    )  # fmt: skip
    n = 300
    # Triangles in front of the camera, some crossing the near plane (clipped) and some
    # beyond the far plane; two labels that overlap.
    centre = rng.uniform([-0.6, -0.5, -0.1], [0.6, 0.5, 2.3], (n, 3))
    vertices = (centre[:, None, :] + rng.normal(scale=0.08, size=(n, 3, 3))).reshape(-1, 3)
    faces = np.arange(3 * n).reshape(n, 3)
    labels = rng.integers(1, 3, n)
    want, want_keys = _reference_labels(view, vertices, faces, labels)
    got = raster.perspective_labels(view, vertices, faces, labels)
    assert (want == 1).sum() > 20 and (want == 2).sum() > 20
    np.testing.assert_array_equal(got, want)
    # The keys themselves (depth step and label), not only the labels they give.
    keys = []
    compiled = kernels.scan_label_min
    monkeypatch.setattr(
        kernels,
        "scan_label_min",
        lambda *a: (compiled(*a), keys.append(a[-1])),
    )
    raster.perspective_labels(view, vertices, faces, labels)
    assert keys[0].tobytes() == want_keys.tobytes()


def _reference_projection(view, vertices, faces, face_ids):  # type: ignore[no-untyped-def]
    """_projected_corners's numpy formulation when nothing crosses the near plane."""
    m = view.world_to_camera
    rotated = vertices @ m[:3, :3].T
    cam_x, cam_y, cam_z = (rotated[:, k] + m[k, 3] for k in range(3))
    zc = cam_z[faces.T]
    zmax = np.maximum(np.maximum(zc[0], zc[1]), zc[2])
    zmin = np.minimum(np.minimum(zc[0], zc[1]), zc[2])
    keep = np.flatnonzero((zmax >= view.near_m) & (zmin <= view.far_m))
    assert not (zmin[keep] < view.near_m).any()  # the case this reference covers
    faces, ids = faces[keep], face_ids[keep]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_zv = 1.0 / cam_z
        pxv = view.fx * cam_x * inv_zv + (view.cx - 0.5)
        pyv = view.fy * cam_y * inv_zv + (view.cy - 0.5)
    corners = np.ascontiguousarray(faces.T)
    return (*(np.take(v, corners) for v in (pxv, pyv, inv_zv)), ids)


@pytest.mark.parametrize("seed", range(3))
def test_perspective_projection_matches_numpy_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    pose = np.eye(4)
    pose[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    pose[:3, 3] = rng.normal(scale=0.1, size=3)
    view = raster.PinholeView(
        width=64, height=64, fx=55.0, fy=55.0, cx=32.0, cy=32.0, near_m=0.05, far_m=2.0,
        world_to_camera=pose,
    )  # fmt: skip
    # Triangles in front of the near plane, a share of them beyond the far plane or across it.
    n = 400
    cam = rng.uniform([-0.8, -0.8, 0.3], [0.8, 0.8, 2.4], (n, 3))
    cam = (cam[:, None, :] + rng.normal(scale=0.1, size=(n, 3, 3))).reshape(-1, 3)
    cam[:, 2] = np.maximum(cam[:, 2], 0.06)
    inv = np.linalg.inv(pose)
    vertices = cam @ inv[:3, :3].T + inv[:3, 3]
    faces = np.arange(3 * n).reshape(n, 3)
    ids = rng.integers(1, 3, n)
    got = raster._projected_corners(view, vertices, faces, ids, False)
    want = _reference_projection(view, vertices, faces, ids)
    assert got is not None and 0 < len(want[3]) < n
    for g, w in zip(got, want, strict=True):
        assert g.shape == w.shape and g.tobytes() == w.tobytes()
    # A face across the near plane: the compiled pass hands the soup to the numpy clipping.
    cam[:3, 2] = (0.01, 0.5, 0.5)
    vertices = cam @ inv[:3, :3].T + inv[:3, 3]
    rotated = vertices @ pose[:3, :3].T
    xyz = [np.ascontiguousarray(rotated[:, k] + pose[k, 3]) for k in range(3)]
    corners = np.ascontiguousarray(faces.T)
    *_, clip = kernels.perspective_corners(*xyz, corners, ids, 0.05, 2.0, 55.0, 55.0, 32.0, 32.0)
    assert clip


def test_shared_codes_match_numpy() -> None:
    rng = np.random.default_rng(12)
    corners = np.ascontiguousarray(rng.integers(0, 300, (3, 900)))
    codes = rng.integers(0, 256, 300).astype(np.uint8)
    got = kernels.shared_codes(corners, codes)
    want = codes[corners[0]] & codes[corners[1]] & codes[corners[2]]
    assert got.dtype == np.uint8 and got.tobytes() == want.tobytes()
    assert 0 < np.count_nonzero(want) < len(want)  # both outcomes occur


def test_near_faces_and_ortho_corners_match_numpy() -> None:
    rng = np.random.default_rng(11)
    n_v, n_f = 400, 700
    faces = rng.integers(0, n_v, (n_f, 3))
    corners = np.ascontiguousarray(faces.T)
    shared = rng.integers(0, 16, n_f).astype(np.uint8)
    rows, near = kernels.near_faces(corners, shared, 3 << 2, n_v)
    want = faces[(shared & np.uint8(3 << 2)) == 0]
    want_rows = np.unique(want)
    np.testing.assert_array_equal(rows, want_rows)
    np.testing.assert_array_equal(rows[near.T], want)  # the same faces, renumbered
    view = raster.OrthoView(32, 16, 0.02, 0.04, -0.01, 0.003)
    xyz = rng.uniform([-0.015, -0.025, -0.015], [0.015, 0.025, 0.006], (len(rows), 3))
    # A third of the vertices on the last column's centres, a third on the first row's: the
    # faces there sit on the outcode tests' boundaries.
    third = len(rows) // 3
    xyz[:third, 0] = 0.01 - 0.5 * 0.02 / 16
    xyz[third : 2 * third, 1] = 0.02 - 0.5 * 0.04 / 32
    x, y, z = (np.ascontiguousarray(xyz[:, k]) for k in range(3))
    got = kernels.ortho_corners(x, y, z, near, 32, 16, 0.02, 0.04, -0.01, 0.003)
    col, row = view.to_pixels(xyz[:, :2])
    keep = raster._cull_ortho(view, col, row, z, near.T)
    assert 0 < keep.sum() < len(keep)
    kept = near[:, keep]
    for g, w in zip(got, (col[kept], row[kept], z[kept]), strict=True):
        assert g.tobytes() == w.tobytes()


def test_sensing_surface_vertices_match_scipys_sparse_product() -> None:
    from tactile_core.scene.catalogue import OBJECTS
    from tactile_core.sensing.surface import sensing_surface

    rng = np.random.default_rng(3)
    for name in ("cylinder", "box"):
        surface = sensing_surface(OBJECTS.get(name))
        n = surface._matrix.shape[1]
        nodes = rng.normal(scale=0.03, size=(n + 2, 3))  # extra rows are ignored
        want = np.asarray(surface._matrix @ nodes[:n])
        got = surface.vertices(nodes)
        assert got.shape == want.shape and got.tobytes() == want.tobytes()
        # Other widths than points take the kernel's general loop: the same sums.
        m = surface._matrix
        wide = rng.normal(size=(n, 5))
        got = kernels.csr_matvecs(m.indptr, m.indices, m.data, wide)
        assert got.tobytes() == np.asarray(m @ wide).tobytes()
        # Some rows only (the pads' near vertices), in any order: the same sums per row.
        points = rng.normal(size=(n, 3))
        rows = rng.permutation(len(m.indptr) - 1)[:50]
        full = kernels.csr_matvecs(m.indptr, m.indices, m.data, points)
        assert kernels.csr_rows(m.indptr, m.indices, m.data, points, rows).tobytes() == (
            full[rows].tobytes()
        )
