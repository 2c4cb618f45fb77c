"""DrQ-SAC learns a small image task whose answer is only visible in one image.

On ``FakeTactileSign-v0`` (see ``fake_envs``) the answer is only in the tactile image; on
``FakeSegmentationSign-v0`` only in the segmentation image, the one the segmentation-only
encoder (``so``, which ignores the tactile image) reads. A random policy scores 50 % (return 4
of 8); the task is solved when the deterministic policy answers >= 90 % of the steps right.

Every registered encoder is checked with its encoder in bfloat16 (``precision='bf16'``, what the
default ``precision='auto'`` picks on CPUs with native bfloat16), EF and CSCA in float32 too.
Each case runs twice the updates its policy needed here to first reach 100 % (evaluated every 50
steps after the 200 random ones). Measured on the shared 2-core CPU (a benchmark sweep on both
cores, one torch thread, AMX bfloat16):

====== ============ ========= ===================== ================ =======
 enc.   task         prec.     solved at step        steps (updates)  time
====== ============ ========= ===================== ================ =======
 EF     tactile      fp32      350                   500 (300)        39 s
 EF     tactile      bf16      350                   500 (300)        25 s
 LF     tactile      bf16      350                   500 (300)        44 s
 CSCA   tactile      fp32      400                   600 (400)        169 s
 CSCA   tactile      bf16      400                   600 (400)        145 s
 SO     segment.     bf16      300                   400 (200)        17 s
====== ============ ========= ===================== ================ =======

Every case ends at return 8.0 of 8, success 100 %. SO on the tactile task stays at chance (return
3.9, success 0 % after 600 steps): the segmentation task is what makes its check possible.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fake_envs import ENV_ID, SEGMENTATION_ENV_ID
from test_agent_drq import tiny_config

from agents.training import Trainer
from encoders.registry import available_encoders, encoder_class

EPISODE_LENGTH = 8

#: (encoder, env id, precision, env steps): every encoder on a task whose answer is in an image
#: it reads; the steps give twice the updates (after the 200 random steps) it needed here.
CASES = [
    ("ef", ENV_ID, "fp32", 500),
    ("csca", ENV_ID, "fp32", 600),
    ("lf", ENV_ID, "fp32", 500),
    ("so", SEGMENTATION_ENV_ID, "fp32", 400),
    ("ef", ENV_ID, "bf16", 500),
    ("csca", ENV_ID, "bf16", 600),
    ("lf", ENV_ID, "bf16", 500),
    ("so", SEGMENTATION_ENV_ID, "bf16", 400),
]

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def learn(
    encoder: str, out: Path, total_steps: int, env_id: str = ENV_ID, **overrides: object
) -> dict[str, float]:
    config = tiny_config(
        out,
        env_id=env_id,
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


def test_every_built_in_encoder_has_a_bf16_case_it_can_solve() -> None:
    """Fast guard: a newly registered encoder needs a learning case; one that ignores the
    tactile image must get the task whose answer is in the segmentation image."""
    built_in = {
        n for n in available_encoders() if encoder_class(n).__module__.startswith("encoders.")
    }
    bf16 = {encoder: env_id for encoder, env_id, precision, _ in CASES if precision == "bf16"}
    assert built_in <= set(bf16), sorted(built_in - set(bf16))
    for encoder, env_id in bf16.items():
        expected = ENV_ID if encoder_class(encoder).uses_tactile else SEGMENTATION_ENV_ID
        assert env_id == expected, encoder


#: Cases left to the nightly tier: CI has every encoder learn once in fp32 (the precision
#: ``auto`` gives on CPUs without native bfloat16; emulated, an LF run in bf16 took 11 min of
#: CI's 25); the bf16 repeats of every encoder run nightly, and the default suite checks the
#: bf16 path itself (tests/test_agent_precision.py).
NIGHTLY_CASES = {(encoder, "bf16") for encoder in ("ef", "csca", "lf", "so")}


@pytest.mark.parametrize(
    ("encoder", "env_id", "precision", "steps"),
    [
        pytest.param(
            *case,
            marks=pytest.mark.nightly if (case[0], case[2]) in NIGHTLY_CASES else pytest.mark.slow,
        )
        for case in CASES
    ],
)
def test_drq_sac_reads_the_image_with_the_answer(
    encoder: str, env_id: str, precision: str, steps: int, tmp_path: Path
) -> None:
    result = learn(encoder, tmp_path, total_steps=steps, env_id=env_id, precision=precision)
    assert result["mean_return"] >= 0.9 * EPISODE_LENGTH, result
    assert result["success_rate"] >= 0.9, result
