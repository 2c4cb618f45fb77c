"""Plugins the Python way: the example distribution in tests/plugin_pkg adds a backend, a sensor
and an object through entry points alone, and the env runs on them.

The plugin is never installed into the environment (it would leak its backend into every
user's results and error messages). Instead each test that needs it lays it out the way pip
installs a distribution, in a temporary folder: its package beside a ``*.dist-info`` folder with
the ``entry_points.txt`` generated from its ``pyproject.toml``. With that folder on ``sys.path``
of a fresh interpreter, ``importlib.metadata`` finds it exactly as it finds a package in
site-packages (which is only another ``sys.path`` entry), and the library, unedited, must find
its entries by name.
"""

from __future__ import annotations

import functools
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest

import tactile_core as tc

PLUGIN_SOURCE = Path(__file__).resolve().parent / "plugin_pkg"
REPO = PLUGIN_SOURCE.parents[1]
DISTRIBUTION = "tactile-grasp-example-plugin"
MODULE = "tactile_grasp_example_plugin"
PROVIDED = {"backends": "pybullet_fine", "sensors": "contact_area", "objects": "soft_can"}


@functools.cache
def plugin_project() -> dict[str, Any]:
    """The example plugin's ``pyproject.toml``, parsed."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: pip's vendored copy of the same parser
        from pip._vendor import tomli as tomllib
    return tomllib.loads((PLUGIN_SOURCE / "pyproject.toml").read_text())


def write_example_plugin(folder: Path) -> Path:
    """Make the example plugin of ``tests/plugin_pkg`` importable and discoverable from
    ``folder``, the way pip lays out an installed distribution: its package next to a
    ``<name>-<version>.dist-info`` folder whose ``entry_points.txt`` is generated from the
    plugin's ``pyproject.toml``. Put ``folder`` on ``sys.path`` (or ``PYTHONPATH``) and
    ``importlib.metadata`` finds it like any installed package. Returns ``folder``."""
    project = plugin_project()["project"]
    (module,) = plugin_project()["tool"]["setuptools"]["packages"]
    name, version = project["name"], project["version"]
    folder.mkdir(parents=True, exist_ok=True)
    # A copy of the package, not tests/plugin_pkg itself: that folder may hold the egg-info of
    # an earlier `pip install`, which importlib.metadata would find as a second distribution.
    shutil.copytree(
        PLUGIN_SOURCE / module,
        folder / module,
        ignore=shutil.ignore_patterns("__pycache__"),
        dirs_exist_ok=True,
    )
    info = folder / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n"
        f"Summary: {project.get('description', '')}\n"
    )
    (info / "top_level.txt").write_text(module + "\n")
    lines = []
    for group, entries in project["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{entry} = {target}" for entry, target in entries.items()]
        lines.append("")
    (info / "entry_points.txt").write_text("\n".join(lines))
    return folder


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder that makes the example plugin discoverable; nothing is installed."""
    return write_example_plugin(tmp_path_factory.mktemp("example_plugin"))


def run_python(code: str, plugin_path: Path | None = None, timeout_s: float = 300) -> Any:
    """Run ``code`` in a fresh interpreter (nothing imported yet), with the plugin's folder on
    its path when given; it prints one JSON line."""
    env = dict(os.environ)
    if plugin_path is not None:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, (str(plugin_path), env.get("PYTHONPATH"))))
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
        cwd=REPO,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_plugin_is_not_installed_in_the_environment() -> None:
    """Without its folder on the path the example plugin does not exist: no distribution, and
    no backend, sensor or object of it among the names a user sees."""
    result = run_python(
        f"""
        import importlib.metadata, json
        import tactile_core as tc
        from tactile_core.sensors import SENSORS
        try:
            importlib.metadata.distribution("{DISTRIBUTION}")
            found = True
        except importlib.metadata.PackageNotFoundError:
            found = False
        print(json.dumps([found, tc.backend_names(), sorted(SENSORS), tc.OBJECTS.names()]))
        """
    )
    found, backends, sensors, objects = result
    assert not found, f"{DISTRIBUTION} is installed: pip uninstall {DISTRIBUTION}"
    assert PROVIDED["backends"] not in backends and PROVIDED["sensors"] not in sensors
    assert PROVIDED["objects"] not in objects


def test_the_core_does_not_name_the_plugin() -> None:
    """What the plugin adds is found by its entry points alone: no library file names it."""
    words = (MODULE, *PROVIDED.values())
    for package in ("tactile_core", "tactile_registry", "backends", "benchmarks"):
        for path in (REPO / package).rglob("*.py"):
            text = path.read_text()
            assert not any(w in text for w in words), path


