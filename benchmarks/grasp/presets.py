"""Sweep presets of the grasp benchmark: which methods, seeds, sizes and budgets.

- ``smoke``: every stage of the pipeline in minutes on a 2-core CPU (used by ``.ci/run``); the
  policies are barely trained and the numbers mean nothing beyond "it runs".
- ``cpu``: all methods, three seeds, 4,000 updates each with the exploration settings of the
  ``cpu-explore`` training preset, trained on ``basic`` and evaluated on ``basic``,
  ``random_move``, ``more_objects`` and ``varied``, both with per-trial variation, beside the
  ``scripted`` and ``blind`` baselines; sized (from measured costs, below) to finish in at most
  150 minutes on a 2-core CPU.
- ``transfer``: EF trained with the ``cpu`` preset's settings on each of SAPIEN, PyBullet and
  MuJoCo, three seeds, each policy evaluated with 20 trials of ``basic`` and ``varied`` on
  every engine beside the ``scripted`` and ``blind`` baselines: the three-engine transfer
  table. Its SAPIEN runs are the ``cpu`` sweep's (same config): ``--reuse`` takes them from a
  ``cpu`` results folder.
- ``paper``: the paper's settings (128x128, batch 216, 20k random steps): meant for a GPU.

Costs behind the ``cpu`` and ``transfer`` sizes, measured on this 2-core machine (CPU seconds
of one thread, so a busy machine does not inflate them; with the sweep's two single-thread
workers alone on the two cores, wall time is about CPU time):

- one update at the ``cpu`` preset's networks (``cpu-explore``: hidden 256), batch 32, 64x64,
  fp32, 1 thread (``python benchmarks/bench_agent.py --image-size 64 --batch-size 32
  --updates 10 --rounds 3 --warmup 3 --encoders csca,ef,lf,so --sb3-extractors ""
  --threads 1 --precisions fp32 --train-preset cpu-explore``, median updates/CPU-s, 2026-12-24):
  CSCA 0.262 s, EF 0.121 s, LF 0.202 s, SO 0.109 s;
- one env step at 64x64, resets included, with a learned policy acting: SAPIEN about 22 ms
  (the EF pilot below: its 584 CPU-s less its 4,000 updates, over its 4,500 steps; its
  evaluation, 20 ``basic`` trials with ``variation="trial"``, took 29 CPU-s, 1.45 s an
  episode), PyBullet 122 ms, MuJoCo about 30 ms (1.35x SAPIEN's, docs/mujoco.md).

Pilot (2026-12-24, ``cpu`` preset's training job DRQ-EF seed 0, SAPIEN, on the shared machine,
nice 5): 3,452 s wall, 584 s CPU; evaluated on ``basic`` with ``variation="trial"``, 20 trials:
12 successes (box 5/10, cylinder 7/10, the rest broken); with no variation box 0/10 (broken),
cylinder 10/10; its last 20 training episodes (sampled actions) 95% successes. Seed 1 (three
runs at once, nice 5, 638-668 s CPU each): this preset 17/20 (box 7/10); with a final cap of
0.01 14/20 (box dropped 6/10); trained with ``env_kwargs={"variation": "trial"}`` 18/20 (box
8/10, and 38 of 50 box trials over its last five checkpoints against 19 without it). Seed 0's
failures under ``trial`` variation all came in the grasp phase, closing past contact at pose
offsets it had never trained on, so the preset trains with ``env_kwargs={"variation": "trial"}``,
the variation it is evaluated with (one seed of evidence; its cost is the same;
docs/training.md, "Piloting the ``cpu`` preset's training settings").

``cpu`` (core-seconds; 2 cores give 150 min = 18,000):

- training, per seed, U = 4,000 updates and 4,500 env steps (500 random) on SAPIEN:
  U x (0.262 + 0.202 + 0.109) + 3 x 4,500 x 0.022 + 584 (EF, measured) = 2,292 + 297 + 584
  = 3,173; three seeds 9,519;
- evaluation, 14 policies (4 methods x 3 seeds, scripted, blind), 4 scenarios: 20 trials on
  SAPIEN 14 x 4 x 20 x 1.45 = 1,624; 5 cross-engine trials of at most 64 steps on PyBullet
  14 x 4 x 5 x 64 x 0.122 = 2,186 and on MuJoCo 14 x 4 x 5 x 64 x 0.030 = 538 (the sweep
  evaluates on every registered engine unless ``--eval-backends`` says less);
- total 13,867 core-s = 116 min on 2 cores; the 34 min left absorb the last job's tail (12
  runs on 2 workers, longest first: a CMA run is about 19 min), process start-up, checkpoints
  and a busier machine. If a machine is slower, ``env_steps_per_update=2`` (2,000 updates a
  run) saves about 4,200 core-s; it was not piloted.

Measured (2026-12-24, the committed ``benchmarks/results/cpu``): 2:13:19 wall, 15,426 CPU-s;
training 97 min wall (CMA runs 1,317-1,345 s, LF 1,031-1,161 s, EF 593-699 s, SO 679-732 s),
evaluation 36 min wall (PyBullet's cross-engine trials the longest).

``transfer`` (core-seconds; U = 4,000 updates of EF, 0.121 s each, and 4,500 env steps a run):
training 3 x (584 + 4,500 x (0.065 - 0.022)) = 2,333 on PyBullet (0.065 s: its env step while
training, from a 120-step pilot run) and 3 x (584 + 4,500 x (0.030 - 0.022)) = 1,860 on
MuJoCo, the SAPIEN runs 1,752 unless reused; evaluation of 11 policies (3 trained sets x 3
seeds, two baselines) x 20 trials on SAPIEN, PyBullet and MuJoCo, about 11 x 20 x (1.45 + 7.8
+ 2.0) = 2,475 per scenario, twice that for ``basic`` and ``varied``; total about 9,100 core-s
(76 min on 2 cores), 10,900 with the SAPIEN runs. Only EF, to fit a 2-core CPU: adding DRQ-CMA
roughly triples the training. The ``sapien,pybullet`` mix (episodes alternating) is one
``train_sets`` entry away.

Measured (2026-12-24, the committed ``benchmarks/results/transfer``, SAPIEN runs and their
SAPIEN evaluations reused from ``benchmarks/results/cpu``'s sweep): training 3,652 CPU-s on
PyBullet (runs of 1,169-1,290 s: its env step while a learned policy acts is dearer than the
pilot's) and 1,882 on MuJoCo (608-639 s); ``basic`` evaluated in 2,951 s summed over its jobs;
78 min wall for those. ``varied`` (added afterwards, the same command again): 28 evaluation
jobs, 2,860 s summed, 25 min wall; 103 min wall in all.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from tactile_core.base.validation import require_choice, require_int_range, require_positive
from tactile_core.scene.variation import VARIATIONS
from tactile_core.sensors.gel_depth import GEL_MODELS

METHODS: dict[str, str] = {"DRQ-CMA": "csca", "DRQ-EF": "ef", "DRQ-LF": "lf", "DRQ-SO": "so"}
"""Paper name -> encoder registry name."""
BASELINE = "scripted"
BASELINES: tuple[str, ...] = (BASELINE, "blind")
"""The untrained policies evaluated beside the methods: the scripted tactile baseline, and the
blind one (proprio only, closing to the jaw travel fitted on the training objects and engine
by ``python -m benchmarks.blind_fit``)."""
DEFAULT_JOB_TIMEOUT_S = 3 * 3600.0
"""A job's wall-time limit unless its preset sets one: three times the longest job of the
``cpu`` preset (a DRQ-CMA training run, about an hour on a busy 2-core CPU)."""


CPU_TRAIN_OVERRIDES: dict[str, Any] = {
    "total_steps": 4_500,
    "random_steps": 500,
    "batch_size": 32,
    "eval_every": 0,
    "log_every": 100,
    "checkpoint_every": 500,
    # Pinned: the costs in the module docstring were measured in fp32 ("auto" would train in
    # bf16 where the CPU has it natively, and a sweep's numbers would depend on the machine).
    "precision": "fp32",
    # Trained on the pose offsets it is evaluated on (the pilots in the module docstring: the
    # nominal pose alone taught one squeeze that broke the box at unseen offsets).
    "env_kwargs": {"variation": "trial"},
}
"""The ``cpu`` preset's TrainConfig overrides (on ``cpu-explore``), shared by ``transfer`` so
that its SAPIEN row is the same training as the ``cpu`` sweep's."""


