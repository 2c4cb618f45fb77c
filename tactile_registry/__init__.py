"""Name -> entry registries: adding a backend, object, robot, sensor, scenario or encoder is a
registration, never an edit of the core.

This package is the bottom layer of the library: it imports the standard library only, so that
both :mod:`tactile_core` and the simulator-free :mod:`encoders` use the one :class:`Registry`
without ``import encoders`` loading the core. :mod:`tactile_core.base.registry` re-exports it.

Every registry in the library is a :class:`Registry` and has three sources, the same for every
kind:

1. entries added in this process (``add`` / ``register``, or a ``register_*`` decorator);
2. built-in lazy entries, ``name -> "module"`` or ``"module:attr"``, imported on first lookup
   (how the engines stay out of ``import tactile_core``);
3. the registry's entry-point group (``tactile_grasp.backends``, ``tactile_grasp.sensors``...):
   installed distributions declare ``name = "module:attr"`` in their package metadata.

Discovery is lazy: :meth:`Registry.names` and ``in`` read names (package metadata for entry
points) and import nothing; :meth:`Registry.get` imports only the entry asked for. A loaded
entry point either registers its name while being imported (a decorator in the module), or
is itself an entry of the registry's type (or something the registry's ``adapt`` turns into
one); anything else, and any failure to import it, is a ``ValueError`` naming the entry point,
its group and its distribution when that name is looked up.

>>> from tactile_registry import Registry
>>> shapes = Registry("shape", builtins={"sqrt": "math:sqrt"})
>>> @shapes.register("square")
... def make_square():
...     return "square"
>>> shapes.get("square")()
'square'
>>> shapes.names(), shapes.get("sqrt")(9.0)
(['sqrt', 'square'], 3.0)
"""

from __future__ import annotations

import importlib
import importlib.metadata
import sys
from collections.abc import Callable, Iterator, Mapping
from types import ModuleType
from typing import Any, Generic, NoReturn, TypeVar

__all__ = ["ENTRY_POINT_PREFIX", "Registry", "require_named"]

T = TypeVar("T")

ENTRY_POINT_PREFIX = "tactile_grasp."
"""Every registry's entry-point group is this prefix and a plural kind, e.g.
``tactile_grasp.backends``."""


