"""Golden observations, bit for bit, on both engines (hashes from
``tests/golden/make_default_obs.py``), on each catalogue object of ``basic`` (box and
cylinder): the default sensor tuple reproduces its recorded episodes;
``default_sensors(gel_model="proximity")`` (the paper's image) reproduces its records; and
with the objects rendered from their tetrahedral meshes (``sensing_resolution_m=None``) it
reproduces the episodes of the library before sensors became plug-ins.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

import tactile_core as tc
from tactile_core.sensors import GelDepthSpec, ProprioSpec, SegmentationSpec

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from make_default_obs import (
    DEFAULT_GOLDENS,
    GOLDEN,
    PAPER,
    PAPER_GOLDENS,
    PRE_PLUGIN_GOLDENS,
    pre_plugins_kwargs,
    run_episode,
)

RECORD = json.loads(GOLDEN.read_text())
CASES = [(b, o) for o in ("box", "cylinder") for b in ("pybullet", "sapien")]


def _assert_same_episode(got: list, expected: list, what: str) -> None:
    assert len(got) == len(expected), f"{what}: {len(got)} frames, recorded {len(expected)}"
    for step, (g, e) in enumerate(zip(got, expected, strict=True)):
        differ = sorted(k for k in e if g.get(k) != e[k])
        assert not differ and g.keys() == e.keys(), f"{what} step {step}: {differ} differ"


@pytest.mark.parametrize(("backend", "obj"), CASES)
def test_default_observations_are_bit_identical_to_the_recorded_ones(
    backend: str, obj: str
) -> None:
    episode, path = DEFAULT_GOLDENS[obj]
    expected = json.loads(path.read_text())["steps"][backend]
    _assert_same_episode(run_episode(backend, episode), expected, f"{backend} {obj}")


@pytest.mark.parametrize(("backend", "obj"), CASES)
def test_the_papers_gel_model_reproduces_its_recorded_observations(backend: str, obj: str) -> None:
    episode, path = PAPER_GOLDENS[obj]
    expected = json.loads(path.read_text())["steps"][backend]
    _assert_same_episode(run_episode(backend, episode, **PAPER), expected, f"{backend} {obj}")
    # ... and the default tuple is a different image: its tactile key differs at contact.
    default = json.loads(DEFAULT_GOLDENS[obj][1].read_text())["steps"][backend]
    assert any(d["tactile"] != p["tactile"] for d, p in zip(default, expected, strict=False))


@pytest.mark.parametrize(("backend", "obj"), CASES)
def test_the_papers_gel_on_tetrahedral_surfaces_reproduces_the_library_before_plugins(
    backend: str, obj: str
) -> None:
    episode, path = PRE_PLUGIN_GOLDENS[obj]
    expected = json.loads(path.read_text())["steps"][backend]
    got = run_episode(backend, episode, **pre_plugins_kwargs(obj))
    _assert_same_episode(got, expected, f"{backend} {obj}")
    # On the sensing surfaces the paper's gel is not that library: the touch image differs
    # from the first contact on (the record of today's paper path against this one).
    paper = json.loads(PAPER_GOLDENS[obj][1].read_text())["steps"][backend]
    assert any(p["tactile"] != e["tactile"] for p, e in zip(paper, expected, strict=False))


def test_explicit_default_specs_give_the_same_episode() -> None:
    """Names and explicit specs of the default tuple are the same sensors."""
    by_name = run_episode("sapien", sensors=("segmentation", "gel_depth", "proprio"))
    by_spec = run_episode("sapien", sensors=(SegmentationSpec(), GelDepthSpec(), ProprioSpec()))
    assert by_name == by_spec == RECORD["steps"]["sapien"]


def test_default_keys_and_space() -> None:
    env = tc.envs.grasp_env.TactileGraspEnv(backend="sapien", image_size=64)
    assert list(env.observation_space.spaces) == ["proprio", "segmentation", "tactile"]
    env.close()
