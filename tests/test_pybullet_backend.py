"""What is PyBullet's own: joint mapping by name on a branched robot whose PyBullet order differs
(rotated base inertial frame), links without ``<inertial>``, limits as Bullet enforces them on
request, divergence detection, independence of instances, closing, packaging.

What every simulator must do (A, b, g parity, gravity compensation and release, one step of
semi-implicit Euler, dynamics_terms leaving the state alone, joint limits off by default, input
validation) is checked for PyBullet too, in ``test_simulators.py``.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet
import pytest
from conftest import random_state

from taskstack.errors import MissingDependencyError, NonFiniteError, TaskstackError
from taskstack.plugins import registry
from taskstack.robots import RobotDescription

ROBOTS = sorted(registry().robots)
DT = 0.002
PARITY_TOL = 1e-8  # measured: ≤ 6e-14 on arm6, ur5, panda


def make_sim(robot: RobotDescription, dt: float = DT, **options):
    return registry().simulators.get_obj("pybullet")(robot, dt=dt, **options)


def euler_step(dynamics, q, dq, tau, dt=DT):
    """Semi-implicit Euler of Pinocchio's forward dynamics: (q, q̇) after one step."""
    state = dynamics.compute(q, dq)
    ddq = np.linalg.solve(state.mass_matrix, tau - state.bias - state.gravity)
    dq_next = dq + dt * ddq
    return q + dt * dq_next, dq_next


def _branched_urdf(path: Path) -> Path:
    """A tree robot whose PyBullet joint order differs from Pinocchio's and includes fixed joints.

    PyBullet numbers joints in file order; Pinocchio orders sibling subtrees by joint name. The base
    has a rotated inertial frame with a full tensor, the case where PyBullet's inverse dynamics needs
    gravity in the base frame.
    """

    def link(name: str, mass: float, rpy: str = "0.3 -0.2 0.1") -> str:
        return (
            f'<link name="{name}"><inertial><origin xyz="0.01 0.02 0.05" rpy="{rpy}"/>'
            f'<mass value="{mass}"/><inertia ixx="0.02" iyy="0.03" izz="0.025" ixy="0.001" '
            'ixz="-0.002" iyz="0.0015"/></inertial></link>'
        )

    def joint(name: str, kind: str, parent: str, child: str, axis: str = "0 0 1") -> str:
        limit = '<limit lower="-2" upper="2" effort="50" velocity="3"/>' if kind != "fixed" else ""
        return (
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0.05 0.1 0.2" rpy="0.1 0.2 0.3"/><axis xyz="{axis}"/>{limit}</joint>'
        )

    links = [link("base", 3.0), link("z_mount", 0.5), link("z_arm", 2.0), link("z_tip", 1.0)]
    links += [link("a_arm", 1.5), link("a_tool", 0.4)]
    joints = [
        joint("z_mount_joint", "fixed", "base", "z_mount"),
        joint("z_joint", "revolute", "z_mount", "z_arm", "0 1 0"),
        joint("z_slide", "prismatic", "z_arm", "z_tip", "1 0 0"),
        joint("a_joint", "revolute", "base", "a_arm", "1 0 0"),
        joint("a_tool_joint", "fixed", "a_arm", "a_tool"),
    ]
    path.write_text(f'<robot name="branched">{"".join(links + joints)}</robot>')
    return path


def test_joints_mapped_by_name(tmp_path):
    robot = RobotDescription(
        "branched", _branched_urdf(tmp_path / "branched.urdf"), "z_tip", [0, 0, 0]
    )
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    client = pybullet.connect(pybullet.DIRECT)  # the raw PyBullet order, to check the premise
    try:
        body = pybullet.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=client)
        count = pybullet.getNumJoints(body, physicsClientId=client)
        infos = [pybullet.getJointInfo(body, j, physicsClientId=client) for j in range(count)]
    finally:
        pybullet.disconnect(physicsClientId=client)
    movable = [info[1].decode() for info in infos if info[2] != pybullet.JOINT_FIXED]
    assert len(movable) < count  # fixed joints among PyBullet's indices
    assert movable == ["z_joint", "z_slide", "a_joint"]
    assert dynamics.model.joint_names == ("a_joint", "z_joint", "z_slide")

    sim = make_sim(robot)
    try:
        assert sim.joint_names == dynamics.model.joint_names
        rng = np.random.default_rng(5)
        for _ in range(5):
            q, dq = rng.uniform(-1.5, 1.5, 3), rng.uniform(-1.0, 1.0, 3)
            terms, ref = sim.dynamics_terms(q, dq), dynamics.compute(q, dq)
            np.testing.assert_allclose(terms.mass_matrix, ref.mass_matrix, rtol=0, atol=PARITY_TOL)
            np.testing.assert_allclose(terms.bias, ref.bias, rtol=0, atol=PARITY_TOL)
            np.testing.assert_allclose(terms.gravity, ref.gravity, rtol=0, atol=PARITY_TOL)
            tau = rng.uniform(-5.0, 5.0, 3)
            np.testing.assert_array_equal(sim.reset(q, dq).q, q)
            after = sim.step(tau)
            q_next, dq_next = euler_step(dynamics, q, dq, tau)
            np.testing.assert_allclose(after.dq, dq_next, rtol=0, atol=1e-10)
            np.testing.assert_allclose(after.q, q_next, rtol=0, atol=1e-12)
    finally:
        sim.close()


