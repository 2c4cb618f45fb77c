"""Tests for the visuo-tactile fusion encoders (CPU, small batches)."""

from __future__ import annotations

import doctest
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import encoders
from encoders import (
    CrossFusionAggregation,
    CSCABlock,
    CSCAEncoder,
    SegmentationOnlyEncoder,
    SpatialCrossAttention,
    VisuoTactileEncoder,
    available_encoders,
    conv_output_size,
    make_encoder,
    register_encoder,
)
from encoders.registry import ENCODERS

REPO_ROOT = Path(__file__).resolve().parents[1]
NAMES = ["csca", "ef", "lf", "so"]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _inputs(
    batch: int = 2, size: int = 64, seg_channels: int = 1, tactile_channels: int = 1, seed: int = 0
) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    seg = torch.randint(0, 3, (batch, seg_channels, size, size), generator=gen, dtype=torch.uint8)
    tac = torch.randint(
        0, 256, (batch, tactile_channels, size, size), generator=gen, dtype=torch.uint8
    )
    return seg, tac


def test_registry_lists_builtins() -> None:
    assert set(NAMES) <= set(available_encoders())


@pytest.mark.parametrize("size", [64, 84, 128])
@pytest.mark.parametrize("name", NAMES)
def test_output_shapes(name: str, size: int) -> None:
    torch.manual_seed(0)
    enc = make_encoder(name, image_size=size)
    seg, tac = _inputs(size=size)
    with torch.no_grad():
        z = enc(seg, tac)
        feats = enc.features(seg, tac)
    side = conv_output_size(size)
    per_branch = 32 * side * side
    assert enc.out_dim == 50 and z.shape == (2, 50)
    assert enc.repr_dim == (2 * per_branch if name == "lf" else per_branch)
    assert feats.shape == (2, enc.repr_dim)
    assert torch.isfinite(z).all() and (z.abs() < 1).all()  # tanh head


@pytest.mark.parametrize("name", NAMES)
def test_frame_stacks_and_custom_sizes(name: str) -> None:
    enc = make_encoder(
        name, seg_channels=3, tactile_channels=2, image_size=64, embed_dim=16, num_filters=8
    )
    seg, tac = _inputs(seg_channels=3, tactile_channels=2)
    with torch.no_grad():
        assert enc(seg, tac).shape == (2, 16)
    assert enc.out_dim == 16


def test_conv_output_size_matches_drq() -> None:
    assert [conv_output_size(s) for s in (64, 84, 128)] == [25, 35, 57]


@pytest.mark.parametrize("name", NAMES)
def test_uint8_and_float_inputs_are_normalised_alike(name: str) -> None:
    torch.manual_seed(0)
    enc = make_encoder(name, image_size=64)
    seg, tac = _inputs()
    with torch.no_grad():
        a = enc(seg, tac)
        b = enc(seg.float(), tac.float() / 255.0)  # float labels; float tactile in [0, 1]
    torch.testing.assert_close(a, b)


@pytest.mark.parametrize("name", ["csca", "lf", "ef"])
def test_gradients_reach_both_branches(name: str) -> None:
    torch.manual_seed(0)
    enc = make_encoder(name, image_size=64)
    seg_u8, tac_u8 = _inputs()
    seg = seg_u8.float().requires_grad_()
    tac = (tac_u8.float() / 255).requires_grad_()
    enc(seg, tac).square().sum().backward()
    assert seg.grad is not None and seg.grad.abs().sum() > 0
    assert tac.grad is not None and tac.grad.abs().sum() > 0
    if name != "ef":
        for branch in (enc.seg_cnn, enc.tactile_cnn):
            assert branch.convs[0].weight.grad.abs().sum() > 0
    if name == "csca":
        # gamma starts at 0, but its gradient must not be zero or attention never switches on.
        for block in enc.blocks:
            assert block.sca.gamma_a.grad.abs() > 0 and block.sca.gamma_b.grad.abs() > 0
            assert block.cfa.weight_conv.weight.grad.abs().sum() > 0


