"""The library's registry type, re-exported where the core's modules import it.

:class:`Registry` lives in the dependency-free :mod:`tactile_registry` package (the bottom
layer), so that :mod:`encoders` can use the same type without importing :mod:`tactile_core`.
Importing it from here or from ``tactile_core`` is the same class.

>>> from tactile_core.base.registry import Registry
>>> import tactile_registry
>>> Registry is tactile_registry.Registry
True
"""

from __future__ import annotations

from tactile_registry import ENTRY_POINT_PREFIX, Registry, require_named

__all__ = ["ENTRY_POINT_PREFIX", "Registry", "require_named"]
