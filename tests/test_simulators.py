"""Conformance of every registered simulator on every shipped robot, and agreement between them.

Each simulator loads the same URDF as the controller's Pinocchio model. With the engine settings of
the backends (no damping, armature, hidden friction or joint limits; inertia from the file) they
must agree with Pinocchio to round-off, step as semi-implicit Euler of its forward dynamics, hold
still under gravity compensation, realise the accelerations the controller commands, run through
joint limits the same way, and produce the same closed-loop trajectories. What is one backend's own
is in its test file (``test_integrator.py``, ``test_mujoco_backend.py``, ``test_pybullet_backend.py``).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_state

from taskstack import Controller, JointPosture, Level, Pose, Position, Stack
from taskstack.errors import NonFiniteError, ShapeError, ValueRangeError
from taskstack.plugins import registry
from taskstack.scenarios import run_scenario
from taskstack.simulation import ReportsDynamics, SimulatorBackend

SIMULATORS = sorted(registry().simulators)
ROBOTS = sorted(registry().robots)
DT = 0.002


def test_the_shipped_simulators_are_registered():
    assert {"integrator", "mujoco", "pybullet"} <= set(SIMULATORS)


def _setup(simulator: str, robot: str):
    description = registry().robots.get_obj(robot)
    sim = registry().simulators.get_obj(simulator)(description, dt=DT)
    return description, sim, registry().dynamics.get_obj("pinocchio")(description)


@pytest.fixture(params=[(s, r) for s in SIMULATORS for r in ROBOTS], ids=lambda p: f"{p[0]}-{p[1]}")
def setup(request):
    description, sim, dynamics = _setup(*request.param)
    yield description, sim, dynamics
    sim.close()


def test_protocol_and_joint_order(setup):
    description, sim, dynamics = setup
    assert isinstance(sim, SimulatorBackend)
    assert tuple(sim.joint_names) == dynamics.model.joint_names  # mapped by name
    state = sim.reset(description.home_q)  # q̇ = 0 by default
    np.testing.assert_array_equal(state.q, description.home_q)
    np.testing.assert_array_equal(state.dq, np.zeros(dynamics.model.nv))
    q = description.home_q + 0.01 * np.arange(dynamics.model.nv)
    dq = 0.1 * np.ones(dynamics.model.nv)
    state = sim.reset(q, dq)
    np.testing.assert_allclose(state.q, q, atol=1e-12)
    np.testing.assert_allclose(state.dq, dq, atol=1e-12)
    assert state.time == 0.0 and sim.dt == DT
    sim.step(np.zeros(dynamics.model.nv))
    assert sim.time == pytest.approx(DT) and sim.state().time == pytest.approx(DT)


def test_dynamics_parity_with_pinocchio(setup):
    """A, b, g agree with Pinocchio to 1e-8 at 20 random states (measured: ≤ 5e-14)."""
    _, sim, dynamics = setup
    assert isinstance(sim, ReportsDynamics)
    rng = np.random.default_rng(7)
    worst = np.zeros(3)
    for _ in range(20):
        q, dq = random_state(rng, dynamics.model)
        ours = dynamics.compute(q, dq)
        theirs = sim.dynamics_terms(q, dq)
        worst = np.maximum(
            worst,
            [
                np.abs(ours.mass_matrix - theirs.mass_matrix).max(),
                np.abs(ours.bias - theirs.bias).max(),
                np.abs(ours.gravity - theirs.gravity).max(),
            ],
        )
        assert np.abs(ours.gravity).max() > 0.1 and np.abs(ours.bias).max() > 1e-3  # not vacuous
    assert worst.max() <= 1e-8, f"max |Δ| of A, b, g: {worst}"


def test_dynamics_terms_leave_the_simulation_alone(setup, simulator):
    """dynamics_terms at another state changes neither the state nor the steps that follow."""
    description, sim, dynamics = setup
    twin = registry().simulators.get_obj(simulator)(description, dt=DT)
    try:
        rng = np.random.default_rng(11)
        q, dq = random_state(rng, dynamics.model)
        tau = rng.uniform(-1.0, 1.0, len(q))
        for s in (sim, twin):
            s.reset(q, dq)
            s.step(tau)
        before = sim.state()
        sim.dynamics_terms(*random_state(rng, dynamics.model))
        after = sim.state()
        np.testing.assert_array_equal(after.q, before.q)
        np.testing.assert_array_equal(after.dq, before.dq)
        assert after.time == before.time
        for _ in range(20):  # and the simulation goes on exactly as without the call
            a, b = sim.step(tau), twin.step(tau)
            np.testing.assert_array_equal(a.q, b.q)
            np.testing.assert_array_equal(a.dq, b.dq)
    finally:
        twin.close()


def test_step_is_semi_implicit_euler(setup):
    """q̇⁺ = q̇ + dt A⁻¹(τ − b − g), q⁺ = q + dt q̇⁺ of Pinocchio's model, at 10 random states."""
    _, sim, dynamics = setup
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, dq = random_state(rng, dynamics.model)
        tau = rng.uniform(-0.5, 0.5, len(q)) * dynamics.model.effort_limit
        state = dynamics.compute(q, dq)
        dq_next = dq + DT * np.linalg.solve(state.mass_matrix, tau - state.bias - state.gravity)
        sim.reset(q, dq)
        after = sim.step(tau)
        # Measured: |Δq̇| ≤ 2e-12 rad/s, |Δq| ≤ 3e-15 rad (every simulator on arm6, ur5, panda).
        np.testing.assert_allclose(after.dq, dq_next, rtol=0, atol=1e-10)
        np.testing.assert_allclose(after.q, q + DT * dq_next, rtol=0, atol=1e-12)
        # Explicit Euler (old velocity in the position update) is off by dt²|q̈|: far outside that.
        assert np.abs(after.q - (q + DT * dq)).max() > 1e-7
        assert after.time == sim.time == pytest.approx(DT)


