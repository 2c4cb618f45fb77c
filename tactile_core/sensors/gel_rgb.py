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

import math
import os
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, cast

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from ..backend import BackendState
from ..validation import (
    require_int_range,
    require_non_negative,
    require_positive,
    require_range,
    require_vector,
)
from .base import PAD_ATTACHMENTS, SensorBase, SensorContext, SensorSpec, register_sensor
from .gel_depth import GelPadSpec, image_side_px, pad_depths_m, pad_penetration
from .tactile import TactileSensor

MAX_LIGHTS = 16
MAX_LIGHT_LEVEL = 1000.0
"""Upper bound of a light colour channel (grey levels at normal incidence): bright lights at
grazing angles need more than 255 to give a visible change."""
CALIBRATION_ARRAYS: tuple[str, ...] = ("gx_edges", "gy_edges", "offset_rgb")
"""Arrays a calibration file must hold (``background_rgb`` and ``sample_count`` are optional)."""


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
