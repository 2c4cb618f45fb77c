"""Shared base class, input normalisation and argument checks for the fusion encoders.

Input convention (all encoders):

* ``segmentation``: ``(B, C_seg, H, W)`` small integer labels (0 background, 1 robot,
  2 object), uint8 or float. It is divided by ``seg_max_label`` (default 2) so that it lies in
  [0, 1], whatever the dtype.
* ``tactile``: ``(B, C_tac, H, W)``. Integer tensors (uint8) are divided by
  ``tactile_max_value`` (default 255); floating tensors are assumed to be in [0, 1] already and
  are used as they are.

The "segmentation" branch takes any camera image: with ``seg_max_label=255`` a uint8 RGB image
(3 channels) lies in [0, 1] too. ``C_seg``/``C_tac`` can be any count (RGB, frame stacks);
``H == W == image_size``. A frame stack ``(B, k, C, H, W)`` (gymnasium's
``FrameStackObservation`` adds the ``k`` axis) is folded into ``k * C`` channels, frame-major, so
build the encoder with ``seg_channels=k * C`` (likewise for tactile).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import overload

import torch
from torch import Tensor, nn

__all__ = [
    "IMAGE_SIZE_RANGE",
    "VisuoTactileEncoder",
    "check_int",
    "flatten_features",
    "fold_frames",
    "normalize_segmentation",
    "normalize_tactile",
]

#: Inclusive range of supported square image sizes (the DrQ backbone is validated at 64/84/128).
IMAGE_SIZE_RANGE: tuple[int, int] = (64, 128)


def check_int(name: str, value: object, low: int, high: int | None = None) -> int:
    """Return ``value`` if it is an int in ``[low, high]``, else raise ValueError naming it."""
    allowed = f"[{low}, {high}]" if high is not None else f">= {low}"
    # bool is an int subclass; True as a channel count is almost certainly a bug.
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an int {allowed}, got {value!r}")
    if value < low or (high is not None and value > high):
        raise ValueError(f"{name} must be an int {allowed}, got {value}")
    return value


def flatten_features(feature_map: Tensor) -> Tensor:
    """``(B, C, h, w)`` -> ``(B, h*w*C)`` in (row, column, channel) order, whatever the layout.

    The encoders run their convolutions channels-last, where this order is a free view; the
    (channel, row, column) order of ``flatten(1)`` would copy the largest activation of the
    network in every forward and send a mixed-layout gradient into the last ReLU's backward
    (together about 10 % of an EF update at batch 216 on a CPU).
    """
    return feature_map.permute(0, 2, 3, 1).flatten(1)


def normalize_segmentation(segmentation: Tensor, max_label: float) -> Tensor:
    """Map integer labels ``0..max_label`` (any dtype) to float32 in [0, 1]."""
    return segmentation.to(torch.float32) / max_label


def normalize_tactile(tactile: Tensor, max_value: float = 255.0) -> Tensor:
    """uint8 (or other integer) images -> / ``max_value``; float images are taken as already in
    [0, 1]."""
    if tactile.is_floating_point():
        return tactile.to(torch.float32)
    return tactile.to(torch.float32) / max_value


@overload
def fold_frames(x: Tensor) -> Tensor: ...
@overload
def fold_frames(x: None) -> None: ...
def fold_frames(x: Tensor | None) -> Tensor | None:
    """``(B, k, C, H, W)`` frame stacks -> ``(B, k * C, H, W)`` (frame-major); others unchanged."""
    return x.flatten(1, 2) if isinstance(x, Tensor) and x.dim() == 5 else x


def require_tactile(tactile: Tensor | None) -> Tensor:
    """The tactile batch of an encoder that uses it (``_prepare`` has already refused None)."""
    if tactile is None:
        raise ValueError("tactile: expected a tensor, got None")
    return tactile


def _check_positive(name: str, value: object) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


class VisuoTactileEncoder(nn.Module, ABC):
    """Base class: validates inputs, normalises them and applies the DrQ-style head.

    Subclasses build their convolutional trunk in ``__init__``, set ``self.repr_dim`` and
    implement :meth:`_encode`, which receives normalised float tensors.

    Attributes:
        out_dim: size of the embedding returned by :meth:`forward` (``embed_dim``).
        repr_dim: size of the flattened feature map returned by :meth:`features`.
    """

    #: Whether the tactile input is used (SegmentationOnlyEncoder sets False).
    uses_tactile: bool = True

    def __init__(
        self,
        *,
        seg_channels: int = 1,
        tactile_channels: int = 1,
        image_size: int = 128,
        embed_dim: int = 50,
        num_filters: int = 32,
        seg_max_label: float = 2.0,
        tactile_max_value: float = 255.0,
    ) -> None:
        super().__init__()
        self.seg_channels = check_int("seg_channels", seg_channels, 1)
        self.tactile_channels = check_int("tactile_channels", tactile_channels, 1)
        self.image_size = check_int("image_size", image_size, *IMAGE_SIZE_RANGE)
        self.embed_dim = check_int("embed_dim", embed_dim, 1)
        self.num_filters = check_int("num_filters", num_filters, 1)
        self.seg_max_label = _check_positive("seg_max_label", seg_max_label)
        self.tactile_max_value = _check_positive("tactile_max_value", tactile_max_value)
        self.out_dim = self.embed_dim
        self.repr_dim = 0  # set by subclasses before calling _build_head()
        self.head: nn.Module = nn.Identity()

    def _build_head(self) -> None:
        """DrQ head: Linear -> LayerNorm -> tanh keeps the embedding bounded for the critic."""
        self.head = nn.Sequential(
            nn.Linear(self.repr_dim, self.embed_dim),
            nn.LayerNorm(self.embed_dim),
            nn.Tanh(),
        )

    @abstractmethod
    def _encode(self, segmentation: Tensor, tactile: Tensor | None) -> Tensor:
        """Return the ``(B, repr_dim)`` flattened feature map from normalised float inputs."""

    def _check_image(self, name: str, x: Tensor, channels: int) -> None:
        expected = (channels, self.image_size, self.image_size)
        if not isinstance(x, Tensor):
            raise ValueError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
        if x.dim() != 4 or tuple(x.shape[1:]) != expected:
            raise ValueError(
                f"{name}: expected shape (B, {expected[0]}, {expected[1]}, {expected[2]}), "
                f"got {tuple(x.shape)}"
            )

    def _prepare(
        self, segmentation: Tensor, tactile: Tensor | None
    ) -> tuple[Tensor, Tensor | None]:
        segmentation, tactile = fold_frames(segmentation), fold_frames(tactile)
        self._check_image("segmentation", segmentation, self.seg_channels)
        seg = normalize_segmentation(segmentation, self.seg_max_label)
        if not self.uses_tactile:
            return seg, None
        if tactile is None:
            raise ValueError("tactile: expected a tensor, got None")
        self._check_image("tactile", tactile, self.tactile_channels)
        if tactile.shape[0] != segmentation.shape[0]:
            raise ValueError(
                f"tactile: batch size {tactile.shape[0]} != segmentation batch size "
                f"{segmentation.shape[0]}"
            )
        return seg, normalize_tactile(tactile, self.tactile_max_value)

    def features(self, segmentation: Tensor, tactile: Tensor | None) -> Tensor:
        """Flattened conv feature map ``(B, repr_dim)``, before the linear head."""
        seg, tac = self._prepare(segmentation, tactile)
        return self._encode(seg, tac)

    def forward(self, segmentation: Tensor, tactile: Tensor | None) -> Tensor:
        """Embedding ``(B, out_dim)`` in (-1, 1)."""
        return self.head(self.features(segmentation, tactile))

    def extra_repr(self) -> str:
        return (
            f"seg_channels={self.seg_channels}, tactile_channels={self.tactile_channels}, "
            f"image_size={self.image_size}, embed_dim={self.embed_dim}, "
            f"num_filters={self.num_filters}, repr_dim={self.repr_dim}"
        )
