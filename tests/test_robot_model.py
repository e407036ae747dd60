"""The robot's model as Pinocchio reads it (taskstack.robot_model): ModelInfo, frames and their
links, each link's own mass, and the checks, each naming the file and the fault."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from taskstack.errors import TaskError, UnknownNameError
from taskstack.plugins import registry
from taskstack.robot_model import robot_model
from taskstack.robots import RobotDescription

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


@pytest.mark.parametrize("name", ROBOTS)
def test_model_info_frames_and_links_of_every_registered_robot(name):
    """The ModelInfo every backend uses is the Pinocchio dynamics backend's; every link is a
    frame moving with itself, every frame moves with a link; the link masses add up to
    Pinocchio's (the root's and the links fixed to it included)."""
    robot = registry().robots.get_obj(name)
    rigid = robot_model(robot.urdf_path)
    reference = registry().dynamics.get_obj("pinocchio")(robot).model
    info = rigid.model_info(robot.name)
    for attr in ("joint_names", "frame_names", "name"):
        assert getattr(info, attr) == getattr(reference, attr), attr
    for attr in ("position_lower", "position_upper", "velocity_limit", "effort_limit"):
        np.testing.assert_array_equal(getattr(info, attr), getattr(reference, attr))
    assert set(rigid.link_names) <= set(rigid.frame_links)
    assert all(rigid.frame_links[link] == link for link in rigid.link_names)
    assert set(rigid.frame_links.values()) <= set(rigid.link_names)
    assert rigid.frame_links["universe"] == rigid.root == rigid.links[0].name
    model = rigid.pinocchio
    total = sum(float(model.inertias[j].mass) for j in range(model.njoints))
    assert sum(link.mass for link in rigid.links) == pytest.approx(total, rel=1e-12)
    assert robot_model(robot.urdf_path) is rigid  # read once per file version


def test_branched_tree_is_ordered_as_pinocchio_orders_it(tmp_path):
    """Children are visited by joint name, as urdfdom stores them, not in file order; depth first."""
    urdf = tmp_path / "fork.urdf"
    urdf.write_text(fork_urdf())
    rigid = robot_model(urdf)
    assert rigid.info.joint_names == ("a1", "a2", "b1", "b2")
    assert rigid.link_names == ("base", "la1", "la2", "lb1", "lb2", "tip_b")
    assert [(link.parent, link.joint, link.movable) for link in rigid.links[4:]] == [
        ("lb1", "b2", True),
        ("lb2", "tip_b", False),
    ]
    assert rigid.frame_links["a1"] == "la1" and rigid.frame_links["tip_b"] == "tip_b"
    robot = RobotDescription("fork", urdf, "tip_b", np.zeros(4))
    assert (
        rigid.info.frame_names == registry().dynamics.get_obj("pinocchio")(robot).model.frame_names
    )
    assert rigid.name == "fork" and rigid.root == "base"


def test_limits_and_link_masses_as_urdfdom_reads_them(tmp_path):
    urdf = tmp_path / "parts.urdf"
    urdf.write_text(
        """<robot name="parts">
  <link name="base"/>
  <link name="arm"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="spin"><inertial><mass value="2"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="slide"><inertial><origin xyz="0.1 0.2 0"/><mass value="3"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="tool"><inertial><origin xyz="0 0 0.1"/><mass value="0.5"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="flange"/>
  <joint name="j_arm" type="revolute"><parent link="base"/><child link="arm"/>
    <limit effort="5" velocity="2"/></joint>
  <joint name="j_spin" type="revolute"><parent link="arm"/><child link="spin"/>
    <axis xyz="0 0 2"/><limit lower="-1e300" upper="1e301" effort="3" velocity="4"/></joint>
  <joint name="j_slide" type="prismatic"><parent link="spin"/><child link="slide"/>
    <axis xyz="0 1 0"/><limit lower="-1e300" upper="0.5" effort="1e300" velocity="1"/></joint>
  <joint name="j_tool" type="fixed"><parent link="slide"/><child link="tool"/>
    <origin xyz="0 0 0.3" rpy="0.3 0.2 0.1"/></joint>
  <joint name="j_flange" type="fixed"><parent link="tool"/><child link="flange"/></joint>
