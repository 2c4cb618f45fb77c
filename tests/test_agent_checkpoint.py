"""Checkpoints are verified before they are trusted, and a failed write leaves nothing behind.

- a byte flipped inside a tensor is refused at load (the zip archive's stored CRC-32s), naming
  the damaged member; ``torch.load`` alone accepts it;
- non-finite agent weights, a directory, malformed resume counters or RNG states are refused
  with a ``ValueError`` naming the checkpoint;
- a full disk (ENOSPC) during a checkpoint write raises ``OSError`` naming the checkpoint, keeps
  the old one, and leaves no temporary or orphan replay file; the training command line says so
  in one line with exit code 2.
"""

from __future__ import annotations

import errno
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from fake_envs import ENV_ID

from agents import TrainConfig, Trainer, load_checkpoint, save_checkpoint
from agents.checkpoint import capture_rng_state, check_resume_state
from agents.train import main as train_main

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _payload(**agent: torch.Tensor) -> dict[str, Any]:
    """A small, complete checkpoint payload (the agent a dict of tensors)."""
    return {
        "encoder": "ef",
        "config": {},
        "agent": {"actor": dict(agent), "num_updates": 3},
        "counters": {"step": 5, "episode": 1, "last_checkpoint_step": 5, "updates": 3},
        "rng": {**capture_rng_state(), "explore": np.random.default_rng(0).bit_generator.state},
    }


def flip_a_byte_inside(path: Path, member_suffix: str = "data/0", offset: int = 100) -> None:
    """Flip one bit of one byte inside the stored data of the archive member ``*member_suffix``."""
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        info = next(i for i in archive.infolist() if i.filename.endswith(member_suffix))
    header = raw[info.header_offset : info.header_offset + 30]
    name_len = int.from_bytes(header[26:28], "little")
    extra_len = int.from_bytes(header[28:30], "little")
    raw[info.header_offset + 30 + name_len + extra_len + offset] ^= 0x01
    path.write_bytes(bytes(raw))


def test_a_flipped_byte_inside_a_tensor_is_refused_naming_the_member(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "ckpt.pt", _payload(weight=torch.randn(1000)))
    assert load_checkpoint(path)["agent"]["actor"]["weight"].shape == (1000,)
    flip_a_byte_inside(path)
    torch.load(path, weights_only=True)  # torch itself does not notice
    with pytest.raises(ValueError, match=r"ckpt.pt is damaged: member '.*data/0' does not match"):
        load_checkpoint(path)


def test_non_finite_weights_are_refused_at_load_naming_the_checkpoint(tmp_path: Path) -> None:
    weight = torch.zeros(4, 4)
    weight[1, 2] = float("nan")
    path = save_checkpoint(tmp_path / "nan.pt", _payload(weight=weight))
    with pytest.raises(ValueError, match=r"nan.pt holds non-finite weights .*'weight'"):
        load_checkpoint(path)
    weight[1, 2] = float("inf")
    save_checkpoint(path, _payload(weight=weight))
    with pytest.raises(ValueError, match="non-finite weights"):
        load_checkpoint(path)


def test_a_directory_is_reported_as_a_directory(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="is a directory, not a checkpoint file"):
        load_checkpoint(tmp_path)


def _bad_counters(data: dict[str, Any]) -> None:
    del data["counters"]["step"]


