"""The env's configuration: one way to set each thing.

The observation is ``sensors=`` alone (``default_sensors(...)`` for the common changes); the
former keywords for parts of the default set are refused with the ``sensors=`` that replaces
them; JSON configs saved with them load mapped onto ``sensors``; ``object=`` takes a spec as
well as a registered name.
"""

from __future__ import annotations

import inspect
import json
import re
import warnings
from dataclasses import replace

import numpy as np
import pytest
from kinematic_backend import register as register_kinematic

import tactile_core as tc
from tactile_core.envs.grasp_env import (
    REPLACED_KEYWORDS,
    TactileGraspEnv,
    reward_pads,
    upgrade_env_kwargs,
    view_camera,
)
from tactile_core.sensors import (
    GelDepthSpec,
    GelRGBSpec,
    ProprioSpec,
    SegmentationSpec,
    default_sensors,
    sensor_specs,
)
from tactile_core.specs import CameraSpec, TactileSensorSpec

CAMERA = CameraSpec(fov_y_deg=50.0)


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ({"gel_model": "proximity"}, "sensors=default_sensors(gel_model='proximity')"),
        ({"tactile_dtype": "uint8"}, "sensors=default_sensors(tactile_dtype='uint8')"),
        ({"camera": CAMERA}, f"sensors=default_sensors(camera={CAMERA!r})"),
        (
            {"gel_model": "proximity", "tactile_dtype": "uint8"},
            "sensors=default_sensors(gel_model='proximity', tactile_dtype='uint8')",
        ),
        (
            {"sensor": TactileSensorSpec(pad_size_m=(0.018, 0.036), noise_std=0.01)},
            "sensors=(SegmentationSpec(), GelDepthSpec(pad_size_m=(0.018, 0.036), "
            "gel_depth_m=0.003, noise_std=0.01), ProprioSpec())",
        ),
    ],
)
def test_a_replaced_keyword_is_refused_with_the_new_form_that_builds(old: dict, new: str) -> None:
    with pytest.raises(ValueError) as refused:
        TactileGraspEnv(backend="pybullet", **old)
    message = str(refused.value)
    names = ", ".join(f"{k}=" for k in old)
    assert message.startswith(f"{names} {'was' if len(old) == 1 else 'were'} replaced: pass {new}")
    # The form it shows is code that builds the same observation the old keywords asked for.
    namespace = {
        "default_sensors": default_sensors,
        "SegmentationSpec": SegmentationSpec,
        "GelDepthSpec": GelDepthSpec,
        "ProprioSpec": ProprioSpec,
        "CameraSpec": CameraSpec,
    }
    specs = eval(new.removeprefix("sensors="), namespace)  # the message's own text
    tactile = specs[1]
    assert tactile.gel_model == old.get("gel_model", "indentation")
    assert tactile.dtype == old.get("tactile_dtype", "float32")
    assert specs[0].camera == old.get("camera", CameraSpec())
    if "sensor" in old:
        assert (tactile.pad_size_m, tactile.noise_std) == ((0.018, 0.036), 0.01)


def test_a_replaced_keyword_beside_sensors_points_into_the_specs() -> None:
    with pytest.raises(ValueError, match=r"^gel_model= was replaced by sensors= alone, which is"):
        TactileGraspEnv(backend="pybullet", sensors=("gel_depth",), gel_model="proximity")


def test_the_signature_has_one_argument_per_thing() -> None:
    """No replaced keyword is in the signature (what ``--env-kwargs`` checks read), and no
    catch-all hides unknown keywords from those checks."""
    params = inspect.signature(TactileGraspEnv).parameters
    assert not set(REPLACED_KEYWORDS) & set(params)
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in params.values())
    with pytest.raises(TypeError, match="unexpected keyword argument 'gelmodel'"):
        TactileGraspEnv(backend="pybullet", gelmodel="proximity")  # type: ignore[call-arg]


def test_default_sensors_is_the_envs_default_observation() -> None:
    env = TactileGraspEnv(backend="pybullet", image_size=32)
    given = TactileGraspEnv(backend="pybullet", image_size=32, sensors=default_sensors())
    assert env.sensor_specs == given.sensor_specs
    assert env.sensor_specs[1] == GelDepthSpec(pad_size_m=env.robot.gripper.pad_size_m)
    assert env.observation_space == given.observation_space
    env.close()
    given.close()


