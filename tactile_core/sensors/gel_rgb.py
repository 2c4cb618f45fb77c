"""``gel_rgb``: an optical, GelSight/DIGIT-style colour image of each gel pad.

Optical tactile sensors film the inside of a reflective membrane lit by coloured lights from
the sides; where an object indents the gel, the tilted membrane reflects the lights differently
and the image changes colour. This sensor models that from the same penetration depth that
``gel_depth`` renders (:class:`~tactile_core.sensors.tactile.TactileSensor`), so it needs only
what every backend reports.

Model, per pad and per step:

1. **Heightmap.** h = ``heightmap_scale_m`` x the gel's penetration as a fraction of its
   thickness, i.e. the gel surface's indentation (m) towards the camera; with the default
   scale (None = ``gel_depth_m``) h is the penetration itself, clipped at the gel thickness.
   The penetration follows ``gel_model``: by default the indentation u of the gel carrying
   the pad's force (so nothing shows without force, and the engine's standoff drops out);
   ``"proximity"``: how far into the gel the nearest surface reaches, as the paper's
   ``gel_depth`` image reads it.
2. **Elastomer spreading.** h is blurred by a Gaussian of std ``gel_blur_sigma_m`` (m; each
   pad on its own, borders extended), which rounds the mesh's facet edges the way a real gel
   rounds a sharp indenter.
3. **Normals.** Slopes gx = dh/dx and gy = dh/dy (central differences with the pixel pitch
   ``pad_size_m / resolution``, in the pad frame's x and y) give the membrane normal
   n = (-gx, -gy, 1) / |(-gx, -gy, 1)|, as the camera behind the membrane sees it. Its
   components are in the *membrane frame*: x and y are the pad frame's, z points from the
   membrane into the pad, towards the camera.
4. **Colour** (grey levels, per channel)::

       I = background + sum_i color_i * (max(0, n . l_i) - max(0, l_i,z))

   over the ``lights`` (direction l_i in the membrane frame, colour color_i): Lambertian
   shading minus each light's response to a flat membrane, so a pad with no contact (and a
   flat face pressed evenly) shows exactly the background. Gaussian noise of std
   ``noise_std`` (grey levels) is added, then the image is clipped to [0, 255] and rounded.

With a ``calibration_file``, step 4 uses a measured table instead of the lights::

    I = background + T(cell, gx, gy) - T(cell, 0, 0)

(T interpolated in the table, the flat-membrane value subtracted so that no contact again
shows exactly the background; one table serves both pads).

Observation: uint8, channels first, (3, S, S) for ``attach_to="pads"`` (the left pad in the
left half, the right pad in the right half) or (3, S, S/2) for one pad. Each pad's pixels follow
the ``gel_depth`` convention: row 0 is the pad's +y (palm) edge, column 0 its -x edge, so pixel
(r, c) here lies over pixel (r, c) of ``gel_depth``. (A real sensor's camera sees the membrane
from behind, i.e. mirrored: mirror a real frame to compare.)

The calibration table (its file format, loading and fitting) is in
:mod:`tactile_core.sensors.gel_calibration`; its public names are importable from here too.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any, ClassVar, cast

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tactile_core.base.validation import (
    require_non_negative,
    require_positive,
    require_range,
    require_vector,
)
from tactile_core.physics.backend import BackendState
from tactile_core.sensors.base import (
    PAD_ATTACHMENTS,
    SensorBase,
    SensorContext,
    SensorSpec,
    register_sensor,
)
from tactile_core.sensors.gel_calibration import (
    CALIBRATION_ARRAYS,
    GelCalibration,
    fit_calibration,
    heightmap_gradients,
    load_background,
    load_calibration,
    resample_image,
    smooth_heightmap,
)
from tactile_core.sensors.gel_depth import GelPadSpec, image_side_px, pad_depths_m, pad_penetration
from tactile_core.sensors.tactile import TactileSensor

__all__ = [
    "CALIBRATION_ARRAYS",
    "DEFAULT_LIGHTS",
    "DIGIT_PAD_SIZE_M",
    "EXAMPLE_CALIBRATION_FILE",
    "GELSIGHT_MINI_PAD_SIZE_M",
    "MAX_LIGHTS",
    "MAX_LIGHT_LEVEL",
    "GelCalibration",
    "GelLight",
    "GelRGBSensor",
    "GelRGBSpec",
    "digit_like",
    "example_calibration",
    "fit_calibration",
    "gelsight_mini_like",
    "heightmap_gradients",
    "lambert_offsets",
    "load_background",
    "load_calibration",
    "resample_image",
    "smooth_heightmap",
]

MAX_LIGHTS = 16
MAX_LIGHT_LEVEL = 1000.0
"""Upper bound of a light colour channel (grey levels at normal incidence): bright lights at
grazing angles need more than 255 to give a visible change."""


@dataclass(frozen=True)
class GelLight:
    """One light of the optical model: a direction and a colour."""

    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Towards the light, in the membrane frame (x, y: the pad's; z: into the pad, towards the
    camera); any non-zero length, normalised on construction. z > 0 lights a flat membrane."""
    color_rgb: tuple[float, float, float] = (255.0, 255.0, 255.0)
    """Grey levels (R, G, B) the light gives a membrane facing it (n . l = 1), each in
    [0, 1000]."""

    def __post_init__(self) -> None:
        d = require_vector("direction", self.direction, 3)
        norm = math.sqrt(sum(v * v for v in d))
        if norm < 1e-9:
            raise ValueError(f"direction must be a non-zero vector, got {d}")
        object.__setattr__(self, "direction", tuple(v / norm for v in d))
        rgb = require_vector("color_rgb", self.color_rgb, 3)
        for ch, v in zip("RGB", rgb, strict=True):
            require_range(f"color_rgb.{ch}", v, 0.0, MAX_LIGHT_LEVEL)
        object.__setattr__(self, "color_rgb", rgb)


