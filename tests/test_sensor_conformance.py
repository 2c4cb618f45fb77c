"""Every registered sensor x every backend through the conformance kit (tactile_core.testing).

Every registered sensor with a distinct key is switched on together in one env per backend;
the kit records whole episodes (scripted, always-close, always-open, scripted again) once per
backend, and every check reads every observation of every sensor: shape, dtype, inside its
space, finite, the same under one seed, changing over a grasp. A new sensor registered before
collection is checked without any change here.
"""

from __future__ import annotations

import pytest

from tactile_core.sensors.base import sensor_names_with_distinct_keys
from tactile_core.testing import SensorEpisodes, record_sensor_episodes, run_sensor_check
from tactile_core.testing.sensors import SENSOR_CHECKS

SENSORS = sensor_names_with_distinct_keys()


# The shipped engines: an installed plugin backend is certified by test_backend_conformance.py
# (every check of the kit); running every sensor on it too would double the PyBullet time.
@pytest.fixture(scope="module", params=["pybullet", "sapien"])
def episodes(request: pytest.FixtureRequest) -> SensorEpisodes:
    return record_sensor_episodes(SENSORS, request.param)


@pytest.mark.parametrize("check", [name for name, _ in SENSOR_CHECKS])
@pytest.mark.parametrize("sensor", SENSORS)
def test_sensor_conformance(sensor: str, check: str, episodes: SensorEpisodes) -> None:
    run_sensor_check(episodes, sensor, check)
