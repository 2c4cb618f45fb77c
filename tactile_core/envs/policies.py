"""Scripted policies over the env's observations (no privileged state).

The baseline on the default indentation image reads force. The image carries each pad's force
(:mod:`tactile_core.sensors.indentation`: the pixels of a pad sum to its force, a flat 10 N
press over the whole pad reads 1 everywhere), so a pad's mean pixel times the image's full
scale is its force whatever the shape of the contact patch. The baseline closes until both
pads touch, then squeezes until that force reaches a hold force that grows with the object's
weight, estimated from the width at which both pads first touched (read from the jaw travel in
``proprio``), never squeezing the object by more than a set share of that width; then it holds,
closing again if the force sags during the lift.

On the paper's proximity image (``gel_model="proximity"``) there is no force to read, and the
baseline is the paper's: close until the contact fraction P of the tactile image reaches a
target; then squeeze by an amount that grows with the object's width, and hold. Each gel model's
settings are in :data:`TOUCH_PRESETS`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tactile_core.base.validation import require_choice, require_range
from tactile_core.sensors.gel_depth import GelDepthSpec
from tactile_core.specs import RobotSpec
from tactile_core.task.reward import contact_fraction


@dataclass(frozen=True)
class TouchPreset:
    """The baseline's settings for one ``GelDepthSpec.gel_model`` of the ``tactile`` image."""

    threshold: float
    """Pixel value at or above which a pixel counts as touched."""
    reference_width_per_stroke: float
    """The squeeze's reference width as a fraction of the stroke."""
    ease_in: bool
    """Whether the last step of the squeeze slows to end on target."""
    hold_force_n: float | None = None
    """Per-pad force (N) read from the image at which an object of the reference width counts
    as held; None: the image carries no force, and the baseline squeezes by jaw travel."""


HOLD_FORCE_N = 5.0
"""The baseline's hold force at the reference width (N per pad, read from the image)."""
HOLD_REFERENCE_WIDTH_M = 0.055
"""The width at which the hold force is :data:`HOLD_FORCE_N` on a 2F-85 (m)."""

TOUCH_PRESETS: dict[str, TouchPreset] = {
    # Force from the image: a pad's pixels sum to its force. The reference width is the
    # catalogue box's (55 mm of the 2F-85's 85 mm stroke).
    "indentation": TouchPreset(0.02, HOLD_REFERENCE_WIDTH_M / 0.085, True, HOLD_FORCE_N),
    # The paper's 0.3, reached by a surface within 2.1 mm of the pad: just before the engine's
    # ~1 mm contact standoff. The baseline of every result made before #15.
    "proximity": TouchPreset(0.3, 0.04 / 0.085, False),
}
"""The baseline per gel model (:meth:`ScriptedGraspPolicy.for_robot`)."""


SLOPE_LEVELS: NDArray[np.float64] = np.linspace(0.3, 0.95, 14)
"""Pixel levels over which :func:`pad_force_from_image` fits how the touched area shrinks."""
MIN_SLOPE_PIXELS = 0.5
"""The least fitted shrink (pixels per unit level) :func:`pad_force_from_image` extrapolates
from: below it the areas over :data:`SLOPE_LEVELS` differ by under a third of a pixel, no
shrink at all (a flat face pressed past full scale fits a slope of ~1e-13 from rounding)."""


def pad_force_from_image(pad: NDArray, full_scale_force_n: float = 10.0) -> float:
    """One pad's force (N) read from its indentation image (float values in [0, 1]).

    The gel's indentation carries the pad force exactly (its pixels sum to the force, 1 being
    a flat ``full_scale_force_n`` press over the whole pad), so the mean pixel times the full
    scale is the force whatever the contact patch's shape, as long as no pixel clips at 1.
    Where pixels clip, the clipped part's excess is added as it is under a locally parabolic
    surface (exact for any ellipsoidal cap on the Winkler gel): there the area indented more
    than t shrinks linearly in t, so with ``n_1`` clipped pixels and the area's slope b
    (pixels per unit level, fitted over the levels :data:`SLOPE_LEVELS`) the clipped part
    carries ``n_1**2 / (2 b)`` pixel units more. Measured on rendered caps of 15-60 mm radius
    up to 8 N, the reading is within 11% of the force (the plain mean reads as little as a
    third); a patch cut off by the pad's edges reads high (up to 1.6x at 20 N), never low. A
    clipped patch whose area does not shrink with depth (a flat face pressed past full
    scale) reads ``inf``: beyond what the image can say.
    """
    image = np.asarray(pad, dtype=np.float64)
    clipped = np.count_nonzero(image >= 1.0 - 1e-6)
    total = float(image.sum())
    if clipped:
        areas = [np.count_nonzero(image >= level) for level in SLOPE_LEVELS]
        slope = -float(np.polyfit(SLOPE_LEVELS, areas, 1)[0])
        if slope < MIN_SLOPE_PIXELS:
            return float("inf")
        total += clipped * clipped / (2.0 * slope)
    return total / max(1, image.size) * full_scale_force_n


