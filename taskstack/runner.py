"""Closed loop: a controller driving a simulator at a fixed control period.

    log = run(controller, simulator, duration=3.0)                 # control period = simulator dt
    log.time, log.q, log.tau, log.activation["pose:tool0"], log.max_torque_step()

Each control tick reads the simulator's state, computes τ, and holds it for ``control_period / dt``
simulator steps (zero-order hold).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from taskstack._checks import as_positive
from taskstack.controller import Controller, TorqueRecord
from taskstack.errors import SimulatorError, TaskError, ValueRangeError
from taskstack.log import RunLog
from taskstack.simulation import JointFriction, SimulatorBackend

__all__ = ["RunLog", "run"]


def run(
    controller: Controller,
    simulator: SimulatorBackend,
    duration: float,
    *,
    control_period: float | None = None,
    q0: np.ndarray | None = None,
    dq0: np.ndarray | None = None,
    on_tick: Callable[[TorqueRecord], None] | None = None,
    progress: Callable[[float], None] | None = None,
    friction: JointFriction | None = None,
) -> RunLog:
    """Run ``controller`` on ``simulator`` for ``duration`` s and record every control tick.

    Args:
        control_period: s, a whole multiple of the simulator's dt (default: dt itself).
        q0, dq0: initial state (default: the robot's home configuration, at rest).
        on_tick: called with every TorqueRecord (e.g. to change the stack at a given time).
        progress: called with the fraction done, about every 5 %.
        friction: joint friction subtracted from τ before every simulator step (the log keeps the
            commanded τ); None: frictionless, as the controller's model.
    """
    duration = as_positive("duration", duration)
    period = (
        simulator.dt if control_period is None else as_positive("control_period", control_period)
    )
    substeps = round(period / simulator.dt)
    if substeps < 1 or not math.isclose(substeps * simulator.dt, period, rel_tol=1e-9):
        raise ValueRangeError(
            f"control_period {period} s must be a whole multiple of the simulator step {simulator.dt} s"
        )
    if tuple(simulator.joint_names) != tuple(controller.model.joint_names):
        raise SimulatorError(
            f"simulator joints {simulator.joint_names} differ from the controller's "
            f"{controller.model.joint_names}"
        )
    ticks = round(duration / period)
    if ticks < 2:
        raise ValueRangeError(
            f"duration {duration} s is shorter than two control periods of {period} s"
        )
    if friction is not None:
        friction.check(len(simulator.joint_names))
    q_start = controller.robot.home_q if q0 is None else q0
    state = simulator.reset(np.array(q_start, dtype=float), dq0)
    n = len(simulator.joint_names)
    time = np.empty(ticks)
    qs, dqs, taus = np.empty((ticks, n)), np.empty((ticks, n)), np.empty((ticks, n))
    subsets, approximated = np.zeros(ticks, dtype=int), np.zeros(ticks, dtype=int)
    levels: dict[str, str] = {}
    units: dict[str, tuple[str, ...]] = {}
    singular: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    activation: dict[str, np.ndarray] = {}
    per_task: dict[str, dict[str, np.ndarray]] = {"error": {}, "x": {}, "x_desired": {}}
    report_every = max(1, ticks // 20)
    for k in range(ticks):
        record = controller.compute(state.q, state.dq, state.time)
        time[k], qs[k], dqs[k], taus[k] = state.time, state.q, state.dq, record.tau
        subsets[k], approximated[k] = record.engine.subsets_evaluated, record.engine.approximated
        for name, task in record.tasks.items():
            levels.setdefault(name, task.level)
            if task.x_units:
                units.setdefault(name, task.x_units)
            if name not in activation:  # a column per task, allocated once (not per tick)
                activation[name] = np.full(ticks, np.nan)
            activation[name][k] = task.activation
            for kind, values in per_task.items():
                value = getattr(task, kind)
                if value is None:
                    continue
                column = values.get(name)
                if column is None:
                    column = values[name] = np.full((ticks, len(value)), np.nan)
                if column.shape[1] != len(value):
                    raise TaskError(
                        f"task name {name!r} was used by tasks of different {kind} sizes "
                        f"({column.shape[1]} and {len(value)}) in one run; give them distinct names"
                    )
                column[k] = value
        for level, diagnostics in zip(controller.stack.levels, record.engine.levels, strict=True):
            if level.singular is None:
                continue
            name, count = str(level.name), len(diagnostics.directions)
            sigma, h = singular.get(
                name, (np.full((ticks, 1), np.nan), np.full((ticks, 1), np.nan))
            )
            if count > sigma.shape[1]:  # more directions than seen so far: widen, NaN before
                extra = np.full((ticks, count - sigma.shape[1]), np.nan)
                sigma, h = np.hstack([sigma, extra]), np.hstack([h, extra])
            singular[name] = (sigma, h)
            for i, (s, a) in enumerate(diagnostics.directions):
                sigma[k, i], h[k, i] = s, a
        if on_tick is not None:
            on_tick(record)
        for _ in range(substeps):
            applied = record.tau if friction is None else record.tau - friction.torque(state.dq)
            state = simulator.step(applied)
        if progress is not None and ((k + 1) % report_every == 0 or k + 1 == ticks):
            progress((k + 1) / ticks)
    return RunLog(
        time,
        qs,
        dqs,
        taus,
        joint_names=tuple(simulator.joint_names),
        levels=levels,
        activation=activation,
        x_units=units,
        singular_values={name: pair[0] for name, pair in singular.items()},
        singular_activation={name: pair[1] for name, pair in singular.items()},
        subsets=subsets,
        approximated=approximated,
        **per_task,
    )
