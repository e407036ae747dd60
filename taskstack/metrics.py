"""Summary figures of a run: tracking error, torque smoothness, torque and joint-limit margins."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from taskstack.dynamics import ModelInfo
from taskstack.errors import ShapeError, ValueRangeError
from taskstack.log import RunLog


@dataclass(frozen=True)
class TaskMetrics:
    """One task (block) over a run.

    Error figures are over the ticks it was fully on (h = 1), in the task's units (norms of the
    error vector); NaN if it never was. During a transition a task is meant to give way, so its
    error there is not a tracking failure. A constraint (its task's ``kind`` not "tracking")
    is judged by how close it came instead.

    Attributes:
        rms_error: root mean square of ‖error‖.
        max_error: largest ‖error‖.
        final_error: ‖error‖ at the last tick it was fully on.
        active_time: time with h > 0, s (a constraint: time in its buffer).
        kind: the task's kind (see :attr:`taskstack.tasks.TaskBase.kind`).
        peak_activation: the largest h.
        full_time: time at h = 1, s.
        closest: a "distance" block's smallest distance, m; a limit block's ("position_limit",
            "velocity_limit") deepest excursion into its buffer, the largest |error| while h > 0
            (rad, rad/s; h = 1 at the limit itself); NaN for tracking or if never measured.
        closest_time: when that was, s (NaN if undefined).
        by_unit: for a task whose coordinates mix units (a Pose: m and rad), the error figures of
            each unit's rows alone, unit → (rms, max, final); empty otherwise.
    """

    rms_error: float
    max_error: float
    final_error: float
    active_time: float
    kind: str = "tracking"
    peak_activation: float = 0.0
    full_time: float = 0.0
    closest: float = float("nan")
    closest_time: float = float("nan")
    by_unit: dict[str, ErrorFigures] = field(default_factory=dict)


@dataclass(frozen=True)
class ErrorFigures:
    """Error figures of some of a task's rows over the ticks it was fully on: rms, max and
    final of their norm, in their unit."""

    rms: float
    max: float
    final: float

    @classmethod
    def of(cls, norms: np.ndarray) -> ErrorFigures:
        """From the error norms of the ticks at h = 1 (NaN figures when there are none)."""
        if not norms.size:
            return cls(float("nan"), float("nan"), float("nan"))
        return cls(float(np.sqrt(np.mean(norms**2))), float(norms.max()), float(norms[-1]))


@dataclass(frozen=True)
class RunMetrics:
    """Summary of a run.

    Attributes:
        duration: simulated time, s.
        ticks: control ticks.
        max_torque_step: largest |τ_j(k+1) − τ_j(k)| over joints and ticks, N·m.
        max_torque: largest |τ_j| per joint, N·m.
        torque_limit_ratio: largest |τ_j| / effort limit over joints (> 1: the limit was exceeded).
        joint_limit_margin: per joint, the smallest distance to either position limit, rad
            (negative: the limit was passed).
        tasks: TaskMetrics by task name.
        max_subsets_evaluated: the most ordinary hierarchical solves the engine made in one tick.
        approximated_ticks: ticks at which the work bound was reached and some transitions were
            combined by the ordered coupling instead of exactly (0: exact IDVA throughout).
        ticks_over_torque_limit: ticks at which the stack's torque exceeded a joint's limit
            (before any enforcement).
        velocity_limit_ratio: largest |q̇_j| / velocity limit over joints and ticks (> 1: a joint
            ran faster than its limit; the default stacks' torque bound then no longer holds).
        ticks_over_velocity_limit: ticks at which some joint ran faster than its limit.
    """

    duration: float
    ticks: int
    max_torque_step: float
    max_torque: dict[str, float]
    torque_limit_ratio: float
    joint_limit_margin: dict[str, float]
    tasks: dict[str, TaskMetrics]
    max_subsets_evaluated: int = 0
    approximated_ticks: int = 0
    ticks_over_torque_limit: int = 0
    velocity_limit_ratio: float = 0.0
    ticks_over_velocity_limit: int = 0

    def as_dict(self) -> dict[str, Any]:
        """Plain dict, strict-JSON serialisable: NaN and ±inf become None."""
        return {key: _finite_or_none(value) for key, value in asdict(self).items()}

    def table(self) -> str:
        """A readable multi-line summary."""
        lines = [
            f"duration {self.duration:.3f} s, {self.ticks} ticks",
            f"max torque step between ticks  {self.max_torque_step:.4g} N·m",
            f"max |torque| / effort limit     {self.torque_limit_ratio:.3f}"
            f" ({self.ticks_over_torque_limit} ticks over a limit)",
            f"max |q̇| / velocity limit        {self.velocity_limit_ratio:.3f}"
            f" ({self.ticks_over_velocity_limit} ticks over a limit)",
            f"engine: up to {self.max_subsets_evaluated} solves a tick, "
            + (
                "exact IDVA throughout"
                if not self.approximated_ticks
                else f"{self.approximated_ticks} ticks over the work bound (ordered coupling)"
            ),
            "joint   max |tau| [N·m]   limit margin [rad]",
        ]
        for joint, tau in self.max_torque.items():
            lines.append(f"  {joint:<16} {tau:9.3f} {self.joint_limit_margin[joint]:12.4f}")
        tracking = {n: t for n, t in self.tasks.items() if t.kind == "tracking"}
        if tracking:
            width = max(22, *(len(n) + 6 for n in tracking))
            lines.append(f"{'task':<{width + 2}} rms error   max error   final error   active [s]")
            for name, task in tracking.items():
                rows = [(name, ErrorFigures(task.rms_error, task.max_error, task.final_error))]
                if task.by_unit:  # mixed units: each unit's rows, not their norm together
                    rows = [(f"{name} [{u}]", f) for u, f in task.by_unit.items()]
                for label, f in rows:
                    lines.append(
                        f"  {label:<{width}} {_sci(f.rms)}   {_sci(f.max)}   {_sci(f.final)}     "
                        f"{task.active_time:.3f}"
                    )
        lines.extend(self._constraint_lines())
        return "\n".join(lines)

    def _constraint_lines(self) -> list[str]:
        """Per constraint group (the block names' part before ":"): how close it came, where and
        when, and its blocks that were ever active."""
        groups: dict[str, dict[str, TaskMetrics]] = {}
        for name, task in self.tasks.items():
            if task.kind != "tracking":
                groups.setdefault(name.split(":", 1)[0], {})[name] = task
        lines = []
        for group, blocks in groups.items():
            kind = next(iter(blocks.values())).kind
            unit = UNITS.get(kind, "")
            distance = kind == "distance"  # the smallest distance; a limit: the deepest excursion
            sign = 1.0 if distance else -1.0
            known = {n: t for n, t in blocks.items() if math.isfinite(t.closest)}
            active = {n: t for n, t in blocks.items() if t.active_time > 0.0}
            head = f"{group} ({WHAT.get(kind, kind)}): {len(blocks)} blocks, {len(active)} active"
            if known:
                name, worst = min(known.items(), key=lambda item: sign * item[1].closest)
                label = "closest" if distance else "deepest into its buffer"
                head += (
                    f"; {label} {worst.closest:.4g} {unit} ({name.split(':', 1)[-1]}, "
                    f"t = {worst.closest_time:.3f} s)"
                )
            lines.append(head)
            if active:
                width = max(len(n) for n in active)
                column = f"{'closest' if distance else 'deepest'} [{unit}]"
                lines.append(
                    f"  {'block':<{width}}  {column:>13}  peak h  in buffer [s]  at h = 1 [s]"
                )
                for name, task in sorted(active.items(), key=lambda item: sign * item[1].closest):
                    lines.append(
                        f"  {name:<{width}}  {task.closest:13.4g}  {task.peak_activation:6.3f}"
                        f"  {task.active_time:13.3f}  {task.full_time:12.3f}"
                    )
        return lines


#: The unit of ``closest`` and what a constraint kind keeps, for the summary.
UNITS = {"distance": "m", "position_limit": "rad", "velocity_limit": "rad/s"}
WHAT = {
    "distance": "distances above a safety value",
    "position_limit": "joints inside their limits",
    "velocity_limit": "joints below their velocity limits",
}


def _sci(value: float) -> str:
    """A figure in 3-digit scientific notation, or a dash where there is none."""
    return f"{value:.3e}" if math.isfinite(value) else f"{'—':>9}"


def _finite_or_none(value: object) -> object:
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summarize(
    log: RunLog, model: ModelInfo, effort_limit: ArrayLike | None = None
) -> RunMetrics:
    """The RunMetrics of ``log`` for a robot described by ``model`` (joint order must match).

    ``effort_limit``: the torque limits (n,), N·m, the run's controller used
    (``controller.torque_limits.limit``: the URDF's with ``Controller(effort_limits=...)``
    over them); None: the model's (the URDF's). The joint figures (limit margins, speeds) are
    the robot's own (:meth:`RunLog.robot_state`), whatever the controller saw."""
    limit = model.effort_limit if effort_limit is None else _effort_limit(effort_limit, model.nv)
    period = float(np.median(np.diff(log.time))) if len(log.time) > 1 else 0.0
    q, dq = log.robot_state()  # the robot's own, not a noisy or late view of it
    margin = np.minimum(q - model.position_lower, model.position_upper - q).min(axis=0)
    max_tau = np.abs(log.tau).max(axis=0)
    speed = np.abs(dq) / model.velocity_limit  # (T, n); 0 where a joint has no limit
    tasks = {}
    for name in log.task_names:
        h = np.nan_to_num(log.activation[name])
        error = log.error.get(name)
        on = np.empty((0, 0)) if error is None else error[h == 1.0]
        on = on[np.all(np.isfinite(on), axis=1)] if on.size else on
        figures = ErrorFigures.of(np.linalg.norm(on, axis=1) if on.size else np.array([]))
        units = log.x_units.get(name, ())
        by_unit = {}
        if len(set(units)) > 1 and error is not None and error.shape[1] == len(units):
            for unit in dict.fromkeys(units):  # in order of appearance
                rows = [i for i, u in enumerate(units) if u == unit]
                norms = np.linalg.norm(on[:, rows], axis=1) if on.size else np.array([])
                by_unit[unit] = ErrorFigures.of(norms)
        kind = log.kinds.get(name, "tracking")
        closest, when = _closest(log, model, name, kind)
        tasks[name] = TaskMetrics(
            rms_error=figures.rms,
            max_error=figures.max,
            final_error=figures.final,
            by_unit=by_unit,
            active_time=float(np.count_nonzero(h > 0) * period),
            kind=kind,
            peak_activation=float(h.max()) if h.size else 0.0,
            full_time=float(np.count_nonzero(h == 1.0) * period),
            closest=closest,
            closest_time=when,
        )
    return RunMetrics(
        duration=float(len(log.time) * period),
        ticks=len(log.time),
        max_torque_step=log.max_torque_step(),
        max_torque=dict(zip(log.joint_names, map(float, max_tau), strict=True)),
        torque_limit_ratio=float((max_tau / limit).max()),
        joint_limit_margin=dict(zip(log.joint_names, map(float, margin), strict=True)),
        tasks=tasks,
        max_subsets_evaluated=int(log.subsets.max()) if len(log.subsets) else 0,
        approximated_ticks=int(np.count_nonzero(log.approximated)),
        ticks_over_torque_limit=int(np.count_nonzero(log.over_limit.any(axis=1)))
        if log.over_limit.size
        else 0,
        velocity_limit_ratio=float(speed.max()) if speed.size else 0.0,
        ticks_over_velocity_limit=int(np.count_nonzero((speed > 1.0).any(axis=1))),
    )


def _effort_limit(value: ArrayLike, n: int) -> np.ndarray:
    """Torque limits (n,), N·m, each > 0; inf: none (as TorqueLimits takes them)."""
    limit = np.asarray(value, dtype=float)
    if limit.shape != (n,):
        raise ShapeError(f"effort_limit must have shape ({n},), got {limit.shape}")
    if not np.all(limit > 0):  # NaN fails too
        raise ValueRangeError(f"effort_limit must be > 0 (inf: no limit), got {limit}")
    return limit


def _closest(log: RunLog, model: ModelInfo, name: str, kind: str) -> tuple[float, float]:
    """How close a constraint block came (see TaskMetrics.closest) and when; NaN, NaN if its kind
    says nothing (tracking) or it was never measured."""
    nan = (float("nan"), float("nan"))
    if kind == "distance":
        x = log.x.get(name)
        if x is None or x.shape[1] != 1 or not np.isfinite(x[:, 0]).any():
            return nan
        k = int(np.nanargmin(x[:, 0]))
        return float(x[k, 0]), float(log.time[k])
    if kind not in ("position_limit", "velocity_limit"):
        return nan
    error, h = log.error.get(name), np.nan_to_num(log.activation[name])
    if error is None:
        return nan
    depth = np.where(h > 0.0, np.abs(error).max(axis=1, initial=0.0), np.nan)
    if not np.isfinite(depth).any():
        return nan
    k = int(np.nanargmax(depth))
    return float(depth[k]), float(log.time[k])
