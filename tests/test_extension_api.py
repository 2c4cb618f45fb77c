"""What a plug-in author relies on: specs accepted where names are, the resolved specs the env
exposes, the exported helpers, and the shipped example calibration and gel presets.

Envs here are only constructed (no backend is loaded before ``reset``), so no engine runs.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import tactile_core as tc
from tactile_core import sensors as S


def test_env_takes_a_robot_spec_as_well_as_a_name() -> None:
    spec = replace(tc.get_robot("panda"), name="panda_unregistered")
    env = gym.make("TactileGrasp-v0", robot=spec)
    assert env.unwrapped.robot.name == "panda_unregistered"
    assert "panda_unregistered" not in tc.ROBOTS.names()  # used as given, not registered
    env.close()


def test_unknown_robot_says_a_spec_is_accepted() -> None:
    with pytest.raises(ValueError, match=r"unknown robot 'nope'.*floating_2f85.*RobotSpec"):
        gym.make("TactileGrasp-v0", robot="nope")
    with pytest.raises(ValueError, match="robot must be a registered robot name or a"):
        gym.make("TactileGrasp-v0", robot=3)


def test_env_sensor_specs_are_resolved() -> None:
    env = gym.make("TactileGrasp-v0", robot="panda", sensors=("pad_pressure", S.GelRGBSpec()))
    specs = env.unwrapped.sensor_specs
    assert [type(s) for s in specs] == [S.PadPressureSpec, S.GelRGBSpec]  # names became specs
    panda_pad_m = (0.016, 0.018)
    for spec in specs:
        assert spec.pad_size_m == pytest.approx(panda_pad_m)
    rows, cols = specs[0].taxel_rows, specs[0].taxel_cols
    assert specs[0].taxel_area_m2 == pytest.approx(0.016 * 0.018 / (rows * cols))
    env.close()


PLUGIN_HELPERS = (
    "PAD_ATTACHMENTS",
    "WORLD",
    "LINK_PREFIX",
    "GelPadSpec",
    "TrackedPadSpec",
    "TaxelGridSensor",
    "CellPenetration",
    "grid_axes_m",
    "cell_centres_m",
    "kernel_average",
    "shared_tracker",
    "require_grid",
    "pad_depths_m",
    "pad_penetration",
    "image_side_px",
    "GelCalibration",
    "fit_calibration",
    "load_calibration",
    "EXAMPLE_CALIBRATION_FILE",
    "digit_like",
    "gelsight_mini_like",
)


@pytest.mark.parametrize("name", PLUGIN_HELPERS)
def test_plugin_helpers_are_exported(name: str) -> None:
    assert name in S.__all__
    assert getattr(S, name) is not None


def test_validation_helpers_and_require_command_are_public() -> None:
    assert "require_command" in tc.__all__
    with pytest.raises(ValueError, match="max_force_n"):
        tc.base.validation.require_positive("max_force_n", -1.0)


def test_calibration_names_still_import_from_gel_rgb() -> None:
    from tactile_core.sensors import gel_calibration, gel_rgb

    for name in ("GelCalibration", "fit_calibration", "load_calibration", "load_background"):
        assert getattr(gel_rgb, name) is getattr(gel_calibration, name)


def test_shipped_example_calibration_is_what_example_calibration_builds() -> None:
    shipped = S.load_calibration(S.EXAMPLE_CALIBRATION_FILE)
    rebuilt = S.example_calibration()
    for name in ("gx_edges", "gy_edges", "offset_rgb", "background_rgb"):
        np.testing.assert_allclose(getattr(shipped, name), getattr(rebuilt, name), atol=1e-9)
    np.testing.assert_array_equal(shipped.sample_count, rebuilt.sample_count)


def test_example_calibration_shades_like_the_lights_it_was_fitted_from() -> None:
    """The calibrated table reproduces the Lambertian lights it was fitted from: a ball press
    changes the image from the background the same way (within a few grey levels)."""
    context = S.SensorContext(image_size_px=128)
    lit = S.GelRGBSensor(S.GelRGBSpec(attach_to="left_pad").resolved(context), context)
    spec = S.GelRGBSpec(attach_to="left_pad", calibration_file=S.EXAMPLE_CALIBRATION_FILE)
    table = S.GelRGBSensor(spec.resolved(context), context)
    dx, dy = lit.pixel_size_m
    x = (np.arange(64) + 0.5) * dx - 0.01
    y = 0.02 - (np.arange(128) + 0.5) * dy
    yy, xx = np.meshgrid(y, x, indexing="ij")
    cap = np.sqrt(np.maximum(0.005**2 - xx**2 - (yy - 0.003) ** 2, 0.0)) - (0.005 - 0.001)
    heightmap = np.maximum(cap, 0.0)[None]
    smoothed = lit.shade(heightmap).astype(float) - lit.background[:, 0]
    calibrated = table.shade(heightmap).astype(float) - table.background[:, 0]
    pressed = heightmap[0] > 0.0002
    assert np.abs(smoothed[:, pressed]).mean() > 10.0  # the press shows
    assert np.abs(calibrated - smoothed)[:, pressed].mean() < 3.0
    flat = table.shade(np.zeros_like(heightmap))
    np.testing.assert_array_equal(flat, np.rint(table.background[:, 0]).astype(np.uint8))


def test_digit_like_preset_fits_the_2f85_pad_and_is_refused_on_a_smaller_one() -> None:
    spec = S.digit_like(calibration_file=S.EXAMPLE_CALIBRATION_FILE)
    assert spec.pad_size_m == S.DIGIT_PAD_SIZE_M
    assert spec.calibration_file == S.EXAMPLE_CALIBRATION_FILE
    env = gym.make("TactileGrasp-v0", sensors=(spec, "proprio", "gel_depth"))
    assert env.unwrapped.sensor_specs[0].pad_size_m == S.DIGIT_PAD_SIZE_M
    env.close()
    with pytest.raises(ValueError, match=r"does not fit pad link 'panda_left_pad'"):
        gym.make("TactileGrasp-v0", robot="panda", sensors=(spec, "proprio", "gel_depth"))
    assert S.gelsight_mini_like().pad_size_m == S.GELSIGHT_MINI_PAD_SIZE_M


def test_register_robot_refuses_a_urdf_the_env_would_refuse(tmp_path) -> None:
    base = tc.get_robot("floating_2f85")
    source = tc.scene.catalogue.resolve_robot_file(base.gripper.urdf).read_text()
    good, bad = tmp_path / "good.urdf", tmp_path / "bad.urdf"
    good.write_text(source)
    bad.write_text(source.replace('"right_pad"', '"right_pad_renamed"'))
    broken = replace(base, name="ext_api_bad", gripper=replace(base.gripper, urdf=str(bad)))
    with pytest.raises(ValueError, match=r"gripper.pad_links \['right_pad'\] not found"):
        tc.register_robot(broken)
    assert "ext_api_bad" not in tc.ROBOTS.names()
    fine = replace(base, name="ext_api_good", gripper=replace(base.gripper, urdf=str(good)))
    try:
        tc.register_robot(fine)
        assert tc.get_robot("ext_api_good") is fine
        gym.make("TactileGrasp-v0", robot="ext_api_good").close()
    finally:
        tc.ROBOTS.remove("ext_api_good")


def test_grid_sensors_share_the_taxel_grid_base() -> None:
    assert issubclass(S.GelMarkersSensor, S.TaxelGridSensor)
    assert issubclass(S.PadPressureSensor, S.TaxelGridSensor)
    context = S.SensorContext(image_size_px=64)
    markers = S.GelMarkersSensor(S.GelMarkersSpec(marker_rows=6).resolved(context), context)
    assert markers.grid_shape() == (6, 8, 4)
    assert markers.cell_xy_m.shape == (6, 8, 2)
    assert markers.markers_xy is markers.cell_xy_m

    class NoGrid(S.TaxelGridSensor):
        spec_type = S.TrackedPadSpec

    with pytest.raises(NotImplementedError, match="NoGrid must define grid_shape"):
        NoGrid(S.TrackedPadSpec().resolved(context), context)


def test_register_robot_refuses_a_pad_size_that_contradicts_its_urdf() -> None:
    base = tc.get_robot("floating_2f85")
    wrong = replace(
        base, name="ext_api_wrong_pad", gripper=replace(base.gripper, pad_size_m=(0.03, 0.04))
    )
    with pytest.raises(ValueError, match=r"gripper.pad_size_m \(0.03, 0.04\) m differs"):
        tc.register_robot(wrong)
    assert "ext_api_wrong_pad" not in tc.ROBOTS.names()
