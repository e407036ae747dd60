"""The arm driven into its stretched (singular) configuration: the torque stays bounded.

Run: ``python examples/singularity.py``. arm6's tool is sent along a 2 s path to a point 4 cm
beyond its reach (along shoulder → tool), so the arm stretches into the elbow singularity. The
pose level is filtered by default (spec §6, thresholds from the robot): the direction that becomes
hard to move fades (its h falls) instead of being inverted, the arm comes to rest short of the
target, and the torque stays within the effort limits. With ``JointVelocityLimits`` at the top the
joints also stay below their velocity limits; without the filter (``singular=False``) the run
diverges. Prints, per variant, the largest |τ|/effort limit and |q̇|/velocity limit, the final h
of the faded direction, and the largest torque step at 2 ms and 1 ms ticks (it halves: the torque
is continuous, if steep where the direction fades fast). Embedded integrator, about 6 s.
"""

from __future__ import annotations

import warnings

import numpy as np

from taskstack import Controller, JointPosture, JointVelocityLimits, Level, Pose, Stack
from taskstack.errors import DivergenceError, VelocityLimitWarning
from taskstack.log import RunLog
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import RobotDescription, load
from taskstack.runner import run

#: How far beyond the arm's reach the target lies, m.
BEYOND = 0.04


def stretched_run(
    robot: RobotDescription, *, singular: bool = True, velocity_limits: bool = False,
    dt: float = 0.002,
) -> tuple[RunLog, Controller, np.ndarray]:  # fmt: skip
    """The tool's path to BEYOND past its reach; the log, the controller and the target (m)."""
    pose = Pose(robot.tool_frame, singular=singular)
    levels = [Level([pose], name="main"), Level([JointPosture()], name="posture")]
    if velocity_limits:
        levels.insert(0, Level([JointVelocityLimits()], name="limits"))
    controller = Controller(robot, Stack(levels))
    frame = controller.frame
    shoulder = controller.model.joint_names[1]
    stretched = np.zeros(len(robot.home_q))  # arm6 straight up: its longest reach
    reach = np.linalg.norm(
        frame(robot.tool_frame, stretched).position_in_world
        - frame(shoulder, stretched).position_in_world
    )
    p_shoulder = frame(shoulder, robot.home_q).position_in_world
    start = frame(robot.tool_frame, robot.home_q).position_in_world
    outward = (start - p_shoulder) / np.linalg.norm(start - p_shoulder)
    target = p_shoulder + (reach + BEYOND) * outward
    pose.set_target(position=MinimumJerk(start, target, duration=2.0, start_time=0.0))
    simulator = registry().simulators.get_obj("integrator")(robot, dt=dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", VelocityLimitWarning)  # measured below instead
        log = run(controller, simulator, duration=3.0)
    return log, controller, target


def main() -> None:
    robot = load("arm6")
    steps = {}
    for label, velocity_limits in (("filter", False), ("filter + velocity limits", True)):
        log, controller, target = stretched_run(robot, velocity_limits=velocity_limits)
        model = controller.model
        torque = np.abs(log.tau).max(axis=0) / model.effort_limit
        speed = np.abs(log.dq).max(axis=0) / model.velocity_limit
        h = log.singular_activation["main"][-1]  # h(σ) of each direction, σ ascending
        short = np.linalg.norm(
            target - controller.frame(robot.tool_frame, log.q[-1]).position_in_world
        )
        print(f"{label}:")
        print(f"  max |tau|/effort {torque.max():.2f}, max |dq|/velocity limit {speed.max():.2f}")
        print(
            f"  weakest direction: h {h[0]:.2f} at the end; the tool rests {100 * short:.1f} cm "
            f"short, |dq| {np.abs(log.dq[-1]).max():.1e} rad/s"
        )
        steps[label] = log.max_torque_step()
        print(f"  largest torque step {steps[label]:.1f} N·m at 2 ms ticks")
    fine = stretched_run(robot, dt=0.001)[0].max_torque_step()
    ratio = fine / steps["filter"]
    print(f"filter at 1 ms ticks: largest torque step {fine:.1f} N·m, ratio to 2 ms {ratio:.2f}")
    try:
        stretched_run(robot, singular=False)
    except DivergenceError as exc:
        print(f"without the filter: diverged at t = {exc.stopped_time:.2f} s")  # type: ignore[attr-defined]
    else:
        print("without the filter: did not diverge")


if __name__ == "__main__":
    main()
