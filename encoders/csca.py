"""Cross-modal Spatio-Channel Attention (CSCA) block, after Zhang et al. 2022.

The block takes two feature maps ``F_a`` (e.g. segmentation) and ``F_b`` (tactile) of the same
shape ``(B, C, h, w)`` and has two parts:

* :class:`SpatialCrossAttention` (SCA): 1x1-conv query/key/value per modality; the query of one
  modality attends over the keys/values of the other. The 1x1 convs are the equivalent per-pixel
  ``nn.Linear`` layers. The attention result is added to the input with a learned scale that
  starts at 0, so an untrained block passes features through unchanged.
* :class:`CrossFusionAggregation` (CFA): concatenates the two SCA outputs, a 1x1 conv maps them to
  2 channels and a softmax over those gives per-pixel modality weights ``W_a + W_b = 1``;
  ``F_agg = W_a * F_a + W_b * F_b``.

:class:`CSCABlock` chains both and also returns the inputs for the next CNN layer,
``(F_agg + F_a) / 2`` and ``(F_agg + F_b) / 2``.

What differs from the paper, and why (a CPU update must stay within a few times an early-fusion
update): attention runs on a coarse grid, not between all pixels. Keys/values are average-pooled
to ``attention_grid`` positions per side and queries to ``query_grid``; the attention result is
brought back to the feature map's resolution by bilinear upsampling. At 128 px the first block's
map is 61x61: full-resolution queries cost ~13 GMAC per block and direction at batch 216 (about
3x a whole early-fusion forward), the coarse ones a few hundred MMAC. Nothing else is
approximated: because the 1x1 conv of CFA is linear and bilinear upsampling is linear with
weights summing to one, CFA's logits over ``F + gamma * up(A)`` equal
``conv(F) + gamma * up(conv(A))``. :class:`CSCABlock` computes them that way, so only one
2C -> 1 projection and a few element-wise passes run at full resolution (the two-way softmax is
the logistic of the logit difference). ``query_grid=None`` keeps full-resolution queries, the
paper's layout, for comparison (same parameters).
"""

from __future__ import annotations

from typing import Any, NamedTuple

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


def _pool_tokens(x: Tensor, grid: int) -> Tensor:
    """Average-pool a (B, C, h, w) map to at most ``grid x grid`` positions (the bins of
    ``adaptive_avg_pool2d``), as (B, N, C) tokens in row-major order; the map's own pixels
    if it is already that small. On a channels-last map the token view is free."""
    b, c, h, w = x.shape
    gh, gw = min(grid, h), min(grid, w)
    x = x.contiguous(memory_format=torch.channels_last)
    if (gh, gw) != (h, w):
        # The pooling kernel on a channels-last map: 2-3x faster, forward and backward, than
        # two bin-matrix matmuls at 64 px and batch 32 on a CPU (torch 2.x).
        x = F.adaptive_avg_pool2d(x, (gh, gw))
    return _pixels(x).reshape(b, gh * gw, c)


def _pool(x: Tensor, grid: int) -> Tensor:
    """Average-pool a (B, C, h, w) map to at most ``grid x grid`` (identity if already small),
    as a (B, C, gh, gw) map: :func:`_pool_tokens` in map form."""
    b, c, h, w = x.shape
    gh, gw = min(grid, h), min(grid, w)
    if (gh, gw) == (h, w):
        return x
    return _pool_tokens(x, grid).reshape(b, gh, gw, c).permute(0, 3, 1, 2)


def _project(x: Tensor, weight: Tensor, bias: Tensor | None = None) -> Tensor:
    """1x1 conv to one channel, ``(B, C, h, w) -> (B, 1, h, w)``, as a matrix-vector product
    over the channels-last layout (about 3x faster than the conv kernel, forward and backward)."""
    pixels = x.permute(0, 2, 3, 1)  # (B, h, w, C)
    out = torch.matmul(pixels, weight.reshape(-1, 1))
    if bias is not None:
        out = out + bias
    return out.permute(0, 3, 1, 2)


