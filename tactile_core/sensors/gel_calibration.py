"""Calibration tables of the ``gel_rgb`` sensor: the file format, loading, fitting, and the
heightmap and image helpers that both the sensor and the fit use.

A calibration replaces the sensor's Lambertian lights by a measured slope -> colour table (see
:mod:`tactile_core.sensors.gel_rgb`). Fit one from a real sensor with :func:`fit_calibration`.

Calibration file format (``.npz``, what :meth:`GelCalibration.save` writes and
:func:`load_calibration` reads; every array float64 unless said otherwise):

- ``gx_edges``: (Bx + 1,) strictly increasing bin edges of the slope gx = dh/dx (dimensionless,
  metres of indentation per metre along the pad's x), Bx >= 2;
- ``gy_edges``: (By + 1,) the same for gy = dh/dy along the pad's y (towards row 0), By >= 2;
- ``offset_rgb``: (Gr, Gc, Bx, By, 3), or (Bx, By, 3) meaning Gr = Gc = 1: the mean RGB change
  from the background (grey levels, each in [-255, 255]) of pixels whose slopes fall in bin
  (i, j), in the spatial cell (a, b). The cells tile the pad image evenly, Gr rows by Gc
  columns, so a pixel (r, c) of an H x W pad image is in cell (r * Gr // H, c * Gc // W); they
  let the response vary over the field of view (lights at the edges). The sensor interpolates
  bilinearly between bin centres (the mid-points of consecutive edges) and clamps slopes beyond
  the outer centres, so the table is used at any image resolution;
- ``background_rgb`` (optional): (H, W, 3) the no-contact image of one pad in grey levels
  [0, 255], in the pad's pixel convention; resampled (bilinearly) to the sensor's pad
  resolution. Used as the background unless the spec names a ``background_file``;
- ``sample_count`` (optional, int64, (Gr, Gc, Bx, By)): pixels averaged per bin, written by
  :func:`fit_calibration` for inspection; bins with no sample hold their nearest filled bin's
  value. Any other array is ignored.

Fitting one from a real sensor (:func:`fit_calibration`): press a ball of known radius R into
the gel at known depths; for each frame build the heightmap of the pad in its pixel convention
(h = sqrt(R^2 - r^2) - (R - p) inside the contact circle of depth p, 0 outside, r the distance
from the ball's centre, found e.g. as the centroid of the changed pixels), mirror the camera
frames into the pad convention and pass the pairs with the pixel pitch. Each pixel's slope pair
is binned and the image change from the background averaged per bin (and per cell).
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from tactile_core.base.validation import (
    require_int_range,
    require_non_negative,
    require_positive,
    require_vector,
)

CALIBRATION_ARRAYS: tuple[str, ...] = ("gx_edges", "gy_edges", "offset_rgb")
"""Arrays a calibration file must hold (``background_rgb`` and ``sample_count`` are optional)."""


def _path_field(name: str, value: object, suffixes: Sequence[str]) -> str:
    if not isinstance(value, str | os.PathLike):
        raise ValueError(f"{name} must be a path or None, got {value!r}")
    path = os.fspath(value)
    if not path.lower().endswith(tuple(suffixes)):
        raise ValueError(f"{name} must be a {' or '.join(suffixes)} file, got {path!r}")
    if not os.path.isfile(path):
        raise ValueError(f"{name} {path!r} does not exist")
    return path


def _rgb_image(where: str, value: ArrayLike) -> NDArray[np.float64]:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where} must be an (H, W, 3) array of numbers: {exc}") from None
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{where} must have shape (H, W, 3), got {a.shape}")
    if not np.isfinite(a).all() or a.min() < 0.0 or a.max() > 255.0:
        raise ValueError(f"{where} must hold finite grey levels in [0, 255]")
    return a


def load_background(path: str | os.PathLike) -> NDArray[np.float64]:
    """A background image file: ``.npy`` (any numeric dtype) or ``.png``, (H, W, 3) grey levels
    in [0, 255], in the pad's pixel convention. ValueError naming the file otherwise."""
    path = _path_field("background_file", path, (".npy", ".png"))
    try:
        if path.lower().endswith(".npy"):
            raw = np.load(path, allow_pickle=False)
        else:
            import imageio.v3 as iio  # lazily: only PNG backgrounds need it

            raw = iio.imread(path)
    except Exception as exc:
        raise ValueError(f"background_file {path!r} cannot be read: {exc}") from None
    return _rgb_image(f"background_file {path!r}", raw)


