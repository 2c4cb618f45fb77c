"""bfloat16 encoder autocast (TrainConfig.precision: its default, checkpoints and resume) and
the layout-free feature flattening."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from fake_envs import TactileSignEnv
from test_agent_drq import (
    _all_state,
    _assert_same,
    _filled_buffer,
    assert_same_checkpoint,
    tiny_config,
)

from agents import DrQSACAgent, TrainConfig, Trainer, load_agent, load_checkpoint
from agents.config import resolve_precision
from encoders import make_encoder
from encoders.base import flatten_features

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_precision_field_is_validated_and_resolved(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(precision="fp16")
    assert resolve_precision("fp32", "cpu") is torch.float32
    assert resolve_precision("bf16", "cpu") is torch.bfloat16
    # "auto" on a CPU: bfloat16 only with native support (AMX tiles or AVX-512 BF16).
    for amx, avx512_bf16, expected in [
        (False, False, torch.float32),
        (True, False, torch.bfloat16),
        (False, True, torch.bfloat16),
    ]:
        monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda v=amx: v, raising=False)
        monkeypatch.setattr(
            torch.cpu, "_is_avx512_bf16_supported", lambda v=avx512_bf16: v, raising=False
        )
        assert resolve_precision("auto", "cpu") is expected, (amx, avx512_bf16)
    monkeypatch.delattr(torch.cpu, "_is_amx_tile_supported")  # a torch without the probes
    monkeypatch.delattr(torch.cpu, "_is_avx512_bf16_supported")
    assert resolve_precision("auto", "cpu") is torch.float32
    with pytest.raises(ValueError, match="precision"):
        resolve_precision("half", "cpu")


def _no_native_bf16(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make ``auto`` resolve as on a CPU without AMX or AVX512-BF16."""
    for probe in ("_is_amx_tile_supported", "_is_avx512_bf16_supported"):
        monkeypatch.setattr(torch.cpu, probe, lambda: False, raising=False)


def test_the_default_is_auto() -> None:
    # tests/test_agent_learning.py checks that every encoder learns its test task in bf16.
    assert TrainConfig().precision == "auto"


@pytest.mark.parametrize("precision", ["fp32", "bf16", "auto"])
def test_resume_is_exact_in_every_precision(precision: str, tmp_path: Path) -> None:
    def trainer(out: str, steps: int, resume: Path | None = None) -> Trainer:
        config = tiny_config(tmp_path / out, precision=precision, total_steps=steps)
        return Trainer(config, resume=resume)

    full = trainer("full", 40)  # 24 updates
    full.train()
    full.close()
    part = trainer("part", 24)  # 8 updates, then 16 more after the resume
    part.train()
    part.close()
    path = tmp_path / "part" / "checkpoint.pt"
    assert load_checkpoint(path)["config"]["precision"] == precision  # stored as given
    resumed = trainer("part", 40, resume=path)
    assert resumed.agent.encoder_dtype is full.agent.encoder_dtype
    resumed.train()
    resumed.close()
    assert resumed.agent.num_updates == full.agent.num_updates == 24
    _assert_same(resumed.agent, full.agent)
    assert_same_checkpoint(load_checkpoint(path), load_checkpoint(tmp_path / "full" / path.name))