def test_gravity_compensation_holds_still_and_releases(setup):
    """τ = g(q) from the controller's model holds the robot still for 2.5 s (drift ≤ 1e-9 rad;
    beyond Bullet's 2 s sleep timeout); released, it falls (nothing holds it, no sleeping)."""
    description, sim, dynamics = setup
    state = sim.reset(description.home_q)
    for _ in range(round(2.5 / DT)):
        state = sim.step(dynamics.compute(state.q, state.dq).gravity)
    assert np.abs(state.q - description.home_q).max() <= 1e-9
    assert sim.time == pytest.approx(2.5) and state.time == pytest.approx(2.5)
    for _ in range(50):
        state = sim.step(np.zeros(dynamics.model.nv))
    assert np.abs(state.q - description.home_q).max() > 1e-3


def test_validation(setup, simulator):
    """Wrong shapes and non-finite torques are refused, naming the expected shape."""
    description, sim, dynamics = setup
    n = dynamics.model.nv
    with pytest.raises(ShapeError, match=rf"tau must have shape \({n},\), got \({n + 1},\)"):
        sim.step(np.zeros(n + 1))
    with pytest.raises(ShapeError, match=rf"\({n},\)"):
        sim.step(np.zeros((n, 1)))
    for bad in (np.nan, np.inf):
        with pytest.raises(NonFiniteError):
            sim.step(np.full(n, bad))
    with pytest.raises(ShapeError, match=rf"q must have shape \({n},\)"):
        sim.reset(np.zeros(n - 1))
    with pytest.raises(ShapeError, match=rf"dq must have shape \({n},\)"):
        sim.reset(np.zeros(n), np.zeros(n + 2))
    with pytest.raises(ShapeError, match=rf"dq must have shape \({n},\)"):
        sim.dynamics_terms(np.zeros(n), np.zeros(n + 2))
    with pytest.raises(ValueRangeError, match="dt must be > 0"):
        registry().simulators.get_obj(simulator)(description, dt=0.0)


@pytest.fixture()
def simulator(request) -> str:
    """The registry name of the simulator of ``setup``."""
    return request.node.callspec.params["setup"][0]


def test_commanded_task_acceleration_is_achieved(setup):
    """For a feasible pose task, the acceleration measured from the simulated state (finite
    differences over one step) is the commanded f*. (Random states come near singular ones,
    where the default filter would rightly not give f*: it is off here.)"""
    description, sim, dynamics = setup
    frame = description.tool_frame
    if dynamics.model.nv >= 6:
        pose = Pose(
            frame, position=[0.3, 0.1, 0.5], rotation=np.eye(3), kp=50.0, kv=5.0, singular=False
        )
    else:  # an arm with fewer joints: its position only (a pose is not feasible)
        pose = Position(frame, [0.3, 0.1, 0.5], kp=50.0, kv=5.0, singular=False)
    rows = slice(0, 6 if dynamics.model.nv >= 6 else 3)  # [linear; angular] or linear
    controller = Controller(description, Stack([Level([pose]), Level([JointPosture()])]))
    rng = np.random.default_rng(3)
    fid = dynamics.model.frame_id(frame)
    for _ in range(3):
        q, dq = random_state(rng, dynamics.model)
        dq *= 0.3
        state = sim.reset(q, dq)
        record = controller.compute(state.q, state.dq, 0.0)
        kinematics = dynamics.compute(state.q, state.dq, (fid,)).frame(fid)
        commanded = pose.evaluate(dynamics.compute(state.q, state.dq, (fid,)), 0.0).command
        after = sim.step(record.tau)
        ddq = (after.dq - state.dq) / DT  # the simulator's joint acceleration over the step
        measured = kinematics.jacobian_in_world[rows] @ ddq + kinematics.drift_in_world[rows]
        scale = max(1.0, float(np.abs(commanded).max()))
        assert np.abs(measured - commanded).max() <= 1e-6 * scale
        # and the task-space velocity change over the step, to first order in dt
        after_frame = dynamics.compute(after.q, after.dq, (fid,)).frame(fid)
        velocity_fd = (after_frame.velocity_in_world - kinematics.velocity_in_world)[rows] / DT
        assert np.abs(velocity_fd - commanded).max() <= 0.05 * scale


