"""DrQ random-shift augmentation with exact integer shifts.

Padding by ``pad`` pixels (replicate) followed by a random ``H x W`` crop is the same as
shifting the image by an integer offset in ``[-pad, pad]`` on each axis and clamping the source
index to the border. We do that with two ``gather`` calls on the raw (uint8) tensor: no
interpolation, so segmentation labels keep their exact values, no padded copy is built, and the
work happens on 1-byte pixels before the encoder converts them to float.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["random_shift"]


def random_shift(images: Tensor, pad: int, generator: torch.Generator | None = None) -> Tensor:
    """Shift each image of ``images`` (B, C, H, W) by its own random integer offset.

    Args:
        images: batch of images of any dtype; all channels of a sample move together.
        pad: maximal shift in pixels (the DrQ padding); 0 returns ``images`` unchanged.
        generator: torch generator for the offsets (on the images' device).

    Returns:
        A new tensor of the same shape and dtype whose values are a subset of the input's.
    """
    if pad == 0:
        return images
    b, c, h, w = images.shape
    device = images.device
    # One (dy, dx) per sample, uniform over the (2 pad + 1)^2 crops of the padded image.
    shift = torch.randint(0, 2 * pad + 1, (b, 2), device=device, generator=generator) - pad
    rows = (torch.arange(h, device=device) + shift[:, :1]).clamp_(0, h - 1)  # (B, H)
    cols = (torch.arange(w, device=device) + shift[:, 1:]).clamp_(0, w - 1)  # (B, W)
    out = images.gather(2, rows[:, None, :, None].expand(b, c, h, w))
    return out.gather(3, cols[:, None, None, :].expand(b, c, h, w))
