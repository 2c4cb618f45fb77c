"""Sensing surfaces (issue #15): fine object surfaces that sensors render, carried by the coarse
tetrahedral mesh through barycentric weights.

Engine-free: surfaces are checked against the analytic shapes, and rendered through the real
sensors from hand-made :class:`BackendState` s (nodes moved by known maps). One SAPIEN test
checks that the env observes with the fine surface and that physics does not see it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import trimesh

import tactile_core as tc
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.envs.observation import scene_geometry
from tactile_core.meshing import CACHE_ENV, clear_mesh_cache, object_mesh, object_surface
from tactile_core.physics.backend import BackendState
from tactile_core.scene.catalogue import SOFT_SHELL
from tactile_core.scene.urdf import robot_link_names, robot_visuals
from tactile_core.sensing.surface import (
    REST_TOLERANCE_M,
    SensingSurface,
    sensing_surface,
    split_long_edges,
)
from tactile_core.sensors import GelDepthSpec, GelMarkersSpec, SensorContext, build_sensors
from tactile_core.sensors.cameras import CAMERA_OBJECT_RESOLUTION_M, SegmentationSpec
from tactile_core.sensors.tracking import shared_tracker
from tactile_core.specs import SENSING_RESOLUTION_M, SENSING_RESOLUTION_RANGE_M

ROBOT = tc.get_robot("floating_2f85")
LINKS = tuple(robot_link_names(ROBOT))
CATALOGUE = ("cylinder", "box", "cylinder_small", "box_large")


def with_resolution(name: str, resolution_m: float | None) -> tc.ObjectSpec:
    return replace(tc.get_object(name), sensing_resolution_m=resolution_m)


def as_trimesh(surface: SensingSurface) -> trimesh.Trimesh:
    return trimesh.Trimesh(surface.rest_vertices_m, surface.faces, process=False)


def edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    return np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2).ravel()


def state_of(nodes: np.ndarray) -> BackendState:
    """Both pad frames at the world origin (the gel faces +z); robot links out of the way."""
    links = np.repeat(np.eye(4)[None], len(LINKS), axis=0)
    links[:, :3, 3] = (0.0, 0.0, 5.0)
    return BackendState(
        time_s=0.0,
        tcp_pose=links[0],
        finger_positions_m=np.zeros(2),
        finger_velocities_mps=np.zeros(2),
        pad_gap_m=0.085,
        pad_forces_n=np.array([1.0, 0.0]),
        pad_poses=np.stack([np.eye(4)] * 2),
        link_poses=links,
        object_vertices=np.asarray(nodes, dtype=np.float64),
        object_com=np.asarray(nodes).mean(axis=0),
    )


def scene_for(spec: tc.ObjectSpec):
    return scene_geometry(robot_visuals(ROBOT), object_mesh(spec), spec, LINKS, ROBOT)


# ------------------------------------------------------------------------------- embedding


@pytest.mark.parametrize("name", CATALOGUE)
def test_the_rest_shape_is_reproduced_from_the_nodes(name: str) -> None:
    spec = tc.get_object(name)
    mesh, surface = object_mesh(spec), sensing_surface(spec)
    assert surface.resolution_m == SENSING_RESOLUTION_M
    assert surface.nodes.shape == surface.weights.shape == (len(surface.rest_vertices_m), 4)
    assert surface.nodes.min() >= 0 and surface.nodes.max() < len(mesh.vertices)
    np.testing.assert_allclose(surface.weights.sum(axis=1), 1.0, atol=1e-12)
    error = np.abs(surface.vertices(mesh.vertices) - surface.rest_vertices_m).max()
    assert error <= REST_TOLERANCE_M
    # Only the round arcs bulge out of the coarse mesh, and only a little.
    assert surface.max_extrapolation < (0.25 if spec.shape == "cylinder" else 1e-9)
    # Far finer than the simulation's boundary.
    assert len(surface.faces) > 20 * len(mesh.surface_faces)


@pytest.mark.parametrize("name", ["cylinder", "box"])
def test_an_affine_map_of_the_nodes_moves_the_surface_by_that_map(name: str) -> None:
    spec = tc.get_object(name)
    mesh, surface = object_mesh(spec), sensing_surface(spec)
    rng = np.random.default_rng(3)
    a = np.eye(3) + 0.3 * rng.normal(size=(3, 3))  # a shear and a stretch, not a rotation
    b = rng.normal(size=3)
    moved = surface.vertices(mesh.vertices @ a.T + b)
    np.testing.assert_allclose(moved, surface.rest_vertices_m @ a.T + b, rtol=0, atol=1e-12)


def test_the_fine_cylinder_is_round() -> None:
    spec = tc.get_object("cylinder")
    radius, height = spec.size_m[0] / 2, spec.size_m[2]
    fine, coarse = sensing_surface(spec), sensing_surface(replace(spec, sensing_resolution_m=None))

    def side_errors(surface: SensingSurface) -> tuple[float, float]:
        # Radius error at the vertices and at the middles of the edges on the round side.
        v, f = surface.rest_vertices_m, surface.faces
        r_v = np.hypot(v[:, 0], v[:, 1])
        on_side = np.isclose(r_v, radius, atol=1e-9)
        edges = np.unique(np.sort(f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1), axis=0)
        edges = edges[on_side[edges].all(axis=1)]
        mid = v[edges].mean(axis=1)
        return float(np.abs(r_v[on_side] - radius).max()), float(
            (radius - np.hypot(mid[:, 0], mid[:, 1])).max()
        )

    fine_vertex, fine_chord = side_errors(fine)
    coarse_vertex, coarse_chord = side_errors(coarse)
    assert fine_vertex < 1e-12 and coarse_vertex < 1e-12  # both have their vertices on it
    assert coarse_chord == pytest.approx(radius * (1 - math.cos(math.pi / 12)), rel=1e-6)
    assert fine_chord < 0.01 * coarse_chord
    mesh = as_trimesh(fine)
    assert mesh.volume == pytest.approx(math.pi * radius**2 * height, rel=1e-3)
    np.testing.assert_allclose(mesh.bounds, [[-radius, -radius, 0], [radius, radius, height]])
    assert edge_lengths(fine.rest_vertices_m, fine.faces).max() <= 2.0 * SENSING_RESOLUTION_M


def test_the_fine_box_has_flat_faces_at_the_resolution() -> None:
    spec = with_resolution("box", 0.004)
    surface = sensing_surface(spec)
    mesh = as_trimesh(surface)
    sx, sy, sz = spec.size_m
    assert mesh.volume == pytest.approx(sx * sy * sz, rel=1e-12)
    np.testing.assert_allclose(mesh.bounds, [[-sx / 2, -sy / 2, 0], [sx / 2, sy / 2, sz]])
    # Every vertex on a face of the box; squares at most 4 mm on a side.
    v = surface.rest_vertices_m
    on_face = np.isclose(np.abs(v[:, 0]), sx / 2) | np.isclose(np.abs(v[:, 1]), sy / 2)
    on_face |= np.isclose(v[:, 2], 0.0) | np.isclose(v[:, 2], sz)
    assert on_face.all()
    assert edge_lengths(v, surface.faces).max() <= 0.004 * math.sqrt(2) + 1e-12


@pytest.mark.parametrize("name", ["cylinder", "box"])
def test_the_surface_is_closed_and_its_normals_point_outward(name: str) -> None:
    spec = tc.get_object(name)
    surface = sensing_surface(spec)
    mesh = as_trimesh(surface)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    normals = surface.face_normals(surface.rest_vertices_m)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    # Both shapes are convex: each normal points away from the centre.
    centre = np.array([0.0, 0.0, spec.size_m[2] / 2])
    out = np.einsum("ij,ij->i", normals, mesh.triangles_center - centre)
    assert (out > 0).all()


def test_split_long_edges_keeps_a_surface_closed_and_oriented() -> None:
    base = trimesh.creation.icosahedron()
    base.vertices *= [0.03, 0.01, 0.02]  # unequal edges: triangles split 1, 2 or 3 ways
    v, f = split_long_edges(base.vertices, base.faces, 0.004)
    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(base.volume, rel=1e-12)  # the same flat pieces
    assert edge_lengths(v, f).max() <= 0.004


# ------------------------------------------------------------------------------- rendering


def pressed_into_pad(nodes: np.ndarray, spec: tc.ObjectSpec, depth_m: float, yaw_rad: float):
    """The cylinder's nodes turned by ``yaw_rad`` about its axis, then laid along the pad's y
    (object x -> pad z, y -> pad x, z -> pad y) with its side ``depth_m`` into the pad."""
    radius, height = spec.size_m[0] / 2, spec.size_m[2]
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x = c * nodes[:, 0] - s * nodes[:, 1]
    y = s * nodes[:, 0] + c * nodes[:, 1]
    return np.column_stack([y, nodes[:, 2] - height / 2, x + radius - depth_m])


def contact_widths_px(spec: tc.ObjectSpec, depths_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Width (pixels) of the full-contact band (pixel value 1: the object reaches the pad) in
    the middle row of a 128 x 64 left-pad proximity image (geometry alone, no force), for each
    pressing depth."""
    sensor = build_sensors(
        [GelDepthSpec(attach_to="left_pad", gel_model="proximity")],
        SensorContext(image_size_px=128, robot=ROBOT),
    )[0]
    sensor.bind(scene_for(spec))
    nodes = object_mesh(spec).vertices
    widths = []
    for depth in depths_m:
        image = sensor.observe(state_of(pressed_into_pad(nodes, spec, depth, yaw_rad)))[0]
        widths.append(int((image[image.shape[0] // 2] >= 1.0).sum()))
    return np.asarray(widths, dtype=float)


@pytest.mark.parametrize("yaw_deg", [0.0, 15.0])  # a coarse vertex, or a coarse facet, in front
def test_the_contact_width_grows_smoothly_with_depth_unlike_the_facets(yaw_deg: float) -> None:
    spec = tc.get_object("cylinder")
    radius = spec.size_m[0] / 2
    pixel_m = 0.02 / 64
    depths = np.linspace(0.02e-3, 1.5e-3, 40)
    true = 2.0 * np.sqrt(2.0 * radius * depths - depths**2) / pixel_m
    fine = contact_widths_px(spec, depths, math.radians(yaw_deg))
    coarse = contact_widths_px(
        replace(spec, sensing_resolution_m=None), depths, math.radians(yaw_deg)
    )
    # The fine surface: the circle's width to the pixel (one pixel each side), at every depth,
    # so it never jumps by more than the circle's own growth and the rounding.
    assert np.abs(fine - true).max() <= 2.0
    assert (np.diff(fine) <= np.diff(true) + 2.0).all()
    # The 12-sided prism: a vertex in front gives a wedge far too narrow; a facet in front
    # (1 mm inside the circle) touches at once across its whole chord: a 15.5 mm step.
    assert np.abs(coarse - true).max() > 20.0
    if yaw_deg:
        assert np.diff(coarse).max() > 45


def test_a_pad_image_of_the_tet_surface_setting_is_the_old_one_bit_for_bit() -> None:
    spec = with_resolution("cylinder", None)
    scene = scene_for(spec)
    mesh = object_mesh(spec)
    assert scene.object_faces is mesh.surface_faces
    # The old scene: faces index the reported nodes, no surface in between.
    old = replace(scene, sensing_surface=None)
    state = state_of(pressed_into_pad(mesh.vertices, spec, 0.8e-3, 0.2))
    assert scene.object_surface_vertices(state) is state.object_vertices
    images = []
    for geometry in (scene, old):
        sensor = build_sensors([GelDepthSpec(), "segmentation"], SensorContext(robot=ROBOT))
        for s in sensor:
            s.bind(geometry)
        images.append([s.observe(state) for s in sensor])
    for new, before in zip(*images, strict=True):
        np.testing.assert_array_equal(new, before)


def test_the_scene_moves_the_surface_once_per_state() -> None:
    spec = tc.get_object("cylinder")
    scene = scene_for(spec)
    nodes = object_mesh(spec).vertices
    first, second = state_of(nodes), state_of(nodes + 0.01)
    v = scene.object_surface_vertices(first)
    assert scene.object_surface_vertices(first) is v
    np.testing.assert_allclose(scene.object_surface_vertices(second), v + 0.01, atol=1e-12)
    assert scene.object_faces is scene.sensing_surface.faces
    with pytest.raises(ValueError, match=r"sensing_surface\.faces"):
        replace(scene, object_faces=object_mesh(spec).surface_faces)


def test_a_camera_renders_a_coarser_surface_of_the_same_shape() -> None:
    """The scene camera's default 5 mm surface: the same round cylinder with a tenth of the
    pads' triangles, moved with the nodes, and built once per scene; None or a resolution
    finer than the pads' gives the pads' surface itself."""
    spec = tc.get_object("cylinder")
    scene = scene_for(spec)
    coarse = scene.surface_at(CAMERA_OBJECT_RESOLUTION_M)
    assert coarse is not None and coarse is not scene.sensing_surface
    assert coarse.resolution_m == CAMERA_OBJECT_RESOLUTION_M
    assert scene.surface_at(CAMERA_OBJECT_RESOLUTION_M) is coarse
    assert 5 * len(coarse.faces) < len(scene.object_faces)
    radius = np.hypot(*coarse.rest_vertices_m[:, :2].T)
    side = radius > 0.999 * spec.size_m[0] / 2
    np.testing.assert_allclose(radius[side], spec.size_m[0] / 2, rtol=1e-12)
    for finer in (None, SENSING_RESOLUTION_M, 0.001):
        assert scene.surface_at(finer) is scene.sensing_surface
    nodes = object_mesh(spec).vertices
    state = state_of(nodes + 0.01)
    vertices, faces = scene.object_surface(state, CAMERA_OBJECT_RESOLUTION_M)
    assert faces is coarse.faces
    np.testing.assert_allclose(vertices, coarse.rest_vertices_m + 0.01, atol=1e-9)
    assert scene.object_surface(state, CAMERA_OBJECT_RESOLUTION_M)[0] is vertices
    # The tetrahedral-surface setting stays what it was for every sensor.
    tet_scene = scene_for(with_resolution("cylinder", None))
    assert tet_scene.surface_at(CAMERA_OBJECT_RESOLUTION_M) is tet_scene.sensing_surface


def test_the_segmentation_camera_sees_the_same_object_at_its_resolution() -> None:
    """At 128 px (4 mm pixels at the object) the 5 mm and 1.5 mm surfaces label nearly the same
    pixels, and both differ from the 12-sided prism by more than that."""
    spec = tc.get_object("cylinder")
    scene = scene_for(spec)
    state = state_of(object_mesh(spec).vertices)
    context = SensorContext(image_size_px=128, robot=ROBOT, link_names=LINKS)
    images = {}
    for resolution in (CAMERA_OBJECT_RESOLUTION_M, None):
        (camera,) = build_sensors([SegmentationSpec(object_resolution_m=resolution)], context)
        camera.bind(scene)
        images[resolution] = camera.observe(state)[0] == 2
        # What it draws: the scene's surface at its resolution.
        assert camera.layers(state)[1][2] is scene.surface_at(resolution).faces
    (camera,) = build_sensors([SegmentationSpec()], context)
    camera.bind(scene_for(with_resolution("cylinder", None)))
    prism = camera.observe(state)[0] == 2
    fine = images[None]
    assert fine.sum() > 100
    differ = np.count_nonzero(images[CAMERA_OBJECT_RESOLUTION_M] != fine)
    assert differ <= 0.01 * fine.sum()
    assert np.count_nonzero(prism != fine) > differ


@pytest.mark.parametrize("value", [0.0, 1e-4, 0.2, -0.001, math.nan, "5mm", True])
def test_a_bad_camera_resolution_is_refused_naming_the_field(value) -> None:
    with pytest.raises(ValueError, match="object_resolution_m"):
        SegmentationSpec(object_resolution_m=value)


def test_markers_track_material_points_of_the_fine_surface() -> None:
    """Pressed, then slid 0.6 mm along the pad's x: every tracked point in contact is a point of
    the fine surface, displaced by exactly the slide."""
    spec = tc.get_object("cylinder")
    scene = scene_for(spec)
    sensor = build_sensors([GelMarkersSpec()], SensorContext(image_size_px=64, robot=ROBOT))[0]
    sensor.bind(scene)
    sensor.reset()
    tracker = shared_tracker(scene, sensor.spec.tracking)
    np.testing.assert_array_equal(tracker.faces, scene.object_faces)
    nodes = pressed_into_pad(object_mesh(spec).vertices, spec, 0.8e-3, 0.0)
    first = state_of(nodes)
    sensor.observe(first)
    before = tracker.update(first).pads[0].point_ids.copy()
    slid = state_of(nodes + [0.0006, 0.0, 0.0])
    sensor.observe(slid)
    contact = tracker.update(slid).pads[0]
    stayed = np.isin(contact.point_ids, before)  # the others came into contact just now
    assert stayed.sum() > 100
    np.testing.assert_allclose(contact.displacement_m[stayed] - [0.0006, 0, 0], 0.0, atol=1e-12)
    np.testing.assert_array_equal(contact.displacement_m[~stayed], 0.0)
    # In contact only where the round surface is within the gel: |x| <= sqrt(2 r (d + gel)).
    radius = spec.size_m[0] / 2
    reach = math.sqrt(2 * radius * (0.8e-3 + GelMarkersSpec().gel_depth_m))
    assert np.abs(contact.position_m[:, 0] - 0.0006).max() <= reach + 1e-4


# ---------------------------------------------------------------------- setting and cache


@pytest.mark.parametrize("value", [0.0, 1e-4, 0.2, -0.001, math.nan, math.inf, "2mm", True])
def test_a_bad_resolution_is_refused_naming_the_field_and_range(value) -> None:
    low, high = SENSING_RESOLUTION_RANGE_M
    with pytest.raises(ValueError, match="sensing_resolution_m") as err:
        with_resolution("cylinder", value)
    if isinstance(value, float) and math.isfinite(value):
        assert f"[{low}, {high}]" in str(err.value)


def test_a_resolution_giving_too_many_triangles_is_refused_with_the_least_one() -> None:
    huge = replace(
        tc.get_object("box"),
        name="huge_box",
        size_m=(2.0, 2.0, 2.0),
        mesh_resolution_m=1.0,
        sensing_resolution_m=0.0005,
    )
    with pytest.raises(ValueError, match=r"huge_box.*more than .*use at least"):
        sensing_surface(huge)


def test_one_shared_read_only_surface_per_geometry() -> None:
    spec = tc.get_object("cylinder")
    surface = sensing_surface(spec)
    # Mass, material and name do not change the geometry: the same surface.
    other = replace(spec, name="heavy", mass_kg=3.0, material=replace(SOFT_SHELL, friction=0.2))
    assert sensing_surface(other) is surface
    coarser = sensing_surface(replace(spec, sensing_resolution_m=0.004))
    assert coarser is not surface and len(coarser.faces) < len(surface.faces)
    # The tetrahedral mesh does not depend on the setting.
    assert object_mesh(replace(spec, sensing_resolution_m=0.004)) is object_mesh(spec)
    for array in (surface.nodes, surface.weights, surface.faces, surface.rest_vertices_m):
        with pytest.raises(ValueError):
            array[0] = 0


# ------------------------------------------------------------------------------ mesh files


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "mesh_cache"))
    clear_mesh_cache()
    yield
    clear_mesh_cache()


def test_a_mesh_file_gives_its_own_surface_subdivided(tmp_path, fresh_cache) -> None:
    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=0.025).export(path)
    spec = tc.ObjectSpec(
        name="ball",
        shape="mesh",
        size_m=(0.05, 0.05, 0.05),
        mass_kg=0.2,
        material=SOFT_SHELL,
        mesh_file=str(path),
        rest_pose="as_given",
        node_budget=60,
        sensing_resolution_m=0.003,
    )
    mesh, surface = object_mesh(spec), sensing_surface(spec)
    fine = as_trimesh(surface)
    source = object_surface(spec)
    assert fine.is_watertight and fine.is_winding_consistent and fine.volume > 0
    assert len(fine.faces) > 2 * len(source.faces)
    assert edge_lengths(surface.rest_vertices_m, surface.faces).max() <= 0.003
    assert np.abs(surface.vertices(mesh.vertices) - surface.rest_vertices_m).max() <= 1e-9
    # The file's own shape (split edges add points on its triangles), stretched onto the
    # mesh's bounding box, where the engines collide: the mesher's boundary is offset by up
    # to a millimetre, so the stretch is small, and the extremes (where pads touch) coincide.
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    np.testing.assert_allclose(surface.rest_vertices_m.min(axis=0), lo, atol=1e-12)
    np.testing.assert_allclose(surface.rest_vertices_m.max(axis=0), hi, atol=1e-12)
    scale = (hi - lo) / source.extents
    assert np.abs(scale - 1.0).max() < 0.05
    back = source.bounds[0] + (surface.rest_vertices_m - lo) / scale
    distance = trimesh.proximity.closest_point(source, back)[1]
    assert distance.max() < 1e-9
    assert surface.max_extrapolation < 0.5


# ----------------------------------------------------------------------------- real engine


def test_the_env_observes_the_fine_surface_and_physics_does_not_see_it() -> None:
    """Two SAPIEN envs on one seed, one rendering the tetrahedral surface: the same physics and
    proprio, different pictures (a round cylinder, and its touch)."""
    envs = [TactileGraspEnv(backend="sapien", object="cylinder", image_size=64, seed=0)]
    envs.append(TactileGraspEnv(backend="sapien", object="cylinder", image_size=64, seed=0))
    assert envs[1].fixed_object is not None
    envs[1].fixed_object = replace(envs[1].fixed_object, sensing_resolution_m=None)
    try:
        runs = []
        for env in envs:
            obs = [env.reset(seed=1)[0]]
            for _ in range(8):
                obs.append(env.step(np.array([1.0], np.float32))[0])
            runs.append(obs)
        fine_scene, coarse_scene = (env.sensors.scene for env in envs)
        assert fine_scene is not None and coarse_scene is not None
        surface = sensing_surface(envs[0]._object)
        assert surface.resolution_m == SENSING_RESOLUTION_M
        assert fine_scene.object_faces is surface.faces
        assert coarse_scene.object_faces is object_mesh(envs[1]._object).surface_faces
        fine, coarse = runs
        for a, b in zip(fine, coarse, strict=True):
            np.testing.assert_array_equal(a["proprio"], b["proprio"])
        assert any(
            not np.array_equal(a["segmentation"], b["segmentation"])
            for a, b in zip(fine, coarse, strict=True)
        )
        touched = [i for i, a in enumerate(fine) if a["tactile"].max() > 0.3]
        assert touched, "the fingers never touched"
        assert not np.array_equal(fine[touched[-1]]["tactile"], coarse[touched[-1]]["tactile"])
    finally:
        for env in envs:
            env.close()


def _ortho_depth_unculled(view, vertices, faces):
    """The pad depth with no culling before the scan: the depth range test, then every face."""
    zbuf = np.full(view.rows * view.cols, np.inf)
    fz = vertices[:, 2][faces]
    keep = tc.sensing.render.raster.cull_depth_range(fz, view.z_near_m, view.z_far_m)
    col, row = view.to_pixels(vertices[:, :2])
    flat, z, _ = tc.sensing.render.raster.scan_triangles(
        col[faces[keep]], row[faces[keep]], fz[keep], view.rows, view.cols
    )
    ok = z >= view.z_near_m
    np.minimum.at(zbuf, flat[ok], z[ok])
    return zbuf.reshape(view.rows, view.cols)


def test_culling_outside_the_pad_keeps_a_soup_of_edge_straddling_triangles_bit_for_bit() -> None:
    from tactile_core.sensing.render.raster import OrthoView, ortho_depth

    view = OrthoView(rows=16, cols=8, width_m=0.02, length_m=0.04, z_near_m=-0.001, z_far_m=0.003)
    rng = np.random.default_rng(3)
    # Vertices spread well past the pad and the depth range, and some exactly on pixel-centre
    # boundaries of the image's first and last rows and columns.
    vertices = rng.uniform([-0.02, -0.04, -0.004], [0.02, 0.04, 0.006], (3000, 3))
    dx, dy = view.pixel_size_m
    vertices[:200, 0] = rng.choice([-0.01 + 0.5 * dx, 0.01 - 0.5 * dx], 200)
    vertices[200:400, 1] = rng.choice([-0.02 + 0.5 * dy, 0.02 - 0.5 * dy], 200)
    faces = rng.integers(0, len(vertices), (6000, 3))
    small = rng.integers(0, 400, (2000, 3))  # triangles of the boundary vertices
    faces = np.vstack([faces, small])
    expected = _ortho_depth_unculled(view, vertices, faces)
    got = ortho_depth(view, vertices, faces)
    assert np.isfinite(expected).sum() > 20  # the soup does cover pixels
    np.testing.assert_array_equal(got, expected)


def test_depth_of_several_frames_in_one_pass_is_each_frames_depth_bit_for_bit() -> None:
    from tactile_core.base.geometry import invert
    from tactile_core.sensing.render.raster import OrthoView, ortho_depth, ortho_depth_frames

    view = OrthoView(rows=16, cols=8, width_m=0.02, length_m=0.04, z_near_m=-0.001, z_far_m=0.003)
    rng = np.random.default_rng(5)
    vertices = rng.uniform(-0.03, 0.03, (3000, 3))
    faces = rng.integers(0, len(vertices), (8000, 3))
    frames = []
    for _ in range(3):
        pose = np.eye(4)
        pose[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        pose[:3, 3] = rng.uniform(-0.01, 0.01, 3)
        frames.append(invert(pose))
    # Vertices exactly at the depth range's ends in the first frame: the pre-cull's margin
    # must keep their faces (the exact cull decides).
    inv0 = np.linalg.inv(frames[0])
    for z, rows in ((view.z_near_m, slice(0, 100)), (view.z_far_m, slice(100, 200))):
        local = rng.uniform([-0.01, -0.02, 0.0], [0.01, 0.02, 0.0], (100, 3))
        local[:, 2] = z
        vertices[rows] = local @ inv0[:3, :3].T + inv0[:3, 3]
    faces = np.vstack([faces, rng.integers(0, 200, (1000, 3))])
    got = ortho_depth_frames(view, vertices, faces, frames)
    assert len(got) == 3
    for image, m in zip(got, frames, strict=True):
        local = vertices @ m[:3, :3].T + m[:3, 3]
        expected = ortho_depth(view, local, faces)
        assert np.isfinite(expected).sum() > 20
        np.testing.assert_array_equal(image, expected)
    # Faces edited in place between two calls are read again (only read-only faces that own
    # their data are kept between calls); read-only ones give the same images twice.
    faces[:3000] = rng.integers(0, 200, (3000, 3))  # faces culled before now in the range
    edited = ortho_depth_frames(view, vertices, faces, frames[:1])[0]
    local = vertices @ frames[0][:3, :3].T + frames[0][:3, 3]
    np.testing.assert_array_equal(edited, ortho_depth(view, local, faces))
    frozen = faces.copy()
    frozen.setflags(write=False)
    for _ in range(2):
        again = ortho_depth_frames(view, vertices, frozen, frames[:1])[0]
        np.testing.assert_array_equal(again, edited)
    assert ortho_depth_frames(view, vertices, faces, []) == []
    empty = ortho_depth_frames(view, vertices, faces[:0], frames[:1])[0]
    assert empty.shape == (16, 8) and np.isinf(empty).all()


@pytest.mark.parametrize("name", ["cylinder", "box"])
def test_depth_of_a_surface_from_its_nodes_is_that_of_its_vertices_bit_for_bit(name: str) -> None:
    # The pads' path: the pre-cull from the nodes' z, then only the vertices near the pad.
    from tactile_core.sensing.render.raster import (
        OrthoView,
        ortho_depth_frames,
        ortho_depth_frames_embedded,
    )

    spec = tc.get_object(name)
    surface = sensing_surface(spec)
    rng = np.random.default_rng(7)
    nodes = object_mesh(spec).vertices + rng.normal(
        scale=2e-4, size=object_mesh(spec).vertices.shape
    )
    vertices = surface.vertices(nodes)
    view = OrthoView(rows=64, cols=32, width_m=0.02, length_m=0.04, z_near_m=-0.01, z_far_m=0.003)
    frames = []
    # A pad pressed onto the surface, its depth range's middle, near end and far end exactly
    # at a vertex of the surface.
    for z in (-0.003, view.z_near_m, view.z_far_m):
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        rot *= np.sign(np.linalg.det(rot))
        point = vertices[rng.integers(len(vertices))]
        to_pad = np.eye(4)  # the vertex lands at (1, -2, z) mm in the pad's frame
        to_pad[:3, :3] = rot
        to_pad[:3, 3] = np.array([0.001, -0.002, z]) - rot @ point
        frames.append(to_pad)
    want = ortho_depth_frames(view, vertices, surface.faces, frames)
    got = ortho_depth_frames_embedded(view, surface.matrix, nodes, surface.faces, frames)
    assert np.isfinite(want[0]).sum() > 50  # the pressed pad does see the surface
    for g, w in zip(got, want, strict=True):
        assert g.tobytes() == w.tobytes()
    # Too few nodes for the surface's map is refused (never read past the array's end).
    with pytest.raises(ValueError, match=r"nodes has shape \(\d+, 3\); this surface needs"):
        ortho_depth_frames_embedded(view, surface.matrix, nodes[:-1], surface.faces, frames)


@pytest.mark.parametrize("backend", ["sapien", "pybullet"])
def test_pad_images_of_scripted_episodes_are_those_of_the_unculled_renderer(
    backend: str, monkeypatch
) -> None:
    # Every pad depth the default sensors render in a scripted episode (64 px), checked against
    # the rendering of every face: the tactile image must not move by even one uint8 step.
    pytest.importorskip(backend if backend != "sapien" else "sapien")
    raster = tc.sensing.render.raster
    rendered = raster.ortho_depth_frames_embedded
    touched = []

    def checked(view, matrix, nodes, faces, to_view):
        images = rendered(view, matrix, nodes, faces, to_view)
        vertices = np.asarray(matrix @ nodes[: matrix.shape[1]])  # every vertex, by scipy
        assert len(images) == len(to_view) == 2  # both pads, in one pass
        for got, m in zip(images, to_view, strict=True):
            local = vertices @ m[:3, :3].T + m[:3, 3]
            np.testing.assert_array_equal(got, _ortho_depth_unculled(view, local, faces))
            touched.append(int(np.isfinite(got).sum()))
        return images

    monkeypatch.setattr(raster, "ortho_depth_frames_embedded", checked)
    env = TactileGraspEnv(backend=backend, image_size=64, seed=0)
    try:
        obs, _ = env.reset(seed=1)
        policy = tc.ScriptedGraspPolicy.for_env(env)
        for _ in range(40 if backend == "sapien" else 30):
            obs, _, terminated, truncated, _ = env.step(policy(obs))
            if terminated or truncated:
                break
    finally:
        env.close()
    assert max(touched) > 50  # the pads did touch the object (not a test of empty images)
