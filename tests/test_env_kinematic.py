"""Env tests on the kinematic backend (tests/kinematic_backend.py): no physics, so every outcome
and every reward is known exactly; the real-physics counterparts are in test_env.py."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from kinematic_backend import HOLD_FORCE_N, KinematicBackend, register

import tactile_core as tc

BACKEND = register()
GRIPPER = tc.get_robot("floating_2f85").gripper
TASK = tc.GraspTaskConfig()
DT = 0.05


def make(**kwargs) -> gym.Env:
    return gym.make(tc.ENV_ID, backend=BACKEND, image_size=32, seed=0, **kwargs)


def run(env: gym.Env, policy) -> tuple[list[float], dict, int]:
    obs, _ = env.reset(seed=0, options={"object": "cylinder"})
    rewards, done, steps, info = [], False, 0, {}
    while not done:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        rewards.append(r)
        steps += 1
        done = terminated or truncated
    return rewards, info, steps


def test_always_open_drops_after_the_contact_loss_steps_of_the_lift() -> None:
    env = make()
    rewards, info, steps = run(env, tc.ConstantPolicy(-1.0))
    env.close()
    # No pad ever touches: the lift's third step without contact ends it (before the object
    # has drifted the 4 cm that would also count as a drop).
    expected = TASK.grasp_steps + TASK.contact_loss_steps
    assert info["dropped"] and steps == expected
    assert rewards[-1] == pytest.approx(-0.7) and sum(rewards[:-1]) == 0.0


def test_full_speed_closing_breaks_at_the_computed_step() -> None:
    env = make()
    rewards, info, steps = run(env, tc.ConstantPolicy(1.0))
    env.close()
    obj = tc.get_object("cylinder")
    gap_to_contact = GRIPPER.stroke_m / 2 - obj.rest_width_m / 2
    per_step = GRIPPER.max_closing_speed_mps * DT
    burst_travel = obj.material.burst_force_n / KinematicBackend.stiffness_npm
    # Compression 1 - gap / width also breaks it: whichever limit comes first.
    limit_travel = obj.material.compression_limit * obj.rest_width_m / 2
    expected = math.floor((gap_to_contact + min(burst_travel, limit_travel)) / per_step) + 1
    assert info["broken"] and steps == expected
    assert rewards[-1] == pytest.approx(-0.3)


def test_scripted_baseline_succeeds_and_the_return_is_exact() -> None:
    env = make()
    rewards, info, steps = run(env, tc.ScriptedGraspPolicy())
    env.close()
    assert info["success"] and steps == TASK.max_steps
    contact = np.array(rewards[:-1]) * TASK.max_steps
    assert (contact >= 0).all() and (contact <= 1).all()
    # The last step pays the success reward and no contact term.
    assert rewards[-1] == pytest.approx(1.0)
    assert info["peak_pad_force_n"] > HOLD_FORCE_N


def test_a_held_object_follows_the_tcp_exactly() -> None:
    env = make()
    obs, _ = env.reset(seed=0, options={"object": "box"})
    policy = tc.ScriptedGraspPolicy()
    for _ in range(TASK.grasp_steps):
        obs, *_ = env.step(policy(obs))
    com_before = env.unwrapped._last_state.object_com.copy()
    tcp_before = obs["proprio"][:3].copy()
    for _ in range(10):
        obs, _, terminated, _, _ = env.step(policy(obs))
        assert not terminated
    moved = env.unwrapped._last_state.object_com - com_before
    np.testing.assert_allclose(moved, obs["proprio"][:3] - tcp_before, atol=1e-6)
    env.close()
