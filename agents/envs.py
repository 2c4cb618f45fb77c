"""The env factory every part of the training library uses (the trainer, the env workers of
:mod:`agents.vector`, the evaluation CLI): one module that both import, so there is no cycle."""

from __future__ import annotations

import importlib

import gymnasium as gym

from agents.config import TrainConfig

__all__ = ["make_env"]


def make_env(config: TrainConfig) -> gym.Env:
    """``gymnasium.make(config.env_id, **config.env_make_kwargs())`` after importing its module,
    wrapped in ``FrameStackObservation`` when ``config.frame_stack > 1``."""
    if config.env_module:
        try:
            importlib.import_module(config.env_module)
        except ImportError as exc:
            raise ValueError(
                f"TrainConfig.env_module={config.env_module!r} cannot be imported: {exc}"
            ) from exc
    try:
        env = gym.make(config.env_id, **config.env_make_kwargs())
    except gym.error.Error as exc:
        raise ValueError(f"TrainConfig.env_id={config.env_id!r}: {exc}") from exc
    if config.frame_stack > 1:
        env = gym.wrappers.FrameStackObservation(env, config.frame_stack)
    return env
