"""Tetrahedral meshes of deformable objects, built from an :class:`ObjectSpec`.

Cylinders and boxes are meshed by extruding a 2-D triangulation of their cross-section into
layers of prisms, each cut into three tetrahedra by a global vertex-order rule (so neighbouring
prisms share their diagonals and the mesh is conforming, with no slivers).

A ``shape="mesh"`` object (a closed triangle mesh from a file or from a generator registered in
:data:`tactile_core.shapes.SURFACES`, convex or not) goes through :func:`tetrahedralize_surface`:
the surface is checked (closed, manifold; ``ValueError`` naming the source otherwise), scaled to
``size_m``, decimated when dense (fast-simplification, quadric error), then filled with
tetrahedra by fTetWild (pytetwild) with a target edge length and an envelope (how far the
boundary may stray from the input) searched for so that the mesh has about ``node_budget``
nodes. The boundary nodes are then projected onto the input surface, and where the input is
curved (coarse chords cut inside it) the boundary is offset along its normals so that volume
and area errors come out equal and opposite. The result must pass :data:`QUALITY_LIMITS`
(volume and area within a few percent, watertight manifold boundary, no inverted or sliver
tetrahedra); a run that fails is retried, as fTetWild is random. fTetWild
is not reproducible from run to run (it draws from ``std::random_device``), so every mesh is
stored by the hash of its input: in memory, in :data:`PINNED_MESH_DIR` (the shipped shapes) and
in the user's cache folder (:func:`mesh_cache_dir`). The same spec thus gives the same nodes in
the same order in every call and every process on a machine, and the shipped shapes on every
machine.

The node order is the contract with the backends: :func:`object_mesh` gives the env, the sensors
and every backend the same read-only mesh of an object (built once per process), a backend
reports the deformed positions of its ``vertices`` in this order, and the core renders
``surface_faces`` over them.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import math
import os
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import Delaunay

from . import grading
from .atomic import atomic_path
from .registry import Registry
from .specs import MESH_EXTENT_RANGE_M, ObjectSpec

SurfaceGenerator = Callable[[], trimesh.Trimesh]
"""``() -> trimesh.Trimesh``: a closed surface in metres, the same every call."""

SURFACES: Registry[SurfaceGenerator] = Registry("mesh_generator", group="tactile_grasp.surfaces")
"""Closed surfaces built by code, by name: ``ObjectSpec.mesh_generator`` names one
(:mod:`tactile_core.shapes` registers the shipped ones)."""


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


@dataclass(frozen=True, eq=False)
class TetMesh:
    """Nodes, tetrahedra and the outward-oriented boundary triangles, in the object frame."""

    vertices: NDArray[np.float64]
    """(N, 3) node positions (m), object frame (bottom-centre origin, z up)."""
    tets: NDArray[np.int64]
    """(M, 4) node indices, each tetrahedron positively oriented."""
    surface_faces: NDArray[np.int64]
    """(F, 3) node indices of the boundary triangles, counter-clockwise seen from outside."""

    @property
    def surface_vertex_indices(self) -> NDArray[np.int64]:
        """Indices of the nodes that lie on the boundary."""
        return np.unique(self.surface_faces)

    def tet_volumes(self, vertices: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Signed volumes (m^3) of every tetrahedron, at rest or for given node positions."""
        v = self.vertices if vertices is None else vertices
        a, b, c, d = (v[self.tets[:, i]] for i in range(4))
        return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0

    def volume(self, vertices: NDArray[np.float64] | None = None) -> float:
        return float(self.tet_volumes(vertices).sum())

    def edges(self) -> NDArray[np.int64]:
        """(E, 2) unique node pairs joined by a tetrahedron edge, sorted per row."""
        pairs = np.stack([self.tets[:, [0, 0, 0, 1, 1, 2]], self.tets[:, [1, 2, 3, 2, 3, 3]]], -1)
        pairs = np.sort(pairs.reshape(-1, 2), axis=1)
        return np.unique(pairs, axis=0)

    def surface_mesh(self, vertices: NDArray[np.float64] | None = None) -> trimesh.Trimesh:
        """The boundary as a trimesh (all nodes kept, so indices match ``vertices``)."""
        v = self.vertices if vertices is None else vertices
        return trimesh.Trimesh(v, self.surface_faces, process=False, validate=False)