def test_the_distribution_declares_its_entries_as_entry_points(plugin_path: Path) -> None:
    dist = importlib.metadata.Distribution.at(
        next(plugin_path.glob(f"{DISTRIBUTION.replace('-', '_')}-*.dist-info"))
    )
    assert dist.name == DISTRIBUTION
    declared = {(ep.group, ep.name) for ep in dist.entry_points}
    assert declared == {(f"tactile_grasp.{kind}", name) for kind, name in PROVIDED.items()}


def test_entries_are_found_by_name_and_imported_only_when_looked_up(plugin_path: Path) -> None:
    result = run_python(
        f"""
        import importlib.metadata, json, sys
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
        out["from"] = str(importlib.metadata.distribution("{DISTRIBUTION}").locate_file(""))
        print(json.dumps(out))
        """,
        plugin_path,
    )
    assert result["after_import"] == [] and result["engines"] == []
    assert result["listed"] == [True, True, True] and result["after_names"] == []
    assert result["object"] == "soft_can"
    assert result["after_object"] == [MODULE, f"{MODULE}.objects"]
    assert result["sensor"] == "ContactAreaSensor"
    assert result["after_sensor"] == [MODULE, f"{MODULE}.objects", f"{MODULE}.sensor"]
    assert result["backend"] == "FinePyBulletBackend"
    assert f"{MODULE}.backend" in result["after_backend"]
    assert Path(result["from"]) == plugin_path  # the laid-out copy, nothing installed


def test_import_tactile_core_imports_no_engine_and_no_plugin(plugin_path: Path) -> None:
    result = run_python(
        f"""
        import json, sys
        import tactile_core, tactile_core.sensors, tactile_core.envs.grasp_env
        bad = [m for m in sys.modules
               if m.split(".")[0] in ("pybullet", "sapien", "backends", "{MODULE}")]
        print(json.dumps(bad))
        """,
        plugin_path,
    )
    assert result == []


def test_the_env_runs_on_the_plugin_backend_sensor_and_object(plugin_path: Path) -> None:
    result = run_python(
        """
        import json
        import gymnasium as gym
        import numpy as np
        import pybullet as p
        import tactile_core as tc
        from tactile_grasp_example_plugin.backend import SOLVER_ITERATIONS, FinePyBulletBackend

        env = gym.make(
            tc.ENV_ID,
            backend="pybullet_fine",
            object="soft_can",
            sensors=("contact_area", "gel_depth", "proprio"),
            image_size=64,
            seed=0,
        )
        out = {}
        try:
            space = env.observation_space["contact_area"]
            out["shape"] = list(space.shape)
            policy = tc.ScriptedGraspPolicy()
            obs, info = env.reset(seed=0)
            backend = env.unwrapped._backend
            out["backend"] = type(backend) is FinePyBulletBackend
            params = p.getPhysicsEngineParameters(physicsClientId=backend._client)
            out["iterations"] = [params["numSolverIterations"], SOLVER_ITERATIONS]
            out["object"] = info["object"]
            areas, out["in_space"], out["running"], out["pads_pressed"] = [], [], [], []
            areas.append(obs["contact_area"].tolist())
            for _ in range(18):  # the baseline touches the can at step 16
                obs, _, terminated, truncated, info = env.step(policy(obs))
                out["in_space"].append(bool(space.contains(obs["contact_area"])))
                out["running"].append(not (terminated or truncated or info["sim_error"]))
                areas.append(obs["contact_area"].tolist())
                # The area is the gel-depth image's share of pressed pixels, pad by pad.
                left, right = np.split(obs["tactile"][0], 2, axis=1)
                if obs["contact_area"].min() > 0:
                    out["pads_pressed"].append(bool(left.max() > 0 and right.max() > 0))
            out["areas"] = areas
        finally:
            env.close()
        print(json.dumps(out))
        """,
        plugin_path,
    )
    assert result["shape"] == [2]
    assert result["backend"] is True
    assert result["iterations"][0] == result["iterations"][1]
    assert result["object"] == "soft_can"
    assert all(result["in_space"]) and len(result["in_space"]) == 18
    assert all(result["running"])
    assert result["pads_pressed"] and all(result["pads_pressed"])
    areas = result["areas"]
    assert all(a == 0 for a in areas[0]) and all(a > 0.2 for a in areas[-1])


@pytest.mark.nightly  # the plugin's engine is PyBullet with more solver iterations: minutes
def test_the_plugin_backend_and_sensor_pass_the_conformance_kit(plugin_path: Path) -> None:
    """The kit that certifies the shipped engines and sensors, on the plugin's entries found
    by entry point (the renamed templates of tests/test_templates.py are the quick version)."""
    result = run_python(
        """
        import json
        from tactile_core.testing import check_backend, check_sensor
        print(json.dumps([list(check_backend("pybullet_fine")),
                          list(check_sensor("contact_area", backend="sapien"))]))
        """,
        plugin_path,
        timeout_s=3600,
    )
    assert all(result), result  # each returns the checks it ran, and raises on a failure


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
