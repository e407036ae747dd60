"""The potential-field baseline plugin (spec §8): the law's values, the additive torque against an
independent J_jlᵀ Λ_jl f, registration through its own distribution's entry point, and a closed
loop on arm6 with the paper's ±0.78 rad limits."""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from taskstack import Controller, JointPosture, Level, Stack
from taskstack.errors import ShapeError, TaskError, UnknownJointError, ValueRangeError
from taskstack.plugins import DISABLE_ENV, build_registry, registry
from taskstack.runner import run

DISTRIBUTION = "taskstack-potential-field"
try:
    importlib.metadata.distribution(DISTRIBUTION)
except importlib.metadata.PackageNotFoundError:
    pytest.fail(
        f"the {DISTRIBUTION} plugin is not installed; install it with "
        "`.venv/bin/pip install -e plugins/potential_field` (the README's commands do)",
        pytrace=False,
    )

from taskstack_potential_field import PotentialFieldLimits, repulsive_acceleration  # noqa: E402

ETA, RHO0, LIMIT = 0.5, 0.08, 0.78  # the paper's η (rad⁴/s²), ρ₀ (rad), limits ±0.78 rad
ELBOW, WRIST = 2, 4  # arm6: elbow_pitch, wrist_pitch


def paper_law(rho: float) -> float:
    """(44) written out for the lower limit, ρ = q − q̲ in (0, ρ₀]."""
    return ETA * (1.0 / rho - 1.0 / RHO0) / rho**2


# -- the law -------------------------------------------------------------------------------------
def test_law_values_at_the_paper_numbers():
    lower = -LIMIT
    rho = np.array([0.04, 0.02, 0.06, 0.079])
    f = repulsive_acceleration(lower + rho, -LIMIT, LIMIT)
    # 0.5 · (25 − 12.5) / 0.0016 and 0.5 · (50 − 12.5) / 0.0004, rad/s²
    np.testing.assert_allclose(f[:2], [3906.25, 46875.0], rtol=1e-12)
    np.testing.assert_allclose(f, [paper_law(r) for r in rho], rtol=1e-12)
    # upper limit: ρ̄ = q − q̄ < 0, f = η (1/ρ̄ − 1/ρ̄₀)/ρ̄², the mirror image
    f_upper = repulsive_acceleration(LIMIT - rho, -LIMIT, LIMIT)
    np.testing.assert_allclose(f_upper, -f, rtol=1e-12)
    rho_bar = -rho
    np.testing.assert_allclose(
        f_upper, ETA * (1.0 / rho_bar - 1.0 / -RHO0) / rho_bar**2, rtol=1e-12
    )


def test_zero_outside_the_influence_region_and_continuous_at_rho0():
    q = np.array([-0.69, -0.5, 0.0, 0.3, 0.69, 0.6999])  # ρ > ρ₀ and ρ̄ < −ρ₀
    np.testing.assert_array_equal(repulsive_acceleration(q, -LIMIT, LIMIT), 0.0)
    at_rho0 = repulsive_acceleration([-LIMIT + RHO0, LIMIT - RHO0], -LIMIT, LIMIT)
    np.testing.assert_allclose(at_rho0, 0.0, atol=1e-9)  # 0 up to the round-off of q − q̲
    # C⁰ at ρ₀: f → 0 with slope −η/ρ₀⁴ = −12207.03 rad/s² per rad (a kink, not C¹)
    for eps in (1e-4, 1e-6):
        inside = repulsive_acceleration(-LIMIT + RHO0 - eps, -LIMIT, LIMIT)
        assert inside == pytest.approx(ETA / RHO0**4 * eps, rel=5 * eps / RHO0)
        assert repulsive_acceleration(-LIMIT + RHO0 + eps, -LIMIT, LIMIT) == 0.0


def test_singular_region_is_clamped_at_rho_min():
    """ρ ≤ ρ_min = 0.1 ρ₀ = 0.008 rad (at and beyond the limit): f stays at f(ρ_min), finite and
    pushing back in (the raw law is infinite at ρ = 0 and changes sign beyond)."""
    f_min = paper_law(0.008)
    assert f_min == pytest.approx(878906.25)
    rho = np.array([0.008, 0.004, 0.0, -0.05, -1.0])
    np.testing.assert_allclose(repulsive_acceleration(-LIMIT + rho, -LIMIT, LIMIT), f_min)
    np.testing.assert_allclose(repulsive_acceleration(LIMIT - rho, -LIMIT, LIMIT), -f_min)
    coarse = repulsive_acceleration(-LIMIT, -LIMIT, LIMIT, clamp_ratio=0.5)
    assert coarse == pytest.approx(paper_law(0.04))


