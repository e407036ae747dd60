"""The shipped scenarios. Each works on any registered robot: targets are placed relative to where
the robot's tool frame starts."""

from __future__ import annotations

import numpy as np

from taskstack.references import MinimumJerk
from taskstack.scenarios import Scenario, ScenarioContext
from taskstack.stack import Level, Stack
from taskstack.tasks import JointPosture, Orientation, Pose, Position

#: Tool displacement of the pose step, m, world axes.
STEP_IN_WORLD = np.array([0.05, -0.04, 0.06])
#: ramped_lock timeline, s.
LOCK_START, LOCK_END, LOCK_RAMP = 1.0, 2.0, 0.4
#: priority_move: the elbow posture's offset (rad) and when it moves up and back down (s).
ELBOW_OFFSET, PROMOTE_AT, DEMOTE_AT, MOVE_OVER = 0.2, 1.0, 2.2, 0.5


def pose_step(context: ScenarioContext) -> Stack:
    """The tool's position steps by STEP_IN_WORLD at t = 0, its orientation held; joint posture
    below. With the paper's gains 400 / 40 the step response is critically damped."""
    start = context.frame()
    pose = Pose(
        context.robot.tool_frame,
        position=np.array(start.position_in_world) + context.param("step_scale") * STEP_IN_WORLD,
        rotation=np.array(start.rotation_in_world),
    )
    return Stack([Level([pose], name="main"), Level([JointPosture(context.q0)], name="posture")])


def ramped_lock(context: ScenarioContext) -> Stack:
    """The tool moves 0.2 m along world y (minimum jerk, 0.5 → 2.5 s), orientation held; a lock of
    the first joint (holding it where it is) at a new top level ramps in over 0.4 s from 1 s and
    out from 2 s. On a 6-DOF arm the tool leaves its path while the lock holds and rejoins it
    after; a redundant arm (the Panda) keeps tracking with its other joints. The torque stays
    continuous either way."""
    start = context.frame()
    p0 = np.array(start.position_in_world)
    path = MinimumJerk(p0, p0 + np.array([0.0, 0.2, 0.0]), duration=2.0, start_time=0.5)
    pose = Pose(context.robot.tool_frame, position=path, rotation=np.array(start.rotation_in_world))
    stack = Stack([Level([pose], name="main"), Level([JointPosture(context.q0)], name="posture")])
    stack.add_level("lock", above="main")
    first_joint = context.model.joint_names[0]
    lock = JointPosture(joints=[first_joint], name="lock")  # holds where it is when it starts
    ramp, begin = context.param("lock_ramp"), context.param("lock_start")
    stack.insert(lock, into="lock", over=ramp, at=begin)
    stack.remove(lock, over=ramp, at=begin + (LOCK_END - LOCK_START))
    return stack


def priority_move(context: ScenarioContext) -> Stack:
    """A continuous change of priority (``stack.move``): the tool's position follows a path
    (0.15 m along world y, 0.5 → 2.5 s) above its orientation (held), above a posture of the
    third joint (the elbow of arm6 and the UR5; ELBOW_OFFSET rad from the start) and the full
    posture. From PROMOTE_AT the elbow posture moves up to the position's level, above the
    orientation, over MOVE_OVER s: on a 6-DOF arm the orientation gives way and the elbow turns to
    its target (traded off with the position at equal priority), on the Panda the seventh joint
    keeps the orientation; from DEMOTE_AT it moves back below and the orientation returns. The
    torque stays continuous through both moves."""
    start = context.frame()
    p0 = np.array(start.position_in_world)
    path = MinimumJerk(p0, p0 + np.array([0.0, 0.15, 0.0]), duration=2.0, start_time=0.5)
    tool = context.robot.tool_frame
    third = context.model.joint_names[2]
    elbow = JointPosture(
        context.q0[2:3] + context.param("elbow_offset"), joints=[third], name="elbow",
        kp=100.0, kv=20.0,
    )  # fmt: skip
    over = context.param("move_over")
    stack = Stack([
        Level([Position(tool, path)], name="position"),
        Level([Orientation(tool, np.array(start.rotation_in_world))], name="orientation"),
        Level([elbow], name="elbow"),
        Level([JointPosture(context.q0)], name="posture"),
    ])  # fmt: skip
    stack.move(elbow, to="position", over=over, at=PROMOTE_AT)  # above the orientation
    stack.move(elbow, to="elbow", over=over, at=DEMOTE_AT)  # and back below it
    return stack


POSE_STEP = Scenario(
    pose_step,
    duration=1.5,
    summary="tool position step, critically damped",
    parameters={"step_scale": 1.0},  # × STEP_IN_WORLD
)
RAMPED_LOCK = Scenario(
    ramped_lock,
    duration=3.5,
    summary="tool path with a joint lock ramped in and out (IDVA)",
    parameters={"lock_ramp": LOCK_RAMP, "lock_start": LOCK_START},  # s; out 1 s after it starts
)
PRIORITY_MOVE = Scenario(
    priority_move,
    duration=3.5,
    summary="an elbow posture moved above the tool's orientation and back (stack.move)",
    parameters={"elbow_offset": ELBOW_OFFSET, "move_over": MOVE_OVER},  # rad, s
)
