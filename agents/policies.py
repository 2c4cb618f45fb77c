"""The one policy loader, and the evaluation of agents and policies.

* :func:`load_policy`: a policy (a callable ``obs -> action``) by name: ``scripted`` (the
  library's baseline for the env's robot), ``blind`` (close to the fitted jaw travel and hold,
  from proprioception only) or ``blind:TRAVEL_M`` (to a given travel in metres), ``random``
  (uniform actions, seeded), ``close`` (always +1), ``open`` (always -1), or
  ``checkpoint:PATH`` (a policy saved by
  ``python -m agents.train``); every command line and benchmark that takes a policy name goes
  through it;
* :func:`load_agent`: the :class:`~agents.drq_sac.DrQSACAgent` saved in a checkpoint, built for
  an env's spaces;
* :func:`evaluate_policy`: outcome rates and mean return over seeded episodes.

Nothing here imports a simulator; ``tactile_core`` (for the built-in policies and the episode
loop) and tqdm are imported when first needed, so that ``import agents`` stays light.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, cast

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "OUTCOME_FLAGS",
    "POLICY_FORMS",
    "POLICY_KINDS",
    "AgentPolicy",
    "PolicySpec",
    "RandomPolicy",
    "evaluate_policy",
    "load_agent",
    "load_policy",
]

#: Boolean ``info`` keys reported at an episode's end; their means become ``<flag>_rate``.
OUTCOME_FLAGS = ("success", "dropped", "broken", "sim_error")
#: What :attr:`PolicySpec.kind` may be.
POLICY_KINDS = ("scripted", "blind", "random", "close", "open", "checkpoint")
#: The written forms :meth:`PolicySpec.parse` accepts (for error messages and ``--help``).
POLICY_FORMS = ("scripted", "blind", "blind:TRAVEL_M", "random", "close", "open", "checkpoint:PATH")


@dataclass(frozen=True)
class PolicySpec:
    """Which policy to load: a built-in ``kind``, or ``"checkpoint"`` with its ``checkpoint``
    path. ``str(spec)`` is the written form, which :meth:`parse` reads back."""

    kind: str
    checkpoint: str | None = None
    travel_m: float | None = None
    """Kind ``"blind"`` only: the jaw travel to close to (m); None: the fitted one."""

    def __post_init__(self) -> None:
        if self.kind not in POLICY_KINDS:
            raise ValueError(f"PolicySpec.kind={self.kind!r}; valid: {list(POLICY_KINDS)}")
        if self.kind == "checkpoint":
            if not isinstance(self.checkpoint, str) or not self.checkpoint:
                raise ValueError(
                    f"PolicySpec.checkpoint={self.checkpoint!r}: kind 'checkpoint' needs the "
                    "path of a checkpoint (a non-empty string)"
                )
        elif self.checkpoint is not None:
            raise ValueError(
                f"PolicySpec.checkpoint={self.checkpoint!r}: only kind 'checkpoint' takes a path "
                f"(kind is {self.kind!r})"
            )
        if self.travel_m is not None and (self.kind != "blind" or not 0.0 < self.travel_m <= 0.5):
            raise ValueError(
                f"PolicySpec.travel_m={self.travel_m!r}: only kind 'blind' takes a travel, in "
                f"(0, 0.5] m (kind is {self.kind!r})"
            )

    @classmethod
    def parse(cls, text: str) -> PolicySpec:
        """``"scripted"``, ``"blind"``, ``"blind:TRAVEL_M"``, ``"random"``, ``"close"``,
        ``"open"`` or ``"checkpoint:PATH"``."""
        if not isinstance(text, str):
            raise ValueError(f"policy {text!r} is not a string; valid: {', '.join(POLICY_FORMS)}")
        if text.startswith("checkpoint:"):
            path = text.split(":", 1)[1]
            if not path:
                raise ValueError("policy 'checkpoint:' has no path; write checkpoint:PATH")
            return cls("checkpoint", path)
        if text.startswith("blind:"):
            value = text.split(":", 1)[1]
            try:
                travel = float(value)
            except ValueError:
                raise ValueError(
                    f"policy {text!r}: the travel after 'blind:' must be a number of metres in "
                    "(0, 0.5], e.g. blind:0.0155"
                ) from None
            return cls("blind", travel_m=travel)
        if text not in POLICY_KINDS or text == "checkpoint":
            raise ValueError(f"unknown policy {text!r}; valid: {', '.join(POLICY_FORMS)}")
        return cls(text)

    def __str__(self) -> str:
        if self.kind == "blind" and self.travel_m is not None:
            return f"blind:{self.travel_m:g}"
        return f"checkpoint:{self.checkpoint}" if self.kind == "checkpoint" else self.kind


@dataclass(frozen=True)
class AgentPolicy:
    """An agent as a policy: its deterministic action (``agent.act(obs, eval=True)``)."""

    agent: Any

    def __call__(self, obs: Mapping[str, NDArray[Any]]) -> NDArray[np.float32]:
        return self.agent.act(obs, eval=True)


class RandomPolicy:
    """Uniform actions in a bounded ``Box`` action space, from its own generator seeded once
    at construction: the same seed gives the same actions, episode after episode."""

    def __init__(self, action_space: gym.Space[Any], seed: int = 0) -> None:
        if not isinstance(action_space, gym.spaces.Box) or not action_space.is_bounded():
            raise ValueError(
                f"RandomPolicy.action_space={action_space!r}: needs a bounded gymnasium Box"
            )
        self.low = action_space.low
        self.high = action_space.high
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: Mapping[str, NDArray[Any]]) -> NDArray[np.float32]:
        return self.rng.uniform(self.low, self.high).astype(np.float32)


def load_agent(
    checkpoint: str | os.PathLike[str] | dict[str, Any], env: gym.Env, device: str = "auto"
) -> Any:
    """The agent saved in ``checkpoint`` (a path, or a dict from ``load_checkpoint``), built for
    ``env``'s spaces (ValueError if the file is corrupt, foreign, or for other shapes)."""
    from agents.checkpoint import load_checkpoint
    from agents.config import TrainConfig
    from agents.drq_sac import DrQSACAgent

    ckpt = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint)
    config = TrainConfig.from_dict({**ckpt["config"], "device": device})
    # DrQSACAgent validates both spaces (ValueError unless a Dict and a bounded Box).
    obs_space = cast(gym.spaces.Dict, env.observation_space)
    agent = DrQSACAgent(obs_space, cast(gym.spaces.Box, env.action_space), config)
    agent.load_state_dict(ckpt["agent"])
    return agent