@dataclass(frozen=True)
class SweepPreset:
    name: str
    train_preset: str
    """Base :mod:`agents` preset of every training run."""
    backend: str = "pybullet"
    """Backend that training runs on (the command line's ``--backend`` overrides it)."""
    train_overrides: dict[str, Any] = field(default_factory=dict)
    """TrainConfig fields set on top of ``train_preset``."""
    methods: tuple[str, ...] = tuple(METHODS)
    seeds: tuple[int, ...] = (0, 1)
    scenarios: tuple[str, ...] = ("basic", "random_move", "more_objects")
    eval_episodes: int = 20
    """Trials per (policy, backend, scenario)."""
    cross_engine_episodes: int | None = None
    """Trials on the other engines (None: eval_episodes)."""
    workers: int = 2
    """Local worker processes (or concurrent Ray tasks)."""
    video: bool = True
    """Record one evaluation episode per method as a GIF."""
    eval_variation: str | None = None
    """Per-trial variation of every evaluation episode: a level of
    :data:`tactile_core.scene.variation.VARIATIONS` (``"trial"``), or None (the paper's
    episodes)."""
    train_sets: tuple[str, ...] = ()
    """More training sets beside the training backend, for the transfer table (trained on X,
    evaluated on Y): each a backend name or a comma-separated mix (``"sapien,pybullet"``:
    episodes alternate between the engines, ``TrainConfig.backends``)."""
    train_set_methods: tuple[str, ...] | None = None
    """Methods trained on ``train_sets`` (None: every method)."""
    train_set_scenarios: tuple[str, ...] = ("basic",)
    """Scenarios the policies of ``train_sets`` are evaluated on (the transfer table's)."""
    job_timeout_s: float | None = DEFAULT_JOB_TIMEOUT_S
    """Wall-time limit of one job in seconds (None: none). A job past it is killed, recorded
    as failed with the reason, and the sweep goes on (a training run resumes from its last
    checkpoint when the sweep is run again). The command line's ``--job-timeout-s`` overrides
    it."""
    plumbing_check: bool = False
    """A run whose numbers mean nothing beyond "it runs": results.md says so in a banner."""
    gel_model: str = "indentation"
    """The env's ``gel_model`` in training and evaluation (its ``tactile`` image and reward):
    ``"indentation"``, or ``"proximity"`` (the paper's, that of every sweep before #15)."""

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ValueError(f"unknown methods {unknown}; valid names: {', '.join(METHODS)}")
        if not self.seeds:
            raise ValueError("seeds must name at least one seed")
        require_int_range("eval_episodes", self.eval_episodes, 1)
        require_int_range("workers", self.workers, 1)
        if self.job_timeout_s is not None:
            require_positive("job_timeout_s", self.job_timeout_s)
        require_choice("gel_model", self.gel_model, GEL_MODELS)
        if "gel_model" in dict(self.train_overrides).get("env_kwargs", {}):
            # Evaluation reads the preset's field: one set here alone would train on another image.
            raise ValueError(
                "train_overrides['env_kwargs']['gel_model']: set SweepPreset.gel_model instead "
                "(it applies to training and evaluation alike)"
            )
        if self.eval_variation is not None and self.eval_variation not in VARIATIONS:
            raise ValueError(
                f"unknown eval_variation {self.eval_variation!r}; valid names: "
                f"{', '.join(VARIATIONS.names())} (or None)"
            )
        for i, train_set in enumerate(self.train_sets):
            if not isinstance(train_set, str) or not all(train_set.split(",")):
                raise ValueError(
                    f"train_sets[{i}] must be a backend name or a comma-separated list of "
                    f"them, got {train_set!r}"
                )
        unknown = [m for m in self.train_set_methods or () if m not in self.methods]
        if unknown:
            raise ValueError(
                f"train_set_methods {unknown} are not in methods; valid names: "
                f"{', '.join(self.methods)}"
            )


