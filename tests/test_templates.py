"""The templates copy and run: a verbatim copy made outside the repository, with only its name
changed, imports, registers and goes through the conformance kit.

Each copy runs in a fresh Python process whose working directory and import path hold only the
copy (plus this folder's kinematic test backend, for speed), so a relative import or a name
that only exists inside the repository fails the test, and the registration does not leak
into this test session.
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
        from tactile_core.testing import check_sensor

        backend = register()
        checks = check_sensor("my_force", backend=backend)
        print(json.dumps({"checks": checks, "file": my_force.__file__,
                          "registered": "my_force" in sensor_names()}))
        """,
    )
    assert out["registered"]
    assert Path(out["file"]).parent == tmp_path
    assert out["checks"] == [
        "observations_in_space",
        "deterministic_under_seed",
        "reads_something_in_a_grasp",
    ]


def test_backend_template_copy_registers_and_runs_the_kit_up_to_its_engine_calls(
    tmp_path: Path,
) -> None:
    """The backend template is a skeleton: every engine call raises until it is written. A
    renamed copy imports and registers from outside the repository, passes the kit's interface
    check of the class itself, and the first check that needs a world fails on the template's
    own "fill in the engine" error (not on an import, a name or a registration)."""
    renamed_copy(
        BACKEND_TEMPLATE, "BACKEND_NAME", "template", "my_engine", tmp_path / "my_engine.py"
    )
    out = run_outside(
        tmp_path,
        """
        import json
        import my_engine
        import tactile_core as tc
        from tactile_core.testing import ConformanceError, check_backend, run_backend_check

        tc.register_backend(my_engine.BACKEND_NAME)(my_engine.TemplateBackend)
        run_backend_check("my_engine", "protocol_methods")
        try:
            check_backend("my_engine")
        except ConformanceError as err:
            failure = {"check": err.check, "detail": err.detail}
        print(json.dumps({"names": tc.backend_names(), "failure": failure}))
        """,
    )
    assert "my_engine" in out["names"]
    assert out["failure"]["check"] == "initial_state"
    assert "NotImplementedError: build the engine's world here" in out["failure"]["detail"]


def test_robot_template_copy_registers_and_passes_the_interface_checks(tmp_path: Path) -> None:
    """A renamed copy registers (its URDF checked as gym.make checks it), builds an env by
    name, and passes the kit's interface checks as the robot of the kinematic test backend
    (the physics checks need a real engine: they run on PyBullet and SAPIEN in
    tests/test_backend_conformance.py for the shipped robots)."""
    renamed_copy(ROBOT_TEMPLATE, "ROBOT_NAME", "template_2f85", "my_2f85", tmp_path / "my_robot.py")
    out = run_outside(
        tmp_path,
        """
        import json
        import gymnasium as gym
        import my_robot
        import tactile_core as tc
        from kinematic_backend import register
        from tactile_core.testing import backend_checks, check_backend

        assert "my_2f85" not in tc.ROBOTS.names()  # importing registers nothing
        tc.register_robot(my_robot.robot())
        backend = register()
        env = gym.make("TactileGrasp-v0", backend=backend, robot="my_2f85")
        env.reset(seed=0)
        env.close()
        checks = check_backend(
            backend, robot="my_2f85", checks=[n for n, _ in backend_checks("interface")]
        )
        print(json.dumps({"robot": tc.get_robot("my_2f85").name, "checks": checks}))
        """,
    )
    assert out["robot"] == "my_2f85"
    assert len(out["checks"]) == 6


PUBLIC_MODULES_WITHOUT_ALL = ("tactile_core.base.validation", "tactile_core.physics.backend")
"""Documented public modules whose every name without a leading underscore is public."""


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
