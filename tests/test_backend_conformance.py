"""One conformance suite, written once, run against every registered backend.

It uses only the :class:`tactile_core.PhysicsBackend` Protocol, so a new engine passes it by
implementing the Protocol; nothing here knows which engine it is talking to.
"""

from __future__ import annotations

import numpy as np
import pytest

from tactile_core import (
    GripperCommand,
    PhysicsBackend,
    SceneSpec,
    backend_names,
    get_object,
    get_robot,
    make_backend,
    tetrahedralize,
)
from tactile_core.backend import PROTOCOL_METHODS
from tactile_core.geometry import pose_from_rpy

ROBOT = get_robot("floating_2f85")
MAX_SPEED = ROBOT.gripper.max_closing_speed_mps


@pytest.fixture(params=backend_names())
def backend(request: pytest.FixtureRequest) -> PhysicsBackend:
    engine = make_backend(request.param)
    yield engine
    engine.close()


def grasp_scene(object_name: str = "cylinder", tcp_height_m: float | None = None) -> SceneSpec:
    obj = get_object(object_name)
    z = obj.size_m[2] / 2 if tcp_height_m is None else tcp_height_m
    return SceneSpec(robot=ROBOT, object=obj, gripper_start_pose=(0.0, 0.0, z, 0.0, 0.0, 0.0))


def drive(backend: PhysicsBackend, tcp_xyz, speed_mps: float, steps: int):
    target = pose_from_rpy(tcp_xyz, (0.0, 0.0, 0.0))
    for _ in range(steps):
        backend.step(GripperCommand(target, speed_mps))
    return backend.state()


def squeeze(backend: PhysicsBackend, tcp_xyz, force_n: float, max_steps: int = 60):
    """Close at 40% speed until the mean pad force reaches ``force_n``, then hold."""
    state = backend.state()
    for _ in range(max_steps):
        if state.pad_forces_n.mean() >= force_n:
            break
        state = drive(backend, tcp_xyz, 0.4 * MAX_SPEED, 1)
    return state


def test_backend_implements_protocol(backend: PhysicsBackend) -> None:
    assert isinstance(backend, PhysicsBackend)
    assert backend.name in backend_names()
    # runtime_checkable only checks that the names exist: check they are methods.
    for method in PROTOCOL_METHODS:
        assert callable(getattr(type(backend), method, None)), method


def test_load_reports_a_consistent_state(backend: PhysicsBackend) -> None:
    scene = grasp_scene("cylinder")
    backend.load(scene)
    state = backend.state()
    mesh = tetrahedralize(scene.object)
    start = np.array(scene.gripper_start_pose[:3])

    assert state.tcp_pose.shape == (4, 4)
    np.testing.assert_allclose(state.tcp_pose[:3, 3], start, atol=2e-3)
    np.testing.assert_allclose(state.tcp_pose[:3, :3], np.eye(3), atol=1e-2)
    np.testing.assert_allclose(state.finger_positions_m, [0.0, 0.0], atol=2e-3)
    assert state.pad_gap_m == pytest.approx(ROBOT.gripper.stroke_m, abs=3e-3)
    assert state.object_vertices.shape == mesh.vertices.shape
    np.testing.assert_allclose(state.object_vertices, mesh.vertices, atol=5e-3)
    assert state.object_com[2] == pytest.approx(scene.object.size_m[2] / 2, abs=5e-3)
    np.testing.assert_array_less(state.pad_forces_n, 0.2)

    # Pad frames: +z faces the other jaw, the left pad on -x, both at the TCP height.
    x_axis = state.tcp_pose[:3, 0]
    assert state.pad_poses.shape == (2, 4, 4)
    assert state.pad_poses[0, :3, 2] @ x_axis > 0.99
    assert state.pad_poses[1, :3, 2] @ x_axis < -0.99
    left, right = state.pad_poses[0, :3, 3], state.pad_poses[1, :3, 3]
    assert (right - left) @ x_axis == pytest.approx(state.pad_gap_m, abs=1e-3)
    np.testing.assert_allclose((left + right) / 2, state.tcp_pose[:3, 3], atol=2e-3)

    visuals = backend.robot_visuals()
    assert visuals, "the robot must be renderable"
    assert all(0 <= v.link_index < len(state.link_poses) for v in visuals)
    assert state.link_poses.shape[1:] == (4, 4)

    # Link names: one per row of link_poses; the pad rows are the pad frames.
    names = backend.link_names()
    assert len(names) == len(state.link_poses) and len(set(names)) == len(names)
    for i, pad in enumerate(ROBOT.gripper.pad_links):
        np.testing.assert_allclose(
            state.link_poses[names.index(pad)], state.pad_poses[i], atol=1e-6
        )
    assert ROBOT.gripper.base_link in names


