"""Pose control of the 6-DOF arm with a joint lock ramped in and out mid-motion.

Run: ``python examples/pose_arm6.py``. Prints the tracking error and the largest torque step.
"""

from __future__ import annotations

import numpy as np

from taskstack import Controller, JointPosture, Level, Pose, Stack
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import load
from taskstack.runner import run


def main() -> None:
    robot = load("arm6")
    pose = Pose("tool0")  # position target set below; the orientation holds where it starts
    stack = Stack([Level([pose], name="main"), Level([JointPosture()], name="posture")])
    controller = Controller(robot, stack)  # dynamics="pinocchio" by default

    # Move the tool 0.2 m along world y, from where it is at the home configuration.
    start = np.array(controller.frame("tool0", robot.home_q).position_in_world)
    goal = start + np.array([0.0, 0.2, 0.0])
    pose.set_target(position=MinimumJerk(start, goal, duration=1.5, start_time=0.5))

    # A higher-priority lock of the base joint, in from t = 1.0 s and out from t = 1.6 s.
    stack.add_level("lock", above="main")
    lock = JointPosture([0.0], joints=["base_yaw"], name="lock")
    stack.insert(lock, into="lock", over=0.3, at=1.0)
    stack.remove(lock, over=0.3, at=1.6)

    simulator = registry().simulators.get_obj("integrator")(robot)
    log = run(controller, simulator, duration=3.0)
    error = np.linalg.norm(log.error["pose:tool0"][:, :3], axis=1)
    print(f"position error: max {error.max():.3f} m, final {error[-1]:.2e} m")
    print(f"largest torque step between ticks: {log.max_torque_step():.3f} N·m")


if __name__ == "__main__":
    main()