def test_default_sensors_refuses_bad_values_naming_the_field() -> None:
    with pytest.raises(ValueError, match="unknown gel_model 'gelsight'; valid names: ind"):
        default_sensors(gel_model="gelsight")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown tactile_dtype 'float16'; valid names: fl"):
        default_sensors(tactile_dtype="float16")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="camera must be a CameraSpec"):
        default_sensors(camera="front")  # type: ignore[arg-type]


def test_the_reward_reads_the_gel_that_is_observed() -> None:
    proximity = default_sensors(gel_model="proximity")
    assert reward_pads(proximity).gel_model == "proximity"
    # Observed noise and storage do not reach the reward's pads; the geometry does.
    noisy = GelDepthSpec(noise_std=0.05, dtype="uint8", gel_depth_m=0.004, image_size_px=32)
    pads = reward_pads((noisy,))
    assert (pads.noise_std, pads.dtype, pads.gel_depth_m, pads.image_size_px) == (
        0.0,
        "float32",
        0.004,
        32,
    )
    # No gel-depth image: the first gel-pad sensor's model; none at all: the default gel.
    assert reward_pads((GelRGBSpec(gel_model="proximity"), ProprioSpec())).gel_model == "proximity"
    assert reward_pads((ProprioSpec(),)) == GelDepthSpec()


def test_the_render_view_is_the_observed_scene_camera() -> None:
    assert view_camera(default_sensors(camera=CAMERA)) == CAMERA
    mounted = SegmentationSpec(attach_to="link:palm", camera=CAMERA)
    assert view_camera((mounted, ProprioSpec())) == CameraSpec()
    env = TactileGraspEnv(
        backend="pybullet",
        image_size=32,
        render_mode="rgb_array",
        sensors=default_sensors(camera=CAMERA),
    )
    assert env._scene_camera is not None
    assert env._scene_camera.spec == replace(CAMERA, image_size_px=256)
    env.close()


def test_json_entries_are_specs_with_fields_replaced() -> None:
    specs = sensor_specs(
        [
            "segmentation",
            {"name": "gel_depth", "gel_model": "proximity", "dtype": "uint8"},
            {"name": "segmentation", "key": "wide", "camera": {"fov_y_deg": 50.0}},
        ]
    )
    assert specs == (
        SegmentationSpec(),
        GelDepthSpec(gel_model="proximity", dtype="uint8"),
        SegmentationSpec(key="wide", camera=CAMERA),
    )
    with pytest.raises(ValueError, match=r"sensors\[0\]: unknown field\(s\) \['gelmodel'\] for"):
        sensor_specs([{"name": "gel_depth", "gelmodel": "proximity"}])
    with pytest.raises(ValueError, match=r"sensors\[0\]: a mapping entry needs 'name'"):
        sensor_specs([{"gel_model": "proximity"}])
    with pytest.raises(ValueError, match=r"camera: unknown field\(s\) \['fov'\]"):
        sensor_specs([{"name": "segmentation", "camera": {"fov": 50.0}}])


def test_saved_env_kwargs_of_the_replaced_form_are_mapped_on_load() -> None:
    kwargs, notes = upgrade_env_kwargs({"seed": 1, "gel_model": "proximity"})
    assert kwargs == {
        "seed": 1,
        "sensors": ["segmentation", {"name": "gel_depth", "gel_model": "proximity"}, "proprio"],
    }
    assert notes and "gel_model='proximity' mapped onto sensors=" in notes[0]
    # Every gel-pad sensor of a named set gets the model, the gel_depth one the dtype too.
    kwargs, _ = upgrade_env_kwargs(
        {"sensors": ["gel_rgb", "gel_depth", "proprio"], "tactile_dtype": "uint8"}
    )
    specs = sensor_specs(kwargs["sensors"])
    assert [getattr(s, "gel_model", None) for s in specs] == ["indentation", "indentation", None]
    assert specs[1].dtype == "uint8"
    assert upgrade_env_kwargs({"seed": 1}) == ({"seed": 1}, [])

    from agents.config import TrainConfig

    saved = {**TrainConfig().to_dict(), "env_kwargs": {"gel_model": "proximity"}}
    with pytest.warns(UserWarning, match="gel_model='proximity' mapped onto sensors="):
        config = TrainConfig.from_dict(saved)
    env = TactileGraspEnv(**{**config.env_make_kwargs(), "image_size": 32})
    assert env.sensor_specs[1].gel_model == env.sensors.contact_sensor.spec.gel_model
    assert env.sensor_specs[1].gel_model == "proximity"
    env.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a config of today's form loads without a note
        TrainConfig.from_dict(TrainConfig().to_dict())