def _upsample(x: Tensor, size: tuple[int, int]) -> Tensor:
    """Bilinear (linear, weights summing to one) resize of a coarse map back to ``size``."""
    if tuple(x.shape[-2:]) == size:
        return x
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


def _pixels(x: Tensor) -> Tensor:
    """(B, C, h, w) -> the (B, h, w, C) view of its channels-last layout (copied if needed)."""
    return x.contiguous(memory_format=torch.channels_last).permute(0, 2, 3, 1)


class _Mix(torch.autograd.Function):
    """CFA's weighting and the block's feedback in one pass over the full-resolution maps.

    Inputs: ``F_a``, ``F_b`` (B, C, h, w), the difference weights ``w_a``, ``w_b`` (C,) of the
    logit ``F_a . w_a + F_b . w_b + extra`` and ``extra`` (B, 1, h, w) (bias plus the upsampled
    attention term). With ``W = sigmoid(logit)`` and ``F_agg = W F_a + (1 - W) F_b`` it returns
    ``((F_agg + F_a) / 2, (F_agg + F_b) / 2, W)``, or ``(F_agg, W)`` when ``feedback`` is False
    (the last block); ``W`` (B, 1, h, w), the modality weight of ``F_a``, carries no gradient.

    Written out because autograd runs about twice as many full-resolution passes (separate
    projections, broadcasts and gradient accumulations; each map is ~25 MB at batch 216); the
    test suite checks it against the composed ops and with ``gradcheck``.
    """

    @staticmethod
    def forward(
        ctx: Any, fa: Tensor, fb: Tensor, w_a: Tensor, w_b: Tensor, extra: Tensor, feedback: bool
    ) -> Any:
        # One dtype for everything (the maps' under bfloat16 autocast, which does not reach a
        # custom backward); the gradients go back in each input's own dtype.
        dtype = torch.promote_types(fa.dtype, fb.dtype)
        ctx.input_dtypes = (fa.dtype, fb.dtype, w_a.dtype, w_b.dtype, extra.dtype)
        ctx.set_materialize_grads(False)  # no zero maps for unused outputs (W, an unused next)
        pa, pb = _pixels(fa.to(dtype)), _pixels(fb.to(dtype))  # (B, h, w, C)
        w_a, w_b = w_a.to(dtype), w_b.to(dtype)
        logit = torch.matmul(pa, w_a.reshape(-1, 1))
        logit = logit.add_(torch.matmul(pb, w_b.reshape(-1, 1))).add_(_pixels(extra.to(dtype)))
        weight = logit.sigmoid_()  # (B, h, w, 1)
        diff = pa - pb
        ctx.feedback = feedback
        ctx.save_for_backward(pa, pb, diff, weight, w_a, w_b)
        # The recorded modality weight, a copy so that the saved one cannot be changed.
        weight_out = weight.permute(0, 3, 1, 2).clone()
        ctx.mark_non_differentiable(weight_out)
        if not feedback:
            return torch.addcmul(pb, weight, diff).permute(0, 3, 1, 2), weight_out
        # (F_agg + F_a) / 2 = F_a - (1 - W) / 2 (F_a - F_b);  (F_agg + F_b) / 2 = F_b + W / 2 (...)
        next_a = torch.addcmul(pa, weight - 1.0, diff, value=0.5)
        next_b = torch.addcmul(pb, weight, diff, value=0.5)
        return next_a.permute(0, 3, 1, 2), next_b.permute(0, 3, 1, 2), weight_out

    @staticmethod
    def backward(ctx: Any, *grads: Tensor | None) -> Any:
        pa, pb, diff, weight, w_a, w_b = ctx.saved_tensors
        channels, dtype = pa.shape[-1], pa.dtype
        grads = tuple(None if g is None else g.to(dtype) for g in grads)
        slope = weight * (1.0 - weight)  # d W / d logit
        if ctx.feedback:
            g_a = torch.zeros_like(pa) if grads[0] is None else _pixels(grads[0])
            g_b = torch.zeros_like(pb) if grads[1] is None else _pixels(grads[1])
            both = g_a + g_b
            grad_logit = (both * diff).sum(-1, keepdim=True).mul_(slope).mul_(0.5)
            flat_logit = grad_logit.reshape(-1, 1)
            # Without the logit's projections, dL/dF_a = (g_a + W (g_a + g_b)) / 2 and
            # dL/dF_b = (g_a + g_b) - dL/dF_a. Each full-size map is written in as few passes
            # as possible: the halving rides on the in-place addmm of the projection term, and
            # dL/dF_b goes into the buffer of the sum, which is no longer needed.
            grad_a = torch.addcmul(g_a, weight, both)
            grad_a.reshape(-1, channels).addmm_(flat_logit, w_a.reshape(1, -1), beta=0.5)
            grad_b = both.sub_(grad_a)  # minus dL/dF_a's projection term, added back below
            grad_b.reshape(-1, channels).addmm_(flat_logit, (w_a + w_b).reshape(1, -1))
        else:
            g = torch.zeros_like(pa) if grads[0] is None else _pixels(grads[0])
            grad_logit = (g * diff).sum(-1, keepdim=True).mul_(slope)
            flat_logit = grad_logit.reshape(-1, 1)
            grad_a = g * weight
            grad_b = g - grad_a
            # Through the logit's projections, accumulated in place (no extra full-size maps).
            grad_a.reshape(-1, channels).addmm_(flat_logit, w_a.reshape(1, -1))
            grad_b.reshape(-1, channels).addmm_(flat_logit, w_b.reshape(1, -1))
        grad_w_a = (pa.reshape(-1, channels).T @ flat_logit).reshape(w_a.shape)
        grad_w_b = (pb.reshape(-1, channels).T @ flat_logit).reshape(w_b.shape)
        out = (
            grad_a.permute(0, 3, 1, 2),
            grad_b.permute(0, 3, 1, 2),
            grad_w_a,
            grad_w_b,
            grad_logit.permute(0, 3, 1, 2),
        )
        return (*(g.to(d) for g, d in zip(out, ctx.input_dtypes, strict=True)), None)


