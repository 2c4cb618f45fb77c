"""What the command lines share (``agents.train``, ``agents.evaluate``, ``benchmarks.grasp``):
one-line user errors and the checks that run before any slow work.

Every user error on a command line is one line on stderr, ``prog: error: ...``, and exit code
2, never a traceback. User errors reach the command lines as ``ValueError`` (specs and configs
validate themselves and name the field) or ``OSError`` (paths); :func:`user_errors` turns both
into that line. Anything else (``TypeError``, ``RuntimeError``...) is a bug and keeps its
traceback.

The ``check_*`` functions refuse a bad value with a ``ValueError`` naming the flag before an
env is built or a checkpoint is read (a misspelt backend should not cost a model load).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import re
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

__all__ = [
    "USER_ERRORS",
    "ArgumentParser",
    "check_checkpoint_path",
    "check_device",
    "check_encoder_kwargs",
    "check_env",
    "check_writable_dir",
    "int_at_least",
    "one_line",
    "simulation_errors",
    "user_errors",
]

#: Exceptions that mean "the input is wrong" rather than "the code is wrong".
USER_ERRORS: tuple[type[Exception], ...] = (ValueError, OSError)

#: Encoder constructor arguments the agent sets itself (from the env and TrainConfig fields).
AGENT_ENCODER_ARGS: dict[str, str] = {
    "seg_channels": "the vision observation's channels",
    "tactile_channels": "the tactile observation's channels",
    "image_size": "--image-size",
    "embed_dim": "--embed-dim",
}


def lazy_attributes(
    module: str, homes: Mapping[str, str], namespace: dict[str, Any]
) -> Callable[[str], Any]:
    """A module ``__getattr__`` (PEP 562) that imports ``name`` from the module
    ``homes[name]`` on first use and caches it in ``namespace`` (the module's ``globals()``), so
    that ``import agents`` or ``python -m agents.train --help`` imports no torch until a name
    that needs it is used."""

    def __getattr__(name: str) -> Any:
        if name not in homes:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(homes[name]), name)
        namespace[name] = value  # later look-ups skip this function
        return value

    return __getattr__


def one_line(message: object) -> str:
    """``message`` with its lines joined, so that an error is always one line."""
    return " ".join(part.strip() for part in str(message).splitlines() if part.strip())


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line: ``prog: error: message``.

    (argparse prints the usage block first; a user who needs it has ``--help``.)
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see --help)\n")


@contextmanager
def user_errors(parser: argparse.ArgumentParser) -> Iterator[None]:
    """Turn a ``ValueError`` or ``OSError`` raised inside into ``parser.error`` (exit code 2)."""
    try:
        yield
    except USER_ERRORS as exc:
        text = one_line(exc) or type(exc).__name__
        if isinstance(exc, OSError) and not isinstance(exc, ValueError):
            text = f"{type(exc).__name__}: {text}"
        parser.error(text)


@contextmanager
def simulation_errors(parser: argparse.ArgumentParser) -> Iterator[None]:
    """Turn a :class:`tactile_core.SimulationError` raised inside (an engine that failed while
    an episode started, after the fault contract could not contain it) into one line on
    stderr and exit code 1: the run stops, its input was not wrong."""
    try:
        yield
    except RuntimeError as exc:
        # Looked up, not imported: a process that never imported tactile_core cannot have
        # raised its SimulationError, and importing it here would slow every command line.
        backend = sys.modules.get("tactile_core.physics.backend")
        if backend is None or not isinstance(exc, backend.SimulationError):
            raise
        parser.exit(1, f"{parser.prog}: error: simulation failed: {one_line(exc)}\n")


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
        return value

    parse.__name__ = f"integer >= {low}"  # argparse names the type in some messages
    return parse


def check_writable_dir(path: str | Path, flag: str = "--out") -> Path:
    """Create ``path`` (and its parents) and prove that a file can be written in it."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder, prefix=".write-check-"):
            pass
    except OSError as exc:
        raise ValueError(
            f"{flag} {str(path)!r} is not a writable folder: {exc.strerror or exc}"
        ) from exc
    return folder


def check_checkpoint_path(path: str | Path, flag: str) -> Path:
    """``path`` names an existing file (a directory or a missing path is refused naming
    ``flag``), checked before torch is imported to read it."""
    checkpoint = Path(path)
    if checkpoint.is_dir():
        raise ValueError(f"{flag}: checkpoint {checkpoint} is a directory, not a checkpoint file")
    if not checkpoint.is_file():
        raise ValueError(f"{flag}: checkpoint {checkpoint} does not exist")
    return checkpoint


def check_device(device: str, flag: str = "--device") -> None:
    """``auto``, ``cpu``, or a CUDA device that this machine has."""
    if device in ("auto", "cpu"):
        return
    match = re.fullmatch(r"cuda(?::(\d+))?", device)
    if match is None:
        raise ValueError(f"{flag} {device!r} is not one of auto, cpu, cuda, cuda:N")
    import torch

    if not torch.cuda.is_available():
        why = "torch was built without CUDA" if torch.version.cuda is None else "no GPU is visible"
        raise ValueError(f"{flag} {device!r}: CUDA is not available ({why}); use cpu or auto")
    index, count = int(match.group(1) or 0), torch.cuda.device_count()
    if index >= count:
        raise ValueError(f"{flag} {device!r}: this machine has {count} CUDA device(s)")


def check_env(env_id: str, env_module: str, make_kwargs: Mapping[str, Any]) -> None:
    """The env can be made: its module imports, ``env_id`` is registered, every keyword is one
    that ``gymnasium.make`` or the env takes, and, for ``TactileGrasp-v0``, the backend,
    scenario, object, robot and sensor names are registered ones."""
    import gymnasium as gym

    if env_module:
        try:
            importlib.import_module(env_module)
        except ImportError as exc:
            raise ValueError(f"--env-module {env_module!r} cannot be imported: {exc}") from exc
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as exc:
        raise ValueError(f"--env-id {env_id!r} is not a registered env: {exc}") from exc
    _check_env_keywords(spec, make_kwargs)
    if isinstance(spec.entry_point, str) and spec.entry_point.startswith("tactile_core."):
        _check_tactile_names({**spec.kwargs, **make_kwargs})


def _check_env_keywords(spec: Any, make_kwargs: Mapping[str, Any]) -> None:
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    try:
        creator = (
            load_env_creator(spec.entry_point)
            if isinstance(spec.entry_point, str)
            else spec.entry_point
        )
        params = inspect.signature(creator).parameters.values()
    except (ImportError, AttributeError, TypeError, ValueError):
        return  # gymnasium.make reports what is wrong with the entry point itself
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return
    make_params = inspect.signature(gym.make).parameters.values()
    allowed = {p.name for p in params} | {
        p.name for p in make_params if p.kind is not inspect.Parameter.VAR_KEYWORD
    }
    allowed -= {"self", "id"}
    unknown = sorted(set(make_kwargs) - allowed)
    if unknown and isinstance(spec.entry_point, str) and spec.entry_point.startswith("tactile_"):
        from tactile_core.envs.grasp_env import upgrade_env_kwargs

        upgraded, notes = upgrade_env_kwargs(make_kwargs)
        if notes:  # a replaced keyword: show the JSON of the sensors= that replaces it
            old = [k for k in unknown if k not in upgraded]
            new = json.dumps({"sensors": upgraded["sensors"]})
            raise ValueError(
                f"--env-kwargs: {', '.join(old)} {'was' if len(old) == 1 else 'were'} "
                f"replaced by sensors: pass {new} in --env-kwargs instead"
            )
    if unknown:
        raise ValueError(
            f"--env-kwargs: {spec.id} takes no argument {', '.join(map(repr, unknown))}; "
            f"valid names: {', '.join(sorted(allowed))}"
        )


def _check_tactile_names(kwargs: Mapping[str, Any]) -> None:
    import tactile_core as tc
    from tactile_core.base.validation import require_choice
    from tactile_core.sensors import sensor_spec

    if "backend" in kwargs:
        require_choice("backend", kwargs["backend"], tc.backend_names())
    if "scenario" in kwargs:
        tc.SCENARIOS.get(kwargs["scenario"])
    if kwargs.get("object") is not None:
        tc.get_object(kwargs["object"])
    if "robot" in kwargs:
        tc.get_robot(kwargs["robot"])
    sensors = kwargs.get("sensors")
    if isinstance(sensors, list | tuple):
        for item in sensors:
            sensor_spec(item)


def check_encoder_kwargs(encoder: str, kwargs: Mapping[str, Any]) -> None:
    """Every ``--encoder-kwargs`` key is a constructor argument of ``encoder`` that the agent
    does not set itself."""
    if not kwargs:
        return  # nothing to check: no reason to import the encoders (and torch)
    from encoders.registry import ENCODERS, encoder_class

    for key in kwargs:
        if key in AGENT_ENCODER_ARGS:
            raise ValueError(
                f"--encoder-kwargs: {key!r} is set by the agent (from "
                f"{AGENT_ENCODER_ARGS[key]}), not through encoder_kwargs"
            )
    cls = encoder_class(encoder) if encoder in ENCODERS else None
    accepted = _keyword_names(cls) if cls is not None else None
    if accepted is None:
        return  # unknown encoder (TrainConfig refuses it) or one taking **kwargs all the way
    accepted -= set(AGENT_ENCODER_ARGS)
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ValueError(
            f"--encoder-kwargs: encoder {encoder!r} takes no argument "
            f"{', '.join(map(repr, unknown))}; valid names: {', '.join(sorted(accepted))}"
        )


def _keyword_names(cls: type) -> set[str] | None:
    """The keyword arguments ``cls(...)`` accepts, following ``**kwargs`` passed up the MRO;
    None when the chain ends in a ``**kwargs`` that takes anything."""
    names: set[str] = set()
    keyword_kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = list(inspect.signature(init).parameters.values())[1:]  # drop self
        names |= {p.name for p in params if p.kind in keyword_kinds}
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
            return names
    return None
