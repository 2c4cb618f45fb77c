"""RGB and depth cameras (and mounting every camera on a link): analytic depths, colours and
light, agreement with the segmentation camera, link mounting, bad input, and the env."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import tactile_core as tc
from tactile_core.base.geometry import pose_from_rpy
from tactile_core.physics.backend import BackendState
from tactile_core.scene.urdf import robot_link_names
from tactile_core.sensing.render.raster import perspective_labels, perspective_surface
from tactile_core.sensors import (
    OBJECT_LABEL,
    ROBOT_LABEL,
    SENSORS,
    DepthCameraSpec,
    RGBCameraSensor,
    RGBCameraSpec,
    SceneGeometry,
    SegmentationCamera,
    SegmentationSpec,
    SensorContext,
    build_sensors,
    sensor_names,
)
from tactile_core.sensors.camera_rgbd import FLOOR_LABEL, WRIST_CAMERA
from tactile_core.specs import CameraSpec

FAR = 3.0
LINKS = ("palm", "finger")
GRIPPER = tc.get_robot("floating_2f85")
RED = (0.9, 0.1, 0.1, 1.0)
# Straight down from 30 cm, image top towards +y; f = 32 / tan(30 deg) px at 64 px.
DOWN = CameraSpec(position_m=(0.0, 0.0, 0.3), target_m=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0),
                  fov_y_deg=60.0, image_size_px=64)  # fmt: skip
AWAY = np.array([50.0, 0.0, 0.0])  # beyond every far plane: out of every view


def mesh_arrays(mesh: trimesh.Trimesh, offset=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(mesh.vertices) + offset, np.asarray(mesh.faces, dtype=np.int64)


def box(extents, centre) -> tuple[np.ndarray, np.ndarray]:
    return mesh_arrays(trimesh.creation.box(extents), centre)


def scene_of(
    object_faces: np.ndarray,
    robot: list[tuple[int, np.ndarray, np.ndarray]] | None = None,
    colour=RED,
) -> SceneGeometry:
    """A hand-made scene: robot pieces (link row, link-frame vertices, faces) and an object."""
    robot = robot if robot is not None else [(0, *box((0.01, 0.01, 0.01), (0.0, 0.0, 0.0)))]
    vertices, faces, links, offset = [], [], [], 0
    for row, v, f in robot:
        vertices.append(v)
        faces.append(f + offset)
        links.append(np.full(len(v), row))
        offset += len(v)
    return SceneGeometry(
        object=replace(tc.get_object("box"), color_rgba=colour),
        object_faces=object_faces,
        robot_vertices_local=np.vstack(vertices),
        robot_faces=np.vstack(faces),
        robot_vertex_links=np.concatenate(links),
        link_names=LINKS,
        robot=GRIPPER,
    )


def state_of(object_vertices: np.ndarray, link_poses=None) -> BackendState:
    poses = np.stack([pose_from_rpy(AWAY, (0, 0, 0))] * 2) if link_poses is None else link_poses
    return BackendState(
        time_s=0.0,
        tcp_pose=poses[0],
        finger_positions_m=np.zeros(2),
        finger_velocities_mps=np.zeros(2),
        pad_gap_m=0.085,
        pad_forces_n=np.zeros(2),
        pad_poses=np.stack([np.eye(4)] * 2),
        link_poses=np.asarray(poses, dtype=np.float64),
        object_vertices=np.asarray(object_vertices, dtype=np.float64),
        object_com=np.asarray(object_vertices).mean(axis=0),
    )


def make(spec, scene: SceneGeometry, size: int = 64, renderer: str = "numpy"):
    sensor = build_sensors([spec], SensorContext(image_size_px=size, renderer=renderer))[0]
    sensor.bind(scene)
    return sensor


def colour_mask(rgb_chw: np.ndarray, colour, cos_min: float = 0.999) -> np.ndarray:
    """Pixels whose colour points the way of ``colour`` (any brightness): that hue."""
    pixels = rgb_chw.reshape(3, -1).T.astype(np.float64)
    ref = np.asarray(colour[:3]) / np.linalg.norm(colour[:3])
    norm = np.linalg.norm(pixels, axis=1)
    cos = pixels @ ref / np.where(norm > 0, norm, 1.0)
    return (cos > cos_min).reshape(rgb_chw.shape[1:])


# ------------------------------------------------------------------------------ raster


def test_surface_faces_give_the_segmentation_labels_bit_for_bit():
    """perspective_surface shares perspective_labels' sampling, clipping and depth test."""
    cam = SegmentationCamera(CameraSpec(image_size_px=96), "numpy")
    pieces = [box((0.1, 0.05, 0.3), (0.02, 0.0, 0.15)), box((0.06, 0.2, 0.05), (0.05, -0.05, 0.2))]
    # Coplanar with the second box's +x face (a depth tie), and one crossing the near plane.
    tie = (np.array([[0.08, -0.15, 0.175], [0.08, 0.05, 0.175], [0.08, -0.05, 0.3]]), [[0, 1, 2]])
    near = (np.array([[0.26, -0.26, 0.2], [0.2, -0.3, 0.2], [0.0, 0.0, 0.5]]), [[0, 1, 2]])
    pieces += [(v, np.asarray(f)) for v, f in (tie, near)]
    offsets = np.cumsum([0] + [len(v) for v, _ in pieces])
    vertices = np.vstack([v for v, _ in pieces])
    faces = np.vstack([f + o for (_, f), o in zip(pieces, offsets, strict=False)])
    labels = np.repeat([1, 2, 3, 4], [len(f) for _, f in pieces])
    expected = perspective_labels(cam.view, vertices, faces, labels)
    depth, face = perspective_surface(cam.view, vertices, faces)
    got = np.where(face >= 0, labels[np.maximum(face, 0)], 0)
    assert set(np.unique(expected)) == {0, 1, 2, 3, 4}
    np.testing.assert_array_equal(got, expected)
    assert np.isinf(depth[face < 0]).all()
    assert (depth[face >= 0] >= cam.spec.near_m).all() and (depth[face >= 0] <= FAR).all()


