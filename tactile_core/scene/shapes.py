"""Everyday soft shapes, built by code and registered as objects.

Each shape is a closed surface made in memory with trimesh (nothing is downloaded or written at
import) and registered twice: its surface generator in :data:`SURFACES` (so an
``ObjectSpec(shape="mesh", mesh_generator="ball", ...)`` can name it) and its object spec in
:data:`tactile_core.OBJECTS` (group ``"everyday"``, the ``novel_shapes`` scenario). The
surfaces are built in their rest pose, with a flat resting patch (round ones are pressed
flat a few millimetres, as a soft object on a table is, so that none rolls or topples while the
gripper comes down) and a horizontal extent along x, the closing axis, that the gripper spans;
the specs use ``rest_pose="as_given"``.

All fit the 85 mm two-jaw gripper: 46-62 mm wide along x (the scripted baseline closes about
20 mm per jaw in its grasp phase, so narrower objects are not reached), at least 57 mm tall (the
fingertips reach 25 mm below the grasp point, which sits at mid-height or higher). Materials are
soft, near the catalogue's ``SOFT_SHELL`` (PyBullet's FEM is stable around E = 7.8e4 Pa), masses
0.12-0.35 kg, burst forces 12-30 N. The tetrahedral meshes (``node_budget`` 100) are shipped in
``assets/tetmesh`` (``python benchmarks/mesh_quality.py --pin`` rebuilds them), so they are the
same on every machine.

Add your own surface with::

    @register_surface("pear")
    def pear() -> trimesh.Trimesh:
        return ...  # a closed triangle mesh, metres

    OBJECTS.add("pear", ObjectSpec("pear", "mesh", (0.06, 0.06, 0.09), 0.2, SOFT_SHELL,
                                   mesh_generator="pear", rest_pose="as_given"))
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import trimesh
from numpy.typing import NDArray

from tactile_core.meshing import SURFACES as SURFACES
from tactile_core.meshing import SurfaceGenerator as SurfaceGenerator
from tactile_core.meshing import register_surface as register_surface
from tactile_core.scene.catalogue import OBJECTS, SOFT_SHELL
from tactile_core.specs import ObjectSpec


def prism(
    outline: NDArray[np.float64], triangles: list[tuple[int, int, int]], depth: float
) -> trimesh.Trimesh:
    """A closed prism: the counter-clockwise (y, z) ``outline``, triangulated by
    ``triangles``, extruded along x over [-depth / 2, depth / 2]."""
    n = len(outline)
    yz = np.asarray(outline, dtype=np.float64)
    vertices = np.vstack(
        [np.column_stack([np.full(n, x), yz]) for x in (-depth / 2.0, depth / 2.0)]
    )
    caps = np.asarray(triangles, dtype=np.int64)
    faces = [caps[:, ::-1] + n, caps]  # the +x cap seen from +x is counter-clockwise in (y, z)
    for i in range(n):
        j = (i + 1) % n
        faces.append(np.array([[i, j + n, j], [i, i + n, j + n]]))
    mesh = trimesh.Trimesh(vertices, np.vstack(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def flattened_bottom(mesh: trimesh.Trimesh, depth_m: float) -> trimesh.Trimesh:
    """``mesh`` with everything lower than ``depth_m`` above its lowest point pressed onto
    that plane: a round object's resting patch, so it neither rolls nor topples. Valid where
    the bottom is a graph over the floor (balls, ellipsoids, lying capsules)."""
    v = np.array(mesh.vertices)
    floor = v[:, 2].min() + depth_m
    v[:, 2] = np.maximum(v[:, 2], floor)
    return trimesh.Trimesh(v, mesh.faces, process=True)


@register_surface("ball")
def ball() -> trimesh.Trimesh:
    """A soft 62 mm ball (icosphere, 642 vertices) resting on a 2 mm-deep flattened patch."""
    return flattened_bottom(trimesh.creation.icosphere(subdivisions=3, radius=0.031), 0.002)


@register_surface("plum")
def plum() -> trimesh.Trimesh:
    """An ellipsoid fruit, 56 x 58 x 64 mm, sitting on a flattened base (3 mm deep)."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.apply_scale((0.028, 0.029, 0.0335))
    return flattened_bottom(mesh, 0.003)


@register_surface("capsule")
def capsule() -> trimesh.Trimesh:
    """A soft capsule lying along y (a standing one would topple): 60 mm across, 85 mm long,
    resting on a 3 mm-deep flattened strip."""
    mesh = trimesh.creation.capsule(height=0.025, radius=0.03, count=[24, 12])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2.0, (1.0, 0.0, 0.0)))
    return flattened_bottom(mesh, 0.003)


