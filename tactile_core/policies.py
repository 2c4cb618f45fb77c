"""Scripted policies over the env's observations (no privileged state).

The baseline uses tactile feedback only: close until the contact fraction P of the tactile image
reaches a target, then hold; if P overshoots well past the target, back off slowly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .task.reward import contact_fraction
from .validation import require_range


@dataclass(frozen=True)
class ScriptedGraspPolicy:
    """Close at ``closing_action`` until P >= ``target_contact_fraction``, then hold (0)."""

    target_contact_fraction: float = 0.35
    """Contact fraction at which the jaws stop closing, in (0, 1]."""
    closing_action: float = 0.5
    """Action while closing, in (0, 1]."""
    release_margin: float = 0.25
    """Open slowly when P exceeds the target by this much (over-squeeze), in [0, 1]."""
    threshold: float = 0.3
    """Tactile value counted as contact, in (0, 1]."""

    def __post_init__(self) -> None:
        require_range(
            "target_contact_fraction", self.target_contact_fraction, 0.0, 1.0, low_inclusive=False
        )
        require_range("closing_action", self.closing_action, 0.0, 1.0, low_inclusive=False)
        require_range("release_margin", self.release_margin, 0.0, 1.0)
        require_range("threshold", self.threshold, 0.0, 1.0, low_inclusive=False)

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        p = contact_fraction(obs["tactile"], self.threshold)
        if p < self.target_contact_fraction:
            action = self.closing_action
        elif p > self.target_contact_fraction + self.release_margin:
            action = -0.1
        else:
            action = 0.0
        return np.array([action], dtype=np.float32)


@dataclass(frozen=True)
class ConstantPolicy:
    """Always the same action: +1 closes at full speed, -1 keeps opening."""

    action: float = 1.0

    def __post_init__(self) -> None:
        require_range("action", self.action, -1.0, 1.0)

    def __call__(self, obs: Mapping[str, NDArray]) -> NDArray[np.float32]:
        return np.array([self.action], dtype=np.float32)