# ------------------------------------------------------------------------------- depth


def test_floor_seen_straight_down_is_at_the_camera_height():
    scene = scene_of(np.array([[0, 1, 2]]))
    sensor = make(DepthCameraSpec(camera=DOWN), scene)
    image = sensor.observe(state_of([AWAY, AWAY + [0, 1, 0], AWAY + [1, 0, 0]]))
    assert image.shape == (1, 64, 64) and image.dtype == np.float32
    assert sensor.observation_space.contains(image)
    np.testing.assert_allclose(image, 0.3, rtol=1e-6)


def test_oblique_floor_depth_is_z_along_the_axis_and_equals_a_rasterised_quad():
    spec = CameraSpec(position_m=(0.1, -0.3, 0.3), target_m=(0.0, 0.0, 0.0), image_size_px=64)
    sensor = make(DepthCameraSpec(camera=spec), scene_of(np.array([[0, 1, 2]])))
    away = state_of([AWAY, AWAY + [0, 1, 0], AWAY + [1, 0, 0]])
    image = sensor.observe(away)[0].astype(np.float64)
    # Analytic: the ray through each pixel centre, in the world, meets z = 0 at depth t.
    cam = sensor.camera
    rows, cols = np.mgrid[0:64, 0:64] + 0.5
    rays = np.stack([cols, rows, np.ones_like(cols)], -1) @ np.linalg.inv(cam.intrinsics).T
    world = rays @ cam.view_matrix[:3, :3]  # camera-to-world rotation applied to each ray
    t = -spec.position_m[2] / world[..., 2]
    assert (t > 0).all() and t.max() < FAR  # the floor fills the image
    np.testing.assert_allclose(image, t, rtol=1e-6)
    # The same floor as a 10 m quad object, rasterised, without the analytic floor.
    quad = np.array([[-5.0, -5.0, 0.0], [5.0, -5.0, 0.0], [5.0, 5.0, 0.0], [-5.0, 5.0, 0.0]])
    flat = make(
        DepthCameraSpec(camera=spec, include_floor=False),
        scene_of(np.array([[0, 1, 2], [0, 2, 3]])),
    )
    np.testing.assert_allclose(flat.observe(state_of(quad))[0], image, rtol=1e-6)


