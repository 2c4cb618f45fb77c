"""The engines' modulus factors fitted against the FEM reference (tactile_core.physics.calibration).

The table matches specs by mesh geometry and Poisson ratio, never by name; the backends apply
it; the shipped tables cover the training objects; the fit's arithmetic recovers a known
factor from a synthetic linear body.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from benchmarks.fidelity.calibrate import (
    WRITE_LIMIT,
    best_scale,
    next_factor,
    squeeze_from_contact_m,
)
from benchmarks.fidelity.engine_curves import centre_line_width_m
from tactile_core import get_object
from tactile_core.physics.calibration import (
    entry_for,
    load_table,
    modulus_factor,
    write_table,
)
from tactile_core.scene.catalogue import TRAIN_OBJECTS, UNSEEN_OBJECTS


def test_an_entry_matches_by_geometry_not_by_name() -> None:
    box = get_object("box")
    table = (entry_for(box, 0.7),)
    other_name = replace(box, name="renamed", mass_kg=0.9)
    stiffer = replace(box, material=replace(box.material, youngs_modulus_pa=2e5))
    assert modulus_factor(other_name, table) == 0.7
    assert modulus_factor(stiffer, table) == 0.7  # randomised stiffness keeps the factor
    assert modulus_factor(get_object("box_small"), table) == 1.0  # another mesh
    assert modulus_factor(get_object("cylinder"), table) == 1.0
    finer = replace(box, mesh_resolution_m=0.015)
    assert modulus_factor(finer, table) == 1.0
    other_nu = replace(box, material=replace(box.material, poisson_ratio=0.45))
    assert modulus_factor(other_nu, table) == 1.0


def test_bad_entries_are_refused_naming_the_field_and_the_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="modulus_factor"):
        entry_for(get_object("box"), 50.0)
    path = tmp_path / "table.json"
    good = entry_for(get_object("box"), 0.8)
    write_table(path, "pybullet", [good])
    data = json.loads(path.read_text())
    data["entries"][0]["modulus_factor"] = -1.0
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"table.json: entries\[0\]: .*modulus_factor"):
        load_table(path)
    path.write_text(json.dumps({"rows": []}))
    with pytest.raises(ValueError, match="entries"):
        load_table(path)


def test_a_table_round_trips_and_a_missing_one_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "t.json"
    entries = [entry_for(get_object(n), f) for n, f in (("box", 0.74), ("cylinder", 0.9))]
    write_table(path, "x", entries)
    loaded = load_table(path)
    assert [e.modulus_factor for e in loaded] == [0.74, 0.9]
    assert loaded[0] == entries[0]
    with pytest.raises(ValueError, match=r"none.json.*calibrate --write"):
        load_table(tmp_path / "none.json")
    assert load_table(None) == ()


# SAPIEN's pads sink between the large box's particles (24 mm apart): its object barely
# compresses whatever the springs, so no factor was written (benchmarks/results/fidelity).
UNCALIBRATED = {("sapien", "box_large")}


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_the_shipped_tables_calibrate_the_catalogue_objects(backend: str) -> None:
    """The training objects within 15 % of the reference, every entry within the write
    limit, every catalogue object but the known gap calibrated, none twice."""
    from tactile_core.physics.backend import backend_class

    path = backend_class(backend).stiffness_calibration_path  # type: ignore[attr-defined]
    table = load_table(path)
    for name in (*TRAIN_OBJECTS, *UNSEEN_OBJECTS):
        entry = [e for e in table if e.matches(get_object(name))]
        expected = 0 if (backend, name) in UNCALIBRATED else 1
        assert len(entry) == expected, f"{backend}: {name} has {len(entry)} entries"
        if not entry:
            continue
        assert 0.3 < entry[0].modulus_factor < 2.0, (name, entry[0].modulus_factor)
        limit = 1.15 if name in TRAIN_OBJECTS else WRITE_LIMIT
        assert abs(math.log(entry[0].fit["worst_ratio"])) <= math.log(limit), (name, entry[0])


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_the_table_applies_only_with_reference_stiffness(backend: str) -> None:
    """A loaded box gets its table factor with ``stiffness="reference"`` and 1.0 with
    ``"engine"`` (the default); a subclass with no table gets 1.0 either way."""
    from tactile_core.physics.backend import backend_class
    from tactile_core.specs import SceneSpec, SimulationSpec

    cls = backend_class(backend)
    table = load_table(cls.stiffness_calibration_path)  # type: ignore[attr-defined]
    box = get_object("box")
    scene = SceneSpec(robot=tc_robot(), object=box)
    assert scene.simulation.stiffness == "engine"
    calibrated = replace(scene, simulation=SimulationSpec(stiffness="reference"))
    b = cls()
    try:
        b.load(scene)
        assert b.modulus_factor == 1.0  # type: ignore[attr-defined]
        b.load(calibrated)
        assert b.modulus_factor == modulus_factor(box, table) != 1.0  # type: ignore[attr-defined]
    finally:
        b.close()

    class NoTable(cls):  # type: ignore[misc, valid-type]
        stiffness_calibration_path = None

    b = NoTable()
    try:
        b.load(calibrated)
        assert b.modulus_factor == 1.0
    finally:
        b.close()
    with pytest.raises(ValueError, match="stiffness"):
        SimulationSpec(stiffness="soft")  # type: ignore[arg-type]


def tc_robot():
    from tactile_core import get_robot

    return get_robot("floating_2f85")


def test_sapien_springs_scale_with_the_modulus_factor() -> None:
    from backends.sapien.particles import build_particle_model
    from tactile_core.meshing import object_mesh

    spec = get_object("box")
    mesh = object_mesh(spec)
    one = build_particle_model(spec, mesh, (0.02, 0.04), solver_gain=1.5)
    half = build_particle_model(spec, mesh, (0.02, 0.04), solver_gain=1.5, modulus_factor=0.5)
    np.testing.assert_allclose(half.stiffness, 0.5 * one.stiffness, rtol=1e-12)
    np.testing.assert_allclose(half.damping, 0.5 * one.damping, rtol=1e-12)
    assert half.modulus_factor == 0.5 and half.calibration == one.calibration


def test_centre_line_width_of_a_box_surface_and_a_miss() -> None:
    import trimesh

    box = trimesh.creation.box(extents=(0.05, 0.03, 0.02))
    width = centre_line_width_m(box.vertices, box.faces, (-1.0, 0.001, 0.002), (1.0, 0.001, 0.002))
    assert width == pytest.approx(0.05, abs=1e-12)
    missed = centre_line_width_m(box.vertices, box.faces, (-1.0, 0.5, 0.0), (1.0, 0.5, 0.0))
    assert math.isnan(missed)


def _linear_run(compliance_m_per_n: float, rest_m: float = 0.05) -> dict:
    """A squeeze of a linear body: both pads at the mean force, width rest - c F."""
    forces = list(np.linspace(0.0, 30.0, 601))
    return {
        "observations": [rest_m - compliance_m_per_n * f for f in forces],
        "forces": forces,
        "pad_forces": [[f, f] for f in forces],
    }


def test_the_scaling_law_recovers_the_factor_of_a_linear_body() -> None:
    forces = np.geomspace(1.0, 6.0, 8)
    target = 4e-4  # m/N: the reference
    run = _linear_run(2.8e-4)  # 0.7x too stiff
    ref = target * (forces - 0.2)
    np.testing.assert_allclose(squeeze_from_contact_m(run, forces) / ref, 0.7, rtol=1e-9)
    r = best_scale(run, forces, ref)
    assert r == pytest.approx(0.7, rel=0.005)  # E x 0.7 squeezes 1 / 0.7 as far


def test_the_next_factor_follows_a_measured_response_weaker_than_the_law() -> None:
    # Two runs of an engine whose ratio goes as factor ** -0.5 (not ** -1): from 1.0 -> 0.8
    # the ratio rose from 0.64 to 0.64 * 0.8 ** -0.5; the ratio reaches 1 at factor 0.4096.
    trials = [
        {"modulus_factor": 1.0, "ratios": [0.64] * 4},
        {"modulus_factor": 0.8, "ratios": [0.64 * 0.8**-0.5] * 4},
    ]
    nxt = next_factor(trials, run={}, forces_n=[], ref_m=[])
    assert nxt == pytest.approx(0.64**2, rel=1e-9)
