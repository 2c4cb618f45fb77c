"""Env step cost: the backend's physics, the core, and each sensor, measured in one run.

Every env step is timed (process CPU time, so that other processes on a loaded machine do not
inflate the figures) in total, inside the backend (``step`` + ``state``, through a timing
proxy), and inside each sensor's ``observe`` (through a timing wrapper), so every figure is a
share of the same env steps. Two sensor sets run alternately, episode by episode, on the same
seeds: the paper's default set and ``--sensors`` (default: every registered sensor), so their
cost ratio is measured under the same machine load.

``--compare surfaces`` instead runs ``--sensors`` twice, alternately on the same seeds: once
rendering the objects' sensing surfaces (``ObjectSpec.sensing_resolution_m`` as registered)
and once rendering the tetrahedral meshes' own boundaries (``sensing_resolution_m=None``), and
reports the fine / coarse ratio of the env step and of the observation (all sensors).
``--compare gel-models`` does the same with the sensors' ``gel_model`` (the default indentation
against the paper's proximity image).

    python -m benchmarks.bench_env --backends sapien --episodes 2 --image-size 128
    python -m benchmarks.bench_env --backends pybullet sapien --sensors default
    python -m benchmarks.bench_env --backends sapien --sensors default --compare surfaces
    python -m benchmarks.bench_env --backends pybullet --sensors default --compare gel-models
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import tactile_core as tc
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.envs.observation import DEFAULT_SENSORS
from tactile_core.sensors import gel_model_entries
from tactile_core.sensors.base import sensor_names_with_distinct_keys

from .common import markdown_table, write_outputs


class TimedBackend:
    """Forwards to a backend, adding up the seconds spent in ``step`` and ``state``."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.seconds = 0.0
        self.steps = 0

    def step(self, command: tc.GripperCommand) -> None:
        t = time.process_time()
        self.inner.step(command)
        self.seconds += time.process_time() - t
        self.steps += 1

    def state(self) -> tc.BackendState:
        t = time.process_time()
        s = self.inner.state()
        self.seconds += time.process_time() - t
        return s

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class TimedSensor:
    """Wraps one sensor's ``observe``, adding up its seconds."""

    def __init__(self, sensor: Any) -> None:
        self.sensor = sensor
        self.seconds = 0.0
        self.inner_observe = sensor.observe
        sensor.observe = self.observe

    def observe(self, state: tc.BackendState) -> Any:
        t = time.process_time()
        out = self.inner_observe(state)
        self.seconds += time.process_time() - t
        return out


class Run:
    """One env with one sensor set, its timers, and the totals over its episodes."""

    def __init__(
        self,
        backend: str,
        sensors: Sequence[str],
        image_size: int,
        renderer: str,
        tet_surface: bool = False,
        gel_model: str = "indentation",
    ) -> None:
        self.env = TactileGraspEnv(
            backend=backend,
            image_size=image_size,
            renderer=renderer,
            seed=0,
            # gel_model set on every gel-pad sensor of the set (and so on the reward's pads).
            sensors=gel_model_entries(list(sensors), gel_model),
        )
        if tet_surface:
            # The scenario's objects, drawn as before, rendered from their tetrahedral meshes
            # (the physics is the same: the mesh does not depend on the setting).
            env = self.env
            env._scenario_specs = tuple(
                replace(s, sensing_resolution_m=None) for s in env._scenario_specs
            )
            if env.fixed_object is not None:
                env.fixed_object = replace(env.fixed_object, sensing_resolution_m=None)
        self.env.reset(seed=0)
        self.timed = TimedBackend(self.env._backend)
        self.env._backend = self.timed  # type: ignore[assignment]
        self.sensor_timers = {s.key: TimedSensor(s) for s in self.env.sensors.sensors}
        self.env_seconds = 0.0
        self.env_steps = 0
        self.backend_seconds = 0.0
        self.backend_steps = 0

    def episode(self, seed: int, max_steps: int | None) -> None:
        policy = tc.ScriptedGraspPolicy.for_env(self.env)
        before = {k: t.seconds for k, t in self.sensor_timers.items()}
        obs, _ = self.env.reset(seed=seed)
        self.timed.seconds, self.timed.steps = 0.0, 0  # agent steps only, not reset's descent
        for key, timer in self.sensor_timers.items():
            timer.seconds = before[key]  # the observation at reset is not an env step
        done, steps = False, 0
        while not done and (max_steps is None or steps < max_steps):
            action = policy(obs)
            t = time.process_time()
            obs, _, terminated, truncated, _ = self.env.step(action)
            self.env_seconds += time.process_time() - t
            self.env_steps += 1
            steps += 1
            done = terminated or truncated
        self.backend_seconds += self.timed.seconds
        self.backend_steps += self.timed.steps

    def clear(self) -> None:
        """Forget every figure so far (after the warm-up episodes)."""
        self.env_seconds, self.env_steps = 0.0, 0
        self.backend_seconds, self.backend_steps = 0.0, 0
        for timer in self.sensor_timers.values():
            timer.seconds = 0.0

    def summary(self) -> dict[str, Any]:
        per_step = self.env_seconds / max(1, self.env_steps)
        per_backend = self.backend_seconds / max(1, self.backend_steps)
        control_dt = self.env.simulation.control_dt_s
        sensors = {
            key: 1e3 * timer.seconds / max(1, self.env_steps)
            for key, timer in self.sensor_timers.items()
        }
        return {
            "env_steps": self.env_steps,
            "env_steps_per_s": 1.0 / per_step,
            "env_ms_per_step": 1e3 * per_step,
            "backend_ms_per_env_step": 1e3 * per_backend,
            "physics_real_time_factor": control_dt / per_backend,
            "core_ms_per_env_step": 1e3 * max(0.0, per_step - per_backend),
            "core_fraction_of_env_step": max(0.0, per_step - per_backend) / per_step,
            "sensor_ms_per_env_step": sensors,
            "observation_ms_per_env_step": sum(sensors.values()),
        }


