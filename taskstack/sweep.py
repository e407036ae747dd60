"""Sweeps: one scenario over a grid (and random draws) of its parameters and of seeds, on a local
process pool or on a Ray cluster: the same code path, only the executor changes.

    taskstack sweep ramped_lock --param lock_ramp=0.1,0.2,0.4 --param q_noise=0:1e-3:3 --seeds 4
    taskstack sweep ramped_lock --param "lock_ramp=uniform(0.1,0.5)" --samples 50 --ray

    from taskstack.sweep import Axis, sweep
    result = sweep("ramped_lock", [Axis.parse("lock_ramp=0.1,0.2,0.4")], seeds=4, out="sweeps/x")
    result.rows              # one dict per point, in point order
    pandas.read_csv(result.csv)

An axis's values are a list ``a,b,c``, a range ``start:stop:count`` (``count`` evenly spaced
values, both ends included), or a random draw ``uniform(low,high)`` (drawn anew for each point
from its seed). The points are the product of the listed and ranged axes, times ``seeds`` seeds
(0, 1, …), times ``samples`` draws when an axis is random; the parameters are the scenario's own
(``Scenario.parameters``) and the run's (:data:`~taskstack.scenarios.RUN_PARAMETERS`: duration,
model error and noise). Each point is :func:`~taskstack.scenarios.run_scenario` with those values
and its seed, without figures: the same point, the same numbers, whatever runs it.

The folder of a sweep holds ``sweep.json`` (what was asked), ``points/<key>.json`` per point done
(its parameters, seed, status and metrics; written as the points finish), ``results.csv`` (one row
per point, in point order: columns ``point``, ``seed``, the parameters, ``status`` — ``ok``,
``diverged`` or ``error`` —, ``message`` and the metrics, a task's as ``<task>/<figure>``, a
scenario's own measurements as ``measured/<name>``) and,
with matplotlib, ``summary.png`` (success rate and a metric against each swept parameter) and
``heatmap.png`` (the metric's median over the first two grid axes). A sweep run again in the same
folder skips the points already there (but runs again those that could not start, ``error``),
so an interrupted sweep resumes.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from taskstack.errors import (
    DataError,
    MissingDependencyError,
    SimulatorError,
    TaskError,
    TaskstackError,
    UnknownNameError,
)

#: The run's own metrics a row carries (RunMetrics fields), besides the tasks'.
RUN_METRICS = (
    "max_torque_step",
    "torque_limit_ratio",
    "velocity_limit_ratio",
    "ticks_over_torque_limit",
    "ticks_over_velocity_limit",
    "approximated_ticks",
    "max_subsets_evaluated",
)
#: A task's figures a row carries (TaskMetrics fields), as ``<task>/<figure>``.
TASK_METRICS = ("rms_error", "max_error", "final_error", "peak_activation", "active_time", "closest")

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_UNIFORM = re.compile(rf"uniform\(\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\)")


@dataclass(frozen=True)
class Axis:
    """One swept parameter: its listed ``values``, or a random draw between ``low`` and ``high``
    (``values`` empty)."""

    name: str
    values: tuple[float, ...] = ()
    low: float = math.nan
    high: float = math.nan

    @property
    def random(self) -> bool:
        """Whether the axis is a random draw."""
        return not self.values

    @classmethod
    def parse(cls, text: str) -> Axis:
        """``NAME=a,b,c``, ``NAME=start:stop:count`` or ``NAME=uniform(low,high)``."""
        name, sep, spec = text.partition("=")
        name, spec = name.strip(), spec.strip()
        usage = (
            f"a parameter is NAME=a,b,c, NAME=start:stop:count or NAME=uniform(low,high); "
            f"got {text!r}"
        )
        if not sep or not name or not spec:
            raise TaskError(usage)
        drawn = _UNIFORM.fullmatch(spec)
        if drawn:
            low, high = float(drawn.group(1)), float(drawn.group(2))
            if not low < high:
                raise TaskError(f"{name}: uniform(low, high) needs low < high, got {spec}")
            return cls(name, low=low, high=high)
        try:
            if ":" in spec:
                start, stop, count = spec.split(":")
                ends, n = (float(start), float(stop)), int(count)
            else:
                values = tuple(float(v) for v in spec.split(","))
        except ValueError:
            raise TaskError(usage) from None
        if ":" in spec:
            if n < 2:
                raise TaskError(f"{name}: a range start:stop:count needs count >= 2, got {n}")
            values = tuple(float(v) for v in np.linspace(ends[0], ends[1], n))
        if not all(math.isfinite(v) for v in values):
            raise TaskError(f"{name}: values must be finite, got {spec}")
        if len(set(values)) != len(values):
            raise TaskError(f"{name}: a value is given twice in {spec}")
        return cls(name, values=values)


@dataclass(frozen=True)
class Point:
    """One run of a sweep: its place in the sweep, its seed and its parameter values."""

    index: int
    seed: int
    params: dict[str, float]

    def key(self, scenario: str, robot: str | None, simulator: str) -> str:
        """A stable name for the point's file: a hash of everything that makes its run."""
        text = json.dumps([scenario, robot, simulator, self.seed, sorted(self.params.items())])
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def points(axes: Sequence[Axis], *, seeds: int = 1, samples: int = 1) -> list[Point]:
    """The sweep's points: the product of the listed axes, times seeds 0 … ``seeds``−1, times
    ``samples`` draws (when an axis is random: drawn from each point's own seed and index, so a
    point's values do not depend on how the sweep is run)."""
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise TaskError(f"a parameter is swept twice: {names}")
    if seeds < 1 or samples < 1:
        raise TaskError(f"seeds and samples must be >= 1, got {seeds} and {samples}")
    listed = [a for a in axes if not a.random]
    drawn = [a for a in axes if a.random]
    draws = samples if drawn else 1
    out: list[Point] = []
    grid = itertools.product(*(a.values for a in listed))
    for combination, seed, sample in itertools.product(list(grid), range(seeds), range(draws)):
        params = dict(zip((a.name for a in listed), combination, strict=True))
        rng = np.random.default_rng([seed, sample, len(out)])
        for axis in drawn:
            params[axis.name] = float(rng.uniform(axis.low, axis.high))
        out.append(Point(len(out), seed, params))
    return out


