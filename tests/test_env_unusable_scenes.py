"""Scenes that cannot work are refused with the numbers, on both engines, instead of running
as silent failures (a tiny object the fingers cannot reach without touching the floor, at
construction; an object collapsing under its own weight, at reset())."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import pytest

import tactile_core as tc


@pytest.fixture
def registered():
    names = []

    def add(spec: tc.ObjectSpec) -> str:
        tc.OBJECTS.add(spec.name, spec, overwrite=True)
        names.append(spec.name)
        return spec.name

    yield add
    for name in names:
        tc.OBJECTS.remove(name)


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_tiny_cube_is_refused_with_the_fingertip_height(backend: str, registered) -> None:
    cube = replace(
        tc.get_object("box"), name="cube_1cm", size_m=(0.01, 0.01, 0.01), mesh_resolution_m=0.005
    )
    with pytest.raises(ValueError, match=r"'cube_1cm' is too low .* fingertips reach 0.025"):
        gym.make(tc.ENV_ID, backend=backend, image_size=32, object=registered(cube))


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_object_collapsing_under_its_weight_is_refused(backend: str, registered) -> None:
    base = tc.get_object("cylinder")
    mush = replace(
        base,
        name="mush",
        mass_kg=2.0,
        material=replace(base.material, youngs_modulus_pa=300.0),
    )
    env = gym.make(tc.ENV_ID, backend=backend, image_size=32, object=registered(mush))
    with pytest.raises(ValueError, match=r"'mush' collapsed under its own weight .* volume"):
        env.reset(seed=0)
    env.close()
