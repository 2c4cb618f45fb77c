"""Compact, releasable policy weights: the actor and encoder of a checkpoint in float16.

A training checkpoint holds everything a resume needs (critic, targets, optimiser moments, RNG
states): about 10x what acting needs. :func:`export_weights` keeps the two networks that act
(the encoder and the actor, float tensors stored as float16), the full training config and
the evaluation the weights are released for (backend, scenario, episodes, first seed,
variation), so that one command reproduces that evaluation::

    python -m agents.export --sweep benchmarks/results/cpu      # best seed of each method
    python -m agents.evaluate --checkpoint benchmarks/results/cpu/weights/DRQ-CMA.pt

``agents.evaluate`` takes a weights file wherever it takes a checkpoint; its recorded
evaluation is the default of every flag not given. A weights file is a ``torch.save`` zip
archive like a checkpoint and is verified the same way on load (the CRC-32 of every member,
then finite weights), so a changed or truncated file is refused naming it. Acting from the
float16 weights (upcast to float32) matches the checkpoint's actions within float16 rounding
(``tests/test_agent_export.py`` measures it).
"""

from __future__ import annotations

import argparse
import io
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "WEIGHTS_FORMAT",
    "WEIGHTS_VERSION",
    "best_runs",
    "export_sweep",
    "export_weights",
    "is_weights_file",
    "load_weights",
    "load_weights_agent",
    "main",
]

WEIGHTS_FORMAT = "tactile-drq-sac-weights"
WEIGHTS_VERSION = 1
#: The evaluation keys a weights file records, and the ``agents.evaluate`` flag each sets.
EVALUATION_KEYS: tuple[str, ...] = ("backend", "scenario", "episodes", "seed", "variation")


