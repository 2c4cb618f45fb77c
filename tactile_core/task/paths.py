"""TCP paths of the lift phase: a straight vertical lift, or a zig-zag through way points.

A path is sampled once per episode into one TCP position per control step, so the arm moves
"with no feedback from the object", exactly as in the paper.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def smoothstep(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quintic ease in [0, 1] with zero velocity and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def polyline_path(points: NDArray[np.float64], steps: int) -> NDArray[np.float64]:
    """``steps`` positions along the polyline ``points`` (K, 3), spaced by arc length under a
    smoothstep time profile; the last position is the last point."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0.0:
        return np.repeat(points[-1:], steps, axis=0)
    s = smoothstep(np.arange(1, steps + 1) / steps) * cum[-1]
    return np.stack([np.interp(s, cum, points[:, i]) for i in range(3)], axis=-1)


def straight_lift(start: NDArray[np.float64], height_m: float, steps: int) -> NDArray[np.float64]:
    """A vertical lift of ``height_m`` from ``start``."""
    goal = np.asarray(start, dtype=float) + [0.0, 0.0, height_m]
    return polyline_path(np.stack([start, goal]), steps)


def zigzag_lift(
    start: NDArray[np.float64],
    height_m: float,
    steps: int,
    rng: np.random.Generator,
    num_waypoints: int = 3,
    lateral_range_m: float = 0.08,
    goal_lateral_range_m: float = 0.05,
) -> NDArray[np.float64]:
    """A lift through ``num_waypoints`` random way points to a random goal ``height_m`` up.

    Way points rise evenly; their x, y are uniform within ``lateral_range_m`` of the start, and
    the goal's within ``goal_lateral_range_m``.
    """
    start = np.asarray(start, dtype=float)
    points = [start]
    for k in range(1, num_waypoints + 1):
        xy = rng.uniform(-lateral_range_m, lateral_range_m, size=2)
        points.append(start + [xy[0], xy[1], height_m * k / (num_waypoints + 1)])
    gxy = rng.uniform(-goal_lateral_range_m, goal_lateral_range_m, size=2)
    points.append(start + [gxy[0], gxy[1], height_m])
    return polyline_path(np.stack(points), steps)
