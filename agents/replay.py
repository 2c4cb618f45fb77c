"""Frame-deduplicating ring replay buffer with n-step returns.

Each stored *slot* holds one observation (images as uint8) plus the transition that starts at
it: action, reward, terminated/truncated flags and whether the transition exists. An episode of
``T`` steps fills ``T + 1`` consecutive slots; the next observation of slot ``i`` is slot
``i + 1`` (mod capacity), so every frame is stored once. The last slot of an episode (the
terminal or truncation observation) starts no transition.

Several episodes may be written at once, one per *stream* (``streams=N``: the trainer's N envs,
interleaved step by step); each slot then records the slot of its next observation, and the
walk below follows those links (with one stream the link is always ``i + 1``). The ring still
overwrites the oldest slot first, and a slot's next observation is always newer than the slot,
so a link never points at an overwritten frame of another episode.

n-step targets walk forward from the sampled slot until ``n`` steps, the end of the episode or
the newest (still pending) frame, whichever comes first:

* ``reward`` = sum of ``gamma**k * r_{t+k}`` over the steps taken,
* ``discount`` = ``gamma**m`` for ``m`` steps taken, or 0 if the episode *terminated* inside the
  window (no bootstrap); a *truncated* episode still bootstraps from its last observation.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from gymnasium import spaces

__all__ = [
    "Batch",
    "ImageBounds",
    "ReplayBuffer",
    "image_keys_of",
    "to_uint8_image",
    "uint8_bounds",
]


def image_keys_of(obs_space: spaces.Dict) -> list[str]:
    """Keys stored as uint8 images: every 3-D Box ``(C, H, W)``, and 4-D uint8 Boxes
    ``(k, C, H, W)`` (frame stacks of uint8 images; for float stacks pass ``image_keys``)."""
    return [
        k
        for k, s in obs_space.spaces.items()
        if isinstance(s, spaces.Box)
        and (len(s.shape) == 3 or (len(s.shape) == 4 and s.dtype == np.uint8))
    ]


#: ``(low, high)`` of a float image space, scalars or arrays broadcasting against its samples.
ImageBounds = tuple[Any, Any]


def uint8_bounds(space: spaces.Box) -> ImageBounds | None:
    """How :func:`to_uint8_image` maps a float image of ``space`` onto 0..255.

    ``None`` (the ``x * 255`` of images in [0, 1]) for integer spaces, float spaces bounded by
    [0, 1] and float spaces with infinite bounds (assumed to be in [0, 1]); otherwise the
    space's ``(low, high)``, so that e.g. depth in metres is quantised over its range.
    """
    if not np.issubdtype(space.dtype, np.floating):
        return None
    low = np.asarray(space.low, dtype=np.float32)
    high = np.asarray(space.high, dtype=np.float32)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        return None
    if np.all(low == 0.0) and np.all(high == 1.0):
        return None
    if np.all(low == low.flat[0]) and np.all(high == high.flat[0]):
        return low.flat[0], high.flat[0]  # float32 scalars: one pass over the image
    return low, high


def to_uint8_image(x: np.ndarray, bounds: ImageBounds | None = None) -> np.ndarray:
    """uint8 images pass through; float images are rounded to uint8: ``x * 255`` (images in
    [0, 1]), or with ``bounds = (low, high)`` ``(x - low) / (high - low) * 255`` (see
    :func:`uint8_bounds`); other integer images (labels) are clipped to 0..255."""
    x = np.asarray(x)
    if x.dtype == np.uint8:
        return x
    if np.issubdtype(x.dtype, np.floating):
        if bounds is not None:
            low, high = bounds
            x = (x - low) / (high - low)
        return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)
    return np.clip(x, 0, 255).astype(np.uint8)  # other integer label images


@dataclass
class Batch:
    """A sampled minibatch (numpy; the agent moves it to torch).

    Attributes:
        obs / next_obs: dict of ``(B, ...)`` arrays (images uint8, vectors float32).
        action: ``(B, A)`` float32.
        reward: ``(B,)`` float32 n-step discounted return (the reward when ``n_step == 1``).
        discount: ``(B,)`` float32 bootstrap factor ``gamma**m`` or 0 after a termination.
        step_reward: ``(B,)`` float32 immediate reward ``r_t`` (for the batch-reward metric).
    """

    obs: dict[str, np.ndarray]
    action: np.ndarray
    reward: np.ndarray
    discount: np.ndarray
    next_obs: dict[str, np.ndarray]
    step_reward: np.ndarray


class ReplayBuffer:
    """Capacity-bounded ring of observation slots; see the module docstring for the layout.

    Args:
        obs_space: the environment's Dict observation space.
        action_dim: size of the (flat) action vector.
        capacity: number of slots (= transitions + one per episode).
        n_step: length of the n-step return.
        gamma: discount used for the n-step return.
        seed: seed of the buffer's own numpy Generator (sampling order).
        image_keys: keys stored as uint8 images (float ones quantised by
            :func:`uint8_bounds`); default :func:`image_keys_of`. Other keys are stored as
            float32. Frame stacks are stored as the env gives them.
        streams: episodes written concurrently (``stream=`` of :meth:`start_episode` and
            :meth:`add`); each stream's open frame must survive until its next step, so with
            several streams ``capacity`` must exceed ``2 * streams`` (a stream writes at most
            two frames, a terminal and a reset observation, per step of the others).
    """

    def __init__(
        self,
        obs_space: spaces.Dict,
        action_dim: int,
        capacity: int,
        n_step: int = 1,
        gamma: float = 0.99,
        seed: int = 0,
        image_keys: Sequence[str] | None = None,
        streams: int = 1,
    ) -> None:
        if not isinstance(obs_space, spaces.Dict):
            raise ValueError(f"obs_space must be a gymnasium Dict space, got {type(obs_space)}")
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        if n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {n_step}")
        if streams < 1 or (streams > 1 and capacity <= 2 * streams):
            raise ValueError(
                f"streams must be >= 1, and capacity > 2 * streams when > 1; got streams="
                f"{streams}, capacity={capacity}"
            )
        self.capacity = int(capacity)
        self.n_step = int(n_step)
        self.gamma = float(gamma)
        if image_keys is None:
            image_keys = image_keys_of(obs_space)
        for key in image_keys:
            if not isinstance(obs_space.spaces.get(key), spaces.Box):
                raise ValueError(
                    f"image_keys: {key!r} is not a Box of the observation space; it has "
                    f"{sorted(obs_space.spaces)}"
                )
        self.image_keys = list(image_keys)
        # Checked above: every image key is a Box.
        self._bounds = {k: uint8_bounds(cast(spaces.Box, obs_space[k])) for k in self.image_keys}
        self.rng = np.random.default_rng(seed)
        self.obs: dict[str, np.ndarray] = {}
        for key, space in obs_space.spaces.items():
            if space.shape is None:
                raise ValueError(f"obs_space[{key!r}] has no fixed shape ({space})")
            dtype = np.uint8 if key in self.image_keys else np.float32
            self.obs[key] = np.zeros((self.capacity, *space.shape), dtype=dtype)
        self.action = np.zeros((self.capacity, action_dim), dtype=np.float32)
        self.reward = np.zeros(self.capacity, dtype=np.float32)
        self.terminated = np.zeros(self.capacity, dtype=bool)
        self.truncated = np.zeros(self.capacity, dtype=bool)
        self.valid = np.zeros(self.capacity, dtype=bool)  # slot starts a stored transition
        # Slot of each slot's next observation; i + 1 everywhere while there is one stream.
        self.next_slot = (np.arange(self.capacity, dtype=np.int64) + 1) % self.capacity
        self._head = -1  # slot of the newest frame
        self._size = 0  # slots written so far (<= capacity)
        self._num_valid = 0
        self._cursor = [-1] * streams  # slot of each stream's newest frame
        self._open = [False] * streams  # each stream's episode awaits its next step

    @property
    def streams(self) -> int:
        """Episodes that can be written concurrently."""
        return len(self._open)

    # --- writing -------------------------------------------------------------------------------

    def start_episode(self, obs: dict[str, np.ndarray], stream: int = 0) -> None:
        """Store the first observation of an episode (the one returned by ``env.reset``)."""
        self._check_stream(stream)
        self._cursor[stream] = self._write_frame(obs)
        self._open[stream] = True

    def add(
        self,
        action: np.ndarray,
        reward: float,
        next_obs: dict[str, np.ndarray],
        terminated: bool,
        truncated: bool,
        stream: int = 0,
    ) -> None:
        """Store one step of ``stream``: the action taken at its newest frame and what it led
        to."""
        self._check_stream(stream)
        if not self._open[stream]:
            raise RuntimeError("call start_episode(obs) before add() and after an episode ends")
        h = self._cursor[stream]
        self.action[h] = np.asarray(action, dtype=np.float32).reshape(-1)
        self.reward[h] = reward
        self.terminated[h] = terminated
        self.truncated[h] = truncated
        self.valid[h] = True
        self._num_valid += 1
        nxt = self._write_frame(next_obs)
        self.next_slot[h] = nxt
        self._cursor[stream] = nxt
        self._open[stream] = not (terminated or truncated)

    def _check_stream(self, stream: int) -> None:
        if not 0 <= stream < len(self._open):
            raise ValueError(f"stream={stream} is not in [0, {len(self._open) - 1}]")

    def _write_frame(self, obs: dict[str, np.ndarray]) -> int:
        h = (self._head + 1) % self.capacity
        if self.valid[h]:  # overwriting the oldest transition
            self._num_valid -= 1
        self.valid[h] = False  # pending until its action arrives
        for key, store in self.obs.items():
            if key not in obs:
                raise ValueError(f"observation lacks key {key!r} (has {sorted(obs)})")
            if key in self._bounds:
                value = to_uint8_image(obs[key], self._bounds[key])
            else:
                value = obs[key]
            store[h] = value
        self._head = h
        self._size = min(self._size + 1, self.capacity)
        return h

    # --- reading -------------------------------------------------------------------------------

    def __len__(self) -> int:
        """Number of transitions that can be sampled."""
        return self._num_valid

    @property
    def nbytes(self) -> int:
        """Bytes held by the storage arrays."""
        arrays = [*self.obs.values(), self.action, self.reward, self.terminated]
        arrays += [self.truncated, self.valid]
        return int(sum(a.nbytes for a in arrays))

    def sample_indices(self, batch_size: int) -> np.ndarray:
        """Uniform slots that start a transition (rejection sampling: few slots are invalid)."""
        if self._num_valid == 0:
            raise RuntimeError("the replay buffer holds no transition yet")
        picked: list[np.ndarray] = []
        missing = batch_size
        while missing > 0:
            cand = self.rng.integers(0, self._size, size=max(2 * missing, 8))
            cand = cand[self.valid[cand]][:missing]
            picked.append(cand)
            missing -= len(cand)
        return np.concatenate(picked)

    def sample(self, batch_size: int) -> Batch:
        """A uniform minibatch of n-step transitions."""
        return self.gather(self.sample_indices(batch_size))

    def gather(self, idx: np.ndarray) -> Batch:
        """The n-step transitions starting at slots ``idx`` (each must be ``valid``)."""
        idx = np.asarray(idx, dtype=np.int64)
        ret = np.zeros(len(idx), dtype=np.float32)
        disc = np.ones(len(idx), dtype=np.float32)
        nxt = idx.copy()
        ended_by_termination = np.zeros(len(idx), dtype=bool)
        alive = np.ones(len(idx), dtype=bool)
        j = idx
        for _ in range(self.n_step):
            # The walk stops at the episode end or at the newest (pending, invalid) frame.
            step = alive & self.valid[j]
            ret += np.where(step, disc * self.reward[j], 0.0).astype(np.float32)
            disc = np.where(step, disc * self.gamma, disc).astype(np.float32)
            nxt = np.where(step, self.next_slot[j], nxt)
            ended_by_termination |= step & self.terminated[j]
            alive = step & ~self.terminated[j] & ~self.truncated[j]
            j = self.next_slot[j]
        discount = np.where(ended_by_termination, 0.0, disc).astype(np.float32)
        obs = {k: v[idx] for k, v in self.obs.items()}
        next_obs = {k: v[nxt] for k, v in self.obs.items()}
        return Batch(
            obs=obs,
            action=self.action[idx],
            reward=ret,
            discount=discount,
            next_obs=next_obs,
            step_reward=self.reward[idx],
        )

    # --- persistence ---------------------------------------------------------------------------

    def _meta(self) -> dict[str, Any]:
        return {
            "format": "tactile-replay",
            "version": 1,
            "capacity": self.capacity,
            "n_step": self.n_step,
            "gamma": self.gamma,
            "head": self._head,
            "size": self._size,
            "num_valid": self._num_valid,
            "episode_open": self._open[0],
            "cursors": self._cursor,
            "open": self._open,
            "keys": list(self.obs),
            "rng": self.rng.bit_generator.state,
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the filled part of the buffer and its RNG state to ``path`` (npz, atomic)."""
        path = Path(path)
        n = self._size
        # Any values: savez's **kwds would otherwise be checked against its allow_pickle: bool.
        arrays: dict[str, Any] = {f"obs.{k}": v[:n] for k, v in self.obs.items()}
        arrays.update(
            action=self.action[:n],
            reward=self.reward[:n],
            terminated=self.terminated[:n],
            truncated=self.truncated[:n],
            valid=self.valid[:n],
            next_slot=self.next_slot[:n],
            meta=np.array(json.dumps(self._meta())),
        )
        from tactile_core.base.atomic import atomic_write  # lazy: keeps `import agents` light

        try:
            with atomic_write(path) as fh:  # a file object: np.savez would append ".npz"
                np.savez(fh, **arrays)
        except OSError as exc:  # a full disk: name the file (the old one is kept)
            raise OSError(
                exc.errno, f"cannot write replay buffer {path}: {exc.strerror or exc}"
            ) from exc

    def load(self, path: str | os.PathLike[str]) -> None:
        """Restore a buffer written by :meth:`save` into this (same-shaped) buffer."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                arrays = {k: data[k] for k in data.files if k != "meta"}
        except Exception as exc:  # zip/format errors: report as a bad file, not a crash
            raise ValueError(f"{path} is not a readable replay buffer file: {exc}") from exc
        if meta.get("format") != "tactile-replay":
            raise ValueError(f"{path} is not a tactile replay buffer file")
        if meta["capacity"] != self.capacity or meta["keys"] != list(self.obs):
            raise ValueError(
                f"{path}: replay layout (capacity {meta['capacity']}, keys {meta['keys']}) "
                f"does not match this buffer (capacity {self.capacity}, keys {list(self.obs)})"
            )
        n = meta["size"]
        for key, store in self.obs.items():
            src = arrays[f"obs.{key}"]
            if src.shape[1:] != store.shape[1:]:
                raise ValueError(
                    f"{path}: {key} has shape {src.shape[1:]}, expected {store.shape[1:]}"
                )
            store[:n] = src
        # Files written before streams existed have one stream: links i -> i + 1.
        cursors = meta.get("cursors", [meta["head"]])
        if len(cursors) != self.streams:
            raise ValueError(
                f"{path}: written with {len(cursors)} streams, this buffer has {self.streams}"
            )
        for name in ("action", "reward", "terminated", "truncated", "valid", "next_slot"):
            if name in arrays:
                getattr(self, name)[:n] = arrays[name]
        self.n_step, self.gamma = meta["n_step"], meta["gamma"]
        self._head, self._size = meta["head"], n
        self._num_valid = meta["num_valid"]
        self._cursor = list(cursors)
        self._open = list(meta.get("open", [meta["episode_open"]]))
        self.rng.bit_generator.state = meta["rng"]
