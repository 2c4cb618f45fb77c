"""DrQ-SAC learns a small image task whose answer is only visible in the tactile image.

On ``FakeTactileSign-v0`` (see ``fake_envs``) a random policy scores 50 % (return 4 of 8). The
task is solved when the deterministic policy answers >= 90 % of the steps right. Measured on the
shared 2-core CPU: both encoders solve it by step 400 (200 updates); the test takes ~40 s-2 min
for EF and ~6-15 min for CSCA, depending on machine load. EF also learns it with the encoder
in bfloat16 (``precision='bf16'``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_agent_drq import tiny_config

from agents.training import Trainer

EPISODE_LENGTH = 8


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def learn(encoder: str, out: Path, total_steps: int, **overrides: object) -> dict[str, float]:
    config = tiny_config(
        out,
        encoder=encoder,
        hidden_dim=256,
        batch_size=32,
        random_steps=200,
        total_steps=total_steps,
        replay_capacity=5_000,
        log_every=100,
        checkpoint_every=10**9,
        save_replay=False,
        seed=0,
        **overrides,
    )
    trainer = Trainer(config)
    try:
        trainer.train()
        return trainer.evaluate(episodes=20)
    finally:
        trainer.close()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("encoder", "steps", "precision"),
    [("ef", 600, "fp32"), ("csca", 600, "fp32"), ("ef", 600, "bf16")],
)
def test_drq_sac_reads_the_tactile_image(
    encoder: str, steps: int, precision: str, tmp_path: Path
) -> None:
    result = learn(encoder, tmp_path, total_steps=steps, precision=precision)
    assert result["mean_return"] >= 0.9 * EPISODE_LENGTH, result
    assert result["success_rate"] >= 0.9, result
