"""Sweep throughput: the same sweep in this process, on the local process pool and on a local
Ray, and whether the three tables are the same to the byte.

    .venv/bin/python benchmarks/sweep.py                 # 200 points (ramped_lock, 0.6 s each)
    .venv/bin/python benchmarks/sweep.py --points 8      # a quick one (what the tests run)

The sweep: ``ramped_lock`` on the integrator, ``lock_ramp`` over a range and ``q_noise`` drawn at
random (so every point differs), seeds 0 and 1, each run 0.6 s long. Prints each executor's wall
time, points per second and its ratio to the in-process run, measured in this same run. Nothing
is asserted but the tables' identity: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from taskstack.sweep import Axis, sweep


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=200, help="points (even; default 200)")
    args = parser.parse_args(argv)
    samples = max(1, args.points // 2 // 4)
    axes = [
        Axis.parse("lock_ramp=0.1:0.4:4"),
        Axis.parse("q_noise=uniform(0,0.0005)"),
        Axis.parse("duration=0.6"),
        Axis.parse("lock_start=0.2"),
    ]
    root = Path(tempfile.mkdtemp(prefix="taskstack-sweep-"))
    cpus = os.cpu_count() or 1
    print(f"taskstack sweep benchmark: {4 * 2 * samples} points, {cpus} CPUs, folders in {root}")
    times: dict[str, float] = {}
    tables: dict[str, str] = {}
    for name, options in (
        ("in process", {"jobs": 1}),
        (f"process pool ({cpus} workers)", {"jobs": cpus}),
        ("ray (local)", {"executor": "ray"}),
    ):
        start = time.perf_counter()
        result = sweep(
            "ramped_lock", axes, seeds=2, samples=samples, simulator="integrator",
            out=root / name.split()[0], plots=False, **options,  # type: ignore[arg-type]
        )  # fmt: skip
        times[name] = time.perf_counter() - start
        tables[name] = result.csv.read_text()
        ok = sum(row["status"] == "ok" for row in result.rows)
        print(
            f"  {name:<28} {times[name]:7.1f} s  {len(result.rows) / times[name]:6.2f} points/s"
            f"  ×{times['in process'] / times[name]:.2f} vs in process  ({ok} ok)"
        )
    same = len(set(tables.values())) == 1
    print(f"  tables identical on every executor: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
