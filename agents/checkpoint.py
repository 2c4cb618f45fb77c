"""Safe, atomic checkpoints and process-wide RNG state capture.

A checkpoint is a ``torch.save`` of a dict holding only tensors and plain containers of
primitives, so it loads with ``torch.load(..., weights_only=True)`` (no arbitrary unpickling).
Files are written with :func:`tactile_core.atomic.atomic_write` (a temporary sibling, fsync'ed,
moved into place with ``os.replace``): a crash leaves either the old or the new file, never a
torn one.
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "capture_rng_state",
    "load_checkpoint",
    "restore_rng_state",
    "save_checkpoint",
]

CHECKPOINT_FORMAT = "tactile-drq-sac"
#: 2: encoders flatten their last feature map in (row, column, channel) order
#: (:func:`encoders.base.flatten_features`); version-1 heads expect another order.
CHECKPOINT_VERSION = 2
_REQUIRED = ("format", "version", "encoder", "config", "agent", "counters", "rng")


def save_checkpoint(path: str | os.PathLike[str], payload: dict[str, Any]) -> Path:
    """Atomically write ``payload`` (plus format tags) to ``path``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}
    # Imported here, not at the top: `import agents` stays free of tactile_core (trimesh...).
    from tactile_core.atomic import atomic_write

    with atomic_write(path) as fh:
        torch.save(data, fh)
    return path


def load_checkpoint(
    path: str | os.PathLike[str],
    expected_encoder: str | None = None,
    map_location: str | torch.device = "cpu",
) -> dict[str, Any]:
    """Load and check a checkpoint written by :func:`save_checkpoint`.

    Raises:
        ValueError: the file is missing, unreadable, not one of our checkpoints, from a newer
            format version, or (with ``expected_encoder``) made with another encoder.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # truncated zip, pickle of foreign objects, random bytes...
        raise ValueError(
            f"{path} is not a readable DrQ-SAC checkpoint (corrupt or foreign file): "
            f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        ) from exc
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a DrQ-SAC checkpoint (no '{CHECKPOINT_FORMAT}' tag)")
    if data.get("version") != CHECKPOINT_VERSION:
        why = (
            " (version 1 encoders flattened features in another order: retrain)"
            if data.get("version") == 1
            else ""
        )
        raise ValueError(
            f"{path} has checkpoint format version {data.get('version')!r}; this code reads "
            f"version {CHECKPOINT_VERSION}{why}"
        )
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise ValueError(f"{path} is an incomplete checkpoint: missing {missing}")
    if expected_encoder is not None and data["encoder"] != expected_encoder:
        raise ValueError(
            f"{path} was trained with encoder {data['encoder']!r}, but encoder "
            f"{expected_encoder!r} was requested"
        )
    return data


def capture_rng_state() -> dict[str, Any]:
    """Global torch / numpy / python RNG states as tensors, lists and ints."""
    # The legacy global numpy RNG is captured because third-party code may still draw from it.
    # legacy=True (the default) gives the MT19937 tuple; the stubs' default overload says dict.
    legacy_state = cast(
        "tuple[str, np.ndarray, int, int, float]",
        np.random.get_state(),  # noqa: NPY002
    )
    kind, keys, pos, has_gauss, cached = legacy_state
    py_version, py_state, py_gauss = random.getstate()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": [str(kind), keys.tolist(), int(pos), int(has_gauss), float(cached)],
        "python": [int(py_version), list(py_state), py_gauss],
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict[str, Any]) -> None:
    """Inverse of :func:`capture_rng_state`."""
    torch.set_rng_state(state["torch"])
    kind, keys, pos, has_gauss, cached = state["numpy"]
    legacy = (kind, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached)
    np.random.set_state(legacy)  # noqa: NPY002
    py_version, py_state, py_gauss = state["python"]
    random.setstate((py_version, tuple(py_state), py_gauss))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
