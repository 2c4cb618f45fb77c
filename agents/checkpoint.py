"""Safe, atomic checkpoints and process-wide RNG state capture.

A checkpoint is a ``torch.save`` of a dict holding only tensors and plain containers of
primitives, so it loads with ``torch.load(..., weights_only=True)`` (no arbitrary unpickling).
Files are written with :func:`tactile_core.base.atomic.atomic_write_bytes` (a temporary sibling,
fsync'ed, moved into place with ``os.replace``): a crash leaves either the old or the new file,
never a torn one, and a failed write (a full disk) raises ``OSError`` and leaves no temporary
file behind.

Loading verifies before it trusts: the archive's stored CRC-32 of every member (``torch.save``
writes a zip archive; ``torch.load`` itself does not check them) is checked before any tensor
is built, so a flipped byte anywhere in the weights is refused, naming the damaged member; the
agent's floating-point tensors must be finite. :func:`check_resume_state` checks the counters
and RNG states that a resume restores.
"""

from __future__ import annotations

import io
import os
import random
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "capture_rng_state",
    "check_resume_state",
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
    """Atomically write ``payload`` (plus format tags) to ``path``; returns the path.

    A failed write (``OSError``, e.g. a full disk) names the checkpoint, leaves the old file
    as it was and no temporary file behind; the replay file that ``payload["replay_file"]``
    names (written by the caller just before) is removed too, unless the old checkpoint uses
    it.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}
    # Imported here, not at the top: `import agents` stays free of tactile_core (trimesh...).
    from tactile_core.base.atomic import atomic_write_bytes

    # Serialised in memory first: torch's zip writer reports a failed write (ENOSPC) as a
    # RuntimeError with the errno lost, while a plain file write raises the OSError itself.
    buffer = io.BytesIO()
    torch.save(data, buffer)
    try:
        atomic_write_bytes(path, buffer.getvalue())
    except OSError as exc:
        _drop_orphan_replay(path, payload.get("replay_file"))
        raise OSError(exc.errno, f"cannot write checkpoint {path}: {exc.strerror or exc}") from exc
    except BaseException:
        _drop_orphan_replay(path, payload.get("replay_file"))
        raise
    return path


def _drop_orphan_replay(path: Path, replay_file: object) -> None:
    """After a failed checkpoint write, remove the replay file written for it (the caller
    writes it first), unless the checkpoint already on disk is the one that uses it."""
    if not isinstance(replay_file, str) or not replay_file:
        return
    if path.is_file():
        try:
            on_disk = torch.load(path, map_location="cpu", weights_only=True)
        except Exception:  # an unreadable old checkpoint cannot use the file either
            on_disk = None
        if isinstance(on_disk, dict) and on_disk.get("replay_file") == replay_file:
            return
    (path.parent / replay_file).unlink(missing_ok=True)


def load_checkpoint(
    path: str | os.PathLike[str],
    expected_encoder: str | None = None,
    map_location: str | torch.device = "cpu",
) -> dict[str, Any]:
    """Load and check a checkpoint written by :func:`save_checkpoint`.

    Raises:
        ValueError: the file is missing, a directory, damaged (a stored checksum does not
            match), unreadable, not one of our checkpoints, from a newer format version, holds
            non-finite agent weights, or (with ``expected_encoder``) made with another encoder.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"checkpoint {path} is a directory, not a checkpoint file")
    if not path.is_file():
        raise ValueError(f"checkpoint {path} does not exist")
    raw = path.read_bytes()  # read once: the bytes checked are the bytes loaded
    _verify_archive(path, raw)
    try:
        data = torch.load(io.BytesIO(raw), map_location=map_location, weights_only=True)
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
    for name, tensor in _float_tensors(data["agent"], "agent"):
        if not bool(torch.isfinite(tensor).all()):
            raise ValueError(
                f"checkpoint {path} holds non-finite weights ({name} has NaN or inf); "
                "it cannot act or train on"
            )
    return data


