"""The meshes of objects: one shared mesh per geometry in a process, and the caches of
``shape="mesh"`` meshes by the hash of their input (in memory, the shipped
:data:`PINNED_MESH_DIR`, the user's :func:`mesh_cache_dir`)."""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import warnings
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from tactile_core.base.atomic import atomic_path
from tactile_core.meshing.extrusion import extruded_mesh
from tactile_core.meshing.ftetwild import (
    DECIMATE_ABOVE_FACES,
    ENVELOPE_MIN_PER_EDGE,
    ENVELOPE_PER_EDGE,
    MAX_MESHER_RUNS,
    NODE_BUDGET_GROWTH,
    NODE_SEARCH_TOLERANCE,
    OFFSET_ABOVE,
    mesher_is_seeded,
    tetrahedralize_within_budgets,
)
from tactile_core.meshing.quality import QUALITY_LIMITS
from tactile_core.meshing.surface import (
    _SNAP_M,
    _file_stamp,
    mesh_source,
    object_surface,
    resolve_object,
)
from tactile_core.meshing.tetmesh import TetMesh, _boundary_faces, save_tet_mesh
from tactile_core.specs import NODE_BUDGET_RANGE, ObjectSpec


def tetrahedralize(spec: ObjectSpec) -> TetMesh:
    """The object's tetrahedral mesh. Boxes and cylinders: extruded at
    ``spec.mesh_resolution_m``, or graded under the pads (:mod:`tactile_core.physics.grading`) when
    ``spec.contact_resolution_m`` is set. ``shape="mesh"``: :func:`tetrahedralize_surface` at
    ``spec.node_budget``, cached by the hash of its input, so the same spec gives the same
    nodes in the same order in every call and every process (see the module docstring);
    ``ValueError`` naming the file or generator when its surface cannot be used. Callers get
    their own copies of the arrays. A mesh spec of ``size_m=None`` is resolved first
    (:func:`resolve_object`)."""
    if spec.shape == "mesh":
        return _mesh_object(resolve_object(spec))
    return extruded_mesh(spec)


OBJECT_MESH_CACHE_SIZE = 64
"""Shared meshes :func:`object_mesh` keeps (least recently used dropped first)."""


_SHARED_MESHES: OrderedDict[tuple[Any, ...], TetMesh] = OrderedDict()


def object_mesh(spec: ObjectSpec) -> TetMesh:
    """The one tetrahedral mesh of ``spec`` in this process, shared by the env, the sensors
    and every backend: equal specs (and specs that differ only in fields the geometry does
    not depend on, such as mass or material) give the same object (``is``), with read-only
    arrays. Its node order is the contract: backends report
    :attr:`tactile_core.physics.backend.BackendState.object_vertices` row i as node i of its
    ``vertices``. Use :func:`tetrahedralize` for a private, writable copy."""
    spec = resolve_object(spec)
    key = geometry_key(spec)
    mesh = _SHARED_MESHES.get(key)
    if mesh is not None:
        _SHARED_MESHES.move_to_end(key)
        return mesh
    mesh = tetrahedralize(spec)
    for array in (mesh.vertices, mesh.tets, mesh.surface_faces):
        array.setflags(write=False)  # shared: a consumer that writes would move everyone's
    _SHARED_MESHES[key] = mesh
    while len(_SHARED_MESHES) > OBJECT_MESH_CACHE_SIZE:
        _SHARED_MESHES.popitem(last=False)
    return mesh


def geometry_key(spec: ObjectSpec) -> tuple[Any, ...]:
    """What :func:`object_mesh` keys its shared meshes by: the fields the tetrahedral mesh
    depends on, and the modification time and size of a mesh file (an edited file is meshed
    anew). Caches of things derived from the mesh key by it too."""
    stamp = _file_stamp(spec.mesh_file) if spec.mesh_file is not None else None
    return (_geometry_key(spec), stamp)


def _geometry_key(spec: ObjectSpec) -> tuple[Any, ...]:
    # The fields tetrahedralize reads; the rest (name, mass, material, colour) do not change
    # the nodes, so objects that differ only there share one mesh.
    return (
        spec.shape,
        spec.size_m,
        spec.mesh_file,
        spec.mesh_generator,
        spec.node_budget,
        spec.mesh_resolution_m,
        spec.contact_resolution_m,
        spec.contact_patch_m if spec.contact_resolution_m is not None else None,
    )


PINNED_MESH_DIR = Path(__file__).resolve().parents[1] / "assets" / "tetmesh"
"""Tetrahedral meshes shipped with the package (the shipped shapes), by input hash."""


CACHE_ENV = "TACTILE_GRASP_CACHE_DIR"
"""Environment variable naming the folder of the on-disk mesh cache."""


_PIPELINE = "tetrahedralize_surface/4"  # part of every cache key: bump when the pipeline changes
_PINNED_PIPELINE = "tetrahedralize_surface/3"  # the key the shipped meshes were pinned under


_MEMORY_CACHE: dict[str, tuple[NDArray[np.float64], NDArray[np.int64]]] = {}


_WARNED_CACHE = False


