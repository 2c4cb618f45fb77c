"""Evaluation scenarios: which objects appear and how the arm lifts.

A :class:`Scenario` takes its objects from configuration: a tuple of registered names and
object specs, or a selector, a callable ``(robot) -> names`` resolved against the live
``OBJECTS`` registry when an env is built (so objects registered before ``gym.make`` join
it). Built in:

- ``basic``, ``random_move``: the two training objects, lifted straight / along a zig-zag;
- ``more_objects``: every registered object that the robot can grasp
  (:class:`~tactile_core.scene.placement.GraspLimits`) and that belongs to no group;
- ``novel_shapes``: the ``"everyday"`` group: objects registered with
  ``ObjectSpec(group="everyday")``, and the names in ``tactile_core.scene.shapes.NOVEL_SHAPES``
  where that module defines it.

Register a new scenario with :func:`register_scenario`::

    register_scenario("mine", ("box", "my_object"), path="zigzag")

    @register_scenario("heavy", path="straight")
    def heavy(robot):
        return [n for n in OBJECTS if OBJECTS.get(n).mass_kg >= 1.0]

and a new lift path with ``@register_lift_path("name")`` on a function
``(start, height_m, steps, rng) -> (steps, 3) TCP positions``.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactile_core.base.registry import ENTRY_POINT_PREFIX, Registry, require_named
from tactile_core.base.validation import require_name, require_names
from tactile_core.scene.catalogue import OBJECTS, TRAIN_OBJECTS
from tactile_core.scene.placement import grasp_limits
from tactile_core.specs import ObjectSpec, RobotSpec
from tactile_core.task.paths import straight_lift, zigzag_lift

LiftPath = Callable[[NDArray[np.float64], float, int, np.random.Generator], NDArray[np.float64]]
"""``(start, height_m, steps, rng) -> (steps, 3)``: the TCP position of every lift step."""
ObjectSelector = Callable[[RobotSpec], Iterable[str]]
"""``(robot) -> object names``: a scenario's objects, chosen from the live registry."""


def _require_callable(name: str, fn: object) -> None:
    if not callable(fn):
        raise ValueError(f"lift path {name!r} must be a callable, got {fn!r}")


LIFT_PATHS: Registry[LiftPath] = Registry(
    "lift path", group=ENTRY_POINT_PREFIX + "lift_paths", check=_require_callable
)
"""Lift paths by name; :attr:`Scenario.path` names one. Also filled by the
``tactile_grasp.lift_paths`` entry points of installed distributions (the function)."""


def register_lift_path(name: str, *, overwrite: bool = False) -> Callable[[LiftPath], LiftPath]:
    """Decorator: ``@register_lift_path("spiral")`` makes ``Scenario(..., path="spiral")``."""

    def decorator(fn: LiftPath) -> LiftPath:
        LIFT_PATHS.add(name, fn, overwrite=overwrite)
        return fn

    return decorator


