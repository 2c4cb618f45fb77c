"""Per-episode variation of the object: start pose and material, drawn at ``reset``.

A :class:`VariationSpec` holds one ``(low, high)`` range per quantity; ``reset`` draws each
value uniformly from the episode's seeded RNG and applies it through the specs the backends
already load (``dataclasses.replace`` on the :class:`~tactile_core.specs.ObjectSpec`'s
``material``, ``mass_kg`` and ``size_m``, and the :class:`~tactile_core.specs.SceneSpec`'s
``object_position_m`` / ``object_yaw_rad``), so every backend varies the same way without
backend code. Field names follow the fields they change; material, mass and size ranges are
*relative*: a draw u gives ``value * (1 + u)``. A size draw scales all three extents of the
object's bounding box (a new geometry: the env meshes it and grasps it at its new mid-height).

Three named levels (:data:`VARIATIONS`):

- ``trial``: a few percent (+-0.5 mm across and +-3 mm along the pads, +-3 deg, +-5%
  stiffness, friction and mass), for
  evaluation: 20 seeded trials are 20 different episodes, each reproducible from its seed;
- ``domain_randomization``: +-20% material and mass, +-2 / +-5 mm, +-5 deg, for training.
- ``varied``: the ``varied`` scenario's: ``trial``'s pose and friction ranges, and +-10% size,
  +-30% stiffness, +-20% mass and +-20% burst force, so that no fixed squeeze holds most
  episodes (docs/scenarios.md).

An all-zero spec (and ``variation=None``) draws nothing from the RNG, so episodes are
bit-identical to an env without variation (the paper's ``basic``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from tactile_core.base.registry import Registry, require_named
from tactile_core.base.validation import require_vector, spec_from_mapping
from tactile_core.specs import ObjectSpec

Range = tuple[float, float]

RANGE_LIMITS: dict[str, Range] = {
    "object_x_m": (-0.02, 0.02),
    "object_y_m": (-0.02, 0.02),
    "object_yaw_rad": (-math.pi / 4, math.pi / 4),
    "youngs_modulus_rel": (-0.9, 9.0),
    "friction_rel": (-1.0, 9.0),
    "mass_rel": (-0.9, 9.0),
    "size_rel": (-0.3, 0.3),
    "burst_force_rel": (-0.9, 9.0),
}
"""Bounds of each range: beyond them the task changes (the object leaves the pads at 2 cm, a
box turned 45 deg is another width) or a value reaches 0 (mass and stiffness must stay > 0,
friction may; an object scaled by more than 30% leaves the catalogue's grasp range)."""

_LATER_FIELDS: tuple[str, ...] = ("size_rel", "burst_force_rel")
"""Ranges drawn after the others, and only when one of them is non-zero, so that a spec
without them draws exactly what it drew before they existed."""


@dataclass(frozen=True)
class VariationSpec:
    """Ranges a ``reset`` draws from, uniformly; each ``(low, high)`` with low <= high."""

    name: str = "custom"
    """Label reported in ``info["variation"]``."""
    object_x_m: Range = (0.0, 0.0)
    """Offset of the object's rest position along x, the gripper's closing axis (m): the
    first pad then touches early and pushes the object, so this is the hard direction."""
    object_y_m: Range = (0.0, 0.0)
    """Offset of the object's rest position along y, along the pads (m)."""
    object_yaw_rad: Range = (0.0, 0.0)
    """Turn of the object about the vertical axis (rad)."""
    youngs_modulus_rel: Range = (0.0, 0.0)
    """Relative change of ``material.youngs_modulus_pa`` (the engines' stiffness)."""
    friction_rel: Range = (0.0, 0.0)
    """Relative change of ``material.friction``."""
    mass_rel: Range = (0.0, 0.0)
    """Relative change of ``mass_kg``."""
    size_rel: Range = (0.0, 0.0)
    """Relative change of every extent of ``size_m`` (one factor: the shape is kept), within
    [-0.3, 0.3]. The scaled object must still fit the gripper."""
    burst_force_rel: Range = (0.0, 0.0)
    """Relative change of ``material.burst_force_n`` (the pad force that breaks the object)."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        for field_name, (lo_limit, hi_limit) in RANGE_LIMITS.items():
            low, high = require_vector(field_name, getattr(self, field_name), 2)
            if low > high:
                raise ValueError(
                    f"{field_name} must be (low, high) with low <= high, got {low, high}"
                )
            if low < lo_limit or high > hi_limit:
                raise ValueError(
                    f"{field_name} must lie within [{lo_limit:g}, {hi_limit:g}], got {low, high}"
                )
            object.__setattr__(self, field_name, (low, high))

    @property
    def is_zero(self) -> bool:
        """True when every range is (0, 0): nothing is drawn, nothing changes."""
        return all(getattr(self, f) == (0.0, 0.0) for f in RANGE_LIMITS)

    def union(self, other: VariationSpec | None) -> VariationSpec:
        """The spec whose every range spans both ``self``'s and ``other``'s (``self`` when
        ``other`` is None): how a scenario's own variation meets the env's."""
        if other is None:
            return self
        spans = {
            f: (
                min(getattr(self, f)[0], getattr(other, f)[0]),
                max(getattr(self, f)[1], getattr(other, f)[1]),
            )
            for f in RANGE_LIMITS
        }
        return VariationSpec(name=f"{other.name}+{self.name}", **spans)

    def draw(self, rng: np.random.Generator) -> Variation:
        """One episode's values, in a fixed order (so a seed always gives the same ones)."""
        if self.is_zero:
            return Variation(self.name)
        # One vector draw in field order, so a seed always gives the same values; the later
        # fields in a second draw, only when set, so older specs draw what they always drew.
        first = [f for f in RANGE_LIMITS if f not in _LATER_FIELDS]
        ranges = np.array([getattr(self, f) for f in first])
        u = rng.uniform(ranges[:, 0], ranges[:, 1])
        later = dict.fromkeys(_LATER_FIELDS, 0.0)
        if any(getattr(self, f) != (0.0, 0.0) for f in _LATER_FIELDS):
            bounds = np.array([getattr(self, f) for f in _LATER_FIELDS])
            later = dict(zip(_LATER_FIELDS, rng.uniform(bounds[:, 0], bounds[:, 1]), strict=True))
        return Variation(
            self.name,
            object_position_m=(float(u[0]), float(u[1]), 0.0),
            object_yaw_rad=float(u[2]),
            youngs_modulus_rel=float(u[3]),
            friction_rel=float(u[4]),
            mass_rel=float(u[5]),
            size_rel=float(later["size_rel"]),
            burst_force_rel=float(later["burst_force_rel"]),
        )


@dataclass(frozen=True)
class Variation:
    """The values drawn for one episode (all zero: none)."""

    name: str
    object_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    object_yaw_rad: float = 0.0
    youngs_modulus_rel: float = 0.0
    friction_rel: float = 0.0
    mass_rel: float = 0.0
    size_rel: float = 0.0
    burst_force_rel: float = 0.0

    def apply(self, obj: ObjectSpec) -> ObjectSpec:
        """``obj`` with its material, mass and size changed (the same spec when nothing
        changes, so the backends' caches keyed by spec are hit)."""
        relative = (
            self.youngs_modulus_rel,
            self.friction_rel,
            self.mass_rel,
            self.size_rel,
            self.burst_force_rel,
        )
        if relative == (0.0, 0.0, 0.0, 0.0, 0.0):
            return obj
        material = replace(
            obj.material,
            youngs_modulus_pa=obj.material.youngs_modulus_pa * (1.0 + self.youngs_modulus_rel),
            friction=obj.material.friction * (1.0 + self.friction_rel),
            burst_force_n=obj.material.burst_force_n * (1.0 + self.burst_force_rel),
        )
        varied = replace(obj, material=material, mass_kg=obj.mass_kg * (1.0 + self.mass_rel))
        if self.size_rel == 0.0:
            return varied
        if obj.size_m is None:
            raise ValueError(
                f"size_rel={self.size_rel:g} needs the object's size_m; object {obj.name!r} has "
                "none (resolve it first: tactile_core.scene.resolve.resolve_object)"
            )
        scale = 1.0 + self.size_rel
        size = tuple(round(extent * scale, 6) for extent in obj.size_m)
        return replace(varied, size_m=size)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


VARIATIONS: Registry[VariationSpec] = Registry(
    "variation", VariationSpec, check=require_named("variation")
)
"""Named variation levels; ``variation="trial"`` in the env looks one up."""

_PERCENT = 0.01
VARIATIONS.add(
    "trial",
    VariationSpec(
        name="trial",
        # Measured: the scripted grasp drops the box once it sits 1.5 mm off along the
        # closing axis (SAPIEN), so x varies less than y.
        object_x_m=(-0.0005, 0.0005),
        object_y_m=(-0.003, 0.003),
        object_yaw_rad=(-math.radians(3), math.radians(3)),
        youngs_modulus_rel=(-5 * _PERCENT, 5 * _PERCENT),
        friction_rel=(-5 * _PERCENT, 5 * _PERCENT),
        mass_rel=(-5 * _PERCENT, 5 * _PERCENT),
    ),
)
VARIATIONS.add(
    "domain_randomization",
    VariationSpec(
        name="domain_randomization",
        object_x_m=(-0.002, 0.002),
        object_y_m=(-0.005, 0.005),
        object_yaw_rad=(-math.radians(5), math.radians(5)),
        youngs_modulus_rel=(-20 * _PERCENT, 20 * _PERCENT),
        friction_rel=(-20 * _PERCENT, 20 * _PERCENT),
        mass_rel=(-20 * _PERCENT, 20 * _PERCENT),
    ),
)


VARIATIONS.add(
    "varied",
    VariationSpec(
        name="varied",
        # trial's pose offsets, so that trial within varied is varied itself (union).
        object_x_m=(-0.0005, 0.0005),
        object_y_m=(-0.003, 0.003),
        object_yaw_rad=(-math.radians(3), math.radians(3)),
        youngs_modulus_rel=(-30 * _PERCENT, 30 * _PERCENT),
        friction_rel=(-5 * _PERCENT, 5 * _PERCENT),
        mass_rel=(-20 * _PERCENT, 20 * _PERCENT),
        size_rel=(-10 * _PERCENT, 10 * _PERCENT),
        burst_force_rel=(-20 * _PERCENT, 20 * _PERCENT),
    ),
)
"""The ``varied`` scenario's ranges (docs/scenarios.md says why these)."""


def resolve_variation(field: str, value: object) -> VariationSpec | None:
    """None, a :class:`VariationSpec`, a level name (:data:`VARIATIONS`) or a dict of the
    spec's fields (JSON env kwargs), as a spec; anything else is refused naming ``field``."""
    if value is None or isinstance(value, VariationSpec):
        return value
    if isinstance(value, str):
        if value not in VARIATIONS:
            raise ValueError(
                f"unknown {field} {value!r}; valid names: {', '.join(VARIATIONS.names())} "
                "(or a VariationSpec, or a dict of its fields)"
            )
        return VARIATIONS.get(value)
    if isinstance(value, Mapping):
        # Lists (JSON) are fine: the spec validates each range and names its field.
        return spec_from_mapping(field, VariationSpec, value)
    raise ValueError(
        f"{field} must be None, a VariationSpec, a level name ({', '.join(VARIATIONS.names())}) "
        f"or a dict of its fields, got {type(value).__name__} {value!r}"
    )
