"""Scenarios: every registered one runs on every robot; files, overrides, custom scenarios."""

from __future__ import annotations

import time
import types

import numpy as np
import pytest

from taskstack.errors import DataError, TaskError, TaskstackError, UnknownNameError
from taskstack.plugins import registry
from taskstack.robots import load
from taskstack.scenarios import Scenario, run_scenario
from taskstack.scenarios.viewer import live_view
from taskstack.stack import Stack
from taskstack.tasks import JointPosture

SCENARIOS = sorted(registry().scenarios)
ROBOTS = sorted(registry().robots)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_runs_on_every_robot(name, robot):
    result = run_scenario(name, simulator="integrator", robot=robot, duration=0.3)
    assert result.robot == robot and result.log.q.shape == (150, len(result.log.joint_names))
    assert np.all(np.isfinite(result.log.tau))
    assert result.files == ()
    assert result.metrics.torque_limit_ratio < 1.0, "a shipped scenario exceeds a torque limit"


def test_pose_step_converges_and_writes_files(tmp_path):
    result = run_scenario("pose_step", simulator="integrator", out=tmp_path)
    task = result.metrics.tasks["pose:tool0"]
    assert task.max_error == pytest.approx(np.linalg.norm([0.05, -0.04, 0.06]), rel=1e-6)
    assert task.final_error < 1e-4
    assert {p.name for p in result.files} == {
        "log.npz",
        "log.csv",
        "metrics.json",
        "joints.png",
        "tasks.png",
        "torques.png",
        "singular.png",  # the pose level is filtered by default; nothing fades here
        "report.html",  # the summary and every figure on one page
    }
    assert np.all(
        result.log.singular_activation["main"][np.isfinite(result.log.singular_values["main"])]
        == 1.0
    )


def test_custom_scenario_and_context():
    seen = {}

    def build(context):
        seen["tool"] = np.array(context.frame().position_in_world)
        seen["q0"] = context.q0
        return Stack([[JointPosture(context.q0 + 0.05)]])

    custom = Scenario(build, duration=0.5, start=lambda context: context.q0 + 0.1)
    result = run_scenario(custom, simulator="integrator")
    np.testing.assert_allclose(result.log.q[0], seen["q0"])
    np.testing.assert_allclose(seen["q0"], load("arm6").home_q + 0.1)
    assert np.abs(result.log.q[-1] - (seen["q0"] + 0.05)).max() < 1e-3
    assert seen["tool"].shape == (3,)


def test_start_and_duration_from_parameters():
    """A start drawn from the run's parameters and seed, a duration set by a parameter."""

    def start(context):
        return context.q0 + context.rng.uniform(-1, 1, 6) * context.param("spread")

    custom = Scenario(
        lambda context: Stack([[JointPosture(context.q0)]]),
        duration=lambda params: params["ticks"] * 0.002,
        start=start,
        parameters={"spread": 0.0, "ticks": 5.0},
    )
    home = load("arm6").home_q
    still = run_scenario(custom, simulator="integrator")
    np.testing.assert_allclose(still.log.q[0], home)
    assert len(still.log.time) == 5
    a, b, c = (
        run_scenario(custom, simulator="integrator", params={"spread": 0.1, "ticks": 8}, seed=s)
        for s in (1, 1, 2)
    )
    assert len(a.log.time) == 8
    np.testing.assert_array_equal(a.log.q[0], b.log.q[0])
    assert 0 < np.abs(a.log.q[0] - home).max() <= 0.1
    assert np.abs(a.log.q[0] - c.log.q[0]).max() > 1e-3
    assert len(run_scenario(custom, simulator="integrator", duration=0.004).log.time) == 2
    bad = Scenario(custom.build, duration=0.1, start=lambda context: context.q0[:3])
    with pytest.raises(TaskError, match=r"6 finite joint angles"):
        run_scenario(bad, simulator="integrator")


def test_errors(monkeypatch):
    with pytest.raises(UnknownNameError, match=r"valid scenarios: .*ramped_lock"):
        run_scenario("dance")
    with pytest.raises(TaskError, match="must be a Scenario"):
        run_scenario(42)  # type: ignore[arg-type]
    with pytest.raises(TaskError, match="has no viewer; watch a run with --sim mujoco"):
        run_scenario("pose_step", simulator="integrator", view=True, duration=0.1)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(TaskstackError, match="display"):
        run_scenario("pose_step", simulator="mujoco", view=True, duration=0.1)
    with pytest.raises(DataError, match="cannot write the run's files"):
        run_scenario("pose_step", simulator="integrator", out="/proc/taskstack-out", duration=0.1)


