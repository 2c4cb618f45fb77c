"""Training envs behind one vector interface, stepped together: ``step_async`` / ``step_wait``.

:class:`EnvWorkers` runs the envs in worker processes; :class:`InProcessEnvs` is the single
env of the training process as a vector of one, so that the trainer has one loop for both
(as Stable-Baselines3 wraps a single env in a ``VecEnv``). Both have ``num_envs``,
``reset([(i, engine, seed), ...])``, ``spaces()``, ``step_async`` / ``step_wait``, ``close()``
and say what they allow: ``steps_in_background`` and ``resumes_mid_episode``.

Our own small pipe workers rather than gymnasium's ``AsyncVectorEnv``: the trainer decides
every reset itself (its seed from a global episode counter, its engine from
``TrainConfig.backends``), there is no autoreset to undo, and a worker may hold one env per
engine and switch at a reset. Each worker builds its envs with :func:`agents.envs.make_env`
from the configs it is given (one per engine), lazily, on the first reset that asks for one;
every env a worker builds must have the spaces of its first.

A worker whose env raises sends the error back: the parent raises a
:class:`tactile_core.SimulationError` or a ``ValueError`` (bad input) as the same type with the
worker's message, so that the command lines answer them in one line as for an in-process env,
and any other error as ``RuntimeError`` with the worker's traceback; a worker whose parent dies
(even by SIGKILL) sees its pipe close and exits.
"""

from __future__ import annotations

import multiprocessing
import traceback
from collections.abc import Sequence
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import gymnasium as gym

    from agents.config import TrainConfig

__all__ = ["EnvWorkers", "InProcessEnvs"]

#: (observation, reward, terminated, truncated, info) of one env step.
StepResult = tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]


def _worker(conn: Connection, configs: Sequence[TrainConfig]) -> None:
    from agents.envs import make_env  # the parent's module (fork) or a fresh import

    envs: dict[int, gym.Env] = {}
    current: gym.Env | None = None
    spaces: tuple[Any, Any] | None = None
    try:
        while True:
            try:
                command, data = conn.recv()
            except (EOFError, OSError):  # the parent is gone
                return
            try:
                if command == "reset":
                    engine, seed = data
                    if engine not in envs:
                        envs[engine] = make_env(configs[engine])
                        got = (envs[engine].observation_space, envs[engine].action_space)
                        if spaces is None:
                            spaces = got
                        elif got != spaces:
                            raise ValueError(
                                f"the env on {configs[engine].backend!r} has spaces {got}, "
                                f"the first env of this worker has {spaces}: every engine in "
                                "TrainConfig.backends must give the same spaces"
                            )
                    current = envs[engine]
                    conn.send(("ok", current.reset(seed=seed)))
                elif command == "step":
                    if current is None:
                        raise RuntimeError("step before the first reset")
                    obs, reward, terminated, truncated, info = current.step(data)
                    conn.send(("ok", (obs, float(reward), bool(terminated), bool(truncated), info)))
                elif command == "spaces":
                    conn.send(("ok", spaces))
                elif command == "close":
                    conn.send(("ok", None))
                    return
                else:
                    raise ValueError(f"unknown command {command!r}")
            except Exception as exc:  # reported to the parent, which raises it
                conn.send(("error", (_error_kind(exc), str(exc), traceback.format_exc())))
    finally:
        for env in envs.values():
            env.close()
        conn.close()


def _error_kind(exc: Exception) -> str:
    """How the parent re-raises a worker's error: ``"simulation"`` (the engine failed),
    ``"value"`` (bad input) or ``"other"`` (a bug: the traceback travels)."""
    from tactile_core.physics.backend import SimulationError

    if isinstance(exc, SimulationError):
        return "simulation"
    return "value" if isinstance(exc, ValueError) else "other"


