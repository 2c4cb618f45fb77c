"""Typed, validated training configuration, named presets and the argparse CLI built from them.

Every :class:`TrainConfig` field carries its documentation in ``metadata["help"]``; the same
text is the ``--help`` of the command line, so the docs and the CLI cannot drift apart. Numeric
fields also carry their allowed range, checked by :meth:`TrainConfig.validate` (called on
construction and by :func:`dataclasses.replace`), which raises ``ValueError`` naming the field.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, get_args, get_origin, get_type_hints

__all__ = [
    "DEFAULT_SENSORS",
    "KEY_FIELDS",
    "PRESETS",
    "TrainConfig",
    "add_config_arguments",
    "config_from_args",
    "get_preset",
    "parse_schedule",
    "resolve_device",
    "resolve_precision",
    "schedule_value",
]


class LiveChoices:
    """Choices read from a live registry each time they are used, so a name registered (or
    installed as an entry point) after this module was imported is accepted: by
    :meth:`TrainConfig.validate` and by argparse, which tests ``in`` and lists the choices in
    its help and errors at parse time."""

    def __init__(self, names: Callable[[], list[str]]) -> None:
        self._names = names

    def __contains__(self, value: object) -> bool:
        return value in self._names()

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __repr__(self) -> str:
        return f"LiveChoices({self._names()})"


#: The encoders that ship with the library (encoders.fusion registers them); a test checks
#: that this list is the registry's.
BUILTIN_ENCODERS: tuple[str, ...] = ("csca", "ef", "lf", "so")


def _encoder_names() -> list[str]:
    # Deferred: `import agents.config` must not import torch through the encoders package.
    # Until something has imported it (a registered plug-in class means it has), the names are
    # the built-ins and the installed entry points, read without importing torch: a command
    # line's --help and its argument errors answer in a fraction of a second.
    import sys

    if "encoders.registry" not in sys.modules:
        from importlib.metadata import entry_points

        plugins = {p.name for p in entry_points(group="tactile_grasp.encoders")}
        return sorted({*BUILTIN_ENCODERS, *plugins})
    from encoders.registry import available_encoders

    return available_encoders()


#: The paper's sensors (the TactileGrasp env's default set): label camera, gel depth, proprio.
DEFAULT_SENSORS: tuple[str, ...] = ("segmentation", "gel_depth", "proprio")
#: The TrainConfig fields naming the observation keys the agent reads.
KEY_FIELDS: tuple[str, ...] = ("vision_key", "tactile_key", "proprio_key")


def _f(default: Any, help: str, **limits: Any) -> Any:
    """A dataclass field with its CLI help and optional limits.

    Limits: ``low``/``high`` (inclusive), ``low_open``/``high_open`` (exclusive), ``choices``.
    (Dict fields use ``field(default_factory=dict, ...)`` directly.)
    """
    return field(default=default, metadata={"help": help, **limits})


@dataclass
class TrainConfig:
    """Everything that defines a DrQ-SAC training run (defaults = the ``paper`` preset).

    Sizes are in pixels, durations in environment steps unless stated otherwise.
    """

    # --- environment -------------------------------------------------------------------------
    env_id: str = _f("TactileGrasp-v0", "gymnasium id of the training environment.")
    env_module: str = _f(
        "tactile_core",
        "Module imported before gymnasium.make so that env_id is registered ('' imports nothing).",
    )
    backend: str = _f("pybullet", "Physics backend passed to the environment as backend=.")
    backends: tuple[str, ...] = _f(
        (),
        "Train on several physics backends (comma-separated, e.g. sapien,pybullet; names of "
        "tactile_core's backend registry). With num_envs=1 in-process, episode k runs on "
        "backends[k mod len] (one env per backend, switched at each reset); with env workers, "
        "env i's j-th episode runs on backends[(i + j*num_envs) mod len] (env i on backends[i mod "
        "len] when len divides num_envs). Empty: every episode on backend. Evaluation during "
        "training uses backend.",
    )
    scenario: str = _f("basic", "Task scenario passed to the environment as scenario=.")
    image_size: int = _f(128, "Square size of the image observations (pixels).", low=64, high=128)
    sensors: tuple[str, ...] = _f(
        DEFAULT_SENSORS,
        "Registered sensor names the environment is built from (comma-separated on the command "
        "line, e.g. gel_rgb,wrist_rgb,proprio; see tactile_core.sensors.SENSORS). The paper's set "
        "is the env's own default and is not passed to gymnasium.make (so envs without a "
        "sensors argument work); any other set is passed as sensors=. On the command line, "
        "--sensors without --vision-key/--tactile-key/--proprio-key picks each missing key from "
        "the env's sensors: a camera image for vision, an image on the gel pads for tactile, a "
        "1-D vector for proprio (the preset's key if it is one of them, else the first in "
        "--sensors order).",
    )
    frame_stack: int = _f(
        1,
        "Wrap the env in gymnasium's FrameStackObservation with this many frames: images "
        "become (k, C, S, S) and are folded into k*C encoder channels, proprio (k, D) is "
        "flattened; the replay stores the stacks. 1 = no wrapper.",
        low=1,
        high=16,
    )
    env_kwargs: dict[str, Any] = field(
        default_factory=dict,
        metadata={
            "help": "Extra keyword arguments for gymnasium.make, as JSON. They override backend, "
            "scenario, image_size, sensors and seed; a null value removes that key (for envs "
            "that do not take it)."
        },
    )
    # --- agent -------------------------------------------------------------------------------
    vision_key: str = _f(
        "segmentation",
        "Observation key of the camera image for the encoder's vision branch: (C, S, S) or a "
        "(k, C, S, S) frame stack, scaled to [0, 1] by its space (integer labels and uint8 RGB "
        "by the space's high, float images such as depth in metres by their bounds).",
    )
    tactile_key: str = _f(
        "tactile",
        "Observation key of the image for the encoder's tactile branch (gel depth, gel RGB...), "
        "same shapes and scaling as vision_key.",
    )
    proprio_key: str = _f(
        "proprio",
        "Observation key of the vector appended to the image embedding (any shape, flattened; "
        "see proprio_scaling).",
    )
    encoder: str = _f(
        "csca",
        "Visuo-tactile encoder: a name in encoders.ENCODERS (csca, ef, lf, so, classes "
        "registered with @register_encoder, installed tactile_grasp.encoders entry points).",
        choices=LiveChoices(_encoder_names),
    )
    encoder_kwargs: dict[str, Any] = field(
        default_factory=dict,
        metadata={
            "help": "Extra encoder constructor arguments as JSON (e.g. CSCA attention_grid, "
            "num_blocks)."
        },
    )
    embed_dim: int = _f(50, "Size of the image embedding fed to actor and critic.", low=1)
    hidden_dim: int = _f(1024, "Width of the actor and critic MLP layers.", low=1)
    hidden_depth: int = _f(2, "Number of hidden layers in the actor and critic MLPs.", low=1)
    pad: int = _f(
        6, "DrQ random-shift padding (pixels, replicate) per image; 0 disables it.", low=0, high=32
    )
    next_action_from_target: bool = _f(
        True,
        "Sample the target's next action from the target encoder's embedding of s' (one "
        "encoder pass fewer per update); false uses the online encoder (as DrQ-v1).",
    )
    channels_last: bool = _f(
        True, "Run the encoder convolutions in channels-last memory format (faster on CPU/GPU)."
    )
    proprio_scaling: str = _f(
        "bounds",
        "How proprio reaches actor and critic: bounds maps every dimension with finite "
        "observation-space bounds linearly onto [-1, 1] (the jaw travel, 0..42.5 mm, would "
        "otherwise be a ~0.01 input next to a 50-d embedding in (-1, 1)); none passes raw values.",
        choices=("bounds", "none"),
    )
    precision: str = _f(
        "auto",
        "Encoder arithmetic: fp32; bf16 (autocast: bfloat16 convolutions and matmuls, float32 "
        "weights, gradients, heads and losses); or auto, the default (bf16 where the hardware "
        "has native bfloat16 units: CPUs with AMX or AVX512-BF16, CUDA GPUs that support it; "
        "else fp32, since emulated bf16 is slower). Every encoder learns the test tasks in bf16 "
        "(tests/test_agent_learning.py). Checkpoints store the value as given, so auto is "
        "resolved again on the machine that resumes or loads one; pass fp32 or bf16 to fix it.",
        choices=("fp32", "bf16", "auto"),
    )
    gamma: float = _f(0.99, "Discount factor.", low=0.0, high_open=1.0)
    tau: float = _f(
        0.01, "EMA rate of the target critic and target encoder.", low_open=0.0, high=1.0
    )
    n_step: int = _f(1, "Steps of the n-step return used as critic target.", low=1, high=100)
    batch_size: int = _f(216, "Transitions per gradient update.", low=1)
    lr: float = _f(1e-4, "AdamW learning rate of the actor, critic and encoder.", low_open=0.0)
    alpha_lr: float = _f(1e-4, "Learning rate of the temperature (no weight decay).", low_open=0.0)
    weight_decay: float = _f(0.01, "AdamW decoupled weight decay of the networks.", low=0.0)
    init_temperature: float = _f(0.1, "Initial entropy temperature alpha.", low_open=0.0)
    target_entropy: float | None = _f(
        None,
        "Target policy entropy (nats); none (or auto on the command line) means -|A|, minus "
        "the action dimension. A lower target lets the learned temperature shrink the policy's "
        "noise further: a 1-D tanh-Gaussian of sigma s has entropy about 1.42 + ln(s), so "
        "sigma 0.03 is about -2.1.",
    )
    learn_temperature: bool = _f(
        True,
        "Learn the temperature alpha towards target_entropy (SAC); false keeps it fixed at "
        "init_temperature.",
    )
    std_cap_schedule: str = _f(
        "",
        "Cap on the actor's standard deviation (pre-tanh) over env steps, as DrQ-v2 decays its "
        "exploration noise: a number (a constant cap, e.g. 0.05) or linear(start,end,steps) "
        "(from start at step 0 to end at env step steps, then end). The cap replaces "
        "log_std_max in the actor's smooth log-std bound when it is lower, for acting and for "
        "the SAC losses alike. Caps must be in (exp(log_std_min), inf). '' = no cap (SAC).",
    )
    log_std_min: float = _f(-10.0, "Lower bound of the actor's log standard deviation.")
    log_std_max: float = _f(2.0, "Upper bound of the actor's log standard deviation.")
    actor_update_every: int = _f(1, "Update the actor and alpha every k critic updates.", low=1)
    target_update_every: int = _f(1, "Move the target networks every k critic updates.", low=1)
    # --- training loop -----------------------------------------------------------------------
    num_envs: int = _f(
        1,
        "Training envs. 1 steps one env in the training process (unless async_envs); N > 1 "
        "runs N envs in worker processes, pipelined: the actions of all envs are sent, this "
        "step's updates run on the replay as it is, then the N transitions are added in env "
        "order. Episodes end independently; each reset takes the next episode seed.",
        low=1,
        high=64,
    )
    async_envs: bool = _f(
        False,
        "Run the envs in worker processes, pipelined as for num_envs > 1, even with one env "
        "(physics overlaps the updates; the updates of a step do not see its transition yet, "
        "so the run differs from the in-process one).",
    )
    total_steps: int = _f(500_000, "Environment steps to train for.", low=1)
    random_steps: int = _f(
        20_000, "Initial steps with uniform random actions and no updates.", low=0
    )
    random_action_repeat: int = _f(
        1,
        "During random_steps, draw a new uniform action every k steps of an episode and hold it "
        "in between. With a velocity action, i.i.d. actions average out and the jaws barely move "
        "(almost every random episode is a drop); held ones reach contact, squeeze and break "
        "too. 1 = i.i.d. (the paper).",
        low=1,
    )
    update_every: int = _f(1, "Run a round of updates every k environment steps.", low=1)
    updates_per_step: int = _f(1, "Gradient updates per environment step in a round.", low=1)
    env_steps_per_update: int = _f(
        1,
        "Count only every k-th env step towards the updates: updates_per_step updates per k "
        "env steps (update-to-data ratio updates_per_step / k, below 1 for k > 1). A round "
        "every update_every steps runs updates_per_step for each multiple of k among its "
        "steps. 1 = updates_per_step per env step.",
        low=1,
    )
    replay_capacity: int = _f(
        100_000, "Replay size in stored frames (= transitions + one per episode).", low=2
    )
    save_replay: bool = _f(True, "Write the replay buffer next to each checkpoint (npz).")
    eval_every: int = _f(10_000, "Evaluate every k environment steps (0 disables).", low=0)
    eval_episodes: int = _f(10, "Episodes per evaluation.", low=1)
    log_every: int = _f(1_000, "Write averaged update metrics every k environment steps.", low=1)
    checkpoint_every: int = _f(
        10_000, "Checkpoint at the first episode end after every k environment steps.", low=1
    )
    seed: int = _f(0, "Seed of networks, replay sampling, augmentation and env resets.", low=0)
    device: str = _f("auto", "Torch device: auto (cuda if available, else cpu), cpu or cuda[:i].")
    deterministic: bool = _f(True, "Use torch deterministic algorithms (bitwise resumable runs).")
    num_threads: int = _f(
        0,
        "torch.set_num_threads value. 0 = leave room for the envs: max(1, cpus - num_envs) "
        "with env workers, max(1, cpus - 1) with the env in-process (cpus = the CPUs this "
        "process may run on); torch's own default (one thread per core) oversubscribes "
        "beside a running env (measured 2.7-5.5x slower on a 2-core machine).",
        low=0,
    )
    out: str = _f("runs/default", "Output directory for logs and checkpoints.")
    tensorboard: bool = _f(True, "Also log to TensorBoard (out/tb).")
    progress: bool = _f(True, "Show a tqdm progress bar.")

    def __post_init__(self) -> None:
        if isinstance(self.sensors, list):
            self.sensors = tuple(self.sensors)
        if isinstance(self.backends, list):
            self.backends = tuple(self.backends)
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field whose value is not allowed."""
        hints = get_type_hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            _check_type(f.name, value, hints[f.name])
            meta = f.metadata
            where = f"TrainConfig.{f.name}"
            if "choices" in meta and value not in meta["choices"]:
                raise ValueError(f"{where}={value!r} is not one of {list(meta['choices'])}")
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                if isinstance(value, float) and not math.isfinite(value):
                    raise ValueError(f"{where}={value!r} must be a finite number")
                _check_range(where, value, meta)
        if self.log_std_min >= self.log_std_max:
            raise ValueError(
                f"TrainConfig.log_std_min={self.log_std_min} must be < "
                f"log_std_max={self.log_std_max}"
            )
        if self.std_cap_schedule:
            parse_schedule(self.std_cap_schedule, "std_cap_schedule", math.exp(self.log_std_min))
        if self.target_entropy is not None and not math.isfinite(self.target_entropy):
            raise ValueError(f"TrainConfig.target_entropy={self.target_entropy} must be finite")
        if 2 * self.pad >= self.image_size:
            raise ValueError(
                f"TrainConfig.pad={self.pad} must be < image_size/2 = {self.image_size / 2}"
            )
        for name in ("env_kwargs", "encoder_kwargs"):
            if not all(isinstance(k, str) for k in getattr(self, name)):
                raise ValueError(f"TrainConfig.{name} keys must be strings")
        self._validate_sensors_and_keys()
        self._validate_backends()
        if not self.device or not (
            self.device in ("auto", "cpu", "cuda") or re.fullmatch(r"cuda:\d+", self.device)
        ):
            raise ValueError(f"TrainConfig.device={self.device!r}: use auto, cpu, cuda or cuda:i")

    def _validate_backends(self) -> None:
        if not self.backends:
            return
        # Deferred: only configs that name backends import tactile_core (not torch-free
        # config handling elsewhere); the registry is read live, so plugins count.
        from tactile_core import backend_names

        valid = backend_names()
        for name in self.backends:
            if name not in valid:
                raise ValueError(
                    f"TrainConfig.backends: {name!r} is not a registered backend; choose from "
                    f"{valid}"
                )
        duplicates = sorted({n for n in self.backends if self.backends.count(n) > 1})
        if duplicates:
            raise ValueError(f"TrainConfig.backends names {duplicates} more than once")

    @property
    def env_workers(self) -> bool:
        """Whether the envs run in worker processes (num_envs > 1 or async_envs)."""
        return self.num_envs > 1 or self.async_envs

    def resolved_num_threads(self, cpus: int | None = None) -> int:
        """The torch thread count that ``num_threads`` means (see its help)."""
        if self.num_threads:
            return self.num_threads
        if cpus is None:
            import os

            cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
            cpus = cpus or os.cpu_count() or 1
        return max(1, cpus - (self.num_envs if self.env_workers else 1))

    def _validate_sensors_and_keys(self) -> None:
        if not self.sensors:
            raise ValueError("TrainConfig.sensors must name at least one sensor")
        for name in self.sensors:
            if not isinstance(name, str) or not name or name != name.strip() or "," in name:
                raise ValueError(
                    f"TrainConfig.sensors entries must be non-empty sensor names without spaces "
                    f"or commas, got {name!r} in {self.sensors!r}"
                )
        duplicates = sorted({n for n in self.sensors if self.sensors.count(n) > 1})
        if duplicates:
            raise ValueError(f"TrainConfig.sensors names {duplicates} more than once")
        for name in KEY_FIELDS:
            key = getattr(self, name)
            if not key.isidentifier():
                raise ValueError(
                    f"TrainConfig.{name}={key!r} must be a non-empty identifier (an observation "
                    f"key such as 'segmentation', 'tactile' or 'proprio')"
                )
        if self.proprio_key in (self.vision_key, self.tactile_key):
            raise ValueError(
                f"TrainConfig.proprio_key={self.proprio_key!r} must differ from vision_key="
                f"{self.vision_key!r} and tactile_key={self.tactile_key!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        """Plain-python copy (JSON- and ``torch.load(weights_only=True)``-safe)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError``. A config saved with
        env kwargs the env no longer takes (``gel_model``, ``tactile_dtype``) has them mapped
        onto ``env_kwargs["sensors"]``, with a warning that shows the new form."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown TrainConfig fields: {unknown}")
        env_kwargs = data.get("env_kwargs") or {}
        if "gel_model" in env_kwargs or "tactile_dtype" in env_kwargs:
            import warnings

            from tactile_core.envs.grasp_env import upgrade_env_kwargs

            sensors = list(data.get("sensors", DEFAULT_SENSORS))
            upgraded, notes = upgrade_env_kwargs({"sensors": sensors, **env_kwargs})
            warnings.warn(f"TrainConfig: {'; '.join(notes)}", UserWarning, stacklevel=2)
            data = {**data, "env_kwargs": upgraded}
        return cls(**data)  # a JSON list of sensors becomes a tuple in __post_init__

    def env_make_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``gymnasium.make(self.env_id, **kwargs)``."""
        kwargs: dict[str, Any] = {
            "backend": self.backend,
            "scenario": self.scenario,
            "image_size": self.image_size,
            "seed": self.seed,
        }
        if self.sensors != DEFAULT_SENSORS:
            kwargs["sensors"] = self.sensors
        kwargs.update(self.env_kwargs)
        return {k: v for k, v in kwargs.items() if v is not None}


_NUMBER = r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"


def parse_schedule(text: str, name: str, low_open: float = 0.0) -> tuple[float, float, int]:
    """``(start, end, steps)`` of a schedule string: a number (constant) or
    ``linear(start,end,steps)``; ``ValueError`` naming ``TrainConfig.name`` otherwise.

    Values must be finite and above ``low_open``; ``steps`` a positive integer.
    """
    where = f"TrainConfig.{name}={text!r}"
    constant = re.fullmatch(_NUMBER, text)
    linear = re.fullmatch(rf"\s*linear\({_NUMBER},{_NUMBER},\s*(\d+)\s*\)\s*", text)
    if constant:
        start = end = float(constant.group(1))
        steps = 1
    elif linear:
        start, end, steps = float(linear.group(1)), float(linear.group(2)), int(linear.group(3))
    else:
        raise ValueError(
            f"{where}: use a number or linear(start,end,steps), e.g. linear(0.3,0.03,2000)"
        )
    for value in (start, end):
        if not (math.isfinite(value) and value > low_open):
            raise ValueError(f"{where}: values must be finite and in ({low_open:.3g}, inf)")
    if steps < 1:
        raise ValueError(f"{where}: steps must be >= 1")
    return start, end, steps


def schedule_value(schedule: tuple[float, float, int], step: int) -> float:
    """The value of a :func:`parse_schedule` schedule at env step ``step``."""
    start, end, steps = schedule
    fraction = min(max(step, 0) / steps, 1.0)
    return start + fraction * (end - start)


def _check_type(name: str, value: Any, hint: Any) -> None:
    """Reject values of the wrong type early (e.g. a float batch size from a JSON file)."""
    allowed = get_args(hint) if get_origin(hint) is not None else (hint,)
    if get_origin(hint) in (dict, tuple):
        allowed = (get_origin(hint),)
    allowed = tuple(get_origin(a) or a for a in allowed)
    if type(None) in allowed and value is None:
        return
    if float in allowed and isinstance(value, int) and not isinstance(value, bool):
        return  # an int is a fine float
    if bool not in allowed and isinstance(value, bool):
        raise ValueError(f"TrainConfig.{name}={value!r} must be {_type_name(hint)}, not a bool")
    if not isinstance(value, tuple(a for a in allowed if a is not type(None))):
        raise ValueError(f"TrainConfig.{name}={value!r} must be {_type_name(hint)}")


def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", str(hint))


def _check_range(where: str, value: float, meta: Any) -> None:
    low, high = meta.get("low"), meta.get("high")
    low_open, high_open = meta.get("low_open"), meta.get("high_open")
    ok = (
        (low is None or value >= low)
        and (high is None or value <= high)
        and (low_open is None or value > low_open)
        and (high_open is None or value < high_open)
    )
    if not ok:
        lo = f"[{low}" if low is not None else (f"({low_open}" if low_open is not None else "(-inf")
        hi = (
            f"{high}]"
            if high is not None
            else (f"{high_open})" if high_open is not None else "inf)")
        )
        raise ValueError(f"{where}={value!r} is out of range; allowed {lo}, {hi}")


# Presets are overrides of the defaults, which are the paper's settings. The CPU presets shrink
# images, networks and durations so that learning is visible on a laptop-class CPU.
PRESETS: dict[str, dict[str, Any]] = {
    # The paper: 128x128 images, batch 216, AdamW 1e-4, 20k random steps. Meant for a GPU.
    "paper": {},
    # 3,000 env steps at 64x64: a first learning curve on a CPU in well under an hour (CSCA on
    # PyBullet basic: ~40 min on one core, see benchmarks/results/agent_csca_pybullet_basic).
    # With 2,500 updates instead of the paper's ~10^5, three settings matter: a lower initial
    # temperature (at 0.1 the entropy bonus over an episode outweighs the gap between a drop
    # and a break, and the policy stays near-random), a higher learning rate and 3-step returns.
    "cpu-small": {
        "image_size": 64,
        "pad": 4,
        "hidden_dim": 256,
        "batch_size": 64,
        "lr": 3e-4,
        "alpha_lr": 3e-4,
        "init_temperature": 0.01,
        "n_step": 3,
        "random_steps": 500,
        "total_steps": 3_000,
        "replay_capacity": 20_000,
        "eval_every": 500,
        "eval_episodes": 4,
        "log_every": 100,
        "checkpoint_every": 500,
        "out": "runs/cpu-small",
    },
    # Seconds-long smoke run (CLI checks, debugging); it does not learn anything useful.
    "cpu-tiny": {
        "image_size": 64,
        "pad": 4,
        "hidden_dim": 64,
        "batch_size": 16,
        "random_steps": 50,
        "total_steps": 200,
        "replay_capacity": 1_000,
        "eval_every": 100,
        "eval_episodes": 2,
        "log_every": 50,
        "checkpoint_every": 100,
        "tensorboard": False,
        "out": "runs/cpu-tiny",
    },
}

# cpu-small with exploration fit for a narrow success window (the box's 2.25 mm of jaw travel,
# which policy noise of sigma 0.1 overshoots): the actor's sigma capped from 0.3 down to 0.03 by
# step 1,500, a target entropy the capped policy can reach (about -2.1 at sigma 0.03), and
# warm-up actions held for 8 steps, so that warm-up episodes squeeze and break instead of only
# dropping. See docs/training.md, "Exploration for narrow success windows".
PRESETS["cpu-explore"] = {
    **PRESETS["cpu-small"],
    "std_cap_schedule": "linear(0.3,0.03,1500)",
    "target_entropy": -3.0,
    "random_action_repeat": 8,
    "out": "runs/cpu-explore",
}


def get_preset(name: str, **overrides: Any) -> TrainConfig:
    """The named preset, with ``overrides`` applied (validated)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return TrainConfig(**{**PRESETS[name], **overrides})


