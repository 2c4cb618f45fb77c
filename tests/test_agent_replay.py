"""Replay buffer: frame bookkeeping across episode ends, n-step targets, ring wrap, memory."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from agents.replay import ReplayBuffer

GAMMA = 0.9


def _space(size: int = 4, float_tactile: bool = False) -> spaces.Dict:
    tac = (
        spaces.Box(0.0, 1.0, (1, size, size), np.float32)
        if float_tactile
        else spaces.Box(0, 255, (1, size, size), np.uint8)
    )
    return spaces.Dict(
        {
            "segmentation": spaces.Box(0, 2, (1, size, size), np.uint8),
            "tactile": tac,
            "proprio": spaces.Box(-np.inf, np.inf, (7,), np.float32),
        }
    )


def _frame(frame_id: int, episode: int, t: int, size: int = 4) -> dict[str, np.ndarray]:
    """An observation that names itself: proprio = (frame id, episode, step, ...)."""
    proprio = np.zeros(7, np.float32)
    proprio[:3] = frame_id, episode, t
    return {
        "segmentation": np.full((1, size, size), frame_id % 3, np.uint8),
        "tactile": np.full((1, size, size), frame_id % 256, np.uint8),
        "proprio": proprio,
    }


def _fill(buf: ReplayBuffer, episodes: list[tuple[int, str]]) -> list[dict]:
    """Write episodes given as (length, end) with end in {"term", "trunc", "open"}.

    Rewards are ``100 * episode + t`` so that sums identify the steps. Returns one record per
    transition with the reference n-step target computed the slow, obvious way.
    """
    frame_id = 0
    records = []
    for e, (length, end) in enumerate(episodes):
        ids = list(range(frame_id, frame_id + length + 1))
        rewards = [100.0 * e + t for t in range(length)]
        buf.start_episode(_frame(ids[0], e, 0))
        for t in range(length):
            last = t == length - 1
            buf.add(
                np.array([t / 10], np.float32),
                rewards[t],
                _frame(ids[t + 1], e, t + 1),
                terminated=last and end == "term",
                truncated=last and end == "trunc",
            )
        for t in range(length):
            m = min(buf.n_step, length - t)
            ret = sum(GAMMA**k * rewards[t + k] for k in range(m))
            disc = 0.0 if (end == "term" and t + m == length) else GAMMA**m
            records.append(
                {"id": ids[t], "next_id": ids[t + m], "ret": ret, "disc": disc, "r": rewards[t]}
            )
        frame_id += length + 1
    return records


def _check(buf: ReplayBuffer, records: list[dict]) -> None:
    by_id = {r["id"]: r for r in records}
    idx = np.flatnonzero(buf.valid)
    batch = buf.gather(idx)
    assert len(idx) == len(buf) == len(records)
    for i in range(len(idx)):
        rec = by_id[int(batch.obs["proprio"][i, 0])]
        assert batch.next_obs["proprio"][i, 0] == rec["next_id"]
        assert batch.next_obs["tactile"][i].max() == rec["next_id"] % 256
        assert batch.reward[i] == pytest.approx(rec["ret"], rel=1e-6)
        assert batch.discount[i] == pytest.approx(rec["disc"], rel=1e-6)
        assert batch.step_reward[i] == rec["r"]


@pytest.mark.parametrize("n_step", [1, 3])
def test_next_obs_and_nstep_across_episode_ends(n_step: int) -> None:
    buf = ReplayBuffer(_space(), 1, capacity=100, n_step=n_step, gamma=GAMMA)
    records = _fill(buf, [(5, "trunc"), (4, "term"), (2, "term"), (1, "trunc"), (6, "term")])
    _check(buf, records)


def test_last_transition_points_to_terminal_observation_not_next_reset() -> None:
    buf = ReplayBuffer(_space(), 1, capacity=50, n_step=1, gamma=GAMMA)
    _fill(buf, [(3, "term"), (3, "trunc")])
    batch = buf.gather(np.flatnonzero(buf.valid))
    ends = {
        int(o): int(n)
        for o, n in zip(batch.obs["proprio"][:, 0], batch.next_obs["proprio"][:, 0], strict=True)
    }
    # Episode 0 frames 0..3 (3 = its terminal obs); episode 1 starts with frame 4.
    assert ends[2] == 3 and 3 not in ends  # the terminal observation starts no transition
    assert ends[6] == 7
    assert batch.discount[list(ends).index(2)] == 0.0  # termination: no bootstrap
    assert batch.discount[list(ends).index(6)] == pytest.approx(GAMMA)  # truncation: bootstrap


def test_nstep_window_stops_at_pending_frame_of_running_episode() -> None:
    buf = ReplayBuffer(_space(), 1, capacity=50, n_step=3, gamma=GAMMA)
    buf.start_episode(_frame(0, 0, 0))
    for t in range(2):  # two steps of a still-running episode
        buf.add(np.zeros(1), 1.0, _frame(t + 1, 0, t + 1), False, False)
    batch = buf.gather(np.array([0, 1]))
    # Only 2 and 1 steps are known so far: bootstrap from the newest frame with gamma^m.
    np.testing.assert_allclose(batch.reward, [1 + GAMMA, 1.0])
    np.testing.assert_allclose(batch.discount, [GAMMA**2, GAMMA])
    np.testing.assert_array_equal(batch.next_obs["proprio"][:, 0], [2, 2])


def test_ring_wrap_keeps_consistent_transitions() -> None:
    cap = 23
    buf = ReplayBuffer(_space(), 1, capacity=cap, n_step=2, gamma=GAMMA)
    lengths = [(4, "term"), (7, "trunc"), (3, "term"), (5, "trunc"), (6, "term"), (2, "trunc")]
    records = _fill(buf, lengths * 3)
    assert buf._size == cap
    idx = np.flatnonzero(buf.valid)
    batch = buf.gather(idx)
    by_id = {r["id"]: r for r in records}
    for i in range(len(idx)):
        rec = by_id[int(batch.obs["proprio"][i, 0])]
        assert batch.next_obs["proprio"][i, 0] == rec["next_id"]
        assert batch.obs["proprio"][i, 1] == batch.next_obs["proprio"][i, 1]  # same episode
        assert batch.reward[i] == pytest.approx(rec["ret"], rel=1e-6)
        assert batch.discount[i] == pytest.approx(rec["disc"], rel=1e-6)
    # Every frame still stored is a transition start except the episode-final frames.
    assert len(buf) == int(buf.valid.sum()) <= cap - 1


def test_sample_is_seeded_and_only_valid() -> None:
    def draw(seed: int) -> np.ndarray:
        buf = ReplayBuffer(_space(), 1, capacity=64, n_step=1, seed=seed)
        _fill(buf, [(5, "term"), (5, "trunc"), (5, "term")])
        idx = buf.sample_indices(200)
        assert buf.valid[idx].all()
        return idx

    np.testing.assert_array_equal(draw(3), draw(3))
    assert not np.array_equal(draw(3), draw(4))


def test_float_tactile_is_stored_as_uint8() -> None:
    buf = ReplayBuffer(_space(float_tactile=True), 1, capacity=8)
    obs = _frame(0, 0, 0)
    obs["tactile"] = np.full((1, 4, 4), 0.5, np.float32)
    buf.start_episode(obs)
    buf.add(np.zeros(1), 0.0, obs, False, True)
    batch = buf.gather(np.array([0]))
    assert batch.obs["tactile"].dtype == np.uint8
    assert batch.obs["tactile"].max() == 128


def test_save_load_roundtrip(tmp_path) -> None:
    buf = ReplayBuffer(_space(), 1, capacity=30, n_step=2, gamma=GAMMA, seed=1)
    _fill(buf, [(6, "term"), (9, "trunc"), (8, "term"), (4, "open")])
    path = tmp_path / "replay.npz"
    buf.save(path)
    other = ReplayBuffer(_space(), 1, capacity=30, n_step=2, gamma=GAMMA, seed=99)
    other.load(path)
    a, b = buf.sample(16), other.sample(16)
    for key in buf.obs:
        np.testing.assert_array_equal(a.obs[key], b.obs[key])
        np.testing.assert_array_equal(a.next_obs[key], b.next_obs[key])
    np.testing.assert_array_equal(a.discount, b.discount)
    with pytest.raises(ValueError, match="does not match"):
        ReplayBuffer(_space(), 1, capacity=31).load(path)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable replay"):
        other.load(tmp_path / "junk.npz")


def test_memory_100k_transitions_of_two_128px_images() -> None:
    # np.zeros pages are mapped lazily, so this does not touch 3 GB of RAM.
    buf = ReplayBuffer(_space(128), 1, capacity=100_000)
    assert buf.nbytes <= 3.5e9
    assert buf.nbytes / 100_000 < 2 * 128 * 128 + 64  # each frame once, small extras


def test_add_before_start_episode_fails() -> None:
    buf = ReplayBuffer(_space(), 1, capacity=8)
    with pytest.raises(RuntimeError, match="start_episode"):
        buf.add(np.zeros(1), 0.0, _frame(0, 0, 0), False, False)
