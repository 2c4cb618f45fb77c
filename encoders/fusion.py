"""The four visuo-tactile encoders compared in the paper: CSCA, early, late, segmentation-only.

All share the constructor arguments and input convention of
:class:`encoders.base.VisuoTactileEncoder` and the DrQ head (Linear -> LayerNorm -> tanh).
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

from encoders.base import (
    VisuoTactileEncoder,
    check_int,
    flatten_features,
    require_tactile,
)
from encoders.cnn import ConvBackbone
from encoders.csca import CSCABlock
from encoders.registry import register_encoder

__all__ = ["CSCAEncoder", "EarlyFusionEncoder", "LateFusionEncoder", "SegmentationOnlyEncoder"]

#: Conv layers of the DrQ backbone used by every encoder.
NUM_LAYERS = 4


@register_encoder("so")
class SegmentationOnlyEncoder(VisuoTactileEncoder):
    """One CNN on the segmentation image; the tactile argument is accepted and ignored."""

    uses_tactile = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.cnn = ConvBackbone(self.seg_channels, self.num_filters, NUM_LAYERS)
        self.repr_dim = math.prod(self.cnn.output_shape(self.image_size))
        self._build_head()

    def _encode(self, segmentation: Tensor, tactile: Tensor | None) -> Tensor:
        return flatten_features(self.cnn(segmentation))


@register_encoder("ef")
class EarlyFusionEncoder(VisuoTactileEncoder):
    """Early fusion: both images stacked on the channel axis into one CNN."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.cnn = ConvBackbone(self.seg_channels + self.tactile_channels, self.num_filters)
        self.repr_dim = math.prod(self.cnn.output_shape(self.image_size))
        self._build_head()

    def _encode(self, segmentation: Tensor, tactile: Tensor | None) -> Tensor:
        fused = torch.cat((segmentation, require_tactile(tactile)), dim=1)
        return flatten_features(self.cnn(fused))


@register_encoder("lf")
class LateFusionEncoder(VisuoTactileEncoder):
    """Late fusion: one CNN per image, flattened features concatenated before the head."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.seg_cnn = ConvBackbone(self.seg_channels, self.num_filters, NUM_LAYERS)
        self.tactile_cnn = ConvBackbone(self.tactile_channels, self.num_filters, NUM_LAYERS)
        self.repr_dim = 2 * math.prod(self.seg_cnn.output_shape(self.image_size))
        self._build_head()

    def _encode(self, segmentation: Tensor, tactile: Tensor | None) -> Tensor:
        seg = flatten_features(self.seg_cnn(segmentation))
        return torch.cat((seg, flatten_features(self.tactile_cnn(tactile))), dim=1)


@register_encoder("csca")
class CSCAEncoder(VisuoTactileEncoder):
    """One CNN per image with CSCA blocks between the last conv layers and at the end.

    Args:
        attention_grid: keys/values of each SCA are pooled to this many positions per side.
        query_grid: queries are pooled to this many positions per side, the attention result
            upsampled back (None: a query per pixel as in the paper, several times slower; see
            :mod:`encoders.csca`).
        attention_heads: attention heads per SCA (must divide ``num_filters``).
        num_blocks: CSCA blocks, placed after the last ``num_blocks`` conv layers (1..4; the
            default 3 skips the stride-2 first layer). The last block's ``F_agg`` is the
            representation.
        **kwargs: common arguments of :class:`encoders.base.VisuoTactileEncoder`.

    After each forward, :attr:`modality_weights` holds the detached ``(B, 2, h, w)`` per-pixel
    weights ``[W_seg, W_tactile]`` of every block, first block first.

    Example:
        >>> import torch
        >>> from encoders import CSCAEncoder
        >>> torch.manual_seed(0)  # doctest: +ELLIPSIS
        <torch._C.Generator object at ...>
        >>> encoder = CSCAEncoder(image_size=128)
        >>> seg = torch.randint(0, 3, (4, 1, 128, 128), dtype=torch.uint8)  # labels 0, 1, 2
        >>> tactile = torch.randint(0, 256, (4, 1, 128, 128), dtype=torch.uint8)
        >>> encoder(seg, tactile).shape
        torch.Size([4, 50])
        >>> [tuple(w.shape) for w in encoder.modality_weights]
        [(4, 2, 61, 61), (4, 2, 59, 59), (4, 2, 57, 57)]
        >>> w_seg, w_tactile = encoder.modality_weights[-1].unbind(dim=1)
        >>> bool(torch.allclose(w_seg + w_tactile, torch.ones(4, 57, 57)))
        True
    """

    def __init__(
        self,
        *,
        attention_grid: int = 8,
        attention_heads: int = 1,
        query_grid: int | None = 8,
        num_blocks: int = 3,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        self.num_blocks = check_int("num_blocks", num_blocks, 1, NUM_LAYERS)
        self.seg_cnn = ConvBackbone(self.seg_channels, self.num_filters, NUM_LAYERS)
        self.tactile_cnn = ConvBackbone(self.tactile_channels, self.num_filters, NUM_LAYERS)
        self.first_block_layer = NUM_LAYERS - self.num_blocks
        self.blocks = torch.nn.ModuleList(
            CSCABlock(self.num_filters, attention_grid, attention_heads, query_grid)
            for _ in range(self.num_blocks)
        )
        self.repr_dim = math.prod(self.seg_cnn.output_shape(self.image_size))
        self._modality_weights: list[Tensor] = []
        self._build_head()

    @property
    def modality_weights(self) -> list[Tensor]:
        """Detached ``(B, 2, h, w)`` weights ``[W_seg, W_tactile]`` per block, last forward."""
        return list(self._modality_weights)

    def _encode(self, segmentation: Tensor, tactile: Tensor | None) -> Tensor:
        # Channels-last maps make the (B, h*w, C) token view used by the attention free of copies.
        fa = segmentation.contiguous(memory_format=torch.channels_last)
        fb = require_tactile(tactile).contiguous(memory_format=torch.channels_last)
        weights: list[Tensor] = []
        aggregated = fa
        for layer in range(NUM_LAYERS):
            fa, fb = self.seg_cnn.layer(layer, fa), self.tactile_cnn.layer(layer, fb)
            if layer < self.first_block_layer:
                continue
            last = layer == NUM_LAYERS - 1
            out = self.blocks[layer - self.first_block_layer](
                fa, fb, return_next=not last, return_aggregated=last
            )
            weights.append(out.weights.detach())
            if last and out.aggregated is not None:
                aggregated = out.aggregated
            elif out.next_a is not None and out.next_b is not None:
                fa, fb = out.next_a, out.next_b
        self._modality_weights = weights
        return flatten_features(aggregated)
