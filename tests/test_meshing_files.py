"""Objects from closed triangle meshes (issue #11): files and generated shapes, convex or not.

Quality thresholds checked here (the pipeline enforces them too, :data:`QUALITY_LIMITS`):
volume and boundary area within 3% of the input, a watertight boundary with no non-manifold
edge, no inverted tetrahedron, every dihedral angle >= 5 degrees, nodes within 25% of the
node budget. Files are meshed fresh into a private cache folder (``fresh_cache``), so these
tests run fTetWild as a new user's first run does.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

import tactile_core as tc
from tactile_core.meshing import (
    CACHE_ENV,
    QUALITY_LIMITS,
    clear_mesh_cache,
    mesh_cache_dir,
    pinned_mesh_path,
    tetrahedralize,
)
from tactile_core.scene.catalogue import SOFT_SHELL
from tactile_core.scene.resolve import resolve_object
from tactile_core.scene.shapes import NOVEL_SHAPES, SURFACES, prism

MIN_DIHEDRAL_DEG = 5.0
REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    """An empty on-disk mesh cache and an empty memory cache, for one test."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "mesh_cache"))
    clear_mesh_cache()
    yield tmp_path / "mesh_cache"
    clear_mesh_cache()


def l_shape() -> trimesh.Trimesh:
    """The issue's 12-vertex L-shaped prism (60 x 80 mm outline, 40 mm deep), metres."""
    outline = np.array(
        [[0.0, 0.0], [0.06, 0.0], [0.06, 0.03], [0.025, 0.03], [0.025, 0.08], [0.0, 0.08]]
    )
    return prism(outline, [(0, 1, 2), (0, 2, 3), (0, 3, 5), (3, 4, 5)], depth=0.04)


def torus() -> trimesh.Trimesh:
    return trimesh.creation.torus(major_radius=0.025, minor_radius=0.01)


def file_object(path: Path, size_m=None, **kwargs) -> tc.ObjectSpec:
    return tc.ObjectSpec(
        name=path.stem,
        shape="mesh",
        size_m=size_m,
        mass_kg=0.2,
        material=SOFT_SHELL,
        mesh_file=str(path),
        rest_pose="as_given",
        **kwargs,
    )


