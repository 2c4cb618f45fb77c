"""Scripted policies over the env's observations (no privileged state).

The baseline closes on tactile feedback: until the contact fraction P of the tactile image reaches
a target; then it squeezes by an amount that grows with the object's width (read from the jaw
travel in ``proprio``), and holds. What counts as a touched pixel depends on the gel model of the
``tactile`` image (:data:`TOUCH_PRESETS`): the default indentation image reads touch at contact,
the paper's proximity image reads 0.67 at touch and up to 0.3 before it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .sensors.gel_depth import GelDepthSpec
from .specs import RobotSpec
from .task.reward import contact_fraction
from .validation import require_choice, require_range


@dataclass(frozen=True)
class TouchPreset:
    """The baseline's settings for one ``GelDepthSpec.gel_model`` of the ``tactile`` image."""

    threshold: float
    """Pixel value at or above which a pixel counts as touched."""
    reference_width_per_stroke: float
    """The squeeze's reference width as a fraction of the stroke."""
    ease_in: bool
    """Whether the last step of the squeeze slows to end on target."""


TOUCH_PRESETS: dict[str, TouchPreset] = {
    # 2% of full scale: a flat face pressed with ~0.2 N at the default 10 N full scale. Touch is
    # read at contact, not ~1 mm before it as on the proximity image, so the reference width
    # is 4 mm wider on the 2F-85 (the same squeeze from contact), and the last step eases in
    # (one full step adds 5-7 N on the stiff box).
    "indentation": TouchPreset(0.02, 0.044 / 0.085, True),
    # The paper's 0.3, reached by a surface within 2.1 mm of the pad: just before the engine's
    # ~1 mm contact standoff. The baseline of every result made before #15.
    "proximity": TouchPreset(0.3, 0.04 / 0.085, False),
}
"""The baseline per gel model (:meth:`ScriptedGraspPolicy.for_robot`)."""


class ScriptedGraspPolicy:
    """Close until the tactile contact fraction P reaches a target, squeeze a little, hold.

    Contact alone says little about force (a flat face covers the pad at first touch), and a
    heavier object needs a firmer grip. So when P first reaches ``target_contact_fraction`` the
    policy reads the jaw travel from ``proprio`` (hence the object's width, since the stroke is
    known), keeps closing for ``squeeze_gain * (width - reference_width_m)`` more travel per jaw
    (bigger objects are the heavy ones in the catalogue), then holds (action 0).

    With ``ease_in``, the step that would pass the target closes only the travel left (read
    from the travel of a full step), so the squeeze ends on target rather than up to one
    control step's travel beyond it.

    It keeps that little state per episode: call :meth:`reset` at every episode start (the
    library's evaluation loop does); an observation with fully open jaws also resets it.
    """

    def __init__(
        self,
        target_contact_fraction: float = 0.3,
        closing_action: float = 0.4,
        squeeze_gain: float = 0.125,
        reference_width_m: float = 0.044,
        stroke_m: float = 0.085,
        threshold: float = 0.02,
        ease_in: bool = True,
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
        self.ease_in = bool(ease_in)
        self._target_travel_m: float | None = None
        self._previous_travel_m: float | None = None
        self._full_step_m = 0.0

    @classmethod
    def for_robot(
        cls, robot: RobotSpec, gel_model: str = "indentation", **overrides: float | bool
    ) -> ScriptedGraspPolicy:
        """The baseline scaled to ``robot``'s gripper: its stroke, and a reference width of
        the same fraction of the stroke as the 2F-85's (44 of 85 mm on the indentation image,
        40 on the proximity one). Actions are fractions
        of the gripper's own top speed, so the default closing action covers the same share
        of the stroke per second on every gripper, and the grasp phase of
        :meth:`GraspTaskConfig.for_gripper` leaves it the same share of the phase. For the
        2F-85 and the default ``gel_model`` this is exactly the default policy. ``gel_model``
        (a key of :data:`TOUCH_PRESETS`) is that of the observed ``tactile`` image and picks
        the touch threshold, reference width and easing; ``overrides`` replace any
        argument."""
        preset = TOUCH_PRESETS[require_choice("gel_model", gel_model, tuple(TOUCH_PRESETS))]
        stroke = robot.gripper.stroke_m
        kwargs: dict[str, Any] = {
            "stroke_m": stroke,
            "reference_width_m": round(preset.reference_width_per_stroke * stroke, 6),
            "threshold": preset.threshold,
            "ease_in": preset.ease_in,
        }
        kwargs.update(overrides)
        return cls(**kwargs)

    @classmethod
    def for_env(cls, env: Any, **overrides: float | bool) -> ScriptedGraspPolicy:
        """:meth:`for_robot` for a :class:`~tactile_core.env.TactileGraspEnv` (or a wrapper of
        one): its robot, and the gel model of its ``tactile`` observation (the default
        indentation if that key is not a gel-depth image)."""
        unwrapped = getattr(env, "unwrapped", env)
        robot = getattr(unwrapped, "robot", None)
        if not isinstance(robot, RobotSpec):
            raise ValueError(
                f"policy 'scripted' needs an env with a robot (TactileGraspEnv); "
                f"{type(unwrapped).__name__} has none"
            )
        model = "indentation"
        for spec in getattr(unwrapped, "sensor_specs", ()):
            if isinstance(spec, GelDepthSpec) and spec.key == "tactile":
                model = spec.gel_model
        return cls.for_robot(robot, model, **overrides)

    def reset(self) -> None:
        self._target_travel_m = None
        self._previous_travel_m = None
        self._full_step_m = 0.0

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        travel = float(obs["proprio"][-1])
        if travel < 1e-4:
            self.reset()  # jaws fully open: a new episode
        if self._target_travel_m is None:
            if contact_fraction(obs["tactile"], self.threshold) < self.target_contact_fraction:
                self._previous_travel_m = travel
                return np.array([self.closing_action], dtype=np.float32)
            width = self.stroke_m - 2.0 * travel
            squeeze = max(0.0, self.squeeze_gain * (width - self.reference_width_m))
            self._target_travel_m = travel + squeeze
        if travel < self._target_travel_m:
            return np.array([self._closing(travel, self._target_travel_m)], dtype=np.float32)
        return np.array([0.0], dtype=np.float32)

    def _closing(self, travel: float, target: float) -> float:
        """The closing action: ``closing_action``, eased on the last step of the squeeze so
        that it ends on target (one step at the full action closes a stiff box by several
        newtons), from the travel of the last full step."""
        if self._previous_travel_m is not None:
            self._full_step_m = max(self._full_step_m, travel - self._previous_travel_m)
        remaining = target - travel
        if not self.ease_in or self._full_step_m <= 0.0 or remaining >= self._full_step_m:
            self._previous_travel_m = travel
            return self.closing_action
        self._previous_travel_m = None  # a slower step: not a sample of the full one
        return self.closing_action * remaining / self._full_step_m


@dataclass(frozen=True)
class ConstantPolicy:
    """Always the same action: +1 closes at full speed, -1 keeps opening."""

    action: float = 1.0

    def __post_init__(self) -> None:
        require_range("action", self.action, -1.0, 1.0)

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        return np.array([self.action], dtype=np.float32)
