"""Small image environments with the TactileGrasp observation layout, for agent tests.

``TactileSignEnv`` (registered as ``FakeTactileSign-v0`` on import): every step the tactile
image shows a bright contact blob in its left or right half; the rewarded action is ``-1`` for
left and ``+1`` for right (reward 1 when the action's sign matches, else 0). The segmentation
image (robot bar and an object disk at random places) and the proprio vector carry no
information about the answer, so a policy can only beat 50 % by reading the tactile image.
Episodes are truncated after ``episode_length`` steps (or, with ``terminate_on_wrong``,
terminated by the first wrong action with ``info["dropped"] = True``).

With ``cue="segmentation"`` (registered as ``FakeSegmentationSign-v0``) the roles swap: the
object disk of the segmentation image lies in the answer's half and the tactile blob anywhere,
so the answer is only in the segmentation image (the one the segmentation-only encoder reads).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

ENV_ID = "FakeTactileSign-v0"
SEGMENTATION_ENV_ID = "FakeSegmentationSign-v0"
CUES = ("tactile", "segmentation")

__all__ = ["CUES", "ENV_ID", "SEGMENTATION_ENV_ID", "TactileSignEnv"]


class TactileSignEnv(gym.Env):
    """Contextual image task: read the blob side from the cue image, answer with the sign.

    Args:
        image_size: square image size.
        episode_length: steps before truncation.
        float_tactile: emit tactile as float32 in [0, 1] instead of uint8.
        terminate_on_wrong: a wrong sign terminates the episode (failure, no bootstrap).
        cue: the image whose disk shows the answer, ``"tactile"`` (contact blob) or
            ``"segmentation"`` (object disk); the other image's disk is placed anywhere.
        backend, scenario, seed: accepted for signature compatibility with TactileGrasp-v0.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        image_size: int = 64,
        episode_length: int = 8,
        float_tactile: bool = False,
        terminate_on_wrong: bool = False,
        cue: str = "tactile",
        backend: str = "fake",
        scenario: str = "basic",
        seed: int | None = None,
    ) -> None:
        self.image_size = image_size
        self.episode_length = episode_length
        self.float_tactile = float_tactile
        self.terminate_on_wrong = terminate_on_wrong
        if cue not in CUES:
            raise ValueError(f"cue must be one of {CUES}, got {cue!r}")
        self.cue = cue
        s = image_size
        tactile_space = (
            spaces.Box(0.0, 1.0, (1, s, s), np.float32)
            if float_tactile
            else spaces.Box(0, 255, (1, s, s), np.uint8)
        )
        self.observation_space = spaces.Dict(
            {
                "segmentation": spaces.Box(0, 2, (1, s, s), np.uint8),
                "tactile": tactile_space,
                "proprio": spaces.Box(-np.inf, np.inf, (7,), np.float32),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._yy, self._xx = np.mgrid[0:s, 0:s]
        self._side = 1.0
        self._t = 0
        self._correct = 0
        if seed is not None:
            self.np_random, _ = gym.utils.seeding.np_random(seed)

    def _obs(self) -> dict[str, np.ndarray]:
        s, rng = self.image_size, self.np_random
        self._side = 1.0 if rng.random() < 0.5 else -1.0
        r = s / 8
        in_half = rng.uniform(s / 2 + r, s - r) if self._side > 0 else rng.uniform(r, s / 2 - r)
        # Tactile: a contact disk plus sensor noise; in the half given by the side if it is the
        # cue, else anywhere.
        cx = in_half if self.cue == "tactile" else rng.uniform(r, s - r)
        cy = rng.uniform(r, s - r)
        blob = ((self._xx - cx) ** 2 + (self._yy - cy) ** 2) <= r * r
        tactile = rng.integers(0, 40, (s, s)) + blob * rng.integers(180, 216)
        # Segmentation: robot bar (label 1) at a random height and object disk (label 2); the
        # disk in the side's half if the segmentation is the cue, else anywhere.
        seg = np.zeros((s, s), np.uint8)
        top = int(rng.integers(0, s // 2))
        seg[top : top + s // 8, :] = 1
        ox, oy = rng.uniform(r, s - r, size=2)
        if self.cue == "segmentation":
            ox = in_half
        seg[((self._xx - ox) ** 2 + (self._yy - oy) ** 2) <= r * r] = 2
        proprio = np.zeros(7, np.float32)
        proprio[0] = self._t / self.episode_length
        proprio[1:] = rng.normal(0.0, 0.1, 6)
        tac = tactile.astype(np.uint8)[None]
        return {
            "segmentation": seg[None],
            "tactile": (tac.astype(np.float32) / 255.0) if self.float_tactile else tac,
            "proprio": proprio,
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self._t = 0
        self._correct = 0
        return self._obs(), {}

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        if not np.isfinite(a) or abs(a) > 1.0 + 1e-6:
            raise ValueError(f"action must be a finite number in [-1, 1], got {a}")
        correct = a * self._side > 0
        self._correct += int(correct)
        self._t += 1
        terminated = self.terminate_on_wrong and not correct
        truncated = not terminated and self._t >= self.episode_length
        info: dict[str, Any] = {}
        if terminated or truncated:
            info = {
                "success": bool(self._correct >= 0.8 * self.episode_length),
                "dropped": bool(terminated),
                "broken": False,
            }
        return self._obs(), float(correct), terminated, truncated, info


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=TactileSignEnv)
if SEGMENTATION_ENV_ID not in gym.registry:
    gym.register(SEGMENTATION_ENV_ID, entry_point=TactileSignEnv, kwargs={"cue": "segmentation"})
