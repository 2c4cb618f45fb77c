"""Small validators that raise ``ValueError`` naming the field and the allowed range.

Every spec dataclass validates itself in ``__post_init__`` with these, so bad input fails at
construction time with a readable message instead of deep inside a physics engine.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import fields
from typing import Any, TypeVar

T = TypeVar("T")


def require_real(field: str, value: object) -> float:
    """A real number (int, float or numpy scalar) as float; bools, strings and None refused."""
    if isinstance(value, bool | str | bytes) or not isinstance(value, numbers.Real):
        raise ValueError(f"{field} must be a real number, got {type(value).__name__} {value!r}")
    return float(value)


def require_finite(field: str, value: float) -> float:
    value = require_real(field, value)
    if not math.isfinite(value):
        raise ValueError(f"{field} must be a finite number, got {value!r}")
    return value


def require_positive(field: str, value: float) -> float:
    value = require_finite(field, value)
    if value <= 0.0:
        raise ValueError(f"{field} must be > 0, got {value!r}")
    return value


def require_non_negative(field: str, value: float) -> float:
    value = require_finite(field, value)
    if value < 0.0:
        raise ValueError(f"{field} must be >= 0, got {value!r}")
    return value


def require_range(
    field: str,
    value: float,
    low: float,
    high: float,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
) -> float:
    value = require_finite(field, value)
    ok_low = value >= low if low_inclusive else value > low
    ok_high = value <= high if high_inclusive else value < high
    if not (ok_low and ok_high):
        lo = "[" if low_inclusive else "("
        hi = "]" if high_inclusive else ")"
        raise ValueError(f"{field} must be in {lo}{low}, {high}{hi}, got {value!r}")
    return value


def require_int_range(field: str, value: int, low: int, high: int | None = None) -> int:
    # Integral only: 64.0 or "64" is refused (a float where an int belongs is usually a bug).
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{field} must be an integer, got {type(value).__name__} {value!r}")
    value = int(value)
    if value < low or (high is not None and value > high):
        upper = "inf" if high is None else str(high)
        raise ValueError(f"{field} must be an integer in [{low}, {upper}], got {value!r}")
    return value


def require_vector(field: str, value: Sequence[float], length: int) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Iterable):
        raise ValueError(f"{field} must be a sequence of {length} numbers, got {value!r}")
    items = tuple(value)
    if len(items) != length:
        raise ValueError(f"{field} must have {length} elements, got {len(items)}")
    return tuple(require_finite(f"{field}[{i}]", v) for i, v in enumerate(items))


def require_choice(field: str, value: str, choices: Iterable[str]) -> str:
    options = sorted(choices)
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"unknown {field} {value!r}; valid names: {', '.join(options)}")
    return value


def require_name(field: str, value: object) -> str:
    """A non-empty string (a registry name, a link or joint name, a file path)."""
    if not isinstance(value, str) or not value.strip():
        raise ValueError(
            f"{field} must be a non-empty string, got {type(value).__name__} {value!r}"
        )
    return value


def require_path(field: str, value: object) -> str | os.PathLike[str]:
    """A file path: a non-empty string or an ``os.PathLike``."""
    if isinstance(value, os.PathLike):
        return value
    return require_name(field, value)


def require_names(field: str, value: object, length: int | None = None) -> tuple[str, ...]:
    """A sequence (not a string) of non-empty strings as a tuple, of ``length`` items if given."""
    if isinstance(value, str | bytes) or not isinstance(value, Iterable):
        raise ValueError(
            f"{field} must be a sequence of names, got {type(value).__name__} {value!r}"
        )
    items = tuple(value)
    if length is not None and len(items) != length:
        raise ValueError(f"{field} must have {length} names, got {len(items)}: {items!r}")
    for i, item in enumerate(items):
        require_name(f"{field}[{i}]", item)
    return items


def require_instance(field: str, value: object, expected: type[T]) -> T:
    """``value`` if it is an instance of ``expected``, else ValueError naming both."""
    if not isinstance(value, expected):
        raise ValueError(
            f"{field} must be a {expected.__name__}, got {type(value).__name__} {value!r}"
        )
    return value


def spec_from_mapping(field: str, cls: type[T], value: Mapping[Any, Any]) -> T:
    """The dataclass ``cls`` built from a dict of its fields (e.g. JSON env kwargs); unknown
    keys are refused naming ``field`` and listing the valid ones (the spec validates the
    values itself)."""
    valid = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(str(k) for k in value if k not in valid)
    if unknown:
        raise ValueError(f"{field}: unknown field(s) {unknown}; valid fields: {', '.join(valid)}")
    return cls(**{str(k): v for k, v in value.items()})
