"""Cross-engine report: policies on every backend and scenario, side by side.

For each (backend, scenario, policy): success / dropped / broken rates, mean return, mean peak
pad force and env steps per second over seeded episodes. ``--policies`` takes any form
:func:`agents.policies.load_policy` reads: the built-in ``scripted`` baseline, ``random``
(seeded with ``--seed``), ``close`` (always +1), ``open`` (always -1), or ``checkpoint:PATH`` for
a policy saved by ``python -m agents.train``.

    python -m benchmarks.policy_report --backends pybullet sapien --episodes 20
    python -m benchmarks.policy_report --backends pybullet sapien --robot panda --scenarios basic
    python -m benchmarks.policy_report --simulation '{"stiffness": "reference"}'

``--robot`` picks a registered robot; the task's grasp phase, the gel sensors' pad size and the
scripted baseline then follow its gripper (:meth:`GraspTaskConfig.for_gripper`, the pad box of
its URDF, :meth:`ScriptedGraspPolicy.for_robot`): for the default 2F-85 that is the library's
default task, sensor and baseline. ``--simulation`` takes a JSON object of
:class:`~tactile_core.specs.SimulationSpec` fields (quality settings such as ``stiffness`` or
``object_contact_resolution_m``), passed to every env.
"""

from __future__ import annotations

import argparse
from typing import Any

from tqdm import tqdm

import tactile_core as tc
from agents.config import parse_json_dict
from agents.policies import POLICY_FORMS, PolicySpec, load_policy
from tactile_core.base.validation import spec_from_mapping
from tactile_core.envs.evaluation import evaluate, summarise
from tactile_core.envs.grasp_env import TactileGraspEnv

from .common import markdown_table, write_outputs


def _policy_name(text: str) -> str:
    try:
        PolicySpec.parse(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from err
    return text


def _simulation(text: str) -> dict[str, Any]:
    """A --simulation JSON object, checked against SimulationSpec before any env is built."""
    value = parse_json_dict(text)
    try:
        spec_from_mapping("simulation", tc.SimulationSpec, value)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from err
    return value


def run(args: argparse.Namespace) -> list[dict[str, Any]]:
    rows = []
    # With --objects, each object is its own row (straight lift, that object every episode).
    settings = (
        [(s, None) for s in args.scenarios]
        if not args.objects
        else [("basic", o) for o in args.objects]
    )
    combos = [(b, s, o, p) for b in args.backends for s, o in settings for p in args.policies]
    bar = tqdm(total=len(combos) * args.episodes, desc="episodes", unit="ep")
    robot = tc.get_robot(args.robot)
    for backend, scenario, obj, policy_name in combos:
        env = TactileGraspEnv(
            backend=backend,
            scenario=scenario,
            object=obj,
            robot=robot.name,
            image_size=args.image_size,
            renderer=args.renderer,
            simulation=args.simulation,
        )
        policy = load_policy(policy_name, env, seed=args.seed)
        records = evaluate(
            env, policy, args.episodes, seed=args.seed, progress=lambda _r: bar.update()
        )
        env.close()
        rows.append(
            {
                "backend": backend,
                "robot": robot.name,
                "scenario": scenario if obj is None else f"object {obj}",
                "policy": policy_name,
                "simulation": args.simulation,
                **summarise(records),
                "records": [r.to_dict() for r in records],
            }
        )
    bar.close()
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=tc.backend_names())
    parser.add_argument("--scenarios", nargs="+", default=tc.SCENARIOS.names())
    parser.add_argument("--robot", default="floating_2f85", choices=tc.ROBOTS.names())
    parser.add_argument(
        "--objects", nargs="+", default=None, help="one row per object (instead of scenarios)"
    )
    parser.add_argument(
        "--policies",
        nargs="+",
        type=_policy_name,  # checked here, before any env is built
        default=["scripted"],
        help=f"any of {', '.join(POLICY_FORMS)}",
    )
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--renderer", default="auto")
    parser.add_argument("--out", default="benchmarks/out")
    parser.add_argument("--name", default="policy_report")
    parser.add_argument(
        "--simulation",
        type=_simulation,
        default=None,
        help="JSON object of SimulationSpec fields for every env, e.g. "
        '\'{"stiffness": "reference", "object_contact_resolution_m": 0.008}\'',
    )
    args = parser.parse_args(argv)
    rows = run(args)
    headers = [
        "backend",
        "robot",
        "scenario",
        "policy",
        "success",
        "dropped",
        "broken",
        "sim error",
        "mean return",
        "peak pad force N",
        "env steps/s",
    ]
    table = markdown_table(
        headers,
        [
            [
                r["backend"],
                r["robot"],
                r["scenario"],
                r["policy"],
                r["success_rate"],
                r["dropped_rate"],
                r["broken_rate"],
                r["sim_error_rate"],
                r["mean_return"],
                r["mean_peak_pad_force_n"],
                r["env_steps_per_s"],
            ]
            for r in rows
        ],
    )
    print(table)
    write_outputs(args.out, args.name, rows, table)


if __name__ == "__main__":
    main()