def resolve_device(device: str) -> str:
    """Map ``"auto"`` to ``"cuda"`` when a GPU is visible, else ``"cpu"``."""
    if device != "auto":
        return device
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def resolve_precision(precision: str, device: str | Any) -> Any:
    """The encoder's ``torch.dtype`` for ``TrainConfig.precision`` on ``device``.

    ``"auto"`` picks bfloat16 only where it has native hardware support, because emulated
    bfloat16 is slower than float32.
    """
    import torch

    device = torch.device(device)
    if precision == "fp32":
        return torch.float32
    if precision == "bf16":
        return torch.bfloat16
    if precision != "auto":
        raise ValueError(f"TrainConfig.precision={precision!r} is not one of fp32, bf16, auto")
    if device.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float32
    if device.type == "cpu":
        # Private but long-standing torch.cpu probes; missing ones mean "not supported".
        probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
        native = any(getattr(torch.cpu, name, lambda: False)() for name in probes)
        return torch.bfloat16 if native else torch.float32
    return torch.float32


# --- CLI ---------------------------------------------------------------------------------------


def _parse_optional_float(text: str) -> float | None:
    return None if text.lower() in ("none", "auto", "null") else float(text)


def _parse_names(text: str) -> tuple[str, ...]:
    names = tuple(part.strip() for part in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def parse_json_dict(text: str) -> dict[str, Any]:
    """An argparse ``type``: a JSON object (``ArgumentTypeError`` for other JSON or none)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON: {exc}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("must be a JSON object")
    return value


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Add one ``--field-name`` option per :class:`TrainConfig` field.

    Options default to ``argparse.SUPPRESS`` so that :func:`config_from_args` can tell which
    fields the user set explicitly (those override the preset or the resumed checkpoint).
    """
    hints = get_type_hints(TrainConfig)
    group = parser.add_argument_group("TrainConfig fields (override the preset)")
    for f in dataclasses.fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        hint = hints[f.name]
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif callable(f.default_factory):  # narrows away dataclasses.MISSING
            default = f.default_factory()
        else:
            raise TypeError(f"TrainConfig.{f.name} has no default")
        shown = ",".join(default) if isinstance(default, tuple) else repr(default)
        help_text = f"{f.metadata['help']} (paper default: {shown})"
        kwargs: dict[str, Any] = {"dest": f.name, "default": argparse.SUPPRESS, "help": help_text}
        if hint is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif get_origin(hint) is dict:
            kwargs.update(type=parse_json_dict, metavar="JSON")
        elif get_origin(hint) is tuple:
            kwargs.update(type=_parse_names, metavar="NAME,NAME,...")
        elif hint == (float | None):
            kwargs.update(type=_parse_optional_float, metavar="FLOAT|none")
        else:
            kwargs["type"] = hint
            if "choices" in f.metadata:
                kwargs["choices"] = f.metadata["choices"]
        group.add_argument(flag, **kwargs)


def config_from_args(args: argparse.Namespace, base: TrainConfig) -> TrainConfig:
    """``base`` with every field the user set on the command line replaced (validated)."""
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    given = {k: v for k, v in vars(args).items() if k in names}
    return dataclasses.replace(base, **given)
