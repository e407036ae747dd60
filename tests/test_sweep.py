"""Sweeps: the value grammar, the points (grid × seeds × draws, reproducible), a sweep on the
local pool, in this process and on Ray giving the same table, resumption, failed points as rows,
the figures, and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from taskstack.cli import main
from taskstack.errors import DataError, TaskError, UnknownNameError
from taskstack.sweep import Axis, load_rows, points, sweep

#: A sweep that runs in about a second a point: a pose step, 0.2 s, on the integrator.
STEP = [Axis.parse("step_scale=0.5,1"), Axis.parse("duration=0.2")]


def test_the_value_grammar():
    assert Axis.parse("a=1,2.5,-3e-2").values == (1.0, 2.5, -0.03)
    assert Axis.parse(" b = 0:1:3 ").values == (0.0, 0.5, 1.0)
    drawn = Axis.parse("c=uniform(0.1, 0.5)")
    assert drawn.random and (drawn.low, drawn.high) == (0.1, 0.5)
    for bad, message in (
        ("a", "NAME=a,b,c"), ("a=", "NAME=a,b,c"), ("a=x", "NAME=a,b,c"),
        ("a=0:1:1", "count >= 2"), ("a=1,1", "given twice"), ("a=uniform(2,1)", "low < high"),
        ("a=1,nan", "finite"),
    ):  # fmt: skip
        with pytest.raises(TaskError, match=message):
            Axis.parse(bad)


def test_points_are_the_grid_times_seeds_times_draws_and_reproducible():
    grid = points([Axis.parse("a=1,2,3"), Axis.parse("b=0:1:2")], seeds=2)
    assert len(grid) == 12 and [p.index for p in grid] == list(range(12))
    assert {(p.params["a"], p.params["b"], p.seed) for p in grid} == {
        (a, b, s) for a in (1, 2, 3) for b in (0, 1) for s in (0, 1)
    }
    drawn = points([Axis.parse("a=1,2"), Axis.parse("r=uniform(0,1)")], seeds=2, samples=3)
    assert len(drawn) == 12
    r = [p.params["r"] for p in drawn]
    assert len(set(r)) == 12 and all(0 <= v < 1 for v in r)
    again = points([Axis.parse("a=1,2"), Axis.parse("r=uniform(0,1)")], seeds=2, samples=3)
    assert [p.params for p in again] == [p.params for p in drawn]  # the same sweep, the same draws
    with pytest.raises(TaskError, match="swept twice"):
        points([Axis.parse("a=1"), Axis.parse("a=2")])


def test_a_sweep_runs_resumes_and_gives_the_same_table_on_every_executor(tmp_path):
    """The physics per point: the pose step's largest error scales with step_scale (0.5 → half);
    seeds change nothing here (no noise). In-process, on the local pool and on Ray the table is
    the same to the byte; a sweep run again skips what is done."""
    local = sweep("pose_step", STEP, seeds=2, simulator="integrator", out=tmp_path / "local",
                  jobs=2)  # fmt: skip
    assert local.ran == 4 and [r["point"] for r in local.rows] == [0, 1, 2, 3]
    assert all(r["status"] == "ok" for r in local.rows)
    error = {r["step_scale"]: r["pose:tool0/max_error"] for r in local.rows}
    assert error[0.5] == pytest.approx(0.5 * np.linalg.norm([0.05, -0.04, 0.06]), rel=1e-6)
    assert error[1.0] == pytest.approx(2 * error[0.5], rel=1e-9)
    again = sweep("pose_step", STEP, seeds=2, simulator="integrator", out=tmp_path / "local")
    assert again.ran == 0 and again.rows == local.rows
    (tmp_path / "local" / "points" / f"{_key(local, 3)}.json").unlink()  # as if interrupted
    resumed = sweep("pose_step", STEP, seeds=2, simulator="integrator", out=tmp_path / "local")
    assert resumed.ran == 1 and resumed.rows == local.rows
    inline = sweep("pose_step", STEP, seeds=2, simulator="integrator", out=tmp_path / "inline",
                   jobs=1, plots=False)  # fmt: skip
    on_ray = sweep("pose_step", STEP, seeds=2, simulator="integrator", out=tmp_path / "ray",
                   executor="ray", plots=False)  # fmt: skip
    text = local.csv.read_text()
    assert inline.csv.read_text() == text and on_ray.csv.read_text() == text
    rows = load_rows(local.csv)
    assert rows[0]["point"] == "0" and rows[0]["status"] == "ok" and float(rows[3]["step_scale"]) == 1
    assert [p.name for p in local.figures] == ["summary.png"]


def _key(result, index: int) -> str:
    from taskstack.sweep import Point

    row = result.rows[index]
    point = Point(index, row["seed"], {k: row[k] for k in ("step_scale", "duration")})
    return point.key("pose_step", None, "integrator")


def test_failed_points_are_rows_and_a_folder_holds_one_sweep(tmp_path):
    """A point whose run diverges (a simulated arm 100 times lighter than the controller's model)
    or cannot start (a drop probability of 2) is a row with its status and message; two swept
    parameters give a heat map."""
    axes = [Axis.parse("lock_ramp=0,0.3"), Axis.parse("lock_start=0.1,0.2"),
            Axis.parse("duration=0.3")]  # fmt: skip
    result = sweep("ramped_lock", axes, simulator="integrator", out=tmp_path / "s", jobs=1)
    assert {r["status"] for r in result.rows} == {"ok"}
    assert [p.name for p in result.figures] == ["summary.png", "heatmap.png"]
    with pytest.raises(DataError, match="holds another sweep"):
        sweep("ramped_lock", axes[:2], simulator="integrator", out=tmp_path / "s")
    bad = sweep("pose_step", [Axis.parse("drop=0.5,2"), Axis.parse("mass_scale=1,0.01"),
                              Axis.parse("duration=0.3")],
                simulator="integrator", out=tmp_path / "bad", jobs=1, plots=False)  # fmt: skip
    assert [r["status"] for r in bad.rows] == ["ok", "diverged", "error", "error"]
    assert "diverged at t = " in bad.rows[1]["message"] and "drop" in bad.rows[2]["message"]
    with pytest.raises(UnknownNameError, match="'pose_step'"):
        sweep("pose_stp", STEP, out=tmp_path / "x")
    saved = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert saved["scenario"] == "ramped_lock" and saved["seeds"] == 1


def test_the_sweep_command(tmp_path, capsys):
    code = main(["sweep", "pose_step", "--param", "step_scale=0.5,1", "--param", "duration=0.2",
                 "--sim", "integrator", "--jobs", "1", "--quiet", "--out", str(tmp_path)])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and "2 points (2 ok); ran 2 now" in out
    assert (tmp_path / "pose_step-integrator-sweep" / "results.csv").is_file()
    assert main(["sweep", "pose_step", "--param", "step_scale", "--out", str(tmp_path)]) == 2
    assert "NAME=a,b,c" in capsys.readouterr().err


def test_a_scenarios_own_measurements_are_columns(tmp_path):
    """The paper's scenarios measure velocity reversals in the buffer, the limit margin, ...: a
    sweep row carries them as measured/<name>. The potential field reverses the joint's velocity
    in its buffer (the paper's Figs. 8–9); IDVA's joint-limit task does not."""
    field = sweep("paper_6_1_potential_field", [Axis.parse("eta=0.5")], simulator="integrator",
                  out=tmp_path / "field", jobs=1, plots=False).rows[0]  # fmt: skip
    idva = sweep("paper_6_1_beyond_range", [Axis.parse("duration=4.4")], simulator="integrator",
                 out=tmp_path / "idva", jobs=1, plots=False).rows[0]  # fmt: skip
    assert field["measured/velocity_reversals"] >= 2 and idva["measured/velocity_reversals"] == 0
    assert idva["measured/limit_margin"] > 0 and field["measured/limit_margin"] > 0


def test_a_sweep_checks_its_names_first_and_resumes_from_what_it_can_read(tmp_path):
    with pytest.raises(UnknownNameError, match="'step_scale', 'duration'"):
        sweep("pose_step", [Axis.parse("stepscale=1,2")], simulator="integrator",
              out=tmp_path / "typo")  # fmt: skip
    assert not (tmp_path / "typo").exists()  # nothing written, nothing run
    axes = [Axis.parse("drop=0.5,2"), Axis.parse("duration=0.2")]
    first = sweep("pose_step", axes, simulator="integrator", out=tmp_path / "s", jobs=1,
                  plots=False)  # fmt: skip
    assert [r["status"] for r in first.rows] == ["ok", "error"]
    files = sorted((tmp_path / "s" / "points").glob("*.json"))
    ok_file = next(f for f in files if json.loads(f.read_text())["status"] == "ok")
    ok_file.write_text("")  # as if stopped while writing it
    again = sweep("pose_step", axes, simulator="integrator", out=tmp_path / "s", jobs=1,
                  plots=False)  # fmt: skip
    assert again.ran == 2 and again.rows == first.rows  # the unreadable one and the error


def test_a_measurement_that_fails_is_the_points_error_row(tmp_path, monkeypatch):
    """The run's metrics stand, the status says error with the measurement's exception (so a
    rerun, once it is fixed, runs the point again), and the other points go on."""
    import dataclasses

    from taskstack.plugins import Entry, registry

    spec = registry().scenarios.get_obj("pose_step")
    calls = []

    def measure(result):
        calls.append(result)
        if len(calls) == 1:
            raise ValueError("no such column")
        return {"ticks": len(result.log.time)}

    fragile = dataclasses.replace(spec, measurements=measure)
    monkeypatch.setitem(
        registry().scenarios._entries, "fragile", Entry("fragile", fragile, "", "tests")
    )
    rows = sweep("fragile", STEP, simulator="integrator", out=tmp_path / "m", jobs=1,
                 plots=False).rows  # fmt: skip
    assert [r["status"] for r in rows] == ["error", "ok"]
    assert rows[0]["message"] == "measurements: ValueError: no such column"
    assert rows[0]["max_torque_step"] > 0 and rows[1]["measured/ticks"] == 100