@pytest.fixture
def registered():
    names: list[str] = []

    def add(spec: tc.ObjectSpec) -> str:
        tc.OBJECTS.add(spec.name, spec, overwrite=True)
        names.append(spec.name)
        return spec.name

    yield add
    for name in names:
        tc.OBJECTS.remove(name)


def _first_obs(**kwargs) -> dict[str, np.ndarray]:  # type: ignore[no-untyped-def]
    env = TactileGraspEnv(backend=register_kinematic(), image_size=32, **kwargs)
    try:
        obs, info = env.reset(seed=3)
        return {**obs, "object": np.array(info["object"])}
    finally:
        env.close()


def test_an_object_spec_is_used_as_the_same_spec_registered_under_a_name(registered) -> None:
    spec = replace(tc.get_object("box"), name="config_test_box", size_m=(0.05, 0.06, 0.07))
    by_name = _first_obs(object=registered(spec))
    by_spec = _first_obs(object=spec)
    assert by_name.keys() == by_spec.keys()
    for key in by_name:
        np.testing.assert_array_equal(by_spec[key], by_name[key], err_msg=key)
    # ... and it is that object, not the scenario's draw.
    assert not np.array_equal(_first_obs()["segmentation"], by_spec["segmentation"])


def test_an_object_spec_is_checked_like_a_registered_one() -> None:
    tiny = replace(tc.get_object("box"), name="config_test_tiny", size_m=(0.004, 0.004, 0.004))
    with pytest.raises(ValueError, match="config_test_tiny"):
        TactileGraspEnv(backend="pybullet", object=tiny)
    with pytest.raises(ValueError, match="object must be a registered object name or a tactile"):
        TactileGraspEnv(backend="pybullet", object=3)  # type: ignore[arg-type]


def test_a_reset_option_object_may_be_a_spec(registered) -> None:
    spec = replace(tc.get_object("box"), name="config_test_box2", size_m=(0.05, 0.06, 0.07))
    env = TactileGraspEnv(backend=register_kinematic(), image_size=32)
    try:
        obs, info = env.reset(seed=3, options={"object": spec})  # not registered yet
    finally:
        env.close()
    assert info["object"] == "config_test_box2"
    by_name = _first_obs(object=registered(spec))
    for key in obs:
        np.testing.assert_array_equal(obs[key], by_name[key], err_msg=key)


def test_a_scenario_may_list_object_specs(registered) -> None:
    """A scenario's object list takes specs beside names; the env draws and checks them as
    it does registered ones."""
    from tactile_core.task import SCENARIOS, Scenario

    spec = replace(tc.get_object("box"), name="config_test_box3", size_m=(0.05, 0.06, 0.07))
    SCENARIOS.add("config_test_specs", Scenario("config_test_specs", (spec,)))
    try:
        env = TactileGraspEnv(
            backend=register_kinematic(), image_size=32, scenario="config_test_specs"
        )
        try:
            assert env.scenario_objects == ("config_test_box3",)
            obs, info = env.reset(seed=3)
        finally:
            env.close()
    finally:
        SCENARIOS.remove("config_test_specs")
    assert info["object"] == "config_test_box3"
    by_name = _first_obs(object=registered(spec))
    for key in obs:
        np.testing.assert_array_equal(obs[key], by_name[key], err_msg=key)
    with pytest.raises(ValueError, match=r"unknown object 'no_such'"):
        Scenario("config_test_bad", (spec, "no_such"))


def test_a_command_lines_env_kwargs_of_the_replaced_form_show_the_json_to_pass() -> None:
    from agents.cli import check_env

    with pytest.raises(ValueError) as refused:
        check_env(tc.ENV_ID, "", {"backend": "pybullet", "gel_model": "proximity"})
    assert str(refused.value) == (
        '--env-kwargs: gel_model was replaced by sensors: pass {"sensors": ["segmentation", '
        '{"name": "gel_depth", "gel_model": "proximity"}, "proprio"]} in --env-kwargs instead'
    )
    # The JSON it shows passes the same check.
    shown = re.search(r"pass (\{.*\}) in --env-kwargs", str(refused.value))
    assert shown is not None
    check_env(tc.ENV_ID, "", {"backend": "pybullet", **json.loads(shown.group(1))})
