"""Linear solves K u = f with prescribed DOFs eliminated (no penalty).

Small systems and linear (P1) meshes are factorised directly (SuperLU). Quadratic (P2) meshes
are solved by conjugate gradients with a two-level preconditioner: Chebyshev-Jacobi smoothing
on the P2 system and an exact solve on the P1 space of the same mesh (the corner nodes; a
midside node takes the mean of its edge's ends), coarse operator P^T K P. SuperLU's fill on
3-D P2 stiffness matrices is large (about 1000 entries per row on the graded meshes), so
factorising the P1 system, about 1/7 the size, is what keeps a reference solve within minutes.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from .fem import EDGES, Mesh

DIRECT_BELOW_DOFS = 4000
"""Free DOFs below which even P2 systems are factorised directly."""
CHEBYSHEV_DEGREE = 3
CHEBYSHEV_RATIO = 20.0  # the smoother damps the upper 1/ratio of D^-1 K's spectrum


def p1_prolongation(mesh: Mesh) -> sp.csr_matrix:
    """(3N, 3V) map from displacements of the V corner nodes to all N nodes of a P2 mesh
    (identity on corners, mean of the edge's ends on midsides)."""
    corners = np.unique(mesh.tets[:, :4])
    col = np.full(len(mesh.nodes_m), -1)
    col[corners] = np.arange(len(corners))
    mids = np.concatenate([mesh.tets[:, 4 + k] for k in range(len(EDGES))])
    ends = np.concatenate([mesh.tets[:, list(e)] for e in EDGES])
    mids, first = np.unique(mids, return_index=True)  # each midside once
    rows = np.concatenate([corners, mids, mids])
    cols = np.concatenate([col[corners], col[ends[first, 0]], col[ends[first, 1]]])
    vals = np.concatenate([np.ones(len(corners)), np.full(2 * len(mids), 0.5)])
    node_map = sp.coo_matrix((vals, (rows, cols)), shape=(len(mesh.nodes_m), len(corners)))
    return sp.kron(node_map.tocsr(), sp.eye(3), format="csr")


def _spectrum_top(a: sp.csr_matrix, dinv: NDArray[np.float64]) -> float:
    """About the largest eigenvalue of D^-1 A (power iteration), with a 10 % margin."""
    v = np.random.default_rng(0).standard_normal(a.shape[0])
    lam = 1.0
    for _ in range(15):
        v = dinv * (a @ v)
        lam = float(np.linalg.norm(v))
        v /= lam
    return 1.1 * lam


class _TwoLevel:
    """Symmetric two-level V-cycle for a P2 system ``a`` with coarse map ``p``; ``upper``
    bounds the spectrum of D^-1 a."""

    def __init__(self, a: sp.csr_matrix, p: sp.csr_matrix, upper: float) -> None:
        self.a, self.p, self.pt = a, p, p.T.tocsr()
        self.dinv = 1.0 / a.diagonal()
        coarse = (self.pt @ (a @ p)).tocsc()
        self.coarse = spla.splu(coarse, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0)
        self.upper = upper
        self.lower = upper / CHEBYSHEV_RATIO

    def _smooth(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        theta = 0.5 * (self.upper + self.lower)
        delta = 0.5 * (self.upper - self.lower)
        sigma = theta / delta
        rho = 1.0 / sigma
        x = np.zeros_like(r)
        d = self.dinv * r / theta
        for k in range(CHEBYSHEV_DEGREE):
            x += d
            if k == CHEBYSHEV_DEGREE - 1:
                break
            r = r - self.a @ d
            rho_next = 1.0 / (2.0 * sigma - rho)
            d = rho_next * rho * d + 2.0 * rho_next / delta * (self.dinv * r)
            rho = rho_next
        return x

    def __call__(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        z = self._smooth(r)
        z += self.p @ self.coarse.solve(self.pt @ (r - self.a @ z))
        return z + self._smooth(r - self.a @ z)


class ConstrainedSolver:
    """Solves K u = f with some DOFs prescribed, by elimination.

    What a set of prescribed DOFs needs (a factorisation or a preconditioner) is kept for the
    last ``keep`` sets: active-set iterations come back to earlier sets. ``base_fixed_dofs``
    are prescribed in every solve (symmetry planes): the smoother's spectrum bound is taken
    once on the system without any other, which bounds every smaller one (eigenvalues of a
    principal submatrix interlace). ``rtol``: relative residual of the CG solves.
    """

    def __init__(
        self,
        stiffness: sp.spmatrix,
        mesh: Mesh | None = None,
        base_fixed_dofs: ArrayLike = (),
        keep: int = 3,
        rtol: float = 1e-9,
    ) -> None:
        self.stiffness = sp.csr_matrix(stiffness)
        self.prolongation = p1_prolongation(mesh) if mesh is not None and mesh.order == 2 else None
        self.base_fixed = np.unique(np.asarray(base_fixed_dofs, dtype=np.int64))
        self.keep, self.rtol = keep, rtol
        self._cache: dict[bytes, tuple] = {}
        self._upper: float | None = None
        self.setups = 0
        self.cg_iterations = 0

    def _spectrum_bound(self) -> float:
        if self._upper is None:
            free = np.setdiff1d(np.arange(self.stiffness.shape[0]), self.base_fixed)
            a = self.stiffness[free][:, free]
            self._upper = _spectrum_top(a, 1.0 / a.diagonal())
        return self._upper

    def _setup(self, fixed: NDArray[np.int64]) -> tuple:
        key = fixed.tobytes()
        if key not in self._cache:
            free = np.setdiff1d(np.arange(self.stiffness.shape[0]), fixed)
            kff = self.stiffness[free][:, free]
            if self.prolongation is None or len(free) < DIRECT_BELOW_DOFS:
                # Symmetric positive definite: no pivoting, a symmetric fill-reducing order.
                lu = spla.splu(kff.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0)
                entry: tuple = (free, lu.solve, None)
            else:
                p = self.prolongation[free]
                p = p[:, np.flatnonzero(p.getnnz(axis=0))]  # coarse DOFs with a free image
                entry = (free, None, (kff, _TwoLevel(kff, p.tocsr(), self._spectrum_bound())))
            self.setups += 1
            if len(self._cache) >= self.keep:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = entry
        return self._cache[key]

    def solve(
        self,
        fixed_dofs: ArrayLike,
        fixed_values_m: ArrayLike,
        forces_n: NDArray[np.float64] | None = None,
        guess_m: NDArray[np.float64] | None = None,
        rtol: float | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Displacements u (3N,) in m and the reactions K u - f (3N,) in N (zero on free DOFs
        up to the solver tolerance) for ``fixed_values_m`` on ``fixed_dofs``; ``guess_m``
        starts an iterative solve, ``rtol`` loosens or tightens it (default: the solver's)."""
        fixed = np.asarray(fixed_dofs, dtype=np.int64)
        values = np.asarray(fixed_values_m, dtype=np.float64)
        if fixed.shape != values.shape:
            raise ValueError("fixed_dofs and fixed_values_m must have the same length")
        order = np.argsort(fixed)
        fixed, values = fixed[order], values[order]
        if len(np.unique(fixed)) != len(fixed):
            raise ValueError("fixed_dofs must not repeat a DOF")
        n = self.stiffness.shape[0]
        f = np.zeros(n) if forces_n is None else np.asarray(forces_n, dtype=np.float64)
        u = np.zeros(n)
        u[fixed] = values
        free, direct, iterative = self._setup(fixed)
        rhs = (f - self.stiffness @ u)[free]
        if direct is not None:
            u[free] = direct(rhs)
        else:
            a, pre = iterative
            x0 = None if guess_m is None else np.asarray(guess_m, dtype=np.float64)[free]
            count = [0]

            def step(_: NDArray) -> None:
                count[0] += 1

            m = spla.LinearOperator(a.shape, matvec=pre, dtype=np.float64)
            tol = self.rtol if rtol is None else rtol
            sol, info = spla.cg(a, rhs, x0=x0, rtol=tol, atol=0.0, M=m, maxiter=2000, callback=step)
            if info != 0:
                raise RuntimeError(f"CG did not converge (info {info})")
            self.cg_iterations += count[0]
            u[free] = sol
        return u, self.stiffness @ u - f
