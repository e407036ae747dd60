"""The paper's experiments (Han & Park 2013, Sec. 6; spec §9) in closed loop on arm6: the measured
properties of issue 4. Each scenario runs once on the integrator (cached for the session); one runs
on MuJoCo and PyBullet as well. ``dynamics`` is conftest's Pinocchio model of arm6. Every bound
states, in a comment, the value measured when it was set.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from taskstack.errors import TaskError, ValueRangeError
from taskstack.plugins import registry
from taskstack.robots import load
from taskstack.scenarios import ScenarioResult, run_scenario
from taskstack.scenarios.paper import (
    PAPER_BUFFER,
    PAPER_LIMIT,
    SCENARIOS,
    in_buffer,
    paper_measurements,
    reversals_per_stay,
    ringing,
    ringing_speed,
    setup,
    singular_split,
    tool_errors,
    velocity_reversals,
)

TOOL = "tool0"
_RUNS: dict[str, ScenarioResult] = {}


def _run(name: str) -> ScenarioResult:
    """The scenario's integrator run on arm6, computed once per test session."""
    if name not in _RUNS:
        _RUNS[name] = run_scenario(name, simulator="integrator", robot="arm6")
    return _RUNS[name]


def _joint(result: ScenarioResult, joint: str) -> tuple[np.ndarray, np.ndarray]:
    j = result.log.joint_names.index(joint)
    return result.log.q[:, j], result.log.dq[:, j]


def _active_interval(h: np.ndarray) -> tuple[int, int]:
    """First and last tick with h > 0; asserts the activation rises once and falls once."""
    on = np.flatnonzero(h > 0.0)
    assert on.size, "the task never became active"
    assert np.all(np.diff(on) == 1), "the activation rose and fell more than once"
    return int(on[0]), int(on[-1])


def test_velocity_reversal_definition():
    """A sign change with |q̇| > 0.01 rad/s on both sides, counted within one stay in the buffer."""
    dq = np.array([0.5, 0.2, 0.005, -0.005, -0.3, 0.02, 0.009, -0.02, 0.3, -0.3])
    inside = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0, 1], dtype=bool)
    # counted: 0.2 → −0.3, −0.3 → 0.02, 0.02 → −0.02; not 0.3 → −0.3 (it left the buffer between)
    assert velocity_reversals(dq, inside) == 3
    assert velocity_reversals(np.array([0.5, 0.009, -0.009, 0.5]), np.ones(4, bool)) == 0
    # per stay: 3 in the first (ticks 0–7), 0 in the second (tick 9); ringing: turns beyond the
    # first of a stay
    assert reversals_per_stay(dq, inside) == [3, 0]
    assert ringing(dq, inside) == 2
    once = np.array([0.3, 0.1, -0.1, -0.3, 0.2, 0.2, -0.2])  # in, turn, out; in again, turn
    assert ringing(once, np.array([1, 1, 1, 1, 0, 1, 1], dtype=bool)) == 0
    # how fast it rings: the largest |q̇| from the first to the last turn of a stay (tick 4 to 7)
    assert ringing_speed(dq, inside) == 0.3
    assert ringing_speed(once, np.array([1, 1, 1, 1, 0, 1, 1], dtype=bool)) == 0.0
    q = np.array([0.0, 0.64, -0.7, 0.8])
    np.testing.assert_array_equal(in_buffer(q, -0.78, 0.78, 0.15), [False, True, True, True])


