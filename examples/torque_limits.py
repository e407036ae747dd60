"""Torque limits: reported, clipped at the actuators, or enforced with the priorities kept.

Run: ``python examples/torque_limits.py``. arm6 holds its tool's orientation (top level) while
the tool's position steps by (3, −2, 3) cm (the level below), joint posture lowest. The first
three joints get weaker actuators than the URDF's (``effort_limits``: 8, 35 and 18 N·m), which
the step's first ticks exceed. Three runs:

* ``torque_limits="report"``: the controller names the joints over their limit every tick
  (``record.over_limit``, counted in the metrics) and the torque goes beyond them;
* the same with ``saturate=True``: the simulated actuators clip the torque, so the levels no
  longer get what the hierarchy computed and the orientation (the top level) is disturbed;
* ``torque_limits="enforce"`` and ``saturate=True``: the controller brings the torque within the
  limits itself, lower levels giving way first (``taskstack.saturation``): the orientation is
  kept to a few mrad, the position takes a little longer.

Prints per run the largest |τ|/limit, the ticks over a limit, the largest orientation error and
when the position came within 1 mm of its target. Embedded integrator, about 2 s.
"""

from __future__ import annotations

import numpy as np

from taskstack import Controller, JointPosture, Level, Orientation, Position, Stack
from taskstack.metrics import summarize
from taskstack.plugins import registry
from taskstack.robots import load
from taskstack.runner import run

#: The weaker actuators, N·m (the URDF's: 150, 150, 80).
LIMITS = {"base_yaw": 8.0, "shoulder_pitch": 35.0, "elbow_pitch": 18.0}
STEP = np.array([0.03, -0.02, 0.03])


def step_run(torque_limits: str, saturate: bool) -> None:
    """The position step under the limits; prints what the run did."""
    robot = load("arm6")
    orientation, position = Orientation(robot.tool_frame), Position(robot.tool_frame)
    stack = Stack(
        [
            Level([orientation], name="orientation"),
            Level([position], name="position"),
            Level([JointPosture()], name="posture"),
        ]
    )
    controller = Controller(robot, stack, torque_limits=torque_limits, effort_limits=LIMITS)
    start = controller.frame(robot.tool_frame, robot.home_q).position_in_world
    position.set_target(start + STEP)
    simulator = registry().simulators.get_obj("integrator")(robot)
    log = run(controller, simulator, duration=1.5, saturate=saturate)
    # the controller's limits (LIMITS over the URDF's), not the URDF's alone
    metrics = summarize(log, controller.model, controller.torque_limits.limit)
    ratio = metrics.torque_limit_ratio
    name = f"{torque_limits}{', saturating' if saturate else ''}"
    print(f"{name}:")
    over = metrics.ticks_over_torque_limit  # ticks the stack asked for more, before enforcing
    print(
        f"  commanded max |tau|/limit {ratio:.3f}, the stack over a limit at {over} ticks, "
        f"largest torque step {metrics.max_torque_step:.2f} N·m"
    )
    error = np.linalg.norm(log.error[f"position:{robot.tool_frame}"], axis=1)
    settled = log.time[np.flatnonzero(error > 1e-3)[-1] + 1]  # within 1 mm from then on
    orientation_error = metrics.tasks[f"orientation:{robot.tool_frame}"].max_error
    print(
        f"  orientation error at most {1000 * orientation_error:.2f} mrad, "
        f"position within 1 mm from t = {settled:.3f} s"
    )


def main() -> None:
    step_run("report", saturate=False)
    step_run("report", saturate=True)
    step_run("enforce", saturate=True)


if __name__ == "__main__":
    main()
