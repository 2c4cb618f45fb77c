"""Tactile and segmentation sensors: geometry, orientation, noise, renderer agreement, errors."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
import trimesh

import tactile_core.sensing.render as render
from tactile_core.sensing.render import (
    RENDERERS,
    RendererBackend,
    RendererUnavailableError,
    renderer_names,
)
from tactile_core.sensing.render.raster import NumpyCameraRenderer, NumpyTactileRenderer
from tactile_core.sensors import OBJECT_LABEL, ROBOT_LABEL, SegmentationCamera, TactileSensor
from tactile_core.specs import CameraSpec, TactileSensorSpec

SPEC = TactileSensorSpec()  # 20 x 40 mm pad, 128 rows x 64 cols, 3 mm gel
GEL = SPEC.gel_depth_m
RENDERER_KINDS = ("numpy", "pyrender")


@pytest.fixture(scope="module")
def pads() -> dict[str, TactileSensor]:
    sensors = {name: TactileSensor(SPEC, name) for name in RENDERER_KINDS}
    yield sensors
    for s in sensors.values():
        s.close()


@pytest.fixture(scope="module")
def cameras() -> dict[str, SegmentationCamera]:
    cams = {name: SegmentationCamera(CameraSpec(), name) for name in RENDERER_KINDS}
    yield cams
    for c in cams.values():
        c.close()


def quad(z_of_xy, half_x: float = 0.03, half_y: float = 0.05) -> trimesh.Trimesh:
    """Two triangles spanning a rectangle larger than the pad, heights from z_of_xy."""
    xy = np.array([[-half_x, -half_y], [half_x, -half_y], [half_x, half_y], [-half_x, half_y]])
    v = np.column_stack([xy, [z_of_xy(x, y) for x, y in xy]])
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def box(extents, centre) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents)
    m.apply_translation(centre)
    return m


def lying_cylinder(radius: float, length: float, lowest_z: float, x: float = 0.0):
    """Cylinder with its axis along the pad's y and its side at z = lowest_z."""
    m = trimesh.creation.cylinder(radius=radius, height=length, sections=64)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    m.apply_translation([x, 0.0, lowest_z + radius])
    return m


# --------------------------------------------------------------------------------- tactile


@pytest.mark.parametrize("kind", RENDERER_KINDS)
def test_tilted_plane_values_and_orientation(pads, kind):
    sensor = pads[kind]
    z0, gx, gy = 0.0015, 0.05, 0.02  # height grows towards +x and +y
    image = sensor.render([quad(lambda x, y: z0 + gx * x + gy * y)])
    assert image.shape == (128, 64) and image.dtype == np.float32

    x, y = sensor.pixel_centers_m()
    dx, dy = 0.02 / 64, 0.04 / 128
    # Pixel centres tile the pad; row 0 is +y and column 0 is -x.
    assert x[0, 0] == pytest.approx(-0.01 + dx / 2) and y[0, 0] == pytest.approx(0.02 - dy / 2)
    assert x[0, -1] == pytest.approx(0.01 - dx / 2) and y[-1, 0] == pytest.approx(-0.02 + dy / 2)
    expected = np.clip((GEL - (z0 + gx * x + gy * y)) / GEL, 0, 1)
    tol = 1e-6 if kind == "numpy" else 2e-4  # GL: float32 depth buffer, converted back
    np.testing.assert_allclose(image, expected, atol=tol)
    # Nearer (higher value) towards -x and towards -y, i.e. at column 0 and at the last row.
    assert (np.diff(image, axis=1) < 0).all()
    assert (np.diff(image, axis=0) > 0).all()


@pytest.mark.parametrize("kind", RENDERER_KINDS)
def test_corner_contact_lands_in_row0_col0_corner(pads, kind):
    # A small block pressing on the pad's (-x, +y) corner only.
    image = pads[kind].render([box((0.004, 0.004, 0.01), (-0.008, 0.018, 0.005))])
    rows, cols = np.nonzero(image > 0.99)
    assert len(rows) > 0
    assert rows.max() < 16 and cols.max() < 16  # 4 mm of 0.3125 mm pixels from the corner


