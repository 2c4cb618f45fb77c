"""Compiled inner loops of the rasteriser (numba, ahead of first use, cached on disk).

Each kernel does, per triangle, per covered row and per pixel, the same IEEE float64
operations in the same order as the vectorised numpy formulation it replaces (no fastmath, no
fused multiply-add), so the images are the same bit for bit; what goes away is numpy's
per-call overhead, which dominated at the few hundred triangles a pad or camera sees per step.
``cache=True`` keeps the machine code next to this module, so only the first process after an
edit compiles it.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

# Keep in step with raster.py: the same tolerances give the same pixels.
EDGE_EPS_PX = 1e-6
MIN_AREA2_PX = 1e-12

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)
# Small helpers inlined by numba itself: a helper returning a tuple, left to LLVM, made the
# sparse product 3x slower.
_inline = numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")


@_jit
def _max(a: float, b: float) -> float:
    # np.maximum's rule: NaN wins, else the first when not smaller.
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@_jit
def _min(a: float, b: float) -> float:
    # np.minimum's rule: NaN wins, else the first when not larger.
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@_jit
def _triangle(px, py, attr, t, rows, cols, coef):
    """Set up triangle ``t``: fills ``coef`` (a0..2, b0..2, c0..2, pa, pb, pc, ymin, ymax,
    xmin, xmax) and returns False when it covers no pixel centre (empty or edge-on)."""
    x0, x1, x2 = px[0, t], px[1, t], px[2, t]
    y0, y1, y2 = py[0, t], py[1, t], py[2, t]
    ymin = _max(math.ceil(_min(_min(y0, y1), y2) - EDGE_EPS_PX), 0.0)
    ymax = _min(math.floor(_max(_max(y0, y1), y2) + EDGE_EPS_PX), rows - 1.0)
    xmin = _max(math.ceil(_min(_min(x0, x1), x2) - EDGE_EPS_PX), 0.0)
    xmax = _min(math.floor(_max(_max(x0, x1), x2) + EDGE_EPS_PX), cols - 1.0)
    area2 = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    if not ((ymin <= ymax) and (xmin <= xmax) and (abs(area2) > MIN_AREA2_PX)):
        return False
    inv = 1.0 / area2
    xs = (x0, x1, x2)
    ys = (y0, y1, y2)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        coef[i] = (ys[j] - ys[k]) * inv
        coef[3 + i] = (xs[k] - xs[j]) * inv
        coef[6 + i] = ((ys[k] - ys[j]) * xs[j] - (xs[k] - xs[j]) * ys[j]) * inv
    z0, z1, z2 = attr[0, t], attr[1, t], attr[2, t]
    coef[9] = coef[0] * z0 + coef[1] * z1 + coef[2] * z2
    coef[10] = coef[3] * z0 + coef[4] * z1 + coef[5] * z2
    coef[11] = coef[6] * z0 + coef[7] * z1 + coef[8] * z2
    coef[12], coef[13], coef[14], coef[15] = ymin, ymax, xmin, xmax
    return True


@_jit
def _span(coef, y, cols):
    """(first column, pixel count) of a triangle's covered pixels on row ``y``."""
    lo = -np.inf
    hi = np.inf
    for i in range(3):
        sa = coef[i]
        rhs = -(coef[3 + i] * y + coef[6 + i])
        # a_i == 0 (edge parallel to x): a tiny positive a gives x >= -inf when the row
        # satisfies the constraint and x >= +inf (an empty span) when it does not.
        if sa == 0.0:
            sa = 1e-300
        t = rhs / sa
        lo = _max(lo, t if sa > 0.0 else -np.inf)
        hi = _min(hi, t if sa < 0.0 else np.inf)
    xl = _max(math.ceil(_min(_max(lo, -1.0), float(cols)) - EDGE_EPS_PX), coef[14])
    xr = _min(math.floor(_min(_max(hi, -1.0), float(cols)) + EDGE_EPS_PX), coef[15])
    count = _max(xr - xl + 1.0, 0.0)
    return xl, np.int64(count)


@_jit
def scan_count(px, py, attr, rows, cols):
    """Covered pixels per triangle (int64, (T,))."""
    n = px.shape[1]
    counts = np.zeros(n, np.int64)
    coef = np.empty(16)
    for t in range(n):
        if not _triangle(px, py, attr, t, rows, cols, coef):
            continue
        total = 0
        for r in range(np.int64(coef[13] - coef[12]) + 1):
            y = coef[12] + float(r)
            total += _span(coef, y, cols)[1]
        counts[t] = total
    return counts


