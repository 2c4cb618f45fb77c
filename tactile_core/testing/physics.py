"""Physics checks: gravity, deformation, the force clamp, the speed clamp, carrying, crushing,
reloading, determinism and the divergence contract. Every tolerance is derived from the specs
the scene is built from, and says why next to it; a stub with kinematic fingers, a rigid
object and constant forces fails them (``tests/test_conformance_kit.py``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from tactile_core.base.geometry import pose_from_rpy
from tactile_core.meshing import tetrahedralize
from tactile_core.physics.backend import (
    BackendState,
    GripperCommand,
    PhysicsBackend,
    SimulationError,
)
from tactile_core.scene.resolve import resolve_robot
from tactile_core.specs import SceneSpec, SimulationSpec
from tactile_core.task.state_check import state_fault
from tactile_core.testing.common import (
    CheckSetup,
    ConformanceError,
    drive,
    expect,
    grasp_scene,
    object_height_m,
    rigid_residual_m,
    squeeze,
    states_equal,
    tcp_of,
)
from tactile_core.testing.interface import BLOWUP_DISTANCE_M, FREE_FORCE_N

# -- free fall ----------------------------------------------------------------------------------

DROP_GRAVITY_MPS2 = 2.0
"""Gravity of the drop scene: a value no engine defaults to, so a backend that ignores
``SimulationSpec.gravity_mps2`` fails; and low enough that the object lands at under 1 m/s
(a 4 cm drop on Earth) even after a backend has let it fall for a while inside ``load``."""
DROP_HEIGHT_M = 0.2
"""Height of the object's bottom at release. A backend may settle the scene inside ``load``
(SAPIEN simulates 0.3 s there): at this height and gravity the object is still 0.1 m up after
0.3 s, so at least 0.14 s of flight is left to measure."""
DROP_DT_S = 0.01
"""Control period of the drop scene: ten states per 0.1 s of flight."""
GRAVITY_TOL = 0.10
"""Fitted acceleration within 10 % of g: room for air drag or a linear damping of up to
~0.2 1/s at the landing speed; an object that does not fall, or falls at Earth's g, is far off."""
REST_TIME_S = 0.35
"""Simulated after the expected landing before the rest is judged."""


