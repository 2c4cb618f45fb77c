"""Placement and reachability (tactile_core.scene.placement) and backend capabilities: mesh objects
rest on their most stable face, the grasp height accounts for the finger length, and objects
or robots that cannot work are refused when the env is built, with the numbers."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import trimesh
from kinematic_backend import KinematicBackend, register

import tactile_core as tc
from tactile_core.base.geometry import pose_from_rpy
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.scene.placement import (
    FLOOR_CLEARANCE_M,
    MIN_CONTACT_HEIGHT_M,
    GraspLimits,
    gripper_reach,
    rest_object,
    rest_size_m,
)
from tactile_core.task import register_scenario

KINEMATIC = register()
ROBOT = tc.get_robot("floating_2f85")
LIMITS = GraspLimits.for_robot(ROBOT)
TALL_BOX = (0.045, 0.06, 0.11)
"""Standing, it rests on a 45 x 60 mm face; its most stable face is the 60 x 110 mm one."""


@pytest.fixture
def registered():
    """Register objects for one test (``tc.OBJECTS.add``), removed again in teardown."""
    names: list[str] = []

    def add(spec: tc.ObjectSpec) -> str:
        tc.OBJECTS.add(spec.name, spec)
        names.append(spec.name)
        return spec.name

    yield add
    for name in names:
        tc.OBJECTS.remove(name)


def box_like(name: str, size_m: tuple[float, float, float]) -> tc.ObjectSpec:
    res = min(0.02, *size_m)
    return replace(tc.get_object("box"), name=name, size_m=size_m, mesh_resolution_m=res)


def mesh_object(
    tmp_path, name: str, rpy=(0.0, 0.0, 0.0), max_edge_m: float | None = None, **fields
) -> tc.ObjectSpec:
    """The tall box as a mesh file, turned by ``rpy`` in the file (its faces cut into
    triangles of at most ``max_edge_m`` if given)."""
    box = trimesh.creation.box(TALL_BOX)
    if max_edge_m is not None:
        cut = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge_m)
        box = trimesh.Trimesh(*cut)
    box.apply_transform(pose_from_rpy((0.0, 0.0, 0.0), rpy))
    path = tmp_path / f"{name}.stl"
    box.export(str(path))
    size = tuple(float(v) for v in box.extents)
    return replace(
        box_like(name, size), shape="mesh", mesh_file=str(path), mesh_resolution_m=0.02, **fields
    )


# -- grasp height ------------------------------------------------------------------------------


def test_finger_reach_is_read_from_the_urdf() -> None:
    for robot in ("floating_2f85", "arm6_2f85"):
        reach = gripper_reach(tc.get_robot(robot))
        # Finger boxes span -25..45 mm about the TCP; the pads +-20 mm.
        assert reach.finger_reach_m == pytest.approx(0.025, abs=1e-9)
        assert reach.pad_reach_m == pytest.approx(0.020, abs=1e-9)


@pytest.mark.parametrize("name", tc.OBJECTS.names())
def test_catalogue_grasp_heights_are_unchanged(name: str) -> None:
    """The paper's objects keep exactly the old rule's height (mid-height, raised only for the
    palm), and are meshed in their spec's pose."""
    obj = tc.get_object(name)
    h = obj.size_m[2]
    old_rule = max(h / 2.0, h + 0.005 - ROBOT.gripper.palm_height_m)
    env = TactileGraspEnv(backend=KINEMATIC, object=name, image_size=32)
    assert env.grasp_height_m(obj) == old_rule  # bit-identical
    assert rest_object(obj) is obj and env.fixed_object is obj
    assert LIMITS.refusal(obj) is None
    env.close()


def test_a_low_object_is_raised_so_the_fingertips_clear_the_floor(registered) -> None:
    obj = tc.get_object(registered(box_like("flat_box", (0.05, 0.05, 0.035))))
    z = LIMITS.grasp_height_m(obj)
    assert z > obj.size_m[2] / 2
    assert z - LIMITS.finger_reach_m == pytest.approx(FLOOR_CLEARANCE_M)
    assert obj.size_m[2] - z >= LIMITS.min_grip_depth_m  # the pads still hold it
    env = gym.make(tc.ENV_ID, backend=KINEMATIC, object="flat_box", image_size=32)
    obs, _ = env.reset(seed=0)
    assert obs["proprio"][2] == pytest.approx(z, abs=1e-6)
    env.close()


# -- refusals at construction ------------------------------------------------------------------