@_jit
def scan_fill(px, py, attr, rows, cols, image, counts):
    """The (flat pixel, attribute, triangle) samples, triangle by triangle, row by row, left
    to right; ``image`` (T,) numbers each triangle's image (empty: all in image 0)."""
    n = px.shape[1]
    total = counts.sum()
    flat = np.empty(total, np.int64)
    values = np.empty(total, np.float64)
    tri = np.empty(total, np.int64)
    coef = np.empty(16)
    size = rows * cols
    out = 0
    for t in range(n):
        if counts[t] == 0 or not _triangle(px, py, attr, t, rows, cols, coef):
            continue
        offset = image[t] * size if len(image) else 0
        step, pb, pc = coef[9], coef[10], coef[11]
        for r in range(np.int64(coef[13] - coef[12]) + 1):
            y = coef[12] + float(r)
            xl, count = _span(coef, y, cols)
            if count == 0:
                continue
            base = step * xl + pb * y + pc
            start = np.int64(y * cols + xl) + offset
            for k in range(count):
                flat[out] = start + k
                values[out] = base + step * float(k)
                tri[out] = t
                out += 1
    return flat, values, tri


@_jit
def scan_min(px, py, attr, rows, cols, image, near, zbuf):
    """Keep in ``zbuf`` the smallest sampled attribute that is >= ``near`` per pixel: the
    z-buffer of the samples :func:`scan_fill` lists, without listing them."""
    n = px.shape[1]
    coef = np.empty(16)
    size = rows * cols
    for t in range(n):
        if not _triangle(px, py, attr, t, rows, cols, coef):
            continue
        offset = image[t] * size if len(image) else 0
        step, pb, pc = coef[9], coef[10], coef[11]
        for r in range(np.int64(coef[13] - coef[12]) + 1):
            y = coef[12] + float(r)
            xl, count = _span(coef, y, cols)
            if count == 0:
                continue
            base = step * xl + pb * y + pc
            start = np.int64(y * cols + xl) + offset
            for k in range(count):
                v = base + step * float(k)
                f = start + k
                if v >= near and v < zbuf[f]:
                    zbuf[f] = v


