"""The optical ``gel_rgb`` sensor, engine-free: hand-built scenes pressed into the pads.

Every scene is an object mesh given straight in the left pad's frame (its pose is the identity),
so a point (x, y) of the pad lies over the pixel (row, col) = ((L/2 - y)/dy - 0.5,
(x + W/2)/dx - 0.5) of a 128 x 64 pad image. The shading tests use ``gel_model="proximity"``
(the heightmap is the scene's geometry, with no force to give); the default indentation gel is
tested at the end, with pad forces.
"""

from __future__ import annotations

import itertools
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from pad_scenes import FAR, pad_scene, pad_state

from tactile_core.sensors import (
    GelRGBSensor,
    GelRGBSpec,
    SensorContext,
    build_sensors,
    resolve_spec,
    sensor_names,
)
from tactile_core.sensors.gel_rgb import (
    DEFAULT_LIGHTS,
    GelCalibration,
    GelLight,
    fit_calibration,
    load_calibration,
)

GEL = 0.003
ROWS, COLS = 128, 64
DX = DY = 0.02 / COLS  # 0.3125 mm square pixels on the default 20 x 40 mm pad
CONTEXT = SensorContext(image_size_px=ROWS)


def observe(mesh: trimesh.Trimesh, spec: GelRGBSpec | None = None, **poses) -> np.ndarray:
    sensor = GelRGBSensor(spec or GelRGBSpec(gel_model="proximity", attach_to="left_pad"), CONTEXT)
    sensor.bind(pad_scene(mesh))
    image = sensor.observe(pad_state(mesh, **poses))
    assert sensor.observation_space.contains(image)
    return image


