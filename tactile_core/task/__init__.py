"""The grasp task: phases, reward, outcomes and scenarios."""

from tactile_core.task.grasp import EpisodeMonitor, GraspTaskConfig, Outcome
from tactile_core.task.paths import polyline_path, straight_lift, zigzag_lift
from tactile_core.task.reward import RewardSpec, contact_fraction, step_reward
from tactile_core.task.scenarios import (
    LIFT_PATHS,
    SCENARIOS,
    Scenario,
    register_lift_path,
    register_scenario,
)

__all__ = [
    "LIFT_PATHS",
    "SCENARIOS",
    "EpisodeMonitor",
    "GraspTaskConfig",
    "Outcome",
    "RewardSpec",
    "Scenario",
    "contact_fraction",
    "polyline_path",
    "register_lift_path",
    "register_scenario",
    "step_reward",
    "straight_lift",
    "zigzag_lift",
]
