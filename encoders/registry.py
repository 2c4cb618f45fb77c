"""The encoder registry behind :func:`make_encoder`: a :class:`tactile_registry.Registry`
of :class:`VisuoTactileEncoder` subclasses, with the same semantics as every other registry
(exact names, ``ValueError`` for every refusal, entry points of the ``tactile_grasp.encoders``
group loaded on first lookup)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from encoders.base import VisuoTactileEncoder
from tactile_registry import ENTRY_POINT_PREFIX, Registry

__all__ = ["ENCODERS", "available_encoders", "encoder_class", "make_encoder", "register_encoder"]

_EncoderT = TypeVar("_EncoderT", bound=type[VisuoTactileEncoder])

ENCODERS: Registry[type[VisuoTactileEncoder]] = Registry(
    "encoder", VisuoTactileEncoder, subclass=True, group=ENTRY_POINT_PREFIX + "encoders"
)
"""Encoder classes by name: the built-ins, ``@register_encoder`` classes and the
``tactile_grasp.encoders`` entry points of installed distributions."""


def register_encoder(name: str, *, overwrite: bool = False) -> Callable[[_EncoderT], _EncoderT]:
    """Class decorator registering a :class:`VisuoTactileEncoder` subclass under ``name``.

    Re-registering a taken name raises ValueError unless ``overwrite=True``, so that a plugin
    cannot silently replace a built-in encoder.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"encoder name must be a non-empty string, got {name!r}")

    def decorator(cls: _EncoderT) -> _EncoderT:
        ENCODERS.add(name, cls, overwrite=overwrite)
        return cls

    return decorator


def available_encoders() -> list[str]:
    """Registered encoder names, sorted (installed plugins included, none imported)."""
    return ENCODERS.names()


def encoder_class(name: str) -> type[VisuoTactileEncoder]:
    """The class registered as ``name`` (ValueError listing the valid names otherwise)."""
    return ENCODERS.get(name)


def make_encoder(name: str, **kwargs: Any) -> VisuoTactileEncoder:
    """Build the encoder registered as ``name`` with keyword ``kwargs``."""
    return encoder_class(name)(**kwargs)
