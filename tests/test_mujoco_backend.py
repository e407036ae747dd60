"""MuJoCo backends against Pinocchio and finite differences, on every robot.

Pinocchio's dynamics is the reference: the MuJoCo dynamics backend, on the model compiled from the
same URDF, must give the same model description, A, b, g, frame kinematics and controller torques
to rounding. What every simulator must do (parity, gravity compensation, one step of semi-implicit
Euler, joint limits off by default, input validation) is checked for the MuJoCo simulator too, in
``test_simulators.py``; here only what is MuJoCo's own: compiler options and flags, the dynamics
backend, branched robots with a ``<mimic>``, divergence detection, viewer, packaging.
"""

from __future__ import annotations

import dataclasses
import functools
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from test_robot_model import fork_urdf

from taskstack import Controller, JointPosture, Level, Pose, Stack
from taskstack.errors import (
    MissingDependencyError,
    NonFiniteError,
    ShapeError,
    TaskError,
    TaskstackError,
)
from taskstack.plugins import registry
from taskstack.robots import RobotDescription
from taskstack_mujoco import MujocoDynamics, MujocoSimulator, NoDisplayError
from taskstack_mujoco.model import (
    build_model,
    load_mujoco,
)

ROBOTS = sorted(registry().robots)
TOL = 1e-8


@functools.cache
def _backends(name: str):
    robot = registry().robots.get_obj(name)
    return (
        robot,
        registry().dynamics.get_obj("pinocchio")(robot),
        registry().dynamics.get_obj("mujoco")(robot),
        registry().simulators.get_obj("mujoco")(robot, dt=0.002),
    )


def _inside(rng: np.random.Generator, model, spread: float = 0.8):
    """q in the middle ``spread`` of every joint range (±π where unlimited), q̇ of ~1 rad/s."""
    lower = np.where(np.isfinite(model.position_lower), model.position_lower, -np.pi)
    upper = np.where(np.isfinite(model.position_upper), model.position_upper, np.pi)
    middle, half = (lower + upper) / 2, spread * (upper - lower) / 2
    n = model.nv
    return middle + half * rng.uniform(-1, 1, n), rng.uniform(-1.0, 1.0, n)


def _urdf_links(robot: RobotDescription) -> list[str]:
    return [link.get("name") for link in ET.parse(robot.urdf_path).getroot().findall("link")]


# --- model: joint order, frames, limits ---------------------------------------------------------


@pytest.mark.parametrize("name", ROBOTS)
def test_model_info_equals_pinocchios(name):
    """Joint order, frame names (and so frame ids) and limits, read without Pinocchio, equal its own."""
    robot, pin_dyn, mj_dyn, sim = _backends(name)
    ours, ref = mj_dyn.model, pin_dyn.model
    assert ours.joint_names == ref.joint_names == sim.joint_names
    assert ours.frame_names == ref.frame_names
    assert set(_urdf_links(robot)) <= set(ours.frame_names)
    assert robot.tool_frame in ours.frame_names
    for attr in ("position_lower", "position_upper", "velocity_limit", "effort_limit"):
        np.testing.assert_array_equal(getattr(ours, attr), getattr(ref, attr), err_msg=attr)


@pytest.mark.parametrize("name", ROBOTS)
def test_compiled_model_options(name):
    robot, *_ = _backends(name)
    mj = load_mujoco()
    model, rigid, joints = build_model(robot, dt=0.001)
    flags = mj.mjtDisableBit
    assert model.opt.timestep == 0.001
    assert model.opt.integrator == mj.mjtIntegrator.mjINT_EULER
    for flag in (flags.mjDSBL_CONTACT, flags.mjDSBL_EQUALITY, flags.mjDSBL_LIMIT):
        assert model.opt.disableflags & int(flag), flag
    for array in (model.dof_damping, model.dof_armature, model.dof_frictionloss):
        np.testing.assert_array_equal(array, 0.0)
    bodies = {model.body(i).name for i in range(model.nbody)}
    assert set(rigid.link_names) <= bodies  # fusestatic="false": links on fixed joints stay bodies
    info = rigid.info
    assert joints.names == info.joint_names
    for name, lower, upper in zip(  # the ranges stay in the model, as MuJoCo imports them
        info.joint_names, info.position_lower, info.position_upper, strict=True
    ):
        jid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, name)
        assert bool(model.jnt_limited[jid]) == bool(np.isfinite(lower))
        if model.jnt_limited[jid]:
            np.testing.assert_allclose(model.jnt_range[jid], [lower, upper])
    limited, *_ = build_model(robot, dt=0.001, joint_limits=True)  # only the limits enabled
    assert not limited.opt.disableflags & int(flags.mjDSBL_LIMIT)
    assert limited.opt.disableflags == model.opt.disableflags & ~int(flags.mjDSBL_LIMIT)


