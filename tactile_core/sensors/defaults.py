"""The env's observation as one tuple of sensor specs: the paper's default and its variants.

``TactileGraspEnv(sensors=...)`` is the one place the observation is set. The common cases stay
one line through :func:`default_sensors`::

    sensors=default_sensors()                          # the paper's three (the default)
    sensors=default_sensors(gel_model="proximity")     # the paper's own tactile image
    sensors=default_sensors(tactile_dtype="uint8", camera=CameraSpec(fov_y_deg=50.0))

Entries of ``sensors=`` are specs, registered names (their default spec) or, for JSON env
kwargs, a mapping ``{"name": <registered name>, <spec field>: <value>, ...}``
(:func:`sensor_specs`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, Literal

from tactile_core.base.validation import require_choice, require_instance, spec_from_mapping
from tactile_core.sensors.base import SensorSpec, resolve_spec, sensor_names
from tactile_core.sensors.cameras import SegmentationSpec
from tactile_core.sensors.gel_depth import GEL_MODELS, GelDepthSpec, GelPadSpec
from tactile_core.sensors.proprio import ProprioSpec
from tactile_core.specs import CameraSpec

SensorItem = str | SensorSpec | Mapping[str, Any]
"""One entry of ``sensors=``: a spec, a registered name, or ``{"name": ..., **fields}``."""

TACTILE_DTYPES: tuple[str, ...] = ("float32", "uint8")


def default_sensors(
    *,
    gel_model: Literal["indentation", "proximity"] = "indentation",
    tactile_dtype: Literal["float32", "uint8"] = "float32",
    camera: CameraSpec | None = None,
) -> tuple[SensorSpec, ...]:
    """The paper's three observations as specs, with the usual changes.

    Args:
        gel_model: ``GelDepthSpec.gel_model`` of the ``tactile`` image (and so of the
            reward's pads): ``"indentation"`` or ``"proximity"`` (the paper's image).
        tactile_dtype: ``"float32"`` (in [0, 1]) or ``"uint8"`` (x 255, rounded).
        camera: the ``segmentation`` camera (also the ``render()`` view); None: the default.

    Returns:
        ``(SegmentationSpec(camera=...), GelDepthSpec(gel_model=..., dtype=...), ProprioSpec())``;
        with no argument, exactly the env's default observation.
    """
    require_choice("gel_model", gel_model, GEL_MODELS)
    require_choice("tactile_dtype", tactile_dtype, TACTILE_DTYPES)
    if camera is not None:
        require_instance("camera", camera, CameraSpec)
    return (
        SegmentationSpec(camera=camera or CameraSpec()),
        GelDepthSpec(gel_model=gel_model, dtype=tactile_dtype),
        ProprioSpec(),
    )


def sensor_spec(entry: SensorItem, field: str = "sensors") -> SensorSpec:
    """One ``sensors=`` entry as a spec (see :data:`SensorItem`); ValueError naming ``field``.

    A mapping is the registered name's default spec with the given fields replaced; a field
    holding a spec (e.g. a camera's ``camera``) may itself be given as a mapping of its fields.
    """
    if isinstance(entry, SensorSpec | str):
        return resolve_spec(entry)
    if not isinstance(entry, Mapping):
        raise ValueError(
            f"{field}: entries are {{'name': <sensor name>, <field>: <value>}} mappings, "
            f"registered names or SensorSpec instances, got {entry!r}"
        )
    name = entry.get("name")
    if not isinstance(name, str):
        raise ValueError(
            f"{field}: a mapping entry needs 'name', a registered sensor name "
            f"({', '.join(sensor_names())}), got {entry!r}"
        )
    base = resolve_spec(name)
    valid = [f.name for f in dataclasses.fields(base)]
    given = {str(k): v for k, v in entry.items() if k != "name"}
    unknown = sorted(k for k in given if k not in valid)
    if unknown:
        raise ValueError(
            f"{field}: unknown field(s) {unknown} for sensor {name!r}; valid fields: "
            f"{', '.join(valid)}"
        )
    for key, value in given.items():
        current = getattr(base, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            # A nested spec from JSON, built from its fields (unknown ones refused).
            given[key] = spec_from_mapping(f"{field}.{name}.{key}", type(current), value)
    return dataclasses.replace(base, **given)


def sensor_specs(entries: SensorItem | Sequence[SensorItem]) -> tuple[SensorSpec, ...]:
    """Every ``sensors=`` entry as a spec, in order (a single entry is a tuple of one)."""
    if isinstance(entries, str | SensorSpec | Mapping):
        entries = (entries,)
    if not isinstance(entries, Sequence):
        raise ValueError(f"sensors must be a tuple of sensor specs or names, got {entries!r}")
    return tuple(sensor_spec(e, f"sensors[{i}]") for i, e in enumerate(entries))


def gel_model_entries(
    names: Sequence[SensorItem], gel_model: str, tactile_dtype: str | None = None
) -> list[SensorItem]:
    """``names`` (``sensors=`` entries) with ``gel_model`` set on every gel-pad sensor and,
    when given, ``tactile_dtype`` on the ``gel_depth`` ones, as JSON-able entries: how a
    command line's ``--gel-model`` maps onto ``sensors=``."""
    require_choice("gel_model", gel_model, GEL_MODELS)
    out: list[SensorItem] = []
    for entry in names:
        spec = sensor_spec(entry)
        if not isinstance(spec, GelPadSpec):
            out.append(entry)
            continue
        changes: dict[str, Any] = {"gel_model": gel_model}
        if tactile_dtype is not None and isinstance(spec, GelDepthSpec):
            changes["dtype"] = tactile_dtype
        if isinstance(entry, SensorSpec):
            out.append(dataclasses.replace(entry, **changes))
        elif isinstance(entry, str):
            out.append({"name": entry, **changes})
        else:
            out.append({**entry, **changes})
    return out


__all__ = [
    "TACTILE_DTYPES",
    "SensorItem",
    "default_sensors",
    "gel_model_entries",
    "sensor_spec",
    "sensor_specs",
]
