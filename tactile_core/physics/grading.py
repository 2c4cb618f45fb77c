"""Node layouts graded towards where the pads press: finer there, coarser away from it.

A box or cylinder whose ``ObjectSpec.contact_resolution_m`` is set is meshed from these
layouts instead of a uniform one (:func:`tactile_core.meshing.tetrahedralize`): edges of about
``contact_resolution_m`` on the faces the gripper closes on (x = +-half width), over the pad
patch ``contact_patch_m`` (centred on y = 0 at mid-height), growing by :data:`GROWTH` per unit
distance from it up to ``mesh_resolution_m``. The cylinder's rings get more nodes where its
mantle meets the pads (angles near 0 and pi), so the part that touches is rounder and the
rest stays coarse. The same :func:`graded_axis` lays out the FEM reference's meshes
(``benchmarks/fidelity/meshes.py``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from tactile_core.specs import ObjectSpec

GROWTH = 0.35
"""Element-size growth per unit distance from a focus (dimensionless): an element next to
one of size h at distance d has size about h + GROWTH * d."""


def graded_axis(
    length_m: float,
    focus_m: Sequence[float | tuple[float, ...]],
    h_min_m: float,
    h_max_m: float,
    growth: float = GROWTH,
) -> NDArray[np.float64]:
    """Node coordinates on [0, ``length_m``]. Each focus is a point, an interval ``(lo, hi)``
    or ``(lo, hi, h)`` with its own smallest spacing ``h`` (else ``h_min_m``); it gets nodes
    at its ends, and the spacing is the least over the foci of ``h + growth * distance``,
    capped at ``h_max_m``."""
    if not (length_m > 0 and 0 < h_min_m <= h_max_m and growth > 0):
        raise ValueError(
            "need length_m > 0, 0 < h_min_m <= h_max_m and growth > 0, got "
            f"{length_m}, {h_min_m}, {h_max_m}, {growth}"
        )
    spans: list[tuple[float, float, float]] = []
    for f in focus_m:
        item = (float(f),) * 2 if isinstance(f, int | float) else tuple(float(v) for v in f)
        lo, hi, h_f = (*item, h_min_m)[:3] if len(item) == 2 else item[:3]
        if hi >= 0 and lo <= length_m:
            spans.append((max(lo, 0.0), min(hi, length_m), h_f))
    breaks = np.unique(np.concatenate([[0.0, length_m], [e for sp in spans for e in sp[:2]]]))
    s = np.linspace(0.0, length_m, 8001)
    h = np.full_like(s, h_max_m)
    for lo, hi, h0 in spans:
        h = np.minimum(h, h0 + growth * np.maximum(0.0, np.maximum(lo - s, s - hi)))
    # Nodes at equal steps of the integrated density 1 / h between consecutive breaks.
    density = np.concatenate([[0.0], np.cumsum(0.5 * (1 / h[1:] + 1 / h[:-1]) * np.diff(s))])
    nodes = [0.0]
    for lo, hi in itertools.pairwise(breaks):
        d_lo, d_hi = np.interp([lo, hi], s, density)
        cells = max(1, round(d_hi - d_lo))
        inner = np.interp(np.linspace(d_lo, d_hi, cells + 1)[1:], density, s)
        inner[-1] = hi
        nodes.extend(inner.tolist())
    return np.asarray(nodes)


def _centred_patch_axis(
    length_m: float, patch_m: float, h_min_m: float, h_max_m: float
) -> NDArray[np.float64]:
    """Nodes on [-length/2, length/2], fine over the centred ``patch_m``, symmetric."""
    half = length_m / 2
    if patch_m >= length_m:
        return np.linspace(-half, half, max(2, math.ceil(length_m / h_min_m)) + 1)
    upper = graded_axis(half, [(0.0, patch_m / 2)], h_min_m, h_max_m)
    return np.concatenate([-upper[:0:-1], upper])


def box_axes(
    size_m: tuple[float, float, float],
    contact_resolution_m: float,
    mesh_resolution_m: float,
    contact_patch_m: tuple[float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """x, y, z node coordinates (object frame: x, y centred, z from 0) of a graded box."""
    sx, sy, sz = size_m
    h = (contact_resolution_m, mesh_resolution_m)
    half_x = graded_axis(sx / 2, [sx / 2], *h)
    xs = np.concatenate([-half_x[:0:-1], half_x])
    ys = _centred_patch_axis(sy, contact_patch_m[0], *h)
    zs = _centred_patch_axis(sz, contact_patch_m[1], *h) + sz / 2
    return xs, ys, zs


def cylinder_axes(
    radius_m: float,
    height_m: float,
    contact_resolution_m: float,
    mesh_resolution_m: float,
    contact_patch_m: tuple[float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cross-section points (K, 2) and z nodes of a graded cylinder (axis z).

    Rings at radii graded towards the mantle; on each, arc spacing graded towards the angles
    0 and pi (where the pads touch), fine over the patch's half width (as an arc) and coarse
    beyond; symmetric about both axes, with nodes on them (the width along x is exact)."""
    h_c, h_max = contact_resolution_m, mesh_resolution_m
    radii = graded_axis(radius_m, [radius_m], h_c, h_max)[1:]
    patch_angle = math.asin(min(contact_patch_m[0] / 2 / radius_m, 1.0))
    points = [np.zeros((1, 2))]
    for r in radii:
        # The ring's own smallest size grows with its depth below the mantle.
        h_ring = min(h_max, h_c + GROWTH * (radius_m - r))
        quarter = r * math.pi / 2
        arc = graded_axis(quarter, [(0.0, r * patch_angle)], h_ring, h_max)
        theta = arc / r  # [0, pi/2], both ends included
        theta = np.concatenate([theta, math.pi - theta[-2::-1]])  # [0, pi]
        theta = np.concatenate([theta, -theta[-2:0:-1]])  # (-pi, pi]
        points.append(np.stack([r * np.cos(theta), r * np.sin(theta)], -1))
    zs = _centred_patch_axis(height_m, contact_patch_m[1], h_c, h_max) + height_m / 2
    return np.vstack(points), zs


def graded_object(
    spec: ObjectSpec, contact_resolution_m: float | None, pad_size_m: tuple[float, float]
) -> ObjectSpec:
    """``spec`` meshed graded at ``contact_resolution_m`` (m) under pads of ``pad_size_m``
    (width, length: the patch along y and z), capped at its own ``mesh_resolution_m``.
    Unchanged when ``contact_resolution_m`` is None, when ``spec`` sets its own (an explicit
    choice is never overwritten) and for ``shape="mesh"`` objects (meshed to their
    ``node_budget``). What ``SimulationSpec.object_contact_resolution_m`` does to each object."""
    if contact_resolution_m is None or spec.contact_resolution_m is not None:
        return spec
    if spec.shape == "mesh":
        return spec
    fine = min(float(contact_resolution_m), spec.mesh_resolution_m)
    patch = (float(pad_size_m[0]), float(pad_size_m[1]))
    return replace(spec, contact_resolution_m=fine, contact_patch_m=patch)
