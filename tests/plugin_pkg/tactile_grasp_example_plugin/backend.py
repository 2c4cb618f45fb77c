"""``pybullet_fine``: the PyBullet backend with more constraint-solver iterations per step.

The class is not decorated: the entry point names it, and the registry adds it on lookup.
"""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import pybullet as p

from backends.pybullet import PyBulletBackend
from tactile_core.specs import SceneSpec

SOLVER_ITERATIONS = 150
"""PyBullet's default is 50; three times as many make contacts stiffer, at some cost."""


class FinePyBulletBackend(PyBulletBackend):
    """PyBullet with :data:`SOLVER_ITERATIONS` solver iterations, otherwise unchanged."""

    name: ClassVar[str] = "pybullet_fine"

    def load(self, scene: SceneSpec) -> None:
        sim = scene.simulation
        steps = dict(sim.physics_dt_s)
        if self.name not in steps:
            # The physics step is per backend name: without one given for this engine, use
            # PyBullet's (its FEM's stability limit), so the scenes of both step alike.
            steps[self.name] = sim.physics_dt_for(PyBulletBackend.name)
            scene = replace(scene, simulation=replace(sim, physics_dt_s=steps))
        super().load(scene)
        # Set after the rebuild, before the first step: the world keeps it until next load.
        p.setPhysicsEngineParameter(
            numSolverIterations=SOLVER_ITERATIONS, physicsClientId=self._client
        )