def test_same_closed_loop_trajectory_on_every_simulator():
    """The pose-step scenario on the Panda for 2 s gives the same joint trajectory on MuJoCo, on
    PyBullet and on the embedded integrator, to 1e-6 rad (the same model, integrated the same way:
    semi-implicit Euler at 2 ms)."""
    runs = {
        sim: run_scenario("pose_step", simulator=sim, robot="panda", duration=2.0)
        for sim in ("integrator", "mujoco", "pybullet")
    }
    tool = registry().robots.get_obj("panda").tool_frame
    for sim, result in runs.items():
        assert result.log.q.shape == (1000, 7), sim
        assert result.metrics.tasks[f"pose:{tool}"].final_error < 1e-4, sim
    for a, b in (("mujoco", "pybullet"), ("mujoco", "integrator"), ("pybullet", "integrator")):
        assert np.abs(runs[a].log.q - runs[b].log.q).max() <= 1e-6, (a, b)
        assert np.abs(runs[a].log.tau - runs[b].log.tau).max() <= 1e-3, (a, b)


# --- joint limits: none by default, the engine's own on request ---------------------------------

LIMIT_JOINT, LIMIT_TORQUE = 1, 8.0  # arm6's shoulder_pitch, N·m on top of gravity compensation


def _through_the_limit(sim, dynamics, description, steps: int = 500) -> np.ndarray:
    """q (steps, n) under τ = g(q) + 8 N·m on the shoulder for 1 s: it passes its upper limit
    (2 rad) at 0.62 s."""
    push = np.zeros(dynamics.model.nv)
    push[LIMIT_JOINT] = LIMIT_TORQUE
    state = sim.reset(description.home_q)
    q = []
    for _ in range(steps):
        state = sim.step(dynamics.compute(state.q, state.dq).gravity + push)
        q.append(state.q)
    return np.array(q)


def test_no_simulator_models_joint_limits_by_default():
    """A joint driven past its URDF limit moves on, the same on every simulator (≤ 1e-6 rad; measured
    ≤ 3e-13: the integrator knows no limits, MuJoCo's and Bullet's are off by default)."""
    description = registry().robots.get_obj("arm6")
    dynamics = registry().dynamics.get_obj("pinocchio")(description)
    upper = dynamics.model.position_upper[LIMIT_JOINT]
    runs = {}
    for name in SIMULATORS:
        sim = registry().simulators.get_obj(name)(description, dt=DT)
        try:
            runs[name] = _through_the_limit(sim, dynamics, description)
        finally:
            sim.close()
    reference = runs["integrator"]
    assert reference[-1, LIMIT_JOINT] > upper + 1.5  # 3.97 rad: far past the 2 rad limit
    for name, q in runs.items():
        assert np.abs(q - reference).max() <= 1e-6, name


@pytest.mark.parametrize("name", ["mujoco", "pybullet"])
def test_joint_limits_option_enforces_the_engines_limits(name):
    """joint_limits=True: the shoulder stops at its limit (MuJoCo's soft constraint lets it overshoot
    by 0.03 rad at most and 4e-4 rad at the end; Bullet's hard one by 2e-3 rad)."""
    description = registry().robots.get_obj("arm6")
    dynamics = registry().dynamics.get_obj("pinocchio")(description)
    upper = dynamics.model.position_upper[LIMIT_JOINT]
    sim = registry().simulators.get_obj(name)(description, dt=DT, joint_limits=True)
    try:
        q = _through_the_limit(sim, dynamics, description)[:, LIMIT_JOINT]
    finally:
        sim.close()
    assert q.max() <= upper + 0.05
    assert abs(q[-1] - upper) <= 0.01


@pytest.mark.parametrize("simulator", SIMULATORS)
def test_every_simulator_detects_divergence(simulator):
    """A runaway joint (beyond RUNAWAY_SPEED) and a non-finite state raise DivergenceError (a
    SimulatorError) naming the time, on every simulator, the embedded integrator included."""
    from taskstack.errors import DivergenceError, SimulatorError
    from taskstack.simulation import RUNAWAY_SPEED

    description, sim, _ = _setup(simulator, "arm6")
    try:
        sim.reset(np.array(description.home_q))
        tau = np.zeros(len(description.home_q))
        tau[-2] = 1e7  # a light wrist link: far beyond RUNAWAY_SPEED within a step
        with pytest.raises(DivergenceError, match=r"diverged at t = 0.002 s") as info:
            sim.step(tau)
        assert isinstance(info.value, SimulatorError) and RUNAWAY_SPEED == 1e3
        sim.reset(np.array(description.home_q))
        with pytest.raises(DivergenceError, match="diverged"):
            for _ in range(3):
                sim.step(np.full(len(tau), 1e300))
        state = sim.reset(np.array(description.home_q))  # usable again after a reset
        assert np.all(np.isfinite(state.q))
    finally:
        sim.close()
