"""Scripted policies over the env's observations (no privileged state).

The baseline uses tactile feedback only: close until the contact fraction P of the tactile image
reaches a target, squeeze a fixed small amount more, then hold.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .task.reward import contact_fraction
from .validation import require_int_range, require_range


class ScriptedGraspPolicy:
    """Close until the tactile contact fraction P reaches a target, squeeze a little, hold.

    Contact alone says little about force (a flat face covers the pad at first touch), so after
    P first reaches ``target_contact_fraction`` the jaws keep closing at ``closing_action`` for
    ``squeeze_steps`` more steps, then hold (action 0) for the rest of the episode. The policy
    keeps that little state per episode: call :meth:`reset` at every episode start (the
    library's evaluation loop does); a step whose proprio shows open jaws also resets it.
    """

    def __init__(
        self,
        target_contact_fraction: float = 0.3,
        closing_action: float = 0.4,
        squeeze_steps: int = 2,
        threshold: float = 0.3,
    ) -> None:
        self.target_contact_fraction = require_range(
            "target_contact_fraction", target_contact_fraction, 0.0, 1.0, low_inclusive=False
        )
        self.closing_action = require_range(
            "closing_action", closing_action, 0.0, 1.0, low_inclusive=False
        )
        self.squeeze_steps = require_int_range("squeeze_steps", squeeze_steps, 0)
        self.threshold = require_range("threshold", threshold, 0.0, 1.0, low_inclusive=False)
        self._squeezed: int | None = None

    def reset(self) -> None:
        self._squeezed = None

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        proprio = obs.get("proprio")
        if proprio is not None and float(proprio[-1]) < 1e-4:
            self._squeezed = None  # jaws fully open: a new episode
        if self._squeezed is None:
            if contact_fraction(obs["tactile"], self.threshold) < self.target_contact_fraction:
                return np.array([self.closing_action], dtype=np.float32)
            self._squeezed = 0
        if self._squeezed < self.squeeze_steps:
            self._squeezed += 1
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