def sphere(x: float, y: float, depth: float, radius: float = 0.01, subdivisions: int = 5):
    """A sphere whose lowest point is ``depth`` into the gel, over the pad point (x, y)."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    m.apply_translation([x, y, radius + GEL - depth])
    return m


def box(extents, centre) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents)
    m.apply_translation(centre)
    return m


def background(spec: GelRGBSpec, cols: int = COLS) -> np.ndarray:
    return np.broadcast_to(np.array(spec.background_rgb)[:, None, None], (3, ROWS, cols))


def change(image: np.ndarray, spec: GelRGBSpec) -> np.ndarray:
    """(rows, cols) summed |image - background| over the channels."""
    diff = image.astype(np.float64) - background(spec, image.shape[2])
    return np.abs(diff).sum(axis=0)


def pixel_of(x: float, y: float) -> tuple[float, float]:
    """Continuous (row, col) of the pad point (x, y)."""
    return (0.02 - y) / DY - 0.5, (x + 0.01) / DX - 0.5


def centroid(weights: np.ndarray) -> tuple[float, float]:
    rows, cols = np.indices(weights.shape)
    total = weights.sum()
    return (weights * rows).sum() / total, (weights * cols).sum() / total


LEFT = GelRGBSpec(gel_model="proximity", attach_to="left_pad")


# ------------------------------------------------------------------------------ interface


def test_registered_with_its_space() -> None:
    assert "gel_rgb" in sensor_names()
    assert isinstance(resolve_spec("gel_rgb"), GelRGBSpec)
    (both,) = build_sensors(("gel_rgb",), CONTEXT)
    assert both.key == "gel_rgb"
    assert both.observation_space.shape == (3, ROWS, ROWS)
    assert both.observation_space.dtype == np.uint8
    one = GelRGBSensor(
        GelRGBSpec(gel_model="proximity", attach_to="right_pad", image_size_px=32), CONTEXT
    )
    assert one.observation_space.shape == (3, 32, 16)
    with pytest.raises(ValueError, match="attach_to"):
        GelRGBSpec(gel_model="proximity", attach_to="world")


def test_pads_side_by_side_left_pad_in_the_left_half() -> None:
    press = sphere(0.0, 0.0, 0.001)
    spec = GelRGBSpec(gel_model="proximity")
    left_only = observe(press, spec)
    right_only = observe(press, spec, left=FAR, right=np.eye(4))
    assert left_only.shape == right_only.shape == (3, ROWS, ROWS)
    bg = background(spec)
    assert np.array_equal(left_only[:, :, COLS:], bg) and not np.array_equal(
        left_only[:, :, :COLS], bg
    )
    assert np.array_equal(right_only[:, :, :COLS], bg)
    # Each half is exactly what the one-pad sensor of that pad gives.
    assert np.array_equal(left_only[:, :, :COLS], observe(press, LEFT))
    single_right = observe(
        press, GelRGBSpec(gel_model="proximity", attach_to="right_pad"), left=FAR, right=np.eye(4)
    )
    assert np.array_equal(right_only[:, :, COLS:], single_right)


# ------------------------------------------------------------------- acceptance: geometry


@pytest.mark.parametrize("depth", [0.0005, 0.0015, 0.0029, 0.004])
def test_flat_face_pressed_evenly_is_uniform(depth: float) -> None:
    # A face larger than the pad, parallel to it, ``depth`` into the gel everywhere (the last
    # one reaches past the rigid surface, where the gel_depth image saturates at 1).
    face = box((0.05, 0.06, 0.02), (0.0, 0.0, 0.01 + GEL - depth))
    image = observe(face).astype(np.float64)
    assert image.reshape(3, -1).std(axis=1).max() < 1.0
    # Flat means no shading at all: the whole pad shows the background.
    assert np.array_equal(image, background(LEFT))


def test_small_flat_face_is_uniform_inside_and_shaded_at_its_edges() -> None:
    face = box((0.012, 0.02, 0.02), (0.0, 0.0, 0.01 + GEL - 0.001))  # 12 x 20 mm, 1 mm deep
    image = observe(face)
    # It covers rows 32..96 and columns 12.8..51.2; the blur reaches 4 sigma = 6.4 px.
    margin = math.ceil(4 * LEFT.gel_blur_sigma_m / DX) + 2
    inside = image[:, 32 + margin : 96 - margin, 13 + margin : 51 - margin]
    assert inside.shape == (3, 64 - 2 * margin, 38 - 2 * margin)
    assert np.array_equal(inside, background(LEFT)[:, : inside.shape[1], : inside.shape[2]])
    assert change(image, LEFT).max() > 20  # its edges are seen


@pytest.mark.parametrize(
    "x, y",
    [(0.0, 0.0), (0.003125, -0.005), (-0.0042, 0.0071)],
    ids=["centre", "off_centre_on_grid", "off_centre_off_grid"],
)
def test_sphere_pattern_is_centred_on_the_contact_point(x: float, y: float) -> None:
    image = observe(sphere(x, y, 0.001))
    row, col = centroid(change(image, LEFT))
    expected_row, expected_col = pixel_of(x, y)
    assert math.hypot(row - expected_row, col - expected_col) < 1.0, (row, col)


def test_centroid_moves_with_the_press() -> None:
    a = centroid(change(observe(sphere(0.0, 0.0, 0.001)), LEFT))
    b = centroid(change(observe(sphere(0.004, -0.006, 0.001)), LEFT))
    # 4 mm towards +x is 12.8 columns to the right; 6 mm towards -y is 19.2 rows down.
    assert b[1] - a[1] == pytest.approx(0.004 / DX, abs=1.0)
    assert b[0] - a[0] == pytest.approx(0.006 / DY, abs=1.0)


def crop_around_corner(image: np.ndarray, row: int, col: int, half: int) -> np.ndarray:
    """(C, 2 half, 2 half) crop centred on the pixel corner above-left of (row, col)."""
    return image[:, row - half : row + half, col - half : col + half].astype(np.float64)


@pytest.mark.parametrize("x, y", [(0.0, 0.0), (-0.001875, -0.005)])
def test_sphere_pattern_is_radially_symmetric_under_an_overhead_light(x: float, y: float) -> None:
    # With one light straight above, the shading depends on the slope's size only.
    spec = GelRGBSpec(
        gel_model="proximity", attach_to="left_pad", lights=(GelLight((0, 0, 1), (255, 255, 255)),)
    )
    image = observe(sphere(x, y, 0.0015), spec)
    row, col = (round(v + 0.5) for v in pixel_of(x, y))  # the contact lies on a pixel corner
    half = 25  # contact radius 16.9 px, plus the blur's reach
    patch = crop_around_corner(image, row, col, half)
    changed = change(image, spec)
    assert changed.max() > 30  # a clear ring, not a blank patch
    changed[row - half : row + half, col - half : col + half] = 0.0
    assert not changed.any()  # and nothing outside the crop
    for other in (
        np.rot90(patch, 1, axes=(1, 2)),
        np.rot90(patch, 2, axes=(1, 2)),
        np.rot90(patch, 3, axes=(1, 2)),
        patch[:, ::-1],
        patch[:, :, ::-1],
        patch.transpose(0, 2, 1),
    ):
        assert np.abs(patch - other).max() <= 1.0  # up to rounding


def test_default_lights_are_mirror_symmetric_about_the_contact() -> None:
    # Red from +y, green and blue from either side of -y: mirroring x swaps green and blue.
    diff = observe(sphere(0.0, 0.0, 0.0015)) - background(LEFT)
    mirrored = diff[[0, 2, 1], :, ::-1]
    assert np.abs(diff - mirrored).max() <= 3.0
    assert np.abs(diff[1] - diff[2]).max() > 30  # and green and blue differ


def test_lights_light_the_faces_turned_towards_them() -> None:
    press = sphere(0.0, 0.0, 0.0015)
    row, col = (round(v + 0.5) for v in pixel_of(0.0, 0.0))
    lit = GelRGBSpec(
        gel_model="proximity", attach_to="left_pad", lights=(GelLight((1, 0, 1), (255, 255, 255)),)
    )
    image = observe(press, lit).astype(np.float64)[0] - lit.background_rgb[0]
    # The membrane bulges towards the camera: its +x side faces a light at +x.
    assert (
        image[row, col + 5 : col + 12].mean() > 10 and image[row, col - 12 : col - 5].mean() < -10
    )
    lit = GelRGBSpec(
        gel_model="proximity", attach_to="left_pad", lights=(GelLight((0, 1, 1), (255, 255, 255)),)
    )
    image = observe(press, lit).astype(np.float64)[0] - lit.background_rgb[0]
    # +y is towards row 0.
    assert (
        image[row - 12 : row - 5, col].mean() > 10 and image[row + 5 : row + 12, col].mean() < -10
    )


# ---------------------------------------------------------------- acceptance: background


@pytest.mark.parametrize(
    "mesh",
    [
        box((0.05, 0.05, 0.01), (0, 0, GEL + 0.006)),  # beyond the gel
        box((0.05, 0.05, 0.01), (0, 0, -0.05)),  # behind the finger
        box((0.01, 0.01, 0.01), (0.03, 0, 0.0)),  # off the pad
        sphere(0.0, 0.0, -0.0002),  # 0.2 mm short of the gel
    ],
    ids=["above", "behind", "beside", "just_short"],
)
def test_no_contact_is_exactly_the_background(mesh: trimesh.Trimesh) -> None:
    assert np.array_equal(observe(mesh), background(LEFT))
    spec = GelRGBSpec(gel_model="proximity")
    assert np.array_equal(observe(mesh, spec), background(spec, ROWS))


def test_deeper_press_changes_a_larger_area() -> None:
    areas = [
        (change(observe(sphere(0, 0, d)), LEFT) > 3).sum() for d in (0.0003, 0.0008, 0.0015, 0.0025)
    ]
    assert areas[0] > 0
    assert all(a < b for a, b in itertools.pairwise(areas)), areas


@pytest.mark.parametrize("suffix", [".npy", ".png"])
def test_background_image_file(tmp_path: Path, suffix: str) -> None:
    rng = np.random.default_rng(3)
    bg = rng.integers(0, 256, (ROWS, COLS, 3), dtype=np.uint8)
    path = tmp_path / f"bg{suffix}"
    if suffix == ".npy":
        np.save(path, bg)
    else:
        import imageio.v3 as iio

        iio.imwrite(path, bg)
    spec = GelRGBSpec(gel_model="proximity", attach_to="left_pad", background_file=str(path))
    assert np.array_equal(
        observe(box((0.01, 0.01, 0.01), (0, 0, 0.02)), spec), bg.transpose(2, 0, 1)
    )
    pressed = observe(sphere(0, 0, 0.001), spec)
    assert not np.array_equal(pressed, bg.transpose(2, 0, 1))
    # Both pads use the same image.
    both = observe(
        box((0.01, 0.01, 0.01), (0, 0, 0.02)),
        GelRGBSpec(gel_model="proximity", background_file=str(path)),
    )
    assert np.array_equal(both, np.concatenate([bg, bg], axis=1).transpose(2, 0, 1))


def test_background_image_of_another_size_is_resampled(tmp_path: Path) -> None:
    ramp = np.zeros((40, 30, 3))
    ramp[..., 0] = np.linspace(0, 200, 30)[None, :]  # red grows towards +x
    ramp[..., 1:] = 77.0
    path = tmp_path / "small.npy"
    np.save(path, ramp)
    image = observe(
        box((0.01, 0.01, 0.01), (0, 0, 0.02)),
        GelRGBSpec(gel_model="proximity", attach_to="left_pad", background_file=str(path)),
    )
    assert image.shape == (3, ROWS, COLS)
    assert (image[1:] == 77).all()
    assert (np.diff(image[0].astype(int), axis=1) >= 0).all() and image[0, :, 0].max() < 5
    assert image[0, :, -1].min() > 195


# ------------------------------------------------------------------------ model parameters


def test_blur_hides_the_facets_of_a_coarse_mesh() -> None:
    coarse = sphere(0.0, 0.0, 0.0015, subdivisions=2)  # big flat facets
    sharp = observe(
        coarse, GelRGBSpec(gel_model="proximity", attach_to="left_pad", gel_blur_sigma_m=0.0)
    ).astype(float)
    soft = observe(coarse).astype(float)

    def jump(im: np.ndarray) -> float:
        """The largest step between neighbouring pixels."""
        return max(np.abs(np.diff(im, axis=1)).max(), np.abs(np.diff(im, axis=2)).max())

    assert jump(soft) < 0.5 * jump(sharp)  # measured: 25 vs 69 grey levels


def test_heightmap_scale_sets_the_contrast() -> None:
    press = sphere(0.0, 0.0, 0.001)
    full = change(observe(press), LEFT).sum()
    weak = change(
        observe(
            press, GelRGBSpec(gel_model="proximity", attach_to="left_pad", heightmap_scale_m=0.001)
        ),
        LEFT,
    ).sum()
    assert 0.1 * full < weak < 0.6 * full


def test_noise_is_seeded_and_bounded() -> None:
    press = sphere(0.0, 0.0, 0.001)
    spec = GelRGBSpec(gel_model="proximity", attach_to="left_pad", noise_std=4.0)

    def noisy(seed: int) -> np.ndarray:
        sensor = GelRGBSensor(spec, SensorContext(image_size_px=ROWS, seed=seed))
        sensor.bind(pad_scene(press))
        return sensor.observe(pad_state(press))

    a, b, c = noisy(1), noisy(1), noisy(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    clean = observe(press).astype(float)
    assert 2.0 < np.abs(a - clean).mean() < 5.0


def test_shade_checks_its_input() -> None:
    sensor = GelRGBSensor(LEFT, CONTEXT)
    with pytest.raises(ValueError, match=r"heightmaps_m must have shape \(1, 128, 64\)"):
        sensor.shade(np.zeros((2, 128, 64)))
    with pytest.raises(RuntimeError, match="bind"):
        sensor.observe(pad_state(sphere(0, 0, 0.001)))


def test_observe_is_fast_at_128_px() -> None:
    press = sphere(0.002, 0.003, 0.0015, subdivisions=3)
    sensor = GelRGBSensor(GelRGBSpec(gel_model="proximity"), CONTEXT)
    sensor.bind(pad_scene(press))
    s = pad_state(press, right=np.eye(4))
    h = sensor.heightmap_m(s)
    times = []
    for _ in range(15):
        start = time.perf_counter()
        sensor.shade(h)
        times.append(time.perf_counter() - start)
    # The shading of both 128 x 64 pads takes ~0.5 ms; a per-pixel Python loop takes seconds.
    assert np.median(times) < 0.02


# ------------------------------------------------------------------------------ calibration


def presses() -> list[trimesh.Trimesh]:
    return [
        sphere(x, y, d, radius=r, subdivisions=4)
        for x, y, d, r in [
            (0.0, 0.0, 0.0008, 0.01),
            (0.004, -0.008, 0.0015, 0.01),
            (-0.003, 0.009, 0.0025, 0.008),
            (0.002, 0.001, 0.002, 0.005),
            (-0.005, -0.012, 0.001, 0.004),
        ]
    ]


def pairs(sensor: GelRGBSensor, meshes: list[trimesh.Trimesh]):
    """(raw heightmaps (N, S, S/2), images (N, S, S/2, 3)) of one-pad presses."""
    heights, images = [], []
    for mesh in meshes:
        sensor.bind(pad_scene(mesh))
        s = pad_state(mesh)
        heights.append(sensor.heightmap_m(s, smoothed=False)[0])
        images.append(sensor.observe(s).transpose(1, 2, 0))
    return np.stack(heights), np.stack(images)


def test_calibration_round_trip(tmp_path: Path) -> None:
    """A table fitted from images of a known shading reproduces that shading."""
    truth = GelRGBSensor(LEFT, CONTEXT)
    heights, images = pairs(truth, presses())
    table = fit_calibration(
        heights,
        images,
        pixel_size_m=truth.pixel_size_m,
        blur_sigma_m=LEFT.gel_blur_sigma_m,
        gradient_bins=41,
        max_gradient=1.2,
    )
    assert np.array_equal(
        table.background_rgb, np.broadcast_to(LEFT.background_rgb, (ROWS, COLS, 3))
    )
    path = tmp_path / "cal.npz"
    table.save(path)
    loaded = load_calibration(path)
    assert np.array_equal(loaded.offset_rgb, table.offset_rgb)
    calibrated = GelRGBSpec(gel_model="proximity", attach_to="left_pad", calibration_file=str(path))
    assert calibrated.calibration_file == str(path)

    held_out = sphere(-0.002, 0.004, 0.0012, radius=0.012, subdivisions=4)
    expected = observe(held_out).astype(np.float64)
    got = observe(held_out, calibrated).astype(np.float64)
    err = np.abs(got - expected)
    assert err.mean() < 0.3 and np.percentile(err, 99.5) <= 3.0 and err.max() <= 8.0
    assert np.array_equal(
        observe(box((0.01, 0.01, 0.01), (0, 0, 0.02)), calibrated), background(LEFT)
    )
    # The fit needs the heightmap as the sensor sees it: without the gel blur it is worse.
    unblurred = fit_calibration(heights, images, pixel_size_m=truth.pixel_size_m, max_gradient=1.2)
    unblurred.save(tmp_path / "raw.npz")
    worse = observe(
        held_out,
        GelRGBSpec(
            gel_model="proximity", attach_to="left_pad", calibration_file=str(tmp_path / "raw.npz")
        ),
    )
    assert np.abs(worse - expected).mean() > 2 * err.mean()


def test_calibration_cells_capture_a_response_that_varies_over_the_pad(tmp_path: Path) -> None:
    truth = GelRGBSensor(LEFT, CONTEXT)
    heights, images = pairs(truth, presses())
    # The lights seem half as bright on the +x half of the pad.
    gain = np.where(np.arange(COLS) < COLS // 2, 1.0, 0.5)[None, None, :, None]
    bg = np.array(LEFT.background_rgb)
    dimmed = bg + (images - bg) * gain
    held_out = sphere(0.0, 0.002, 0.0015, radius=0.012, subdivisions=4)  # straddles the halves
    truth.bind(pad_scene(held_out))
    expected = bg + (truth.observe(pad_state(held_out)).transpose(1, 2, 0) - bg) * gain[0]
    errors = {}
    for cells in ((1, 1), (1, 2)):
        table = fit_calibration(
            heights,
            dimmed,
            pixel_size_m=truth.pixel_size_m,
            background_rgb=bg,
            blur_sigma_m=LEFT.gel_blur_sigma_m,
            cells=cells,
            max_gradient=1.2,
        )
        assert table.cells == cells
        table.save(tmp_path / "cal.npz")
        got = observe(
            held_out,
            GelRGBSpec(
                gel_model="proximity",
                attach_to="left_pad",
                calibration_file=str(tmp_path / "cal.npz"),
            ),
        )
        errors[cells] = np.abs(got.transpose(1, 2, 0) - expected).mean()
    assert errors[(1, 2)] < 0.3 and errors[(1, 1)] > 3 * errors[(1, 2)], errors


def good_arrays(bins: int = 4) -> dict[str, np.ndarray]:
    edges = np.linspace(-1, 1, bins + 1)
    return {"gx_edges": edges, "gy_edges": edges, "offset_rgb": np.zeros((bins, bins, 3))}


BAD_CALIBRATIONS = {
    "missing_offset": (
        {"gx_edges": np.linspace(-1, 1, 5), "gy_edges": np.linspace(-1, 1, 5)},
        "offset_rgb",
    ),
    "missing_gy_edges": (
        {"gx_edges": np.linspace(-1, 1, 5), "offset_rgb": np.zeros((4, 4, 3))},
        "gy_edges",
    ),
    "offset_wrong_bins": ({**good_arrays(), "offset_rgb": np.zeros((4, 5, 3))}, "offset_rgb"),
    "offset_two_channels": (
        {**good_arrays(), "offset_rgb": np.zeros((1, 1, 4, 4, 2))},
        "offset_rgb",
    ),
    "offset_too_big": ({**good_arrays(), "offset_rgb": np.full((4, 4, 3), 300.0)}, "offset_rgb"),
    "offset_nan": ({**good_arrays(), "offset_rgb": np.full((4, 4, 3), np.nan)}, "offset_rgb"),
    "edges_decreasing": ({**good_arrays(), "gx_edges": np.linspace(1, -1, 5)}, "gx_edges"),
    "edges_2d": ({**good_arrays(), "gy_edges": np.zeros((5, 2))}, "gy_edges"),
    "one_bin": ({**good_arrays(), "gx_edges": np.array([-1.0, 1.0])}, "gx_edges"),
    "background_shape": ({**good_arrays(), "background_rgb": np.zeros((8, 4))}, "background_rgb"),
    "background_range": (
        {**good_arrays(), "background_rgb": np.full((8, 4, 3), 256.0)},
        "background_rgb",
    ),
    "count_shape": ({**good_arrays(), "sample_count": np.zeros((4, 4), np.int64)}, "sample_count"),
}


@pytest.mark.parametrize("name", sorted(BAD_CALIBRATIONS))
def test_bad_calibration_file_names_the_file_and_the_array(tmp_path: Path, name: str) -> None:
    arrays, field = BAD_CALIBRATIONS[name]
    path = tmp_path / f"{name}.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=rf"calibration_file '{re.escape(str(path))}'.*{field}"):
        GelRGBSpec(gel_model="proximity", calibration_file=str(path))
    with pytest.raises(ValueError, match=rf"calibration_file '{re.escape(str(path))}'.*{field}"):
        load_calibration(path)


def test_good_calibration_file_loads(tmp_path: Path) -> None:
    path = tmp_path / "good.npz"
    np.savez(path, **good_arrays(), notes=np.array([1, 2]))  # other arrays are ignored
    cal = load_calibration(path)
    assert cal.offset_rgb.shape == (1, 1, 4, 4, 3) and cal.background_rgb is None
    GelRGBSensor(GelRGBSpec(gel_model="proximity", calibration_file=str(path)), CONTEXT)


def test_unreadable_calibration_files(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file")
    with pytest.raises(
        ValueError, match=rf"calibration_file '{re.escape(str(garbage))}' is not a readable"
    ):
        GelRGBSpec(gel_model="proximity", calibration_file=str(garbage))
    with pytest.raises(ValueError, match=r"calibration_file .* does not exist"):
        GelRGBSpec(gel_model="proximity", calibration_file=str(tmp_path / "missing.npz"))
    with pytest.raises(ValueError, match=r"calibration_file must be a \.npz file"):
        GelRGBSpec(gel_model="proximity", calibration_file=str(tmp_path / "cal.npy"))
    with pytest.raises(ValueError, match=r"calibration path must end in \.npz"):
        GelCalibration(**good_arrays()).save(tmp_path / "cal")


def test_fit_calibration_checks_its_arguments() -> None:
    h = np.zeros((2, 16, 8))
    img = np.full((2, 16, 8, 3), 100.0)
    pitch = (0.001, 0.001)
    with pytest.raises(ValueError, match="images_rgb must have shape"):
        fit_calibration(h, img[..., :2], pixel_size_m=pitch)
    with pytest.raises(ValueError, match="images_rgb must have shape"):
        fit_calibration(h, img.transpose(0, 3, 1, 2), pixel_size_m=pitch)  # channels first
    with pytest.raises(ValueError, match="heightmaps_m must have shape"):
        fit_calibration(np.zeros(5), img, pixel_size_m=pitch)
    with pytest.raises(ValueError, match="images_rgb must hold"):
        fit_calibration(h, img + 200.0, pixel_size_m=pitch)
    with pytest.raises(ValueError, match=r"pixel_size_m\.y must be > 0"):
        fit_calibration(h, img, pixel_size_m=(0.001, 0.0))
    with pytest.raises(ValueError, match="gradient_bins"):
        fit_calibration(h, img, pixel_size_m=pitch, gradient_bins=1)
    with pytest.raises(ValueError, match="max_gradient"):
        fit_calibration(h, img, pixel_size_m=pitch, max_gradient=0.0)
    with pytest.raises(ValueError, match=r"cells\[1\]"):
        fit_calibration(h, img, pixel_size_m=pitch, cells=(1, 0))
    with pytest.raises(ValueError, match="blur_sigma_m"):
        fit_calibration(h, img, pixel_size_m=pitch, blur_sigma_m=-1.0)
    with pytest.raises(ValueError, match="background_rgb must have shape"):
        fit_calibration(h, img, pixel_size_m=pitch, background_rgb=np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="background_rgb: no pixel has a zero heightmap"):
        fit_calibration(h + 0.001, img, pixel_size_m=pitch)
    flat = fit_calibration(h, img, pixel_size_m=pitch, gradient_bins=5)  # all one bin, filled
    assert np.array_equal(flat.offset_rgb, np.zeros((1, 1, 5, 5, 3)))
    assert flat.sample_count.sum() == 2 * 16 * 8


# ------------------------------------------------------------------------------ bad specs


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"lights": ()}, "lights must hold 1 to 16"),
        ({"lights": GelLight()}, "lights must be a tuple"),
        ({"lights": (GelLight(),) * 17}, "lights must hold 1 to 16"),
        ({"lights": (((0, 0, 0), (1, 1, 1)),)}, r"lights\[0\]\.direction must be a non-zero"),
        ({"lights": (((0, 0, 1), (1, -1, 1)),)}, r"lights\[0\]\.color_rgb\.G must be in"),
        ({"lights": (((0, 0, 1), (1, 1)),)}, r"lights\[0\]\.color_rgb must have 3"),
        ({"lights": (((0, 0, 1),),)}, r"lights\[0\] must be a GelLight or a \(direction"),
        (
            {"lights": (((0, 0, math.nan), (1, 1, 1)),)},
            r"lights\[0\]\.direction\[2\] must be a finite",
        ),
        ({"background_rgb": (0, 0, 256)}, r"background_rgb\.B must be in \[0.0, 255.0\]"),
        ({"background_rgb": (0, 0)}, "background_rgb must have 3 elements"),
        ({"background_file": "nowhere.npy"}, "background_file 'nowhere.npy' does not exist"),
        ({"background_file": "bg.jpg"}, r"background_file must be a \.npy or \.png"),
        ({"background_file": 3}, "background_file must be a path"),
        ({"gel_blur_sigma_m": -0.001}, "gel_blur_sigma_m must be >= 0"),
        ({"gel_blur_sigma_m": math.inf}, "gel_blur_sigma_m must be a finite"),
        ({"heightmap_scale_m": 0.0}, "heightmap_scale_m must be > 0"),
        ({"noise_std": -1.0}, "noise_std must be >= 0"),
        ({"calibration_file": "cal.txt"}, r"calibration_file must be a \.npz"),
        ({"image_size_px": 33}, "image_size_px must be even"),
        ({"gel_depth_m": 0.0}, "gel_depth_m must be > 0"),
        ({"key": "not a key"}, "key must be a non-empty identifier"),
        ({"gel_modulus_pa": 0.0}, "gel_modulus_pa must be > 0"),
    ],
)
def test_bad_spec_values_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        GelRGBSpec(gel_model="proximity", **kwargs)


@pytest.mark.parametrize(
    "content, message",
    [
        (np.zeros((8, 4)), r"must have shape \(H, W, 3\)"),
        (np.full((8, 4, 3), -1.0), r"must hold finite grey levels in \[0, 255\]"),
        (np.zeros((8, 4, 4)), r"must have shape \(H, W, 3\)"),
    ],
)
def test_bad_background_file_names_the_file(tmp_path: Path, content, message) -> None:
    path = tmp_path / "bg.npy"
    np.save(path, content)
    with pytest.raises(ValueError, match=rf"background_file '{re.escape(str(path))}' {message}"):
        GelRGBSpec(gel_model="proximity", background_file=str(path))


def test_spec_normalises_its_lights() -> None:
    spec = GelRGBSpec(gel_model="proximity", lights=(((3, 0, 4), (10, 20, 30)),))
    assert spec.lights[0].color_rgb == (10.0, 20.0, 30.0)
    assert spec.lights[0].direction == pytest.approx((0.6, 0.0, 0.8))
    assert all(abs(math.hypot(*lt.direction) - 1) < 1e-12 for lt in DEFAULT_LIGHTS)


def test_the_default_gel_shades_the_indentation_that_carries_the_pad_force() -> None:
    """Indentation gel (default): no force, no image, however close the surface; with force the
    heightmap is the gel's indentation u (m), which carries the force exactly (k A sum u = F)
    and deepens with it, so a firmer press of the same sphere shades a larger area."""
    spec = GelRGBSpec(attach_to="left_pad", gel_blur_sigma_m=0.0)
    assert spec.gel_model == "indentation"
    sensor = GelRGBSensor(spec, CONTEXT)
    sensor.bind(pad_scene(sphere(0.0, 0.0, 0.001)))
    press = sphere(0.0, 0.0, 0.001)  # 1 mm into the gel's 3 mm: proximity would shade it
    untouched = sensor.observe(pad_state(press))
    assert np.array_equal(untouched, background(spec))
    k = spec.gel_modulus_pa / spec.gel_depth_m
    pixel_area = 0.02 * 0.04 / (ROWS * COLS)
    areas = []
    for force in (0.5, 1.0, 2.0):
        image = sensor.observe(pad_state(press, pad_forces_n=(force, 0.0)))
        h = sensor.last_heightmap_m
        assert h is not None and h.min() >= 0.0 and h.max() < spec.gel_depth_m  # not clipped
        assert k * pixel_area * h.sum() == pytest.approx(force, rel=1e-9)
        areas.append(int(np.count_nonzero(change(image, spec))))
    assert areas[0] > 0 and areas[0] < areas[1] < areas[2]
    sensor.close()