def test_a_checkpoint_loads_for_evaluation_whatever_the_precision(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    trainer = Trainer(tiny_config(tmp_path, precision="auto"))  # untrained is enough
    try:
        ckpt = load_checkpoint(trainer.save())
    finally:
        trainer.close()
    env = TactileSignEnv(image_size=64)
    obs, _ = env.reset(seed=0)
    agents = {
        p: load_agent({**ckpt, "config": {**ckpt["config"], "precision": p}}, env, device="cpu")
        for p in ("fp32", "bf16")
    }
    _no_native_bf16(monkeypatch)  # the same checkpoint on a machine without native bf16
    agents["auto elsewhere"] = load_agent(ckpt, env, device="cpu")
    assert agents["auto elsewhere"].encoder_dtype is torch.float32
    assert agents["bf16"].encoder_dtype is torch.bfloat16
    actions = {}
    for name, agent in agents.items():
        _assert_same(agent, agents["fp32"])  # float32 weights whatever the precision
        actions[name] = agent.act(obs, eval=True)
        assert actions[name].dtype == np.float32 and np.all(np.abs(actions[name]) <= 1), name
    assert np.array_equal(actions["auto elsewhere"], actions["fp32"])
    np.testing.assert_allclose(actions["bf16"], actions["fp32"], atol=0.05)


def test_bf16_update_keeps_float32_weights_and_stays_close_to_fp32() -> None:
    env = TactileSignEnv(image_size=64)
    buf = _filled_buffer(env, seed=3)
    batch = buf.sample(8)
    agents = {
        p: DrQSACAgent(env.observation_space, env.action_space, tiny_config(precision=p))
        for p in ("fp32", "bf16")
    }
    assert agents["bf16"].encoder_dtype is torch.bfloat16
    obs, _ = env.reset(seed=0)
    # Same initial weights: the embeddings differ only by bf16 rounding (tanh-bounded, so an
    # absolute tolerance is meaningful).
    with torch.no_grad():
        seg = torch.from_numpy(obs["segmentation"][None])
        tac = torch.from_numpy(obs["tactile"][None])
        prop = torch.from_numpy(obs["proprio"][None])
        fp32 = agents["fp32"]._state(agents["fp32"].encoder, seg, tac, prop)
        bf16 = agents["bf16"]._state(agents["bf16"].encoder, seg, tac, prop)
    assert bf16.dtype == torch.float32
    assert float((fp32 - bf16).abs().max()) < 0.05
    assert not torch.equal(fp32, bf16)  # autocast really ran in bf16
    metrics = {p: a.update(batch) for p, a in agents.items()}
    assert all(np.isfinite(v) for v in metrics["bf16"].values())
    assert metrics["bf16"]["critic_loss"] == pytest.approx(metrics["fp32"]["critic_loss"], rel=0.1)
    for name, tensor in _all_state(agents["bf16"]).items():
        if tensor.is_floating_point():
            assert tensor.dtype == torch.float32, name
    action = agents["bf16"].act(obs)
    assert action.dtype == np.float32 and np.all(np.abs(action) <= 1)


def test_bf16_runs_are_reproducible() -> None:
    env = TactileSignEnv(image_size=64)

    def run() -> list[dict[str, float]]:
        config = tiny_config(seed=4, precision="bf16")
        agent = DrQSACAgent(env.observation_space, env.action_space, config)
        buf = _filled_buffer(env, seed=4)
        return [agent.update(buf.sample(8)) for _ in range(5)]

    assert run() == run()


@pytest.mark.parametrize("name", ["ef", "lf", "so", "csca"])
def test_flattened_features_do_not_depend_on_memory_layout(name: str) -> None:
    torch.manual_seed(0)
    encoder = make_encoder(name, image_size=64)
    seg = torch.randint(0, 3, (2, 1, 64, 64), dtype=torch.uint8)
    tac = torch.randint(0, 256, (2, 1, 64, 64), dtype=torch.uint8)
    with torch.no_grad():
        default = encoder(seg, tac)
        encoder.to(memory_format=torch.channels_last)
        channels_last = encoder(seg, tac)
    assert torch.allclose(default, channels_last, atol=1e-5)


def test_flatten_features_order_is_row_column_channel() -> None:
    x = torch.arange(2 * 3 * 4 * 5, dtype=torch.float32).reshape(2, 3, 4, 5)
    expected = x.permute(0, 2, 3, 1).reshape(2, -1)
    assert torch.equal(flatten_features(x), expected)
    assert torch.equal(flatten_features(x.contiguous(memory_format=torch.channels_last)), expected)
    # Channels-last input: the flattening is a view, no copy.
    cl = x.contiguous(memory_format=torch.channels_last)
    assert flatten_features(cl).data_ptr() == cl.data_ptr()
