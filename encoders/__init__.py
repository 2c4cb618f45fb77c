"""Visuo-tactile fusion encoders (no simulator needed).

Encoders map a segmentation image and a tactile image to a ``(B, embed_dim)`` embedding
(``forward``) or to their flattened conv features (``features``). Built-ins, by registry name:

* ``"csca"`` :class:`CSCAEncoder`: one CNN per image with cross-modal attention blocks.
* ``"ef"`` :class:`EarlyFusionEncoder`: images stacked on the channel axis, one CNN.
* ``"lf"`` :class:`LateFusionEncoder`: one CNN per image, features concatenated.
* ``"so"`` :class:`SegmentationOnlyEncoder`: segmentation only.

Inputs are ``(B, C, H, W)`` with any channel count (RGB, frame stacks), or
``(B, k, C, H, W)`` frame stacks folded into ``k * C`` channels, uint8 or float, and are
normalised inside the encoder:

* segmentation holds integer labels (0 background, 1 robot, 2 object) and is divided by
  ``seg_max_label`` (default 2) so that it lies in [0, 1], for uint8 and float alike; any other
  camera image goes through the same branch (``seg_max_label=255`` for uint8 RGB);
* tactile uint8 (any integer dtype) is divided by ``tactile_max_value`` (default 255); float
  tactile is assumed in [0, 1].

Example:
    >>> import torch
    >>> import encoders
    >>> encoder = encoders.make_encoder("csca", image_size=128)
    >>> seg = torch.randint(0, 3, (2, 1, 128, 128), dtype=torch.uint8)
    >>> tactile = torch.randint(0, 256, (2, 1, 128, 128), dtype=torch.uint8)
    >>> embedding = encoder(seg, tactile)
    >>> embedding.shape, encoder.out_dim, encoder.repr_dim
    (torch.Size([2, 50]), 50, 103968)
    >>> weights = encoder.modality_weights[-1]  # last CSCA block: [W_seg, W_tactile]
    >>> weights.shape
    torch.Size([2, 2, 57, 57])
    >>> bool(((weights >= 0) & (weights <= 1)).all())
    True

Add your own with ``@register_encoder("mine")`` on a subclass, or from another distribution
with a ``tactile_grasp.encoders`` entry point naming the class; :data:`ENCODERS` is the
registry (the library's one :class:`tactile_registry.Registry` type).

The Stable-Baselines3 adapter lives in :mod:`encoders.sb3` (needs the ``sb3`` extra).
"""

from encoders.base import IMAGE_SIZE_RANGE, VisuoTactileEncoder
from encoders.cnn import ConvBackbone, conv_output_size
from encoders.csca import CrossFusionAggregation, CSCABlock, CSCAOutput, SpatialCrossAttention
from encoders.fusion import (
    CSCAEncoder,
    EarlyFusionEncoder,
    LateFusionEncoder,
    SegmentationOnlyEncoder,
)
from encoders.registry import (
    ENCODERS,
    available_encoders,
    encoder_class,
    make_encoder,
    register_encoder,
)

__all__ = [
    "ENCODERS",
    "IMAGE_SIZE_RANGE",
    "CSCABlock",
    "CSCAEncoder",
    "CSCAOutput",
    "ConvBackbone",
    "CrossFusionAggregation",
    "EarlyFusionEncoder",
    "LateFusionEncoder",
    "SegmentationOnlyEncoder",
    "SpatialCrossAttention",
    "VisuoTactileEncoder",
    "available_encoders",
    "conv_output_size",
    "encoder_class",
    "make_encoder",
    "register_encoder",
]
