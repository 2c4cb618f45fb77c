"""The templates copy and run: a verbatim copy made outside the repository, with only its name
changed, imports, registers and goes through the conformance kit.

Each copy runs in a fresh Python process whose working directory and import path hold only the
copies (plus this folder's kinematic test backend, which the sensor copy is checked on), so a
relative import or a name that only exists inside the repository fails the test, and the
registration does not leak into this test session.
"""

from __future__ import annotations

import ast
import importlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
SENSOR_TEMPLATE = ROOT / "tactile_core" / "sensors" / "template.py"
BACKEND_TEMPLATE = ROOT / "backends" / "template.py"
ROBOT_TEMPLATE = ROOT / "tactile_core" / "robot_template.py"


def renamed_copy(template: Path, constant: str, old: str, new: str, dest: Path) -> Path:
    """Copy ``template`` to ``dest`` changing one line, ``constant = "old"``, and nothing else."""
    text = template.read_text()
    line = f'{constant} = "{old}"'
    assert text.count(line) == 1, f"{template.name} must define {line} exactly once"
    dest.write_text(text.replace(line, f'{constant} = "{new}"'))
    changed = [
        (a, b)
        for a, b in zip(text.splitlines(), dest.read_text().splitlines(), strict=True)
        if a != b
    ]
    assert len(changed) == 1
    return dest


def run_outside(tmp_path: Path, script: str, timeout_s: float = 240.0) -> dict:
    """Run ``script`` in a fresh interpreter from ``tmp_path``; its last stdout line is JSON."""
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script)],
        cwd=tmp_path,
        env={"PATH": "/usr/bin:/bin", "PYTHONPATH": f"{tmp_path}:{TESTS}", "HOME": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_sensor_template_copy_passes_the_sensor_kit(tmp_path: Path) -> None:
    renamed_copy(SENSOR_TEMPLATE, "SENSOR_NAME", "pad_force", "my_force", tmp_path / "my_force.py")
    out = run_outside(
        tmp_path,
        """
        import json
        import my_force  # registers "my_force" on import, from outside the repository
        from kinematic_backend import register
        from tactile_core.sensors import sensor_names
        from tactile_core.testing import check_sensor, sensor_checks

        backend = register()
        checks = check_sensor("my_force", backend=backend)
        print(json.dumps({"checks": checks, "all": [n for n, _ in sensor_checks()],
                          "file": my_force.__file__, "registered": "my_force" in sensor_names()}))
        """,
    )
    assert out["registered"]
    assert Path(out["file"]).parent == tmp_path
    assert out["checks"] == out["all"] and len(out["all"]) == 3  # the whole sensor kit


BACKEND_KIT = """
    import json
    import my_engine
    import tactile_core as tc
    from tactile_core.testing import backend_checks, check_backend

    assert "my_engine" not in tc.backend_names()  # importing registers nothing
    tc.register_backend(my_engine.BACKEND_NAME)(my_engine.TemplateBackend)
"""


def test_backend_template_copy_passes_the_whole_kit_and_runs_an_episode(tmp_path: Path) -> None:
    """A renamed copy of the reference engine, registered from outside the repository, passes
    every check of the backend kit, and the scripted baseline lifts an object on it in the
    env."""
    renamed_copy(
        BACKEND_TEMPLATE, "BACKEND_NAME", "template", "my_engine", tmp_path / "my_engine.py"
    )
    out = run_outside(
        tmp_path,
        BACKEND_KIT
        + """
    checks = check_backend("my_engine")
    import gymnasium as gym
    env = gym.make(tc.ENV_ID, backend="my_engine", object="cylinder", image_size=32, seed=1)
    obs, info = env.reset(seed=1)
    policy = tc.ScriptedGraspPolicy.for_env(env)
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy(obs))
    env.close()
    outcome = {k: info[k] for k in ("success", "dropped", "broken", "sim_error")}
    print(json.dumps({"checks": checks, "all": [n for n, _ in backend_checks()],
                      "file": my_engine.__file__, "outcome": outcome,
                      "peak_n": info["peak_pad_force_n"]}))
    """,
    )
    assert Path(out["file"]).parent == tmp_path
    assert out["checks"] == out["all"] and len(out["all"]) == 16  # interface and physics
    assert out["outcome"] == {
        "success": True,
        "dropped": False,
        "broken": False,
        "sim_error": False,
    }
    assert out["peak_n"] > 1.0


def test_robot_template_copy_registers_and_passes_the_whole_kit(tmp_path: Path) -> None:
    """A renamed copy registers (its URDF checked as gym.make checks it), builds an env by
    name, and passes every check of the backend kit as the robot of the backend template's
    reference engine (copied and renamed the same way); the shipped engines' kits on the
    shipped robots are tests/test_backend_conformance.py."""
    renamed_copy(ROBOT_TEMPLATE, "ROBOT_NAME", "template_2f85", "my_2f85", tmp_path / "my_robot.py")
    renamed_copy(
        BACKEND_TEMPLATE, "BACKEND_NAME", "template", "my_engine", tmp_path / "my_engine.py"
    )
    out = run_outside(
        tmp_path,
        BACKEND_KIT
        + """
    import gymnasium as gym
    import my_robot

    assert "my_2f85" not in tc.ROBOTS.names()  # importing registers nothing
    tc.register_robot(my_robot.robot())
    env = gym.make("TactileGrasp-v0", backend="my_engine", robot="my_2f85", image_size=32)
    env.reset(seed=0)
    env.close()
    checks = check_backend("my_engine", robot="my_2f85")
    print(json.dumps({"robot": tc.get_robot("my_2f85").name, "checks": checks,
                      "all": [n for n, _ in backend_checks()], "file": my_robot.__file__}))
    """,
    )
    assert out["robot"] == "my_2f85"
    assert Path(out["file"]).parent == tmp_path
    assert out["checks"] == out["all"] and len(out["all"]) == 16


PUBLIC_MODULES_WITHOUT_ALL = (
    "tactile_core.base.validation",
    "tactile_core.base.geometry",
    "tactile_core.physics.backend",
    "tactile_core.scene.urdf",
)
"""Documented public modules whose every name without a leading underscore is public (the
pose helpers, the backend protocol, the one URDF reader)."""


def test_templates_import_only_public_absolute_names() -> None:
    """No relative import, and every name imported from the library is in its module's
    ``__all__`` (or from a documented public module)."""
    for template in (SENSOR_TEMPLATE, BACKEND_TEMPLATE, ROBOT_TEMPLATE):
        for node in ast.walk(ast.parse(template.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            assert node.level == 0, f"{template.name}: relative import at line {node.lineno}"
            module = node.module or ""
            if not module.startswith("tactile_core"):
                continue
            exported = getattr(importlib.import_module(module), "__all__", None)
            for alias in node.names:
                if module in PUBLIC_MODULES_WITHOUT_ALL:
                    assert not alias.name.startswith("_"), (template.name, alias.name)
                else:
                    assert exported is not None and alias.name in exported, (
                        f"{template.name} imports {alias.name} from {module}, which does not "
                        "export it"
                    )
