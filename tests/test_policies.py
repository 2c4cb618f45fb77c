"""The scripted baseline's force reading and decisions, and breakage judged on the object.

Engine-free: tactile images are made with the library's own gel model
(:func:`tactile_core.sensors.indentation.indentation_m`) from analytic surfaces, so the force
each image carries is known exactly.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import tactile_core as tc
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.envs.policies import pad_force_from_image, pad_forces_from_image
from tactile_core.meshing import object_mesh
from tactile_core.scene.catalogue import ROBOTS_DIR
from tactile_core.sensors import ProprioSpec
from tactile_core.sensors.gel_depth import GelDepthSpec
from tactile_core.sensors.indentation import indentation_m
from tactile_core.task import EpisodeMonitor, GraspTaskConfig, contact_fraction

SPEC = GelDepthSpec(pad_size_m=(0.02, 0.04))
ROWS, COLS = 64, 32
PIXEL_M2 = 0.02 * 0.04 / (ROWS * COLS)
FULL_M = SPEC.full_scale_force_n / (SPEC.gel_stiffness_pa_per_m * 0.02 * 0.04)


def pad_image(depth_m: np.ndarray, force_n: float) -> np.ndarray:
    """One pad's indentation image (values in [0, 1]) of a surface ``depth_m`` pressed with
    ``force_n``, as the gel_depth sensor makes it."""
    u = indentation_m(depth_m, force_n, SPEC.gel_stiffness_pa_per_m, PIXEL_M2)
    return np.clip(u / FULL_M, 0.0, 1.0).astype(np.float32)


def cap_depth(radius_m: float, stretch: float = 1.0) -> np.ndarray:
    """A round surface of ``radius_m`` over the pad (an ellipsoidal cap, ``stretch`` times
    as long along the pad), centred: its height above its apex at every pixel."""
    y = (np.arange(ROWS) + 0.5) / ROWS * 0.04 - 0.02
    x = (np.arange(COLS) + 0.5) / COLS * 0.02 - 0.01
    yy, xx = np.meshgrid(y, x, indexing="ij")
    return xx**2 / (2 * radius_m) + yy**2 / (2 * radius_m * stretch)


FLAT = np.zeros((ROWS, COLS))


@pytest.mark.parametrize("force_n", [0.5, 3.0, 9.5])
def test_a_flat_press_reads_its_force(force_n: float) -> None:
    assert pad_force_from_image(pad_image(FLAT, force_n)) == pytest.approx(force_n, rel=1e-5)


@pytest.mark.parametrize("radius_m", [0.015, 0.035, 0.06])
@pytest.mark.parametrize("stretch", [1.0, 3.0])
@pytest.mark.parametrize("force_n", [1.0, 4.0, 8.0, 12.0])
def test_a_round_press_reads_its_force_whatever_the_patch(
    radius_m: float, stretch: float, force_n: float
) -> None:
    """A sphere or an elongated cap: the patch's shape and its clipped centre do not change
    the reading (within 12% up to 8 N; above it, a patch cut by the pad's edges may read
    high, never low); the plain mean of a clipped image reads far less."""
    image = pad_image(cap_depth(radius_m, stretch), force_n)
    read = pad_force_from_image(image)
    if force_n <= 8.0:
        assert read == pytest.approx(force_n, rel=0.12)
    else:
        assert read >= 0.95 * force_n
    if force_n >= 8.0 and stretch == 1.0:
        assert image.mean() * SPEC.full_scale_force_n < 0.6 * force_n  # what it corrects


def test_both_pads_and_uint8_images_are_read() -> None:
    left, right = pad_image(FLAT, 2.0), pad_image(cap_depth(0.03), 6.0)
    pair = np.hstack([left, right])[None]
    np.testing.assert_allclose(pad_forces_from_image(pair), [2.0, 6.0], rtol=0.08)
    stored = np.round(pair * 255).astype(np.uint8)
    np.testing.assert_allclose(pad_forces_from_image(stored), [2.0, 6.0], rtol=0.08)
    # A flat face pressed past full scale: the image cannot say how far past, at any size
    # (at 48 x 24 the fitted slope of the constant areas is ~1e-13, not 0).
    for rows in (ROWS, 48, 96):
        assert pad_force_from_image(np.ones((rows, rows // 2))) == float("inf")


def run_closing(
    policy: tc.ScriptedGraspPolicy,
    depth_m: np.ndarray,
    width_m: float,
    stiffness_npm: float,
    steps: int = 40,
) -> tuple[list[float], float, float]:
    """Jaws that move 1 mm per step at the closing action (in proportion below it) onto an
    object ``width_m`` wide whose force grows by ``stiffness_npm`` per metre of jaw travel
    past touch; the image is ``depth_m`` pressed by that force. Returns the actions, the
    final travel and the final force."""
    touch = (policy.stroke_m - width_m) / 2
    obs = {"tactile": np.zeros((1, ROWS, 2 * COLS), np.float32), "proprio": np.zeros(7)}
    travel, actions, force = 0.0005, [], 0.0
    for _ in range(steps):
        force = max(0.0, travel - touch) * stiffness_npm
        image = pad_image(depth_m, force)
        obs["tactile"] = np.hstack([image, image])[None]
        obs["proprio"][-1] = travel
        action = float(policy(obs)[0])
        actions.append(action)
        travel += 0.001 * action / policy.closing_action
    return actions, travel, force


@pytest.mark.parametrize("depth", ["flat", "round"])
def test_the_baseline_closes_until_the_force_holds_then_holds(depth: str) -> None:
    """The same object (55 mm, the reference width: hold force about 5 N), seen as a flat
    face or as a round one: the baseline stops on the force, not on the contact patch."""
    policy = tc.ScriptedGraspPolicy()
    assert policy.hold_force_for(0.055) == pytest.approx(5.0)
    surface = FLAT if depth == "flat" else cap_depth(0.03)
    actions, _, force = run_closing(policy, surface, 0.055, stiffness_npm=2000.0)
    # Touch is read 0.5 mm per jaw past contact (1 N), at a width of 54 mm.
    target = policy.hold_force_for(0.054)
    # Eased: ends on the force, not a step past it (a full step here adds 2 N).
    assert target - 1e-3 <= force <= target + 0.15
    assert actions[-1] == 0.0 and actions[0] == pytest.approx(policy.closing_action)
    # A heavier (wider) object is held with more force, a light one with less.
    assert policy.hold_force_for(0.066) > 5.0 > policy.hold_force_for(0.044)


def test_a_wide_object_is_squeezed_on_only_when_the_image_saturates() -> None:
    """A 75 mm object asks for about 12 N, past the image's 10 N full scale. Seen as a round
    face the image still resolves the force: the baseline stops on it, squeezing no further.
    Seen as a flat face the image saturates (it reads ``inf``): the baseline then squeezes on
    by ``squeeze_gain * (w - reference_width_m)`` of jaw travel."""
    width, stiffness = 0.075, 2000.0
    policy = tc.ScriptedGraspPolicy()
    _, _, force = run_closing(policy, cap_depth(0.035), width, stiffness)
    target = policy.hold_force_for(0.074)  # touch read at 74 mm
    assert target > policy.full_scale_force_n
    assert target - 1e-3 <= force <= target + 0.3
    assert not policy.is_saturated(np.hstack([pad_image(cap_depth(0.035), force)] * 2), force)
    policy = tc.ScriptedGraspPolicy()
    _, travel, force = run_closing(policy, FLAT, width, stiffness)
    squeeze = policy.squeeze_gain * (0.074 - policy.reference_width_m)
    touch = (policy.stroke_m - width) / 2
    # Saturated on the first 1 mm step past 10 N (5.5 mm past touch), then squeezed on.
    assert travel == pytest.approx(touch + 0.0055 + squeeze, abs=2e-4)
    assert force > target + 3.0
    assert policy.is_saturated(np.ones((ROWS, 2 * COLS)), float("inf"))


def test_a_soft_object_is_held_by_squeeze_not_crushed() -> None:
    """So soft that the hold force would need 40% squeeze: the baseline stops at
    ``max_squeeze`` (20%) of the width at which it touched."""
    policy = tc.ScriptedGraspPolicy()
    width = 0.055
    soft = 5.0 / (0.4 * width / 2)  # 5 N only after 40% of the width
    _, travel, force = run_closing(policy, FLAT, width, stiffness_npm=soft)
    # Touch is read 0.5 mm per jaw past contact (0.23 N), at a width of 54 mm.
    squeeze = 2 * (travel - 0.0155) / 0.054
    assert squeeze == pytest.approx(policy.max_squeeze, abs=1e-3)
    assert force < 5.0


def test_the_force_baseline_regrips_when_the_force_sags() -> None:
    policy = tc.ScriptedGraspPolicy()
    run_closing(policy, FLAT, 0.055, stiffness_npm=2000.0)
    obs = {"tactile": np.full((1, ROWS, 2 * COLS), 0.2, np.float32), "proprio": np.zeros(7)}
    obs["proprio"][-1] = (policy.stroke_m - 0.055) / 2 + 0.0026
    assert policy(obs)[0] > 0.0  # 2 N < 0.7 x 5 N: close again
    obs["tactile"][:] = 0.45
    assert policy(obs)[0] == 0.0  # 4.5 N: enough


def test_the_first_step_past_touch_closes_only_a_share() -> None:
    """Touch read on a stiff object (4 N/mm per jaw): the step after it, with no stiffness
    felt yet, closes ``first_squeeze_fraction`` of the closing action (a full one would add
    4 N at once, past the hold force), and the squeeze still ends on the hold force."""
    policy = tc.ScriptedGraspPolicy()
    actions, _, force = run_closing(policy, FLAT, 0.055, stiffness_npm=4000.0)
    first = next(i for i, a in enumerate(actions) if a < policy.closing_action)
    assert actions[first] == pytest.approx(policy.first_squeeze_fraction * policy.closing_action)
    # It ends within the least eased step (a twentieth of the closing action: 0.2 N here).
    assert force == pytest.approx(policy.hold_force_for(0.054), abs=0.25)


def test_after_a_saturated_squeeze_the_lift_keeps_the_force_squeezed_to() -> None:
    """A 75 mm object with a wide round face saturates the image and is squeezed past its
    hold force. When the reading then sags to 80% of what the squeeze reached (still above
    0.7 of the hold force), the object needs it back: the baseline closes again; at 90% of
    it, it holds."""
    policy = tc.ScriptedGraspPolicy()
    face = cap_depth(0.1)
    _, travel, force = run_closing(policy, face, 0.075, stiffness_npm=2000.0)
    target = policy.hold_force_for(0.074)
    squeezed = pad_force_from_image(pad_image(face, force))
    obs = {"proprio": np.zeros(7)}
    obs["proprio"][-1] = travel
    for share, closes in ((0.9, False), (0.8, True)):
        image = pad_image(face, share * force)
        read = pad_force_from_image(image)
        assert read > policy.regrip_fraction * target  # the hold force alone says: enough
        assert (read < policy.squeezed_regrip_fraction * squeezed) == closes
        obs["tactile"] = np.hstack([image, image])[None]
        assert (policy(obs)[0] > 0.0) == closes


def test_bad_policy_settings_name_the_field() -> None:
    with pytest.raises(ValueError, match="max_squeeze"):
        tc.ScriptedGraspPolicy(max_squeeze=1.0)
    with pytest.raises(ValueError, match="max_hold_force_n"):
        tc.ScriptedGraspPolicy(min_hold_force_n=5.0, max_hold_force_n=2.0)
    with pytest.raises(ValueError, match="hold_force_n"):
        tc.ScriptedGraspPolicy(hold_force_n=0.0)
    with pytest.raises(ValueError, match="first_squeeze_fraction"):
        tc.ScriptedGraspPolicy(first_squeeze_fraction=0.0)
    with pytest.raises(ValueError, match="squeezed_regrip_fraction"):
        tc.ScriptedGraspPolicy(squeezed_regrip_fraction=1.5)


# ------------------------------------------------------------- breakage judged on the object
def _state(forces: list[float], gap_m: float, vertices: np.ndarray) -> tc.BackendState:
    return tc.BackendState(
        time_s=0.0,
        tcp_pose=np.eye(4),
        finger_positions_m=np.zeros(2),
        finger_velocities_mps=np.zeros(2),
        pad_gap_m=gap_m,
        pad_forces_n=np.asarray(forces, float),
        pad_poses=np.stack([np.eye(4)] * 2),
        link_poses=np.stack([np.eye(4)]),
        object_vertices=vertices,
        object_com=np.zeros(3),
    )


def test_a_shape_narrower_at_the_pads_is_not_broken_at_first_touch() -> None:
    """A ball 62 mm across, touched by both pads at a 40 mm gap (its width where they
    press, off its equator): 1 - 40 / 62 = 0.35 would be past its 0.3 limit, but that is
    shape, not squeeze. Squeeze counts from the first touch."""
    obj = tc.get_object("ball")
    mesh = object_mesh(obj)
    monitor = EpisodeMonitor(GraspTaskConfig(grasp_steps=5), obj, mesh)
    assert obj.rest_width_m == pytest.approx(0.062)
    assert not monitor.judge(_state([0.0, 0.0], 0.045, mesh.vertices), 1).terminal
    first = monitor.judge(_state([1.0, 1.0], 0.040, mesh.vertices), 2)
    assert not first.broken and monitor.peak_compression == pytest.approx(0.0)
    assert monitor.contact_width_m == pytest.approx(0.040)
    assert not monitor.judge(_state([3.0, 3.0], 0.036, mesh.vertices), 3).broken
    assert monitor.peak_compression == pytest.approx(0.1)
    assert monitor.judge(_state([5.0, 5.0], 0.027, mesh.vertices), 4).broken  # 0.325 squeeze


def test_a_box_keeps_its_own_width() -> None:
    """A box is as wide at the pads as its bounding box: a first touch inside it (a step
    that closed past contact) still counts the squeeze from the box's width."""
    obj = tc.get_object("box")
    mesh = object_mesh(obj)
    monitor = EpisodeMonitor(GraspTaskConfig(grasp_steps=5), obj, mesh)
    monitor.judge(_state([8.0, 8.0], 0.053, mesh.vertices), 1)
    assert monitor.contact_width_m == obj.rest_width_m
    assert monitor.peak_compression == pytest.approx(1 - 0.053 / 0.055)