@dataclass(frozen=True)
class _Job:
    """What a worker needs to run one point (plain data: it crosses process and node borders)."""

    point: Point
    scenario: str
    robot: str | None
    simulator: str


def run_point(job: _Job) -> dict[str, Any]:
    """Run one point; its row: point, seed, parameters, status, message, metrics. A diverged run
    or a set-up error is a row with its status, not an exception."""
    from taskstack.plugins import registry
    from taskstack.scenarios import run_scenario

    point = job.point
    row: dict[str, Any] = {"point": point.index, "seed": point.seed, **point.params}
    try:
        result = run_scenario(
            job.scenario, simulator=job.simulator, robot=job.robot, params=point.params,
            seed=point.seed, plots=False,
        )  # fmt: skip
    except SimulatorError as exc:  # a divergence, a simulator that failed
        return row | {"status": "diverged", "message": str(exc).splitlines()[0]}
    except TaskstackError as exc:
        return row | {"status": "error", "message": str(exc).splitlines()[0]}
    except Exception as exc:  # a bug of a plugin, say: this point's row, not the sweep's end
        first = str(exc).splitlines()[0] if str(exc) else ""
        return row | {"status": "error", "message": f"{type(exc).__name__}: {first}"}
    metrics = result.metrics
    row |= {"status": "ok", "message": ""}
    row |= {name: getattr(metrics, name) for name in RUN_METRICS}
    row["joint_limit_margin"] = min(metrics.joint_limit_margin.values())
    spec = registry().scenarios.get_obj(job.scenario)
    if spec.measurements is not None:  # the experiment's own figures
        try:
            measured = spec.measurements(result)
        except Exception as exc:  # the run's metrics stand; the row runs again once fixed
            first = str(exc).splitlines()[0] if str(exc) else ""
            row |= {"status": "error", "message": f"measurements: {type(exc).__name__}: {first}"}
            measured = {}
        for name, value in measured.items():
            if isinstance(value, bool | int | float) or value is None:
                row[f"measured/{name}"] = value
    for task, figures in metrics.tasks.items():
        for figure in TASK_METRICS:
            value = getattr(figures, figure)
            if figure == "closest" and figures.kind == "tracking":
                continue
            row[f"{task}/{figure}"] = value
    return row


# -- executors: the same jobs, run here, on a process pool, or on Ray ---------------------------
Executor = Callable[[Sequence[_Job]], Iterator[dict[str, Any]]]


def _in_process(jobs: Sequence[_Job]) -> Iterator[dict[str, Any]]:
    for job in jobs:
        yield run_point(job)


def _process_pool(workers: int) -> Executor:
    def execute(jobs: Sequence[_Job]) -> Iterator[dict[str, Any]]:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # fork where there is one: a worker starts at once with taskstack imported, and scripts
        # and notebooks need no __main__ guard (spawn, elsewhere, needs one)
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context)
        try:
            futures = [pool.submit(run_point, job) for job in jobs]
            for future in as_completed(futures):
                yield future.result()
        finally:  # stopped (Ctrl-C, a worker lost): what is done is written, the rest dropped
            pool.shutdown(wait=False, cancel_futures=True)

    return execute


