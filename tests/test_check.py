"""taskstack.check: every simulator against the controller's model, on every shipped robot and on
arms given by path; the CLI's ``taskstack check``."""

from __future__ import annotations

from pathlib import Path

import pytest

from taskstack.check import check_robot
from taskstack.cli import main
from taskstack.robots import names
from taskstack_robots.example_robot_data import example_robot_data_dir


@pytest.mark.parametrize("robot", names())
def test_every_simulator_simulates_every_shipped_robot(robot):
    report = check_robot(robot, states=3)
    assert report.passed, report.table()
    assert {s.simulator for s in report.simulators} >= {"integrator", "mujoco", "pybullet"}
    for row in report.simulators:
        assert row.error is None and row.mass_error < 1e-12 and row.step_error < 1e-11


def _z1() -> Path:
    return example_robot_data_dir() / "z1_description" / "urdf" / "z1.urdf"


def test_a_urdf_with_damping_and_friction_is_normalised_and_reported():
    """The Unitree Z1's URDF gives every joint damping and friction: each simulator zeroes them
    (MuJoCo says which, per joint) and steps the controller's model — before PyBullet took its
    damping settings one call at a time, it kept the URDF's damping (a step 6 rad off)."""
    report = check_robot(_z1(), states=3)
    assert report.passed, report.table()
    mujoco = next(s for s in report.simulators if s.simulator == "mujoco")
    assert "joint 'joint2': damping 2 set to 0" in mujoco.normalisation
    assert "joint 'joint1': friction loss 1 set to 0" in mujoco.normalisation
    pybullet = next(s for s in report.simulators if s.simulator == "pybullet")
    assert pybullet.step_error < 1e-10
    # its root link "world" has no <inertial>; Bullet's fixed base has no mass either: unchanged
    assert not any("link 'world'" in line for line in pybullet.normalisation)


def test_failures_are_reported_not_raised():
    report = check_robot("arm6", states=2, step_atol=0.0)  # MuJoCo's step is 1e-13 off
    assert not report.passed
    mujoco = next(s for s in report.simulators if s.simulator == "mujoco")
    assert not mujoco.passed and 0.0 < mujoco.step_error < 1e-11
    assert "FAIL" in report.table() and report.table().endswith("FAILED")
    unknown = check_robot("arm6", simulators=["integrator"], states=1)
    assert unknown.passed and len(unknown.simulators) == 1


def test_the_check_command(capsys):
    assert main(["check", "arm6", "--sim", "integrator", "--sim", "pybullet", "--states", "2"]) == 0
    out = capsys.readouterr().out
    assert "pybullet" in out and "passed" in out and "mujoco" not in out
    assert main(["check", str(_z1()), "--sim", "mujoco", "--states", "1"]) == 0
    assert "damping 2 set to 0" in capsys.readouterr().out


def test_continuous_joints_and_collada_collisions_pass_the_check():
    """The Kinova Jaco 2: continuous joints on every simulator; MuJoCo leaves out the COLLADA
    collision meshes it cannot read, and says so."""
    urdf = example_robot_data_dir() / "kinova_description" / "robots" / "kinova.urdf"
    report = check_robot(urdf, states=3)
    assert report.passed, report.table()
    mujoco = next(s for s in report.simulators if s.simulator == "mujoco")
    assert any("collision mesh base.dae left out" in line for line in mujoco.normalisation)


def test_a_massless_link_on_a_joint_gets_one_rule_on_every_simulator(tmp_path):
    """A link on a joint with no <inertial> (its child carries the mass): Pinocchio takes it,
    PyBullet's 1 kg is set to 0, MuJoCo (which refuses it) gets 1e-12 kg — all reported, all
    within the tolerances."""
    urdf = tmp_path / "ml.urdf"
    urdf.write_text(
        """<robot name="ml"><link name="base"/><link name="mid"/>
  <link name="arm"><inertial><mass value="1"/><origin xyz="0.2 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="mid"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="mid"/><child link="arm"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" velocity="2"/></joint>
</robot>"""
    )
    report = check_robot(urdf, states=2)
    assert report.passed, report.table()
    rows = {s.simulator: s for s in report.simulators}
    assert any(
        "link 'mid': no mass in the model, on a joint" in c for c in rows["mujoco"].normalisation
    )
    assert any("link 'mid': no mass in the model" in c for c in rows["pybullet"].normalisation)


def _chain(tmp_path, name: str, mid: str, axis: str = "0 1 0", joints: int = 2) -> Path:
    urdf = tmp_path / f"{name}.urdf"
    second = (
        f'<joint name="j2" type="revolute"><parent link="mid"/><child link="arm"/>'
        f'<origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
        '<limit lower="-2" upper="2" effort="10" velocity="2"/></joint>'
    )
    urdf.write_text(
        f"""<robot name="{name}"><link name="base"/>{mid}
  <link name="arm"><inertial><mass value="1"/><origin xyz="0.2 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="{"mid" if joints == 2 else "arm"}"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="2"/></joint>
  {second if joints == 2 else ""}</robot>"""
    )
    return urdf


def test_review_cases_of_the_check(tmp_path):
    """A non-unit joint axis (PyBullet stepped it scaled: now a unit-axis copy, reported); a point
    mass and a zero-mass rotor on a joint (MuJoCo refused them); a one-joint robot whose b is 0
    (every simulator failed on round-off); states < 1 refused."""
    from taskstack.errors import ValueRangeError

    axis = check_robot(_chain(tmp_path, "axis", '<link name="mid"/>', "0.3 0.5 0.8"), states=2)
    assert axis.passed, axis.table()
    pybullet = next(s for s in axis.simulators if s.simulator == "pybullet")
    assert any("joint 'j2': axis of length" in line for line in pybullet.normalisation)

    def mid(mass: str, i: str) -> str:
        inertia = f'ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"'
        return f'<link name="mid"><inertial><mass value="{mass}"/><inertia {inertia}/></inertial></link>'

    point, rotor = mid("0.5", "0"), mid("0", "0.01")
    for name, mid in (("point", point), ("rotor", rotor)):
        report = check_robot(_chain(tmp_path, name, mid), states=2)
        assert report.passed, report.table()
    one = check_robot(_chain(tmp_path, "one", "", joints=1), states=2)
    assert one.passed, one.table()
    with pytest.raises(ValueRangeError, match="states must be an int >= 1"):
        check_robot("arm6", states=0)
