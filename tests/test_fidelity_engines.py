"""The engine comparison of the fidelity benchmark (benchmarks/fidelity/engines.py): the slope
fit, the squeeze from first contact, reading a pad image's width, the CLI's argument checks,
and one short real squeeze on PyBullet."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.fidelity import engine_curves as ec
from benchmarks.fidelity import engines
from tactile_core.specs import TactileSensorSpec

FORCES = [0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0]


def test_loglog_slope_uses_only_the_forces_in_range() -> None:
    widths = [3.0 * f**0.4 for f in FORCES]
    widths[0], widths[-1] = 100.0, 0.0  # outside 1-8 N: must not count
    assert ec.loglog_slope(FORCES, widths) == pytest.approx(0.4, abs=1e-12)
    assert ec.loglog_slope(FORCES, widths, (0.4, 9.0)) != pytest.approx(0.4, abs=0.05)
    widths[3] = 0.0  # a zero width inside the range has no logarithm
    assert math.isnan(ec.loglog_slope(FORCES, widths))
    assert math.isnan(ec.loglog_slope([1.0, 20.0], [1.0, 2.0]))  # one sample in range


def test_worst_ratio_is_the_one_furthest_from_one() -> None:
    forces = [0.5, 1.0, 2.0, 3.0, 5.0]
    ratios = [5.0, 0.8, 1.1, 1.3, 3.0]  # 0.5 N and 5 N lie outside 1-3.9 N
    assert ec.worst_ratio(forces, ratios, (1.0, 3.9)) == 1.3
    assert ec.worst_ratio(forces, [5.0, 0.7, 1.1, 1.3, 3.0], (1.0, 3.9)) == 0.7
    assert math.isnan(ec.worst_ratio(forces, [1, 1, math.nan, 1, 1], (1.0, 3.9)))


def _engine_curve(k_mm_per_n: float = 0.45) -> dict:
    """Approach steps without force, one step where only the left pad pushes (no contact
    yet), then a linear squeeze on both pads from a 1 mm standoff each side."""
    gaps_mm = [70.0, 66.0, 62.0]
    pads = [[0.0, 0.0]] * 3 + [[0.6, 0.0]]
    gaps_mm.append(61.0)
    for f in np.arange(0.0, 4.01, 0.4):
        pads.append([float(f), float(f)])
        gaps_mm.append(60.0 - k_mm_per_n * f)
    return {
        "gaps": [1e-3 * g for g in gaps_mm],
        "forces": [float(np.mean(p)) for p in pads],
        "pad_forces": pads,
        "rest_width_m": 0.058,
    }


def test_squeeze_from_contact_on_a_synthetic_curve() -> None:
    """Contact is where both pads carry 0.2 N (the one-jaw push does not count): the squeeze
    from there is k (F - 0.2 N); a force never reached is NaN."""
    gap_c, squeeze = ec.from_contact_m(_engine_curve(), [0.5, 1.0, 2.0, 50.0])
    assert gap_c == pytest.approx(1e-3 * (60.0 - 0.45 * 0.2), rel=1e-12)
    assert np.allclose(squeeze[:3], [0.45e-3 * (f - 0.2) for f in (0.5, 1.0, 2.0)], rtol=1e-9)
    assert math.isnan(squeeze[3])


def test_reference_from_contact_and_ratio() -> None:
    """A linear reference (0.448 mm/N): c(F) - c(0.2 N) = 0.448 (F - 0.2); an engine of
    0.45 mm/N is 0.45 / 0.448 of it at every force."""
    points = [
        {
            "force_n": f,
            "compression_m": 0.448e-3 * f,
            "touch_width_m": 0.02,
            "active_width_m": 0.02,
            "beside_pad_past_plane_m": 1e-5 * f,
        }
        for f in np.linspace(0.1, 12.0, 30)
    ]
    forces = [0.5, 1.0, 2.0, 5.0]
    ref = ec.reference_at({"points": points}, forces)
    assert np.allclose(ref["from_contact_mm"], [0.448 * (f - 0.2) for f in forces], rtol=1e-9)
    assert ref["touch_width_mm"] == pytest.approx([20.0] * 4)
    ref["force_at_5pct_strain_n"] = 3.9
    _, squeeze = ec.from_contact_m(_engine_curve(), forces[:3])
    eng = {"from_contact_mm": [1e3 * s for s in squeeze] + [math.nan], "image_width_mm": [1] * 4}
    # The object itself squeezed 0.9x the pad gap (the standoff shrank by the rest).
    eng["object_from_contact_mm"] = [0.9 * v for v in eng["from_contact_mm"]]
    out = ec.compare(ref, eng, forces)
    assert out["ratio"][:3] == pytest.approx([0.45 / 0.448] * 3, rel=1e-9)
    assert out["worst_ratio"] == pytest.approx(0.45 / 0.448, rel=1e-9)  # 5 N is past 3.9 N
    assert out["object_ratio"][:3] == pytest.approx([0.9 * 0.45 / 0.448] * 3, rel=1e-9)
    assert out["object_worst_ratio"] == pytest.approx(0.9 * 0.45 / 0.448, rel=1e-9)
    assert not out["reached_all"]


def test_pad_image_width_with_and_without_the_standoff() -> None:
    """A pad image (64 x 32) whose centre line sees the object 0.9 mm off the pad (value 0.7)
    over 16 columns: the image width spans them (tolerance crossed 0.3 / 2.1 px outside
    each end), the raw width is 0; pressed onto the plane over 4 columns, raw sees those."""
    spec = TactileSensorSpec(resolution_px=(64, 32))
    pitch = 0.02 / 32
    img = np.zeros((64, 32))
    img[30:34, 8:24] = 0.7
    img[:20, :] = 0.9  # away from the centre line: ignored
    w = ec.line_widths_m(img, spec, 3e-4)
    assert w["standoff"] == pytest.approx(0.9e-3)
    assert w["image"] == pytest.approx((15 + 2 * 0.3 / 2.1) * pitch, rel=1e-9)
    assert w["raw"] == 0.0
    img[30:34, 14:18] = 1.0
    w = ec.line_widths_m(img, spec, 3e-4)
    assert w["standoff"] == 0.0
    assert w["raw"] == pytest.approx((3 + 2 * 0.3 / 0.9) * pitch, rel=1e-9)
    assert w["image"] == pytest.approx(w["raw"])
    blank = ec.line_widths_m(np.zeros((64, 32)), spec, 3e-4)
    assert blank == {"image": 0.0, "raw": 0.0, "standoff": pytest.approx(3e-3)}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--backends", "gazebo"], "unknown backend 'gazebo'; valid: "),
        (["--forces", "1", "-2"], "--forces must be finite and > 0"),
        (["--objects", "ball"], "no reference for ball"),
        (["--image-size", "33"], "--image-size: image_size_px must be even"),
        (["--forces", "40"], "beyond the solved range"),
        (["--mesh-resolution", "0.0001"], "mesh_resolution_m"),
        (["--touch-tolerance", "0.01"], "--touch-tolerance must be in (0, 0.003) m"),
    ],
)
def test_cli_refuses_bad_arguments(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        engines.main(args)
    assert message in capsys.readouterr().err


def test_cli_names_the_command_that_makes_a_missing_reference(
    tmp_path: object, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        engines.main(["--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert "no FEM reference" in err and "python -m benchmarks.fidelity" in err


def test_pybullet_box_squeeze_reads_sensible_widths_and_compressions() -> None:
    """A real squeeze of the box to 2 N at a 32 px image (16 columns, 1.25 mm each): the flat
    face covers the pad's width, the squeeze from contact grows with force at roughly the
    box's stiffness, and the standoff (PyBullet's collision margin) keeps the raw width 0."""
    forces = [0.5, 1.0, 2.0]
    run = ec.measure("pybullet", "box", forces, speed_mps=0.005, image_size_px=32)
    engine = ec.measure(
        "pybullet", "box", forces, speed_mps=0.005, image_size_px=32, stiffness="engine"
    )
    assert run["max_force_n"] >= 2.0
    assert run["image_width_mm"][-1] == pytest.approx(20.0, abs=1.25)
    squeeze = run["from_contact_mm"]
    assert 0 < squeeze[0] < squeeze[1] < squeeze[2]
    assert 0.3 < squeeze[2] < 2.0  # the FEM: 0.81 mm from 0.2 N to 2 N
    # The object's own squeeze: within 15 % of the FEM with the engine's fitted modulus.
    body = run["object_from_contact_mm"]
    assert 0 < body[0] < body[1] < body[2]
    assert body[2] == pytest.approx(0.806, rel=0.15)
    assert run["modulus_factor"] < 1.0  # the coarse box is softened
    # The engine's own stiffness: too stiff, by the factor's inverse within a few %.
    assert engine["modulus_factor"] == 1.0
    stiff = engine["object_from_contact_mm"][2]
    assert stiff == pytest.approx(run["modulus_factor"] * body[2], rel=0.1)
    assert not stiff == pytest.approx(0.806, rel=0.15)
    fc = run["first_contact"]
    assert fc["force_n"] >= ec.CONTACT_FORCE_N and 0 < fc["image_width_mm"] <= 20.0 + 1e-9
    assert 0.3 < fc["standoff_mm"] < 2.0
    assert run["raw_width_mm"] == [0.0, 0.0, 0.0]
    assert run["step_ms"] > 0 and run["nodes"] > 0
    steps = len(run["gaps"])
    assert all(len(v) == steps for v in run["per_step_mm"].values())


def test_indentation_image_width_is_the_indented_patch_on_the_centre_line() -> None:
    spec = TactileSensorSpec(resolution_px=(64, 32))
    img = np.zeros((64, 32))
    img[31:33, 10:17] = 0.2  # 7 columns on the centre rows
    img[0, 0:32] = 1.0  # off the centre line: not counted
    w = ec.indentation_widths_m(img, spec)
    assert w["image"] == w["raw"] == pytest.approx(7 * 0.02 / 32)
    assert math.isnan(w["standoff"])
    assert ec.indentation_widths_m(np.zeros((64, 32)), spec)["image"] == 0.0