def test_box_top_depth_and_footprint_match_the_pinhole_model():
    v, f = box((0.04, 0.04, 0.02), (0.0, 0.0, 0.01))  # top at z = 0.02
    sensor = make(DepthCameraSpec(camera=DOWN), scene_of(f))
    image = sensor.observe(state_of(v))[0]
    top = np.isclose(image, 0.28, rtol=1e-6)
    floor = np.isclose(image, 0.3, rtol=1e-6)
    assert (top | floor).all()  # the sides hide behind the top, seen from straight above
    side_px = 0.04 * (32 / math.tan(math.radians(30))) / 0.28
    assert abs(top.sum() - side_px**2) <= 4 * side_px + 4  # area within one pixel of edge
    rows, cols = np.nonzero(top)
    assert rows.mean() == pytest.approx(31.5) and cols.mean() == pytest.approx(31.5)


def test_no_surface_reads_far_and_near_surfaces_are_clipped():
    spec = replace(DOWN, near_m=0.05, far_m=0.5)
    v, f = box((0.02, 0.02, 0.05), (0.0, 0.0, 0.245))  # 0.03 to 0.08 m below the camera
    scene = scene_of(f)
    no_floor = make(DepthCameraSpec(camera=spec, include_floor=False), scene)
    empty = no_floor.observe(state_of(v + AWAY))
    assert (empty == np.float32(0.5)).all() and no_floor.observation_space.contains(empty)
    clipped = no_floor.observe(state_of(v))[0]
    # The near plane cuts the box open: the camera sees its inside, down to the bottom.
    inner = clipped[clipped < 0.5]
    assert len(inner) > 20 and inner.min() >= np.float32(0.05) and inner.max() <= 0.08 + 1e-6
    assert clipped[32, 32] == pytest.approx(0.08, rel=1e-6)
    with_floor = make(DepthCameraSpec(camera=spec), scene).observe(state_of(v))[0]
    np.testing.assert_allclose(with_floor[clipped == 0.5], 0.3, rtol=1e-6)
    np.testing.assert_array_equal(with_floor[clipped < 0.5], inner)


# --------------------------------------------------------------------------------- RGB


def sphere(radius: float = 0.04, centre=(0.0, 0.0, 0.05)) -> tuple[np.ndarray, np.ndarray]:
    return mesh_arrays(trimesh.creation.icosphere(subdivisions=3, radius=radius), centre)


def test_rgb_object_has_its_hue_and_is_brighter_on_the_lit_side():
    v, f = sphere()
    spec = RGBCameraSpec(camera=DOWN, light_direction=(-1.0, 0.0, -0.5))  # light from +x
    sensor = make(spec, scene_of(f))
    image = sensor.observe(state_of(v))
    assert image.shape == (3, 64, 64) and image.dtype == np.uint8
    assert sensor.observation_space.contains(image)
    obj = sensor.surface(state_of(v)).labels == OBJECT_LABEL
    assert obj.sum() > 200
    np.testing.assert_array_equal(colour_mask(image, RED, 0.998), obj)
    brightness = image.astype(float).sum(axis=0)
    # Which image side +x is on, from the camera's own projection.
    (u_plus, _), (u_minus, _) = sensor.camera.project([[0.03, 0, 0.05], [-0.03, 0, 0.05]])
    cols = np.arange(64)[None, :].repeat(64, 0)
    centre = sensor.camera.project([[0.0, 0.0, 0.05]])[0, 0]
    lit_side = (cols + 0.5 - centre) * np.sign(u_plus - u_minus) > 4
    dark_side = (cols + 0.5 - centre) * np.sign(u_plus - u_minus) < -4
    assert brightness[obj & lit_side].mean() > 1.5 * brightness[obj & dark_side].mean()
    # Back-face culling (the default) is exact for this closed outward mesh...
    uncull = replace(spec, cull_back_faces=False)
    np.testing.assert_array_equal(make(uncull, scene_of(f)).observe(state_of(v)), image)
    # ...and without it either winding of the surface is lit as seen.
    inverted = make(uncull, scene_of(f[:, ::-1].copy())).observe(state_of(v))
    np.testing.assert_array_equal(inverted, image)
    # With it, an inside-out mesh shows its far side from within: culling does act.
    assert not np.array_equal(make(spec, scene_of(f[:, ::-1].copy())).observe(state_of(v)), image)
    # The darkest object pixel is the ambient share of the albedo.
    ambient = np.rint(np.asarray(RED[:3]) * spec.ambient_intensity * 255)
    np.testing.assert_array_equal(image[:, obj & dark_side].min(axis=1), ambient)


