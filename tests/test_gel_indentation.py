"""The ``gel_depth`` sensor's ``"indentation"`` gel (issue #15): a Winkler layer that carries the
engine's pad force. Engine-free: surfaces are given straight in the left pad's frame, with
the engine's ~1 mm standoff, and the pad force set by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from pad_scenes import pad_scene, pad_state

from tactile_core.envs.observation import SensorSuite
from tactile_core.physics.backend import BackendState
from tactile_core.sensors import GelDepthSpec, SensorContext, build_sensors
from tactile_core.sensors.indentation import indentation_m

ROWS, COLS = 128, 64
PAD_W, PAD_L = 0.02, 0.04
PIXEL_AREA = PAD_W * PAD_L / (ROWS * COLS)
STANDOFF = 0.001  # where an engine holds a touching surface


def state(mesh: trimesh.Trimesh, force_n: float) -> BackendState:
    return pad_state(mesh, pad_forces_n=(force_n, 0.0))


def flat_face() -> trimesh.Trimesh:
    """A box whose face covers the pad, held at the standoff."""
    m = trimesh.creation.box((0.03, 0.05, 0.02))
    m.apply_translation((0.0, 0.0, STANDOFF + 0.01))
    return m


def cylinder(radius: float = 0.03) -> trimesh.Trimesh:
    """A round cylinder lying along the pad's length, its lowest line at the standoff."""
    m = trimesh.creation.cylinder(radius=radius, height=0.06, sections=720)
    m.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, (1, 0, 0)))
    m.apply_translation((0.0, 0.0, STANDOFF + radius))
    return m


def image(mesh: trimesh.Trimesh, force_n: float, **spec: object) -> np.ndarray:
    full = GelDepthSpec(attach_to="left_pad", gel_model="indentation", **spec)  # type: ignore[arg-type]
    (sensor,) = build_sensors([full], SensorContext(image_size_px=ROWS))
    sensor.bind(pad_scene(mesh))
    out = sensor.observe(state(mesh, force_n))
    assert sensor.observation_space.contains(out)
    return out[0].astype(np.float64)


def test_the_indentation_carries_the_force_exactly() -> None:
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.001, 0.003, (ROWS, COLS))
    depth[rng.random((ROWS, COLS)) < 0.3] = np.inf  # nothing over these pixels
    k = 125_000.0 / 0.003
    previous = np.zeros_like(depth)
    for force in (0.01, 0.3, 2.0, 9.0, 60.0):
        u = indentation_m(depth, force, k, PIXEL_AREA)
        assert k * PIXEL_AREA * u.sum() == pytest.approx(force, rel=1e-12)
        assert (u >= 0).all() and (u[~np.isfinite(depth)] == 0).all()
        assert (u >= previous).all()  # more force indents every pixel at least as far
        # The nearest point is indented most; nearer points never less than farther ones.
        order = np.argsort(depth[np.isfinite(depth)])
        assert (np.diff(u[np.isfinite(depth)][order]) <= 1e-15).all()
        previous = u
    assert not indentation_m(depth, 0.0, k, PIXEL_AREA).any()
    assert not indentation_m(depth, math.nan, k, PIXEL_AREA).any()
    assert not indentation_m(np.full((4, 4), np.inf), 5.0, k, PIXEL_AREA).any()


def numpy_indentation_m(
    depth_m: np.ndarray, force_n: float, stiffness_pa_per_m: float, pixel_area_m2: float
) -> np.ndarray:
    """The vectorised formulation the compiled one replaced (its specification)."""
    depth = np.asarray(depth_m, dtype=np.float64)
    out = np.zeros_like(depth)
    finite = np.isfinite(depth)
    if not (force_n > 0.0) or not finite.any():
        return out
    heights = depth[finite] - depth[finite].min()
    target = float(force_n) / (stiffness_pa_per_m * pixel_area_m2)
    ordered = np.sort(heights)
    below = np.cumsum(ordered)
    carried = np.arange(1, len(ordered) + 1) * ordered - below
    m = max(1, int(np.searchsorted(carried, target, side="left")))
    c = (target + below[m - 1]) / m
    out[finite] = np.maximum(0.0, c - heights)
    return out


def test_the_compiled_indentation_is_the_numpy_formulation_bit_for_bit() -> None:
    rng = np.random.default_rng(8)
    k = 125_000.0 / 0.003
    depths = []
    for rows, cols in ((64, 32), (128, 64), (3, 5), (1, 1)):
        depth = rng.uniform(0.001, 0.003, (rows, cols))
        depth[rng.random((rows, cols)) < 0.4] = np.inf
        depths.append(depth)
    ties = np.round(rng.uniform(0.001, 0.002, (64, 32)), 4)  # many equal heights
    ties[:, :10] = -np.inf  # non-finite on the other side too
    depths += [ties, np.full((8, 8), 0.002), np.full((8, 8), np.inf), ties.T]  # .T: not C-order
    for depth in depths:
        # From a touch to more than every pixel can carry below the farthest height.
        for force in (1e-9, 0.01, 0.3, 2.0, 9.0, 60.0, 1e6, 0.0, -1.0, math.nan):
            got = indentation_m(depth, force, k, PIXEL_AREA)
            want = numpy_indentation_m(depth, force, k, PIXEL_AREA)
            assert got.shape == want.shape and got.tobytes() == want.tobytes(), (depth.shape, force)
    # Forces whose target sums equal the carried sums exactly: the search's tie rule.
    depth = np.array([[0.004, 0.001], [0.002, 0.004]])
    heights = np.sort(depth.ravel() - 0.001)
    carried = np.arange(1, 5) * heights - np.cumsum(heights)
    for force in carried[1:]:
        got = indentation_m(depth, force, 1.0, 1.0)
        assert got.tobytes() == numpy_indentation_m(depth, force, 1.0, 1.0).tobytes(), force