def test_law_input_errors():
    with pytest.raises(
        ValueRangeError, match=r"influence ρ₀ must be in \(0, \(upper − lower\)/2\]"
    ):
        repulsive_acceleration(0.0, -0.1, 0.1, 0.2)
    with pytest.raises(ValueRangeError, match=r"clamp_ratio .* must lie in \(0, 1\), got 1.0"):
        repulsive_acceleration(0.0, -1.0, 1.0, clamp_ratio=1.0)
    with pytest.raises(ValueRangeError, match=r"eta \(η, rad⁴/s²\) must be > 0, got 0.0"):
        repulsive_acceleration(0.0, -1.0, 1.0, eta=0.0)


# -- the task ------------------------------------------------------------------------------------
def _parts(task, dynamics, q):
    task.bind(dynamics.model)
    return dict(task.evaluate_parts(dynamics.compute(q, np.zeros(6)), 0.0))


def test_blocks_rows_and_logs(dynamics):
    paper = PotentialFieldLimits(lower=-LIMIT, upper=LIMIT)
    assert paper.additive and paper.name == "potential_field_limits"
    q = np.array([0.0, 0.1, LIMIT - 0.04, 0.0, -LIMIT + 0.06, 0.0])
    parts = _parts(paper, dynamics, q)
    assert list(parts) == ["potential_field_limits:elbow_pitch+wrist_pitch"]
    block = parts["potential_field_limits:elbow_pitch+wrist_pitch"]
    np.testing.assert_array_equal(block.jacobian, np.eye(6)[[ELBOW, WRIST]])
    np.testing.assert_allclose(block.command, [-paper_law(0.04), paper_law(0.06)], rtol=1e-12)
    np.testing.assert_array_equal(block.drift, 0.0)
    assert block.activation == 1.0 and block.x_units == ("rad", "rad")
    np.testing.assert_allclose(block.x_desired, [LIMIT - RHO0, -LIMIT + RHO0])
    np.testing.assert_allclose(block.error, block.x_desired - q[[ELBOW, WRIST]])
    idle = _parts(PotentialFieldLimits(lower=-LIMIT, upper=LIMIT), dynamics, np.zeros(6))
    assert list(idle) == ["potential_field_limits:none"]
    none = idle["potential_field_limits:none"]
    assert none.activation == 0.0 and none.jacobian.shape == (1, 6) and not none.jacobian.any()


def test_defaults_from_the_robot_and_overrides(dynamics):
    model = dynamics.model
    default = PotentialFieldLimits()
    default.bind(model)
    np.testing.assert_array_equal(default.lower, model.position_lower)
    np.testing.assert_array_equal(default.upper, model.position_upper)
    np.testing.assert_array_equal(default.influence, RHO0)
    assert default.eta == ETA
    custom = PotentialFieldLimits(
        lower=[-1.0] * 6, upper={"elbow_pitch": 1.0}, influence={"elbow_pitch": 0.2}
    )
    custom.bind(model)
    assert custom.upper[ELBOW] == 1.0 and custom.upper[0] == model.position_upper[0]
    parts = _parts(custom, dynamics, np.array([0, 0, 0.9, 0, 0, 0]))
    (block,) = parts.values()
    assert block.command[0] == pytest.approx(-ETA * (1 / 0.1 - 1 / 0.2) / 0.1**2)
    only = PotentialFieldLimits(lower=-LIMIT, upper=LIMIT, joints=["wrist_pitch"])
    assert list(_parts(only, dynamics, np.full(6, 0.75))) == ["potential_field_limits:wrist_pitch"]


def test_task_errors(dynamics):
    model = dynamics.model
    with pytest.raises(
        ValueRangeError,
        match=r"'elbow_pitch': influence ρ₀ must be in \(0, \(upper − lower\)/2\] = \(0, 2.5\] rad",
    ):
        PotentialFieldLimits(influence={"elbow_pitch": 3.0}).bind(model)
    with pytest.raises(UnknownJointError, match="valid joints: 'base_yaw'"):
        PotentialFieldLimits(upper={"elbow": 1.0}).bind(model)
    with pytest.raises(ShapeError, match="sequence of 6 values"):
        PotentialFieldLimits(lower=[-1.0, -1.0]).bind(model)
    with pytest.raises(ValueRangeError, match="must lie below upper"):
        PotentialFieldLimits(lower=0.5, upper=0.2).bind(model)
    with pytest.raises(TaskError, match="non-empty sequence of distinct joint names"):
        PotentialFieldLimits(joints=["elbow_pitch", "elbow_pitch"])
    with pytest.raises(ShapeError, match=r"eta \(η, rad⁴/s²\) must be a number, got \[0.5, 0.5\]"):
        PotentialFieldLimits(eta=[0.5, 0.5])


