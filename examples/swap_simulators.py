"""One stack, three simulators: the embedded integrator, MuJoCo and PyBullet.

Run: ``python examples/swap_simulators.py``. Runs the ``ramped_lock`` scenario (arm6's tool on a
0.2 m path, a joint lock ramped in and out above it) on every simulator by name and compares the
runs: each simulator loads the controller's URDF with the settings that make it step the same
model (no damping, friction, contacts or joint limits), so the trajectories agree to round-off.
Then it switches on what differs between them — each engine's own joint limits
(``joint_limits=True``; the integrator has none) — with a joint posture that drives the elbow
0.3 rad past its limit and no limit task: the integrator lets it through, MuJoCo's soft limit
lets it overshoot a little, PyBullet's hard limit stops it. Finally ``check_robot``, what
``taskstack check arm6`` prints. About 4 s.
"""

from __future__ import annotations

import warnings

import numpy as np

from taskstack import Controller, JointPosture, Level, Stack
from taskstack.check import check_robot
from taskstack.errors import VelocityLimitWarning
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import load
from taskstack.runner import run
from taskstack.scenarios import run_scenario

SIMULATORS = ("integrator", "mujoco", "pybullet")


def elbow_past_its_limit(simulator: str) -> float:
    """The elbow's largest angle, rad, when a joint posture sends it to 2.8 rad (its limit is
    2.5 rad) with no limit task, on ``simulator`` with its own joint limits switched on."""
    robot = load("arm6")
    start = np.array(robot.home_q, dtype=float)
    target = start.copy()
    target[2] = 2.8
    posture = JointPosture(MinimumJerk(start, target, duration=1.5, start_time=0.2))
    controller = Controller(robot, Stack([Level([posture])]))
    options = {} if simulator == "integrator" else {"joint_limits": True}
    sim = registry().simulators.get_obj(simulator)(robot, **options)
    try:
        with warnings.catch_warnings():  # PyBullet's hard stop jerks the joint to rest
            warnings.simplefilter("ignore", VelocityLimitWarning)
            log = run(controller, sim, duration=2.5)
    finally:
        sim.close()
    return float(log.q[:, 2].max())


def main() -> None:
    results = {s: run_scenario("ramped_lock", simulator=s, plots=False) for s in SIMULATORS}
    reference = results["integrator"].log
    for name, result in results.items():
        metrics = result.metrics
        q_gap = np.abs(result.log.q - reference.q).max()
        tau_gap = np.abs(result.log.tau - reference.tau).max()
        print(
            f"{name:<10} final pose error {metrics.tasks['pose:tool0'].final_error:.3e}, "
            f"largest torque step {metrics.max_torque_step:.4f} N·m, "
            f"vs integrator: q {q_gap:.0e} rad, tau {tau_gap:.0e} N·m"
        )
    print("elbow sent to 2.8 rad, limit 2.5 rad, each simulator's own joint limits on:")
    for name in SIMULATORS:
        print(f"  {name:<10} elbow at most {elbow_past_its_limit(name):.4f} rad")
    report = check_robot("arm6", simulators=list(SIMULATORS), states=3)
    for parity in report.simulators:
        print(f"check {parity.simulator}: {'pass' if parity.passed else 'FAIL'}")
        for change in parity.normalisation:
            print(f"  normalised: {change}")
    print("every simulator simulates the controller's model:", report.passed)


if __name__ == "__main__":
    main()
