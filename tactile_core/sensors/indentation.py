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
    depth = np.asarray(depth_m, dtype=np.float64)
    out = np.zeros_like(depth)
    finite = np.isfinite(depth)
    if not (force_n > 0.0) or not finite.any():
        return out
    heights = depth[finite] - depth[finite].min()
    target = float(force_n) / (stiffness_pa_per_m * pixel_area_m2)  # sum of u (m)
    ordered = np.sort(heights)
    below = np.cumsum(ordered)
    count = np.arange(1, len(ordered) + 1)
    # With c at the m-th smallest height, the m pixels below it carry m * h_m - sum(h_1..m).
    carried = count * ordered - below
    m = max(1, int(np.searchsorted(carried, target, side="left")))
    c = (target + below[m - 1]) / m
    out[finite] = np.maximum(0.0, c - heights)
    return out