def _ray(address: str | None) -> Executor:
    def execute(jobs: Sequence[_Job]) -> Iterator[dict[str, Any]]:
        try:
            import ray
        except ImportError:
            raise MissingDependencyError(
                "--ray needs Ray: pip install 'taskstack[ray]' (or pip install ray)"
            ) from None
        if not ray.is_initialized():
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(run_point)
        pending = [remote.remote(job) for job in jobs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])

    return execute


# -- the sweep ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: its rows (one per point, in point order), the folder and its files, and
    how many points this call ran (the others were there already)."""

    rows: list[dict[str, Any]]
    folder: Path
    csv: Path
    figures: tuple[Path, ...]
    ran: int


def sweep(
    scenario: str,
    axes: Sequence[Axis],
    *,
    seeds: int = 1,
    samples: int = 1,
    simulator: str = "mujoco",
    robot: str | None = None,
    out: str | os.PathLike[str] = "sweeps",
    executor: Literal["local", "ray"] = "local",
    jobs: int | None = None,
    ray_address: str | None = None,
    metric: str = "max_torque_step",
    plots: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run ``scenario`` at every point of ``axes`` × seeds × samples; see the module docstring.

    Args:
        out: the sweep's folder (made; a folder holding another sweep is refused).
        executor: ``"local"`` (a process pool of ``jobs`` workers, default the CPU count; 1:
            in this process) or ``"ray"`` (``ray_address``: a cluster's, None: a local Ray).
        metric: the column the figures show against the parameters.
        progress: called with (points done, points) as they finish.
    """
    from taskstack.plugins import registry
    from taskstack.scenarios import RUN_PARAMETERS

    spec = registry().scenarios.get_obj(scenario)  # UnknownNameError lists the scenarios
    known = [*spec.parameters, *RUN_PARAMETERS]
    for axis in axes:  # before anything runs or is written
        if axis.name not in known:
            raise UnknownNameError("parameter", axis.name, known)
    folder = Path(out)
    todo = points(axes, seeds=seeds, samples=samples)
    asked = {
        "scenario": scenario, "robot": robot, "simulator": simulator,
        "axes": [a.__dict__ for a in axes], "seeds": seeds, "samples": samples,
    }  # fmt: skip
    _claim(folder, asked)
    done_dir = folder / "points"
    done_dir.mkdir(exist_ok=True)
    keys = {p.index: p.key(scenario, robot, simulator) for p in todo}
    rows: dict[int, dict[str, Any]] = {}
    for point in todo:  # done: a readable row that did not fail to start (errors run again)
        path = done_dir / f"{keys[point.index]}.json"
        try:
            row = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if row.get("status") != "error":
            rows[point.index] = row
    jobs_left = [_Job(p, scenario, robot, simulator) for p in todo if p.index not in rows]
    if executor == "ray":
        execute = _ray(ray_address)
    elif executor == "local":
        workers = (os.cpu_count() or 1) if jobs is None else jobs
        if workers < 1:
            raise TaskError(f"jobs must be >= 1, got {jobs}")
        execute = _in_process if workers == 1 else _process_pool(workers)
    else:
        raise TaskError(f"executor must be 'local' or 'ray', got {executor!r}")
    ran = 0
    for row in execute(jobs_left) if jobs_left else iter(()):
        index = int(row["point"])
        text = json.dumps(_finite(row), indent=1, allow_nan=False)
        final = done_dir / f"{keys[index]}.json"
        partial = final.with_suffix(".tmp")
        partial.write_text(text + "\n", encoding="utf-8")
        os.replace(partial, final)  # whole or not at all, even if stopped here
        rows[index] = json.loads(text)
        ran += 1
        if progress is not None:
            progress(len(rows), len(todo))
    ordered = [rows[p.index] for p in todo]
    table = _write_csv(folder / "results.csv", ordered, [a.name for a in axes])
    figures: tuple[Path, ...] = ()
    if plots:
        figures = _figures(folder, ordered, axes, metric)
    return SweepResult(ordered, folder, table, figures, ran)


def _claim(folder: Path, asked: dict[str, Any]) -> None:
    """Make ``folder`` this sweep's, or check that it already is."""
    spec = folder / "sweep.json"
    text = json.dumps(asked, indent=1, sort_keys=True) + "\n"
    if spec.is_file():
        if spec.read_text(encoding="utf-8") != text:
            raise DataError(
                f"{folder} holds another sweep ({spec}); give another folder, or remove it"
            )
        return
    if folder.is_dir() and any(folder.iterdir()):
        raise DataError(f"{folder} is not empty and holds no sweep; give another folder")
    folder.mkdir(parents=True, exist_ok=True)
    spec.write_text(text, encoding="utf-8")


