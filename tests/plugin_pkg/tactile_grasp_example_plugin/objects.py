"""``soft_can``: a small, light, softer cylinder. Registered by its decorator when the entry
point's module is imported."""

from __future__ import annotations

from dataclasses import replace

from tactile_core.scene.catalogue import SOFT_SHELL, register_object
from tactile_core.specs import ObjectSpec


@register_object
def soft_can() -> ObjectSpec:
    return ObjectSpec(
        name="soft_can",
        shape="cylinder",
        size_m=(0.05, 0.05, 0.07),
        mass_kg=0.3,
        material=replace(SOFT_SHELL, youngs_modulus_pa=6.0e4, burst_force_n=15.0),
        color_rgba=(0.3, 0.7, 0.7, 1.0),
        # Its own group keeps it out of the shipped scenarios (more_objects draws every
        # ungrouped object); ask for it with object="soft_can".
        group="example_plugin",
    )