# -- the additive torque, against J_jlᵀ Λ_jl f computed independently ----------------------------
def _mass_matrix(robot, q: np.ndarray) -> np.ndarray:
    """A(q) straight from Pinocchio's CRBA on the URDF."""
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    assert (
        tuple(model.names[1:]) == registry().dynamics.get_obj("pinocchio")(robot).model.joint_names
    )
    upper = pin.crba(model, model.createData(), q)
    return np.triu(upper) + np.triu(upper, 1).T


def _expected_field_torque(robot, q, rows, f):
    A = _mass_matrix(robot, q)
    J = np.eye(6)[rows]
    return J.T @ np.linalg.inv(J @ np.linalg.solve(A, J.T)) @ np.asarray(f)


@pytest.mark.parametrize(
    ("q", "rows", "f"),
    [
        ([0.1, 0.3, LIMIT - 0.04, 0.2, 0.4, 0.0], [ELBOW], [-3906.25]),
        (
            [0.1, 0.3, LIMIT - 0.04, 0.2, -LIMIT + 0.06, 0.0],
            [ELBOW, WRIST],
            [-3906.25, 578.7037037],
        ),
    ],
    ids=["one joint", "two joints"],
)
def test_additive_torque_is_jt_lambda_f(arm6, q, rows, f):
    q, dq = np.array(q), np.array([0.3, -0.2, 0.5, 0.1, -0.4, 0.2])
    posture = np.array([0.0, 0.2, 0.5, 0.0, 0.3, 0.0])
    field = PotentialFieldLimits(lower=-LIMIT, upper=LIMIT)
    with_field = Controller(
        arm6, Stack([Level([field], name="field"), Level([JointPosture(posture)], name="posture")])
    )
    without = Controller(arm6, Stack([Level([JointPosture(posture)], name="posture")]))
    record = with_field.compute(q, dq, 0.0)
    added = record.tau - without.compute(q, dq, 0.0).tau
    expected = _expected_field_torque(arm6, q, rows, f)
    np.testing.assert_allclose(added, expected, rtol=1e-7, atol=1e-9)
    # Λ_jl decouples: the field accelerates exactly the joints in range, by f
    A = _mass_matrix(arm6, q)
    np.testing.assert_allclose(np.linalg.solve(A, added)[rows], f, rtol=1e-7)
    (name,) = (n for n in record.tasks if n.startswith("potential_field_limits:"))
    assert record.tasks[name].activation == 1.0 and record.tasks[name].level == "field"