def test_6_1_joint_limit():
    """Figs. 5–7: base yaw enters its buffer, the limit holds, the tool leaves and rejoins its path."""
    result = _run("paper_6_1_joint_limit")
    log = result.log
    q, _ = _joint(result, "base_yaw")
    assert q.max() < PAPER_LIMIT - 0.04  # measured 0.719 rad (limit 0.78)
    h = log.activation["joint_limits:base_yaw"]
    first, last = _active_interval(h)
    assert h[0] == 0.0 and h[-1] == 0.0 and h.max() > 0.5  # measured max 0.646
    assert 0.6 < log.time[first] < 1.0 and 2.2 < log.time[last] < 2.6  # measured 0.81 s, 2.38 s
    others = [
        n for n in log.task_names if n.startswith("joint_limits:") and n != "joint_limits:base_yaw"
    ]
    assert all(np.nanmax(log.activation[n]) == 0.0 for n in others), "another joint entered"
    error = np.linalg.norm(log.error[f"position:{TOOL}"], axis=1)
    assert error[:first].max() < 1e-4  # before: measured 0.056 mm
    assert error[first:last].max() > 0.04  # while the limit task is active: measured 61 mm
    settled = np.searchsorted(log.time, log.time[last] + 0.3)
    assert error[settled:].max() < 1e-4  # from 0.3 s after it left: measured 0.054 mm
    assert error[-1] < 1e-6  # measured 8e-8 m
    orientation = np.linalg.norm(log.error[f"orientation:{TOOL}"], axis=1)
    assert orientation.max() < 1e-4  # held throughout: measured 2.1e-5 rad
    assert log.max_torque_step() < 0.2  # measured 0.087 N·m
    assert result.metrics.torque_limit_ratio < 0.3  # measured 0.151


def test_6_1_comparison_potential_field_oscillates_idva_does_not():
    """Figs. 8–10: target beyond the fourth joint's range; IDVA settles in the buffer without a
    single velocity reversal, the potential field rings."""
    joint = setup("6.1 beyond", "arm6").joint
    assert joint == "wrist_roll_1"
    counts = {}
    for name in ("paper_6_1_beyond_range", "paper_6_1_potential_field"):
        q, dq = _joint(_run(name), joint)
        inside = in_buffer(q, -PAPER_LIMIT, PAPER_LIMIT, PAPER_BUFFER)
        assert inside.sum() * 0.002 > 1.2  # both stay in the buffer: measured 1.53 s each
        assert q.max() < PAPER_LIMIT - 0.04  # measured 0.7196 (IDVA), 0.7066 rad (field)
        counts[name] = velocity_reversals(dq, inside)
    assert counts["paper_6_1_beyond_range"] == 0  # measured 0
    assert counts["paper_6_1_potential_field"] >= 4  # measured 8
    assert counts["paper_6_1_potential_field"] > counts["paper_6_1_beyond_range"]
    idva = _run("paper_6_1_beyond_range").log
    h = idva.activation[f"joint_limits:{joint}"]
    assert 0.5 < h[-1] < 0.8  # held inside the buffer at the end: measured 0.65
    # the field, added without priority, also pulls the held orientation off (measured 0.079 rad);
    # IDVA keeps it (measured 2.8e-5 rad)
    assert np.linalg.norm(idva.error[f"orientation:{TOOL}"], axis=1).max() < 1e-4
    field = _run("paper_6_1_potential_field").log
    assert np.linalg.norm(field.error[f"orientation:{TOOL}"][-1]) > 0.02


def _singular_checks(
    result: ScenarioResult, dynamics, experiment: str, *, sigma_min: float, h_min: float
):
    """σ and h of the position level's singular direction; returns the error split."""
    log = result.log
    spec = setup(experiment, "arm6")
    sigma, h = log.singular_values["position"], log.singular_activation["position"]
    assert h[0, 0] == 1.0 and np.all(h[-50:] == 1.0)  # on at the start, back to 1 at the end
    # h(σ) is the filter's: < 1 exactly when σ < σ_high
    faded = h[:, 0] < 1.0
    np.testing.assert_array_equal(faded, sigma[:, 0] < spec.sigma_high)
    assert np.nanmin(sigma[:, 0]) < sigma_min and h[:, 0].min() < h_min
    assert np.nanmin(sigma[:, 1:]) > 0.2 and np.nanmin(h[:, 1:]) == 1.0  # the others never fade
    return singular_split(log, registry().robots.get_obj(result.robot), dynamics)