# ------------------------------------------------------- the reward's pads are the robot's
def _wide_pads_robot(tmp_path: Path) -> tc.RobotSpec:
    """floating_2f85 from a copy of its URDF whose pads are 26 mm wide (20 mm stock)."""
    text = (ROBOTS_DIR / "gripper_2f85" / "gripper_2f85.urdf").read_text()
    assert text.count('box size="0.02 0.04 0.003"') == 4
    file = tmp_path / "wide_pads.urdf"
    file.write_text(text.replace('box size="0.02 0.04 0.003"', 'box size="0.026 0.04 0.003"'))
    stock = tc.get_robot("floating_2f85")
    gripper = dataclasses.replace(stock.gripper, urdf=str(file), pad_size_m=None)
    return dataclasses.replace(stock, name="wide_pads_test", gripper=gripper)


@pytest.mark.parametrize("observed", ["default", "smaller_area"])
def test_the_rewards_pads_are_the_pads_the_tactile_image_shows(
    tmp_path: Path, observed: str
) -> None:
    """A robot whose pads differ from the 2F-85's: on every step of a grasp the reward's
    contact fraction is the one read from the observed ``tactile`` image (threshold 0.3),
    whether that image is the default one (the robot's 26 mm pads) or a smaller sensing
    area on them."""
    robot = _wide_pads_robot(tmp_path)
    kwargs: dict = {}
    if observed == "smaller_area":
        kwargs["sensors"] = (GelDepthSpec(pad_size_m=(0.016, 0.03)), ProprioSpec())
    env = TactileGraspEnv(backend="sapien", object="box", robot=robot, image_size=32, **kwargs)
    expected = (0.026, 0.04) if observed == "default" else (0.016, 0.03)
    assert env.sensors.contact_sensor.spec.pad_size_m == expected
    policy = tc.ScriptedGraspPolicy.for_env(env)
    obs, info = env.reset(seed=0)
    touched = 0.0
    for _ in range(env.task.grasp_steps):
        obs, _, terminated, _, info = env.step(policy(obs))
        assert info["contact_fraction"] == pytest.approx(contact_fraction(obs["tactile"], 0.3))
        touched = max(touched, info["contact_fraction"])
        assert not terminated
    env.close()
    assert touched > 0.9  # the box's flat face, held, covers the pad
