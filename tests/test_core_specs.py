"""Spec, registry, meshing, task and reward tests: no physics engine involved."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import trimesh

import tactile_core as tc
from tactile_core.meshing import object_mesh, tetrahedralize, write_vtk
from tactile_core.physics.backend import pad_gap
from tactile_core.scene.resolve import resolve_object, resolve_robot
from tactile_core.task import (
    SCENARIOS,
    EpisodeMonitor,
    GraspTaskConfig,
    RewardSpec,
    contact_fraction,
    step_reward,
    straight_lift,
    zigzag_lift,
)


def test_import_tactile_core_imports_no_engine() -> None:
    code = (
        "import sys, tactile_core, encoders, agents\n"
        "bad = [m for m in ('pybullet', 'sapien') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_catalogue_has_the_papers_six_objects() -> None:
    papers = {"cylinder", "box", "cylinder_small", "box_small", "cylinder_large", "box_large"}
    # Besides them: the shipped everyday shapes (tactile_core.scene.shapes), in their own group, and
    # whatever installed plugins declare (the example plugin of tests/plugin_pkg in CI).
    shipped = set(tc.OBJECTS.names()) - set(tc.OBJECTS.entry_point_names())
    assert shipped == papers | set(tc.scene.shapes.NOVEL_SHAPES)
    assert all(tc.get_object(n).group is None for n in papers)
    assert set(tc.TRAIN_OBJECTS) == {"cylinder", "box"}
    assert set(tc.TRAIN_OBJECTS).isdisjoint(tc.UNSEEN_OBJECTS)
    masses = {name: tc.get_object(name).mass_kg for name in tc.OBJECTS}
    assert masses["cylinder"] == masses["box"] == 0.5
    assert masses["cylinder_small"] == masses["box_small"] == 0.25
    assert masses["cylinder_large"] == masses["box_large"] == 2.0
    base, large = tc.get_object("box").size_m, tc.get_object("box_large").size_m
    np.testing.assert_allclose(np.array(large) / np.array(base), 1.2)
    colours = {tc.get_object(n).color_rgba for n in tc.OBJECTS}
    assert len(colours) == len(tc.OBJECTS)
    stroke = tc.get_robot("floating_2f85").gripper.stroke_m
    assert all(tc.get_object(n).rest_width_m < stroke for n in tc.OBJECTS)


@pytest.mark.parametrize(
    ("field", "value"),
    [("mass_kg", 0.0), ("mass_kg", -1.0), ("size_m", (0.05, 0.05, 0.0)), ("size_m", (-1, 1, 1))],
)
def test_non_positive_mass_or_size_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field.split("_")[0]):
        replace(tc.get_object("box"), **{field: value})


def test_material_validation_names_field_and_range() -> None:
    material = tc.get_object("box").material
    with pytest.raises(ValueError, match=r"poisson_ratio must be in \[0.0, 0.5\)"):
        replace(material, poisson_ratio=0.5)
    with pytest.raises(ValueError, match="burst_force_n must be > 0"):
        replace(material, burst_force_n=0)
    with pytest.raises(ValueError, match="youngs_modulus_pa must be a finite"):
        replace(material, youngs_modulus_pa=float("nan"))
    assert material.lame_mu_pa == pytest.approx(3.0e4)
    assert material.lame_lambda_pa == pytest.approx(4.5e4)


def test_other_specs_validate() -> None:
    with pytest.raises(ValueError, match="x == y"):
        tc.ObjectSpec("c", "cylinder", (0.05, 0.06, 0.1), 0.5, tc.get_object("box").material)
    with pytest.raises(ValueError, match="unknown shape"):
        tc.ObjectSpec("c", "sphere", (0.05, 0.05, 0.1), 0.5, tc.get_object("box").material)
    with pytest.raises(ValueError, match="gel_depth_m"):
        tc.TactileSensorSpec(gel_depth_m=0.0)
    with pytest.raises(ValueError, match="resolution_px"):
        tc.TactileSensorSpec(resolution_px=(4, 64))
    with pytest.raises(ValueError, match=r"multiple of physics_dt_s\['pybullet'\]"):
        tc.SimulationSpec(control_dt_s=0.05, physics_dt_s={"pybullet": 0.003})
    with pytest.raises(ValueError, match="force_limit_n"):
        replace(tc.get_robot("floating_2f85").gripper, force_limit_n=-1)
    with pytest.raises(ValueError, match="fov_y_deg"):
        tc.CameraSpec(fov_y_deg=180)
    with pytest.raises(ValueError, match="grasp_steps"):
        GraspTaskConfig(grasp_steps=0)


def test_specs_are_frozen() -> None:
    spec = tc.get_object("box")
    with pytest.raises(AttributeError):
        spec.mass_kg = 2.0  # type: ignore[misc]


@pytest.mark.parametrize("kind", ["object", "robot", "scenario", "backend"])
def test_unknown_names_list_the_valid_ones(kind: str) -> None:
    lookups = {
        "object": tc.get_object,
        "robot": tc.get_robot,
        "scenario": SCENARIOS.get,
        "backend": tc.make_backend,
    }
    with pytest.raises(ValueError, match=f"unknown {kind} 'nope'; valid names: ") as err:
        lookups[kind]("nope")
    assert "," in str(err.value) or kind == "robot"


def test_registry_refuses_silent_overwrite_and_accepts_new_entries() -> None:
    registry: tc.Registry[int] = tc.Registry("thing")
    registry.add("a", 1)
    with pytest.raises(ValueError, match="already registered"):
        registry.add("a", 2)
    registry.add("a", 3, overwrite=True)
    assert registry.get("a") == 3 and "a" in registry and len(registry) == 1


@pytest.mark.parametrize("name", ["cylinder", "box", "cylinder_large", "box_small"])
def test_tetrahedral_meshes_are_valid(name: str) -> None:
    spec = tc.get_object(name)
    mesh = tetrahedralize(spec)
    assert (mesh.tet_volumes() > 0).all()
    surface = mesh.surface_mesh()
    assert surface.is_watertight and surface.is_winding_consistent
    assert surface.volume == pytest.approx(mesh.volume(), rel=1e-6)  # outward oriented
    sx, sy, sz = spec.size_m
    expected = np.pi * (sx / 2) ** 2 * sz if spec.shape == "cylinder" else sx * sy * sz
    assert mesh.volume() == pytest.approx(expected, rel=0.12)  # polygonal cylinder is smaller
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    np.testing.assert_allclose(hi - lo, spec.size_m, rtol=0.02)
    assert lo[2] == pytest.approx(0.0) and len(mesh.vertices) < 200  # cheap enough for FEM
    edges = mesh.edges()
    assert (edges[:, 0] < edges[:, 1]).all() and len(np.unique(edges, axis=0)) == len(edges)


def test_object_mesh_is_one_read_only_mesh_per_geometry() -> None:
    box = tc.get_object("box")
    mesh = object_mesh(box)
    # Equal specs, and specs that differ only where the geometry does not, share the object.
    assert object_mesh(replace(box)) is mesh
    assert object_mesh(replace(box, name="heavy_box", mass_kg=2.0)) is mesh
    assert object_mesh(replace(box, size_m=(0.06, 0.05, 0.06))) is not mesh
    for array in (mesh.vertices, mesh.tets, mesh.surface_faces):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0
    # tetrahedralize still hands out a private, writable copy of the same nodes.
    private = tetrahedralize(box)
    np.testing.assert_array_equal(private.vertices, mesh.vertices)
    private.vertices[0] = 1.0
    assert not np.array_equal(private.vertices, mesh.vertices)


def test_pad_gap_is_measured_along_the_tcp_closing_axis() -> None:
    tcp = tc.base.geometry.pose_from_rpy((0.1, 0.2, 0.3), (0.0, 0.0, np.pi / 2))  # x along world y
    pads = np.repeat(tcp[None], 2, axis=0)
    pads[0, :3, 3] -= 0.03 * tcp[:3, 0]
    pads[1, :3, 3] += 0.03 * tcp[:3, 0] + [0.0, 0.0, 0.01]  # an offset along z is no gap
    assert pad_gap(pads, tcp) == pytest.approx(0.06, abs=1e-12)


def test_physics_steps_are_per_backend() -> None:
    sim = tc.SimulationSpec()
    # The defaults are what each engine ran before: 50 x 1 ms on PyBullet, 12 x 1/240 s on SAPIEN.
    assert sim.physics_dt_for("pybullet") == 0.001 and sim.substeps_for("pybullet") == 50
    assert sim.physics_dt_for("sapien") == 1.0 / 240.0 and sim.substeps_for("sapien") == 12
    assert sim.physics_steps == {"pybullet": 0.001, "sapien": 1.0 / 240.0}
    # An entry replaces that backend's default only, and survives replace().
    sim = tc.SimulationSpec(physics_dt_s={"pybullet": 0.0025})
    assert sim.physics_dt_for("pybullet") == 0.0025 and sim.substeps_for("pybullet") == 20
    assert sim.physics_dt_for("sapien") == 1.0 / 240.0
    assert replace(sim, gravity_mps2=1.0).physics_dt_for("pybullet") == 0.0025
    assert sim == tc.SimulationSpec(physics_dt_s=[("pybullet", 0.0025)]) and hash(sim)
    # A third-party backend reads its own entry, or falls back to the default it passes.
    assert tc.SimulationSpec(physics_dt_s={"mine": 0.01}).physics_dt_for("mine") == 0.01
    assert sim.physics_dt_for("mine", default=0.005) == 0.005
    with pytest.raises(ValueError, match=r"no physics step for backend 'mine'.*pybullet, sapien"):
        sim.physics_dt_for("mine")
    # A default is the longest step: a control period it does not divide is cut into the
    # fewest equal steps no longer than it (SAPIEN: 0.02 s in 5 x 4 ms).
    short = tc.SimulationSpec(control_dt_s=0.02)
    assert short.physics_dt_for("sapien") == pytest.approx(0.004)
    assert short.substeps_for("sapien") == 5
    assert sim.physics_dt_for("mine", default=0.03) == pytest.approx(0.025)


@pytest.mark.parametrize(
    ("value", "pattern"),
    [
        (0.001, r"one step per backend, a mapping like \{'pybullet': 0.001\}"),
        ({"sapien": 0.003}, r"multiple of physics_dt_s\['sapien'\] \(0.003\)"),
        ({"pybullet": 0.0}, r"physics_dt_s\['pybullet'\] must be in \(0.0, 0.05\]"),
        ({"pybullet": 0.1}, r"physics_dt_s\['pybullet'\] must be in \(0.0, 0.05\]"),
        ({"pybullet": "fast"}, r"physics_dt_s\['pybullet'\] must be a real number"),
        ({"": 0.001}, "physics_dt_s key .* must be a non-empty string"),
        ([0.001, 0.002], "must map backend names to steps"),
    ],
)
def test_bad_physics_steps_name_the_entry(value: object, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        tc.SimulationSpec(physics_dt_s=value)  # type: ignore[arg-type]


def test_watertight_mesh_file_is_meshed(tmp_path) -> None:
    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=1.0).export(path)
    spec = replace(
        tc.get_object("box"),
        name="ball",
        shape="mesh",
        mesh_file=str(path),
        size_m=(0.06, 0.06, 0.06),
        mesh_resolution_m=0.015,
    )
    mesh = tetrahedralize(spec)
    assert (mesh.tet_volumes() > 0).all()
    assert mesh.volume() == pytest.approx(4 / 3 * np.pi * 0.03**3, rel=0.1)
    assert mesh.surface_mesh().is_watertight
    vtk = write_vtk(mesh, tmp_path / "ball.vtk").read_text()
    assert f"POINTS {len(mesh.vertices)} double" in vtk and f"CELLS {len(mesh.tets)}" in vtk


def test_mesh_file_must_exist_and_be_watertight(tmp_path) -> None:
    missing = replace(tc.get_object("box"), shape="mesh", mesh_file=str(tmp_path / "missing.obj"))
    with pytest.raises(ValueError, match=r"mesh_file .*missing\.obj' does not exist"):
        resolve_object(missing)
    with pytest.raises(ValueError, match=r"mesh_file .*missing\.obj' does not exist"):
        tc.register_object(replace(missing, name="missing_mesh"))
    assert "missing_mesh" not in tc.OBJECTS.names()
    box = trimesh.creation.box()
    open_mesh = trimesh.Trimesh(box.vertices, box.faces[:-2])  # one side missing
    path = tmp_path / "open.stl"
    open_mesh.export(path)
    spec = replace(tc.get_object("box"), shape="mesh", mesh_file=str(path))
    with pytest.raises(ValueError, match="not watertight"):
        tetrahedralize(spec)


def test_reward_terms_match_the_paper() -> None:
    spec, T = RewardSpec(), 64
    tactile = np.zeros((128, 128), np.float32)
    tactile[:, :32] = 0.3  # exactly at the threshold counts
    tactile[:, 32:40] = 0.29
    p = contact_fraction(tactile)
    assert p == pytest.approx(0.25)
    assert contact_fraction(np.round(tactile * 255).astype(np.uint8)) == pytest.approx(0.25)
    kw = dict(contact_frac=p, max_steps=T)
    assert step_reward(
        spec, success=False, broken=False, dropped=False, terminated=False, **kw
    ) == pytest.approx(p / T)
    assert step_reward(
        spec, success=True, broken=False, dropped=False, terminated=True, **kw
    ) == pytest.approx(1.0)
    assert step_reward(
        spec, success=False, broken=True, dropped=False, terminated=True, **kw
    ) == pytest.approx(-0.3)
    assert step_reward(
        spec, success=False, broken=False, dropped=True, terminated=True, **kw
    ) == pytest.approx(-0.7)
    # Full contact on every non-terminal step, then success: the best return approaches 2.
    best = (T - 1) * step_reward(
        spec,
        success=False,
        broken=False,
        dropped=False,
        terminated=False,
        contact_frac=1.0,
        max_steps=T,
    ) + 1.0
    assert best == pytest.approx(2 - 1 / T)


def test_lift_paths() -> None:
    start = np.array([0.0, 0.0, 0.04])
    path = straight_lift(start, 0.3, 40)
    assert path.shape == (40, 3)
    np.testing.assert_allclose(path[-1], start + [0, 0, 0.3])
    np.testing.assert_allclose(path[:, :2], 0.0)
    assert (np.diff(path[:, 2]) >= 0).all()
    rng = np.random.default_rng(0)
    zig = zigzag_lift(start, 0.3, 40, rng)
    assert zig[-1, 2] == pytest.approx(0.34)
    assert np.abs(zig[:, :2]).max() > 0.01  # it does leave the vertical
    again = zigzag_lift(start, 0.3, 40, np.random.default_rng(0))
    np.testing.assert_array_equal(zig, again)


def _state(forces, gap, com, tcp_z=0.04, vertices=None):
    mesh = tetrahedralize(tc.get_object("box"))
    tcp = np.eye(4)
    tcp[2, 3] = tcp_z
    return tc.BackendState(
        time_s=0.0,
        tcp_pose=tcp,
        finger_positions_m=np.zeros(2),
        finger_velocities_mps=np.zeros(2),
        pad_gap_m=gap,
        pad_forces_n=np.asarray(forces, float),
        pad_poses=np.stack([np.eye(4)] * 2),
        link_poses=np.stack([np.eye(4)]),
        object_vertices=mesh.vertices if vertices is None else vertices,
        object_com=np.asarray(com, float),
    )


def test_episode_monitor_outcomes() -> None:
    obj = tc.get_object("box")
    mesh = tetrahedralize(obj)
    cfg = GraspTaskConfig(grasp_steps=2, lift_steps=2, hold_steps=0)
    monitor = EpisodeMonitor(cfg, obj, mesh)
    com = [0, 0, 0.04]
    assert not monitor.judge(_state([5, 5], 0.05, com), 1).terminal
    assert monitor.judge(_state([21, 5], 0.05, com), 1).broken  # burst force 20 N
    assert monitor.judge(_state([5, 5], 0.03, com), 1).broken  # compression 0.45 > 0.3
    assert not monitor.judge(_state([0, 0], 0.0, com), 1).terminal  # closed on nothing: no squeeze
    monitor = EpisodeMonitor(cfg, obj, mesh)
    monitor.judge(_state([5, 5], 0.05, com), 2)
    assert monitor.judge(_state([5, 5], 0.05, [0, 0, 0.09], tcp_z=0.14), 3).dropped  # slipped 5 cm
    monitor = EpisodeMonitor(cfg, obj, mesh)
    monitor.judge(_state([5, 5], 0.05, com), 2)
    assert not monitor.judge(_state([5, 5], 0.05, [0, 0, 0.1], tcp_z=0.1), 3).terminal
    assert monitor.judge(_state([5, 5], 0.05, [0, 0, 0.2], tcp_z=0.2), 4).success
    assert monitor.peak_pad_force_n == 5.0
    bad = mesh.vertices.copy()
    bad[0] = np.nan
    assert (
        EpisodeMonitor(cfg, obj, mesh).judge(_state([0, 0], 0.05, com, vertices=bad), 1).sim_error
    )
    flat = mesh.vertices * [1, 1, 0.2]
    assert (
        EpisodeMonitor(cfg, obj, mesh).judge(_state([1, 1], 0.05, com, vertices=flat), 1).broken
    )  # collapsed volume


def test_scripted_policy_closes_squeezes_then_holds() -> None:
    policy = tc.ScriptedGraspPolicy(  # the paper's contact-fraction baseline (no force read)
        target_contact_fraction=0.3,
        squeeze_gain=0.125,
        reference_width_m=0.04,
        ease_in=False,
        hold_force_n=None,
    )
    obs = {"tactile": np.zeros((1, 64, 64), np.float32), "proprio": np.zeros(7, np.float32)}
    obs["proprio"][-1] = 0.0125  # jaws 60 mm apart
    assert policy(obs)[0] > 0  # no contact: close
    obs["tactile"][:, :, :24] = 1.0  # P = 0.375: contact reached at width 60 mm
    assert policy(obs)[0] > 0  # squeeze 0.125 * (60 - 40) mm = 2.5 mm more per jaw
    obs["proprio"][-1] = 0.0125 + 0.002
    assert policy(obs)[0] > 0
    obs["proprio"][-1] = 0.0125 + 0.0026
    assert policy(obs)[0] == 0.0  # then hold
    obs["tactile"][:] = 0.0
    assert policy(obs)[0] == 0.0  # losing contact later does not restart the close
    policy.reset()
    assert policy(obs)[0] > 0
    with pytest.raises(ValueError, match="target_contact_fraction"):
        tc.ScriptedGraspPolicy(target_contact_fraction=0)
    with pytest.raises(ValueError, match="gel_model"):
        tc.ScriptedGraspPolicy.for_robot(tc.get_robot("floating_2f85"), "gelsight")


def _closing_run(policy: tc.ScriptedGraspPolicy) -> tuple[list[float], float]:
    """Actions of ``policy`` and the final travel, on jaws that move 1 mm per step at its
    closing action (in proportion below it), touching a 60 mm wide object at 12.5 mm."""
    obs = {"tactile": np.zeros((1, 64, 64), np.float32), "proprio": np.zeros(7, np.float32)}
    travel, actions = 0.0005, []
    for _ in range(25):
        obs["proprio"][-1] = travel
        obs["tactile"][:] = 0.5 if travel >= 0.0125 - 1e-9 else 0.0
        action = float(policy(obs)[0])
        actions.append(action)
        travel += 0.001 * action / policy.closing_action
    return actions, travel


def test_the_scripted_squeeze_eases_in_to_end_on_target() -> None:
    """Touch at 12.5 mm of travel (width 60 mm): the squeeze target is 12.5 + 0.125 * (60 -
    42.4) = 14.7 mm. Eased, the jaws stop there; not eased, a full step overshoots to 15.5."""
    eased, travel = _closing_run(
        tc.ScriptedGraspPolicy(reference_width_m=0.0424, hold_force_n=None)
    )
    assert travel == pytest.approx(0.0147, abs=1e-6)
    assert [a for a in eased if 0.0 < a < 0.4] == [pytest.approx(0.08, abs=1e-5)]  # one 0.2 mm step
    assert eased[-1] == 0.0
    full, travel = _closing_run(
        tc.ScriptedGraspPolicy(reference_width_m=0.0424, ease_in=False, hold_force_n=None)
    )
    assert set(np.float32(full)) == {np.float32(0.0), np.float32(0.4)}
    assert travel == pytest.approx(0.0155, abs=1e-6)


def test_the_scripted_baseline_follows_the_gel_model_of_the_observed_tactile_image() -> None:
    from tactile_core.envs.grasp_env import TactileGraspEnv
    from tactile_core.envs.policies import TOUCH_PRESETS
    from tactile_core.sensors import GelDepthSpec, ProprioSpec

    for model in ("indentation", "proximity"):
        env = TactileGraspEnv(
            backend="sapien", sensors=(GelDepthSpec(gel_model=model), ProprioSpec())
        )
        policy = tc.ScriptedGraspPolicy.for_env(env)
        env.close()
        preset = TOUCH_PRESETS[model]
        assert (policy.threshold, policy.ease_in) == (preset.threshold, preset.ease_in)
        assert policy.reference_width_m == pytest.approx(preset.reference_width_per_stroke * 0.085)
    assert TOUCH_PRESETS["proximity"] != TOUCH_PRESETS["indentation"]
    default = tc.ScriptedGraspPolicy()  # the 2F-85 on the default image
    on_robot = tc.ScriptedGraspPolicy.for_robot(tc.get_robot("floating_2f85"))
    assert vars(default) == vars(on_robot)
    with pytest.raises(ValueError, match="squeeze_gain"):
        tc.ScriptedGraspPolicy(squeeze_gain=-1)


def test_specs_are_pure_data(tmp_path) -> None:
    """Constructing a spec reads no file: the specs module imports nothing of the library but
    its validation helpers (not even inside a function), specs naming files that do not exist
    are built, and the resolver is what reads and refuses them."""
    import ast
    import inspect

    import tactile_core.specs as specs_module

    tree = ast.parse(inspect.getsource(specs_module))
    local = {
        node.module
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom)
        and (node.level > 0 or str(node.module).startswith("tactile"))
    } | {
        alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
        if alias.name.startswith("tactile")
    }
    assert local == {"tactile_core.base.validation"}, local
    nowhere = str(tmp_path / "nowhere.obj")
    obj = tc.ObjectSpec(
        "nowhere", "mesh", None, 0.2, tc.get_object("box").material, mesh_file=nowhere
    )
    assert obj.size_m is None
    with pytest.raises(ValueError, match=r"size_m is unset.*resolve_object"):
        obj.resolved_size_m  # noqa: B018
    with pytest.raises(ValueError, match=r"nowhere\.obj' does not exist"):
        resolve_object(obj)
    gripper = replace(
        tc.get_robot("floating_2f85").gripper, urdf="nowhere/none.urdf", pad_size_m=None
    )
    robot = tc.RobotSpec("nowhere", gripper)
    with pytest.raises(ValueError, match=r"pad_size_m is unset.*resolve_robot"):
        robot.gripper.resolved_pad_size_m  # noqa: B018
    with pytest.raises(ValueError, match=r"none\.urdf"):
        resolve_robot(robot)


def test_resolve_robot_reads_the_pad_size_and_checks_a_given_one() -> None:
    registered = tc.get_robot("floating_2f85")
    unset = replace(registered, gripper=replace(registered.gripper, pad_size_m=None))
    assert resolve_robot(unset).gripper.pad_size_m == (0.02, 0.04)
    assert resolve_robot(registered) == registered
    wrong = replace(registered, gripper=replace(registered.gripper, pad_size_m=(0.02, 0.05)))
    with pytest.raises(
        ValueError, match=r"pad_size_m \(0\.02, 0\.05\).*'left_pad'.*pad_size_m=None"
    ):
        resolve_robot(wrong)


def test_a_default_mesh_resolution_follows_a_small_object() -> None:
    box = tc.get_object("box")
    thin = replace(box, size_m=(0.05, 0.05, 0.015), mesh_resolution_m=tc.specs.MESH_RESOLUTION_M)
    assert thin.mesh_resolution_m == 0.015
    with pytest.raises(ValueError, match=r"mesh_resolution_m .*e\.g\. 0\.0075.* got 0\.018"):
        replace(box, size_m=(0.05, 0.05, 0.015), mesh_resolution_m=0.018)
