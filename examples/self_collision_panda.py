"""The Panda kept clear of itself and of a table, with its own collision geometry.

Run: ``python examples/self_collision_panda.py``. Builds the Panda's collision bodies from its
URDF (mesh hulls, finger boxes) and its SRDF's self pairs, adds a table, drives the tool in toward
the base and down, and prints the smallest distance of every kind of pair.
"""

from __future__ import annotations

import numpy as np

from taskstack import Controller, JointPosture, Level, Pose, Stack
from taskstack.activation import SingularFilter
from taskstack.collision import Box, CollisionModel, Obstacle, robot_geometry
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import load
from taskstack.runner import run
from taskstack.tasks import CollisionAvoidance


def main() -> None:
    robot = load("panda")
    geometry = robot_geometry(robot)  # every <collision>, the SRDF's pairs
    print(
        f"{len(geometry.bodies)} bodies, {len(geometry.self_pairs)} self pairs from {geometry.pairs_from}"
    )

    # a table whose top is at the base's height; the base link stands on it
    table = Obstacle("table", Box((1.6, 1.6, 0.05)), np.array([0.0, 0.0, -0.025]))
    base = [b.name for b in geometry.bodies if geometry.moved_by[b.frame] == "universe"]
    # pairs of flat shapes are measured between bodies smoothed over 5 mm (the default is 1 mm):
    # the torque stays continuous where hull edges trade places, at ~1 cm of distance kept extra
    avoidance = CollisionAvoidance(
        geometry,
        [table],
        ignore_pairs=[(name, "table") for name in base],
        safety=0.03,
        buffer=0.07,
        smoothing=5e-3,
    )
    pose = Pose(robot.tool_frame)
    stack = Stack(
        [
            # nearly parallel rows (a finger's four pads) are faded, not inverted (spec §6)
            Level([avoidance], name="collision", singular=SingularFilter(0.02, 0.01)),
            Level([pose], name="main"),
            Level([JointPosture()], name="posture"),
        ]
    )
    controller = Controller(robot, stack)
    start = np.array(controller.frame(robot.tool_frame, robot.home_q).position_in_world)
    goal = np.array([0.35 * start[0], 0.35 * start[1], 0.02])  # into the arm, onto the table
    pose.set_target(position=MinimumJerk(start, goal, duration=2.5, start_time=0.25))

    simulator = registry().simulators.get_obj("mujoco")(robot)
    log = run(controller, simulator, duration=3.0)

    # the exact distances the run went through, every pair (no smoothing)
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    model = CollisionModel(
        dynamics.model,
        geometry.bodies,
        [table],
        geometry.self_pairs,
        avoidance.ignore_pairs,
        smoothing=0.0,
    )
    smallest_self = smallest_table = np.inf
    for q in log.q[::10]:
        for pair in model.evaluate(dynamics.compute(q, np.zeros(7), model.frames())):
            if pair.name.endswith("~table"):
                smallest_table = min(smallest_table, pair.distance)
            else:
                smallest_self = min(smallest_self, pair.distance)
    print(f"smallest self distance {smallest_self:.3f} m, to the table {smallest_table:.3f} m")


if __name__ == "__main__":
    main()