def test_a_low_object_is_taken_with_the_lower_part_of_the_pads(registered) -> None:
    """A 25 mm object is gripped at the floor bound, above its top: the pads overlap it from
    their lower edge (8 mm above the floor) up, by more than the least contact height."""
    obj = tc.get_object(registered(box_like("stone_box", (0.05, 0.05, 0.025))))
    assert LIMITS.refusal(obj) is None
    z = LIMITS.grasp_height_m(obj)
    assert z - LIMITS.finger_reach_m == pytest.approx(FLOOR_CLEARANCE_M)
    pad_bottom = z - LIMITS.pad_reach_m
    assert pad_bottom == pytest.approx(LIMITS.pad_floor_height_m) and pad_bottom > 0.0
    assert obj.size_m[2] - pad_bottom >= MIN_CONTACT_HEIGHT_M
    assert LIMITS.min_height_m == pytest.approx(0.018)  # 25 + 3 - 20 + 10 mm
    env = gym.make(tc.ENV_ID, backend=KINEMATIC, object="stone_box", image_size=32)
    obs, _ = env.reset(seed=0)
    assert obs["proprio"][2] == pytest.approx(z, abs=1e-6)
    env.close()


def test_a_15mm_object_is_refused_at_construction_with_the_numbers(registered) -> None:
    name = registered(box_like("low_box", (0.05, 0.05, 0.015)))
    pattern = (
        r"object 'low_box' is too low for robot 'floating_2f85': its height size_m.z is "
        r"0.015 m, below the least 0.018 m: the fingertips reach 0.025 m below the TCP and "
        r"must stay 0.003 m above the floor, so the pads' lower edge \(0.02 m below the TCP\) "
        r"is 0.008 m above it, and the pads must overlap the object by at least 0.01 m; "
        r"registered robots that can take it: 'panda'$"
    )
    with pytest.raises(ValueError, match=pattern):
        gym.make(tc.ENV_ID, backend=KINEMATIC, object=name, image_size=32)
    # In a scenario: every object of it is checked when the env is built.
    register_scenario("with_low_box", ("box", name))
    try:
        with pytest.raises(ValueError, match="'low_box' is too low"):
            gym.make(tc.ENV_ID, backend=KINEMATIC, scenario="with_low_box", image_size=32)
    finally:
        tc.SCENARIOS.remove("with_low_box")
    # Picked at reset: checked there, before any world is loaded.
    env = gym.make(tc.ENV_ID, backend=KINEMATIC, image_size=32)
    with pytest.raises(ValueError, match="'low_box' is too low"):
        env.reset(seed=0, options={"object": name})
    env.close()


def test_an_object_wider_than_the_stroke_is_refused(registered) -> None:
    name = registered(box_like("wide_box", (0.09, 0.05, 0.06)))
    pattern = (
        r"object 'wide_box' is too wide for robot 'floating_2f85': its width along the "
        r"closing axis size_m.x is 0.09 m, above the limit 0.08 m \(the gripper's stroke_m "
        r"0.085 m less a 0.005 m margin\)"
    )
    with pytest.raises(ValueError, match=pattern):
        gym.make(tc.ENV_ID, backend=KINEMATIC, object=name, image_size=32)


def test_an_object_too_tall_for_the_palm_clearance_is_refused(registered) -> None:
    """Raising the TCP until the palm clears the top must leave the pads deep enough on the
    object: only a palm that sits close above the TCP makes a height limit."""
    assert LIMITS.max_height_m == math.inf
    assert LIMITS.refusal(box_like("tall_ok", (0.05, 0.05, 0.3))) is None
    short_palm = replace(ROBOT, name="short_palm_test")
    short_palm = replace(short_palm, gripper=replace(ROBOT.gripper, palm_height_m=0.008))
    tc.ROBOTS.add(short_palm.name, short_palm)
    name = registered(box_like("tall_box", (0.05, 0.05, 0.08)))
    pattern = (
        r"object 'tall_box' is too tall for robot 'short_palm_test': its height size_m.z is "
        r"0.08 m, above the maximum 0.006 m: .* the TCP is only 0.003 m below the top"
    )
    try:
        with pytest.raises(ValueError, match=pattern):
            gym.make(tc.ENV_ID, backend=KINEMATIC, object=name, robot=short_palm.name)
    finally:
        tc.ROBOTS.remove(short_palm.name)


# -- stable pose -------------------------------------------------------------------------------

ROTATIONS = {
    "standing": (0.0, 0.0, 0.0),
    "lying_along_x": (0.0, math.pi / 2, 0.0),
    "on_its_end_along_y": (math.pi / 2, 0.0, 0.0),
    "tipped_30deg": (0.0, math.radians(30.0), 0.0),
}


@pytest.mark.parametrize("pose", ROTATIONS)
def test_a_box_mesh_rests_on_its_most_stable_face(tmp_path, pose: str) -> None:
    """Whatever way the file holds it, the box lies on its largest (60 x 110 mm) face with
    its narrow side along the closing axis, bottom-centred under the gripper."""
    obj = mesh_object(tmp_path, f"box_{pose}", ROTATIONS[pose])
    rest = rest_object(obj)
    np.testing.assert_allclose(rest_size_m(obj), (0.06, 0.11, 0.045), atol=1e-6)
    assert rest.name == obj.name and rest.rest_pose == "as_given"
    nodes = tc.tetrahedralize(rest).vertices
    # (tetrahedralize jitters mesh nodes by ~1e-4 of the resolution: micrometres)
    np.testing.assert_allclose(nodes.min(axis=0), (-0.03, -0.055, 0.0), atol=2e-5)
    np.testing.assert_allclose(nodes.max(axis=0), (0.03, 0.055, 0.045), atol=2e-5)
    assert rest_object(rest) is rest  # already at rest


