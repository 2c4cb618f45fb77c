"""Observation sensors rendered by the core from backend geometry (no physics engine needed).

- :class:`TactileSensor`: a gel pad's penetration-depth image, from surfaces in the pad frame.
- :class:`SegmentationCamera`: a fixed scene camera's label image (background / robot / object).

Both take ``renderer="auto" | "numpy" | "pyrender" | <registered name>``; see
:mod:`tactile_core.render`.
"""

from .camera import BACKGROUND_LABEL, OBJECT_LABEL, ROBOT_LABEL, SegmentationCamera, look_at
from .tactile import TactileSensor

__all__ = [
    "BACKGROUND_LABEL",
    "OBJECT_LABEL",
    "ROBOT_LABEL",
    "SegmentationCamera",
    "TactileSensor",
    "look_at",
]
