"""Torque limits: reported every tick; enforced with lower priorities giving way first, the levels
above untouched, continuously; the same bound in closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from taskstack import Controller, JointPosture, Level, Position, Stack
from taskstack.errors import TaskError, UnknownJointError, ValueRangeError
from taskstack.plugins import registry
from taskstack.runner import run
from taskstack.saturation import PRIORITY_RATIO, TorqueLimits


def test_limits_from_the_model_and_overrides(arm6, dynamics):
    model = dynamics.model
    limits = TorqueLimits.from_model(model)
    np.testing.assert_array_equal(limits.limit, model.effort_limit)
    changed = TorqueLimits.from_model(model, {model.joint_names[1]: 3.0})
    assert changed.limit[1] == 3.0 and changed.limit[0] == model.effort_limit[0]
    np.testing.assert_array_equal(TorqueLimits.from_model(model, [2.0] * 6).limit, 2.0)
    with pytest.raises(UnknownJointError, match="unknown joint 'elbow'; valid joints: 'base_yaw'"):
        TorqueLimits.from_model(model, {"elbow": 1.0})
    with pytest.raises(ValueRangeError, match="must be > 0"):
        TorqueLimits.from_model(model, [1.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    with pytest.raises(TaskError, match="torque_limits must be 'report' or 'enforce'"):
        Controller(arm6, Stack([[JointPosture()]]), torque_limits="clip")  # type: ignore[arg-type]


def _limits(limit: list[float]) -> TorqueLimits:
    return TorqueLimits(tuple(f"j{i}" for i in range(len(limit))), np.array(limit))


def test_enforce_keeps_what_fits_and_scales_from_the_bottom():
    limits = _limits([10.0, 10.0, 10.0])
    parts = np.array([[6.0, -2.0, 1.0], [3.0, 1.0, 0.0], [4.0, 0.0, 0.0]])
    inside = limits.enforce(parts * 0.5)
    np.testing.assert_allclose(inside.tau, parts.sum(axis=0) * 0.5)
    assert inside.scale == (1.0, 1.0, 1.0) and inside.over == ()
    out = limits.enforce(parts)  # joint 0: 6 + 3 + 4 = 13 > 10
    # The bottom gives way: about 3 N·m of 4 (the levels above give ~1/ρ of that, ρ = 100).
    assert out.over == (0,)
    assert out.scale == pytest.approx((1.0, 1.0, 0.25), abs=2e-2)
    # At the optimum the shares given up follow c_kj / w_k, w_k = ρ^(K−1−k) |c_k|²: in N·m on the
    # limited joint, the middle level gives up ρ⁻¹ |c_1j|²/|c_1|² / (|c_2j|²/|c_2|²) of the bottom's.
    given_up = (1.0 - np.array(out.scale)) * parts[:, 0]
    norms2 = (parts**2).sum(axis=1)
    expected = (parts[1, 0] ** 2 / norms2[1]) / (parts[2, 0] ** 2 / norms2[2]) / PRIORITY_RATIO
    assert given_up[1] / given_up[2] == pytest.approx(expected, rel=1e-3)
    assert abs(out.tau[0]) == pytest.approx(10.0)
    assert np.all(np.abs(out.tau) <= limits.limit * (1 + 1e-12))
    np.testing.assert_allclose(out.tau, np.array(out.scale) @ parts)
    too_much = limits.enforce(parts * 3.0)  # even the top part alone (18) does not fit
    assert too_much.scale == pytest.approx((10.0 / 18.0, 0.0, 0.0), abs=1e-6)
    np.testing.assert_allclose(too_much.tau, parts[0] * 30.0 / 18.0, atol=1e-6)  # its direction


def test_enforce_takes_the_largest_share_and_is_continuous():
    """Each kept share is the largest that fits (a little more would not), and the limited torque
    moves continuously while the parts move smoothly through and out of saturation."""
    rng = np.random.default_rng(0)
    limits = _limits([5.0, 3.0, 8.0, 2.0])
    base = rng.normal(size=(4, 4)) * 2.0
    drift = rng.normal(size=(4, 4))
    previous = None
    largest_step = 0.0
    for s in np.linspace(0.0, 3.0, 1201):
        parts = base + s * drift
        out = limits.enforce(parts)
        assert np.all(np.abs(out.tau) <= limits.limit * (1 + 1e-12))
        shares = np.array(out.scale)
        if out.over:  # optimal: on the boundary (a limit reached), lower shares not above upper
            assert np.any(np.abs(shares @ parts) >= limits.limit * (1 - 1e-6))
        else:
            np.testing.assert_array_equal(shares, 1.0)
        if previous is not None:
            largest_step = max(largest_step, float(np.abs(out.tau - previous).max()))
        previous = out.tau
    assert largest_step < 0.5  # parts move by ~0.005 per step: no jump (steep, see the module)


def _stack(robot) -> tuple[Stack, Position]:
    position = Position(robot.tool_frame)
    return Stack(
        [Level([position], name="tool"), Level([JointPosture()], name="posture")]
    ), position


def test_controller_reports_and_enforces_with_the_top_level_untouched(arm6):
    """A tool target out of reach asks for more torque than a tight limit allows: reported by
    joint; enforced, the position level keeps its whole part (its acceleration error is the
    unlimited one) and the posture level gives way."""
    q, dq = np.array(arm6.home_q), np.zeros(6)

    def controller(**options: object) -> Controller:
        stack, position = _stack(arm6)
        made = Controller(arm6, stack, **options)
        tool = made.frame(arm6.tool_frame, q).position_in_world
        position.set_target(np.asarray(tool) + np.array([0.0, 0.0, 0.05]))
        return made

    # Enforcing limits no torque reaches: the engine gives each level's part, nothing changes.
    unlimited = controller(torque_limits="enforce", effort_limits=[1e9] * 6).compute(q, dq, 0.0)
    assert unlimited.level_scale == () and not unlimited.over_limit
    parts = unlimited.engine.level_tau
    np.testing.assert_allclose(parts.sum(axis=0), unlimited.tau, rtol=1e-12, atol=1e-9)
    # Limits the position part fits in, but not the sum: every joint 2 % above |position part|.
    limit = np.abs(parts[0]) * 1.02 + 1e-3
    assert np.any(np.abs(unlimited.tau) > limit)
    report = controller(effort_limits=limit)
    reported = report.compute(q, dq, 0.0)
    assert reported.over_limit and reported.level_scale == ()
    np.testing.assert_array_equal(reported.tau, unlimited.tau)
    names = report.model.joint_names
    assert set(reported.over_limit) == {
        names[j] for j in np.flatnonzero(np.abs(unlimited.tau) > limit)
    }
    limited = controller(effort_limits=limit, torque_limits="enforce").compute(q, dq, 0.0)
    assert np.all(np.abs(limited.tau) <= limit * (1 + 1e-12))
    top, bottom = limited.level_scale[0], limited.level_scale[1]
    given_up = np.abs(np.array([1.0 - top, 1.0 - bottom])[:, None] * parts).max(axis=1)
    assert given_up[0] <= 3.0 / PRIORITY_RATIO * given_up[1] and 0.0 <= bottom < 1.0
    name = f"position:{arm6.tool_frame}"
    f_hat = unlimited.tasks[name].acceleration_error  # ≈ 0: the position level is met
    change = np.abs(limited.tasks[name].acceleration_error - f_hat).max()
    posture_change = np.abs(
        limited.tasks["posture"].acceleration_error - unlimited.tasks["posture"].acceleration_error
    ).max()
    assert change <= 3.0 / PRIORITY_RATIO * posture_change  # the level above keeps (to ~1/ρ)


@pytest.mark.parametrize("robot_name", ["arm6", "panda"])
def test_out_of_reach_target_with_limits_enforced_stays_bounded_in_closed_loop(robot_name):
    """The tool sent far beyond reach (0.6 m), limits enforced and actuators saturating: the
    run finishes on MuJoCo without divergence and the torque never leaves the limits, though the
    stack asks for more. (Torque limits do not stop the arm speeding up through the singular
    stretched configuration — up to 20–50 rad/s here —: that is the frame tasks' own singular
    handling's job.)"""
    from taskstack.robots import load

    robot = load(robot_name)
    q0 = np.array(robot.home_q)
    stack, position = _stack(robot)
    controller = Controller(robot, stack, torque_limits="enforce")
    base = controller.frame(robot.tool_frame, q0).position_in_world
    reach = float(np.linalg.norm(base)) + 0.6  # a point well beyond the arm's reach
    target = np.asarray(base) / np.linalg.norm(base) * reach
    position.set_target(target)
    simulator = registry().simulators.get_obj("mujoco")(robot)
    try:
        log = run(controller, simulator, 2.0, saturate=True)
    finally:
        simulator.close()
    limit = controller.torque_limits.limit
    assert np.all(np.abs(log.tau) <= limit * (1 + 1e-9))
    assert log.over_limit.any()  # the stack did ask for more than the limits
    assert np.all(np.isfinite(log.q)) and len(log.time) == 1000
