"""DrQ-SAC agents for visuo-tactile observations.

Main entry points:

* :class:`DrQSACAgent`: the agent (``act``, ``update``, ``state_dict``/``load_state_dict``); it
  reads the observation keys ``TrainConfig.vision_key``, ``tactile_key`` and ``proprio_key``;
* :class:`TrainConfig` / :func:`get_preset`: validated configuration and named presets;
* :class:`ReplayBuffer`: uint8, frame-deduplicated n-step replay;
* :func:`random_shift`: DrQ augmentation that keeps label values exact;
* :class:`Trainer` and the CLIs ``python -m agents.train`` / ``python -m agents.evaluate``.

Importing this package imports neither a simulator nor the encoders (they load when an agent is
built), so configs and replay buffers are usable anywhere.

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
"""

from agents.augment import random_shift
from agents.checkpoint import load_checkpoint, save_checkpoint
from agents.config import PRESETS, TrainConfig, get_preset, resolve_device
from agents.drq_sac import Actor, DrQSACAgent, TwinQ
from agents.replay import Batch, ReplayBuffer

__all__ = [
    "PRESETS",
    "Actor",
    "Batch",
    "DrQSACAgent",
    "ReplayBuffer",
    "TrainConfig",
    "Trainer",
    "TwinQ",
    "evaluate_policy",
    "get_preset",
    "load_checkpoint",
    "random_shift",
    "resolve_device",
    "save_checkpoint",
]


def __getattr__(name: str) -> object:
    # The CLI modules load lazily: importing them here would make `python -m agents.train`
    # (or `agents.evaluate`) find its own module already imported, and they pull in tqdm.
    if name == "Trainer":
        from agents.train import Trainer

        return Trainer
    if name == "evaluate_policy":
        from agents.evaluate import evaluate_policy

        return evaluate_policy
    raise AttributeError(f"module 'agents' has no attribute {name!r}")