def test_a_pad_without_force_reads_zero_and_is_not_rendered(monkeypatch) -> None:
    # Both pads over the same flat face; only the left one carries force. The right pad's
    # half is zero (no force, no image) and its depth is never rendered; the left half is the
    # image of the left pad rendered with both.
    from tactile_core.sensors import gel_depth

    rendered: list[tuple[int, ...]] = []
    real = gel_depth.pad_depths_m

    def spy(scene, state, pads, sensor):  # type: ignore[no-untyped-def]
        rendered.append(tuple(pads))
        return real(scene, state, pads, sensor)

    mesh = flat_face()
    (sensor,) = build_sensors([GelDepthSpec(gel_model="indentation")], SensorContext(64))
    sensor.bind(pad_scene(mesh))
    both = pad_state(mesh, right=np.eye(4), pad_forces_n=(3.0, 3.0))
    pressed_both = sensor.observe(both)[0]
    monkeypatch.setattr(gel_depth, "pad_depths_m", spy)
    left_only = sensor.observe(pad_state(mesh, right=np.eye(4), pad_forces_n=(3.0, 0.0)))[0]
    assert rendered == [(0,)]
    assert (left_only[:, :32] == pressed_both[:, :32]).all() and pressed_both[:, :32].min() > 0
    assert not left_only[:, 32:].any()
    rendered.clear()
    for forces in ((0.0, 0.0), (-1.0, math.nan)):
        assert not sensor.observe(pad_state(mesh, right=np.eye(4), pad_forces_n=forces)).any()
    assert rendered == [(), ()]


def test_a_flat_face_reads_uniform_and_in_proportion_to_the_force() -> None:
    means = []
    for force in (0.5, 1.0, 2.0, 5.0, 8.0):
        img = image(flat_face(), force)
        assert img.std() < 1e-6 * img.mean()  # uniform at every force, 5 N included
        means.append(img.mean())
        assert img.mean() == pytest.approx(force / 10.0, rel=1e-5)  # full scale 10 N
    assert np.all(np.diff(means) > 0)
    assert image(flat_face(), 25.0).min() == 1.0  # a firm press reaches the top of the range
    assert not image(flat_face(), 0.0).any()  # touching without force is no indentation


def test_the_standoff_does_not_change_the_image() -> None:
    held = flat_face()
    nearer = flat_face()
    nearer.apply_translation((0.0, 0.0, -0.0006))
    np.testing.assert_array_equal(image(held, 3.0), image(nearer, 3.0))


def contact_width_mm(img: np.ndarray) -> float:
    line = img[ROWS // 2 - 1 : ROWS // 2 + 1].max(axis=0)
    return 1e3 * PAD_W / COLS * np.count_nonzero(line > 0)


def test_a_rigid_cylinder_patch_grows_from_zero_as_winkler_says() -> None:
    """Half-width sqrt(2 R c), with c from k L (4/3) sqrt(2 R) c^(3/2) = F (L the pad length):
    width proportional to F^(1/3), zero at zero force."""
    radius, k = 0.03, 125_000.0 / 0.003
    widths = []
    for force in (0.2, 1.0, 4.0):
        c = (force / (k * PAD_L * 4.0 / 3.0 * math.sqrt(2 * radius))) ** (2.0 / 3.0)
        expected = 2e3 * math.sqrt(2 * radius * c)
        measured = contact_width_mm(image(cylinder(radius), force))
        assert measured == pytest.approx(expected, abs=2 * 1e3 * PAD_W / COLS)
        widths.append(measured)
    slope = np.polyfit(np.log([0.2, 1.0, 4.0]), np.log(widths), 1)[0]
    assert slope == pytest.approx(1.0 / 3.0, abs=0.05)
    # A stiffer gel gives a narrower patch for the same force.
    assert contact_width_mm(image(cylinder(radius), 1.0, gel_modulus_pa=1e6)) < widths[1] / 1.5


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("gel_model", "gelsight"),
        ("gel_modulus_pa", 0.0),
        ("gel_modulus_pa", math.inf),
        ("full_scale_force_n", -1.0),
    ],
)
def test_bad_gel_settings_are_refused_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        GelDepthSpec(**{field: value})  # type: ignore[arg-type]


def test_the_reward_reads_the_default_indentation_image_not_an_observed_proximity_one() -> None:
    """The reward's contact term is defined on the default (indentation) image: an observed
    proximity sensor with the same pads is not shared with it."""
    context = SensorContext(image_size_px=64)
    same = SensorSuite([GelDepthSpec()], context)
    assert same.contact_sensor is same.sensors[0]
    assert same.contact_sensor.spec.gel_model == "indentation"
    other = SensorSuite([GelDepthSpec(gel_model="proximity")], context)
    assert other.contact_sensor is not other.sensors[0]
    assert other.contact_sensor.spec.gel_model == "indentation"
