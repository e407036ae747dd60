"""The closed-loop runner: log contents and shapes, appearing tasks, callbacks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from taskstack import Controller, Level, Stack
from taskstack.errors import ShapeError, ValueRangeError
from taskstack.plugins import registry
from taskstack.runner import run
from taskstack.tasks import JointPosture, Position


def test_log_shapes_and_late_task(arm6):
    stack = Stack([[JointPosture()]])
    controller = Controller(arm6, stack)
    stack.insert(Position("tool0"), into="level0", over=0.02, at=0.05)
    seen = []
    sim = registry().simulators.get_obj("integrator")(arm6)
    log = run(controller, sim, 0.1, on_tick=lambda record: seen.append(record.time))
    assert log.q.shape == log.dq.shape == log.tau.shape == (50, 6)
    np.testing.assert_allclose(log.time, np.arange(50) * 0.002, atol=1e-12)
    assert seen == list(log.time)
    h = log.activation["position:tool0"]
    assert h[0] == 0.0 and h[-1] == 1.0 and np.all(np.diff(h) >= 0)
    assert log.error["posture"].shape == (50, 6)
    np.testing.assert_allclose(log.q[0], arm6.home_q)
    assert log.max_torque_step() == pytest.approx(log.torque_steps().max())


def test_rejects_bad_duration(arm6):
    controller = Controller(arm6, Stack([[JointPosture()]]))
    simulator = registry().simulators.get_obj("integrator")(arm6)
    with pytest.raises(ValueRangeError, match="duration"):
        run(controller, simulator, 0.0)
    with pytest.raises(ValueRangeError, match="shorter than two control periods"):
        run(controller, simulator, 0.002)


def test_control_period_holds_torque_over_substeps(arm6):
    controller = Controller(arm6, Stack([[JointPosture()]]))
    simulator = registry().simulators.get_obj("integrator")(arm6, dt=0.001)
    log = run(controller, simulator, 0.1, control_period=0.004)
    assert log.q.shape == (25, 6)
    np.testing.assert_allclose(np.diff(log.time), 0.004, atol=1e-12)
    assert simulator.time == pytest.approx(0.1)
    with pytest.raises(ValueRangeError, match="whole multiple"):
        run(controller, simulator, 0.1, control_period=0.0025)


def test_progress_is_reported(arm6):
    fractions = []
    controller = Controller(arm6, Stack([[JointPosture()]]))
    run(
        controller,
        registry().simulators.get_obj("integrator")(arm6),
        0.2,
        progress=fractions.append,
    )
    assert fractions[0] == 0.01  # after the first tick: the loop runs
    assert fractions[-1] == 1.0 and len(fractions) == 21 and fractions == sorted(fractions)


def test_friction_is_an_explicit_torque_term(arm6, dynamics):
    """With τ = g, a spinning base slows down under friction, exactly as stepping the simulator by
    hand with τ − friction(q̇) does."""
    from taskstack.simulation import JointFriction

    friction = JointFriction(
        viscous=[2.0, 0, 0, 0, 0, 0], coulomb=[0.5, 0, 0, 0, 0, 0], velocity_scale=0.05
    )
    np.testing.assert_allclose(
        friction.torque(np.full(6, 0.1)), [0.2 + 0.5 * np.tanh(2), 0, 0, 0, 0, 0]
    )

    class Gravity(Controller):
        def compute(self, q, dq, t):
            record = super().compute(q, dq, t)
            return dataclasses.replace(record, tau=dynamics.compute(q, dq).gravity.copy())

    controller = Gravity(arm6, Stack([[JointPosture()]]))
    dq0 = np.array([0.5, 0, 0, 0, 0, 0])
    sim = registry().simulators.get_obj("integrator")(arm6)
    run(controller, sim, 0.2, dq0=dq0, friction=friction)
    by_hand = registry().simulators.get_obj("integrator")(arm6)
    state = by_hand.reset(arm6.home_q, dq0)
    for _ in range(100):
        tau = dynamics.compute(state.q, state.dq).gravity - friction.torque(state.dq)
        state = by_hand.step(tau)
    np.testing.assert_allclose(sim.state().q, state.q, atol=1e-12)
    assert 0 < sim.state().dq[0] < 0.5 * 0.97  # slowed by friction
    with pytest.raises(ValueRangeError, match="friction viscous must be >= 0"):
        JointFriction(viscous=-1.0)
    with pytest.raises(ShapeError, match=r"friction viscous must be a scalar or have shape \(6,\)"):
        run(controller, sim, 0.1, friction=JointFriction(viscous=[1.0, 2.0, 3.0]))


def test_singular_directions_are_logged(arm6, tmp_path):
    from taskstack import Position
    from taskstack.activation import SingularFilter
    from taskstack.log import RunLog

    level = Level([Position("tool0")], name="position", singular=SingularFilter(50.0, 20.0))
    controller = Controller(arm6, Stack([level, [JointPosture()]]))
    log = run(controller, registry().simulators.get_obj("integrator")(arm6), 0.02)
    sigma, h = log.singular_values["position"], log.singular_activation["position"]
    assert sigma.shape == h.shape == (10, 3)
    controller.reset()  # a new run from t = 0 (time must not go backwards within one)
    record = controller.compute(log.q[0], log.dq[0], 0.0)
    np.testing.assert_allclose(sigma[0], [s for s, _ in record.engine.levels[0].directions])
    assert np.all(np.diff(sigma, axis=1) >= 0) and np.all((h >= 0) & (h <= 1))
    back = RunLog.load(log.save_npz(tmp_path / "log.npz"))
    np.testing.assert_array_equal(back.singular_activation["position"], h)


# -- a run that stops early keeps its log ---------------------------------------------------------
def _integrator(arm6):
    return registry().simulators.get_obj("integrator")(arm6)


def test_interrupted_run_keeps_the_ticks_that_ran_without_preallocating(arm6):
    """Ctrl-C (KeyboardInterrupt) in the 31st tick of a run asked for 1e12 s: the exception
    carries the 31 ticks logged, and nothing was allocated for the rest (the run starts at once)."""
    from taskstack.runner import partial_log

    controller = Controller(arm6, Stack([[JointPosture()]]))
    count = []

    def on_tick(record):
        count.append(record.time)
        if len(count) == 31:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as info:
        run(controller, _integrator(arm6), 1e12, on_tick=on_tick)
    log = partial_log(info.value)
    assert log is not None and log.q.shape == (31, 6) and info.value.stopped_tick == 30
    np.testing.assert_allclose(log.time, np.arange(31) * 0.002, atol=1e-12)
    assert info.value.stopped_time == pytest.approx(0.06)
    assert log.error["posture"].shape == (31, 6)


def test_divergence_keeps_the_log_and_names_the_tick(arm6):
    from taskstack.errors import DivergenceError
    from taskstack.runner import partial_log

    class Push(JointPosture):  # a task gone wrong: an absurd command after 0.02 s
        def command(self, state, t):
            return super().command(state, t) + (1e9 if t >= 0.02 else 0.0)

    controller = Controller(arm6, Stack([[Push()]]))
    with pytest.raises(DivergenceError, match="diverged at t = ") as info:
        run(controller, _integrator(arm6), 1.0)
    log = partial_log(info.value)
    assert len(log.time) == info.value.stopped_tick + 1 == 11  # the tick whose torque diverged
    assert np.all(np.isfinite(log.q)) and np.abs(log.tau[-1]).max() > 1e6
    if hasattr(info.value, "__notes__"):
        assert "tick 10" in info.value.__notes__[0]


def test_scenario_writes_the_partial_log_and_metrics_when_a_run_stops(tmp_path, monkeypatch):
    """run_scenario with out=: an error mid-run leaves log.npz (loadable), log.csv and
    metrics.json of the ticks that ran, marked "stopped"."""
    import json

    from taskstack import scenarios
    from taskstack.log import RunLog
    from taskstack.scenarios import run_scenario

    original = scenarios.run

    def stop_after_50(*args, **kwargs):
        def on_tick(record):
            if record.time >= 0.1:
                raise RuntimeError("stopped by the test")

        return original(*args, **{**kwargs, "on_tick": on_tick})

    monkeypatch.setattr(scenarios, "run", stop_after_50)
    with pytest.raises(RuntimeError, match="stopped by the test") as info:
        run_scenario("ramped_lock", simulator="integrator", out=tmp_path / "out", plots=False)
    assert [p.name for p in info.value.partial_files] == ["log.npz", "log.csv", "metrics.json"]
    log = RunLog.load(tmp_path / "out" / "log.npz")
    assert len(log.time) == 51
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["stopped"] is True and metrics["ticks"] == 51


def test_stopped_tick_and_time_name_the_same_tick(arm6):
    """Stopped in the progress callback (after tick 24's step): tick 24, its time 0.048 s, and
    the log holds ticks 0..24."""
    from taskstack.runner import partial_log

    controller = Controller(arm6, Stack([[JointPosture()]]))

    def progress(fraction):
        if fraction > 0.002:  # not the report of the first tick
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as info:
        run(controller, _integrator(arm6), 1.0, progress=progress)  # then reports after tick 24
    log = partial_log(info.value)
    assert info.value.stopped_tick == len(log.time) - 1 == 24
    assert info.value.stopped_time == pytest.approx(log.time[-1]) == pytest.approx(0.048)


def test_a_ctrl_c_swallowed_inside_a_tick_still_stops_the_run(arm6):
    """Where SIGINT lands in a C callback (llvmlite's, while numba compiles at a first tick) the
    KeyboardInterrupt is printed and dropped; the loop notes the signal and stops at the next
    tick. Python's own handler is back after the run."""
    import os
    import signal

    controller = Controller(arm6, Stack([[JointPosture()]]))
    ticks = []
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)  # CI: may be ignored

    def swallowing(record):
        ticks.append(record.time)
        if len(ticks) == 5:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):  # the handler runs between bytecodes
                    pass
            except KeyboardInterrupt:
                pass  # what a C callback boundary does to it

    try:
        with pytest.raises(KeyboardInterrupt) as info:
            run(controller, _integrator(arm6), 1.0, on_tick=swallowing)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ticks.clear()
        with pytest.raises(KeyboardInterrupt):  # swallowed in the last tick (the 5th of 5)
            run(Controller(arm6, Stack([[JointPosture()]])), _integrator(arm6), 0.01,
                on_tick=swallowing)  # fmt: skip
    finally:
        signal.signal(signal.SIGINT, inherited)
    assert info.value.stopped_tick == 5 and len(ticks) == 5