#: Seeds of the untimed warm-up episodes, apart from the timed ones (0, 1, ...).
WARMUP_SEED = 1_000_000


def alternate(
    runs: dict[str, Run], episodes: int, max_steps: int | None, warmup_episodes: int = 1
) -> dict[str, Any]:
    """Run the envs of ``runs`` alternately, episode by episode on the same seeds (so a busy
    machine slows them alike); each one's summary under its name, envs closed.

    Each env first runs ``warmup_episodes`` untimed: the first steps of a process load the
    compiled kernels from their cache and fill lazy caches, which would otherwise count
    against whichever set runs first."""
    for ep in range(warmup_episodes):
        for run in runs.values():
            run.episode(WARMUP_SEED + ep, max_steps)
    for run in runs.values():
        run.clear()
    for ep in range(episodes):
        for run in runs.values():
            run.episode(ep, max_steps)
    out: dict[str, Any] = {}
    for name, run in runs.items():
        out[name] = run.summary()
        run.env.close()
    return out


def measure(
    backend: str,
    episodes: int,
    image_size: int,
    renderer: str,
    sensors: Sequence[str],
    max_steps: int | None = None,
    warmup_episodes: int = 1,
) -> dict[str, Any]:
    """Default set and ``sensors`` alternately over the same seeds; both summaries."""
    runs = {
        "default": Run(backend, DEFAULT_SENSORS, image_size, renderer),
        "selected": Run(backend, sensors, image_size, renderer),
    }
    out = {"backend": backend, "renderer": renderer, "image_size": image_size}
    out |= alternate(runs, episodes, max_steps, warmup_episodes)
    out["selected_sensors"] = list(sensors)
    out["cost_ratio_selected_to_default"] = (
        out["selected"]["env_ms_per_step"] / out["default"]["env_ms_per_step"]
    )
    return out


VARIANTS: dict[str, tuple[tuple[str, dict[str, Any]], tuple[str, dict[str, Any]]]] = {
    "surfaces": (("sensing_surface", {}), ("tet_surface", {"tet_surface": True})),
    "gel-models": (("indentation", {}), ("proximity", {"gel_model": "proximity"})),
}
"""``--compare``: two settings of the same sensors, the first's cost over the second's."""


