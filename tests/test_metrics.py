"""Run metrics on a log whose figures are known by construction."""

from __future__ import annotations

import re

import numpy as np
import pytest

from taskstack.errors import ShapeError, ValueRangeError
from taskstack.log import RunLog
from taskstack.metrics import summarize


def test_summarize(dynamics):
    model = dynamics.model
    ticks = 10
    q = np.tile(np.zeros(6), (ticks, 1))
    q[4, 1] = model.position_upper[1] - 0.05  # 5 cm from the limit once
    tau = np.zeros((ticks, 6))
    tau[3, 0] = 75.0  # half of base_yaw's 150 N·m, a step of 75 in and out
    error = np.zeros((ticks, 3))
    error[:, 0] = np.arange(ticks)  # ‖e‖ = 0 … 9
    dq = np.zeros_like(q)
    dq[[2, 7], 4] = 1.5 * model.velocity_limit[4]  # wrist_pitch over its limit at two ticks
    dq[5, 0] = -0.5 * model.velocity_limit[0]
    log = RunLog(
        np.arange(ticks) * 0.002,
        q,
        dq,
        tau,
        joint_names=model.joint_names,
        activation={"p": np.r_[np.zeros(5), np.ones(5)]},
        error={"p": error},
    )
    metrics = summarize(log, model)
    assert metrics.velocity_limit_ratio == pytest.approx(1.5)
    assert metrics.ticks_over_velocity_limit == 2
    assert metrics.ticks == ticks and metrics.duration == pytest.approx(0.02)
    assert metrics.max_torque_step == 75.0 and metrics.max_torque["base_yaw"] == 75.0
    assert metrics.torque_limit_ratio == pytest.approx(0.5)
    weaker = np.array(model.effort_limit)
    weaker[0] = 100.0  # the controller's own limits (Controller(effort_limits=...)), N·m
    assert summarize(log, model, weaker).torque_limit_ratio == pytest.approx(0.75)
    with pytest.raises(ShapeError, match=r"effort_limit must have shape \(6,\)"):
        summarize(log, model, [1.0])
    weaker[0] = np.inf  # no limit on that joint: as TorqueLimits takes it
    assert summarize(log, model, weaker).torque_limit_ratio == 0.0
    with pytest.raises(ValueRangeError, match="effort_limit must be > 0"):
        summarize(log, model, np.zeros(6))
    assert metrics.joint_limit_margin["shoulder_pitch"] == pytest.approx(0.05)
    task = metrics.tasks["p"]
    assert task.rms_error == pytest.approx(np.sqrt(np.mean(np.arange(5, ticks) ** 2)))  # fully on
    assert task.max_error == 9.0 and task.final_error == 9.0
    assert task.active_time == pytest.approx(0.01)
    assert "base_yaw" in metrics.table()


def test_error_figures_count_only_ticks_fully_on_and_json_has_no_nan(dynamics):
    model = dynamics.model
    h = np.array([0.0, 0.5, 1.0, 1.0, 0.5, np.nan])
    error = np.array([[9.0], [9.0], [1.0], [2.0], [9.0], [np.nan]])
    log = RunLog(
        np.arange(6) * 0.002,
        np.zeros((6, 6)),
        np.zeros((6, 6)),
        np.zeros((6, 6)),
        joint_names=model.joint_names,
        activation={"ramped": h, "never": np.zeros(6)},
        error={"ramped": error, "never": error},
    )
    metrics = summarize(log, model)
    ramped = metrics.tasks["ramped"]
    assert ramped.max_error == 2.0 and ramped.final_error == 2.0
    assert ramped.rms_error == pytest.approx(np.sqrt(2.5))
    assert ramped.active_time == pytest.approx(4 * 0.002)
    assert np.isnan(metrics.tasks["never"].rms_error)
    assert metrics.as_dict()["tasks"]["never"]["rms_error"] is None