def test_object_rests_stably(backend: PhysicsBackend) -> None:
    scene = grasp_scene("box", tcp_height_m=0.3)
    backend.load(scene)
    rest = backend.state().object_vertices
    state = drive(backend, (0.0, 0.0, 0.3), 0.0, 20)  # 1 s
    assert np.isfinite(state.object_vertices).all()
    assert np.abs(state.object_vertices - rest).max() < 5e-3
    np.testing.assert_array_less(state.pad_forces_n, 0.2)


def test_jaws_follow_the_commanded_speed_in_free_air(backend: PhysicsBackend) -> None:
    backend.load(grasp_scene("cylinder", tcp_height_m=0.3))
    state = drive(backend, (0.0, 0.0, 0.3), 0.5 * MAX_SPEED, 10)  # 0.5 s at half speed
    expected = 0.5 * MAX_SPEED * 0.5
    np.testing.assert_allclose(state.finger_positions_m, expected, rtol=0.25)
    assert state.pad_gap_m == pytest.approx(ROBOT.gripper.stroke_m - 2 * expected, abs=6e-3)
    state = drive(backend, (0.0, 0.0, 0.3), -MAX_SPEED, 10)
    np.testing.assert_allclose(state.finger_positions_m, 0.0, atol=2e-3)
    np.testing.assert_array_less(state.pad_forces_n, 0.2)


def test_squeeze_gives_balanced_force_and_hold_keeps_it(backend: PhysicsBackend) -> None:
    scene = grasp_scene("cylinder")
    backend.load(scene)
    tcp = scene.gripper_start_pose[:3]
    state = squeeze(backend, tcp, 6.0)
    left, right = state.pad_forces_n
    assert left > 1.0 and right > 1.0
    assert 0.5 < left / right < 2.0
    width = scene.object.rest_width_m
    assert 0.6 * width < state.pad_gap_m < width
    held = drive(backend, tcp, 0.0, 10)
    assert held.pad_forces_n.min() > 1.0
    assert held.pad_gap_m == pytest.approx(state.pad_gap_m, abs=3e-3)


@pytest.mark.parametrize("object_name", ["cylinder", "box"])
def test_lift_carries_the_object(backend: PhysicsBackend, object_name: str) -> None:
    scene = grasp_scene(object_name)
    backend.load(scene)
    x, y, z = scene.gripper_start_pose[:3]
    squeeze(backend, (x, y, z), 8.0)
    before = drive(backend, (x, y, z), 0.0, 2)
    for k in range(1, 21):  # 10 cm in 1 s
        drive(backend, (x, y, z + 0.1 * k / 20), 0.0, 1)
    after = drive(backend, (x, y, z + 0.1), 0.0, 5)
    rise = after.object_com[2] - before.object_com[2]
    assert rise == pytest.approx(0.1, abs=0.02)
    assert after.tcp_pose[2, 3] == pytest.approx(z + 0.1, abs=5e-3)


def test_full_speed_closing_breaks_the_object(backend: PhysicsBackend) -> None:
    scene = grasp_scene("cylinder")
    backend.load(scene)
    material = scene.object.material
    peak_force, peak_compression = 0.0, 0.0
    for _ in range(30):
        state = drive(backend, scene.gripper_start_pose[:3], MAX_SPEED, 1)
        peak_force = max(peak_force, float(state.pad_forces_n.max()))
        if state.pad_forces_n.min() > 0.2:
            peak_compression = max(
                peak_compression, 1 - state.pad_gap_m / scene.object.rest_width_m
            )
    assert peak_force > material.burst_force_n or peak_compression > material.compression_limit


def test_runs_are_deterministic_and_load_resets(backend: PhysicsBackend) -> None:
    scene = grasp_scene("box")

    def run() -> tuple[np.ndarray, np.ndarray, float]:
        backend.load(scene)
        state = drive(backend, scene.gripper_start_pose[:3], 0.6 * MAX_SPEED, 12)
        return state.object_vertices, state.pad_forces_n, state.pad_gap_m

    first, second = run(), run()
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    assert first[2] == second[2]
    backend.load(scene)
    np.testing.assert_allclose(backend.state().finger_positions_m, 0.0, atol=2e-3)
