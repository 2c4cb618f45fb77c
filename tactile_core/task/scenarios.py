"""Evaluation scenarios of the paper: which objects appear and how the arm lifts.

Register a new one with ``@register_scenario("name")`` on a function
``(rng, start_tcp, config) -> (object_name, path)``, or by adding a :class:`Scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..catalogue import OBJECTS, TRAIN_OBJECTS
from ..registry import Registry
from .paths import straight_lift, zigzag_lift


@dataclass(frozen=True)
class Scenario:
    """Objects drawn uniformly per episode, and the lift path kind."""

    name: str
    objects: tuple[str, ...]
    path: str
    """``"straight"`` (vertical lift) or ``"zigzag"`` (three random way points, random goal)."""

    def __post_init__(self) -> None:
        for obj in self.objects:
            OBJECTS.get(obj)  # raises ValueError listing the valid names
        if self.path not in ("straight", "zigzag"):
            raise ValueError(f"path must be 'straight' or 'zigzag', got {self.path!r}")

    def draw_object(self, rng: np.random.Generator) -> str:
        return self.objects[int(rng.integers(len(self.objects)))]

    def lift_path(
        self, start: NDArray[np.float64], height_m: float, steps: int, rng: np.random.Generator
    ) -> NDArray[np.float64]:
        if self.path == "zigzag":
            return zigzag_lift(start, height_m, steps, rng)
        return straight_lift(start, height_m, steps)


SCENARIOS: Registry[Scenario] = Registry("scenario", Scenario)
SCENARIOS.add("basic", Scenario("basic", TRAIN_OBJECTS, "straight"))
SCENARIOS.add("random_move", Scenario("random_move", TRAIN_OBJECTS, "zigzag"))
SCENARIOS.add("more_objects", Scenario("more_objects", tuple(OBJECTS.names()), "straight"))