_COS30 = math.sqrt(3.0) / 2.0
DEFAULT_LIGHTS: tuple[GelLight, ...] = (
    GelLight((0.0, _COS30, 0.5), (255.0, 0.0, 0.0)),
    GelLight((-0.75, -0.5 * _COS30, 0.5), (0.0, 255.0, 0.0)),
    GelLight((0.75, -0.5 * _COS30, 0.5), (0.0, 0.0, 255.0)),
)
"""A red, a green and a blue light 120 degrees apart, 30 degrees above the membrane (red from
the pad's +y, palm side), the layout of DIGIT-like sensors. Mirror-symmetric about x = 0 with
green and blue swapped."""


def _light(i: int, value: object) -> GelLight:
    if isinstance(value, GelLight):
        return value
    try:
        direction, color = cast("Iterable[Any]", value)  # the unpacking checks it
    except (TypeError, ValueError):
        raise ValueError(
            f"lights[{i}] must be a GelLight or a (direction, color_rgb) pair, got {value!r}"
        ) from None
    try:
        return GelLight(direction, color)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"lights[{i}].{exc}") from None


def lambert_offsets(
    gx: NDArray[np.float64], gy: NDArray[np.float64], lights: Sequence[GelLight]
) -> NDArray[np.float64]:
    """(3, *gx.shape): the lights' change from a flat membrane's colour (grey levels)."""
    directions = np.array([lt.direction for lt in lights])  # (L, 3)
    colors = np.array([lt.color_rgb for lt in lights])  # (L, 3)
    inv_norm = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
    flat = np.maximum(directions[:, 2], 0.0)
    shade = np.empty((len(lights), *gx.shape))
    for i, (lx, ly, lz) in enumerate(directions):
        shade[i] = np.maximum((lz - lx * gx - ly * gy) * inv_norm, 0.0) - flat[i]
    return np.tensordot(colors.T, shade, axes=1)


