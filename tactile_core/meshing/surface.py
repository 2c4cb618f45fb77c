"""Closed input surfaces of ``shape="mesh"`` objects: files and registered generators, read,
checked (closed, manifold, finite, one volume), overlapping parts united into one closed
surface (with the optional manifold3d library) and scaled to ``size_m``; and the resolution of
a mesh spec against its file (:func:`resolve_object`)."""

from __future__ import annotations

import functools
import importlib.util
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from tactile_core.base.registry import Registry
from tactile_core.specs import MESH_EXTENT_RANGE_M, ObjectSpec

SurfaceGenerator = Callable[[], trimesh.Trimesh]
"""``() -> trimesh.Trimesh``: a closed surface in metres, the same every call."""


SURFACES: Registry[SurfaceGenerator] = Registry("mesh_generator", group="tactile_grasp.surfaces")
"""Closed surfaces built by code, by name: ``ObjectSpec.mesh_generator`` names one
(:mod:`tactile_core.scene.shapes` registers the shipped ones)."""


def register_surface(
    name: str, *, overwrite: bool = False
) -> Callable[[SurfaceGenerator], SurfaceGenerator]:
    """Decorator: ``@register_surface("pear")`` on a ``() -> trimesh.Trimesh`` function."""

    def decorator(fn: SurfaceGenerator) -> SurfaceGenerator:
        if not callable(fn):
            raise ValueError(f"mesh_generator {name!r} must be a callable, got {fn!r}")
        SURFACES.add(name, fn, overwrite=overwrite)
        return fn

    return decorator


def load_scaled_mesh(path: str | Path, size_m: tuple[float, float, float]) -> trimesh.Trimesh:
    """Load a closed mesh file (checked as :func:`read_mesh_file` does) and scale/translate it
    to the bounding box ``size_m`` with the bottom-centre at the origin."""
    vertices, faces = _file_surface(str(path), *_file_stamp(path))
    return _scaled(vertices, faces, size_m)


_SNAP_M = 1e-9  # input vertices are rounded to this grid (m): hashes agree across machines


#: Surface files the library writes for a turned copy of an object (its rest pose, see
#: :func:`tactile_core.scene.rest_pose.rest_object`), by path: how messages name the user's
#: original.
_DERIVED_SOURCES: dict[str, str] = {}


def note_derived_surface(path: str | Path, original: ObjectSpec) -> None:
    """Record that the surface file ``path`` was written from ``original``'s, so that a
    message about it names the user's file (or generator), not a temporary one."""
    _DERIVED_SOURCES[str(path)] = mesh_source(original)


def mesh_source(spec: ObjectSpec) -> str:
    """How error messages name the surface of a ``shape="mesh"`` spec."""
    if spec.mesh_generator is not None:
        return f"mesh_generator {spec.mesh_generator!r}"
    original = _DERIVED_SOURCES.get(str(spec.mesh_file))
    if original is not None:
        return f"{original} (turned to its rest pose)"
    return f"mesh_file {str(spec.mesh_file)!r}"


def check_mesh_source(spec: ObjectSpec) -> None:
    """The file checks of a ``shape="mesh"`` spec: its ``mesh_file`` is an existing file
    (a directory is named as one) or its ``mesh_generator`` a registered name. The spec
    itself checks that it has exactly one of them and its ``size_m`` extents."""
    _check_source_exists(spec)


def resolve_object(spec: ObjectSpec) -> ObjectSpec:
    """``spec`` with what needs its file checked and filled in: a ``shape="mesh"`` object's
    source exists (:func:`check_mesh_source`) and ``size_m=None`` becomes its surface's own
    size (:func:`native_size_m`, which reads and checks the surface). Other specs are
    returned as they are. ``ValueError`` naming the file or generator otherwise."""
    if spec.shape != "mesh":
        return spec
    check_mesh_source(spec)
    if spec.size_m is None:
        spec = replace(spec, size_m=native_size_m(spec))
    return spec