def _two_kinds_log(model) -> RunLog:
    """Four ticks of a collision pair (x a distance) and a joint-limit block (its error the depth
    into the buffer), 0.5 s apart."""
    t = np.arange(4) * 0.5
    n = model.nv
    joint = model.joint_names[1]
    return RunLog(
        time=t,
        q=np.zeros((4, n)),
        dq=np.zeros((4, n)),
        tau=np.zeros((4, n)),
        joint_names=model.joint_names,
        levels={"collision:a~b": "top", f"joint_limits:{joint}": "top", "pose": "main"},
        activation={
            "collision:a~b": np.array([0.0, 0.4, 1.0, 0.2]),
            f"joint_limits:{joint}": np.array([0.0, 0.3, 0.6, 0.0]),
            "pose": np.ones(4),
        },
        error={
            "collision:a~b": np.array([[0.0], [0.03], [0.06], [0.01]]),
            f"joint_limits:{joint}": np.array([[0.0], [-0.05], [0.09], [0.2]]),
            "pose": np.full((4, 3), 1e-3),
        },
        x={"collision:a~b": np.array([[0.2], [0.12], [0.04], [0.1]])},
        kinds={
            "collision:a~b": "distance",
            f"joint_limits:{joint}": "position_limit",
            "pose": "tracking",
        },
    )


def test_constraints_are_summarised_by_how_close_they_came(dynamics, tmp_path):
    """A distance block: its smallest distance and when; a limit block: its deepest excursion
    into the buffer while active (not after it left); both their peak h and times; the summary
    prints them; the kinds survive log.npz."""
    model = dynamics.model
    log = _two_kinds_log(model)
    metrics = summarize(log, model)
    pair = metrics.tasks["collision:a~b"]
    assert (pair.closest, pair.closest_time, pair.peak_activation) == (0.04, 1.0, 1.0)
    assert pair.active_time == 1.5 and pair.full_time == 0.5
    joint = model.joint_names[1]
    limit = metrics.tasks[f"joint_limits:{joint}"]
    assert (limit.closest, limit.closest_time, limit.peak_activation) == (0.09, 1.0, 0.6)
    assert np.isnan(metrics.tasks["pose"].closest)
    table = metrics.table()
    assert (
        "collision (distances above a safety value): 1 blocks, 1 active; closest 0.04 m (a~b"
        in table
    )
    assert f"deepest into its buffer 0.09 rad ({joint}, t = 1.000 s)" in table
    loaded = RunLog.load(log.save_npz(tmp_path / "log.npz"))
    assert loaded.kinds == log.kinds


def test_a_task_mixing_units_gets_figures_per_unit(dynamics):
    """A pose's error norm mixes m and rad: the summary gives each unit's rows on their own."""
    ticks = 4
    error = np.zeros((ticks, 6))
    error[:, 0] = [0.3, 0.4, 0.0, 0.003]  # m
    error[:, 4] = [0.0, 0.0, 0.02, 0.001]  # rad
    log = RunLog(
        np.arange(ticks) * 0.002,
        np.zeros((ticks, 6)),
        np.zeros((ticks, 6)),
        np.zeros((ticks, 6)),
        joint_names=dynamics.model.joint_names,
        activation={"pose": np.r_[0.5, np.ones(3)], "plain": np.ones(ticks)},
        error={"pose": error, "plain": error[:, :3]},
        x_units={"pose": ("m",) * 3 + ("rad",) * 3, "plain": ("m",) * 3},
    )
    metrics = summarize(log, dynamics.model)
    pose = metrics.tasks["pose"]
    assert set(pose.by_unit) == {"m", "rad"} and metrics.tasks["plain"].by_unit == {}
    position, rotation = pose.by_unit["m"], pose.by_unit["rad"]
    assert position.max == pytest.approx(0.4) and position.final == pytest.approx(0.003)
    assert position.rms == pytest.approx(np.sqrt((0.4**2 + 0.003**2) / 3))  # ticks at h = 1
    assert rotation.max == pytest.approx(0.02) and rotation.final == pytest.approx(0.001)
    assert pose.final_error == pytest.approx(np.hypot(0.003, 0.001))  # the mixed norm, kept
    table = metrics.table()
    assert "\n  pose [m] " in table and "\n  pose [rad] " in table
    assert not re.search(r"\n  pose +\d", table)  # no row of the mixed norm
    assert metrics.as_dict()["tasks"]["pose"]["by_unit"]["rad"]["max"] == pytest.approx(0.02)
