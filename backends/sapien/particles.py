"""A deformable object as a network of rigid sphere particles joined by springs.

SAPIEN 3 has no soft-body solver on the CPU, so a deformable is modelled as one small sphere per
node of the core's :class:`~tactile_core.meshing.TetMesh`, joined along every tetrahedron edge by
a compliant PhysX distance joint. The particle positions *are* the deformed mesh nodes, so the
core can render ``TetMesh.surface_faces`` over them unchanged.

Stiffness mapping (edge springs from the Young's modulus)
--------------------------------------------------------
Each tetrahedron t lends its volume to its six edges; an edge e of rest length l_e gets::

    k_e = c * E * sum_{t containing e} V_t / l_e**2

Why this form: under a uniform strain eps, the spring energy of a tet is
``1/2 * c * E * V_t * sum_e (d_e . eps . d_e)**2``; for edge directions spread isotropically
the sum over six edges averages to ``6/15 (2 eps:eps + tr(eps)**2)``, i.e. a material with Lame
``mu = lambda = 0.4 c E``, whose Young's modulus is exactly ``c E`` (and Poisson ratio 1/4, the
Cauchy limit of central-force networks). So ``c = 1`` gives a block of the mesh the spec's
modulus. Real meshes are not isotropic, so ``c`` is calibrated per mesh against linear
tetrahedral FEM of the same mesh (E and nu from the spec, what PyBullet's Neo-Hookean FEM
linearises to), in the load case the gripper makes: two rigid plates squeezing the object
along x (:func:`plate_contact`, :func:`squeeze_stiffness`):

1. The plates cover the pad window (the pad patch, centred on y = 0 at mid-height, plus the
   contact radius; out to the nearest nodes when none lies under it) and first touch its extreme
   nodes on either side, wherever those are: no face of the mesh has to be flat, normal to x
   or hold nodes.
2. Linear contact with the FEM stiffness ``K u = f``: the nodes a plate has reached stick to
   it (the pads have friction 1) and move with it, the rest are free. The held displacements
   are affine in the plate indentation d, so one linear solve per contact set gives d at the
   calibration force (5 N per plate, mid-range of the grasps). The free window node that has
   gone deepest through a plate joins it; repeat until none passes through. Curved objects end
   with the patch that force presses flat (a ball: about 3 nodes a side), flat faces with every
   face node under the pad.
3. ``c = K_fem / K_springs``, each the force per unit further squeeze of that contact set
   (held nodes pushed together, the rest free) with the FEM and with the c = 1 springs.

On the catalogue meshes the contact set is every face node under the pads at any force up
to 10 N, which is exactly the set the calibration used before it learned other shapes, so
their springs are unchanged bit for bit; c lies between 1.03 and 1.41. On fTetWild meshes of
other shapes (``shape="mesh"``, ~100 nodes: a ball, an ellipsoid, a lying capsule, an
L-block) c is 1.26-1.43; on meshes with sliver tetrahedra it is far larger (up to ~5 and
more): a sliver stiffens the FEM much more than its springs, and the calibration follows
the FEM.

PhysX's TGS solver does not converge a network of ~500 stiff joints in 20 position iterations
per 1/240 s step: measured, the squeezed object comes out 1.3-1.5x softer than the same
network solved statically (the shortfall shrinks with more iterations or smaller steps). A
solver gain ``g`` makes up for it: ``k_e = g * c * E * sum V_t / l_e**2``. g = 1.5 (the
backend's default, for 240 Hz and 20 iterations) was fitted with ``benchmarks/compliance.py``
so that the gap at 2-10 N matches PyBullet's Neo-Hookean FEM of the same mesh within ~2 %
on the training objects. Other meshes need more iterations rather than another gain (see
``SapienBackend.mesh_solver_iterations``).

Both factors make the springs follow linear FEM *of the same coarse mesh* (and PyBullet),
which is itself too stiff: a 3 x 3 cross-section squeezes about 0.65x as far as the
mesh-converged reference. A third factor, the backend's modulus factor m fitted against that
reference on the engine's own squeeze (:mod:`tactile_core.physics.calibration`, ``python -m
benchmarks.fidelity.calibrate``), scales every spring last: ``k_e = m * g * c * E * sum V_t
/ l_e**2``. m is not 1 / (the stiffness error): softer springs also converge better in
PhysX, so the network softens less than they do, and the fit measures it.

Damping is stiffness-proportional like the spec's Rayleigh beta: ``d_e = beta * k_e``.
Mass: ``spec.mass_kg`` split over the nodes by lumped tet volumes (a quarter of each tet's
volume to each of its nodes).

This module builds the numbers with numpy and scipy; :func:`spawn_particles` puts them in a
scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
import sapien.physx as physx
from numpy.typing import NDArray
from scipy import sparse
from scipy.sparse import linalg as splinalg

from tactile_core.meshing import TetMesh
from tactile_core.specs import ObjectSpec

# Node pairs of the six edges of a tetrahedron (a, b, c, d).
_TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


@dataclass(frozen=True, eq=False)
class ParticleModel:
    """Everything needed to instantiate a particle deformable (object frame, SI units)."""

    rest_positions: NDArray[np.float64]
    """(N, 3) node positions at rest (m), TetMesh node order."""
    masses: NDArray[np.float64]
    """(N,) particle masses (kg), summing to the spec's mass."""
    edges: NDArray[np.int64]
    """(E, 2) node pairs joined by a spring."""
    rest_lengths: NDArray[np.float64]
    """(E,) spring rest lengths (m)."""
    stiffness: NDArray[np.float64]
    """(E,) spring stiffness k_e (N/m)."""
    damping: NDArray[np.float64]
    """(E,) spring damping d_e (N s/m)."""
    calibration: float
    """The mesh factor c of the stiffness mapping (dimensionless)."""
    solver_gain: float
    """The solver factor g of the stiffness mapping (dimensionless)."""
    modulus_factor: float
    """The engine's modulus factor m fitted against the FEM reference (1.0: uncalibrated;
    :mod:`tactile_core.physics.calibration`)."""
    sphere_radius: float
    """Collision sphere radius (m): large enough that a pad edge cannot slip between spheres."""
    contact_radius: float
    """Where a contact comes to rest, measured from the node (m): sphere radius plus the
    (negative) rest offset. Small, so the gap seen by the pads is the node-to-node width."""


