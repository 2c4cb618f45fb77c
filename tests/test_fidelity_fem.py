"""Validation of the FEM reference (benchmarks/fidelity) against closed forms.

Uniaxial compression between full-face frictionless plates (exact for P1 and P2), Hertz line
contact of a plane-strain disk between two frictionless plates (half-width and approach),
mesh convergence of the catalogue squeeze, stick against frictionless, the symmetry reduction
against the mirrored full body, and the contact-width measure.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.fidelity import contact, fem, meshes, reference
from benchmarks.fidelity.contact import RigidPad, build_contact_model, solve_contact

E_PA, NU = 7.8e4, 0.3  # the catalogue's SOFT_SHELL


def _symmetry_dofs(x: np.ndarray, axes: tuple[int, ...] = (0, 1, 2)) -> np.ndarray:
    return np.concatenate([3 * np.flatnonzero(np.abs(x[:, a]) < 1e-12) + a for a in axes])


@pytest.mark.parametrize("order", [1, 2])
def test_uniaxial_compression_between_full_face_plates_is_exact(order: int) -> None:
    """A 20 x 30 x 40 mm block (one eighth meshed, graded and distorted) pressed along x by
    two frictionless plates wider than its faces: u is the linear field of uniaxial stress,
    F = E A (2 d) / L, and the sides expand by nu times the strain."""
    lx, ly, lz = 0.02, 0.03, 0.04
    rng = np.random.default_rng(3)
    axes = []
    for length, n in ((lx / 2, 4), (ly / 2, 5), (lz / 2, 6)):
        inner = np.sort(rng.uniform(0.1, 0.9, n - 1)) * length
        axes.append(np.concatenate([[0.0], inner, [length]]))
    mesh = meshes.block_mesh(axes[0], axes[1], axes[2], order=order)
    x = mesh.nodes_m
    face = np.flatnonzero(np.abs(x[:, 0] - lx / 2) < 1e-12)
    pad = RigidPad(1, lx / 2, (0.0, 0.0), (ly, lz))  # covers the whole face
    model = build_contact_model(mesh, E_PA, NU, [pad], face, _symmetry_dofs(x))
    d = 2e-4
    sol = solve_contact(model, d, "frictionless")
    strain = 2 * d / lx
    force = 4 * sol.pad_forces_n[0]
    assert force == pytest.approx(E_PA * ly * lz * strain, rel=1e-6)
    exact = np.column_stack([-strain * x[:, 0], NU * strain * x[:, 1], NU * strain * x[:, 2]])
    err = np.abs(sol.displacement_m - exact).max() / np.abs(exact).max()
    assert err < 1e-6
    side = np.abs(x[:, 1] - ly / 2) < 1e-12
    assert sol.displacement_m[side, 1] == pytest.approx(NU * strain * ly / 2, rel=1e-6)
    assert sol.active[0].all()


def test_hertz_line_contact_of_a_plane_strain_disk() -> None:
    """A disk of radius 30 mm (a 1 mm slab, uz = 0 everywhere: plane strain) between two rigid
    frictionless plates, at a load giving b/R ~ 0.07. Closed forms with F' the force per
    length and E* = E / (1 - nu^2): half-width b = sqrt(4 F' R / (pi E*)) (Hertz), and the
    total compression delta = (2 F' / (pi E*)) (2 ln(4 R / b) - 1) (Johnson, Contact Mechanics,
    1985, sec. 5.6, a cylinder between two plates)."""
    r, t, d = 0.03, 0.001, 2.4e-4
    ref = meshes.cylinder_mesh(r, t, -t / 2, (0.0025, t), 0, sizes_m=(1e-4, 0.006), arc_min_m=1e-4)
    x = ref.mesh.nodes_m
    fixed = np.concatenate([_symmetry_dofs(x, (0, 1)), 3 * np.arange(len(x)) + 2])
    pad = RigidPad(1, r, (0.0, 0.0), (r, t))
    model = build_contact_model(ref.mesh, E_PA, NU, [pad], ref.contact_nodes, fixed)
    sol = solve_contact(model, d, "frictionless")
    per_length = 4 * sol.pad_forces_n[0] / t  # quarter of the disk, half the slab
    e_star = E_PA / (1 - NU**2)
    b = math.sqrt(4 * per_length * r / (math.pi * e_star))
    y = x[model.candidates[0], 1]
    active = sol.active[0]
    last_in = y[active].max()
    first_out = y[~active & (y > last_in)].min()
    assert first_out - last_in < 0.06 * b  # the mesh resolves the edge to a few percent
    assert 0.5 * (last_in + first_out) == pytest.approx(b, rel=0.04)
    delta = 2 * per_length / (math.pi * e_star) * (2 * math.log(4 * r / b) - 1)
    assert 2 * d == pytest.approx(delta, rel=3e-3)


def _box_compliance_mm_per_n(level: int, tangential: str = "stick") -> float:
    setup = reference.squeeze_setup("box")
    _, model, factor = reference.build_reference(setup, level, tangential)  # type: ignore[arg-type]
    d = 2.5e-4
    sol = solve_contact(model, d, tangential)  # type: ignore[arg-type]
    return 2e3 * d / (factor * sol.pad_forces_n[0])


def test_box_squeeze_converges_with_the_mesh() -> None:
    """The catalogue box is linear under the pads (the footprint touches at once), so its
    compression at 5 N is 5 N times its compliance. Levels 0-2 halve the smallest elements
    (at the pad edges): the change per level shrinks, the last one below 1 %."""
    c = [5.0 * _box_compliance_mm_per_n(level) for level in (0, 1, 2)]
    changes = np.abs(np.diff(c)) / c[-1]
    assert changes[1] < 0.8 * changes[0]
    assert changes[-1] < 0.01
    assert 2.0 < c[-1] < 2.6  # mm at 5 N: 0.4-0.5 mm/N, the previous team's ~0.44


def _cylinder_at_5n(sizes: list[tuple[float, float] | None]) -> list[float]:
    """Compression (mm) of the cylinder at 5 N (stick) per mesh (``None``: level 0 ... in
    order), every mesh walking the first one's approach steps."""
    out, path = [], None
    for level, h in enumerate(sizes):
        curve = reference.squeeze_curve(
            "cylinder", level, [5.0], "stick", sizes_m=h, compressions_m=path
        )
        path = path or [p["compression_m"] for p in curve["points"]]
        out.append(reference.interpolate_curve(curve, [5.0])["compression_mm"][0])
    return out


def test_cylinder_squeeze_on_coarse_meshes() -> None:
    """Smallest elements 4.8 and 2.4 mm (level 0): within 1 % at 5 N, and softer than the
    box (a line contact that spreads). The three-level check is the slow test below."""
    out = _cylinder_at_5n([(0.0048, 0.008), (0.0024, 0.008)])
    assert abs(out[1] - out[0]) / out[1] < 0.01
    assert 3.0 < out[-1] < 4.5


@pytest.mark.slow
def test_cylinder_squeeze_converges_with_the_mesh() -> None:
    """Levels 0-2 of the cylinder (2.4, 1.2, 0.6 mm at the pad's ends): the change of the
    compression at 5 N per level shrinks, the last one below 1 % (about 2 minutes)."""
    out = _cylinder_at_5n([None, None, None])
    changes = np.abs(np.diff(out)) / out[-1]
    assert changes[1] < 0.8 * changes[0]
    assert changes[-1] < 0.01


def test_stick_is_stiffer_than_frictionless_for_the_box() -> None:
    """Stuck pads stop the face's Poisson spreading, so the box needs more force for the same
    squeeze; frictionless pads let it spread (its face nodes move sideways)."""
    stick = _box_compliance_mm_per_n(0, "stick")
    slip = _box_compliance_mm_per_n(0, "frictionless")
    assert stick < slip * 0.995


def test_symmetry_reduction_matches_the_mirrored_full_body() -> None:
    """The eighth of a coarse box with symmetry conditions against the full box (the eighth
    mirrored three times, both pads, stick, no supports at all): the same pad force, and an
    active set that is mirror-symmetric on each pad and the same on both pads."""
    setup = reference.squeeze_setup("box")
    sx, sy, sz = setup.obj.resolved_size_m
    eighth = meshes.box_mesh(
        (sx, sy, sz), -sz / 2, setup.pad_half_size_m, 0, sizes_m=(0.006, 0.012)
    )
    full = meshes.mirrored(meshes.mirrored(meshes.mirrored(eighth.mesh, 0), 1), 2)
    x_full = full.nodes_m
    faces = np.flatnonzero(np.abs(np.abs(x_full[:, 0]) - sx / 2) < 1e-12)
    pads = [RigidPad(s, s * sx / 2, (0.0, 0.0), setup.pad_half_size_m) for s in (1, -1)]
    model_full = build_contact_model(full, E_PA, NU, pads, faces, np.zeros(0, dtype=np.int64))
    x8 = eighth.mesh.nodes_m
    pad8 = [pads[0]]
    model8 = build_contact_model(
        eighth.mesh, E_PA, NU, pad8, eighth.contact_nodes, _symmetry_dofs(x8)
    )
    d = 5e-4
    full_sol = solve_contact(model_full, d, "stick")
    eighth_sol = solve_contact(model8, d, "stick")
    assert full_sol.pad_forces_n[0] == pytest.approx(4 * eighth_sol.pad_forces_n[0], rel=1e-6)
    assert full_sol.pad_forces_n[1] == pytest.approx(full_sol.pad_forces_n[0], rel=1e-6)
    touching = set()
    for k in (0, 1):
        yz = x_full[model_full.candidates[k][full_sol.active[k]], 1:]
        touching.add(frozenset(map(tuple, np.round(yz * 1e6).astype(int).tolist())))
        pts = {tuple(p) for p in np.round(yz * 1e6).astype(int).tolist()}
        assert pts == {(-a, b) for a, b in pts} == {(a, -b) for a, b in pts}
    assert len(touching) == 1  # both pads touch the same pattern
    # The full body moves only as the squeeze says: no drift along y or z.
    assert abs(full_sol.displacement_m[:, 1].mean()) < 1e-9
    assert abs(full_sol.displacement_m[:, 2].mean()) < 1e-9


def test_contact_width_of_a_profile() -> None:
    """Linear crossings at the tolerance, clipped to the pad, a gap inside still spans."""
    s = np.linspace(-0.01, 0.01, 21)  # 1 mm apart
    g = s**2  # m: 0 at the centre, 0.1 mm at +-10 mm
    w = reference.contact_width_m(s, g, touch_tolerance_m=2e-5)
    # Crossing between 4 mm (16 um) and 5 mm (25 um) at 20 um: 4 + 4/9 mm each side.
    assert w == pytest.approx(2 * (0.004 + 0.001 * 4 / 9), rel=1e-9)
    assert w == pytest.approx(2 * math.sqrt(2e-5), rel=0.01)
    assert reference.contact_width_m(s, np.zeros_like(s), 0.3e-3, (-0.012, 0.012)) == pytest.approx(
        0.024
    )
    assert reference.contact_width_m(s, np.full_like(s, 1e-3)) == 0.0
    two = np.where(np.abs(s) > 0.006, 0.0, 1e-3)
    assert reference.contact_width_m(s, two, 0.3e-3) == pytest.approx(0.02)
    assert reference.default_touch_tolerance_m() == pytest.approx(3e-4)
    with pytest.raises(ValueError, match="positions_m"):
        reference.contact_width_m(s, g[:-1])
    with pytest.raises(ValueError, match="touch_tolerance_m"):
        reference.contact_width_m(s, g, -1.0)


def test_tactile_image_width_reads_the_centre_row() -> None:
    """An image touching on the middle half of the columns at the centre line: the width is
    half the pad's, whatever the rows away from the centre say."""
    img = np.zeros((128, 64))
    img[60:68, 16:48] = 1.0
    pos, gap = reference.tactile_profile(img)
    assert pos[0] == pytest.approx(-0.01 + 0.01 / 64) and gap[0] == pytest.approx(0.003)
    w = reference.contact_width_m(pos, gap, limits_m=(-0.01, 0.01))
    # 32 columns touch; the tolerance (0.3 of 3 mm) is crossed 0.9 px outside each end.
    assert w == pytest.approx((31 + 2 * 0.1) * 0.02 / 64, rel=1e-9)


def test_bad_inputs_name_the_field() -> None:
    with pytest.raises(ValueError, match="level"):
        meshes.box_mesh((0.05, 0.05, 0.08), -0.04, (0.01, 0.02), 9)
    with pytest.raises(ValueError, match="poisson_ratio"):
        fem.lame_parameters(1e5, 0.5)
    with pytest.raises(ValueError, match="tangential"):
        setup = reference.squeeze_setup("box")
        _, model, _ = reference.build_reference(setup, 0)
        contact.solve_contact(model, 1e-4, "sticky")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="forces_n"):
        reference.squeeze_curve("box", 0, [0.0])
