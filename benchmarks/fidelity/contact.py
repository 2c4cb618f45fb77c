"""Unilateral contact of a linear-elastic body with rigid flat pads, by an active-set iteration.

A pad is a rectangle in a plane x = const, pushed along x by a prescribed displacement
(displacement control). Candidate nodes are the body's surface nodes over the pad's footprint;
each is free, stuck or sliding. A stuck node is held on the pad plane and keeps the tangential
displacement it had when it touched (the pad moves only along x, so a stuck node moves with
it); a sliding node is held on the plane only. Each iteration solves with those conditions,
then a free node that would penetrate the pad touches (stuck with ``"stick"``, sliding with
``"frictionless"``), a stuck node whose reaction pulls on the pad slides instead, and a
sliding node whose reaction pulls is released; until nothing changes. The sign of a node's own
reaction is the optimality condition of the discrete frictionless problem (least energy with
every candidate node on or behind the pad plane; one solution). On quadratic faces the
consistent nodal force of a uniform pressure is zero at the corners, so a corner may end just
off the pad while its neighbours touch; that wrinkle shrinks with the mesh. (Deciding by a
pressure recovered through the face mass matrix instead oscillates next to the pad's edges and
makes the iteration cycle.) The stuck-to-sliding step is the stick model's only concession to
friction: at the rim of a fully stuck contact the tangential traction outgrows any pressure
(the classical Mossakovskii-Spence result), and there a stuck node would pull on the pad
although it penetrates once free. If a set of conditions comes back, the iteration goes on
changing one node at a time (the largest penetration first, then the largest pull).

``"stick"`` is incremental: a solve continues from the :class:`ContactState` of the previous
(smaller) approach, where sliding nodes stick again, and a node that touches keeps the
tangential displacement it had there; so sweep the approach in steps (:func:`approach_sweep`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .fem import Mesh, stiffness_matrix
from .solver import ConstrainedSolver

Tangential = Literal["stick", "frictionless"]
TANGENTIAL_MODES: tuple[str, ...] = ("stick", "frictionless")
FREE, STUCK, SLIDING = 0, 1, 2
LOOSE_RTOL = 1e-6
"""CG tolerance of the solves that only decide the contact conditions."""


@dataclass(frozen=True)
class RigidPad:
    """A rigid flat pad: at first touch its surface is the plane x = ``surface_x_m``.

    ``side`` +1: the pad lies on the +x side of the body and pushes it towards -x; -1: the
    mirror. Footprint: ``centre_m`` (y, z) and ``half_size_m`` (half width along y, half
    length along z), all in metres.
    """

    side: int
    surface_x_m: float
    centre_m: tuple[float, float]
    half_size_m: tuple[float, float]

    def __post_init__(self) -> None:
        if self.side not in (-1, 1):
            raise ValueError(f"side must be +1 or -1, got {self.side!r}")
        if not all(h > 0 for h in self.half_size_m):
            raise ValueError(f"half_size_m must be > 0, got {self.half_size_m!r}")


@dataclass(frozen=True, eq=False)
class ContactModel:
    """A body, its supports and its pads, ready for :func:`solve_contact`."""

    mesh: Mesh
    solver: ConstrainedSolver
    fixed_dofs: NDArray[np.int64]
    """DOFs held at zero (symmetry planes, rigid-mode pins)."""
    pads: tuple[RigidPad, ...]
    candidates: tuple[NDArray[np.int64], ...]
    """Per pad, the surface nodes over its footprint."""


@dataclass(frozen=True)
class ContactState:
    """What an incremental solve carries to the next approach."""

    pad_displacement_m: float
    modes: tuple[NDArray[np.int8], ...]
    """Per pad, each candidate's condition: :data:`FREE`, :data:`STUCK` or :data:`SLIDING`."""
    displacement_m: NDArray[np.float64]
    """(N, 3) node displacements (m)."""
    gaps_m: tuple[NDArray[np.float64], ...]
    """Per pad, each candidate's distance from the pad plane (m)."""
    closing_rates: tuple[NDArray[np.float64], ...]
    """Per pad, how fast each candidate's gap closed over the last step (per m of approach)."""


