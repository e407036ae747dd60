"""Closed loop: a controller driving a simulator at a fixed control period.

    log = run(controller, simulator, duration=3.0)                 # control period = simulator dt
    log.time, log.q, log.tau, log.activation["pose:tool0"], log.max_torque_step()

Each control tick reads the simulator's state, computes τ, and holds it for ``control_period / dt``
simulator steps (zero-order hold).
"""

from __future__ import annotations

import math
import signal
import threading
from collections.abc import Callable

import numpy as np

from taskstack.controller import Controller, TorqueRecord
from taskstack.errors import SimulatorError, ValueRangeError
from taskstack.faults import Faults
from taskstack.log import LogRecorder, RunLog
from taskstack.simulation import JointFriction, SimulatorBackend
from taskstack.validation import as_positive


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
    saturate: bool = False,
    faults: Faults | None = None,
) -> RunLog:
    """Run ``controller`` on ``simulator`` for ``duration`` s and record every control tick.

    Args:
        control_period: s, a whole multiple of the simulator's dt (default: dt itself).
        q0: initial configuration, rad (default: the robot's home configuration).
        dq0: initial joint velocity, rad/s (default: at rest).
        on_tick: called with every TorqueRecord (e.g. to change the stack at a given time).
        progress: called with the fraction done after the first tick (the loop runs), then
            about every 5 %.
        friction: joint friction subtracted from τ before every simulator step (the log keeps the
            commanded τ); None: frictionless, as the controller's model.
        saturate: the actuators saturate: τ is clipped to the controller's torque limits before
            the simulator applies it, the same way on every simulator (the log keeps the
            commanded τ).
        faults: noise, delay and dropped ticks between the simulator and the controller
            (:class:`~taskstack.faults.Faults`; its model error is the simulator's own: build the
            simulator from ``faults.simulated(robot)``). The log keeps the state the controller
            saw and the torque it commanded.

    The log grows with the run (nothing is allocated for ticks that have not run). If the run
    stops early — Ctrl-C (KeyboardInterrupt), a simulator that diverges (SimulatorError), any
    error — the exception is re-raised carrying the log of the ticks that ran:
    :func:`partial_log` (``exc.partial_log``), with ``exc.stopped_tick`` and ``exc.stopped_time``.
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
    recorder = LogRecorder(simulator.joint_names, capacity=min(ticks, LogRecorder.CHUNK))
    names = list(simulator.joint_names)
    feedback = None if faults is None else faults.feedback(len(names))
    # the log keeps the robot's own state too where the controller sees another one
    alters_state = faults is not None and bool(faults.q_noise or faults.dq_noise or faults.delay)
    ceiling = controller.torque_limits.limit if saturate else None
    report_every = max(1, ticks // 20)
    k, tick_time = 0, state.time
    interrupt = _Interrupt()
    try:
        for k in range(ticks):
            if interrupt.pending:  # a Ctrl-C that a C callback swallowed (numba compiling)
                raise KeyboardInterrupt
            tick_time = state.time
            q_seen, dq_seen = (
                (state.q, state.dq) if feedback is None else feedback.seen(state.q, state.dq)
            )
            record = controller.compute(q_seen, dq_seen, state.time)
            engine = record.engine
            recorder.append(
                state.time,
                q_seen,
                dq_seen,
                record.tau,
                record.tasks,
                engine.subsets_evaluated,
                engine.approximated,
                [
                    (str(level.name), diagnostics.directions)
                    for level, diagnostics in zip(
                        controller.stack.levels, engine.levels, strict=True
                    )
                    if controller.singular_filter(level) is not None
                ],
                [names.index(joint) for joint in record.over_limit],
                (state.q, state.dq) if alters_state else None,
            )
            if on_tick is not None:
                on_tick(record)
            commanded = record.tau if feedback is None else feedback.sent(record.tau)
            if ceiling is not None:
                commanded = np.clip(commanded, -ceiling, ceiling)
            for _ in range(substeps):
                applied = commanded if friction is None else commanded - friction.torque(state.dq)
                state = simulator.step(applied)
            if progress is not None and (k == 0 or (k + 1) % report_every == 0 or k + 1 == ticks):
                progress((k + 1) / ticks)
        if interrupt.pending:  # swallowed in the last tick: the run still stops as asked
            raise KeyboardInterrupt
    except BaseException as exc:  # Ctrl-C, divergence, any error: keep what ran
        _keep_partial(exc, recorder.log(), k, tick_time)
        raise
    finally:
        interrupt.close()
    return recorder.log()


class _Interrupt:
    """SIGINT noted as well as raised, while a run loops: Python raises KeyboardInterrupt where
    the signal lands, and where that is inside a C callback (llvmlite's object cache, while numba
    compiles a kernel at a first tick) the exception is printed and dropped; the loop then sees
    ``pending`` at its next tick and stops as Ctrl-C asked. Installed only in the main thread
    over Python's default handler (and restored after)."""

    def __init__(self) -> None:
        self.pending = False
        self._previous: object = None
        if (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            self._previous = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum: int, frame: object) -> None:
        self.pending = True
        raise KeyboardInterrupt

    def close(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)  # type: ignore[arg-type]
            self._previous = None


def _keep_partial(exc: BaseException, log: RunLog, tick: int, time: float) -> None:
    """Attach the log of the ticks that ran to ``exc`` (``exc.partial_log``, with
    ``exc.stopped_tick``, the index of the tick it stopped in, and ``exc.stopped_time`` s, that
    tick's time), and say so in its notes. The log holds that tick if its torque was computed."""
    exc.partial_log = log  # type: ignore[attr-defined]
    exc.stopped_tick = tick  # type: ignore[attr-defined]
    exc.stopped_time = time  # type: ignore[attr-defined]
    note = (
        f"the run stopped at t = {time:.6g} s (tick {tick}); its {len(log.time)} ticks logged "
        f"are kept in the exception's partial_log"
    )
    if hasattr(exc, "add_note"):  # Python ≥ 3.11
        exc.add_note(note)


def partial_log(exc: BaseException) -> RunLog | None:
    """The log of the ticks a run made before ``exc`` stopped it (None if it carries none)."""
    log = getattr(exc, "partial_log", None)
    return log if isinstance(log, RunLog) else None
