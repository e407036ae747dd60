"""The core URDF reader: Pinocchio's joint order, links and joints as urdfdom reads them, mesh files,
and errors that name the file."""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import taskstack.urdf
from taskstack.errors import TaskError
from taskstack.plugins import registry
from taskstack.robots import RobotDescription
from taskstack.urdf import UrdfJoint, parse_urdf, read_urdf, read_urdf_text, resolve_mesh

ROBOTS = sorted(registry().robots)


def fork_urdf(mimic: bool = False) -> str:
    """A base with two two-link branches; branch ``b`` comes first in the file, ``a`` sorts first.
    ``mimic=True``: joint ``b2`` mimics ``a2`` (refused by the reader: fix it to load it)."""

    def link(name: str) -> str:
        return (
            f'<link name="{name}"><inertial><origin xyz="0 0 0.1"/><mass value="1"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial></link>'
        )

    def joint(name: str, parent: str, child: str, xyz: str, axis: str, extra: str = "") -> str:
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="0.1 0.2 0.3"/><axis xyz="{axis}"/>'
            f'<limit lower="-2" upper="2" effort="10" velocity="3"/>{extra}</joint>'
        )

    parts = [link(n) for n in ("base", "lb1", "lb2", "la1", "la2", "tip_b")]
    parts += [
        joint("b1", "base", "lb1", "0 0.2 0.1", "1 0 0"),
        joint("b2", "lb1", "lb2", "0 0 0.2", "0 1 0", '<mimic joint="a2"/>' if mimic else ""),
        '<joint name="tip_b" type="fixed"><parent link="lb2"/><child link="tip_b"/>'
        '<origin xyz="0 0 0.2"/></joint>',
        joint("a1", "base", "la1", "0 -0.2 0.1", "0 1 0"),
        joint("a2", "la1", "la2", "0 0 0.2", "0 0 1"),
    ]
    return '<robot name="fork">' + "".join(parts) + "</robot>"


def _pinocchio_axes(model: pin.Model) -> list[np.ndarray]:
    """Per one-DOF joint, its axis from the motion subspace S = [linear; angular]."""
    axes = []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        data = joint.createData()
        joint.calc(data, pin.neutral(model))
        s = np.asarray(data.S).ravel()
        axes.append(s[3:] if np.linalg.norm(s[3:]) > 0 else s[:3])
    return axes


@pytest.mark.parametrize("name", ROBOTS)
def test_joint_order_frames_limits_and_axes_are_pinocchios(name):
    """For every registered robot: q's order, frame names, limits and axes, read without Pinocchio,
    are Pinocchio's."""
    robot = registry().robots.get_obj(name)
    tree = read_urdf(robot.urdf_path)
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    assert tree.joint_names == tuple(model.names[j] for j in range(1, model.njoints))
    reference = registry().dynamics.get_obj("pinocchio")(robot).model
    assert tuple(tree.frames()) == reference.frame_names
    lower, upper = [j.lower for j in tree.movable], [j.upper for j in tree.movable]
    np.testing.assert_array_equal(lower, reference.position_lower)
    np.testing.assert_array_equal(upper, reference.position_upper)
    np.testing.assert_array_equal([j.effort for j in tree.movable], reference.effort_limit)
    np.testing.assert_array_equal([j.velocity for j in tree.movable], reference.velocity_limit)
    for joint, axis in zip(tree.movable, _pinocchio_axes(model), strict=True):
        ours = np.array(joint.axis) / np.linalg.norm(joint.axis)
        np.testing.assert_allclose(ours, axis, atol=1e-12, err_msg=joint.name)
    assert tree.path == robot.urdf_path and tree.link(tree.root).name == tree.root
    assert set(tree.link_names) <= set(tree.frames())


def test_branched_tree_is_ordered_as_pinocchio_orders_it(tmp_path):
    """Children are visited by joint name, as urdfdom stores them, not in file order; depth first."""
    urdf = tmp_path / "fork.urdf"
    urdf.write_text(fork_urdf())
    tree = read_urdf(urdf)
    model = pin.buildModelFromUrdf(str(urdf))
    assert tree.joint_names == ("a1", "a2", "b1", "b2")
    assert tree.joint_names == tuple(model.names[j] for j in range(1, model.njoints))
    assert [j.name for j in tree.joints] == ["a1", "a2", "b1", "b2", "tip_b"]
    assert tree.link_names == ("base", "la1", "la2", "lb1", "lb2", "tip_b")
    robot = RobotDescription("fork", urdf, "tip_b", np.zeros(4))
    assert tuple(tree.frames()) == registry().dynamics.get_obj("pinocchio")(robot).model.frame_names
    assert tree.name == "fork" and tree.root == "base"


