"""The MuJoCo backend: the Protocol's interface checks, the env on it, and its fault reports
(MuJoCo's silent reset after a bad acceleration, inverted tetrahedra). The physics checks of
the conformance kit run for it in tests/test_backend_conformance.py."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import gymnasium as gym  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import tactile_core as tc  # noqa: E402
from tactile_core.base.geometry import pose_from_rpy  # noqa: E402
from tactile_core.envs.policies import ScriptedGraspPolicy  # noqa: E402
from tactile_core.meshing import object_mesh  # noqa: E402
from tactile_core.physics.backend import GripperCommand, make_backend  # noqa: E402
from tactile_core.task.state_check import state_fault  # noqa: E402
from tactile_core.testing import backend_checks, check_backend  # noqa: E402
from tactile_core.testing.common import grasp_scene  # noqa: E402


def _scene(robot: str = "floating_2f85", obj: str = "cylinder") -> tc.SceneSpec:
    return grasp_scene(tc.get_robot(robot), tc.get_object(obj))


def _hold(backend, scene: tc.SceneSpec, speed_mps: float = 0.0, steps: int = 1):  # type: ignore[no-untyped-def]
    target = pose_from_rpy(scene.gripper_start_pose[:3], (0.0, 0.0, 0.0))
    for _ in range(steps):
        backend.step(GripperCommand(target, speed_mps))
    return backend.state()


def _mirror_object(backend) -> None:  # type: ignore[no-untyped-def]
    """Reflect the object's nodes through its centre plane x = const: the cylinder looks the
    same, but every tetrahedron is inside out, and St. Venant-Kirchhoff elasticity (blind to
    reflections) leaves it so."""
    m, d = backend.mj_model, backend.mj_data
    bodies = backend._built.vertex_bodies
    x = d.xpos[bodies, 0].copy()
    centre = float(x.mean())
    for body, xi in zip(bodies, x, strict=True):
        # A flex node body has three slide joints (x, y, z); its qpos is the displacement.
        d.qpos[m.jnt_qposadr[m.body_jntadr[body]]] += 2.0 * (centre - xi)
    mujoco.mj_forward(m, d)


def test_interface_checks_pass_on_the_panda() -> None:
    # tests/test_backend_conformance.py runs every check with the floating gripper.
    names = [name for name, _ in backend_checks("interface")]
    assert check_backend("mujoco", robot="panda", checks=names) == tuple(names)


@pytest.mark.parametrize("robot", ["floating_2f85", "panda", "arm6_2f85"])
def test_nodes_load_in_the_core_mesh_order(robot: str) -> None:
    scene = _scene(robot)
    backend = make_backend("mujoco")
    backend.load(scene)
    state = backend.state()
    mesh = object_mesh(scene.object)
    np.testing.assert_allclose(state.object_vertices, mesh.vertices, atol=1e-9)
    assert np.linalg.norm(state.tcp_pose[:3, 3] - scene.gripper_start_pose[:3]) < 2e-3
    assert set(scene.robot.gripper.pad_links) <= set(backend.link_names())
    backend.close()


def test_gymnasium_env_checker_passes_without_warnings() -> None:
    env = gym.make(tc.ENV_ID, backend="mujoco", image_size=64, seed=3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    env.close()
    assert not [str(w.message) for w in caught]


def test_env_steps_close_on_the_object() -> None:
    env = gym.make(tc.ENV_ID, backend="mujoco", image_size=64, seed=0)
    _, info = env.reset(seed=0)
    gaps = []
    for _ in range(4):
        obs, _, terminated, _, info = env.step(np.array([1.0], np.float32))
        assert not terminated and not info["sim_error"]
        assert all(np.isfinite(v).all() for v in obs.values())
        gaps.append(float(env.unwrapped._last_state.pad_gap_m))
    env.close()
    assert gaps[-1] < gaps[0] - 0.005  # the jaws close at the commanded speed


def test_a_reset_after_a_bad_acceleration_is_reported_not_hidden() -> None:
    scene = _scene()
    backend = make_backend("mujoco")
    backend.load(scene)
    backend.mj_data.qfrc_applied[0] = 1e40  # MuJoCo resets the data and counts a warning
    state = _hold(backend, scene)  # must not raise
    assert "reset the simulation after a bad QACC" in backend.fault
    assert np.isnan(state.object_vertices).all()
    assert state_fault(state, len(object_mesh(scene.object).vertices), 6, 1.0) is not None
    backend.load(scene)  # a reload starts clean
    assert backend.fault is None and np.isfinite(_hold(backend, scene).object_vertices).all()


def test_inverted_elements_end_the_episode_with_sim_error() -> None:
    env = gym.make(tc.ENV_ID, backend="mujoco", object="cylinder", image_size=64, seed=0)
    env.reset(seed=0)
    backend = env.unwrapped._backend
    _mirror_object(backend)
    assert backend.inverted_elements() == len(backend.object_mesh.tets)
    _, reward, terminated, _, info = env.step(np.array([0.0], np.float32))
    env.close()
    assert terminated and info["sim_error"] and reward == 0.0
    assert "inverted" in backend.fault


def test_inverted_elements_past_the_compression_limit_leave_the_state_to_be_judged() -> None:
    scene = _scene()
    backend = make_backend("mujoco")
    backend.load(scene)
    obj = scene.object
    for _ in range(60):  # full speed, full force: far past the burst force
        state = _hold(backend, scene, scene.robot.gripper.max_closing_speed_mps)
        if backend.fault is not None:
            break
    assert backend.fault is not None and "inverted" in backend.fault
    compression = 1.0 - state.pad_gap_m / obj.rest_width_m
    assert compression > obj.material.compression_limit
    n_links = len(backend.link_names())
    assert state_fault(state, len(object_mesh(obj).vertices), n_links, 1.0) is None


def test_panda_pad_forces_follow_the_jaw_drives_through_a_held_lift() -> None:
    # The Panda's 20 N clamp is the box's burst force: a pad force read above the drive's own
    # (friction of slanted finger contacts counted as grip) judged held boxes broken.
    env = gym.make(tc.ENV_ID, backend="mujoco", robot="panda", object="box", image_size=64)
    policy = ScriptedGraspPolicy.for_env(env)
    obs, info = env.reset(seed=0)
    backend = env.unwrapped._backend
    built, data = backend._built, backend.mj_data
    limit = env.unwrapped.robot.gripper.force_limit_n
    misses = []
    for _ in range(40):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        pads = backend.state().pad_forces_n
        drives = np.abs(data.actuator_force[list(built.finger_actuators)])
        if info["phase"] != "grasp":
            misses.append(np.abs(pads - drives).max())
        if terminated or truncated:
            break
    env.close()
    assert not info["broken"] and info["peak_pad_force_n"] <= limit
    assert len(misses) > 20 and max(misses) < 2.0, max(misses)


def test_the_scripted_baseline_lifts_a_heavy_varied_cylinder() -> None:
    # varied, seed 3: cylinder_large 7 % smaller, 2 kg at friction 0.99, so each pad needs
    # about 9.8 N. Its hold force (9.2 N) saturates the image and is squeezed past; in the lift
    # the soft cylinder narrows at the pads and the force sags: at 0.7 of the hold force the
    # baseline closed again too late and the cylinder slipped out.
    env = gym.make(tc.ENV_ID, backend="mujoco", scenario="varied", image_size=48)
    policy = ScriptedGraspPolicy.for_env(env)
    obs, info = env.reset(seed=3)
    assert info["object"] == "cylinder_large"
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    env.close()
    assert info["success"] and not info["dropped"], info


def test_calibrated_cylinder_squeezes_like_the_reference() -> None:
    # Under stiffness="reference" the flex is Neo-Hookean: with St. Venant-Kirchhoff the
    # cylinder's compression over the FEM's grew 1.38x over this range, more than one
    # modulus factor can keep within 15 %.
    from benchmarks.compliance import squeeze_curve
    from benchmarks.fidelity.calibrate import REFERENCES, squeeze_from_contact_m, width_observer
    from benchmarks.fidelity.engine_curves import CONTACT_FORCE_N
    from benchmarks.fidelity.reference import interpolate_curve

    ref = json.loads(REFERENCES[0].read_text())["results"]["cylinder"]
    forces = np.geomspace(1.0, ref["force_at_5pct_strain_n"], 4)
    pts = interpolate_curve(ref["curve"], [CONTACT_FORCE_N, *forces])["compression_mm"]
    ref_m = 1e-3 * (np.asarray(pts[1:]) - pts[0])
    spec = tc.get_object("cylinder")
    run = squeeze_curve(
        "mujoco",
        spec,
        0.002,
        forces[-1] + 0.5,
        max_time_s=30.0,
        observer=width_observer(spec),
        stiffness="reference",
    )
    ratios = squeeze_from_contact_m(run, forces) / ref_m
    assert np.all(np.abs(np.log(ratios)) < np.log(1.15)), ratios


def test_the_shipped_table_calibrates_the_catalogue_objects() -> None:
    from benchmarks.fidelity.calibrate import WRITE_LIMIT
    from tactile_core.physics.backend import backend_class
    from tactile_core.physics.calibration import load_table
    from tactile_core.scene.catalogue import TRAIN_OBJECTS

    table = load_table(backend_class("mujoco").stiffness_calibration_path)  # type: ignore[attr-defined]
    for name in ("box", "cylinder", "box_small", "box_large", "cylinder_small", "cylinder_large"):
        entry = [e for e in table if e.matches(tc.get_object(name))]
        assert len(entry) == 1, name
        limit = 1.15 if name in TRAIN_OBJECTS else WRITE_LIMIT
        assert abs(math.log(entry[0].fit["worst_ratio"])) <= math.log(limit), entry[0]
