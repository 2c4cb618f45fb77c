"""The paper's reward, exactly: r = r_s + r_f + r_c.

- r_s = 1 when the episode ends in success;
- r_f = -0.3 when the object breaks, -0.7 when it falls;
- r_c = P / T on every non-terminal step, P the fraction of tactile pixels >= 0.3 (normalised)
  and T the episode step limit. The best return is therefore just under 2.

P is read from the env's own gel-depth pads, whatever is observed (their model is the env's
``gel_model``).
The paper means "at least 30% of the maximum tactile value": on the default indentation image
the maximum, 1, is a full-pad press at ``full_scale_force_n`` (10 N), so 0.3 keeps that meaning
(a flat face counts from 3 N, a round one where its pressure passes 30% of the full-scale
pressure); on the proximity image a pixel reaches 0.3 when a surface is within 2.1 mm of the pad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactile_core.base.validation import require_finite, require_range


@dataclass(frozen=True)
class RewardSpec:
    success_reward: float = 1.0
    broken_penalty: float = -0.3
    dropped_penalty: float = -0.7
    tactile_threshold: float = 0.3
    """Normalised tactile value at or above which a pixel counts as in contact, in (0, 1]."""

    def __post_init__(self) -> None:
        for name in ("success_reward", "broken_penalty", "dropped_penalty"):
            object.__setattr__(self, name, require_finite(name, getattr(self, name)))
        require_range("tactile_threshold", self.tactile_threshold, 0.0, 1.0, low_inclusive=False)


def contact_fraction(tactile: NDArray, threshold: float = 0.3) -> float:
    """P: the fraction of tactile pixels >= ``threshold``.

    uint8 images are read as value / 255, with half a quantisation step of tolerance so that a
    float image and its rounded uint8 copy give the same P.
    """
    image = np.asarray(tactile)
    if image.dtype == np.uint8:
        return float(np.count_nonzero(image >= threshold * 255.0 - 0.5) / image.size)
    return float(np.count_nonzero(image >= threshold) / image.size)


def step_reward(
    spec: RewardSpec,
    *,
    success: bool,
    broken: bool,
    dropped: bool,
    terminated: bool,
    contact_frac: float,
    max_steps: int,
) -> float:
    """Reward of one step given its outcome flags (at most one of the three is set)."""
    reward = 0.0
    if success:
        reward += spec.success_reward
    if broken:
        reward += spec.broken_penalty
    elif dropped:
        reward += spec.dropped_penalty
    if not terminated:
        reward += contact_frac / max_steps
    return reward
