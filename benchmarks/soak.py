"""Soak: a long closed loop, and whether the controller's time per tick or memory drift.

    .venv/bin/python benchmarks/soak.py                    # 10⁶ ticks (about 5–8 min here)
    .venv/bin/python benchmarks/soak.py --ticks 20000      # a quick one

The ``ramped_lock`` stack (tool path and posture) on the embedded integrator at 500 Hz, with a
joint lock inserted every 2 s (ramped in over 0.4 s) and removed 1 s later: a new task object each
time, so task binding, stack bookkeeping and the engine's transition plan are exercised again and
again. The loop is the controller and the simulator only (no run log, which grows by design).
Prints, for the first and the last window of ticks, the time per tick (min, median, p99, µs) and
the process's resident memory (MiB), then their ratios. Nothing is asserted: the machine is shared;
the test suite runs a short soak only to check that the script works.
"""

from __future__ import annotations

import argparse
import gc
import math
import resource
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taskstack import Controller, JointPosture, Level, Pose, Stack
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import load

#: Control period, s, and the lock's schedule: inserted every PERIOD_S, ramp, held, removed.
DT, PERIOD_S, RAMP_S, HOLD_S = 0.002, 2.0, 0.4, 1.0


def resident_mib() -> float:
    """The process's resident memory now, MiB (Linux /proc; else the peak from getrusage)."""
    statm = Path("/proc/self/statm")
    if statm.is_file():
        pages = int(statm.read_text().split()[1])
        return pages * resource.getpagesize() / 2**20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@dataclass(frozen=True)
class Window:
    """Time per tick over a window of ticks (µs) and the memory at its end (MiB)."""

    first_tick: int
    ticks: int
    min_us: float
    median_us: float
    p99_us: float
    memory_mib: float


def soak(ticks: int, robot_name: str = "arm6", window: int = 5000) -> list[Window]:
    """Run the loop for ``ticks`` ticks; the windows at the start and at the end."""
    robot = load(robot_name)
    simulator = registry().simulators.get_obj("integrator")(robot, dt=DT)
    q0 = np.array(robot.home_q)
    pose = Pose(robot.tool_frame)
    stack = Stack([Level([pose], name="main"), Level([JointPosture(q0)], name="posture")])
    stack.add_level("lock", above="main")
    controller = Controller(robot, stack)
    start = controller.frame(robot.tool_frame, q0)
    p0 = np.array(start.position_in_world)
    pose.set_target(
        position=MinimumJerk(p0, p0 + np.array([0.0, 0.1, 0.0]), duration=1.0, start_time=0.5),
        rotation=np.array(start.rotation_in_world),
    )
    state = simulator.reset(q0)
    window = max(1, min(window, ticks // 2))
    seconds = np.empty(ticks)
    windows = []
    next_lock = 0
    gc.collect()
    try:
        for k in range(ticks):
            t = state.time
            if t >= next_lock * PERIOD_S:  # a new lock task, in and out again
                lock = JointPosture(
                    joints=[controller.model.joint_names[0]], name=f"lock{next_lock}"
                )
                stack.insert(lock, into="lock", over=RAMP_S, at=t)
                stack.remove(lock, over=RAMP_S, at=t + HOLD_S)
                next_lock += 1
            t0 = time.perf_counter()
            record = controller.compute(state.q, state.dq, t)
            seconds[k] = time.perf_counter() - t0
            state = simulator.step(record.tau)
            if k + 1 == window or k + 1 == ticks:
                chunk = seconds[k + 1 - window : k + 1] * 1e6
                windows.append(
                    Window(
                        k + 1 - window,
                        window,
                        float(chunk.min()),
                        float(np.median(chunk)),
                        float(np.percentile(chunk, 99)),
                        resident_mib(),
                    )
                )
    finally:
        simulator.close()
    return windows


def report(windows: Sequence[Window], ticks: int) -> str:
    lines = [f"soak: {ticks} ticks of ramped_lock with a lock in and out every {PERIOD_S:g} s"]
    lines.append("window           ticks    min µs  median µs   p99 µs  memory MiB")
    for label, w in zip(("start", "end"), windows, strict=False):
        lines.append(
            f"{label:<5} (from {w.first_tick:>8})  {w.ticks:>6}  {w.min_us:8.1f}  {w.median_us:9.1f}"
            f"  {w.p99_us:7.1f}  {w.memory_mib:10.1f}"
        )
    if len(windows) == 2:
        first, last = windows
        lines.append(
            f"end / start: median {last.median_us / first.median_us:.2f}×, "
            f"min {last.min_us / first.min_us:.2f}×, memory {last.memory_mib - first.memory_mib:+.1f} MiB"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument("--ticks", type=int, default=1_000_000, help="ticks to run (10⁶)")
    parser.add_argument("--robot", default="arm6", help="a registered robot (arm6)")
    parser.add_argument("--window", type=int, default=5000, help="ticks per timed window")
    args = parser.parse_args(argv)
    if args.ticks < 2:
        parser.error("--ticks must be at least 2")
    started = time.perf_counter()
    windows = soak(args.ticks, args.robot, args.window)
    print(report(windows, args.ticks))
    elapsed = time.perf_counter() - started
    print(f"total {elapsed:.1f} s, {math.floor(args.ticks / elapsed)} ticks/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
