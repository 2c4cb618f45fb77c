"""Bad inputs, through the public API and the three command lines: each one is refused with a
clear error naming the field; none is accepted and none ends in a traceback.

One table, :data:`BAD_INPUTS`, one entry per bad input:

- API entries call the library and expect a ``ValueError`` whose message matches ``match``
  (the field's name, and where it helps what is allowed);
- CLI entries run ``python -m agents.train | agents.evaluate | benchmarks.grasp`` and expect
  exit code 2, exactly one non-empty line on stderr, ``prog: error: ...``, that contains every
  string of ``says`` (the flag or field, and what is allowed), and no ``Traceback``.

Each CLI entry runs in a process of its own. To keep the file fast on a small CPU (a fresh
interpreter spends ~3 s importing torch), most are forked from one warm interpreter that has
imported the heavy dependencies, the child running the module as ``__main__`` exactly as
``python -m`` does; entries with ``real=True`` (one per command line) start a fresh
``python -m`` instead. Every CLI entry must fail in validation, before any env or training.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from test_agent_checkpoint import flip_a_byte_inside

import tactile_core as tc
from agents import TrainConfig, evaluate_policy, get_preset, load_checkpoint, save_checkpoint
from agents.checkpoint import capture_rng_state
from benchmarks.grasp.presets import SweepPreset
from tactile_core.task import GraspTaskConfig
from tactile_core.task.reward import RewardSpec
from tactile_core.task.scenarios import Scenario

REPO = Path(__file__).resolve().parents[1]
#: Seconds a CLI case may run: it must fail in validation, long before this.
CLI_TIMEOUT_S = 120


class Ctx:
    """What the API cases use: temporary files and (built on first use) envs."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp

    @cached_property
    def ready_env(self) -> gym.Env:
        """A reset TactileGrasp env (64 px, PyBullet)."""
        env = gym.make("TactileGrasp-v0", image_size=64)
        env.reset(seed=0)
        return env

    @cached_property
    def corrupt_checkpoint(self) -> Path:
        path = self.tmp / "corrupt.pt"
        path.write_bytes(b"PK\x03\x04 half a zip file")
        return path


def _make(**kwargs: Any) -> gym.Env:
    env = gym.make("TactileGrasp-v0", **{"image_size": 64, **kwargs})
    env.close()  # reached only if the bad input was accepted
    return env


MATERIAL = tc.get_object("cylinder").material
OBJECT = tc.get_object("cylinder")
ROBOT = tc.get_robot("floating_2f85")
ARM = tc.get_robot("arm6_2f85").arm


class _NotABackend:
    pass


@dataclass(frozen=True)
class Bad:
    """One bad input: an API call (``call`` + ``match``) or a command line (``cli`` + ``says``)."""

    id: str
    call: Callable[[Ctx], object] | None = None
    match: str = ""
    cli: str = ""
    """``module args...``; {file}, {corrupt}, {ckpt}, {empty}, {badjson}, {tmp}, {flipped},
    {badcounters}, {badrng}, {nan} are paths (see the ``files`` fixture)."""
    says: tuple[str, ...] = ()
    real: bool = False
    """Run as a fresh ``python -m`` process instead of a fork of the warm interpreter."""


def api(id: str, call: Callable[[Ctx], object], match: str) -> Any:
    return pytest.param(Bad(id, call=call, match=match), id=f"api-{id}")


def cli(id: str, command: str, *says: str, real: bool = False, marks: Any = ()) -> Any:
    return pytest.param(Bad(id, cli=command, says=says, real=real), id=f"cli-{id}", marks=marks)


NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")


TRAIN = "agents.train --preset cpu-tiny --out {tmp}/run --no-progress"
EVAL = "agents.evaluate --checkpoint {ckpt} --episodes 1 --no-progress"
GRASP = "benchmarks.grasp --out {tmp}/sweep"
NAN = float("nan")

