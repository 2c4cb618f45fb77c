"""PyBullet-specific checks of the physics backend, with real physics.

The engine-independent behaviour (shapes, reset, squeeze, lift, determinism) is covered for
every backend by ``tests/test_backend_conformance.py``; this file pins down what is particular
to PyBullet: the FEM node order, the torque-driven jaws, the force clamp, the box floor, the
arm. The expensive rollouts are shared through module-scoped fixtures.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

pytest.importorskip("pybullet")

import pybullet as p

from backends.pybullet import PyBulletBackend
from backends.pybullet.gripper import pose_from_pos_quat
from backends.pybullet.softbody import COLLISION_MARGIN_M, _match_nodes, rest_pose
from tactile_core import (
    BackendState,
    GripperCommand,
    PhysicsBackend,
    SceneSpec,
    SimulationSpec,
    get_object,
    get_robot,
    make_backend,
    tetrahedralize,
)
from tactile_core.scene.urdf import robot_visuals

DT = SimulationSpec().control_dt_s


def scene_for(
    name: str, *, z: float | None = None, robot: str = "floating_2f85", **kw: object
) -> SceneSpec:
    """A scene with the TCP at the env's grasp height (or at ``z``): the object's mid-height,
    raised where needed to keep the palm 5 mm above the object's top."""
    obj = get_object(name)
    palm = get_robot(robot).gripper.palm_height_m
    height = max(obj.size_m[2] / 2, obj.size_m[2] + 0.005 - palm) if z is None else z
    return SceneSpec(
        robot=get_robot(robot), object=obj, gripper_start_pose=(0, 0, height, 0, 0, 0), **kw
    )


def run(backend: PyBulletBackend, tcp: np.ndarray, speed: float, steps: int) -> BackendState:
    for _ in range(steps):
        backend.step(GripperCommand(tcp, speed))
    return backend.state()


def close_until(
    backend: PyBulletBackend,
    width_m: float,
    force_n: float,
    speed: float = 0.02,
    max_steps: int = 60,
) -> BackendState:
    """Approach at full speed to 5 mm from the object, close at ``speed`` until the mean pad
    force passes ``force_n``, then hold 4 steps."""
    state = backend.state()
    tcp = state.tcp_pose
    while state.pad_gap_m - 0.05 * DT * 2 > width_m + 0.01:
        backend.step(GripperCommand(tcp, 0.05))
        state = backend.state()
    for _ in range(max_steps):
        backend.step(GripperCommand(tcp, speed))
        if backend.state().pad_forces_n.mean() > force_n:
            break
    return run(backend, tcp, 0.0, 4)


def careful_grasp(backend: PyBulletBackend, name: str, force_n: float) -> BackendState:
    return close_until(backend, get_object(name).rest_width_m, force_n)


def lift(backend: PyBulletBackend, height_m: float, duration_s: float) -> BackendState:
    """Raise the TCP along a minimum-jerk profile, jaws holding, then settle 2 steps."""
    start = backend.state().tcp_pose
    steps = round(duration_s / DT)
    for i in range(1, steps + 1):
        u = i / steps
        target = start.copy()
        target[2, 3] += height_m * (10 * u**3 - 15 * u**4 + 6 * u**5)
        backend.step(GripperCommand(target, 0.0))
    return run(backend, target, 0.0, 2)


@pytest.fixture(scope="module")
def backend():
    b = PyBulletBackend()
    yield b
    b.close()


# ---------------------------------------------------------------------------- loading
def test_registered_and_protocol() -> None:
    b = make_backend("pybullet")
    assert isinstance(b, PyBulletBackend)
    assert isinstance(b, PhysicsBackend)
    assert PyBulletBackend.name == "pybullet"


