"""One Registry semantics for every kind: lazy built-ins, entry points, overwrite refusal,
type checks, errors that list the valid names; and configs validated against live registries."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import pytest

import tactile_core as tc
from tactile_core.base.registry import Registry

GROUP = "tactile_grasp_test.things"


def fake_distribution(root: Path, name: str, entry_points: dict[str, str], modules: dict) -> None:
    """A distribution on ``root`` (put it on sys.path): its metadata and its modules."""
    info = root / f"{name}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    lines = "\n".join(f"{k} = {v}" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[{GROUP}]\n{lines}\n")
    for module, source in modules.items():
        (root / f"{module}.py").write_text(textwrap.dedent(source))


@pytest.fixture
def things(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Registry[int]:
    """A registry of ints with entry points from a fake distribution ``thing-dist``."""
    registry: Registry[int] = Registry("thing", int, group=GROUP)
    fake_distribution(
        tmp_path,
        "thing_dist",
        {
            "seven": "thing_seven:VALUE",
            "decorated": "thing_decorated",
            "bad_type": "thing_bad:VALUE",
            "broken": "thing_broken:VALUE",
            "silent": "thing_silent",
        },
        {
            "thing_seven": "VALUE = 7\n",
            "thing_decorated": f"""
                import sys
                registry = sys.modules["{__name__}"].CURRENT
                registry.add("decorated", 42)
            """,
            "thing_bad": "VALUE = 'not an int'\n",
            "thing_broken": "import no_such_module_anywhere\n",
            "thing_silent": "X = 1\n",
        },
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys.modules[__name__], "CURRENT", registry, raising=False)
    yield registry
    for module in ("thing_seven", "thing_decorated", "thing_bad", "thing_broken", "thing_silent"):
        sys.modules.pop(module, None)


def test_names_list_entry_points_without_importing_them(things: Registry[int]) -> None:
    things.add("one", 1)
    assert things.names() == ["bad_type", "broken", "decorated", "one", "seven", "silent"]
    assert "seven" in things and "nope" not in things and len(things) == 6
    assert "thing_seven" not in sys.modules and "thing_broken" not in sys.modules
    assert things.loaded_names() == ["one"]
    assert things.entry_point_names() == ["bad_type", "broken", "decorated", "seven", "silent"]


def test_get_imports_only_the_entry_asked_for(things: Registry[int]) -> None:
    assert things.get("seven") == 7
    assert "thing_seven" in sys.modules
    assert "thing_decorated" not in sys.modules and "thing_bad" not in sys.modules
    assert things.get("decorated") == 42  # the module registered it while being imported
    assert things.loaded_names() == ["decorated", "seven"]


def test_entry_point_errors_name_the_entry_point_group_and_distribution(
    things: Registry[int],
) -> None:
    with pytest.raises(ValueError) as err:
        things.get("broken")
    message = str(err.value)
    for part in ("'broken = thing_broken:VALUE'", GROUP, "'thing_dist'", "no_such_module_anywhere"):
        assert part in message, message
    with pytest.raises(ValueError, match=r"'bad_type = thing_bad:VALUE'.*must be a int, got str"):
        things.get("bad_type")
    with pytest.raises(ValueError, match="importing module thing_silent did not register thing"):
        things.get("silent")
    assert things.get("seven") == 7  # a broken neighbour does not spoil the others


def test_a_name_declared_twice_is_refused_naming_both(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for dist in ("first_dist", "second_dist"):
        fake_distribution(tmp_path / dist, dist, {"twin": "math:pi"}, {})
        monkeypatch.syspath_prepend(str(tmp_path / dist))
    registry: Registry[float] = Registry("thing", float, group=GROUP)
    with pytest.raises(ValueError, match=r"more than one entry point") as err:
        registry.get("twin")
    assert "'first_dist'" in str(err.value) and "'second_dist'" in str(err.value)


def test_builtins_are_lazy_and_failures_carry_the_hint() -> None:
    registry: Registry[float] = Registry(
        "thing",
        float,
        builtins={"pi": "math:pi", "ghost": "no_such_module_anywhere:X"},
        install_hint="install the '{name}' extra",
    )
    assert registry.names() == ["ghost", "pi"] and registry.loaded_names() == []
    assert registry.get("pi") == pytest.approx(3.14159, abs=1e-5)
    with pytest.raises(ValueError, match=r"'ghost' could not be imported.*install the 'ghost'"):
        registry.get("ghost")
    with pytest.raises(ValueError, match="'module' or 'module:attr'"):
        Registry("thing", builtins={"x": "a:b:c"})


def test_overwrite_refusal_type_check_remove_and_unknown_names(things: Registry[int]) -> None:
    things.add("one", 1)
    with pytest.raises(ValueError, match="already registered; pass overwrite=True"):
        things.add("one", 2)
    things.add("one", 3, overwrite=True)
    assert things.get("one") == 3
    with pytest.raises(ValueError, match=r"thing 'two' must be a int, got str"):
        things.add("two", "2")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="non-empty string"):
        things.add("", 1)
    with pytest.raises(ValueError, match="unknown thing 'nope'; valid names: bad_type, broken, "):
        things.get("nope")
    things.remove("seven")  # a lazy name is forgotten without importing it
    assert "seven" not in things and "thing_seven" not in sys.modules
    things.add("seven", 70)  # and may be registered again
    assert things.get("seven") == 70
    with pytest.raises(ValueError, match="unknown thing"):
        things.remove("nope")


def test_every_registry_is_the_one_type_with_an_entry_point_group() -> None:
    from encoders.registry import ENCODERS
    from tactile_core.scene.shapes import SURFACES
    from tactile_core.sensing.render import RENDERERS
    from tactile_core.sensors import SENSORS
    from tactile_core.task import LIFT_PATHS

    registries = {
        "backends": tc.BACKENDS,
        "sensors": SENSORS,
        "objects": tc.OBJECTS,
        "robots": tc.ROBOTS,
        "scenarios": tc.SCENARIOS,
        "lift_paths": LIFT_PATHS,
        "surfaces": SURFACES,
        "renderers": RENDERERS,
        "encoders": ENCODERS,
    }
    for plural, registry in registries.items():
        assert type(registry) is Registry, plural
        assert registry.group == f"tactile_grasp.{plural}", plural


def test_register_object_and_robot_decorators() -> None:
    spec = replace(tc.get_object("box"), name="registry_test_box", mass_kg=0.3)
    try:
        assert tc.scene.catalogue.register_object(spec) is spec
        with pytest.raises(ValueError, match="already registered"):
            tc.scene.catalogue.register_object(spec)

        @tc.scene.catalogue.register_object(overwrite=True)
        def heavier() -> tc.ObjectSpec:
            return replace(spec, mass_kg=0.6)

        assert callable(heavier) and tc.get_object("registry_test_box").mass_kg == 0.6
        with pytest.raises(ValueError, match="registered as 'other' is named 'registry_test_box'"):
            tc.OBJECTS.add("other", spec)
        with pytest.raises(ValueError, match="must be a ObjectSpec"):
            tc.scene.catalogue.register_object(lambda: 3)
    finally:
        tc.OBJECTS.remove("registry_test_box")
    robot = replace(tc.get_robot("floating_2f85"), name="registry_test_robot")
    try:

        @tc.scene.catalogue.register_robot
        def make_robot() -> tc.RobotSpec:
            return robot

        assert tc.get_robot("registry_test_robot") is robot
    finally:
        tc.ROBOTS.remove("registry_test_robot")


def test_register_backend_refuses_a_class_missing_protocol_methods() -> None:
    class Half:
        def load(self, scene: object) -> None: ...

    with pytest.raises(ValueError, match=r"lacks PhysicsBackend methods \['step'"):
        tc.register_backend("registry_test_half")(Half)
    assert "registry_test_half" not in tc.BACKENDS
    with pytest.raises(ValueError, match="unknown backend 'nope'; valid names: "):
        tc.make_backend("nope")


def test_train_config_accepts_an_encoder_registered_after_import() -> None:
    from agents.config import TrainConfig, add_config_arguments
    from encoders import CSCAEncoder, register_encoder
    from encoders.registry import ENCODERS

    with pytest.raises(ValueError, match=r"TrainConfig\.encoder='mine'"):
        TrainConfig(encoder="mine")
    register_encoder("mine")(CSCAEncoder)
    try:
        assert TrainConfig(encoder="mine").encoder == "mine"
        import argparse

        parser = argparse.ArgumentParser()
        add_config_arguments(parser)
        assert parser.parse_args(["--encoder", "mine"]).encoder == "mine"
        assert "mine" in parser.format_help()
    finally:
        ENCODERS.remove("mine")
    with pytest.raises(ValueError, match=r"TrainConfig\.encoder='mine'"):
        TrainConfig(encoder="mine")
    assert "mine" not in ENCODERS


def test_encoder_registry_has_the_common_semantics() -> None:
    import torch

    from encoders import CSCAEncoder, make_encoder, register_encoder

    with pytest.raises(ValueError, match="subclass of VisuoTactileEncoder"):
        register_encoder("registry_test_linear")(torch.nn.Linear)
    with pytest.raises(ValueError, match="already registered"):
        register_encoder("csca")(CSCAEncoder)
    with pytest.raises(ValueError, match="unknown encoder 'CSCA'; valid names: csca, ef, lf, so"):
        make_encoder("CSCA")  # exact names, as in every registry


def test_scenario_path_is_checked_against_the_live_lift_paths() -> None:
    from tactile_core.task import LIFT_PATHS, Scenario, register_lift_path

    with pytest.raises(ValueError, match="unknown path 'registry_test_hop'; valid names: "):
        Scenario("registry_test", ("box",), path="registry_test_hop")

    @register_lift_path("registry_test_hop")
    def hop(start, height_m, steps, rng):
        return start + 0.0 * rng.random((steps, 3))

    try:
        scenario = Scenario("registry_test", ("box",), path="registry_test_hop")
        assert scenario.path == "registry_test_hop"
    finally:
        LIFT_PATHS.remove("registry_test_hop")


def test_one_registry_type_importable_without_the_core() -> None:
    # tactile_core.base.registry re-exports the dependency-free leaf: one class, both names work.
    import doctest

    import tactile_core.base.registry as core_registry
    import tactile_registry

    assert tc.Registry is core_registry.Registry is tactile_registry.Registry
    for module in (tactile_registry, core_registry):
        result = doctest.testmod(module)
        assert result.attempted > 0 and result.failed == 0, module.__name__
    code = (
        "import sys, tactile_registry\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in\n"
        "             {'tactile_core', 'encoders', 'numpy', 'torch'}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"