@pytest.mark.parametrize("kind", RENDERER_KINDS)
def test_sphere_patch_matches_contact_circle(pads, kind):
    radius, lowest = 0.015, 0.0005
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    sphere.apply_translation([0.0, 0.0, radius + lowest])
    image = pads[kind].render([sphere])

    # The gel (z < GEL) cuts the sphere in a circle of radius a.
    a = math.sqrt(radius**2 - (radius + lowest - GEL) ** 2)
    pixel_area = (0.02 / 64) * (0.04 / 128)
    expected_count = math.pi * a**2 / pixel_area
    assert abs((image > 0).sum() - expected_count) / expected_count < 0.03
    # Centred, and values follow the formula over the patch.
    x, y = pads[kind].pixel_centers_m()
    touched = image > 0
    assert abs(x[touched].mean()) < 2e-4 and abs(y[touched].mean()) < 2e-4
    r2 = x**2 + y**2
    inside = r2 < (0.8 * a) ** 2
    expected = np.clip((GEL - (radius + lowest - np.sqrt(radius**2 - r2[inside]))) / GEL, 0, 1)
    np.testing.assert_allclose(image[inside], expected, atol=0.01)
    assert image.max() == pytest.approx((GEL - lowest) / GEL, abs=0.01)


@pytest.mark.parametrize("kind", RENDERER_KINDS)
def test_no_contact_is_zero(pads, kind):
    sensor = pads[kind]
    above = box((0.05, 0.05, 0.01), (0, 0, GEL + 0.006))  # beyond the gel
    behind = box((0.05, 0.05, 0.01), (0, 0, -0.05))  # on the far side of the finger
    beside = box((0.01, 0.01, 0.01), (0.03, 0, 0.0))  # touching, but off the pad
    for meshes in ([], [above], [behind], [beside], [above, behind, beside]):
        image = sensor.render(meshes)
        assert image.shape == (128, 64) and not image.any()


@pytest.mark.parametrize("kind", RENDERER_KINDS)
def test_penetration_gives_one(pads, kind):
    sensor = pads[kind]
    pushed_in = box((0.05, 0.06, 0.02), (0, 0, 0.01 - 0.001))  # bottom face at z = -1 mm
    np.testing.assert_array_equal(sensor.render([pushed_in]), 1.0)
    touching = box((0.05, 0.06, 0.02), (0, 0, 0.01))  # bottom face exactly on the surface
    np.testing.assert_allclose(sensor.render([touching]), 1.0, atol=1e-4)


def test_render_arrays_matches_render_and_accepts_one_mesh(pads):
    mesh = lying_cylinder(0.03, 0.06, 0.001)
    sensor = pads["numpy"]
    a = sensor.render([mesh])
    np.testing.assert_array_equal(a, sensor.render(mesh))
    np.testing.assert_array_equal(a, sensor.render_arrays(mesh.vertices, mesh.faces))
    assert 0.0 < a.max() <= 1.0


def test_render_pair_puts_left_pad_on_the_left(pads):
    mesh = lying_cylinder(0.03, 0.06, 0.0005)
    far = mesh.vertices + [0, 0, 0.05]
    pair = pads["numpy"].render_pair(mesh.vertices, far, mesh.faces)
    assert pair.shape == (128, 128)
    np.testing.assert_array_equal(
        pair[:, :64], pads["numpy"].render_arrays(mesh.vertices, mesh.faces)
    )
    assert pair[:, :64].any() and not pair[:, 64:].any()
    swapped = pads["numpy"].render_pair(far, mesh.vertices, mesh.faces)
    np.testing.assert_array_equal(swapped[:, 64:], pair[:, :64])