BAD_INPUTS = [
    # --- the public API ------------------------------------------------------------------------
    api(
        "object-mass-str",
        lambda c: dataclasses.replace(OBJECT, mass_kg="1"),
        "mass_kg must be a real number",
    ),
    api(
        "material-youngs-str",
        lambda c: dataclasses.replace(MATERIAL, youngs_modulus_pa="7e4"),
        "youngs_modulus_pa must be a real number",
    ),
    api(
        "material-friction-bool",
        lambda c: dataclasses.replace(MATERIAL, friction=True),
        "friction must be a real number, got bool",
    ),
    api("object-name-int", lambda c: dataclasses.replace(OBJECT, name=123), "name must be a non"),
    api("env-task-type", lambda c: gym.make("TactileGrasp-v0", task="x"), "task must be a Gr"),
    api("env-simulation-type", lambda c: gym.make("TactileGrasp-v0", simulation=3), "simulation"),
    api("env-sensor-type", lambda c: gym.make("TactileGrasp-v0", sensor="x"), "sensor= was repl"),
    api("config-device-typo", lambda c: TrainConfig(device="cudax"), "TrainConfig.device='cudax'"),
    api("backend-name-unhashable", lambda c: tc.make_backend(["a"]), "unknown backend"),
    api(
        "object-material-str",
        lambda c: dataclasses.replace(OBJECT, material="soft"),
        "material must be a MaterialSpec",
    ),
    api(
        "sensor-resolution-int",
        lambda c: tc.TactileSensorSpec(resolution_px=128),
        r"resolution_px must be \(rows, cols\)",
    ),
    api(
        "camera-up-parallel",
        lambda c: tc.CameraSpec(position_m=(0, 0, 1), target_m=(0, 0, 0), up=(0, 0, 1)),
        "up must be a non-zero vector not parallel",
    ),
    api(
        "gripper-joints-str",
        lambda c: dataclasses.replace(ROBOT.gripper, finger_joints="lr"),
        "finger_joints",
    ),
    api(
        "arm-home-str",
        lambda c: dataclasses.replace(ARM, home_joint_positions_rad=("up",) * 6),
        "home_joint_positions_rad",
    ),
    api("robot-gripper-str", lambda c: tc.RobotSpec("r", "2f85"), "gripper must be a GripperSpec"),
    api(
        "scene-object-str",
        lambda c: tc.SceneSpec(robot=ROBOT, object="cylinder"),
        "object must be a ObjectSpec",
    ),
    api(
        "scene-yaw-nan",
        lambda c: tc.SceneSpec(robot=ROBOT, object=OBJECT, object_yaw_rad=NAN),
        "object_yaw_rad must be a finite number",
    ),
    api(
        "simulation-dt-ratio",
        lambda c: tc.SimulationSpec(control_dt_s=0.05, physics_dt_s={"pybullet": 0.003}),
        "multiple of physics_dt_s",
    ),
    api("task-reward-str", lambda c: GraspTaskConfig(reward="1"), "reward must be a RewardSpec"),
    api(
        "reward-str",
        lambda c: RewardSpec(success_reward="1"),
        "success_reward must be a real number",
    ),
    api(
        "scenario-no-objects",
        lambda c: Scenario("empty", (), "straight"),
        "objects must name at least one",
    ),
    api(
        "registry-entry-str",
        lambda c: tc.OBJECTS.add("s", "not a spec"),
        "object 's' must be a ObjectSpec",
    ),
    api(
        "register-backend-int",
        lambda c: tc.register_backend("x")(42),
        r"register_backend\('x'\) decorates a class",
    ),
    api(
        "register-backend-incomplete",
        lambda c: tc.register_backend("x")(_NotABackend),
        "lacks PhysicsBackend methods",
    ),
    api("make-image-size-float", lambda c: _make(image_size=64.0), "image_size must be an integer"),
    api("make-image-size-none", lambda c: _make(image_size=None), "image_size must be an integer"),
    api("make-backend", lambda c: _make(backend="nope"), "unknown backend 'nope'; valid names"),
    api("make-object", lambda c: _make(object="nope"), "unknown object 'nope'; valid names"),
    api("make-robot", lambda c: _make(robot="nope"), "unknown robot 'nope'; valid names"),
    api("make-scenario", lambda c: _make(scenario="nope"), "unknown scenario 'nope'; valid names"),
    api("make-sensor", lambda c: _make(sensors=("nope",)), "unknown sensor 'nope'; valid names"),
    api("make-seed-negative", lambda c: _make(seed=-1), "seed must be None or an int >= 0"),
    api("make-seed-str", lambda c: _make(seed="abc"), "seed must be None or an int >= 0"),
    api(
        "reset-option-unknown",
        lambda c: c.ready_env.reset(options={"colour": "red"}),
        "unknown reset option.*valid options: object",
    ),
    api(
        "step-action-nan",
        lambda c: c.ready_env.step(np.array([NAN], np.float32)),
        "action must be finite",
    ),
    api(
        "step-action-shape",
        lambda c: c.ready_env.step(np.zeros(2, np.float32)),
        r"action must have shape \(1,\)",
    ),
    api(
        "step-action-shape-1x1",
        lambda c: c.ready_env.step(np.zeros((1, 1), np.float32)),
        r"action must have shape \(1,\), got \(1, 1\)",
    ),
    api(
        "step-action-scalar",
        lambda c: c.ready_env.step(np.float32(0.5)),
        r"action must have shape \(1,\), got \(\)",
    ),
    api(
        "step-action-complex",
        lambda c: c.ready_env.step(np.array([0.5 + 1j])),
        "action must be real numbers .* got dtype complex128",
    ),
    api(
        "step-action-str",
        lambda c: c.ready_env.step(np.array(["0.5"])),
        "action must be real numbers .* got dtype <U3",
    ),
    api(
        "gripper-command-nan-pose",
        lambda c: tc.GripperCommand(np.full((4, 4), NAN), 0.0),
        "tcp_target must be a finite 4x4",
    ),
    api(
        "gripper-command-nan-speed",
        lambda c: tc.GripperCommand(np.eye(4), NAN),
        "finger_speed_mps must be a finite number",
    ),
    api(
        "train-config-batch-size",
        lambda c: TrainConfig(batch_size=0),
        r"TrainConfig.batch_size=0 is out of range; allowed \[1, inf\)",
    ),
    api("train-config-lr-str", lambda c: TrainConfig(lr="1e-4"), "TrainConfig.lr='1e-4' must be"),
    api(
        "train-config-unknown-field",
        lambda c: TrainConfig.from_dict({"batch": 8}),
        r"unknown TrainConfig fields: \['batch'\]",
    ),
    api("get-preset", lambda c: get_preset("huge"), "unknown preset 'huge'"),
    api(
        "checkpoint-corrupt",
        lambda c: load_checkpoint(c.corrupt_checkpoint),
        "is not a readable DrQ-SAC checkpoint",
    ),
    api("evaluate-episodes", lambda c: evaluate_policy(None, None, 0), "episodes must be >= 1"),
    api(
        "sweep-workers",
        lambda c: SweepPreset(name="x", train_preset="cpu-tiny", workers=0),
        "workers must be an integer",
    ),
    # --- the command lines ---------------------------------------------------------------------
    cli("train-backend", TRAIN + " --backend nope", "backend 'nope'", "pybullet", real=True),
    cli("train-encoder-kwargs-key", TRAIN + """ --encoder-kwargs '{"nope": 1}'""",
        "--encoder-kwargs", "'nope'", "valid names: attention_grid"),
    cli("train-encoder-kwargs-agent-key", TRAIN + """ --encoder-kwargs '{"image_size": 64}'""",
        "--encoder-kwargs", "'image_size' is set by the agent", "--image-size"),
    cli("train-encoder-kwargs-json", TRAIN + " --encoder-kwargs {nope", "--encoder-kwargs",
        "not valid JSON"),
    cli("train-env-kwargs-list", TRAIN + " --env-kwargs [1]", "--env-kwargs",
        "must be a JSON object"),
    cli("train-env-kwargs-key", TRAIN + """ --env-kwargs '{"colour": 1}'""", "--env-kwargs",
        "'colour'", "valid names:"),
    cli("train-device-cuda", TRAIN + " --device cuda", "--device 'cuda'", "CUDA is not available",
        "use cpu or auto", marks=NO_CUDA),
    cli("train-device-index", TRAIN + " --device cuda:99", "--device 'cuda:99'"),
    cli("train-device-name", TRAIN + " --device tpu", "TrainConfig.device='tpu'", "cpu"),
    cli("train-out-unwritable", "agents.train --preset cpu-tiny --out {file}/run", "--out",
        "not a writable folder"),
    cli("train-sensors", TRAIN + " --sensors nope,proprio", "sensor 'nope'", "gel_depth"),
    cli("train-scenario", TRAIN + " --scenario nope", "scenario 'nope'", "random_move"),
    cli("train-preset", "agents.train --preset huge", "--preset", "cpu-tiny"),
    cli("train-resume-missing", "agents.train --resume {tmp}/missing.pt",
        "missing.pt does not exist"),
    cli("train-resume-corrupt", "agents.train --resume {corrupt}",
        "not a readable DrQ-SAC checkpoint"),
    cli("train-resume-flipped-byte", "agents.train --resume {flipped}", "flipped.pt is damaged",
        "does not match its stored checksum"),
    cli("train-resume-counters", "agents.train --resume {badcounters}", "badcounters.pt",
        "counters lack 'step'"),
    cli("train-resume-rng", "agents.train --resume {badrng}", "badrng.pt",
        "rng['torch'] is not a valid RNG state"),
    cli("train-resume-directory", "agents.train --resume {empty}", "--resume",
        "is a directory, not a checkpoint file"),
    cli("train-resume-nan", "agents.train --resume {nan}", "nan.pt holds non-finite weights"),
    cli("train-total-steps", TRAIN + " --total-steps -5", "TrainConfig.total_steps=-5",
        "allowed [1, inf)"),
    cli("train-seed-str", TRAIN + " --seed abc", "--seed", "invalid int value: 'abc'"),
    cli("train-image-size-float", TRAIN + " --image-size 64.0", "--image-size", "int"),
    cli("train-env-module", TRAIN + " --env-module no_such_module", "--env-module",
        "No module named 'no_such_module'"),
    cli("train-env-id", TRAIN + " --env-id Nope-v0", "--env-id 'Nope-v0'", "not a registered"),
    cli("eval-backend", EVAL + " --backend nope", "backend 'nope'", "pybullet", real=True),
    cli("eval-scenario", EVAL + " --scenario nope", "scenario 'nope'", "random_move"),
    cli("eval-checkpoint-missing", "agents.evaluate --checkpoint {tmp}/missing.pt",
        "missing.pt does not exist"),
    cli("eval-checkpoint-corrupt", "agents.evaluate --checkpoint {corrupt}",
        "not a readable DrQ-SAC checkpoint"),
    cli("eval-checkpoint-flipped-byte", "agents.evaluate --checkpoint {flipped}",
        "flipped.pt is damaged", "does not match its stored checksum"),
    cli("eval-checkpoint-directory", "agents.evaluate --checkpoint {empty}", "--checkpoint",
        "is a directory, not a checkpoint file"),
    cli("eval-checkpoint-nan", "agents.evaluate --checkpoint {nan}",
        "nan.pt holds non-finite weights", "'weight'"),
    cli("eval-episodes", EVAL + " --episodes 0", "--episodes", ">= 1"),
    cli("eval-seed", EVAL + " --seed -1", "--seed", ">= 0"),
    cli("eval-env-kwargs-json", EVAL + " --env-kwargs {nope", "--env-kwargs", "not valid JSON"),
    cli("eval-device", EVAL + " --device cuda:99", "--device 'cuda:99'"),
    cli("eval-out-unwritable", EVAL + " --out {file}/eval", "--out", "not a writable folder"),
    cli("grasp-workers", GRASP + " --workers 0", "--workers", ">= 1", real=True),
    cli("grasp-report-missing", "benchmarks.grasp --report-only --out {empty}", "--report-only",
        "results.json does not exist"),
    cli("grasp-report-corrupt", "benchmarks.grasp --report-only --out {badjson}",
        "results.json is not valid JSON"),
    cli("grasp-backend", GRASP + " --backend nope", "--backend", "'nope'", "pybullet"),
    cli("grasp-eval-backends", GRASP + " --eval-backends pybullet nope", "--eval-backends",
        "'nope'", "sapien"),
    cli("grasp-preset", "benchmarks.grasp --preset huge", "--preset", "smoke"),
    cli("grasp-out-unwritable", "benchmarks.grasp --out {file}/sweep", "--out",
        "not a writable folder"),
]  # fmt: skip