def test_segmentation_only_ignores_tactile() -> None:
    torch.manual_seed(0)
    enc = SegmentationOnlyEncoder(image_size=64)
    seg, tac = _inputs()
    tac2 = 255 - tac
    with torch.no_grad():
        a = enc(seg, tac)
        torch.testing.assert_close(a, enc(seg, tac2))
        torch.testing.assert_close(a, enc(seg, None))
    tac_f = tac.float().requires_grad_()
    enc(seg, tac_f).sum().backward()
    assert tac_f.grad is None


def test_cfa_weights_are_a_partition_of_unity() -> None:
    torch.manual_seed(0)
    cfa = CrossFusionAggregation(8)
    att_a, att_b = torch.randn(3, 8, 9, 9) * 10, torch.randn(3, 8, 9, 9) * 10
    fa, fb = torch.randn(3, 8, 9, 9), torch.randn(3, 8, 9, 9)
    agg, w = cfa(att_a, att_b, fa, fb)
    assert w.shape == (3, 2, 9, 9)
    assert ((w >= 0) & (w <= 1)).all()
    torch.testing.assert_close(w.sum(dim=1), torch.ones(3, 9, 9))
    torch.testing.assert_close(agg, w[:, :1] * fa + w[:, 1:] * fb)


def test_encoder_exposes_modality_weights() -> None:
    torch.manual_seed(0)
    enc = CSCAEncoder(image_size=64, num_blocks=4)
    assert enc.modality_weights == []
    seg, tac = _inputs(batch=3)
    enc(seg, tac)
    weights = enc.modality_weights
    assert [tuple(w.shape) for w in weights] == [
        (3, 2, 31, 31),
        (3, 2, 29, 29),
        (3, 2, 27, 27),
        (3, 2, 25, 25),
    ]
    for w in weights:
        assert not w.requires_grad
        assert ((w >= 0) & (w <= 1)).all()
        torch.testing.assert_close(w.sum(dim=1), torch.ones_like(w[:, 0]))


def test_csca_block_skip_connections_and_identity_init() -> None:
    torch.manual_seed(0)
    block = CSCABlock(8, attention_grid=4)
    fa, fb = torch.rand(2, 8, 11, 11), torch.rand(2, 8, 11, 11)
    att_a, att_b = block.sca(fa, fb)
    # gamma = 0 at init: SCA passes features through unchanged.
    torch.testing.assert_close(att_a, fa)
    torch.testing.assert_close(att_b, fb)
    out = block(fa, fb)
    torch.testing.assert_close(out.next_a, (out.aggregated + fa) / 2)
    torch.testing.assert_close(out.next_b, (out.aggregated + fb) / 2)
    last = block(fa, fb, return_next=False)
    assert last.next_a is None and last.next_b is None
    torch.testing.assert_close(last.aggregated, out.aggregated)


