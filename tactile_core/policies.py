"""Scripted policies over the env's observations (no privileged state).

The baseline closes on tactile feedback: until the contact fraction P of the tactile image reaches
a target; then it squeezes by an amount that grows with the object's width (read from the jaw
travel in ``proprio``), and holds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .specs import RobotSpec
from .task.reward import contact_fraction
from .validation import require_range

REFERENCE_WIDTH_PER_STROKE = 0.04 / 0.085
"""The baseline's reference width as a fraction of the stroke (40 mm for the 85 mm 2F-85)."""


class ScriptedGraspPolicy:
    """Close until the tactile contact fraction P reaches a target, squeeze a little, hold.

    Contact alone says little about force (a flat face covers the pad at first touch), and a
    heavier object needs a firmer grip. So when P first reaches ``target_contact_fraction`` the
    policy reads the jaw travel from ``proprio`` (hence the object's width, since the stroke is
    known), keeps closing for ``squeeze_gain * (width - reference_width_m)`` more travel per jaw
    (bigger objects are the heavy ones in the catalogue), then holds (action 0).

    It keeps that little state per episode: call :meth:`reset` at every episode start (the
    library's evaluation loop does); an observation with fully open jaws also resets it.
    """

    def __init__(
        self,
        target_contact_fraction: float = 0.3,
        closing_action: float = 0.4,
        squeeze_gain: float = 0.125,
        reference_width_m: float = 0.04,
        stroke_m: float = 0.085,
        threshold: float = 0.3,
    ) -> None:
        self.target_contact_fraction = require_range(
            "target_contact_fraction", target_contact_fraction, 0.0, 1.0, low_inclusive=False
        )
        self.closing_action = require_range(
            "closing_action", closing_action, 0.0, 1.0, low_inclusive=False
        )
        self.squeeze_gain = require_range("squeeze_gain", squeeze_gain, 0.0, 1.0)
        self.reference_width_m = require_range("reference_width_m", reference_width_m, 0.0, 1.0)
        self.stroke_m = require_range("stroke_m", stroke_m, 0.0, 1.0, low_inclusive=False)
        self.threshold = require_range("threshold", threshold, 0.0, 1.0, low_inclusive=False)
        self._target_travel_m: float | None = None

    @classmethod
    def for_robot(cls, robot: RobotSpec, **overrides: float) -> ScriptedGraspPolicy:
        """The baseline scaled to ``robot``'s gripper: its stroke, and a reference width of
        the same fraction of the stroke as the 2F-85's (40 of 85 mm). Actions are fractions
        of the gripper's own top speed, so the default closing action covers the same share
        of the stroke per second on every gripper, and the grasp phase of
        :meth:`GraspTaskConfig.for_gripper` leaves it the same share of the phase. For the
        2F-85 this is exactly the default policy. ``overrides`` replace any argument."""
        stroke = robot.gripper.stroke_m
        kwargs: dict[str, float] = {
            "stroke_m": stroke,
            "reference_width_m": round(REFERENCE_WIDTH_PER_STROKE * stroke, 6),
        }
        kwargs.update(overrides)
        return cls(**kwargs)

    def reset(self) -> None:
        self._target_travel_m = None

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        travel = float(obs["proprio"][-1])
        if travel < 1e-4:
            self._target_travel_m = None  # jaws fully open: a new episode
        if self._target_travel_m is None:
            if contact_fraction(obs["tactile"], self.threshold) < self.target_contact_fraction:
                return np.array([self.closing_action], dtype=np.float32)
            width = self.stroke_m - 2.0 * travel
            squeeze = max(0.0, self.squeeze_gain * (width - self.reference_width_m))
            self._target_travel_m = travel + squeeze
        if travel < self._target_travel_m:
            return np.array([self.closing_action], dtype=np.float32)
        return np.array([0.0], dtype=np.float32)


@dataclass(frozen=True)
class ConstantPolicy:
    """Always the same action: +1 closes at full speed, -1 keeps opening."""

    action: float = 1.0

    def __post_init__(self) -> None:
        require_range("action", self.action, -1.0, 1.0)

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        return np.array([self.action], dtype=np.float32)
