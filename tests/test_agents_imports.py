"""The agents package imports cleanly: every module alone, no import cycle, no simulator.

The training library (agents.training, agents.policies) and the command lines over it
(agents.train, agents.evaluate) once imported each other, which forced a lazy ``__getattr__``
in ``agents/__init__``; these tests keep the modules a DAG and each one importable first.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "agents"
SIMULATORS = ("pybullet", "sapien")
#: Every module of the package, found from the files (importing it would spoil the checks).
MODULES = sorted(
    "agents" if p.stem == "__init__" else f"agents.{p.stem}" for p in PACKAGE.glob("*.py")
)
#: Modules run as ``python -m``: their command lines must not find themselves pre-imported.
CLI_MODULES = ("agents.evaluate", "agents.train")

# Forks one child per module from an interpreter that has loaded only the third-party
# libraries `import agents` needs (torch, numpy, gymnasium: seconds on a 2-core machine),
# never an agents module: each child imports its module first, as `python -c "import
# agents.X"` would, in a fraction of the time of one interpreter per module.
_FORK_RUNNER = textwrap.dedent(
    """
    import importlib, json, os, runpy, sys, traceback, warnings
    import gymnasium, numpy, torch  # noqa: F401  (warm, shared by the children)

    modules, cli_modules, simulators = json.loads(sys.argv[1])
    assert not [m for m in sys.modules if m.split(".")[0] in ("agents", "tactile_core")]

    def child(name, as_main):
        try:
            if as_main:  # `python -W error::RuntimeWarning -m NAME --help`
                warnings.simplefilter("error", RuntimeWarning)
                sys.argv = [name, "--help"]
                try:
                    runpy.run_module(name, run_name="__main__", alter_sys=True)
                except SystemExit as exit:
                    if exit.code not in (0, None):
                        raise
            else:
                importlib.import_module(name)
            loaded = sorted({m.split(".")[0] for m in sys.modules} & set(simulators))
            return {"ok": True, "simulators": loaded}
        except BaseException:
            return {"ok": False, "error": traceback.format_exc()}

    jobs = [(m, False) for m in modules] + [(m, True) for m in cli_modules]
    for name, as_main in jobs:
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(read)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)  # --help text
            result = child(name, as_main)
            os.write(write, json.dumps(result).encode())
            os._exit(0)
        os.close(write)
        with os.fdopen(read) as fh:
            result = json.loads(fh.read() or '{"ok": false, "error": "child died"}')
        os.waitpid(pid, 0)
        print(json.dumps({"name": name, "as_main": as_main, **result}))
    """
)


@pytest.fixture(scope="module")
def fresh_imports() -> dict[tuple[str, bool], dict]:
    args = json.dumps([MODULES, list(CLI_MODULES), list(SIMULATORS)])
    proc = subprocess.run(
        [sys.executable, "-c", _FORK_RUNNER, args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    return {(r["name"], r["as_main"]): r for r in rows}


@pytest.mark.parametrize("module", MODULES)
def test_each_module_imports_first_and_alone(fresh_imports: dict, module: str) -> None:
    result = fresh_imports[(module, False)]
    assert result["ok"], result.get("error")
    assert result["simulators"] == [], f"importing {module} loaded {result['simulators']}"


@pytest.mark.parametrize("module", CLI_MODULES)
def test_command_lines_run_as_main_without_a_reimport_warning(
    fresh_imports: dict, module: str
) -> None:
    # runpy warns when `python -m agents.train` finds agents.train already imported by the
    # package: the symptom of agents/__init__ importing a command-line module.
    result = fresh_imports[(module, True)]
    assert result["ok"], result.get("error")


def test_import_agents_loads_no_simulator_in_a_fresh_interpreter() -> None:
    code = (
        "import sys, agents; "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'pybullet', 'sapien'}))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


# --- the import graph -------------------------------------------------------------------------


def _type_checking_only(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports_of(module: str, source: str, package_modules: set[str]) -> set[str]:
    """The package modules ``module`` imports anywhere in ``source``: at the top and inside
    functions (a lazy import is still a dependency, and the old train <-> evaluate cycle was
    a lazy one), but not under ``if TYPE_CHECKING:`` (never run)."""
    package = module if module == "agents" else module.rsplit(".", 1)[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _type_checking_only(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from . import x / from .x import y
                base = ".".join([package, *([base] if base else [])])
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                # `from agents import cli` imports the submodule; `from agents import X` of a
                # name imports the package (its __init__).
                found.add(submodule if submodule in package_modules else base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(source))
    return (found & package_modules) - {module}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle (``[a, b, ..., a]``) of ``graph``, or None if it is acyclic."""
    state: dict[str, str] = {}  # "open" while on the DFS stack, "done" after
    stack: list[str] = []

    def dfs(node: str) -> list[str] | None:
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (cycle := dfs(nxt)) is not None:
                return cycle
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state and (cycle := dfs(node)) is not None:
            return cycle
    return None


def import_graph(sources: dict[str, str]) -> dict[str, set[str]]:
    names = set(sources)
    return {name: imports_of(name, text, names) for name, text in sources.items()}


def _package_sources() -> dict[str, str]:
    return {
        ("agents" if p.stem == "__init__" else f"agents.{p.stem}"): p.read_text()
        for p in PACKAGE.glob("*.py")
    }


def test_agents_modules_have_no_import_cycle() -> None:
    graph = import_graph(_package_sources())
    assert set(graph) == set(MODULES)
    assert find_cycle(graph) is None, f"import cycle: {' -> '.join(find_cycle(graph) or [])}"
    # The split this guards: the library does not import its command lines.
    for library in ("agents", "agents.training", "agents.policies"):
        assert not graph[library] & set(CLI_MODULES), (library, graph[library])


def test_the_cycle_check_sees_a_lazy_cycle_and_a_package_level_one() -> None:
    # The checker itself, on the shapes of cycle it must catch.
    lazy = {
        "agents": "",
        "agents.train": "from agents.evaluate import evaluate_policy\n",
        "agents.evaluate": "def _run():\n    from agents.train import make_env\n",
    }
    assert find_cycle(import_graph(lazy)) == ["agents.evaluate", "agents.train", "agents.evaluate"]
    via_init = {
        "agents": "from agents.training import Trainer\n",
        "agents.cli": "",
        "agents.training": "from agents import cli\nfrom agents import evaluate_policy\n",
    }
    assert find_cycle(import_graph(via_init)) == ["agents", "agents.training", "agents"]
    relative = {"agents": "", "agents.a": "from .b import x\n", "agents.b": "from . import a\n"}
    assert find_cycle(import_graph(relative)) == ["agents.a", "agents.b", "agents.a"]
    fine = {
        "agents": "from agents.training import Trainer\n",
        "agents.cli": "",
        "agents.training": "from agents import cli\n",
        "agents.train": "import typing\nif typing.TYPE_CHECKING:\n    import agents.train\n",
    }
    assert find_cycle(import_graph(fine)) is None
