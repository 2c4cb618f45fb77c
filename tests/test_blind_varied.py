"""The blind baseline (closes to a jaw travel read from proprio, then holds), its names in
load_policy, and the ``varied`` scenario: sizes, moduli, masses and burst forces drawn within
their ranges through the object spec, and specs without the new ranges drawing exactly what
they drew before."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from kinematic_backend import register

import tactile_core as tc
from agents.policies import PolicySpec, load_policy
from benchmarks.blind_fit import best_travel, parse_travels
from tactile_core.envs.policies import BLIND_TRAVEL_M, BlindGraspPolicy
from tactile_core.scene.variation import VARIATIONS, VariationSpec
from tactile_core.task.scenarios import SCENARIOS, Graspable, Scenario

BACKEND = register()
LEGACY_FIELDS = (
    "object_x_m",
    "object_y_m",
    "object_yaw_rad",
    "youngs_modulus_rel",
    "friction_rel",
    "mass_rel",
)


def proprio(travel_m: float) -> dict[str, np.ndarray]:
    # Only proprio: the policy must not need touch or vision.
    return {"proprio": np.array([0, 0, 0, 0, 0, 0, travel_m], dtype=np.float32)}


def test_blind_policy_closes_to_the_travel_then_holds_from_proprio_alone() -> None:
    policy = BlindGraspPolicy(0.0155)
    travel, actions = 0.0, []
    for _ in range(40):
        action = float(policy(proprio(travel))[0])
        actions.append(action)
        travel += action * 0.002  # 2 mm of jaw travel per step at full action
    assert actions[0] == pytest.approx(0.4)
    assert travel == pytest.approx(0.0155, abs=1e-5)  # the last step eased onto the target
    assert actions[-10:] == [0.0] * 10
    # Once held, the object pushing the jaws back does not make it close again.
    assert float(policy(proprio(travel - 0.001))[0]) == 0.0
    # Fully open jaws: a new episode, closing again.
    assert float(policy(proprio(0.0))[0]) == pytest.approx(0.4)


@pytest.mark.parametrize(("travel_m", "match"), [(0.0, "travel_m"), (0.6, "travel_m")])
def test_blind_policy_refuses_a_travel_out_of_range(travel_m: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BlindGraspPolicy(travel_m)


def test_blind_policy_in_an_env_holds_at_its_travel() -> None:
    env = gym.make(tc.ENV_ID, backend=BACKEND, image_size=32, seed=0)
    policy = BlindGraspPolicy(0.004)
    obs, _ = env.reset(seed=0, options={"object": "cylinder"})
    travels = []
    for _ in range(30):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        travels.append(float(obs["proprio"][-1]))
        if terminated or truncated:
            break
    env.close()
    assert max(travels) == pytest.approx(0.004, abs=2e-4)
    assert travels[-1] == pytest.approx(travels[-5])  # held


def test_load_policy_names_the_blind_baseline() -> None:
    fitted = load_policy("blind", env=None)  # type: ignore[arg-type]
    assert isinstance(fitted, BlindGraspPolicy) and fitted.travel_m == BLIND_TRAVEL_M
    given = load_policy("blind:0.012", env=None)  # type: ignore[arg-type]
    assert isinstance(given, BlindGraspPolicy) and given.travel_m == pytest.approx(0.012)
    assert str(PolicySpec.parse("blind:0.012")) == "blind:0.012"
    assert str(PolicySpec.parse("blind")) == "blind"
    for bad in ("blind:abc", "blind:0", "blind:0.9", "blind:nan"):
        with pytest.raises(ValueError, match=r"travel"):
            PolicySpec.parse(bad)
    with pytest.raises(ValueError, match="only kind 'blind' takes a travel"):
        PolicySpec("scripted", travel_m=0.01)


def test_varied_draws_lie_within_the_ranges_and_reach_the_object_spec() -> None:
    spec = VARIATIONS.get("varied")
    rng = np.random.default_rng(0)
    box = tc.OBJECTS.get("box")
    rel = {"size": [], "e": [], "mass": [], "burst": []}
    for _ in range(200):
        drawn = spec.draw(rng)
        obj = drawn.apply(box)
        rel["size"].append(obj.size_m[0] / box.size_m[0] - 1)
        rel["e"].append(obj.material.youngs_modulus_pa / box.material.youngs_modulus_pa - 1)
        rel["mass"].append(obj.mass_kg / box.mass_kg - 1)
        rel["burst"].append(obj.material.burst_force_n / box.material.burst_force_n - 1)
        # Sizes are kept to the micrometre.
        assert np.allclose(obj.size_m, np.array(box.size_m) * (1 + drawn.size_rel), atol=1e-6)
    for key, field in (
        ("size", "size_rel"),
        ("e", "youngs_modulus_rel"),
        ("mass", "mass_rel"),
        ("burst", "burst_force_rel"),
    ):
        low, high = getattr(spec, field)
        values = np.array(rel[key])
        assert low < high
        assert values.min() >= low - 1e-6 and values.max() <= high + 1e-6, field
        # Spread over the range, not stuck at one value.
        assert values.max() - values.min() > 0.8 * (high - low), field


def test_specs_without_the_new_ranges_draw_what_they_drew_before() -> None:
    for name in ("trial", "domain_randomization"):
        spec = VARIATIONS.get(name)
        new_rng, old_rng = np.random.default_rng(11), np.random.default_rng(11)
        drawn = spec.draw(new_rng)
        # The draw as it was before size and burst force existed: one vector of six.
        ranges = np.array([getattr(spec, f) for f in LEGACY_FIELDS])
        u = old_rng.uniform(ranges[:, 0], ranges[:, 1])
        assert drawn.object_position_m == (u[0], u[1], 0.0)
        assert (drawn.object_yaw_rad, drawn.youngs_modulus_rel) == (u[2], u[3])
        assert (drawn.friction_rel, drawn.mass_rel) == (u[4], u[5])
        assert (drawn.size_rel, drawn.burst_force_rel) == (0.0, 0.0)
        assert new_rng.bit_generator.state == old_rng.bit_generator.state
        box = tc.OBJECTS.get("box")
        varied = drawn.apply(box)
        assert varied.size_m == box.size_m
        assert varied.material.burst_force_n == box.material.burst_force_n


def test_union_spans_both_specs() -> None:
    trial, varied = VARIATIONS.get("trial"), VARIATIONS.get("varied")
    joined = varied.union(trial)
    for field in LEGACY_FIELDS + ("size_rel", "burst_force_rel"):
        lows = (getattr(trial, field)[0], getattr(varied, field)[0])
        highs = (getattr(trial, field)[1], getattr(varied, field)[1])
        assert getattr(joined, field) == (min(lows), max(highs))
    assert varied.union(None) is varied


def test_size_rel_is_refused_out_of_range() -> None:
    with pytest.raises(ValueError, match=r"size_rel must lie within \[-0.3, 0.3\]"):
        VariationSpec(size_rel=(-0.5, 0.0))
    with pytest.raises(ValueError, match="burst_force_rel must lie within"):
        VariationSpec(burst_force_rel=(-1.0, 0.0))


def test_varied_scenario_is_registered_and_the_papers_are_unchanged() -> None:
    varied = SCENARIOS.get("varied")
    assert varied.variation == "varied" and varied.path == "straight"
    assert varied.objects == Graspable()
    for name in ("basic", "random_move", "more_objects", "novel_shapes"):
        assert SCENARIOS.get(name).variation is None
    with pytest.raises(ValueError, match="unknown variation"):
        Scenario("mine", ("box",), variation="no_such_level")


def test_varied_env_meshes_and_grasps_the_drawn_size() -> None:
    env = gym.make(tc.ENV_ID, backend=BACKEND, image_size=32, scenario="varied", seed=0)
    sizes = set()
    for seed in range(4):
        _, info = env.reset(seed=seed)
        inner = env.unwrapped
        scene = inner._backend.scene
        base = tc.OBJECTS.get(info["object"])
        scale = 1 + info["variation"]["size_rel"]
        assert np.allclose(scene.object.size_m, np.array(base.size_m) * scale, atol=1e-6)
        # The backend's mesh is the drawn size's, and the grasp is at its mid-height.
        extent = np.ptp(inner._monitor.mesh.vertices, axis=0)
        assert np.allclose(extent, scene.object.size_m, rtol=1e-3)
        assert inner._targets[0][2] == pytest.approx(inner.grasp_height_m(scene.object))
        sizes.add(scene.object.size_m)
    env.close()
    assert len(sizes) == 4


def test_blind_fit_grid_and_best_travel() -> None:
    assert parse_travels("0.013:0.014:0.0005") == [0.013, 0.0135, 0.014]
    assert parse_travels("0.01,0.02") == [0.01, 0.02]
    with pytest.raises(ValueError, match="travels"):
        parse_travels("0.02:0.01:0.001")
    rows = [
        {"travel_m": t, "summary": {"success_rate": r, "success": [0, 0]}}
        for t, r in ((0.013, 0.5), (0.014, 1.0), (0.015, 1.0), (0.016, 1.0), (0.017, 0.2))
    ]
    assert best_travel(rows)["travel_m"] == 0.015  # the middle of the tied best


def test_policy_report_takes_the_blind_names(capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks import policy_report

    with pytest.raises(SystemExit) as exit:  # refused while parsing, before any env is built
        policy_report.main(["--policies", "blind", "blind:0.0155", "blind:abc"])
    assert exit.value.code == 2
    err = capsys.readouterr().err
    # The first two parse; the third is refused for its travel.
    assert "policy 'blind:abc': the travel after 'blind:' must be a number" in err