def test_live_view_syncs_every_tick_at_real_time_pace():
    class FakeViewer:
        syncs = 0

        def sync(self):
            self.syncs += 1

    class FakeSimulator:
        def launch_viewer(self):
            return FakeViewer()

    viewer, on_tick = live_view(FakeSimulator())
    started = time.perf_counter()
    for k in range(1, 6):
        on_tick(types.SimpleNamespace(time=0.02 * k))
    assert viewer.syncs == 5
    assert time.perf_counter() - started >= 0.1 - 1e-3  # waited for simulated time


def test_every_scenario_runs_on_every_simulator():
    """Identical figures on every simulator (short runs on the default robot)."""
    for name in SCENARIOS:
        results = [
            run_scenario(name, simulator=sim, duration=0.3)
            for sim in ("integrator", "mujoco", "pybullet")
        ]
        for other in results[1:]:
            assert np.abs(other.log.q - results[0].log.q).max() < 1e-9


def test_priority_move_promotes_the_elbow_above_the_orientation_and_back():
    """stack.move in closed loop (arm6): while the elbow posture is up in the position's level the
    orientation gives way and the elbow turns to its target; moved back down, the orientation
    returns; the two copies' activations add to 1 through each move; the torque is continuous."""
    from taskstack.scenarios.builtin import DEMOTE_AT, ELBOW_OFFSET, MOVE_OVER, PROMOTE_AT

    log = run_scenario("priority_move", simulator="integrator").log
    t = log.time
    h = {name: np.nan_to_num(log.activation[name]) for name in log.task_names}
    # "elbow": the task in its current level; "elbow@<level>": its copy leaving that level
    assert sorted(n for n in h if n.startswith("elbow")) == ["elbow", "elbow@elbow", "elbow@position"]
    up = (t > PROMOTE_AT) & (t < PROMOTE_AT + MOVE_OVER)
    np.testing.assert_allclose((h["elbow"] + h["elbow@elbow"])[up], 1.0, atol=1e-12)
    back = (t > DEMOTE_AT) & (t < DEMOTE_AT + MOVE_OVER)
    np.testing.assert_allclose((h["elbow"] + h["elbow@position"])[back], 1.0, atol=1e-12)
    assert np.all(h["elbow"][t < PROMOTE_AT] == 1.0) and np.all(h["elbow"][t > DEMOTE_AT + 0.6] == 1.0)
    orientation = np.linalg.norm(log.error["orientation:tool0"], axis=1)
    promoted = (t > PROMOTE_AT + MOVE_OVER) & (t < DEMOTE_AT)
    assert orientation[t < PROMOTE_AT].max() < 1e-3  # held while the elbow is below it
    assert orientation[promoted].max() > 0.2  # gives way while the elbow is above it
    assert orientation[-1] < 1e-5  # and returns
    elbow_error = np.abs(log.error["elbow"][promoted, 0])
    assert elbow_error[-1] < 0.1 * ELBOW_OFFSET  # turned (nearly) to its target
    assert log.max_torque_step() < 0.5


def test_scenario_parameters_and_the_runs_own(capsys):
    """params reach the build (context.param) and the run (duration, faults); a seed makes the
    noise, so the same seed gives the same run and another seed another; unknown names are
    listed."""
    half = run_scenario("pose_step", simulator="integrator", params={"step_scale": 0.5,
                                                                     "duration": 0.4})  # fmt: skip
    assert half.log.time[-1] == pytest.approx(0.398)
    assert half.metrics.tasks["pose:tool0"].max_error == pytest.approx(
        0.5 * np.linalg.norm([0.05, -0.04, 0.06]), rel=1e-6
    )
    noisy = {"q_noise": 1e-3, "duration": 0.2}
    a, b, c = (run_scenario("pose_step", simulator="integrator", params=noisy, seed=s).log
               for s in (1, 1, 2))  # fmt: skip
    np.testing.assert_array_equal(a.tau, b.tau)
    assert np.abs(a.tau - c.tau).max() > 1e-3
    with pytest.raises(UnknownNameError, match=r"'step_scale', 'duration', 'mass_scale'"):
        run_scenario("pose_step", simulator="integrator", params={"step": 1.0})
    from taskstack.cli import main

    assert main(["run", "pose_step", "--sim", "integrator", "--param", "step_scale=0.5",
                 "--param", "duration=0.2", "--quiet"]) == 0  # fmt: skip
    assert "pose_step on robot arm6" in capsys.readouterr().out


def test_the_faults_keep_their_seed_unless_a_run_gives_one():
    from taskstack.faults import Faults
    from taskstack.scenarios import _faults

    mine = Faults(q_noise=1e-3, seed=3)
    assert _faults(mine, {"mass_scale": 1.1}, None).seed == 3
    assert _faults(mine, {}, 7).seed == 7
    assert _faults(None, {}, 7) is None and _faults(None, {"q_noise": 1e-3}, None).seed == 0
