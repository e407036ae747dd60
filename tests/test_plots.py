"""Figures: three PNG files, non-empty, written without a display."""

from __future__ import annotations

import types

import numpy as np

from taskstack.log import RunLog
from taskstack.plots import plot_run


def test_plot_run_writes_pngs(tmp_path, dynamics):
    t = np.linspace(0, 1, 50)
    q = np.outer(np.sin(t), np.ones(6))
    log = RunLog(
        t,
        q,
        q,
        10 * q,
        joint_names=dynamics.model.joint_names,
        activation={"pose": np.ones(50), "lock": np.clip(t * 2 - 0.5, 0, 1)},
        x={"pose": np.c_[q[:, :3], q[:, :3]]},
        x_desired={"pose": np.zeros((50, 6))},
        x_units={"pose": ("m",) * 3 + ("rad",) * 3},
    )
    paths = plot_run(log, dynamics.model, tmp_path / "figs", title="test")
    assert [p.name for p in paths] == ["joints.png", "tasks.png", "torques.png"]
    for path in paths:
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_plot_run_one_joint_one_task(tmp_path):
    """Single-axis figures (a 1-joint robot, one task, no coordinates) still work."""
    model = types.SimpleNamespace(
        position_lower=np.array([-1.0]),
        position_upper=np.array([1.0]),
        effort_limit=np.array([5.0]),
    )
    t = np.linspace(0, 1, 20)
    log = RunLog(
        t, t[:, None], t[:, None], t[:, None], joint_names=("j",), activation={"a": np.ones(20)}
    )
    assert [p.name for p in plot_run(log, model, tmp_path)] == ["joints.png", "torques.png"]


def test_constraint_groups_and_the_report(tmp_path, dynamics):
    """Constraint blocks (a collision group of 12 pairs, 2 ever active; a joint-limit block)
    get their own activation panels and a panel of what they guard; report.html shows the
    summary and links every figure."""
    from taskstack.metrics import summarize
    from taskstack.plots import write_report

    model = dynamics.model
    t = np.linspace(0.0, 1.0, 60)
    q = np.outer(np.sin(t), np.ones(6))
    joint = model.joint_names[0]
    pairs = [f"collision:link{k}~table" for k in range(12)]
    activation = {name: np.zeros(60) for name in pairs}
    activation[pairs[3]] = np.clip(np.sin(3 * t), 0, 1)
    activation[pairs[7]] = 0.5 * np.clip(np.sin(3 * t), 0, 1)
    activation[f"joint_limits:{joint}"] = np.clip(t - 0.5, 0, 1)
    activation["pose"] = np.ones(60)
    log = RunLog(
        t, q, q, 10 * q,
        joint_names=model.joint_names,
        levels=dict.fromkeys(activation, "top"),
        activation=activation,
        error={f"joint_limits:{joint}": np.c_[0.1 * t]},
        x={name: np.c_[0.2 - 0.1 * activation[name]] for name in pairs}
        | {f"joint_limits:{joint}": q[:, :1], "pose": q[:, :3]},
        x_desired={name: np.full((60, 1), 0.15) for name in pairs}
        | {f"joint_limits:{joint}": np.full((60, 1), 0.4)},
        x_units={name: ("m",) for name in pairs} | {"pose": ("m",) * 3},
        kinds=dict.fromkeys(pairs, "distance") | {f"joint_limits:{joint}": "position_limit"},
    )  # fmt: skip
    figures = plot_run(log, model, tmp_path, title="run")
    assert [p.name for p in figures] == ["joints.png", "tasks.png", "torques.png"]
    summary = summarize(log, model).table()
    report = write_report(tmp_path, "run", summary, figures)
    text = report.read_text()
    assert all(f'src="{p.name}"' in text for p in figures)
    assert "collision (distances above a safety value): 12 blocks, 2 active" in text


def test_a_log_without_ticks_draws_nothing(tmp_path, dynamics):
    empty = RunLog(np.zeros(0), np.zeros((0, 6)), np.zeros((0, 6)), np.zeros((0, 6)),
                   joint_names=dynamics.model.joint_names)  # fmt: skip
    assert plot_run(empty, dynamics.model, tmp_path) == []
