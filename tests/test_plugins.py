"""Plugins the Python way: the example distribution in tests/plugin_pkg, installed with pip,
adds a backend, a sensor and an object through entry points alone, and the env runs on them.

The package must be installed (``pip install ./tests/plugin_pkg``, as .ci/setup does): these
tests fail, not skip, without it.
"""

from __future__ import annotations

import importlib.metadata
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tactile_core as tc

DISTRIBUTION = "tactile-grasp-example-plugin"
MODULE = "tactile_grasp_example_plugin"
PLUGIN_DIR = Path(__file__).parent / "plugin_pkg"
PROVIDED = {"backends": "pybullet_fine", "sensors": "contact_area", "objects": "soft_can"}


@pytest.fixture(scope="module", autouse=True)
def installed() -> importlib.metadata.Distribution:
    try:
        dist = importlib.metadata.distribution(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        pytest.fail(
            "the example plugin is not installed: run `pip install ./tests/plugin_pkg` "
            "(from the repository root) before the tests",
            pytrace=False,
        )
    # Installed, not a path trick: the module comes from site-packages, not from tests/.
    location = Path(dist.locate_file(MODULE)).resolve()
    assert not location.is_relative_to(PLUGIN_DIR.resolve()), location
    return dist


def run_python(code: str) -> dict:
    """Run ``code`` in a fresh interpreter (nothing imported yet); it prints one JSON line."""
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_distribution_declares_its_entries_as_entry_points(
    installed: importlib.metadata.Distribution,
) -> None:
    declared = {(ep.group, ep.name) for ep in installed.entry_points}
    assert declared == {(f"tactile_grasp.{kind}", name) for kind, name in PROVIDED.items()}


def test_entries_are_found_by_name_and_imported_only_when_looked_up() -> None:
    result = run_python(
        f"""
        import json, sys
        import tactile_core as tc
        from tactile_core.sensors import SENSORS
        plugin = lambda: sorted(m for m in sys.modules if m.startswith("{MODULE}"))
        out = {{"after_import": plugin(), "engines": [m for m in ("pybullet", "sapien")
                                                     if m in sys.modules]}}
        out["listed"] = ["pybullet_fine" in tc.backend_names(), "contact_area" in SENSORS,
                         "soft_can" in tc.OBJECTS.names()]
        out["after_names"] = plugin()
        out["object"] = tc.get_object("soft_can").name
        out["after_object"] = plugin()
        out["sensor"] = SENSORS.get("contact_area").sensor_class.__name__
        out["after_sensor"] = plugin()
        out["backend"] = tc.BACKENDS.get("pybullet_fine").__name__
        out["after_backend"] = plugin()
        print(json.dumps(out))
        """
    )
    assert result["after_import"] == [] and result["engines"] == []
    assert result["listed"] == [True, True, True] and result["after_names"] == []
    assert result["object"] == "soft_can"
    assert result["after_object"] == [MODULE, f"{MODULE}.objects"]
    assert result["sensor"] == "ContactAreaSensor"
    assert result["after_sensor"] == [MODULE, f"{MODULE}.objects", f"{MODULE}.sensor"]
    assert result["backend"] == "FinePyBulletBackend"
    assert f"{MODULE}.backend" in result["after_backend"]


def test_import_tactile_core_imports_no_engine_and_no_plugin() -> None:
    result = run_python(
        f"""
        import json, sys
        import tactile_core, tactile_core.sensors, tactile_core.env
        bad = [m for m in sys.modules
               if m.split(".")[0] in ("pybullet", "sapien", "backends", "{MODULE}")]
        print(json.dumps(bad))
        """
    )
    assert result == []


def test_the_env_runs_on_the_plugin_backend_sensor_and_object() -> None:
    import pybullet as p
    from tactile_grasp_example_plugin.backend import SOLVER_ITERATIONS, FinePyBulletBackend

    env = gym.make(
        tc.ENV_ID,
        backend="pybullet_fine",
        object="soft_can",
        sensors=("contact_area", "gel_depth", "proprio"),
        image_size=64,
        seed=0,
    )
    try:
        space = env.observation_space["contact_area"]
        assert space.shape == (2,)
        policy = tc.ScriptedGraspPolicy()
        obs, info = env.reset(seed=0)
        backend = env.unwrapped._backend
        assert type(backend) is FinePyBulletBackend
        params = p.getPhysicsEngineParameters(physicsClientId=backend._client)
        assert params["numSolverIterations"] == SOLVER_ITERATIONS
        assert info["object"] == "soft_can"
        areas = [obs["contact_area"]]
        for _ in range(18):  # the baseline touches the can at step 16
            obs, _, terminated, truncated, info = env.step(policy(obs))
            assert space.contains(obs["contact_area"])
            assert not (terminated or truncated or info["sim_error"])
            areas.append(obs["contact_area"])
            # The area is the gel-depth image's share of pressed pixels, pad by pad.
            left, right = np.split(obs["tactile"][0], 2, axis=1)
            if obs["contact_area"].min() > 0:
                assert left.max() > 0 and right.max() > 0
        assert np.all(areas[0] == 0) and np.all(areas[-1] > 0.2)
    finally:
        env.close()


def test_a_broken_entry_point_fails_clearly_when_asked_for(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    info = tmp_path / "broken_engine_dist-1.0.dist-info"
    info.mkdir()
    metadata = "Metadata-Version: 2.1\nName: broken-engine-dist\nVersion: 1.0\n"
    (info / "METADATA").write_text(metadata)
    (info / "entry_points.txt").write_text(
        "[tactile_grasp.backends]\nbroken_engine = broken_engine_module:Engine\n"
    )
    (tmp_path / "broken_engine_module.py").write_text("import engine_that_is_not_installed\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        assert "broken_engine" in tc.backend_names()  # listed, not imported
        assert "broken_engine_module" not in sys.modules
        with pytest.raises(ValueError) as err:
            tc.make_backend("broken_engine")
        message = str(err.value)
        for part in (
            "backend 'broken_engine'",
            "'broken_engine = broken_engine_module:Engine'",
            "'tactile_grasp.backends'",
            "'broken-engine-dist'",
            "No module named 'engine_that_is_not_installed'",
        ):
            assert part in message, message
        # The env refuses it at construction, before any world is built, with the same reason.
        with pytest.raises(ValueError, match="engine_that_is_not_installed"):
            gym.make(tc.ENV_ID, backend="broken_engine", image_size=64)
        assert tc.make_backend("pybullet").name == "pybullet"  # the others still work
    finally:
        monkeypatch.undo()
        sys.modules.pop("broken_engine_module", None)
    assert "broken_engine" not in tc.backend_names()
