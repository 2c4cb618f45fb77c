"""DrQ-style convolutional backbone: 3x3 stride-2 conv, then 3x3 stride-1 convs, ReLU."""

from __future__ import annotations

from torch import Tensor, nn

__all__ = ["ConvBackbone", "conv_output_size"]


def conv_output_size(image_size: int, num_layers: int = 4) -> int:
    """Side length of the backbone output for a square ``image_size`` input (no padding)."""
    size = (image_size - 3) // 2 + 1
    return size - 2 * (num_layers - 1)


class ConvBackbone(nn.Module):
    """``num_layers`` unpadded 3x3 convs (first one stride 2), each followed by ReLU.

    The layers are exposed as ``self.convs`` so that fusion encoders can interleave their own
    modules between them (see :class:`encoders.fusion.CSCAEncoder`).
    """

    def __init__(self, in_channels: int, num_filters: int = 32, num_layers: int = 4) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.num_filters = num_filters
        self.num_layers = num_layers
        self.convs = nn.ModuleList(
            nn.Conv2d(
                in_channels if i == 0 else num_filters, num_filters, 3, stride=2 if i == 0 else 1
            )
            for i in range(num_layers)
        )

    def layer(self, index: int, x: Tensor) -> Tensor:
        """Apply conv layer ``index`` and its ReLU."""
        # In-place ReLU is safe: conv backward needs its input, not its output.
        return self.convs[index](x).relu_()

    def forward(self, x: Tensor) -> Tensor:
        for i in range(self.num_layers):
            x = self.layer(i, x)
        return x

    def output_shape(self, image_size: int) -> tuple[int, int, int]:
        """``(C, h, w)`` of the output feature map for a square input."""
        side = conv_output_size(image_size, self.num_layers)
        return (self.num_filters, side, side)
