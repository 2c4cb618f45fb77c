"""A force-consistent gel: how far an object indents a thin elastic layer on the pad.

The engines never let an object into a pad: a touching surface is held at a small, slightly
varying distance (PyBullet's collision margin, SAPIEN's contact radius, ~1 mm), and a flat
face reads the same at 0.5 N and at 10 N. What a gel sensor images is indentation, which
grows with force. Here the gel is a Winkler layer (a bed of independent springs, the thin
bonded-layer limit): a pixel of area A indented by u pushes back ``k u A`` with
``k = E / h`` (``E`` the gel's Young's modulus, ``h`` its thickness). The object is taken as
rigid against the gel (the engine has already deformed it), with its surface at height
``s`` above the gel's zero; pressed in by ``c`` it indents ``u = max(0, c - s)`` and ``c`` is
the one value at which the gel carries the engine's pad force F::

    k A sum_i max(0, c - s_i) = F

(the left side grows piecewise linearly in c, so c is found exactly from the sorted heights).
Only the heights relative to one another matter (c takes up any common offset), so the
engine's standoff, whatever it is and however it varies from step to step, drops out: no
engine constant enters the sensor. Consequences that a proximity image lacks: a flat face
reads a uniform ``F / (k A_pad)``, rising in proportion to the force; a round one reads a
patch that starts at zero width and grows with force (for a rigid cylinder of radius R along
the pad, half-width ``sqrt(2 R c)`` with ``c`` proportional to ``F^(2/3)``), widened further
by the object's own flattening in the engine; no force, no image.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray


def indentation_m(
    depth_m: NDArray[np.float64], force_n: float, stiffness_pa_per_m: float, pixel_area_m2: float
) -> NDArray[np.float64]:
    """Indentation (m, >= 0) of each pixel of a Winkler gel pressed by ``force_n`` (N).

    ``depth_m``: the nearest object surface over each pixel (m, ``+inf`` where none), as the
    proximity renderer gives it (heights are measured from the smallest, which keeps the
    numbers small; the result does not depend on it). The indentation field carries the
    force exactly: ``stiffness * pixel_area * u.sum() == force_n``. Zero everywhere for
    ``force_n <= 0`` (or NaN) or when no surface is over the pad.
    """
    depth = np.ascontiguousarray(depth_m, dtype=np.float64)
    flat = depth.reshape(-1)
    finite = flat[np.isfinite(flat)]
    if not (force_n > 0.0) or not len(finite):
        return np.zeros_like(depth)
    low = finite.min()
    ordered = np.sort(finite - low)  # the heights, sorted (numpy's sort is the fast one)
    target = float(force_n) / (stiffness_pa_per_m * pixel_area_m2)  # sum of u (m)
    return _press(flat, ordered, low, target).reshape(depth.shape)


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _press(depth, ordered, low, target):
    """The indentation of every pixel of ``depth`` (flat), given the sorted heights above
    ``low`` of its finite pixels and the sum of ``u`` (m) they must carry.

    With ``c`` at the m-th smallest height, the m pixels below it carry
    ``m * h_m - sum(h_1..m)``; ``m`` is the first at which that reaches the target (numpy's
    ``searchsorted``, side "left", at least 1) and ``c = (target + sum(h_1..m)) / m``. The
    same float64 operations as the numpy formulation this replaced, in the same order
    (``tests/test_gel_indentation.py`` keeps it and compares bit for bit); compiled because
    numpy's per-call cost dominated at a pad's 2,000 pixels."""
    count = ordered.shape[0]
    below = np.empty(count)  # running sums of the heights
    carried = np.empty(count)
    total = 0.0
    for j in range(count):
        total += ordered[j]
        below[j] = total
        carried[j] = float(j + 1) * ordered[j] - total
    # numpy's binary search (its order sorts NaN last).
    lo, hi = 0, count
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        if carried[mid] < target or (target != target and carried[mid] == carried[mid]):
            lo = mid + 1
        else:
            hi = mid
    m = max(1, lo)
    c = (target + below[m - 1]) / m
    out = np.zeros(depth.shape[0])
    for i in range(depth.shape[0]):
        if np.isfinite(depth[i]):
            v = c - (depth[i] - low)
            out[i] = v if (v > 0.0 or v != v) else 0.0  # np.maximum(0.0, v), NaN kept
    return out
