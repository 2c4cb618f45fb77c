"""The grasp task: phases, reward, outcomes and scenarios."""

from .grasp import EpisodeMonitor, GraspTaskConfig, Outcome
from .paths import polyline_path, straight_lift, zigzag_lift
from .reward import RewardSpec, contact_fraction, step_reward
from .scenarios import (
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