def test_rgb_floor_robot_background_colours_and_lambert_values():
    spec = RGBCameraSpec(
        camera=replace(DOWN, far_m=0.5),
        robot_rgb=(0.0, 1.0, 0.0),
        floor_rgb=(0.5, 0.5, 1.0),
        background_rgb=(1.0, 1.0, 0.0),
        light_direction=(0.0, 0.0, -1.0),  # straight down: a level face gets it all
        ambient_intensity=0.2,
        diffuse_intensity=0.6,
    )
    robot = [(0, *box((0.02, 0.02, 0.02), (0.0, 0.0, 0.1)))]  # palm row at the origin
    sensor = make(spec, scene_of(np.array([[0, 1, 2]]), robot))
    state = state_of([AWAY] * 3, np.stack([np.eye(4), np.eye(4)]))
    image = sensor.observe(state)
    labels = sensor.surface(state).labels
    assert set(np.unique(labels)) == {ROBOT_LABEL, FLOOR_LABEL}
    assert (image[:, labels == ROBOT_LABEL].T == [0, 204, 0]).all()
    assert (image[:, labels == FLOOR_LABEL].T == [102, 102, 204]).all()
    # Beyond the far plane nothing is drawn: the unshaded background.
    far = make(replace(spec, camera=replace(DOWN, far_m=0.25)), sensor.scene).observe(state)
    assert (far.reshape(3, -1).T == [255, 255, 0]).all(axis=1).sum() == 64 * 64 - (
        labels == ROBOT_LABEL
    ).sum()


def test_rgb_and_depth_regions_agree_with_the_segmentation_camera():
    """Same camera, same scene: the object and robot pixels are those of the label image."""
    v, f = sphere(0.03, (0.02, 0.01, 0.03))
    cube = box((0.05, 0.05, 0.05), (0.0, 0.0, 0.0))
    robot = [(0, *box((0.13, 0.03, 0.03), (0.0, 0.0, 0.06))), (1, *cube)]
    poses = np.stack(
        [
            pose_from_rpy((0.0, 0.0, 0.13), (0, 0, 0.3)),
            pose_from_rpy((-0.06, 0.0, 0.04), (0.1, 0, 0)),
        ]
    )
    scene = scene_of(f, robot)
    state = state_of(v, poses)
    camera = CameraSpec()  # the default scene framing
    seg = make(SegmentationSpec(camera=camera), scene, 96).observe(state)[0]
    rgb_sensor = make(RGBCameraSpec(camera=camera), scene, 96)
    rgb, surface = rgb_sensor.render(state)
    assert {ROBOT_LABEL, OBJECT_LABEL} <= set(np.unique(seg))
    # The floor only fills what the label image leaves as background here (all is above it).
    np.testing.assert_array_equal(np.where(surface.labels == FLOOR_LABEL, 0, surface.labels), seg)
    np.testing.assert_array_equal(colour_mask(rgb.transpose(2, 0, 1), RED), seg == OBJECT_LABEL)
    depth = make(DepthCameraSpec(camera=camera), scene, 96).observe(state)[0]
    np.testing.assert_allclose(depth, np.minimum(surface.depth_m, FAR), rtol=1e-6)


# ------------------------------------------------------------------------- link mounting