def test_noise_is_reproducible_from_rng():
    spec = TactileSensorSpec(noise_std=0.05)
    sensor = TactileSensor(spec, "numpy", seed=7)
    mesh = lying_cylinder(0.03, 0.06, 0.001)
    clean = TactileSensor(SPEC, "numpy").render([mesh])
    a = sensor.render([mesh], rng=np.random.default_rng(3))
    b = sensor.render([mesh], rng=np.random.default_rng(3))
    c = sensor.render([mesh], rng=np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.min() >= 0.0 and a.max() <= 1.0
    assert 0.02 < np.abs(a - clean).mean() < 0.05  # noise of std 0.05, partly clipped away
    # The sensor's own generator, seeded at construction, is reproducible too.
    s1 = TactileSensor(spec, "numpy", seed=11).render([mesh])
    s2 = TactileSensor(spec, "numpy", seed=11).render([mesh])
    np.testing.assert_array_equal(s1, s2)
    # noise_std = 0: deterministic, and rng is not consumed.
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    TactileSensor(SPEC, "numpy").render([mesh], rng=rng)
    assert rng.bit_generator.state == state


def realistic_pad_scene() -> list[trimesh.Trimesh]:
    # A cylinder of radius 3 cm lying with its side at z = 1 mm, and a box face partly
    # pushed into the pad, tilted so its depth varies across the contact.
    cyl = lying_cylinder(0.03, 0.05, 0.001, x=0.004)
    blk = box((0.012, 0.014, 0.01), (0, 0, 0))
    tilt = trimesh.transformations.rotation_matrix(0.15, [1, 1, 0])
    blk.apply_transform(tilt)
    blk.apply_translation([-0.006, -0.013, 0.005 - 0.0012])
    return [cyl, blk]


def test_numpy_and_pyrender_agree_on_tactile(pads):
    assert pads["pyrender"].renderer_name == "pyrender"  # really GL, not a fallback
    scene = realistic_pad_scene()
    a = pads["numpy"].render(scene)
    b = pads["pyrender"].render(scene)
    assert a.max() == 1.0 and (a > 0).mean() > 0.3  # the scene does touch the pad
    diff = np.abs(a - b)
    assert diff.mean() < 0.01
    assert (diff <= 0.02).mean() >= 0.98
    # And through the pair path with the object surface seen by both pads.
    cyl = scene[0]
    pa = pads["numpy"].render_pair(cyl.vertices, cyl.vertices[:, [1, 0, 2]], cyl.faces)
    pb = pads["pyrender"].render_pair(cyl.vertices, cyl.vertices[:, [1, 0, 2]], cyl.faces)
    assert (np.abs(pa - pb) <= 0.02).mean() >= 0.98


def test_pyrender_non_square_pixels_and_independent_contexts():
    # 20 x 40 mm on 40 x 40 pixels: pixels twice as tall as wide (pyrender would rescale its
    # orthographic magnification to the viewport unless told not to).
    spec = TactileSensorSpec(resolution_px=(40, 40))
    scene = realistic_pad_scene()
    a = TactileSensor(spec, "numpy").render(scene)
    gl_a, gl_b = TactileSensor(spec, "pyrender"), TactileSensor(spec, "pyrender")
    assert (np.abs(a - gl_a.render(scene)) <= 0.02).mean() >= 0.98
    # Closing one GL sensor must not break another one in the same process (pyrender's own
    # delete() terminates the shared EGL display).
    gl_a.close()
    gl_a.close()  # idempotent
    assert (np.abs(a - gl_b.render(scene)) <= 0.02).mean() >= 0.98
    gl_b.close()


# ---------------------------------------------------------------------------- segmentation


def camera_scene() -> list[tuple[int, np.ndarray, np.ndarray]]:
    obj = lying_cylinder(0.03, 0.08, 0.0)  # axis along y, on the floor
    obj.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    obj.apply_translation([0, 0, 0.04])
    left = box((0.01, 0.022, 0.07), (-0.036, 0, 0.06))
    right = box((0.01, 0.022, 0.07), (0.036, 0, 0.06))
    palm = box((0.13, 0.03, 0.03), (0, 0, 0.11))
    robot = trimesh.util.concatenate([left, right, palm])
    return [(ROBOT_LABEL, robot.vertices, robot.faces), (OBJECT_LABEL, obj.vertices, obj.faces)]


def test_numpy_and_pyrender_agree_on_segmentation(cameras):
    assert cameras["pyrender"].renderer_name == "pyrender"
    layers = camera_scene()
    a = cameras["numpy"].render(layers)
    b = cameras["pyrender"].render(layers)
    assert a.shape == (128, 128) and a.dtype == np.uint8
    assert set(np.unique(a)) == {0, ROBOT_LABEL, OBJECT_LABEL}
    assert (a == b).mean() >= 0.98
    for label in (ROBOT_LABEL, OBJECT_LABEL):
        na, nb = (a == label).sum(), (b == label).sum()
        assert abs(int(na) - int(nb)) <= 0.05 * na


def test_near_plane_clipping_agrees(cameras):
    # A floor far larger than the view passes behind the camera: its triangles cross the near
    # plane and must be clipped (not dropped, not projected through the camera) by both.
    floor = box((20.0, 20.0, 0.01), (0, 0, -0.005))
    layers = [(3, floor.vertices, floor.faces), *camera_scene()]
    a = cameras["numpy"].render(layers)
    b = cameras["pyrender"].render(layers)
    assert (a == 3).mean() > 0.2 and (a == b).mean() >= 0.98


@pytest.mark.parametrize("kind", RENDERER_KINDS)
def test_box_appears_where_project_says(cameras, kind):
    cam = cameras[kind]
    spec = cam.spec
    target = np.asarray(spec.target_m)
    b = box((0.04, 0.04, 0.04), target)
    image = cam.render([(OBJECT_LABEL, b.vertices, b.faces)])
    uv = cam.project(b.vertices)
    col, row = cam.project(target[None])[0]
    assert (col, row) == pytest.approx((64.0, 64.0))  # the target is the image centre
    assert image[int(row), int(col)] == OBJECT_LABEL
    rows, cols = np.nonzero(image == OBJECT_LABEL)
    # The painted region is the projected box: its extremes are the projected corners.
    assert abs(cols.min() - uv[:, 0].min()) < 1.0 and abs(cols.max() + 1 - uv[:, 0].max()) < 1.0
    assert abs(rows.min() - uv[:, 1].min()) < 1.0 and abs(rows.max() + 1 - uv[:, 1].max()) < 1.0
    # The highest corner (largest world z) is nearest the top of the image (small v).
    assert np.argmin(uv[:, 1]) in np.flatnonzero(
        np.isclose(b.vertices[:, 2], b.vertices[:, 2].max())
    )
    # Projection agrees with intrinsics @ view_matrix.
    h = cam.intrinsics @ (cam.view_matrix[:3, :3] @ b.vertices.T + cam.view_matrix[:3, 3:4])
    np.testing.assert_allclose(uv, (h[:2] / h[2]).T)


@pytest.mark.parametrize("kind", RENDERER_KINDS)
def test_nearest_layer_wins(cameras, kind):
    cam = cameras[kind]
    pos, tgt = np.asarray(cam.spec.position_m), np.asarray(cam.spec.target_m)
    towards_cam = (pos - tgt) / np.linalg.norm(pos - tgt)
    front = box((0.03, 0.03, 0.03), tgt + 0.1 * towards_cam)
    back = box((0.08, 0.08, 0.08), tgt)
    for layers in (
        [(OBJECT_LABEL, back.vertices, back.faces), (ROBOT_LABEL, front.vertices, front.faces)],
        [(ROBOT_LABEL, front.vertices, front.faces), (OBJECT_LABEL, back.vertices, back.faces)],
    ):
        image = cam.render(layers)
        assert image[64, 64] == ROBOT_LABEL  # the front box covers the centre
        assert (image == OBJECT_LABEL).sum() > 0  # the back box shows around it
    assert not cam.render([]).any()


# ------------------------------------------------------------------ renderers and errors


def test_bad_inputs_raise_value_errors_naming_the_argument(pads, cameras):
    sensor, cam = pads["numpy"], cameras["numpy"]
    v = np.zeros((4, 3))
    f = np.array([[0, 1, 2]])
    with pytest.raises(ValueError, match="vertices_pad"):
        sensor.render_arrays(np.zeros((4, 2)), f)
    with pytest.raises(ValueError, match=r"vertices_pad.*finite"):
        sensor.render_arrays(np.array([[0, 0, np.nan]] * 4), f)
    with pytest.raises(ValueError, match="faces"):
        sensor.render_arrays(v, np.array([[0, 1]]))
    with pytest.raises(ValueError, match="faces"):
        sensor.render_arrays(v, np.array([[0, 1, 9]]))
    with pytest.raises(ValueError, match=r"faces.*integer"):
        sensor.render_arrays(v, np.array([[0.0, 1.0, 2.0]]))
    with pytest.raises(ValueError, match="right_vertices_pad"):
        sensor.render_pair(v, np.full((4, 3), np.inf), f)
    with pytest.raises(ValueError, match="same length"):
        sensor.render_pair(v, np.zeros((5, 3)), f)
    with pytest.raises(ValueError, match=r"meshes\[1\]"):
        sensor.render([quad(lambda x, y: 0.0), "not a mesh"])
    with pytest.raises(ValueError, match="rng"):
        sensor.render_arrays(v, f, rng=42)
    with pytest.raises(ValueError, match=r"layers\[0\] vertices"):
        cam.render([(1, np.array([[np.nan, 0, 0]] * 3), f)])
    with pytest.raises(ValueError, match=r"layers\[0\] label"):
        cam.render([(0, v, f)])
    with pytest.raises(ValueError, match=r"layers\[1\]"):
        cam.render([(1, v, f), (2, v)])
    with pytest.raises(ValueError, match="points_world"):
        cam.project(np.zeros(3))
    with pytest.raises(ValueError, match="max_penetration_m"):
        TactileSensor(SPEC, "numpy", max_penetration_m=0.0)
    with pytest.raises(ValueError, match="up"):
        SegmentationCamera(CameraSpec(position_m=(0, 0, 1), target_m=(0, 0, 0)), "numpy")


def test_unknown_renderer_lists_names():
    with pytest.raises(ValueError, match="auto, numpy, pyrender"):
        TactileSensor(SPEC, "vulkan")
    with pytest.raises(ValueError, match="valid names"):
        SegmentationCamera(CameraSpec(), "vulkan")
    assert renderer_names()[:1] == ["auto"] and "numpy" in renderer_names()


def test_user_registered_renderer_is_used():
    class Flat(NumpyTactileRenderer):
        name = "flat"

        def depth(self, vertices, faces):
            return np.zeros((self.view.rows, self.view.cols))  # everything on the surface

    RENDERERS.add("flat", RendererBackend(tactile=Flat, camera=NumpyCameraRenderer))
    try:
        sensor = TactileSensor(SPEC, "flat")
        assert sensor.renderer_name == "flat"
        np.testing.assert_array_equal(sensor.render([]), 1.0)
    finally:
        del RENDERERS._entries["flat"]


def test_auto_falls_back_to_numpy_with_one_warning(monkeypatch):
    def broken(view):
        raise RendererUnavailableError("no GL here")

    monkeypatch.setitem(RENDERERS._entries, "pyrender", RendererBackend(broken, broken))
    monkeypatch.setattr(render, "_gl_failure", None)
    with pytest.warns(RuntimeWarning, match="numpy") as record:
        sensor = TactileSensor(SPEC)
        camera = SegmentationCamera(CameraSpec())
    assert len(record) == 1 and "no GL here" in str(record[0].message)
    assert sensor.renderer_name == "numpy" and camera.renderer_name == "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert TactileSensor(SPEC).renderer_name == "numpy"  # no second warning
    with pytest.raises(RendererUnavailableError, match="no GL here"):
        TactileSensor(SPEC, "pyrender")  # forced: a clear error, no fallback


def test_import_has_no_gl_side_effects():
    code = (
        "import os, sys, tactile_core, tactile_core.sensors, tactile_core.sensing.render;"
        "assert 'pyrender' not in sys.modules and 'OpenGL' not in sys.modules, 'GL imported';"
        "assert 'PYOPENGL_PLATFORM' not in os.environ, 'env var set'"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=60)


def test_broken_gl_platform_forced_error_and_auto_fallback():
    # A GL platform that cannot make a context here: "pyrender" fails clearly, "auto" warns once.
    code = (
        "import warnings\n"
        "from tactile_core.sensing.render import RendererUnavailableError\n"
        "from tactile_core.sensors import TactileSensor\n"
        "from tactile_core.specs import TactileSensorSpec\n"
        "try:\n"
        "    TactileSensor(TactileSensorSpec(), 'pyrender')\n"
        "    raise SystemExit('forced pyrender did not fail')\n"
        "except RendererUnavailableError as exc:\n"
        "    print('FORCED:', exc)\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    names = [TactileSensor(TactileSensorSpec()).renderer_name for _ in range(2)]\n"
        "assert names == ['numpy', 'numpy'], names\n"
        "assert len(w) == 1, [str(x.message) for x in w]\n"
        "print('WARNED:', w[0].message)\n"
    )
    env = dict(os.environ, PYOPENGL_PLATFORM="no-such-platform")
    env.pop("DISPLAY", None)
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, timeout=60, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "FORCED:" in out.stdout and "WARNED:" in out.stdout
