"""Run the paper's experiments and regenerate their figures and the metrics tables of docs/paper.md.

    .venv/bin/python docs/generate_paper.py                  # every paper scenario, arm6 + panda,
                                                             # MuJoCo + PyBullet (~20 runs, minutes)
    .venv/bin/python docs/generate_paper.py --jobs 2         # two runs at a time
    .venv/bin/python docs/generate_paper.py --robots arm6 --sims mujoco   # a subset
    .venv/bin/python docs/generate_paper.py --tables-only    # rebuild the tables from metrics.json
    .venv/bin/python docs/generate_paper.py --scenarios collision --jobs 2   # one scenario only

Each run writes ``docs/figures/<scenario>-<robot>-<sim>/``: the standard figures of
:func:`taskstack.plots.plot_run` (joints, tasks, torques, singular), ``paper.png`` (the analogue of
the paper's figure for that experiment) and ``metrics.json`` (the run's RunMetrics plus the paper
measurements under ``"paper"``); the run logs are not kept. PNGs are stored with a 256-colour
palette to keep the folder small. The tables between the ``<!-- metrics:<experiment> -->`` markers
of docs/paper.md are rebuilt from every metrics.json present.

Besides the paper's scenarios it runs ``collision`` (spec §7, not in the paper), with its own
measurements (:func:`collision_measurements`), figure and table; on the Panda it is skipped (its
up to 9 pairs in transition make the run take over a minute).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taskstack.errors import DataError
from taskstack.robots import load
from taskstack.scenarios import ScenarioResult, run_scenario
from taskstack.scenarios.collision import OBSTACLE_BELOW_PATH, OBSTACLE_RADIUS
from taskstack.scenarios.paper import (
    EXPERIMENTS,
    paper_figure,
    paper_measurements,
)
from taskstack.tasks.collision import DEFAULT_BUFFER, DEFAULT_SAFETY

DOCS = Path(__file__).resolve().parent
FIGURES = DOCS / "figures"
PAPER_MD = DOCS / "paper.md"
ROBOTS = ("arm6", "panda")
SIMULATORS = ("mujoco", "pybullet")
#: The collision scenario (spec §7, not in the paper): its own measurements, figure and table.
COLLISION = "collision"
#: Every scenario the generator runs.
ALL_SCENARIOS = (*EXPERIMENTS, COLLISION)
#: Robots a scenario is not run on (the Panda's collision run takes over a minute).
SKIP = {COLLISION: ("panda",)}
#: Table (marker name in paper.md) → the scenarios it lists.
TABLES = {
    "6.1": ("paper_6_1_joint_limit",),
    "6.1-comparison": ("paper_6_1_beyond_range", "paper_6_1_potential_field"),
    "6.2": ("paper_6_2_singularity",),
    "6.3": ("paper_6_3_limit_and_singularity",),
    "collision": (COLLISION,),
}


@dataclass(frozen=True)
class Job:
    """One run: a scenario on a robot and a simulator."""

    scenario: str
    robot: str
    simulator: str

    @property
    def folder(self) -> Path:
        return FIGURES / f"{self.scenario}-{self.robot}-{self.simulator}"


def collision_measurements(result: ScenarioResult) -> dict:
    """The collision run's measurements: the minimum signed distance over every pair (m), the
    safety distance d_s (m), the largest torque step (N·m), the tool's final position error (m)
    and the time any pair was active, h > 0 (s)."""
    log = result.log
    tool = load(result.robot).tool_frame
    pairs = [name for name in log.activation if name.startswith("collision:")]
    # far pairs (beyond the broad phase) log NaN distances, or none if never in it: they are
    # farther than the buffer
    distances = np.column_stack([log.x[name][:, 0] for name in pairs if name in log.x])
    active = np.column_stack([np.nan_to_num(log.activation[name]) > 0.0 for name in pairs])
    return {
        "pairs": len(pairs),
        "min_distance": float(np.nanmin(distances)),
        "safety": DEFAULT_SAFETY,  # the scenario's CollisionAvoidance uses the defaults
        "max_torque_step": log.max_torque_step(),
        "final_error": float(np.linalg.norm(log.error[f"pose:{tool}"][-1, :3])),
        "time_active": float(active.any(axis=1).sum() * np.median(np.diff(log.time))),
    }


def collision_figure(result: ScenarioResult, path: Path) -> None:
    """The collision run's figure: every pair's signed distance with d_s and d_s + β_d, the
    pairs' activations, and the tool's height (desired dashed, actual solid)."""
    import matplotlib

    matplotlib.use("Agg")  # files only
    import matplotlib.pyplot as plt

    log = result.log
    tool = load(result.robot).tool_frame
    pairs = [name for name in log.activation if name.startswith("collision:")]
    fig, axes = plt.subplots(3, 1, figsize=(7, 5), sharex=True)
    t = log.time
    for i, name in enumerate(pairs):
        label, color = name.split(":", 1)[1], f"C{i % 10}"
        if name in log.x:  # pairs never within the broad phase have no distance logged
            axes[0].plot(t, log.x[name][:, 0], color=color, label=label)
        axes[1].plot(t, np.nan_to_num(log.activation[name]), color=color, label=label)
    axes[0].axhline(DEFAULT_SAFETY, color="k", linewidth=0.9, label=f"d_s {DEFAULT_SAFETY:.2f}")
    edge = DEFAULT_SAFETY + DEFAULT_BUFFER
    axes[0].axhline(edge, color="k", linestyle="--", linewidth=0.8, label=f"d_s+β_d {edge:.2f}")
    axes[0].set_ylabel("distance d\n[m]", fontsize=7)
    axes[0].legend(fontsize=5, loc="best", ncol=2)
    axes[1].set_ylim(-0.05, 1.05)
    axes[1].set_ylabel("activation h", fontsize=7)
    axes[2].plot(t, log.x_desired[f"pose:{tool}"][:, 2], "--", color="k", linewidth=0.9)
    axes[2].plot(t, log.x[f"pose:{tool}"][:, 2], color="C0")
    # the obstacle sphere sits OBSTACLE_BELOW_PATH below the path, at the tool's start height
    top = log.x[f"pose:{tool}"][0, 2] - OBSTACLE_BELOW_PATH + OBSTACLE_RADIUS
    axes[2].axhline(top, color="C3", linewidth=0.8, label="obstacle top")
    axes[2].set_ylabel("tool z [m]", fontsize=7)
    axes[2].legend(fontsize=6, loc="best")
    for ax in axes:
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("time [s]  (tool: dashed desired, solid actual)", fontsize=7)
    fig.suptitle(f"{result.scenario} — {result.robot} on {result.simulator}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_job(job: Job) -> Path:
    """Run ``job``, write its folder (figures, paper.png, metrics.json); returns the folder."""
    result = run_scenario(job.scenario, simulator=job.simulator, robot=job.robot, out=job.folder)
    for name in ("log.npz", "log.csv", "report.html"):  # the docs show the figures themselves
        (job.folder / name).unlink(missing_ok=True)
    if job.scenario == COLLISION:
        measurements = collision_measurements(result)
        collision_figure(result, job.folder / "paper.png")
    else:
        measurements = paper_measurements(result)
        paper_figure(result, job.folder / "paper.png")
    path = job.folder / "metrics.json"
    metrics = json.loads(path.read_text(encoding="utf-8"))
    metrics["paper"] = measurements
    path.write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    for png in job.folder.glob("*.png"):
        _shrink(png)
    return job.folder


def _shrink(png: Path) -> None:
    """Re-save ``png`` with a 256-colour palette (about a third of the size, same look)."""
    from PIL import Image

    with Image.open(png) as image:
        image.convert("RGB").quantize(colors=256).save(png, optimize=True)


# -- the tables --------------------------------------------------------------------------------

COLUMNS: dict[str, tuple[tuple[str, str, float, str], ...]] = {
    # (key in "paper", header, scale, format)
    "limit": (
        ("limit_margin", "closest to limit [rad]", 1.0, "{:.3f}"),
        ("max_activation", "max h", 1.0, "{:.2f}"),
        ("time_in_buffer", "in buffer [s]", 1.0, "{:.2f}"),
        ("velocity_reversals", "reversals", 1.0, "{:d}"),
    ),
    "singular": (
        ("sigma_min", "σ min [1/kg]", 1.0, "{:.4f}"),
        ("singular_activation_min", "h min", 1.0, "{:.2f}"),
        ("error_along_singular_max", "along u [mm]", 1e3, "{:.1f}"),
        ("error_across_singular_max", "across u [mm]", 1e3, "{:.2f}"),
    ),
    "common": (
        ("error_before", "error before [mm]", 1e3, "{:.3f}"),
        ("error_during", "during [mm]", 1e3, "{:.1f}"),
        ("error_after", "after [mm]", 1e3, "{:.3f}"),
        ("orientation_error_max", "orientation [mrad]", 1e3, "{:.3f}"),
        ("max_torque_step", "max torque step [N·m]", 1.0, "{:.3f}"),
        ("torque_limit_ratio", "max τ/limit", 1.0, "{:.2f}"),
    ),
    "collision": (
        ("min_distance", "min d, all pairs [m]", 1.0, "{:.4f}"),
        ("safety", "d_s [m]", 1.0, "{:.3f}"),
        ("max_torque_step", "max torque step [N·m]", 1.0, "{:.3f}"),
        ("final_error", "final tool error [m]", 1.0, "{:.2e}"),
        ("time_active", "any pair active [s]", 1.0, "{:.2f}"),
    ),
}
KINDS = {
    "6.1": ("limit", "common"),
    "6.1-comparison": ("limit", "common"),
    "6.2": ("singular", "common"),
    "6.3": ("limit", "singular", "common"),
    "collision": ("collision",),
}


def _cell(value: object, scale: float, fmt: str) -> str:
    if value is None:
        return "—"
    if isinstance(value, int):
        return fmt.format(value)
    return fmt.format(float(value) * scale)


def table(name: str) -> str:
    """The markdown table of ``name`` (a key of TABLES) from the metrics.json files present."""
    columns = [column for kind in KINDS[name] for column in COLUMNS[kind]]
    header = ["scenario", "robot", "sim", "joint"]
    lines = [
        "| " + " | ".join(header + [c[1] for c in columns]) + " |",
        "|" + "---|" * (len(header) + len(columns)),
    ]
    for scenario in TABLES[name]:
        for robot in ROBOTS:
            for simulator in SIMULATORS:
                path = Job(scenario, robot, simulator).folder / "metrics.json"
                if not path.is_file():
                    continue
                paper = json.loads(path.read_text(encoding="utf-8"))["paper"]
                row = [f"`{scenario}`", robot, simulator, paper.get("joint") or "—"]
                row += [_cell(paper.get(key), scale, fmt) for key, _, scale, fmt in columns]
                lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def update_tables(path: Path = PAPER_MD) -> None:
    """Rewrite every ``<!-- metrics:NAME -->`` … ``<!-- /metrics:NAME -->`` block of ``path``."""
    if not path.is_file():
        raise DataError(f"{path} is missing: the tables are written into its metrics markers")
    text = path.read_text(encoding="utf-8")
    for name in TABLES:
        pattern = re.compile(
            rf"(<!-- metrics:{re.escape(name)} -->\n).*?(<!-- /metrics:{re.escape(name)} -->)",
            re.DOTALL,
        )
        if not pattern.search(text):
            raise DataError(
                f"{path} has no <!-- metrics:{name} --> … <!-- /metrics:{name} --> block"
            )
        rows = table(name)
        text = pattern.sub(lambda m, rows=rows: m.group(1) + rows + "\n" + m.group(2), text)
    path.write_text(text, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenarios", nargs="+", default=list(ALL_SCENARIOS), choices=list(ALL_SCENARIOS)
    )
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--sims", nargs="+", default=list(SIMULATORS), choices=list(SIMULATORS))
    parser.add_argument("--jobs", type=int, default=1, help="runs at a time (processes)")
    parser.add_argument("--tables-only", action="store_true", help="only rebuild paper.md's tables")
    args = parser.parse_args(argv)
    if not args.tables_only:
        jobs = [
            Job(scenario, robot, simulator)
            for scenario in args.scenarios
            for robot in args.robots
            for simulator in args.sims
            if robot not in SKIP.get(scenario, ())
        ]
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for folder in pool.map(run_job, jobs):
                print(f"wrote {folder.relative_to(DOCS.parent)}", flush=True)
    update_tables()
    print(f"updated the tables of {PAPER_MD.relative_to(DOCS.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