def resample_image(image: NDArray[np.float64], rows: int, cols: int) -> NDArray[np.float64]:
    """(H, W, C) image resampled bilinearly to (rows, cols, C), pixel centres aligned (the
    image covers the same rectangle); returned unchanged when it already has that size."""
    h, w = image.shape[:2]
    if (h, w) == (rows, cols):
        return image
    r = (np.arange(rows) + 0.5) * (h / rows) - 0.5
    c = (np.arange(cols) + 0.5) * (w / cols) - 0.5
    rr, cc = np.meshgrid(r, c, indexing="ij")
    return np.stack(
        [
            ndimage.map_coordinates(image[..., k], [rr, cc], order=1, mode="nearest")
            for k in range(image.shape[2])
        ],
        axis=-1,
    )


def smooth_heightmap(
    heightmap_m: NDArray[np.float64], sigma_m: float, pixel_size_m: tuple[float, float]
) -> NDArray[np.float64]:
    """Gaussian blur (std ``sigma_m``) of (..., rows, cols) heightmaps, each image on its own,
    borders extended; ``pixel_size_m`` = (dx, dy), the pitch along columns and rows."""
    if sigma_m <= 0.0:
        return heightmap_m
    dx, dy = pixel_size_m
    sigma = (0.0,) * (heightmap_m.ndim - 2) + (sigma_m / dy, sigma_m / dx)
    return ndimage.gaussian_filter(heightmap_m, sigma, mode="nearest")


