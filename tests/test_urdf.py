"""The one URDF reader: what the placement code and the engines read through it (mesh paths
of every form, empty meshes refused, joint limits, physics-only copies), and that no other
library module parses XML."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tactile_core.scene.urdf import (
    link_geometry_points,
    urdf_joint_limits,
    write_urdf_without_visuals,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
# The library's packages (benchmarks are tools on top of it, not robot-file readers).
LIBRARY = ("tactile_registry", "tactile_core", "backends", "agents", "encoders", "benchmarks")
XML_PARSERS = re.compile(r"^\s*(?:import|from)\s+(?:xml\b|lxml\b|defusedxml\b)", re.MULTILINE)

URDF = """<robot name="r">
  <link name="base">
    <visual><geometry><box size="1 1 1"/></geometry></visual>
    <collision><origin xyz="0 0 0.5"/><geometry><mesh filename="{mesh}" scale="2"/></geometry>
    </collision>
  </link>
  <link name="finger"><visual><geometry><sphere radius="0.1"/></geometry></visual></link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="finger"/>
    <limit lower="0" upper="0.04" effort="20"/></joint>
  <joint name="fixed" type="fixed"><parent link="finger"/><child link="tip"/></joint>
  <link name="tip"/>
</robot>
"""


def _robot(tmp_path: Path, mesh: str) -> Path:
    package = tmp_path / "pkg" / "meshes"
    package.mkdir(parents=True)
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(package / "cube.obj")
    (package / "empty.obj").write_text("# no faces\n")
    file = tmp_path / "pkg" / "urdf" / "robot.urdf"
    file.parent.mkdir()
    file.write_text(URDF.format(mesh=mesh))
    return file


def test_only_the_urdf_reader_parses_xml() -> None:
    parsers = sorted(
        str(path.relative_to(REPO_ROOT))
        for package in LIBRARY
        for path in (REPO_ROOT / package).rglob("*.py")
        if XML_PARSERS.search(path.read_text(encoding="utf-8"))
    )
    assert parsers == ["tactile_core/scene/urdf.py"]


@pytest.mark.parametrize("mesh", ["package://pkg/meshes/cube.obj", "../meshes/cube.obj"])
def test_geometry_points_read_collision_meshes_of_every_path_form(
    tmp_path: Path, mesh: str
) -> None:
    file = _robot(tmp_path, mesh)
    ((origin, points),) = link_geometry_points(file, "base")  # collision before visual
    np.testing.assert_array_equal(origin[:3, 3], [0.0, 0.0, 0.5])
    np.testing.assert_allclose(np.ptp(points, axis=0), [2.0, 2.0, 2.0])  # scale="2"
    ((_, poles),) = link_geometry_points(file, "finger")  # no collision: the visual
    assert np.abs(poles).max() == pytest.approx(0.1) and len(poles) == 6
    assert link_geometry_points(file, "tip") == () == link_geometry_points(file, "nope")


def test_geometry_points_refuse_an_empty_or_missing_mesh(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"empty\.obj.*holds no triangles"):
        link_geometry_points(_robot(tmp_path / "a", "package://pkg/meshes/empty.obj"), "base")
    with pytest.raises(ValueError, match=r"gone\.obj.*collision of link 'base'.*does not exist"):
        link_geometry_points(_robot(tmp_path / "b", "package://pkg/meshes/gone.obj"), "base")


def test_joint_limits_and_a_physics_only_copy(tmp_path: Path) -> None:
    file = _robot(tmp_path, "../meshes/cube.obj")
    limits = urdf_joint_limits(file)
    assert list(limits) == ["slide", "fixed"]
    assert limits["slide"]["upper"] == 0.04 and limits["slide"]["effort"] == 20.0
    assert math.isnan(limits["slide"]["velocity"]) and math.isnan(limits["fixed"]["lower"])
    out_dir = tmp_path / "copy"
    out_dir.mkdir()
    copy = write_urdf_without_visuals(file, out_dir)
    assert copy == out_dir / "robot.urdf"
    root = ET.parse(copy).getroot()
    assert not list(root.iter("visual"))
    (mesh,) = root.iter("mesh")
    assert Path(mesh.get("filename", "")) == (file.parent / "../meshes/cube.obj").resolve()
    with pytest.raises(ValueError, match=r"cannot be read as URDF"):
        urdf_joint_limits(tmp_path / "missing.urdf")
