"""Robots from files: pad geometry read from the URDF, grasp timing and the scripted baseline
from the gripper, and the Franka Panda (arm + hand with tactile pads) on both engines.

The engine-free checks run in milliseconds; the engine checks load a real scene (a few seconds
each on SAPIEN, more on PyBullet, whose FEM object dominates); the scripted episodes on
PyBullet are marked slow.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

import tactile_core as tc
from tactile_core import GripperCommand, SceneSpec, get_object, get_robot, make_backend
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.envs.observation import SensorSuite, scene_geometry
from tactile_core.meshing import object_mesh
from tactile_core.scene.catalogue import ROBOTS_DIR
from tactile_core.scene.resolve import resolve_robot
from tactile_core.scene.urdf import (
    check_pad_spec,
    check_robot_urdf,
    finger_joint_limits,
    finger_link_names,
    pad_geometry,
    robot_visuals,
    sensor_pad_size,
    urdf_pad_size,
    urdf_visuals,
)
from tactile_core.sensors import GelDepthSpec, ProprioSpec, SegmentationSpec
from tactile_core.sensors.base import SensorContext
from tactile_core.task.grasp import grasp_steps_for

F2F85 = get_robot("floating_2f85")
PANDA = get_robot("panda")
GRIPPER_2F85_URDF = ROBOTS_DIR / "gripper_2f85" / "gripper_2f85.urdf"
MESH_PALM_URDF = Path(__file__).parent / "mesh_visual_robot" / "gripper_mesh_palm.urdf"
MESH_PALM = dataclasses.replace(
    F2F85,
    name="mesh_palm_test",
    gripper=dataclasses.replace(F2F85.gripper, urdf=str(MESH_PALM_URDF)),
)
"""floating_2f85 whose palm is drawn by a mesh file (scaled, turned) instead of two boxes."""


def _renamed_pads_robot(tmp_path: Path) -> tuple[tc.RobotSpec, Path]:
    """floating_2f85 pointing at a copy of its URDF whose pad links are renamed."""
    text = GRIPPER_2F85_URDF.read_text()
    text = text.replace('"left_pad"', '"left_tip"').replace('"right_pad"', '"right_tip"')
    file = tmp_path / "no_pads.urdf"
    file.write_text(text)
    gripper = dataclasses.replace(F2F85.gripper, urdf=str(file))
    return dataclasses.replace(F2F85, name="no_pads", gripper=gripper), file


# ----------------------------------------------------------------- pad geometry (engine-free)
def test_pad_size_is_read_from_the_urdf() -> None:
    assert F2F85.gripper.pad_size_m == (0.02, 0.04)
    assert urdf_pad_size("gripper_2f85/gripper_2f85.urdf", ("left_pad", "right_pad")) == (
        0.02,
        0.04,
    )
    assert get_robot("arm6_2f85").gripper.pad_size_m == (0.02, 0.04)
    assert PANDA.gripper.pad_size_m == (0.016, 0.018)
    # The library's default sensor is the 2F-85's pad.
    assert tc.TactileSensorSpec().pad_size_m == F2F85.gripper.pad_size_m
    assert sensor_pad_size(F2F85, None) == (0.02, 0.04)
    assert sensor_pad_size(PANDA, None) == (0.016, 0.018)


@pytest.mark.parametrize("name", ["floating_2f85", "arm6_2f85", "panda"])
def test_registered_robots_pass_the_urdf_checks(name: str) -> None:
    left, right = check_robot_urdf(get_robot(name))
    # Pad frames: +z of each pad along the TCP closing axis, towards the other pad; +y towards
    # the palm (+z of the TCP); the surfaces a stroke apart, the TCP midway.
    np.testing.assert_allclose(left.pose_in_tcp[:3, 2], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(right.pose_in_tcp[:3, 2], [-1, 0, 0], atol=1e-6)
    for pad in (left, right):
        np.testing.assert_allclose(pad.pose_in_tcp[:3, 1], [0, 0, 1], atol=1e-6)
    stroke = get_robot(name).gripper.stroke_m
    assert right.pose_in_tcp[0, 3] - left.pose_in_tcp[0, 3] == pytest.approx(stroke, abs=1e-6)


def test_a_sensor_pad_that_contradicts_the_urdf_is_refused() -> None:
    check_pad_spec(F2F85, (0.02, 0.04))
    check_pad_spec(F2F85, (0.015, 0.03))  # a smaller sensing area on the pad is fine
    file = re.escape(str(GRIPPER_2F85_URDF))
    with pytest.raises(
        ValueError, match=rf"\(0\.02, 0\.05\).*'left_pad'.*{file}.*\(0\.02, 0\.04\)"
    ):
        check_pad_spec(F2F85, (0.02, 0.05))
    with pytest.raises(ValueError, match=r"\(0\.02, 0\.04\).*'panda_left_pad'.*panda\.urdf"):
        check_pad_spec(PANDA, tc.TactileSensorSpec().pad_size_m)
    with pytest.raises(ValueError, match="panda_left_pad"):
        sensor_pad_size(PANDA, (0.02, 0.04))


def test_a_urdf_without_the_pad_links_is_refused(tmp_path: Path) -> None:
    robot, file = _renamed_pads_robot(tmp_path)
    pattern = (
        rf"gripper\.pad_links \['left_pad', 'right_pad'\] not found in robot file "
        rf"'{re.escape(str(file))}'; its links are: palm, left_finger, left_tip"
    )
    with pytest.raises(ValueError, match=pattern):
        pad_geometry(robot)
    with pytest.raises(ValueError, match=pattern):
        resolve_robot(robot)  # the pad size is read from the file
    with pytest.raises(ValueError, match=pattern):
        finger_link_names(robot)  # read at env construction (the grasp limits)
    with pytest.raises(ValueError, match=pattern):
        check_robot_urdf(robot)


def test_a_pad_without_a_box_and_a_wrong_stroke_are_refused(tmp_path: Path) -> None:
    text = GRIPPER_2F85_URDF.read_text()
    start = text.index('<link name="left_pad">')
    end = text.index("</link>", start)
    file = tmp_path / "boxless.urdf"
    file.write_text(text[:start] + '<link name="left_pad">' + text[end:])
    boxless = dataclasses.replace(F2F85.gripper, urdf=str(file))
    with pytest.raises(ValueError, match=r"pad link 'left_pad' has no <box>.*boxless\.urdf"):
        resolve_robot(dataclasses.replace(F2F85, gripper=boxless))
    wrong = dataclasses.replace(F2F85, gripper=dataclasses.replace(F2F85.gripper, stroke_m=0.07))
    with pytest.raises(ValueError, match=r"stroke_m 0\.07 .* 0\.085 m apart"):
        check_robot_urdf(wrong)


def test_panda_gripper_limits_are_the_urdfs() -> None:
    grip = PANDA.gripper
    limits = finger_joint_limits(PANDA)
    assert set(limits) == set(grip.finger_joints)
    for joint in limits.values():
        assert joint["upper"] == pytest.approx(grip.max_finger_travel_m)
        assert joint["effort"] == pytest.approx(grip.force_limit_n)
        assert joint["velocity"] == pytest.approx(grip.max_closing_speed_mps)
    assert len(PANDA.arm.joints) == 7
    licence = (ROBOTS_DIR / "panda" / "LICENSE.txt").read_text()
    assert "Apache License" in licence and "Version 2.0" in licence


# ----------------------------------------------------------- grasp timing and the baseline
def test_grasp_steps_follow_the_gripper() -> None:
    grip = F2F85.gripper
    assert grasp_steps_for(grip) == 20 == tc.GraspTaskConfig().grasp_steps
    assert tc.GraspTaskConfig.for_gripper(grip) == tc.GraspTaskConfig()
    slower = dataclasses.replace(grip, max_closing_speed_mps=0.025)
    assert grasp_steps_for(slower) == 37  # 1.7 s + 0.15 s at 20 Hz
    wider = dataclasses.replace(grip, stroke_m=0.17)
    assert grasp_steps_for(wider) > 20
    assert grasp_steps_for(PANDA.gripper) == 7  # 0.04 m at 0.2 m/s + 0.15 s
    assert tc.GraspTaskConfig.for_gripper(PANDA.gripper, hold_steps=2).hold_steps == 2
    assert grasp_steps_for(grip, control_dt_s=0.1) == 10


def test_scripted_baseline_follows_the_gripper() -> None:
    default = tc.ScriptedGraspPolicy()
    for_2f85 = tc.ScriptedGraspPolicy.for_robot(F2F85)
    assert vars(for_2f85) == vars(default)
    panda = tc.ScriptedGraspPolicy.for_robot(PANDA)
    assert panda.stroke_m == 0.08
    assert panda.reference_width_m == pytest.approx(0.055 * 0.08 / 0.085, abs=1e-6)
    assert tc.ScriptedGraspPolicy.for_robot(PANDA, closing_action=0.2).closing_action == 0.2


# --------------------------------------------------------------------------- on the engines
def _engine(name: str) -> str:
    pytest.importorskip(name)
    return name


def _panda_scene(z: float) -> SceneSpec:
    return SceneSpec(
        robot=PANDA, object=get_object("cylinder"), gripper_start_pose=(0, 0, z, 0, 0, 0)
    )


@pytest.mark.parametrize("backend", ["sapien", "pybullet"])
def test_panda_loads_with_facing_pads_and_its_tcp_follows_a_lift(backend: str) -> None:
    b = make_backend(_engine(backend))
    try:
        b.load(_panda_scene(0.1))
        s = b.state()
        np.testing.assert_allclose(s.tcp_pose[:3, 3], [0, 0, 0.1], atol=2e-3)
        np.testing.assert_allclose(s.tcp_pose[:3, :3], np.eye(3), atol=1e-2)
        left_z, right_z = s.pad_poses[0, :3, 2], s.pad_poses[1, :3, 2]
        assert left_z @ right_z == pytest.approx(-1.0, abs=1e-4)  # opposite
        assert left_z @ s.tcp_pose[:3, 0] == pytest.approx(1.0, abs=1e-4)  # along closing
        assert s.pad_gap_m == pytest.approx(PANDA.gripper.stroke_m, abs=2e-4)
        np.testing.assert_allclose(s.pad_poses[:, :3, 3].mean(0), s.tcp_pose[:3, 3], atol=1e-4)
        names = b.link_names()
        assert {"panda_link0", "panda_hand", "panda_left_pad", "panda_tcp"} <= set(names)
        # Every link with geometry is drawn, meshes included (13 of the 15 links), from the
        # core's reading of the URDF; each finds its pose among the backend's links.
        visual_links = {v.link for v in robot_visuals(PANDA)}
        assert len(visual_links) == 13 and visual_links <= set(names)
        target = s.tcp_pose.copy()
        for k in range(1, 11):  # 10 cm up in 0.5 s, with a 2 cm sideways swerve
            target[:3, 3] = [0.02 * np.sin(np.pi * k / 10), 0.0, 0.1 + 0.01 * k]
            b.step(GripperCommand(target.copy(), 0.0))
            s = b.state()
            np.testing.assert_allclose(s.tcp_pose[:3, 3], target[:3, 3], atol=3e-3)
            np.testing.assert_allclose(s.tcp_pose[:3, :3], np.eye(3), atol=1e-2)
        for _ in range(3):
            b.step(GripperCommand(target, 0.0))
        np.testing.assert_allclose(b.state().tcp_pose[:3, 3], target[:3, 3], atol=1e-3)
        with pytest.raises(ValueError, match="out of reach"):
            b.load(_panda_scene(1.5))
    finally:
        b.close()


@pytest.mark.parametrize("robot", ["arm6_2f85", "panda"])
def test_arm_robots_run_on_sapien(robot: str) -> None:
    """The env builds for an arm on SAPIEN, and the scripted baseline lifts the object."""
    _engine("sapien")
    spec = get_robot(robot)
    env = TactileGraspEnv(
        backend="sapien",
        robot=robot,
        object="cylinder",
        image_size=32,
        task=tc.GraspTaskConfig.for_gripper(spec.gripper),
        sensors=(
            SegmentationSpec(),
            GelDepthSpec(pad_size_m=sensor_pad_size(spec, None)),
            ProprioSpec(),
        ),
    )
    policy = tc.ScriptedGraspPolicy.for_robot(spec)
    try:
        obs, _ = env.reset(seed=0)
        policy.reset()
        done, info = False, {}
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            done = terminated or truncated
        assert info["success"], info
        assert obs["segmentation"].max() == 2 and (obs["segmentation"] == 1).any()
    finally:
        env.close()


@pytest.mark.slow
def test_panda_scripted_grasp_on_pybullet() -> None:
    _engine("pybullet")
    env = TactileGraspEnv(
        backend="pybullet",
        robot="panda",
        object="box",
        image_size=32,
        task=tc.GraspTaskConfig.for_gripper(PANDA.gripper),
        sensors=(
            SegmentationSpec(),
            GelDepthSpec(pad_size_m=sensor_pad_size(PANDA, None)),
            ProprioSpec(),
        ),
    )
    policy = tc.ScriptedGraspPolicy.for_robot(PANDA)
    try:
        obs, _ = env.reset(seed=0)
        done, info = False, {}
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            done = terminated or truncated
        assert info["success"], info
    finally:
        env.close()


# --------------------------------------------------------------------------- visuals
def test_mesh_visuals_are_read_scaled_and_placed_from_the_urdf() -> None:
    visuals = robot_visuals(MESH_PALM)
    assert [v.link for v in visuals] == [
        "palm",
        "left_finger",
        "left_pad",
        "right_finger",
        "right_pad",
    ]
    palm = visuals[0].mesh
    # palm.obj is the unit octahedron; the URDF scales it by (0.08, 0.02, 0.03), turns it
    # 0.3 rad about z and lifts it 7 cm.
    unit = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    c, s = np.cos(0.3), np.sin(0.3)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    expected = (unit * [0.08, 0.02, 0.03]) @ turn.T + [0.0, 0.0, 0.07]
    distance = np.linalg.norm(palm.vertices[:, None] - expected[None], axis=2)
    assert len(palm.vertices) == 6 and distance.min(axis=0).max() < 1e-12  # each one there
    assert len(palm.faces) == 8 and palm.is_watertight
    with pytest.raises(ValueError, match="read-only"):
        palm.vertices[0] = 0.0  # shared by every env: nobody may move it
    assert robot_visuals(MESH_PALM)[0] is visuals[0]  # parsed once


@pytest.mark.parametrize(
    ("geometry", "pattern"),
    [
        ('<cone radius="0.01"/>', r"<cone> of link 'palm' .* supported: box, cylinder"),
        ('<mesh filename="nowhere.obj"/>', r"mesh file 'nowhere.obj' .* of link 'palm'"),
        ('<box size="0.1 0.1"/>', r"<box> visual of link 'palm' .* needs size='x y z'"),
        ('<sphere radius="big"/>', r"<sphere> visual of link 'palm' .* needs a number radius="),
    ],
)
def test_unusable_visual_geometry_names_the_link_and_file(
    tmp_path: Path, geometry: str, pattern: str
) -> None:
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(
        f'<robot name="bad"><link name="palm"><visual><geometry>{geometry}</geometry>'
        f"</visual></link></robot>"
    )
    with pytest.raises(ValueError, match=pattern):
        urdf_visuals(urdf)


def test_a_mesh_visual_robot_renders_the_same_on_both_engines() -> None:
    obj = get_object("box")
    scene = SceneSpec(robot=MESH_PALM, object=obj, gripper_start_pose=(0, 0, 0.2, 0, 0, 0))
    states, names = {}, {}
    for backend in ("pybullet", "sapien"):
        engine = make_backend(_engine(backend))
        try:
            engine.load(scene)
            states[backend], names[backend] = engine.state(), engine.link_names()
        finally:
            engine.close()
    # The engines list the links in different orders; the core matches visuals by name.
    assert names["pybullet"] != names["sapien"]
    assert sorted(names["pybullet"]) == sorted(names["sapien"])

    def segmentation(backend: str, state: tc.BackendState, visuals=None) -> np.ndarray:
        suite = SensorSuite(("segmentation",), SensorContext(image_size_px=96, robot=MESH_PALM))
        visuals = robot_visuals(MESH_PALM) if visuals is None else visuals
        suite.bind(scene_geometry(visuals, object_mesh(obj), obj, names[backend], MESH_PALM))
        return suite.observe(state)[0]["segmentation"]

    # One state (PyBullet's), its link rows put in SAPIEN's order: the same image.
    at_pybullet = states["pybullet"]
    rows = [names["pybullet"].index(name) for name in names["sapien"]]
    as_sapien = dataclasses.replace(at_pybullet, link_poses=at_pybullet.link_poses[rows])
    image = segmentation("pybullet", at_pybullet)
    np.testing.assert_array_equal(segmentation("sapien", as_sapien), image)
    # The palm mesh is in it: without that visual the robot covers fewer pixels.
    no_palm = [v for v in robot_visuals(MESH_PALM) if v.link != "palm"]
    assert (segmentation("pybullet", at_pybullet, no_palm) == 1).sum() < (image == 1).sum()
    # Each engine at its own state: the links sit where the URDF puts them on both, so the
    # images differ at most on a few outline pixels.
    for name in names["sapien"]:
        np.testing.assert_allclose(
            states["sapien"].link_poses[names["sapien"].index(name)],
            at_pybullet.link_poses[names["pybullet"].index(name)],
            atol=1e-4,
        )
    robot = (image == 1) | (segmentation("sapien", states["sapien"]) == 1)
    differ = (segmentation("sapien", states["sapien"]) == 1) != (image == 1)
    assert differ.sum() <= 0.02 * robot.sum()
