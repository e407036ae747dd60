"""URDF files as files (taskstack.urdf): their text, mesh files resolved as Pinocchio resolves
them, and edited copies; the model is Pinocchio's (tests/test_robot_model.py)."""

from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import taskstack.urdf
from taskstack.errors import TaskError
from taskstack.urdf import read_urdf_text, resolve_mesh, write_variant


def test_mesh_resolution(tmp_path):
    urdf = tmp_path / "robot" / "urdf" / "r.urdf"
    (tmp_path / "robot" / "urdf" / "meshes").mkdir(parents=True)
    urdf.write_text("<robot name='r'><link name='a'/></robot>")
    near = tmp_path / "robot" / "urdf" / "meshes" / "part.stl"
    near.write_bytes(b"solid\n")
    first, second = tmp_path / "share_a", tmp_path / "share_b"
    (second / "pkg" / "meshes").mkdir(parents=True)
    (first / "pkg").mkdir(parents=True)
    in_package = second / "pkg" / "meshes" / "link.stl"
    in_package.write_bytes(b"solid\n")
    spaced = tmp_path / "with space.stl"
    spaced.write_bytes(b"solid\n")

    # package:// against the package directories, the first that has the file
    found = resolve_mesh("package://pkg/meshes/link.stl", urdf, (first, second))
    assert found == in_package.resolve()
    # relative to the URDF's folder, absolute as is, file:// with escapes decoded
    assert resolve_mesh("meshes/part.stl", urdf) == near.resolve()
    assert resolve_mesh(str(near), urdf) == near.resolve()
    assert resolve_mesh("file://" + str(spaced).replace(" ", "%20"), urdf) == spaced.resolve()
    assert resolve_mesh(f"file://{near}", urdf) == near.resolve()

    with pytest.raises(
        TaskError,
        match=r"robot 'r': mesh 'package://pkg/gone\.stl' of .*r\.urdf not found; looked at "
        r".*share_a/pkg/gone\.stl, .*share_b/pkg/gone\.stl",
    ):
        resolve_mesh("package://pkg/gone.stl", urdf, (first, second), "robot 'r'")
    with pytest.raises(TaskError, match=r"of .*r\.urdf not found: no package directories"):
        resolve_mesh("package://pkg/meshes/link.stl", urdf)
    with pytest.raises(
        TaskError,
        match=r"mesh 'meshes/gone\.stl' of .*r\.urdf not found; looked "
        r"at .*robot/urdf/meshes/gone\.stl",
    ):
        resolve_mesh("meshes/gone.stl", urdf)


def test_unreadable_file(tmp_path):
    with pytest.raises(TaskError, match=r"robot 'x': cannot read the URDF .*none\.urdf: No such"):
        read_urdf_text(tmp_path / "none.urdf", "robot 'x'")
    (tmp_path / "latin.urdf").write_bytes(b"<robot name='\xe9'/>")
    with pytest.raises(TaskError, match=r"cannot read the URDF .*latin\.urdf"):
        read_urdf_text(tmp_path / "latin.urdf")


def test_an_edited_copy_points_at_the_original_meshes_and_is_written_once(tmp_path):
    """write_variant: mesh filenames made absolute (the copy lives elsewhere), one file per
    text (named by its hash), rewritten only when it differs."""
    urdf = tmp_path / "r.urdf"
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "part.stl").write_bytes(b"solid\n")
    urdf.write_text(
        "<robot name='r'><link name='a'><visual><geometry><mesh filename='meshes/part.stl'/>"
        "</geometry></visual></link></robot>"
    )
    copy = write_variant("r", urdf, ET.fromstring(urdf.read_text()))
    assert copy != urdf and copy.is_file()
    mesh = ET.parse(copy).getroot().find("link/visual/geometry/mesh")
    assert mesh is not None and mesh.get("filename") == str(tmp_path / "meshes" / "part.stl")
    stamp = copy.stat().st_mtime_ns
    assert write_variant("r", urdf, ET.fromstring(urdf.read_text())) == copy
    assert copy.stat().st_mtime_ns == stamp  # the same text: not rewritten


def test_reader_imports_no_engine():
    """These file utilities use the standard library (and taskstack's errors) only."""
    tree = ast.parse(Path(taskstack.urdf.__file__).read_text(encoding="utf-8"))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
    assert imported <= {
        "__future__",
        "xml.etree.ElementTree",
        "xml",
        "collections.abc",
        "pathlib",
        "typing",
        "urllib.parse",
        "hashlib",
        "os",
        "tempfile",
        "taskstack.errors",
    }, imported
