"""A catalogue of bad inputs across the public API: each raises a specific TaskstackError whose
message names what was wrong and, where there is a choice, what would be valid."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from taskstack import Controller, JointLimits, JointPosture, Level, Pose, Position, Stack
from taskstack.engine import Block, solve
from taskstack.errors import (
    ActivationError,
    DataError,
    MassMatrixError,
    NonFiniteError,
    ShapeError,
    StackError,
    TaskError,
    TaskstackError,
    TimeError,
    UnknownFrameError,
    UnknownJointError,
    UnknownNameError,
    ValueRangeError,
)
from taskstack.faults import Faults
from taskstack.log import RunLog
from taskstack.plugins import registry
from taskstack.robots import load
from taskstack.runner import run
from taskstack.saturation import TorqueLimits
from taskstack.scenarios import run_scenario

ARM6 = load("arm6")
A3 = np.eye(3)


def _one_block(jacobian: object = None, command: object = None, h: float = 1.0) -> Block:
    return Block(np.ones((1, 3)) if jacobian is None else jacobian,
                 np.ones(1) if command is None else command, h)  # fmt: skip


def _controller(**options: object) -> Controller:
    return Controller(ARM6, Stack([[JointPosture()]]), **options)


def _stack() -> Stack:
    return Stack([[JointPosture()]])


def _ran_at(t: float) -> Controller:
    controller = _controller()
    controller.compute(np.array(ARM6.home_q), np.zeros(6), t)
    return controller


def _integrator():
    return registry().simulators.get_obj("integrator")(ARM6)


def _file(tmp_name: str, content: bytes) -> object:
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp()) / tmp_name
    path.write_bytes(content)
    return path


CASES: list[tuple[str, Callable[[], object], type[TaskstackError], str]] = [
    # -- the engine ------------------------------------------------------------------------------
    ("A not symmetric", lambda: solve(np.array([[1, 2, 0], [0, 1, 0], [0, 0, 1.0]]), [[_one_block()]]),
     MassMatrixError, "must be symmetric"),
    ("A not positive definite", lambda: solve(-A3, [[_one_block()]]), MassMatrixError,
     "positive definite; smallest eigenvalue -1"),
    ("A with NaN", lambda: solve(np.full((3, 3), np.nan), [[_one_block()]]), NonFiniteError,
     "mass matrix A holds non-finite"),
    ("A not square", lambda: solve(np.ones((2, 3)), [[_one_block()]]), ShapeError, "square"),
    ("levels a Block", lambda: solve(A3, _one_block()), ShapeError, "sequence of levels"),
    ("level item not a Block", lambda: solve(A3, [[3]]), ShapeError, "level 0 item 0 must be a Block"),
    ("Jacobian columns", lambda: solve(A3, [[_one_block(np.ones((1, 4)))]]), ShapeError,
     r"must have shape \(1, 3\) to match A"),
    ("command shape", lambda: Block(np.ones((2, 3)), np.ones(3)), ShapeError, r"shape \(2,\)"),
    ("Jacobian 1-D", lambda: Block(np.ones(3), np.ones(1)), ShapeError, "block jacobian must have"),
    ("Jacobian without rows", lambda: Block(np.ones((0, 3)), np.ones(0)), ShapeError, "no rows"),
    ("activation above 1", lambda: _one_block(h=1.5), ActivationError, r"in \[0, 1\], got 1.5"),
    ("activation NaN", lambda: _one_block(h=float("nan")), ActivationError,
     r"activation must lie in \[0, 1\], got nan"),
    ("command NaN", lambda: _one_block(command=np.array([np.nan])), NonFiniteError,
     "block command holds non-finite"),
    ("max_subsets 0", lambda: solve(A3, [[_one_block()]], max_subsets=0), ValueRangeError, ">= 1"),
    ("max_subsets float", lambda: solve(A3, [[_one_block()]], max_subsets=2.5), ValueRangeError,
     "must be an int"),
    ("method unknown", lambda: solve(A3, [[_one_block()]], method="fast"), ValueRangeError,
     "'exact' or 'ordered'"),
    ("rank_rtol negative", lambda: solve(A3, [[_one_block()]], rank_rtol=-1.0), ValueRangeError,
     r"rank_rtol must be a number in \[0, 1e-3\)"),
    # -- the controller --------------------------------------------------------------------------
    ("robot not a description", lambda: Controller(3, _stack()), TaskError, "RobotDescription"),
    ("robot unknown", lambda: Controller("r2d2", _stack()), UnknownNameError,
     "unknown robot 'r2d2'; valid robots: 'arm6'"),
    ("stack not a Stack", lambda: Controller(ARM6, [[JointPosture()]]), TaskError, "must be a Stack"),
    ("engine unknown", lambda: _controller(engine="turbo"), TaskError, "'fast' or 'reference'"),
    ("torque_limits unknown", lambda: _controller(torque_limits="clip"), TaskError,
     "'report' or 'enforce'"),
    ("effort limits length", lambda: _controller(effort_limits=[1.0] * 3), ShapeError,
     r"torque limits must have shape \(6,\)"),
    ("effort limit zero", lambda: _controller(effort_limits=[0.0] * 6), ValueRangeError, "> 0 N·m"),
    ("effort limit unknown joint", lambda: _controller(effort_limits={"elbow": 5.0}),
     UnknownJointError, "unknown joint 'elbow'; valid joints: 'base_yaw'"),
    ("q shape", lambda: _controller().compute(np.zeros(5), np.zeros(6), 0.0), ShapeError,
     r"q must have shape \(6,\), got \(5,\)"),
    ("dq shape", lambda: _controller().compute(np.zeros(6), np.zeros(7), 0.0), ShapeError,
     r"dq must have shape \(6,\)"),
    ("q NaN", lambda: _controller().compute(np.full(6, np.nan), np.zeros(6), 0.0), NonFiniteError,
     "q holds non-finite"),
    ("t NaN", lambda: _controller().compute(np.zeros(6), np.zeros(6), float("nan")),
     NonFiniteError, "time t must be finite"),
    ("time backwards", lambda: _ran_at(1.0).compute(np.zeros(6), np.zeros(6), 0.5), TimeError,
     "time went backwards: t = 0.5 s after a tick at 1.0 s"),
    ("frame unknown", lambda: _controller().frame("hand", np.zeros(6)), UnknownFrameError,
     "unknown frame 'hand'; valid frames:"),
    # -- stacks and levels -----------------------------------------------------------------------
    ("Stack without levels", lambda: Stack([]), StackError, "at least one Level"),
    ("Level of a non-task", lambda: Level([3]), StackError, "holds Task objects, got 3"),
    ("Level name empty", lambda: Level([JointPosture()], name=""), StackError, "non-empty string"),
    ("Level filter wrong", lambda: Level([JointPosture()], singular=3), StackError,
     "'auto', a SingularFilter or None"),
    ("insert a non-task", lambda: _stack().insert(3, "level0"), StackError, "only Task objects"),
    ("insert a duplicate name", lambda: _stack().insert(JointPosture(), "level0"), StackError,
     "already in the stack; pass name="),
    ("insert into unknown level", lambda: _stack().insert(JointPosture(name="p2"), "top"),
     UnknownNameError, "unknown level 'top'; valid levels: 'level0'"),
    ("remove unknown task", lambda: _stack().remove("nope"), UnknownNameError,
     "unknown task 'nope'; valid tasks: 'posture'"),
    ("add_level above and below", lambda: _stack().add_level("x", above="level0", below="level0"),
     StackError, "at most one of above= and below="),
    # -- tasks -----------------------------------------------------------------------------------
    ("task name empty", lambda: JointPosture(name=""), TaskError, "non-empty string"),
    ("gain negative", lambda: Position("tool0", kp=-1.0), ValueRangeError, "kp must be >= 0"),
    ("position target shape", lambda: Pose("tool0", position=np.ones(4)), ShapeError,
     r"target must have shape \(3,\), got \(4,\)"),
    ("rotation target not a rotation", lambda: Pose("tool0", rotation=np.ones((3, 3))), TaskError,
     "must be a rotation matrix"),
    ("frame unknown at bind", lambda: Controller(ARM6, Stack([[Position("hand")]])),
     UnknownFrameError, "unknown frame 'hand'"),
    ("posture joint unknown", lambda: Controller(ARM6, Stack([[JointPosture([0.0], joints=["elbow"])]])),
     UnknownJointError, "unknown joint 'elbow'; valid joints: 'base_yaw'"),
    ("limits lower above upper", lambda: Controller(ARM6, Stack([[JointLimits(
        lower={"base_yaw": 1.0}, upper={"base_yaw": 0.5})]])), ValueRangeError,
     "lower limit 1 rad must be below the upper limit 0.5 rad"),
    ("limits buffer too wide", lambda: Controller(ARM6, Stack([[JointLimits(
        lower={"base_yaw": -0.1}, upper={"base_yaw": 0.1})]])), ValueRangeError,
     "buffer must be in"),
    # -- runs ------------------------------------------------------------------------------------
    ("duration zero", lambda: run(_controller(), _integrator(), 0.0), ValueRangeError, "duration"),
    ("duration below two ticks", lambda: run(_controller(), _integrator(), 0.002),
     ValueRangeError, "shorter than two control periods"),
    ("control period not a multiple", lambda: run(_controller(), _integrator(), 1.0,
     control_period=0.003), ValueRangeError, "whole multiple of the simulator step"),
    ("q0 shape", lambda: run(_controller(), _integrator(), 1.0, q0=np.zeros(3)), ShapeError, "shape"),
    ("scenario unknown", lambda: run_scenario("dance"), UnknownNameError,
     "unknown scenario 'dance'; valid scenarios:"),
    ("simulator unknown", lambda: run_scenario("pose_step", simulator="gazebo"), UnknownNameError,
     "valid simulators"),
    ("scenario duration negative", lambda: run_scenario("pose_step", simulator="integrator",
     duration=-1.0), ValueRangeError, "duration"),
    # -- faults and limits -----------------------------------------------------------------------
    ("mass scale zero", lambda: Faults(mass_scale=0.0), ValueRangeError, "must be a number > 0"),
    ("mass scale unknown link", lambda: Faults(mass_scale={"hand": 2.0}).simulated(ARM6),
     UnknownNameError, "unknown link 'hand'; valid links:"),
    ("noise negative", lambda: Faults(dq_noise=-0.1), ValueRangeError, "standard deviation >= 0"),
    ("delay negative", lambda: Faults(delay=-1), ValueRangeError, "whole number of ticks >= 0"),
    ("drop certain", lambda: Faults(drop=1.0), ValueRangeError, r"probability in \[0, 1\)"),
    ("torque limit NaN", lambda: TorqueLimits.from_model(
        registry().dynamics.get_obj("pinocchio")(ARM6).model, [np.nan] * 6), NonFiniteError,
     "torque limits holds non-finite"),
    # -- files -----------------------------------------------------------------------------------
    ("log missing", lambda: RunLog.load("/nonexistent/log.npz"), DataError, "no run log at"),
    ("log is text", lambda: RunLog.load(_file("a.npz", b"hello")), DataError, "is not a run log"),
    ("log truncated zip", lambda: RunLog.load(_file("b.npz", b"PK\x03\x04" + b"\x00" * 30)),
     DataError, "is not a run log"),
]  # fmt: skip


def test_the_catalogue_is_large_enough():
    assert len(CASES) >= 60
    assert len({name for name, *_ in CASES}) == len(CASES)


@pytest.mark.parametrize(
    ("make", "error", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_raises_a_specific_error_naming_the_fault(make, error, message):
    with pytest.raises(error, match=message) as info:
        make()
    assert isinstance(info.value, TaskstackError)
    assert "allow_pickle" not in str(info.value)