def pad_images(tactile: NDArray) -> list[NDArray[np.float64]]:
    """The pads of a ``tactile`` image of pads side by side, each S x S/2 (shape (1, S, S x
    pads) or (S, S x pads)), as float images in [0, 1]; uint8 images are read as value / 255."""
    image = np.asarray(tactile)
    values = image.astype(np.float64) / 255.0 if image.dtype == np.uint8 else image
    rows = np.asarray(values, dtype=np.float64).reshape(-1, values.shape[-1])
    pads = max(1, rows.shape[1] // max(1, rows.shape[0] // 2))
    return list(np.array_split(rows, pads, axis=1))


def pad_forces_from_image(tactile: NDArray, full_scale_force_n: float = 10.0) -> NDArray:
    """Each pad's force (N, :func:`pad_force_from_image`) from a ``tactile`` image of pads
    side by side (:func:`pad_images`)."""
    return np.array([pad_force_from_image(p, full_scale_force_n) for p in pad_images(tactile)])


def pad_clipped_fractions(tactile: NDArray) -> NDArray:
    """Each pad's share of pixels clipped at 1 (the image's full scale) in a ``tactile``
    image of pads side by side (:func:`pad_images`): how much of the pad the image no longer
    resolves."""
    return np.array(
        [np.count_nonzero(p >= 1.0 - 1e-6) / max(1, p.size) for p in pad_images(tactile)]
    )


class ScriptedGraspPolicy:
    """The scripted baseline: close until the touch says the object is held, then hold.

    With ``hold_force_n`` set (the default, for the indentation image), it reads each pad's
    force from the image (:func:`pad_forces_from_image`). It closes at ``closing_action``
    until both pads read at least ``touch_force_n``; the jaw travel then gives the object's
    width w (the stroke is known), and the hold force is
    ``hold_force_n * (w / reference_width_m) ** weight_exponent``, clipped to
    ``[min_hold_force_n, max_hold_force_n]``: a wider object is taken to be a heavier one
    (the observation carries no mass). It keeps closing, each step slowed in proportion to
    the force still missing (from the force gained per travel on the step before), until the
    weaker pad reads the hold force. If the image is saturated then (the reading is ``inf``,
    or on both pads at least ``saturation_fraction`` of the pixels clip at full scale, where
    the reading extrapolates more than it measures), an object wider than
    ``reference_width_m`` is squeezed on by ``squeeze_gain * (w - reference_width_m)`` of
    travel per jaw: the force a heavy one needs is past what the image shows. Where the image
    still resolves the force it is trusted, and nothing more is squeezed. It never squeezes the
    object by more than ``max_squeeze`` of w (a soft object is held by squeezing, not by
    force), and then holds (action 0). When the
    force sags below ``regrip_fraction`` of the hold force later (the lift) it closes again,
    within the same squeeze limit.

    With ``hold_force_n=None`` (the paper's proximity image, which carries no force) it is the
    paper's baseline: close until the contact fraction P reaches
    ``target_contact_fraction``; then close ``squeeze_gain * (width - reference_width_m)``
    more travel per jaw (bigger objects are the heavy ones in the catalogue), then hold. With
    ``ease_in``, the step that would pass the target closes only the travel left.

    It keeps that little state per episode: call :meth:`reset` at every episode start (the
    library's evaluation loop does); an observation with fully open jaws also resets it.
    """

    def __init__(
        self,
        target_contact_fraction: float = 0.3,
        closing_action: float = 0.4,
        squeeze_gain: float = 0.125,
        reference_width_m: float = HOLD_REFERENCE_WIDTH_M,
        stroke_m: float = 0.085,
        threshold: float = 0.02,
        ease_in: bool = True,
        hold_force_n: float | None = HOLD_FORCE_N,
        touch_force_n: float = 0.2,
        weight_exponent: float = 3.0,
        min_hold_force_n: float = 2.0,
        max_hold_force_n: float = 15.0,
        max_squeeze: float = 0.2,
        regrip_fraction: float = 0.7,
        full_scale_force_n: float = 10.0,
        saturation_fraction: float = 0.4,
        squeezed_regrip_fraction: float = 0.85,
        first_squeeze_fraction: float = 0.25,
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
        self.hold_force_n = (
            None
            if hold_force_n is None
            else require_range("hold_force_n", hold_force_n, 0.0, 1e3, low_inclusive=False)
        )
        self.touch_force_n = require_range(
            "touch_force_n", touch_force_n, 0.0, 1e3, low_inclusive=False
        )
        self.weight_exponent = require_range("weight_exponent", weight_exponent, 0.0, 10.0)
        self.min_hold_force_n = require_range(
            "min_hold_force_n", min_hold_force_n, 0.0, 1e3, low_inclusive=False
        )
        self.max_hold_force_n = require_range(
            "max_hold_force_n (at least min_hold_force_n)",
            max_hold_force_n,
            self.min_hold_force_n,
            1e3,
        )
        self.max_squeeze = require_range(
            "max_squeeze", max_squeeze, 0.0, 1.0, low_inclusive=False, high_inclusive=False
        )
        self.regrip_fraction = require_range("regrip_fraction", regrip_fraction, 0.0, 1.0)
        self.full_scale_force_n = require_range(
            "full_scale_force_n", full_scale_force_n, 0.0, 1e4, low_inclusive=False
        )
        self.saturation_fraction = require_range(
            "saturation_fraction", saturation_fraction, 0.0, 1.0, low_inclusive=False
        )
        self.squeezed_regrip_fraction = require_range(
            "squeezed_regrip_fraction", squeezed_regrip_fraction, 0.0, 1.0
        )
        self.first_squeeze_fraction = require_range(
            "first_squeeze_fraction", first_squeeze_fraction, 0.0, 1.0, low_inclusive=False
        )
        self.reset()

    @classmethod
    def for_robot(
        cls, robot: RobotSpec, gel_model: str = "indentation", **overrides: float | bool | None
    ) -> ScriptedGraspPolicy:
        """The baseline scaled to ``robot``'s gripper: its stroke, and a reference width of
        the same fraction of the stroke as the 2F-85's (55 of 85 mm on the indentation image,
        40 on the proximity one). Actions are fractions of the gripper's own top speed, so
        the default closing action covers the same share of the stroke per second on every
        gripper, and the grasp phase of :meth:`GraspTaskConfig.for_gripper` leaves it the
        same share of the phase. For the 2F-85 and the default ``gel_model`` this is exactly
        the default policy. ``gel_model`` (a key of :data:`TOUCH_PRESETS`) is that of the
        observed ``tactile`` image and picks the touch threshold, reference width, easing
        and whether force is read; ``overrides`` replace any argument."""
        preset = TOUCH_PRESETS[require_choice("gel_model", gel_model, tuple(TOUCH_PRESETS))]
        stroke = robot.gripper.stroke_m
        kwargs: dict[str, Any] = {
            "stroke_m": stroke,
            "reference_width_m": round(preset.reference_width_per_stroke * stroke, 6),
            "threshold": preset.threshold,
            "ease_in": preset.ease_in,
            "hold_force_n": preset.hold_force_n,
        }
        kwargs.update(overrides)
        return cls(**kwargs)

    @classmethod
    def for_env(cls, env: Any, **overrides: float | bool | None) -> ScriptedGraspPolicy:
        """:meth:`for_robot` for a :class:`~tactile_core.envs.grasp_env.TactileGraspEnv` (or a
        wrapper of one): its robot, and the gel model (and, for the indentation image, the
        full-scale force) of its ``tactile`` observation (the default indentation if that key is
        not a gel-depth image)."""
        unwrapped = getattr(env, "unwrapped", env)
        robot = getattr(unwrapped, "robot", None)
        if not isinstance(robot, RobotSpec):
            raise ValueError(
                f"policy 'scripted' needs an env with a robot (TactileGraspEnv); "
                f"{type(unwrapped).__name__} has none"
            )
        model = "indentation"
        kwargs: dict[str, Any] = {}
        for spec in getattr(unwrapped, "sensor_specs", ()):
            if isinstance(spec, GelDepthSpec) and spec.key == "tactile":
                model = spec.gel_model
                if model == "indentation":
                    kwargs["full_scale_force_n"] = spec.full_scale_force_n
        kwargs.update(overrides)
        return cls.for_robot(robot, model, **kwargs)

    def reset(self) -> None:
        self._target_travel_m: float | None = None
        self._previous_travel_m: float | None = None
        self._full_step_m = 0.0
        # Force mode: the travel and width at first touch, the hold force, the last step.
        self._touch_travel_m: float | None = None
        self._width_m = 0.0
        self._hold_target_n = 0.0
        self._held = False
        # After a squeeze past the image's range: the force it reached (N), else None.
        self._squeezed_force_n: float | None = None
        self._squeezed = False  # whether the hold's travel target came from that squeeze
        self._last: tuple[float, float, float] | None = None  # travel, force, action
        self._per_action_m = 0.0  # jaw travel per step per unit of action, as measured
        self._stiffness_npm = 0.0  # force gained per travel on the last squeezing step

    def hold_force_for(self, width_m: float) -> float:
        """The hold force (N per pad) for an object touched at ``width_m``."""
        assert self.hold_force_n is not None
        scale = max(width_m, 0.0) / self.reference_width_m if self.reference_width_m else 1.0
        force = self.hold_force_n * scale**self.weight_exponent
        return float(np.clip(force, self.min_hold_force_n, self.max_hold_force_n))

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        travel = float(obs["proprio"][-1])
        if travel < 1e-4:
            self.reset()  # jaws fully open: a new episode
        if self.hold_force_n is not None:
            return np.array([self._force_action(obs, travel)], dtype=np.float32)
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

    def _force_action(self, obs: Mapping[str, NDArray], travel: float) -> float:
        """One step of the force-reading baseline (see the class docstring)."""
        force = float(pad_forces_from_image(obs["tactile"], self.full_scale_force_n).min())
        last = self._last
        if last is not None and travel - last[0] > 1e-6 and last[2] > 0.0:
            self._per_action_m = (travel - last[0]) / last[2]
            if math.isfinite(force) and force > last[1] >= self.touch_force_n:
                self._stiffness_npm = (force - last[1]) / (travel - last[0])
        if self._touch_travel_m is None:
            if force < self.touch_force_n:
                self._last = (travel, force, self.closing_action)
                return self.closing_action
            self._touch_travel_m = travel
            self._width_m = self.stroke_m - 2.0 * travel
            self._hold_target_n = self.hold_force_for(self._width_m)
        limit_m = self._touch_travel_m + self.max_squeeze * self._width_m / 2.0
        target = self._hold_target_n
        if self._target_travel_m is None and force >= target:
            # Held by force. Where the image is saturated its reading is a lower bound, so a
            # heavier (wider) object gets the force beyond the image's range by squeezing on
            # along the jaw travel; where it still resolves the force, the reading holds.
            squeeze = 0.0
            if self.is_saturated(obs["tactile"], force):
                squeeze = self.squeeze_gain * max(0.0, self._width_m - self.reference_width_m)
            self._squeezed = squeeze > 0.0
            self._target_travel_m = min(travel + squeeze, limit_m)
        action = 0.0
        if self._target_travel_m is None:
            action = self._eased(travel, limit_m, target - force)
        elif travel < self._target_travel_m - 1e-7:
            action = self._eased(travel, self._target_travel_m, None)
        else:
            if self._squeezed and self._squeezed_force_n is None:
                # The squeeze went past what the image resolves because the object needs
                # more than the hold force: that reading (where it reads inf, its plain
                # mean, a lower bound), not the hold force, is what the lift must keep (a
                # heavy soft object narrows as it hangs from the pads).
                if not math.isfinite(force):
                    force_floor = min(float(p.mean()) for p in pad_images(obs["tactile"]))
                    force = force_floor * self.full_scale_force_n
                self._squeezed_force_n = max(force, target)
            keep = target if self._squeezed_force_n is None else self._squeezed_force_n
            fraction = (
                self.regrip_fraction
                if self._squeezed_force_n is None
                else (self.squeezed_regrip_fraction)
            )
            if force < fraction * keep:
                action = self._eased(travel, limit_m, keep - force)  # sagged: close again
        self._last = (travel, force, action)
        return action

    def is_saturated(self, tactile: NDArray, force_n: float) -> bool:
        """Whether the image no longer resolves the weaker pad's force ``force_n``: it reads
        ``inf``, or on every pad at least ``saturation_fraction`` of the pixels clip."""
        if not math.isfinite(force_n):
            return True
        return bool(pad_clipped_fractions(tactile).min() >= self.saturation_fraction)

    def _eased(self, travel: float, stop_m: float, missing_n: float | None) -> float:
        """A closing action that ends on ``stop_m`` of travel and, with ``missing_n``, on the
        force still missing at the stiffness felt last (from the travel per action measured);
        at least a twentieth of ``closing_action`` while there is room."""
        if travel >= stop_m:
            return 0.0
        action = self.closing_action
        if self.ease_in and self._per_action_m > 0.0:
            action = min(action, (stop_m - travel) / self._per_action_m)
            if missing_n is not None and self._stiffness_npm > 0.0:
                wanted = missing_n / self._stiffness_npm / self._per_action_m
                action = min(action, max(0.05 * self.closing_action, wanted))
        if self.ease_in and missing_n is not None and self._stiffness_npm <= 0.0:
            # The object's stiffness is not felt yet (the first step past touch): one full
            # step into a stiff object under small pads can take it most of the way to its
            # burst force, so this step closes only a share, and measures the stiffness.
            action = min(action, self.first_squeeze_fraction * self.closing_action)
        return max(0.0, action)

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


BLIND_CLOSING_ACTION = 0.4
"""The blind baseline's closing action (a fraction of the gripper's top speed)."""
BLIND_TRAVEL_M = 0.0155
"""The blind baseline's fitted jaw travel (m per jaw, 2F-85): the best travel of
``python -m benchmarks.blind_fit`` on the training objects (``basic``, ``trial`` variation,
SAPIEN), copied here from ``benchmarks/results/blind_fit/basic/best.json``; what
``load_policy("blind")`` closes to."""


class BlindGraspPolicy:
    """The blind baseline: proprioception only. It closes at ``closing_action`` until the jaw
    travel in ``proprio`` (its last entry, mean travel per jaw) reaches ``travel_m``, then holds
    (action 0) for the rest of the episode. It never reads touch or vision, so it bounds what
    a fixed squeeze achieves: the travel is fitted by ``python -m benchmarks.blind_fit``.

    The step that would pass ``travel_m`` closes only the travel left (from the travel per
    unit of action measured on the step before), so the hold starts on target within a small
    fraction of a millimetre. Call :meth:`reset` at every episode start (the library's
    evaluation loop does); an observation with fully open jaws also resets it.
    """

    def __init__(self, travel_m: float, closing_action: float = BLIND_CLOSING_ACTION) -> None:
        self.travel_m = require_range("travel_m", travel_m, 0.0, 0.5, low_inclusive=False)
        self.closing_action = require_range(
            "closing_action", closing_action, 0.0, 1.0, low_inclusive=False
        )
        self.reset()

    def reset(self) -> None:
        self._holding = False
        self._last: tuple[float, float] | None = None  # travel, action of the step before
        self._per_action_m = 0.0  # jaw travel per step per unit of action, as measured

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        travel = float(obs["proprio"][-1])
        if travel < 1e-4:
            self.reset()  # jaws fully open: a new episode
        last = self._last
        if last is not None and last[1] > 0.0 and travel - last[0] > 1e-6:
            self._per_action_m = (travel - last[0]) / last[1]
        if self._holding or travel >= self.travel_m:
            self._holding = True  # once there, hold: the object pushing back is not re-closed
            return np.array([0.0], dtype=np.float32)
        action = self.closing_action
        if self._per_action_m > 0.0:
            action = min(action, (self.travel_m - travel) / self._per_action_m)
        self._last = (travel, action)
        return np.array([action], dtype=np.float32)
