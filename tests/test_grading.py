"""Simulation meshes graded where the pads press (tactile_core.physics.grading, ObjectSpec fields).

The layouts put node lines at the pad patch's edges and on the axes, are fine at the contact
faces and coarse away from them; the meshes are valid; the spec refuses bad settings naming
the field; the env's quality setting grades the catalogue objects without overwriting an
object's own choice; a calibration entry of a uniform mesh never applies to a graded one;
and, the point of it all, the same linear FEM squeezes a graded mesh closer to the converged
reference than the uniform catalogue mesh.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import tactile_core as tc
from backends.sapien.backend import SapienBackend
from benchmarks.fidelity import grading as grading_benchmark
from benchmarks.fidelity.engine_curves import load_reference
from benchmarks.fidelity.grading import linear_fem_from_contact_mm
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.meshing import object_mesh, tetrahedralize
from tactile_core.physics.calibration import entry_for, modulus_factor
from tactile_core.physics.grading import box_axes, cylinder_axes, graded_axis, graded_object
from tactile_core.sensing.surface import sensing_surface

PATCH = (0.02, 0.04)


def _has(axis: np.ndarray, value: float) -> bool:
    return bool(np.any(np.abs(axis - value) < 1e-12))


def test_a_graded_axis_is_fine_at_its_focus_and_capped_far_from_it() -> None:
    axis = graded_axis(0.05, [(0.0, 0.01)], 0.002, 0.01)
    steps = np.diff(axis)
    assert axis[0] == 0.0 and axis[-1] == 0.05 and _has(axis, 0.01)
    assert (steps > 0).all()
    assert steps[axis[1:] <= 0.01 + 1e-12].max() <= 0.002 * 1.05
    assert steps.max() <= 0.01 * 1.1  # cells are whole: a step may run a little over
    assert steps[-1] > 2 * steps[0]  # it does grow
    with pytest.raises(ValueError, match="h_min_m <= h_max_m"):
        graded_axis(0.05, [0.0], 0.02, 0.01)


def test_the_box_layout_has_node_lines_at_the_patch_edges_and_is_fine_at_the_faces() -> None:
    size = (0.055, 0.055, 0.08)
    xs, ys, zs = box_axes(size, 0.006, 0.02, PATCH)
    assert xs[0] == -0.0275 and xs[-1] == 0.0275 and ys[0] == -0.0275
    np.testing.assert_allclose(xs, -xs[::-1], atol=1e-15)  # symmetric: both pads alike
    for value in (-0.01, 0.01):
        assert _has(ys, value)
    for value in (0.02, 0.06):
        assert _has(zs, value)
    assert zs[0] == 0.0 and zs[-1] == 0.08
    assert np.diff(xs)[0] <= 0.006 * 1.1 and np.diff(xs).max() <= 0.02 * 1.1
    assert np.diff(ys)[(ys[1:] > -0.01) & (ys[1:] <= 0.01 + 1e-12)].max() <= 0.006 * 1.05


def test_the_cylinder_layout_is_round_and_finest_where_the_pads_touch() -> None:
    radius = 0.03
    points, zs = cylinder_axes(radius, 0.08, 0.004, 0.02, PATCH)
    r = np.hypot(points[:, 0], points[:, 1])
    mantle = points[np.abs(r - radius) < 1e-12]
    theta = np.sort(np.arctan2(mantle[:, 1], mantle[:, 0]))
    # Nodes on both axes: the width along x (and y) is exact.
    for x, y in ((radius, 0.0), (-radius, 0.0), (0.0, radius), (0.0, -radius)):
        assert np.min(np.hypot(mantle[:, 0] - x, mantle[:, 1] - y)) < 1e-12
    arcs = radius * np.diff(np.concatenate([theta, [theta[0] + 2 * math.pi]]))
    mid = 0.5 * (theta + np.concatenate([theta[1:], [theta[0] + 2 * math.pi]]))
    near = np.abs(np.sin(mid)) < 0.01 / radius  # under the 20 mm pad, either side
    assert arcs[near].max() <= 0.004 * 1.05
    assert arcs[~near].max() > 3 * arcs[near].max()  # coarse away from the pads
    assert arcs.max() <= 0.02 * 1.05
    assert len(mantle) > 24  # far rounder than the catalogue's 12-sided prism
    assert _has(zs, 0.02) and _has(zs, 0.06)


@pytest.mark.parametrize("name", ["box", "cylinder", "box_small", "cylinder_large"])
def test_graded_meshes_are_valid_and_cost_nodes_only_near_the_pads(name: str) -> None:
    spec = tc.get_object(name)
    uniform = object_mesh(spec)
    graded = tetrahedralize(replace(spec, contact_resolution_m=0.008))
    assert (graded.tet_volumes() > 0).all()
    exact = np.prod(spec.resolved_size_m) if spec.shape == "box" else None
    if exact is not None:
        assert graded.volume() == pytest.approx(exact, rel=1e-9)
    else:  # a polygon inscribed in the circle, finer than the uniform one where it matters
        sx, _, sz = spec.resolved_size_m
        assert 0.95 < graded.volume() / (math.pi * sx**2 / 4 * sz) < 1.0
    assert graded.surface_mesh().is_watertight
    assert len(uniform.vertices) < len(graded.vertices) < 8 * len(uniform.vertices)
    # The sensing surface embeds in the graded mesh as in any other.
    surface = sensing_surface(replace(spec, contact_resolution_m=0.008))
    error = np.abs(surface.vertices(graded.vertices) - surface.rest_vertices_m).max()
    assert error < 1e-9


def test_bad_grading_settings_are_refused_naming_the_field() -> None:
    box = tc.get_object("box")
    with pytest.raises(ValueError, match="contact_resolution_m"):
        replace(box, contact_resolution_m=0.03)  # coarser than mesh_resolution_m
    with pytest.raises(ValueError, match="contact_resolution_m"):
        replace(box, contact_resolution_m=0.0)
    with pytest.raises(ValueError, match=r"contact_patch_m\.y"):
        replace(box, contact_patch_m=(-0.01, 0.04))
    ball = tc.get_object("ball")
    with pytest.raises(ValueError, match="contact_resolution_m grades box and cylinder"):
        replace(ball, contact_resolution_m=0.008)
    with pytest.raises(ValueError, match="object_contact_resolution_m"):
        tc.SimulationSpec(object_contact_resolution_m=0.05)


def test_the_quality_setting_grades_objects_but_never_overwrites_their_own_choice() -> None:
    box, ball = tc.get_object("box"), tc.get_object("ball")
    graded = graded_object(box, 0.006, (0.016, 0.018))
    assert graded.contact_resolution_m == 0.006 and graded.contact_patch_m == (0.016, 0.018)
    assert graded_object(box, None, PATCH) is box
    own = replace(box, contact_resolution_m=0.01)
    assert graded_object(own, 0.006, PATCH) is own
    assert graded_object(ball, 0.006, PATCH) is ball  # meshed to its node budget
    # Never finer than asked, never coarser than the object's own far-field resolution.
    assert graded_object(box, 0.02, PATCH).contact_resolution_m == 0.02


def test_the_env_grades_its_objects_under_its_robots_pads() -> None:
    env = TactileGraspEnv(
        backend="pybullet", scenario="basic", simulation={"object_contact_resolution_m": 0.008}
    )
    try:
        assert {s.name for s in env._scenario_specs} == {"box", "cylinder"}
        for spec in env._scenario_specs:
            assert spec.contact_resolution_m == 0.008
            assert spec.contact_patch_m == env.robot.gripper.pad_size_m
        env.reset(seed=0, options={"object": "box"})
        nodes = len(env._backend.state().object_vertices)
        graded = replace(tc.get_object("box"), contact_resolution_m=0.008)
        assert (
            nodes
            == len(object_mesh(graded).vertices)
            > len(object_mesh(tc.get_object("box")).vertices)
        )
    finally:
        env.close()
    plain = TactileGraspEnv(backend="pybullet", scenario="basic")
    assert all(s.contact_resolution_m is None for s in plain._scenario_specs)


def test_a_uniform_meshs_factor_never_applies_to_a_graded_mesh() -> None:
    box = tc.get_object("box")
    graded = replace(box, contact_resolution_m=0.008)
    table = (entry_for(box, 0.7), entry_for(graded, 0.9))
    assert modulus_factor(box, table) == 0.7
    assert modulus_factor(graded, table) == 0.9
    assert modulus_factor(replace(box, contact_resolution_m=0.006), table) == 1.0
    assert modulus_factor(replace(graded, contact_patch_m=(0.016, 0.018)), table) == 1.0
    # A uniform mesh's patch is not geometry: changing it keeps the uniform entry.
    assert modulus_factor(replace(box, contact_patch_m=(0.016, 0.018)), table) == 0.7


def _linear_ratios(spec: tc.ObjectSpec, forces_n: list[float]) -> list[float]:
    """The simulation mesh's own linear FEM, stuck to rigid pads: its squeeze from first
    contact over the reference's, at each force."""
    path = Path(__file__).parents[1] / "benchmarks" / "results" / "fidelity" / "fidelity.json"
    ref = load_reference(path, [spec.name], forces_n)[spec.name]["from_contact_mm"]
    linear = linear_fem_from_contact_mm(spec, forces_n)
    return [a / b for a, b in zip(linear, ref, strict=True)]


