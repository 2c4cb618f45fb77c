"""``benchmarks.bench_env`` runs to the end and reports every sensor's share (one step)."""

from __future__ import annotations

import json

import pytest

from benchmarks import bench_env


def run_one_step(tmp_path, *extra: str) -> int:
    args = ["--backends", "sapien", "--episodes", "1", "--image-size", "32", "--max-steps", "1"]
    return bench_env.main([*args, *extra, "--out", str(tmp_path)])


def test_bench_env_runs_one_step_and_reports_each_sensor(tmp_path, capsys) -> None:
    assert run_one_step(tmp_path, "--sensors", "pad_force,gel_depth,proprio") == 0
    rows = json.loads((tmp_path / "bench_env.json").read_text())
    assert rows[0]["selected"]["env_steps"] == 1 and rows[0]["default"]["env_steps"] == 1
    assert set(rows[0]["selected"]["sensor_ms_per_env_step"]) == {"pad_force", "tactile", "proprio"}
    assert rows[0]["cost_ratio_selected_to_default"] > 0
    assert "share of env step" in capsys.readouterr().out


def test_bench_env_compares_the_sensing_and_the_tetrahedral_surfaces(tmp_path, capsys) -> None:
    assert run_one_step(tmp_path, "--sensors", "default", "--compare", "surfaces") == 0
    rows = json.loads((tmp_path / "bench_env_surfaces.json").read_text())
    assert rows[0]["sensing_surface"]["env_steps"] == rows[0]["tet_surface"]["env_steps"] == 1
    assert rows[0]["env_step_ratio"] > 0
    assert rows[0]["observation_ratio"] > 0
    assert "observation sensing_surface/tet_surface" in capsys.readouterr().out


def test_bench_env_compares_the_gel_models(tmp_path, capsys) -> None:
    assert run_one_step(tmp_path, "--sensors", "default", "--compare", "gel-models") == 0
    rows = json.loads((tmp_path / "bench_env_gel_models.json").read_text())
    assert rows[0]["variants"] == ["indentation", "proximity"]
    assert rows[0]["indentation"]["env_steps"] == rows[0]["proximity"]["env_steps"] == 1
    assert rows[0]["env_step_ratio"] > 0
    assert "env step indentation/proximity" in capsys.readouterr().out
    # With the default set, the observed tactile image follows the gel model too.
    run = bench_env.Run("sapien", bench_env.DEFAULT_SENSORS, 32, "numpy", gel_model="proximity")
    assert run.env.sensors.sensors[1].spec.gel_model == "proximity"
    run.env.close()


def test_bench_env_times_no_warm_up_step_and_refuses_a_negative_warm_up(tmp_path, capsys) -> None:
    # Two warm-up episodes of one step each run first; only the timed episode's step counts.
    assert run_one_step(tmp_path, "--sensors", "gel_depth,proprio", "--warmup-episodes", "2") == 0
    rows = json.loads((tmp_path / "bench_env.json").read_text())
    assert rows[0]["selected"]["env_steps"] == 1 and rows[0]["default"]["env_steps"] == 1
    assert rows[0]["selected"]["sensor_ms_per_env_step"]["proprio"] > 0
    with pytest.raises(SystemExit) as refused:
        run_one_step(tmp_path, "--warmup-episodes", "-1")
    assert refused.value.code == 2
    assert "--warmup-episodes must be >= 0, got -1" in capsys.readouterr().err
