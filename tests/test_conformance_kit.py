"""The conformance kit (tactile_core.testing) catches what it claims to catch.

A physics-free stub passes every interface check and fails ``check_backend`` at the first
physics check; a closed-form toy engine passes every check; each variant of the toy that breaks
one law fails exactly that law's check (the kit's "break it once" evidence, kept as tests).
"""

from __future__ import annotations

import ast
import inspect
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stub_backend import StubBackend, ToyPhysicsBackend

import tactile_core as tc
from tactile_core.physics.backend import PROTOCOL_METHODS, PhysicsBackend
from tactile_core.testing import (
    ConformanceError,
    SensorEpisodes,
    backend_checks,
    backend_conformance_test,
    check_backend,
    check_sensor,
    run_backend_check,
    run_sensor_check,
    sensor_checks,
)

ROOT = Path(__file__).resolve().parents[1]


def failed_checks(cls: type) -> set[str]:
    failed = set()
    for name, _ in backend_checks():
        try:
            run_backend_check(cls, name)
        except ConformanceError as err:
            assert err.check == name and name in str(err)
            failed.add(name)
    return failed


def test_stub_passes_the_interface_and_fails_the_physics() -> None:
    for name, _ in backend_checks("interface"):
        run_backend_check(StubBackend, name)
    with pytest.raises(ConformanceError) as caught:
        check_backend(StubBackend)
    first_physics = backend_checks("physics")[0][0]
    assert caught.value.check == first_physics == "free_fall_and_rest"
    message = str(caught.value)
    assert "'free_fall_and_rest'" in message and "measured" in message and "expected" in message
    assert isinstance(caught.value, AssertionError)


def test_the_toy_engine_passes_every_check() -> None:
    assert check_backend(ToyPhysicsBackend) == tuple(name for name, _ in backend_checks())


class NoGravity(ToyPhysicsBackend):
    def gravity(self) -> float:
        return 0.0


class EarthGravity(ToyPhysicsBackend):
    """Ignores SimulationSpec.gravity_mps2."""

    def gravity(self) -> float:
        return 9.81


class SinksThroughFloor(ToyPhysicsBackend):
    """A dropped object goes on through the floor (a contact that misses at speed)."""

    def move_object(self, dt: float) -> None:
        landing = self.fall_speed > 0.3
        super().move_object(dt)
        self.sunk = getattr(self, "sunk", False) or (landing and self.fall_speed == 0.0)
        if self.sunk:
            self.nodes = self.nodes - [0.0, 0.0, 0.02]


class RigidObject(ToyPhysicsBackend):
    def move_object(self, dt: float) -> None:
        super().move_object(dt)
        self.nodes = self.rest + [0.0, 0.0, self.lift]  # the pads pass into it


class WeakPadForce(ToyPhysicsBackend):
    """Reports half the force the jaws push with."""

    def forces(self) -> np.ndarray:
        return 0.5 * super().forces()


class ForceOvershoot(ToyPhysicsBackend):
    """Overshoots the clamp by 30 % on the step that first reaches it."""

    def load(self, scene: tc.SceneSpec) -> None:
        super().load(scene)
        self.spiked, self.spike = False, False

    def step(self, command: tc.GripperCommand) -> None:
        super().step(command)
        self.spike = not self.spiked and bool((super().forces() >= self.force_limit()).any())
        self.spiked = self.spiked or self.spike

    def forces(self) -> np.ndarray:
        return super().forces() * (1.3 if self.spike else 1.0)


class NoSpeedClamp(ToyPhysicsBackend):
    def speed_limit(self) -> float:
        return np.inf


class Slippery(ToyPhysicsBackend):
    hold_force_n = np.inf  # no grip ever holds


class OwnForceCap(ToyPhysicsBackend):
    """Caps the jaw drive at 15 N whatever GripperSpec.force_limit_n says."""

    def force_limit(self) -> float:
        return min(super().force_limit(), 15.0)


class ReloadDrift(ToyPhysicsBackend):
    """After close(), the next load starts the object 1 mm off (a stale engine offset)."""

    def close(self) -> None:
        super().close()
        self.closed = True

    def load(self, scene: tc.SceneSpec) -> None:
        super().load(scene)
        if getattr(self, "closed", False):
            self.rest = self.rest + [1e-3, 0.0, 0.0]
            self.nodes = self.rest.copy()


class Nondeterministic(ToyPhysicsBackend):
    """Contact noise from an unseeded generator while the gripper is lifted."""

    def forces(self) -> np.ndarray:
        lifted = self.tcp[2, 3] > self.scene.gripper_start_pose[2] + 1e-3
        noise = np.random.default_rng().uniform(0.0, 1e-6, 2) if lifted else 0.0
        return super().forces() + noise


class RaisesOnBlowUp(ToyPhysicsBackend):
    def step(self, command: tc.GripperCommand) -> None:
        if self.scene.object.material.youngs_modulus_pa > 1e8:
            raise FloatingPointError("overflow in the stiffness matrix")
        super().step(command)


VARIANTS = {
    NoGravity: "free_fall_and_rest",
    EarthGravity: "free_fall_and_rest",
    SinksThroughFloor: "free_fall_and_rest",
    RigidObject: "squeeze_deforms",
    WeakPadForce: "pad_force_follows_clamp",
    ForceOvershoot: "force_limit_holds",
    NoSpeedClamp: "closing_speed_clamped",
    Slippery: "lift_carries_object",
    OwnForceCap: "full_force_breaks_object",
    ReloadDrift: "load_resets",
    Nondeterministic: "deterministic",
    RaisesOnBlowUp: "divergence_contract",
}