@dataclass(frozen=True)
class GelRGBSpec(GelPadSpec):
    """An optical (GelSight/DIGIT-style) colour image of each pad; see the module docstring."""

    key: str = "gel_rgb"
    attach_to: str = "pads"
    lights: tuple[GelLight, ...] = DEFAULT_LIGHTS
    """1 to 16 lights, each a :class:`GelLight` or a ``(direction, color_rgb)`` pair; ignored
    when a ``calibration_file`` is given."""
    background_rgb: tuple[float, float, float] = (100.0, 110.0, 120.0)
    """Flat no-contact (ambient) colour (R, G, B), grey levels each in [0, 255]; unused when a
    ``background_file`` (or a calibration's background) is given."""
    background_file: str | None = None
    """A no-contact image of one pad, ``.npy`` or ``.png`` of shape (H, W, 3) in [0, 255] in the
    pad's pixel convention, resampled to the pad resolution; the same image for both pads."""
    gel_blur_sigma_m: float = 0.0005
    """Std (m, >= 0; 0 = none) of the Gaussian blur of the heightmap: the elastomer spreads an
    indentation and hides the mesh's facet edges."""
    heightmap_scale_m: float | None = None
    """Gel-surface indentation (m, > 0) at a ``gel_depth`` value of 1, i.e. h = scale x value;
    None: ``gel_depth_m`` (the membrane follows the object's penetration exactly)."""
    calibration_file: str | None = None
    """A measured slope -> colour table (``.npz``, format in the module docstring), used
    instead of ``lights``; None: the Lambertian light model."""
    noise_std: float = 0.0
    """Std of additive Gaussian noise per pixel and channel (grey levels, >= 0)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.lights, GelLight) or not isinstance(self.lights, Sequence):
            raise ValueError(f"lights must be a tuple of GelLight, got {self.lights!r}")
        lights = tuple(_light(i, v) for i, v in enumerate(self.lights))
        if not 1 <= len(lights) <= MAX_LIGHTS:
            raise ValueError(f"lights must hold 1 to {MAX_LIGHTS} lights, got {len(lights)}")
        object.__setattr__(self, "lights", lights)
        rgb = require_vector("background_rgb", self.background_rgb, 3)
        for ch, v in zip("RGB", rgb, strict=True):
            require_range(f"background_rgb.{ch}", v, 0.0, 255.0)
        object.__setattr__(self, "background_rgb", rgb)
        if self.background_file is not None:
            load_background(self.background_file)  # fails now, naming the file
            object.__setattr__(self, "background_file", os.fspath(self.background_file))
        require_non_negative("gel_blur_sigma_m", self.gel_blur_sigma_m)
        if self.heightmap_scale_m is not None:
            require_positive("heightmap_scale_m", self.heightmap_scale_m)
        if self.calibration_file is not None:
            load_calibration(self.calibration_file)
            object.__setattr__(self, "calibration_file", os.fspath(self.calibration_file))
        require_non_negative("noise_std", self.noise_std)


@register_sensor("gel_rgb")
class GelRGBSensor(SensorBase):
    """Optical colour image of each observed pad, uint8 (3, S, W)."""

    spec_type: ClassVar[type[SensorSpec]] = GelRGBSpec
    attachments: ClassVar[tuple[str, ...]] = PAD_ATTACHMENTS
    spec: GelRGBSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        side = image_side_px(self.spec.image_size_px, context)
        if side % 2:
            raise ValueError(f"gel_rgb needs an even image size, got {side}")
        self.side_px, self.cols_px = side, side // 2
        self.pad_sensor = TactileSensor(
            self.spec.pad_spec(side),
            renderer=context.renderer,
            max_penetration_m=self.spec.max_penetration_m,
        )
        width, length = self.spec.resolved_pad_size_m
        self.pixel_size_m = (width / self.cols_px, length / self.side_px)
        """(dx, dy): pixel pitch along x (columns) and y (rows), m."""
        self.height_scale_m = (
            self.spec.gel_depth_m
            if self.spec.heightmap_scale_m is None
            else float(self.spec.heightmap_scale_m)
        )
        self.rng = np.random.default_rng(context.seed)
        self.calibration = (
            None
            if self.spec.calibration_file is None
            else load_calibration(self.spec.calibration_file)
        )
        shape = (self.side_px, self.cols_px)
        if self.spec.background_file is not None:
            bg = resample_image(load_background(self.spec.background_file), *shape)
        elif self.calibration is not None and self.calibration.background_rgb is not None:
            bg = resample_image(self.calibration.background_rgb, *shape)
        else:
            bg = np.broadcast_to(np.array(self.spec.background_rgb), (*shape, 3))
        self.background = np.ascontiguousarray(np.moveaxis(bg, -1, 0)[:, None])
        """(3, 1, S, S/2) the no-contact colour of a pad (grey levels)."""
        if self.calibration is not None:
            self._cells = self.calibration.cell_index(*shape)
            flat = self.calibration.lookup(np.zeros(shape), np.zeros(shape), self._cells)
            # Subtracted so that a flat membrane shows exactly the background.
            self._flat_offset = flat[:, None]
        self.last_heightmap_m: NDArray[np.float64] | None = None
        """(P, S, S/2) the blurred heightmap of each observed pad at the last ``observe``."""

    @property
    def observation_space(self) -> gym.spaces.Box:
        shape = (3, self.side_px, self.cols_px * len(self.spec.pads))
        return gym.spaces.Box(0, 255, shape, np.uint8)

    def heightmap_m(self, state: BackendState, *, smoothed: bool = True) -> NDArray[np.float64]:
        """(P, S, S/2) gel indentation (m) of each observed pad (image order), blurred by
        ``gel_blur_sigma_m`` unless ``smoothed`` is False."""
        raw = pad_depths_m(self._bound(), state, self.spec.pads, self.pad_sensor)
        depth = np.stack(
            [
                pad_penetration(self.spec, self.pad_sensor, d, float(state.pad_forces_n[i]))
                for i, d in zip(self.spec.pads, raw, strict=True)
            ]
        )
        h = depth * self.height_scale_m
        if smoothed:
            h = smooth_heightmap(h, self.spec.gel_blur_sigma_m, self.pixel_size_m)
        return h

    def shade(self, heightmaps_m: ArrayLike) -> NDArray[np.uint8]:
        """The observation (3, S, W) of (P, S, S/2) already blurred pad heightmaps (m)."""
        h = np.asarray(heightmaps_m, dtype=np.float64)
        expected = (len(self.spec.pads), self.side_px, self.cols_px)
        if h.shape != expected:
            raise ValueError(f"heightmaps_m must have shape {expected}, got {h.shape}")
        gx, gy = heightmap_gradients(h, self.pixel_size_m)
        if self.calibration is None:
            offset = lambert_offsets(gx, gy, self.spec.lights)
        else:
            offset = self.calibration.lookup(gx, gy, self._cells) - self._flat_offset
        image = self.background + offset  # (3, P, S, S/2)
        if self.spec.noise_std > 0.0:
            image += self.rng.normal(0.0, self.spec.noise_std, image.shape)
        out = np.clip(np.rint(image), 0.0, 255.0).astype(np.uint8)
        # Pads side by side: (3, P, S, C) -> (3, S, P * C), the left pad in the left half.
        return np.ascontiguousarray(out.transpose(0, 2, 1, 3)).reshape(3, self.side_px, -1)

    def observe(self, state: BackendState) -> NDArray[np.uint8]:
        h = self.heightmap_m(state)
        self.last_heightmap_m = h
        return self.shade(h)

    def close(self) -> None:
        self.pad_sensor.close()


# -- presets and the shipped example calibration -----------------------------------------------

EXAMPLE_CALIBRATION_FILE: str = str(
    resources.files("tactile_core").joinpath("assets", "calibration", "gel_rgb_example.npz")
)
"""A small calibration table shipped with the library (21 x 21 slope bins, one cell, a 32 x 16
background with a gentle vignette): ``GelRGBSpec(calibration_file=EXAMPLE_CALIBRATION_FILE)``.
It is synthetic, not measured on any sensor: :func:`example_calibration` rebuilds it by fitting
ball presses shaded with :data:`DEFAULT_LIGHTS`. Use it to try the calibrated path; fit your own
sensor's with :func:`fit_calibration`."""

