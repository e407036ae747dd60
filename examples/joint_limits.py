"""A joint sent beyond its range stops in its limit buffer.

Run: ``python examples/joint_limits.py``. arm6's elbow is driven along a 1.5 s joint path to
2.8 rad, 0.3 rad beyond its upper limit (2.5 rad), by a joint posture; ``JointLimits`` (spec §4–§5,
the robot's own limits, buffer 0.15 rad) is the level above it. The elbow enters its buffer at
2.35 rad, slows and comes to rest inside it, short of the limit; without the limit task it goes
through. Prints the margin to the limit, the limit block's peak activation and time in the buffer
(from the run's metrics), and the largest torque step. Embedded integrator, about 1 s.
"""

from __future__ import annotations

import numpy as np

from taskstack import Controller, JointLimits, JointPosture, Level, Stack
from taskstack.metrics import RunMetrics, summarize
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import load
from taskstack.runner import run

JOINT = "elbow_pitch"
#: Where the path sends the elbow, rad (its upper limit is 2.5 rad).
TARGET = 2.8


def elbow_run(limits: bool) -> tuple[RunMetrics, np.ndarray, float]:
    """The elbow's path to TARGET, with or without the joint-limit level: the run's metrics, the
    elbow's angle per tick and its upper limit (rad)."""
    robot = load("arm6")
    start = np.array(robot.home_q, dtype=float)
    target = start.copy()
    target[2] = TARGET
    posture = JointPosture(MinimumJerk(start, target, duration=1.5, start_time=0.2))
    levels = [Level([posture], name="posture")]
    if limits:  # one 1-D block per joint, active only inside its buffer
        levels.insert(0, Level([JointLimits(buffer=0.15)], name="limits"))
    controller = Controller(robot, Stack(levels))
    log = run(controller, registry().simulators.get_obj("integrator")(robot), duration=2.5)
    model = controller.model
    j = model.joint_id(JOINT)
    return summarize(log, model), log.q[:, j], float(model.position_upper[j])


def main() -> None:
    metrics, elbow, upper = elbow_run(limits=True)
    block = metrics.tasks[f"joint_limits:{JOINT}"]
    print(f"elbow target {TARGET} rad, upper limit {upper} rad, buffer from {upper - 0.15:.2f} rad")
    print(f"with JointLimits: elbow at most {elbow.max():.4f} rad, {elbow[-1]:.4f} rad at the end")
    print(f"margin to the limit {metrics.joint_limit_margin[JOINT]:.4f} rad")
    print(
        f"limit block: deepest {block.closest:.4f} rad into its buffer, peak h {block.peak_activation:.3f}, "
        f"{block.active_time:.2f} s in the buffer"
    )
    print(f"largest torque step {metrics.max_torque_step:.3f} N·m")
    unguarded, elbow, _ = elbow_run(limits=False)
    print(
        f"without: elbow at {elbow[-1]:.4f} rad, margin {unguarded.joint_limit_margin[JOINT]:.4f} rad"
    )


if __name__ == "__main__":
    main()
