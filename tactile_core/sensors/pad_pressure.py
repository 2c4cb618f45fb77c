"""``pad_pressure``: a taxel grid of normal pressure and shear stress on each pad.

Taxels. ``taxel_rows x taxel_cols`` cells tile each pad's sensing area (row 0 at the pad's +y
edge, column 0 at its -x edge, as in the ``gel_depth`` image); a taxel's area is
``A = width x length / (rows x cols)``.

Normal pressure (Pa). The engine reports one number per pad, the normal force F that the object
exerts on it (``BackendState.pad_forces_n``); the sensor spreads it over the taxels in
proportion to the mean gel penetration over each taxel (rendered by the ``gel_depth`` renderer
at ``samples_per_taxel`` samples per taxel along each axis): ``p_ij = F pen_ij / (A sum pen)``,
so ``sum_ij p_ij A = F`` exactly. By default the penetration is the indentation u of the gel
carrying F (``gel_model="indentation"``), so ``p = k u`` with ``k = gel_modulus_pa /
gel_depth_m``, the Winkler layer's own pressure (while u stays under the gel's thickness);
``"proximity"`` spreads F by how far into the gel the nearest surface reaches, which also
loads surfaces up to 3 mm short of touching. Where F > 0 but nothing reaches into the gel over
the pad (the engine's contact lies off the sensing area, or beyond the gel), F is spread
uniformly over the pad, so the total still holds. F = 0 gives zero pressure whatever the
penetration. F is first clipped to ``max_force_n``, so the pressure bound ``max_force_n / A``
(the whole bound on one taxel) is never exceeded and the total is exact for every force up to
``max_force_n``.

Shear (Pa, along the pad's x and y). An elastic gel layer of shear modulus G and thickness h
(``gel_shear_modulus_pa``, ``gel_depth_m``), bonded to the rigid pad, sheared by the object's
touching surface: a tangential displacement u of that surface gives the stress ``(G / h) u``.
u is the displacement, since their contact began, of the object's surface points touching the
pad (tracked across steps by :mod:`tactile_core.sensors.tracking`), carried to the taxel centre
by the Gaussian kernel of ``interpolation_radius_m`` (as ``gel_markers`` does), and the stress is
scaled by the touched fraction of the taxel (the share of its depth samples in contact):
``tau_ij = (G / h) c_ij u_ij``. Each component is clipped to ``[-G, G]`` (a shear strain of 1;
further travel would be slip of the gel). The model uses no engine friction: it is the same on
every backend. It puts no Coulomb limit on the stress either.

Output: float32 ``(P, taxel_rows, taxel_cols, 3)`` with channels ``[pressure, shear_x,
shear_y]``, P = 1 or 2 observed pads (left first), inside ``Box(low=(0, -G, -G),
high=(max_force_n / A, G, G))``. The sensor has memory (the tracked contacts): ``reset()``
clears it. ``image_size_px`` (inherited from the gel-pad spec) is not used. A non-finite state
(a blown-up simulation) reads all zeros.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.validation import require_positive
from tactile_core.physics.backend import BackendState
from tactile_core.sensors.base import SensorContext, SensorSpec, register_sensor
from tactile_core.sensors.taxel_grid import TaxelGridSensor
from tactile_core.sensors.tracking import TrackedPadSpec, require_grid

MAX_TAXELS_PER_AXIS = 128


@dataclass(frozen=True)
class PadPressureSpec(TrackedPadSpec):
    """A pressure and shear taxel grid on each pad (see the module doc)."""

    key: str = "pad_pressure"
    taxel_rows: int = 16
    """Taxels along the pad's length (y), in [1, 128]."""
    taxel_cols: int = 8
    """Taxels across the pad's width (x), in [1, 128]."""
    samples_per_taxel: int = 4
    """Depth samples per taxel along each axis for the pressure pattern, in [1, 8]."""
    gel_shear_modulus_pa: float = 5.0e4
    """Shear modulus G of the gel (Pa), > 0; the shear stiffness is G / gel_depth_m (Pa/m)."""
    max_force_n: float = 200.0
    """Largest pad force represented (N), > 0: forces are clipped to it, and the pressure
    bound is max_force_n / taxel area."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_grid("taxel_rows", self.taxel_rows, MAX_TAXELS_PER_AXIS)
        require_grid("taxel_cols", self.taxel_cols, MAX_TAXELS_PER_AXIS)
        require_grid("samples_per_taxel", self.samples_per_taxel, 8)
        require_positive("gel_shear_modulus_pa", self.gel_shear_modulus_pa)
        require_positive("max_force_n", self.max_force_n)

    @property
    def taxel_area_m2(self) -> float:
        """Area of one taxel (m^2)."""
        w, length = self.resolved_pad_size_m
        return w * length / (self.taxel_rows * self.taxel_cols)

    @property
    def max_pressure_pa(self) -> float:
        """Upper bound of the pressure channel (Pa)."""
        return self.max_force_n / self.taxel_area_m2

    @property
    def shear_stiffness_pa_per_m(self) -> float:
        """Shear stress per metre of tangential displacement, G / h (Pa/m)."""
        return self.gel_shear_modulus_pa / self.gel_depth_m


@register_sensor("pad_pressure")
class PadPressureSensor(TaxelGridSensor):
    """Normal pressure and shear stress per taxel of each observed pad."""

    spec_type: ClassVar[type[SensorSpec]] = PadPressureSpec
    spec: PadPressureSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        s = self.spec
        self.taxels_xy = self.cell_xy_m
        """(rows, cols, 2) taxel centres (x, y) in the pad frame (m)."""
        g = s.gel_shear_modulus_pa
        self._low = np.array([0.0, -g, -g])
        self._high = np.array([s.max_pressure_pa, g, g])

    def grid_shape(self) -> tuple[int, int, int]:
        s = self.spec
        return s.taxel_rows, s.taxel_cols, s.samples_per_taxel

    @property
    def observation_space(self) -> gym.spaces.Box:
        s = self.spec
        shape = (len(s.pads), s.taxel_rows, s.taxel_cols, 3)
        return gym.spaces.Box(
            np.broadcast_to(self._low.astype(np.float32), shape),
            np.broadcast_to(self._high.astype(np.float32), shape),
            dtype=np.float32,
        )

    def observe(self, state: BackendState) -> NDArray[np.float32]:
        frame = self.contact_frame(state)
        scene = self._bound()
        s = self.spec
        out = np.zeros((len(s.pads), s.taxel_rows, s.taxel_cols, 3))
        forces = np.asarray(state.pad_forces_n, dtype=np.float64)
        if not (frame.finite and np.isfinite(forces).all()):
            return out.astype(np.float32)
        area = s.taxel_area_m2
        for k, pad in enumerate(s.pads):
            penetration, touched = self.penetration(scene, state, pad)
            force = min(max(float(forces[pad]), 0.0), s.max_force_n)
            total = float(penetration.sum())
            if force > 0.0:
                if total > 0.0:
                    out[k, ..., 0] = force * penetration / (total * area)
                else:  # force with nothing over the pad: spread it evenly
                    out[k, ..., 0] = force / (s.taxel_rows * s.taxel_cols * area)
            u = self.in_plane_displacement_m(frame, pad)
            out[k, ..., 1:] = s.shear_stiffness_pa_per_m * touched[..., None] * u
        # The pressure channel is inside its bound by construction (force <= max_force_n).
        return np.clip(out, self._low, self._high).astype(np.float32)