DIGIT_PAD_SIZE_M: tuple[float, float] = (0.016, 0.019)
"""Sensing area (width x, length y) of a DIGIT-like sensor, from DIGIT's published ~16 x 19 mm
field (the longer side along the finger)."""
GELSIGHT_MINI_PAD_SIZE_M: tuple[float, float] = (0.0143, 0.0186)
"""Sensing area of a GelSight-Mini-like sensor, from its published ~14.3 x 18.6 mm field."""


def digit_like(**changes: Any) -> GelRGBSpec:
    """A DIGIT-like ``gel_rgb`` spec: its sensing area (:data:`DIGIT_PAD_SIZE_M`, centred on the
    pad; it must fit the robot's pad, which the 2F-85's 20 x 40 mm one does), three RGB lights
    120 degrees apart (:data:`DEFAULT_LIGHTS`) and a 1 mm elastomer blur. ``changes`` override
    any field, e.g. ``digit_like(calibration_file=EXAMPLE_CALIBRATION_FILE)``."""
    fields: dict[str, Any] = dict(
        pad_size_m=DIGIT_PAD_SIZE_M, lights=DEFAULT_LIGHTS, gel_blur_sigma_m=0.001
    )
    return GelRGBSpec(**{**fields, **changes})


def gelsight_mini_like(**changes: Any) -> GelRGBSpec:
    """A GelSight-Mini-like ``gel_rgb`` spec: its sensing area
    (:data:`GELSIGHT_MINI_PAD_SIZE_M`), the default lights and blur; ``changes`` override any
    field."""
    return GelRGBSpec(**{"pad_size_m": GELSIGHT_MINI_PAD_SIZE_M, **changes})


