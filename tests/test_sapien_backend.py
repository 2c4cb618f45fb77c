"""The SAPIEN backend with real physics (CPU PhysX): loading, resting, jaws, squeeze, hold,
lift, breaking, determinism, blow-up handling. The slow tests lift all six objects 30 cm."""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys

import numpy as np
import pytest

# Only backends/sapien imports sapien; here it is enough to know it is installed.
if importlib.util.find_spec("sapien") is None:
    pytest.skip("sapien is not installed", allow_module_level=True)

import tactile_core as tc
from tactile_core import GripperCommand, SceneSpec
from tactile_core.base.geometry import pose_from_rpy
from tactile_core.scene.urdf import robot_visuals

ROBOT = tc.get_robot("floating_2f85")


def _scene(name: str = "cylinder", z: float | None = None, **kw: object) -> SceneSpec:
    obj = tc.get_object(name)
    zc = obj.size_m[2] / 2.0 if z is None else z
    return SceneSpec(
        robot=ROBOT, object=obj, gripper_start_pose=(0.0, 0.0, zc, 0.0, 0.0, 0.0), **kw
    )  # type: ignore[arg-type]


def _loaded(name: str = "cylinder", z: float | None = None) -> tc.PhysicsBackend:
    backend = tc.make_backend("sapien")
    backend.load(_scene(name, z))
    return backend


def _squeeze(
    backend: tc.PhysicsBackend, force: float, speed: float = 0.01, max_steps: int = 80
) -> tc.BackendState:
    """Close at ``speed`` until the mean pad force reaches ``force``, then hold one step."""
    tcp = backend.state().tcp_pose
    for _ in range(max_steps):
        backend.step(GripperCommand(tcp, speed))
        if float(np.mean(backend.state().pad_forces_n)) >= force:
            break
    backend.step(GripperCommand(tcp, 0.0))
    return backend.state()


def _grasp_and_lift(name: str, force: float, height: float, lift_steps: int) -> dict:
    """The env's sequence: descend 5 cm onto the grasp pose, close slowly to ``force``,
    hold, lift ``height`` along a straight line; return what the checks need."""
    obj = tc.get_object(name)
    grasp = np.array([0.0, 0.0, obj.size_m[2] / 2.0])
    start = grasp + [0.0, 0.0, 0.05]
    backend = tc.make_backend("sapien")
    backend.load(SceneSpec(robot=ROBOT, object=obj, gripper_start_pose=(*start, 0.0, 0.0, 0.0)))
    for k in range(1, 7):
        target = start + (grasp - start) * min(1.0, k / 5)
        backend.step(GripperCommand(pose_from_rpy(target, (0, 0, 0)), 0.0))
    holding = False
    for _ in range(20):
        holding = holding or float(np.mean(backend.state().pad_forces_n)) >= force
        backend.step(GripperCommand(pose_from_rpy(grasp, (0, 0, 0)), 0.0 if holding else 0.025))
    s0 = backend.state()
    offset0 = s0.object_com - s0.tcp_pose[:3, 3]
    min_force = np.inf
    for k in range(1, lift_steps + 3):
        target = grasp + [0.0, 0.0, height * min(1.0, k / lift_steps)]
        backend.step(GripperCommand(pose_from_rpy(target, (0, 0, 0)), 0.0))
        min_force = min(min_force, float(backend.state().pad_forces_n.min()))
    s1 = backend.state()
    return {
        "raised": float(s1.object_com[2] - s0.object_com[2]),
        "drift": float(np.linalg.norm(s1.object_com - s1.tcp_pose[:3, 3] - offset0)),
        "min_force": min_force,
        "holding": holding,
    }


# -- packaging ---------------------------------------------------------------------------------


