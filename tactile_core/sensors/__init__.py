"""Sensors: each turns what every backend reports into one observation, with no engine call.

The interface (:mod:`tactile_core.sensors.base`): a frozen :class:`SensorSpec` per sensor, the
:class:`Sensor` protocol (``key``, ``observation_space``, ``bind``, ``reset``, ``observe``,
``close``), and the :data:`SENSORS` registry filled by ``@register_sensor``. The env is built
from a tuple of specs or registered names.

Built in, each in its own module:

- ``gel_depth`` (:mod:`.gel_depth`): the gel pads of key ``tactile``, indentation by default or
  the paper's proximity image;
- ``segmentation`` (:mod:`.cameras`): the paper's label camera;
- ``proprio`` (:mod:`.proprio`): TCP pose and jaw travel;
- ``pad_force`` (:mod:`.template`): the pad normal forces, and the file to copy for a new
  sensor.

Lower-level renderers: :class:`TactileSensor` (one pad's depth image from surfaces in the pad
frame) and :class:`SegmentationCamera` (a label image of world-frame layers). Both take
``renderer="auto" | "numpy" | "pyrender" | <registered name>``; see :mod:`tactile_core.render`.
"""

from .base import (
    SENSORS,
    SceneGeometry,
    Sensor,
    SensorBase,
    SensorContext,
    SensorEntry,
    SensorSpec,
    build_sensors,
    register_sensor,
    resolve_spec,
    sensor_class_for,
    sensor_names,
)
from .camera import BACKGROUND_LABEL, OBJECT_LABEL, ROBOT_LABEL, SegmentationCamera, look_at
from .tactile import TactileSensor

# Built-in sensors register themselves on import (after the names above exist).
from .gel_depth import GelDepthSensor, GelDepthSpec, GelPadSpec  # isort: skip
from .cameras import CameraSensorBase, CameraSensorSpec, SegmentationSensor, SegmentationSpec  # isort: skip
from .proprio import PROPRIO_FIELDS, ProprioSensor, ProprioSpec  # isort: skip
from .camera_rgbd import DepthCameraSensor, DepthCameraSpec, RGBCameraSensor, RGBCameraSpec  # isort: skip
from .template import PadForceSensor, PadForceSpec  # isort: skip
from .gel_markers import GelMarkersSensor, GelMarkersSpec  # isort: skip
from .pad_pressure import PadPressureSensor, PadPressureSpec  # isort: skip
from .gel_rgb import GelRGBSensor, GelRGBSpec  # isort: skip

__all__ = [
    "BACKGROUND_LABEL",
    "OBJECT_LABEL",
    "PROPRIO_FIELDS",
    "ROBOT_LABEL",
    "SENSORS",
    "CameraSensorBase",
    "CameraSensorSpec",
    "DepthCameraSensor",
    "DepthCameraSpec",
    "GelDepthSensor",
    "GelDepthSpec",
    "GelMarkersSensor",
    "GelMarkersSpec",
    "GelPadSpec",
    "GelRGBSensor",
    "GelRGBSpec",
    "PadForceSensor",
    "PadForceSpec",
    "PadPressureSensor",
    "PadPressureSpec",
    "ProprioSensor",
    "ProprioSpec",
    "RGBCameraSensor",
    "RGBCameraSpec",
    "SceneGeometry",
    "SegmentationCamera",
    "SegmentationSensor",
    "SegmentationSpec",
    "Sensor",
    "SensorBase",
    "SensorContext",
    "SensorEntry",
    "SensorSpec",
    "TactileSensor",
    "build_sensors",
    "look_at",
    "register_sensor",
    "resolve_spec",
    "sensor_class_for",
    "sensor_names",
]