def native_size_m(spec: ObjectSpec) -> tuple[float, float, float]:
    """The bounding box of a ``shape="mesh"`` spec's surface in its own units read as metres
    (what ``size_m=None`` means), refused outside :data:`MESH_EXTENT_RANGE_M` with the source,
    the field and the limit named (a file in millimetres is 1000 times too large)."""
    _check_source_exists(spec)
    vertices, _ = _native_surface(spec)
    extents = tuple(float(e) for e in np.ptp(vertices, axis=0))
    low, high = MESH_EXTENT_RANGE_M
    if min(extents) < low or max(extents) > high:
        box = " x ".join(f"{e:.4g}" for e in extents)
        hint = (
            "a file in millimetres or centimetres?"
            if max(extents) > high
            else "too small to mesh and to grasp."
        )
        raise ValueError(
            f"{mesh_source(spec)}: with size_m=None its coordinates are read as metres, but "
            f"its bounding box is {box} m; each extent must be in [{low}, {high}] m (the "
            f"size_m limit for mesh objects): {hint} Give size_m (the object's bounding box in "
            "metres) to scale it."
        )
    return extents  # type: ignore[return-value]


def object_surface(spec: ObjectSpec) -> trimesh.Trimesh:
    """The closed surface of a ``shape="mesh"`` spec, scaled to ``size_m`` with its
    bounding box's bottom-centre at the origin (a fresh copy)."""
    vertices, faces = _native_surface(spec)
    return _scaled(vertices, faces, spec.resolved_size_m)


def read_mesh_file(path: str | Path) -> trimesh.Trimesh:
    """Load a mesh file and check that it bounds a volume: not empty, closed (no open edges),
    manifold (no edge on more than two triangles). ``ValueError`` naming the file and the
    reason otherwise. Inconsistent winding and inside-out orientation are repaired."""
    vertices, faces = _file_surface(str(path), *_file_stamp(path))
    return trimesh.Trimesh(vertices, faces, process=False)


def _check_source_exists(spec: ObjectSpec) -> None:
    has_file, has_generator = spec.mesh_file is not None, spec.mesh_generator is not None
    if has_file == has_generator:
        raise ValueError(
            'shape="mesh" needs exactly one of mesh_file (a closed triangle mesh file) and '
            "mesh_generator (a surface registered in tactile_core.scene.shapes.SURFACES), got "
            f"mesh_file={spec.mesh_file!r}, mesh_generator={spec.mesh_generator!r}"
        )
    if has_file:
        _check_is_file(str(spec.mesh_file))
    if has_generator:
        SURFACES.get(spec.mesh_generator)  # type: ignore[arg-type]


def _check_is_file(path: str) -> None:
    where = f"mesh_file {path!r}"
    if Path(path).is_dir():
        raise ValueError(f"{where} is a directory, not a mesh file: name the file inside it")
    if not Path(path).is_file():
        raise ValueError(f"{where} does not exist")


def _file_stamp(path: str | Path) -> tuple[int, int]:
    _check_is_file(str(path))
    try:
        st = Path(path).stat()
    except OSError:
        raise ValueError(f"mesh_file {str(path)!r} does not exist") from None
    return st.st_mtime_ns, st.st_size


def _native_surface(spec: ObjectSpec) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    if spec.mesh_generator is not None:
        return _generated_surface(spec.mesh_generator)
    assert spec.mesh_file is not None  # guaranteed by ObjectSpec
    return _file_surface(str(spec.mesh_file), *_file_stamp(spec.mesh_file))