def _verify_archive(path: Path, raw: bytes) -> None:
    """Refuse a zip archive whose members do not match their stored CRC-32 (a flipped byte,
    a truncated copy); anything that is not a zip is left to ``torch.load`` to refuse."""
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError):
        return  # not a (whole) zip: torch.load refuses it as unreadable
    try:
        with archive:
            damaged = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, zlib.error) as exc:
        # A member whose header or data is cut or changed (a CRC mismatch is returned above).
        raise ValueError(
            f"checkpoint {path} is damaged (its zip archive does not verify): "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    if damaged is not None:
        raise ValueError(
            f"checkpoint {path} is damaged: member {damaged!r} does not match its stored "
            "checksum (a changed or truncated file); use another checkpoint"
        )


def _float_tensors(value: Any, name: str) -> Iterator[tuple[str, torch.Tensor]]:
    """Every floating-point tensor inside nested dicts and lists, with its key path."""
    if isinstance(value, torch.Tensor):
        if value.is_floating_point() or value.is_complex():
            yield name, value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _float_tensors(item, f"{name}[{key!r}]")
    elif isinstance(value, list | tuple):
        for index, item in enumerate(value):
            yield from _float_tensors(item, f"{name}[{index}]")


#: Integer counters a resume restores (``episodes_started`` and ``updates`` are optional).
RESUME_COUNTERS = ("step", "episode", "last_checkpoint_step")


def check_resume_state(data: dict[str, Any], path: str | os.PathLike[str]) -> None:
    """Refuse (``ValueError`` naming the checkpoint and the entry) counters or RNG states that
    a resume could not restore, before anything is built from them."""
    counters = data.get("counters")
    if not isinstance(counters, dict):
        raise ValueError(
            f"checkpoint {path}: 'counters' must be a dict, got {type(counters).__name__}"
        )
    for key in (*RESUME_COUNTERS, "episodes_started", "updates"):
        if key not in counters:
            if key in RESUME_COUNTERS:
                raise ValueError(
                    f"checkpoint {path}: counters lack {key!r} (needs {list(RESUME_COUNTERS)})"
                )
            continue
        value = counters[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(
                f"checkpoint {path}: counters[{key!r}] must be an int >= 0, got {value!r}"
            )
    rng = data.get("rng")
    if not isinstance(rng, dict):
        raise ValueError(f"checkpoint {path}: 'rng' must be a dict, got {type(rng).__name__}")
    for key in ("torch", "numpy", "python", "explore"):
        if key not in rng:
            raise ValueError(f"checkpoint {path}: rng lacks the {key!r} state")
        try:
            _try_rng_state(key, rng[key])
        except (TypeError, ValueError, KeyError, IndexError, RuntimeError) as exc:
            raise ValueError(
                f"checkpoint {path}: rng[{key!r}] is not a valid RNG state: "
                f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            ) from exc


def _try_rng_state(key: str, state: Any) -> None:
    """Restore ``state`` into a scratch generator of its kind (never the global ones)."""
    if key == "torch":
        reference = torch.get_rng_state()
        if not isinstance(state, torch.Tensor) or state.dtype != reference.dtype:
            raise TypeError(f"expected a {reference.dtype} tensor, got {type(state).__name__}")
        if state.shape != reference.shape:
            raise ValueError(f"expected shape {tuple(reference.shape)}, got {tuple(state.shape)}")
        torch.Generator().set_state(state)
    elif key == "numpy":
        kind, keys, pos, has_gauss, cached = state
        np.random.RandomState().set_state(
            (kind, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached)
        )
    elif key == "python":
        py_version, py_state, py_gauss = state
        random.Random().setstate((py_version, tuple(py_state), py_gauss))
    else:  # the exploration generator's bit-generator state (a dict)
        np.random.default_rng().bit_generator.state = state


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