def test_the_urdfs_own_mujoco_settings_are_overridden(arm6, tmp_path):
    """A URDF's own <mujoco><compiler> (fusestatic, discardvisual, inertiafromgeom) does not
    change the model: the spec's settings are forced after MuJoCo reads the file."""
    text = arm6.urdf_path.read_text()
    assert "<mujoco" not in text  # robot descriptions carry no simulator settings
    own = (
        '<robot name="arm6">\n  <mujoco><compiler fusestatic="true" discardvisual="false" '
        'inertiafromgeom="true" balanceinertia="true"/></mujoco>'
    )
    urdf = tmp_path / "arm6.urdf"
    urdf.write_text(text.replace('<robot name="arm6">', own))
    plain, *_ = build_model(arm6)
    overridden, *_ = build_model(dataclasses.replace(arm6, urdf_path=urdf))
    assert overridden.nbody == plain.nbody  # tool0 kept as a body (fusestatic off)
    assert overridden.ngeom == plain.ngeom  # no visuals
    np.testing.assert_array_equal(overridden.body_mass, plain.body_mass)
    np.testing.assert_array_equal(overridden.body_inertia, plain.body_inertia)


def test_branching_tree_joint_order_and_independent_joints(tmp_path):
    """A branched robot (children ordered by joint name, see test_robot_model.py) has Pinocchio's joint
    order and dynamics; its joints move independently (MuJoCo's equality constraints, which a
    URDF <mimic> would become, are disabled; the reader refuses a <mimic> anyway)."""
    urdf = tmp_path / "fork.urdf"
    urdf.write_text(fork_urdf())
    robot = RobotDescription("fork", urdf, "tip_b", np.zeros(4))
    pin_dyn = registry().dynamics.get_obj("pinocchio")(robot)
    mj_dyn = MujocoDynamics(robot)
    assert mj_dyn.model.joint_names == pin_dyn.model.joint_names == ("a1", "a2", "b1", "b2")
    assert mj_dyn.model.frame_names == pin_dyn.model.frame_names
    rng = np.random.default_rng(3)
    q, dq = _inside(rng, pin_dyn.model)
    ours, ref = mj_dyn.compute(q, dq), pin_dyn.compute(q, dq)
    np.testing.assert_allclose(ours.mass_matrix, ref.mass_matrix, atol=TOL)
    np.testing.assert_allclose(ours.nonlinear, ref.nonlinear, atol=TOL)
    # the joints move independently
    sim = MujocoSimulator(robot)
    sim.reset(np.zeros(4))
    tau = np.array([0.0, 0.0, 0.0, 0.5])
    after = sim.step(tau)
    rest = pin_dyn.compute(np.zeros(4), np.zeros(4))
    ddq = rest.solve_mass(tau - rest.nonlinear)
    np.testing.assert_allclose(after.dq, sim.dt * ddq, atol=1e-12)


# --- dynamics parity ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ROBOTS)
def test_joint_space_terms_match_pinocchio(name):
    """A, b, g of the dynamics backend equal Pinocchio's at 20 random states (the simulator's own
    dynamics_terms: test_simulators.py)."""
    _, pin_dyn, mj_dyn, _ = _backends(name)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, dq = _inside(rng, pin_dyn.model)
        ref = pin_dyn.compute(q, dq)
        ours = mj_dyn.compute(q, dq)
        np.testing.assert_allclose(ours.mass_matrix, ref.mass_matrix, rtol=0, atol=TOL)
        np.testing.assert_allclose(ours.bias, ref.bias, rtol=0, atol=TOL)
        np.testing.assert_allclose(ours.gravity, ref.gravity, rtol=0, atol=TOL)
        np.testing.assert_array_equal(ours.mass_matrix, ours.mass_matrix.T)


@pytest.mark.parametrize("name", ROBOTS)
def test_frames_match_pinocchio(name):
    """Pose, world-aligned Jacobian, velocity and drift of every frame equal Pinocchio's."""
    _, pin_dyn, mj_dyn, _ = _backends(name)
    names = mj_dyn.model.frame_names
    ours_ids = [mj_dyn.model.frame_id(f) for f in names]
    ref_ids = [pin_dyn.model.frame_id(f) for f in names]
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, dq = _inside(rng, pin_dyn.model)
        ours, ref = mj_dyn.compute(q, dq, ours_ids), pin_dyn.compute(q, dq, ref_ids)
        for frame, i, j in zip(names, ours_ids, ref_ids, strict=True):
            a, b = ours.frame(i), ref.frame(j)
            for field in (
                "position_in_world",
                "rotation_in_world",
                "velocity_in_world",
                "jacobian_in_world",
                "drift_in_world",
            ):
                np.testing.assert_allclose(
                    getattr(a, field), getattr(b, field), rtol=0, atol=TOL, err_msg=frame
                )


