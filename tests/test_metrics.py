"""Run metrics on a log whose figures are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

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