class SpatialCrossAttention(nn.Module):
    """SCA: each modality's queries attend over the other modality's pooled keys/values.

    Args:
        channels: channels ``C`` of both feature maps.
        attention_grid: keys/values are average-pooled to at most this many positions per side.
        attention_heads: number of heads; must divide ``channels``.
        query_grid: queries are average-pooled to at most this many positions per side and the
            result is upsampled back (None: one query per pixel, the paper's layout).
    """

    def __init__(
        self,
        channels: int,
        attention_grid: int = 8,
        attention_heads: int = 1,
        query_grid: int | None = 8,
    ) -> None:
        super().__init__()
        self.channels = check_int("channels", channels, 1)
        self.attention_grid = check_int("attention_grid", attention_grid, 1, 64)
        self.attention_heads = check_int("attention_heads", attention_heads, 1, channels)
        self.query_grid = None if query_grid is None else check_int("query_grid", query_grid, 1, 64)
        if channels % attention_heads:
            raise ValueError(
                f"attention_heads must divide channels ({channels}), got {attention_heads}"
            )
        # Query, key and value keep C channels: equal head sizes let PyTorch use its fused
        # attention kernel, which never materialises the attention matrix.
        self.query_a = nn.Linear(channels, channels)
        self.query_b = nn.Linear(channels, channels)
        self.key_value_a = nn.Linear(channels, 2 * channels)
        self.key_value_b = nn.Linear(channels, 2 * channels)
        # Learned residual scales, zero at init (identity block until trained).
        self.gamma_a = nn.Parameter(torch.zeros(1))
        self.gamma_b = nn.Parameter(torch.zeros(1))

    def _heads(self, tokens: Tensor) -> Tensor:
        """(B, N, C) -> (B, heads, N, C / heads)."""
        b, n, c = tokens.shape
        return tokens.reshape(b, n, self.attention_heads, c // self.attention_heads).transpose(1, 2)

    def _attend(self, query_map: Tensor, query: nn.Linear, key_value: Tensor) -> Tensor:
        """Queries from ``query_map`` (B, C, gh, gw) over (B, N, 2C) key/values, query-shaped."""
        b, c, h, w = query_map.shape
        q = query(query_map.flatten(2).transpose(1, 2))  # (B, gh*gw, C)
        k, v = key_value.chunk(2, dim=-1)
        out = F.scaled_dot_product_attention(
            self._heads(q), self._heads(k.contiguous()), self._heads(v.contiguous())
        )
        return out.transpose(1, 2).reshape(b, h * w, c).transpose(1, 2).reshape(b, c, h, w)

    def coarse(self, fa: Tensor, fb: Tensor) -> tuple[Tensor, Tensor]:
        """The attention results ``(A_a, A_b)`` on the query grid, before scaling by gamma."""
        _check_pair(fa, fb, self.channels)
        # Pooling before the (linear) key/value projection equals pooling after it.
        pa, pb = _pool(fa, self.attention_grid), _pool(fb, self.attention_grid)
        kv_a = self.key_value_a(pa.flatten(2).transpose(1, 2))
        kv_b = self.key_value_b(pb.flatten(2).transpose(1, 2))
        if self.query_grid is None:
            qa, qb = fa, fb
        elif self.query_grid == self.attention_grid:
            qa, qb = pa, pb
        else:
            qa, qb = _pool(fa, self.query_grid), _pool(fb, self.query_grid)
        # Query from one modality, key and value from the other.
        return self._attend(qa, self.query_a, kv_b), self._attend(qb, self.query_b, kv_a)

    def _fused_projection(
        self, query: nn.Linear, key_value: nn.Linear, w_out: Tensor, with_query: bool
    ) -> tuple[Tensor, Tensor]:
        """One modality's projections as one linear map: ``[query |] key | value . w_out``.

        The value of each head is only ever used through the 1x1 weight ``w_out`` (C,) that CFA
        applies to the attention result, so its projection folds into one output per head:
        ``(P V) w = P (V w)`` and ``V w = X (W_v^T w) + b_v . w``, per head's channels."""
        c, heads = self.channels, self.attention_heads
        d = c // heads
        w_key, w_value = key_value.weight[:c], key_value.weight[c:]  # (out, in) each
        b_key, b_value = key_value.bias[:c], key_value.bias[c:]
        w_out_heads = w_out.reshape(heads, 1, d)
        w_folded = torch.bmm(w_out_heads, w_value.reshape(heads, d, c)).reshape(heads, c)
        b_folded = torch.bmm(w_out_heads, b_value.reshape(heads, d, 1)).reshape(heads)
        weights, biases = [w_key, w_folded], [b_key, b_folded]
        if with_query:
            weights.insert(0, query.weight)
            biases.insert(0, query.bias)
        return torch.cat(weights), torch.cat(biases)

    def _attend_folded(self, q: Tensor, k: Tensor, v: Tensor) -> Tensor:
        """Queries (B, Nq, C) over keys (B, Nk, C) and folded values (B, Nk, heads): (B, Nq),
        the attention result already projected (summed over the heads)."""
        b, nq, c = q.shape
        nk, heads = k.shape[1], self.attention_heads
        d = c // heads
        # Softmax attention as scaled_dot_product_attention computes it, with one value
        # channel per head (its fused kernel only saves time with full-width values).
        if heads == 1:  # plain batched matmuls: no head axis to fold
            scores = torch.bmm(q, k.transpose(1, 2)).mul_(d**-0.5).softmax(dim=-1)
            return torch.bmm(scores, v).reshape(b, nq)
        qh = q.reshape(b, nq, heads, d).transpose(1, 2)  # (B, heads, Nq, d)
        kh = k.reshape(b, nk, heads, d).permute(0, 2, 3, 1)  # (B, heads, d, Nk)
        scores = torch.matmul(qh, kh).mul_(d**-0.5).softmax(dim=-1)
        out = torch.matmul(scores, v.transpose(1, 2).unsqueeze(-1))  # (B, heads, Nq, 1)
        return out.sum(dim=1).reshape(b, nq)

    def coarse_logits(
        self, fa: Tensor, fb: Tensor, w_a: Tensor, w_b: Tensor
    ) -> tuple[Tensor, Tensor]:
        """The attention results projected by 1x1 weights, ``(A_a . w_a, A_b . w_b)``, each
        (B, 1, gh, gw) on the query grid, before scaling by gamma: what :class:`CSCABlock`
        needs of :meth:`coarse`, computed without building ``A_a``, ``A_b`` (C channels)."""
        _check_pair(fa, fb, self.channels)
        c = self.channels
        b, _, h, w = fa.shape
        heads = self.attention_heads
        shared = self.query_grid == self.attention_grid  # the queries' tokens are the keys'
        # Both modalities, and then both directions, go through each step as one batch (half
        # the small kernels). Modality a's tokens give its queries (direction a) and its keys
        # and values for modality b's queries, whose result CFA projects with w_b, and the
        # other way round.
        tokens = torch.stack(
            (_pool_tokens(fa, self.attention_grid), _pool_tokens(fb, self.attention_grid))
        )  # (2, B, N, C)
        fused = (
            self._fused_projection(self.query_a, self.key_value_a, w_b, shared),
            self._fused_projection(self.query_b, self.key_value_b, w_a, shared),
        )
        weight = torch.stack([f[0] for f in fused]).transpose(1, 2)  # (2, C, outputs)
        bias = torch.stack([f[1] for f in fused]).unsqueeze(1)  # (2, 1, outputs)
        proj = torch.baddbmm(bias, tokens.flatten(1, 2), weight)  # (2, B * N, outputs)
        # split, not slices: its backward joins the pieces' gradients in one pass.
        if shared:
            q, k, v = proj.split([c, c, heads], dim=-1)
            q = q.reshape(2 * b, -1, c)
            gh, gw = min(self.attention_grid, h), min(self.attention_grid, w)
        else:
            grid = self.query_grid if self.query_grid is not None else max(h, w)
            k, v = proj.split([c, heads], dim=-1)
            q = torch.cat(
                (self.query_a(_pool_tokens(fa, grid)), self.query_b(_pool_tokens(fb, grid)))
            )
            gh, gw = min(grid, h), min(grid, w)
        # Direction a attends over modality b's keys and values: swap the modality halves.
        k, v = k.flip(0).reshape(2 * b, -1, c), v.flip(0).reshape(2 * b, -1, heads)
        logits = self._attend_folded(q, k, v).reshape(2, b, 1, gh, gw)
        return logits[0], logits[1]

    def forward(self, fa: Tensor, fb: Tensor) -> tuple[Tensor, Tensor]:
        """The refined maps ``(F_a + gamma_a up(A_a), F_b + gamma_b up(A_b))``, input-shaped."""
        att_a, att_b = self.coarse(fa, fb)
        size = (fa.shape[-2], fa.shape[-1])
        return (
            torch.addcmul(fa, self.gamma_a, _upsample(att_a, size)),
            torch.addcmul(fb, self.gamma_b, _upsample(att_b, size)),
        )


class CrossFusionAggregation(nn.Module):
    """CFA: per-pixel softmax weights over the two modalities from the SCA outputs."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.channels = check_int("channels", channels, 1)
        self.weight_conv = nn.Conv2d(2 * channels, 2, 1)

    def logit_difference_weights(self) -> tuple[Tensor, Tensor, Tensor]:
        """``(w_a, w_b, bias)`` of the 1x1 conv giving ``logit_a - logit_b`` (C -> 1 each).

        A two-way softmax is the logistic of the logit difference, so one output channel
        carries all of CFA's information."""
        weight = self.weight_conv.weight[0:1] - self.weight_conv.weight[1:2]  # (1, 2C, 1, 1)
        w_a, w_b = weight.split(self.channels, dim=1)
        bias = self.weight_conv.bias
        return w_a, w_b, (bias[0:1] - bias[1:2]) if bias is not None else torch.zeros(1)

    def modality_weights(self, att_a: Tensor, att_b: Tensor) -> Tensor:
        """``(B, 2, h, w)`` weights, channel 0 for modality a; they sum to 1 at each pixel."""
        w_a, w_b, bias = self.logit_difference_weights()
        weight_a = torch.sigmoid(F.conv2d(att_a, w_a, bias) + F.conv2d(att_b, w_b))
        return torch.cat((weight_a, 1.0 - weight_a), dim=1)

    def forward(
        self, att_a: Tensor, att_b: Tensor, fa: Tensor, fb: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Return ``(F_agg, W)``: ``F_agg = W_a * F_a + W_b * F_b`` re-weights the raw maps."""
        weights = self.modality_weights(att_a, att_b)
        return torch.addcmul(fb, weights[:, :1], fa - fb), weights


class CSCAOutput(NamedTuple):
    """Result of a :class:`CSCABlock`."""

    aggregated: Tensor | None  #: F_agg, (B, C, h, w) (None if skipped: return_aggregated)
    next_a: Tensor | None  #: (F_agg + F_a) / 2, input of branch a's next layer (None if skipped)
    next_b: Tensor | None  #: (F_agg + F_b) / 2, input of branch b's next layer (None if skipped)
    weights: Tensor  #: (B, 2, h, w) modality weights [W_a, W_b], detached


class CSCABlock(nn.Module):
    """SCA followed by CFA on two same-shaped feature maps.

    ``forward`` equals ``cfa(*sca(fa, fb), fa, fb)`` (the test suite checks it) but never builds
    the full-resolution SCA outputs: CFA's logits are split into a full-resolution term on the
    inputs and an upsampled single-channel term on the coarse attention results.

    Example:
        >>> block = CSCABlock(8, attention_grid=4)
        >>> out = block(torch.rand(2, 8, 10, 10), torch.rand(2, 8, 10, 10))
        >>> tuple(out.aggregated.shape), tuple(out.weights.shape)
        ((2, 8, 10, 10), (2, 2, 10, 10))
    """

    def __init__(
        self,
        channels: int,
        attention_grid: int = 8,
        attention_heads: int = 1,
        query_grid: int | None = 8,
    ) -> None:
        super().__init__()
        self.sca = SpatialCrossAttention(channels, attention_grid, attention_heads, query_grid)
        self.cfa = CrossFusionAggregation(channels)

    def forward(
        self, fa: Tensor, fb: Tensor, return_next: bool = True, return_aggregated: bool = True
    ) -> CSCAOutput:
        """Fuse ``fa`` and ``fb``; ``return_next=False`` skips the next-layer maps (last block),
        ``return_aggregated=False`` skips ``F_agg`` where only the next-layer maps are used."""
        w_a, w_b, bias = self.cfa.logit_difference_weights()
        w_a, w_b = w_a.reshape(-1), w_b.reshape(-1)
        # logit(F + gamma up(A)) = logit(F) + up(gamma logit_nobias(A)) for 1x1 conv + bilinear.
        logit_a, logit_b = self.sca.coarse_logits(fa, fb, w_a, w_b)
        coarse_logit = self.sca.gamma_a * logit_a + self.sca.gamma_b * logit_b
        extra = _upsample(coarse_logit, (fa.shape[-2], fa.shape[-1])) + bias.reshape(1, 1, 1, 1)
        *outputs, weight_a = _Mix.apply(fa, fb, w_a, w_b, extra, return_next)
        weights = torch.cat((weight_a, 1.0 - weight_a), dim=1)  # the recorded modality weights
        if not return_next:  # last block: F_agg only
            return CSCAOutput(outputs[0], None, None, weights)
        next_a, next_b = outputs
        # F_agg = next_a + next_b - (F_a + F_b) / 2; the encoder skips it between blocks.
        aggregated = (next_a + next_b).sub_(fa + fb, alpha=0.5) if return_aggregated else None
        return CSCAOutput(aggregated, next_a, next_b, weights)