def test_6_2_singularity(dynamics):
    """Figs. 11–13: the arm stretches; h of the singular direction falls and returns to 1; along it
    the tool stops tracking, across it tracking goes on; the torque stays bounded and smooth."""
    result = _run("paper_6_2_singularity")
    split = _singular_checks(
        result, dynamics, "6.2", sigma_min=0.03, h_min=0.2
    )  # measured 0.0228, 0.048
    assert split.along.max() > 0.01  # measured 19.4 mm
    assert split.across_while_tracking() < 5e-4  # measured 0.14 mm
    assert split.along[-1] < 1e-5  # rejoined: measured 0.03 µm
    assert result.log.max_torque_step() < 0.5  # measured 0.249 N·m
    assert result.metrics.torque_limit_ratio < 0.35  # measured 0.243


def test_6_3_limit_and_singularity(dynamics):
    """Figs. 14–17: joint limit > orientation > position with the singular split: both at once."""
    result = _run("paper_6_3_limit_and_singularity")
    log = result.log
    q, _ = _joint(result, "base_yaw")
    assert q.max() < PAPER_LIMIT - 0.04  # measured 0.717 rad
    h_limit = log.activation["joint_limits:base_yaw"]
    first, _ = _active_interval(h_limit)
    assert h_limit[-1] == 0.0 and h_limit.max() > 0.5  # measured max 0.621
    h_singular = log.singular_activation["position"][:, 0]
    fade = int(np.argmax(h_singular < 1.0))
    assert log.time[fade] < log.time[first]  # as in the paper: σ first (0.78 s), limit (0.98 s)
    split = _singular_checks(
        result, dynamics, "6.3", sigma_min=0.02, h_min=0.05
    )  # measured 0.0154, 0
    assert split.along.max() > 0.02  # measured 52 mm
    # across u, outside the 0.3 s after the limit left (the blocked direction rejoining, measured
    # 1.7 mm then): measured 0.40 mm
    assert split.across_while_tracking() < 1e-3
    error = np.linalg.norm(log.error[f"position:{TOOL}"], axis=1)
    assert error[-1] < 1e-5  # measured 4e-8 m
    assert np.linalg.norm(log.error[f"orientation:{TOOL}"], axis=1).max() < 1e-4  # 2.0e-5 rad
    assert log.max_torque_step() < 0.25  # measured 0.107 N·m
    assert result.metrics.torque_limit_ratio < 0.3  # measured 0.164


def test_mujoco_and_pybullet_give_the_same_trajectories():
    """The comparison's IDVA run through the joint-limit transition (h up to 0.65 by 1.3 s)."""
    runs = [
        run_scenario("paper_6_1_beyond_range", simulator=sim, duration=1.3)
        for sim in ("mujoco", "pybullet")
    ]
    reference = _run("paper_6_1_beyond_range").log
    ticks = len(runs[0].log.time)
    assert np.nanmax(runs[0].log.activation["joint_limits:wrist_roll_1"]) > 0.5
    for run in runs:
        assert np.abs(run.log.q - reference.q[:ticks]).max() < 1e-8  # measured 7e-15 rad
        assert np.abs(run.log.tau - reference.tau[:ticks]).max() < 1e-6  # measured 2e-12 N·m
    assert np.abs(runs[0].log.q - runs[1].log.q).max() < 1e-8


def test_scenarios_registered():
    assert set(SCENARIOS) <= set(registry().scenarios)


def test_the_paper_faithful_law_trails_its_path_and_targets_scale():
    """feedforward=0 is the paper's law (43): the tool trails its moving target by centimetres
    before any constraint acts (with feed-forward: hundredths of a millimetre); target_scale
    moves the far end of the path."""
    from taskstack.scenarios import run_scenario

    runs = {}
    for ff in (1.0, 0.0):
        result = run_scenario(
            "paper_6_1_beyond_range", simulator="integrator", params={"feedforward": ff}
        )
        runs[ff] = paper_measurements(result)
    assert runs[1.0]["error_before"] < 1e-4 and runs[0.0]["error_before"] > 5e-3
    near, far = (
        run_scenario("paper_6_1_beyond_range", simulator="integrator", params={"target_scale": s})
        for s in (1.0, 1.5)
    )
    x_near, x_far = (r.log.x_desired["position:tool0"][-1] for r in (near, far))
    x0 = near.log.x_desired["position:tool0"][0]
    np.testing.assert_allclose(x_far - x0, 1.5 * (x_near - x0), atol=1e-12)