def load_policy(policy: str | PolicySpec, env: gym.Env, device: str = "auto", seed: int = 0) -> Any:
    """The policy ``policy`` names (see :data:`POLICY_FORMS`), as a callable ``obs -> action``
    for ``env``: ``scripted`` follows the env's robot, ``random`` draws from ``env``'s action
    space with ``seed``, a checkpoint is built for ``env``'s spaces on ``device``.

    Raises:
        ValueError: an unknown name (listing the valid forms), a ``scripted`` policy for an env
            without a robot, or an unusable checkpoint.
    """
    spec = policy if isinstance(policy, PolicySpec) else PolicySpec.parse(policy)
    if spec.kind == "checkpoint":
        return AgentPolicy(load_agent(spec.checkpoint, env, device=device))  # type: ignore[arg-type]
    if spec.kind == "random":
        return RandomPolicy(env.action_space, seed)
    import tactile_core as tc  # deferred: keeps `import agents` free of tactile_core

    if spec.kind == "scripted":
        return tc.ScriptedGraspPolicy.for_env(env)
    if spec.kind == "blind":
        from tactile_core.envs.policies import BLIND_TRAVEL_M

        return tc.BlindGraspPolicy(BLIND_TRAVEL_M if spec.travel_m is None else spec.travel_m)
    return tc.ConstantPolicy(1.0 if spec.kind == "close" else -1.0)


def evaluate_policy(
    policy: Any, env: gym.Env, episodes: int, seed: int = 0, progress: bool = False
) -> dict[str, float]:
    """Mean return / length and ``<flag>_rate`` over ``episodes`` seeded episodes.

    ``policy`` is an agent (its deterministic ``act(obs, eval=True)`` is used) or any callable
    ``obs -> action`` (e.g. from :func:`load_policy`; one with a ``reset()`` is reset at each
    episode start). Episode ``i`` resets with seed ``seed + i``, so two evaluations with the
    same seed see the same initial states. The episode loop is the library's one
    (:func:`tactile_core.envs.evaluation.evaluate`), which works on any env.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    from tqdm import tqdm

    from tactile_core.envs.evaluation import evaluate

    act = AgentPolicy(policy) if hasattr(policy, "act") else policy
    with tqdm(total=episodes, desc="eval", disable=not progress, leave=False) as bar:
        records = evaluate(env, act, episodes, seed, progress=lambda _record: bar.update())
    returns = [r.episode_return for r in records]
    out = {
        "episodes": float(episodes),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean([r.steps for r in records])),
    }
    out.update(
        {f"{f}_rate": float(np.mean([r.outcome == f for r in records])) for f in OUTCOME_FLAGS}
    )
    return out