def dihedral_angles_deg(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Every interior dihedral angle: at edge (i, j) the angle between the directions to the
    two other vertices, projected on the plane normal to the edge (independent of meshing's
    face-normal formula)."""
    p = vertices[tets]
    angles = []
    for i, j, k, m in [(0, 1, 2, 3), (0, 2, 1, 3), (0, 3, 1, 2), (1, 2, 0, 3), (1, 3, 0, 2)]:
        e = p[:, j] - p[:, i]
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        a, b = p[:, k] - p[:, i], p[:, m] - p[:, i]
        a -= np.einsum("ij,ij->i", a, e)[:, None] * e
        b -= np.einsum("ij,ij->i", b, e)[:, None] * e
        cos = np.einsum("ij,ij->i", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        angles.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    e = p[:, 3] - p[:, 2]  # the sixth edge, (2, 3), with vertices 0 and 1 opposite
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    a, b = p[:, 0] - p[:, 2], p[:, 1] - p[:, 2]
    a -= np.einsum("ij,ij->i", a, e)[:, None] * e
    b -= np.einsum("ij,ij->i", b, e)[:, None] * e
    cos = np.einsum("ij,ij->i", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    angles.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.stack(angles, axis=1)


def check_mesh(mesh: tc.TetMesh, reference: trimesh.Trimesh, budget: int) -> None:
    """The quality contract, measured against the input file's own surface."""
    assert mesh.volume() == pytest.approx(reference.volume, rel=0.03)
    surface = mesh.surface_mesh()
    assert surface.area == pytest.approx(reference.area, rel=0.03)
    assert surface.is_watertight and surface.is_winding_consistent
    edges = np.sort(mesh.surface_faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all(), "every boundary edge on exactly two boundary triangles"
    assert (mesh.tet_volumes() > 0).all(), "no inverted tetrahedra"
    assert dihedral_angles_deg(mesh.vertices, mesh.tets).min() >= MIN_DIHEDRAL_DEG
    assert abs(len(mesh.vertices) / budget - 1) <= QUALITY_LIMITS.node_tolerance
    assert len(np.unique(mesh.tets)) == len(mesh.vertices), "no unused nodes"
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    assert lo[2] == pytest.approx(0.0, abs=1e-12)  # bottom-centre origin
    np.testing.assert_allclose((lo + hi)[:2] / 2, 0.0, atol=1e-12)
    np.testing.assert_allclose(hi - lo, reference.extents, atol=3e-3)


def test_a_users_obj_file_becomes_a_soft_object(fresh_cache, tmp_path) -> None:
    path = tmp_path / "pebble.obj"
    pebble = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    pebble.apply_scale((2.0, 2.5, 1.6))  # file units are arbitrary when size_m is given
    pebble.export(path)
    spec = file_object(path, size_m=(0.05, 0.06, 0.045))
    mesh = tetrahedralize(spec)
    reference = trimesh.load(str(path), force="mesh")
    reference.apply_scale(np.array(spec.size_m) / reference.extents)
    check_mesh(mesh, reference, spec.node_budget)
    assert any(mesh_cache_dir().glob("*.npz")), "the mesh is cached on disk"


@pytest.mark.parametrize(("name", "make"), [("l_shape", l_shape), ("torus", torus)])
def test_non_convex_meshes_keep_volume_area_and_a_clean_boundary(
    fresh_cache, tmp_path, name, make
) -> None:
    path = tmp_path / f"{name}.obj"
    make().export(path)
    spec = file_object(path)  # size_m=None: the file is in metres
    mesh = tetrahedralize(spec)
    check_mesh(mesh, trimesh.load(str(path), force="mesh"), spec.node_budget)


def test_a_dense_sphere_gets_the_node_budget_not_one_node_per_vertex(fresh_cache, tmp_path):
    path = tmp_path / "sphere.stl"
    trimesh.creation.icosphere(subdivisions=4, radius=0.03).export(path)  # 2,562 vertices
    for budget in (60, 250):
        spec = file_object(path, node_budget=budget)
        mesh = tetrahedralize(spec)
        check_mesh(mesh, trimesh.load(str(path), force="mesh"), budget)


def test_meshes_are_the_same_in_every_call_and_every_process(fresh_cache, tmp_path) -> None:
    path = tmp_path / "torus.obj"
    torus().export(path)
    spec = file_object(path)
    first, second = tetrahedralize(spec), tetrahedralize(spec)
    np.testing.assert_array_equal(first.vertices, second.vertices)
    np.testing.assert_array_equal(first.tets, second.tets)
    np.testing.assert_array_equal(first.surface_faces, second.surface_faces)
    first.vertices[0] = 99.0  # callers get copies: this changes nothing cached
    clear_mesh_cache()  # now from the disk cache
    third = tetrahedralize(replace(spec, name="renamed", mass_kg=0.4))  # geometry unchanged
    np.testing.assert_array_equal(second.vertices, third.vertices)
    np.testing.assert_array_equal(second.tets, third.tets)
    code = (
        "import hashlib, sys; import tactile_core as tc; from tactile_core.scene.catalogue import "
        "SOFT_SHELL\n"
        "s = tc.ObjectSpec('torus', 'mesh', None, 0.2, SOFT_SHELL, mesh_file=sys.argv[1], "
        "rest_pose='as_given')\n"
        "m = tc.tetrahedralize(s)\n"
        "print(hashlib.sha256(m.vertices.tobytes() + m.tets.tobytes()).hexdigest())\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(path)],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, CACHE_ENV: str(fresh_cache)},
    ).stdout.split()[-1]
    assert out == hashlib.sha256(second.vertices.tobytes() + second.tets.tobytes()).hexdigest()


def test_the_shipped_shapes_are_pinned_and_identical_in_a_fresh_process(tmp_path) -> None:
    for name in NOVEL_SHAPES:
        assert pinned_mesh_path(tc.get_object(name)).is_file(), (
            f"{name}: no pinned mesh; run python benchmarks/mesh_quality.py --pin"
        )
    here = {n: tc.tetrahedralize(tc.get_object(n)) for n in NOVEL_SHAPES}
    code = (
        "import hashlib; import tactile_core as tc\n"
        "for n in tc.scene.shapes.NOVEL_SHAPES:\n"
        "    m = tc.tetrahedralize(tc.get_object(n))\n"
        "    print(n, hashlib.sha256(m.vertices.tobytes() + m.tets.tobytes()).hexdigest())\n"
    )
    empty = tmp_path / "empty_cache"
    lines = subprocess.run(
        [sys.executable, "-c", code],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, CACHE_ENV: str(empty)},
    ).stdout.split("\n")
    hashes = dict(line.split() for line in lines if line.strip())
    for name, mesh in here.items():
        digest = hashlib.sha256(mesh.vertices.tobytes() + mesh.tets.tobytes()).hexdigest()
        assert hashes[name] == digest, name
    assert not empty.exists(), "pinned meshes need no cache write"


def test_importing_the_library_writes_nothing(tmp_path) -> None:
    env = {**os.environ, "HOME": str(tmp_path), "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    env.pop(CACHE_ENV, None)
    subprocess.run(
        [sys.executable, "-c", "import tactile_core, tactile_core.scene.shapes"],
        check=True,
        env=env,
        cwd=tmp_path,
    )
    written = [p for p in tmp_path.rglob("*") if "tactile" in p.name]
    assert written == []


# --------------------------------------------------------------------------- bad input


def test_an_open_mesh_is_refused_naming_the_file_and_the_holes(fresh_cache, tmp_path) -> None:
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    path = tmp_path / "open.stl"
    trimesh.Trimesh(box.vertices, box.faces[:-2]).export(path)  # one side missing
    spec = file_object(path, size_m=(0.05, 0.05, 0.05))  # the file is read when meshed
    with pytest.raises(ValueError, match="mesh_file") as err:
        tetrahedralize(spec)
    message = str(err.value)
    assert str(path) in message and "not watertight (open)" in message
    assert "4 edges lie on one triangle only, 0 allowed" in message
    with pytest.raises(ValueError, match=r"not watertight \(open\)"):
        resolve_object(file_object(path))  # with size_m=None it is read at once, for its size


def test_an_empty_file_is_refused_naming_the_file(tmp_path) -> None:
    path = tmp_path / "empty.obj"
    path.write_text("")
    with pytest.raises(ValueError, match="mesh_file") as err:
        tetrahedralize(file_object(path, size_m=(0.05, 0.05, 0.05)))
    assert str(path) in str(err.value) and "empty (0 bytes)" in str(err.value)
    assert "at least 4 triangles" in str(err.value)
    path.write_text("# an OBJ file with no faces\nv 0 0 0\n")
    with pytest.raises(ValueError, match=r"holds no closed triangle mesh: 0 triangles"):
        tetrahedralize(file_object(path, size_m=(0.05, 0.05, 0.05)))


def test_a_millimetre_file_without_a_size_is_refused_naming_file_field_and_limit(
    tmp_path,
) -> None:
    path = tmp_path / "cup_mm.stl"
    trimesh.creation.cylinder(radius=30.0, height=80.0).export(path)  # millimetres
    with pytest.raises(ValueError) as err:
        resolve_object(file_object(path))
    message = str(err.value)
    assert str(path) in message and "mesh_file" in message and "size_m" in message
    assert "[0.005, 2.0] m" in message and "millimetres" in message
    spec = resolve_object(file_object(path, size_m=(0.06, 0.06, 0.08)))  # given a size: fine
    assert spec.size_m == (0.06, 0.06, 0.08)


def test_a_missing_file_is_refused_naming_the_file(tmp_path) -> None:
    path = tmp_path / "nowhere.obj"
    for size in (None, (0.05, 0.05, 0.05)):
        with pytest.raises(ValueError, match="mesh_file") as err:
            resolve_object(file_object(path, size_m=size))
        assert f"{str(path)!r} does not exist" in str(err.value)


def test_objects_too_small_for_the_gripper_are_refused(tmp_path) -> None:
    path = tmp_path / "bead.obj"
    trimesh.creation.icosphere(radius=0.002).export(path)  # 4 mm, in metres
    with pytest.raises(ValueError, match=r"size_m.*\[0.005, 2.0\] m.*too small") as err:
        resolve_object(file_object(path))
    assert str(path) in str(err.value)
    with pytest.raises(ValueError, match=r"size_m.z of mesh object .* too small"):
        file_object(path, size_m=(0.05, 0.05, 0.003))


def overlapping_spheres(path: Path) -> Path:
    """Two 60 mm spheres, 20 mm apart, in one file: closed and manifold, but they overlap."""
    a = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    b = a.copy()
    b.apply_translation((0.02, 0.0, 0.0))
    trimesh.util.concatenate([a, b]).export(path)
    return path


@pytest.fixture
def without_union(monkeypatch):
    """As where the optional manifold3d is not installed: overlapping parts stay as given."""
    monkeypatch.setattr(tc.meshing.surface, "union_available", lambda: False)


def test_overlapping_parts_are_united_into_one_closed_surface(fresh_cache, tmp_path) -> None:
    """The union is the solid the parts describe: one part, the overlap counted once, and
    meshed like any surface, into the same arrays in two fresh processes."""
    path = overlapping_spheres(tmp_path / "overlap.ply")
    spec = resolve_object(file_object(path))
    assert tc.meshing.surface.union_available()
    assert tc.meshing.surface_parts(spec) == 1
    parts = trimesh.load(str(path), force="mesh").split(only_watertight=False)
    united = tc.meshing.object_surface(spec)
    assert united.is_volume and united.volume < 0.9 * sum(p.volume for p in parts)
    check_mesh(tetrahedralize(spec), united, 100)
    hashes = [
        subprocess.run(
            [sys.executable, "-c", MESH_HASH_CODE, str(path), "fresh"],
            check=True,
            capture_output=True,
            text=True,
            env={**os.environ, CACHE_ENV: str(tmp_path / f"cache_{run}")},
        ).stdout.split()[-2:]
        for run in range(2)
    ]
    assert hashes[0] == hashes[1], hashes


def test_parts_side_by_side_are_kept_as_given(tmp_path) -> None:
    a = trimesh.creation.box(extents=(0.03, 0.03, 0.06))
    b = a.copy()
    b.apply_translation((0.0, 0.05, 0.0))
    path = tmp_path / "two_boxes.obj"
    trimesh.util.concatenate([a, b]).export(path)
    spec = resolve_object(file_object(path))
    assert tc.meshing.surface_parts(spec) == 2
    assert tc.meshing.object_surface(spec).volume == pytest.approx(2 * 0.03 * 0.03 * 0.06)
    read = trimesh.load(str(path), force="mesh", process=False)
    as_given = trimesh.Trimesh(read.vertices, read.faces, process=True)  # duplicates merged
    vertices, faces = tc.meshing.surface._native_surface(spec)
    np.testing.assert_array_equal(vertices, as_given.vertices)  # bit for bit, not re-made
    np.testing.assert_array_equal(faces, as_given.faces)


def test_a_self_intersecting_mesh_is_refused(fresh_cache, tmp_path, without_union) -> None:
    path = overlapping_spheres(tmp_path / "overlap.ply")
    with pytest.raises(ValueError, match="intersects itself") as err:
        tetrahedralize(file_object(path))
    assert str(path) in str(err.value)


def test_mesh_source_and_node_budget_are_validated(tmp_path) -> None:
    base = tc.get_object("ball")
    with pytest.raises(ValueError, match="exactly one of mesh_file"):
        replace(base, mesh_file=str(tmp_path / "x.obj"))
    with pytest.raises(ValueError, match="unknown mesh_generator 'pear'; valid names: "):
        resolve_object(replace(base, mesh_generator="pear"))
    with pytest.raises(ValueError, match=r"node_budget must be an integer in \[20, 1000\]"):
        replace(base, node_budget=5)
    with pytest.raises(ValueError, match="node_budget must be an integer"):
        replace(base, node_budget=100.0)


# --------------------------------------------------------------------------- shipped shapes


def test_the_shipped_shapes_fit_the_gripper_and_are_well_meshed() -> None:
    specs = [tc.get_object(n) for n in NOVEL_SHAPES]
    assert set(NOVEL_SHAPES) == {"ball", "plum", "capsule", "l_block", "bottle"}
    assert set(NOVEL_SHAPES) <= set(SURFACES.names())
    colours = {s.color_rgba for s in specs} | {
        tc.get_object(n).color_rgba for n in (*tc.TRAIN_OBJECTS, *tc.UNSEEN_OBJECTS)
    }
    assert len(colours) == len(specs) + 6, "distinct colours"
    for spec in specs:
        x, _, z = spec.size_m
        assert 0.045 <= x <= 0.07 and z >= 0.056, spec.name
        assert 0.1 <= spec.mass_kg <= 0.6 and 10 <= spec.material.burst_force_n <= 30
        assert spec.group == "everyday" and spec.mesh_generator == spec.name
        mesh = tc.tetrahedralize(spec)
        surface = tc.meshing.object_surface(spec)
        check_mesh(mesh, surface, spec.node_budget)


# --------------------------------------------------------------------------- both engines


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_a_mesh_file_object_loads_and_steps_on_each_engine(fresh_cache, tmp_path, backend) -> None:
    pytest.importorskip(backend)
    from tactile_core.base.geometry import pose_from_rpy

    path = tmp_path / "l_shape.obj"
    l_shape().export(path)
    obj = resolve_object(file_object(path))
    robot = tc.get_robot("floating_2f85")
    z = obj.size_m[2] / 2
    scene = tc.SceneSpec(robot=robot, object=obj, gripper_start_pose=(0.0, 0.0, z, 0, 0, 0))
    engine = tc.make_backend(backend)
    try:
        try:
            engine.load(scene)
        except ValueError as err:
            if backend == "sapien" and "no mesh nodes under the pad patches" in str(err):
                pytest.xfail("no mesh nodes under the pad patches: cannot calibrate the stiffness")
            raise
        target = pose_from_rpy((0.0, 0.0, z), (0.0, 0.0, 0.0))
        for _ in range(5):
            engine.step(tc.GripperCommand(target, 0.4 * robot.gripper.max_closing_speed_mps))
        state = engine.state()
    finally:
        engine.close()
    assert state.object_vertices.shape == tetrahedralize(obj).vertices.shape
    assert np.isfinite(state.object_vertices).all() and np.isfinite(state.pad_forces_n).all()
    assert state.object_vertices[:, 2].min() > -0.005  # resting on the floor, not through it


# --------------------------------------------------------------------------- reproducible meshes

MESH_HASH_CODE = (
    "import hashlib, sys, trimesh; import tactile_core as tc; from tactile_core.scene.catalogue "
    "import SOFT_SHELL\n"
    "if sys.argv[2] == 'other first':  # another history in this process: another mesh first\n"
    "    trimesh.creation.icosphere(subdivisions=2, radius=0.03).export(sys.argv[1] + '.stl')\n"
    "    tc.tetrahedralize(tc.ObjectSpec('s', 'mesh', None, 0.2, SOFT_SHELL, "
    "mesh_file=sys.argv[1] + '.stl', node_budget=60))\n"
    "s = tc.ObjectSpec('t', 'mesh', None, 0.2, SOFT_SHELL, mesh_file=sys.argv[1])\n"
    "m = tc.tetrahedralize(s)\n"
    "print(len(m.vertices), hashlib.sha256(m.vertices.tobytes() + m.tets.tobytes()).hexdigest())\n"
)


def test_two_fresh_processes_with_empty_caches_mesh_a_user_surface_identically(tmp_path) -> None:
    path = tmp_path / "torus.obj"
    torus().export(path)
    assert tc.meshing.mesher_is_seeded()
    results = []
    for run, history in enumerate(("fresh", "other first")):
        cache = tmp_path / f"empty_cache_{run}"
        out = subprocess.run(
            [sys.executable, "-c", MESH_HASH_CODE, str(path), history],
            check=True,
            capture_output=True,
            text=True,
            env={**os.environ, CACHE_ENV: str(cache)},
        ).stdout.split()
        results.append(out[-2:])
        assert len(list(cache.glob("*.npz"))) == (1 if history == "fresh" else 2), "cache empty"
    assert results[0] == results[1], results


def test_the_cache_key_covers_content_budget_and_settings(monkeypatch) -> None:
    from tactile_core.meshing import cache as mesh_cache

    surface = torus()
    key = mesh_cache.mesh_cache_key(surface, 100)
    assert mesh_cache.mesh_cache_key(surface.copy(), 100) == key  # the content, not the object
    assert mesh_cache.mesh_cache_key(surface, 150) != key
    moved = surface.copy()
    moved.vertices[0] += 1e-6
    assert mesh_cache.mesh_cache_key(moved, 100) != key
    settings = mesh_cache.mesher_settings()
    for part in ("pytetwild=", "seeded=", "limits=QualityLimits(", "budgets=", "runs="):
        assert part in settings
    monkeypatch.setattr(mesh_cache, "mesher_settings", lambda: settings + "|another mesher")
    assert mesh_cache.mesh_cache_key(surface, 100) != key


# --------------------------------------------------------------------------- budgets and gym.make


def test_a_surface_too_thin_for_the_default_budget_is_meshed_at_a_larger_one(
    fresh_cache, tmp_path
) -> None:
    path = tmp_path / "thin_torus.obj"
    thin = trimesh.creation.torus(major_radius=0.025, minor_radius=0.0045)
    thin.export(path)
    spec = file_object(path)
    surface = tc.meshing.object_surface(resolve_object(spec))
    with pytest.raises(ValueError, match=r"node_budget=100: .*thinner than the target edge"):
        tc.meshing.tetrahedralize_surface(surface, 100)  # the default budget alone fails
    mesh = tetrahedralize(spec)  # the search goes on to 150
    assert len(mesh.vertices) > 100 * (1 + QUALITY_LIMITS.node_tolerance)
    check_mesh(mesh, trimesh.load(str(path), force="mesh"), 150)


def _register(spec: tc.ObjectSpec):
    tc.OBJECTS.add(spec.name, spec, overwrite=True)
    return spec.name


def test_a_surface_that_cannot_be_meshed_is_refused_at_gym_make(
    fresh_cache, tmp_path, without_union
) -> None:
    import gymnasium as gym

    path = overlapping_spheres(tmp_path / "overlap.ply")
    name = _register(resolve_object(file_object(path, size_m=(0.06, 0.05, 0.05))))
    try:
        with pytest.raises(ValueError, match="intersects itself") as err:
            gym.make("TactileGrasp-v0", backend="sapien", object=name)
        message = str(err.value)
        assert f"mesh_file {str(path)!r}" in message and "Repair the file" in message
        assert "node_budget=100" in message and "no budget mends it" in message
    finally:
        tc.OBJECTS.remove(name)


def test_a_surface_of_two_parts_is_refused_on_pybullet_at_gym_make(fresh_cache, tmp_path):
    import gymnasium as gym

    a = trimesh.creation.box(extents=(0.03, 0.03, 0.06))
    b = a.copy()
    b.apply_translation((0.0, 0.05, 0.0))
    path = tmp_path / "two_boxes.obj"
    trimesh.util.concatenate([a, b]).export(path)
    spec = resolve_object(file_object(path))
    assert tc.meshing.surface_parts(spec) == 2
    name = _register(spec)
    try:
        with pytest.raises(ValueError, match=r"2 disjoint parts.*'pybullet' loads at most 1"):
            gym.make("TactileGrasp-v0", backend="pybullet", object=name)
        assert not any(fresh_cache.glob("*.npz")), "refused before it was meshed"
    finally:
        tc.OBJECTS.remove(name)
    from tactile_core.scene.resolve import check_object_for_backend

    check_object_for_backend("pybullet", tc.get_object("ball"))  # one part: fine


def test_a_directory_and_a_non_finite_vertex_are_named_as_such(tmp_path) -> None:
    folder = tmp_path / "meshes"
    folder.mkdir()
    with pytest.raises(ValueError, match=r"meshes' is a directory, not a mesh file"):
        resolve_object(file_object(folder, size_m=(0.05, 0.05, 0.05)))
    path = tmp_path / "nan.obj"
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    lines = [f"v {x} {y} {z}" for x, y, z in box.vertices]
    lines[0] = "v nan 0.025 0.025"
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"1 vertices that are not finite numbers") as err:
        resolve_object(file_object(path))
    assert "watertight" not in str(err.value)


def test_a_message_about_a_turned_surface_names_the_users_file(tmp_path) -> None:
    # A mesh turned to its stable rest pose is meshed from a file the library writes; what
    # goes wrong with it must still name the user's file.
    from tactile_core.meshing.surface import mesh_source
    from tactile_core.scene.rest_pose import rest_object

    path = tmp_path / "tall_block.stl"
    trimesh.creation.box(extents=(0.03, 0.04, 0.09)).export(path)  # stands on its small face
    spec = resolve_object(replace(file_object(path), rest_pose="stable"))
    turned = rest_object(spec)
    assert turned.mesh_file != spec.mesh_file  # the library's own copy, lying down
    assert mesh_source(turned) == f"mesh_file {str(path)!r} (turned to its rest pose)"
