"""Stable-Baselines3 adapter: use any registered encoder as an SB3 features extractor.

Needs the optional ``sb3`` extra (``stable-baselines3``); ``import encoders`` does not import it.

Example::

    from stable_baselines3 import SAC
    from encoders.sb3 import VisuoTactileExtractor

    model = SAC(
        "MultiInputPolicy",
        env,  # Dict observations: "segmentation", "tactile" (C, H, W) images + e.g. "proprio"
        policy_kwargs=dict(
            features_extractor_class=VisuoTactileExtractor,
            features_extractor_kwargs=dict(encoder="csca"),
        ),
    )

Image scaling. SB3's ``preprocess_obs`` divides a Box by 255 when it looks like an image (uint8,
3-D, bounds exactly [0, 255]) and the policy has ``normalize_images=True`` (the default), and
only casts to float otherwise. The extractor repeats the same test on its observation space (it
cannot see the policy's flag, so pass ``normalize_images`` here too if you change it on the
policy), undoes or completes SB3's scaling per key and maps each image by its space:

* vision (``segmentation_key``, any camera): integer spaces reach the encoder as raw values
  ``0..high`` and, when the extractor builds the encoder and ``encoder_kwargs`` has no
  ``seg_max_label``, it is the space's ``high`` (labels ``Box(0, 2)`` -> /2, uint8 RGB
  ``Box(0, 255)`` -> /255); float spaces with finite bounds are mapped to
  ``(x - low) / (high - low)`` (depth in metres, say) and the encoder divides by 1; other float
  spaces go in raw and the encoder divides by its ``seg_max_label``;
* tactile (``tactile_key``): float in [0, 1]: integer spaces SB3 did not scale are divided by the
  encoder's ``tactile_max_value`` (derived from the space's ``high`` like ``seg_max_label``), float
  spaces with finite bounds other than [0, 1] are mapped by their bounds, other float spaces are
  taken as already in [0, 1].

A user-built encoder (or a ``seg_max_label`` / ``tactile_max_value`` in ``encoder_kwargs``) keeps
its own divisors: integer images reach it raw, bounded float vision as ``(x - low) / (high - low)
* seg_max_label``. Images may be ``(C, S, S)`` (any C, e.g. RGB) or ``(k, C, S, S)`` frame stacks
from gymnasium's ``FrameStackObservation``; stacks are folded into ``k * C`` encoder channels.

A mismatched ``normalize_images`` is caught at the first forward (values above 1 where SB3
scaling was expected) with a ValueError.

Other Box keys (e.g. ``proprio``) are flattened and concatenated after the embedding, so
``features_dim = encoder.out_dim + sum of their sizes``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import Tensor

from encoders.base import VisuoTactileEncoder, fold_frames
from encoders.registry import make_encoder

__all__ = ["VisuoTactileExtractor"]


def _image_space(observation_space: spaces.Dict, key: str, role: str) -> spaces.Box:
    if key not in observation_space.spaces:
        raise ValueError(
            f"{role}_key: {key!r} is not in the observation space; keys: "
            f"{list(observation_space.spaces)}"
        )
    space = observation_space.spaces[key]
    if (
        not isinstance(space, spaces.Box)
        or len(space.shape) not in (3, 4)
        or space.shape[-1] != space.shape[-2]
    ):
        raise ValueError(
            f"observation_space[{key!r}]: expected a channel-first Box of shape (C, S, S) or a "
            f"(k, C, S, S) frame stack, got {space}"
        )
    return space


def _channels(space: spaces.Box) -> int:
    return math.prod(space.shape[:-2])


def _float_bounds(space: spaces.Box) -> tuple[float, float] | None:
    """``(low, high)`` of a float Box with finite, uniform, increasing bounds, else None."""
    if not np.issubdtype(space.dtype, np.floating):
        return None
    low, high = np.asarray(space.low), np.asarray(space.high)
    lo, hi = float(low.min()), float(high.max())
    uniform = bool(np.all(low == lo) and np.all(high == hi))
    return (lo, hi) if uniform and math.isfinite(lo) and math.isfinite(hi) and hi > lo else None


def _integer_high(space: spaces.Box) -> float | None:
    if not np.issubdtype(space.dtype, np.integer):
        return None
    high = float(np.max(space.high))
    return high if high > 0 else None


class VisuoTactileExtractor(BaseFeaturesExtractor):
    """SB3 features extractor: fusion encoder on two images, plus flattened vector keys.

    Args:
        observation_space: gymnasium ``Dict`` space.
        encoder: registry name (``"csca"``, ``"ef"``, ``"lf"``, ``"so"``, ...) or a built encoder.
        encoder_kwargs: extra constructor arguments when ``encoder`` is a name; channel counts,
            image size and (unless given here) ``seg_max_label`` / ``tactile_max_value`` are
            taken from the observation space.
        segmentation_key: key of the vision image (segmentation labels, RGB, depth...),
            ``(C, S, S)`` or a ``(k, C, S, S)`` frame stack.
        tactile_key: key of the tactile image, same shapes.
        vector_keys: keys concatenated after the embedding, in this order; default: every other
            key of the space, in the space's order. Each must be a Box.
        normalize_images: must equal the policy's ``normalize_images`` (SB3 default True).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        encoder: str | VisuoTactileEncoder = "csca",
        encoder_kwargs: Mapping[str, Any] | None = None,
        segmentation_key: str = "segmentation",
        tactile_key: str = "tactile",
        vector_keys: Sequence[str] | None = None,
        normalize_images: bool = True,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(
                "observation_space: expected a gymnasium Dict space, got "
                f"{type(observation_space).__name__}"
            )
        seg_space = _image_space(observation_space, segmentation_key, "segmentation")
        tac_space = _image_space(observation_space, tactile_key, "tactile")
        if seg_space.shape[-2:] != tac_space.shape[-2:]:
            raise ValueError(
                f"observation_space: {segmentation_key!r} and {tactile_key!r} must have the same "
                f"image size, got {seg_space.shape} and {tac_space.shape}"
            )
        seg_bounds, tac_bounds = _float_bounds(seg_space), _float_bounds(tac_space)
        if isinstance(encoder, str):
            kwargs = dict(encoder_kwargs or {})
            # Normalisation from the spaces, unless the caller chose it.
            derive_seg = "seg_max_label" not in kwargs
            if derive_seg and _integer_high(seg_space) is not None:
                kwargs["seg_max_label"] = _integer_high(seg_space)
            elif derive_seg and seg_bounds is not None:
                kwargs["seg_max_label"] = 1.0  # mapped onto [0, 1] in forward
            if "tactile_max_value" not in kwargs and _integer_high(tac_space) is not None:
                kwargs["tactile_max_value"] = _integer_high(tac_space)
            model = make_encoder(
                encoder,
                seg_channels=_channels(seg_space),
                tactile_channels=_channels(tac_space),
                image_size=int(seg_space.shape[-1]),
                **kwargs,
            )
        elif isinstance(encoder, VisuoTactileEncoder):
            if encoder_kwargs:
                raise ValueError("encoder_kwargs: only allowed when encoder is a registry name")
            model = encoder
        else:
            raise ValueError(
                f"encoder: expected a registry name or a VisuoTactileEncoder, got {encoder!r}"
            )

        image_keys = (segmentation_key, tactile_key)
        if vector_keys is None:
            vector_keys = [k for k in observation_space.spaces if k not in image_keys]
        vector_keys = list(vector_keys)
        vector_dims = []
        for key in vector_keys:
            space = observation_space.spaces.get(key)
            if not isinstance(space, spaces.Box) or key in image_keys:
                raise ValueError(
                    f"vector_keys: {key!r} must name a Box space other than the images, got {space}"
                )
            vector_dims.append(math.prod(space.shape))

        super().__init__(observation_space, features_dim=model.out_dim + sum(vector_dims))
        self.encoder = model
        self.segmentation_key = segmentation_key
        self.tactile_key = tactile_key
        self.vector_keys = vector_keys
        self.normalize_images = bool(normalize_images)
        # Mirror SB3's preprocess_obs test to know which keys arrive divided by 255.
        self._seg_scaled = self.normalize_images and is_image_space(seg_space)
        self._tac_scaled = self.normalize_images and is_image_space(tac_space)
        self._tac_raw_int = not self._tac_scaled and np.issubdtype(tac_space.dtype, np.integer)
        # Float images with finite bounds: mapped onto [0, 1] (tactile: unless already [0, 1]).
        self._seg_bounds = seg_bounds
        self._tac_bounds = tac_bounds if tac_bounds not in (None, (0.0, 1.0)) else None

    def _check_scaled(self, key: str, x: Tensor) -> None:
        if x.numel() and float(x.max()) > 1.0 + 1e-6:
            raise ValueError(
                f"observation {key!r}: values above 1 although SB3 should have divided this "
                "uint8 image by 255; pass features_extractor_kwargs normalize_images equal to "
                "the policy's normalize_images"
            )

    def forward(self, observations: dict[str, Tensor]) -> Tensor:
        seg = fold_frames(observations[self.segmentation_key].float())
        tac = fold_frames(observations[self.tactile_key].float())
        if self._seg_scaled:
            self._check_scaled(self.segmentation_key, seg)
            seg = seg * 255.0  # back to raw values; the encoder divides by seg_max_label
        elif self._seg_bounds is not None:
            low, high = self._seg_bounds
            seg = (seg - low) / (high - low) * self.encoder.seg_max_label
        if self._tac_scaled:
            self._check_scaled(self.tactile_key, tac)
        elif self._tac_raw_int:
            tac = tac / self.encoder.tactile_max_value  # SB3 only cast to float: still 0..high
        elif self._tac_bounds is not None:
            low, high = self._tac_bounds
            tac = (tac - low) / (high - low)
        parts = [self.encoder(seg, tac)]
        parts += [observations[k].float().flatten(1) for k in self.vector_keys]
        return torch.cat(parts, dim=1) if len(parts) > 1 else parts[0]