@register_lift_path("straight")
def _straight(
    start: NDArray[np.float64], height_m: float, steps: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    return straight_lift(start, height_m, steps)


LIFT_PATHS.add("zigzag", zigzag_lift)

GROUP_SOURCES: dict[str, tuple[str, str]] = {
    "everyday": ("tactile_core.scene.shapes", "NOVEL_SHAPES")
}
"""Groups that a module may also list by name: group -> (module, tuple attribute). Read
lazily, so a module that does not exist (yet) lists nothing."""


def _listed_in_group(group: str) -> tuple[str, ...]:
    source = GROUP_SOURCES.get(group)
    if source is None or importlib.util.find_spec(source[0]) is None:
        return ()
    names = getattr(importlib.import_module(source[0]), source[1], ())
    return require_names(f"{source[0]}.{source[1]}", names)


def object_group(name: str, spec: ObjectSpec | None = None) -> str | None:
    """The group of registered object ``name``: its spec's ``group``, else a group whose
    module lists it (:data:`GROUP_SOURCES`), else None."""
    spec = OBJECTS.get(name) if spec is None else spec
    if spec.group is not None:
        return spec.group
    return next((g for g in GROUP_SOURCES if name in _listed_in_group(g)), None)


def group_members(group: str) -> tuple[str, ...]:
    """Registered objects in ``group`` (sorted): by their spec's ``group`` or listed by the
    group's module (a listed name that is not registered is refused)."""
    listed = _listed_in_group(group)
    for name in listed:
        OBJECTS.get(name)  # raises ValueError listing the valid names
    tagged = [n for n in OBJECTS.names() if OBJECTS.get(n).group == group]
    return tuple(sorted(set(listed) | set(tagged)))


@dataclass(frozen=True)
class InGroup:
    """Selector: the registered objects of one group (:func:`group_members`)."""

    group: str

    def __call__(self, robot: RobotSpec) -> tuple[str, ...]:
        return group_members(self.group)


@dataclass(frozen=True)
class Graspable:
    """Selector: every registered object that the robot can grasp, in name order; objects
    in a group are left to their group's scenario unless ``include_grouped``."""

    include_grouped: bool = False

    def __call__(self, robot: RobotSpec) -> tuple[str, ...]:
        limits = grasp_limits(robot)
        return tuple(
            name
            for name in OBJECTS.names()
            if limits.can_grasp(OBJECTS.get(name))
            and (self.include_grouped or object_group(name) is None)
        )


@dataclass(frozen=True)
class Scenario:
    """Objects drawn uniformly per episode, and the lift path kind."""

    name: str
    objects: tuple[str | ObjectSpec, ...] | ObjectSelector
    """Registered object names or object specs (each used as a registered one is), or a
    selector ``(robot) -> names`` resolved when the env is built (:meth:`object_entries`)."""
    path: str = "straight"
    """A registered lift path (:data:`LIFT_PATHS`): ``"straight"`` (vertical lift),
    ``"zigzag"`` (three random way points, random goal), or one of your own."""
    variation: str | None = None
    """A level of :data:`tactile_core.scene.variation.VARIATIONS` every episode of the scenario
    varies by at least (its ranges joined with the env's ``variation``), or None."""

    def __post_init__(self) -> None:
        require_name("name", self.name)
        if self.variation is not None:
            from tactile_core.scene.variation import VARIATIONS

            VARIATIONS.get(self.variation)  # raises ValueError listing the valid names
        if not callable(self.objects):
            if isinstance(self.objects, str | bytes) or not isinstance(self.objects, Iterable):
                raise ValueError(
                    f"objects must be a sequence of object names or ObjectSpecs, got "
                    f"{type(self.objects).__name__} {self.objects!r}"
                )
            objects = tuple(self.objects)
            if not objects:
                raise ValueError("objects must name at least one registered object")
            for i, obj in enumerate(objects):
                if not isinstance(obj, ObjectSpec):
                    require_name(f"objects[{i}]", obj)
                    OBJECTS.get(obj)  # raises ValueError listing the valid names
            object.__setattr__(self, "objects", objects)
        # Checked against the live registry (entry points by name, imported only when the
        # path is drawn), so a path registered or installed later is accepted.
        if self.path not in LIFT_PATHS:
            raise ValueError(
                f"unknown path {self.path!r}; valid names: {', '.join(LIFT_PATHS.names())} "
                f"(the lift paths of LIFT_PATHS)"
            )

    def object_names(self, robot: RobotSpec | None = None) -> tuple[str, ...]:
        """The names of :meth:`object_entries` (a spec's ``name``)."""
        return tuple(o.name if isinstance(o, ObjectSpec) else o for o in self.object_entries(robot))

    def object_entries(self, robot: RobotSpec | None = None) -> tuple[str | ObjectSpec, ...]:
        """The scenario's objects now: the names and specs given, or what the selector picks
        for ``robot`` (the default floating gripper if None); each name must be registered."""
        names: tuple[str | ObjectSpec, ...]
        if not callable(self.objects):
            names = self.objects
        else:
            if robot is None:
                from tactile_core.scene.catalogue import ROBOTS

                robot = ROBOTS.get("floating_2f85")
            names = require_names(f"objects of scenario {self.name!r}", self.objects(robot))
        if not names:
            raise ValueError(
                f"scenario {self.name!r} selects no objects for robot "
                f"{getattr(robot, 'name', None)!r} from the registered ones: "
                f"{', '.join(OBJECTS.names())}"
            )
        for obj in names:
            if not isinstance(obj, ObjectSpec):
                OBJECTS.get(obj)
        return names

    def draw_object(self, rng: np.random.Generator, names: tuple[str, ...] | None = None) -> str:
        """One object, uniformly, from ``names`` (default: :meth:`object_names`)."""
        names = self.object_names() if names is None else names
        return names[int(rng.integers(len(names)))]

    def lift_path(
        self, start: NDArray[np.float64], height_m: float, steps: int, rng: np.random.Generator
    ) -> NDArray[np.float64]:
        path = np.asarray(LIFT_PATHS.get(self.path)(start, height_m, steps, rng), dtype=float)
        if path.shape != (steps, 3) or not np.isfinite(path).all():
            raise ValueError(
                f"lift path {self.path!r} must return {steps} finite TCP positions, shape "
                f"({steps}, 3); got shape {path.shape}"
            )
        return path


SCENARIOS: Registry[Scenario] = Registry(
    "scenario",
    Scenario,
    group=ENTRY_POINT_PREFIX + "scenarios",
    check=require_named("scenario"),
)
"""Scenarios by name: :func:`register_scenario` and the ``tactile_grasp.scenarios`` entry
points of installed distributions (a :class:`Scenario`, or a module that registers it)."""


def register_scenario(
    name: str,
    objects: Iterable[str] | ObjectSelector | None = None,
    path: str = "straight",
    *,
    overwrite: bool = False,
) -> Scenario | Callable[[ObjectSelector], ObjectSelector]:
    """Register scenario ``name``, so ``gym.make(..., scenario=name)`` runs it.

    With ``objects`` (names, or a selector) it registers at once and returns the
    :class:`Scenario`; without, it is a decorator for a selector function ``(robot) -> names``,
    which it returns unchanged.
    """

    def decorator(selector: ObjectSelector) -> ObjectSelector:
        if not callable(selector):
            raise ValueError(f"@register_scenario({name!r}) decorates a callable (robot) -> names")
        SCENARIOS.add(name, Scenario(name, selector, path), overwrite=overwrite)
        return selector

    if objects is None:
        return decorator
    chosen = objects if callable(objects) else tuple(objects)
    scenario = Scenario(name, chosen, path)
    SCENARIOS.add(name, scenario, overwrite=overwrite)
    return scenario


register_scenario("basic", TRAIN_OBJECTS, "straight")
register_scenario("random_move", TRAIN_OBJECTS, "zigzag")
register_scenario("more_objects", Graspable(), "straight")
register_scenario("novel_shapes", InGroup("everyday"), "straight")
# Not one of the paper's: the catalogue's objects, each episode of a drawn size, stiffness,
# mass and burst force, so that no fixed squeeze holds most episodes (docs/scenarios.md).
SCENARIOS.add("varied", Scenario("varied", Graspable(), "straight", variation="varied"))
