"""TrainConfig validation, presets and the CLI built from the dataclass fields."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from agents.config import PRESETS, TrainConfig, add_config_arguments, config_from_args, get_preset
from agents.train import build_parser


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("batch_size", 0, "batch_size"),
        ("gamma", 1.0, "gamma"),
        ("gamma", -0.1, "gamma"),
        ("tau", 0.0, "tau"),
        ("lr", -1e-4, "lr"),
        ("image_size", 32, "image_size"),
        ("encoder", "resnet", "encoder"),
        ("pad", 40, "pad"),
        ("n_step", 0, "n_step"),
        ("init_temperature", 0.0, "init_temperature"),
        ("log_std_min", 5.0, "log_std_min"),
        ("lr", float("nan"), "lr"),
        ("batch_size", 2.5, "batch_size"),
        ("save_replay", 1, "save_replay"),
        ("device", "tpu", "device"),
    ],
)
def test_bad_values_name_the_field(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrainConfig(**{field: value})
    with pytest.raises(ValueError, match=match):  # replace() re-validates
        dataclasses.replace(TrainConfig(), **{field: value})


def test_every_field_is_documented_and_presets_are_valid() -> None:
    for f in dataclasses.fields(TrainConfig):
        assert len(f.metadata.get("help", "")) > 10, f.name
    for name in PRESETS:
        get_preset(name)
    paper = get_preset("paper")
    assert (paper.image_size, paper.batch_size, paper.lr, paper.random_steps) == (
        128,
        216,
        1e-4,
        20_000,
    )
    with pytest.raises(ValueError, match="unknown preset"):
        get_preset("nope")


def test_cli_overrides_preset_and_roundtrips() -> None:
    args = build_parser().parse_args(
        [
            "--preset",
            "cpu-small",
            "--encoder",
            "ef",
            "--seed",
            "3",
            "--batch-size",
            "32",
            "--no-tensorboard",
            "--target-entropy",
            "-0.5",
            "--env-kwargs",
            '{"object": "cylinder", "seed": null}',
        ]
    )
    cfg = config_from_args(args, get_preset(args.preset))
    assert (cfg.encoder, cfg.seed, cfg.batch_size, cfg.tensorboard) == ("ef", 3, 32, False)
    assert cfg.image_size == 64  # from the preset, not overridden
    assert cfg.target_entropy == -0.5
    assert cfg.env_make_kwargs() == {
        "backend": "pybullet",
        "scenario": "basic",
        "image_size": 64,
        "object": "cylinder",
    }
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown TrainConfig fields"):
        TrainConfig.from_dict({"bogus": 1})


def test_cli_bad_value_is_a_clean_error(capsys) -> None:
    parser = argparse.ArgumentParser()
    add_config_arguments(parser)
    args = parser.parse_args(["--gamma", "1.5"])
    with pytest.raises(ValueError, match=r"gamma=1.5 is out of range"):
        config_from_args(args, TrainConfig())
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--encoder", "vit"])
    assert "invalid choice" in capsys.readouterr().err
