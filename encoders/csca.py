"""Cross-modal Spatio-Channel Attention (CSCA) block, after Zhang et al. 2022.

The block takes two feature maps ``F_a`` (e.g. segmentation) and ``F_b`` (tactile) of the same
shape ``(B, C, h, w)`` and has two parts:

* :class:`SpatialCrossAttention` (SCA): 1x1-conv query/key/value per modality; the query of one
  modality attends over the keys/values of the other. Attention between all 3721 positions of a
  61x61 map at batch 216 is far too costly on a CPU (~12 GB per materialised attention matrix), so
  keys and values are average-pooled to an ``attention_grid x attention_grid`` grid first
  (queries stay at full resolution, so every pixel gathers context from the other modality).
  The 1x1 convs are implemented as the equivalent per-pixel ``nn.Linear`` layers. The attention
  result is added to the input with a learned scale that starts at 0, so an untrained block
  passes features through unchanged.
* :class:`CrossFusionAggregation` (CFA): concatenates the two SCA outputs, a 1x1 conv maps them to
  2 channels and a softmax over those gives per-pixel modality weights ``W_a + W_b = 1``;
  ``F_agg = W_a * F_a + W_b * F_b``.

:class:`CSCABlock` chains both and also returns the inputs for the next CNN layer,
``(F_agg + F_a) / 2`` and ``(F_agg + F_b) / 2``.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from encoders.base import check_int

__all__ = ["CSCABlock", "CSCAOutput", "CrossFusionAggregation", "SpatialCrossAttention"]


def _check_pair(fa: Tensor, fb: Tensor, channels: int) -> None:
    if fa.dim() != 4 or fa.shape != fb.shape or fa.shape[1] != channels:
        raise ValueError(
            f"CSCA inputs: expected two feature maps of the same shape (B, {channels}, h, w), "
            f"got {tuple(fa.shape)} and {tuple(fb.shape)}"
        )


class SpatialCrossAttention(nn.Module):
    """SCA: each modality's queries attend over the other modality's pooled keys/values.

    Args:
        channels: channels ``C`` of both feature maps.
        attention_grid: keys/values are average-pooled to at most this many positions per side.
        attention_heads: number of heads; must divide ``channels``.
    """

    def __init__(self, channels: int, attention_grid: int = 16, attention_heads: int = 1) -> None:
        super().__init__()
        self.channels = check_int("channels", channels, 1)
        self.attention_grid = check_int("attention_grid", attention_grid, 1, 64)
        self.attention_heads = check_int("attention_heads", attention_heads, 1, channels)
        if channels % attention_heads:
            raise ValueError(
                f"attention_heads must divide channels ({channels}), got {attention_heads}"
            )
        # 1x1 convs written as per-pixel Linear layers on (B, N, C) tokens: the projections then
        # come out contiguous in the layout attention wants, without transpose copies. Query, key
        # and value keep C channels: equal head sizes let PyTorch use its fused (flash) attention
        # kernel on CPU, which never materialises the (N_query x N_key) attention matrix.
        self.query_a = nn.Linear(channels, channels)
        self.query_b = nn.Linear(channels, channels)
        self.key_value_a = nn.Linear(channels, 2 * channels)
        self.key_value_b = nn.Linear(channels, 2 * channels)
        # Learned residual scales, zero at init (identity block until trained).
        self.gamma_a = nn.Parameter(torch.zeros(1))
        self.gamma_b = nn.Parameter(torch.zeros(1))

    def _pooled_tokens(self, x: Tensor) -> Tensor:
        """(B, C, h, w) -> (B, N, C) tokens, average-pooled to at most ``grid x grid``."""
        h, w = x.shape[-2:]
        g = self.attention_grid
        if h > g or w > g:
            # Pooling before the (linear) key/value projection equals pooling after it.
            x = F.adaptive_avg_pool2d(x, (min(g, h), min(g, w)))
        return x.flatten(2).transpose(1, 2)

    def _heads(self, tokens: Tensor) -> Tensor:
        """(B, N, C) -> (B, heads, N, C / heads)."""
        b, n, c = tokens.shape
        return tokens.reshape(b, n, self.attention_heads, c // self.attention_heads).transpose(1, 2)

    def _attend(self, query_in: Tensor, query: nn.Linear, key_value: Tensor) -> Tensor:
        """Queries from ``query_in`` (B, C, h, w) over (B, N, 2C) key/values -> (B, C, h, w)."""
        b, c, h, w = query_in.shape
        q = query(query_in.flatten(2).transpose(1, 2))  # (B, h*w, C)
        k, v = key_value.chunk(2, dim=-1)
        # The flash kernel wants unit stride on the last dim; chunk keeps it, contiguous() is
        # cheap here because keys/values are pooled.
        out = F.scaled_dot_product_attention(
            self._heads(q), self._heads(k.contiguous()), self._heads(v.contiguous())
        )
        # (B, heads, N, d) -> (B, C, h, w) as a view (channels-last strides), no copy.
        return out.transpose(1, 2).reshape(b, h * w, c).transpose(1, 2).reshape(b, c, h, w)

    def forward(self, fa: Tensor, fb: Tensor) -> tuple[Tensor, Tensor]:
        """Return the attention-refined maps ``(F_a', F_b')``, same shape as the inputs."""
        _check_pair(fa, fb, self.channels)
        kv_a = self.key_value_a(self._pooled_tokens(fa))
        kv_b = self.key_value_b(self._pooled_tokens(fb))
        # Query from one modality, key and value from the other.
        att_a = self._attend(fa, self.query_a, kv_b)
        att_b = self._attend(fb, self.query_b, kv_a)
        # addcmul = F + gamma * att in one pass (these maps are ~100 MB each at batch 216).
        return torch.addcmul(fa, self.gamma_a, att_a), torch.addcmul(fb, self.gamma_b, att_b)


class CrossFusionAggregation(nn.Module):
    """CFA: per-pixel softmax weights over the two modalities from the SCA outputs."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.channels = check_int("channels", channels, 1)
        self.weight_conv = nn.Conv2d(2 * channels, 2, 1)

    def modality_weights(self, att_a: Tensor, att_b: Tensor) -> Tensor:
        """``(B, 2, h, w)`` weights, channel 0 for modality a; they sum to 1 at each pixel."""
        # The 1x1 conv over concat(att_a, att_b) is split into two convs on the halves of its
        # weight, which avoids materialising the 2C-channel concatenation.
        w_a, w_b = self.weight_conv.weight.split(self.channels, dim=1)
        logits = F.conv2d(att_a, w_a, self.weight_conv.bias) + F.conv2d(att_b, w_b)
        return logits.softmax(dim=1)

    def forward(
        self, att_a: Tensor, att_b: Tensor, fa: Tensor, fb: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Return ``(F_agg, W)``: ``F_agg = W_a * F_a + W_b * F_b`` re-weights the raw maps."""
        weights = self.modality_weights(att_a, att_b)
        aggregated = torch.addcmul(weights[:, 1:] * fb, weights[:, :1], fa)
        return aggregated, weights


class CSCAOutput(NamedTuple):
    """Result of a :class:`CSCABlock`."""

    aggregated: Tensor  #: F_agg, (B, C, h, w)
    next_a: Tensor | None  #: (F_agg + F_a) / 2, input of branch a's next layer (None if skipped)
    next_b: Tensor | None  #: (F_agg + F_b) / 2, input of branch b's next layer (None if skipped)
    weights: Tensor  #: (B, 2, h, w) modality weights [W_a, W_b]


class CSCABlock(nn.Module):
    """SCA followed by CFA on two same-shaped feature maps.

    Example:
        >>> block = CSCABlock(8, attention_grid=4)
        >>> out = block(torch.rand(2, 8, 10, 10), torch.rand(2, 8, 10, 10))
        >>> tuple(out.aggregated.shape), tuple(out.weights.shape)
        ((2, 8, 10, 10), (2, 2, 10, 10))
    """

    def __init__(self, channels: int, attention_grid: int = 16, attention_heads: int = 1) -> None:
        super().__init__()
        self.sca = SpatialCrossAttention(channels, attention_grid, attention_heads)
        self.cfa = CrossFusionAggregation(channels)

    def forward(self, fa: Tensor, fb: Tensor, return_next: bool = True) -> CSCAOutput:
        """Fuse ``fa`` and ``fb``; ``return_next=False`` skips the next-layer maps (last block)."""
        att_a, att_b = self.sca(fa, fb)
        aggregated, weights = self.cfa(att_a, att_b, fa, fb)
        if not return_next:
            return CSCAOutput(aggregated, None, None, weights)
        # lerp(F, F_agg, 0.5) == (F_agg + F) / 2 in one pass.
        return CSCAOutput(aggregated, fa.lerp(aggregated, 0.5), fb.lerp(aggregated, 0.5), weights)