def test_links_joints_and_limits_as_urdfdom_reads_them(tmp_path):
    urdf = tmp_path / "parts.urdf"
    urdf.write_text(
        """<robot name="parts">
  <link name="base"/>
  <link name="arm"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="spin"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="slide"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="tool"/>
  <joint name="j_arm" type="revolute"><parent link="base"/><child link="arm"/>
    <limit effort="5" velocity="2"/></joint>
  <joint name="j_spin" type="revolute"><parent link="arm"/><child link="spin"/>
    <axis xyz="0 0 2"/><limit lower="-1e300" upper="1e301" effort="3" velocity="4"/></joint>
  <joint name="j_slide" type="prismatic"><parent link="spin"/><child link="slide"/>
    <axis xyz="0 1 0"/><limit lower="-1e300" upper="0.5" effort="1e300" velocity="1"/></joint>
  <joint name="j_tool" type="fixed"><parent link="slide"/><child link="tool"/></joint>
</robot>
""",
        encoding="utf-8",
    )
    tree = read_urdf(urdf)
    assert [(link.name, link.has_inertial) for link in tree.links] == [
        ("base", False),
        ("arm", True),
        ("spin", True),
        ("slide", True),
        ("tool", False),
    ]
    joints = {joint.name: joint for joint in tree.joints}
    # no axis: (1, 0, 0); no lower/upper on a revolute joint: 0 (urdfdom's defaults)
    assert joints["j_arm"] == UrdfJoint(
        "j_arm", "revolute", "base", "arm", (1.0, 0.0, 0.0), 0, 0, 5, 2
    )
    assert joints["j_spin"].axis == (0.0, 0.0, 2.0)  # as written
    assert (joints["j_spin"].lower, joints["j_spin"].upper) == (-math.inf, math.inf)  # ≥ 1e300
    assert (joints["j_slide"].lower, joints["j_slide"].upper) == (-math.inf, 0.5)
    assert joints["j_slide"].effort == math.inf
    assert not joints["j_tool"].movable and joints["j_tool"].effort == math.inf
    assert tree.joint_names == ("j_arm", "j_spin", "j_slide")
    # the same limits as Pinocchio's model of the file
    info = registry().dynamics.get_obj("pinocchio")(RobotDescription("p", urdf, "tool", [0] * 3))
    np.testing.assert_array_equal([j.lower for j in tree.movable], info.model.position_lower)
    np.testing.assert_array_equal([j.upper for j in tree.movable], info.model.position_upper)
    np.testing.assert_array_equal([j.effort for j in tree.movable], info.model.effort_limit)
    with pytest.raises(TaskError, match=r"parts\.urdf: no link 'hand'; links: base, arm"):
        tree.link("hand")


def test_ur5_source_world_link_has_no_inertial():
    from taskstack_robots.example_robot_data import example_robot_data_dir

    source = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    tree = read_urdf(source)
    assert [link.name for link in tree.links if not link.has_inertial] == ["world"]
    assert tree.root == "world"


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


