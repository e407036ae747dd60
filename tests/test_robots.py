"""Shipped robot descriptions: loadable by name, complete inertials, regenerable."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import site
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from taskstack import plugins, robots
from taskstack.errors import MissingDependencyError, RegistryError, TaskError, UnknownNameError
from taskstack.plugins import build_registry, registry
from taskstack_robots import example_robot_data as erd
from taskstack_robots import plugin as robots_plugin


def test_load_by_name(arm6):
    assert robots.load("arm6") is arm6
    assert "arm6" in robots.names()
    assert arm6.urdf_path.is_absolute() and arm6.tool_frame == "tool0"
    with pytest.raises(ValueError, match="read-only"):
        arm6.home_q[0] = 1.0
    with pytest.raises(UnknownNameError, match="valid robots: 'arm6'"):
        robots.load("roman")


def test_every_link_has_an_explicit_inertial(arm6):
    root = ET.parse(arm6.urdf_path).getroot()
    masses = {}
    for link in root.iter("link"):
        inertial = link.find("inertial")
        assert inertial is not None, f"link {link.get('name')} has no <inertial>"
        masses[link.get("name")] = float(inertial.find("mass").get("value"))
        assert (
            link.find("visual/geometry/mesh") is None
            and link.find("collision/geometry/mesh") is None
        )
    assert masses["tool0"] == 0.0
    assert root.find("mujoco") is None  # no simulator settings: each backend sets its engine up
    moving = sum(m for name, m in masses.items() if name != "base_link")
    assert 10.0 < moving < 25.0
    efforts = [
        float(j.find("limit").get("effort"))
        for j in root.iter("joint")
        if j.get("type") == "revolute"
    ]
    assert efforts == [150, 150, 80, 30, 30, 15]


def test_urdf_is_what_the_generator_writes(arm6):
    path = arm6.urdf_path.parent / "generate_arm6.py"
    spec = importlib.util.spec_from_file_location("generate_arm6", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["generate_arm6"] = module  # dataclasses look their module up
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules["generate_arm6"]
    assert module.urdf() == arm6.urdf_path.read_text(encoding="utf-8")


def test_description_validation(tmp_path):
    with pytest.raises(TaskError, match="URDF not found"):
        robots.RobotDescription("x", tmp_path / "none.urdf", "tool0", np.zeros(6))


# --- UR5 and Panda from example-robot-data ------------------------------------------------------

PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
UR5_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


def _floats(text):
    return [float(v) for v in text.split()]


def _source(name):
    base = erd.example_robot_data_dir()
    if name == "ur5":
        return base / "ur_description" / "urdf" / "ur5_robot.urdf"
    return base / "panda_description" / "urdf" / "panda.urdf"


@pytest.mark.parametrize(
    ("name", "tool_frame", "joints"),
    [("ur5", "tool0", UR5_JOINTS), ("panda", "panda_hand_tcp", PANDA_JOINTS)],
)
def test_example_robot_data_robots_load_by_name(name, tool_frame, joints):
    desc = robots.load(name)
    assert name in robots.names() and desc.name == name and desc.summary
    assert desc.urdf_path.is_absolute() and desc.tool_frame == tool_frame
    model = registry().dynamics.get_obj("pinocchio")(desc).model
    assert model.joint_names == joints and desc.home_q.shape == (len(joints),)
    assert tool_frame in model.frame_names
    with pytest.raises(ValueError, match="read-only"):
        desc.home_q[0] = 1.0


def test_the_shipped_ur5_and_panda_are_example_robot_datas_files():
    """Loaded by path like any arm: the UR5 is the package's file itself, the Panda a copy with
    its fingers fixed; both with the package's SRDF; meshes resolve through package://."""
    ur5, panda = robots.load("ur5"), robots.load("panda")
    assert ur5.urdf_path == _source("ur5").resolve()
    assert ur5.srdf_path.name == "ur5.srdf" and panda.srdf_path.name == "panda.srdf"
    root = ET.parse(panda.urdf_path).getroot()
    assert root.get("name") == ET.parse(_source("panda")).getroot().get("name")
    for mesh in root.iter("mesh"):
        assert Path(mesh.get("filename")).is_file()  # the copy's meshes are absolute paths


