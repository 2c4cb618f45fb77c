"""A conformance kit for backends and sensors, shipped like gymnasium's ``check_env``.

``check_backend("myengine")`` runs every interface and physics check on a backend and raises
:class:`ConformanceError` (an ``AssertionError``) naming the first failed check and what was
measured against what was expected; ``check_sensor("mine", backend="sapien")`` does the same
for a sensor. ``backend_checks()`` and ``sensor_checks()`` list ``(name, fn)`` pairs for
parametrising, and ``backend_conformance_test`` / ``sensor_conformance_test`` build the pytest
test in one line. Importing this package imports no engine and no pytest.
"""

from tactile_core.testing.backends import (
    BACKEND_CHECKS,
    BackendCheck,
    backend_checks,
    backend_conformance_test,
    check_backend,
    run_backend_check,
)
from tactile_core.testing.common import CheckSetup, ConformanceError
from tactile_core.testing.sensors import (
    SensorEpisodes,
    check_sensor,
    record_sensor_episodes,
    run_sensor_check,
    sensor_checks,
    sensor_conformance_test,
)

__all__ = [
    "BACKEND_CHECKS",
    "BackendCheck",
    "CheckSetup",
    "ConformanceError",
    "SensorEpisodes",
    "backend_checks",
    "backend_conformance_test",
    "check_backend",
    "check_sensor",
    "record_sensor_episodes",
    "run_backend_check",
    "run_sensor_check",
    "sensor_checks",
    "sensor_conformance_test",
]