def scan(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    attr: NDArray[np.float64],
    rows: int,
    cols: int,
    image: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """Every covered (pixel, triangle) sample of (3, T) corner arrays; see
    :func:`tactile_core.sensing.render.raster.scan_corners`."""
    px, py, attr = (np.ascontiguousarray(a, dtype=np.float64) for a in (px, py, attr))
    img = _image_ids(image)
    counts = scan_count(px, py, attr, rows, cols)
    return scan_fill(px, py, attr, rows, cols, img, counts)


def _image_ids(image: NDArray[np.int64] | None) -> NDArray[np.int64]:
    if image is None:
        return np.empty(0, np.int64)
    return np.ascontiguousarray(image, dtype=np.int64)


def scan_depth_min(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    attr: NDArray[np.float64],
    rows: int,
    cols: int,
    image: NDArray[np.int64] | None,
    near: float,
    zbuf: NDArray[np.float64],
) -> None:
    """Lower ``zbuf`` (flat, float64, one block of rows x cols per image) to the nearest
    sample >= ``near`` of each pixel, in place."""
    px, py, attr = (np.ascontiguousarray(a, dtype=np.float64) for a in (px, py, attr))
    scan_min(px, py, attr, rows, cols, _image_ids(image), float(near), zbuf)


@_inline
def _z_in_view(points, v, mats, i):
    """z of point ``v`` in view ``i``: the third row of the view's (4, 4) transform."""
    return (
        points[v, 0] * mats[i, 2, 0]
        + points[v, 1] * mats[i, 2, 1]
        + points[v, 2] * mats[i, 2, 2]
        + mats[i, 2, 3]
    )


@_inline
def _depth_bits(z, near, far, i):
    """View ``i``'s two pre-cull bits of a depth: nearer than ``near``, further than ``far``."""
    c = 0
    if z < near:
        c |= 1 << (2 * i)
    if z > far:
        c |= 2 << (2 * i)
    return c


@_jit
def precull_codes(vertices, mats, near, far):
    """Two bits per view (z beyond ``near``, beyond ``far``) of every vertex (uint8)."""
    n = vertices.shape[0]
    codes = np.zeros(n, np.uint8)
    for v in range(n):
        c = 0
        for i in range(mats.shape[0]):
            c |= _depth_bits(_z_in_view(vertices, v, mats, i), near, far, i)
        codes[v] = c
    return codes


@_jit
def embedded_precull_codes(indptr, indices, data, nodes, mats, near, far):
    """:func:`precull_codes` of the vertices ``A @ nodes`` of a CSR matrix A (rows of
    weights summing to 1), each vertex's z taken as the weighted sum of its nodes' z."""
    n_views = mats.shape[0]
    n_nodes = nodes.shape[0]
    node_z = np.empty((n_views, n_nodes))
    for i in range(n_views):
        for v in range(n_nodes):
            node_z[i, v] = _z_in_view(nodes, v, mats, i)
    n_rows = len(indptr) - 1
    codes = np.zeros(n_rows, np.uint8)
    for r in range(n_rows):
        c = 0
        for i in range(n_views):
            z = 0.0
            for jj in range(indptr[r], indptr[r + 1]):
                z += data[jj] * node_z[i, indices[jj]]
            c |= _depth_bits(z, near, far, i)
        codes[r] = c
    return codes


@_jit
def csr_rows(indptr, indices, data, x, rows):
    """Rows ``rows`` of ``A @ x`` for a dense (N, 3) ``x``: :func:`csr_matvecs`'s sums."""
    y = np.empty((len(rows), 3))
    for k in range(len(rows)):
        y[k, 0], y[k, 1], y[k, 2] = _row_point(indptr, indices, data, x, rows[k])
    return y


@_inline
def _row_point(indptr, indices, data, x, i):
    """Row ``i`` of ``A @ x`` for (N, 3) ``x``, entry by entry from zero, the sums in registers."""
    s0, s1, s2 = 0.0, 0.0, 0.0
    for jj in range(indptr[i], indptr[i + 1]):
        j = indices[jj]
        a = data[jj]
        s0 += a * x[j, 0]
        s1 += a * x[j, 1]
        s2 += a * x[j, 2]
    return s0, s1, s2


@_jit
def scan_label_min(px, py, inv_z, rows, cols, labels, near, far, levels, kbuf):
    """Keep in ``kbuf`` the smallest (depth step, label) key per pixel of perspective
    triangles (attribute 1/z): the z-buffer of ``raster.perspective_labels``, sample by
    sample, with its far test, near tolerance and depth quantisation."""
    n = px.shape[1]
    coef = np.empty(16)
    near_ok = near * (1.0 - 1e-9)
    span_m = far - near
    for t in range(n):
        if not _triangle(px, py, inv_z, t, rows, cols, coef):
            continue
        label = float(labels[t])
        step, pb, pc = coef[9], coef[10], coef[11]
        for r in range(np.int64(coef[13] - coef[12]) + 1):
            y = coef[12] + float(r)
            xl, count = _span(coef, y, cols)
            if count == 0:
                continue
            base = step * xl + pb * y + pc
            start = np.int64(y * cols + xl)
            for k in range(count):
                z = 1.0 / (base + step * float(k))
                if not (z <= far and z >= near_ok):
                    continue
                frac = _min(_max((z - near) / span_m, 0.0), 1.0)
                key = math.floor(frac * levels) * 256.0 + label
                f = start + k
                if key < kbuf[f]:
                    kbuf[f] = key


@_jit
def shared_codes(corners, codes):
    """The pre-cull bits that all three corners of each face (3, F) share (uint8): one pass
    instead of numpy's three gathers and two ands over every face."""
    n = corners.shape[1]
    out = np.empty(n, np.uint8)
    for f in range(n):
        out[f] = codes[corners[0, f]] & codes[corners[1, f]] & codes[corners[2, f]]
    return out


@_jit
def near_faces(corners, shared, mask, n_vertices):
    """The faces (3, F) none of whose pre-cull bits ``mask`` all three corners share, their
    corners renumbered over the vertices they use, and those vertices (ascending)."""
    n = corners.shape[1]
    used = np.zeros(n_vertices, np.bool_)
    count = 0
    for f in range(n):
        if shared[f] & mask == 0:
            count += 1
            for c in range(3):
                used[corners[c, f]] = True
    remap = np.empty(n_vertices, np.int64)
    n_rows = 0
    for v in range(n_vertices):
        if used[v]:
            remap[v] = n_rows
            n_rows += 1
    rows = np.empty(n_rows, np.int64)
    for v in range(n_vertices):
        if used[v]:
            rows[remap[v]] = v
    out = np.empty((3, count), np.int64)
    k = 0
    for f in range(n):
        if shared[f] & mask == 0:
            for c in range(3):
                out[c, k] = remap[corners[c, f]]
            k += 1
    return rows, out


@_jit
def ortho_corners(x, y, z, faces, rows, cols, width_m, length_m, z_near, z_far):
    """(col, row, z) corner arrays (3, F') of the faces (3, F) over an orthographic view's
    image and depth range: ``OrthoView.to_pixels`` per vertex, then ``raster._cull_ortho``'s
    outcode test (a face is dropped when its three corners lie beyond one side)."""
    n_v = len(x)
    dx = width_m / cols
    dy = length_m / rows
    col = np.empty(n_v)
    row = np.empty(n_v)
    code = np.empty(n_v, np.uint8)
    margin = 2.0 * EDGE_EPS_PX
    for v in range(n_v):
        col[v] = (x[v] + 0.5 * width_m) / dx - 0.5
        row[v] = (0.5 * length_m - y[v]) / dy - 0.5
        c = 0
        if z[v] < z_near:
            c |= 1
        if z[v] > z_far:
            c |= 2
        if col[v] < -margin:
            c |= 4
        if col[v] > cols - 1.0 + margin:
            c |= 8
        if row[v] < -margin:
            c |= 16
        if row[v] > rows - 1.0 + margin:
            c |= 32
        code[v] = c
    n = faces.shape[1]
    keep = np.empty(n, np.bool_)
    count = 0
    for f in range(n):
        keep[f] = (code[faces[0, f]] & code[faces[1, f]] & code[faces[2, f]]) == 0
        count += keep[f]
    pc = np.empty((3, count))
    pr = np.empty((3, count))
    pz = np.empty((3, count))
    k = 0
    for f in range(n):
        if keep[f]:
            for c in range(3):
                v = faces[c, f]
                pc[c, k] = col[v]
                pr[c, k] = row[v]
                pz[c, k] = z[v]
            k += 1
    return pc, pr, pz


@_jit
def perspective_corners(cam_x, cam_y, cam_z, corners, face_ids, near, far, fx, fy, cx, cy):
    """The faces (3, F) that reach the depth range [near, far] of a pinhole camera, projected:
    ``(px, py, 1/z, ids, clip)``, corner arrays (3, T) in pixel units (centres at integers).

    ``raster._projected_corners``'s depth cull and per-vertex projection, term for term
    (``fx * x * (1 / z) + (cx - 0.5)``); ``clip`` is True when a kept face reaches in front
    of the near plane, and then nothing else is returned (that case is clipped in numpy)."""
    n = corners.shape[1]
    keep = np.empty(n, np.bool_)
    count = 0
    for f in range(n):
        z0, z1, z2 = cam_z[corners[0, f]], cam_z[corners[1, f]], cam_z[corners[2, f]]
        zmax = _max(_max(z0, z1), z2)
        zmin = _min(_min(z0, z1), z2)
        keep[f] = zmax >= near and zmin <= far
        if keep[f]:
            count += 1
            if zmin < near:
                empty = np.empty((3, 0))
                return empty, empty, empty, np.empty(0, np.int64), True
    px = np.empty((3, count))
    py = np.empty((3, count))
    inv_z = np.empty((3, count))
    ids = np.empty(count, np.int64)
    sx, sy = cx - 0.5, cy - 0.5
    k = 0
    for f in range(n):
        if keep[f]:
            for c in range(3):
                v = corners[c, f]
                w = 1.0 / cam_z[v]
                inv_z[c, k] = w
                px[c, k] = fx * cam_x[v] * w + sx
                py[c, k] = fy * cam_y[v] * w + sy
            ids[k] = face_ids[f]
            k += 1
    return px, py, inv_z, ids, False


@_jit
def csr_matvecs(indptr, indices, data, x):
    """``A @ x`` of a CSR matrix (indptr, indices, data) and a dense (N, k) ``x``, summed
    entry by entry in the matrix's order, as scipy's ``csr_matvecs`` does (from zero)."""
    n_rows = len(indptr) - 1
    n_vecs = x.shape[1]
    y = np.zeros((n_rows, n_vecs))
    if n_vecs == 3:  # points: the three sums in registers, about 3x faster
        for i in range(n_rows):
            y[i, 0], y[i, 1], y[i, 2] = _row_point(indptr, indices, data, x, i)
        return y
    for i in range(n_rows):
        for jj in range(indptr[i], indptr[i + 1]):
            j = indices[jj]
            a = data[jj]
            for k in range(n_vecs):
                y[i, k] += a * x[j, k]
    return y