def test_random_starts_and_targets_come_from_the_seed_and_stay_in_their_windows():
    """start_spread moves the start per joint at random, within the limit window outside its
    buffers; target_spread moves the far end within a ball; the same seed, the same run."""
    from taskstack.scenarios.paper import start_window

    spread = {"start_spread": 0.3, "target_spread": 0.05}
    a, b, c = (
        run_scenario(
            "paper_6_1_joint_limit", simulator="integrator", params=spread, seed=s, duration=0.02
        )
        for s in (4, 4, 5)
    )
    nominal = np.array(setup("6.1", "arm6").start)
    np.testing.assert_array_equal(a.log.q[0], b.log.q[0])
    assert np.abs(a.log.q[0] - c.log.q[0]).max() > 0.01
    model = registry().dynamics.get_obj("pinocchio")(load("arm6")).model
    lower, upper = start_window("6.1", model, load("arm6").home_q)
    np.testing.assert_allclose(lower, -(PAPER_LIMIT - PAPER_BUFFER) * np.ones(6))
    for run in (a, c):
        q0 = run.log.q[0]
        assert np.all(q0 >= lower - 1e-12) and np.all(q0 <= upper + 1e-12)
        assert 0 < np.abs(q0 - nominal).max() <= 0.3 + 1e-12
    # the far end: the nominal displacement from the (random) start, plus at most 0.05 m
    full = run_scenario(
        "paper_6_1_beyond_range", simulator="integrator", params=spread, seed=4, duration=1.6
    )
    x = full.log.x_desired["position:tool0"]
    offset = x[-1] - x[0] - np.array(setup("6.1 beyond", "arm6").displacement)
    assert 1e-4 < np.linalg.norm(offset) <= 0.05
    with pytest.raises(ValueRangeError, match="start_spread must be >= 0"):
        run_scenario("paper_6_1_joint_limit", simulator="integrator", params={"start_spread": -1})


def test_the_paper_schedule_stretches_the_timeline():
    """schedule=14: the paper's 14 s runs, every time of the path stretched by 14 / 3.4 (6.1)."""
    short = run_scenario("paper_6_1_joint_limit", simulator="integrator", duration=1.0)
    long = run_scenario(
        "paper_6_1_joint_limit", simulator="integrator", params={"schedule": 14}, duration=4.0
    )
    scale = 14 / 3.4
    t = short.log.time[::50]
    x_long = long.log.x_desired["position:tool0"]
    stretched = np.array(
        [x_long[np.argmin(np.abs(long.log.time - scale * ti))] for ti in t]
    )  # the long run's ticks nearest to scale · t (≤ 1 ms apart)
    np.testing.assert_allclose(stretched, short.log.x_desired["position:tool0"][::50], atol=2e-4)
    spec = registry().scenarios.get_obj("paper_6_1_joint_limit")
    assert spec.duration_for({"schedule": 14.0}) == 14.0 and spec.duration_for() == 3.4
    with pytest.raises(ValueRangeError, match="schedule must be >= 0"):
        run_scenario("paper_6_1_joint_limit", simulator="integrator", params={"schedule": -1})


def test_the_limit_figures_over_every_joint():
    """limit_margin_all / velocity_reversals_all / joints_in_buffer: in 6.1 only the base enters
    its buffer, so they equal the guarded joint's."""
    m = paper_measurements(_run("paper_6_1_joint_limit"))
    assert m["joints_in_buffer"] == 1
    assert m["limit_margin_all"] == m["limit_margin"]
    assert m["velocity_reversals_all"] == m["velocity_reversals"]
    assert m["ringing_all"] == 0  # the base turns once in its buffer, as the path comes back