_CASES = [p.values[0] for p in BAD_INPUTS]
assert len({c.id for c in _CASES}) == len(_CASES), "duplicate ids"


# --- running the command lines ----------------------------------------------------------------

#: Forks one child per case from an interpreter that has imported what every CLI imports; the
#: child runs the module as __main__ (as `python -m` does) with its stdout/stderr in files.
_FORK_RUNNER = r"""
import json, os, runpy, signal, sys, tempfile, traceback
import gymnasium, numpy, torch, tqdm, tactile_core, agents  # what the CLIs import, warm
cases, results = json.load(sys.stdin), {}
for case in cases:
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        sys.stdout.flush(); sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            os.dup2(out.fileno(), 1); os.dup2(err.fileno(), 2)
            signal.alarm(case["timeout"])
            sys.argv = [case["module"], *case["args"]]
            code = 0
            try:
                runpy.run_module(case["module"], run_name="__main__", alter_sys=True)
            except SystemExit as exc:
                if exc.code is None or isinstance(exc.code, int):
                    code = exc.code or 0
                else:
                    print(exc.code, file=sys.stderr); code = 1
            except BaseException:
                traceback.print_exc(); code = 1
            sys.stdout.flush(); sys.stderr.flush()
            os._exit(code)
        _, status = os.waitpid(pid, 0)
        out.seek(0); err.seek(0)
        results[case["id"]] = {"rc": os.waitstatus_to_exitcode(status),
                               "stdout": out.read().decode(errors="replace"),
                               "stderr": err.read().decode(errors="replace")}
json.dump(results, sys.stdout)
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    tmp = tmp_path_factory.mktemp("bad_inputs")
    (tmp / "a_file").write_text("not a folder")
    (tmp / "corrupt.pt").write_bytes(b"not a checkpoint")
    (tmp / "empty").mkdir()
    (tmp / "badjson").mkdir()
    (tmp / "badjson" / "results.json").write_text('{"runs": [')
    # A well-formed checkpoint of a TactileGrasp config: evaluate's checks run after reading it.
    config = get_preset("cpu-tiny", out=str(tmp / "run"))
    payload = {"encoder": config.encoder, "config": config.to_dict()}
    save_checkpoint(tmp / "stub.pt", {**payload, "agent": {}, "counters": {}, "rng": {}})
    # Complete checkpoints (weights, counters, RNG states), each damaged in one way.
    full = {
        **payload,
        "agent": {"actor": {"weight": torch.randn(1000)}},
        "counters": {"step": 0, "episode": 0, "last_checkpoint_step": 0},
        "rng": {**capture_rng_state(), "explore": np.random.default_rng(0).bit_generator.state},
    }
    flip_a_byte_inside(save_checkpoint(tmp / "flipped.pt", full))
    save_checkpoint(tmp / "badcounters.pt", {**full, "counters": {"episode": 0}})
    bad_rng = {**full["rng"], "torch": torch.zeros(10, dtype=torch.uint8)}
    save_checkpoint(tmp / "badrng.pt", {**full, "rng": bad_rng})
    nan_weight = torch.zeros(3)
    nan_weight[1] = float("nan")
    save_checkpoint(tmp / "nan.pt", {**full, "agent": {"actor": {"weight": nan_weight}}})
    return {
        **{name: str(tmp / f"{name}.pt") for name in ("flipped", "badcounters", "badrng", "nan")},
        "tmp": str(tmp),
        "file": str(tmp / "a_file"),
        "corrupt": str(tmp / "corrupt.pt"),
        "ckpt": str(tmp / "stub.pt"),
        "empty": str(tmp / "empty"),
        "badjson": str(tmp / "badjson"),
    }


def _split(case: Bad, files: dict[str, str]) -> tuple[str, list[str]]:
    """The module and its arguments, with the {name} placeholders replaced by paths."""
    module, *args = shlex.split(case.cli)
    for name, path in files.items():
        args = [arg.replace("{" + name + "}", path) for arg in args]
    return module, args


def _run_real(case: Bad, files: dict[str, str]) -> dict[str, Any]:
    module, args = _split(case, files)
    proc = subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
    )
    return {"rc": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr}


@pytest.fixture(scope="module")
def forked_results(files: dict[str, str]) -> dict[str, dict[str, Any]]:
    """Results of every CLI case that is not ``real``, run in one batch."""
    batch = []
    for case in _CASES:
        if case.cli and not case.real:
            module, args = _split(case, files)
            batch.append({"id": case.id, "module": module, "args": args, "timeout": 60})
    if not hasattr(os, "fork"):  # every case gets its own interpreter
        return {c.id: _run_real(c, files) for c in _CASES if c.cli and not c.real}
    proc = subprocess.run(
        [sys.executable, "-c", _FORK_RUNNER],
        input=json.dumps(batch),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S + 10 * len(batch),
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def ctx(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Ctx]:
    c = Ctx(tmp_path_factory.mktemp("bad_api"))
    yield c
    if "ready_env" in c.__dict__:
        c.ready_env.close()


@pytest.mark.parametrize("case", BAD_INPUTS)
def test_bad_input_is_refused_naming_the_field(case: Bad, request: pytest.FixtureRequest) -> None:
    if case.call is not None:
        context = request.getfixturevalue("ctx")
        with pytest.raises(ValueError, match=case.match):
            case.call(context)
        return
    files = request.getfixturevalue("files")
    if case.real:
        result = _run_real(case, files)
    else:
        result = request.getfixturevalue("forked_results")[case.id]
    stderr = result["stderr"]
    lines = [line for line in stderr.splitlines() if line.strip()]
    prog = "python -m " + case.cli.split()[0]
    assert "Traceback" not in stderr, stderr
    assert result["rc"] == 2, f"exit code {result['rc']} (0 = accepted)\n{stderr}"
    assert len(lines) == 1, f"{len(lines)} lines on stderr:\n{stderr}"
    assert lines[0].startswith(f"{prog}: error: "), lines[0]
    for text in case.says:
        assert text in lines[0], f"{text!r} not in {lines[0]!r}"


def test_the_table_covers_enough_bad_inputs() -> None:
    api_cases = [c for c in _CASES if c.call is not None]
    cli_cases = [c for c in _CASES if c.cli]
    assert len(api_cases) >= 15 and len(cli_cases) >= 12 and len(_CASES) >= 30
    assert {c.cli.split()[0] for c in cli_cases if c.real} == {
        "agents.train",
        "agents.evaluate",
        "benchmarks.grasp",
    }
    assert all(c.says for c in cli_cases) and all(c.match for c in api_cases)


#: Runs one command line as ``python -m`` does and prints, last, which heavy modules it loaded.
_LOADED_RUNNER = r"""
import json, runpy, sys
module, args = sys.argv[1], sys.argv[2:]
sys.argv = [module, *args]
try:
    runpy.run_module(module, run_name="__main__", alter_sys=True)
    code = 0
