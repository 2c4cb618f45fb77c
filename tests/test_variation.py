"""Per-trial variation: off is exactly off, on gives different seeded episodes, bad ranges are
refused naming the field, and the scripted baseline still lifts both training objects."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tactile_core as tc
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.scene.variation import VARIATIONS, VariationSpec, resolve_variation

BACKENDS = ["pybullet", "sapien"]


def scripted_episode(env: TactileGraspEnv, seed: int | None, steps: int | None = None) -> tuple:
    """Observations of a scripted episode (``steps`` of it, or to the end) and its last info."""
    obs, info = env.reset(seed=seed)
    frames = [obs]
    policy = tc.ScriptedGraspPolicy()
    k = 0
    while steps is None or k < steps:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        frames.append(obs)
        k += 1
        if terminated or truncated:
            break
    return frames, info


def assert_same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])


def test_zero_variation_is_bit_identical_to_none() -> None:
    zero = VariationSpec()
    assert zero.is_zero
    runs = []
    for variation in (None, zero, {"name": "zero"}):
        env = TactileGraspEnv(backend="sapien", image_size=32, variation=variation)
        # Two episodes in a row: the second reset continues the RNG stream.
        first, _ = scripted_episode(env, seed=5, steps=12)
        second, info = scripted_episode(env, seed=None, steps=12)
        runs.append((first + second, info, env.np_random.bit_generator.state))
        env.close()
    (ref, ref_info, ref_rng), *others = runs
    for frames, info, rng in others:
        assert_same(ref, frames)
        assert info["object"] == ref_info["object"]
        assert rng == ref_rng  # nothing drawn: later episodes of the stream are unchanged too
    assert "variation" not in ref_info  # info unchanged without a variation


def test_trial_level_differs_per_seed_and_reproduces() -> None:
    env = TactileGraspEnv(backend="sapien", object="box", image_size=32, variation="trial")
    draws = [env.reset(seed=s)[1]["variation"] for s in (0, 1, 0)]
    assert draws[0] == draws[2] and draws[0] != draws[1]
    assert draws[0]["name"] == "trial"
    trial = VARIATIONS.get("trial")
    for d in draws:
        x, y, z = d["object_position_m"]
        assert abs(x) <= 0.0005 and abs(y) <= 0.003 and z == 0.0
        assert abs(d["object_yaw_rad"]) <= math.radians(3) + 1e-12
        for key in ("youngs_modulus_rel", "friction_rel", "mass_rel"):
            assert getattr(trial, key)[0] <= d[key] <= getattr(trial, key)[1]
    # The draw reaches the engine: the object's nodes start elsewhere, and the same seed
    # gives the same episode.
    nodes = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        nodes.append(env._last_state.object_vertices.copy())
    np.testing.assert_array_equal(nodes[0], nodes[2])
    shift = np.abs(nodes[0].mean(0) - nodes[1].mean(0))[:2]
    assert shift.max() > 1e-4  # a draw of +-3 mm moves the settled object's centre
    a, info_a = scripted_episode(env, seed=0, steps=24)
    _, info_b = scripted_episode(env, seed=1, steps=24)
    c, info_c = scripted_episode(env, seed=0, steps=24)
    assert_same(a, c)
    assert info_a["peak_pad_force_n"] == info_c["peak_pad_force_n"]
    assert info_a["peak_pad_force_n"] != info_b["peak_pad_force_n"]
    assert env.unwrapped._object.mass_kg != tc.OBJECTS.get("box").mass_kg
    # A reset option overrides the constructor's variation for one episode.
    _, info = env.reset(seed=0, options={"variation": None})
    assert "variation" not in info
    env.close()


def test_material_and_pose_are_applied_through_the_specs() -> None:
    spec = VariationSpec(youngs_modulus_rel=(0.1, 0.1), friction_rel=(-0.5, -0.5), mass_rel=(1, 1))
    drawn = spec.draw(np.random.default_rng(0))
    box = tc.OBJECTS.get("box")
    varied = drawn.apply(box)
    assert varied.material.youngs_modulus_pa == pytest.approx(1.1 * box.material.youngs_modulus_pa)
    assert varied.material.friction == pytest.approx(0.5 * box.material.friction)
    assert varied.mass_kg == pytest.approx(2 * box.mass_kg)
    assert varied.size_m == box.size_m and varied.name == box.name


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"object_x_m": (0.01, -0.01)}, "object_x_m must be .* low <= high"),
        ({"object_y_m": (-0.05, 0.0)}, r"object_y_m must lie within \[-0.02, 0.02\]"),
        ({"mass_rel": (-1.0, 0.0)}, r"mass_rel must lie within \[-0.9, 9\]"),
        ({"friction_rel": (0.0,)}, "friction_rel must have 2 elements"),
        ({"youngs_modulus_rel": (0.0, math.nan)}, r"youngs_modulus_rel\[1\] must be a finite"),
    ],
)
def test_bad_ranges_are_refused_naming_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        VariationSpec(**kwargs)


def test_bad_variation_arguments_list_the_choices() -> None:
    with pytest.raises(ValueError, match="unknown variation 'huge'; valid names: "):
        resolve_variation("variation", "huge")
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['mass'\]; valid fields: name,"):
        TactileGraspEnv(backend="sapien", image_size=32, variation={"mass": (0, 1)})
    assert resolve_variation("v", {"mass_rel": [0, 0.1]}).mass_rel == (0.0, 0.1)  # JSON lists
    env = TactileGraspEnv(backend="sapien", image_size=32)
    with pytest.raises(ValueError, match="unknown options\\['variation'\\] 'x'"):
        env.reset(options={"variation": "x"})
    env.close()


# CI: one varied episode per engine and object; the nightly tier: three (~100 s, twelve full
# episodes, half of them on PyBullet).
@pytest.mark.parametrize(
    "seeds",
    [
        pytest.param((0,), marks=pytest.mark.slow, id="1seed"),
        pytest.param((0, 1, 2), marks=pytest.mark.nightly, id="3seeds"),
    ],
)
@pytest.mark.parametrize("obj", tc.TRAIN_OBJECTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_scripted_policy_succeeds_under_the_trial_level(
    backend: str, obj: str, seeds: tuple[int, ...]
) -> None:
    env = TactileGraspEnv(backend=backend, object=obj, image_size=32, variation="trial")
    try:
        for seed in seeds:
            _, info = scripted_episode(env, seed=seed)
            assert info["success"], (backend, obj, seed, info)
    finally:
        env.close()