@dataclass(frozen=True)
class ContactSolution:
    """A converged contact solve (in the modelled part of the body)."""

    pad_displacement_m: float
    displacement_m: NDArray[np.float64]
    """(N, 3) node displacements (m)."""
    pad_forces_n: tuple[float, ...]
    """Per pad, the total normal force it carries (N, compressive > 0)."""
    node_forces_n: tuple[NDArray[np.float64], ...]
    """Per pad, the normal force on each candidate (N, compressive > 0, 0 off contact)."""
    state: ContactState
    iterations: int

    @property
    def active(self) -> tuple[NDArray[np.bool_], ...]:
        """Per pad, which candidates touch the pad."""
        return tuple(m != FREE for m in self.state.modes)


def build_contact_model(
    mesh: Mesh,
    youngs_modulus_pa: float,
    poisson_ratio: float,
    pads: Sequence[RigidPad],
    surface_nodes: NDArray[np.int64],
    fixed_dofs: NDArray[np.int64],
) -> ContactModel:
    """Assemble the stiffness and find each pad's candidates among ``surface_nodes`` (the
    nodes of the surface that meets the pads): those over its footprint, on its side."""
    if not pads:
        raise ValueError("pads must name at least one pad")
    fixed = np.unique(np.asarray(fixed_dofs, dtype=np.int64))
    stiffness = stiffness_matrix(mesh, youngs_modulus_pa, poisson_ratio)
    solver = ConstrainedSolver(stiffness, mesh, base_fixed_dofs=fixed)
    on_surface = np.zeros(len(mesh.nodes_m), dtype=bool)
    on_surface[surface_nodes] = True
    tol = 1e-9 * max(1.0, float(np.abs(mesh.nodes_m).max()))
    middle = 0.5 * (mesh.nodes_m[:, 0].min() + mesh.nodes_m[:, 0].max())
    candidates = []
    for pad in pads:
        yz = mesh.nodes_m[:, 1:] - np.asarray(pad.centre_m)
        inside = on_surface & (np.abs(yz) <= np.asarray(pad.half_size_m) + tol).all(axis=1)
        inside &= pad.side * (mesh.nodes_m[:, 0] - middle) > 0
        if not inside.any():
            raise ValueError("pads: a pad's footprint covers no surface node")
        candidates.append(np.flatnonzero(inside))
    return ContactModel(mesh, solver, fixed, tuple(pads), tuple(candidates))