def measure_variants(
    backend: str,
    episodes: int,
    image_size: int,
    renderer: str,
    sensors: Sequence[str],
    max_steps: int | None = None,
    compare: str = "surfaces",
    warmup_episodes: int = 1,
) -> dict[str, Any]:
    """``sensors`` in the two settings of ``VARIANTS[compare]``, alternately over the same
    seeds; both summaries and the first / second ratios."""
    (first, first_kwargs), (second, second_kwargs) = VARIANTS[compare]
    runs = {
        first: Run(backend, sensors, image_size, renderer, **first_kwargs),
        second: Run(backend, sensors, image_size, renderer, **second_kwargs),
    }
    out: dict[str, Any] = {"backend": backend, "renderer": renderer, "image_size": image_size}
    out |= alternate(runs, episodes, max_steps, warmup_episodes)
    out["sensors"] = list(sensors)
    out["variants"] = [first, second]
    a, b = out[first], out[second]
    out["env_step_ratio"] = a["env_ms_per_step"] / b["env_ms_per_step"]
    out["observation_ratio"] = a["observation_ms_per_env_step"] / max(
        1e-12, b["observation_ms_per_env_step"]
    )
    return out


def variant_table(rows: list[dict[str, Any]]) -> str:
    first, second = rows[0]["variants"]
    return markdown_table(
        [
            "backend",
            "setting",
            "env ms/step",
            "observation ms/step",
            f"env step {first}/{second}",
            f"observation {first}/{second}",
        ],
        [
            [
                r["backend"],
                name,
                r[name]["env_ms_per_step"],
                r[name]["observation_ms_per_env_step"],
                f"{r['env_step_ratio']:.2f}x" if name == first else "",
                f"{r['observation_ratio']:.2f}x" if name == first else "",
            ]
            for r in rows
            for name in r["variants"]
        ],
    )


def tables(rows: list[dict[str, Any]]) -> str:
    steps = markdown_table(
        ["backend", "sensor set", "env steps/s", "env ms/step", "backend ms/step", "core share"],
        [
            [
                r["backend"],
                name,
                r[name]["env_steps_per_s"],
                r[name]["env_ms_per_step"],
                r[name]["backend_ms_per_env_step"],
                f"{100 * r[name]['core_fraction_of_env_step']:.1f}%",
            ]
            for r in rows
            for name in ("default", "selected")
        ],
    )
    sensor_rows = []
    for r in rows:
        env_ms = r["selected"]["env_ms_per_step"]
        for key, ms in r["selected"]["sensor_ms_per_env_step"].items():
            sensor_rows.append([r["backend"], key, ms, f"{100 * ms / env_ms:.1f}%"])
        sensor_rows.append(
            [
                r["backend"],
                "all selected / default (env step)",
                "",
                f"{r['cost_ratio_selected_to_default']:.2f}x",
            ]
        )
    per_sensor = markdown_table(["backend", "sensor", "ms/step", "share of env step"], sensor_rows)
    return steps + "\n\n" + per_sensor


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=tc.backend_names())
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--renderer", default="numpy")
    parser.add_argument(
        "--sensors",
        default="all",
        help="comma-separated sensor names, 'all' (every registered sensor) or 'default'",
    )
    parser.add_argument("--max-steps", type=int, default=None, help="cap steps per episode")
    parser.add_argument(
        "--warmup-episodes", type=int, default=1,
        help="untimed episodes per env before the timed ones (>= 0)",
    )  # fmt: skip
    parser.add_argument(
        "--compare",
        choices=sorted(VARIANTS),
        default=None,
        help="time --sensors in two settings instead: 'surfaces', the sensing surfaces against "
        "the tetrahedral ones; 'gel-models', the reward's pads on the indentation gel against "
        "the proximity one (with --sensors default, the observed tactile image too)",
    )
    parser.add_argument("--out", default="benchmarks/out")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.warmup_episodes < 0:
        parser.error(f"--warmup-episodes must be >= 0, got {args.warmup_episodes}")
    if args.sensors == "all":
        sensors = sensor_names_with_distinct_keys()
    elif args.sensors == "default":
        sensors = list(DEFAULT_SENSORS)
    else:
        sensors = [s.strip() for s in args.sensors.split(",") if s.strip()]
    try:
        rows = [
            measure_variants(
                b,
                args.episodes,
                args.image_size,
                args.renderer,
                sensors,
                args.max_steps,
                args.compare,
                args.warmup_episodes,
            )
            if args.compare
            else measure(
                b,
                args.episodes,
                args.image_size,
                args.renderer,
                sensors,
                args.max_steps,
                args.warmup_episodes,
            )
            for b in args.backends
        ]
    except ValueError as err:
        parser.error(str(err))
    table = variant_table(rows) if args.compare else tables(rows)
    print(table)
    name = f"bench_env_{args.compare.replace('-', '_')}" if args.compare else "bench_env"
    write_outputs(args.out, name, rows, table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
