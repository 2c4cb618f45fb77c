"""The SAPIEN particle-spring stiffness calibration on any tetrahedral mesh (issue #11).

The springs are calibrated against linear FEM of the same mesh in a squeeze between two rigid
plates whose contact patch grows with the load (:func:`backends.sapien.particles.plate_contact`),
instead of against the nodes on two flat faces under the pads. Curved meshes (a lying capsule,
a ball) load; the catalogue's springs are those of the face-node calibration bit for bit; a
squeeze on SAPIEN comes out like PyBullet's FEM.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

if importlib.util.find_spec("sapien") is None:
    pytest.skip("sapien is not installed", allow_module_level=True)

import tactile_core as tc
from backends.sapien.particles import (
    build_particle_model,
    fem_stiffness_matrix,
    pad_window,
    plate_contact,
    spring_stiffness_matrix,
    squeeze_stiffness,
    unit_stiffness,
)
from benchmarks.compliance import (
    MESH_SHAPES,
    contact_gap,
    gap_at_force,
    grasp_height_m,
    mesh_shape_spec,
    squeeze_curve,
)
from tactile_core.specs import ObjectSpec

PAD = (0.02, 0.04)  # the 2F-85 pad patch (y, z extents), the backend's default
ROBOT = tc.get_robot("floating_2f85")


def _issue_capsule(directory: Path) -> ObjectSpec:
    """The issue's object: trimesh's capsule lying along y. Its straight part has surface
    nodes only at its two ends (y = +-25 mm), none under the pads at y = 0."""
    mesh = trimesh.creation.capsule(height=0.05, radius=0.025, count=[16, 16])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    path = directory / "issue_capsule.stl"
    mesh.export(str(path))
    base = tc.get_object("cylinder")
    return ObjectSpec(
        name="issue_capsule",
        shape="mesh",
        size_m=tuple(float(e) for e in mesh.extents),  # type: ignore[arg-type]
        mass_kg=0.3,
        material=base.material,
        mesh_file=str(path),
        # Lying as built, where the core can turn meshes onto their most stable face.
        **({"rest_pose": "as_given"} if "rest_pose" in ObjectSpec.__dataclass_fields__ else {}),
    )


def _face_node_calibration(spec: ObjectSpec, mesh: tc.TetMesh) -> float:
    """The calibration as it was before issue #11: the nodes on the global -x / +x faces
    (within 1e-3 of the width) under the pad patches, pushed together."""
    v = mesh.vertices
    e = spec.material.youngs_modulus_pa
    x = v[:, 0]
    zc = 0.5 * (v[:, 2].min() + v[:, 2].max())
    under = (np.abs(v[:, 1]) <= PAD[0] / 2 + 0.001) & (np.abs(v[:, 2] - zc) <= PAD[1] / 2 + 0.001)
    tol = 1e-3 * (x.max() - x.min())
    left = np.where(under & (x <= x.min() + tol))[0]
    right = np.where(under & (x >= x.max() - tol))[0]
    if len(left) == 0 or len(right) == 0:
        raise ValueError("no mesh nodes under the pad patches: cannot calibrate the stiffness")
    k_fem = squeeze_stiffness(
        fem_stiffness_matrix(mesh, e, spec.material.poisson_ratio), left, right
    )
    k_spr = squeeze_stiffness(
        spring_stiffness_matrix(v, mesh.edges(), unit_stiffness(mesh, e)), left, right
    )
    return k_fem / k_spr


@pytest.fixture(scope="module")
def shapes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, ObjectSpec]:
    directory = tmp_path_factory.mktemp("meshes")
    out = {name: mesh_shape_spec(name, directory) for name in MESH_SHAPES}
    out["issue_capsule"] = _issue_capsule(directory)
    return out


# -- the calibration ------------------------------------------------------------------------


def test_the_issue_capsule_has_no_face_nodes_under_the_pads(shapes: dict[str, ObjectSpec]) -> None:
    """What broke: the old calibration needed nodes at the global x extremes under the pads."""
    spec = shapes["issue_capsule"]
    with pytest.raises(ValueError, match="no mesh nodes under the pad patches"):
        _face_node_calibration(spec, tc.tetrahedralize(spec))


@pytest.mark.parametrize("name", ["issue_capsule", *MESH_SHAPES])
def test_calibration_is_positive_and_finite_on_mesh_objects(
    shapes: dict[str, ObjectSpec], name: str
) -> None:
    spec = shapes[name]
    mesh = tc.tetrahedralize(spec)
    model = build_particle_model(spec, mesh, PAD, solver_gain=1.5)
    assert np.isfinite(model.calibration) and model.calibration > 0
    assert np.all(np.isfinite(model.stiffness)) and np.all(model.stiffness > 0)
    np.testing.assert_allclose(
        model.stiffness, 1.5 * model.calibration * unit_stiffness(mesh, 7.8e4), rtol=1e-12
    )
    # The calibration follows the FEM: a spring network with it is as stiff as the FEM in the
    # calibration squeeze, wherever the plates touch.
    fem = fem_stiffness_matrix(mesh, 7.8e4, spec.material.poisson_ratio)
    contact = plate_contact(fem, mesh.vertices, PAD, 0.001, 5.0)
    assert len(contact.left) > 0 and len(contact.right) > 0 and contact.indentation_m > 0
    k_spr = spring_stiffness_matrix(mesh.vertices, mesh.edges(), model.stiffness / 1.5)
    assert squeeze_stiffness(k_spr, contact.left, contact.right) == pytest.approx(
        squeeze_stiffness(fem, contact.left, contact.right), rel=1e-9
    )


def test_plate_contact_grows_with_the_force_on_a_ball(shapes: dict[str, ObjectSpec]) -> None:
    spec = shapes["ball"]
    mesh = tc.tetrahedralize(spec)
    fem = fem_stiffness_matrix(mesh, 7.8e4, 0.3)
    x = mesh.vertices[:, 0]
    contacts = [plate_contact(fem, mesh.vertices, PAD, 0.001, f) for f in (0.1, 2.0, 10.0)]
    # A point at first, a patch under load, never a node outside the pad window.
    assert len(contacts[0].left) == len(contacts[0].right) == 1
    assert len(contacts[2].left) > 1 and len(contacts[2].right) > 1
    window = pad_window(mesh.vertices, PAD, 0.001)
    for small, large in itertools.pairwise(contacts):
        assert set(small.left) <= set(large.left) and set(small.right) <= set(large.right)
        assert large.indentation_m > small.indentation_m
    for c in contacts:
        assert window[c.left].all() and window[c.right].all()
        # The held nodes are the window's nearest to either plate.
        assert x[c.left].max() < x[window & (x > x[c.left].max())].min() + 1e-12
        assert x[c.left].min() == x[window].min() and x[c.right].max() == x[window].max()


def test_a_pad_narrower_than_the_node_spacing_meets_the_nearest_nodes() -> None:
    """16 x 18 mm pads between the 2 cm mesh columns of the box: the window grows to the
    nearest node columns (as if the pad patch had been widened to one mesh cell)."""
    spec = tc.get_object("box")
    mesh = tc.tetrahedralize(spec)
    narrow = pad_window(mesh.vertices, (0.016, 0.018), 0.001)
    cell = pad_window(mesh.vertices, (0.02, 0.02), 0.001)
    assert narrow.any() and np.array_equal(narrow, cell)
    model = build_particle_model(spec, mesh, (0.016, 0.018), solver_gain=1.5)
    assert (
        model.calibration == build_particle_model(spec, mesh, (0.02, 0.02), 0.001, 1.5).calibration
    )


@pytest.mark.parametrize("name", ["cylinder", "box", "cylinder_small", "box_small", "box_large"])
def test_catalogue_springs_are_those_of_the_face_node_calibration(name: str) -> None:
    """Regression: on the catalogue meshes the plates hold exactly the face nodes under the
    pads, so the springs (and the golden SAPIEN episodes) are unchanged bit for bit."""
    spec = tc.get_object(name)
    mesh = tc.tetrahedralize(spec)
    model = build_particle_model(spec, mesh, PAD, solver_gain=1.5)
    old = _face_node_calibration(spec, mesh)
    assert model.calibration == old
    assert np.array_equal(model.stiffness, 1.5 * old * unit_stiffness(mesh, 7.8e4))
    recorded = {
        "cylinder": 1.0608680929013312,
        "box": 1.0344895706239536,
        "cylinder_small": 1.0337504446929149,
        "box_small": 1.0344895706239525,
        "box_large": 1.4074837564693465,
    }
    assert model.calibration == pytest.approx(recorded[name], rel=1e-12)


# -- on SAPIEN -------------------------------------------------------------------------------


def _scene(spec: ObjectSpec) -> tc.SceneSpec:
    z = grasp_height_m(ROBOT, spec)
    return tc.SceneSpec(robot=ROBOT, object=spec, gripper_start_pose=(0.0, 0.0, z, 0.0, 0.0, 0.0))


@pytest.mark.parametrize("name", ["issue_capsule", "ball"])
def test_lying_capsule_and_ball_load_on_sapien(shapes: dict[str, ObjectSpec], name: str) -> None:
    spec = shapes[name]
    backend = tc.make_backend("sapien")
    backend.load(_scene(spec))  # used to raise: cannot calibrate the stiffness
    s = backend.state()
    n = len(tc.tetrahedralize(spec).vertices)
    assert s.object_vertices.shape == (n, 3) and np.isfinite(s.object_vertices).all()
    # At rest on the floor, about its own size.
    extent = np.ptp(s.object_vertices, axis=0)
    np.testing.assert_allclose(extent, spec.size_m, rtol=0.15)
    assert s.object_vertices[:, 2].min() < 0.005
    backend.close()


def test_mesh_objects_get_more_solver_iterations(shapes: dict[str, ObjectSpec]) -> None:
    """The catalogue keeps the iterations its gain was fitted at; meshes get more."""
    from backends.sapien.backend import SapienBackend

    box = tc.get_object("box")
    assert SapienBackend.particle_solver_iterations(box) == SapienBackend.solver_iterations
    mesh_iterations = SapienBackend.particle_solver_iterations(shapes["ball"])
    assert mesh_iterations == SapienBackend.mesh_solver_iterations
    assert mesh_iterations[0] > SapienBackend.solver_iterations[0]


# PyBullet's FEM on the ball (m), from ``python benchmarks/compliance.py --backends pybullet
# sapien --objects cylinder box --shapes --forces 2 5 10`` (benchmarks/results/compliance_mesh).
PYBULLET_BALL_CONTACT_GAP_M = 0.06227
PYBULLET_BALL_GAP_M = {2.0: 0.05861, 5.0: 0.05484}


def test_a_ball_squeezed_on_sapien_is_as_compliant_as_on_pybullet(
    shapes: dict[str, ObjectSpec],
) -> None:
    """A 5 N squeeze (about 3 s simulated) against PyBullet's recorded gaps: within 8 % (the
    gap), and a squeeze between half and twice PyBullet's (SAPIEN's ball is ~1.5x stiffer)."""
    curve = squeeze_curve("sapien", shapes["ball"], 0.005, 5.0)
    contact = contact_gap(curve["gaps"], curve["forces"], pad_forces=curve["pad_forces"])
    assert contact == pytest.approx(PYBULLET_BALL_CONTACT_GAP_M, abs=0.002)
    for force, ref in PYBULLET_BALL_GAP_M.items():
        gap = gap_at_force(curve["gaps"], curve["forces"], force)
        assert gap == pytest.approx(ref, rel=0.08), (force, gap, ref)
        ratio = (contact - gap) / (PYBULLET_BALL_CONTACT_GAP_M - ref)
        assert 0.5 < ratio < 2.0, (force, ratio)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ball", "capsule"])
def test_sapien_and_pybullet_squeeze_mesh_objects_alike(
    shapes: dict[str, ObjectSpec], name: str
) -> None:
    """Both engines, live, up to 10 N (no collapse on SAPIEN): the gap within 10 %, contact
    within 3 mm."""
    curves = {b: squeeze_curve(b, shapes[name], 0.005, 10.0) for b in ("pybullet", "sapien")}
    contact = {
        b: contact_gap(c["gaps"], c["forces"], pad_forces=c["pad_forces"])
        for b, c in curves.items()
    }
    assert abs(contact["sapien"] - contact["pybullet"]) < 0.003
    for force in (2.0, 5.0, 10.0):
        gaps = {b: gap_at_force(c["gaps"], c["forces"], force) for b, c in curves.items()}
        assert gaps["sapien"] == pytest.approx(gaps["pybullet"], rel=0.10), (force, gaps)