_TWO_LINKS = "<link name='a'/><link name='b'/>"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("<robot name='x'><link", r"is not well-formed XML"),
        ("<mujoco/>", r"is not a URDF \(root element <mujoco>, not <robot>\)"),
        ("<robot><link name='a'/><link name='a'/></robot>", r"two links named 'a'"),
        ("<robot><link/></robot>", r"a <link> without a name"),
        (
            f"<robot>{_TWO_LINKS}<joint name='j' type='hinge'><parent link='a'/>"
            "<child link='b'/></joint></robot>",
            r"joint 'j' has type 'hinge'; valid URDF types: revolute, continuous, prismatic, fixed",
        ),
        (
            f"<robot>{_TWO_LINKS}<joint name='j' type='fixed'><parent link='a'/>"
            "<child link='c'/></joint></robot>",
            r"joint 'j' has child link 'c', which is not a link; links: a, b",
        ),
        (f"<robot>{_TWO_LINKS}</robot>", r"exactly one root link .* found \['a', 'b'\]"),
        (
            "<robot><link name='a'/><link name='b'/><link name='c'/>"
            "<joint name='j1' type='fixed'><parent link='a'/><child link='c'/></joint>"
            "<joint name='j2' type='fixed'><parent link='b'/><child link='c'/></joint></robot>",
            r"link 'c' is the child of two joints \('j1' and 'j2'\); a URDF must be a tree",
        ),
        (
            "<robot><link name='a'/><link name='b'/><link name='c'/>"
            "<joint name='j1' type='fixed'><parent link='b'/><child link='c'/></joint>"
            "<joint name='j2' type='fixed'><parent link='c'/><child link='b'/></joint></robot>",
            r"links not connected to the root 'a': \['b', 'c'\]",
        ),
        (
            f"<robot>{_TWO_LINKS}<joint name='j' type='revolute'><parent link='a'/>"
            "<child link='b'/><limit lower='low' upper='1'/></joint></robot>",
            r"joint 'j' has <limit lower='low'>, not a number",
        ),
        (
            f"<robot>{_TWO_LINKS}<joint name='j' type='revolute'><parent link='a'/>"
            "<child link='b'/><axis xyz='0 0 0'/></joint></robot>",
            r"joint 'j' has <axis xyz='0 0 0'>; an axis is three finite numbers, not all zero",
        ),
        (
            f"<robot>{_TWO_LINKS}<joint name='j' type='floating'><parent link='a'/>"
            "<child link='b'/></joint></robot>",
            r"one-DOF joints \(revolute, continuous, prismatic\) and fixed joints.*unsupported "
            r"joints: j \(floating\)",
        ),
        (
            f"<robot>{_TWO_LINKS}<joint name='j' type='planar'><parent link='a'/>"
            "<child link='b'/></joint></robot>",
            r"unsupported joints: j \(planar\)",
        ),
    ],
)
def test_errors_name_the_file_and_the_fault(tmp_path, text, message):
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(TaskError, match=r"^robot 'bad': .*bad\.urdf.*" + message):
        read_urdf(path, "robot 'bad'")
    with pytest.raises(TaskError, match=r"^/.*bad\.urdf.*" + message):  # without a label
        parse_urdf(text, path)


def test_unreadable_file(tmp_path):
    with pytest.raises(TaskError, match=r"robot 'x': cannot read the URDF .*none\.urdf: No such"):
        read_urdf(tmp_path / "none.urdf", "robot 'x'")
    (tmp_path / "latin.urdf").write_bytes(b"<robot name='\xe9'/>")
    with pytest.raises(TaskError, match=r"cannot read the URDF .*latin\.urdf"):
        read_urdf_text(tmp_path / "latin.urdf")


def test_reader_imports_no_engine():
    """Core taskstack reads URDFs with the standard library (and its own errors) only."""
    tree = ast.parse(Path(taskstack.urdf.__file__).read_text(encoding="utf-8"))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
    assert imported <= {
        "__future__",
        "math",
        "xml.etree.ElementTree",
        "xml",
        "collections.abc",
        "dataclasses",
        "pathlib",
        "urllib.parse",
        "hashlib",
        "os",
        "tempfile",
        "taskstack.errors",
    }, imported


def test_pinocchio_backend_refuses_another_joint_order(monkeypatch, arm6):
    """Every backend takes q's order from this reader; the Pinocchio backend checks that
    Pinocchio agrees (a Pinocchio that ordered joints otherwise would be refused, not misread)."""
    import taskstack_pinocchio.model as pin_model

    def reversed_order(path, label=""):
        tree = read_urdf(path, label)
        return dataclasses.replace(tree, movable=tree.movable[::-1])

    monkeypatch.setattr(pin_model, "read_urdf", reversed_order)
    with pytest.raises(TaskError, match=r"robot 'arm6': Pinocchio .* orders the joints of .*arm6"):
        registry().dynamics.get_obj("pinocchio")(arm6)


