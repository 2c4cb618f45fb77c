"""Tetrahedral meshes of deformable objects, built from an :class:`ObjectSpec`.

The package is split by job; every name is exported here:

- :mod:`.tetmesh`: the :class:`TetMesh` type (nodes, tetrahedra, boundary) and VTK output;
- :mod:`.extrusion`: boxes and cylinders, a 2-D triangulation of the cross-section extruded
  into layers of prisms, each cut into three tetrahedra by a global vertex-order rule (so
  neighbouring prisms share their diagonals and the mesh is conforming, with no slivers);
- :mod:`.surface`: the closed input surface of a ``shape="mesh"`` object, from a file or from a
  generator registered in :data:`SURFACES`, checked (closed, manifold, finite; ``ValueError``
  naming the source otherwise) and scaled to ``size_m``; :func:`resolve_object`;
- :mod:`.quality`: :func:`mesh_quality` and the :data:`QUALITY_LIMITS` a mesh must meet;
- :mod:`.ftetwild`: :func:`tetrahedralize_surface`, the fTetWild pipeline;
- :mod:`.cache`: :func:`tetrahedralize` and :func:`object_mesh`, and the caches.

A ``shape="mesh"`` object goes through :func:`tetrahedralize_surface`: the surface is decimated
when dense (fast-simplification, quadric error), then filled with tetrahedra by fTetWild
(pytetwild) with a target edge length and an envelope (how far the boundary may stray from the
input) searched for so that the mesh has about ``node_budget`` nodes. The boundary nodes are
then projected onto the input surface, and where the input is curved (coarse chords cut inside
it) the boundary is offset along its normals so that volume and area errors come out equal and
opposite. The result must pass :data:`QUALITY_LIMITS` (volume and area within a few percent,
watertight manifold boundary, no inverted or sliver tetrahedra). Every mesh is stored by the
hash of its input and of every setting that changes it (:func:`mesh_cache_key`): in memory, in
:data:`PINNED_MESH_DIR` (the shipped shapes) and in the user's cache folder
(:func:`mesh_cache_dir`). fTetWild runs in a fresh worker process with its random source
seeded (:class:`FTetWildProcess`), so two processes with empty caches mesh the same surface
into the same arrays. A mesh that fails its checks at ``node_budget`` is tried again at larger
budgets, step by step up to the top of the allowed range
(:func:`tetrahedralize_within_budgets`).

The node order is the contract with the backends: :func:`object_mesh` gives the env, the sensors
and every backend the same read-only mesh of an object (built once per process), a backend
reports the deformed positions of its ``vertices`` in this order, and the core renders
``surface_faces`` over them.
"""

from __future__ import annotations

from tactile_core.meshing.cache import (
    CACHE_ENV,
    OBJECT_MESH_CACHE_SIZE,
    PINNED_MESH_DIR,
    clear_mesh_cache,
    geometry_key,
    mesh_cache_dir,
    mesh_cache_key,
    mesher_settings,
    object_mesh,
    pinned_mesh_key,
    pinned_mesh_path,
    tetrahedralize,
)
from tactile_core.meshing.extrusion import (
    _disk_points as _disk_points,  # the sensing surface's disks
)
from tactile_core.meshing.extrusion import extruded_mesh
from tactile_core.meshing.ftetwild import (
    DECIMATE_ABOVE_FACES,
    ENVELOPE_MIN_PER_EDGE,
    ENVELOPE_PER_EDGE,
    FTETWILD_DEBUG_FILE,
    MAX_MESHER_RUNS,
    NODE_BUDGET_GROWTH,
    NODE_SEARCH_TOLERANCE,
    OFFSET_ABOVE,
    FTetWildProcess,
    MesherError,
    mesher_is_seeded,
    node_budget_steps,
    tetrahedralize_surface,
    tetrahedralize_within_budgets,
    timed_tetrahedralize_surface,
)
from tactile_core.meshing.quality import (
    QUALITY_LIMITS,
    MeshQuality,
    QualityLimits,
    dihedral_angles_deg,
    mesh_quality,
)
from tactile_core.meshing.surface import (
    SURFACES,
    SurfaceGenerator,
    check_mesh_source,
    load_scaled_mesh,
    mesh_source,
    native_size_m,
    object_surface,
    read_mesh_file,
    register_surface,
    resolve_object,
    surface_parts,
)
from tactile_core.meshing.tetmesh import TetMesh, save_tet_mesh, write_vtk

__all__ = [
    "CACHE_ENV",
    "DECIMATE_ABOVE_FACES",
    "ENVELOPE_MIN_PER_EDGE",
    "ENVELOPE_PER_EDGE",
    "FTETWILD_DEBUG_FILE",
    "MAX_MESHER_RUNS",
    "NODE_BUDGET_GROWTH",
    "NODE_SEARCH_TOLERANCE",
    "OBJECT_MESH_CACHE_SIZE",
    "OFFSET_ABOVE",
    "PINNED_MESH_DIR",
    "QUALITY_LIMITS",
    "SURFACES",
    "FTetWildProcess",
    "MeshQuality",
    "MesherError",
    "QualityLimits",
    "SurfaceGenerator",
    "TetMesh",
    "check_mesh_source",
    "clear_mesh_cache",
    "dihedral_angles_deg",
    "extruded_mesh",
    "geometry_key",
    "load_scaled_mesh",
    "mesh_cache_dir",
    "mesh_cache_key",
    "mesh_quality",
    "mesh_source",
    "mesher_is_seeded",
    "mesher_settings",
    "native_size_m",
    "node_budget_steps",
    "object_mesh",
    "object_surface",
    "pinned_mesh_key",
    "pinned_mesh_path",
    "read_mesh_file",
    "register_surface",
    "resolve_object",
    "save_tet_mesh",
    "surface_parts",
    "tetrahedralize",
    "tetrahedralize_surface",
    "tetrahedralize_within_budgets",
    "timed_tetrahedralize_surface",
    "write_vtk",
]