class Registry(Generic[T]):
    """A mapping from names to entries that refuses silent overwrites and loads lazily.

    Args:
        kind: what the entries are, for error messages ("backend", "object", ...).
        entry_type: when given, entries must be instances of it (or, with ``subclass=True``,
            classes derived from it); others are refused with the kind named.
        builtins: lazy entries shipped with the library, ``name -> "module"`` (importing the
            module registers the name) or ``"module:attr"``.
        group: the entry-point group that installed distributions list entries in.
        adapt: ``(name, loaded) -> entry``: turns what a lazy source loaded (e.g. a class or
            a zero-argument factory) into an entry; raises ``ValueError`` if it cannot.
        check: ``(name, entry) -> None``: a further check of every entry (raises
            ``ValueError``), after the type check.
        install_hint: said when a built-in lazy entry fails to import; ``{name}`` is
            replaced by the entry's name.
    """

    def __init__(
        self,
        kind: str,
        entry_type: type | None = None,
        *,
        subclass: bool = False,
        builtins: Mapping[str, str] | None = None,
        group: str | None = None,
        adapt: Callable[[str, Any], T] | None = None,
        check: Callable[[str, T], None] | None = None,
        install_hint: str | None = None,
    ) -> None:
        self.kind = kind
        self.entry_type = entry_type
        self.subclass = subclass
        self.group = group
        self.adapt = adapt
        self.check = check
        self.install_hint = install_hint
        self._entries: dict[str, T] = {}
        self._builtins: dict[str, str] = {}
        for name, target in (builtins or {}).items():
            module, _, attr = target.partition(":")
            if not (isinstance(name, str) and name and module and ":" not in attr):
                raise ValueError(
                    f"{kind} built-in {name!r} -> {target!r}: expected a name and "
                    f"'module' or 'module:attr'"
                )
            self._builtins[name] = target
        # Entry-point names removed by remove(): the metadata stays installed, so they would
        # come back on the next lookup otherwise.
        self._removed: set[str] = set()
        # (sys.path when read, name -> entry points): reading metadata costs milliseconds,
        # and it only changes when the path does (or on refresh()).
        self._entry_point_cache: tuple[tuple[str, ...], dict[str, list[Any]]] | None = None

    # --- adding and removing ----------------------------------------------------------------

    def register(self, name: str, *, overwrite: bool = False) -> Callable[[T], T]:
        """Decorator form: ``@registry.register("name")``."""

        def decorator(entry: T) -> T:
            self.add(name, entry, overwrite=overwrite)
            return entry

        return decorator

    def add(self, name: str, entry: T, *, overwrite: bool = False) -> None:
        """Register ``entry`` as ``name``; a name already loaded is refused unless
        ``overwrite``. A lazy name not loaded yet is shadowed by this entry."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} name must be a non-empty string, got {name!r}")
        self._check_entry(name, entry)
        if name in self._entries and not overwrite:
            raise ValueError(
                f"{self.kind} {name!r} is already registered; pass overwrite=True to replace it"
            )
        self._entries[name] = entry
        self._removed.discard(name)

    def remove(self, name: str) -> None:
        """Unregister ``name`` (ValueError listing the valid names if it is not registered).
        A lazy name is forgotten too, without importing it."""
        if name not in self:
            self._unknown(name)
        self._entries.pop(name, None)
        self._builtins.pop(name, None)
        if name in self._entry_points():
            self._removed.add(name)

    def refresh(self) -> None:
        """Read the installed entry points again (after installing a distribution in this
        process without changing ``sys.path``)."""
        importlib.invalidate_caches()
        self._entry_point_cache = None

    # --- looking up -------------------------------------------------------------------------

    def get(self, name: str) -> T:
        """The entry ``name``, importing its lazy source now if it has one."""
        if isinstance(name, str):
            if name in self._entries:
                return self._entries[name]
            if name in self._builtins:
                return self._load_builtin(name)
            found = self._entry_points().get(name) if name not in self._removed else None
            if found:
                return self._load_entry_point(name, found)
        self._unknown(name)

    def names(self) -> list[str]:
        """Every name: loaded, built-in lazy and installed entry points (imports nothing)."""
        lazy = (set(self._builtins) | set(self._entry_points())) - self._removed
        return sorted(set(self._entries) | lazy)

    def entry_point_names(self) -> list[str]:
        """The names that installed distributions declare in this registry's entry-point
        group (imports nothing): what ``names()`` lists beyond the library's own."""
        return sorted(set(self._entry_points()) - self._removed)

    def loaded_names(self) -> list[str]:
        """The names whose entries are loaded already (a lookup of them imports nothing)."""
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        if not isinstance(name, str):
            return False
        if name in self._entries or name in self._builtins:
            return True
        return name not in self._removed and name in self._entry_points()

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    # --- internals --------------------------------------------------------------------------

    def _unknown(self, name: object) -> NoReturn:
        raise ValueError(f"unknown {self.kind} {name!r}; valid names: {', '.join(self.names())}")

    def _check_entry(self, name: str, entry: object) -> None:
        expected = self.entry_type
        if expected is not None:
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
        if self.check is not None:
            self.check(name, entry)  # type: ignore[arg-type]

    def _entry_points(self) -> dict[str, list[Any]]:
        if self.group is None:
            return {}
        path = tuple(sys.path)
        if self._entry_point_cache is None or self._entry_point_cache[0] != path:
            found: dict[str, list[Any]] = {}
            for point in importlib.metadata.entry_points(group=self.group):
                found.setdefault(point.name, []).append(point)
            self._entry_point_cache = (path, found)
        return self._entry_point_cache[1]

    def _load_builtin(self, name: str) -> T:
        target = self._builtins[name]
        module_name, _, attr = target.partition(":")
        try:
            loaded: Any = importlib.import_module(module_name)
        except ImportError as err:
            hint = f"; {self.install_hint.format(name=name)}" if self.install_hint else ""
            raise ValueError(
                f"{self.kind} {name!r} could not be imported from {module_name} ({err}){hint}"
            ) from err
        for part in attr.split(".") if attr else ():
            loaded = getattr(loaded, part)  # a built-in target is ours: a typo is a bug
        return self._finish(name, loaded, f"{self.kind} {name!r} (built in: {target})")

    def _load_entry_point(self, name: str, points: list[Any]) -> T:
        where = [
            f"entry point '{p.name} = {p.value}' in group {self.group!r} of distribution "
            f"{_distribution(p)!r}"
            for p in points
        ]
        if len(points) > 1:
            raise ValueError(
                f"{self.kind} {name!r} is declared by more than one entry point: "
                f"{'; '.join(where)}; uninstall all but one"
            )
        try:
            loaded = points[0].load()
        except Exception as err:  # whatever a third-party import raises, say which one failed
            raise ValueError(
                f"{self.kind} {name!r}: {where[0]} failed to import: {type(err).__name__}: {err}"
            ) from err
        return self._finish(name, loaded, f"{self.kind} {name!r}: {where[0]}")

    def _finish(self, name: str, loaded: object, where: str) -> T:
        if name in self._entries:  # importing it registered the name (a decorator)
            return self._entries[name]
        if isinstance(loaded, ModuleType):
            raise ValueError(
                f"{where}: importing module {loaded.__name__} did not register {self.kind} "
                f"{name!r} (decorate the entry with its register function, or point the entry "
                f"point at the entry: 'module:attr')"
            )
        try:
            entry = self.adapt(name, loaded) if self.adapt is not None else loaded
            self._check_entry(name, entry)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None
        self._entries[name] = entry  # type: ignore[assignment]
        return entry  # type: ignore[return-value]


def _distribution(point: Any) -> str:
    dist = getattr(point, "dist", None)
    return getattr(dist, "name", None) or "unknown"


def require_named(kind: str) -> Callable[[str, Any], None]:
    """A ``check`` for registries of specs with a ``name``: the registered name must be it."""

    def check(name: str, entry: Any) -> None:
        if getattr(entry, "name", name) != name:
            raise ValueError(
                f"{kind} registered as {name!r} is named {entry.name!r}; register it under "
                f"its own name"
            )

    return check
