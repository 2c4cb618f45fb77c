"""Small validators that raise ``ValueError`` naming the field and the allowed range.

Every spec dataclass validates itself in ``__post_init__`` with these, so bad input fails at
construction time with a readable message instead of deep inside a physics engine.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


def require_finite(field: str, value: float) -> float:
    value = float(value)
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
    if isinstance(value, bool) or int(value) != value:
        raise ValueError(f"{field} must be an integer, got {value!r}")
    value = int(value)
    if value < low or (high is not None and value > high):
        upper = "inf" if high is None else str(high)
        raise ValueError(f"{field} must be an integer in [{low}, {upper}], got {value!r}")
    return value


def require_vector(field: str, value: Sequence[float], length: int) -> tuple[float, ...]:
    values = tuple(float(v) for v in value)
    if len(values) != length:
        raise ValueError(f"{field} must have {length} elements, got {len(values)}")
    for i, v in enumerate(values):
        require_finite(f"{field}[{i}]", v)
    return values


def require_choice(field: str, value: str, choices: Iterable[str]) -> str:
    options = sorted(choices)
    if value not in options:
        raise ValueError(f"unknown {field} {value!r}; valid names: {', '.join(options)}")
    return value