def tetrahedralize(spec: ObjectSpec) -> TetMesh:
    """The object's tetrahedral mesh. Boxes and cylinders: extruded at
    ``spec.mesh_resolution_m``, or graded under the pads (:mod:`tactile_core.grading`) when
    ``spec.contact_resolution_m`` is set. ``shape="mesh"``: :func:`tetrahedralize_surface` at
    ``spec.node_budget``, cached by the hash of its input, so the same spec gives the same
    nodes in the same order in every call and every process (see the module docstring);
    ``ValueError`` naming the file or generator when its surface cannot be used. Callers get
    their own copies of the arrays. A mesh spec of ``size_m=None`` is resolved first
    (:func:`resolve_object`)."""
    if spec.shape == "mesh":
        return _mesh_object(resolve_object(spec))
    sx, sy, sz = spec.resolved_size_m
    h, fine, patch = spec.mesh_resolution_m, spec.contact_resolution_m, spec.contact_patch_m
    uniform_zs = np.linspace(0.0, sz, max(2, math.ceil(sz / h)) + 1)
    if spec.shape == "box":
        if fine is None:
            xs, ys = (np.linspace(-e / 2, e / 2, max(2, math.ceil(e / h)) + 1) for e in (sx, sy))
            zs = uniform_zs
        else:
            xs, ys, zs = grading.box_axes((sx, sy, sz), fine, h, patch)
        points = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
        return _extrude(points, _grid_triangles(len(xs) - 1, len(ys) - 1), zs)
    if fine is None:
        points, zs = _disk_points(sx / 2, h), uniform_zs
    else:
        points, zs = grading.cylinder_axes(sx / 2, sz, fine, h, patch)
    return _extrude(points, Delaunay(points).simplices, zs)


OBJECT_MESH_CACHE_SIZE = 64
"""Shared meshes :func:`object_mesh` keeps (least recently used dropped first)."""
_SHARED_MESHES: OrderedDict[tuple[Any, ...], TetMesh] = OrderedDict()


