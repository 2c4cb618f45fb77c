"""DrQ random shift: exact integer shifts with replicate borders, labels kept exactly."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from agents.augment import random_shift


def _labels(b: int = 16, size: int = 32) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return torch.randint(0, 3, (b, 1, size, size), generator=g, dtype=torch.uint8)


def test_segmentation_labels_keep_their_values() -> None:
    seg = _labels()
    out = random_shift(seg, pad=4, generator=torch.Generator().manual_seed(1))
    assert out.dtype == torch.uint8 and out.shape == seg.shape
    assert set(out.unique().tolist()) <= {0, 1, 2}
    # Float label maps (e.g. labels already cast) stay integral too: no interpolation.
    out_f = random_shift(seg.float(), pad=4, generator=torch.Generator().manual_seed(1))
    assert torch.equal(out_f, out.float())


def test_each_sample_is_a_replicate_padded_integer_crop() -> None:
    pad, size = 3, 20
    imgs = torch.randint(0, 256, (24, 2, size, size), dtype=torch.uint8)
    out = random_shift(imgs, pad=pad, generator=torch.Generator().manual_seed(2))
    padded = F.pad(imgs.float(), (pad, pad, pad, pad), mode="replicate")
    seen = set()
    for i in range(len(imgs)):
        matches = [
            (dy, dx)
            for dy in range(2 * pad + 1)
            for dx in range(2 * pad + 1)
            if torch.equal(padded[i, :, dy : dy + size, dx : dx + size], out[i].float())
        ]
        assert matches, f"sample {i} is not a crop of its padded image"
        seen.add(matches[0])
    assert len(seen) > 5  # offsets differ between samples


def test_zero_pad_is_identity_and_generator_makes_it_reproducible() -> None:
    seg = _labels()
    assert random_shift(seg, pad=0) is seg
    a = random_shift(seg, 4, torch.Generator().manual_seed(5))
    b = random_shift(seg, 4, torch.Generator().manual_seed(5))
    assert torch.equal(a, b)
