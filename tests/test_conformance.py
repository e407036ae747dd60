"""Conformance: the same checks on every registered task (built-in or plugin) and robot.

Each task class provides ``example(model)``. Around a target equal to the current value (the task
holds what it sees at its first tick), the error is ``target − x``, so ``J v = −d(error)/ds`` along
q + s v; the drift is ``d/ds J(q + s q̇) q̇``.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_state

from taskstack.plugins import registry
from taskstack.tasks import Task, TaskBase

TASKS = sorted(registry().tasks)
ROBOTS = sorted(registry().robots)


def _bound_example(name: str, model) -> TaskBase:
    task = registry().tasks.get_obj(name).example(model)
    task.bind(model)
    return task


def _parts(task, dynamics, q, dq, frames):
    return dict(task.evaluate_parts(dynamics.compute(q, dq, frames), 0.0))


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("name", TASKS)
def test_task_conformance(name, robot):
    """Per block: shapes, finiteness, determinism, f̂ = f* + J A⁻¹(b + g) − J̇q̇, activation in
    [0, 1], and Jacobian and drift against finite differences (error = target − x; in q̇ for a
    velocity-level task)."""
    robot_desc = registry().robots.get_obj(robot)
    dynamics = registry().dynamics.get_obj("pinocchio")(robot_desc)
    model = dynamics.model
    n = model.nv
    rng = np.random.default_rng(0)
    for _ in range(3):
        task = _bound_example(name, model)
        assert isinstance(task, TaskBase)
        q, dq = random_state(rng, model)
        frames = task.frames()
        state = dynamics.compute(q, dq, frames)
        parts = task.evaluate_parts(state, 0.0)
        assert parts, f"{name}: no blocks"
        if isinstance(task, Task):
            assert [p for p, _ in parts] == [task.name] and parts[0][1].jacobian.shape == (
                task.dim,
                n,
            )
        again = dict(task.evaluate_parts(state, 0.0))  # a pure function of (state, t)
        eps = 1e-6
        plus_minus = []
        for _ in range(3):
            v = rng.normal(size=n)
            plus_minus.append(
                (
                    v,
                    _parts(task, dynamics, q + eps * v, dq, frames),
                    _parts(task, dynamics, q - eps * v, dq, frames),
                )
            )
            if task.velocity_level:  # x is a velocity: J maps q̇ to it
                plus_minus[-1] = (
                    v,
                    _parts(task, dynamics, q, dq + eps * v, frames),
                    _parts(task, dynamics, q, dq - eps * v, frames),
                )
        jac_plus = _parts(task, dynamics, q + eps * dq, dq, frames)
        jac_minus = _parts(task, dynamics, q - eps * dq, dq, frames)
        for part, ev in parts:
            m = ev.jacobian.shape[0]
            assert ev.jacobian.shape == (m, n), part
            for array in (ev.jacobian, ev.drift, ev.command):
                assert np.all(np.isfinite(array)), part
            assert 0.0 <= ev.activation <= 1.0
            for field in ("jacobian", "drift", "command", "compensated_command", "error"):
                # a pure function of the state, to round-off: coal's solvers (collision) keep
                # support-point hints from one call to the next, which moves the last bit
                first, second = getattr(again[part], field), getattr(ev, field)
                assert (first is None) == (second is None), (part, field)
                if first is not None:
                    np.testing.assert_allclose(first, second, rtol=1e-13, atol=1e-15)
            if ev.activation == 0.0:  # left out of the hierarchy: f̂ is never formed
                assert ev.compensated_command is None, part
            else:
                expected = (
                    ev.command
                    + ev.jacobian @ np.linalg.solve(state.mass_matrix, state.bias + state.gravity)
                    - ev.drift
                )
                assert ev.compensated_command.shape == (m,), part
                np.testing.assert_allclose(ev.compensated_command, expected, atol=1e-9)
            assert ev.error is not None, f"{part}: conformance needs an error to check J"
            if isinstance(task, Task):
                np.testing.assert_allclose(ev.error, 0.0, atol=1e-12)  # target held at first tick
            for v, plus, minus in plus_minus:
                directional = -(plus[part].error - minus[part].error) / (2 * eps)
                np.testing.assert_allclose(ev.jacobian @ v, directional, atol=1e-7, err_msg=part)
            drift_fd = (jac_plus[part].jacobian - jac_minus[part].jacobian) / (2 * eps) @ dq
            np.testing.assert_allclose(ev.drift, drift_fd, atol=1e-7, err_msg=part)


@pytest.mark.parametrize("robot", ROBOTS)
def test_robot_conformance(robot):
    desc = registry().robots.get_obj(robot)
    assert desc.urdf_path.is_file()
    dynamics = registry().dynamics.get_obj("pinocchio")(desc)
    model = dynamics.model
    assert desc.tool_frame in model.frame_names
    assert desc.home_q.shape == (model.nv,)
    assert np.all(desc.home_q > model.position_lower) and np.all(desc.home_q < model.position_upper)
    state = dynamics.compute(desc.home_q, np.zeros(model.nv))
    assert np.linalg.eigvalsh(state.mass_matrix).min() > 0
    assert np.all(np.isfinite(model.effort_limit)), "every joint needs a torque limit"