def object_mesh(spec: ObjectSpec) -> TetMesh:
    """The one tetrahedral mesh of ``spec`` in this process, shared by the env, the sensors
    and every backend: equal specs (and specs that differ only in fields the geometry does
    not depend on, such as mass or material) give the same object (``is``), with read-only
    arrays. Its node order is the contract: backends report
    :attr:`tactile_core.backend.BackendState.object_vertices` row i as node i of its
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


def load_scaled_mesh(path: str | Path, size_m: tuple[float, float, float]) -> trimesh.Trimesh:
    """Load a closed mesh file (checked as :func:`read_mesh_file` does) and scale/translate it
    to the bounding box ``size_m`` with the bottom-centre at the origin."""
    vertices, faces = _file_surface(str(path), *_file_stamp(path))
    return _scaled(vertices, faces, size_m)


def _grid_triangles(nx: int, ny: int) -> NDArray[np.int64]:
    def idx(i: int, j: int) -> int:
        return i * (ny + 1) + j

    tris = []
    for i in range(nx):
        for j in range(ny):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tris += [(a, b, c), (a, c, d)]
    return np.asarray(tris, dtype=np.int64)


def _disk_points(radius: float, h: float) -> NDArray[np.float64]:
    rings = max(1, math.ceil(radius / h))
    points = [np.zeros((1, 2))]
    for k in range(1, rings + 1):
        r = radius * k / rings
        # A multiple of 4 puts outer vertices on the x and y axes: the width is exact.
        n = 4 * max(2, math.ceil(2 * math.pi * r / h / 4))
        # Offset alternate inner rings by half a segment: better-shaped triangles.
        theta = (np.arange(n) + 0.5 * ((rings - k) % 2)) * 2 * math.pi / n
        points.append(np.stack([r * np.cos(theta), r * np.sin(theta)], -1))
    return np.vstack(points)


def _extrude(
    points2d: NDArray[np.float64], tris: NDArray[np.int64], zs: NDArray[np.float64]
) -> TetMesh:
    """Prisms of the 2-D triangles between consecutive heights ``zs``, three tets each."""
    n, layers = len(points2d), len(zs) - 1
    vertices = np.vstack([np.column_stack([points2d, np.full(n, z)]) for z in zs])
    tets = []
    for tri in np.sort(tris, axis=1):
        a, b, c = (int(v) for v in tri)
        for k in range(layers):
            lo, up = k * n, (k + 1) * n
            # Diagonal rule: each quad face is cut from its lower-index bottom vertex to the
            # higher-index top vertex, the same choice on both sides of the face.
            tets += [
                (a + lo, b + lo, c + lo, c + up),
                (a + lo, b + lo, b + up, c + up),
                (a + lo, a + up, b + up, c + up),
            ]
    return _finish(vertices, np.asarray(tets, dtype=np.int64))


def _finish(
    vertices: NDArray[np.float64], tets: NDArray[np.int64], min_volume_fraction: float = 1e-3
) -> TetMesh:
    vertices = np.asarray(vertices, dtype=np.float64)
    tets = np.asarray(tets, dtype=np.int64)
    vol = _signed_volumes(vertices, tets)
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    vol = np.abs(vol)
    tets = tets[vol > min_volume_fraction * vol.mean()]
    # Drop nodes that no tetrahedron uses (possible after the Delaunay filter).
    used, inverse = np.unique(tets, return_inverse=True)
    vertices, tets = vertices[used], inverse.reshape(-1, 4)
    return TetMesh(vertices, tets, _boundary_faces(tets))


def _signed_volumes(v: NDArray[np.float64], tets: NDArray[np.int64]) -> NDArray[np.float64]:
    a, b, c, d = (v[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def _boundary_faces(tets: NDArray[np.int64]) -> NDArray[np.int64]:
    # Faces of a positively oriented tet (a, b, c, d), each counter-clockwise from outside.
    faces = tets[:, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def write_vtk(mesh: TetMesh, path: str | Path, transform_scale: float = 1.0) -> Path:
    """Write a legacy ASCII VTK unstructured grid of tetrahedra (the format PyBullet reads)."""
    path = Path(path)
    lines = [
        "# vtk DataFile Version 2.0",
        "tetrahedral mesh",
        "ASCII",
        "DATASET UNSTRUCTURED_GRID",
        f"POINTS {len(mesh.vertices)} double",
    ]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices * transform_scale]
    lines.append(f"CELLS {len(mesh.tets)} {5 * len(mesh.tets)}")
    lines += [f"4 {a} {b} {c} {d}" for a, b, c, d in mesh.tets]
    lines.append(f"CELL_TYPES {len(mesh.tets)}")
    lines += ["10"] * len(mesh.tets)
    path.write_text("\n".join(lines) + "\n")
    return path


# -- shape="mesh": closed triangle meshes from files or generators ----------------------------


@dataclass(frozen=True)
class QualityLimits:
    """What a tetrahedral mesh of a ``shape="mesh"`` object must satisfy, else ``ValueError``."""

    node_tolerance: float = 0.25
    """Node count within ``node_budget * (1 +- node_tolerance)``."""
    volume_error: float = 0.03
    """|volume / input volume - 1| at most this."""
    area_error: float = 0.03
    """|boundary area / input area - 1| at most this."""
    raw_volume_error: float = 0.15
    """Before the boundary offset: a larger loss means parts thinner than the target edge
    length vanished, or the surface intersects itself (overlaps count twice in its volume)."""
    min_dihedral_deg: float = 5.0
    """No tetrahedron with a dihedral angle below this (a sliver: stiff, tiny time steps)."""


QUALITY_LIMITS = QualityLimits()
DECIMATE_ABOVE_FACES = 2000
"""Denser input surfaces are first decimated to this many triangles (quadric error): the
envelope-bounded coarsening that follows costs time in proportion to the input size."""
ENVELOPE_PER_EDGE = 0.2
"""Largest fTetWild envelope (how far the boundary may stray from the input, m) as a fraction
of the target edge length: the chord error of an edge that follows a curved surface."""
ENVELOPE_MIN_PER_EDGE = 0.04
"""The envelope the search starts from (fraction of the edge length): enough for flat faces
and sharp edges, which then stay where they are."""
MAX_MESHER_RUNS = 12
"""fTetWild runs the node-count search may take; it stops at the first good mesh (usually the
first or second run). fTetWild is random: one CI run of the L-shaped test prism (budget 100)
found no mesh within 25% in 8 runs, against 0 failures in 50 repeats here, so the search keeps
going a little longer before it gives up."""
NODE_SEARCH_TOLERANCE = 0.12
"""The search stops at a node count this close to the budget (fraction): well inside
``QualityLimits.node_tolerance``, which fTetWild's run-to-run scatter could cross otherwise."""
"""fTetWild runs the node-budget search may take (each about 0.2-1 s for 100 nodes)."""
OFFSET_ABOVE = 0.005
"""Boundary nodes are projected onto the input surface; the boundary is then offset along its
normals only if the volume or the area misses the input's by more than this fraction (curved
surfaces, whose chords cut inside), so flat faces and sharp edges stay exactly in place."""
PINNED_MESH_DIR = Path(__file__).resolve().parent / "assets" / "tetmesh"
"""Tetrahedral meshes shipped with the package (the shipped shapes), by input hash."""
CACHE_ENV = "TACTILE_GRASP_CACHE_DIR"
"""Environment variable naming the folder of the on-disk mesh cache."""
_PIPELINE = "tetrahedralize_surface/3"  # part of every cache key: bump when the pipeline changes
_SNAP_M = 1e-9  # input vertices are rounded to this grid (m): hashes agree across machines


