"""Built-in tasks: error conventions, PD law with feed-forward, selections, validation."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_state
from scipy.spatial.transform import Rotation

from taskstack.errors import (
    ActivationError,
    ShapeError,
    TargetError,
    TaskError,
    UnknownFrameError,
    UnknownJointError,
    ValueRangeError,
)
from taskstack.references import MinimumJerk, ReferenceSample, RotationMinimumJerk
from taskstack.tasks import Coordinates, JointPosture, Orientation, Pose, Position, Task
from taskstack.tasks.frame import rotation_error


def _evaluate(task, dynamics, q, dq, t=0.0):
    """Bind, and enter at (q, q̇) as a Controller does (an unset target holds there), then evaluate."""
    task.bind(dynamics.model)
    state = dynamics.compute(q, dq, task.frames())
    task.on_insert(state, t)
    return state, task.evaluate(state, t)


def test_position_pd_law_with_feedforward(dynamics):
    rng = np.random.default_rng(1)
    q, dq = random_state(rng, dynamics.model)
    path = MinimumJerk(np.zeros(3), np.array([0.3, -0.2, 0.1]), duration=2.0)
    task = Position("tool0", path, kp=100.0, kv=[10.0, 20.0, 30.0])
    state, ev = _evaluate(task, dynamics, q, dq, t=0.7)
    frame = state.frame(dynamics.model.frame_id("tool0"))
    ref = path.sample(0.7)
    expected = (
        100.0 * (ref.value - frame.position_in_world)
        + np.array([10.0, 20.0, 30.0]) * (ref.velocity - frame.velocity_in_world[:3])
        + ref.acceleration
    )
    np.testing.assert_allclose(ev.command, expected, atol=1e-12)
    np.testing.assert_allclose(ev.error, ref.value - frame.position_in_world, atol=1e-12)
    no_ff = Position("tool0", path, kp=100.0, kv=10.0, feedforward=False, name="noff")
    _, ev2 = _evaluate(no_ff, dynamics, q, dq, t=0.7)
    np.testing.assert_allclose(
        ev2.command,
        100.0 * (ref.value - frame.position_in_world) - 10.0 * frame.velocity_in_world[:3],
    )


def test_orientation_error_is_world_rotation_vector(dynamics):
    q = np.array([0.3, 0.5, 1.0, 0.2, 0.8, -0.4])
    fid = dynamics.model.frame_id("tool0")
    R = np.array(dynamics.compute(q, np.zeros(6), (fid,)).frame(fid).rotation_in_world)
    turn = np.array([0.05, -0.1, 0.2])
    target = Rotation.from_rotvec(turn).as_matrix() @ R  # turn applied in world axes
    task = Orientation("tool0", target, kp=400.0, kv=40.0)
    _, ev = _evaluate(task, dynamics, q, np.zeros(6))
    np.testing.assert_allclose(ev.error, turn, atol=1e-12)
    np.testing.assert_allclose(ev.command, 400.0 * turn, atol=1e-10)
    np.testing.assert_allclose(rotation_error(R, R), 0.0, atol=1e-15)


def test_pose_is_position_over_orientation(dynamics):
    rng = np.random.default_rng(2)
    q, dq = random_state(rng, dynamics.model)
    p_target, R_target = (
        np.array([0.4, 0.1, 0.6]),
        Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix(),
    )
    pose = Pose("tool0", p_target, R_target, kp=[1, 2, 3, 4, 5, 6], kv=7.0)
    _, ev = _evaluate(pose, dynamics, q, dq)
    _, ev_p = _evaluate(Position("tool0", p_target, kp=[1, 2, 3], kv=7.0), dynamics, q, dq)
    _, ev_o = _evaluate(Orientation("tool0", R_target, kp=[4, 5, 6], kv=7.0), dynamics, q, dq)
    for field in ("jacobian", "drift", "command", "compensated_command", "error"):
        np.testing.assert_allclose(
            getattr(ev, field), np.concatenate([getattr(ev_p, field), getattr(ev_o, field)])
        )


def test_joint_posture_subset(dynamics):
    task = JointPosture([0.1, -0.2], joints=["wrist_pitch", "shoulder_pitch"], kp=4.0, kv=2.0)
    q, dq = np.arange(6) * 0.1, np.arange(6) * 0.01
    _, ev = _evaluate(task, dynamics, q, dq)
    np.testing.assert_array_equal(ev.jacobian, np.eye(6)[[4, 1]])
    np.testing.assert_allclose(ev.error, [0.1 - 0.4, -0.2 - 0.1])
    np.testing.assert_allclose(ev.command, 4.0 * ev.error - 2.0 * dq[[4, 1]])
    assert task.dim == 2 and task.name == "posture:wrist_pitch,shoulder_pitch"


def test_an_unset_target_is_an_error_until_set_or_captured_at_insertion(dynamics):
    task = JointPosture()
    task.bind(dynamics.model)
    q0 = np.full(6, 0.2)
    state = dynamics.compute(q0, np.zeros(6))
    assert not task.has_target
    with pytest.raises(TargetError, match=r"task 'posture' has no target: .*set_target\(\.\.\.\)"):
        task.evaluate(state, 0.0)
    task.on_insert(state, 0.0)  # what a Controller does at the task's first tick in its stack
    assert task.has_target
    np.testing.assert_allclose(task.evaluate(state, 0.0).error, 0)
    later = task.evaluate(dynamics.compute(q0 + 0.1, np.zeros(6)), 0.1)
    np.testing.assert_allclose(later.error, -0.1)  # held, not re-latched
    task.on_insert(dynamics.compute(q0 + 0.3, np.zeros(6)), 0.2)  # a target already set stays
    np.testing.assert_allclose(task.target(state, 0.3), q0)
    task.set_target(None)  # none again: the next insertion captures anew
    assert not task.has_target


def test_set_target_from_configuration_holds_the_frame_there(dynamics):
    rng = np.random.default_rng(4)
    q, dq = random_state(rng, dynamics.model)
    pose = Pose("tool0", position=[0.3, 0.1, 0.4])
    pose.bind(dynamics.model)
    state = dynamics.compute(q, dq, pose.frames())
    frame = state.frame(dynamics.model.frame_id("tool0"))
    assert not pose.has_target  # its rotation is not set
    pose.on_insert(state, 0.0)  # captures the rotation only
    np.testing.assert_allclose(
        pose.error(state, 0.0)[:3], [0.3, 0.1, 0.4] - frame.position_in_world
    )
    np.testing.assert_allclose(pose.error(state, 0.0)[3:], 0, atol=1e-12)
    pose.set_target_from_configuration(state)  # both, explicitly
    np.testing.assert_allclose(pose.error(state, 0.0), 0, atol=1e-12)
    posture = JointPosture(joints=["shoulder_pitch", "wrist_roll_1"])
    posture.bind(dynamics.model)
    posture.set_target_from_configuration(state)
    np.testing.assert_allclose(posture.target(state, 0.0), q[[1, 3]])


class _Height(Task):
    """Error only: the base derives f* = kp e − kv J q̇."""

    dim = 1
    kp = np.array([100.0])
    kv = 20.0

    def on_bind(self, model):
        self._fid = model.frame_id("tool0")

    def frames(self):
        return (self._fid,)

    def jacobian(self, state):
        return state.frame(self._fid).jacobian_in_world[2:3]

    def drift(self, state):
        return state.frame(self._fid).drift_in_world[2:3]

    def error(self, state, t):
        return 0.5 - state.frame(self._fid).position_in_world[2:3]


def test_a_task_that_writes_its_error_gets_a_pd_command(dynamics):
    rng = np.random.default_rng(5)
    q, dq = random_state(rng, dynamics.model)
    task = _Height()
    state, ev = _evaluate(task, dynamics, q, dq)
    z_dot = ev.jacobian @ dq
    np.testing.assert_allclose(ev.command, 100.0 * ev.error - 20.0 * z_dot, rtol=1e-12)
    np.testing.assert_allclose(task.command(state, 0.0), ev.command, rtol=1e-12)
    task.kp = 400.0  # gains may change between ticks
    np.testing.assert_allclose(task.evaluate(state, 0.0).command, 400.0 * ev.error - 20.0 * z_dot)
    task.kv = [-1.0]
    with pytest.raises(ValueRangeError, match="task '_height' kv must be >= 0"):
        task.evaluate(state, 0.0)


def test_a_task_must_write_its_command_or_its_error():
    class Neither(Task):
        dim = 1

        def jacobian(self, state):
            return np.zeros((1, 6))

        def drift(self, state):
            return np.zeros(1)

    with pytest.raises(TaskError, match=r"writes neither command.*nor error"):
        Neither()

    class Speed(_Height):
        velocity_level = True

    with pytest.raises(TaskError, match="velocity-level: write command"):
        Speed()


def test_callable_and_sample_targets(dynamics):
    task = Position("tool0", lambda t: ReferenceSample(np.full(3, t), np.ones(3), np.zeros(3)))
    state, ev = _evaluate(task, dynamics, np.zeros(6), np.zeros(6), t=0.5)
    frame = state.frame(dynamics.model.frame_id("tool0"))
    np.testing.assert_allclose(ev.error, 0.5 - frame.position_in_world)
    np.testing.assert_allclose(ev.command, 400 * ev.error + 40 * np.ones(3))


def test_validation_messages(dynamics):
    with pytest.raises(ShapeError, match=r"shape \(3,\)"):
        Position("tool0", [1.0, 2.0])
    with pytest.raises(TaskError, match="rotation matrix"):
        Orientation("tool0", np.diag([1.0, 1.0, 2.0]))
    with pytest.raises(ValueRangeError, match="kp must be >= 0"):
        Position("tool0", kp=-1.0)
    with pytest.raises(ShapeError, match=r"kv must have shape \(6,\)"):
        Pose("tool0", kv=[1.0, 2.0])
    with pytest.raises(UnknownFrameError, match="tool0"):
        Position("hand").bind(dynamics.model)
    with pytest.raises(UnknownJointError, match="wrist_pitch"):
        JointPosture(joints=["wrist"]).bind(dynamics.model)
    with pytest.raises(TaskError, match="not bound"):
        JointPosture().evaluate(dynamics.compute(np.zeros(6), np.zeros(6)), 0.0)
    with pytest.raises(TaskError, match="sequence of joint names"):
        JointPosture(joints="base_yaw")
    with pytest.raises(TaskError, match="non-empty sequence of distinct joint names"):
        JointPosture(joints=[])
    with pytest.raises(ShapeError, match=r"task 'lock' target must have shape \(1,\), got \(3,\)"):
        JointPosture([0.1, 0.2, 0.3], joints=["base_yaw"], name="lock")
    with pytest.raises(ShapeError, match=r"task 'posture' target must have shape \(6,\)"):
        JointPosture([0.1, 0.2]).bind(dynamics.model)  # all joints: checked when bound


def test_reference_values_are_checked_with_the_task_name(dynamics):
    skewed = Orientation("tool0", lambda t: np.diag([1.0, 1.0, 1.0 + t]), name="wrist")
    skewed.bind(dynamics.model)
    state = dynamics.compute(np.zeros(6), np.zeros(6), skewed.frames())
    skewed.evaluate(state, 0.0)  # identity at t = 0
    with pytest.raises(TaskError, match="task 'wrist': orientation target must be a rotation"):
        skewed.evaluate(state, 0.5)
    short = Position("tool0", lambda t: np.zeros(2))
    short.bind(dynamics.model)
    with pytest.raises(ShapeError, match=r"task 'position:tool0' target must have shape \(3,\)"):
        short.evaluate(state, 0.0)


def test_orientation_feedforward_with_rotation_minimum_jerk(dynamics):
    q, dq = np.array([0.3, 0.5, 1.0, 0.2, 0.8, -0.4]), np.full(6, 0.2)
    fid = dynamics.model.frame_id("tool0")
    frame = dynamics.compute(q, dq, (fid,)).frame(fid)
    goal = Rotation.from_rotvec([0.0, 0.0, 0.5]).as_matrix() @ frame.rotation_in_world
    path = RotationMinimumJerk(np.array(frame.rotation_in_world), goal, duration=1.0)
    task = Orientation("tool0", path, kp=100.0, kv=20.0)
    _, ev = _evaluate(task, dynamics, q, dq, t=0.4)
    ref = path.sample(0.4)
    expected = (
        100.0 * rotation_error(ref.value, frame.rotation_in_world)
        + 20.0 * (ref.velocity - frame.velocity_in_world[3:])
        + ref.acceleration
    )
    np.testing.assert_allclose(ev.command, expected, atol=1e-10)


class _Broken(Task):
    dim = 2

    def __init__(self, jacobian_rows: int = 2, h: float = 1.0) -> None:
        super().__init__()
        self.rows, self.h = jacobian_rows, h

    def jacobian(self, state):
        return np.zeros((self.rows, 6))

    def drift(self, state):
        return np.zeros(2)

    def command(self, state, t):
        return np.zeros(2)

    def activation(self, state, t):
        return self.h


def test_base_checks_what_a_subclass_returns(dynamics):
    state = dynamics.compute(np.zeros(6), np.zeros(6))
    wrong = _Broken(jacobian_rows=3)
    wrong.bind(dynamics.model)
    with pytest.raises(ShapeError, match=r"jacobian must have shape \(2, 6\), got \(3, 6\)"):
        wrong.evaluate(state, 0.0)
    bad_h = _Broken(h=1.5)
    bad_h.bind(dynamics.model)
    with pytest.raises(ActivationError, match=r"\[0, 1\]"):
        bad_h.evaluate(state, 0.0)
    with pytest.raises(TaskError, match="defines no example"):
        _Broken.example(dynamics.model)
    assert bad_h.error(state, 0.0) is None


def test_an_attribute_set_after_the_base_initialiser_is_named():
    """default_name() reading an attribute __init__ sets after super().__init__(): the error says
    which and how to fix it (not AttributeError ... Did you mean: 'frames'?)."""
    from taskstack.errors import TaskError
    from taskstack.tasks import Task

    class Late(Task):
        dim = 1

        def __init__(self, frame: str) -> None:
            super().__init__()
            self.frame = frame

        def default_name(self) -> str:
            return f"late_{self.frame}"

        def jacobian(self, state):  # never reached: construction fails first
            return np.zeros((1, 6))

        def drift(self, state):
            return np.zeros(1)

        def command(self, state, t):
            return np.zeros(1)

    with pytest.raises(
        TaskError, match=r"Late.default_name\(\) reads the attribute 'frame'.*before calling super"
    ):
        Late("tool0")
    assert Late.__init__ is not None and Late.__mro__[1] is Task


def test_gains_of_built_in_tasks_are_their_tracking_gains(dynamics):
    position = Position("tool0", kp=100.0)
    np.testing.assert_array_equal(position.kp, [100.0] * 3)
    position.kp = [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(position.tracking.kp, [1.0, 2.0, 3.0])
    pose = Pose("tool0", kv=np.arange(6.0))
    np.testing.assert_array_equal(pose.kv, np.arange(6.0))
    pose.kp = 9.0
    np.testing.assert_array_equal(pose.orientation.tracking.kp, [9.0] * 3)
    posture = JointPosture()  # every joint: the dimension is known once bound
    posture.kp = 50.0
    posture.bind(dynamics.model)
    np.testing.assert_array_equal(posture.kp, [50.0] * 6)
    with pytest.raises(ValueRangeError, match="kv must be >= 0"):
        posture.kv = -1.0


def test_derived_gains_follow_an_array_edited_in_place(dynamics):
    task = _Height()
    task.kp = np.array([100.0])
    state, ev = _evaluate(task, dynamics, np.zeros(6), np.zeros(6))
    task.kp[0] = 5.0
    np.testing.assert_allclose(task.evaluate(state, 0.0).command, 5.0 * ev.error)


def test_plugin_mistakes_in_the_task_contract_are_named(dynamics):
    class OldApi(_Height):
        def coordinate_units(self):
            return ("m",)

    with pytest.raises(TaskError, match=r"defines coordinate_units.*return Coordinates\("):
        OldApi()

    class MethodTarget(_Height):
        def has_target(self):
            return False

    with pytest.raises(TaskError, match="has_target must be a property"):
        MethodTarget()

    class BareCoordinates(_Height):
        def coordinates(self, state, t):
            return np.zeros(1)

    with pytest.raises(TaskError, match=r"returned ndarray; it returns taskstack.tasks.Coordinates"):
        _evaluate(BareCoordinates(), dynamics, np.zeros(6), np.zeros(6))

    class WrongUnits(_Height):
        def coordinates(self, state, t):
            return Coordinates(np.zeros(1), None, ("m", "m"))

    with pytest.raises(ShapeError, match="2 given for 1 coordinates"):
        _evaluate(WrongUnits(), dynamics, np.zeros(6), np.zeros(6))


def test_target_messages_name_the_task_the_user_made(dynamics):
    pose = Pose("tool0")
    with pytest.raises(TaskError, match=r"task 'pose:tool0 position' is not bound"):
        pose.set_target_from_configuration(dynamics.compute(np.zeros(6), np.zeros(6)))
    posture = JointPosture(joints=["base_yaw"])
    with pytest.raises(TaskError, match=r"task 'posture:base_yaw' is not bound"):
        posture.set_target_from_configuration(dynamics.compute(np.zeros(6), np.zeros(6)))
    pose.bind(dynamics.model)
    with pytest.raises(TargetError, match=r"task 'pose:tool0 position' has no target"):
        pose.evaluate(dynamics.compute(np.zeros(6), np.zeros(6), pose.frames()), 0.0)


def test_joint_lists_may_be_any_ordered_collection():
    assert JointPosture(joints=np.array(["base_yaw", "wrist_pitch"])).joints == (
        "base_yaw",
        "wrist_pitch",
    )
    assert JointPosture(joints=(j for j in ["base_yaw"])).joints == ("base_yaw",)
    with pytest.raises(TaskError, match="ordered sequence of joint names"):
        JointPosture(joints={"base_yaw", "wrist_pitch"})