PRESETS: dict[str, SweepPreset] = {
    "smoke": SweepPreset(
        name="smoke",
        train_preset="cpu-tiny",
        train_overrides={
            "total_steps": 160,
            "random_steps": 96,
            "batch_size": 16,
            "eval_every": 0,
            "log_every": 16,
            "checkpoint_every": 80,
            "save_replay": False,
        },
        seeds=(0,),
        # One trial per cell: a plumbing check needs every cell filled, not a rate (two trials
        # on PyBullet took half of the job's evaluation time).
        eval_episodes=1,
        cross_engine_episodes=1,
        # Its jobs take 1-4 min on a busy 2-core CPU: a job still running at 20 is stuck.
        job_timeout_s=1200.0,
        plumbing_check=True,
    ),
    # Sized in the module docstring: 3 seeds x 4 methods x 4,000 updates on SAPIEN (4x
    # cheaper per step than PyBullet), 20 varied trials per scenario, ~116 of 150 min.
    "cpu": SweepPreset(
        name="cpu",
        # cpu-small plus the exploration for narrow success windows (docs/training.md): the
        # actor's sigma capped from 0.3 to 0.03 by env step 1,500, target entropy -3, warm-up
        # actions held for 8 steps. The cap's end step stays the measured 1,500 (not scaled
        # with the budget): the 3,000 steps after it refine the squeeze at the final cap.
        train_preset="cpu-explore",
        backend="sapien",
        train_overrides=CPU_TRAIN_OVERRIDES,
        seeds=(0, 1, 2),
        scenarios=("basic", "random_move", "more_objects", "varied"),
        eval_episodes=20,
        cross_engine_episodes=5,
        eval_variation="trial",
    ),
    # Trained on X, evaluated on Y, for each of the three engines: the "cpu" preset's training
    # (EF, the cheapest fusion method to train and the best on the cpu sweep) on SAPIEN, PyBullet
    # and MuJoCo, each evaluated with 20 trials of basic and varied on every engine. Sized and
    # measured in the module docstring (103 min with the SAPIEN runs reused).
    "transfer": SweepPreset(
        name="transfer",
        train_preset="cpu-explore",
        backend="sapien",
        train_overrides=CPU_TRAIN_OVERRIDES,
        methods=("DRQ-EF",),
        seeds=(0, 1, 2),
        # basic, where a blind policy succeeds, and varied, where sensing is needed.
        scenarios=("basic", "varied"),
        eval_episodes=20,
        eval_variation="trial",
        train_sets=("pybullet", "mujoco"),
        train_set_scenarios=("basic", "varied"),
    ),
    "paper": SweepPreset(
        name="paper",
        train_preset="paper",
        train_overrides={"eval_every": 0},
        seeds=(0, 1, 2),
        eval_episodes=20,
        workers=1,
        job_timeout_s=48 * 3600.0,  # 20k random steps then 500k updates at 128x128 on a GPU
    ),
}


def get_sweep_preset(name: str) -> SweepPreset:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid names: {', '.join(sorted(PRESETS))}")
    return PRESETS[name]