@pytest.mark.parametrize("name", ["box", "cylinder"])
def test_the_linear_fem_of_a_graded_mesh_follows_the_reference_closer(name: str) -> None:
    spec = tc.get_object(name)
    forces = [1.0, 3.0, 5.0]
    uniform = _linear_ratios(spec, forces)
    graded = _linear_ratios(replace(spec, contact_resolution_m=0.006), forces)
    # Linear tetrahedra are too stiff on both; grading removes a good part of it.
    assert max(graded) < 1.0
    for u, g in zip(uniform, graded, strict=True):
        assert g > u + 0.1
    # The cylinder's curve keeps its shape: its contact can spread over the finer mantle.
    assert np.ptp(graded) < 0.5 * np.ptp(uniform) + 0.01


def test_sapien_solves_graded_meshes_with_more_iterations() -> None:
    box = tc.get_object("box")
    graded = replace(box, contact_resolution_m=0.008)
    assert SapienBackend.particle_solver_iterations(box) == SapienBackend.solver_iterations
    assert SapienBackend.particle_solver_iterations(graded) == SapienBackend.mesh_solver_iterations


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--backends", "gazebo"], "unknown backend 'gazebo'; valid: "),
        (["--graded", "0.05"], "contact_resolution_m"),
        (["--uniform", "0.0001"], "mesh_resolution_m"),
        (["--objects", "ball"], "no reference for ball"),
        (["--speed", "-1"], "--speed must be finite and > 0"),
    ],
)
def test_the_trade_off_cli_refuses_bad_arguments(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        grading_benchmark.main(args)
    assert message in capsys.readouterr().err
