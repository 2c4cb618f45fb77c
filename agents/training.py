"""The DrQ-SAC training library: the env factory, the training loop, checkpoint and resume.

:class:`Trainer` owns one run (env, agent, replay buffer, logs); ``python -m agents.train`` is
a thin command line over it (:mod:`agents.train`).

Resuming is exact: periodic checkpoints are taken at episode ends, every episode ``i`` is reset
with a seed derived from ``(seed, i)``, and every random stream (agent generator, replay and
exploration generators, global RNGs) is saved, so a resumed run makes the same updates as an
uninterrupted one.

There is one collect / log / evaluate / checkpoint loop (:meth:`Trainer.train`), over a
vector of envs (:mod:`agents.vector`), as Stable-Baselines3 steps a ``VecEnv``: a single env
is a vector of one (:class:`agents.vector.InProcessEnvs`), env workers (``num_envs > 1`` or
``async_envs``) are :class:`agents.vector.EnvWorkers`. Each round sends every env its action
and adds the transitions in env order, one replay stream per env; episodes end independently
and a finished env is reset with the next global episode index's seed. Two things follow from
what the vector can do:

* Updates. Worker envs step in the background, so the round's updates run meanwhile, on the
  replay as it is; the in-process env runs each step's updates after its transition is added.
  Either way the count per env step is the same.
* Checkpoints. Worker envs are checkpointed at the end of a round, mid-episode: the checkpoint
  holds each env's reset seed, engine and the actions since, and a resume resets each env with
  that seed and replays those actions (the physics is deterministic; the conformance kit
  checks it) without adding them to the replay, which already holds them. The in-process env
  is checkpointed at episode ends, before the next reset; a resume resets it for the next
  episode.

The observation keys the agent reads are TrainConfig's ``vision_key``, ``tactile_key`` and
``proprio_key``; :func:`keys_from_sensors` picks them from an env's sensors.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.checkpoint import (
    capture_rng_state,
    load_checkpoint,
    restore_rng_state,
    save_checkpoint,
)
from agents.config import KEY_FIELDS, TrainConfig, resolve_device
from agents.drq_sac import DrQSACAgent
from agents.envs import make_env
from agents.logger import MeanTracker, RunLogger
from agents.policies import OUTCOME_FLAGS, evaluate_policy
from agents.replay import ReplayBuffer, image_keys_of
from agents.vector import EnvWorkers, InProcessEnvs

__all__ = [
    "CHECKPOINT_NAME",
    "RATE_WINDOW",
    "Trainer",
    "episode_seed",
    "keys_from_sensors",
    "make_env",
]

CHECKPOINT_NAME = "checkpoint.pt"
#: Episodes in the moving window of the logged success / dropped / broken rates.
RATE_WINDOW = 20


def keys_from_sensors(
    sensors: Sequence[str],
    observation_space: gym.spaces.Dict,
    frame_stack: int = 1,
    prefer: TrainConfig | None = None,
) -> dict[str, str]:
    """The observation keys of ``sensors`` (registered names) by role, as TrainConfig fields.

    ``vision_key``: a sensor whose observation is a ``(C, S, S)`` image and that is not on the
    gel pads (a camera); ``tactile_key``: an image sensor on the pads; ``proprio_key``: a 1-D
    observation. Each role takes ``prefer``'s key (e.g. the default ``proprio``) when that is
    one of its candidates, else the first candidate in ``sensors`` order. Roles without a
    candidate, and names that are not registered sensors (another env's), are left out.
    ``frame_stack`` is the leading stack axis of ``observation_space`` (1 = none).
    """
    try:  # deferred: keeps `import agents` light (and free of tactile_core)
        from tactile_core.sensors import resolve_spec
        from tactile_core.sensors.base import PAD_ATTACHMENTS
    except ImportError:
        return {}

    candidates: dict[str, list[str]] = {field: [] for field in KEY_FIELDS}
    for name in sensors:
        try:
            spec = resolve_spec(name)
        except (KeyError, ValueError):
            continue
        space = observation_space.spaces.get(spec.key)
        if not isinstance(space, gym.spaces.Box):
            continue
        shape = space.shape[1:] if frame_stack > 1 else space.shape
        if len(shape) == 3 and shape[1] == shape[2]:
            role = "tactile_key" if spec.attach_to in PAD_ATTACHMENTS else "vision_key"
        elif len(shape) == 1:
            role = "proprio_key"
        else:
            continue  # e.g. per-pad marker or pressure arrays
        candidates[role].append(spec.key)
    found = {}
    for field, keys in candidates.items():
        if keys:
            preferred = getattr(prefer, field) if prefer is not None else None
            found[field] = preferred if preferred in keys else keys[0]
    return found


def episode_seed(seed: int, episode: int, stream: int = 0) -> int:
    """Reset seed of episode ``episode`` (stream 0 = training, 1 = evaluation)."""
    return int(np.random.SeedSequence([seed, stream, episode]).generate_state(1)[0])


def engine_configs(config: TrainConfig) -> list[TrainConfig]:
    """One config per training engine: ``config.backends`` in order, or ``[config]``."""
    return [dataclasses.replace(config, backend=b) for b in config.backends] or [config]


@dataclasses.dataclass
class _Slot:
    """One env worker's current episode: what a resume needs to rebuild it exactly."""

    engine: int  # index into engine_configs
    seed: int  # its reset seed
    episode: int  # episodes this worker has started before it (picks the engine)
    actions: list[np.ndarray] = dataclasses.field(default_factory=list)
    ep_return: float = 0.0

    def held_action(self, shape: tuple[int, ...]) -> np.ndarray:
        # The random exploration action being held is the last one taken (see the loop).
        return self.actions[-1] if self.actions else np.zeros(shape, np.float32)


class Trainer:
    """Owns the env, agent, replay buffer and logger of one run.

    Args:
        config: run configuration (ignored for the networks when resuming: the checkpoint's
            encoder must match, see :func:`agents.checkpoint.load_checkpoint`).
        resume: path of a checkpoint to continue from.
        derive_keys: TrainConfig key fields (``vision_key``, ``tactile_key``, ``proprio_key``)
            to pick from the env's sensors (:func:`keys_from_sensors`) instead of the config;
            the resulting config is :attr:`config` (and is what checkpoints store).

    Logs follow the checkpoint: a checkpoint is taken at the end of a step, after everything
    that step logs (episode, train and eval rows), with the logs flushed first and the
    not-yet-logged means of the update metrics inside it. A Trainer therefore opens the logs in
    ``config.out`` cut to its starting step (see :class:`agents.logger.RunLogger`'s
    ``resume_step``): a resumed run drops what a killed run logged after its checkpoint and
    logs it again, so its CSVs and TensorBoard scalars equal an uninterrupted run's (apart from
    the wall-clock ``sps``); a fresh run (step 0) starts the logs of ``config.out`` afresh.
    """

    def __init__(
        self,
        config: TrainConfig,
        resume: str | os.PathLike[str] | None = None,
        derive_keys: Sequence[str] = (),
    ) -> None:
        unknown = sorted(set(derive_keys) - set(KEY_FIELDS))
        if unknown:
            raise ValueError(f"derive_keys: {unknown} are not among {list(KEY_FIELDS)}")
        self.config = config
        self.out = Path(config.out)
        ckpt = load_checkpoint(resume, expected_encoder=config.encoder) if resume else None
        # Process-wide torch settings, restored by close() (matters when used as a library).
        self._saved_torch = (
            torch.get_num_threads(),
            torch.are_deterministic_algorithms_enabled(),
            torch.is_deterministic_algorithms_warn_only_enabled(),
        )
        torch.set_num_threads(config.resolved_num_threads())
        if config.deterministic:
            if resolve_device(config.device).startswith("cuda"):
                # cuBLAS reads this before its first call; deterministic GEMMs need it.
                os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
            torch.use_deterministic_algorithms(True, warn_only=True)
        self.episodes_started = 0  # env resets so far (the next one's global episode index)
        engines = engine_configs(config)
        self.vector: EnvWorkers | InProcessEnvs
        if config.env_workers:
            workers = EnvWorkers(engines, config.num_envs)
            self.vector = workers
            self._slots = [self._new_slot(i) for i in range(config.num_envs)]
            try:  # the first env is built here: if it fails, do not leave the workers behind
                workers.reset([(0, self._slots[0].engine, self._slots[0].seed)])
                spaces = workers.spaces()
            except BaseException:
                workers.close()
                raise
        else:
            # One env per engine, built now: a misnamed or mismatched engine fails at start.
            # Its episode slot is made when the episode starts (see _start_envs).
            self.vector = InProcessEnvs(engines)
            self._slots = []
            spaces = self.vector.spaces()
        # DrQSACAgent below validates both spaces (ValueError unless a Dict and a bounded Box).
        obs_space, action_space = spaces
        if derive_keys:
            found = keys_from_sensors(config.sensors, obs_space, config.frame_stack, prefer=config)
            overrides: dict[str, Any] = {k: v for k, v in found.items() if k in derive_keys}
            config = dataclasses.replace(config, **overrides)
            self.config = config
        self.eval_env: gym.Env | None = None
        self._eval_envs: dict[str, gym.Env] = {}
        self.action_space = action_space
        self.agent = DrQSACAgent(obs_space, self.action_space, config)
        self.replay = ReplayBuffer(
            obs_space,
            self.agent.action_dim,
            config.replay_capacity,
            n_step=config.n_step,
            gamma=config.gamma,
            seed=config.seed,
            image_keys=list(dict.fromkeys((*image_keys_of(obs_space), *self.agent.image_keys))),
            streams=config.num_envs if config.env_workers else 1,
        )
        # Exploration actions come from our own generator (not action_space.sample()), so that
        # its state is part of the checkpoint.
        self.rng = np.random.default_rng([config.seed, 7])
        self.step = 0
        self.episode = 0
        self.last_checkpoint_step = 0
        self.recent: deque[dict[str, Any]] = deque(maxlen=RATE_WINDOW)
        # Update metrics since the last train row (part of the checkpoint).
        self.tracker = MeanTracker()
        # Whether the replay restored from a checkpoint already holds the current episodes'
        # first observations (a worker checkpoint is taken after the resets, an in-process
        # one before).
        self._replay_holds_starts = False
        if ckpt is not None:
            self._restore(ckpt, Path(resume))  # type: ignore[arg-type]
        self.logger = RunLogger(self.out, tensorboard=config.tensorboard, resume_step=self.step)

    # --- loop ----------------------------------------------------------------------------------

    @property
    def env(self) -> gym.Env:
        """The in-process training env of the current episode's engine (none with workers)."""
        if isinstance(self.vector, InProcessEnvs):
            return self.vector.env
        raise AttributeError("with env workers the training envs live in the worker processes")

    @property
    def envs(self) -> list[gym.Env]:
        """The in-process training envs, one per engine (``[]`` with env workers)."""
        return self.vector.envs if isinstance(self.vector, InProcessEnvs) else []

    def train(self) -> dict[str, Any]:
        """Run until ``config.total_steps`` env steps; returns the last metrics."""
        cfg, vector = self.config, self.vector
        bar = self._progress_bar()
        last: dict[str, Any] = {}
        t_log, s_log = time.perf_counter(), self.step
        obs = self._start_envs() if self.step < cfg.total_steps else []
        slots = self._slots
        while self.step < cfg.total_steps:
            base = self.step
            n = min(vector.num_envs, cfg.total_steps - base)  # the last round may step fewer
            actions = self._actions(obs, n)
            vector.step_async(actions, envs=list(range(n)))
            if vector.steps_in_background:
                # The learner works while the envs step: this round's updates, on the replay
                # as it is.
                self._update(base, n)
            finished = []
            for i, (o, reward, terminated, truncated, info) in enumerate(vector.step_wait()):
                slot = slots[i]
                self.replay.add(actions[i], reward, o, terminated, truncated, stream=i)
                slot.actions.append(actions[i])
                slot.ep_return += reward
                obs[i] = o
                self.step += 1
                bar.update(1)
                if not vector.steps_in_background:
                    self._update(self.step - 1, 1)  # this step's, its transition included
                if terminated or truncated:
                    finished.append(i)
                    self._log_episode(slot, info, bar)
                if self.step % cfg.log_every == 0:
                    now = time.perf_counter()
                    last = self._log_train_row((self.step - s_log) / max(now - t_log, 1e-9))
                    t_log, s_log = now, self.step
                if cfg.eval_every and self.step % cfg.eval_every == 0:
                    self._evaluate_and_report(bar)
            due = self.step - self.last_checkpoint_step >= cfg.checkpoint_every
            if vector.resumes_mid_episode:
                # Reset the finished envs in env order, even after the last step: a
                # checkpoint never holds a finished episode, so a longer resumed run steps a
                # fresh one.
                self._reset_envs(obs, finished)
                if due:
                    self.save()
            else:
                # At an episode end, after this step's rows: a resume starts from the next
                # step with the same logs (see the class docstring) and resets the env itself.
                if finished and due:
                    self.save()
                if self.step < cfg.total_steps:
                    self._reset_envs(obs, finished)
        bar.close()
        self.save()
        return last

    def _actions(self, obs: list[dict[str, np.ndarray]], n: int) -> list[np.ndarray]:
        """The actions of envs ``0..n-1`` for this round: a random one (drawn every
        ``random_action_repeat`` steps of an episode and held between) for the steps before
        ``random_steps``, the policy's sample (one batched forward pass) after."""
        cfg, slots, space = self.config, self._slots, self.action_space
        self.agent.env_step = self.step  # the noise cap's step (std_cap_schedule)
        actions: list[np.ndarray] = [np.empty(0)] * n
        policy = [i for i in range(n) if self.step + i >= cfg.random_steps]
        for i in range(n):
            if i not in policy:
                if len(slots[i].actions) % cfg.random_action_repeat == 0:
                    actions[i] = self.rng.uniform(space.low, space.high).astype(np.float32)
                else:
                    actions[i] = slots[i].held_action(space.shape)
        if policy:
            batch = {k: np.stack([obs[i][k] for i in policy]) for k in obs[0]}
            for i, a in zip(policy, self.agent.act(batch, eval=False), strict=True):
                actions[i] = np.asarray(a, dtype=np.float32)
        return actions

    def _update(self, base: int, n: int) -> None:
        """The updates due for env steps ``base + 1 .. base + n``: at each step ``s`` past
        ``random_steps`` that is a multiple of ``update_every``, a round of ``updates_per_step``
        for every multiple of ``env_steps_per_update`` among steps ``s - update_every + 1 ..
        s`` (``update_every * updates_per_step`` when ``env_steps_per_update`` is 1)."""
        cfg = self.config
        k, every = cfg.env_steps_per_update, cfg.update_every
        due = sum(
            s // k - (s - every) // k
            for s in range(base + 1, base + n + 1)
            if s > cfg.random_steps and s % every == 0
        )
        self.agent.env_step = base + n  # the noise cap's step (std_cap_schedule)
        for _ in range(due * cfg.updates_per_step):
            self.tracker.add(self.agent.update(self.replay.sample(cfg.batch_size)))

    def _log_train_row(self, sps: float) -> dict[str, Any]:
        means = self.tracker.pop()
        # Fixed columns (NaN before the first update): the CSV header is the first row's.
        row = {k: means.get(k, float("nan")) for k in DrQSACAgent.METRICS}
        row.update(sps=sps)
        row.update(episode=self.episode, updates=self.agent.num_updates)
        row.update(self._rates())
        self.logger.log("train", self.step, row)
        return row

    def _evaluate_and_report(self, bar: Any) -> None:
        last_eval = self.evaluate()
        bar.write(
            f"step {self.step}: eval "
            + ", ".join(f"{k}={v:.3g}" for k, v in last_eval.items() if k != "episodes")
        )

    # --- envs --------------------------------------------------------------------------------

    def _new_slot(self, i: int, episode: int = 0) -> _Slot:
        """Env ``i``'s ``episode``-th episode, reset with the next global episode seed."""
        k = self.episodes_started
        self.episodes_started += 1
        n_engines = max(1, len(self.config.backends))
        engine = (i + episode * self.config.num_envs) % n_engines
        return _Slot(engine=engine, seed=episode_seed(self.config.seed, k), episode=episode)

    def _reset_envs(self, obs: list[dict[str, np.ndarray]], finished: list[int]) -> None:
        """Start the next episode of each env in ``finished`` (in that order)."""
        slots = self._slots
        for i in finished:
            slots[i] = self._new_slot(i, slots[i].episode + 1)
        for i, (o, _) in zip(
            finished,
            self.vector.reset([(i, slots[i].engine, slots[i].seed) for i in finished]),
            strict=True,
        ):
            obs[i] = o
            self.replay.start_episode(o, stream=i)

    def _start_envs(self) -> list[dict[str, np.ndarray]]:
        """Reset every env to its slot's episode start and replay the slot's actions (a
        resumed worker checkpoint's); the replay streams start there unless the restored
        replay holds those starts already."""
        vector, slots = self.vector, self._slots
        if not slots:  # the in-process env between episodes: start the next one
            slots.append(self._new_slot(0, self.episodes_started))
        results = vector.reset([(i, s.engine, s.seed) for i, s in enumerate(slots)])
        obs = [o for o, _ in results]
        for t in range(max((len(s.actions) for s in slots), default=0)):
            todo = [i for i, s in enumerate(slots) if t < len(s.actions)]
            vector.step_async([slots[i].actions[t] for i in todo], envs=todo)
            for i, (o, reward, terminated, truncated, _) in zip(
                todo, vector.step_wait(), strict=True
            ):
                if terminated or truncated:
                    raise RuntimeError(
                        f"env {i} ended its episode while replaying its actions on resume: "
                        "the physics is not deterministic"
                    )
                slots[i].ep_return += reward
                obs[i] = o
        if not self._replay_holds_starts:  # a new run, or no replay file: fill from here
            for i, o in enumerate(obs):
                self.replay.start_episode(o, stream=i)
        return obs

    def _progress_bar(self) -> Any:
        """The training progress bar, from the current step."""
        from tqdm import tqdm  # on use: `import agents` does not need it

        return tqdm(
            total=self.config.total_steps,
            initial=self.step,
            disable=not self.config.progress,
            desc="train",
            dynamic_ncols=True,
        )

    def _log_episode(self, slot: _Slot, info: dict[str, Any], bar: Any) -> None:
        self.episode += 1
        self.recent.append({f: bool(info.get(f, False)) for f in OUTCOME_FLAGS})
        record: dict[str, Any] = {
            "episode": self.episode,
            "return": slot.ep_return,
            "length": len(slot.actions),
        }
        if self.config.backends:  # which engine (absent otherwise: the logs stay as they were)
            record["backend"] = self.config.backends[slot.engine]
        record.update(self._rates())
        self.logger.log("episode", self.step, record)
        bar.set_postfix(ret=f"{slot.ep_return:.3g}", succ=f"{record['success_rate']:.2f}")

    # --- evaluation ----------------------------------------------------------------------------

    def evaluate(self, episodes: int | None = None, backend: str | None = None) -> dict[str, float]:
        """Deterministic-policy evaluation on a separate env instance (logged as ``eval``).

        It runs on ``backend`` (default ``config.backend``, also when training on several
        ``config.backends``), uses its own reset seeds and no training random stream, so
        evaluating does not change the training run.
        """
        name = backend or self.config.backend
        if name == self.config.backend:
            if self.eval_env is None:
                self.eval_env = make_env(self.config)
            env = self.eval_env
        else:
            if name not in self._eval_envs:
                self._eval_envs[name] = make_env(dataclasses.replace(self.config, backend=name))
            env = self._eval_envs[name]
        n = episodes or self.config.eval_episodes
        seed = episode_seed(self.config.seed, self.step, stream=1)
        result = evaluate_policy(self.agent, env, n, seed=seed)
        self.logger.log("eval", self.step, result)
        return result

    def close(self) -> None:
        """Close the training envs (or env workers), the eval envs and the log files."""
        self.vector.close()
        for eval_env in (self.eval_env, *self._eval_envs.values()):
            if eval_env is not None:
                eval_env.close()
        self.logger.close()
        threads, deterministic, warn_only = self._saved_torch
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic, warn_only=warn_only)

    def _rates(self) -> dict[str, float]:
        if not self.recent:
            return {f"{f}_rate": float("nan") for f in OUTCOME_FLAGS}
        return {f"{f}_rate": float(np.mean([r[f] for r in self.recent])) for f in OUTCOME_FLAGS}

    # --- checkpoints ---------------------------------------------------------------------------

    def save(self, path: str | os.PathLike[str] | None = None) -> Path:
        """Write the checkpoint (and, if configured, the replay buffer) atomically.

        The logs are flushed first, so every row up to this step is on disk before a
        checkpoint that a resume would cut the logs back to.
        """
        path = Path(path) if path else self.out / CHECKPOINT_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        self.logger.flush()
        replay_file = None
        if self.config.save_replay:
            # Step-tagged name: the checkpoint points at the replay file written with it, so a
            # crash between the two writes never pairs a checkpoint with a newer buffer.
            replay_file = f"{path.stem}-replay-{self.step}.npz"
            self.replay.save(path.parent / replay_file)
        payload = {
            "encoder": self.config.encoder,
            "config": self.config.to_dict(),
            "agent": self.agent.state_dict(),
            "counters": {
                "step": self.step,
                "episode": self.episode,
                "updates": self.agent.num_updates,
                "last_checkpoint_step": self.step,
                "episodes_started": self.episodes_started,
            },
            "rng": {**capture_rng_state(), "explore": self.rng.bit_generator.state},
            "recent_episodes": list(self.recent),
            **({"envs": self._slots_state()} if self.vector.resumes_mid_episode else {}),
            "tracker": self.tracker.state_dict(),
            "replay_file": replay_file,
            "replay_len": len(self.replay),
        }
        save_checkpoint(path, payload)
        self.last_checkpoint_step = self.step
        for old in path.parent.glob(f"{path.stem}-replay-*.npz"):
            if old.name != replay_file:
                old.unlink(missing_ok=True)
        return path

    def _slots_state(self) -> list[dict[str, Any]]:
        dim = self.agent.action_dim
        return [
            {
                "engine": s.engine,
                "seed": s.seed,
                "episode": s.episode,
                "actions": torch.from_numpy(np.asarray(s.actions, np.float32).reshape(-1, dim)),
            }
            for s in self._slots
        ]

    def _restore_slots(self, ckpt: dict[str, Any], path: Path) -> None:
        envs: list[dict[str, Any]] | None = ckpt.get("envs")
        workers = self.vector.resumes_mid_episode
        if envs is None and not workers:
            # Taken at an episode end (or the run's last step): the resume starts the next
            # episode, the one the completed-episode count names.
            self.episodes_started = int(ckpt["counters"]["episode"])
            return
        if envs is None or not workers or len(envs) != self.config.num_envs:
            made = f"{len(envs)} env workers" if envs is not None else "the env in-process"
            raise ValueError(
                f"{path} was made with {made}; resume it with the same TrainConfig.num_envs "
                f"and async_envs (got num_envs={self.config.num_envs}, "
                f"async_envs={self.config.async_envs})"
            )
        self._slots = [
            _Slot(
                engine=int(e["engine"]),
                seed=int(e["seed"]),
                episode=int(e["episode"]),
                actions=list(e["actions"].numpy()),
            )
            for e in envs
        ]
        self.episodes_started = int(ckpt["counters"]["episodes_started"])

    def _restore(self, ckpt: dict[str, Any], path: Path) -> None:
        self._restore_slots(ckpt, path)
        self.agent.load_state_dict(ckpt["agent"])
        counters = ckpt["counters"]
        self.step, self.episode = int(counters["step"]), int(counters["episode"])
        self.last_checkpoint_step = int(counters["last_checkpoint_step"])
        restore_rng_state(ckpt["rng"])
        self.rng.bit_generator.state = ckpt["rng"]["explore"]
        self.recent.extend(ckpt.get("recent_episodes", []))
        self.tracker.load_state_dict(ckpt.get("tracker", {"sum": {}, "count": {}}))
        if ckpt.get("replay_file"):
            self._replay_holds_starts = "envs" in ckpt
            self.replay.load(path.parent / ckpt["replay_file"])
            if len(self.replay) != ckpt["replay_len"]:
                raise ValueError(f"{ckpt['replay_file']} does not belong to {path}")
        elif self.step >= self.config.random_steps:
            print(
                "warning: checkpoint has no replay buffer; it refills from scratch", file=sys.stderr
            )