def test_import_tactile_core_does_not_import_sapien() -> None:
    code = (
        "import sys, tactile_core; tactile_core.backend_names(); "
        "assert 'sapien' not in sys.modules, 'sapien imported'; "
        "assert 'backends.sapien' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_registered_and_conforms() -> None:
    from backends.sapien import SapienBackend

    backend = tc.make_backend("sapien")
    assert isinstance(backend, SapienBackend)
    assert isinstance(backend, tc.PhysicsBackend)
    assert tc.BACKENDS.get("sapien") is SapienBackend


def test_sapien_backend_does_not_import_pybullet() -> None:
    code = (
        "import sys, tactile_core; tactile_core.make_backend('sapien'); "
        "assert 'pybullet' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# -- particle model ------------------------------------------------------------------------------


def test_particle_model_mapping() -> None:
    from backends.sapien.particles import (
        block_modulus,
        build_particle_model,
        fem_stiffness_matrix,
        spring_stiffness_matrix,
        unit_stiffness,
    )

    spec = tc.get_object("cylinder")
    mesh = tc.tetrahedralize(spec)
    model = build_particle_model(spec, mesh, solver_gain=1.5)
    assert model.masses.sum() == pytest.approx(spec.mass_kg)
    assert np.all(model.masses > 0)
    assert len(model.stiffness) == len(mesh.edges())
    assert np.all(model.stiffness > 0)
    assert 0.8 < model.calibration < 1.6
    np.testing.assert_allclose(model.damping, spec.material.damping * model.stiffness)
    np.testing.assert_allclose(
        model.stiffness, 1.5 * model.calibration * unit_stiffness(mesh, 7.8e4)
    )
    # A block of the mesh with the c = 1 springs has the spec's Young's modulus.
    block = dataclasses.replace(tc.get_object("box"), size_m=(0.06, 0.06, 0.06))
    bmesh = tc.tetrahedralize(block)
    e = block.material.youngs_modulus_pa
    k_spr = spring_stiffness_matrix(bmesh.vertices, bmesh.edges(), unit_stiffness(bmesh, e))
    for axis in range(3):
        assert block_modulus(bmesh.vertices, k_spr, axis) == pytest.approx(e, rel=0.1)
    k_fem = fem_stiffness_matrix(bmesh, e, block.material.poisson_ratio)
    assert block_modulus(bmesh.vertices, k_fem, 0) == pytest.approx(e, rel=1e-6)


# -- loading and resting ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["cylinder", "box"])
def test_load_shapes(name: str) -> None:
    backend = _loaded(name)
    s = backend.state()
    n = len(tc.tetrahedralize(tc.get_object(name)).vertices)
    assert s.time_s == 0.0
    assert s.object_vertices.shape == (n, 3)
    assert s.tcp_pose.shape == (4, 4)
    assert s.pad_poses.shape == (2, 4, 4)
    assert s.finger_positions_m.shape == (2,) and s.finger_velocities_mps.shape == (2,)
    assert s.pad_forces_n.shape == (2,)
    np.testing.assert_allclose(s.finger_positions_m, 0.0, atol=1e-6)
    assert s.pad_gap_m == pytest.approx(ROBOT.gripper.stroke_m, abs=1e-5)
    np.testing.assert_allclose(s.pad_forces_n, 0.0)
    # One pose per reported link; every link with a URDF visual among them.
    assert s.link_poses.shape == (len(backend.link_names()), 4, 4)
    assert {v.link for v in robot_visuals(ROBOT)} <= set(backend.link_names())
    # Pad frames: +z of the left pad points at the right one, the TCP midway between.
    assert s.pad_poses[0, :3, 2] @ s.tcp_pose[:3, 0] == pytest.approx(1.0, abs=1e-5)
    np.testing.assert_allclose(s.pad_poses[:, :3, 3].mean(0), s.tcp_pose[:3, 3], atol=1e-6)
    # The state is a copy.
    s.object_vertices[:] = 0.0
    assert np.abs(backend.state().object_vertices).max() > 0.01
    backend.close()


def test_substep_is_read_from_its_entry_in_the_spec() -> None:
    backend = tc.make_backend("sapien")
    try:
        backend.load(_scene("box"))
        assert backend.physics_dt_s == 0.05 / 12  # the default, 1/240 s
        sim = tc.SimulationSpec(physics_dt_s={"sapien": 0.0025, "pybullet": 0.0005})
        backend.load(_scene("box", simulation=sim))
        assert backend.physics_dt_s == pytest.approx(0.0025)
        backend.step(GripperCommand(backend.state().tcp_pose, 0.0))
        assert backend.state().time_s == pytest.approx(0.05)  # 20 substeps, one period
    finally:
        backend.close()


def test_object_rests_stably() -> None:
    backend = _loaded("cylinder", z=0.2)
    rest = tc.tetrahedralize(tc.get_object("cylinder")).vertices
    s0 = backend.state()
    tcp = s0.tcp_pose
    for _ in range(20):
        backend.step(GripperCommand(tcp, 0.0))
    s1 = backend.state()
    assert s1.time_s == pytest.approx(1.0)
    assert np.linalg.norm(s1.object_com - s0.object_com) < 1e-3
    # Close to the rest shape: a sag of a few millimetres under its own weight at most.
    assert np.abs(s1.object_vertices - rest).max() < 4e-3
    assert 0.0 <= s1.object_vertices[:, 2].min() < 3e-3
    np.testing.assert_allclose(s1.pad_forces_n, 0.0)


def test_start_pose_and_tracking() -> None:
    backend = tc.make_backend("sapien")
    backend.load(
        SceneSpec(
            robot=ROBOT,
            object=tc.get_object("box"),
            gripper_start_pose=(0.1, -0.05, 0.3, 0.0, 0.0, 0.4),
        )
    )
    s = backend.state()
    np.testing.assert_allclose(s.tcp_pose, pose_from_rpy((0.1, -0.05, 0.3), (0, 0, 0.4)), atol=1e-5)
    target = pose_from_rpy((0.12, -0.04, 0.32), (0.0, 0.0, 0.5))
    for _ in range(3):
        backend.step(GripperCommand(target, 0.0))
    np.testing.assert_allclose(backend.state().tcp_pose, target, atol=2e-4)


# -- jaws ----------------------------------------------------------------------------------------


def test_jaws_follow_commanded_speed_in_free_air() -> None:
    backend = _loaded("box", z=0.3)
    tcp = backend.state().tcp_pose
    q0 = backend.state().finger_positions_m
    for _ in range(4):
        backend.step(GripperCommand(tcp, 0.02))
    s = backend.state()
    np.testing.assert_allclose(s.finger_positions_m - q0, 0.02 * 0.2, rtol=0.05)
    np.testing.assert_allclose(s.finger_velocities_mps, 0.02, rtol=0.05)
    assert s.pad_gap_m == pytest.approx(0.085 - 2 * 0.004, abs=3e-4)
    q1 = s.finger_positions_m
    for _ in range(4):
        backend.step(GripperCommand(tcp, 0.0))
    np.testing.assert_allclose(backend.state().finger_positions_m, q1, atol=2e-4)
    for _ in range(2):
        backend.step(GripperCommand(tcp, -0.02))
    np.testing.assert_allclose(backend.state().finger_positions_m, q1 - 0.002, atol=2e-4)
    for _ in range(10):
        backend.step(GripperCommand(tcp, -0.05))
    np.testing.assert_allclose(backend.state().finger_positions_m, 0.0, atol=1e-4)


@pytest.fixture(scope="module")
def squeezed() -> tuple[tc.PhysicsBackend, tc.BackendState, list[tc.BackendState]]:
    backend = _loaded("cylinder")
    s = _squeeze(backend, 8.0)
    tcp = s.tcp_pose
    held = []
    for _ in range(10):
        backend.step(GripperCommand(tcp, 0.0))
        held.append(backend.state())
    return backend, s, held


def test_squeeze_gives_equal_forces_and_a_smaller_gap(squeezed) -> None:
    _, s, _ = squeezed
    width = tc.get_object("cylinder").rest_width_m
    assert np.all(s.pad_forces_n > 4.0)
    assert s.pad_forces_n.min() / s.pad_forces_n.max() > 0.8
    assert 0.5 * width < s.pad_gap_m < width
    # The particles next to the pads are squeezed inwards, not passed through.
    v, pads = s.object_vertices, s.pad_poses[:, :3, 3]
    assert v[:, 0].min() > pads[0, 0] - 0.006 and v[:, 0].max() < pads[1, 0] + 0.006


def test_hold_keeps_force(squeezed) -> None:
    _, s, held = squeezed
    forces = np.array([h.pad_forces_n for h in held])
    assert np.all(forces > 0.7 * s.pad_forces_n)
    assert np.all(forces < 1.3 * s.pad_forces_n)
    gaps = np.array([h.pad_gap_m for h in held])
    assert np.ptp(gaps) < 5e-4


def test_full_speed_close_breaks_cylinder() -> None:
    obj = tc.get_object("cylinder")
    backend = _loaded("cylinder")
    tcp = backend.state().tcp_pose
    broken = False
    for _ in range(20):
        backend.step(GripperCommand(tcp, ROBOT.gripper.max_closing_speed_mps))
        s = backend.state()
        compression = 1.0 - s.pad_gap_m / obj.rest_width_m
        if (
            s.pad_forces_n.max() > obj.material.burst_force_n
            or compression > obj.material.compression_limit
        ):
            broken = True
            break
    assert broken
    assert np.all(s.pad_forces_n <= ROBOT.gripper.force_limit_n * 1.1)


@pytest.mark.parametrize("name", ["cylinder", "box"])
def test_lift_10cm(name: str) -> None:
    r = _grasp_and_lift(name, force=5.0, height=0.1, lift_steps=14)
    assert r["holding"]
    assert r["raised"] > 0.09
    assert r["drift"] < 0.01
    assert r["min_force"] > 0.5


@pytest.mark.slow
@pytest.mark.parametrize(
    "name,force",
    [
        ("cylinder", 5.0),
        ("box", 5.0),
        ("cylinder_small", 3.0),
        ("box_small", 3.0),
        ("cylinder_large", 15.0),
        ("box_large", 15.0),
    ],
)
def test_lift_every_object_30cm(name: str, force: float) -> None:
    r = _grasp_and_lift(name, force=force, height=0.3, lift_steps=40)
    assert r["holding"]
    assert r["raised"] > 0.27
    assert r["drift"] < 0.03


# -- determinism, reset, errors -------------------------------------------------------------


def _scripted(backend: tc.PhysicsBackend) -> tc.BackendState:
    tcp = backend.state().tcp_pose
    for k in range(20):
        target = tcp.copy()
        target[2, 3] += 0.003 * max(0, k - 15)
        backend.step(GripperCommand(target, 0.025 if k < 13 else 0.0))
    return backend.state()


def test_deterministic_and_reset_by_reload() -> None:
    a, b = tc.make_backend("sapien"), tc.make_backend("sapien")
    a.load(_scene("cylinder"))
    b.load(_scene("cylinder"))
    sa, sb = _scripted(a), _scripted(b)
    assert sa.pad_forces_n.max() > 0.0
    for field in (
        "tcp_pose",
        "finger_positions_m",
        "pad_forces_n",
        "object_vertices",
        "link_poses",
        "pad_poses",
    ):
        np.testing.assert_array_equal(getattr(sa, field), getattr(sb, field))
    a.load(_scene("cylinder"))
    assert a.state().time_s == 0.0
    np.testing.assert_array_equal(_scripted(a).object_vertices, sa.object_vertices)
    a.close()
    a.load(_scene("box"))
    assert a.state().object_vertices.shape == (
        len(tc.tetrahedralize(tc.get_object("box")).vertices),
        3,
    )


def test_blow_up_returns_nan_and_does_not_raise() -> None:
    backend = _loaded("cylinder")
    tcp = backend.state().tcp_pose
    body = backend.sapien_scene.physx_system.rigid_dynamic_components[0]  # type: ignore[attr-defined]
    body.set_linear_velocity([float("nan"), 0.0, 0.0])
    backend.step(GripperCommand(tcp, 0.0))
    s = backend.state()
    assert np.isnan(s.object_vertices).all()
    assert np.isnan(s.pad_forces_n).all()
    backend.step(GripperCommand(tcp, 0.01))
    assert backend.state().time_s == pytest.approx(0.1)


def test_bad_input() -> None:
    backend = tc.make_backend("sapien")
    with pytest.raises(RuntimeError, match="load"):
        backend.state()
    backend.load(_scene("box"))
    tcp = backend.state().tcp_pose
    with pytest.raises(ValueError, match="tcp_target"):
        backend.step(GripperCommand(np.eye(3), 0.0))
    bad = tcp.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="tcp_target"):
        backend.step(GripperCommand(bad, 0.0))
    with pytest.raises(ValueError, match="finger_speed_mps"):
        backend.step(GripperCommand(tcp, float("inf")))