def test_load_shapes_and_node_order(backend: PyBulletBackend) -> None:
    scene = scene_for("box", object_position_m=(0.01, -0.02, 0.0), object_yaw_rad=0.4)
    backend.load(scene)
    s = backend.state()
    mesh = tetrahedralize(scene.object)
    assert s.object_vertices.shape == mesh.vertices.shape
    # TetMesh node order, placed at the scene pose (lifted by the contact margin).
    pose = rest_pose(scene.object_position_m, scene.object_yaw_rad)
    expected = mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
    np.testing.assert_allclose(s.object_vertices, expected, atol=1e-7)
    assert s.time_s == 0.0
    assert s.tcp_pose.shape == (4, 4) and s.pad_poses.shape == (2, 4, 4)
    np.testing.assert_allclose(s.tcp_pose[:3, 3], [0, 0, 0.04], atol=1e-6)
    np.testing.assert_allclose(s.finger_positions_m, 0.0, atol=1e-9)
    assert s.pad_gap_m == pytest.approx(0.085, abs=1e-6)
    np.testing.assert_array_equal(s.pad_forces_n, 0.0)
    # Pad frames: +z of each pad points at the other jaw; +y towards the palm (world +z).
    np.testing.assert_allclose(s.pad_poses[0, :3, 2], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(s.pad_poses[1, :3, 2], [-1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(s.pad_poses[:, :3, 1], [[0, 0, 1], [0, 0, 1]], atol=1e-6)
    # The core's URDF visuals all find their link among the rows the backend reports.
    visuals = robot_visuals(scene.robot)
    assert len(visuals) == 6  # palm (2 boxes), 2 fingers, 2 pads
    assert {v.link for v in visuals} <= set(backend.link_names())
    assert len(backend.link_names()) == len(s.link_poses)


def test_node_permutation_is_recovered_or_refused() -> None:
    # PyBullet 3.2.7 keeps the VTK node order; the fallback must still be right if not.
    nodes = tetrahedralize(get_object("cylinder_small")).vertices
    order = np.random.default_rng(0).permutation(len(nodes))
    raw = nodes[order]
    recovered = _match_nodes(raw, nodes, "cylinder_small")
    np.testing.assert_array_equal(raw[recovered], nodes)
    with pytest.raises(RuntimeError, match="do not match"):
        _match_nodes(raw + 0.01, nodes, "cylinder_small")


def test_visuals_match_collision_geometry(backend: PyBulletBackend) -> None:
    backend.load(scene_for("cylinder"))
    s = backend.state()
    by_link = {}
    for v in robot_visuals(get_robot("floating_2f85")):
        by_link.setdefault(v.link, []).append(v.mesh)
    # The pad link's box spans 3 mm behind its frame: its front face is the pad surface.
    pad_row = next(i for i, m in enumerate(s.link_poses) if np.allclose(m, s.pad_poses[0]))
    (pad_box,) = by_link[backend.link_names()[pad_row]]
    np.testing.assert_allclose(
        pad_box.bounds, [[-0.01, -0.02, -0.003], [0.01, 0.02, 0.0]], atol=1e-9
    )


def _pybullet_visuals(backend: PyBulletBackend) -> dict[str, list[trimesh.Trimesh]]:
    """PyBullet's own reading of the loaded robot's visuals (getVisualShapeData), turned into
    triangles the way this backend rendered them before the core read the URDF itself."""
    names = backend.link_names()
    out: dict[str, list[trimesh.Trimesh]] = {}
    for shape in p.getVisualShapeData(backend._robot, physicsClientId=backend.client_id):
        link, geom, dims = shape[1], shape[2], shape[3]
        if geom == p.GEOM_BOX:
            mesh = trimesh.creation.box(extents=dims[:3])
        elif geom == p.GEOM_CYLINDER:
            mesh = trimesh.creation.cylinder(radius=dims[1], height=dims[0], sections=24)
        elif geom == p.GEOM_SPHERE:
            mesh = trimesh.creation.icosphere(subdivisions=2, radius=dims[0])
        else:
            assert geom == p.GEOM_MESH
            mesh = trimesh.load(shape[4].decode(), force="mesh")
            if tuple(dims[:3]) != (1.0, 1.0, 1.0):
                mesh.apply_scale(dims[:3])
        mesh.apply_transform(pose_from_pos_quat(shape[5], shape[6]))
        out.setdefault(names[link + 1], []).append(mesh)
    return out


@pytest.mark.parametrize("robot", ["floating_2f85", "arm6_2f85", "panda"])
def test_core_visuals_are_what_pybullet_reads_from_the_urdf(robot: str) -> None:
    """Primitives (boxes, cylinders) and meshes (the Panda's, turned by their origins): the
    core's triangles are PyBullet's to the bit, so PyBullet's images did not change."""
    # A client of its own: after loading the Panda, a PyBullet client reloading another
    # scene is not bit-identical to a fresh one (test_deterministic_... uses the shared one).
    backend = PyBulletBackend()
    try:
        backend.load(scene_for("box_small", z=0.3, robot=robot))
        theirs = _pybullet_visuals(backend)
    finally:
        backend.close()
    ours: dict[str, list[trimesh.Trimesh]] = {}
    for visual in robot_visuals(get_robot(robot)):
        ours.setdefault(visual.link, []).append(visual.mesh)
    assert ours.keys() == theirs.keys()
    for link, meshes in ours.items():
        assert len(meshes) == len(theirs[link]), link
        for mine, engine in zip(meshes, theirs[link], strict=True):
            np.testing.assert_array_equal(mine.faces, engine.faces)
            np.testing.assert_array_equal(mine.vertices, engine.vertices)


def test_reload_resets_everything(backend: PyBulletBackend) -> None:
    scene = scene_for("cylinder")
    backend.load(scene)
    fresh = backend.state()
    run(backend, fresh.tcp_pose, 0.05, 6)
    backend.load(scene)
    again = backend.state()
    np.testing.assert_array_equal(again.object_vertices, fresh.object_vertices)
    np.testing.assert_array_equal(again.finger_positions_m, fresh.finger_positions_m)
    assert again.time_s == 0.0


def test_bad_input_gives_clear_errors() -> None:
    b = PyBulletBackend()
    with pytest.raises(RuntimeError, match="load"):
        b.state()
    b.load(scene_for("cylinder_small"))
    tcp = b.state().tcp_pose
    with pytest.raises(ValueError, match="tcp_target"):
        b.step(GripperCommand(np.eye(3), 0.0))
    with pytest.raises(ValueError, match="finger_speed_mps"):
        b.step(GripperCommand(tcp, float("nan")))
    with pytest.raises(TypeError, match="SceneSpec"):
        b.load("cylinder")  # type: ignore[arg-type]
    robot = get_robot("floating_2f85")
    missing = dataclasses.replace(
        robot, gripper=dataclasses.replace(robot.gripper, urdf="nowhere/none.urdf")
    )
    with pytest.raises(ValueError, match="does not exist"):
        b.load(dataclasses.replace(scene_for("cylinder"), robot=missing))
    with pytest.raises(RuntimeError, match="load"):
        b.state()  # a failed load leaves the backend unloaded, not half-built
    b.close()
    b.close()  # idempotent


# ---------------------------------------------------------------------------- physics
@pytest.fixture(scope="module")
def free_air(backend: PyBulletBackend) -> dict[str, BackendState]:
    """Jaw moves high above the untouched cylinder: >= 1 s of the object resting."""
    backend.load(scene_for("cylinder", z=0.35))
    tcp = backend.state().tcp_pose
    out = {"start": backend.state()}
    out["closing"] = run(backend, tcp, 0.03, 8)  # 0.4 s at 3 cm/s per jaw
    out["held"] = run(backend, tcp, 0.0, 3)
    out["opened"] = run(backend, tcp, -0.05, 6)
    out["fast"] = run(backend, tcp, 1.0, 4)  # beyond the rated speed
    out["end"] = run(backend, tcp, 0.0, 1)
    return out


def test_object_rests_on_box_floor(free_air) -> None:
    # The floor is a box: on a GEOM_PLANE, PyBullet 3.2.7 soft bodies float up to z = 0.1.
    s0, s1 = free_air["start"], free_air["end"]
    assert s1.time_s >= 1.0
    assert np.linalg.norm(s1.object_com - s0.object_com) < 2e-3
    assert s1.object_vertices[:, 2].min() == pytest.approx(COLLISION_MARGIN_M, abs=1e-3)
    height = np.ptp(s1.object_vertices[:, 2])
    assert height == pytest.approx(get_object("cylinder").size_m[2], rel=0.03)


def test_jaws_follow_speed_in_free_air_and_hold(free_air) -> None:
    s = free_air["closing"]
    np.testing.assert_allclose(s.finger_positions_m, 0.012, atol=1e-3)
    np.testing.assert_allclose(s.finger_velocities_mps, 0.03, atol=3e-3)
    assert s.pad_gap_m == pytest.approx(0.085 - 0.024, abs=2e-3)
    np.testing.assert_array_equal(s.pad_forces_n, 0.0)  # no contact: no force
    held = free_air["held"]
    np.testing.assert_allclose(held.finger_positions_m, s.finger_positions_m, atol=5e-4)
    np.testing.assert_allclose(free_air["opened"].finger_positions_m, 0.0, atol=1e-3)
    # Commands beyond the rated speed (5 cm/s) are clipped to it: 4 steps = 1 cm.
    np.testing.assert_allclose(free_air["fast"].finger_positions_m, 0.01, atol=1.5e-3)


@pytest.fixture(scope="module")
def cylinder_grasp(backend: PyBulletBackend) -> dict[str, BackendState]:
    """Careful close on the cylinder, a hold, and a 10 cm lift (shared by several tests)."""
    backend.load(scene_for("cylinder"))
    out = {"start": backend.state()}
    out["squeeze"] = careful_grasp(backend, "cylinder", 8.0)
    out["hold"] = run(backend, out["squeeze"].tcp_pose, 0.0, 6)
    out["lift"] = lift(backend, 0.10, 0.6)
    return out


def test_squeeze_gives_equal_forces_and_partial_gap(cylinder_grasp) -> None:
    s = cylinder_grasp["squeeze"]
    width = get_object("cylinder").rest_width_m
    assert np.all(s.pad_forces_n > 4.0)
    assert abs(s.pad_forces_n[0] - s.pad_forces_n[1]) < 0.2 * s.pad_forces_n.mean()
    assert 0.6 * width < s.pad_gap_m < width
    # Jaw travel and pad gap agree (gap = stroke - both travels).
    assert s.pad_gap_m == pytest.approx(0.085 - s.finger_positions_m.sum(), abs=1e-4)


def test_hold_keeps_force(cylinder_grasp) -> None:
    f0 = cylinder_grasp["squeeze"].pad_forces_n
    f1 = cylinder_grasp["hold"].pad_forces_n
    np.testing.assert_allclose(f1, f0, rtol=0.25)


def test_lift_carries_cylinder(cylinder_grasp) -> None:
    before, after = cylinder_grasp["hold"], cylinder_grasp["lift"]
    tcp_rise = after.tcp_pose[2, 3] - before.tcp_pose[2, 3]
    assert tcp_rise == pytest.approx(0.10, abs=2e-3)
    assert after.object_com[2] - before.object_com[2] == pytest.approx(tcp_rise, abs=0.02)
    assert np.all(after.pad_forces_n > 0.0)


def test_lift_carries_box(backend: PyBulletBackend) -> None:
    backend.load(scene_for("box"))
    before = careful_grasp(backend, "box", 8.0)
    after = lift(backend, 0.10, 0.6)
    assert after.object_com[2] - before.object_com[2] == pytest.approx(0.10, abs=0.02)


def test_large_box_2kg_lifted_with_good_grasp(backend: PyBulletBackend) -> None:
    backend.load(scene_for("box_large"))
    before = careful_grasp(backend, "box_large", 24.0)
    assert before.pad_forces_n.max() < get_object("box_large").material.burst_force_n
    after = lift(backend, 0.10, 0.6)
    assert after.object_com[2] - before.object_com[2] == pytest.approx(0.10, abs=0.02)


def test_full_speed_close_breaks_cylinder(backend: PyBulletBackend) -> None:
    obj = get_object("cylinder")
    backend.load(scene_for("cylinder"))
    s = run(backend, backend.state().tcp_pose, obj.size_m[0], 14)  # clipped to 5 cm/s
    compression = 1.0 - s.pad_gap_m / obj.rest_width_m
    assert (
        s.pad_forces_n.max() > obj.material.burst_force_n
        or compression > obj.material.compression_limit
    )
    # The drive squeezes until the force clamp.
    assert s.pad_forces_n.max() == pytest.approx(
        get_robot("floating_2f85").gripper.force_limit_n, rel=0.1
    )


def test_deterministic_across_loads_and_instances(backend: PyBulletBackend) -> None:
    scene = scene_for("box_small", object_yaw_rad=0.3, seed=3)

    def rollout(b: PyBulletBackend) -> np.ndarray:
        b.load(scene)
        s = run(b, b.state().tcp_pose, 0.05, 6)
        return np.concatenate([s.object_vertices.ravel(), s.pad_forces_n, s.finger_positions_m])

    other = PyBulletBackend()
    try:
        # ``backend`` was used before (reload path), ``other`` is a fresh client.
        np.testing.assert_array_equal(rollout(backend), rollout(other))
    finally:
        other.close()


def test_physics_step_is_read_from_its_entry_in_the_spec(backend: PyBulletBackend) -> None:
    def fixed_step(sim: SimulationSpec) -> float:
        backend.load(scene_for("cylinder_small", simulation=sim))
        params = p.getPhysicsEngineParameters(physicsClientId=backend.client_id)
        return params["fixedTimeStep"]

    assert fixed_step(SimulationSpec()) == pytest.approx(0.001)
    assert fixed_step(SimulationSpec(physics_dt_s={"pybullet": 0.0005})) == pytest.approx(5e-4)
    # Another engine's entry is not PyBullet's.
    assert fixed_step(SimulationSpec(physics_dt_s={"sapien": 0.0025})) == pytest.approx(0.001)
    backend.step(GripperCommand(backend.state().tcp_pose, 0.0))
    assert backend.state().time_s == pytest.approx(DT)


def test_stiff_object_does_not_raise(backend: PyBulletBackend) -> None:
    obj = get_object("cylinder_small")
    stiff = dataclasses.replace(
        obj, material=dataclasses.replace(obj.material, youngs_modulus_pa=5e8)
    )
    sim = SimulationSpec(control_dt_s=0.05, physics_dt_s={"pybullet": 0.05})  # split into 1 ms
    backend.load(
        SceneSpec(
            robot=get_robot("floating_2f85"),
            object=stiff,
            simulation=sim,
            gripper_start_pose=(0, 0, 0.032, 0, 0, 0),
        )
    )
    s = run(backend, backend.state().tcp_pose, 0.05, 3)
    assert s.object_vertices.shape == (len(tetrahedralize(stiff).vertices), 3)
    assert s.pad_forces_n.shape == (2,) and np.all(s.pad_forces_n >= 0)


# ---------------------------------------------------------------------------- arm
def test_arm_starts_at_pose_and_tracks(backend: PyBulletBackend) -> None:
    backend.load(scene_for("cylinder", z=0.2, robot="arm6_2f85"))
    s = backend.state()
    np.testing.assert_allclose(s.tcp_pose[:3, 3], [0, 0, 0.2], atol=2e-3)
    np.testing.assert_allclose(s.tcp_pose[:3, :3], np.eye(3), atol=1e-2)
    assert s.pad_gap_m == pytest.approx(0.085, abs=1e-4)
    target = s.tcp_pose.copy()
    target[:3, 3] += [0.01, 0.0, -0.03]
    s = run(backend, target, 0.0, 4)
    np.testing.assert_allclose(s.tcp_pose[:3, 3], target[:3, 3], atol=3e-3)
    assert {v.link for v in robot_visuals(get_robot("arm6_2f85"))} <= set(backend.link_names())
    with pytest.raises(ValueError, match="out of reach"):
        backend.load(scene_for("cylinder", z=1.5, robot="arm6_2f85"))


@pytest.mark.slow
def test_arm_lifts_cylinder(backend: PyBulletBackend) -> None:
    backend.load(scene_for("cylinder", robot="arm6_2f85"))
    before = careful_grasp(backend, "cylinder", 10.0)
    after = lift(backend, 0.30, 3.0)
    assert after.object_com[2] - before.object_com[2] == pytest.approx(0.30, abs=0.02)


# Grip force for a careful close: enough friction to carry the weight, below burst force.
CAREFUL_GRIP_N = {"_small": 5.0, "": 8.0, "_large": 24.0}


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["cylinder", "box", "cylinder_small", "box_small", "cylinder_large", "box_large"]
)
def test_careful_grasp_lifts_every_object_30cm(backend: PyBulletBackend, name: str) -> None:
    suffix = name.split("_")[1] if "_" in name else ""
    backend.load(scene_for(name))
    before = careful_grasp(backend, name, CAREFUL_GRIP_N["_" + suffix if suffix else ""])
    assert before.pad_forces_n.max() < get_object(name).material.burst_force_n
    after = lift(backend, 0.30, 3.0)
    assert after.object_com[2] - before.object_com[2] == pytest.approx(0.30, abs=0.02)
