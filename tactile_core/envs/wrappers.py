"""Gymnasium wrappers that fit the ``TactileGrasp-v0`` observations to other libraries' conventions.

:class:`SB3ImageObservation` is the Stable-Baselines3 route. SB3's ``MultiInputPolicy`` gives a
``Dict`` key a CNN (``NatureCNN``) only when its space is an SB3 image
(``stable_baselines3.common.preprocessing.is_image_space``: a 3-D ``uint8`` Box bounded by
exactly 0 and 255). The env's segmentation (labels in [0, 2]) and its float tactile image are
not, so without this wrapper SB3 flattens both into one MLP input: at 64 px an 8,199-d vector
and a 10.8 M-parameter SAC. With it every image key gets a NatureCNN (3.0 M parameters).

>>> import gymnasium as gym, tactile_core  # doctest: +SKIP
>>> from tactile_core.envs.wrappers import SB3ImageObservation  # doctest: +SKIP
>>> env = SB3ImageObservation(gym.make("TactileGrasp-v0", image_size=64))  # doctest: +SKIP
>>> SAC("MultiInputPolicy", env, buffer_size=10_000)  # doctest: +SKIP

Engine-free: gymnasium and numpy only (SB3 is not imported).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

__all__ = ["ImageMapping", "SB3ImageObservation", "image_keys_of"]

UINT8_MAX = 255


def _is_channel_first_image(shape: tuple[int, ...]) -> bool:
    """``(C, H, W)`` with the channel axis the smallest (SB3's own channel-first test), or a
    frame stack ``(k, C, H, W)`` of such images (gymnasium's ``FrameStackObservation``)."""
    if len(shape) not in (3, 4):
        return False
    c, h, w = shape[-3:]
    return c < h and c < w


def image_keys_of(space: spaces.Dict) -> tuple[str, ...]:
    """Keys of ``space`` that hold images, read from the space alone.

    An image is a Box whose last three axes are channel-first ``(C, H, W)`` with ``C`` smaller
    than ``H`` and ``W`` (every camera and pad image of :mod:`tactile_core.sensors`), with at most
    one leading frame-stack axis. The per-pad arrays ``(P, 16, 8, 3)`` of ``gel_markers`` and
    ``pad_pressure`` are not images by this rule, nor are 1-D vectors.
    """
    if not isinstance(space, spaces.Dict):
        raise ValueError(f"observation space must be a gymnasium Dict, got {type(space).__name__}")
    return tuple(
        key
        for key, sub in space.spaces.items()
        if isinstance(sub, spaces.Box) and _is_channel_first_image(sub.shape)
    )


@dataclass(frozen=True)
class ImageMapping:
    """How one image key becomes an SB3 image: ``uint8 = clip(round((x - low) * scale), 0, 255)``,
    reshaped to ``shape`` (a frame stack ``(k, C, H, W)`` folds into ``(k * C, H, W)``).

    Attributes:
        key: the observation key.
        low: the source value that maps to 0.
        scale: uint8 steps per source unit.
        exact: True for integer sources with ``scale`` an integer: ``(x - low) * scale`` is
            exact, so labels stay distinct (segmentation 0, 1, 2 -> 0, 127, 254).
        shape: the output shape ``(C, H, W)``, channel first.
    """

    key: str
    low: float
    scale: float
    exact: bool
    shape: tuple[int, int, int]

    def __post_init__(self) -> None:
        if not isinstance(self.key, str) or not self.key:
            raise ValueError(f"ImageMapping.key must be a non-empty str, got {self.key!r}")
        for name in ("low", "scale"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"ImageMapping.{name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"ImageMapping.{name} must be finite, got {value!r}")
        if self.scale <= 0:
            raise ValueError(f"ImageMapping.scale must be > 0, got {self.scale!r}")
        if not isinstance(self.exact, bool):
            raise ValueError(f"ImageMapping.exact must be a bool, got {self.exact!r}")
        if self.exact and self.scale != int(self.scale):
            raise ValueError(f"ImageMapping.scale must be an integer when exact, got {self.scale}")
        shape = self.shape
        if (
            not isinstance(shape, tuple)
            or len(shape) != 3
            or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in shape)
        ):
            raise ValueError(f"ImageMapping.shape must be 3 positive ints (C, H, W), got {shape!r}")

    @classmethod
    def from_space(cls, key: str, space: spaces.Space[Any]) -> ImageMapping:
        """The mapping of image ``key`` read from its space's dtype and bounds.

        * uint8 in [0, 255]: unchanged (``low`` 0, ``scale`` 1).
        * other integers (labels): ``low`` = the space's lowest bound, ``scale`` = 255 // span
          (span = highest - lowest bound), exact; a span above 255 is scaled by 255 / span and
          rounded.
        * floats: ``low`` and ``scale`` = 255 / (high - low) from the space's finite bounds (the
          gel-depth image in [0, 1] -> x * 255; depth in metres over its near..far range).

        An image's bounds are its space's lowest ``low`` and highest ``high``.
        """
        if not isinstance(space, spaces.Box) or not _is_channel_first_image(space.shape):
            raise ValueError(
                f"image_keys: {key!r} must be a channel-first image Box (C, H, W) or a frame "
                f"stack (k, C, H, W) with C < H and C < W, got {space}"
            )
        shape = space.shape
        out_shape = (int(math.prod(shape[:-2])), int(shape[-2]), int(shape[-1]))
        low, high = float(np.min(space.low)), float(np.max(space.high))
        if not (math.isfinite(low) and math.isfinite(high)) or high <= low:
            raise ValueError(
                f"image {key!r}: bounds [{low}, {high}] cannot be mapped onto 0..255; give the "
                "space finite bounds with high > low, or leave the key out of image_keys"
            )
        if np.issubdtype(space.dtype, np.integer):
            span = high - low
            if space.dtype == np.uint8 and low == 0 and high == UINT8_MAX:
                return cls(key, 0.0, 1.0, True, out_shape)
            if span <= UINT8_MAX:
                return cls(key, low, float(UINT8_MAX // int(span)), True, out_shape)
            return cls(key, low, UINT8_MAX / span, False, out_shape)
        if np.issubdtype(space.dtype, np.floating):
            return cls(key, low, UINT8_MAX / (high - low), False, out_shape)
        raise ValueError(f"image {key!r}: dtype {space.dtype} is neither integer nor float")

    @property
    def identity(self) -> bool:
        return self.exact and self.low == 0.0 and self.scale == 1.0

    def apply(self, x: NDArray[Any]) -> NDArray[np.uint8]:
        """The SB3 image of one observation ``x`` of this key."""
        x = np.asarray(x).reshape(self.shape)
        if self.identity and x.dtype == np.uint8:
            return x
        if self.exact:
            # Integer arithmetic: no rounding, so distinct labels stay distinct.
            y = (x.astype(np.int64) - int(self.low)) * int(self.scale)
            return np.clip(y, 0, UINT8_MAX).astype(np.uint8)
        y = np.rint((x.astype(np.float64) - self.low) * self.scale)
        return np.clip(y, 0, UINT8_MAX).astype(np.uint8)


def _vector_space(space: spaces.Box, flatten: bool) -> spaces.Box:
    low = np.asarray(space.low, dtype=np.float32)
    high = np.asarray(space.high, dtype=np.float32)
    if flatten:
        low, high = low.reshape(-1), high.reshape(-1)
    return spaces.Box(low, high, dtype=np.float32)


class SB3ImageObservation(gym.ObservationWrapper[dict[str, Any], Any, dict[str, Any]]):
    """Every image key of a ``Dict`` observation as an SB3 image, every other Box as float32.

    Images (:func:`image_keys_of`, or the keys given as ``image_keys``) become
    ``Box(0, 255, (C, H, W), uint8)``, channel first, by their :class:`ImageMapping`
    (``self.image_mappings``):

    | source space | uint8 value | e.g. |
    |---|---|---|
    | uint8 [0, 255] | x (unchanged) | ``gel_rgb``, ``wrist_rgb`` |
    | integer [low, high] | (x - low) * (255 // (high - low)) | ``segmentation`` 0, 127, 254 |
    | float [low, high] | round((x - low) * 255 / (high - low)) | ``tactile`` round(x * 255) |

    A frame stack ``(k, C, H, W)`` folds into ``k * C`` channels. Other Box keys (``proprio``,
    ``pad_force``, the per-pad ``gel_markers`` / ``pad_pressure`` arrays) become float32 Boxes
    with the same bounds, flattened to 1-D when ``flatten_vectors`` (what SB3's ``Flatten`` does
    anyway; SB3's ``check_env`` warns about other shapes). Other spaces pass through.

    With the default sensors at 64 px, ``SAC("MultiInputPolicy", env)`` then builds a NatureCNN
    per image: 3.0 M parameters in actor, critic and target critic, against 10.8 M on the
    unwrapped env (there one MLP reads 8,199 flattened inputs); at 128 px 15.6 M against 42.3 M.
    ``stable_baselines3.common.env_checker.check_env`` gives no warning.
    The tactile image loses precision below 1/255 (the DrQ-SAC replay buffer stores the same
    quantisation). NatureCNN needs images of at least 36x36 (``image_size >= 36``).

    Args:
        env: an env with a ``Dict`` observation space.
        image_keys: the keys to treat as images; default :func:`image_keys_of` the space.
        flatten_vectors: flatten multi-dimensional non-image Boxes to 1-D.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        image_keys: Sequence[str] | None = None,
        flatten_vectors: bool = True,
    ) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict):
            raise ValueError(
                f"SB3ImageObservation needs a Dict observation space, got {type(space).__name__}"
            )
        if not isinstance(flatten_vectors, bool):
            raise ValueError(f"flatten_vectors must be a bool, got {flatten_vectors!r}")
        if image_keys is None:
            keys = image_keys_of(space)
        else:
            if isinstance(image_keys, str) or not isinstance(image_keys, Sequence):
                raise ValueError(
                    f"image_keys must be a sequence of keys (e.g. ('segmentation',)), got "
                    f"{image_keys!r}"
                )
            keys = tuple(image_keys)
            valid = ", ".join(space.spaces)
            for key in keys:
                if key not in space.spaces:
                    raise ValueError(
                        f"image_keys: {key!r} is not an observation key; keys: {valid}"
                    )
            if len(set(keys)) != len(keys):
                raise ValueError(f"image_keys: repeated keys in {keys!r}")
        self.image_mappings: Mapping[str, ImageMapping] = {
            key: ImageMapping.from_space(key, space[key]) for key in keys
        }
        self.vector_keys: tuple[str, ...] = tuple(
            k for k, s in space.spaces.items() if k not in keys and isinstance(s, spaces.Box)
        )
        self.flatten_vectors = flatten_vectors
        out: dict[str, spaces.Space[Any]] = {}
        for key, sub in space.spaces.items():
            if key in self.image_mappings:
                shape = self.image_mappings[key].shape
                out[key] = spaces.Box(0, UINT8_MAX, shape, np.uint8)
            elif key in self.vector_keys:
                assert isinstance(sub, spaces.Box)
                out[key] = _vector_space(sub, flatten_vectors)
            else:
                out[key] = sub
        self.observation_space = spaces.Dict(out)

    def observation(self, observation: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
        out: dict[str, NDArray[Any]] = {}
        for key, value in observation.items():
            if key in self.image_mappings:
                out[key] = self.image_mappings[key].apply(value)
            elif key in self.vector_keys:
                vector = np.asarray(value, dtype=np.float32)
                out[key] = vector.reshape(-1) if self.flatten_vectors else vector
            else:
                out[key] = value
        return out
