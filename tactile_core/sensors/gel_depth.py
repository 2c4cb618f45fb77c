"""``gel_depth``: the ``tactile`` observation, what the object does to a gel on each pad.

Two models (``GelDepthSpec.gel_model``): ``"indentation"`` (the default), the indentation of an
elastic gel layer that carries the engine's pad force (:mod:`.indentation`); ``"proximity"``,
the paper's penetration depth of the object into a virtual gel, from geometry alone
(:class:`tactile_core.sensors.tactile.TactileSensor` renders both from the same depth).

Observation (``attach_to="pads"``): (1, S, S), the left and right pad images side by side, each
(S, S/2); float32 in [0, 1] or uint8 (x255, rounded). ``"left_pad"`` / ``"right_pad"``: one pad,
(1, S, S/2). Pixel value and orientation: see :class:`tactile_core.specs.TactileSensorSpec`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import ClassVar, Literal, TypeVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.geometry import invert
from tactile_core.base.validation import require_choice, require_int_range, require_positive
from tactile_core.physics.backend import BackendState
from tactile_core.scene.urdf import check_pad_spec
from tactile_core.sensors.base import (
    PAD_ATTACHMENTS,
    SceneGeometry,
    SensorBase,
    SensorContext,
    SensorSpec,
    register_sensor,
)
from tactile_core.sensors.indentation import indentation_m
from tactile_core.sensors.tactile import TactileSensor
from tactile_core.specs import TactileSensorSpec

PAD_SIZE_M: tuple[float, float] = (0.02, 0.04)
"""Pad size used where no robot is given (the shipped 2F-85's pad boxes)."""
PAD_INDEX = {"left_pad": (0,), "right_pad": (1,), "pads": (0, 1)}


def image_side_px(spec_size: int | None, context: SensorContext) -> int:
    """An image sensor's side: its spec's, else the env's."""
    return context.image_size_px if spec_size is None else spec_size


_P = TypeVar("_P", bound="GelPadSpec")

GEL_MODELS: tuple[str, ...] = ("proximity", "indentation")
"""``GelPadSpec.gel_model`` values."""


@dataclass(frozen=True)
class GelPadSpec(SensorSpec):
    """Fields shared by the gel-pad sensors (depth, optical RGB, markers, pressure)."""

    key: str = "tactile"
    attach_to: str = "pads"
    pad_size_m: tuple[float, float] | None = None
    """Sensing area (width along pad x, length along pad y), metres, each > 0; None: the
    robot's pad box, read from its URDF. It may not exceed the pad (refused with the link)."""
    gel_depth_m: float = 0.003
    """Virtual gel thickness (m), > 0: a surface this close to the pad starts to touch."""
    image_size_px: int | None = None
    """Image rows S (each pad is S x S/2); None: the env's ``image_size``. Even, in [16, 1024]."""
    max_penetration_m: float = 0.01
    """How far behind the pad surface an object surface still counts as touching (m), > 0."""
    gel_model: Literal["proximity", "indentation"] = "indentation"
    """What the gel does where the object is. ``"indentation"`` (default): it is indented
    until it carries the engine's pad force (:mod:`tactile_core.sensors.indentation`), so
    nothing reads without force and the engine's contact standoff drops out: ``gel_depth``
    reads ``u / u_full`` (a flat face a uniform value proportional to the force, 1 at
    ``full_scale_force_n`` over the whole pad; a round one a patch growing from zero width),
    ``gel_rgb`` shades the indentation u as the membrane's heightmap, ``gel_markers`` moves
    its markers by -u, ``pad_pressure`` reads ``k u``. ``"proximity"`` (the paper's image, and
    this library's default before #15): how far into a virtual gel the nearest surface
    reaches, ``gel_depth_m - d``, from geometry alone; the engines hold a touching surface
    ~1 mm off the pad, so touch reads ~0.67 of the gel whatever the force, and surfaces up
    to 3 mm away read before they touch."""
    gel_modulus_pa: float = 125_000.0
    """``"indentation"``: the gel's Young's modulus (Pa), > 0; with ``gel_depth_m`` it sets
    the layer's stiffness per area, E / h (a soft silicone; 125 kPa over 3 mm: 100 N over a
    20 x 40 mm pad would indent it fully). Softer spreads a press over a wider patch."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.attach_to not in PAD_ATTACHMENTS:
            raise ValueError(
                f"{type(self).__name__}.attach_to must be one of {', '.join(PAD_ATTACHMENTS)}, "
                f"got {self.attach_to!r}"
            )
        # Validated through the pad spec, so the messages name the same fields.
        if self.pad_size_m is None:
            TactileSensorSpec(gel_depth_m=self.gel_depth_m)
        else:
            TactileSensorSpec(pad_size_m=self.pad_size_m, gel_depth_m=self.gel_depth_m)
            object.__setattr__(self, "pad_size_m", tuple(float(v) for v in self.pad_size_m))
        if self.image_size_px is not None:
            require_int_range("image_size_px", self.image_size_px, 16, 1024)
            if self.image_size_px % 2:
                raise ValueError(f"image_size_px must be even, got {self.image_size_px}")
        require_positive("max_penetration_m", self.max_penetration_m)
        require_choice("gel_model", self.gel_model, GEL_MODELS)
        require_positive("gel_modulus_pa", self.gel_modulus_pa)

    @property
    def gel_stiffness_pa_per_m(self) -> float:
        """The layer's pressure per indentation, E / h (Pa/m)."""
        return self.gel_modulus_pa / self.gel_depth_m

    def resolved(self: _P, context: SensorContext) -> _P:
        """The pad size taken from the robot's file where unset, and checked against it."""
        robot = context.robot
        if robot is None:  # no robot to read (engine-free use): the 2F-85's pad
            return self if self.pad_size_m is not None else replace(self, pad_size_m=PAD_SIZE_M)
        if self.pad_size_m is None:
            return replace(self, pad_size_m=robot.gripper.pad_size_m)
        check_pad_spec(robot, self.pad_size_m)
        return self

    @property
    def resolved_pad_size_m(self) -> tuple[float, float]:
        """``pad_size_m`` of a resolved spec (see :meth:`resolved`); ValueError if unset."""
        if self.pad_size_m is None:
            raise ValueError(f"{type(self).__name__}.pad_size_m must be resolved first")
        return self.pad_size_m

    @property
    def pads(self) -> tuple[int, ...]:
        """Indices of the observed pads (0 left, 1 right), in image order."""
        return PAD_INDEX[self.attach_to]

    def pad_spec(self, side_px: int, noise_std: float = 0.0) -> TactileSensorSpec:
        """The per-pad depth sensor spec at ``side_px`` rows (of a resolved spec)."""
        if self.pad_size_m is None:
            raise ValueError(f"{type(self).__name__}.pad_size_m must be resolved first")
        return TactileSensorSpec(
            pad_size_m=self.pad_size_m,
            resolution_px=(side_px, side_px // 2),
            gel_depth_m=self.gel_depth_m,
            noise_std=noise_std,
        )


def object_in_pad_frames(
    scene: SceneGeometry, state: BackendState, pads: tuple[int, ...]
) -> list[NDArray[np.float64]]:
    """The vertices of the object's rendered surface (``scene.object_faces`` index them),
    deformed as in ``state``, in the frame of each listed pad (m)."""
    vertices = scene.object_surface_vertices(state)
    out = []
    for i in pads:
        inv = invert(state.pad_poses[i])
        out.append(vertices @ inv[:3, :3].T + inv[:3, 3])
    return out


def pad_indentation_m(spec: GelPadSpec, depth_m: NDArray[np.float64], force_n: float) -> NDArray:
    """Indentation (m) of a resolved spec's gel over one pad's raw depth image (any
    resolution; pixels tile the sensing area), pressed with ``force_n`` (N)."""
    width, length = spec.resolved_pad_size_m
    rows, cols = depth_m.shape
    k = spec.gel_stiffness_pa_per_m
    return indentation_m(depth_m, force_n, k, width * length / (rows * cols))


def pad_penetration(
    spec: GelPadSpec, sensor: TactileSensor, depth_m: NDArray[np.float64], force_n: float
) -> NDArray[np.float64]:
    """How far the object presses into one pad's gel, as a fraction of its thickness in [0, 1],
    per pixel of ``sensor``'s raw depth image, under the spec's ``gel_model``: the indentation
    carrying ``force_n`` (clipped at the gel), or the proximity image (``sensor.normalise``)."""
    if spec.gel_model == "indentation":
        u = pad_indentation_m(spec, depth_m, force_n)
        return np.minimum(u, spec.gel_depth_m) / spec.gel_depth_m
    return sensor.normalise(depth_m).astype(np.float64)


def pad_depths_m(
    scene: SceneGeometry, state: BackendState, pads: tuple[int, ...], sensor: TactileSensor
) -> list[NDArray[np.float64]]:
    """Raw depth (m, +inf where nothing) of each listed pad, as ``sensor`` renders it;
    computed once per state for every sensor with the same view and renderer."""

    rendered: dict[int, NDArray[np.float64]] = {}

    def render(i: int) -> NDArray[np.float64]:
        # The first pad not yet in the cache renders every listed pad in one pass (the same
        # images as one pad at a time, each moved into its pad's frame).
        if i not in rendered:
            frames = [invert(state.pad_poses[j]) for j in pads]
            surface = scene.sensing_surface
            if surface is not None and sensor.renders_from_nodes:  # faces: object_faces
                depths = sensor.depth_m_frames_of_surface(surface, state.object_vertices, frames)
            else:
                vertices = scene.object_surface_vertices(state)
                depths = sensor.depth_m_frames(vertices, scene.object_faces, frames)
            rendered.update(zip(pads, depths, strict=True))
        return rendered[i]

    return [
        scene.cache.get(
            state, ("pad_depth", i, sensor.view, sensor.renderer_name), partial(render, i)
        )
        for i in pads
    ]


@dataclass(frozen=True)
class GelDepthSpec(GelPadSpec):
    """The gel pads of the ``tactile`` observation: indentation (default) or proximity."""

    noise_std: float = 0.0
    """Std of additive Gaussian noise on the normalised image, >= 0 (0 = deterministic)."""
    dtype: Literal["float32", "uint8"] = "float32"
    """Storage: float32 in [0, 1], or uint8 = round(255 x value)."""
    full_scale_force_n: float = 10.0
    """``"indentation"``: a flat face pressed over the whole sensing area with this force
    (N), > 0, reads 1 (``u_full = F / (k x pad area)``); larger presses are clipped to 1."""

    def __post_init__(self) -> None:
        super().__post_init__()
        TactileSensorSpec(noise_std=self.noise_std)
        require_choice("dtype", self.dtype, ("float32", "uint8"))
        require_positive("full_scale_force_n", self.full_scale_force_n)

    @classmethod
    def from_tactile_spec(
        cls, spec: TactileSensorSpec, *, key: str = "tactile", dtype: str = "float32"
    ) -> GelDepthSpec:
        """The sensor spec of a :class:`TactileSensorSpec` (its resolution is ignored: the
        env's image size sets it)."""
        return cls(
            key=key,
            pad_size_m=spec.pad_size_m,
            gel_depth_m=spec.gel_depth_m,
            noise_std=spec.noise_std,
            dtype=dtype,  # type: ignore[arg-type]
        )


@register_sensor("gel_depth")
class GelDepthSensor(SensorBase):
    """Gel image of each observed pad (``tactile``): indentation or proximity."""

    spec_type: ClassVar[type[SensorSpec]] = GelDepthSpec
    attachments: ClassVar[tuple[str, ...]] = PAD_ATTACHMENTS
    spec: GelDepthSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        side = image_side_px(self.spec.image_size_px, context)
        if side % 2:
            raise ValueError(f"gel_depth needs an even image size, got {side}")
        self.side_px = side
        self.pad_sensor = TactileSensor(
            self.spec.pad_spec(side, self.spec.noise_std),
            renderer=context.renderer,
            seed=context.seed,
            max_penetration_m=self.spec.max_penetration_m,
        )
        self.last_image: NDArray[np.float32] | None = None
        """The float image of the last ``observe`` (rows, cols), before any uint8 storage."""

    @property
    def observation_space(self) -> gym.spaces.Box:
        shape = (1, self.side_px, self.side_px // 2 * len(self.spec.pads))
        if self.spec.dtype == "float32":
            return gym.spaces.Box(0.0, 1.0, shape, np.float32)
        return gym.spaces.Box(0, 255, shape, np.uint8)

    def float_image(self, state: BackendState) -> NDArray[np.float32]:
        """(rows, cols) float32 in [0, 1]: the pads side by side."""
        pads = self.spec.pads
        # Noise (if any) is drawn left pad first, as TactileSensor.render_pair does.
        if self.spec.gel_model == "proximity":
            depths = pad_depths_m(self._bound(), state, pads, self.pad_sensor)
            return np.hstack([self.pad_sensor.normalise(d) for d in depths])
        # No force, no image: a pad that carries none reads zero whatever is over it, so it is
        # not rendered (most steps of an episode that never touches the object).
        forces = {i: float(state.pad_forces_n[i]) for i in pads}
        pressed = tuple(i for i in pads if forces[i] > 0.0)
        depths = pad_depths_m(self._bound(), state, pressed, self.pad_sensor)
        rendered = dict(zip(pressed, depths, strict=True))
        if len(pressed) < len(pads):  # an unpressed pad's image, from "nothing over it"
            view = self.pad_sensor.view
            nothing = np.full((view.rows, view.cols), np.inf)
            rendered |= {i: nothing for i in pads if i not in rendered}
        return np.hstack([self.indentation_image(rendered[i], forces[i]) for i in pads])

    def indentation_image(self, depth_m: NDArray[np.float64], force_n: float) -> NDArray:
        """One pad's ``"indentation"`` image (float32 in [0, 1], noise added) from its raw
        depth and the force it carries."""
        width, length = self.spec.resolved_pad_size_m
        u = pad_indentation_m(self.spec, depth_m, force_n)
        full_m = self.spec.full_scale_force_n / (self.spec.gel_stiffness_pa_per_m * width * length)
        return self.pad_sensor.add_noise(np.clip(u / full_m, 0.0, 1.0))

    def observe(self, state: BackendState) -> NDArray[np.float32] | NDArray[np.uint8]:
        image = self.float_image(state)
        self.last_image = image
        if self.spec.dtype == "uint8":
            return np.round(image * 255.0).astype(np.uint8)[None]
        return image[None]

    def close(self) -> None:
        self.pad_sensor.close()
