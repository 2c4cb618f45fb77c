"""A backend to copy: every :class:`tactile_core.PhysicsBackend` method, what it must do and
which conformance check verifies it.

Copy this file into your own package, rename the class, fill in the engine calls, then
register it one of two ways (importing this module registers nothing):

* by decorator, in your package's module::

      from tactile_core import register_backend

      @register_backend("myengine")
      class MyEngineBackend: ...

* by entry point, so ``backend="myengine"`` works without importing your package first (in
  your ``pyproject.toml``)::

      [project.entry-points."tactile_grasp.backends"]
      myengine = "my_package.backend:MyEngineBackend"

Then prove it with the conformance kit, either at once::

    from tactile_core.testing import check_backend
    check_backend("myengine")  # raises ConformanceError naming the first failed check

or as one pytest test per check, in your own test file::

    from tactile_core.testing import backend_conformance_test
    test_myengine = backend_conformance_test("myengine")

The check names in the docstrings below are those of ``tactile_core.testing.backend_checks()``.
Conventions (:mod:`tactile_core.physics.backend`): world z up, floor at z = 0, metres, newtons,
seconds, 4x4 poses; the TCP midway between the pad surfaces, fingers along -z, closing along
x, the left finger on -x.
"""

from __future__ import annotations

from typing import ClassVar

from tactile_core import BackendState, GripperCommand, SceneSpec, SimulationError, require_command

BACKEND_NAME = "template"
"""The name it is registered under: the one line a copy must change."""


class TemplateBackend:
    """Skeleton of an engine backend; every method raises until it is filled in.

    Check ``protocol_methods``: a ``name`` and every method of ``PROTOCOL_METHODS``."""

    name: ClassVar[str] = BACKEND_NAME
    """The name it is registered under (``backend="template"``)."""
    capabilities: ClassVar[frozenset[str]] = frozenset({"floating_base"})
    """What it can run (names from ``tactile_core.physics.backend.CAPABILITIES``): the env refuses a
    robot or object needing anything else before any world is built. Add ``"arm"`` and
    ``"mesh_objects"`` once ``load`` builds them."""

    def __init__(self) -> None:
        """Construct with no arguments and start no engine yet: ``load`` does."""
        self._scene: SceneSpec | None = None

    def load(self, scene: SceneSpec) -> None:
        """(Re)build the world from ``scene`` alone: the floor (z = 0), the robot at
        ``scene.gripper_start_pose`` with the jaws open, the object (the nodes of
        ``tactile_core.meshing.object_mesh(scene.object)``, keeping their order) with its
        bottom-centre at ``scene.object_position_m``, gravity ``scene.simulation.gravity_mps2``
        down. Step physics at ``scene.simulation.physics_dt_for(self.name, default=...)``.
        Calling it again resets everything; nothing of an earlier world survives.

        Checks: ``initial_state`` (pose, open jaws, node order and placement, pad frames),
        ``object_rests_stably`` (an object on the floor stays put), ``free_fall_and_rest`` (an
        object placed above the floor falls at the scene's g, lands and rests),
        ``load_resets`` (a second load, or close() then load(), gives the first load's state
        bit for bit)."""
        self._scene = scene
        raise NotImplementedError("build the engine's world here")

    def step(self, command: GripperCommand) -> None:
        """Advance exactly ``scene.simulation.control_dt_s``: move the TCP towards
        ``command.tcp_target`` and each jaw at ``command.finger_speed_mps`` clamped to
        +-``GripperSpec.max_closing_speed_mps``, each jaw's drive force clamped to
        ``GripperSpec.force_limit_n``. Never raise for a numerical blow-up (let it show in
        :meth:`state`); raise :class:`SimulationError` when the engine itself fails.

        Checks: ``time_and_copies``, ``jaws_follow_speed_in_free_air``,
        ``closing_speed_clamped`` (2x the rated speed moves no faster than it),
        ``squeeze_and_hold``, ``squeeze_deforms`` (the object is soft: its nodes move
        relative to each other), ``pad_force_follows_clamp``, ``force_limit_holds``,
        ``full_force_breaks_object``, ``lift_carries_object`` (friction carries it),
        ``deterministic`` (same scene and commands, bit-identical states) and
        ``divergence_contract`` (only SimulationError, never another exception)."""
        command = require_command(command)
        try:
            raise NotImplementedError("advance the engine here")
        except RuntimeError as err:  # replace with the engine's own error type
            raise SimulationError(f"{self.name}: the engine failed: {err}") from err

    def state(self) -> BackendState:
        """The snapshot after the last step, every array a fresh copy the caller may change:
        the measured TCP pose, jaw travel from open and closing speed, the pad gap, the
        normal force the object exerts on each pad (>= 0), the pad and link poses (one row
        per :meth:`link_names` entry), the object's deformed nodes in mesh order and its
        centre of mass. After a blow-up return NaN or far-flung values; never raise.

        Checks: ``initial_state`` (every field's shape, finite values), ``time_and_copies``
        (arrays are copies) and every physics check, which reads nothing else."""
        raise NotImplementedError("read the engine's state here")

    def link_names(self) -> list[str]:
        """The URDF name of every row of ``BackendState.link_poses``, constant after
        :meth:`load`; it must include ``GripperSpec.base_link`` and both ``pad_links`` (whose
        rows equal ``pad_poses``) and every link with a ``<visual>``.

        Checks: ``initial_state``, ``time_and_copies``."""
        raise NotImplementedError("list the engine's link names here")

    def close(self) -> None:
        """Release the engine; :meth:`load` must work again afterwards.

        Checks: ``load_resets``; every check's runner calls it at the end."""
        self._scene = None
