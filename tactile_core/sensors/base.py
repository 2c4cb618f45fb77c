"""The sensor interface: specs, the ``Sensor`` protocol, the registry and how a set is built.

A sensor turns what every backend reports (:class:`tactile_core.physics.backend.BackendState` plus
the scene geometry bound at reset) into one observation array. It never calls a physics engine, so
one sensor model runs on every backend.

Life cycle, driven by the env:

1. ``SensorClass(spec, context)``: once, when the env is built (``context`` carries the image
   size, the renderer, the robot and a seed);
2. ``bind(scene)``: after every ``reset()`` loads a fresh scene (object mesh, robot visuals,
   link names);
3. ``reset()``: at the start of every episode, after ``bind`` (sensors with memory clear it);
4. ``observe(state)``: after ``reset`` and after every step; returns an array inside
   ``observation_space``.

A sensor is attached to the gel pads (``"pads"``, ``"left_pad"``, ``"right_pad"``), to a robot
link (``"link:NAME"``) or to the world (``"world"``); which of these a sensor accepts is its
class's ``attachments``.

Adding one (see ``tactile_core/sensors/template.py``)::

    @dataclass(frozen=True)
    class MySpec(SensorSpec):
        key: str = "mine"

    @register_sensor("mine")
    class MySensor(SensorBase):
        spec_type = MySpec
        ...
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.registry import ENTRY_POINT_PREFIX, Registry
from tactile_core.base.validation import require_int_range
from tactile_core.meshing import TetMesh
from tactile_core.physics.backend import BackendState
from tactile_core.sensing.surface import SensingSurface, sensing_surface
from tactile_core.specs import ObjectSpec, RobotSpec

PAD_ATTACHMENTS: tuple[str, ...] = ("pads", "left_pad", "right_pad")
"""Attachments of gel-pad sensors: both pads side by side (left half = left pad), or one."""
WORLD = "world"
LINK_PREFIX = "link:"


def _is_identifier(key: object) -> bool:
    return isinstance(key, str) and key.isidentifier()


@dataclass(frozen=True)
class SensorSpec:
    """Base of every sensor's frozen spec.

    Subclasses add their own fields (with units in the names) and validate them in
    ``__post_init__`` after calling ``super().__post_init__()``.
    """

    key: str = ""
    """Observation key (a Python identifier); unique within an env."""
    attach_to: str = WORLD
    """``"pads"``, ``"left_pad"``, ``"right_pad"``, ``"link:NAME"`` or ``"world"``; the
    sensor class says which it accepts."""

    def __post_init__(self) -> None:
        if not _is_identifier(self.key):
            raise ValueError(
                f"{type(self).__name__}.key must be a non-empty identifier, got {self.key!r}"
            )
        if not isinstance(self.attach_to, str) or not (
            self.attach_to in (*PAD_ATTACHMENTS, WORLD)
            or (self.attach_to.startswith(LINK_PREFIX) and len(self.attach_to) > len(LINK_PREFIX))
        ):
            raise ValueError(
                f"{type(self).__name__}.attach_to must be one of "
                f"{', '.join((*PAD_ATTACHMENTS, WORLD))} or 'link:NAME', got {self.attach_to!r}"
            )

    def resolved(self: S, context: SensorContext) -> S:
        """This spec with anything left to the robot filled in (e.g. a gel pad's size read
        from the robot's file), checked against it; the default has nothing to fill."""
        return self

    @property
    def link(self) -> str | None:
        """The robot link named by ``attach_to = "link:NAME"``, else None."""
        if self.attach_to.startswith(LINK_PREFIX):
            return self.attach_to[len(LINK_PREFIX) :]
        return None


@dataclass(frozen=True)
class SensorContext:
    """What a sensor may depend on when it is built (before any scene is loaded)."""

    image_size_px: int = 128
    """The env's image size: image sensors whose spec leaves their size unset use it."""
    renderer: str = "numpy"
    """Renderer name for geometry rasterisation (see :mod:`tactile_core.sensing.render`)."""
    robot: RobotSpec | None = None
    """The robot the env drives (pad geometry, stroke, link names)."""
    link_names: tuple[str, ...] = ()
    """Links of the robot description (engine-free, read from its URDF), for early checks."""
    seed: int | None = None
    """Seed of the sensor's own noise generator, if it has one."""

    def __post_init__(self) -> None:
        require_int_range("image_size_px", self.image_size_px, 16, 1024)


class StateCache:
    """Results computed from one :class:`BackendState`, shared by the sensors of a scene.

    Sensors that need the same intermediate (the same camera's surface, the same pad's depth)
    compute it once per state: the first asks, the rest reuse. It holds one state at a time.
    """

    def __init__(self) -> None:
        self._state: BackendState | None = None
        self._values: dict[Hashable, Any] = {}

    def get(self, state: BackendState, key: Hashable, compute: Callable[[], Any]) -> Any:
        """``compute()`` for ``state`` under ``key``, computed at most once per state."""
        if state is not self._state:
            self._state, self._values = state, {}
        if key not in self._values:
            self._values[key] = compute()
        return self._values[key]


@dataclass(frozen=True)
class SceneGeometry:
    """The geometry of a freshly loaded scene, constant over an episode (what ``bind`` gets)."""

    object: ObjectSpec
    object_faces: NDArray[np.int64]
    """(F, 3) triangles of the object surface that sensors render (outward normals), indexing
    the rows of :meth:`object_surface_vertices`: those of ``sensing_surface`` when it is set,
    else ``BackendState.object_vertices`` directly."""
    robot_vertices_local: NDArray[np.float64]
    """(V, 3) robot visual vertices, each in the frame of its link."""
    robot_faces: NDArray[np.int64]
    """(G, 3) robot visual triangles indexing ``robot_vertices_local``."""
    robot_vertex_links: NDArray[np.int64]
    """(V,) row of ``BackendState.link_poses`` that moves each robot vertex."""
    link_names: tuple[str, ...]
    """Name of every row of ``BackendState.link_poses``."""
    robot: RobotSpec | None = None
    sensing_surface: SensingSurface | None = None
    """The object's sensing surface (:mod:`tactile_core.sensing.surface`), whose ``faces``
    are ``object_faces``: how its vertices follow the reported nodes. None (hand-made scenes):
    ``object_faces`` index the nodes themselves."""
    object_mesh: TetMesh | None = None
    """The rest tetrahedral mesh whose nodes the backend reports, in which coarser surfaces
    for sensors that resolve less (:meth:`object_surface`) are embedded; None: none are."""
    cache: StateCache = field(default_factory=StateCache, compare=False, repr=False)
    """Per-state results shared by the sensors bound to this scene."""
    _coarser: dict[float, SensingSurface] = field(
        default_factory=dict, init=False, compare=False, repr=False
    )

    def __post_init__(self) -> None:
        surface = self.sensing_surface
        if surface is not None and not (
            self.object_faces is surface.faces or np.array_equal(self.object_faces, surface.faces)
        ):
            raise ValueError("SceneGeometry.object_faces must be sensing_surface.faces")

    def object_surface_vertices(self, state: BackendState) -> NDArray[np.float64]:
        """(V, 3) world positions of the vertices that ``object_faces`` index, for ``state``:
        the sensing surface moved with ``state.object_vertices`` (computed once per state,
        shared by every sensor of the scene), or those nodes themselves."""
        return self.object_surface(state)[0]

    def surface_at(self, resolution_m: float | None) -> SensingSurface | None:
        """The object's surface for a sensor that needs detail only down to ``resolution_m``
        (m): the same true shape at that edge length, embedded in ``object_mesh`` the same
        way (built once per scene), when that is coarser than ``sensing_surface``; else
        ``sensing_surface`` itself (also for ``None``, a hand-made scene, or the tetrahedral
        boundary, which stays bit for bit what it was)."""
        own = self.sensing_surface
        if (
            resolution_m is None
            or own is None
            or own.resolution_m is None
            or self.object_mesh is None
            or resolution_m <= own.resolution_m
        ):
            return own
        surface = self._coarser.get(resolution_m)
        if surface is None:
            spec = replace(self.object, sensing_resolution_m=resolution_m)
            surface = self._coarser[resolution_m] = sensing_surface(spec, self.object_mesh)
        return surface

    def object_surface(
        self, state: BackendState, resolution_m: float | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """(V, 3) world vertices for ``state`` and (F, 3) faces of the object surface at
        :meth:`surface_at` ``(resolution_m)``; the vertices are computed once per state."""
        surface = self.surface_at(resolution_m)
        if surface is None:
            return state.object_vertices, self.object_faces
        key = ("object_surface_vertices", surface.resolution_m)
        vertices = self.cache.get(state, key, lambda: surface.vertices(state.object_vertices))
        return vertices, surface.faces

    def link_index(self, name: str) -> int:
        """Row of ``link_poses`` of the link ``name``; ValueError naming the robot if absent."""
        if name not in self.link_names:
            robot = self.robot.name if self.robot is not None else "the robot"
            raise ValueError(
                f"link {name!r} is not a link of robot {robot!r}; its links: "
                f"{', '.join(self.link_names)}"
            )
        return self.link_names.index(name)

    def robot_world_vertices(self, state: BackendState) -> NDArray[np.float64]:
        """Robot visual vertices posed by ``state.link_poses`` (world)."""
        poses = state.link_poses[self.robot_vertex_links]
        return (
            np.einsum("nij,nj->ni", poses[:, :3, :3], self.robot_vertices_local) + poses[:, :3, 3]
        )


@runtime_checkable
class Sensor(Protocol):
    """One observation: built from a spec, bound to each scene, observing backend states."""

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None: ...

    @property
    def spec(self) -> SensorSpec: ...

    @property
    def key(self) -> str: ...

    @property
    def observation_space(self) -> gym.spaces.Space: ...

    def bind(self, scene: SceneGeometry) -> None: ...

    def reset(self) -> None: ...

    def observe(self, state: BackendState) -> NDArray[Any]: ...

    def close(self) -> None: ...


S = TypeVar("S", bound=SensorSpec)


class SensorBase:
    """Convenience base: stores the spec and context, checks the attachment, no-op hooks.

    Subclasses set ``spec_type`` and ``attachments`` and implement ``observation_space`` and
    ``observe``; they override ``bind``/``reset`` when they need the scene or keep memory.
    """

    spec_type: ClassVar[type[SensorSpec]] = SensorSpec
    attachments: ClassVar[tuple[str, ...]] = (WORLD,)
    """Accepted ``attach_to`` values; ``"link:"`` accepts every ``"link:NAME"``."""

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        if not isinstance(spec, self.spec_type):
            raise ValueError(
                f"{type(self).__name__} needs a {self.spec_type.__name__}, "
                f"got {type(spec).__name__}"
            )
        spec = spec.resolved(context)
        kind = LINK_PREFIX if spec.link is not None else spec.attach_to
        if kind not in self.attachments:
            allowed = ", ".join(a + "NAME" if a == LINK_PREFIX else a for a in self.attachments)
            raise ValueError(
                f"{type(spec).__name__}.attach_to={spec.attach_to!r} is not accepted by "
                f"{type(self).__name__}; allowed: {allowed}"
            )
        if spec.link is not None and context.link_names and spec.link not in context.link_names:
            robot = context.robot.name if context.robot is not None else "the robot"
            raise ValueError(
                f"{type(spec).__name__}.attach_to names link {spec.link!r}, which robot "
                f"{robot!r} does not have; its links: {', '.join(context.link_names)}"
            )
        self.spec = spec
        self.context = context
        self.scene: SceneGeometry | None = None

    @property
    def key(self) -> str:
        return self.spec.key

    @property
    def observation_space(self) -> gym.spaces.Space:
        raise NotImplementedError

    def bind(self, scene: SceneGeometry) -> None:
        if self.spec.link is not None:
            scene.link_index(self.spec.link)  # fails early, naming the link and the robot
        self.scene = scene

    def reset(self) -> None:
        """No memory by default."""

    def observe(self, state: BackendState) -> NDArray[Any]:
        raise NotImplementedError

    def close(self) -> None:
        """Nothing to release by default."""

    def _bound(self) -> SceneGeometry:
        if self.scene is None:
            raise RuntimeError(f"{type(self).__name__}: bind() a scene before observe()")
        return self.scene


@dataclass(frozen=True)
class SensorEntry:
    """A registered sensor: its class and the spec that its registered name stands for."""

    sensor_class: type[Sensor]
    default_spec: SensorSpec


def sensor_entry(name: str, cls: Any, spec: SensorSpec | None = None) -> SensorEntry:
    """The :class:`SensorEntry` that registers sensor class ``cls`` as ``name``, checked:
    ``spec`` is the default spec the name stands for (``cls.spec_type()`` if omitted)."""
    spec_type = getattr(cls, "spec_type", None)
    if not (isinstance(spec_type, type) and issubclass(spec_type, SensorSpec)):
        raise ValueError(
            f"register_sensor({name!r}): {getattr(cls, '__name__', cls)!r} needs a "
            f"spec_type class attribute that is a SensorSpec subclass"
        )
    for method in ("observe", "bind", "reset", "close"):
        if not callable(getattr(cls, method, None)):
            raise ValueError(f"register_sensor({name!r}): {cls.__name__} lacks {method}()")
    default = spec_type() if spec is None else spec
    if not isinstance(default, spec_type):
        raise ValueError(
            f"register_sensor({name!r}): spec must be a {spec_type.__name__}, "
            f"got {type(default).__name__}"
        )
    return SensorEntry(cls, default)


def _adapt_sensor(name: str, loaded: Any) -> SensorEntry:
    # An entry point may name a SensorEntry or, more simply, the sensor class itself.
    return loaded if isinstance(loaded, SensorEntry) else sensor_entry(name, loaded)


def _one_class_per_spec_type(name: str, entry: SensorEntry) -> None:
    # Only loaded entries are compared: a sensor not imported yet cannot share the class.
    spec_type: type = getattr(entry.sensor_class, "spec_type", SensorSpec)
    for other in SENSORS.loaded_names():
        taken = SENSORS.get(other).sensor_class
        if (
            other != name
            and taken is not entry.sensor_class
            and getattr(taken, "spec_type", None) is spec_type
        ):
            raise ValueError(
                f"register_sensor({name!r}): {spec_type.__name__} already belongs to "
                f"{taken.__name__} (registered as {other!r})"
            )


SENSORS: Registry[SensorEntry] = Registry(
    "sensor",
    SensorEntry,
    group=ENTRY_POINT_PREFIX + "sensors",
    adapt=_adapt_sensor,
    check=_one_class_per_spec_type,
)
"""Registered sensors by name; ``env(sensors=("name", ...))`` uses their default specs. Filled
by ``@register_sensor`` and by the ``tactile_grasp.sensors`` entry points of installed
distributions (a sensor class or a :class:`SensorEntry`)."""


def register_sensor(
    name: str, spec: SensorSpec | None = None, *, overwrite: bool = False
) -> Callable[[type[Any]], type[Any]]:
    """Class decorator: ``@register_sensor("mine")`` makes ``sensors=("mine",)`` work.

    ``spec`` is the default spec that the name stands for (``cls.spec_type()`` if omitted);
    one class may be registered under several names with different specs (e.g. a scene and a
    wrist camera).
    """

    def decorator(cls: type[Any]) -> type[Any]:
        SENSORS.add(name, sensor_entry(name, cls, spec), overwrite=overwrite)
        return cls

    return decorator


def sensor_names() -> list[str]:
    """Every registered sensor name."""
    return SENSORS.names()


def sensor_names_with_distinct_keys() -> list[str]:
    """Every registered sensor whose default key no earlier name has taken: the largest set
    of registered names that one env can observe together."""
    names, keys = [], set()
    for name in sensor_names():
        key = SENSORS.get(name).default_spec.key
        if key not in keys:
            names.append(name)
            keys.add(key)
    return names


def resolve_spec(item: str | SensorSpec) -> SensorSpec:
    """A spec from a registered name (its default spec) or a spec (returned as is)."""
    if isinstance(item, SensorSpec):
        return item
    if isinstance(item, str):
        sensor_names()  # plugins registered before the lookup, so the error lists them
        return SENSORS.get(item).default_spec
    raise ValueError(
        f"sensors entries must be registered names or SensorSpec instances, got {item!r}"
    )


def sensor_class_for(spec: SensorSpec) -> type[Sensor]:
    """The registered class that builds sensors from specs of ``type(spec)``."""
    # A spec's class is imported, so its sensor is normally loaded: look there first, and
    # import the other lazy sensors only if none takes it.
    for names in (SENSORS.loaded_names(), SENSORS.names()):
        for name in names:
            entry = SENSORS.get(name)
            if getattr(entry.sensor_class, "spec_type", None) is type(spec):
                return entry.sensor_class
    raise ValueError(
        f"no registered sensor takes a {type(spec).__name__}; registered sensors: "
        f"{', '.join(SENSORS.names())}"
    )


def build_sensors(items: Iterable[str | SensorSpec], context: SensorContext) -> list[Sensor]:
    """Build a sensor set; refuses an empty set and two sensors with one key."""
    specs = [resolve_spec(item).resolved(context) for item in items]
    if not specs:
        raise ValueError("sensors must name at least one sensor")
    seen: dict[str, SensorSpec] = {}
    for spec in specs:
        if spec.key in seen:
            raise ValueError(
                f"two sensors share the observation key {spec.key!r} "
                f"({type(seen[spec.key]).__name__} and {type(spec).__name__}); "
                f"give one of them another key"
            )
        seen[spec.key] = spec
    return [sensor_class_for(spec)(spec, context) for spec in specs]


def spaces_of(sensors: Sequence[Sensor]) -> gym.spaces.Dict:
    """The Dict observation space of a sensor set (gymnasium sorts its keys)."""
    return gym.spaces.Dict({s.key: s.observation_space for s in sensors})
