"""A base for sensors that read a rows x cols grid of cells over each gel pad.

``gel_markers`` (a marker per cell) and ``pad_pressure`` (a taxel per cell) are built on it, and
so can a sensor of your own. The grid tiles the pad's sensing area (row 0 at the pad's +y edge,
column 0 at its -x edge, as in the ``gel_depth`` image). The base gives each sensor:

- ``penetration(scene, state, pad)``: the mean gel penetration (m) and the touched fraction of
  every cell (:class:`~tactile_core.sensors.tracking.CellPenetration`, rendered at
  ``grid_shape[2]`` samples per cell along each axis, the render shared with the other pad
  sensors of the env);
- ``cell_xy_m``: the (rows, cols, 2) pad-frame (x, y) of the cell centres, and ``axes`` their x
  (cols,) and y (rows,) coordinates;
- ``tracker``: the scene's contact tracker (:mod:`tactile_core.sensors.tracking`), shared by
  every sensor with the same tracking parameters, bound in ``bind`` and cleared in ``reset``;
  :meth:`TaxelGridSensor.contact_frame` and :meth:`TaxelGridSensor.in_plane_displacement_m`
  read it.

A subclass's spec derives from :class:`~tactile_core.sensors.tracking.TrackedPadSpec` and the
subclass says how big its grid is with :meth:`TaxelGridSensor.grid_shape`.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from tactile_core.physics.backend import BackendState
from tactile_core.sensors.base import (
    PAD_ATTACHMENTS,
    SceneGeometry,
    SensorBase,
    SensorContext,
    SensorSpec,
)
from tactile_core.sensors.tracking import (
    CellPenetration,
    ContactFrame,
    ContactTracker,
    TrackedPadSpec,
    cell_centres_m,
    grid_axes_m,
    kernel_average,
    shared_tracker,
)


class TaxelGridSensor(SensorBase):
    """A gel-pad sensor over a rows x cols grid of cells, with contact tracking (see the
    module doc). Subclasses define ``spec_type``, :meth:`grid_shape`, ``observation_space``
    and ``observe``."""

    attachments: ClassVar[tuple[str, ...]] = PAD_ATTACHMENTS
    spec: TrackedPadSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        s = self.spec
        rows, cols, samples = self.grid_shape()
        self.penetration = CellPenetration(s, rows, cols, samples, context.renderer)
        self.axes = grid_axes_m(s.resolved_pad_size_m, rows, cols)
        """(x of the columns (cols,), y of the rows (rows,)) of the cell centres (m)."""
        self.cell_xy_m = cell_centres_m(s.resolved_pad_size_m, rows, cols)
        """(rows, cols, 2) cell centres (x, y) in the pad frame (m)."""
        self.tracker: ContactTracker | None = None

    def grid_shape(self) -> tuple[int, int, int]:
        """(rows, cols, depth samples per cell along each axis), from the spec."""
        raise NotImplementedError(f"{type(self).__name__} must define grid_shape()")

    def bind(self, scene: SceneGeometry) -> None:
        super().bind(scene)
        self.tracker = shared_tracker(scene, self.spec.tracking)

    def reset(self) -> None:
        if self.tracker is not None:
            self.tracker.reset()

    def contact_frame(self, state: BackendState) -> ContactFrame:
        """The tracked contacts of ``state`` (computed once per state for every sensor that
        shares the tracker)."""
        self._bound()
        if self.tracker is None:
            raise RuntimeError(f"{type(self).__name__}: bind(scene) must come first")
        return self.tracker.update(state)

    def in_plane_displacement_m(self, frame: ContactFrame, pad: int) -> NDArray[np.float64]:
        """(rows, cols, 2) in-plane (dx, dy) displacement (m) of the touching surface since
        its contact began, carried to each cell centre by the spec's Gaussian kernel; zero
        where no contact point lies within ``interpolation_radius_m``."""
        contact = frame.pads[pad]
        return kernel_average(
            *self.axes,
            contact.position_m[:, :2],
            contact.displacement_m[:, :2],
            self.spec.interpolation_radius_m,
        )

    def close(self) -> None:
        self.penetration.close()
