"""Per-engine stiffness calibration of object meshes against the FEM reference.

Why: an engine simulates an object on its coarse tetrahedral mesh (~100 nodes), and a coarse
mesh of linear elements is too stiff (the catalogue box's 3 x 3 cross-section squeezes about
0.65x as far as the converged reference; the 12-sided cylinder 0.8-0.9x). Each engine adds
its own contact behaviour on top. So each backend scales the object's Young's modulus by a
factor fitted on its own squeeze against a mesh-converged linear-elastic reference of the
same object under the same pads (``python -m benchmarks.fidelity.calibrate``, which writes
the backend's table): ``E_engine = modulus_factor * spec.material.youngs_modulus_pa``.

A factor depends only on the mesh geometry and the Poisson ratio (the squeeze is linear in E
up to the ~5 % strain the reference is valid to), so an entry matches specs by those fields,
not by name: a catalogue object with another mass, modulus or colour keeps its factor, and
randomised stiffness still scales it. Meshes with no entry (mesh files, shapes the reference
cannot model) get 1.0, the engine's own stiffness, and :func:`modulus_factor` says so.

The table is a JSON file ``{"backend": ..., "entries": [...]}``, each entry the fields of
:class:`StiffnessEntry`.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tactile_core.base.validation import require_positive, require_range
from tactile_core.specs import ObjectSpec, SceneSpec

MODULUS_FACTOR_RANGE: tuple[float, float] = (0.2, 5.0)
"""Allowed fitted factors: outside it the fit has gone wrong (a blown-up or unmeasured run)."""


@dataclass(frozen=True)
class StiffnessEntry:
    """One fitted modulus factor, for the meshes of one geometry."""

    object_name: str
    """The catalogue object it was fitted on (for the record; matching uses the geometry)."""
    shape: str
    size_m: tuple[float, float, float]
    mesh_resolution_m: float
    node_budget: int
    mesh_generator: str | None
    poisson_ratio: float
    modulus_factor: float
    """``E_engine / E`` (dimensionless), in :data:`MODULUS_FACTOR_RANGE`."""
    contact_resolution_m: float | None = None
    """The graded mesh's edge length at the pads (``ObjectSpec.contact_resolution_m``), or
    None for a uniform mesh (tables written before graded meshes have none)."""
    contact_patch_m: tuple[float, float] | None = None
    """The graded mesh's refined patch (``ObjectSpec.contact_patch_m``); None when uniform."""
    fit: dict[str, Any] = field(default_factory=dict, compare=False)
    """How it was fitted (force range, worst ratio after the fit, command): a record only."""

    def __post_init__(self) -> None:
        require_range(
            "modulus_factor", self.modulus_factor, *MODULUS_FACTOR_RANGE, high_inclusive=True
        )
        require_positive("mesh_resolution_m", self.mesh_resolution_m)
        object.__setattr__(self, "size_m", tuple(float(v) for v in self.size_m))
        if (self.contact_resolution_m is None) != (self.contact_patch_m is None):
            raise ValueError(
                "contact_resolution_m and contact_patch_m are set together (a graded mesh) or "
                f"both None, got {self.contact_resolution_m!r} and {self.contact_patch_m!r}"
            )
        if self.contact_patch_m is not None:
            object.__setattr__(
                self, "contact_patch_m", tuple(float(v) for v in self.contact_patch_m)
            )

    def matches(self, spec: ObjectSpec) -> bool:
        """Whether ``spec`` is meshed like the object this was fitted on, of the same
        Poisson ratio (a mesh file never matches: the reference models no file)."""
        return (
            spec.mesh_file is None
            and spec.size_m is not None
            and spec.shape == self.shape
            and _close(spec.size_m, self.size_m)
            and _close((spec.mesh_resolution_m,), (self.mesh_resolution_m,))
            and spec.node_budget == self.node_budget
            and spec.mesh_generator == self.mesh_generator
            and _close((spec.material.poisson_ratio,), (self.poisson_ratio,))
            and self._same_grading(spec)
        )

    def _same_grading(self, spec: ObjectSpec) -> bool:
        if spec.contact_resolution_m is None or self.contact_resolution_m is None:
            return spec.contact_resolution_m is None and self.contact_resolution_m is None
        return _close((spec.contact_resolution_m,), (self.contact_resolution_m,)) and _close(
            spec.contact_patch_m, self.contact_patch_m or ()
        )


def _close(a: Sequence[float], b: Sequence[float]) -> bool:
    if len(a) != len(b):
        return False
    return all(math.isclose(x, y, rel_tol=1e-9) for x, y in zip(a, b, strict=True))


def entry_for(spec: ObjectSpec, factor: float, fit: dict[str, Any] | None = None) -> StiffnessEntry:
    """An entry giving meshes like ``spec``'s the modulus ``factor``."""
    return StiffnessEntry(
        object_name=spec.name,
        shape=spec.shape,
        size_m=spec.resolved_size_m,
        mesh_resolution_m=spec.mesh_resolution_m,
        node_budget=spec.node_budget,
        mesh_generator=spec.mesh_generator,
        poisson_ratio=spec.material.poisson_ratio,
        modulus_factor=float(factor),
        contact_resolution_m=spec.contact_resolution_m,
        contact_patch_m=None if spec.contact_resolution_m is None else spec.contact_patch_m,
        fit=dict(fit or {}),
    )


@functools.lru_cache(maxsize=16)
def _read_table(path: str, stamp: tuple[int, int]) -> tuple[StiffnessEntry, ...]:
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or not isinstance(data.get("entries"), list):
        raise ValueError(f"stiffness calibration {path}: expected {{'entries': [...]}}")
    entries = []
    for i, raw in enumerate(data["entries"]):
        try:
            entries.append(StiffnessEntry(**raw))
        except (TypeError, ValueError) as err:
            raise ValueError(f"stiffness calibration {path}: entries[{i}]: {err}") from err
    return tuple(entries)


def load_table(path: str | Path | None) -> tuple[StiffnessEntry, ...]:
    """The entries of the table at ``path`` (none for ``None``); read once per file version.
    ``ValueError`` naming the file when it is missing (a calibrated object must not quietly
    run uncalibrated) and naming the entry when one is malformed."""
    if path is None:
        return ()
    if not Path(path).is_file():
        raise ValueError(
            f"no stiffness calibration table at {path}: make it with `python -m "
            "benchmarks.fidelity.calibrate --write`, or give the backend "
            "stiffness_calibration_path = None to run every object at its spec's modulus"
        )
    st = Path(path).stat()
    return _read_table(str(path), (st.st_mtime_ns, st.st_size))


def write_table(path: str | Path, backend: str, entries: Sequence[StiffnessEntry]) -> None:
    """Write ``entries`` as ``backend``'s table at ``path`` (sorted by object name)."""
    rows = [asdict(e) for e in sorted(entries, key=lambda e: e.object_name)]
    Path(path).write_text(json.dumps({"backend": backend, "entries": rows}, indent=1) + "\n")


def modulus_factor(spec: ObjectSpec, table: Sequence[StiffnessEntry]) -> float:
    """The factor of the first entry that matches ``spec``, else 1.0 (uncalibrated)."""
    for entry in table:
        if entry.matches(spec):
            return entry.modulus_factor
    return 1.0


def scene_modulus_factor(scene: SceneSpec, table_path: str | Path | None) -> float:
    """What a backend scales ``scene``'s object modulus by: its entry in the table at
    ``table_path`` with ``SimulationSpec.stiffness="reference"``, else 1.0."""
    if scene.simulation.stiffness != "reference":
        return 1.0
    return modulus_factor(scene.object, load_table(table_path))