def heightmap_gradients(
    heightmap_m: NDArray[np.float64], pixel_size_m: tuple[float, float]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Slopes (gx, gy) = (dh/dx, dh/dy), dimensionless, of (..., rows, cols) heightmaps in the
    pad pixel convention (columns run along +x, rows along -y)."""
    dx, dy = pixel_size_m
    gx = np.gradient(heightmap_m, axis=-1) / dx
    gy = np.gradient(heightmap_m, axis=-2) / -dy  # row 0 is the +y edge
    return gx, gy


def _centres(edges: NDArray[np.float64]) -> NDArray[np.float64]:
    return 0.5 * (edges[1:] + edges[:-1])


def _cell_index(rows: int, cols: int, gr: int, gc: int) -> NDArray[np.intp]:
    a = np.arange(rows) * gr // rows
    b = np.arange(cols) * gc // cols
    return (a[:, None] * gc + b[None, :]).astype(np.intp)


def _fractional_index(
    values: NDArray[np.float64], edges: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Lower bin and weight of the upper one, for linear interpolation between bin centres
    (clamped to the outer ones)."""
    centres = _centres(edges)
    steps = np.diff(centres)
    top = len(centres) - 1.0
    if np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        # Even bins (what fit_calibration writes): arithmetic instead of a search.
        f = np.clip((values - centres[0]) * (1.0 / steps[0]), 0.0, top)
    else:
        f = np.interp(values, centres, np.arange(len(centres), dtype=np.float64))
    low = np.minimum(f.astype(np.intp), len(centres) - 2)
    return low, f - low


@dataclass(frozen=True, eq=False)
class GelCalibration:
    """A measured slope -> colour table (the ``.npz`` format of the module docstring)."""

    gx_edges: NDArray[np.float64]
    gy_edges: NDArray[np.float64]
    offset_rgb: NDArray[np.float64]
    """(Gr, Gc, Bx, By, 3) mean change from the background (grey levels)."""
    background_rgb: NDArray[np.float64] | None = None
    """(H, W, 3) no-contact image of one pad, or None (the spec's background is used)."""
    sample_count: NDArray[np.int64] | None = None
    source: str = field(default="<memory>")
    """Where it came from, for error messages."""

    def __post_init__(self) -> None:
        where = f"calibration_file {self.source!r}"
        edges = {}
        for name in ("gx_edges", "gy_edges"):
            try:
                e = np.asarray(getattr(self, name), dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"{where}: {name} must be an array of numbers") from None
            if e.ndim != 1 or len(e) < 3:
                raise ValueError(
                    f"{where}: {name} must be 1-D with at least 3 edges (2 bins), "
                    f"got shape {e.shape}"
                )
            if not np.isfinite(e).all() or not (np.diff(e) > 0).all():
                raise ValueError(f"{where}: {name} must be finite and strictly increasing")
            edges[name] = e
            object.__setattr__(self, name, e)
        bx, by = len(edges["gx_edges"]) - 1, len(edges["gy_edges"]) - 1
        try:
            t = np.asarray(self.offset_rgb, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: offset_rgb must be an array of numbers") from None
        if t.ndim == 3:
            t = t[None, None]
        if t.ndim != 5 or t.shape[2:] != (bx, by, 3) or t.shape[0] < 1 or t.shape[1] < 1:
            raise ValueError(
                f"{where}: offset_rgb must have shape (Gr, Gc, {bx}, {by}, 3) or ({bx}, {by}, 3) "
                f"(Bx = len(gx_edges) - 1, By = len(gy_edges) - 1), got {np.shape(self.offset_rgb)}"
            )
        if not np.isfinite(t).all() or np.abs(t).max() > 255.0:
            raise ValueError(f"{where}: offset_rgb must hold finite values in [-255, 255]")
        object.__setattr__(self, "offset_rgb", t)
        if self.background_rgb is not None:
            bg = _rgb_image(f"{where}: background_rgb", self.background_rgb)
            object.__setattr__(self, "background_rgb", bg)
        if self.sample_count is not None:
            count = np.asarray(self.sample_count)
            if count.shape != t.shape[:4]:
                raise ValueError(
                    f"{where}: sample_count must have shape {t.shape[:4]}, got {count.shape}"
                )
            object.__setattr__(self, "sample_count", count.astype(np.int64))

    @property
    def cells(self) -> tuple[int, int]:
        """(Gr, Gc): spatial cells along rows and columns."""
        return self.offset_rgb.shape[0], self.offset_rgb.shape[1]

    def cell_index(self, rows: int, cols: int) -> NDArray[np.intp]:
        """(rows, cols) flat cell number (a * Gc + b) of every pixel of a rows x cols image."""
        return _cell_index(rows, cols, *self.cells)

    def lookup(
        self, gx: NDArray[np.float64], gy: NDArray[np.float64], cell: ArrayLike
    ) -> NDArray[np.float64]:
        """(3, *gx.shape) table value at slopes (gx, gy) in cells ``cell`` (flat cell numbers,
        broadcast to gx), bilinear between bin centres."""
        by = self.offset_rgb.shape[3]
        ix, wx = _fractional_index(gx, self.gx_edges)
        iy, wy = _fractional_index(gy, self.gy_edges)
        i00 = (np.broadcast_to(cell, gx.shape) * self.offset_rgb.shape[2] + ix) * by + iy
        i10, i01, i11 = i00 + by, i00 + 1, i00 + by + 1
        w11 = wx * wy
        w10, w01 = wx - w11, wy - w11
        w00 = 1.0 - wx - w01
        # One flat plane per channel: 1-D takes are several times faster than (N, 3) gathers.
        planes = np.moveaxis(self.offset_rgb, -1, 0).reshape(3, -1)
        out = np.empty((3, *gx.shape))
        for k, p in enumerate(planes):
            out[k] = p.take(i00) * w00 + p.take(i10) * w10 + p.take(i01) * w01 + p.take(i11) * w11
        return out

    def save(self, path: str | os.PathLike) -> None:
        """Write the ``.npz`` file (the path must end in ``.npz``)."""
        path = os.fspath(path)
        if not path.lower().endswith(".npz"):
            raise ValueError(f"calibration path must end in .npz, got {path!r}")
        arrays: dict[str, NDArray[Any]] = {"gx_edges": self.gx_edges, "gy_edges": self.gy_edges}
        arrays["offset_rgb"] = self.offset_rgb
        if self.background_rgb is not None:
            arrays["background_rgb"] = self.background_rgb
        if self.sample_count is not None:
            arrays["sample_count"] = self.sample_count
        # numpy's default, named so that (for mypy) **arrays cannot bind to allow_pickle.
        np.savez(path, allow_pickle=True, **arrays)


def load_calibration(path: str | os.PathLike) -> GelCalibration:
    """Read and check a calibration ``.npz``; ValueError naming the file and the array."""
    path = _path_field("calibration_file", path, (".npz",))
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"calibration_file {path!r} is not a readable .npz: {exc}") from None
    for name in CALIBRATION_ARRAYS:
        if name not in arrays:
            raise ValueError(
                f"calibration_file {path!r}: missing array {name!r} (it holds: "
                f"{', '.join(sorted(arrays)) or 'nothing'}; needs {', '.join(CALIBRATION_ARRAYS)})"
            )
    return GelCalibration(
        gx_edges=arrays["gx_edges"],
        gy_edges=arrays["gy_edges"],
        offset_rgb=arrays["offset_rgb"],
        background_rgb=arrays.get("background_rgb"),
        sample_count=arrays.get("sample_count"),
        source=path,
    )


def fit_calibration(
    heightmaps_m: ArrayLike,
    images_rgb: ArrayLike,
    *,
    pixel_size_m: tuple[float, float],
    background_rgb: ArrayLike | None = None,
    blur_sigma_m: float = 0.0,
    gradient_bins: int = 41,
    max_gradient: float = 1.0,
    cells: tuple[int, int] = (1, 1),
) -> GelCalibration:
    """Fit a slope -> colour table from pairs of (known heightmap, sensor image) of one pad.

    Args:
        heightmaps_m: (N, H, W) or (H, W) gel indentation (m) in the pad pixel convention
            (row 0 = +y edge, column 0 = -x edge).
        images_rgb: (N, H, W, 3) or (H, W, 3) the matching images, channels last, grey levels
            in [0, 255], in the same convention (a camera behind the membrane sees it
            mirrored: mirror its frames to match).
        pixel_size_m: (dx, dy) pitch along columns (x) and rows (y), m, each > 0.
        background_rgb: the no-contact image, (3,) or (H, W, 3); None: the per-pixel mean of
            the images where the (blurred) heightmap is 0, and where a pixel is never
            untouched, the mean colour of all untouched pixels.
        blur_sigma_m: Gaussian blur applied to the heightmaps first (m, >= 0): pass the
            sensor's ``gel_blur_sigma_m`` when the heightmaps are the indenter's geometry,
            since the sensor looks the table up with blurred slopes.
        gradient_bins: bins per slope axis (>= 2; odd puts a bin centre at slope 0).
        max_gradient: the bins tile [-max_gradient, max_gradient] evenly (> 0); steeper
            slopes go to the outer bins.
        cells: (Gr, Gc) spatial cells, each >= 1, to let the response vary over the pad.

    Returns:
        The table, with the background used and per-bin sample counts; empty bins take their
        nearest filled bin's value (in the same cell; a cell with no sample takes the table
        pooled over all cells). Save it with :meth:`GelCalibration.save`.
    """
    h = np.asarray(heightmaps_m, dtype=np.float64)
    img = np.asarray(images_rgb, dtype=np.float64)
    if h.ndim == 2:
        h = h[None]
    if img.ndim == 3:
        img = img[None]
    if h.ndim != 3 or h.shape[1] < 2 or h.shape[2] < 2:
        raise ValueError(f"heightmaps_m must have shape (N, H, W) with H, W >= 2, got {h.shape}")
    if img.shape != (*h.shape, 3):
        raise ValueError(
            f"images_rgb must have shape {(*h.shape, 3)} (heightmaps_m's plus 3 channels, "
            f"channels last), got {img.shape}"
        )
    if not np.isfinite(h).all():
        raise ValueError("heightmaps_m must be finite")
    if not np.isfinite(img).all() or img.min() < 0.0 or img.max() > 255.0:
        raise ValueError("images_rgb must hold finite grey levels in [0, 255]")
    dx, dy = (
        require_positive(f"pixel_size_m.{axis}", v)
        for axis, v in zip("xy", require_vector("pixel_size_m", pixel_size_m, 2), strict=True)
    )
    pitch = (dx, dy)
    require_non_negative("blur_sigma_m", blur_sigma_m)
    bins = require_int_range("gradient_bins", gradient_bins, 2, 1000)
    require_positive("max_gradient", max_gradient)
    if len(tuple(cells)) != 2:
        raise ValueError(f"cells must be (rows, cols), got {cells!r}")
    gr, gc = (require_int_range(f"cells[{i}]", v, 1, 64) for i, v in enumerate(cells))

    rows, cols = h.shape[1:]
    h = smooth_heightmap(h, float(blur_sigma_m), pitch)
    gx, gy = heightmap_gradients(h, pitch)

    if background_rgb is None:
        untouched = h == 0.0
        if not untouched.any():
            raise ValueError(
                "background_rgb: no pixel has a zero heightmap to estimate it from; pass the "
                "no-contact image"
            )
        count = untouched.sum(axis=0)
        total = (img * untouched[..., None]).sum(axis=0)
        flat = total.sum(axis=(0, 1)) / count.sum()
        bg = np.where(count[..., None] > 0, total / np.maximum(count, 1)[..., None], flat)
    else:
        b = np.asarray(background_rgb, dtype=np.float64)
        if b.shape == (3,):
            b = np.broadcast_to(b, (rows, cols, 3))
        bg = _rgb_image("background_rgb", b).copy()
        if bg.shape != (rows, cols, 3):
            raise ValueError(
                f"background_rgb must have shape (3,) or {(rows, cols, 3)}, got {b.shape}"
            )

    edges = np.linspace(-max_gradient, max_gradient, bins + 1)
    ix = np.clip(np.searchsorted(edges, gx, side="right") - 1, 0, bins - 1)
    iy = np.clip(np.searchsorted(edges, gy, side="right") - 1, 0, bins - 1)
    cell = np.broadcast_to(_cell_index(rows, cols, gr, gc), h.shape)
    flat_index = ((cell * bins + ix) * bins + iy).ravel()
    size = gr * gc * bins * bins
    delta = (img - bg).reshape(-1, 3)
    # Weighted bincounts are float64 (numpy's stub types every bincount as integer).
    sums = cast(
        "NDArray[np.float64]",
        np.stack(
            [np.bincount(flat_index, delta[:, k], minlength=size) for k in range(3)], axis=-1
        ).reshape(gr * gc, bins, bins, 3),
    )
    counts = np.bincount(flat_index, minlength=size).reshape(gr * gc, bins, bins)

    pooled = _filled_mean(sums.sum(axis=0), counts.sum(axis=0))
    table = np.empty_like(sums)
    for k in range(gr * gc):
        table[k] = pooled if not counts[k].any() else _filled_mean(sums[k], counts[k])
    return GelCalibration(
        gx_edges=edges,
        gy_edges=edges.copy(),
        offset_rgb=np.clip(table, -255.0, 255.0).reshape(gr, gc, bins, bins, 3),
        background_rgb=bg,
        sample_count=counts.reshape(gr, gc, bins, bins),
    )


def _filled_mean(sums: NDArray[np.float64], counts: NDArray[np.int64]) -> NDArray[np.float64]:
    """Per-bin mean of a (Bx, By, 3) sum table; empty bins copy their nearest filled bin."""
    filled = counts > 0
    mean = sums / np.maximum(counts, 1)[..., None]
    if filled.all():
        return mean
    _, (ni, nj) = ndimage.distance_transform_edt(~filled, return_indices=True)
    return mean[ni, nj]
