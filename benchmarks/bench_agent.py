"""DrQ-SAC update throughput and replay memory, against Stable-Baselines3 SAC, in one run.

What is measured (same Dict observations: two ``1 x S x S`` uint8 images + 7-d proprio, one
action; same batch size; same host and threads, methods interleaved round by round so that load
from other processes hits all of them alike):

* updates/s of our :class:`agents.DrQSACAgent` (sampling + augmentation + one full SAC update)
  for each encoder;
* updates/s of SB3 ``SAC("MultiInputPolicy")``, via ``model.train(gradient_steps, batch_size)``
  (sampling + one full SAC update), once with SB3's default extractor (a NatureCNN per image)
  and once with our EF encoder as its features extractor (the same network as ours);
* each of ours in float32 and, where the CPU/GPU has native bfloat16, with
  ``precision="bf16"`` (encoder under autocast; ``-bf16`` rows); SB3 has no such option;
* glibc malloc is tuned (:func:`agents.malloc.tune_malloc`) for the whole process, so for SB3
  too, unless ``--no-malloc-tuning``;
* replay bytes per transition: our frame-deduplicated buffer vs SB3's ``DictReplayBuffer``,
  from the arrays' ``nbytes``.

SB3 is configured like ours where it has the knob: AdamW, lr 1e-4, gamma 0.99, tau 0.01, initial
temperature 0.1, MLP width/depth of our config. SB3 only treats ``Box(0, 255, uint8)`` keys as
images, so its runs see the env layout through
:class:`tactile_core.envs.wrappers.SB3ImageObservation`
(what a user of SB3 wraps the env in): segmentation labels 0, 1, 2 as 0, 127, 254, the tactile
image and proprio unchanged, every observation mapped by the wrapper before it enters SB3's
buffer. (Until this was changed, the script re-declared the segmentation space as
``Box(0, 255)`` with labels 0..2 by hand: the same shapes, dtypes and networks, so the same work
per update.)

Usage::

    python benchmarks/bench_agent.py --image-size 128 --updates 5 --out benchmarks/out
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script from anywhere

from agents import DrQSACAgent, ReplayBuffer, get_preset
from agents.config import resolve_device, resolve_precision
from agents.malloc import tune_malloc
from tactile_core.envs.wrappers import SB3ImageObservation

ENCODERS = ("csca", "ef", "lf", "so")
EPISODE_LENGTH = 50  # for the per-transition cost of our one extra frame per episode


def obs_space(size: int) -> spaces.Dict:
    """The TactileGrasp observation layout at ``size`` pixels
    (``sensors=default_sensors(tactile_dtype="uint8")``)."""
    return spaces.Dict(
        {
            "segmentation": spaces.Box(0, 2, (1, size, size), np.uint8),
            "tactile": spaces.Box(0, 255, (1, size, size), np.uint8),
            "proprio": spaces.Box(-np.inf, np.inf, (7,), np.float32),
        }
    )


ACTION_SPACE = spaces.Box(-1.0, 1.0, (1,), np.float32)


class SpacesOnlyEnv(gym.Env):
    """The env's spaces for SB3, which needs an env; it is never stepped here."""

    action_space = ACTION_SPACE

    def __init__(self, size: int) -> None:
        self.observation_space = obs_space(size)

    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


def sb3_env(size: int) -> SB3ImageObservation:
    """What SB3 runs on: the env layout through the documented SB3 wrapper."""
    return SB3ImageObservation(SpacesOnlyEnv(size))


def random_frames(n: int, size: int, seed: int) -> dict[str, np.ndarray]:
    """``n`` random observations (labels 0..2, tactile bytes, proprio)."""
    rng = np.random.default_rng(seed)
    return {
        "segmentation": rng.integers(0, 3, (n, 1, size, size), dtype=np.uint8),
        "tactile": rng.integers(0, 256, (n, 1, size, size), dtype=np.uint8),
        "proprio": rng.standard_normal((n, 7)).astype(np.float32),
    }