@functools.lru_cache(maxsize=64)
def _file_surface(
    path: str, mtime_ns: int, size: int
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    where = f"mesh_file {path!r}"
    if size == 0:
        raise ValueError(
            f"{where} is empty (0 bytes): a closed triangle mesh needs at least 4 triangles"
        )
    try:
        # process=False: the checks below see the file as written (a NaN vertex, not a hole).
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as err:  # trimesh raises many types for unreadable files
        raise ValueError(
            f"{where} cannot be read as a triangle mesh ({type(err).__name__}: {err})"
        ) from None
    return _closed_surface(mesh, where)


def _generated_surface(name: str) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    return _generated_surface_of(name, SURFACES.get(name))


@functools.lru_cache(maxsize=64)
def _generated_surface_of(
    name: str, generator: Any
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    mesh = generator()
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(
            f"mesh_generator {name!r} must return a trimesh.Trimesh, got {type(mesh).__name__}"
        )
    return _closed_surface(mesh, f"mesh_generator {name!r}")


def _closed_surface(mesh: Any, where: str) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Check and tidy a surface; read-only (vertices, faces) arrays in the source's units."""
    faces_found = len(mesh.faces) if isinstance(mesh, trimesh.Trimesh) else 0
    if faces_found < 4:
        raise ValueError(
            f"{where} holds no closed triangle mesh: {faces_found} triangles found, at "
            "least 4 needed"
        )
    raw = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.isfinite(raw).all():
        # Checked before any tidying: a NaN vertex would otherwise show up as a hole.
        bad = int((~np.isfinite(raw).all(axis=1)).sum())
        raise ValueError(
            f"{where} has {bad} vertices that are not finite numbers (NaN or inf), 0 allowed"
        )
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)  # merges duplicates
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    _, counts = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
    holes, shared = int((counts == 1).sum()), int((counts > 2).sum())
    if holes:
        raise ValueError(
            f"{where} is not watertight (open): {holes} edges lie on one triangle only, 0 "
            "allowed; a soft object needs a closed surface (fill its holes first)"
        )
    if shared:
        raise ValueError(
            f"{where} is not watertight (non-manifold): {shared} edges are shared by more "
            "than two triangles, 0 allowed"
        )
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
    if mesh.volume < 0:
        mesh.invert()
    if not mesh.volume > 0:
        raise ValueError(f"{where} encloses no volume (flat or degenerate)")
    mesh = _united_parts(mesh)
    vertices = np.array(mesh.vertices, dtype=np.float64)
    faces = np.array(mesh.faces, dtype=np.int64)
    vertices.setflags(write=False)
    faces.setflags(write=False)
    return vertices, faces


UNION_VOLUME_TOLERANCE = 1e-6
"""Relative volume by which the union of a surface's parts must fall short of their sum (or
the parts' count must drop) for the union to replace the surface: parts that only lie side
by side are kept as they are, bit for bit."""


def union_available() -> bool:
    """Whether overlapping parts can be united (the optional ``manifold3d`` package, the
    ``mesh`` extra, is installed)."""
    return importlib.util.find_spec("manifold3d") is not None


def _united_parts(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """``mesh`` with its overlapping closed parts united into one closed surface (manifold3d's
    exact boolean union, through trimesh), or ``mesh`` itself where it has one part, where its
    parts do not overlap, or where manifold3d is not installed (fTetWild then refuses a
    surface that intersects itself, naming it). Overlapping parts, such as the convex pieces
    of a decomposition, count their shared volume twice and cannot be filled with tetrahedra
    as they are; their union is the solid they describe."""
    parts = mesh.split(only_watertight=False)
    if len(parts) < 2 or not union_available():
        return mesh
    for part in parts:
        if part.volume < 0:
            part.invert()
    union = trimesh.boolean.union(parts, engine="manifold")
    if not isinstance(union, trimesh.Trimesh):
        return mesh  # the union failed: the checks downstream name the surface's fault
    # Tidied as any input is (and as the float32 copy of a rest pose is read back): where
    # parts share faces exactly, the union holds zero-area slivers whose removal would open
    # it; such a union is not used, and the surface is refused downstream as it is.
    union = trimesh.Trimesh(union.vertices, union.faces, process=True)
    union.update_faces(union.nondegenerate_faces())
    union.remove_unreferenced_vertices()
    if not union.is_volume:
        return mesh
    total = float(sum(p.volume for p in parts))
    fewer = len(union.split(only_watertight=False)) < len(parts)
    if not fewer and union.volume >= total * (1.0 - UNION_VOLUME_TOLERANCE):
        return mesh
    return union


def _scaled(
    vertices: NDArray[np.float64], faces: NDArray[np.int64], size_m: tuple[float, ...]
) -> trimesh.Trimesh:
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    scale = np.asarray(size_m, dtype=np.float64) / (hi - lo)
    v = (vertices - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]) * scale
    # Snapped to a nanometre grid: the hash of the input (the cache key) then does not depend
    # on the last bits of the trigonometry or the file parser of one machine.
    v = np.round(v / _SNAP_M) * _SNAP_M
    return trimesh.Trimesh(v, np.array(faces), process=False)


def surface_parts(spec: ObjectSpec) -> int:
    """How many disjoint closed parts the surface of a ``shape="mesh"`` spec has (connected
    components of its triangles, joined through shared edges)."""
    _, faces = _native_surface(spec)
    adjacency = trimesh.graph.face_adjacency(faces=faces)
    return len(trimesh.graph.connected_components(adjacency, nodes=np.arange(len(faces))))