except SystemExit as exc:
    code = exc.code
heavy = ("torch", "pybullet", "sapien", "encoders")
print(json.dumps({"code": code, "loaded": sorted(m for m in heavy if m in sys.modules)}))
"""

LIGHT_COMMANDS = [
    ("agents.train --help", 0),
    ("agents.evaluate --help", 0),
    ("agents.train --preset huge", 2),
    ("agents.train --resume {empty}", 2),
    ("agents.train --resume {tmp}/missing.pt", 2),
    ("agents.evaluate --checkpoint {tmp}/missing.pt", 2),
    ("agents.evaluate --checkpoint {ckpt} --episodes 0", 2),
    ("agents.train --preset cpu-tiny --backend nope --out {tmp}/light", 2),
]


@pytest.mark.parametrize("command,code", LIGHT_COMMANDS, ids=[c for c, _ in LIGHT_COMMANDS])
def test_help_and_argument_errors_import_neither_torch_nor_an_engine(
    command: str, code: int, files: dict[str, str]
) -> None:
    module, args = _split(Bad("light", cli=command), files)
    proc = subprocess.run(
        [sys.executable, "-c", _LOADED_RUNNER, module, *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
    )
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["code"] == code, proc.stderr
    assert result["loaded"] == [], f"{command} imported {result['loaded']}"


def test_console_scripts_point_at_the_command_lines() -> None:
    import importlib

    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(scripts) == {"tactile-train", "tactile-evaluate", "tactile-grasp-benchmark"}
    for name, target in scripts.items():
        module, _, function = target.partition(":")
        assert callable(getattr(importlib.import_module(module), function)), name


def test_the_static_encoder_names_are_the_registry_built_ins() -> None:
    # The names a command line accepts before the encoders (and torch) are imported.
    from agents.config import BUILTIN_ENCODERS
    from encoders.registry import ENCODERS

    # Built-ins are the classes the encoders package defines (not plug-ins, not test classes).
    shipped = {
        name
        for name in set(ENCODERS.names()) - set(ENCODERS.entry_point_names())
        if ENCODERS.get(name).__module__.startswith("encoders.")
    }
    assert set(BUILTIN_ENCODERS) == shipped