@pytest.mark.parametrize("variant", list(VARIANTS), ids=lambda c: c.__name__)
def test_a_broken_law_fails_exactly_its_check(variant: type) -> None:
    assert failed_checks(variant) == {VARIANTS[variant]}


def test_every_physics_check_has_a_breaking_variant() -> None:
    assert set(VARIANTS.values()) == {name for name, _ in backend_checks("physics")}


def test_failure_messages_say_what_was_measured_against_what() -> None:
    with pytest.raises(ConformanceError, match=r"closing_speed_clamped.*measured 0\.1.*<= 0\.055"):
        run_backend_check(NoSpeedClamp, "closing_speed_clamped")
    with pytest.raises(ConformanceError, match=r"divergence_contract.*FloatingPointError"):
        run_backend_check(RaisesOnBlowUp, "divergence_contract")


def test_backend_exceptions_become_conformance_errors() -> None:
    class Broken(ToyPhysicsBackend):
        def state(self) -> tc.BackendState:
            raise KeyError("no such body")

    with pytest.raises(ConformanceError, match=r"'initial_state'.*raised KeyError"):
        run_backend_check(Broken, "initial_state")


def test_bad_arguments_are_refused_with_the_valid_choices() -> None:
    with pytest.raises(ValueError, match="unknown backend check 'nope'; valid checks: "):
        check_backend(ToyPhysicsBackend, checks=["nope"])
    with pytest.raises(ValueError, match="kind must be one of interface, physics"):
        backend_checks("fast")
    with pytest.raises(ValueError, match="unknown backend 'no_engine'"):
        check_backend("no_engine")
    with pytest.raises(ValueError, match="robot"):
        check_backend(ToyPhysicsBackend, robot="no_robot")


def test_pytest_helper_parametrises_one_test_per_check() -> None:
    test = backend_conformance_test(ToyPhysicsBackend, kind="physics")
    (mark,) = [m for m in test.pytestmark if m.name == "parametrize"]
    assert list(mark.args[1]) == [name for name, _ in backend_checks("physics")]
    test("squeeze_deforms")
    with pytest.raises(ConformanceError, match="squeeze_deforms"):
        backend_conformance_test(RigidObject)("squeeze_deforms")
    assert [name for name, _ in sensor_checks()] == [
        "observations_in_space",
        "deterministic_under_seed",
        "reads_something_in_a_grasp",
    ]


def test_kit_imports_no_engine_and_no_pytest() -> None:
    code = (
        "import sys, tactile_core.testing; "
        "print(sorted(m for m in ('pybullet', 'sapien', 'pytest', 'torch') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_template_defines_every_protocol_method_and_registers_nothing() -> None:
    names_before = set(tc.backend_names())
    from backends import template

    assert set(tc.backend_names()) == names_before
    cls = template.TemplateBackend
    for method in PROTOCOL_METHODS:
        assert callable(getattr(cls, method, None)), method
        assert inspect.getdoc(getattr(cls, method)), f"{method} has no docstring"
    assert isinstance(cls(), PhysicsBackend)
    # Every check the template's docstrings name exists in the kit.
    source = (ROOT / "backends" / "template.py").read_text()
    named = {
        node.value
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.Constant) and isinstance(node.value, str)
    }
    text = " ".join(named)
    for name, _ in backend_checks():
        assert f"``{name}``" in text, f"the template never says which method {name} checks"


def fake_episodes(scripted: list[np.ndarray], again: list[np.ndarray] | None = None):
    """Recorded episodes of the registered ``pad_force`` sensor (key ``pad_force``, (2,)
    float32 N), without running an env."""
    space = gym.spaces.Dict({"pad_force": gym.spaces.Box(0.0, np.inf, (2,), np.float32)})

    def frames(values: list[np.ndarray]) -> tuple[dict[str, np.ndarray], ...]:
        return tuple({"pad_force": np.asarray(v, dtype=np.float32)} for v in values)

    runs = {
        "scripted": frames(scripted),
        "scripted_again": frames(scripted if again is None else again),
        "always_open": frames([[0.0, 0.0]] * 3),
    }
    return SensorEpisodes(backend="fake", space=space, runs=runs)


def test_sensor_checks_catch_each_fault() -> None:
    good = [[0.0, 0.0], [1.0, 1.2], [5.0, 4.8]]
    for name, _ in sensor_checks():
        run_sensor_check(fake_episodes(good), "pad_force", name)
    faults = {
        "observations_in_space": fake_episodes([[0.0, 0.0], [-1.0, 2.0]]),  # negative force
        "deterministic_under_seed": fake_episodes(good, [[0.0, 0.0], [1.0, 1.2], [5.0, 4.9]]),
        "reads_something_in_a_grasp": fake_episodes([[0.0, 0.0]] * 3),
    }
    for check, episodes in faults.items():
        for name, _ in sensor_checks():
            if name == check:
                with pytest.raises(ConformanceError, match=f"'pad_force'.*'{check}'"):
                    run_sensor_check(episodes, "pad_force", name)
            else:
                run_sensor_check(episodes, "pad_force", name)
    nan = fake_episodes([[0.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(ConformanceError, match="non-finite entries: measured 1"):
        run_sensor_check(nan, "pad_force", "observations_in_space")


def test_check_sensor_runs_real_episodes() -> None:
    assert check_sensor("pad_force", backend="sapien") == tuple(n for n, _ in sensor_checks())
    with pytest.raises(ValueError, match="unknown sensor 'nope'; valid names: "):
        check_sensor("nope", backend="sapien")