MOUNTED = CameraSpec(position_m=(0.0, 0.0, 0.0), target_m=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0),
                     fov_y_deg=2 * math.degrees(math.atan(0.5)), image_size_px=64)  # fmt: skip
# f = 64 px: a plane 0.2 m away moves 8 px when the camera moves 0.025 m.


@pytest.mark.parametrize(
    "spec",
    [
        SegmentationSpec(attach_to="link:palm", camera=MOUNTED),
        RGBCameraSpec(attach_to="link:palm", camera=MOUNTED),
        DepthCameraSpec(attach_to="link:palm", camera=MOUNTED),
    ],
    ids=["segmentation", "rgb", "depth"],
)
def test_a_link_camera_sees_a_static_scene_shift_when_the_link_moves(spec):
    # A flat square on the floor, 0.2 m below the camera; the robot is behind the camera.
    half = 0.03
    square = np.array(
        [[-half, -half, 0.001], [half, -half, 0.001], [half, half, 0.001], [-half, half, 0.001]]
    )
    robot = [(0, *box((0.02, 0.02, 0.02), (0.0, 0.0, 0.05)))]
    sensor = make(spec, scene_of(np.array([[0, 1, 2], [0, 2, 3]]), robot))
    images = []
    for dx in (0.0, 0.025):
        palm = pose_from_rpy((dx, 0.0, 0.201), (0, 0, 0))
        images.append(sensor.observe(state_of(square, np.stack([palm, palm])))[0])
    before, after = images
    assert not np.array_equal(before, after)
    # The camera moved +x (image right: x right, y up): the scene moves 8 px left.
    np.testing.assert_array_equal(after[:, :-8], before[:, 8:])


def test_the_gripper_looks_the_same_to_a_camera_that_moves_with_it():
    fingers = [(1, *box((0.01, 0.02, 0.06), (x, 0.0, -0.05))) for x in (-0.03, 0.03)]
    scene = scene_of(np.array([[0, 1, 2]]), [(0, *box((0.1, 0.03, 0.02), (0, 0, 0.0))), *fingers])
    camera = CameraSpec(position_m=(0.0, -0.08, 0.05), target_m=(0.0, 0.0, -0.05), image_size_px=64)
    specs = [
        SegmentationSpec(attach_to="link:palm", camera=camera),
        RGBCameraSpec(attach_to="link:palm", camera=camera, include_floor=False),
        DepthCameraSpec(attach_to="link:palm", camera=camera, include_floor=False),
    ]
    sensors = [make(s, scene) for s in specs]
    finger_offset = pose_from_rpy((0.01, 0.0, 0.0), (0, 0, 0))  # jaw travel, fixed here

    def look(position, rpy):
        palm = pose_from_rpy(position, rpy)
        state = state_of([AWAY] * 3, np.stack([palm, palm @ finger_offset]))
        return [s.observe(state) for s in sensors]

    home = look((0.0, 0.0, 0.5), (0, 0, 0))
    assert (home[0] == ROBOT_LABEL).sum() > 200
    moved = look((0.3, -0.2, 0.8), (0, 0, 0))
    for a, b in zip(home, moved, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9)
    # Turned: the same labels and depths, but the light stays in the world, so the shading changes.
    turned = look((0.1, 0.2, 0.4), (0.4, -0.3, 1.2))
    np.testing.assert_array_equal(turned[0], home[0])
    np.testing.assert_allclose(turned[2], home[2], rtol=1e-6)
    assert not np.array_equal(turned[1], home[1])
    background = np.rint(np.asarray(RGBCameraSpec().background_rgb) * 255)
    assert (turned[1][:, home[0][0] == 0].T == background).all()


