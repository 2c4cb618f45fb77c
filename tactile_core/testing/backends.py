"""Run the backend checks: all at once (:func:`check_backend`), one by name
(:func:`run_backend_check`) or as a parametrised pytest test (:func:`backend_conformance_test`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from tactile_core.physics.backend import PhysicsBackend, backend_class
from tactile_core.specs import ObjectSpec, RobotSpec
from tactile_core.testing import interface, physics
from tactile_core.testing.common import CheckSetup, ConformanceError

BackendCheckFn = Callable[[PhysicsBackend, CheckSetup], None]
CHECK_KINDS: tuple[str, ...] = ("interface", "physics")


@dataclass(frozen=True)
class BackendCheck:
    """One named check: ``fn(backend, setup)`` raises :class:`ConformanceError` on failure."""

    name: str
    fn: BackendCheckFn
    kind: str
    """``"interface"`` or ``"physics"``."""

    def __post_init__(self) -> None:
        if self.kind not in CHECK_KINDS:
            raise ValueError(f"kind must be one of {', '.join(CHECK_KINDS)}, got {self.kind!r}")


# Interface checks first: a physics failure on a backend that already misreports its frames
# would only confuse. Within physics, gravity first: it needs nothing else to work.
BACKEND_CHECKS: tuple[BackendCheck, ...] = tuple(
    BackendCheck(fn.__name__, fn, kind)
    for kind, fns in (
        (
            "interface",
            (
                interface.protocol_methods,
                interface.initial_state,
                interface.time_and_copies,
                interface.jaws_follow_speed_in_free_air,
                interface.object_rests_stably,
                interface.squeeze_and_hold,
            ),
        ),
        (
            "physics",
            (
                physics.free_fall_and_rest,
                physics.squeeze_deforms,
                physics.pad_force_follows_clamp,
                physics.force_limit_holds,
                physics.closing_speed_clamped,
                physics.lift_carries_object,
                physics.full_force_breaks_object,
                physics.load_resets,
                physics.deterministic,
                physics.divergence_contract,
            ),
        ),
    )
    for fn in fns
)


def backend_checks(kind: str | None = None) -> tuple[tuple[str, BackendCheckFn], ...]:
    """``(name, fn)`` of every backend check in running order, or of one ``kind``
    (``"interface"`` or ``"physics"``)."""
    if kind is not None and kind not in CHECK_KINDS:
        raise ValueError(f"kind must be one of {', '.join(CHECK_KINDS)} or None, got {kind!r}")
    return tuple((c.name, c.fn) for c in BACKEND_CHECKS if kind is None or c.kind == kind)


def _resolve(backend: str | type[PhysicsBackend]) -> tuple[type[PhysicsBackend], str]:
    if isinstance(backend, str):
        return backend_class(backend), f"backend {backend!r}"
    if isinstance(backend, type):
        return backend, f"backend class {backend.__name__}"
    raise ValueError(
        f"backend must be a registered name or a PhysicsBackend class, got "
        f"{type(backend).__name__} {backend!r}"
    )


def _check_named(name: str) -> BackendCheck:
    for check in BACKEND_CHECKS:
        if check.name == name:
            return check
    valid = ", ".join(c.name for c in BACKEND_CHECKS)
    raise ValueError(f"unknown backend check {name!r}; valid checks: {valid}")


def run_backend_check(
    backend: str | type[PhysicsBackend],
    check: str,
    *,
    robot: str | RobotSpec = "floating_2f85",
    squeeze_object: str | ObjectSpec = "cylinder",
    rest_object: str | ObjectSpec = "box",
) -> None:
    """Run one check by name on a fresh instance of ``backend`` (closed afterwards); raises
    :class:`ConformanceError` naming the check, also for any exception the backend raises."""
    cls, subject = _resolve(backend)
    entry = _check_named(check)
    setup = CheckSetup.of(robot, squeeze_object, rest_object)
    try:
        instance = cls()
    except Exception as err:
        raise ConformanceError(
            f"{cls.__name__}() raised {type(err).__name__}: {err}", entry.name, subject
        ) from err
    try:
        entry.fn(instance, setup)
    except ConformanceError as err:
        raise ConformanceError(err.detail, entry.name, subject) from err
    except Exception as err:
        raise ConformanceError(
            f"the backend raised {type(err).__name__}: {err}", entry.name, subject
        ) from err
    finally:
        try:
            instance.close()
        except Exception:
            pass  # a failed check may leave nothing to close; its own error is the report


def check_backend(
    backend: str | type[PhysicsBackend],
    *,
    robot: str | RobotSpec = "floating_2f85",
    squeeze_object: str | ObjectSpec = "cylinder",
    rest_object: str | ObjectSpec = "box",
    checks: Sequence[str] | None = None,
) -> tuple[str, ...]:
    """Run every backend check (or those named in ``checks``) in order, as gymnasium's
    ``check_env`` does for envs; returns the names run. The first failure raises
    :class:`ConformanceError` naming the check and what was measured against what was
    expected. ``backend`` is a registered name (resolved by ``backend_class``) or a class."""
    _resolve(backend)  # a bad backend is refused before any check runs
    names = [c.name for c in BACKEND_CHECKS] if checks is None else list(checks)
    for name in names:
        _check_named(name)
    for name in names:
        run_backend_check(
            backend, name, robot=robot, squeeze_object=squeeze_object, rest_object=rest_object
        )
    return tuple(names)


def backend_conformance_test(
    backend: str | type[PhysicsBackend], *, kind: str | None = None, **setup: Any
) -> Callable[[str], None]:
    """A pytest test parametrised over every check (or those of ``kind``), one test per
    check, for a third party's test file::

        from tactile_core.testing import backend_conformance_test
        test_myengine = backend_conformance_test("myengine")

    ``setup`` takes :func:`check_backend`'s ``robot``, ``squeeze_object``, ``rest_object``.
    Imports pytest only when called."""
    import pytest

    names = [name for name, _ in backend_checks(kind)]

    @pytest.mark.parametrize("check", names, ids=names)
    def test_backend_conformance(check: str) -> None:
        run_backend_check(backend, check, **setup)

    return test_backend_conformance