def test_as_given_keeps_the_files_orientation(tmp_path) -> None:
    obj = mesh_object(tmp_path, "box_as_given", rest_pose="as_given")
    assert rest_object(obj) is obj
    assert np.ptp(tc.tetrahedralize(obj).vertices, axis=0) == pytest.approx(TALL_BOX, abs=2e-5)


def test_an_arbitrarily_turned_mesh_ends_flat_on_the_floor(tmp_path) -> None:
    obj = mesh_object(tmp_path, "box_turned", (0.3, 0.5, 0.2))
    nodes = tc.tetrahedralize(rest_object(obj)).vertices
    assert np.ptp(nodes[:, 2]) == pytest.approx(0.045, abs=2e-5)
    bottom = nodes[nodes[:, 2] < nodes[:, 2].min() + 2e-5]
    assert len(bottom) >= 4 and np.ptp(bottom[:, :2], axis=0).min() > 0.05  # a face, not an edge


def test_the_env_loads_the_mesh_in_its_rest_pose(tmp_path, registered) -> None:
    name = registered(mesh_object(tmp_path, "box_mesh_env"))
    env = gym.make(tc.ENV_ID, backend=KINEMATIC, object=name, image_size=32)
    env.reset(seed=0)
    scene = env.unwrapped._backend.scene
    assert scene.object.size_m == pytest.approx((0.06, 0.11, 0.045), abs=1e-6)
    nodes = env.unwrapped._backend.state().object_vertices
    assert nodes[:, 2].min() == pytest.approx(0.0, abs=2e-5)
    assert np.ptp(nodes[:, 2]) == pytest.approx(0.045, abs=2e-5)
    # The lying box (45 mm) is gripped with the fingertips clear of the floor.
    assert scene.gripper_start_pose[2] - tc.GraspTaskConfig().descent_m == pytest.approx(
        LIMITS.finger_reach_m + FLOOR_CLEARANCE_M
    )
    env.close()


# SAPIEN calibrates its springs on the mesh nodes under the pads, which an 8-vertex box lacks;
# PyBullet's FEM blows up on the fill of a finely cut one (in any pose): each gets what it runs.
@pytest.mark.parametrize(("backend", "max_edge_m"), [("pybullet", None), ("sapien", 0.015)])
def test_the_placed_mesh_settles_without_toppling(
    tmp_path, registered, backend: str, max_edge_m: float | None
) -> None:
    name = registered(mesh_object(tmp_path, f"box_mesh_{backend}", max_edge_m=max_edge_m))
    env = gym.make(tc.ENV_ID, backend=backend, object=name, image_size=32)
    env.reset(seed=0)
    nodes = env.unwrapped._backend.state().object_vertices
    env.close()
    assert np.ptp(nodes[:, 2]) == pytest.approx(0.045, rel=0.1)
    assert np.abs(nodes[:, :2].mean(axis=0)).max() < 0.005  # still centred under the gripper


# -- capabilities ------------------------------------------------------------------------------


class FloatingOnly(KinematicBackend):
    name = "floating_only_test"
    capabilities = frozenset({"floating_base"})


@pytest.fixture
def floating_only():
    tc.register_backend(FloatingOnly.name)(FloatingOnly)
    yield FloatingOnly.name
    tc.BACKENDS.remove(FloatingOnly.name)


def test_an_arm_robot_is_refused_by_a_floating_only_backend(floating_only: str) -> None:
    pattern = (
        r"backend 'floating_only_test' cannot run robot 'arm6_2f85': it needs capability "
        r"'arm' .*FloatingOnly.capabilities declares only floating_base"
    )
    with pytest.raises(ValueError, match=pattern):
        gym.make(tc.ENV_ID, backend=floating_only, robot="arm6_2f85", image_size=32)
    gym.make(tc.ENV_ID, backend=floating_only, image_size=32).close()  # floating is fine


def test_a_mesh_object_is_refused_by_a_backend_without_mesh_objects(
    tmp_path, registered, floating_only: str
) -> None:
    name = registered(mesh_object(tmp_path, "box_mesh_caps"))
    with pytest.raises(ValueError, match=r"cannot run object 'box_mesh_caps'.*'mesh_objects'"):
        gym.make(tc.ENV_ID, backend=floating_only, object=name, image_size=32)


def test_the_engines_declare_what_they_run() -> None:
    known = set(tc.physics.backend.CAPABILITIES)
    assert tc.physics.backend.declared_capabilities("pybullet") == known
    sapien = tc.physics.backend.declared_capabilities("sapien")
    assert {"floating_base", "mesh_objects"} <= sapien <= known
    assert tc.physics.backend.declared_capabilities(KINEMATIC) is None  # undeclared: not checked