def test_a_link_camera_sees_the_floor_of_the_world():
    spec = DepthCameraSpec(attach_to="link:palm", camera=MOUNTED)
    sensor = make(spec, scene_of(np.array([[0, 1, 2]])))
    palm = pose_from_rpy((0.4, -0.2, 0.25), (0, 0, 0.7))  # yaw keeps the view straight down
    image = sensor.observe(state_of([AWAY] * 3, np.stack([palm, palm])))
    np.testing.assert_allclose(image, 0.25, rtol=1e-6)
    tilted = pose_from_rpy((0.0, 0.0, 0.25), (0.3, 0.0, 0.0))  # tilted by 0.3 rad about x
    image = sensor.observe(state_of([AWAY] * 3, np.stack([tilted, tilted])))[0]
    assert image[32, :].mean() == pytest.approx(0.25 / math.cos(0.3), rel=0.01)
    assert image[0].mean() != pytest.approx(image[-1].mean(), rel=0.05)  # one side nearer


# ----------------------------------------------------------------------------- defaults


def test_registered_names_and_default_specs():
    assert {"scene_rgb", "scene_depth", "wrist_rgb", "wrist_depth"} <= set(sensor_names())
    for name, spec_type, attach in [
        ("scene_rgb", RGBCameraSpec, "world"),
        ("scene_depth", DepthCameraSpec, "world"),
        ("wrist_rgb", RGBCameraSpec, "link:palm"),
        ("wrist_depth", DepthCameraSpec, "link:palm"),
    ]:
        spec = SENSORS.get(name).default_spec
        assert type(spec) is spec_type and spec.key == name and spec.attach_to == attach
        assert spec.include_floor
        assert spec.camera == (WRIST_CAMERA if attach != "world" else SegmentationSpec().camera)
    context = SensorContext(
        image_size_px=32, robot=GRIPPER, link_names=robot_link_names(GRIPPER), renderer="auto"
    )
    spaces = {
        s.key: s.observation_space for s in build_sensors(["wrist_rgb", "scene_depth"], context)
    }
    assert spaces["wrist_rgb"] == gym.spaces.Box(0, 255, (3, 32, 32), np.uint8)
    assert spaces["scene_depth"] == gym.spaces.Box(0.01, FAR, (1, 32, 32), np.float32)


def test_every_renderer_name_gives_the_numpy_images():
    v, f = sphere()
    scene, state = scene_of(f), state_of(v)
    images = [
        make(RGBCameraSpec(camera=DOWN), scene, renderer=r).observe(state)
        for r in ("numpy", "pyrender", "auto")
    ]
    np.testing.assert_array_equal(images[0], images[1])
    np.testing.assert_array_equal(images[0], images[2])


# ---------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("make_spec", "pattern"),
    [
        (
            lambda: RGBCameraSpec(robot_rgb=(1.2, 0.0, 0.0)),
            r"RGBCameraSpec.robot_rgb\[0\] must be in \[0.0, 1.0\]",
        ),
        (lambda: RGBCameraSpec(floor_rgb=(0.5, -0.1, 0.5)), r"floor_rgb\[1\] must be in"),
        (lambda: RGBCameraSpec(floor_rgb=(0.5, 0.5)), "floor_rgb must have 3 elements"),
        (lambda: RGBCameraSpec(background_rgb="white"), "background_rgb must be 3 numbers"),
        (lambda: RGBCameraSpec(background_rgb=(0.1, None, 0.2)), "background_rgb"),
        (
            lambda: RGBCameraSpec(robot_rgb=(0.1, float("nan"), 0.2)),
            r"robot_rgb\[1\] must be a finite",
        ),
        (lambda: RGBCameraSpec(light_direction=(0, 0, 0)), "light_direction must not be the zero"),
        (lambda: RGBCameraSpec(light_direction=1.0), "light_direction must be 3 numbers"),
        (
            lambda: RGBCameraSpec(ambient_intensity=1.5),
            r"ambient_intensity must be in \[0.0, 1.0\]",
        ),
        (lambda: RGBCameraSpec(diffuse_intensity="high"), "diffuse_intensity must be a number"),
        (
            lambda: DepthCameraSpec(include_floor="yes"),
            "DepthCameraSpec.include_floor must be True or False",
        ),
        (lambda: DepthCameraSpec(camera="front"), "DepthCameraSpec.camera must be a CameraSpec"),
        (
            lambda: DepthCameraSpec(image_size_px=8),
            r"image_size_px must be an integer in \[16, 1024\]",
        ),
        (
            lambda: RGBCameraSpec(key="wrist rgb"),
            "RGBCameraSpec.key must be a non-empty identifier",
        ),
        (lambda: RGBCameraSpec(attach_to="link:"), "RGBCameraSpec.attach_to must be one of"),
    ],
)
def test_bad_specs_are_refused_naming_the_field(make_spec, pattern):
    with pytest.raises(ValueError, match=pattern):
        make_spec()