</robot>
""",
        encoding="utf-8",
    )
    rigid = robot_model(urdf)
    facts = [(link.name, link.mass, link.has_inertia) for link in rigid.links]
    assert facts == [
        ("base", 0.0, False),
        ("arm", 1.0, True),
        ("spin", 2.0, True),
        ("slide", pytest.approx(3.0, rel=1e-12), True),  # its joint's inertia less the tool's
        ("tool", 0.5, False),  # a point mass, on a fixed joint
        ("flange", 0.0, False),
    ]
    info = rigid.info
    assert info.joint_names == ("j_arm", "j_spin", "j_slide")
    # no lower/upper on a revolute joint: 0 (urdfdom's defaults); ≥ 1e300: no bound
    assert info.position_lower.tolist() == [0.0, -math.inf, -math.inf]
    assert info.position_upper.tolist() == [0.0, math.inf, 0.5]
    assert info.effort_limit.tolist() == [5.0, 3.0, math.inf]
    assert rigid.continuous == (False, False, False)
    with pytest.raises(UnknownNameError, match=r"unknown link 'hand'; valid links: 'base', 'arm'"):
        rigid.link("hand")


def test_the_ur5_sources_world_link_has_no_mass():
    from taskstack_robots.example_robot_data import example_robot_data_dir

    source = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    rigid = robot_model(source)
    assert rigid.root == "world" and rigid.link("world").mass == 0.0
    assert rigid.link("base_link").mass == 4.0  # fixed to the world: kept in its joint's frame


_TWO_LINKS = "<link name='a'/><link name='b'/>"
_MASSIVE = (
    "<link name='a'/><link name='b'><inertial><mass value='1'/>"
    "<inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link>"
)
_LIMIT = "<limit lower='-1' upper='1' effort='1' velocity='1'/>"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("<robot name='x'><link", r"Pinocchio cannot read it as a URDF: Error=XML_ERROR"),
        ("<mujoco/>", r"Could not find the 'robot' element"),
        ("<robot name='r'><link name='a'/><link name='a'/></robot>", r"link 'a' is not unique"),
        ("<robot name='r'><link/></robot>", r"No name given for the link"),
        (
            f"<robot name='r'>{_TWO_LINKS}<joint name='j' type='hinge'><parent link='a'/>"
            "<child link='b'/></joint></robot>",
            r"Joint \[j\] has no known type \[hinge\]",
        ),
        (
            f"<robot name='r'>{_TWO_LINKS}<joint name='j' type='fixed'><parent link='a'/>"
            "<child link='c'/></joint></robot>",
            r"child link \[c\] of joint \[j\] not found",
        ),
        (f"<robot name='r'>{_TWO_LINKS}</robot>", r"Two root links found: \[a\] and \[b\]"),
        (
            f"<robot name='r'>{_MASSIVE}<joint name='j' type='revolute'><parent link='a'/>"
            "<child link='b'/><limit lower='low' upper='1'/></joint></robot>",
            r"lower value \(low\) is not a valid float",
        ),
        (
            f"<robot name='r'>{_MASSIVE}<joint name='j' type='revolute'><parent link='a'/>"
            f"<child link='b'/><axis xyz='0 0 0'/>{_LIMIT}</joint></robot>",
            r"joint 'j' has a zero <axis>",
        ),
        (
            f"<robot name='r'>{_MASSIVE}<joint name='j' type='revolute'><parent link='a'/>"
            "<child link='b'/></joint></robot>",
            r"Joint \[j\] is of type REVOLUTE but it does not specify limits",
        ),
        (
            f"<robot name='r'>{_MASSIVE}<joint name='j' type='floating'><parent link='a'/>"
            "<child link='b'/></joint></robot>",
            r"one-DOF joints \(revolute, continuous, prismatic\) and fixed joints.*unsupported "
            r"joints: j \(floating\)",
        ),
        (
            f"<robot name='r'>{_MASSIVE}<joint name='j' type='planar'><parent link='a'/>"
            "<child link='b'/></joint></robot>",
            r"unsupported joints: j \(planar\)",
        ),
        ("<robot><link name='a'/></robot>", r"No name given for the robot"),
    ],
)
def test_errors_name_the_file_and_the_fault(tmp_path, text, message):
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(TaskError, match=r"^robot 'bad': .*bad\.urdf: .*" + message):
        robot_model(path, "robot 'bad'")
    with pytest.raises(TaskError, match=r"^/.*bad\.urdf: .*" + message):  # without a label
        robot_model(path)


def test_an_unreadable_file_is_named(tmp_path):
    with pytest.raises(TaskError, match=r"robot 'x': cannot read the URDF .*none\.urdf: No such"):
        robot_model(tmp_path / "none.urdf", "robot 'x'")


def test_a_rewritten_file_is_read_again(tmp_path):
    path = tmp_path / "one.urdf"
    path.write_text(_one_link(_inertial()))
    first = robot_model(path)
    path.write_text(_one_link(_inertial(mass="2.5")))
    assert robot_model(path).link("arm").mass == 2.5 and first.link("arm").mass == 1.0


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
        (_inertial(mass="nan"), r"Inertial: mass \[nan\] is not a float.*Link \[arm\]"),
        (_inertial(mass="-2"), r"link 'arm' has mass -2 kg; a mass is >= 0"),
        (_inertial(mass="heavy"), r"mass \[heavy\] is not a float"),
        (_inertial(ixx="inf"), r"inertia element ixx is not a valid double"),
        (_inertial(iyz="x"), r"inertia element iyz is not a valid double"),
        (_inertial(ixx="-0.01"), r"link 'arm' has principal moments.*not positive semi-definite"),
        (_inertial(ixy="0.02"), r"principal moments of inertia -0.01, 0.01, 0.03 .*not positive"),
        (_inertial(izz="0.05"), r"breaks the triangle inequality.*repair_inertia=True"),
        ("<inertial/>", r"Inertial element must have a mass element"),
    ],
    ids=["mass NaN", "mass negative", "mass text", "inertia inf", "inertia text", "ixx < 0",
         "indefinite", "triangle", "empty inertial"],
)  # fmt: skip
def test_impossible_inertials_are_refused_naming_the_link(tmp_path, inertial, message):
    """One rule for every backend (Pinocchio accepts what it is given, MuJoCo refuses some of
    it, PyBullet simulates a negative mass; urdfdom drops an <inertial> it cannot parse, which
    Pinocchio would then build without mass)."""
    path = tmp_path / "r.urdf"
    path.write_text(_one_link(inertial))
    with pytest.raises(TaskError, match=message):
        robot_model(path)


def test_possible_inertials_are_taken(tmp_path):
    for k, inertial in enumerate((
        _inertial(ixx="0", iyy="0", izz="0"),  # a point mass
        _inertial(ixx="0.01", iyy="0.01", izz="0.02"),  # a thin disc: izz = ixx + iyy exactly
        _inertial(ixy="0.003", ixz="-0.002", iyz="0.001"),  # rotated principal axes
    )):  # fmt: skip
        path = tmp_path / f"r{k}.urdf"
        path.write_text(_one_link(inertial))
        assert robot_model(path).link("arm").mass == 1.0
    # No mass but an inertia: the joint still moves something (Pinocchio's A is regular).
    path = tmp_path / "spinner.urdf"
    path.write_text(_one_link(_inertial(mass="0")))
    arm = robot_model(path).link("arm")
    assert arm.mass == 0.0 and arm.has_inertia


@pytest.mark.parametrize(
    "inertial", [_inertial(mass="0", ixx="0", iyy="0", izz="0"), ""],
    ids=["mass 0", "no inertial"],
)  # fmt: skip
def test_a_joint_that_moves_no_mass_is_refused_by_name(tmp_path, inertial):
    """One rule for every backend: a movable joint with no mass beyond it would make A singular
    (Pinocchio), be refused (MuJoCo) or get an invented 1 kg (PyBullet)."""
    path = tmp_path / "r.urdf"
    path.write_text(_one_link(inertial))
    with pytest.raises(TaskError, match=r"joint 'j' moves no mass: no link beyond it \(arm\)"):
        robot_model(path)


def test_a_continuous_joint_is_one_unbounded_angle(tmp_path):
    path = tmp_path / "c.urdf"
    path.write_text(
        "<robot name='c'><link name='a'/><link name='b'><inertial><mass value='1'/>"
        "<inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link>"
        "<joint name='j' type='continuous'><parent link='a'/>"
        "<child link='b'/><axis xyz='0 0 1'/><limit effort='5' velocity='2'/></joint></robot>"
    )
    rigid = robot_model(path)
    assert rigid.continuous == (True,) and rigid.pinocchio.nq == 2
    info = rigid.info
    assert info.position_lower[0] == -math.inf and info.position_upper[0] == math.inf
    assert info.effort_limit[0] == 5.0 and info.velocity_limit[0] == 2.0


def test_a_mimic_joint_is_refused_naming_it(tmp_path):
    urdf = tmp_path / "fork.urdf"
    urdf.write_text(fork_urdf(mimic=True))
    with pytest.raises(
        TaskError, match=r"joint 'b2' mimics joint 'a2'.*fixed_joints=\['b2', 'a2'\]"
    ):
        robot_model(urdf)


def test_motion_axes_are_pinocchios(tmp_path):
    """A non-unit axis is Pinocchio's unit one (MuJoCo and PyBullet are given it unit too)."""
    urdf = tmp_path / "fork.urdf"
    urdf.write_text(fork_urdf().replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 3"/>'))
    model = robot_model(urdf).pinocchio
    data = model.joints[2].createData()
    model.joints[2].calc(data, pin.neutral(model))
    np.testing.assert_allclose(np.asarray(data.S).ravel()[3:], [0.0, 0.0, 1.0], atol=1e-15)


def test_a_light_link_under_a_heavy_fixed_one_keeps_its_mass(tmp_path):
    """A link's own mass is its joint's inertia less the links fixed to it: a 10 g link carrying
    a fixed 20 kg one keeps its 10 g (round-off of the subtraction is 1e-16 of 20 kg)."""
    path = tmp_path / "light.urdf"
    path.write_text(
        _one_link(_inertial(mass="0.01", ixx="1e-6", iyy="1e-6", izz="1e-6")).replace(
            "</robot>",
            "<link name='weight'>" + _inertial(mass="20", ixx="0.2", iyy="0.2", izz="0.2")
            + "</link><joint name='w' type='fixed'><parent link='arm'/><child link='weight'/>"
            "<origin xyz='0.3 0 0'/></joint></robot>",
        )
    )  # fmt: skip
    rigid = robot_model(path)
    assert rigid.link("arm").mass == pytest.approx(0.01, rel=1e-9)
    assert rigid.link("arm").has_inertia and rigid.link("weight").mass == 20.0


def test_reading_from_threads_leaves_the_standard_error_alone(tmp_path):
    """The C++ diagnostics are captured on the process's file descriptor 2, one read at a time."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    before = os.fstat(2)
    paths = []
    for k in range(24):
        path = tmp_path / f"r{k}.urdf"
        path.write_text(_one_link(_inertial(mass=str(1 + k))))
        paths.append(path)
    with ThreadPoolExecutor(4) as pool:
        masses = list(pool.map(lambda p: robot_model(p).link("arm").mass, paths))
    assert masses == [1.0 + k for k in range(24)]
    after = os.fstat(2)
    assert (after.st_ino, after.st_dev) == (before.st_ino, before.st_dev)
