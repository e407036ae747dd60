"""Reading a run: its log, its metrics, its files and its figures.

Run: ``python examples/reading_a_run.py``. Runs the ``ramped_lock`` scenario (arm6; a joint lock
ramped in and out above a tool path) on the embedded integrator with ``out=`` a temporary folder,
and reads back what it wrote: the files, the log (``log.npz`` through ``RunLog.load``, the same
arrays as in memory; ``log.csv``), the metrics (``metrics.json``, ``RunMetrics``), and the figures
drawn again from the loaded log with ``plot_run`` and ``write_report``. Prints shapes, units and a
few figures of the run. About 5 s (the figures take most of it).
"""

from __future__ import annotations

import csv
import json
import tempfile
from pathlib import Path

import numpy as np

from taskstack.log import RunLog
from taskstack.metrics import summarize
from taskstack.plots import plot_run, write_report
from taskstack.plugins import registry
from taskstack.robots import load
from taskstack.scenarios import run_scenario


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "ramped_lock"
        result = run_scenario("ramped_lock", simulator="integrator", out=folder)
        print("wrote:", ", ".join(path.name for path in result.files))

        log = RunLog.load(folder / "log.npz")
        same = all(np.array_equal(getattr(log, k), getattr(result.log, k)) for k in ("q", "tau"))
        print(f"log.npz loads back the run: {same}")
        ticks, joints = log.q.shape
        print(f"{ticks} ticks of {1000 * (log.time[1] - log.time[0]):.0f} ms, {joints} joints")
        print("tasks by level:", ", ".join(f"{n} ({log.levels[n]})" for n in log.task_names))
        pose = "pose:tool0"
        print(f"{pose}: x {log.x[pose].shape} in {log.x_units[pose]}")
        lock = log.activation["lock"]
        print(
            f"lock: h = 0 before its ramp, NaN once it has left: {lock[0]}, {lock[-1]}; "
            f"{np.count_nonzero(lock == 1.0)} ticks at h = 1"
        )

        metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        model = registry().dynamics.get_obj("pinocchio")(load("arm6")).model
        again = summarize(log, model)
        print(f"metrics.json: max torque step {metrics['max_torque_step']:.4f} N·m")
        print(
            f"summarize(loaded log) gives the same: {again.as_dict() == result.metrics.as_dict()}"
        )
        off_path = np.linalg.norm(log.error[pose][:, :3], axis=1)  # m (the last 3 are rad)
        print(
            f"lock active {again.tasks['lock'].active_time:.3f} s, fully on "
            f"{again.tasks['lock'].full_time:.3f} s; the tool off its path by "
            f"{1000 * off_path.max():.1f} mm at most"
        )

        with (folder / "log.csv").open(encoding="utf-8") as stream:
            header = next(csv.reader(stream))
        print(f"log.csv: {len(header)} columns, the first {header[:3]}")

        figures = plot_run(log, model, Path(tmp) / "again", title="ramped_lock, reloaded")
        report = write_report(Path(tmp) / "again", "ramped_lock, reloaded", again.table(), figures)
        page = report.read_text(encoding="utf-8")
        print("figures drawn again:", ", ".join(p.name for p in figures))
        print(f"report.html shows them all: {all(p.name in page for p in figures)}")


if __name__ == "__main__":
    main()