def _trajectory(sim, q0, steps: int = 30) -> list[np.ndarray]:
    sim.reset(q0)
    tau = np.linspace(-1.0, 1.0, len(q0))
    states = [sim.step(tau) for _ in range(steps)]
    return [np.concatenate([state.q, state.dq]) for state in states]


@pytest.mark.parametrize("name", ROBOTS)
def test_instances_are_independent(name):
    robot = registry().robots.get_obj(name)
    alone = make_sim(robot)
    reference = _trajectory(alone, robot.home_q)
    alone.close()
    first, second = make_sim(robot), make_sim(robot)
    try:
        first.reset(robot.home_q)
        second.reset(0.5 * robot.home_q, np.full(len(robot.home_q), 0.3))
        tau = np.linspace(-1.0, 1.0, len(robot.home_q))
        for expected in reference:  # interleaved with another simulator's steps
            state = first.step(tau)
            second.step(-3.0 * tau)
            np.testing.assert_array_equal(np.concatenate([state.q, state.dq]), expected)
        assert not np.allclose(second.state().q, first.state().q)
    finally:
        first.close()
        second.close()


def test_close_then_new_instance(arm6):
    sim = make_sim(arm6)
    sim.close()
    sim.close()  # idempotent
    with pytest.raises(TaskstackError, match="closed"):
        sim.step(np.zeros(6))
    fresh = make_sim(arm6)
    try:
        state = fresh.step(np.zeros(6))
        assert state.time == pytest.approx(DT) and np.all(np.isfinite(state.q))
    finally:
        fresh.close()


def test_missing_pybullet(arm6, monkeypatch):
    monkeypatch.setitem(sys.modules, "pybullet", None)  # makes `import pybullet` fail
    with pytest.raises(MissingDependencyError, match=r"pip install 'taskstack\[pybullet\]'"):
        make_sim(arm6)


