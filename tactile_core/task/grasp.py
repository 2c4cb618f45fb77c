"""The grasp task: phases, outcome judgement and the per-episode bookkeeping.

Phases of an episode (one env step = one control period):
1. reset: the world is (re)loaded with the fingers open above the object, the gripper descends
   ``descent_m`` to the aligned pose around it while the object settles (scripted, inside reset);
2. grasp: ``grasp_steps`` steps with the arm still; the agent drives the fingers;
3. lift: ``lift_steps`` steps along the scenario's path to the goal (no feedback from the object);
4. hold: ``hold_steps`` steps at the goal. The last step judges success.

Outcomes, judged on the backend's report by the same code for every engine:
- broken: a pad force above the object's burst force, or, while both pads touch it, a
  compression 1 - gap / contact width above its limit (:meth:`EpisodeMonitor.compression`),
  or the volume collapsing below ``collapse_volume_fraction`` of rest (a backstop);
- dropped: during lift or hold, the object drifts more than ``drop_distance_m`` from where it sat
  relative to the TCP when the lift began, or neither pad touches it for ``contact_loss_steps``;
- success: the final step is reached without either;
- sim_error: non-finite or exploding state; the episode ends with no reward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tactile_core.base.validation import (
    require_instance,
    require_int_range,
    require_positive,
    require_range,
)
from tactile_core.meshing import TetMesh
from tactile_core.physics.backend import BackendState
from tactile_core.specs import GripperSpec, ObjectSpec
from tactile_core.task.reward import RewardSpec
from tactile_core.task.state_check import state_fault

GRASP_MARGIN_S = 0.15
"""Time (s) the grasp phase lasts beyond closing the whole stroke at full speed."""


@dataclass(frozen=True)
class GraspTaskConfig:
    """Timing and thresholds of the grasp task (steps are env steps of control_dt_s)."""

    grasp_steps: int = 20
    """Steps with the arm still before the lift (~1 s at 20 Hz), >= 1."""
    lift_steps: int = 40
    """Steps from the aligned pose to the goal, >= 1."""
    hold_steps: int = 4
    """Steps held at the goal before success is judged, >= 0."""
    lift_height_m: float = 0.3
    """Goal height above the start (m), > 0."""
    descent_m: float = 0.05
    """Scripted descent inside reset (m), >= 0."""
    descent_steps: int = 6
    """Control steps of the scripted descent and settling inside reset, >= 1."""
    contact_force_n: float = 0.2
    """Pad force (N) above which a pad counts as touching, > 0."""
    drop_distance_m: float = 0.04
    """Object drift relative to the TCP (m) that counts as a drop, > 0."""
    contact_loss_steps: int = 3
    """Consecutive no-contact steps during lift that count as a drop, >= 1."""
    collapse_volume_fraction: float = 0.5
    """Volume fraction of rest below which the object has collapsed (broken), in (0, 1)."""
    blowup_distance_m: float = 1.0
    """A node this far from the TCP means the simulation blew up (m), > 0."""
    reward: RewardSpec = field(default_factory=RewardSpec)

    def __post_init__(self) -> None:
        require_int_range("grasp_steps", self.grasp_steps, 1)
        require_int_range("lift_steps", self.lift_steps, 1)
        require_int_range("hold_steps", self.hold_steps, 0)
        require_positive("lift_height_m", self.lift_height_m)
        require_range("descent_m", self.descent_m, 0.0, 1.0)
        require_int_range("descent_steps", self.descent_steps, 1)
        require_positive("contact_force_n", self.contact_force_n)
        require_positive("drop_distance_m", self.drop_distance_m)
        require_int_range("contact_loss_steps", self.contact_loss_steps, 1)
        require_range(
            "collapse_volume_fraction",
            self.collapse_volume_fraction,
            0.0,
            1.0,
            low_inclusive=False,
            high_inclusive=False,
        )
        require_positive("blowup_distance_m", self.blowup_distance_m)
        require_instance("reward", self.reward, RewardSpec)

    @property
    def max_steps(self) -> int:
        """T: the episode step limit."""
        return self.grasp_steps + self.lift_steps + self.hold_steps

    @classmethod
    def for_gripper(
        cls, gripper: GripperSpec, control_dt_s: float = 0.05, **overrides: Any
    ) -> GraspTaskConfig:
        """The default task with the grasp phase sized for ``gripper`` (see
        :func:`grasp_steps_for`); ``overrides`` replace any field (``grasp_steps`` too)."""
        config = cls(grasp_steps=grasp_steps_for(gripper, control_dt_s))
        return replace(config, **overrides) if overrides else config


def grasp_steps_for(
    gripper: GripperSpec, control_dt_s: float = 0.05, margin_s: float = GRASP_MARGIN_S
) -> int:
    """Grasp-phase steps for ``gripper``: the time each jaw takes to travel its whole stroke
    (``stroke_m / 2``) at ``max_closing_speed_mps``, plus ``margin_s``, in control periods of
    ``control_dt_s``, rounded up. The 2F-85 (85 mm at 0.05 m/s, 0.05 s steps) gets 20, the
    :class:`GraspTaskConfig` default; a slower or wider gripper gets more."""
    require_positive("control_dt_s", control_dt_s)
    require_range("margin_s", margin_s, 0.0, 60.0)
    seconds = gripper.max_finger_travel_m / gripper.max_closing_speed_mps + margin_s
    # Round off float noise first (0.85 s + 0.15 s is 20 steps, not 20.000000000000004).
    return max(1, math.ceil(round(seconds / control_dt_s, 9)))


@dataclass
class Outcome:
    success: bool = False
    dropped: bool = False
    broken: bool = False
    sim_error: bool = False

    @property
    def terminal(self) -> bool:
        return self.success or self.dropped or self.broken or self.sim_error


class EpisodeMonitor:
    """Judges each step of one episode and keeps its peaks."""

    def __init__(self, config: GraspTaskConfig, obj: ObjectSpec, mesh: TetMesh) -> None:
        self.config = config
        self.object = obj
        self.mesh = mesh
        self.rest_volume_m3 = mesh.volume()
        self.peak_pad_force_n = 0.0
        self.peak_compression = 0.0
        self._offset_at_lift: np.ndarray | None = None
        self._no_contact_steps = 0
        self.contact_width_m: float | None = None
        """The object's width where the pads press it (m), set when both first touch it."""

    def touched(self, state: BackendState) -> None:
        """Note the contact width on the first state in which both pads touch the object.

        A box or cylinder is a prism along z: its width at the pads' height is its bounding
        box's x extent, ``rest_width_m``. A mesh may be narrower there than at its widest
        (a figure's body under its head, a sphere's pads off its equator), so its width is
        the pad gap at which both pads first touched it, at most ``rest_width_m`` (the
        engines hold a touching surface a little off the pad, so the gap can read wider)."""
        if self.contact_width_m is not None:
            return
        width = self.object.rest_width_m
        if self.object.shape == "mesh":
            width = min(width, float(state.pad_gap_m))
        self.contact_width_m = width

    def compression(self, state: BackendState) -> float:
        """Squeeze ``1 - pad gap / contact width`` (:meth:`touched`; the rest width before
        both pads have touched): shape alone never counts as squeeze."""
        width = self.object.rest_width_m if self.contact_width_m is None else self.contact_width_m
        return 1.0 - state.pad_gap_m / width

    def judge(self, state: BackendState, step: int, *, checked: bool = False) -> Outcome:
        """Outcome after env step ``step`` (1-based: the first agent step is 1).

        ``checked=True``: the caller has already passed ``state`` through
        :func:`~tactile_core.task.state_check.state_fault` (the env does, before rendering),
        so the check is not run twice."""
        cfg = self.config
        if not checked and state_fault(
            state, len(self.mesh.vertices), len(state.link_poses), cfg.blowup_distance_m
        ):
            return Outcome(sim_error=True)
        forces = state.pad_forces_n
        touching = forces > cfg.contact_force_n
        if touching.all():
            self.touched(state)
        compression = self.compression(state) if touching.all() else 0.0
        self.peak_pad_force_n = max(self.peak_pad_force_n, float(forces.max()))
        self.peak_compression = max(self.peak_compression, compression)
        material = self.object.material
        volume = self.mesh.volume(state.object_vertices)
        if (
            forces.max() > material.burst_force_n
            or compression > material.compression_limit
            or volume < cfg.collapse_volume_fraction * self.rest_volume_m3
        ):
            return Outcome(broken=True)
        offset = state.object_com - state.tcp_pose[:3, 3]
        if step <= cfg.grasp_steps:
            # The last grasp-phase state is the reference the lift must preserve.
            self._offset_at_lift = offset
        else:
            assert self._offset_at_lift is not None
            self._no_contact_steps = 0 if touching.any() else self._no_contact_steps + 1
            drift = float(np.linalg.norm(offset - self._offset_at_lift))
            if drift > cfg.drop_distance_m or self._no_contact_steps >= cfg.contact_loss_steps:
                return Outcome(dropped=True)
        if step >= cfg.max_steps:
            return Outcome(success=True)
        return Outcome()
