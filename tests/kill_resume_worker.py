"""Child side of the kill -9 resume test (``test_agent_kill_resume``).

Imported once by a ``multiprocessing`` fork server (``set_forkserver_preload``) so that each
training process forks from a warm interpreter instead of paying the imports again (torch,
tensorboard, and torch._inductor, which the trainer's torch.use_deterministic_algorithms
pulls in: seconds per process on a 2-core CPU, for a run of under one). The fork server is a
fresh interpreter, not a fork of pytest, so no torch thread pool is inherited.
"""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from typing import Any

import fake_envs  # noqa: F401  (registers the fake env)
import torch
import torch.utils.tensorboard  # warm import for the children
import tqdm

from agents.config import TrainConfig
from agents.training import CHECKPOINT_NAME, Trainer

#: The process that imported this module: the fork server when the preload worked.
IMPORTED_BY = os.getpid()

# tqdm's default lock is a multiprocessing semaphore, which a SIGKILLed child leaves to the
# resource tracker (a "leaked semaphore" warning at exit); the children need no cross-process lock.
tqdm.tqdm.set_lock(threading.RLock())
# Trainer calls torch.use_deterministic_algorithms, whose first call imports torch._inductor
# (~2 s): pay it here, once, in the fork server.
torch.use_deterministic_algorithms(
    torch.are_deterministic_algorithms_enabled(),
    warn_only=torch.is_deterministic_algorithms_warn_only_enabled(),
)


def run(config: dict[str, Any], kill_at_replace: tuple[int, str] | None = None) -> None:
    """Train ``config`` to its end, resuming the checkpoint in its folder if there is one (as
    the grasp sweep's ``train_job`` does).

    ``kill_at_replace=(k, "before" | "after")`` sends this process SIGKILL right before or
    right after its ``k``-th ``os.replace`` (1-based): the commit points of the replay file and
    checkpoint writes, so the kill lands at a chosen place inside a checkpoint write.
    """
    if os.getpid() == IMPORTED_BY:
        raise RuntimeError("kill_resume_worker was imported in the child, not by the fork server")
    cfg = TrainConfig.from_dict(config)
    if kill_at_replace is not None:
        target, when = kill_at_replace
        real_replace = os.replace
        calls = 0

        def replace(src: Any, dst: Any, *args: Any, **kwargs: Any) -> None:
            nonlocal calls
            calls += 1
            if calls == target and when == "before":
                os.kill(os.getpid(), signal.SIGKILL)
            real_replace(src, dst, *args, **kwargs)
            if calls == target and when == "after":
                os.kill(os.getpid(), signal.SIGKILL)

        os.replace = replace  # this process only lives for this run
    checkpoint = Path(cfg.out) / CHECKPOINT_NAME
    trainer = Trainer(cfg, resume=checkpoint if checkpoint.is_file() else None)
    try:
        trainer.train()
    finally:
        trainer.close()