def test_registering_does_not_import_pybullet():
    code = (
        "import sys; sys.modules['pybullet'] = None\n"
        "from taskstack.plugins import registry\n"
        "assert 'pybullet' in registry().simulators\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_link_without_inertial_has_no_mass(tmp_path, arm6):
    """URDF: a link without <inertial> has no mass. Bullet would give it 1 kg and a unit inertia;
    the simulator zeroes both, so A, b, g and a step still match Pinocchio."""
    text = arm6.urdf_path.read_text(encoding="utf-8")
    bare = re.sub(r'(<link name="tool0">)\s*<inertial>.*?</inertial>', r"\1", text, flags=re.S)
    assert bare != text and '<link name="tool0">\n  </link>' in bare
    urdf = tmp_path / "arm6_bare_tool.urdf"
    urdf.write_text(bare, encoding="utf-8")
    robot = RobotDescription("bare_tool", urdf, "tool0", arm6.home_q)
    client = pybullet.connect(pybullet.DIRECT)  # the premise: PyBullet on its own invents 1 kg
    try:
        body = pybullet.loadURDF(
            str(urdf),
            useFixedBase=True,
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        tool = pybullet.getNumJoints(body, physicsClientId=client) - 1
        assert pybullet.getJointInfo(body, tool, physicsClientId=client)[12] == b"tool0"
        raw = pybullet.getDynamicsInfo(body, tool, physicsClientId=client)
        assert raw[0] == 1.0 and raw[2] == (1.0, 1.0, 1.0)
    finally:
        pybullet.disconnect(physicsClientId=client)

    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    sim = make_sim(robot)
    try:
        info = sim._client.getDynamicsInfo(sim._body, tool)
        assert info[0] == 0.0 and info[2] == (0.0, 0.0, 0.0)
        rng = np.random.default_rng(8)
        worst = 0.0
        for _ in range(10):
            q, dq = random_state(rng, dynamics.model)
            terms, ref = sim.dynamics_terms(q, dq), dynamics.compute(q, dq)
            for ours, theirs in (
                (terms.mass_matrix, ref.mass_matrix),
                (terms.bias, ref.bias),
                (terms.gravity, ref.gravity),
            ):
                worst = max(worst, float(np.abs(ours - theirs).max()))
            tau = rng.uniform(-0.3, 0.3, len(q)) * dynamics.model.effort_limit
            sim.reset(q, dq)
            after = sim.step(tau)
            q_next, dq_next = euler_step(dynamics, q, dq, tau)
            np.testing.assert_allclose(after.dq, dq_next, rtol=0, atol=1e-10)
            np.testing.assert_allclose(after.q, q_next, rtol=0, atol=1e-12)
        assert worst <= PARITY_TOL, worst  # measured: 1e-14 (8 with Bullet's invented 1 kg)
    finally:
        sim.close()


def test_joint_limits_option_keeps_bullets_speed_clamp(arm6):
    """joint_limits=True keeps Bullet's clamp of joint speeds to 100 rad/s, which is off by default
    (the position limits, on and off: test_simulators.py)."""
    limited, free = make_sim(arm6, joint_limits=True), make_sim(arm6)
    try:
        tau = np.zeros(6)
        tau[4] = -1500.0  # wrist_pitch: beyond 100 rad/s in one step (below the runaway speed)
        for sim in (limited, free):
            sim.reset(np.zeros(6))
        a, b = limited.step(tau), free.step(tau)
        assert a.dq[4] == pytest.approx(-100.0)
        assert b.dq[4] < -900.0
    finally:
        limited.close()
        free.close()


def test_divergence_raises_and_reset_recovers(arm6):
    sim = make_sim(arm6)
    try:
        sim.reset(np.zeros(6))
        with pytest.raises(NonFiniteError, match=r"PyBullet simulation of 'arm6' diverged at t = "):
            for _ in range(5):  # no speed clamp: q̇ overflows within two steps
                sim.step(np.full(6, 1e300))
        # reset() also puts back the fixed base, which Bullet left at NaN
        state = sim.reset(arm6.home_q)
        fresh = make_sim(arm6)
        try:
            fresh.reset(arm6.home_q)
            tau = np.linspace(-1.0, 1.0, 6)
            for _ in range(20):
                state, expected = sim.step(tau), fresh.step(tau)
            np.testing.assert_array_equal(state.q, expected.q)
            np.testing.assert_array_equal(state.dq, expected.dq)
        finally:
            fresh.close()
    finally:
        sim.close()


def test_full_inertia_tensors_reach_bullet_exactly(tmp_path):
    """Links whose tensors have products of inertia (the branched robot, the Panda): Bullet loads
    a copy with each written about its principal axes, said in ``normalisation``, and its mass
    matrix then equals Pinocchio's to round-off (Bullet alone diagonalises a full tensor only to
    1e-6 of its trace: 1e-10 off on the Panda)."""
    branched = RobotDescription(
        "branched", _branched_urdf(tmp_path / "branched.urdf"), "z_tip", [0, 0, 0]
    )
    for robot in (branched, registry().robots.get_obj("panda")):
        dynamics = registry().dynamics.get_obj("pinocchio")(robot)
        sim = make_sim(robot)
        try:
            assert any("principal axes" in line for line in sim.normalisation)
            rng = np.random.default_rng(1)
            for _ in range(3):
                q, dq = random_state(rng, dynamics.model)
                terms, ref = sim.dynamics_terms(q, dq), dynamics.compute(q, dq)
                scale = np.abs(ref.mass_matrix).max()
                np.testing.assert_allclose(terms.mass_matrix, ref.mass_matrix, atol=1e-13 * scale)
        finally:
            sim.close()
    sim = make_sim(branched)
    try:
        assert any("root inertial frame aligned" in line for line in sim.normalisation)
    finally:
        sim.close()
