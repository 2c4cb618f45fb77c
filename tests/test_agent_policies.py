"""agents.policies: the one policy loader (names, checkpoints) and evaluate_policy."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fake_envs import TactileSignEnv
from test_agent_drq import tiny_config

import tactile_core as tc
from agents import PolicySpec, Trainer, evaluate_policy, load_agent, load_policy
from agents.policies import POLICY_FORMS, AgentPolicy, RandomPolicy
from benchmarks import policy_report
from benchmarks.grasp import jobs

pytestmark = pytest.mark.usefixtures("one_torch_thread")


class _RobotSignEnv(TactileSignEnv):
    """The fake env with a robot, as TactileGraspEnv has (the scripted policy follows it)."""

    robot = tc.get_robot("floating_2f85")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ckpt")
    trainer = Trainer(tiny_config(out))  # an untrained agent is enough to compare actions
    try:
        return trainer.save()
    finally:
        trainer.close()


@pytest.mark.parametrize(
    "text", ["scripted", "blind", "blind:0.0155", "random", "close", "open", "checkpoint:a/b:c.pt"]
)
def test_every_written_form_parses_and_prints_back(text: str) -> None:
    spec = PolicySpec.parse(text)
    assert str(spec) == text and PolicySpec.parse(str(spec)) == spec
    assert (spec.checkpoint == "a/b:c.pt") == (spec.kind == "checkpoint")


@pytest.mark.parametrize("text", ["nope", "checkpoint", "Scripted", "", "random:3"])
def test_unknown_names_list_the_valid_forms(text: str) -> None:
    valid = "valid: scripted, blind, blind:TRAVEL_M, random, close, open, checkpoint:PATH"
    with pytest.raises(ValueError, match=valid):
        load_policy(text, TactileSignEnv())


def test_bad_specs_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"PolicySpec.kind='best'.*'checkpoint'\]"):
        PolicySpec("best")
    with pytest.raises(ValueError, match=r"PolicySpec\.checkpoint=None"):
        PolicySpec("checkpoint")
    with pytest.raises(ValueError, match=r"PolicySpec\.checkpoint='x\.pt': only kind 'checkpoint'"):
        PolicySpec("close", "x.pt")
    with pytest.raises(ValueError, match="has no path"):
        PolicySpec.parse("checkpoint:")
    assert POLICY_FORMS[-1] == "checkpoint:PATH"


def test_constant_and_random_policies() -> None:
    env = TactileSignEnv()
    obs, _ = env.reset(seed=0)
    assert load_policy("close", env)(obs).tolist() == [1.0]
    assert load_policy("open", env)(obs).tolist() == [-1.0]
    a, b, c = (load_policy("random", env, seed=s) for s in (3, 3, 4))
    assert isinstance(a, RandomPolicy)
    draws = [np.concatenate([p(obs) for _ in range(50)]) for p in (a, b, c)]
    assert np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[0], draws[2])
    assert draws[0].dtype == np.float32 and np.all(np.abs(draws[0]) <= 1.0)
    assert len(np.unique(draws[0])) == 50


def test_scripted_follows_the_env_robot_and_needs_one() -> None:
    policy = load_policy("scripted", _RobotSignEnv())
    assert isinstance(policy, tc.ScriptedGraspPolicy)
    assert policy.stroke_m == tc.get_robot("floating_2f85").gripper.stroke_m
    with pytest.raises(ValueError, match=r"'scripted' needs an env with a robot.*TactileSignEnv"):
        load_policy("scripted", TactileSignEnv())


def test_checkpoint_policy_acts_as_the_saved_agent(checkpoint: Path) -> None:
    env = TactileSignEnv()
    policy = load_policy(f"checkpoint:{checkpoint}", env, device="cpu")
    same = load_policy(PolicySpec("checkpoint", str(checkpoint)), env, device="cpu")
    agent = load_agent(checkpoint, env, device="cpu")
    assert isinstance(policy, AgentPolicy)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        expected = agent.act(obs, eval=True)
        assert np.array_equal(policy(obs), expected) and np.array_equal(same(obs), expected)
    with pytest.raises(ValueError, match="does not exist"):
        load_policy(f"checkpoint:{checkpoint.parent / 'missing.pt'}", env)


def test_evaluate_policy_takes_agents_and_callables_alike(checkpoint: Path) -> None:
    env = TactileSignEnv()
    agent = load_agent(checkpoint, env, device="cpu")
    as_agent = evaluate_policy(agent, env, episodes=3, seed=5)
    as_policy = evaluate_policy(load_policy(f"checkpoint:{checkpoint}", env, "cpu"), env, 3, 5)
    assert as_agent == as_policy and as_agent["episodes"] == 3.0

    class Counting:
        resets = 0

        def reset(self) -> None:
            self.resets += 1

        def __call__(self, obs: Any) -> np.ndarray:
            return np.ones(1, np.float32)

    counting = Counting()
    evaluate_policy(counting, env, episodes=4)
    assert counting.resets == 4  # a callable's per-episode reset is kept


def test_the_benchmarks_use_the_loader(checkpoint: Path, capsys: Any) -> None:
    with pytest.raises(SystemExit) as exit:  # refused while parsing, before any env is built
        policy_report.main(["--policies", "scripted", "best", "--episodes", "1"])
    assert exit.value.code == 2
    assert "unknown policy 'best'; valid: scripted, blind, blind:TRAVEL_M, random" in (
        capsys.readouterr().err
    )
    env = _RobotSignEnv()
    assert isinstance(jobs._policy({"policy": "scripted"}, env), tc.ScriptedGraspPolicy)
    learned = jobs._policy({"policy": "ef", "checkpoint": str(checkpoint)}, env)
    obs, _ = env.reset(seed=1)
    assert np.array_equal(learned(obs), load_agent(checkpoint, env, "cpu").act(obs, eval=True))


def test_the_policy_report_takes_simulation_settings(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(SystemExit) as exit:  # refused while parsing, naming the field
        policy_report.main(["--simulation", '{"stifness": "reference"}'])
    assert exit.value.code == 2
    assert "unknown field(s) ['stifness']" in capsys.readouterr().err
    built: list[tc.SimulationSpec] = []

    class Recording(policy_report.TactileGraspEnv):
        def __init__(self, **kwargs: Any) -> None:
            super().__init__(**kwargs)
            built.append(self.simulation)

    monkeypatch.setattr(policy_report, "TactileGraspEnv", Recording)
    setting = {"stiffness": "reference", "object_contact_resolution_m": 0.012}
    policy_report.main(
        [
            *("--backends", "pybullet", "--objects", "box", "--policies", "open"),
            *("--episodes", "1", "--image-size", "32", "--out", str(tmp_path)),
            *("--simulation", json.dumps(setting)),
        ]
    )
    rows = json.loads((tmp_path / "policy_report.json").read_text())
    assert rows[0]["simulation"] == setting and rows[0]["episodes"] == 1
    assert built == [tc.SimulationSpec(stiffness="reference", object_contact_resolution_m=0.012)]
