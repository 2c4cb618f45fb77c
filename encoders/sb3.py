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
policy) and undoes or completes SB3's scaling per key, so the encoder always receives:

* segmentation as float labels ``0..seg_max_label`` (a ``Box(0, 2, ..., uint8)`` space is not an
  SB3 image and arrives as labels; a ``Box(0, 255, ..., uint8)`` one is scaled back by 255);
* tactile as float in [0, 1] (uint8 spaces SB3 did not scale are divided by 255 here; float
  spaces are taken as already in [0, 1]).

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

from encoders.base import VisuoTactileEncoder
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
        or len(space.shape) != 3
        or space.shape[1] != space.shape[2]
    ):
        raise ValueError(
            f"observation_space[{key!r}]: expected a channel-first Box of shape (C, S, S), "
            f"got {space}"
        )
    return space


class VisuoTactileExtractor(BaseFeaturesExtractor):
    """SB3 features extractor: fusion encoder on two images, plus flattened vector keys.

    Args:
        observation_space: gymnasium ``Dict`` space.
        encoder: registry name (``"csca"``, ``"ef"``, ``"lf"``, ``"so"``, ...) or a built encoder.
        encoder_kwargs: extra constructor arguments when ``encoder`` is a name; channel counts
            and image size are taken from the observation space.
        segmentation_key: key of the ``(C, S, S)`` segmentation image.
        tactile_key: key of the ``(C, S, S)`` tactile image.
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
        if seg_space.shape[1:] != tac_space.shape[1:]:
            raise ValueError(
                f"observation_space: {segmentation_key!r} and {tactile_key!r} must have the same "
                f"image size, got {seg_space.shape} and {tac_space.shape}"
            )
        if isinstance(encoder, str):
            model = make_encoder(
                encoder,
                seg_channels=int(seg_space.shape[0]),
                tactile_channels=int(tac_space.shape[0]),
                image_size=int(seg_space.shape[1]),
                **dict(encoder_kwargs or {}),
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
        self._tac_raw_uint8 = not self._tac_scaled and np.issubdtype(tac_space.dtype, np.integer)

    def _check_scaled(self, key: str, x: Tensor) -> None:
        if x.numel() and float(x.max()) > 1.0 + 1e-6:
            raise ValueError(
                f"observation {key!r}: values above 1 although SB3 should have divided this "
                "uint8 image by 255; pass features_extractor_kwargs normalize_images equal to "
                "the policy's normalize_images"
            )

    def forward(self, observations: dict[str, Tensor]) -> Tensor:
        seg = observations[self.segmentation_key].float()
        tac = observations[self.tactile_key].float()
        if self._seg_scaled:
            self._check_scaled(self.segmentation_key, seg)
            seg = seg * 255.0  # back to integer labels; the encoder divides by seg_max_label
        if self._tac_scaled:
            self._check_scaled(self.tactile_key, tac)
        elif self._tac_raw_uint8:
            tac = tac / 255.0  # SB3 only cast to float: still 0..255
        parts = [self.encoder(seg, tac)]
        parts += [observations[k].float().flatten(1) for k in self.vector_keys]
        return torch.cat(parts, dim=1) if len(parts) > 1 else parts[0]