MALFORMED = {
    "counters-missing-step": (_bad_counters, r"counters lack 'step'"),
    "counters-str": (
        lambda d: d["counters"].update(episode="1"),
        r"counters\['episode'\] must be an int >= 0",
    ),
    "counters-not-dict": (lambda d: d.update(counters=[5]), "'counters' must be a dict"),
    "rng-torch-size": (
        lambda d: d["rng"].update(torch=torch.zeros(10, dtype=torch.uint8)),
        r"rng\['torch'\] is not a valid RNG state: ValueError: expected shape",
    ),
    "rng-numpy-short": (
        lambda d: d["rng"].update(numpy=d["rng"]["numpy"][:3]),
        r"rng\['numpy'\] is not a valid RNG state",
    ),
    "rng-python-garbage": (
        lambda d: d["rng"].update(python=[3, [1, 2], None]),
        r"rng\['python'\] is not a valid RNG state",
    ),
    "rng-explore-other-generator": (
        lambda d: d["rng"].update(explore={"bit_generator": "MT19937", "state": {}}),
        r"rng\['explore'\] is not a valid RNG state",
    ),
    "rng-missing": (lambda d: d["rng"].pop("explore"), "rng lacks the 'explore' state"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_resume_state_is_refused_naming_the_entry(case: str, tmp_path: Path) -> None:
    data = _payload(weight=torch.zeros(2))
    check_resume_state(data, "good.pt")  # the unedited state passes
    edit, match = MALFORMED[case]
    edit(data)
    with pytest.raises(ValueError, match=f"checkpoint bad.pt: .*{match}"):
        check_resume_state(data, "bad.pt")


def _enospc_for(name_part: str, monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Make the disk 'fill up' when a file whose name contains ``name_part`` is flushed to it
    (os.fsync raises ENOSPC, as a full disk does at the latest there); returns the names hit."""
    real_fsync, hit = os.fsync, []

    def fsync(fd: int) -> None:
        name = os.readlink(f"/proc/self/fd/{fd}")
        if name_part in os.path.basename(name):
            hit.append(name)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return hit


def tiny_config(out: Path, **overrides: Any) -> TrainConfig:
    """A seconds-fast run on the fake env that writes its replay buffer with each checkpoint."""
    base: dict[str, Any] = dict(
        env_id=ENV_ID, env_module="", image_size=64, pad=4, encoder="ef", hidden_dim=32,
        batch_size=8, random_steps=16, total_steps=16, replay_capacity=200, eval_every=0,
        log_every=8, checkpoint_every=16, tensorboard=False, progress=False, device="cpu",
        out=str(out), save_replay=True,
    )  # fmt: skip
    base.update(overrides)
    return TrainConfig(**base)


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd")
def test_a_full_disk_during_a_checkpoint_write_leaves_no_orphan(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    trainer = Trainer(tiny_config(tmp_path / "run"))
    try:
        trainer.train()  # writes checkpoint.pt and its replay file at step 16
        before = {p.name: p.read_bytes() for p in (tmp_path / "run").glob("checkpoint*")}
        assert len(before) == 2, sorted(before)
        trainer.step += 8  # a later checkpoint: a replay file of another name
        hit = _enospc_for("checkpoint.pt", monkeypatch)
        with pytest.raises(OSError, match=r"cannot write checkpoint .*checkpoint.pt: No space"):
            trainer.save()
        assert hit, "the checkpoint write was not reached"
    finally:
        trainer.close()
    after = {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if "checkpoint" in p.name}
    assert after == before  # the old checkpoint and its replay file, nothing new or temporary
    assert not [p.name for p in (tmp_path / "run").iterdir() if p.name.endswith(".tmp")]


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd")
def test_the_train_command_line_reports_a_full_disk_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _enospc_for("checkpoint.pt", monkeypatch)
    flags = "--preset cpu-tiny --encoder ef --total-steps 16 --random-steps 16 --hidden-dim 32"
    args = [*flags.split(), "--checkpoint-every", "16", "--eval-every", "0", "--no-progress"]
    out = tmp_path / "cli"
    with pytest.raises(SystemExit) as exit_info:
        train_main([*args, "--env-id", ENV_ID, "--env-module", "", "--out", str(out)])
    assert exit_info.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and "No space left on device" in lines[0], lines
    assert "cannot write checkpoint" in lines[0] and "checkpoint.pt" in lines[0]
    assert not [p.name for p in out.iterdir() if "checkpoint" in p.name]  # no orphan replay


def test_resume_refuses_malformed_state_before_building_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = _payload(weight=torch.zeros(2))
    data["config"] = tiny_config(tmp_path / "run").to_dict()
    del data["counters"]["step"]
    path = save_checkpoint(tmp_path / "bad.pt", data)
    with pytest.raises(SystemExit) as exit_info:
        train_main(["--resume", str(path)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.pt: counters lack 'step'" in err, err


def test_a_full_disk_during_a_replay_write_names_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from gymnasium import spaces

    from agents.replay import ReplayBuffer

    space = spaces.Dict({"proprio": spaces.Box(-1.0, 1.0, (3,), np.float32)})
    buf = ReplayBuffer(space, 1, capacity=8, n_step=1)
    path = tmp_path / "replay_8.npz"
    buf.save(path)  # the old file, which a failed write must keep
    before = path.read_bytes()
    hit = _enospc_for("replay_8", monkeypatch)
    with pytest.raises(OSError, match=r"cannot write replay buffer .*replay_8\.npz") as info:
        buf.save(path)
    assert hit and info.value.errno == errno.ENOSPC
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replay_8.npz"]  # no temporary left