@pytest.mark.parametrize("heads", [1, 2])
@pytest.mark.parametrize("grid", [3, 16])
def test_spatial_cross_attention_matches_reference(heads: int, grid: int) -> None:
    """Query from one modality, key/value from the other, keys/values pooled to the grid."""
    torch.manual_seed(0)
    c, h, w = 8, 6, 6
    sca = SpatialCrossAttention(c, attention_grid=grid, attention_heads=heads)
    with torch.no_grad():
        sca.gamma_a.fill_(0.7)
        sca.gamma_b.fill_(-0.3)
    fa, fb = torch.randn(2, c, h, w), torch.randn(2, c, h, w)
    # channels-last inputs (as inside CSCAEncoder) must give the same result.
    out_a, out_b = sca(fa.contiguous(memory_format=torch.channels_last), fb)

    def reference(query_in, kv_in, q_lin, kv_lin, gamma):
        g = min(grid, h)
        pooled = torch.nn.functional.adaptive_avg_pool2d(kv_in, g).flatten(2).transpose(1, 2)
        q = q_lin(query_in.flatten(2).transpose(1, 2))  # (B, N, C)
        k, v = kv_lin(pooled).chunk(2, dim=-1)
        d = c // heads
        outs = []
        for i in range(heads):
            sl = slice(i * d, (i + 1) * d)
            att = (q[..., sl] @ k[..., sl].transpose(1, 2) / math.sqrt(d)).softmax(-1)
            outs.append(att @ v[..., sl])
        out = torch.cat(outs, dim=-1).transpose(1, 2).reshape(query_in.shape)
        return query_in + gamma * out

    ref_a = reference(fa, fb, sca.query_a, sca.key_value_b, 0.7)
    ref_b = reference(fb, fa, sca.query_b, sca.key_value_a, -0.3)
    torch.testing.assert_close(out_a, ref_a, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(out_b, ref_b, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_output(name: str) -> None:
    seg, tac = _inputs()
    outs = []
    for _ in range(2):
        torch.manual_seed(123)
        enc = make_encoder(name, image_size=64)
        with torch.no_grad():
            outs.append(enc(seg, tac))
    torch.testing.assert_close(outs[0], outs[1], rtol=0, atol=0)


def test_import_needs_torch_and_numpy_alone() -> None:
    # The encoders are usable in a project that has no simulator: no engine, no SB3, and none
    # of the core (nor gymnasium or scipy, which the core brings).
    code = (
        "import sys, encoders\n"
        "bad = {'pybullet', 'sapien', 'stable_baselines3', 'backends', 'agents',\n"
        "       'tactile_core', 'gymnasium', 'scipy'}\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in bad))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True, check=True
    )
    assert proc.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"image_size": 32}, "image_size"),
        ({"image_size": 200}, "image_size"),
        ({"image_size": 64.0}, "image_size"),
        ({"seg_channels": 0}, "seg_channels"),
        ({"tactile_channels": -1}, "tactile_channels"),
        ({"embed_dim": 0}, "embed_dim"),
        ({"num_filters": 0}, "num_filters"),
        ({"seg_max_label": 0}, "seg_max_label"),
        ({"tactile_max_value": float("inf")}, "tactile_max_value"),
        ({"tactile_max_value": -1}, "tactile_max_value"),
        ({"seg_channels": True}, "seg_channels"),
    ],
)
@pytest.mark.parametrize("name", NAMES)
def test_bad_constructor_args(name: str, kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        make_encoder(name, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"attention_grid": 0}, "attention_grid"),
        ({"attention_heads": 3}, "attention_heads"),
        ({"num_blocks": 0}, "num_blocks"),
        ({"num_blocks": 5}, "num_blocks"),
    ],
)
def test_bad_csca_args(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        CSCAEncoder(image_size=64, **kwargs)


def test_unknown_constructor_kwarg_is_rejected() -> None:
    with pytest.raises(TypeError):
        make_encoder("ef", attention_grid=8)


@pytest.mark.parametrize("name", NAMES)
def test_bad_forward_inputs(name: str) -> None:
    enc = make_encoder(name, image_size=64)
    seg, tac = _inputs()
    big_seg, big_tac = _inputs(size=84)
    with pytest.raises(ValueError, match=r"segmentation: expected shape \(B, 1, 64, 64\)"):
        enc(big_seg, tac)
    with pytest.raises(ValueError, match="segmentation"):
        enc(seg[0], tac)  # missing batch dim
    with pytest.raises(ValueError, match="segmentation"):
        enc(torch.cat((seg, seg), dim=1), tac)  # wrong channel count
    if name == "so":
        return
    with pytest.raises(ValueError, match=r"tactile: expected shape \(B, 1, 64, 64\)"):
        enc(seg, big_tac)
    with pytest.raises(ValueError, match="tactile"):
        enc(seg, None)
    with pytest.raises(ValueError, match="batch size"):
        enc(seg, tac[:1])


@pytest.mark.parametrize("name", NAMES)
def test_rgb_images_and_frame_stacks(name: str) -> None:
    """3-channel camera and gel images, and (B, k, C, H, W) stacks folded frame-major."""
    torch.manual_seed(0)
    enc = make_encoder(
        name, image_size=64, seg_channels=6, tactile_channels=6, seg_max_label=255, num_filters=8
    )
    gen = torch.Generator().manual_seed(1)
    rgb = torch.randint(0, 256, (2, 2, 3, 64, 64), generator=gen, dtype=torch.uint8)
    gel = torch.randint(0, 256, (2, 2, 3, 64, 64), generator=gen, dtype=torch.uint8)
    with torch.no_grad():
        stacked = enc(rgb, gel)
        folded = enc(rgb.reshape(2, 6, 64, 64), gel.reshape(2, 6, 64, 64))
        as_float = enc(rgb.flatten(1, 2).float(), gel.flatten(1, 2).float() / 255)
    assert stacked.shape == (2, enc.out_dim) and torch.isfinite(stacked).all()
    torch.testing.assert_close(stacked, folded, rtol=0, atol=0)
    torch.testing.assert_close(stacked, as_float)  # uint8 / 255 == the float image in [0, 1]
    with pytest.raises(ValueError, match=r"segmentation: expected shape \(B, 6, 64, 64\)"):
        enc(rgb[:, :1], gel)  # one frame where the encoder expects two


def test_tactile_max_value_scales_integer_tactile() -> None:
    torch.manual_seed(0)
    enc = make_encoder("ef", image_size=64, tactile_max_value=2.0, num_filters=8)
    seg, _ = _inputs()
    labels = seg.clone()  # labels 0..2 as the "tactile" image
    with torch.no_grad():
        torch.testing.assert_close(enc(seg, labels), enc(seg, labels.float() / 2.0))


def test_csca_block_rejects_mismatched_maps() -> None:
    block = CSCABlock(8)
    with pytest.raises(ValueError, match="same shape"):
        block(torch.rand(1, 8, 5, 5), torch.rand(1, 8, 6, 6))


def test_make_encoder_unknown_name_lists_valid_names() -> None:
    with pytest.raises(ValueError, match="csca, ef, lf, so"):
        make_encoder("transformer")


def test_register_custom_encoder() -> None:
    @register_encoder("mean")
    class MeanEncoder(VisuoTactileEncoder):
        def __init__(self, **kwargs: object) -> None:
            super().__init__(**kwargs)
            self.repr_dim = 2
            self._build_head()

        def _encode(self, segmentation: torch.Tensor, tactile: torch.Tensor) -> torch.Tensor:
            return torch.stack((segmentation.mean((1, 2, 3)), tactile.mean((1, 2, 3))), dim=1)

    builtin_csca = ENCODERS.get("csca")
    try:
        enc = make_encoder("mean", image_size=64, embed_dim=4)
        assert isinstance(enc, MeanEncoder)
        assert enc(*_inputs()).shape == (2, 4)
        assert "mean" in available_encoders()
        with pytest.raises(ValueError, match="unknown encoder 'Mean'"):
            make_encoder("Mean")  # names are exact, as in every registry
        with pytest.raises(ValueError, match="already registered"):
            register_encoder("csca")(MeanEncoder)
        register_encoder("csca", overwrite=True)(MeanEncoder)
        assert isinstance(make_encoder("csca", image_size=64), MeanEncoder)
        with pytest.raises(ValueError, match="VisuoTactileEncoder"):
            register_encoder("bad")(torch.nn.Linear)
        with pytest.raises(ValueError, match="name"):
            register_encoder("")
    finally:
        ENCODERS.remove("mean")
        register_encoder("csca", overwrite=True)(builtin_csca)
    assert "bad" not in ENCODERS and ENCODERS.get("csca") is builtin_csca


def test_docstring_examples_run() -> None:
    for module in (encoders, encoders.fusion, encoders.csca):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.attempted > 0, module.__name__
        assert result.failed == 0, module.__name__