def edge_volumes(mesh: TetMesh, edges: NDArray[np.int64]) -> NDArray[np.float64]:
    """Sum of the volumes (m^3) of the tetrahedra that share each edge."""
    pairs = np.sort(mesh.tets[:, _TET_EDGES].reshape(-1, 2), axis=1)
    vols = np.repeat(np.abs(mesh.tet_volumes()), 6)
    # Map each (tet, edge) pair to its row in the sorted unique edge table.
    n = int(mesh.vertices.shape[0])
    keys = edges[:, 0] * n + edges[:, 1]
    order = np.argsort(keys)
    rows = order[np.searchsorted(keys, pairs[:, 0] * n + pairs[:, 1], sorter=order)]
    return np.bincount(rows, weights=vols, minlength=len(edges))


def lumped_masses(mesh: TetMesh, total_mass: float) -> NDArray[np.float64]:
    """Node masses (kg) from a quarter of each tet's volume per node, scaled to ``total_mass``."""
    vols = np.abs(mesh.tet_volumes())
    node_vol = np.bincount(
        mesh.tets.ravel(), weights=np.repeat(vols / 4.0, 4), minlength=len(mesh.vertices)
    )
    return total_mass * node_vol / node_vol.sum()


def spring_stiffness_matrix(
    vertices: NDArray[np.float64], edges: NDArray[np.int64], stiffness: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(3N, 3N) linearised stiffness matrix of a spring network at rest."""
    n = len(vertices)
    d = vertices[edges[:, 1]] - vertices[edges[:, 0]]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    blocks = stiffness[:, None, None] * d[:, :, None] * d[:, None, :]
    k = np.zeros((n, 3, n, 3))
    i, j = edges[:, 0], edges[:, 1]
    np.add.at(k, (i, slice(None), i), blocks)
    np.add.at(k, (j, slice(None), j), blocks)
    np.add.at(k, (i, slice(None), j), -blocks)
    np.add.at(k, (j, slice(None), i), -blocks)
    return k.reshape(3 * n, 3 * n)


def fem_stiffness_matrix(
    mesh: TetMesh, youngs_modulus: float, poisson_ratio: float
) -> NDArray[np.float64]:
    """(3N, 3N) linear-elastic stiffness matrix of the mesh with constant-strain tetrahedra."""
    v, tets = mesh.vertices, mesh.tets
    nu, e = poisson_ratio, youngs_modulus
    lam, mu = e * nu / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))
    elastic = np.zeros((6, 6))
    elastic[:3, :3] = lam
    elastic[range(3), range(3)] += 2 * mu
    elastic[range(3, 6), range(3, 6)] = mu
    # Shape-function gradients of each tet: rows 1..3 of the inverse of [1 | X].
    m = np.concatenate([np.ones((len(tets), 4, 1)), v[tets]], axis=2)
    grads = np.linalg.inv(m)[:, 1:, :].transpose(0, 2, 1)  # (T, 4 nodes, 3)
    vol = np.abs(np.linalg.det(m)) / 6.0
    b = np.zeros((len(tets), 6, 12))
    for a in range(4):
        gx, gy, gz = grads[:, a, 0], grads[:, a, 1], grads[:, a, 2]
        c = 3 * a
        b[:, 0, c], b[:, 1, c + 1], b[:, 2, c + 2] = gx, gy, gz
        b[:, 3, c], b[:, 3, c + 1] = gy, gx
        b[:, 4, c + 1], b[:, 4, c + 2] = gz, gy
        b[:, 5, c], b[:, 5, c + 2] = gz, gx
    kt = vol[:, None, None] * np.einsum("tji,jk,tkl->til", b, elastic, b)
    dof = (3 * tets[:, :, None] + np.arange(3)).reshape(len(tets), 12)
    n = len(v)
    k = np.zeros((3 * n, 3 * n))
    np.add.at(k, (dof[:, :, None], dof[:, None, :]), kt)
    return k


def pad_window(
    vertices: NDArray[np.float64], pad_size: tuple[float, float], margin: float
) -> NDArray[np.bool_]:
    """Nodes whose (y, z) lie under the pad patches: ``pad_size`` = (extent along y, along z)
    centred on y = 0 and mid-height, widened by ``margin`` (m). When no node lies there (a
    pad narrower than the node spacing), the margin grows to the nearest nodes: a pad edge
    meets the particle spheres around them."""
    zc = 0.5 * (vertices[:, 2].min() + vertices[:, 2].max())
    # How far each node lies outside the pad rectangle (0 inside), in the y-z plane.
    outside = np.maximum(
        np.abs(vertices[:, 1]) - pad_size[0] / 2, np.abs(vertices[:, 2] - zc) - pad_size[1] / 2
    )
    window = (np.abs(vertices[:, 1]) <= pad_size[0] / 2 + margin) & (
        np.abs(vertices[:, 2] - zc) <= pad_size[1] / 2 + margin
    )
    if not window.any():
        window = outside <= outside.min() * (1 + 1e-9)
    return window


@dataclass(frozen=True, eq=False)
class PlateContact:
    """The nodes two rigid plates hold when they squeeze the mesh with a given force."""

    left: NDArray[np.int64]
    """Nodes held by the plate coming from -x (sorted)."""
    right: NDArray[np.int64]
    """Nodes held by the plate coming from +x (sorted)."""
    indentation_m: float
    """How far each plate has moved in from its first touch (m)."""
    force_n: float
    """The squeeze force on each plate (N)."""


def plate_contact(
    k: NDArray[np.float64],
    vertices: NDArray[np.float64],
    pad_size: tuple[float, float],
    margin: float,
    force_n: float,
) -> PlateContact:
    """Linear-elastic contact of two rigid plates squeezing the mesh along x with ``force_n``.

    The plates cover the pad window (:func:`pad_window`) and touch first the window's
    extreme nodes on either side. A node they reach sticks (the pads' friction holds it) and
    from then on moves with its plate. Active set: with the held nodes fixed, the linear
    system ``k u = f`` gives the indentation at which the plate force is ``force_n``; the
    free window node that has gone deepest through a plate joins that plate, until no node
    passes through a plate. Held nodes are never let go (a node pulled back by its plate is
    still under the pad), so the loop ends after at most one round per window node.
    """
    v = np.asarray(vertices, dtype=np.float64)
    n = len(v)
    window = pad_window(v, pad_size, margin)
    x = v[:, 0]
    x_lo, x_hi = float(x[window].min()), float(x[window].max())
    # Distance of each window node from either plate at first touch (inf outside the window).
    gap = np.full((2, n), np.inf)
    gap[0, window] = x[window] - x_lo
    gap[1, window] = x_hi - x[window]
    tol = 1e-3 * (x_hi - x_lo)
    held = gap <= tol  # (2, n): held by the -x plate, by the +x plate
    sign = np.array([1.0, -1.0])  # the direction each plate moves in
    k_sparse = sparse.csr_matrix(k)
    # A whisker of regularisation: two single held nodes leave a spin about the x axis free.
    reg = 1e-10 * float(np.mean(np.diag(k))) * sparse.identity(3 * n, format="csr")
    while True:
        fixed = np.repeat(held.any(axis=0), 3)
        free = ~fixed
        # Held displacements along x, affine in the indentation d: u = d * u1 + u0.
        u1 = np.zeros(3 * n)
        u0 = np.zeros(3 * n)
        for side in (0, 1):
            nodes = np.flatnonzero(held[side])
            u1[3 * nodes] = sign[side]
            u0[3 * nodes] = -sign[side] * gap[side, nodes]
        loads = np.column_stack([u1, u0])
        rhs = -(k_sparse[free][:, fixed] @ loads[fixed])
        solve = splinalg.splu((k_sparse[free][:, free] + reg[free][:, free]).tocsc()).solve
        loads[free] = solve(rhs)
        right = np.flatnonzero(held[1])
        k1, f0 = -(k_sparse[3 * right] @ loads).sum(axis=0)
        if not (np.isfinite(k1) and k1 > 0):
            raise ValueError("the mesh gives no stiffness against a squeeze along x")
        d = (force_n - f0) / k1
        ux = (d * loads[:, 0] + loads[:, 1])[0::3]
        # How far each free window node has gone through each plate (> 0: through).
        depth = d - (gap + sign[:, None] * ux[None, :])
        depth[held] = -np.inf
        deepest = np.argmax(depth, axis=1)
        through = depth[[0, 1], deepest] > 1e-9 * (x_hi - x_lo)
        if not through.any():
            return PlateContact(
                np.flatnonzero(held[0]), np.flatnonzero(held[1]), float(d), float(force_n)
            )
        for side in np.flatnonzero(through):
            held[side, deepest[side]] = True


def squeeze_stiffness(
    k: NDArray[np.float64], left: NDArray[np.int64], right: NDArray[np.int64]
) -> float:
    """Force per unit squeeze (N/m) when the ``left`` and ``right`` nodes are pushed together
    along x (sticking: held across too), the rest free."""
    u = np.zeros(k.shape[0])
    fixed = np.zeros(k.shape[0], dtype=bool)
    for nodes, dx in ((left, 0.5), (right, -0.5)):
        for i in nodes:
            u[3 * i : 3 * i + 3] = (dx, 0.0, 0.0)
            fixed[3 * i : 3 * i + 3] = True
    free = ~fixed
    u[free] = np.linalg.solve(k[np.ix_(free, free)], -k[np.ix_(free, fixed)] @ u[fixed])
    f = k @ u
    return float(-f[3 * right].sum())


def block_modulus(vertices: NDArray[np.float64], k: NDArray[np.float64], axis: int = 0) -> float:
    """Effective Young's modulus (Pa) of a box-shaped mesh with stiffness matrix ``k``
    (springs or FEM) in a uniaxial test along ``axis``: both end faces pushed together
    (sliding freely across), the sides free, the rigid motions pinned at one corner."""
    x = vertices[:, axis]
    lo, hi = np.where(x <= x.min() + 1e-9)[0], np.where(x >= x.max() - 1e-9)[0]
    others = [a for a in range(3) if a != axis]
    length = float(x.max() - x.min())
    area = float(np.prod([np.ptp(vertices[:, a]) for a in others]))
    strain = 1e-3
    u = np.zeros(k.shape[0])
    fixed = np.zeros(k.shape[0], dtype=bool)
    fixed[3 * lo + axis] = True
    fixed[3 * hi + axis] = True
    u[3 * hi + axis] = -strain * length
    fixed[3 * lo[0] + others[0]] = fixed[3 * lo[0] + others[1]] = True
    fixed[3 * lo[-1] + others[0]] = True
    free = ~fixed
    u[free] = np.linalg.lstsq(
        k[np.ix_(free, free)], -k[np.ix_(free, fixed)] @ u[fixed], rcond=None
    )[0]
    force = -float((k @ u)[3 * hi + axis].sum())
    return force / area / strain


def unit_stiffness(mesh: TetMesh, youngs_modulus: float) -> NDArray[np.float64]:
    """Edge stiffness (N/m) of the mapping with c = g = 1: E * sum V_t / l_e**2, in the
    order of ``mesh.edges()``."""
    edges = mesh.edges()
    v = mesh.vertices
    lengths = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
    return youngs_modulus * edge_volumes(mesh, edges) / lengths**2


def build_particle_model(
    spec: ObjectSpec,
    mesh: TetMesh,
    pad_size: tuple[float, float] = (0.02, 0.04),
    contact_radius: float = 0.001,
    solver_gain: float = 1.0,
    calibration_force_n: float = 5.0,
    modulus_factor: float = 1.0,
) -> ParticleModel:
    """Particle masses, springs and radii for ``spec`` meshed as ``mesh`` (see module doc).

    ``solver_gain`` multiplies every spring on top of the mesh calibration: it makes up for
    the PhysX solver not converging a stiff network fully (see the module doc).
    ``calibration_force_n`` is the squeeze force whose plate contact calibrates the mesh.
    ``modulus_factor`` scales every spring (and its damping) last: the engine's factor fitted
    against the FEM reference (:mod:`tactile_core.physics.calibration`).
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    edges = mesh.edges()
    lengths = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
    e_mod = spec.material.youngs_modulus_pa
    k_unit = unit_stiffness(mesh, e_mod)
    fem = fem_stiffness_matrix(mesh, e_mod, spec.material.poisson_ratio)
    contact = plate_contact(fem, v, pad_size, contact_radius, calibration_force_n)
    k_fem = squeeze_stiffness(fem, contact.left, contact.right)
    k_spr = squeeze_stiffness(
        spring_stiffness_matrix(v, edges, k_unit), contact.left, contact.right
    )
    calibration = k_fem / k_spr
    if not (np.isfinite(calibration) and calibration > 0):
        raise ValueError(
            f"object {spec.name!r}: the squeeze calibration of its mesh failed "
            f"(FEM {k_fem:.3g} N/m, springs {k_spr:.3g} N/m)"
        )
    stiffness = modulus_factor * solver_gain * calibration * k_unit
    # The sphere reaches ~30 % of the shortest edge: neighbouring surface spheres nearly touch
    # across short edges, and a sphere overlaps a pad edge it is close to, so a 20 mm pad
    # cannot slip between two columns of nodes ~18 mm apart.
    sphere_radius = max(0.3 * float(lengths.min()), 2.0 * contact_radius)
    return ParticleModel(
        rest_positions=v.copy(),
        masses=lumped_masses(mesh, spec.mass_kg),
        edges=edges,
        rest_lengths=lengths,
        stiffness=stiffness,
        damping=spec.material.damping * stiffness,
        calibration=float(calibration),
        solver_gain=float(solver_gain),
        modulus_factor=float(modulus_factor),
        sphere_radius=sphere_radius,
        contact_radius=contact_radius,
    )


@dataclass
class ParticleBodies:
    """The particles of one deformable in a scene."""

    bodies: list[physx.PhysxRigidDynamicComponent]
    joints: list[physx.PhysxDistanceJointComponent]

    def positions(self) -> NDArray[np.float64]:
        """(N, 3) particle positions (world), node order."""
        return np.array([b.entity_pose.p for b in self.bodies], dtype=np.float64)


def spawn_particles(
    scene: sapien.Scene,
    model: ParticleModel,
    object_pose: NDArray[np.float64],
    material: physx.PhysxMaterial,
    collision_groups: list[int],
    solver_iterations: tuple[int, int] = (20, 1),
) -> ParticleBodies:
    """Add one locked-rotation sphere per node and one spring per edge to ``scene``.

    ``object_pose`` is the 4x4 world pose of the object frame. The object is lifted by the
    contact radius so that its bottom nodes rest on the floor rather than start inside it.
    """
    world = model.rest_positions @ object_pose[:3, :3].T + object_pose[:3, 3]
    world[:, 2] += model.contact_radius
    bodies = []
    for i, p in enumerate(world):
        entity = sapien.Entity()
        entity.name = f"particle_{i}"
        body = physx.PhysxRigidDynamicComponent()
        shape = physx.PhysxCollisionShapeSphere(model.sphere_radius, material)
        shape.set_collision_groups(collision_groups)
        # Negative rest offset: contacts settle with the node contact_radius from the other
        # surface, while the larger sphere still catches pad edges.
        shape.set_rest_offset(model.contact_radius - model.sphere_radius)
        shape.set_contact_offset(0.002)
        body.attach(shape)
        body.set_mass(float(model.masses[i]))
        # A locked-rotation particle never spins, but PhysX still wants a valid inertia.
        r2 = 0.4 * model.masses[i] * model.sphere_radius**2
        body.set_inertia(np.full(3, r2, dtype=np.float32))
        body.set_locked_motion_axes([False, False, False, True, True, True])
        body.set_solver_position_iterations(solver_iterations[0])
        body.set_solver_velocity_iterations(solver_iterations[1])
        entity.add_component(body)
        entity.set_pose(sapien.Pose(p.astype(np.float32)))
        scene.add_entity(entity)
        bodies.append(body)
    joints = []
    for (i, j), length, k, d in zip(
        model.edges, model.rest_lengths, model.stiffness, model.damping, strict=True
    ):
        joint = physx.PhysxDistanceJointComponent(bodies[j])
        joint.set_parent(bodies[i])
        # low == high: a two-sided spring about the rest length.
        joint.set_limit(float(length), float(length), float(k), float(d))
        bodies[j].entity.add_component(joint)
        joints.append(joint)
    return ParticleBodies(bodies, joints)
