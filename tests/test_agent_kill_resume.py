"""kill -9 a training run at random moments, resume each: weights and logs equal an unbroken run.

One uninterrupted reference run of a tiny config on the fake env (64 steps, 48 updates, a
checkpoint every episode), then 8 runs (20 in the nightly tier) each SIGKILLed after a delay
drawn from a seeded generator, uniform over an unbroken run's duration, and 6 more that SIGKILL
themselves right before or after an ``os.replace`` that commits a checkpoint's replay file or
checkpoint (inside a checkpoint write, where random kills rarely land). Each killed run is
resumed from the checkpoint in its folder (or started again when it died before its first one,
as the grasp sweep does) and must end with the reference's checkpoint (every tensor, counter and
RNG state bit-identical, the process-seeded global Python and numpy RNG states aside), replay
file, train.csv and episode.csv (apart from the wall-clock column ``sps``), TensorBoard scalars
and file names.

Each run forks from a warm fork server (``kill_resume_worker``) instead of starting Python and
torch again. About 1-2 minutes on the shared 2-core CPU; ``-s`` prints where the kills landed.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_agent_drq import assert_same_checkpoint, log_table, tb_scalars, tiny_config

from agents import load_checkpoint
from agents.training import CHECKPOINT_NAME

HERE = Path(__file__).resolve().parent
#: Kills after a random delay: CI's budget, and the nightly tier's (more random moments).
TIMED_KILLS = 8
NIGHTLY_TIMED_KILLS = 20
IN_WRITE_KILLS = 6
TOTAL_STEPS = 64
#: Global RNG states the trainer saves but does not seed: Python's ``random`` reseeds itself in
#: every forked child (``os.register_at_fork``) and numpy's legacy global RNG is seeded from
#: the OS in every fresh interpreter, so two unbroken runs already differ there; no training
#: stream draws from them.
PROCESS_SEEDED = ("rng.python", "rng.numpy")


def _config(out: Path) -> dict[str, Any]:
    # 64 steps, 48 updates. A checkpoint at every episode end (8 steps) and train rows every 5
    # steps, so checkpoints fall between two train rows with update metrics pending.
    return tiny_config(
        out,
        total_steps=TOTAL_STEPS,
        checkpoint_every=8,
        log_every=5,
        tensorboard=True,
        num_threads=1,
        encoder_kwargs={"num_filters": 8},
    ).to_dict()


def _start(ctx: Any, out: Path, kill_at_replace: tuple[int, str] | None = None) -> Any:
    import kill_resume_worker

    proc = ctx.Process(target=kill_resume_worker.run, args=(_config(out), kill_at_replace))
    proc.start()
    return proc


def _finish(ctx: Any, out: Path) -> None:
    proc = _start(ctx, out)
    proc.join(timeout=300)
    assert proc.exitcode == 0, f"run in {out} exited with {proc.exitcode}"


def _state_after_kill(out: Path) -> str:
    """Where the kill landed, from what it left on disk."""
    ckpt = out / CHECKPOINT_NAME
    leftovers = sorted(p.name for p in out.glob("*.tmp"))
    if not ckpt.is_file():
        return f"no checkpoint yet{' +' + ','.join(leftovers) if leftovers else ''}"
    data = load_checkpoint(ckpt)  # a kill never leaves an unloadable checkpoint
    replays = {p.name for p in out.glob("checkpoint-replay-*.npz")} - {data["replay_file"]}
    notes = leftovers + sorted(f"stale {r}" for r in replays)
    return f"checkpoint at step {data['counters']['step']}" + (
        f" +{','.join(notes)}" if notes else ""
    )


def _assert_same_run(ref: Path, run: Path) -> None:
    a, b = load_checkpoint(ref / CHECKPOINT_NAME), load_checkpoint(run / CHECKPOINT_NAME)
    assert_same_checkpoint(a, b, ignore=PROCESS_SEEDED)
    with np.load(ref / a["replay_file"]) as x, np.load(run / b["replay_file"]) as y:
        assert x.files == y.files
        for key in x.files:
            assert np.array_equal(x[key], y[key]), key
    for kind in ("train", "episode"):
        assert log_table(run / f"{kind}.csv") == log_table(ref / f"{kind}.csv"), kind
    reference_tb = tb_scalars(ref)
    assert reference_tb and tb_scalars(run) == reference_tb
    names = {p.name for p in run.iterdir()}
    assert names == {p.name for p in ref.iterdir()}, names  # no tmp or stale replay files


@pytest.mark.parametrize(
    "timed_kills",
    [
        pytest.param(TIMED_KILLS, marks=pytest.mark.slow),
        pytest.param(NIGHTLY_TIMED_KILLS, marks=pytest.mark.nightly),
    ],
)
def test_kill_9_at_random_moments_then_resume_matches_the_unbroken_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, timed_kills: int
) -> None:
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["kill_resume_worker"])
    start = time.perf_counter()
    # The fork server is a fresh `python -c` that (up to Python 3.11 at least) does not get
    # pytest's sys.path: give it this folder, or the preload fails silently.
    path = os.pathsep.join(filter(None, (str(HERE), os.environ.get("PYTHONPATH"))))
    monkeypatch.setenv("PYTHONPATH", path)
    warm_up = ctx.Process(target=time.sleep, args=(0,))  # starts the fork server
    warm_up.start()
    warm_up.join()
    ref = tmp_path / "ref"
    _finish(ctx, ref)
    # A second unbroken run: runs are deterministic at all, and its (warm) duration is the
    # span the kill delays are drawn from.
    t0 = time.perf_counter()
    _finish(ctx, tmp_path / "unbroken")
    duration = time.perf_counter() - t0
    _assert_same_run(ref, tmp_path / "unbroken")
    # os.replace calls of an unbroken run: replay file + checkpoint per save.
    saves = TOTAL_STEPS // 8 + 1  # one per episode end, plus the final save
    rng = np.random.default_rng(20240617)
    delays = rng.uniform(0, duration, timed_kills)
    plans: list[tuple[str, Any]] = [("delay", float(d)) for d in delays]
    # Inside the first save (the run dies before it has a checkpoint, or right after its
    # first one) and inside a random later one: before the replay file's commit, before the
    # checkpoint's, after the checkpoint's (old replay file not yet removed).
    for save in (1, int(rng.integers(2, saves + 1))):
        for k, when in ((2 * save - 1, "before"), (2 * save, "before"), (2 * save, "after")):
            plans.append(("replace", (k, when)))
    assert len(plans) == timed_kills + IN_WRITE_KILLS

    landed = []
    for i, (kind, when) in enumerate(plans):
        out = tmp_path / f"run{i:02d}"
        if kind == "delay":
            proc = _start(ctx, out)
            time.sleep(when)
            proc.kill()  # SIGKILL
            proc.join()
        else:
            proc = _start(ctx, out, kill_at_replace=when)
            proc.join(timeout=300)
            assert proc.exitcode == -9, f"{when}: the run was not killed ({proc.exitcode})"
        landed.append(f"{kind} {when}: {_state_after_kill(out)} (exit {proc.exitcode})")
        _finish(ctx, out)
        try:
            _assert_same_run(ref, out)
        except AssertionError as exc:
            raise AssertionError(f"run {i} ({landed[-1]}) differs: {exc}") from exc
    finished = sum(entry.endswith("(exit 0)") for entry in landed)
    print(
        f"\nunbroken run {duration:.2f} s; {len(plans)} kill + resume cycles "
        f"({finished} runs ended before their kill) in {time.perf_counter() - start:.0f} s; "
        "kills landed at:\n  " + "\n  ".join(landed)
    )