class EnvWorkers:
    """``num_envs`` worker processes, each holding the env of one training slot.

    Args:
        configs: one config per engine; ``reset(i, engine, seed)`` builds (once) and resets
            worker ``i``'s env from ``configs[engine]``.
        num_envs: worker processes.
        context: multiprocessing start method; ``None`` is the platform default (fork on
            Linux, as gymnasium's ``AsyncVectorEnv``: the workers inherit registered env ids
            and imported modules, and start in milliseconds).
    """

    steps_in_background = True
    """The envs step while the caller works (between :meth:`step_async` and
    :meth:`step_wait`)."""
    resumes_mid_episode = True
    """A resume can rebuild each env mid-episode: reset with its seed, replay its actions."""

    def __init__(
        self, configs: Sequence[TrainConfig], num_envs: int, context: str | None = None
    ) -> None:
        if not configs or num_envs < 1:
            raise ValueError(
                f"need at least one config and one env, got {len(configs)}, {num_envs}"
            )
        # The typeshed's BaseContext lacks Process; every real context has it.
        ctx: Any = multiprocessing.get_context(context)
        self.num_envs = num_envs
        self._conns: list[Connection] = []
        self._procs: list[Any] = []
        self._pending: list[int] = []  # envs stepped and not yet collected
        for i in range(num_envs):
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker, args=(child, list(configs)), name=f"env-{i}", daemon=True
            )
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)

    def _receive(self, i: int) -> Any:
        try:
            status, data = self._conns[i].recv()
        except EOFError:
            raise RuntimeError(
                f"env worker {i} died (exit code {self._procs[i].exitcode})"
            ) from None
        if status == "error":
            kind, message, trace = data
            if kind == "simulation":
                from tactile_core.physics.backend import SimulationError

                raise SimulationError(f"env worker {i}: {message}")
            if kind == "value":
                raise ValueError(f"env worker {i}: {message}")
            raise RuntimeError(f"env worker {i} failed:\n{trace}")
        return data

    def reset(
        self, which: Sequence[tuple[int, int, int]]
    ) -> list[tuple[dict[str, np.ndarray], dict[str, Any]]]:
        """Reset the envs ``(i, engine, seed)`` (all at once); their ``(obs, info)`` in order."""
        for i, engine, seed in which:
            self._conns[i].send(("reset", (engine, seed)))
        return [self._receive(i) for i, _, _ in which]

    def spaces(self) -> tuple[gym.spaces.Dict, gym.spaces.Box]:
        """Observation and action space of worker 0's env (after its first reset)."""
        self._conns[0].send(("spaces", None))
        result = self._receive(0)
        if result is None:
            raise RuntimeError("spaces() before the first reset")
        return result

    def step_async(self, actions: Sequence[np.ndarray], envs: Sequence[int] | None = None) -> None:
        """Send env ``envs[k]`` (default: every env) action ``actions[k]``; the physics runs
        while the caller does other work."""
        envs = list(range(self.num_envs)) if envs is None else list(envs)
        if len(actions) != len(envs):
            raise ValueError(f"got {len(actions)} actions for {len(envs)} envs")
        for i, action in zip(envs, actions, strict=True):
            self._conns[i].send(("step", action))
        self._pending = envs

    def step_wait(self) -> list[StepResult]:
        """The results of the last :meth:`step_async`, in its env order."""
        pending, self._pending = self._pending, []
        return [self._receive(i) for i in pending]

    def close(self) -> None:
        """Stop the workers (their envs are closed); safe to call twice."""
        for i in self._pending:  # drain a step in flight so that "close" is the next reply
            try:
                self._receive(i)
            except RuntimeError:
                pass
        self._pending = []
        for conn in self._conns:
            try:
                conn.send(("close", None))
                conn.recv()
            except (EOFError, OSError, BrokenPipeError):
                pass
            conn.close()
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        self._conns, self._procs = [], []


class InProcessEnvs:
    """The vector interface over one env stepped in the training process: a vector of one.

    It holds one env per engine config, all built now, so that a misnamed or mismatched
    engine fails at start; ``reset([(0, engine, seed)])`` switches to that engine's env.
    :meth:`step_async` only records the action and :meth:`step_wait` runs the step, so
    nothing overlaps it (:attr:`steps_in_background` is False), and a resume cannot rebuild a
    half-run episode from it (:attr:`resumes_mid_episode` is False: the trainer checkpoints
    it at episode ends).
    """

    num_envs = 1
    steps_in_background = False
    resumes_mid_episode = False

    def __init__(self, configs: Sequence[TrainConfig]) -> None:
        from agents.envs import make_env  # on use: `import agents.vector` stays light

        if not configs:
            raise ValueError("need at least one config")
        self.envs: list[gym.Env] = [make_env(c) for c in configs]
        first = (self.envs[0].observation_space, self.envs[0].action_space)
        for c, env in zip(configs, self.envs, strict=True):
            if (env.observation_space, env.action_space) != first:
                raise ValueError(
                    f"TrainConfig.backends: the env on {c.backend!r} has other spaces than "
                    f"on {configs[0].backend!r}; every engine must give the same spaces"
                )
        self.env: gym.Env = self.envs[0]
        """The env of the current episode's engine."""
        self._pending: list[np.ndarray] = []

    def reset(
        self, which: Sequence[tuple[int, int, int]]
    ) -> list[tuple[dict[str, np.ndarray], dict[str, Any]]]:
        """Reset env 0 on engine ``engine`` with ``seed`` (``which`` is ``[(0, engine,
        seed)]`` or empty); its ``(obs, info)``."""
        out = []
        for i, engine, seed in which:
            if i != 0:
                raise ValueError(f"env index {i} out of range for one in-process env")
            self.env = self.envs[engine]
            out.append(self.env.reset(seed=seed))
        return out

    def spaces(self) -> tuple[gym.spaces.Dict, gym.spaces.Box]:
        """Observation and action space of the env (the same on every engine)."""
        return self.env.observation_space, self.env.action_space  # type: ignore[return-value]

    def step_async(self, actions: Sequence[np.ndarray], envs: Sequence[int] | None = None) -> None:
        """Record the action of env 0 (``envs`` is ``[0]`` or None)."""
        envs = [0] if envs is None else list(envs)
        if list(envs) != [0] or len(actions) != 1:
            raise ValueError(f"one in-process env: got {len(actions)} actions for envs {envs}")
        self._pending = [actions[0]]

    def step_wait(self) -> list[StepResult]:
        """Step the env with the recorded action; its result (as :class:`EnvWorkers` gives)."""
        pending, self._pending = self._pending, []
        out: list[StepResult] = []
        for action in pending:
            obs, reward, terminated, truncated, info = self.env.step(action)
            out.append((obs, float(reward), bool(terminated), bool(truncated), info))
        return out

    def close(self) -> None:
        """Close every engine's env; safe to call twice."""
        for env in self.envs:
            env.close()