def solve_contact(
    model: ContactModel,
    pad_displacement_m: float,
    tangential: Tangential = "stick",
    state: ContactState | None = None,
    max_iterations: int = 60,
) -> ContactSolution:
    """Push every pad ``pad_displacement_m`` (m, >= 0) towards the body and solve for the
    contact; ``state`` is the previous approach's (see the module docstring)."""
    if tangential not in TANGENTIAL_MODES:
        raise ValueError(f"tangential must be one of {TANGENTIAL_MODES}, got {tangential!r}")
    if not (np.isfinite(pad_displacement_m) and pad_displacement_m >= 0):
        raise ValueError(f"pad_displacement_m must be >= 0, got {pad_displacement_m!r}")
    x = model.mesh.nodes_m
    d = float(pad_displacement_m)
    planes = [p.surface_x_m - p.side * d for p in model.pads]
    rest_gaps = [
        p.side * (p.surface_x_m - x[c, 0])
        for c, p in zip(model.candidates, model.pads, strict=True)
    ]
    touch = STUCK if tangential == "stick" else SLIDING
    if state is None:
        # Start from the nodes that the pad reaches at half its travel (about where the
        # contact edge lies for rounded bodies; flat faces touch at once).
        modes = [np.where(g <= 0.5 * d + 1e-12, touch, FREE).astype(np.int8) for g in rest_gaps]
        previous = np.zeros_like(x)
        guess = None
    else:
        # The last conditions (sliding nodes stick again), plus the nodes whose gap, closing
        # as fast as over the last step, would be gone; the last displacements, scaled.
        step = d - state.pad_displacement_m
        modes = [
            np.where((m != FREE) | (g - r * step < 0), touch, FREE).astype(np.int8)
            for m, g, r in zip(state.modes, state.gaps_m, state.closing_rates, strict=True)
        ]
        previous = state.displacement_m
        scale = d / state.pad_displacement_m if state.pad_displacement_m > 0 else 1.0
        guess = (scale * previous).reshape(-1)
    slid = [np.zeros(len(c), dtype=bool) for c in model.candidates]  # slid during this solve
    seen: set[bytes] = set()
    cautious = False
    # While the conditions change, a loose solve decides them; the last one is repeated tight.
    tight = False
    for iteration in range(1, max_iterations + 1):
        dofs, values = [model.fixed_dofs], [np.zeros(len(model.fixed_dofs))]
        for c, m, plane in zip(model.candidates, modes, planes, strict=True):
            held, stuck = c[m != FREE], c[m == STUCK]
            dofs += [3 * held, 3 * stuck + 1, 3 * stuck + 2]
            values += [plane - x[held, 0], previous[stuck, 1], previous[stuck, 2]]
        # A stuck node on a symmetry plane: the plane's condition (listed first) wins.
        all_dofs, first = np.unique(np.concatenate(dofs), return_index=True)
        u, reaction = model.solver.solve(
            all_dofs,
            np.concatenate(values)[first],
            guess_m=guess,
            rtol=None if tight else LOOSE_RTOL,
        )
        guess = u
        u, reaction = u.reshape(-1, 3), reaction.reshape(-1, 3)
        pushes, changes = [], []
        for k, (c, pad, plane) in enumerate(zip(model.candidates, model.pads, planes, strict=True)):
            m = modes[k]
            push = np.where(m != FREE, -pad.side * reaction[c, 0], 0.0)  # > 0: the pad pushes
            pushes.append(push)
            penetration = pad.side * (x[c, 0] + u[c, 0] - plane)
            enter = (m == FREE) & (penetration > 1e-9 * max(d, 1e-9))
            pull = (m != FREE) & (push < -1e-9 * max(float(np.abs(push).max()), 1e-30))
            changes.append(
                (
                    enter,
                    pull,
                    penetration / max(d, 1e-30),
                    -push / max(float(np.abs(push).max()), 1e-30),
                )
            )
        if not any(e.any() or p.any() for e, p, _, _ in changes) and not tight:
            tight = True
            continue
        tight = False
        if not any(e.any() or p.any() for e, p, _, _ in changes):
            gaps = [
                p.side * (pl - x[c, 0] - u[c, 0])
                for c, p, pl in zip(model.candidates, model.pads, planes, strict=True)
            ]
            if state is None:
                rates = [(g0 - g) / max(d, 1e-30) for g0, g in zip(rest_gaps, gaps, strict=True)]
            else:
                step = max(d - state.pad_displacement_m, 1e-30)
                rates = [(g0 - g) / step for g0, g in zip(state.gaps_m, gaps, strict=True)]
            new_state = ContactState(d, tuple(modes), u, tuple(gaps), tuple(rates))
            forces = tuple(float(p.sum()) for p in pushes)
            return ContactSolution(d, u, forces, tuple(pushes), new_state, iteration)
        if cautious:
            # One change: the worst penetration if any, else the worst pull.
            score = [np.where(e, pen, -np.inf) for e, _, pen, _ in changes]
            if not any(e.any() for e, _, _, _ in changes):
                score = [np.where(p, t, -np.inf) for _, p, _, t in changes]
            k = int(np.argmax([s.max() for s in score]))
            one = np.zeros_like(changes[k][0])
            one[int(np.argmax(score[k]))] = True
            changes = [
                (e & one, p & one, pen, t) if i == k else (e & False, p & False, pen, t)
                for i, (e, p, pen, t) in enumerate(changes)
            ]
        for k, (enter, pull, _, _) in enumerate(changes):
            m = modes[k]
            new = m.copy()
            new[enter] = np.where(slid[k][enter], SLIDING, touch)
            new[pull & (m == STUCK)] = SLIDING
            new[pull & (m == SLIDING)] = FREE
            slid[k] |= new == SLIDING
            modes[k] = new
        key = b"".join(m.tobytes() for m in modes)
        if key in seen:
            if cautious:
                raise RuntimeError(f"contact conditions cycle at pad displacement {d:.3e} m")
            cautious = True
        seen.add(key)
    raise RuntimeError(f"contact conditions not converged in {max_iterations} iterations")


def approach_sweep(
    model: ContactModel,
    pad_displacements_m: Sequence[float],
    tangential: Tangential = "stick",
) -> list[ContactSolution]:
    """Solve at increasing pad displacements (m), each from the previous one's state."""
    steps = np.asarray(pad_displacements_m, dtype=np.float64)
    if len(steps) == 0 or (np.diff(steps) <= 0).any() or steps[0] < 0:
        raise ValueError("pad_displacements_m must be non-empty, >= 0 and increasing")
    out: list[ContactSolution] = []
    state = None
    for d in steps:
        out.append(solve_contact(model, float(d), tangential, state))
        state = out[-1].state
    return out