def test_the_measurements_are_of_the_robot_itself_under_noise(dynamics):
    """Where the log holds the robot's own state (noise, delay), the tool's errors are those of
    that state: recomputed from the logged errors' state they equal the logged errors; with noise
    the logged (seen) limit figures differ from the measured ones, which are the robot's."""
    import dataclasses

    run = _run("paper_6_1_joint_limit")
    log = run.log
    own = dataclasses.replace(log, q_true=log.q, dq_true=log.dq)
    arm6 = load("arm6")
    logged, recomputed = tool_errors(log, arm6, dynamics), tool_errors(own, arm6, dynamics)
    np.testing.assert_allclose(recomputed.position, logged.position, atol=1e-9)
    np.testing.assert_allclose(recomputed.orientation, logged.orientation, atol=1e-9)
    noisy = run_scenario("paper_6_1_joint_limit", simulator="integrator",
                         params={"dq_noise": 0.02, "q_noise": 1e-3}, seed=2)  # fmt: skip
    m = paper_measurements(noisy)
    j = noisy.log.joint_names.index("base_yaw")
    q_own = noisy.log.q_true[:, j]
    assert m["limit_margin"] == pytest.approx(min(PAPER_LIMIT - q_own.max(), q_own.min() + PAPER_LIMIT))
    seen = velocity_reversals(noisy.log.dq[:, j], in_buffer(noisy.log.q[:, j], -0.78, 0.78, 0.15))
    assert seen > 10 * max(m["velocity_reversals"], 1)  # the noise reverses what it saw, not the arm


def test_the_field_and_idva_get_the_same_random_start_and_target():
    """The same seed and spreads: the same start and the same far end for IDVA and the field
    (the paired comparison of docs/paper.md); with or without a start spread, the same target
    offset (the draws do not depend on the spreads)."""
    spread = {"start_spread": 0.15, "target_spread": 0.05}
    idva, field = (
        run_scenario(name, simulator="integrator", params=spread, seed=7, duration=1.6)
        for name in ("paper_6_1_beyond_range", "paper_6_1_potential_field")
    )
    np.testing.assert_array_equal(idva.log.q[0], field.log.q[0])
    x = "position:tool0"
    np.testing.assert_allclose(idva.log.x_desired[x][-1], field.log.x_desired[x][-1], atol=1e-12)
    fixed = run_scenario("paper_6_1_beyond_range", simulator="integrator", seed=7, duration=1.6,
                         params={"target_spread": 0.05})  # fmt: skip
    offsets = [r.log.x_desired[x][-1] - r.log.x_desired[x][0] for r in (idva, fixed)]
    np.testing.assert_allclose(offsets[0], offsets[1], atol=1e-12)


def test_a_random_start_needs_a_nominal_start_inside_its_window(monkeypatch):
    """A start inside a buffer cannot be spread (it would be moved, not drawn around); the
    switches are 0 or 1; singular_filter=1 gives 6.1 the position level's filter."""
    from taskstack.scenarios import paper

    inside_buffer = dataclasses.replace(setup("6.1", "arm6"), start=(0.7, 0.4, 0.4, -0.4, -0.5, 0.4))
    monkeypatch.setitem(paper.SETUPS["6.1"], "arm6", inside_buffer)
    with pytest.raises(TaskError, match=r"not inside the window a random start is drawn in"):
        run_scenario("paper_6_1_joint_limit", simulator="integrator", params={"start_spread": 0.1})
    monkeypatch.undo()
    with pytest.raises(TaskError, match=r"'singular_filter' is 0 or 1, got 0.5"):
        run_scenario("paper_6_1_joint_limit", simulator="integrator",
                     params={"singular_filter": 0.5})  # fmt: skip
    filtered = run_scenario("paper_6_1_joint_limit", simulator="integrator", duration=0.1,
                            params={"singular_filter": 1})  # fmt: skip
    assert list(filtered.log.singular_values) == ["position"]
    assert not _run("paper_6_1_joint_limit").log.singular_values


def test_the_field_rings_in_its_buffer_and_idva_does_not():
    """ringing_all / ringing_speed_all on the 6.1 comparison: the field turns again and again
    within one stay in the buffer, IDVA does not."""
    field = paper_measurements(_run("paper_6_1_potential_field"))
    idva = paper_measurements(_run("paper_6_1_beyond_range"))
    assert field["ringing_all"] >= 3 and field["ringing_speed_all"] > 0.1
    assert idva["ringing_all"] == 0 and idva["ringing_speed_all"] == 0.0
