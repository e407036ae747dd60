"""An obstacle on the tool's path, avoided: the smallest distance stays above the safety distance.

Run: ``python examples/collision_obstacle.py``. arm6's tool sweeps an arc of 1 rad about the base
axis (at its start height, 2 s, minimum jerk) past a sphere of 5 cm radius placed 6 cm below the
middle of the arc: a sphere of 4 cm on the tool would run 3 cm into it. ``CollisionAvoidance``
(spec §7; safety distance 0.05 m, buffer 0.10 m, the defaults) is the level above the tool's
position: while the pair is in its buffer the tool rises over the obstacle, and it rejoins its
path after. Prints the smallest distance and the pair's peak activation and time in its buffer
(from the run's metrics), how far the tool left its path, its final error and the largest torque
step; then the same run without the avoidance level. Embedded integrator, about 2 s.
"""

from __future__ import annotations

import numpy as np

from taskstack import Controller, JointPosture, Level, Position, Stack
from taskstack.collision import Obstacle, RobotBody, Sphere
from taskstack.log import RunLog
from taskstack.metrics import RunMetrics, summarize
from taskstack.plugins import registry
from taskstack.robots import load
from taskstack.runner import run
from taskstack.scenarios.collision import VerticalArc
from taskstack.tasks import CollisionAvoidance

#: The arc the tool sweeps about the world's z axis, rad.
ARC = 1.0
TOOL_RADIUS, BALL_RADIUS = 0.04, 0.05


def _turn(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def arc_run(avoid: bool) -> tuple[RunLog, RunMetrics, Obstacle]:
    """The tool's arc past the ball, with or without the collision level above it."""
    robot = load("arm6")
    home = Controller(robot, Stack([[JointPosture()]]))  # forward kinematics at home
    start = np.array(home.frame(robot.tool_frame, robot.home_q).position_in_world)
    centre = _turn(ARC / 2) @ start - np.array([0.0, 0.0, 0.06])
    ball = Obstacle("ball", Sphere(BALL_RADIUS), centre)
    tool = Position(robot.tool_frame)  # the tool's orientation is left free
    levels = [Level([tool], name="main"), Level([JointPosture()], name="posture")]
    if avoid:  # one 1-D block per pair (here one: tool~ball), active inside its buffer
        body = RobotBody("tool", robot.tool_frame, Sphere(TOOL_RADIUS))
        avoidance = CollisionAvoidance([body], [ball], safety=0.05, buffer=0.10)
        levels.insert(0, Level([avoidance], name="collision"))
    controller = Controller(robot, Stack(levels))
    tool.set_target(VerticalArc(start, ARC, duration=2.0, start_time=0.2))
    log = run(controller, registry().simulators.get_obj("integrator")(robot), duration=3.0)
    return log, summarize(log, controller.model), ball


def surface_distance(log: RunLog, ball: Obstacle) -> np.ndarray:
    """Per tick, the distance between the tool sphere and the ball, m (from the tool's logged
    position: the position task's coordinates)."""
    tool = log.x["position:tool0"]
    return np.linalg.norm(tool - ball.position_in_world, axis=1) - TOOL_RADIUS - BALL_RADIUS


def main() -> None:
    log, metrics, ball = arc_run(avoid=True)
    pair = metrics.tasks["collision:tool~ball"]
    path = metrics.tasks["position:tool0"]
    print(
        f"with avoidance: closest {pair.closest:.4f} m at t = {pair.closest_time:.2f} s "
        f"(safety distance 0.05 m)"
    )
    print(f"  pair: peak h {pair.peak_activation:.3f}, {pair.active_time:.2f} s in its buffer")
    print(
        f"  tool off its path by {100 * path.max_error:.1f} cm at most, final error {path.final_error:.1e} m"
    )
    print(f"  largest torque step {metrics.max_torque_step:.3f} N·m")
    log, metrics, ball = arc_run(avoid=False)
    print(f"without: closest {surface_distance(log, ball).min():.4f} m (into the ball)")


if __name__ == "__main__":
    main()
