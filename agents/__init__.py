"""DrQ-SAC agents for visuo-tactile observations.

Main entry points:

* :class:`DrQSACAgent`: the agent (``act``, ``update``, ``state_dict``/``load_state_dict``); it
  reads the observation keys ``TrainConfig.vision_key``, ``tactile_key`` and ``proprio_key``;
* :class:`TrainConfig` / :func:`get_preset`: validated configuration and named presets;
* :class:`ReplayBuffer`: uint8, frame-deduplicated n-step replay;
* :func:`random_shift`: DrQ augmentation that keeps label values exact;
* :class:`Trainer` and :func:`make_env` (:mod:`agents.training`): the training loop, exact
  resume, the env factory;
* :func:`load_policy`, :func:`load_agent`, :func:`evaluate_policy` (:mod:`agents.policies`):
  the one policy loader (``scripted``, ``random``, ``close``, ``open``, ``checkpoint:PATH``)
  and seeded evaluation;
* the CLIs ``python -m agents.train`` / ``python -m agents.evaluate``, thin layers over those.

Importing this package imports neither a simulator nor the encoders (they load when an agent is
built), nor torch: every name below loads its module on first use, so configs and replay
buffers are usable anywhere.

Command line::

    python -m agents.train --preset cpu-small --encoder csca --seed 0 --out runs/x
    python -m agents.train --resume runs/x/checkpoint.pt --total-steps 10000
    python -m agents.train --preset cpu-small --sensors gel_rgb,wrist_rgb,proprio --frame-stack 3
    python -m agents.evaluate --checkpoint runs/x/checkpoint.pt --episodes 20 \
        --scenario basic --backend pybullet

Library::

    from agents import DrQSACAgent, ReplayBuffer, get_preset

    config = get_preset("cpu-small", encoder="ef")
    agent = DrQSACAgent(env.observation_space, env.action_space, config)
    buffer = ReplayBuffer(env.observation_space, 1, config.replay_capacity, seed=config.seed)
    obs, _ = env.reset(seed=0)
    buffer.start_episode(obs)
    ...  # buffer.add(action, reward, next_obs, terminated, truncated) per step
    metrics = agent.update(buffer.sample(config.batch_size))

    from agents import Trainer, evaluate_policy, load_policy, make_env

    trainer = Trainer(get_preset("cpu-small", encoder="ef", out="runs/x"))
    trainer.train()
    trainer.close()
    env = make_env(trainer.config)
    print(evaluate_policy(load_policy("checkpoint:runs/x/checkpoint.pt", env), env, 20))
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from agents.cli import lazy_attributes

if TYPE_CHECKING:
    from agents.augment import random_shift
    from agents.checkpoint import load_checkpoint, save_checkpoint
    from agents.config import PRESETS, TrainConfig, get_preset, resolve_device
    from agents.drq_sac import Actor, DrQSACAgent, TwinQ
    from agents.policies import PolicySpec, evaluate_policy, load_agent, load_policy
    from agents.replay import Batch, ReplayBuffer
    from agents.training import Trainer, make_env

# Each name loads its module on first use (PEP 562), so that `python -m agents.train --help`
# and a command-line mistake answer without importing torch.
_HOME: dict[str, str] = {
    "random_shift": "agents.augment",
    "load_checkpoint": "agents.checkpoint",
    "save_checkpoint": "agents.checkpoint",
    "PRESETS": "agents.config",
    "TrainConfig": "agents.config",
    "get_preset": "agents.config",
    "resolve_device": "agents.config",
    "Actor": "agents.drq_sac",
    "DrQSACAgent": "agents.drq_sac",
    "TwinQ": "agents.drq_sac",
    "PolicySpec": "agents.policies",
    "evaluate_policy": "agents.policies",
    "load_agent": "agents.policies",
    "load_policy": "agents.policies",
    "Batch": "agents.replay",
    "ReplayBuffer": "agents.replay",
    "Trainer": "agents.training",
    "make_env": "agents.training",
}


__getattr__ = lazy_attributes(__name__, _HOME, globals())


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOME})


__all__ = [
    "PRESETS",
    "Actor",
    "Batch",
    "DrQSACAgent",
    "PolicySpec",
    "ReplayBuffer",
    "TrainConfig",
    "Trainer",
    "TwinQ",
    "evaluate_policy",
    "get_preset",
    "load_agent",
    "load_checkpoint",
    "load_policy",
    "make_env",
    "random_shift",
    "resolve_device",
    "save_checkpoint",
]
