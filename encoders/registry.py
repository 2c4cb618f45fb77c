"""Name -> encoder class registry behind :func:`make_encoder`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from encoders.base import VisuoTactileEncoder

__all__ = ["available_encoders", "make_encoder", "register_encoder"]

_EncoderT = TypeVar("_EncoderT", bound=type[VisuoTactileEncoder])
_REGISTRY: dict[str, type[VisuoTactileEncoder]] = {}


def register_encoder(name: str, *, overwrite: bool = False) -> Callable[[_EncoderT], _EncoderT]:
    """Class decorator registering a :class:`VisuoTactileEncoder` subclass under ``name``.

    Re-registering a taken name raises ValueError unless ``overwrite=True``, so that a plugin
    cannot silently replace a built-in encoder.
    """
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"encoder name must be a non-empty string, got {name!r}")
    key = name.strip().lower()

    def decorator(cls: _EncoderT) -> _EncoderT:
        if not (isinstance(cls, type) and issubclass(cls, VisuoTactileEncoder)):
            raise TypeError(f"register_encoder({name!r}) expects a VisuoTactileEncoder subclass")
        if key in _REGISTRY and _REGISTRY[key] is not cls and not overwrite:
            raise ValueError(
                f"encoder name {key!r} is already registered to {_REGISTRY[key].__name__}; "
                "pass overwrite=True to replace it"
            )
        _REGISTRY[key] = cls
        return cls

    return decorator


def available_encoders() -> list[str]:
    """Registered encoder names, sorted."""
    return sorted(_REGISTRY)


def make_encoder(name: str, **kwargs: Any) -> VisuoTactileEncoder:
    """Build the encoder registered as ``name`` (case-insensitive) with keyword ``kwargs``."""
    key = name.strip().lower() if isinstance(name, str) else name
    if key not in _REGISTRY:
        raise ValueError(
            f"unknown encoder {name!r}; valid names: {', '.join(available_encoders())}"
        )
    return _REGISTRY[key](**kwargs)