@dataclass(frozen=True)
class MeshQuality:
    """Measures of a tetrahedral mesh against the closed surface it was made from."""

    nodes: int
    tets: int
    surface_nodes: int
    volume_error: float
    """Signed relative volume error (mesh / input - 1)."""
    area_error: float
    """Signed relative boundary-area error (mesh / input - 1)."""
    surface_deviation_m: float
    """Two-sided distance between the boundary and the input surface (vertices, edge midpoints
    and face centroids of each, projected on the other), m: an estimate of the Hausdorff
    distance."""
    min_dihedral_deg: float
    max_dihedral_deg: float
    inverted: int
    """Tetrahedra of non-positive volume."""
    open_edges: int
    """Boundary edges on one boundary triangle only (holes)."""
    nonmanifold_edges: int
    """Boundary edges on more than two boundary triangles."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def dihedral_angles_deg(vertices: NDArray[np.float64], tets: NDArray[np.int64]) -> NDArray:
    """(M, 6) interior dihedral angles (degrees) of every tetrahedron, one per edge."""
    p = vertices[tets]
    normals = []
    for i in range(4):
        a, b, c = p[:, [j for j in range(4) if j != i]].transpose(1, 0, 2)
        n = np.cross(b - a, c - a)
        # Outward: away from the vertex opposite the face.
        n *= np.sign(np.einsum("ij,ij->i", n, a - p[:, i]))[:, None]
        normals.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300))
    angles = [
        np.pi - np.arccos(np.clip(np.einsum("ij,ij->i", normals[i], normals[j]), -1.0, 1.0))
        for i in range(4)
        for j in range(i + 1, 4)
    ]
    return np.degrees(np.stack(angles, axis=1))


def mesh_quality(
    mesh: TetMesh, reference: trimesh.Trimesh, *, deviation: bool = True
) -> MeshQuality:
    """Measure ``mesh`` against the closed surface ``reference`` it was made from (the
    surface deviation is NaN with ``deviation=False``: it costs the most)."""
    vol = mesh.tet_volumes()
    faces = mesh.surface_faces
    edges = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = mesh.surface_mesh()
    dihedral = dihedral_angles_deg(mesh.vertices, mesh.tets)
    return MeshQuality(
        nodes=len(mesh.vertices),
        tets=len(mesh.tets),
        surface_nodes=len(mesh.surface_vertex_indices),
        volume_error=float(vol.sum() / reference.volume - 1.0),
        area_error=float(boundary.area / reference.area - 1.0),
        surface_deviation_m=_two_sided_distance(boundary, reference) if deviation else math.nan,
        min_dihedral_deg=float(dihedral.min()),
        max_dihedral_deg=float(dihedral.max()),
        inverted=int((vol <= 0).sum()),
        open_edges=int((counts == 1).sum()),
        nonmanifold_edges=int((counts > 2).sum()),
    )


def _probe_points(mesh: trimesh.Trimesh) -> NDArray[np.float64]:
    v = np.asarray(mesh.vertices)
    corners = v[np.unique(mesh.faces)]  # not the interior nodes of a boundary mesh
    return np.vstack([corners, v[mesh.edges_unique].mean(axis=1), mesh.triangles_center])


def _two_sided_distance(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float:
    d_ab = trimesh.proximity.closest_point(b, _probe_points(a))[1]
    d_ba = trimesh.proximity.closest_point(a, _probe_points(b))[1]
    return float(max(d_ab.max(), d_ba.max()))


def mesh_source(spec: ObjectSpec) -> str:
    """How error messages name the surface of a ``shape="mesh"`` spec."""
    if spec.mesh_generator is not None:
        return f"mesh_generator {spec.mesh_generator!r}"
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
            "mesh_generator (a surface registered in tactile_core.shapes.SURFACES), got "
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
        mesh = trimesh.load(path, force="mesh")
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
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)  # merges duplicates
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if not np.isfinite(mesh.vertices).all():
        raise ValueError(f"{where} has vertices that are not finite numbers")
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
    vertices = np.array(mesh.vertices, dtype=np.float64)
    faces = np.array(mesh.faces, dtype=np.int64)
    vertices.setflags(write=False)
    faces.setflags(write=False)
    return vertices, faces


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


# -- cache --------------------------------------------------------------------------------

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


def mesh_cache_key(surface: trimesh.Trimesh, node_budget: int) -> str:
    """Hash of what determines a mesh: the scaled input surface, the budget, the pipeline."""
    h = hashlib.sha256(f"{_PIPELINE}|{int(node_budget)}|".encode())
    h.update(np.round(np.asarray(surface.vertices) / _SNAP_M).astype(np.int64).tobytes())
    h.update(np.asarray(surface.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:32]


@functools.lru_cache(maxsize=128)
def _surface_and_key(spec: ObjectSpec, stamp: tuple[int, int] | None) -> tuple[Any, str]:
    surface = object_surface(spec)
    return surface, mesh_cache_key(surface, spec.node_budget)


def _mesh_object(spec: ObjectSpec) -> TetMesh:
    stamp = None if spec.mesh_file is None else _file_stamp(spec.mesh_file)
    surface, key = _surface_and_key(spec, stamp)
    arrays = _MEMORY_CACHE.get(key)
    if arrays is None:
        arrays = _read_cached(PINNED_MESH_DIR / f"{key}.npz") or _read_cached(
            mesh_cache_dir() / f"{key}.npz"
        )
    if arrays is None:
        mesh = tetrahedralize_surface(surface, spec.node_budget, where=mesh_source(spec))
        arrays = _store(mesh_cache_dir() / f"{key}.npz", mesh)
    _MEMORY_CACHE[key] = arrays
    vertices, tets = arrays
    return TetMesh(vertices.copy(), tets.copy(), _boundary_faces(tets))


def save_tet_mesh(path: str | Path, mesh: TetMesh) -> Path:
    """Write ``mesh`` as the cache does (``.npz``: ``vertices`` float64, ``tets`` int64)."""
    path = Path(path)
    with open(path, "wb") as f:
        np.savez(f, vertices=mesh.vertices, tets=mesh.tets)
    return path


def pinned_mesh_path(spec: ObjectSpec) -> Path:
    """Where a shipped mesh of ``spec`` (a ``shape="mesh"`` spec) lives in
    :data:`PINNED_MESH_DIR`, whether or not it exists."""
    stamp = None if spec.mesh_file is None else _file_stamp(spec.mesh_file)
    return PINNED_MESH_DIR / f"{_surface_and_key(spec, stamp)[1]}.npz"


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


# -- the pipeline -------------------------------------------------------------------------


def tetrahedralize_surface(
    surface: trimesh.Trimesh,
    node_budget: int,
    *,
    where: str = "surface",
    limits: QualityLimits = QUALITY_LIMITS,
) -> TetMesh:
    """Fill a closed surface (m, as :func:`object_surface` gives it) with about
    ``node_budget`` nodes of well-shaped tetrahedra, checked against ``limits``.

    Not cached and not reproducible (fTetWild is not): :func:`tetrahedralize` is both.
    ``ValueError`` naming ``where`` when the result fails a check.
    """
    work = surface
    if len(work.faces) > DECIMATE_ABOVE_FACES:
        work = _decimated(surface, DECIMATE_ABOVE_FACES)
    diag = float(np.linalg.norm(work.extents))

    def edge_driven_nodes(edge: float) -> float:
        # An equilateral surface triangulation of edge L has ~0.87 L^2 of area per vertex;
        # about a quarter more nodes lie inside at this scale.
        return 1.25 * surface.area / (0.866 * edge**2)

    # Start with a tight envelope (sharp edges and flat faces stay exact) and the edge length
    # that the budget asks for; widen the envelope only while the boundary stays denser than
    # that edge length needs (a curved surface held by the envelope), else change the edge.
    edge = math.sqrt(1.25 * surface.area / (0.866 * node_budget))
    envelope = ENVELOPE_MIN_PER_EDGE * edge
    best: tuple[tuple[bool, float], TetMesh, list[str]] | None = None
    for run in range(MAX_MESHER_RUNS):
        vertices, tets = _ftetwild(work, edge, envelope / diag)
        raw = _oriented(vertices, tets, where)
        if run == 0:  # the tightest envelope: the volume says whether the input is sound
            _check_raw_volume(raw, surface, node_budget, where, limits)
        mesh = _finished(raw, surface, node_budget, where, limits)
        problems = _problems(mesh, surface, node_budget, limits)
        nodes = len(mesh.vertices)
        rank = (bool(problems), abs(math.log(nodes / node_budget)))
        if best is None or rank < best[0]:
            best = (rank, mesh, problems)
        near = abs(nodes / node_budget - 1.0) <= NODE_SEARCH_TOLERANCE
        if near and not problems:
            break
        if near:
            continue  # the count is right but the mesh is not: fTetWild again, as it is random
        excess = nodes / edge_driven_nodes(edge)
        if nodes > node_budget and excess > 1.3 and envelope < ENVELOPE_PER_EDGE * edge:
            # On a curved surface the spacing the envelope allows grows as its square root,
            # so the node count falls about as 1 / envelope.
            envelope = min(envelope * min(excess, 4.0), ENVELOPE_PER_EDGE * edge)
        else:
            # Node count ~ L^-2 (surface-dominated); damped so the search does not oscillate.
            ratio = (nodes / node_budget) ** 0.4
            edge *= ratio
            envelope *= ratio
    assert best is not None
    _, mesh, problems = best
    if problems:
        raise ValueError(
            f"{where} gave an unusable tetrahedral mesh at node_budget={node_budget}: "
            + "; ".join(problems)
            + " (a surface that intersects itself, or parts too thin for the budget?)"
        )
    return mesh


def _finished(
    mesh: TetMesh, surface: trimesh.Trimesh, budget: int, where: str, limits: QualityLimits
) -> TetMesh:
    """fTetWild's mesh with its boundary on the input surface, offset where the input is
    curved (see :func:`_balanced_offset`), bottom-centred."""
    mesh = _on_surface(mesh, surface, limits)
    _check_raw_volume(mesh, surface, budget, where, limits)
    volume_error = mesh.volume() / surface.volume - 1.0
    area_error = mesh.surface_mesh().area / surface.area - 1.0
    if max(abs(volume_error), abs(area_error)) > OFFSET_ABOVE:
        mesh = _balanced_offset(mesh, surface)
    return _bottom_centred(mesh)


def _check_raw_volume(
    mesh: TetMesh, surface: trimesh.Trimesh, budget: int, where: str, limits: QualityLimits
) -> float:
    raw = mesh.volume() / surface.volume - 1.0
    if abs(raw) > limits.raw_volume_error:
        raise ValueError(
            f"{where} cannot be meshed at node_budget={budget}: the tetrahedra hold "
            f"{100 * raw:+.1f}% of its volume (limit +-{100 * limits.raw_volume_error:g}%): "
            "it intersects itself (overlapping parts count twice in its volume), or has parts "
            "thinner than the target edge length (raise node_budget)"
        )
    return raw


def _problems(
    mesh: TetMesh, surface: trimesh.Trimesh, budget: int, limits: QualityLimits
) -> list[str]:
    """What keeps ``mesh`` from :data:`QUALITY_LIMITS` (empty: nothing)."""
    q = mesh_quality(mesh, surface, deviation=False)
    problems = []
    if abs(q.nodes / budget - 1.0) > limits.node_tolerance:
        problems.append(
            f"{q.nodes} nodes, outside node_budget={budget} +-{100 * limits.node_tolerance:g}%"
        )
    if abs(q.volume_error) > limits.volume_error:
        problems.append(
            f"volume off by {100 * q.volume_error:+.1f}% (limit +-{100 * limits.volume_error:g}%)"
        )
    if abs(q.area_error) > limits.area_error:
        problems.append(
            f"surface area off by {100 * q.area_error:+.1f}% (limit +-{100 * limits.area_error:g}%)"
        )
    if q.open_edges or q.nonmanifold_edges:
        problems.append(
            f"boundary not watertight: {q.open_edges} open and {q.nonmanifold_edges} "
            "non-manifold edges"
        )
    if q.inverted:
        problems.append(f"{q.inverted} inverted tetrahedra")
    if q.min_dihedral_deg < limits.min_dihedral_deg:
        problems.append(
            f"a sliver tetrahedron (dihedral angle {q.min_dihedral_deg:.2g} deg, limit "
            f">= {limits.min_dihedral_deg:g} deg)"
        )
    return problems


def _decimated(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    import fast_simplification

    v, f = fast_simplification.simplify(
        np.asarray(mesh.vertices, dtype=np.float64),
        np.asarray(mesh.faces, dtype=np.int32),
        target_count=faces,
    )
    out = trimesh.Trimesh(v, f, process=True)
    # Decimation can, rarely, pinch the surface: keep the input then (slower, not wrong).
    return out if out.is_watertight and out.is_winding_consistent and out.volume > 0 else mesh


@functools.cache
def _ftetwild_module() -> ModuleType:
    """pytetwild's compiled fTetWild wrapper. Loaded on its own: ``import pytetwild`` also
    imports PyVista (for its accessor), which this library neither needs nor declares."""
    spec = importlib.util.find_spec("pytetwild")
    locations = None if spec is None else spec.submodule_search_locations
    folder = locations[0] if locations else None
    found = sorted(Path(folder).glob("PyfTetWildWrapper*")) if folder else []
    if not found:
        raise ImportError(
            "meshing a shape='mesh' object needs pytetwild (pip install 'pytetwild>=0.4.2')"
        )
    loader_spec = importlib.util.spec_from_file_location(
        "pytetwild.PyfTetWildWrapper", str(found[0])
    )
    assert loader_spec is not None and loader_spec.loader is not None
    module = importlib.util.module_from_spec(loader_spec)
    loader_spec.loader.exec_module(module)
    return module


def _ftetwild(
    surface: trimesh.Trimesh, edge_m: float, envelope_rel: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    empty = np.zeros((0, 3)), np.zeros((0, 4), dtype=np.int32), np.zeros(0)
    # fTetWild writes a debug surface into the working directory whatever its log level;
    # remove it afterwards unless a file of that name was there before.
    debug_file = Path(FTETWILD_DEBUG_FILE)
    existed = debug_file.exists()
    try:
        return _ftetwild_call(surface, edge_m, envelope_rel, empty)
    finally:
        if not existed:
            debug_file.unlink(missing_ok=True)


FTETWILD_DEBUG_FILE = "__tracked_surface.stl"


def _ftetwild_call(
    surface: trimesh.Trimesh, edge_m: float, envelope_rel: float, empty: tuple
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    vertices, tets = _ftetwild_module().tetrahedralize_mesh(
        np.ascontiguousarray(surface.vertices, dtype=np.float64),
        np.ascontiguousarray(surface.faces, dtype=np.uint32),
        True,  # optimize: without it the mesh is full of slivers
        False,  # skip_simplify
        -1.0,  # edge_length_r: unused when edge_length_abs is given
        float(edge_m),  # edge_length_abs (m)
        float(envelope_rel),  # epsilon: envelope relative to the bounding-box diagonal
        10.0,  # stop_energy (AMIPS), fTetWild's default
        True,  # coarsen: as few elements as the quality allows
        1,  # num_threads: one (the result is not reproducible either way)
        20,  # num_opt_iter
        6,  # loglevel (quietest)
        True,  # quiet
        False,  # vtk_ordering
        False,  # disable_filtering
        *empty,  # no background sizing field
    )
    return np.asarray(vertices, dtype=np.float64), np.asarray(tets, dtype=np.int64)


def _oriented(vertices: NDArray[np.float64], tets: NDArray[np.int64], where: str) -> TetMesh:
    if len(tets) == 0:
        raise ValueError(f"{where}: the mesher returned no tetrahedra")
    vol = _signed_volumes(vertices, tets)
    if (vol < 0).sum() > (vol > 0).sum():  # fTetWild's vertex order is the mirror of ours
        tets = tets[:, [0, 2, 1, 3]]
    used, inverse = np.unique(tets, return_inverse=True)
    vertices, tets = vertices[used], inverse.reshape(-1, 4)
    return TetMesh(vertices, tets, _boundary_faces(tets))


def _on_surface(mesh: TetMesh, surface: trimesh.Trimesh, limits: QualityLimits) -> TetMesh:
    """Project the boundary nodes onto the input surface (they lie within the envelope of it),
    unless that would make a tetrahedron inverted or a sliver."""
    boundary = mesh.surface_vertex_indices
    closest = trimesh.proximity.closest_point(surface, mesh.vertices[boundary])[0]
    v = mesh.vertices.copy()
    v[boundary] = closest
    moved = TetMesh(v, mesh.tets, mesh.surface_faces)
    if (moved.tet_volumes() <= 0).any():
        return mesh
    if dihedral_angles_deg(v, mesh.tets).min() < limits.min_dihedral_deg:
        return mesh
    return moved


def _vertex_normals(mesh: TetMesh, vertices: NDArray[np.float64]) -> NDArray[np.float64]:
    f = mesh.surface_faces
    a, b, c = (vertices[f[:, i]] for i in range(3))
    face_n = np.cross(b - a, c - a)  # area-weighted, outward
    normals = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(normals, f[:, i], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def _balanced_offset(mesh: TetMesh, surface: trimesh.Trimesh) -> TetMesh:
    """Move the boundary nodes along their normals by one common distance d, chosen so that
    the volume and area errors come out equal and opposite. A coarse boundary on a curved
    surface (its chords cut inside) lacks volume and area; matching the volume alone would
    leave the area several percent too large (a polyhedron of the sphere's volume has more
    area than the sphere), matching both halves the worse of the two errors."""
    normals = _vertex_normals(mesh, mesh.vertices)

    def errors(d: float) -> tuple[float, float]:
        v = mesh.vertices + d * normals
        return mesh.volume(v) / surface.volume - 1.0, mesh.surface_mesh(v).area / surface.area - 1.0

    d = 0.0
    for _ in range(3):  # secant steps on the two (nearly linear) errors
        ev, ea = errors(d)
        step = 1e-3 * float(np.sqrt(surface.area))
        dv, da = ((e1 - e0) / step for e1, e0 in zip(errors(d + step), (ev, ea), strict=True))
        if dv <= 0:
            break
        # max(|ev + dv x|, |ea + da x|) is least where ev + dv x = -(ea + da x)
        x = -(ev + ea) / (dv + da) if dv + da > 0 else -ev / dv
        d += x
        if abs(x) < 1e-9:
            break
    v = mesh.vertices + d * normals
    return TetMesh(v, mesh.tets, mesh.surface_faces)


def _bottom_centred(mesh: TetMesh) -> TetMesh:
    v = mesh.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    v = v - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    return TetMesh(v, mesh.tets, mesh.surface_faces)


def timed_tetrahedralize_surface(
    surface: trimesh.Trimesh, node_budget: int, **kwargs: Any
) -> tuple[TetMesh, float]:
    """:func:`tetrahedralize_surface` and its wall time (s), for benchmarks."""
    start = time.perf_counter()
    mesh = tetrahedralize_surface(surface, node_budget, **kwargs)
    return mesh, time.perf_counter() - start