def test_panda_has_seven_joints_and_fixed_fingers():
    desc = robots.load("panda")
    root = ET.parse(desc.urdf_path).getroot()
    joints = {joint.get("name"): joint for joint in root.findall("joint")}
    movable = tuple(name for name, joint in joints.items() if joint.get("type") != "fixed")
    assert movable == PANDA_JOINTS
    for finger in erd.PANDA_FINGER_JOINTS:
        assert joints[finger].get("type") == "fixed" and joints[finger].find("mimic") is None
    masses = {
        link.get("name"): float(link.find("inertial/mass").get("value"))
        for link in root.findall("link")
        if link.find("inertial") is not None
    }
    assert masses["panda_leftfinger"] == masses["panda_rightfinger"] == 0.015
    model = pin.buildModelFromUrdf(str(desc.urdf_path))
    assert model.nq == model.nv == 7
    assert sum(inertia.mass for inertia in model.inertias) == pytest.approx(sum(masses.values()))
    efforts = [float(joints[name].find("limit").get("effort")) for name in PANDA_JOINTS]
    assert efforts == [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_preparation_keeps_the_rigid_body_dynamics(name):
    """Fixed fingers: the same A and g as the source URDF with its fingers locked at 0."""
    source = pin.buildModelFromUrdf(str(_source(name)))
    fingers = [source.getJointId(j) for j in erd.PANDA_FINGER_JOINTS if source.existJointName(j)]
    if fingers:
        source = pin.buildReducedModel(source, fingers, pin.neutral(source))
    prepared = pin.buildModelFromUrdf(str(robots.load(name).urdf_path))
    assert list(source.names) == list(prepared.names)
    src_data, prep_data = source.createData(), prepared.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(prepared.lowerPositionLimit, prepared.upperPositionLimit)
        dq = rng.uniform(-1.0, 1.0, size=prepared.nv)
        np.testing.assert_allclose(
            pin.crba(prepared, prep_data, q), pin.crba(source, src_data, q), atol=1e-12
        )
        np.testing.assert_allclose(
            pin.nonLinearEffects(prepared, prep_data, q, dq),
            pin.nonLinearEffects(source, src_data, q, dq),
            atol=1e-11,
        )


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_home_is_inside_the_limits_and_not_singular(name):
    desc = robots.load(name)
    model = pin.buildModelFromUrdf(str(desc.urdf_path))
    assert np.all(desc.home_q > model.lowerPositionLimit + 0.1)
    assert np.all(desc.home_q < model.upperPositionLimit - 0.1)
    data = model.createData()
    jacobian = pin.computeFrameJacobian(
        model, data, desc.home_q, model.getFrameId(desc.tool_frame), pin.LOCAL_WORLD_ALIGNED
    )
    assert np.linalg.svd(jacobian, compute_uv=False).min() > 0.1


def _without_example_robot_data(monkeypatch, tmp_path):
    def absent(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", absent)
    monkeypatch.setattr(sys, "path", [])
    monkeypatch.setattr(sys, "prefix", str(tmp_path))
    monkeypatch.setattr(site, "getsitepackages", lambda: [])
    monkeypatch.setattr(site, "getusersitepackages", lambda: str(tmp_path))


def test_missing_example_robot_data_names_the_pip_package(tmp_path, monkeypatch):
    """example-robot-data is a required dependency: without it, registering the shipped robots
    fails loudly, naming the cause and the fix, and so does ``robots.load("ur5")``."""
    _without_example_robot_data(monkeypatch, tmp_path)
    with pytest.raises(MissingDependencyError, match="pip install example-robot-data"):
        erd.example_robot_data_dir()
    with pytest.raises(RegistryError) as info:
        build_registry([robots_plugin], entry_points=False)
    message = str(info.value)
    assert message.startswith(
        "the shipped robots from example-robot-data cannot be loaded. 'ur5' and 'panda': "
    )
    assert "pip install example-robot-data" in message
    assert isinstance(info.value.__cause__, MissingDependencyError)
    # robots.load builds the registry through taskstack.plugins.registry: the same error, the cause
    monkeypatch.setattr(
        plugins, "registry", lambda: build_registry([robots_plugin], entry_points=False)
    )
    with pytest.raises(RegistryError, match=r"'ur5' and 'panda': .*pip install example-robot-data"):
        robots.load("ur5")


# -- robots the project does not ship, by path -----------------------------------------------------


def _foreign_urdfs() -> dict[str, Path]:
    """Arms the project does not ship: from example-robot-data and PyBullet's own data."""
    import pybullet_data

    data = erd.example_robot_data_dir()
    return {
        "ur3": data / "ur_description" / "urdf" / "ur3_robot.urdf",
        "ur10": data / "ur_description" / "urdf" / "ur10_robot.urdf",
        "franka_panda": Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf",
        "kuka_iiwa": Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf",
        "z1": data / "z1_description" / "urdf" / "z1.urdf",  # damping and friction in the URDF
        "kinova": data / "kinova_description" / "robots" / "kinova.urdf",  # continuous joints
    }


def test_load_a_urdf_by_path_with_defaults_and_overrides():
    path = _foreign_urdfs()["ur10"]
    robot = robots.load(path)
    assert robot.name == "ur10" and robot.urdf_path == path.resolve()
    assert robot.tool_frame == "tool0"  # the deepest link after the last movable joint
    np.testing.assert_array_equal(robot.home_q, np.zeros(6))  # neutral, inside the limits
    assert path.parent in robot.package_dirs  # package:// meshes resolve from its folders
    assert robots.load(str(path), tool_frame="wrist_3_link").tool_frame == "wrist_3_link"
    moved = robots.load(robot, home_q=np.full(6, 0.1))  # a description, with an override
    assert moved.home_q[0] == 0.1 and moved.tool_frame == "tool0"
    with pytest.raises(UnknownNameError, match=r"unknown tool frame 'flange'.*'tool0'"):
        robots.load(path, tool_frame="flange")
    with pytest.raises(TaskError, match=r"home_q must be 6 finite numbers"):
        robots.load(path, home_q=[0.0] * 5)
    with pytest.raises(UnknownNameError, match="or give the path of a URDF or MJCF file"):
        robots.load("ur10")
    with pytest.raises(TaskError, match="does not exist"):
        robots.load("no/such/arm.urdf")
    with pytest.raises(TaskError, match="does not exist"):
        robots.load(path.with_suffix(".xml"))


def test_a_neutral_configuration_outside_the_limits_is_replaced_by_the_middle(tmp_path):
    urdf = tmp_path / "one.urdf"
    urdf.write_text(
        """<robot name="one">
  <link name="base"/>
  <link name="arm"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="0.5" upper="1.5" effort="10" velocity="2"/></joint>
</robot>"""
    )
    robot = robots.load(urdf)
    assert robot.name == "one" and robot.tool_frame == "arm" and robot.home_q.tolist() == [1.0]


@pytest.mark.parametrize("name", ["ur3", "franka_panda", "kuka_iiwa", "z1", "kinova"])
@pytest.mark.parametrize("scenario", ["pose_step", "ramped_lock", "collision"])
def test_an_arm_loaded_by_path_runs_the_same_on_every_simulator(name, scenario):
    """pose_step, ramped_lock and collision (the tool sphere and the URDF's primitive bodies) on
    an arm given by path: MuJoCo and PyBullet follow the embedded integrator's trajectory to
    1e-8 rad (measured 1e-11 or better)."""
    from taskstack.scenarios import run_scenario

    # iiwa's neutral configuration points the arm straight up: singular, the path cannot start
    home = {"kuka_iiwa": [0.0, 0.4, 0.0, -1.2, 0.0, 0.6, 0.0]}.get(name)
    fingers = ["panda_finger_joint1", "panda_finger_joint2"] if name == "franka_panda" else []
    robot = robots.load(_foreign_urdfs()[name], home_q=home, fixed_joints=fingers)
    runs = {
        sim: run_scenario(scenario, simulator=sim, robot=robot, duration=1.0).log.q
        for sim in ("integrator", "mujoco", "pybullet")
    }
    assert np.abs(runs["integrator"] - robot.home_q).max() > 1e-4  # it moved
    for sim in ("mujoco", "pybullet"):
        assert np.abs(runs[sim] - runs["integrator"]).max() < 1e-8, sim


def test_continuous_joints_are_angles_end_to_end():
    """The Kinova Jaco 2's continuous joints: one unbounded angle each in q (Pinocchio's cos, sin
    stay in its backend): dynamics 2π-periodic, no position limits, skipped by JointLimits,
    integrated without wrapping."""
    from taskstack import JointLimits
    from taskstack.plugins import registry

    robot = robots.load(_foreign_urdfs()["kinova"])
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    model = dynamics.model
    continuous = [
        i for i, j in enumerate(model.joint_names) if not np.isfinite(model.position_upper[i])
    ]
    assert len(continuous) == 3 and model.nv == 6
    q = np.array(robot.home_q) + 0.3
    turned = q.copy()
    turned[continuous] += 2 * np.pi
    a, b = dynamics.compute(q, np.ones(6)), dynamics.compute(turned, np.ones(6))
    np.testing.assert_allclose(b.mass_matrix, a.mass_matrix, atol=1e-12)
    np.testing.assert_allclose(b.bias + b.gravity, a.bias + a.gravity, atol=1e-9)
    limits = JointLimits()
    limits.bind(model)
    assert not set(limits._names) & {model.joint_names[i] for i in continuous}
    integrator = registry().simulators.get_obj("integrator")(robot)
    spin = np.zeros(6)
    spin[continuous[0]] = 10.0  # rad/s: past ±π within the run
    state = integrator.reset(q, spin)
    for _ in range(300):  # τ = b + g: no acceleration, the joint turns at 10 rad/s for 0.6 s
        terms = dynamics.compute(state.q, state.dq)
        state = integrator.step(terms.bias + terms.gravity)
    assert state.q[continuous[0]] - q[continuous[0]] == pytest.approx(6.0, rel=1e-6)  # unwrapped


def test_a_mimic_joint_is_refused_unless_fixed():
    """PyBullet's Panda couples its fingers by <mimic>: a clear error naming the joint and the
    way out; with the fingers fixed it loads (a copy of the URDF every backend reads)."""
    path = _foreign_urdfs()["franka_panda"]
    with pytest.raises(TaskError, match="'panda_finger_joint2' mimics joint 'panda_finger_joint1'"):
        robots.load(path)
    fingers = ["panda_finger_joint1", "panda_finger_joint2"]
    robot = robots.load(path, fixed_joints=fingers)
    assert robot.urdf_path != path.resolve() and robot.tool_frame == "panda_grasptarget"
    assert robot.home_q.shape == (7,) and "fixed: panda_finger_joint1" in robot.summary
    assert robots.load(path, fixed_joints=fingers).urdf_path == robot.urdf_path  # one copy
    with pytest.raises(UnknownNameError, match=r"unknown joint 'finger'.*in fixed_joints"):
        robots.load(path, fixed_joints=["finger"])
    with pytest.raises(TaskError, match="fixed_joints and repair_inertia apply to a robot loaded"):
        robots.load("arm6", fixed_joints=["base_yaw"])


def test_an_impossible_inertia_is_refused_or_repaired_and_reported():
    """PyBullet's xArm6 has two links whose principal moments break the triangle inequality (as
    CAD exports often do): refused, naming the link and the way out; with repair_inertia=True the
    two smaller moments are raised, each repair named, and every simulator simulates the copy."""
    import pybullet_data

    from taskstack.check import check_robot
    from taskstack.errors import ModelRepairWarning

    path = Path(pybullet_data.getDataPath()) / "xarm" / "xarm6_robot.urdf"
    with pytest.raises(TaskError, match=r"link 'link2'.*triangle inequality.*repair_inertia=True"):
        robots.load(path)
    with pytest.warns(ModelRepairWarning, match=r"link 'link2'.*× 1\.007.*link 'link3'"):
        robot = robots.load(path, repair_inertia=True)
    assert robot.urdf_path != path.resolve()
    assert check_robot(robot, states=2).passed


def test_load_checks_its_inputs_and_the_review_cases(tmp_path, monkeypatch):
    """Regressions from a review: inputs checked with specific errors, ~ expanded, a registered
    robot's overrides checked, a half-bounded joint's home inside its range, grippers' tool frames
    by name, names with slashes in copies."""
    path = _foreign_urdfs()["ur10"]
    for bad, match in (
        (dict(home_q=["a"] * 6), "home_q must be 6 finite numbers"),
        (dict(home_q=[float("nan")] * 6), "home_q must be 6 finite numbers"),
        (dict(home_q=[0.0, 9.0, 0, 0, 0, 0]), r"home_q\['shoulder_lift_joint'\] = 9 is outside"),
    ):
        with pytest.raises(TaskError, match=match):
            robots.load(path, **bad)
    assert robots.load(path, package_dirs=str(tmp_path)).package_dirs == (tmp_path,)
    with pytest.raises(UnknownNameError, match="unknown joint 'j_b'"):
        robots.load(path, fixed_joints="j_b")  # one name, not its letters
    with pytest.raises(UnknownNameError, match="unknown tool frame 'nope'"):
        robots.load("arm6", tool_frame="nope")
    with pytest.raises(TaskError, match="home_q must be 6 finite numbers"):
        robots.load("arm6", home_q=[0.0, 0.0])
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "ur10.urdf").write_text(path.read_text())
    assert robots.load("~/ur10.urdf", package_dirs=path.parents).name == "ur10"
    half = tmp_path / "half.urdf"
    half.write_text(
        """<robot name="my/arm"><link name="base"/>
  <link name="slider"><inertial><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="p" type="prismatic"><parent link="base"/><child link="slider"/><axis xyz="0 0 1"/>
    <limit lower="0.2" upper="1e308" effort="10" velocity="2"/></joint>
</robot>"""
    )
    robot = robots.load(half)
    assert robot.home_q.tolist() == [0.2]  # 0 clipped into [0.2, ∞)
    from taskstack.faults import Faults

    assert Faults(mass_scale=1.1).simulated(robot).urdf_path.is_file()  # "my/arm" in a file name
    assert robots.load(_foreign_urdfs()["kinova"]).tool_frame == "j2s6s200_end_effector"
    fingers = ["panda_finger_joint1", "panda_finger_joint2"]
    assert robots.load(_foreign_urdfs()["franka_panda"], fixed_joints=fingers).tool_frame == (
        "panda_grasptarget"
    )
    nolimit = tmp_path / "nolimit.urdf"
    nolimit.write_text(half.read_text().replace(
        '<limit lower="0.2" upper="1e308" effort="10" velocity="2"/>', ""
    ))  # fmt: skip
    with pytest.raises(TaskError, match=r"Joint \[p\] is of type PRISMATIC without limits"):
        robots.load(nolimit)


def test_repair_inertia_review_cases(tmp_path):
    """A rod (two zero moments), round-off below 0, and non-numbers: repaired, repaired, and the
    reader's own error."""
    import warnings

    def arm(inertia: str) -> Path:
        urdf = tmp_path / f"arm{len(list(tmp_path.iterdir()))}.urdf"
        urdf.write_text(
            f"""<robot name="rod"><link name="base"/>
  <link name="l1"><inertial><mass value="1"/><inertia {inertia}/></inertial></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="2"/></joint></robot>"""
        )
        return urdf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rod = robots.load(
            arm('ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.01"'), repair_inertia=True
        )
        assert robots.load(rod.urdf_path).name == "rod"  # the copy reads without error
        c, s_ = np.cos(0.3), np.sin(0.3)
        R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
        T = (R @ np.diag([0.0, 0.004, 0.01]) @ R.T).tolist()
        text = (f'ixx="{T[0][0]!r}" ixy="{T[0][1]!r}" ixz="0" iyy="{T[1][1]!r}" iyz="0" '
                f'izz="{T[2][2]!r}"')  # fmt: skip
        robots.load(arm(text), repair_inertia=True)
    with pytest.raises(TaskError, match="inertia element ixx is not a valid double"):
        robots.load(arm('ixx="abc" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"'), repair_inertia=True)
