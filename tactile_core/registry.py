"""Name -> factory registries: adding a backend, object, robot, sensor or scenario is a
registration, never an edit of the core.

>>> from tactile_core.registry import Registry
>>> shapes = Registry("shape")
>>> @shapes.register("square")
... def make_square():
...     return "square"
>>> shapes.get("square")()
'square'
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

T = TypeVar("T")


class Registry(Generic[T]):
    """A mapping from names to entries that refuses silent overwrites.

    Args:
        kind: what the entries are, for error messages ("backend", "object", ...).
        entry_type: when given, entries must be instances of it (or, with ``subclass=True``,
            classes derived from it); others are refused with the kind named.
    """

    def __init__(
        self, kind: str, entry_type: type | None = None, *, subclass: bool = False
    ) -> None:
        self.kind = kind
        self.entry_type = entry_type
        self.subclass = subclass
        self._entries: dict[str, T] = {}

    def register(self, name: str, *, overwrite: bool = False) -> Callable[[T], T]:
        """Decorator form: ``@registry.register("name")``."""

        def decorator(entry: T) -> T:
            self.add(name, entry, overwrite=overwrite)
            return entry

        return decorator

    def add(self, name: str, entry: T, *, overwrite: bool = False) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} name must be a non-empty string, got {name!r}")
        self._check_entry(name, entry)
        if name in self._entries and not overwrite:
            raise ValueError(
                f"{self.kind} {name!r} is already registered; pass overwrite=True to replace it"
            )
        self._entries[name] = entry

    def _check_entry(self, name: str, entry: object) -> None:
        expected = self.entry_type
        if expected is None:
            return
        if self.subclass:
            ok = isinstance(entry, type) and issubclass(entry, expected)
            want = f"a subclass of {expected.__name__}"
        else:
            ok = isinstance(entry, expected)
            want = f"a {expected.__name__}"
        if not ok:
            raise ValueError(
                f"{self.kind} {name!r} must be {want}, got {type(entry).__name__} {entry!r}"
            )

    def get(self, name: str) -> T:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise ValueError(
                f"unknown {self.kind} {name!r}; valid names: {', '.join(self.names())}"
            ) from None

    def remove(self, name: str) -> None:
        """Unregister ``name`` (ValueError listing the valid names if it is not registered)."""
        self.get(name)
        del self._entries[name]

    def names(self) -> list[str]:
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        try:
            return name in self._entries
        except TypeError:  # unhashable: certainly not a registered name
            return False

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._entries)