def example_calibration() -> GelCalibration:
    """The table of :data:`EXAMPLE_CALIBRATION_FILE`, rebuilt in memory (deterministic).

    A 4 mm ball pressed 0.4 to 1.6 mm into a 20 x 40 mm pad at 128 x 64 px, nine presses over
    the pad, shaded with :data:`DEFAULT_LIGHTS` over a vignetted background, fitted with
    :func:`fit_calibration` (21 bins per slope axis over [-1, 1])."""
    rows, cols = 128, 64
    dx = dy = 0.02 / cols
    x = (np.arange(cols) + 0.5) * dx - 0.01  # pad x of each column (m)
    y = 0.02 - (np.arange(rows) + 0.5) * dy  # pad y of each row: row 0 at the +y edge
    yy, xx = np.meshgrid(y, x, indexing="ij")
    radius_m = 0.004
    heightmaps = []
    for k, (cx, cy) in enumerate(
        (a, b) for a in (-0.005, 0.0, 0.005) for b in (-0.012, 0.0, 0.012)
    ):
        depth_m = 0.0004 * (1 + k % 4)
        r2 = (xx - cx) ** 2 + (yy - cy) ** 2
        cap = np.sqrt(np.maximum(radius_m**2 - r2, 0.0)) - (radius_m - depth_m)
        heightmaps.append(np.maximum(cap, 0.0))
    h = np.stack(heightmaps)
    # A brighter centre, darker corners: what a real sensor's lens and LEDs give.
    fall = 1.0 - 0.15 * (((xx / 0.01) ** 2 + (yy / 0.02) ** 2) / 2.0)
    background = fall[..., None] * np.array([100.0, 110.0, 120.0])
    gx, gy = heightmap_gradients(h, (dx, dy))
    images = np.clip(
        background + np.moveaxis(lambert_offsets(gx, gy, DEFAULT_LIGHTS), 0, -1), 0.0, 255.0
    )
    table = fit_calibration(
        h, images, pixel_size_m=(dx, dy), background_rgb=background, gradient_bins=21
    )
    return GelCalibration(
        gx_edges=table.gx_edges,
        gy_edges=table.gy_edges,
        offset_rgb=table.offset_rgb,
        background_rgb=resample_image(background, 32, 16),
        sample_count=table.sample_count,
        source="example_calibration()",
    )