@register_surface("ring")
def ring() -> trimesh.Trimesh:
    """A fat rubber ring standing on its rim, axis along x: 62 mm outside, a 34 mm hole,
    46 mm thick, edges rounded (a revolved rounded rectangle), a flattened resting patch.
    The pads press its flat faces."""
    inner, outer, half, fillet = 0.017, 0.031, 0.023, 0.006
    corners = (
        (outer, -half, -90.0),
        (outer, half, 0.0),
        (inner, half, 90.0),
        (inner, -half, 180.0),
    )
    profile = []
    for r, z, start in corners:
        # Each corner's fillet centre is inset by the fillet radius from the corner.
        cr = r - fillet if r == outer else r + fillet
        cz = z + fillet if z < 0 else z - fillet
        for a in np.radians(np.linspace(start, start + 90.0, 5)):
            profile.append((cr + fillet * np.cos(a), cz + fillet * np.sin(a)))
    profile.append(profile[0])
    mesh = trimesh.creation.revolve(np.array(profile), sections=40)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2.0, (0.0, 1.0, 0.0)))
    return flattened_bottom(mesh, 0.002)  # a resting patch: it cannot roll along y


@register_surface("l_block")
def l_block() -> trimesh.Trimesh:
    """An L-shaped foam block standing on its foot: 50 mm thick along x, a 60 mm foot and an
    80 mm upright in the y-z plane (no boolean operations: an extruded outline)."""
    outline = np.array(
        [[0.0, 0.0], [0.06, 0.0], [0.06, 0.03], [0.025, 0.03], [0.025, 0.08], [0.0, 0.08]]
    )
    return prism(outline, [(0, 1, 2), (0, 2, 3), (0, 3, 5), (3, 4, 5)], depth=0.05)


@register_surface("bottle")
def bottle() -> trimesh.Trimesh:
    """A squeezable bottle, 60 mm across and 95 mm tall: a revolved profile with a rounded
    base, a shoulder, a neck and a lip."""
    profile = np.array(
        [
            [0.0, 0.0],
            [0.027, 0.0],
            [0.030, 0.004],
            [0.030, 0.058],
            [0.024, 0.072],
            [0.014, 0.082],
            [0.013, 0.088],
            [0.0145, 0.090],
            [0.0145, 0.095],
            [0.0, 0.095],
        ]
    )
    return trimesh.creation.revolve(profile, sections=48)


def _material(youngs_modulus_pa: float, burst_force_n: float, friction: float = 1.0):
    return replace(
        SOFT_SHELL,
        youngs_modulus_pa=youngs_modulus_pa,
        burst_force_n=burst_force_n,
        friction=friction,
    )


# name: (size_m, mass_kg, material, colour)
_SHAPES = {
    "ball": ((0.062, 0.062, 0.06), 0.15, _material(7.8e4, 25.0), (0.95, 0.45, 0.1, 1.0)),
    "plum": ((0.056, 0.058, 0.064), 0.12, _material(6.5e4, 12.0), (0.45, 0.15, 0.45, 1.0)),
    "capsule": ((0.06, 0.085, 0.057), 0.2, _material(9.0e4, 20.0), (0.1, 0.6, 0.6, 1.0)),
    "l_block": ((0.05, 0.06, 0.08), 0.35, _material(7.8e4, 30.0), (0.95, 0.85, 0.6, 1.0)),
    "bottle": ((0.06, 0.06, 0.095), 0.35, _material(1.0e5, 15.0, 0.8), (0.55, 0.8, 0.95, 1.0)),
}

NOVEL_SHAPES: tuple[str, ...] = tuple(_SHAPES)
"""The shipped everyday shapes (group ``"everyday"``, the ``novel_shapes`` scenario).

The ``ring`` surface is built but not shipped as an object: the scripted baseline broke it in
10 of 10 episodes on both engines (the pad centre lies over its hole, so the contact fraction
the baseline waits for never comes and it squeezes on past the limit). Per the rule for this
set, it was dropped rather than tuned; register it yourself with ``mesh_generator="ring"``."""

for _name, (_size, _mass, _mat, _rgba) in _SHAPES.items():
    OBJECTS.add(
        _name,
        ObjectSpec(
            name=_name,
            shape="mesh",
            size_m=_size,
            mass_kg=_mass,
            material=_mat,
            color_rgba=_rgba,
            mesh_generator=_name,
            rest_pose="as_given",
            group="everyday",
        ),
    )
