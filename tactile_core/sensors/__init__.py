"""Sensors: each turns what every backend reports into one observation, with no engine call.

The interface (:mod:`tactile_core.sensors.base`): a frozen :class:`SensorSpec` per sensor, the
:class:`Sensor` protocol (``key``, ``observation_space``, ``bind``, ``reset``, ``observe``,
``close``), and the :data:`SENSORS` registry filled by ``@register_sensor``. The env is built
from a tuple of specs or registered names: :func:`default_sensors` gives the paper's three
with the usual changes (the gel model, the tactile dtype, the camera), :func:`sensor_specs`
turns names and JSON mappings into specs.

Built in, each in its own module:

- ``gel_depth`` (:mod:`.gel_depth`): the gel pads of key ``tactile``, indentation by default or
  the paper's proximity image;
- ``segmentation`` (:mod:`.cameras`): the paper's label camera;
- ``proprio`` (:mod:`.proprio`): TCP pose and jaw travel;
- ``pad_force`` (:mod:`.template`): the pad normal forces, and the file to copy for a new
  sensor.

Helpers for a sensor of your own, exported here: the attachments (:data:`PAD_ATTACHMENTS`,
:data:`WORLD`, :data:`LINK_PREFIX`), the gel-pad spec and render helpers (:class:`GelPadSpec`,
:func:`pad_depths_m`, :func:`pad_penetration`, :func:`image_side_px`), the grid and contact
tracking helpers (:class:`TaxelGridSensor`, :class:`TrackedPadSpec`, :class:`CellPenetration`,
:func:`grid_axes_m`, :func:`cell_centres_m`, :func:`kernel_average`, :func:`shared_tracker`,
:func:`require_grid`) and the ``gel_rgb`` calibration (:class:`GelCalibration`,
:func:`fit_calibration`, :func:`load_calibration`, :data:`EXAMPLE_CALIBRATION_FILE`, the
:func:`digit_like` and :func:`gelsight_mini_like` presets). Field validation helpers are in
:mod:`tactile_core.base.validation`.

Lower-level renderers: :class:`TactileSensor` (one pad's depth image from surfaces in the pad
frame) and :class:`SegmentationCamera` (a label image of world-frame layers). Both take
``renderer="auto" | "numpy" | "pyrender" | <registered name>``; see
:mod:`tactile_core.sensing.render`.
"""

from tactile_core.sensors.base import (
    LINK_PREFIX,
    PAD_ATTACHMENTS,
    SENSORS,
    WORLD,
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
from tactile_core.sensors.camera import (
    BACKGROUND_LABEL,
    OBJECT_LABEL,
    ROBOT_LABEL,
    SegmentationCamera,
    look_at,
)
from tactile_core.sensors.tactile import TactileSensor

# Built-in sensors register themselves on import (after the names above exist).
from tactile_core.sensors.gel_depth import (  # isort: skip
    PAD_SIZE_M,
    GelDepthSensor,
    GelDepthSpec,
    GelPadSpec,
    image_side_px,
    pad_depths_m,
    pad_penetration,
)
from tactile_core.sensors.tracking import (  # isort: skip
    CellPenetration,
    ContactFrame,
    ContactTracker,
    PadContact,
    TrackedPadSpec,
    cell_centres_m,
    grid_axes_m,
    kernel_average,
    require_grid,
    shared_tracker,
)
from tactile_core.sensors.taxel_grid import TaxelGridSensor  # isort: skip
from tactile_core.sensors.cameras import (
    CameraSensorBase,
    CameraSensorSpec,
    SegmentationSensor,
    SegmentationSpec,
)  # isort: skip

from tactile_core.sensors.proprio import PROPRIO_FIELDS, ProprioSensor, ProprioSpec  # isort: skip
from tactile_core.sensors.camera_rgbd import (
    DepthCameraSensor,
    DepthCameraSpec,
    RGBCameraSensor,
    RGBCameraSpec,
)  # isort: skip

from tactile_core.sensors.template import PadForceSensor, PadForceSpec  # isort: skip
from tactile_core.sensors.gel_markers import GelMarkersSensor, GelMarkersSpec  # isort: skip
from tactile_core.sensors.pad_pressure import PadPressureSensor, PadPressureSpec  # isort: skip
from tactile_core.sensors.gel_rgb import (  # isort: skip
    DEFAULT_LIGHTS,
    DIGIT_PAD_SIZE_M,
    EXAMPLE_CALIBRATION_FILE,
    GELSIGHT_MINI_PAD_SIZE_M,
    GelCalibration,
    GelLight,
    GelRGBSensor,
    GelRGBSpec,
    digit_like,
    example_calibration,
    fit_calibration,
    gelsight_mini_like,
    load_calibration,
)
from tactile_core.sensors.defaults import (  # isort: skip
    SensorItem,
    default_sensors,
    gel_model_entries,
    sensor_spec,
    sensor_specs,
)

__all__ = [
    "BACKGROUND_LABEL",
    "DEFAULT_LIGHTS",
    "DIGIT_PAD_SIZE_M",
    "EXAMPLE_CALIBRATION_FILE",
    "GELSIGHT_MINI_PAD_SIZE_M",
    "LINK_PREFIX",
    "OBJECT_LABEL",
    "PAD_ATTACHMENTS",
    "PAD_SIZE_M",
    "PROPRIO_FIELDS",
    "ROBOT_LABEL",
    "SENSORS",
    "WORLD",
    "CameraSensorBase",
    "CameraSensorSpec",
    "CellPenetration",
    "ContactFrame",
    "ContactTracker",
    "DepthCameraSensor",
    "DepthCameraSpec",
    "GelCalibration",
    "GelDepthSensor",
    "GelDepthSpec",
    "GelLight",
    "GelMarkersSensor",
    "GelMarkersSpec",
    "GelPadSpec",
    "GelRGBSensor",
    "GelRGBSpec",
    "PadContact",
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
    "SensorItem",
    "SensorSpec",
    "TactileSensor",
    "TaxelGridSensor",
    "TrackedPadSpec",
    "build_sensors",
    "cell_centres_m",
    "default_sensors",
    "digit_like",
    "example_calibration",
    "fit_calibration",
    "gel_model_entries",
    "gelsight_mini_like",
    "grid_axes_m",
    "image_side_px",
    "kernel_average",
    "load_calibration",
    "look_at",
    "pad_depths_m",
    "pad_penetration",
    "register_sensor",
    "require_grid",
    "resolve_spec",
    "sensor_class_for",
    "sensor_names",
    "sensor_spec",
    "sensor_specs",
    "shared_tracker",
]
