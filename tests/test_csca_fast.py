"""The CPU-cheap CSCA (coarse attention, CFA split by linearity, the hand-written mixing
backward) computes exactly what the composed ops it replaces compute."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from encoders.csca import CSCABlock, SpatialCrossAttention, _Mix, _pool, _project


@pytest.mark.parametrize(("h", "w", "grid"), [(29, 29, 16), (61, 61, 8), (25, 27, 8), (5, 5, 8)])
@pytest.mark.parametrize("channels_last", [True, False])
def test_matmul_pooling_equals_adaptive_average_pooling(
    h: int, w: int, grid: int, channels_last: bool
) -> None:
    x = torch.randn(3, 5, h, w, dtype=torch.float64)
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    expected = F.adaptive_avg_pool2d(x, (min(grid, h), min(grid, w)))
    torch.testing.assert_close(_pool(x, grid), expected)


def test_projection_equals_one_by_one_conv() -> None:
    x = torch.randn(2, 6, 7, 9, dtype=torch.float64).contiguous(memory_format=torch.channels_last)
    weight, bias = torch.randn(1, 6, 1, 1, dtype=torch.float64), torch.randn(1, dtype=torch.float64)
    torch.testing.assert_close(_project(x, weight, bias), F.conv2d(x, weight, bias))


@pytest.mark.parametrize(
    ("feedback", "outputs"), [(True, (0, 1)), (True, (0,)), (True, (1,)), (False, ())]
)
def test_mixing_backward_matches_finite_differences(feedback: bool, outputs: tuple) -> None:
    """``_Mix`` (weights, projections and feedback with a hand-written backward) passes
    ``gradcheck`` for every input, the channels-last layout included."""
    torch.manual_seed(0)
    fa, fb = (
        torch.randn(2, 3, 4, 5, dtype=torch.float64)
        .contiguous(memory_format=torch.channels_last)
        .requires_grad_()
        for _ in range(2)
    )
    w_a, w_b = (torch.randn(3, dtype=torch.float64, requires_grad=True) for _ in range(2))
    extra = torch.randn(2, 1, 4, 5, dtype=torch.float64, requires_grad=True)

    def mix(*args: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = _Mix.apply(*args, feedback)  # the maps, then the (gradient-free) weight
        return tuple(out[k] for k in outputs) if feedback else (out[0],)

    assert torch.autograd.gradcheck(mix, (fa, fb, w_a, w_b, extra))


def _reference_sca(sca: SpatialCrossAttention, fa: torch.Tensor, fb: torch.Tensor) -> tuple:
    """Textbook SCA: pooled queries (or one per pixel), pooled keys/values, upsampled result."""

    def tokens(x: torch.Tensor, grid: int | None) -> torch.Tensor:
        if grid is not None:
            x = F.adaptive_avg_pool2d(x, (min(grid, x.shape[-2]), min(grid, x.shape[-1])))
        return x.flatten(2).transpose(1, 2), x.shape[-2:]

    def attend(q_in, kv_in, q_lin, kv_lin, gamma, f):
        q_tokens, q_hw = tokens(q_in, sca.query_grid)
        kv_tokens, _ = tokens(kv_in, sca.attention_grid)
        q, (k, v) = q_lin(q_tokens), kv_lin(kv_tokens).chunk(2, dim=-1)
        heads, c = sca.attention_heads, sca.channels
        d = c // heads
        parts = []
        for i in range(heads):
            sl = slice(i * d, (i + 1) * d)
            att = (q[..., sl] @ k[..., sl].transpose(1, 2) / math.sqrt(d)).softmax(-1)
            parts.append(att @ v[..., sl])
        out = torch.cat(parts, -1).transpose(1, 2).reshape(f.shape[0], c, *q_hw)
        out = F.interpolate(out, size=f.shape[-2:], mode="bilinear", align_corners=False)
        return f + gamma * out

    return (
        attend(fa, fb, sca.query_a, sca.key_value_b, sca.gamma_a, fa),
        attend(fb, fa, sca.query_b, sca.key_value_a, sca.gamma_b, fb),
    )


@pytest.mark.parametrize(("attention_grid", "query_grid"), [(4, 4), (6, 3), (4, None)])
@pytest.mark.parametrize("heads", [1, 2])
def test_sca_matches_textbook_attention(
    attention_grid: int, query_grid: int | None, heads: int
) -> None:
    torch.manual_seed(0)
    sca = SpatialCrossAttention(8, attention_grid, heads, query_grid).double()
    with torch.no_grad():
        sca.gamma_a.fill_(0.7)
        sca.gamma_b.fill_(-0.4)
    fa = torch.randn(2, 8, 11, 11, dtype=torch.float64)
    fb = torch.randn(2, 8, 11, 11, dtype=torch.float64)
    for got, want in zip(sca(fa, fb), _reference_sca(sca, fa, fb), strict=True):
        torch.testing.assert_close(got, want)


@pytest.mark.parametrize("return_next", [True, False])
@pytest.mark.parametrize("query_grid", [4, None])
def test_block_equals_cfa_over_sca_values_and_gradients(
    return_next: bool, query_grid: int | None
) -> None:
    """The block's split-logit path equals ``cfa(*sca(fa, fb), fa, fb)``, gradients included."""
    torch.manual_seed(0)
    block = CSCABlock(8, 4, 2, query_grid).double()
    with torch.no_grad():
        block.sca.gamma_a.fill_(0.7)
        block.sca.gamma_b.fill_(-0.4)
    fa = torch.randn(2, 8, 11, 11, dtype=torch.float64, requires_grad=True)
    fb = torch.randn(2, 8, 11, 11, dtype=torch.float64, requires_grad=True)

    out = block(fa, fb, return_next=return_next)
    ref_agg, ref_weights = block.cfa(*block.sca(fa, fb), fa, fb)
    torch.testing.assert_close(out.aggregated, ref_agg)
    torch.testing.assert_close(out.weights, ref_weights)
    if return_next:
        torch.testing.assert_close(out.next_a, (ref_agg + fa) / 2)
        torch.testing.assert_close(out.next_b, (ref_agg + fb) / 2)

    def loss(agg, na, nb):
        total = (agg * torch.linspace(-1, 1, agg.numel()).view_as(agg).double()).sum()
        if na is not None:
            total = total + (na**2).sum() - (nb * 0.3).sum()
        return total

    params = [fa, fb, *block.parameters()]
    got = torch.autograd.grad(loss(out.aggregated, out.next_a, out.next_b), params)
    ref_next = ((ref_agg + fa) / 2, (ref_agg + fb) / 2) if return_next else (None, None)
    want = torch.autograd.grad(loss(ref_agg, *ref_next), params)
    for g, w in zip(got, want, strict=True):
        torch.testing.assert_close(g, w)