def episodes(n_transitions: int, size: int, seed: int = 0):
    """Yield (obs, action, reward, next_obs, terminated, truncated) for whole episodes."""
    frames = random_frames(n_transitions + n_transitions // EPISODE_LENGTH + 1, size, seed)
    rng = np.random.default_rng(seed + 1)
    f = 0
    for _ in range(n_transitions // EPISODE_LENGTH):
        for t in range(EPISODE_LENGTH):
            obs = {k: v[f] for k, v in frames.items()}
            nxt = {k: v[f + 1] for k, v in frames.items()}
            last = t == EPISODE_LENGTH - 1
            action = rng.uniform(-1, 1, 1).astype(np.float32)
            yield obs, action, float(rng.random()), nxt, last and t % 2 == 0, last
            f += 1
        f += 1


def encoder_spec(text: str) -> tuple[str, dict[str, Any]]:
    """``"csca"`` or ``"csca:num_blocks=2;num_filters=24"``: the encoder's name and integer
    (or ``None``) keyword arguments, so that settings of one encoder time in the same run."""
    name, _, rest = text.partition(":")
    kwargs: dict[str, Any] = {}
    for item in filter(None, rest.split(";")):
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ValueError(f"--encoders entry {text!r}: expected name:key=value;key=value")
        try:
            kwargs[key] = None if value == "None" else int(value)
        except ValueError:
            raise ValueError(
                f"--encoders entry {text!r}: {key} must be an integer or None, got {value!r}"
            ) from None
    return name, kwargs


def ours(
    encoder: str,
    size: int,
    batch: int,
    n: int,
    precision: str = "fp32",
    train_preset: str = "paper",
) -> tuple[Callable[[int], None], int]:
    """A function running ``k`` of our updates, and the buffer's bytes per slot (``encoder``
    as :func:`encoder_spec` reads it; networks and optimiser settings of ``train_preset``,
    with the image size, batch and precision given here)."""
    pad = 6 if size >= 128 else 4
    name, kwargs = encoder_spec(encoder)
    config = get_preset(
        train_preset, encoder=name, image_size=size, pad=pad, batch_size=batch, precision=precision,
        encoder_kwargs=kwargs,
    )  # fmt: skip
    agent = DrQSACAgent(obs_space(size), ACTION_SPACE, config)
    buf = ReplayBuffer(obs_space(size), 1, capacity=n + n // EPISODE_LENGTH + 2)
    for i, (obs, action, reward, nxt, term, trunc) in enumerate(episodes(n, size)):
        if i % EPISODE_LENGTH == 0:
            buf.start_episode(obs)
        buf.add(action, reward, nxt, term, trunc)

    def run(k: int) -> None:
        for _ in range(k):
            agent.update(buf.sample(batch))

    return run, buf.nbytes // buf.capacity


def sb3(extractor: str | None, size: int, batch: int, n: int) -> Callable[[int], None]:
    """A function running ``k`` SB3 SAC gradient steps (``extractor`` None = SB3 default)."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import Logger

    env = sb3_env(size)
    cfg = get_preset("paper")
    policy_kwargs: dict[str, Any] = {
        "net_arch": [cfg.hidden_dim] * cfg.hidden_depth,
        "optimizer_class": torch.optim.AdamW,
    }
    if extractor is not None:
        from encoders.sb3 import VisuoTactileExtractor

        policy_kwargs.update(
            features_extractor_class=VisuoTactileExtractor,
            features_extractor_kwargs={"encoder": extractor},
        )
    model = SAC(
        "MultiInputPolicy",
        env,
        learning_rate=cfg.lr,
        buffer_size=n + 1,
        learning_starts=0,
        batch_size=batch,
        tau=cfg.tau,
        gamma=cfg.gamma,
        ent_coef=f"auto_{cfg.init_temperature}",
        policy_kwargs=policy_kwargs,
        device=resolve_device("auto"),
        seed=0,
    )
    # A Logger with no outputs: configure(None, []) would still make an SB3-<date> temp folder.
    model.set_logger(Logger(folder=None, output_formats=[]))
    for obs, action, reward, nxt, term, trunc in episodes(n, size):
        obs, nxt = env.observation(obs), env.observation(nxt)
        model.replay_buffer.add(
            {k: v[None] for k, v in obs.items()},
            {k: v[None] for k, v in nxt.items()},
            action[None],
            np.array([reward]),
            np.array([term or trunc]),
            [{"TimeLimit.truncated": trunc and not term}],
        )

    def run(k: int) -> None:
        model.train(gradient_steps=k, batch_size=batch)

    return run


def sb3_replay_bytes(size: int, capacity: int = 1000) -> int:
    """Bytes per transition of SB3's DictReplayBuffer for the same spaces."""
    from stable_baselines3.common.buffers import DictReplayBuffer

    space = sb3_env(size).observation_space
    buf = DictReplayBuffer(capacity, space, ACTION_SPACE, device="cpu", n_envs=1)
    arrays = [*buf.observations.values(), *buf.next_observations.values()]
    arrays += [buf.actions, buf.rewards, buf.dones, buf.timeouts]
    return sum(a.nbytes for a in arrays) // capacity


def _sync() -> None:
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def cost_vs_reference(
    cpu_rates: dict[str, list[float]], reference: str
) -> dict[str, dict[str, float]]:
    """Each method's update cost over ``reference``'s, per round (the reference's rate over the
    method's, both timed in that round), as the median and range over the rounds.

    The ratio within a round is steadier than the ratio of the medians: load from other
    processes and the allocator's state move both methods of one round alike."""
    ref = cpu_rates[reference]
    out = {}
    for method, rates in cpu_rates.items():
        per_round = [r_ref / r for r_ref, r in zip(ref, rates, strict=True)]
        out[method] = {
            "median": statistics.median(per_round),
            "min": min(per_round),
            "max": max(per_round),
        }
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--image-size", type=int, default=128, help="image side in pixels")
    parser.add_argument("--batch-size", type=int, default=216, help="transitions per update")
    parser.add_argument("--updates", type=int, default=5, help="timed updates per round")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds")
    parser.add_argument("--warmup", type=int, default=1, help="untimed updates per method")
    parser.add_argument("--transitions", type=int, default=1000, help="replay fill per method")
    parser.add_argument(
        "--encoders", default=",".join(ENCODERS),
        help="comma-separated encoders of ours; arguments as in csca:num_blocks=2;num_filters=24",
    )  # fmt: skip
    parser.add_argument(
        "--sb3-extractors", default="default,ef",
        help="SB3 runs: 'default' (its NatureCNN extractor) and/or our encoder names",
    )  # fmt: skip
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0 = default)")
    parser.add_argument(
        "--train-preset", default="paper",
        help="agents preset of our networks (paper: hidden 1024; cpu-small: the cpu sweep's 256)",
    )  # fmt: skip
    parser.add_argument(
        "--precisions", default="fp32,bf16",
        help="TrainConfig.precision values of our runs (bf16 only where it is native)",
    )  # fmt: skip
    parser.add_argument(
        "--no-malloc-tuning", action="store_true",
        help="leave glibc malloc at its defaults (the tuning applies to every method alike)",
    )  # fmt: skip
    parser.add_argument("--out", default="benchmarks/out", help="output directory")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    malloc_tuned = False if args.no_malloc_tuning else tune_malloc()
    size, batch = args.image_size, args.batch_size

    methods: dict[str, Callable[[int], None]] = {}
    replay_bytes: dict[str, float] = {}
    precisions = [p for p in args.precisions.split(",") if p]
    # "auto" resolves to bf16 only where it is native; emulated bf16 would time nothing useful.
    if "bf16" in precisions and resolve_precision("auto", resolve_device("auto")) != torch.bfloat16:
        print("skipping precision bf16: not native on this device", flush=True)
        precisions.remove("bf16")
    for enc in [e for e in args.encoders.split(",") if e]:
        for precision in precisions:
            name = f"ours-{enc}" + ("" if precision == "fp32" else f"-{precision}")
            methods[name], per_slot = ours(
                enc, size, batch, args.transitions, precision, args.train_preset
            )
            replay_bytes["ours"] = per_slot
    for ext in [e for e in args.sb3_extractors.split(",") if e]:
        name = "sb3-default" if ext == "default" else f"sb3-{ext}"
        methods[name] = sb3(None if ext == "default" else ext, size, batch, args.transitions)
    replay_bytes["sb3"] = sb3_replay_bytes(size)

    # Wall-clock rates, and rates per CPU-second of this process: with --threads 1 the latter
    # does not depend on how busy the machine is (other processes only stretch wall time).
    rates: dict[str, list[float]] = {m: [] for m in methods}
    cpu_rates: dict[str, list[float]] = {m: [] for m in methods}
    for run in methods.values():
        run(args.warmup)
    for r in range(args.rounds):
        for name, run in methods.items():
            _sync()
            t0, c0 = time.perf_counter(), time.process_time()
            run(args.updates)
            _sync()
            rates[name].append(args.updates / (time.perf_counter() - t0))
            cpu_rates[name].append(args.updates / (time.process_time() - c0))
            print(
                f"round {r + 1}/{args.rounds} {name}: {rates[name][-1]:.3f} updates/s, "
                f"{cpu_rates[name][-1]:.3f} updates/CPU-s",
                flush=True,
            )

    median = {m: statistics.median(v) for m, v in rates.items()}
    cpu_median = {m: statistics.median(v) for m, v in cpu_rates.items()}
    ref = "sb3-default" if "sb3-default" in median else next(iter(median))
    same_net = "sb3-ef" if "sb3-ef" in median else ref
    # Between our encoders: each update's CPU cost over EF's, round by round.
    ef_cost = cost_vs_reference(cpu_rates, "ours-ef") if "ours-ef" in cpu_rates else {}
    rows = [
        {
            "method": m,
            "updates_per_s": median[m],
            "updates_per_cpu_s": cpu_median[m],
            "vs_sb3_default": median[m] / median[ref],
            "vs_sb3_same_encoder": median[m] / median[same_net],
            "cpu_vs_sb3_default": cpu_median[m] / cpu_median[ref],
            "cpu_vs_sb3_same_encoder": cpu_median[m] / cpu_median[same_net],
            "cpu_cost_vs_ours_ef": ef_cost.get(m),
        }
        for m in median
    ]
    ours_per_transition = replay_bytes["ours"] * (EPISODE_LENGTH + 1) / EPISODE_LENGTH
    memory = {
        "ours_bytes_per_slot": replay_bytes["ours"],
        f"ours_bytes_per_transition_T{EPISODE_LENGTH}": ours_per_transition,
        "sb3_bytes_per_transition": replay_bytes["sb3"],
        "ratio_ours_vs_sb3": ours_per_transition / replay_bytes["sb3"],
        "ours_GB_100k": ours_per_transition * 1e5 / 1e9,
        "sb3_GB_100k": replay_bytes["sb3"] * 1e5 / 1e9,
    }
    env = {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "device": resolve_device("auto"),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "malloc_tuned": malloc_tuned,
        "cpu": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "args": vars(args),
    }
    md = [
        f"## DrQ-SAC update throughput, {size}x{size} images, batch {batch}",
        "",
        f"device {env['device']}, torch {env['torch']}, {env['threads']} threads, glibc malloc "
        f"{'tuned' if malloc_tuned else 'default'} (for every method); median of "
        f"{args.rounds} interleaved rounds of {args.updates} updates; `-bf16` rows: "
        "`precision='bf16'` (encoder under bfloat16 autocast), other rows float32",
        "",
        "| method | updates/s (wall) | updates/CPU-s | vs SB3 default (wall / CPU) "
        "| vs SB3 with our EF encoder (wall / CPU) | CPU cost / ours-ef (median [range] of "
        "rounds) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    md += [
        f"| {r['method']} | {r['updates_per_s']:.3f} | {r['updates_per_cpu_s']:.3f} | "
        f"{r['vs_sb3_default']:.2f}x / {r['cpu_vs_sb3_default']:.2f}x | "
        f"{r['vs_sb3_same_encoder']:.2f}x / {r['cpu_vs_sb3_same_encoder']:.2f}x | "
        f"{_cost_cell(r['cpu_cost_vs_ours_ef'])} |"
        for r in rows
    ]
    md += [
        "",
        f"## Replay memory, two {size}x{size} uint8 images + 7 floats per observation",
        "",
        "| buffer | bytes/transition | 100k transitions |",
        "|---|---:|---:|",
        f"| ours (each frame once, episodes of {EPISODE_LENGTH}) | {ours_per_transition:,.0f} | "
        f"{memory['ours_GB_100k']:.2f} GB |",
        f"| SB3 DictReplayBuffer | {replay_bytes['sb3']:,.0f} | {memory['sb3_GB_100k']:.2f} GB |",
        "",
    ]
    table = "\n".join(md)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {
        "env": env,
        "throughput": rows,
        "rates": rates,
        "cpu_rates": cpu_rates,
        "memory": memory,
    }
    (out / f"bench_agent_{size}.json").write_text(json.dumps(result, indent=2))
    (out / f"bench_agent_{size}.md").write_text(table)
    return result


def _cost_cell(cost: dict[str, float] | None) -> str:
    if cost is None:
        return "-"
    return f"{cost['median']:.2f}x [{cost['min']:.2f}-{cost['max']:.2f}]"


if __name__ == "__main__":
    main()