def _half(state: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Float tensors as float16 (others as they are); refuses values float16 cannot hold."""
    import torch

    out: dict[str, Any] = {}
    for name, tensor in state.items():
        if isinstance(tensor, torch.Tensor) and tensor.is_floating_point():
            half = tensor.detach().to("cpu", torch.float16)
            if not bool(torch.isfinite(half).all()):
                raise ValueError(
                    f"{where}.{name} does not fit float16 (|value| <= 65504): cannot export"
                )
            out[name] = half
        else:
            out[name] = tensor
    return out


def export_weights(
    checkpoint: str | os.PathLike[str],
    out: str | os.PathLike[str],
    evaluation: Mapping[str, Any] | None = None,
    source: Mapping[str, Any] | None = None,
) -> Path:
    """Write the encoder and actor of ``checkpoint`` as float16 to ``out`` (atomically).

    ``evaluation``: the evaluation the weights reproduce, keys of :data:`EVALUATION_KEYS`
    (missing ones: the training scenario and backend, 20 episodes from seed 10,000, no
    variation). ``source``: free-form provenance (run id, seed, the table's success rate).
    """
    import torch

    from agents.checkpoint import load_checkpoint
    from tactile_core.base.atomic import atomic_write_bytes

    ckpt = load_checkpoint(checkpoint)
    config = dict(ckpt["config"])
    unknown = sorted(set(evaluation or {}) - set(EVALUATION_KEYS))
    if unknown:
        raise ValueError(f"evaluation: unknown keys {unknown}; valid: {', '.join(EVALUATION_KEYS)}")
    row = {
        "backend": config["backend"],
        "scenario": config["scenario"],
        "episodes": 20,
        "seed": 10_000,
        "variation": None,
        **(evaluation or {}),
    }
    payload = {
        "format": WEIGHTS_FORMAT,
        "version": WEIGHTS_VERSION,
        "encoder": ckpt["encoder"],
        # JSON text: readable with any zip tool, and plain data for weights_only loading.
        "config_json": json.dumps(config, sort_keys=True),
        "evaluation_json": json.dumps(row, sort_keys=True),
        "source_json": json.dumps(
            {"checkpoint": str(checkpoint), **(source or {})}, sort_keys=True, default=str
        ),
        "encoder_state": _half(ckpt["agent"]["encoder"], "encoder"),
        "actor_state": _half(ckpt["agent"]["actor"], "actor"),
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buffer.getvalue())
    return path


def is_weights_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a zip archive holding an exported weights file (cheap: reads the
    archive's member names, not its tensors)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            # torch.save stores the pickled dict as <root>/data.pkl; its keys are in it.
            names = [n for n in archive.namelist() if n.endswith("data.pkl")]
            return bool(names) and WEIGHTS_FORMAT.encode() in archive.read(names[0])
    except (OSError, zipfile.BadZipFile, ValueError):
        return False


def load_weights(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load and verify a weights file: ``{"encoder", "config", "evaluation", "source",
    "encoder_state", "actor_state"}`` with float32 tensors.

    Raises:
        ValueError: missing, damaged (a stored CRC-32 does not match), unreadable, not a
            weights file, from another format version, or holding non-finite weights.
    """
    import torch

    from agents.checkpoint import _verify_archive  # the checkpoints' CRC check, reused

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"weights file {path} does not exist")
    raw = path.read_bytes()  # read once: the bytes checked are the bytes loaded
    _verify_archive(path, raw)
    try:
        data = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, foreign pickle, random bytes...
        raise ValueError(f"{path} is not a readable weights file: {type(exc).__name__}") from exc
    if not isinstance(data, dict) or data.get("format") != WEIGHTS_FORMAT:
        raise ValueError(f"{path} is not an exported weights file (no '{WEIGHTS_FORMAT}' tag)")
    if data.get("version") != WEIGHTS_VERSION:
        raise ValueError(
            f"{path} has weights format version {data.get('version')!r}; this code reads "
            f"version {WEIGHTS_VERSION}"
        )
    out: dict[str, Any] = {
        "encoder": data["encoder"],
        "config": json.loads(data["config_json"]),
        "evaluation": json.loads(data["evaluation_json"]),
        "source": json.loads(data["source_json"]),
    }
    for key in ("encoder_state", "actor_state"):
        state = {}
        for name, tensor in data[key].items():
            if tensor.is_floating_point():
                tensor = tensor.float()
                if not bool(torch.isfinite(tensor).all()):
                    raise ValueError(f"weights file {path} holds non-finite {key}.{name}")
            state[name] = tensor
        out[key] = state
    return out


def load_weights_agent(
    weights: str | os.PathLike[str] | Mapping[str, Any], env: Any, device: str = "cpu"
) -> Any:
    """A :class:`agents.drq_sac.DrQSACAgent` for ``env`` that acts with the exported encoder
    and actor (its critic is untrained: for acting and evaluation only)."""
    from agents.config import TrainConfig
    from agents.drq_sac import DrQSACAgent

    data = load_weights(weights) if not isinstance(weights, Mapping) else weights
    config = TrainConfig.from_dict({**data["config"], "device": device})
    agent = DrQSACAgent(env.observation_space, env.action_space, config)
    try:
        agent.encoder.load_state_dict(data["encoder_state"])
        agent.actor.load_state_dict(data["actor_state"])
    except RuntimeError as exc:
        raise ValueError(f"weights do not match this agent's networks: {exc}") from exc
    return agent


def best_runs(results: Mapping[str, Any], scenario: str = "basic") -> dict[str, dict[str, Any]]:
    """The best seed of each method in a grasp sweep's ``results.json`` content: the highest
    success rate on ``scenario`` on the training engine (ties: the mean success over every
    scenario there, then the lower seed). Each value: the run, its evaluation row and rates."""
    main_set = results["train_sets"][0]
    backend = results["train_backend"]
    runs = {r["id"]: r for r in results["runs"] if r.get("status") == "ok"}
    by_run: dict[str, list[dict[str, Any]]] = {}
    for ev in results["evaluations"]:
        if (
            ev.get("status") == "ok"
            and ev.get("train_id") in runs
            and ev.get("train_backend") == main_set
            and ev["backend"] == backend
        ):
            by_run.setdefault(ev["train_id"], []).append(ev)
    best: dict[str, dict[str, Any]] = {}
    for run_id, evs in by_run.items():
        row = next((e for e in evs if e["scenario"] == scenario), None)
        if row is None:
            continue
        run = runs[run_id]
        rate = float(row["summary"]["success_rate"])
        mean = sum(float(e["summary"]["success_rate"]) for e in evs) / len(evs)
        key = (rate, mean, -int(run["seed"]))
        current = best.get(run["method"])
        if current is None or key > current["key"]:
            best[run["method"]] = {"key": key, "run": run, "row": row, "mean_success": mean}
    return best


def export_sweep(
    results_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str] | None = None
) -> dict[str, Any]:
    """Export the best seed of each method of the sweep in ``results_dir`` to
    ``out_dir`` (default ``results_dir/weights``) as ``<method>.pt``, with ``manifest.json``
    (per method: file, bytes, seed, the row's settings and success rate)."""
    results_dir = Path(results_dir)
    results = json.loads((results_dir / "results.json").read_text())
    out = Path(out_dir) if out_dir is not None else results_dir / "weights"
    manifest: dict[str, Any] = {"sweep": str(results_dir), "methods": {}}
    for method, pick in sorted(best_runs(results).items()):
        run, row = pick["run"], pick["row"]
        evaluation = {
            "backend": row["backend"],
            "scenario": row["scenario"],
            "episodes": int(row["episodes"]),
            "seed": int(row["eval_seed"]),
            "variation": row.get("variation"),
        }
        source = {
            "run": run["id"],
            "seed": run["seed"],
            "success_rate": row["summary"]["success_rate"],
            "mean_success_all_scenarios": pick["mean_success"],
        }
        checkpoint = Path(run["checkpoint"])
        if not checkpoint.is_absolute() and not checkpoint.is_file():
            checkpoint = results_dir / checkpoint
        path = export_weights(checkpoint, out / f"{method}.pt", evaluation, source)
        manifest["methods"][method] = {
            "file": path.name,
            "bytes": path.stat().st_size,
            **source,
            "evaluation": evaluation,
            "command": f"python -m agents.evaluate --checkpoint {path}",
        }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """``python -m agents.export``: one checkpoint, or the best seed of each method of a
    sweep."""
    parser = argparse.ArgumentParser(prog="python -m agents.export", description=__doc__)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--sweep", help="grasp sweep results folder (holding results.json)")
    group.add_argument("--checkpoint", help="one training checkpoint.pt")
    parser.add_argument("--out", help="weights file (--checkpoint) or folder (--sweep)")
    args = parser.parse_args(argv)
    if args.sweep:
        manifest = export_sweep(args.sweep, args.out)
        for method, entry in manifest["methods"].items():
            print(f"{method}: {entry['file']} {entry['bytes'] / 1e6:.2f} MB, seed {entry['seed']}")
        return manifest
    if not args.out:
        parser.error("--checkpoint needs --out (the weights file to write)")
    path = export_weights(args.checkpoint, args.out)
    print(f"{path}: {path.stat().st_size / 1e6:.2f} MB")
    return {"file": str(path), "bytes": path.stat().st_size}


if __name__ == "__main__":
    main()
