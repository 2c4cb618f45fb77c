"""The core's check of every backend report before anything is rendered or judged.

A state is *valid* when every field has its documented shape and is finite, pad forces and
the pad gap are non-negative, and no object node lies further than ``blowup_distance_m`` from
the TCP. Anything else is a simulation fault: the env ends the episode with ``sim_error=True``
(see :class:`tactile_core.envs.grasp_env.TactileGraspEnv`).
"""

from __future__ import annotations

import numpy as np

from tactile_core.physics.backend import BackendState


def state_fault(state: object, n_nodes: int, n_links: int, blowup_distance_m: float) -> str | None:
    """Why ``state`` cannot be used (one line), or None when it is valid."""
    if not isinstance(state, BackendState):
        return f"backend state is a {type(state).__name__}, not a BackendState"
    shapes = {
        "tcp_pose": (4, 4),
        "finger_positions_m": (2,),
        "finger_velocities_mps": (2,),
        "pad_forces_n": (2,),
        "pad_poses": (2, 4, 4),
        "link_poses": (n_links, 4, 4),
        "object_vertices": (n_nodes, 3),
        "object_com": (3,),
    }
    for field, shape in shapes.items():
        try:
            value = np.asarray(getattr(state, field), dtype=np.float64)
        except (TypeError, ValueError):
            return f"{field} is not numeric"
        if value.shape != shape:
            return f"{field} has shape {value.shape}, expected {shape}"
        if not np.isfinite(value).all():
            return f"{field} is not finite"
    for field in ("time_s", "pad_gap_m"):
        value = getattr(state, field)
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            return f"{field} is not a number"
        if not np.isfinite(value):
            return f"{field} is not finite"
    if state.pad_gap_m < 0.0:
        return f"pad_gap_m is negative ({state.pad_gap_m:.4g} m)"
    if (np.asarray(state.pad_forces_n) < 0.0).any():
        return f"pad_forces_n is negative ({np.asarray(state.pad_forces_n).tolist()})"
    distance = np.linalg.norm(state.object_vertices - state.tcp_pose[:3, 3], axis=1)
    if distance.max() > blowup_distance_m:
        return (
            f"an object node is {distance.max():.3g} m from the TCP "
            f"(more than blowup_distance_m = {blowup_distance_m} m)"
        )
    return None
