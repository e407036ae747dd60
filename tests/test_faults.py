"""Faults in the loop: the simulated model scaled the same way on every simulator; noise, delay and
dropped ticks; and the reliability of the pose step under each (arm6 and the Panda, MuJoCo)."""

from __future__ import annotations

import numpy as np
import pytest

from taskstack.errors import UnknownNameError, ValueRangeError
from taskstack.faults import Faults
from taskstack.plugins import registry
from taskstack.robots import load
from taskstack.scenarios import run_scenario

SIMULATORS = sorted(registry().simulators)


@pytest.mark.parametrize("simulator", SIMULATORS)
def test_scaled_masses_scale_the_simulated_dynamics(simulator):
    """Masses and inertias of every link × 1.2: the simulator's A, b and g are 1.2 × the
    nominal model's (they are linear in the inertial parameters); the controller's are not."""
    robot = load("panda")
    nominal = registry().dynamics.get_obj("pinocchio")(robot)
    scaled_robot = Faults(mass_scale=1.2).simulated(robot)
    assert scaled_robot.urdf_path != robot.urdf_path and scaled_robot.name == robot.name
    sim = registry().simulators.get_obj(simulator)(scaled_robot)
    try:
        rng = np.random.default_rng(0)
        q, dq = np.array(robot.home_q) + rng.normal(0, 0.2, 7), rng.normal(0, 0.5, 7)
        terms = sim.dynamics_terms(q, dq)
        state = nominal.compute(q, dq, ())
        np.testing.assert_allclose(terms.mass_matrix, 1.2 * state.mass_matrix, rtol=1e-8)
        np.testing.assert_allclose(terms.bias, 1.2 * state.bias, rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(terms.gravity, 1.2 * state.gravity, rtol=1e-8, atol=1e-9)
    finally:
        sim.close()
    assert Faults().simulated(robot) is robot  # nothing scaled: the robot itself
    one_link = Faults(mass_scale={"panda_link7": 2.0}).simulated(robot)
    assert one_link.urdf_path != scaled_robot.urdf_path


def test_faults_validation():
    with pytest.raises(ValueRangeError, match="mass_scale of '\\*' must be a number > 0"):
        Faults(mass_scale=0.0)
    with pytest.raises(ValueRangeError, match="q_noise must be a standard deviation"):
        Faults(q_noise=-1.0)
    with pytest.raises(ValueRangeError, match="delay must be a whole number of ticks"):
        Faults(delay=1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="drop must be a probability"):
        Faults(drop=1.0)
    with pytest.raises(UnknownNameError, match="unknown link 'hand'; valid links: 'panda_link0'"):
        Faults(mass_scale={"hand": 1.1}).simulated(load("panda"))


def test_noise_delay_and_drops_are_seeded_and_do_what_they_say():
    faults = Faults(q_noise=1e-3, dq_noise=1e-2, delay=2, drop=0.5, seed=3)
    one, two = faults.feedback(2), faults.feedback(2)
    states = [(np.full(2, float(k)), np.zeros(2)) for k in range(6)]
    seen_one = [one.seen(q, dq) for q, dq in states]
    seen_two = [two.seen(q, dq) for q, dq in states]
    for (q1, dq1), (q2, dq2) in zip(seen_one, seen_two, strict=True):
        np.testing.assert_array_equal(q1, q2)  # the same seed, the same run
        np.testing.assert_array_equal(dq1, dq2)
    delayed = np.array([q[0] for q, _ in seen_one])
    np.testing.assert_allclose(delayed, [0, 0, 0, 1, 2, 3], atol=5e-3)  # two ticks late, noisy
    sent = [one.sent(np.full(2, float(k))) for k in range(200)]
    held = sum(1 for k in range(1, 200) if sent[k][0] != k)
    assert held == one.dropped and 70 < held < 130  # about half, each the last torque held


def _final_error(result) -> float:
    name = next(n for n in result.metrics.tasks if n.startswith("pose"))
    return result.metrics.tasks[name].final_error


@pytest.mark.parametrize("robot", ["arm6", "panda"])
def test_pose_step_under_faults_on_mujoco(robot):
    """Measured (3 s): ±20 % link masses leave a steady offset of the PD law (arm6 2.4 cm,
    Panda 0.7 cm: gravity mis-compensated), no divergence; noise of 1e-3 rad / 1e-2 rad/s keeps
    it stable (final error ≤ 5 mm) and shows as torque chatter (max step 2–3× the nominal);
    delays of 5 and 10 ticks and 5 % dropped ticks still converge."""
    nominal = run_scenario("pose_step", simulator="mujoco", robot=robot, plots=False, duration=3.0)
    assert _final_error(nominal) < 1e-9

    def run(**fault: object):
        result = run_scenario(
            "pose_step", simulator="mujoco", robot=robot, plots=False, duration=3.0,
            faults=Faults(**fault),
        )  # fmt: skip
        assert np.all(np.isfinite(result.log.q))
        assert np.abs(result.log.dq).max() < 2.5 * np.abs(nominal.log.dq).max()  # no run-away
        return result

    for scale in (0.8, 1.2):
        offset = _final_error(run(mass_scale=scale))
        assert 1e-3 < offset < 3e-2, (scale, offset)
    noisy = run(q_noise=1e-3, dq_noise=1e-2, seed=1)
    assert _final_error(noisy) < 5e-3
    assert 1.2 * nominal.metrics.max_torque_step < noisy.metrics.max_torque_step < 20.0
    for delay in (5, 10):
        assert _final_error(run(delay=delay)) < 1e-6
    dropped = run(drop=0.05, seed=2)
    assert _final_error(dropped) < 1e-6
    assert np.abs(dropped.log.q - nominal.log.q).max() > 1e-6  # the drops did act


def test_the_scaled_copy_points_at_existing_meshes_and_heals_a_broken_cache():
    import xml.etree.ElementTree as ET
    from pathlib import Path

    robot = load("panda")
    copy = Faults(mass_scale=1.1).simulated(robot)
    meshes = [m.get("filename") for m in ET.parse(copy.urdf_path).getroot().iter("mesh")]
    assert meshes and all(Path(f).is_absolute() and Path(f).is_file() for f in meshes)
    copy.urdf_path.write_text("<robot", encoding="utf-8")  # a broken file where the copy goes
    again = Faults(mass_scale=1.1).simulated(robot)
    assert again.urdf_path == copy.urdf_path
    assert ET.parse(again.urdf_path).getroot().tag == "robot"  # rewritten, not trusted


def test_the_log_keeps_the_robots_own_state_under_noise_and_delay():
    """With noise or delay the log holds what the controller saw (q, dq) and what the robot did
    (q_true, dq_true); the metrics' joint figures are the robot's. Without them, one state only."""
    from taskstack.metrics import summarize

    for fault in (Faults(mass_scale=1.1), Faults(drop=0.3)):  # the controller sees the truth
        clean = run_scenario("pose_step", simulator="integrator", duration=0.2, faults=fault)
        assert clean.log.q_true.size == 0
    noisy = run_scenario("pose_step", simulator="integrator", duration=0.2,
                         faults=Faults(q_noise=0.05, delay=2, seed=1))  # fmt: skip
    log = noisy.log
    assert log.q_true.shape == log.q.shape and log.dq_true.shape == log.dq.shape
    seen_error = log.q - log.q_true
    assert 0.02 < np.std(seen_error) < 0.2  # the noise (and two ticks of delay) in what it saw
    model = registry().dynamics.get_obj("pinocchio")(load("arm6")).model
    figures = summarize(log, model)
    own = np.minimum(log.q_true - model.position_lower, model.position_upper - log.q_true)
    assert figures.joint_limit_margin == dict(zip(model.joint_names, own.min(axis=0), strict=True))