def test_csca_trains_under_bfloat16_autocast() -> None:
    """precision="bf16" runs the encoder under autocast, which does not reach a custom
    backward: the mixing step must cast itself and hand back gradients in each input's dtype."""
    from encoders import make_encoder

    torch.manual_seed(0)
    encoder = make_encoder("csca", image_size=64)
    seg = torch.randint(0, 3, (2, 1, 64, 64), dtype=torch.uint8)
    tac = torch.randint(0, 256, (2, 1, 64, 64), dtype=torch.uint8)
    encoder(seg, tac).square().sum().backward()
    reference = [p.grad.clone() for p in encoder.parameters()]
    encoder.zero_grad()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = encoder(seg, tac)
    assert out.dtype == torch.bfloat16
    out.float().square().sum().backward()
    for p, ref in zip(encoder.parameters(), reference, strict=True):
        assert p.grad is not None and p.grad.dtype == torch.float32
        # bfloat16 keeps ~3 significant digits: the gradients point the same way.
        cosine = F.cosine_similarity(p.grad.flatten(), ref.flatten(), dim=0)
        assert cosine > 0.9 or ref.abs().max() < 1e-6, cosine


def test_bench_agent_reads_encoder_settings_and_refuses_bad_ones() -> None:
    # The CSCA cost benchmark times settings side by side as "name:key=value;key=value".
    from benchmarks.bench_agent import encoder_spec

    assert encoder_spec("csca") == ("csca", {})
    assert encoder_spec("csca:num_filters=24;query_grid=None") == (
        "csca",
        {"num_filters": 24, "query_grid": None},
    )
    with pytest.raises(ValueError, match="num_blocks must be an integer"):
        encoder_spec("csca:num_blocks=two")
    with pytest.raises(ValueError, match="expected name:key=value"):
        encoder_spec("csca:num_blocks")


def test_bench_agent_cost_over_ef_is_taken_round_by_round() -> None:
    # Known answers: EF's rate over the method's in each round, median and range; a round
    # where both slow down alike leaves the ratio unchanged.
    from benchmarks.bench_agent import cost_vs_reference

    rates = {"ours-ef": [10.0, 5.0, 8.0], "ours-csca": [4.0, 2.5, 2.0]}
    cost = cost_vs_reference(rates, "ours-ef")
    assert cost["ours-csca"] == {"median": 2.5, "min": 2.0, "max": 4.0}
    assert cost["ours-ef"] == {"median": 1.0, "min": 1.0, "max": 1.0}
    with pytest.raises(ValueError):  # rounds missing for one method
        cost_vs_reference({"ours-ef": [1.0, 2.0], "ours-lf": [1.0]}, "ours-ef")


def test_csca_encoder_equals_the_composed_modules_with_fixed_weights() -> None:
    """The whole encoder (pooled tokens, folded value projections, both directions batched,
    the fused mixing) gives the embedding and gradients of the same weights run through the
    composed modules, ``cfa(*sca(fa, fb), fa, fb)`` per block, within float32 rounding."""
    from encoders import make_encoder
    from encoders.base import flatten_features

    torch.manual_seed(0)
    encoder = make_encoder("csca", image_size=64).to(memory_format=torch.channels_last)
    with torch.no_grad():  # nonzero residual scales: the attention path counts
        for i, block in enumerate(encoder.blocks):
            block.sca.gamma_a.fill_(0.5 + 0.1 * i)
            block.sca.gamma_b.fill_(-0.3 - 0.1 * i)
    seg = torch.randint(0, 3, (4, 1, 64, 64), dtype=torch.uint8)
    tactile = torch.randint(0, 256, (4, 1, 64, 64), dtype=torch.uint8)

    def composed() -> torch.Tensor:
        fa, fb = encoder._prepare(seg, tactile)
        for layer in range(4):
            fa, fb = encoder.seg_cnn.layer(layer, fa), encoder.tactile_cnn.layer(layer, fb)
            if layer < encoder.first_block_layer:
                continue
            block = encoder.blocks[layer - encoder.first_block_layer]
            aggregated, _ = block.cfa(*block.sca(fa, fb), fa, fb)
            fa, fb = (aggregated + fa) / 2, (aggregated + fb) / 2
        return encoder.head(flatten_features(aggregated))

    weight = torch.randn(4, encoder.out_dim)
    params = list(encoder.parameters())
    got = encoder(seg, tactile)
    want = composed()
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
    grads = torch.autograd.grad((got * weight).sum(), params)
    ref = torch.autograd.grad((want * weight).sum(), params)
    scale = max(float(r.abs().max()) for r in ref)
    for g, r in zip(grads, ref, strict=True):
        torch.testing.assert_close(g, r, atol=1e-5 * scale, rtol=1e-4)