def _finite(row: dict[str, Any]) -> dict[str, Any]:
    """NaN and ±inf as None, for strict JSON."""
    return {
        k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in row.items()
    }


def _write_csv(path: Path, rows: Sequence[dict[str, Any]], params: Sequence[str]) -> Path:
    """One row per point; columns: point, seed, the parameters, status, message, the metrics in
    the order first seen (a cell without a value is empty: NaN for pandas)."""
    head = ["point", "seed", *params, "status", "message"]
    rest: dict[str, None] = {}
    for row in rows:
        rest.update(dict.fromkeys(k for k in row if k not in head))
    columns = head + [c for c in rest if c not in params]
    with path.open("w", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return path


def _figures(
    folder: Path, rows: Sequence[dict[str, Any]], axes: Sequence[Axis], metric: str
) -> tuple[Path, ...]:
    """summary.png (success rate and ``metric`` against each parameter) and, for two listed
    axes or more, heatmap.png (the median of ``metric`` over the first two)."""
    try:
        from taskstack.plots import _pyplot

        plt = _pyplot()
    except MissingDependencyError:
        return ()
    swept = [a for a in axes if a.random or len(a.values) > 1]
    if not swept:
        return ()
    ok = np.array([r.get("status") == "ok" for r in rows])
    values = np.array([np.nan if r.get(metric) is None else float(r[metric]) for r in rows])
    fig, axs = plt.subplots(
        2, len(swept), figsize=(4 * len(swept), 5.5), squeeze=False, layout="constrained"
    )
    for column, axis in enumerate(swept):
        x = np.array([float(r[axis.name]) for r in rows])
        rate, spread = axs[0, column], axs[1, column]
        if axis.random:
            edges = np.quantile(x, np.linspace(0, 1, min(8, len(x)) + 1))
            bins = np.clip(np.digitize(x, edges[1:-1]), 0, len(edges) - 2)
            centres = 0.5 * (edges[:-1] + edges[1:])
            groups = [np.flatnonzero(bins == b) for b in range(len(centres))]
        else:
            centres = np.array(axis.values)
            groups = [np.flatnonzero(x == v) for v in axis.values]
        rate.plot(centres, [ok[g].mean() if g.size else np.nan for g in groups], "o-")
        rate.set_ylim(-0.05, 1.05)
        rate.set_ylabel("success rate")
        spread.plot(x[ok], values[ok], ".", alpha=0.5, label="points")
        medians = [np.nanmedian(values[g][ok[g]]) if ok[g].any() else np.nan for g in groups]
        spread.plot(centres, medians, "-", color="k", label="median")
        spread.set_xlabel(axis.name)
        spread.set_ylabel(metric)
        spread.legend(fontsize=7)
    fig.suptitle(f"{len(rows)} points, {int(ok.sum())} ok", fontsize=9)
    summary = folder / "summary.png"
    fig.savefig(summary, dpi=100)
    plt.close(fig)
    figures = [summary]
    listed = [a for a in axes if not a.random and len(a.values) > 1]
    if len(listed) >= 2:
        a, b = listed[:2]
        grid = np.full((len(b.values), len(a.values)), np.nan)
        for i, vb in enumerate(b.values):
            for j, va in enumerate(a.values):
                cell = [k for k, r in enumerate(rows) if r[a.name] == va and r[b.name] == vb]
                good = [values[k] for k in cell if ok[k]]
                grid[i, j] = np.nanmedian(good) if good else np.nan
        fig, ax = plt.subplots(figsize=(5, 4), layout="constrained")
        image = ax.imshow(grid, origin="lower", aspect="auto")
        for (i, j), value in np.ndenumerate(grid):  # each cell's median, written in it
            if np.isfinite(value):
                ax.text(j, i, f"{value:.3g}", ha="center", va="center", fontsize=7, color="w")
        ax.set_xticks(range(len(a.values)), [f"{v:.3g}" for v in a.values])
        ax.set_yticks(range(len(b.values)), [f"{v:.3g}" for v in b.values])
        ax.set_xlabel(a.name)
        ax.set_ylabel(b.name)
        fig.colorbar(image, ax=ax, label=f"median {metric}")
        heatmap = folder / "heatmap.png"
        fig.savefig(heatmap, dpi=100)
        plt.close(fig)
        figures.append(heatmap)
    return tuple(figures)


def load_rows(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The rows of a sweep's ``results.csv`` as dicts of strings (pandas.read_csv reads it too)."""
    with Path(path).open(newline="", encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


def parse_axes(texts: Iterable[str]) -> list[Axis]:
    """Axes from ``NAME=VALUES`` strings (``--param``)."""
    return [Axis.parse(text) for text in texts]
