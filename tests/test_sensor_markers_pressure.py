"""``gel_markers`` and ``pad_pressure``: contact tracking, displacement field, pressure totals.

Engine-free tests drive the sensors with hand-made states (a plate pressed on a pad and slid by
known offsets); engine tests check the pressure total against the engine's pad force over
scripted grasps, and the marker field against the object's measured slip, on both engines.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import trimesh
from pad_scenes import pad_state

import tactile_core as tc
from tactile_core import GripperCommand, SceneSpec, make_backend
from tactile_core.base.geometry import invert, pose_from_rpy
from tactile_core.envs.observation import scene_geometry
from tactile_core.meshing import object_mesh
from tactile_core.physics.backend import BackendState
from tactile_core.scene.urdf import robot_visuals
from tactile_core.sensors import (
    GelMarkersSensor,
    GelMarkersSpec,
    PadPressureSensor,
    PadPressureSpec,
    SceneGeometry,
    SensorContext,
)
from tactile_core.sensors.tracking import shared_tracker

CONTEXT = SensorContext(image_size_px=64)
GEL = 0.003
PAD_W, PAD_L = 0.02, 0.04
BACKENDS = ("pybullet", "sapien")
ROBOT = tc.get_robot("floating_2f85")


# ------------------------------------------------------------------------ hand-made scenes


def plate(size_xy: tuple[float, float], gap_m: float, centre_xy=(0.0, 0.0)) -> trimesh.Trimesh:
    """A 1 cm thick plate whose underside is ``gap_m`` above the left pad (world = pad frame)."""
    mesh = trimesh.creation.box((*size_xy, 0.01))
    mesh.apply_translation((*centre_xy, gap_m + 0.005))
    return mesh


def scene_of(mesh: trimesh.Trimesh) -> SceneGeometry:
    return SceneGeometry(
        object=tc.get_object("box"),
        object_faces=np.asarray(mesh.faces, dtype=np.int64),
        robot_vertices_local=np.zeros((3, 3)),
        robot_faces=np.array([[0, 1, 2]]),
        robot_vertex_links=np.zeros(3, dtype=np.int64),
        link_names=("palm",),
    )


def state_of(vertices, forces=(5.0, 0.0), offset=(0.0, 0.0, 0.0)) -> BackendState:
    """Left pad frame = world; the right pad 1 m away (it never touches)."""
    right = np.eye(4)
    right[:3, 3] = (0.0, 0.0, 1.0)
    moved = np.asarray(vertices, dtype=np.float64) + offset
    return pad_state(moved, right=right, pad_forces_n=forces)


def bound(sensor_cls, spec, mesh):
    sensor = sensor_cls(spec, CONTEXT)
    sensor.bind(scene_of(mesh))
    sensor.reset()
    return sensor


def in_space(sensor, value) -> bool:
    space = sensor.observation_space
    return value.shape == space.shape and value.dtype == space.dtype and space.contains(value)


# The geometric tests: the normal component is the plate's reach into the gel (no force given).
PROXIMITY = GelMarkersSpec(gel_model="proximity")


def test_the_default_markers_sink_by_the_indentation_that_carries_the_force() -> None:
    """Indentation gel (default): a plate over the whole pad pushes every marker in by the same
    F / (k A_pad), in proportion to the force; no force, no normal displacement however close
    the plate."""
    mesh = plate((0.06, 0.08), gap_m=0.001)
    sensor = bound(GelMarkersSensor, GelMarkersSpec(), mesh)
    assert not sensor.observe(state_of(mesh.vertices, forces=(0.0, 0.0)))[..., 2].any()
    k = sensor.spec.gel_modulus_pa / GEL
    for force in (1.0, 4.0):
        field = sensor.observe(state_of(mesh.vertices, forces=(force, 0.0)))
        np.testing.assert_allclose(field[0, ..., 2], -force / (k * PAD_W * PAD_L), rtol=1e-6)
        assert not field[1].any()


def test_a_plate_sliding_across_the_pad_gives_its_offset_and_its_penetration() -> None:
    mesh = plate((0.06, 0.08), gap_m=0.001)  # covers the whole pad, 1 mm into the 3 mm gel
    sensor = bound(GelMarkersSensor, PROXIMITY, mesh)
    rest = sensor.observe(state_of(mesh.vertices))
    assert in_space(sensor, rest)
    assert rest.shape == (2, 16, 8, 3)
    np.testing.assert_allclose(rest[0, ..., :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(rest[0, ..., 2], -(GEL - 0.001), atol=1e-6)
    assert not rest[1].any()  # the right pad touches nothing

    shift = np.array([0.0015, -0.001, 0.0])
    field = sensor.observe(state_of(mesh.vertices, offset=shift))
    assert in_space(sensor, field)
    # New material enters over the -x and +y edges with no displacement; markers farther than
    # the slide plus the kernel radius from those edges see only points tracked from the start.
    radius = sensor.spec.interpolation_radius_m
    x, y = sensor.markers_xy[..., 0], sensor.markers_xy[..., 1]
    inner = (x > -PAD_W / 2 + shift[0] + radius) & (y < PAD_L / 2 + shift[1] - radius)
    assert inner.sum() >= 40
    assert np.abs(field[0][inner][:, :2] - shift[:2]).max() < 1e-7
    # Everywhere the field lies between no slip and the whole slide.
    assert (field[0, ..., 0] >= -1e-9).all() and (field[0, ..., 0] <= shift[0] + 1e-9).all()
    np.testing.assert_allclose(field[0, ..., 2], -(GEL - 0.001), atol=1e-6)


def test_a_small_plate_moves_the_markers_under_it_and_no_others() -> None:
    mesh = plate((0.008, 0.008), gap_m=0.0005)
    sensor = bound(GelMarkersSensor, PROXIMITY, mesh)
    sensor.observe(state_of(mesh.vertices))
    shift = np.array([-0.001, 0.0035, 0.0])
    field = sensor.observe(state_of(mesh.vertices, offset=shift))
    reach = 0.004 + sensor.spec.interpolation_radius_m + 1e-9  # half the plate + the kernel
    dist = np.abs(sensor.markers_xy - shift[:2]).max(axis=-1)  # Chebyshev, to the plate now
    under = dist < 0.004  # inside the moved plate: every point there was tracked all along
    far = dist > reach
    # Markers the plate has left behind relax: the field follows where the points are now.
    behind = far & (np.abs(sensor.markers_xy).max(axis=-1) < reach)
    assert under.sum() >= 4 and far.sum() >= 50 and behind.sum() >= 2
    assert np.abs(field[0][under][:, :2] - shift[:2]).max() < 1e-7
    assert not field[0][far].any()
    # Normal: minus the mean penetration over each marker's cell (cells the plate half covers
    # read part of it).
    assert (field[0][under][:, 2] < 0).all()
    assert field[0, ..., 2].min() == pytest.approx(-(GEL - 0.0005), abs=1e-6)


def test_reset_and_loss_of_contact_forget_the_displacement() -> None:
    mesh = plate((0.06, 0.08), gap_m=0.001)
    sensor = bound(GelMarkersSensor, PROXIMITY, mesh)
    sensor.observe(state_of(mesh.vertices))
    moved = state_of(mesh.vertices, offset=(0.001, 0.0, 0.0))
    assert np.abs(sensor.observe(moved)[0, ..., 0]).max() > 9e-4
    sensor.reset()
    again = sensor.observe(state_of(mesh.vertices, offset=(0.001, 0.0, 0.0)))
    assert not again[..., :2].any()  # the contact starts anew where it is now
    np.testing.assert_allclose(again[0, ..., 2], -(GEL - 0.001), atol=1e-6)
    # Lift the plate off the gel, then put it back 1 mm further: no memory of the old contact.
    sensor.observe(state_of(mesh.vertices, offset=(0.001, 0.0, 0.01)))
    back = sensor.observe(state_of(mesh.vertices, offset=(0.002, 0.0, 0.0)))
    assert not back[..., :2].any()


def test_no_contact_reads_zero_and_undisplaced_dots() -> None:
    away = plate((0.06, 0.08), gap_m=0.02)  # beyond the gel
    state = state_of(away.vertices, forces=(0.0, 0.0))
    markers = bound(GelMarkersSensor, GelMarkersSpec(), away)
    assert not markers.observe(state).any()
    pressure = bound(PadPressureSensor, PadPressureSpec(), away)
    assert not pressure.observe(state).any()
    image_sensor = bound(GelMarkersSensor, GelMarkersSpec(key="dots", output="image"), away)
    image = image_sensor.observe(state)
    assert in_space(image_sensor, image) and image.shape == (1, 64, 64)
    assert np.array_equal(image[0, :, :32], image[0, :, 32:])  # both pads show the rest grid
    assert 0.02 < (image > 0).mean() < 0.3


def test_the_image_dot_follows_the_displaced_marker() -> None:
    mesh = plate((0.008, 0.008), gap_m=0.001)
    spec = GelMarkersSpec(output="image", marker_rows=1, marker_cols=1, image_size_px=128)
    sensor = bound(GelMarkersSensor, spec, mesh)
    rows, cols = 128, 64

    def dot_centre_px(image):
        left = image[0, :, :cols].astype(np.float64)
        r, c = np.mgrid[0:rows, 0:cols]
        return (left * c).sum() / left.sum(), (left * r).sum() / left.sum()

    c0, r0 = dot_centre_px(sensor.observe(state_of(mesh.vertices)))
    assert c0 == pytest.approx(cols / 2 - 0.5, abs=0.05) and r0 == pytest.approx(rows / 2 - 0.5)
    shift = (0.002, 0.003, 0.0)  # +x is towards higher columns, +y towards row 0
    c1, r1 = dot_centre_px(sensor.observe(state_of(mesh.vertices, offset=shift)))
    assert c1 - c0 == pytest.approx(0.002 / (PAD_W / cols), abs=0.1)
    assert r1 - r0 == pytest.approx(-0.003 / (PAD_L / rows), abs=0.1)


def test_pressure_sums_to_the_force_and_follows_the_penetration() -> None:
    mesh = plate((0.06, 0.08), gap_m=0.0005)
    tilt = trimesh.transformations.rotation_matrix(np.radians(4.0), (0, 1, 0))  # deeper at +x
    mesh.apply_transform(tilt)
    sensor = bound(PadPressureSensor, PadPressureSpec(), mesh)
    reading = sensor.observe(state_of(mesh.vertices, forces=(7.5, 0.0)))
    assert in_space(sensor, reading) and reading.shape == (2, 16, 8, 3)
    area = sensor.spec.taxel_area_m2
    assert area == pytest.approx(PAD_W * PAD_L / 128)
    total = reading[0, ..., 0].astype(np.float64).sum() * area
    assert total == pytest.approx(7.5, rel=1e-5)
    assert (np.diff(reading[0, ..., 0].mean(axis=0)) >= 0).all()  # grows towards +x
    assert reading[0, :, -1, 0].mean() > 1.4 * reading[0, :, 0, 0].mean()
    assert not reading[1].any()
    # No force from the engine: no pressure, whatever the penetration.
    assert not sensor.observe(state_of(mesh.vertices, forces=(0.0, 0.0)))[..., 0].any()


def test_force_without_visible_contact_is_spread_evenly() -> None:
    away = plate((0.06, 0.08), gap_m=0.02)
    sensor = bound(PadPressureSensor, PadPressureSpec(), away)
    reading = sensor.observe(state_of(away.vertices, forces=(3.0, 2.0)))
    area = sensor.spec.taxel_area_m2
    for pad, force in enumerate((3.0, 2.0)):
        np.testing.assert_allclose(reading[pad, ..., 0], force / (128 * area), rtol=1e-6)
        assert reading[pad, ..., 0].astype(np.float64).sum() * area == pytest.approx(force)
    assert not reading[..., 1:].any()


def test_shear_is_the_gel_stiffness_times_the_slide() -> None:
    mesh = plate((0.06, 0.08), gap_m=0.001)
    spec = PadPressureSpec(gel_shear_modulus_pa=2.0e4)
    sensor = bound(PadPressureSensor, spec, mesh)
    sensor.observe(state_of(mesh.vertices))
    shift = np.array([-0.0005, 0.001, 0.0])  # new material enters over the +x and -y edges
    reading = sensor.observe(state_of(mesh.vertices, offset=shift))
    x, y = sensor.taxels_xy[..., 0], sensor.taxels_xy[..., 1]
    radius = spec.interpolation_radius_m
    inner = (x < PAD_W / 2 + shift[0] - radius) & (y > -PAD_L / 2 + shift[1] + radius)
    assert inner.sum() >= 40
    stiffness = 2.0e4 / GEL
    expected = stiffness * shift[:2]
    assert np.abs(reading[0][inner][:, 1:] - expected).max() < 1e-5 * np.abs(expected).max()
    # Far beyond the gel thickness the shear strain saturates at 1: the stress at G.
    far = sensor.observe(state_of(mesh.vertices, offset=(0.0, 0.015, 0.0)))
    assert far[0, ..., 2].max() == pytest.approx(2.0e4)
    assert in_space(sensor, far)


def test_readings_stay_in_their_spaces_at_the_extremes() -> None:
    mesh = plate((0.06, 0.08), gap_m=-0.005)  # pushed 5 mm into the pad
    markers = bound(GelMarkersSensor, GelMarkersSpec(attach_to="left_pad"), mesh)
    pressure = bound(PadPressureSensor, PadPressureSpec(attach_to="left_pad"), mesh)
    state = state_of(mesh.vertices, forces=(1e4, 0.0))
    first_m, first_p = markers.observe(state), pressure.observe(state)
    assert first_m.shape == (1, 16, 8, 3) and first_p.shape == (1, 16, 8, 3)
    np.testing.assert_allclose(first_m[0, ..., 2], -GEL)  # full gel depth at most
    slid = state_of(mesh.vertices, forces=(1e4, 0.0), offset=(0.012, 0.0, 0.0))
    m, p = markers.observe(slid), pressure.observe(slid)
    for sensor, value in ((markers, first_m), (markers, m), (pressure, first_p), (pressure, p)):
        assert in_space(sensor, value)
    assert m[..., 0].max() == pytest.approx(markers.spec.max_displacement_m)
    # The force is clipped to max_force_n before it is spread, so the total is that bound.
    assert p[0, ..., 0].astype(np.float64).sum() * pressure.spec.taxel_area_m2 == pytest.approx(
        pressure.spec.max_force_n, rel=1e-5
    )
    nan = state_of(np.full_like(mesh.vertices, np.nan), forces=(np.nan, 0.0))
    assert not markers.observe(nan).any() and not pressure.observe(nan).any()


def test_two_sensors_share_one_tracker_and_compute_once_per_state() -> None:
    mesh = plate((0.06, 0.08), gap_m=0.001)
    scene = scene_of(mesh)
    markers = GelMarkersSensor(GelMarkersSpec(), CONTEXT)
    pressure = PadPressureSensor(PadPressureSpec(), CONTEXT)
    for sensor in (markers, pressure):
        sensor.bind(scene)
        sensor.reset()
    assert markers.tracker is pressure.tracker
    assert markers.tracker is shared_tracker(scene, markers.spec.tracking)
    state = state_of(mesh.vertices)
    frame = markers.tracker.update(state)
    assert markers.tracker.update(state) is frame  # cached for the same state object
    assert len(frame.pads[0].point_ids) > 300 and not len(frame.pads[1].point_ids)
    other = GelMarkersSensor(GelMarkersSpec(gel_depth_m=0.004), CONTEXT)
    other.bind(scene)
    assert other.tracker is not markers.tracker  # another contact band, another tracker


@pytest.mark.parametrize(
    ("spec_type", "field", "value"),
    [
        (GelMarkersSpec, "marker_rows", 0),
        (GelMarkersSpec, "marker_cols", 129),
        (GelMarkersSpec, "marker_rows", 2.5),
        (GelMarkersSpec, "output", "video"),
        (GelMarkersSpec, "max_displacement_m", 0.0),
        (GelMarkersSpec, "samples_per_cell", 9),
        (GelMarkersSpec, "dot_radius_m", -1e-3),
        (GelMarkersSpec, "tracking_spacing_m", 1e-5),
        (GelMarkersSpec, "interpolation_radius_m", float("nan")),
        (GelMarkersSpec, "gel_depth_m", 0.0),
        (PadPressureSpec, "taxel_rows", 0),
        (PadPressureSpec, "taxel_cols", 200),
        (PadPressureSpec, "samples_per_taxel", 0),
        (PadPressureSpec, "gel_shear_modulus_pa", -5.0),
        (PadPressureSpec, "max_force_n", 0.0),
        (PadPressureSpec, "tracking_spacing_m", 0.5),
        (PadPressureSpec, "interpolation_radius_m", 0.0),
    ],
)
def test_bad_spec_values_are_refused_naming_the_field(spec_type, field, value) -> None:
    with pytest.raises(ValueError, match=field):
        spec_type(**{field: value})


def test_specs_refuse_a_world_attachment_and_default_keys_are_the_names() -> None:
    with pytest.raises(ValueError, match="attach_to"):
        GelMarkersSpec(attach_to="world")
    with pytest.raises(ValueError, match="attach_to"):
        PadPressureSpec(attach_to="link:palm")
    assert tc.sensors.resolve_spec("gel_markers") == GelMarkersSpec(key="gel_markers")
    assert tc.sensors.resolve_spec("pad_pressure") == PadPressureSpec(key="pad_pressure")


# --------------------------------------------------------------------------------- engines


def pressure_episode(backend: str, steps: int) -> tuple[float, int]:
    """Worst relative error of each pad's pressure total against the engine's pad force over
    scripted grasps of every catalogue object (steps with force above 1 N), and how many
    such pad-steps there were."""
    env = gym.make(
        tc.ENV_ID,
        backend=backend,
        sensors=("pad_pressure", "gel_depth", "proprio", "pad_force"),
        image_size=64,
        seed=0,
    )
    space = env.observation_space["pad_pressure"]
    area = PadPressureSpec(
        pad_size_m=tc.get_robot("floating_2f85").gripper.pad_size_m
    ).taxel_area_m2
    worst, checked = 0.0, 0
    try:
        for name in (*tc.TRAIN_OBJECTS, *tc.UNSEEN_OBJECTS):  # the catalogue's six
            policy = tc.ScriptedGraspPolicy()
            policy.reset()
            obs, _ = env.reset(options={"object": name})
            for step in range(steps):
                obs, _, terminated, truncated, info = env.step(policy(obs))
                reading = obs["pad_pressure"]
                assert space.contains(reading), f"{backend} {name} step {step}"
                totals = reading[..., 0].astype(np.float64).sum(axis=(1, 2)) * area
                forces = obs["pad_force"].astype(np.float64)  # the state the sensors saw
                assert info["peak_pad_force_n"] >= forces.max() - 1e-3
                for pad in range(2):
                    if forces[pad] > 1.0:
                        error = abs(totals[pad] - forces[pad]) / forces[pad]
                        assert error < 0.05, f"{backend} {name} step {step} pad {pad}: {error}"
                        worst, checked = max(worst, error), checked + 1
                if terminated or truncated:
                    break
    finally:
        env.close()
    return worst, checked


@pytest.mark.parametrize("backend", BACKENDS)
def test_pressure_total_matches_the_pad_force_over_grasp_and_lift(backend: str) -> None:
    # The grasp phase (20 steps) and the first 6 lift steps of each of the six objects.
    worst, checked = pressure_episode(backend, steps=26)
    assert checked >= 6 * 2 * 5, "the scripted grasps should load the pads for many steps"
    assert worst < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
def test_pressure_total_matches_the_pad_force_over_whole_episodes(backend: str) -> None:
    worst, checked = pressure_episode(backend, steps=10_000)
    assert checked >= 6 * 2 * 30
    assert worst < 0.05


def in_pad_frame(state: BackendState, pad: int) -> np.ndarray:
    inv = invert(state.pad_poses[pad])
    return state.object_vertices @ inv[:3, :3].T + inv[:3, 3]


@pytest.mark.parametrize("motion", ["lift", "slide"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_markers_and_shear_point_the_way_the_object_slips(backend: str, motion: str) -> None:
    """A light grip (1 N) on a cylinder on the floor; the TCP then rises 6 mm (the object stays
    on the floor: it slips down the pads, -y) or moves 9 mm along world +y (floor friction holds
    it back: it slips along -x of the left pad and +x of the right pad)."""
    obj = tc.get_object("cylinder")
    z = obj.size_m[2] / 2
    engine = make_backend(backend)
    try:
        engine.load(SceneSpec(robot=ROBOT, object=obj, gripper_start_pose=(0, 0, z, 0, 0, 0)))
        scene = scene_geometry(
            robot_visuals(ROBOT), object_mesh(obj), obj, engine.link_names(), ROBOT
        )
        context = SensorContext(image_size_px=64, robot=ROBOT)
        markers = GelMarkersSensor(GelMarkersSpec(), context)
        pressure = PadPressureSensor(PadPressureSpec(), context)
        for sensor in (markers, pressure):
            sensor.bind(scene)
            sensor.reset()

        def step(tcp, speed: float) -> BackendState:
            engine.step(GripperCommand(pose_from_rpy(tcp, (0, 0, 0)), speed))
            state = engine.state()
            markers.observe(state)
            pressure.observe(state)
            return state

        state = engine.state()
        for _ in range(60):
            if state.pad_forces_n.mean() >= 1.0:
                break
            state = step((0, 0, z), 0.4 * ROBOT.gripper.max_closing_speed_mps)
        for _ in range(2):
            state = step((0, 0, z), 0.0)
        assert state.pad_forces_n.min() > 0.5
        start = [in_pad_frame(state, pad) for pad in range(2)]
        touching = [
            (s[:, 2] < GEL) & (np.abs(s[:, 0]) < PAD_W / 2) & (np.abs(s[:, 1]) < PAD_L / 2)
            for s in start
        ]
        assert all(t.any() for t in touching)
        for k in range(1, 7):
            tcp = (0, 0, z + 0.001 * k) if motion == "lift" else (0, 0.0015 * k, z)
            state = step(tcp, 0.0)
        field = markers.last_field
        reading = pressure.observe(state)  # cached: the same state
        assert field is not None
        for pad in range(2):
            moved = (in_pad_frame(state, pad) - start[pad])[touching[pad]].mean(axis=0)[:2]
            assert np.linalg.norm(moved) > 1e-3, f"pad {pad}: the object did not slip"
            expected = {"lift": (0, -1), "slide": ((-1, 0), (1, 0))[pad]}[motion]
            assert moved @ np.array(expected, dtype=float) > 0.7 * np.linalg.norm(moved)
            for name, vector in (
                ("markers", field[pad, ..., :2].mean(axis=(0, 1))),
                ("shear", reading[pad, ..., 1:].mean(axis=(0, 1))),
            ):
                vector = vector.astype(np.float64)
                cosine = moved @ vector / (np.linalg.norm(moved) * np.linalg.norm(vector))
                assert cosine > 0.7, f"{name} on pad {pad}: cosine {cosine:.3f}"
            mean = np.linalg.norm(field[pad, ..., :2].mean(axis=(0, 1)))
            assert mean > 0.25 * np.linalg.norm(moved), f"pad {pad}: marker field too weak"
    finally:
        engine.close()


def test_both_outputs_in_one_env_share_the_work() -> None:
    specs = (GelMarkersSpec(), GelMarkersSpec(key="marker_image", output="image"), "gel_depth")
    env = gym.make(tc.ENV_ID, backend="sapien", sensors=specs, image_size=64, seed=0)
    try:
        obs, _ = env.reset(options={"object": "cylinder"})
        sensors = {s.key: s for s in env.unwrapped.sensors.sensors}
        assert sensors["gel_markers"].tracker is sensors["marker_image"].tracker
        for _ in range(20):
            obs, *_ = env.step(np.array([0.4], dtype=np.float32))
        assert env.observation_space.contains(obs)
        assert obs["gel_markers"][..., 2].min() < -5e-4  # the grasp presses the gel
        field = sensors["marker_image"].last_field
        np.testing.assert_array_equal(field, obs["gel_markers"])
        # The image of the rest grid (no contact) differs from that of the pressed gel.
        rest = sensors["marker_image"].marker_image(np.zeros_like(field))
        assert not np.array_equal(rest, obs["marker_image"])
    finally:
        env.close()


def test_spec_replace_keeps_validation() -> None:
    with pytest.raises(ValueError, match="taxel_rows"):
        replace(PadPressureSpec(), taxel_rows=-1)


def test_the_default_pressure_loads_only_where_the_gel_is_indented() -> None:
    """A 10 mm sphere 2 mm off the pad, pressed with 0.1 N: the indentation gel (default) puts
    the force on the patch the sphere indents, ``p = k u`` (0.3 mm deep, 2.4 mm in radius);
    the proximity gel spreads it over every taxel the sphere comes within 3 mm of (4.5 mm)."""
    ball = trimesh.creation.icosphere(subdivisions=5, radius=0.01)
    ball.apply_translation((0.0, 0.0, 0.01 + 0.002))  # lowest point 2 mm off the pad
    loaded = {}
    for model in ("indentation", "proximity"):
        spec = PadPressureSpec(attach_to="left_pad", gel_model=model, taxel_rows=32, taxel_cols=16)
        sensor = bound(PadPressureSensor, spec, ball)
        reading = sensor.observe(state_of(ball.vertices, forces=(0.1, 0.0)))[0, ..., 0]
        area = sensor.spec.taxel_area_m2
        assert reading.astype(np.float64).sum() * area == pytest.approx(0.1, 1e-5)
        loaded[model] = int(np.count_nonzero(reading))
    assert 0 < loaded["indentation"] < loaded["proximity"] / 2