def free_fall_and_rest(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """An object released above the floor falls as z0 + v0 t - g t^2 / 2 (g from the scene's
    ``SimulationSpec``), lands, and rests on the floor without sinking through it."""
    obj = setup.rest_object
    height = object_height_m(obj)
    sim = SimulationSpec(control_dt_s=DROP_DT_S, gravity_mps2=DROP_GRAVITY_MPS2)
    # The fingertips hang above the object's top: it falls away from them.
    scene = grasp_scene(
        setup.robot,
        obj,
        tcp_height_m=DROP_HEIGHT_M + height + 0.05,
        simulation=sim,
        lift_m=DROP_HEIGHT_M,
    )
    backend.load(scene)
    g = DROP_GRAVITY_MPS2
    steps = math.ceil((math.sqrt(2 * DROP_HEIGHT_M / g) + REST_TIME_S) / DROP_DT_S)
    states = [backend.state(), *drive(backend, tcp_of(scene), 0.0, steps)]
    lows = np.array([s.object_vertices[:, 2].min() for s in states])
    # A node a quarter of a mesh element above the floor is clear of any contact margin; one
    # a quarter element below it has gone through the floor, not into a contact layer.
    clear = 0.25 * obj.mesh_resolution_m
    airborne = 0
    while airborne < len(lows) and lows[airborne] > clear:
        airborne += 1
    expect(
        airborne >= 4,
        f"states with the object's lowest node more than {clear:.3g} m up after a release at "
        f"{DROP_HEIGHT_M} m",
        airborne,
        ">= 4 (it must still be falling after load)",
    )
    t = np.array([s.time_s for s in states[:airborne]])
    z = np.array([s.object_vertices[:, 2].mean() for s in states[:airborne]])
    accel = 2.0 * float(np.polyfit(t - t[0], z, 2)[0])
    expect(
        abs(accel + g) <= GRAVITY_TOL * g,
        "vertical acceleration of the nodes in flight (m/s^2)",
        accel,
        f"-{g} (SimulationSpec.gravity_mps2) +- {GRAVITY_TOL:.0%}",
    )
    landed = lows[airborne:]
    expect(len(landed) > 0, "states after landing", 0, "> 0 (the object lands)")
    expect(
        float(landed.min()) >= -clear,
        "lowest node height after landing (m)",
        float(landed.min()),
        f">= -{clear:.3g} (not through the floor)",
    )
    expect(
        float(landed[-1]) <= clear,
        "lowest node height at rest (m)",
        float(landed[-1]),
        f"<= {clear:.3g} (resting on the floor)",
    )
    # Not collapsed: no more squashed than the material's own compression limit allows.
    com = float(states[-1].object_com[2])
    floor = (1.0 - obj.material.compression_limit) * height / 2
    expect(com >= floor, "COM height at rest (m)", com, f">= {floor:.4g} (not collapsed)")
    window = max(2, round(0.1 / DROP_DT_S))
    tail = states[-window:]
    speed = abs(tail[-1].object_com[2] - tail[0].object_com[2]) / (tail[-1].time_s - tail[0].time_s)
    landing_speed = math.sqrt(2 * g * DROP_HEIGHT_M)
    expect(
        speed <= 0.1 * landing_speed,
        "mean vertical COM speed over the last 0.1 s (m/s)",
        speed,
        f"<= a tenth of the landing speed, {0.1 * landing_speed:.3g} (at rest)",
    )


# -- the squeeze ---------------------------------------------------------------------------------

SATURATION_TOL = 0.15
"""Pad force at saturation within 15 % of the clamp: the pad force is what the object pushes
back with, and a backend that measures contact impulses loses some of the drive force to the
finger's own damping (SAPIEN reads 90-93 % of it; a drive-force backend reads it exactly)."""
FORCE_LIMIT_TOL = 0.10
"""Largest pad force at most 10 % above the clamp: room for the jaw's momentum at first
contact and for a force averaged over a window; a drive that ignores the limit is far above."""
SPEED_TOL = 0.10
"""Jaw speed at most 10 % above the rated maximum: a servo tracking a ramp may overshoot it
briefly; a jaw that obeys a 2x command is 100 % above."""


def _clamp_n(setup: CheckSetup) -> float:
    # Half the object's burst force: the clamp saturates on an object that stays whole, and a
    # backend using its own force limit instead of GripperSpec.force_limit_n is caught.
    return min(setup.robot.gripper.force_limit_n, 0.5 * setup.squeeze_object.material.burst_force_n)


def _clamped_squeeze(
    backend: PhysicsBackend, setup: CheckSetup
) -> tuple[SceneSpec, BackendState, list[BackendState]]:
    """Close at full speed on the squeeze object with the jaw force limit at :func:`_clamp_n`;
    the scene, the state at load and the state after each step (0.5 s past the contact)."""
    obj = setup.squeeze_object
    scene = grasp_scene(setup.clamped_robot(_clamp_n(setup)), obj)
    backend.load(scene)
    rest = backend.state()
    dt = scene.simulation.control_dt_s
    to_contact = (setup.robot.gripper.stroke_m - obj.rest_width_m) / 2 / setup.max_speed_mps
    steps = math.ceil((to_contact + 0.5) / dt)
    return scene, rest, drive(backend, tcp_of(scene), setup.max_speed_mps, steps)


def squeeze_deforms(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """Squeezed at the clamp, the object deforms: the pad gap shrinks below its rest width and
    its nodes move relative to each other (a rigid object fails)."""
    obj = setup.squeeze_object
    _, rest, states = _clamped_squeeze(backend, setup)
    last = states[-1]
    expect(
        float(last.pad_forces_n.min()) > FREE_FORCE_N,
        "pad forces at the end of the squeeze (N)",
        last.pad_forces_n,
        f"> {FREE_FORCE_N} on both pads",
    )
    # A column of the pad's cross-section would shorten by F / (E A); contact spreads wider
    # and engines differ by up to 2x, so a quarter of that (never more than half the allowed
    # compression) is required.
    width, pad = obj.rest_width_m, resolve_robot(setup.robot).gripper.resolved_pad_size_m
    strain = _clamp_n(setup) / (obj.material.youngs_modulus_pa * pad[0] * pad[1])
    need = min(0.25 * strain, 0.5 * obj.material.compression_limit)
    expect(
        last.pad_gap_m <= width * (1.0 - need),
        "pad gap at the clamp (m)",
        last.pad_gap_m,
        f"<= rest width x (1 - {need:.3g}) = {width * (1.0 - need):.5g}",
    )
    # Each side moved in by (width - gap) / 2; a deformed body keeps at least half of that
    # after the best rigid motion is taken out.
    squeezed = (width - last.pad_gap_m) / 2
    residual = rigid_residual_m(rest.object_vertices, last.object_vertices)
    expect(
        residual >= 0.5 * squeezed,
        "largest node displacement beyond a rigid motion (m)",
        residual,
        f">= half the squeeze per side, {0.5 * squeezed:.3g} (the object deforms)",
    )


def pad_force_follows_clamp(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """The pad force is ~0 before contact, rises as the jaws close and saturates at the
    gripper's force limit (here lowered to half the burst force)."""
    obj = setup.squeeze_object
    clamp = _clamp_n(setup)
    _, _, states = _clamped_squeeze(backend, setup)
    forces = np.array([s.pad_forces_n for s in states])
    gaps = np.array([s.pad_gap_m for s in states])
    free = forces[gaps > obj.rest_width_m + 2e-3]
    expect(
        free.size == 0 or float(free.max()) < FREE_FORCE_N,
        "pad force before the pads reach the object (N)",
        float(free.max()) if free.size else 0.0,
        f"< {FREE_FORCE_N}",
    )
    mean = forces.mean(axis=1)
    top = (1.0 - SATURATION_TOL) * clamp
    saturated = np.flatnonzero(mean >= top)
    expect(saturated.size > 0, "peak mean pad force (N)", float(mean.max()), f">= {top:.4g}")
    # Rising: from the first touch to saturation the force does not fall back by more than
    # the saturation tolerance.
    touch = int(np.flatnonzero(mean > FREE_FORCE_N)[0])
    rise = mean[touch : saturated[0] + 1]
    drop = float(np.max(np.maximum.accumulate(rise) - rise)) if rise.size else 0.0
    expect(drop <= SATURATION_TOL * clamp, "force drop while closing (N)", drop, "a rising force")
    hold = forces[-3:]
    off = float(np.abs(hold - clamp).max())
    expect(
        off <= SATURATION_TOL * clamp,
        "pad forces over the last 3 steps vs the clamp (N)",
        hold,
        f"{clamp:.4g} (GripperSpec.force_limit_n) +- {SATURATION_TOL:.0%}",
    )


def force_limit_holds(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """No pad force exceeds the jaw force limit (here lowered to half the burst force) by
    more than 10 %, at any step of a full-speed squeeze."""
    clamp = _clamp_n(setup)
    _, _, states = _clamped_squeeze(backend, setup)
    peak = max(float(s.pad_forces_n.max()) for s in states)
    expect(
        peak <= (1.0 + FORCE_LIMIT_TOL) * clamp,
        "peak pad force (N)",
        peak,
        f"<= force_limit_n {clamp:.4g} + {FORCE_LIMIT_TOL:.0%}",
    )


def closing_speed_clamped(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """A closing (and opening) command at twice the rated speed moves the jaws no faster than
    ``GripperSpec.max_closing_speed_mps`` (+10 %)."""
    scene = grasp_scene(setup.robot, setup.squeeze_object, tcp_height_m=0.3)
    backend.load(scene)
    vmax, dt = setup.max_speed_mps, scene.simulation.control_dt_s
    # A quarter of the travel at the rated speed: the jaws never reach the stroke's end.
    steps = max(2, int(0.25 * setup.robot.gripper.max_finger_travel_m / (vmax * dt)))
    for sign in (1.0, -1.0):
        start = backend.state()
        states = drive(backend, tcp_of(scene), sign * 2.0 * vmax, steps)
        speed = max(float(np.abs(s.finger_velocities_mps).max()) for s in states)
        moved = float(np.abs(states[-1].finger_positions_m - start.finger_positions_m).max())
        rate = moved / (states[-1].time_s - start.time_s)
        direction = "closing" if sign > 0 else "opening"
        limit = (1.0 + SPEED_TOL) * vmax
        expect(
            speed <= limit, f"reported jaw speed {direction} at 2x (m/s)", speed, f"<= {limit:.4g}"
        )
        expect(rate <= limit, f"jaw travel rate {direction} at 2x (m/s)", rate, f"<= {limit:.4g}")
        expect(rate >= 0.5 * vmax, f"jaw travel rate {direction} (m/s)", rate, "it moves")


# -- carrying and crushing -----------------------------------------------------------------------


LIFT_M = 0.06
"""Lift height: 6 cm in 0.6 s (the task's own lift speed is 30 cm in 2 s)."""


def lift_carries_object(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """Both objects, squeezed at full speed to 8 N and lifted 6 cm in 0.6 s, rise with the
    gripper (within 20 % of the lift: a slipping or dropped object falls behind by more)."""
    for obj in (setup.squeeze_object, setup.rest_object):
        scene = grasp_scene(setup.robot, obj)
        backend.load(scene)
        x, y, z = tcp_of(scene)
        squeeze(backend, (x, y, z), setup.max_speed_mps, 8.0)
        before = drive(backend, (x, y, z), 0.0, 2)[-1]
        steps = max(1, round(0.6 / scene.simulation.control_dt_s))
        for k in range(1, steps + 1):
            drive(backend, (x, y, z + LIFT_M * k / steps), 0.0, 1)
        after = drive(backend, (x, y, z + LIFT_M), 0.0, 3)[-1]
        rise = float(after.object_com[2] - before.object_com[2])
        expect(
            abs(rise - LIFT_M) <= 0.2 * LIFT_M,
            f"{obj.name} rise with a {LIFT_M} m lift (m)",
            rise,
            f"{LIFT_M} +- 20 %",
        )
        tcp_z = float(after.tcp_pose[2, 3])
        expect(
            abs(tcp_z - z - LIFT_M) <= 5e-3,
            "TCP height after the lift (m)",
            tcp_z,
            f"{z + LIFT_M:.4g} +- 5e-3",
        )


def full_force_breaks_object(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """Closing at full speed with the robot's own force limit crushes the squeeze object past
    its burst force or compression limit: the whole force limit reaches the object (an
    engine that caps the jaw drive below the spec's limit fails). The limit itself is
    :func:`force_limit_holds`'s."""
    obj = setup.squeeze_object
    scene = grasp_scene(setup.robot, obj)
    backend.load(scene)
    material, limit = obj.material, setup.robot.gripper.force_limit_n
    if limit <= material.burst_force_n:
        raise ConformanceError(
            f"the robot's force_limit_n ({limit} N) cannot reach the burst force "
            f"({material.burst_force_n} N) of {obj.name!r}: pick a weaker squeeze_object"
        )
    peak_force, peak_compression = 0.0, 0.0
    for _ in range(math.ceil(1.5 / scene.simulation.control_dt_s)):
        state = drive(backend, tcp_of(scene), setup.max_speed_mps, 1)[-1]
        peak_force = max(peak_force, float(state.pad_forces_n.max()))
        if state.pad_forces_n.min() > FREE_FORCE_N:
            peak_compression = max(peak_compression, 1 - state.pad_gap_m / obj.rest_width_m)
        if peak_force > material.burst_force_n or peak_compression > material.compression_limit:
            break
    expect(
        peak_force > material.burst_force_n or peak_compression > material.compression_limit,
        "peak pad force (N) / compression",
        f"{peak_force:.4g} / {peak_compression:.3g}",
        f"> burst force {material.burst_force_n} or > compression limit "
        f"{material.compression_limit}",
    )


# -- reloading, determinism, divergence ----------------------------------------------------------


def load_resets(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """``load`` again after steps, and ``close()`` then ``load``, give the initial state of
    the first load (bit for bit), and the reloaded world steps (the same states after the
    same commands is :func:`deterministic`'s)."""
    scene = grasp_scene(setup.robot, setup.squeeze_object)
    tcp, speed = tcp_of(scene), setup.max_speed_mps
    backend.load(scene)
    first = backend.state()
    n_nodes = len(tetrahedralize(scene.object).vertices)
    drive(backend, tcp, speed, 6)
    for how in ("load() again", "close() then load()"):
        if how.startswith("close"):
            backend.close()
        backend.load(scene)
        field = states_equal(first, backend.state())
        expect(field is None, f"initial state after {how}: field", field, "no difference")
        state = drive(backend, tcp, speed, 6)[-1]
        fault = state_fault(state, n_nodes, len(backend.link_names()), BLOWUP_DISTANCE_M)
        expect(fault is None, f"state 6 steps after {how}", fault, "a valid state")


def deterministic(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """The same scene and commands give bit-identical states at every step (squeeze, then
    lift): learning curves and bug reports replay exactly."""
    scene = grasp_scene(setup.robot, setup.rest_object)
    x, y, z = tcp_of(scene)

    def run() -> list[BackendState]:
        backend.load(scene)
        out = drive(backend, (x, y, z), 0.6 * setup.max_speed_mps, 8)
        return out + drive(backend, (x, y, z + 0.02), 0.0, 4)

    for k, (a, b) in enumerate(zip(run(), run(), strict=True)):
        field = states_equal(a, b)
        expect(field is None, f"two runs differ at step {k + 1} in field", field, "no difference")


STRESS_YOUNGS_MODULUS_PA = 1e9
STRESS_MASS_KG = 1e-3
"""The divergence scene: the squeeze object made 10^4 times stiffer and 1 g light (a node
oscillation period far below the physics step), crushed at full speed while the TCP jerks
5 cm and 0.5 rad every step. An engine may hold it, report a blow-up in the state, or raise
``SimulationError``; nothing else."""


def divergence_contract(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """Under a scene built to diverge, ``step`` raises nothing but ``SimulationError`` and
    ``state`` nothing at all (a blow-up shows as NaN, inf or far-flung values); ``load``
    afterwards gives a valid state equal to a fresh load's."""
    normal = grasp_scene(setup.robot, setup.squeeze_object)
    backend.load(normal)
    reference = backend.state()
    base = setup.squeeze_object
    stiff = replace(
        base,
        mass_kg=STRESS_MASS_KG,
        material=replace(base.material, youngs_modulus_pa=STRESS_YOUNGS_MODULUS_PA, damping=0.0),
    )
    stress = grasp_scene(setup.robot, stiff)
    backend.load(stress)
    x, y, z = tcp_of(stress)
    for k in range(8):
        jerk = k % 2
        target = pose_from_rpy((x, y, z + 0.05 * jerk), (0.0, 0.0, 0.5 * jerk))
        try:
            backend.step(GripperCommand(target, setup.max_speed_mps))
        except SimulationError:
            break  # the documented way to report an engine failure
        except Exception as err:
            raise ConformanceError(
                f"step {k + 1} of the stress scene raised {type(err).__name__}: {err}; "
                "expected only SimulationError (a numerical blow-up belongs in the state)"
            ) from err
        try:
            backend.state()
        except Exception as err:
            raise ConformanceError(
                f"state() after step {k + 1} of the stress scene raised "
                f"{type(err).__name__}: {err}; expected a state (NaN or far-flung values "
                "report a blow-up)"
            ) from err
    backend.load(normal)
    state = backend.state()
    n_nodes = len(tetrahedralize(normal.object).vertices)
    fault = state_fault(state, n_nodes, len(backend.link_names()), BLOWUP_DISTANCE_M)
    expect(fault is None, "state after reloading a normal scene", fault, "a valid state")
    field = states_equal(reference, state)
    expect(field is None, "reloaded state vs a fresh load: field", field, "no difference")
