"""Interface checks: what the :class:`tactile_core.PhysicsBackend` Protocol promises about
shapes, frames, names, time and the jaws in free air. A backend with no physics at all can pass
these; :mod:`.physics` is what tells an engine from a stub.
"""

from __future__ import annotations

import numpy as np

from tactile_core.meshing import tetrahedralize
from tactile_core.physics.backend import PROTOCOL_METHODS, PhysicsBackend
from tactile_core.task.state_check import state_fault
from tactile_core.testing.common import (
    CheckSetup,
    drive,
    expect,
    grasp_scene,
    object_height_m,
    squeeze,
    tcp_of,
)

POSE_TOL_M = 2e-3
"""Start pose, jaw travel and pad frame positions: 2 mm, a tenth of the 2F-85's pad width and
well above any engine's contact or joint slack."""
NODE_TOL_M = 5e-3
"""Object nodes at load and at rest: 5 mm, a quarter of the catalogue's 20 mm mesh spacing
(room for a backend that settles the object under gravity inside ``load``)."""
FREE_FORCE_N = 0.2
"""Largest pad force with nothing between the pads (solver noise on a free jaw)."""
BLOWUP_DISTANCE_M = 1.0
"""The env's own limit on how far an object node may lie from the TCP."""


def protocol_methods(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """The instance is a ``PhysicsBackend``: a ``name`` and every Protocol method."""
    expect(
        isinstance(backend, PhysicsBackend), "isinstance(backend, PhysicsBackend)", False, "True"
    )
    name = getattr(type(backend), "name", None)
    expect(isinstance(name, str) and bool(name), "class attribute name", repr(name), "a str")
    # runtime_checkable only checks that the names exist: check that they are methods.
    missing = [m for m in PROTOCOL_METHODS if not callable(getattr(type(backend), m, None))]
    expect(not missing, "Protocol methods missing", missing, "none")


def initial_state(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """After ``load``: a well-formed state, the TCP at its start pose, jaws open, the object's
    nodes in its mesh's order where the scene puts them, no force, consistent pad frames and
    one link name per row of ``link_poses``."""
    robot, obj = setup.robot, setup.squeeze_object
    scene = grasp_scene(robot, obj)
    backend.load(scene)
    state = backend.state()
    mesh = tetrahedralize(obj)
    names = backend.link_names()
    fault = state_fault(state, len(mesh.vertices), len(names), BLOWUP_DISTANCE_M)
    expect(fault is None, "state after load", fault, "a valid state (state_check.state_fault)")
    start = np.array(tcp_of(scene))
    err = float(np.abs(state.tcp_pose[:3, 3] - start).max())
    expect(err <= POSE_TOL_M, "TCP position error (m)", err, f"<= {POSE_TOL_M}")
    rot_err = float(np.abs(state.tcp_pose[:3, :3] - np.eye(3)).max())
    expect(rot_err <= 1e-2, "TCP rotation error", rot_err, "<= 0.01 (fingers down)")
    travel = state.finger_positions_m
    expect(bool(np.abs(travel).max() <= POSE_TOL_M), "jaw travel at load (m)", travel, "0 (open)")
    gap, stroke = state.pad_gap_m, robot.gripper.stroke_m
    expect(abs(gap - stroke) <= 3e-3, "pad gap at load (m)", gap, f"the stroke {stroke} +- 3e-3")
    node_err = float(np.abs(state.object_vertices - mesh.vertices).max())
    expect(node_err <= NODE_TOL_M, "object node error (m)", node_err, f"<= {NODE_TOL_M}")
    com_z, half = float(state.object_com[2]), object_height_m(obj) / 2
    expect(abs(com_z - half) <= NODE_TOL_M, "object COM height (m)", com_z, f"{half} +- 5e-3")
    expect(
        float(state.pad_forces_n.max()) < FREE_FORCE_N,
        "pad forces at load (N)",
        state.pad_forces_n,
        f"< {FREE_FORCE_N}",
    )
    # Pad frames: +z faces the other jaw, the left pad on -x, both at the TCP height.
    x_axis = state.tcp_pose[:3, 0]
    facing = (
        float(state.pad_poses[0, :3, 2] @ x_axis),
        float(state.pad_poses[1, :3, 2] @ x_axis),
    )
    expect(facing[0] > 0.99 and facing[1] < -0.99, "pad +z . TCP x", facing, "(> 0.99, < -0.99)")
    left, right = state.pad_poses[0, :3, 3], state.pad_poses[1, :3, 3]
    span = float((right - left) @ x_axis)
    expect(abs(span - gap) <= 1e-3, "pad frame distance (m)", span, f"pad_gap_m {gap:.6g}")
    mid = float(np.abs((left + right) / 2 - state.tcp_pose[:3, 3]).max())
    expect(mid <= POSE_TOL_M, "pad midpoint to TCP (m)", mid, f"<= {POSE_TOL_M}")
    expect(len(set(names)) == len(names), "link names", names, "distinct names")
    for i, pad in enumerate(robot.gripper.pad_links):
        expect(pad in names, "link_names()", names, f"to include pad link {pad!r}")
        off = float(np.abs(state.link_poses[names.index(pad)] - state.pad_poses[i]).max())
        expect(off <= 1e-6, f"link_poses[{pad!r}] vs pad_poses[{i}]", off, "equal poses")
    base = robot.gripper.base_link
    expect(base in names, "link_names()", names, f"to include base link {base!r}")


def time_and_copies(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """Each ``step`` advances ``time_s`` by ``control_dt_s``; ``state()`` hands out copies that
    the caller may change; ``link_names()`` stays the same."""
    scene = grasp_scene(setup.robot, setup.rest_object, tcp_height_m=0.3)
    backend.load(scene)
    t0, names = backend.state().time_s, backend.link_names()
    dt = scene.simulation.control_dt_s
    states = drive(backend, tcp_of(scene), 0.0, 3)
    for k, state in enumerate(states, start=1):
        expect(
            abs(state.time_s - t0 - k * dt) <= 1e-9 * max(1.0, abs(t0)),
            f"time_s after {k} steps (s)",
            state.time_s - t0,
            f"{k} x control_dt_s = {k * dt:.6g}",
        )
    before = backend.state()
    reference = before.object_vertices.copy(), before.pad_poses.copy()
    before.object_vertices[:] = np.nan
    before.pad_poses[:] = np.nan
    after = backend.state()
    expect(
        np.array_equal(after.object_vertices, reference[0])
        and np.array_equal(after.pad_poses, reference[1]),
        "state() after the caller overwrote the previous state's arrays",
        "changed values",
        "copies owned by the caller (unchanged)",
    )
    expect(backend.link_names() == names, "link_names() after steps", backend.link_names(), names)


def jaws_follow_speed_in_free_air(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """Half speed for 0.5 s closes each jaw by speed x time (+-25 %); full speed back opens."""
    scene = grasp_scene(setup.robot, setup.squeeze_object, tcp_height_m=0.3)
    backend.load(scene)
    vmax, dt = setup.max_speed_mps, scene.simulation.control_dt_s
    # 0.5 s, or fewer steps where that would run a fast jaw past half its travel.
    half_travel = 0.5 * setup.robot.gripper.max_finger_travel_m
    steps = max(1, min(round(0.5 / dt), int(half_travel / (0.5 * vmax * dt))))
    state = drive(backend, tcp_of(scene), 0.5 * vmax, steps)[-1]
    expected = 0.5 * vmax * steps * dt
    # 25 %: a servo lags the ramp while it accelerates from rest.
    travel = state.finger_positions_m
    expect(
        np.abs(travel - expected).max() <= 0.25 * expected,
        "jaw travel at half speed (m)",
        travel,
        f"{expected:.6g} +- 25 %",
    )
    gap_expected = setup.robot.gripper.stroke_m - 2 * expected
    expect(
        abs(state.pad_gap_m - gap_expected) <= 6e-3,
        "pad gap (m)",
        state.pad_gap_m,
        f"stroke - 2 x travel = {gap_expected:.6g} +- 6e-3",
    )
    state = drive(backend, tcp_of(scene), -vmax, steps)[-1]
    expect(
        np.abs(state.finger_positions_m).max() <= POSE_TOL_M,
        "jaw travel after opening (m)",
        state.finger_positions_m,
        "0 (open)",
    )
    expect(
        float(state.pad_forces_n.max()) < FREE_FORCE_N,
        "pad forces in free air (N)",
        state.pad_forces_n,
        f"< {FREE_FORCE_N}",
    )


def object_rests_stably(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """An object on the floor, gripper far above: 1 s later no node moved by 5 mm."""
    scene = grasp_scene(setup.robot, setup.rest_object, tcp_height_m=0.3)
    backend.load(scene)
    rest = backend.state().object_vertices
    steps = max(1, round(1.0 / scene.simulation.control_dt_s))
    state = drive(backend, tcp_of(scene), 0.0, steps)[-1]
    moved = float(np.abs(state.object_vertices - rest).max())
    expect(moved < NODE_TOL_M, "largest node motion at rest over 1 s (m)", moved, "< 5e-3")
    expect(
        float(state.pad_forces_n.max()) < FREE_FORCE_N,
        "pad forces (N)",
        state.pad_forces_n,
        f"< {FREE_FORCE_N}",
    )


def squeeze_and_hold(backend: PhysicsBackend, setup: CheckSetup) -> None:
    """Closing at 40 % speed to 6 N: both pads push (within 2x of each other) with the gap
    between 60 % and 100 % of the rest width; holding for 0.5 s keeps force and gap."""
    obj = setup.squeeze_object
    scene = grasp_scene(setup.robot, obj)
    backend.load(scene)
    tcp = tcp_of(scene)
    state = squeeze(backend, tcp, 0.4 * setup.max_speed_mps, 6.0)
    left, right = (float(f) for f in state.pad_forces_n)
    expect(left > 1.0 and right > 1.0, "pad forces at 6 N mean (N)", state.pad_forces_n, "> 1 each")
    expect(0.5 < left / right < 2.0, "left / right pad force", left / right, "in (0.5, 2)")
    width = obj.rest_width_m
    expect(
        0.6 * width < state.pad_gap_m < width,
        "pad gap when squeezed (m)",
        state.pad_gap_m,
        f"in (0.6, 1) x rest width {width}",
    )
    held = drive(backend, tcp, 0.0, max(1, round(0.5 / scene.simulation.control_dt_s)))[-1]
    expect(held.pad_forces_n.min() > 1.0, "pad forces after holding (N)", held.pad_forces_n, "> 1")
    drift = abs(held.pad_gap_m - state.pad_gap_m)
    expect(drift <= 3e-3, "pad gap drift while holding (m)", drift, "<= 3e-3")