def test_torque_jumps_when_a_second_joint_enters(arm6):
    """The paper's baseline, measured: the wrist's own f is ~0 at its ρ₀, yet the torque changes by
    J_2ᵀ Λ_2 [f_e, 0] − e_e Λ_e f_e as it enters (37 N·m at the elbow, 24 N·m at the wrist here),
    since Λ_jl couples the joints in range."""
    field = PotentialFieldLimits(lower=-LIMIT, upper=LIMIT)
    controller = Controller(arm6, Stack([[field]]))
    edge = -LIMIT + RHO0
    q = np.array([0.1, 0.3, LIMIT - 0.04, 0.2, 0.0, 0.0])
    taus = {}
    for side, offset in (("out", 1e-9), ("in", -1e-9)):
        q[WRIST] = edge + offset
        taus[side] = controller.compute(q, np.zeros(6), 0.0).tau
    jump = taus["in"] - taus["out"]
    predicted = _expected_field_torque(arm6, q, [ELBOW, WRIST], [-3906.25, 0.0]) - (
        _expected_field_torque(arm6, q, [ELBOW], [-3906.25])
    )
    np.testing.assert_allclose(jump, predicted, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(jump[[ELBOW, WRIST]], [-37.22, -24.44], atol=0.01)  # N·m, arm6


# -- registration ----------------------------------------------------------------------------------
def test_registered_only_through_its_own_entry_point(monkeypatch):
    dist = importlib.metadata.distribution(DISTRIBUTION)
    (ep,) = [e for e in dist.entry_points if e.group == "taskstack"]
    assert (ep.name, ep.value) == ("potential_field", "taskstack_potential_field.plugin")
    assert "taskstack_potential_field" not in {
        e.value.split(".")[0]
        for e in importlib.metadata.distribution("taskstack").entry_points
        if e.group == "taskstack"
    }
    entry = registry().tasks["potential_field_limits"]
    assert entry.obj is PotentialFieldLimits and entry.plugin == "potential_field"
    (info,) = [p for p in registry().plugins if p.name == "potential_field"]
    assert info.distribution == DISTRIBUTION and info.module == "taskstack_potential_field.plugin"
    for disabled in ("potential_field", "*"):
        monkeypatch.setenv(DISABLE_ENV, disabled)
        reduced = build_registry()
        assert "potential_field_limits" not in reduced.tasks and "joint_limits" in reduced.tasks


def test_core_never_imports_the_plugin():
    """Every taskstack module imported and the registry built with the plugin disabled: the
    plugin's package is never loaded."""
    code = (
        "import pkgutil, importlib, sys, taskstack\n"
        "for m in pkgutil.walk_packages(taskstack.__path__, 'taskstack.'):\n"
        "    importlib.import_module(m.name)\n"
        "from taskstack.plugins import registry\n"
        "assert 'potential_field_limits' not in registry().tasks\n"
        "print(sorted(m for m in sys.modules if m.startswith('taskstack_potential_field')))\n"
    )
    env = {**os.environ, DISABLE_ENV: "potential_field", "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


# -- closed loop -----------------------------------------------------------------------------------
def test_closed_loop_joint_stops_short_of_the_limit(arm6):
    """arm6, integrator at 500 Hz, posture PD 400/40 with the elbow's target 1.0 rad, 0.22 rad
    beyond its +0.78 rad limit; the field added on every joint (±0.78, η = 0.5, ρ₀ = 0.08).

    Measured: the elbow enters the field at 0.068 s, peaks at 0.7224 rad at 0.076 s (0.058 rad short
    of the limit; the clamp at ρ_min = 0.008 rad is never reached), then rings about its rest point
    (13 velocity reversals above 0.01 rad/s) and rests at the static equilibrium of the PD and the
    field, 400 (1.0 − q) + f(q) = 0, q* = 0.70722 rad. The ringing is the PD + field linearised at
    q*: stiffness 400 − f'(q*) = 21 442 s⁻², damping 40 s⁻¹, so a half period π/ω_d = 0.0217 s and
    an amplitude ratio e^(−20 π/ω_d) = 0.648 per half cycle. The field's pure elbow torque also
    kicks the wrist pitch (target 0.5 rad) into its own field, to 0.7425 rad. Without the field the
    elbow reaches 1.0 rad.
    """
    q0 = np.array([0.0, 0.4, 0.5, 0.0, 0.5, 0.0])
    target = q0.copy()
    target[ELBOW] = 1.0

    def closed_loop(with_field: bool):
        levels = [Level([JointPosture(target)], name="posture")]
        if with_field:
            field = registry().tasks.get_obj("potential_field_limits")(lower=-LIMIT, upper=LIMIT)
            levels.insert(0, Level([field], name="field"))
        simulator = registry().simulators.get_obj("integrator")(arm6, dt=0.002)
        return run(Controller(arm6, Stack(levels)), simulator, duration=1.5, q0=q0)

    log = closed_loop(True)
    elbow, velocity = log.q[:, ELBOW], log.dq[:, ELBOW]
    assert np.all(np.isfinite(log.tau))

    def field(q: float) -> float:
        return float(repulsive_acceleration(q, -LIMIT, LIMIT))

    rest = brentq(lambda q: 400 * (1.0 - q) + field(q), 0.7, LIMIT - 0.008, xtol=1e-14)
    assert rest == pytest.approx(0.70722, abs=1e-5)
    assert elbow.max() == pytest.approx(0.7224, abs=1e-3)
    assert LIMIT - elbow.max() > 0.008  # short of the limit, and of the clamp region
    assert abs(elbow[-1] - rest) < 1e-9 and abs(velocity[-1]) < 1e-9

    entered = np.flatnonzero(elbow > LIMIT - RHO0)[0]
    moving = velocity[entered:][np.abs(velocity[entered:]) > 0.01]  # rad/s, spec §9's threshold
    assert np.count_nonzero(np.diff(np.sign(moving)) != 0) == pytest.approx(13, abs=2)

    turns = entered + np.flatnonzero(np.diff(np.sign(velocity[entered:])) != 0)
    amplitude = np.abs(elbow[turns] - rest)
    small = (amplitude < 1e-3) & (amplitude > 1e-6)  # the linear regime, above round-off
    assert np.all(np.diff(amplitude[amplitude > 1e-6]) < 0)  # every swing smaller than the last
    stiffness = 400.0 - (field(rest + 1e-7) - field(rest - 1e-7)) / 2e-7
    omega_d = np.sqrt(stiffness - 20.0**2)
    half_period = float(np.mean(np.diff(log.time[turns][small])))
    assert half_period == pytest.approx(np.pi / omega_d, rel=0.05)  # 0.0217 s
    ratio = float(np.median(amplitude[small][1:] / amplitude[small][:-1]))
    assert ratio == pytest.approx(np.exp(-20.0 * np.pi / omega_d), abs=0.05)  # 0.648

    assert log.q[:, WRIST].max() == pytest.approx(0.7425, abs=1e-3)
    assert "potential_field_limits:elbow_pitch+wrist_pitch" in log.activation
    without = closed_loop(False)
    assert without.q[-1, ELBOW] == pytest.approx(1.0, abs=1e-6)
