"""Scenarios take their objects from configuration (names, or a selector resolved against the
live registry when the env is built), register by a function or decorator, and lift along
registered paths."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from kinematic_backend import register

import tactile_core as tc
from tactile_core.task import (
    LIFT_PATHS,
    SCENARIOS,
    Scenario,
    register_lift_path,
    register_scenario,
    straight_lift,
)
from tactile_core.task import scenarios as scenarios_module
from tactile_core.task.scenarios import Graspable, InGroup, group_members

KINEMATIC = register()
ROBOT = tc.get_robot("floating_2f85")


@pytest.fixture
def registered():
    """Register objects / scenarios / lift paths for one test, removed in teardown."""
    added: list[tuple[tc.Registry, str]] = []

    def add(spec: tc.ObjectSpec) -> str:
        tc.OBJECTS.add(spec.name, spec)
        added.append((tc.OBJECTS, spec.name))
        return spec.name

    def scenario(name: str) -> str:
        added.append((SCENARIOS, name))
        return name

    def path(name: str) -> str:
        added.append((LIFT_PATHS, name))
        return name

    add.scenario, add.path = scenario, path  # type: ignore[attr-defined]
    yield add
    for registry, name in reversed(added):
        if name in registry:
            registry.remove(name)


def box_like(name: str, height_m: float = 0.07, **fields) -> tc.ObjectSpec:
    return replace(tc.get_object("box"), name=name, size_m=(0.05, 0.05, height_m), **fields)


def make(**kwargs) -> gym.Env:
    return gym.make(tc.ENV_ID, backend=KINEMATIC, image_size=32, **kwargs)


def test_the_papers_scenarios_keep_their_objects() -> None:
    for name in ("basic", "random_move"):
        assert SCENARIOS.get(name).object_names(ROBOT) == tc.TRAIN_OBJECTS
    assert SCENARIOS.get("more_objects").object_names(ROBOT) == tuple(
        sorted((*tc.TRAIN_OBJECTS, *tc.UNSEEN_OBJECTS))
    )


def test_an_object_registered_before_make_joins_more_objects(registered) -> None:
    joins = registered(box_like("extra_box"))
    too_low = registered(box_like("extra_flat", height_m=0.012, mesh_resolution_m=0.005))
    grouped = registered(box_like("extra_everyday", group="everyday"))
    names = SCENARIOS.get("more_objects").object_names(ROBOT)
    assert joins in names
    assert too_low not in names  # the robot cannot grasp it: more_objects leaves it out
    assert grouped not in names  # drawn by its group's scenario instead
    env = make(scenario="more_objects")
    assert joins in env.unwrapped.scenario_objects
    drawn = {env.reset(seed=s)[1]["object"] for s in range(40)}
    env.close()
    assert joins in drawn and too_low not in drawn


def test_novel_shapes_draws_the_everyday_group(registered, monkeypatch) -> None:
    a = registered(box_like("everyday_a", group="everyday"))
    b = registered(box_like("everyday_b", group="everyday"))
    assert set(SCENARIOS.get("novel_shapes").object_names(ROBOT)) >= {a, b}
    # A module may list a group by name; read lazily, and a missing module lists nothing.
    monkeypatch.setitem(
        scenarios_module.GROUP_SOURCES,
        "from_module",
        ("tactile_core.scene.catalogue", "TRAIN_OBJECTS"),
    )
    monkeypatch.setitem(
        scenarios_module.GROUP_SOURCES, "no_module", ("tactile_core.no_such_module", "NAMES")
    )
    assert group_members("from_module") == tuple(sorted(tc.TRAIN_OBJECTS))
    assert scenarios_module.object_group("box") == "from_module"
    assert group_members("no_module") == ()


def test_a_scenario_selecting_nothing_is_refused_at_construction(registered) -> None:
    register_scenario(registered.scenario("empty_group"), InGroup("nobody_is_in_this"))
    with pytest.raises(ValueError, match="scenario 'empty_group' selects no objects"):
        make(scenario="empty_group")


def test_a_users_scenario_and_lift_path_work_in_the_env(registered) -> None:
    @register_lift_path(registered.path("hop_test"))
    def hop(start, height_m, steps, rng):
        path = straight_lift(start, height_m, steps)
        path[:, 0] += 0.01  # one centimetre sideways, all the way
        return path

    obj = registered(box_like("user_box"))
    scenario = register_scenario(registered.scenario("user_test"), (obj,), path="hop_test")
    assert isinstance(scenario, Scenario) and SCENARIOS.get("user_test") is scenario
    env = make(scenario="user_test")
    _, info = env.reset(seed=0)
    assert info["object"] == obj
    task = env.unwrapped.task
    policy, proprio, done = tc.ScriptedGraspPolicy(), [], False
    obs, info = env.reset(seed=0)
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        proprio.append(obs["proprio"][:3])
        done = terminated or truncated
    env.close()
    assert info["success"]  # the kinematic backend holds the box along the whole path
    grasp = np.array([0.0, 0.0, env.unwrapped.grasp_height_m(tc.get_object(obj))])
    expected = hop(grasp, task.lift_height_m, task.lift_steps, None)
    lift = np.array(proprio)[task.grasp_steps : task.grasp_steps + task.lift_steps]
    np.testing.assert_allclose(lift, expected, atol=1e-6)


def test_the_decorator_registers_a_selector_resolved_at_make(registered) -> None:
    @register_scenario(registered.scenario("heavy_test"), path="zigzag")
    def heavy(robot):
        return [n for n in tc.OBJECTS if tc.OBJECTS.get(n).mass_kg >= 1.0]

    assert callable(heavy) and SCENARIOS.get("heavy_test").objects is heavy
    before = make(scenario="heavy_test").unwrapped.scenario_objects
    late = registered(box_like("heavy_late", mass_kg=1.5))
    after = make(scenario="heavy_test").unwrapped.scenario_objects
    assert late not in before and late in after
    assert set(before) == {"box_large", "cylinder_large"}


def test_bad_scenarios_are_refused(registered) -> None:
    with pytest.raises(ValueError, match="unknown path 'nope'; valid names: straight, zigzag"):
        Scenario("bad", ("box",), "nope")
    with pytest.raises(ValueError, match="unknown object 'nope'"):
        Scenario("bad", ("box", "nope"))
    register_scenario(registered.scenario("ghost_test"), lambda robot: ["box", "ghost"])
    with pytest.raises(ValueError, match="unknown object 'ghost'"):
        make(scenario="ghost_test")

    @register_lift_path(registered.path("short_test"))
    def short(start, height_m, steps, rng):
        return straight_lift(start, height_m, steps)[:-1]

    register_scenario(registered.scenario("short_path_test"), ("box",), path="short_test")
    env = make(scenario="short_path_test")
    with pytest.raises(ValueError, match=r"lift path 'short_test' must return 40 finite"):
        env.reset(seed=0)
    env.close()


def test_graspable_selector_can_include_grouped_objects(registered) -> None:
    name = registered(box_like("grouped_box", group="everyday"))
    assert name in Graspable(include_grouped=True)(ROBOT)
    assert name not in Graspable()(ROBOT)
