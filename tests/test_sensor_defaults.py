"""Golden observations, bit for bit, on both engines (hashes from
``tests/golden/make_default_obs.py``): the default sensor tuple reproduces its recorded episode,
and ``default_sensors(gel_model="proximity")`` (the paper's image) still reproduces the
observations recorded before sensors became plug-ins.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

import tactile_core as tc
from tactile_core.sensors import GelDepthSpec, ProprioSpec, SegmentationSpec

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from make_default_obs import GOLDEN, PAPER, PAPER_GOLDEN, run_episode

RECORD = json.loads(GOLDEN.read_text())
PAPER_RECORD = json.loads(PAPER_GOLDEN.read_text())


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_default_observations_are_bit_identical_to_the_recorded_ones(backend: str) -> None:
    expected = RECORD["steps"][backend]
    got = run_episode(backend)
    assert len(got) == len(expected)
    for step, (g, e) in enumerate(zip(got, expected, strict=True)):
        assert g == e, f"{backend} step {step}: observation hashes differ"


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_the_papers_gel_model_still_gives_the_observations_recorded_before_plugins(
    backend: str,
) -> None:
    expected = PAPER_RECORD["steps"][backend]
    got = run_episode(backend, **PAPER)
    assert len(got) == len(expected)
    for step, (g, e) in enumerate(zip(got, expected, strict=True)):
        assert g == e, f"{backend} step {step}: observation hashes differ"
    # ... and the default tuple is a different image now: its tactile key differs at contact.
    default = RECORD["steps"][backend]
    assert any(d["tactile"] != p["tactile"] for d, p in zip(default, expected, strict=False))


def test_explicit_default_specs_give_the_same_episode() -> None:
    """Names and explicit specs of the default tuple are the same sensors."""
    by_name = run_episode("sapien", sensors=("segmentation", "gel_depth", "proprio"))
    by_spec = run_episode("sapien", sensors=(SegmentationSpec(), GelDepthSpec(), ProprioSpec()))
    assert by_name == by_spec == RECORD["steps"]["sapien"]


def test_default_keys_and_space() -> None:
    env = tc.envs.grasp_env.TactileGraspEnv(backend="sapien", image_size=64)
    assert list(env.observation_space.spaces) == ["proprio", "segmentation", "tactile"]
    env.close()