def _fk(dynamics, q, frame_id):
    frame = dynamics.compute(q, np.zeros_like(q), (frame_id,)).frame(frame_id)
    return frame.position_in_world, frame.rotation_in_world


@pytest.mark.parametrize("name", ROBOTS)
def test_frames_by_finite_differences(name):
    """J v = d/ds x(q + s v) (angular: log of the world-axes rotation), J̇q̇ = d/ds J(q + s q̇) q̇."""
    robot, _, mj_dyn, _ = _backends(name)
    model = mj_dyn.model
    rng = np.random.default_rng(2)
    eps = 1e-6
    for frame in (robot.tool_frame, model.frame_names[len(model.frame_names) // 2]):
        fid = model.frame_id(frame)
        q, dq = _inside(rng, model)
        state = mj_dyn.compute(q, dq, (fid,)).frame(fid)
        jac_fd = np.zeros((6, model.nv))
        for j in range(model.nv):
            step = np.zeros(model.nv)
            step[j] = eps
            p_plus, r_plus = _fk(mj_dyn, q + step, fid)
            p_minus, r_minus = _fk(mj_dyn, q - step, fid)
            jac_fd[:3, j] = (p_plus - p_minus) / (2 * eps)
            jac_fd[3:, j] = pin.log3(r_plus @ r_minus.T) / (2 * eps)
        np.testing.assert_allclose(state.jacobian_in_world, jac_fd, atol=1e-8, err_msg=frame)
        j_plus = mj_dyn.compute(q + eps * dq, dq, (fid,)).frame(fid).jacobian_in_world
        j_minus = mj_dyn.compute(q - eps * dq, dq, (fid,)).frame(fid).jacobian_in_world
        drift_fd = (j_plus - j_minus) / (2 * eps) @ dq
        np.testing.assert_allclose(state.drift_in_world, drift_fd, atol=1e-7, err_msg=frame)


# --- controller ---------------------------------------------------------------------------------


def _stack(robot: RobotDescription, p0: np.ndarray, r0: np.ndarray) -> Stack:
    pose = Pose(robot.tool_frame, p0 + np.array([0.03, -0.02, 0.01]), r0)
    return Stack([Level([pose], name="main"), Level([JointPosture(robot.home_q)])])


@pytest.mark.parametrize("name", ROBOTS)
def test_controller_torque_same_with_either_dynamics(name):
    robot, pin_dyn, *_ = _backends(name)
    fid = pin_dyn.model.frame_id(robot.tool_frame)
    home = pin_dyn.compute(robot.home_q, np.zeros(len(robot.home_q)), (fid,)).frame(fid)
    p0, r0 = home.position_in_world, home.rotation_in_world
    with_mujoco = Controller(robot, _stack(robot, p0, r0), dynamics="mujoco")
    with_pinocchio = Controller(robot, _stack(robot, p0, r0), dynamics="pinocchio")
    assert isinstance(with_mujoco.dynamics, MujocoDynamics)
    rng = np.random.default_rng(5)
    for k in range(4):
        q = robot.home_q + 0.1 * rng.uniform(-1, 1, len(robot.home_q))
        dq = 0.5 * rng.uniform(-1, 1, len(q))
        tau_mj = with_mujoco.compute(q, dq, t=0.01 * k).tau
        tau_pin = with_pinocchio.compute(q, dq, t=0.01 * k).tau
        np.testing.assert_allclose(tau_mj, tau_pin, rtol=0, atol=TOL)


# --- errors -------------------------------------------------------------------------------------


def test_bad_input():
    """The dynamics backend's input checks (the simulator's: test_simulators.py)."""
    _, _, mj_dyn, _ = _backends("arm6")
    n = mj_dyn.model.nv
    with pytest.raises(ShapeError, match=rf"q must have shape \({n},\), got \(5,\)"):
        mj_dyn.compute(np.zeros(5), np.zeros(n))
    with pytest.raises(ShapeError, match=r"dq must have shape"):
        mj_dyn.compute(np.zeros(n), np.zeros((n, 1)))
    with pytest.raises(NonFiniteError):
        mj_dyn.compute(np.full(n, np.nan), np.zeros(n))
    for bad in (-1, 999, "tool0"):
        with pytest.raises(TaskError, match=r"is not a frame of 'arm6'.*tool0"):
            mj_dyn.compute(np.zeros(n), np.zeros(n), (bad,))
    with pytest.raises(TaskError, match="not computed"):
        mj_dyn.compute(np.zeros(n), np.zeros(n)).frame(0)


def test_divergence_raises_instead_of_silent_reset(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to ./MUJOCO_LOG.TXT
    _, _, _, sim = _backends("arm6")
    n = len(sim.joint_names)
    sim.reset(np.zeros(n))
    with pytest.raises(NonFiniteError, match=r"diverged at t = 0.002 s"):
        sim.step(np.full(n, 1e12))  # q̈ beyond MuJoCo's 1e10: flagged, not silently reset
    assert sim.reset(np.zeros(n)).time == 0.0
    assert np.abs(sim.step(np.zeros(n)).q).max() < 1e-3  # usable again: one ordinary step


def test_bad_robot_files(tmp_path, arm6):
    urdf = tmp_path / "gone.urdf"
    urdf.write_text(arm6.urdf_path.read_text())
    gone = RobotDescription("gone", urdf, "tool0", arm6.home_q)
    urdf.unlink()
    with pytest.raises(TaskError, match=r"robot 'gone': cannot read the URDF .*gone\.urdf"):
        MujocoDynamics(gone)

    def robot_from(text: str, name: str) -> RobotDescription:
        path = tmp_path / f"{name}.urdf"
        path.write_text(text)
        return RobotDescription(name, path, "tool0", arm6.home_q)

    with pytest.raises(TaskError, match="Pinocchio cannot read it as a URDF: Error=XML_ERROR"):
        MujocoSimulator(robot_from("<robot name='x'><link", "broken"))
    with pytest.raises(TaskError, match="Could not find the 'robot' element"):
        MujocoSimulator(robot_from("<mujoco/>", "mjcf"))
    floating = arm6.urdf_path.read_text().replace('type="fixed"', 'type="floating"')
    with pytest.raises(TaskError, match=r"one-DOF joints .*tool0_joint \(floating\)"):
        MujocoDynamics(robot_from(floating, "floating"))
    meshed = arm6.urdf_path.read_text().replace(
        '<geometry><cylinder radius="0.1" length="0.1"/></geometry>',
        '<geometry><mesh filename="package://nowhere/base.stl"/></geometry>',
    )
    with pytest.raises(
        TaskError,
        match=r"robot 'meshed': mesh 'package://nowhere/base.stl' of .*meshed\.urdf not found: "
        r"no package directories",
    ):
        MujocoDynamics(robot_from(meshed, "meshed"))
    absent = meshed.replace("package://nowhere/base.stl", str(tmp_path / "absent.stl"))
    with pytest.raises(TaskError, match=r"robot 'absent': mesh .*absent\.stl' of .*absent\.urdf"):
        MujocoSimulator(robot_from(absent, "absent"))
    (tmp_path / "broken.stl").write_bytes(b"not a mesh")  # exists, but MuJoCo cannot read it
    broken = meshed.replace("package://nowhere/base.stl", str(tmp_path / "broken.stl"))
    with pytest.raises(TaskError, match=r"robot 'unreadable': MuJoCo could not compile .*\.urdf"):
        MujocoSimulator(robot_from(broken, "unreadable"))


def test_viewer_without_display_raises(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    _, _, _, sim = _backends("arm6")
    with pytest.raises(NoDisplayError, match="needs a display") as info:
        sim.launch_viewer()
    assert isinstance(info.value, TaskstackError)


def test_old_mujoco_is_refused(monkeypatch, arm6):
    monkeypatch.setattr(load_mujoco(), "__version__", "3.9.2")
    with pytest.raises(MissingDependencyError, match=r"mujoco >= 3\.10, found 3\.9\.2"):
        MujocoDynamics(arm6)


def test_missing_mujoco(monkeypatch, arm6):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    for factory in (MujocoDynamics, MujocoSimulator):
        with pytest.raises(MissingDependencyError, match=r"pip install 'taskstack\[mujoco\]'"):
            factory(arm6)


def test_plugin_registers_without_importing_mujoco():
    code = (
        "import sys\n"
        "import taskstack_mujoco.plugin as plugin\n"
        "from taskstack.plugins import build_registry\n"
        "r = build_registry([plugin], entry_points=False)\n"
        "assert 'mujoco' in r.simulators and 'mujoco' in r.dynamics\n"
        "assert 'mujoco' not in sys.modules, 'registering imported mujoco'\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