def test_bad_attachments_links_types_and_renderers_are_refused():
    context = SensorContext(robot=GRIPPER, link_names=robot_link_names(GRIPPER))
    with pytest.raises(
        ValueError, match="names link 'wrist', which robot 'floating_2f85' does not"
    ):
        build_sensors([RGBCameraSpec(attach_to="link:wrist")], context)
    with pytest.raises(ValueError, match="attach_to='pads' is not accepted by DepthCameraSensor"):
        build_sensors([DepthCameraSpec(attach_to="pads")], context)
    # Without the URDF's links up front, binding a scene that lacks the link fails the same way.
    sensor = build_sensors([DepthCameraSpec(attach_to="link:wrist")], SensorContext())[0]
    with pytest.raises(ValueError, match="link 'wrist' is not a link of robot 'floating_2f85'"):
        sensor.bind(scene_of(np.array([[0, 1, 2]])))
    with pytest.raises(
        ValueError, match="RGBCameraSensor needs a RGBCameraSpec, got DepthCameraSpec"
    ):
        RGBCameraSensor(DepthCameraSpec(), context)
    with pytest.raises(ValueError, match="unknown renderer 'vulkan'; valid names: auto, numpy"):
        build_sensors(["scene_depth"], SensorContext(renderer="vulkan"))
    with pytest.raises(RuntimeError, match="bind"):
        build_sensors(["scene_rgb"], context)[0].observe(state_of([AWAY] * 3))


# ---------------------------------------------------------------------------------- env


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_the_wrist_camera_sees_the_object_during_the_grasp(backend):
    env = gym.make(
        "TactileGrasp-v0",
        backend=backend,
        sensors=("wrist_rgb", "scene_depth", "gel_depth", "proprio"),
        image_size=64,
        object="cylinder",
    )
    obs, info = env.reset(seed=0)
    colour = tc.get_object(info["object"]).color_rgba
    seen = []
    for _ in range(6):
        assert env.observation_space.contains(obs)
        mask = colour_mask(obs["wrist_rgb"], colour)
        seen.append(mask.mean())
        assert mask[16:48, 24:40].mean() > 0.5  # the middle of the image shows the object
        depth = obs["scene_depth"][0]
        assert depth.min() < 0.5 and depth.max() == pytest.approx(FAR)  # scene; sky
        obs, _, terminated, truncated, _ = env.step(np.array([1.0], np.float32))
        if terminated or truncated:
            break
    env.close()
    assert len(seen) >= 3 and min(seen) > 0.1


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_back_face_culling_is_exact_over_an_episode(backend: str) -> None:
    """Culled and unculled surfaces agree on every pixel of a scripted grasp."""
    from tactile_core.sensing.render.raster import perspective_surface

    env = gym.make(
        tc.ENV_ID,
        backend=backend,
        image_size=64,
        seed=0,
        sensors=("wrist_depth", "scene_depth", "gel_depth", "proprio"),
    )
    policy = tc.ScriptedGraspPolicy()
    obs, _ = env.reset(seed=0)
    cameras = [s for s in env.unwrapped.sensors.sensors if s.key.endswith("_depth")]
    for _ in range(25):
        obs, *_ = env.step(policy(obs))
        state = env.unwrapped._last_state
        for camera in cameras:
            v, f, _ = camera.scene_triangles(state)
            culled = perspective_surface(camera.camera.view, v, f, cull_back_faces=True)
            full = perspective_surface(camera.camera.view, v, f)
            np.testing.assert_array_equal(culled[1], full[1])
    env.close()
