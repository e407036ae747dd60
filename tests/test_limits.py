"""Joint-limit task group: buffers, activations, commands, overrides and errors."""

from __future__ import annotations

import numpy as np
import pytest

from taskstack import Controller, JointLimits, JointPosture, Level, Stack
from taskstack.errors import UnknownJointError, ValueRangeError


def _parts(task, dynamics, q, dq=None):
    task.bind(dynamics.model)
    state = dynamics.compute(q, np.zeros(6) if dq is None else dq)
    return dict(task.evaluate_parts(state, 0.0))


def test_paper_limits_buffers_and_commands(dynamics):
    limits = JointLimits(lower=-0.78, upper=0.78, buffer=0.15, kp=400.0, kv=40.0)
    q = np.array([0.0, 0.705, -0.70, 0.79, -0.63, 0.5])
    dq = np.array([0.0, 0.2, -0.1, 0.0, 0.0, 0.0])
    parts = _parts(limits, dynamics, q, dq)
    names = dynamics.model.joint_names
    assert list(parts) == [f"joint_limits:{j}" for j in names]
    h = [parts[f"joint_limits:{j}"].activation for j in names]
    assert (
        h[0] == 0.0
        and h[1] == pytest.approx(0.5)
        and h[2] == pytest.approx(0.5 * (1 + np.cos(np.pi * 0.08 / 0.15)))
        and h[3] == 1.0
    )
    assert h[4] == 0.0 and h[5] == 0.0
    shoulder = parts["joint_limits:shoulder_pitch"]
    np.testing.assert_array_equal(shoulder.jacobian, np.eye(6)[1:2])
    np.testing.assert_allclose(shoulder.command, [400 * (0.63 - 0.705) - 40 * 0.2])  # to the edge
    elbow = parts["joint_limits:elbow_pitch"]
    np.testing.assert_allclose(elbow.command, [400 * (-0.63 + 0.70) - 40 * -0.1])
    np.testing.assert_allclose(elbow.error, [-0.63 + 0.70])


def test_defaults_from_the_robot_and_overrides(dynamics):
    model = dynamics.model
    default = JointLimits()
    default.bind(model)
    np.testing.assert_allclose(default.lower, model.position_lower)
    np.testing.assert_allclose(default.buffer, 0.15)
    custom = JointLimits(upper={"elbow_pitch": 1.0}, buffer=[0.1] * 6, joints=["elbow_pitch"])
    parts = _parts(custom, dynamics, np.array([0, 0, 0.95, 0, 0, 0]))
    assert list(parts) == ["joint_limits:elbow_pitch"]
    assert parts["joint_limits:elbow_pitch"].activation == pytest.approx(
        0.5 * (1 + np.cos(np.pi * 0.5))
    )


def test_errors(dynamics):
    with pytest.raises(ValueRangeError, match=r"buffer must be in \(0, \(upper − lower\)/2\]"):
        JointLimits(lower=-0.1, upper=0.1, buffer=0.15).bind(dynamics.model)
    with pytest.raises(UnknownJointError, match="elbow_pitch"):
        JointLimits(joints=["elbow"]).bind(dynamics.model)


def test_group_in_a_controller_only_acts_in_its_buffer(arm6):
    """Outside every buffer the limit level is absent: τ equals the stack without it, exactly."""
    posture = [JointPosture(arm6.home_q + 0.1)]
    with_limits = Controller(arm6, Stack([Level([JointLimits()], name="limits"), posture]))
    without = Controller(arm6, Stack([[JointPosture(arm6.home_q + 0.1)]]))
    q = arm6.home_q
    record = with_limits.compute(q, np.zeros(6), 0.0)
    np.testing.assert_array_equal(record.tau, without.compute(q, np.zeros(6), 0.0).tau)
    assert record.engine.dropped == 6 and record.tasks["joint_limits:elbow_pitch"].activation == 0.0


def test_joint_list_is_checked():
    from taskstack.errors import TaskError

    for joints in (["elbow_pitch", "elbow_pitch"], 5, "elbow_pitch", [1]):
        with pytest.raises(TaskError, match=r"distinct joint names|sequence of joint names"):
            JointLimits(joints=joints)


def test_velocity_limits_buffer_activation_and_command(dynamics):
    from taskstack import JointVelocityLimits

    task = JointVelocityLimits(limits=2.0, fraction=0.75, kd=10.0)
    task.bind(dynamics.model)
    n = dynamics.model.nv
    q = np.zeros(n)
    speeds = np.array([0.0, 1.4, 1.5, 1.75, -2.0, 3.0])[:n]
    parts = {p.name: p for p in task.parts(dynamics.compute(q, speeds), 0.0)}
    names = dynamics.model.joint_names
    h = [parts[j].activation for j in names]
    np.testing.assert_allclose(h, [0.0, 0.0, 0.0, 0.5, 1.0, 1.0][:n], atol=1e-12)
    # commanded back to the buffer's inner edge, with the sign of the motion
    assert parts[names[3]].command[0] == pytest.approx(10.0 * (1.5 - 1.75))
    assert parts[names[4]].command[0] == pytest.approx(10.0 * (-1.5 + 2.0))
    assert parts[names[4]].jacobian[0].tolist() == np.eye(n)[4].tolist()
    # C¹ in |q̇| across the buffer
    grid = np.linspace(1.4, 2.1, 701)
    values = []
    for v in grid:
        state = dynamics.compute(q, np.full(n, v))
        values.append(task.parts(state, 0.0)[0].activation)
    slope = np.diff(values) / np.diff(grid)
    assert np.all(slope >= -1e-12) and slope.max() == pytest.approx(np.pi / 2 / 0.5, rel=1e-2)


def test_velocity_limits_checks(dynamics):
    from taskstack import JointVelocityLimits
    from taskstack.errors import TaskError

    for fraction in (0.0, 1.0, 1.5):
        with pytest.raises(ValueRangeError, match="fraction"):
            JointVelocityLimits(fraction=fraction)
    with pytest.raises(TaskError, match=r"distinct joint names|sequence of joint names"):
        JointVelocityLimits(joints=["a", "a"])
    bad = JointVelocityLimits(limits={dynamics.model.joint_names[0]: 0.0})
    with pytest.raises(ValueRangeError, match="velocity limit must be finite and > 0"):
        bad.bind(dynamics.model)
    with pytest.raises(UnknownJointError):
        JointVelocityLimits(joints=["elbow"]).bind(dynamics.model)