def _one_link(inertial: str) -> str:
    return (
        '<robot name="r"><link name="base"/><link name="arm">' + inertial + "</link>"
        '<joint name="j" type="revolute"><parent link="base"/><child link="arm"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )


def _inertial(mass: str = "1", **inertia: str) -> str:
    values = {"ixx": "0.01", "ixy": "0", "ixz": "0", "iyy": "0.01", "iyz": "0", "izz": "0.01"}
    values.update(inertia)
    attributes = " ".join(f'{k}="{v}"' for k, v in values.items())
    return f'<inertial><mass value="{mass}"/><inertia {attributes}/></inertial>'


@pytest.mark.parametrize(
    ("inertial", "message"),
    [
        (_inertial(mass="nan"), r"link 'arm' has <mass value='nan'>; a mass is a finite number"),
        (_inertial(mass="-2"), r"link 'arm' has <mass value='-2'>"),
        (_inertial(mass="heavy"), r"<mass value='heavy'>"),
        (_inertial(ixx="inf"), r"link 'arm' has <inertia .*>; not finite numbers"),
        (_inertial(iyz="x"), r"not finite numbers"),
        (_inertial(ixx="-0.01"), r"is not positive semi-definite"),
        (_inertial(ixy="0.02"), r"principal moments -0.01, 0.01, 0.03 .*not positive semi"),
        (_inertial(izz="0.05"), r"breaks the triangle inequality"),
    ],
    ids=["mass NaN", "mass negative", "mass text", "inertia inf", "inertia text", "ixx < 0",
         "indefinite", "triangle"],
)  # fmt: skip
def test_impossible_inertials_are_refused_naming_the_link(tmp_path, inertial, message):
    with pytest.raises(TaskError, match=message):
        parse_urdf(_one_link(inertial), tmp_path / "r.urdf")


def test_possible_inertials_are_taken(tmp_path):
    for inertial in (
        _inertial(ixx="0", iyy="0", izz="0"),  # a point mass
        _inertial(ixx="0.01", iyy="0.01", izz="0.02"),  # a thin disc: izz = ixx + iyy exactly
        _inertial(ixy="0.003", ixz="-0.002", iyz="0.001"),  # rotated principal axes
    ):
        tree = parse_urdf(_one_link(inertial), tmp_path / "r.urdf")
        arm = {link.name: link for link in tree.links}["arm"]
        assert arm.has_inertial and arm.mass == 1.0
    # No mass but an inertia: the joint still moves something (Pinocchio's A is regular).
    tree = parse_urdf(_one_link(_inertial(mass="0")), tmp_path / "r.urdf")
    assert {link.name: link for link in tree.links}["arm"].has_inertia


@pytest.mark.parametrize(
    "inertial", [_inertial(mass="0", ixx="0", iyy="0", izz="0"), "<inertial/>", ""],
    ids=["mass 0", "empty inertial", "no inertial"],
)  # fmt: skip
def test_a_joint_that_moves_no_mass_is_refused_by_name(tmp_path, inertial):
    """One rule for every backend: a movable joint with no mass beyond it would make A singular
    (Pinocchio), be refused (MuJoCo) or get an invented 1 kg (PyBullet)."""
    with pytest.raises(TaskError, match=r"joint 'j' moves no mass: no link beyond it \(arm\)"):
        parse_urdf(_one_link(inertial), tmp_path / "r.urdf")


def test_principal_moments_closed_form():
    rng = np.random.default_rng(0)
    for _ in range(200):
        X = rng.normal(size=(3, 3))
        tensor = X @ X.T * rng.uniform(1e-4, 10.0)
        got = taskstack.urdf._symmetric_eigenvalues(
            tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]
        )
        np.testing.assert_allclose(got, np.linalg.eigvalsh(tensor), rtol=1e-9, atol=1e-12)


def test_a_continuous_joint_is_one_unbounded_angle(tmp_path):
    path = tmp_path / "c.urdf"
    path.write_text(
        "<robot name='c'><link name='a'/><link name='b'><inertial><mass value='1'/>"
        "<inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link>"
        "<joint name='j' type='continuous'><parent link='a'/>"
        "<child link='b'/><axis xyz='0 0 1'/><limit effort='5' velocity='2'/></joint></robot>"
    )
    from taskstack.urdf import read_urdf

    joint = read_urdf(path).movable[0]
    assert joint.type == "continuous" and joint.movable
    assert joint.lower == -math.inf and joint.upper == math.inf
    assert joint.effort == 5.0 and joint.velocity == 2.0


def test_a_mimic_joint_is_refused_naming_it(tmp_path):
    urdf = tmp_path / "fork.urdf"
    urdf.write_text(fork_urdf(mimic=True))
    with pytest.raises(TaskError, match=r"joint 'b2' mimics joint 'a2'.*fixed_joints=\['b2'"):
        read_urdf(urdf)
