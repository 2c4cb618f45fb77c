"""Small-strain linear elasticity on tetrahedral meshes (numpy + scipy.sparse).

Elements: linear 4-node tetrahedra (P1) or quadratic 10-node tetrahedra (P2, isoparametric:
a midside node may sit on a curved surface, the Jacobian is evaluated per quadrature point).
Node order of a P2 tetrahedron: the four corners, then the midsides of the edges in
:data:`EDGES` order. Stiffness integrals use a 1-point rule (P1, exact) or the 4-point
degree-2 rule (P2: exact for straight-sided elements, where the integrand is quadratic).

Material: isotropic, Young's modulus E (Pa) and Poisson ratio nu; degrees of freedom are the
node displacements (m), three per node, numbered ``3 * node + axis``. Prescribed displacements
are eliminated (no penalty) by :class:`.solver.ConstrainedSolver`; contact with rigid pads
lives in :mod:`.contact`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

EDGES: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))
"""Corner pairs of the six edges of a tetrahedron; P2 midside node ``4 + k`` is on edge k."""

# Corners of the face opposite each corner, ordered so that the face normal points outwards
# for a positively oriented tetrahedron, and the edge numbers of its three sides (a-b, b-c, c-a).
_FACE_CORNERS = ((1, 2, 3), (0, 3, 2), (0, 1, 3), (0, 2, 1))


def _edge_number(a: int, b: int) -> int:
    return EDGES.index((min(a, b), max(a, b)))


_FACE_MIDSIDES = tuple(
    tuple(4 + _edge_number(f[i], f[(i + 1) % 3]) for i in range(3)) for f in _FACE_CORNERS
)

# Quadrature on the reference tetrahedron (volume 1/6): points (q, 3), weights (q,).
_A, _B = 0.5854101966249685, 0.1381966011250105
QUADRATURE: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {
    1: (np.full((1, 3), 0.25), np.array([1.0 / 6.0])),
    2: (
        np.array([[_B, _B, _B], [_A, _B, _B], [_B, _A, _B], [_B, _B, _A]]),
        np.full(4, 1.0 / 24.0),
    ),
}


@dataclass(frozen=True, eq=False)
class Mesh:
    """A tetrahedral mesh: ``nodes_m`` (N, 3) positions (m) and ``tets`` (M, 4) or (M, 10)
    node indices (P1 or P2), each element positively oriented."""

    nodes_m: NDArray[np.float64]
    tets: NDArray[np.int64]

    def __post_init__(self) -> None:
        nodes = np.asarray(self.nodes_m, dtype=np.float64)
        tets = np.asarray(self.tets, dtype=np.int64)
        if nodes.ndim != 2 or nodes.shape[1] != 3 or not np.isfinite(nodes).all():
            raise ValueError(f"nodes_m must be a finite (N, 3) array, got shape {nodes.shape}")
        if tets.ndim != 2 or tets.shape[1] not in (4, 10) or len(tets) == 0:
            raise ValueError(f"tets must be an (M, 4) or (M, 10) array, got shape {tets.shape}")
        if tets.min() < 0 or tets.max() >= len(nodes):
            raise ValueError(f"tets must index nodes in [0, {len(nodes) - 1}]")
        object.__setattr__(self, "nodes_m", nodes)
        object.__setattr__(self, "tets", tets)

    @property
    def order(self) -> int:
        """1 for 4-node, 2 for 10-node tetrahedra."""
        return 1 if self.tets.shape[1] == 4 else 2

    @property
    def n_dofs(self) -> int:
        return 3 * len(self.nodes_m)


def shape_functions(order: int, points: ArrayLike) -> tuple[NDArray, NDArray]:
    """Values (q, n) and reference gradients (q, n, 3) of the P1 (n = 4) or P2 (n = 10) shape
    functions at reference points (q, 3)."""
    xi = np.atleast_2d(np.asarray(points, dtype=np.float64))
    lam = np.column_stack([1.0 - xi.sum(axis=1), xi])  # barycentric coordinates (q, 4)
    dlam = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    if order == 1:
        return lam, np.broadcast_to(dlam, (len(xi), 4, 3)).copy()
    if order != 2:
        raise ValueError(f"order must be 1 or 2, got {order!r}")
    values = [lam[:, i] * (2.0 * lam[:, i] - 1.0) for i in range(4)]
    grads = [(4.0 * lam[:, i] - 1.0)[:, None] * dlam[i] for i in range(4)]
    for a, b in EDGES:
        values.append(4.0 * lam[:, a] * lam[:, b])
        grads.append(4.0 * (lam[:, b][:, None] * dlam[a] + lam[:, a][:, None] * dlam[b]))
    return np.stack(values, axis=1), np.stack(grads, axis=1)


def _geometry(mesh: Mesh, tets: NDArray[np.int64]) -> tuple[NDArray, NDArray]:
    """Physical shape gradients (e, q, n, 3) and quadrature weights x det J (e, q)."""
    points, weights = QUADRATURE[mesh.order]
    _, dref = shape_functions(mesh.order, points)
    x = mesh.nodes_m[tets]  # (e, n, 3)
    jac = np.einsum("eni,qnj->eqij", x, dref)  # dx_i / dxi_j
    det = np.linalg.det(jac)
    if (det <= 0.0).any():
        bad = int(np.flatnonzero((det <= 0.0).any(axis=1))[0])
        raise ValueError(f"tets: element {bad} is inverted or degenerate (det J <= 0)")
    inv = np.linalg.inv(jac)
    grads = np.einsum("qnj,eqji->eqni", dref, inv)
    return grads, det * weights


def element_volumes(mesh: Mesh) -> NDArray[np.float64]:
    """Volume (m^3) of every element, by the stiffness quadrature (curved P2 faces included)."""
    _, w = _geometry(mesh, mesh.tets)
    return w.sum(axis=1)


def lame_parameters(youngs_modulus_pa: float, poisson_ratio: float) -> tuple[float, float]:
    """(lambda, mu) in Pa; ValueError unless E > 0 and -1 < nu < 0.5."""
    if not (np.isfinite(youngs_modulus_pa) and youngs_modulus_pa > 0.0):
        raise ValueError(f"youngs_modulus_pa must be > 0, got {youngs_modulus_pa!r}")
    if not (-1.0 < poisson_ratio < 0.5):
        raise ValueError(f"poisson_ratio must be in (-1, 0.5), got {poisson_ratio!r}")
    mu = youngs_modulus_pa / (2.0 * (1.0 + poisson_ratio))
    lam = youngs_modulus_pa * poisson_ratio / ((1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio))
    return lam, mu


def stiffness_matrix(
    mesh: Mesh, youngs_modulus_pa: float, poisson_ratio: float, chunk: int = 2000
) -> sp.csr_matrix:
    """The global stiffness matrix (N/m), (3N, 3N) CSR, assembled ``chunk`` elements at a time
    (the dense element blocks of a chunk take ``chunk`` x 7 kB for P2)."""
    lam, mu = lame_parameters(youngs_modulus_pa, poisson_ratio)
    n = mesh.tets.shape[1]
    eye = np.eye(3)
    total = sp.csr_matrix((mesh.n_dofs, mesh.n_dofs))
    for start in range(0, len(mesh.tets), chunk):
        tets = mesh.tets[start : start + chunk]
        g, w = _geometry(mesh, tets)
        # k[a i, b j] = int lam dNa/dxi dNb/dxj + mu (dNa/dxj dNb/dxi + delta_ij grad Na . grad Nb)
        ke = lam * np.einsum("eq,eqai,eqbj->eaibj", w, g, g, optimize=True)
        ke += mu * np.einsum("eq,eqaj,eqbi->eaibj", w, g, g, optimize=True)
        ke += mu * np.einsum("eq,eqak,eqbk,ij->eaibj", w, g, g, eye, optimize=True)
        dofs = (3 * tets[:, :, None] + np.arange(3)).reshape(len(tets), 3 * n)
        rows = np.broadcast_to(dofs[:, :, None], (len(tets), 3 * n, 3 * n))
        cols = np.broadcast_to(dofs[:, None, :], (len(tets), 3 * n, 3 * n))
        total = total + sp.csr_matrix(
            (ke.reshape(-1), (rows.reshape(-1), cols.reshape(-1))),
            shape=(mesh.n_dofs, mesh.n_dofs),
        )
    return total.tocsr()


def boundary_faces(mesh: Mesh) -> NDArray[np.int64]:
    """Faces that belong to one element only: (F, 3) corners for P1, (F, 6) corners then
    midsides (a-b, b-c, c-a) for P2, counter-clockwise seen from outside."""
    corners = np.concatenate([mesh.tets[:, list(f)] for f in _FACE_CORNERS])
    keys = np.sort(corners, axis=1)
    _, first, counts = np.unique(keys, axis=0, return_index=True, return_counts=True)
    once = first[counts == 1]
    if mesh.order == 1:
        return corners[once]
    mids = np.concatenate([mesh.tets[:, list(m)] for m in _FACE_MIDSIDES])
    return np.column_stack([corners[once], mids[once]])