def mesh_cache_dir() -> Path:
    """The on-disk cache of tetrahedral meshes: ``$TACTILE_GRASP_CACHE_DIR`` if set, else
    ``$XDG_CACHE_HOME/tactile-grasp/tetmesh`` (``~/.cache/...`` by default). Created on first
    write, never at import."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "tactile-grasp" / "tetmesh"


def clear_mesh_cache() -> None:
    """Forget the meshes held in memory (the on-disk caches stay)."""
    _MEMORY_CACHE.clear()
    _SHARED_MESHES.clear()
    _surface_and_key.cache_clear()


@functools.cache
def mesher_settings() -> str:
    """Everything besides the surface and the budget that changes a ``shape="mesh"`` mesh:
    the pipeline's version and constants, the quality limits, the budget steps, pytetwild's
    version and whether its random source is seeded here (part of :func:`mesh_cache_key`)."""
    try:
        version = importlib.metadata.version("pytetwild")
    except importlib.metadata.PackageNotFoundError:
        version = "absent"
    return "|".join(
        [
            _PIPELINE,
            f"pytetwild={version}",
            f"seeded={mesher_is_seeded() if version != 'absent' else False}",
            f"limits={QUALITY_LIMITS!r}",
            f"decimate={DECIMATE_ABOVE_FACES},envelope={ENVELOPE_MIN_PER_EDGE}-{ENVELOPE_PER_EDGE}",
            f"runs={MAX_MESHER_RUNS},near={NODE_SEARCH_TOLERANCE},offset={OFFSET_ABOVE}",
            f"budgets=x{NODE_BUDGET_GROWTH} to {NODE_BUDGET_RANGE[1]}",
        ]
    )


def _surface_hash(prefix: str, surface: trimesh.Trimesh) -> str:
    h = hashlib.sha256(prefix.encode())
    h.update(np.round(np.asarray(surface.vertices) / _SNAP_M).astype(np.int64).tobytes())
    h.update(np.asarray(surface.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:32]


def mesh_cache_key(surface: trimesh.Trimesh, node_budget: int) -> str:
    """Hash of everything that determines a mesh: the scaled input surface (the file's content
    as read, not its name or date), the budget and :func:`mesher_settings`."""
    return _surface_hash(f"{mesher_settings()}|{int(node_budget)}|", surface)


def pinned_mesh_key(surface: trimesh.Trimesh, node_budget: int) -> str:
    """The key of a shipped mesh in :data:`PINNED_MESH_DIR`: the surface and the budget under
    the pipeline version the shipped meshes were made with (they are read, never remade)."""
    return _surface_hash(f"{_PINNED_PIPELINE}|{int(node_budget)}|", surface)


@functools.lru_cache(maxsize=128)
def _surface_and_key(spec: ObjectSpec, stamp: tuple[int, int] | None) -> tuple[Any, str, str]:
    surface = object_surface(spec)
    budget = spec.node_budget
    return surface, mesh_cache_key(surface, budget), pinned_mesh_key(surface, budget)


def _mesh_object(spec: ObjectSpec) -> TetMesh:
    stamp = None if spec.mesh_file is None else _file_stamp(spec.mesh_file)
    surface, key, pinned = _surface_and_key(spec, stamp)
    arrays = _MEMORY_CACHE.get(key)
    if arrays is None:
        arrays = _read_cached(PINNED_MESH_DIR / f"{pinned}.npz") or _read_cached(
            mesh_cache_dir() / f"{key}.npz"
        )
    if arrays is None:
        mesh, _ = tetrahedralize_within_budgets(
            surface, spec.node_budget, NODE_BUDGET_RANGE[1], where=mesh_source(spec)
        )
        arrays = _store(mesh_cache_dir() / f"{key}.npz", mesh)
    _MEMORY_CACHE[key] = arrays
    vertices, tets = arrays
    return TetMesh(vertices.copy(), tets.copy(), _boundary_faces(tets))


def pinned_mesh_path(spec: ObjectSpec) -> Path:
    """Where a shipped mesh of ``spec`` (a ``shape="mesh"`` spec) lives in
    :data:`PINNED_MESH_DIR`, whether or not it exists."""
    spec = resolve_object(spec)
    stamp = None if spec.mesh_file is None else _file_stamp(spec.mesh_file)
    return PINNED_MESH_DIR / f"{_surface_and_key(spec, stamp)[2]}.npz"


def _read_cached(path: Path) -> tuple[NDArray[np.float64], NDArray[np.int64]] | None:
    try:
        with np.load(path) as data:
            vertices = np.array(data["vertices"], dtype=np.float64)
            tets = np.array(data["tets"], dtype=np.int64)
    except (OSError, KeyError, ValueError):
        return None
    if vertices.ndim != 2 or vertices.shape[1] != 3 or tets.ndim != 2 or tets.shape[1] != 4:
        return None
    vertices.setflags(write=False)
    tets.setflags(write=False)
    return vertices, tets


def _store(path: Path, mesh: TetMesh) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Write ``mesh`` unless another process got there first (then use its mesh: everyone
    agrees on the first one written); return what the file holds."""
    global _WARNED_CACHE
    ours = (mesh.vertices.copy(), mesh.tets.copy())
    for a in ours:
        a.setflags(write=False)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # overwrite=False: published only if absent, so the first process to write wins.
        with atomic_path(path, unique=True, overwrite=False) as tmp:
            save_tet_mesh(tmp, mesh)
    except OSError as err:
        if not _WARNED_CACHE:
            warnings.warn(
                f"cannot write the mesh cache {str(path.parent)!r} ({err}); meshes are kept in "
                f"memory only, so another process may mesh the same object differently. Set "
                f"{CACHE_ENV} to a writable folder.",
                RuntimeWarning,
                stacklevel=3,
            )
            _WARNED_CACHE = True
        return ours
    return _read_cached(path) or ours
