"""The automatic singular filter of frame tasks (taskstack.singularity): robot-derived weights,
when a level gets it, silence in normal operation, and bounded, continuous torque through singular
configurations, for targets out of reach and at joint speeds up to the velocity limits.

The stated bound (docs/safety.md): with the README's stack (pose + posture, gains 400 / 40), task
errors up to 0.1 m and 0.3 rad and |q̇| up to the URDF's velocity limits, anywhere in the joint
range, singular configurations included, ``|τ_i| ≤ TORQUE_BOUND[robot] · effort_i``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from taskstack import (
    Controller,
    JointLimits,
    JointPosture,
    Level,
    Orientation,
    Pose,
    Position,
    Stack,
)
from taskstack.activation import SingularFilter
from taskstack.errors import DivergenceError, TaskError
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import load
from taskstack.runner import run
from taskstack.singularity import AUTO_FILTER, row_scale

ROBOTS = ("arm6", "ur5", "panda")
#: max |τ_i| / effort_i, README stack, errors ≤ 0.1 m / 0.3 rad, |q̇| ≤ velocity limits (stated
#: bound; measured maxima over the states of these tests in docs/safety.md).
TORQUE_BOUND = {"arm6": 8.0, "ur5": 40.0, "panda": 15.0}


def _readme_stack(robot, *, singular: bool = True) -> tuple[Controller, Pose]:
    pose = Pose(robot.tool_frame, singular=singular)
    stack = Stack([Level([pose], name="main"), Level([JointPosture()], name="posture")])
    return Controller(robot, stack), pose


def _limits(model) -> tuple[np.ndarray, np.ndarray]:
    lower = np.where(np.isfinite(model.position_lower), model.position_lower, -np.pi)
    upper = np.where(np.isfinite(model.position_upper), model.position_upper, np.pi)
    return lower, upper


@functools.cache
def singular_configurations(robot_name: str, count: int = 4) -> tuple[np.ndarray, ...]:
    """Configurations where the tool's 6-D Jacobian loses rank (smallest singular value < 1e-6),
    found by minimising it from random starts within the joint limits."""
    robot = load(robot_name)
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    model = dynamics.model
    frame = model.frame_id(robot.tool_frame)
    lower, upper = _limits(model)

    def smallest(q: np.ndarray) -> float:
        J = dynamics.compute(q, np.zeros(model.nv), (frame,)).frame(frame).jacobian_in_world
        return float(np.linalg.svd(J, compute_uv=False)[-1])

    rng = np.random.default_rng(0)
    found: list[np.ndarray] = []
    while len(found) < count:
        start = rng.uniform(0.9 * lower, 0.9 * upper)
        result = minimize(
            smallest, start, method="Powell", bounds=list(zip(lower, upper, strict=True))
        )
        if result.fun < 1e-6:
            found.append(np.array(result.x))
    return tuple(found)


def _set_target_near(controller: Controller, pose: Pose, q: np.ndarray, rng) -> None:
    """A target within 0.1 m and 0.3 rad of the tool at q (often out of reach at a singular q)."""
    frame = controller.frame(pose.frame, q)
    offset = rng.normal(size=3)
    offset *= 0.1 * rng.uniform() / np.linalg.norm(offset)
    axis = rng.normal(size=3)
    turn = Rotation.from_rotvec(axis / np.linalg.norm(axis) * 0.3 * rng.uniform()).as_matrix()
    pose.set_target(
        position=np.array(frame.position_in_world) + offset,
        rotation=turn @ np.array(frame.rotation_in_world),
    )


def _torque_ratios(robot_name: str, configurations, *, singular: bool, seed: int = 0):
    """max |τ_i| / effort_i at each configuration, with a random near target and q̇ up to the
    velocity limits."""
    robot = load(robot_name)
    controller, pose = _readme_stack(robot, singular=singular)
    model = controller.model
    rng = np.random.default_rng(seed)
    ratios = []
    for q in configurations:
        dq = rng.uniform(-1.0, 1.0, model.nv) * model.velocity_limit
        _set_target_near(controller, pose, q, rng)
        controller.reset()
        tau = controller.compute(q, dq, 0.0).tau
        assert np.all(np.isfinite(tau))
        ratios.append(float(np.max(np.abs(tau) / model.effort_limit)))
    return np.array(ratios)


# -- weights and levels ------------------------------------------------------------------------


def test_row_scale_is_the_median_smallest_sigma_over_sampled_configurations():
    robot = load("panda")
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    task = Position(robot.tool_frame)
    Stack([Level([task])]).bind(dynamics.model)
    scale = row_scale(dynamics, task, samples=32, seed=3)
    assert np.array_equal(scale.scale, row_scale(dynamics, task, samples=32, seed=3).scale)
    rng = np.random.default_rng(3)
    model = dynamics.model
    frame = model.frame_id(robot.tool_frame)
    smallest = []
    for q in rng.uniform(*_limits(model), size=(32, model.nv)):
        state = dynamics.compute(q, np.zeros(model.nv), (frame,))
        J = state.frame(frame).jacobian_in_world[:3]
        smallest.append(np.linalg.eigvalsh(J @ np.linalg.solve(state.mass_matrix, J.T))[0])
    assert scale.typical_sigma == pytest.approx(np.median(smallest), rel=1e-9)
    np.testing.assert_allclose(scale.scale, 1.0 / np.sqrt(np.median(smallest)))
    assert 1.0 / scale.typical_sigma == pytest.approx(7.6, rel=0.3)  # kg: the tool's typical


def test_row_scale_refuses_what_it_cannot_weigh():
    robot = load("arm6")
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    fixed = Position(dynamics.model.frame_names[0])  # the world frame: never moves
    limits = JointLimits()
    Stack([Level([fixed]), Level([limits])]).bind(dynamics.model)
    with pytest.raises(TaskError, match="zero Jacobian at every sampled configuration"):
        row_scale(dynamics, fixed)
    with pytest.raises(TaskError, match="only a single-block Task can be weighed"):
        row_scale(dynamics, limits)
    with pytest.raises(TaskError, match=r"'joint_limits' .* is in a level filtered automatically"):
        Controller(robot, Stack([Level([JointLimits(), Pose("tool0")]), Level([JointPosture()])]))


def test_which_levels_are_filtered():
    robot = load("arm6")
    explicit = SingularFilter(sigma_high=0.02, sigma_low=0.01)
    stack = Stack(
        [
            Level([Pose("tool0")], name="auto"),
            Level([Orientation("wrist_pitch", singular=False)], name="off"),
            Level([Position("tool0", name="p")], name="none", singular=None),
            Level([Position("tool0", name="q")], name="explicit", singular=explicit),
            Level([JointPosture()], name="posture"),
        ]
    )
    controller = Controller(robot, stack)
    assert controller.singular_filter("auto") is AUTO_FILTER
    assert controller.singular_filter("off") is None
    assert controller.singular_filter("none") is None
    assert controller.singular_filter("explicit") is explicit
    assert controller.singular_filter("posture") is None
    record = controller.compute(robot.home_q, np.zeros(6), 0.0)
    assert len(record.engine.levels[0].directions) == 6  # σ of the filtered pose level
    assert record.engine.levels[1].directions == ()
    with pytest.raises(TaskError, match="singular must be True"):
        Pose("tool0", singular="yes")  # type: ignore[arg-type]


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_the_filter_is_silent_in_normal_operation(robot_name):
    """At the home configuration and along the shipped pose scenarios nothing fades: the torque is
    the unfiltered one."""
    robot = load(robot_name)
    on, pose_on = _readme_stack(robot)
    off, pose_off = _readme_stack(robot, singular=False)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = np.array(robot.home_q) + rng.normal(scale=0.1, size=len(robot.home_q))
        dq = rng.normal(size=len(q))
        for controller, pose in ((on, pose_on), (off, pose_off)):
            _set_target_near(controller, pose, q, np.random.default_rng(2))
        record = on.compute(q, dq, 0.0)
        assert all(h == 1.0 for _, h in record.engine.levels[0].directions)
        np.testing.assert_allclose(record.tau, off.compute(q, dq, 0.0).tau, atol=1e-8)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_a_filtered_level_below_another_is_measured_in_its_null_space(robot_name):
    """Orientation below position (the paper's 6.2 layout): the orientation level's matrix is the
    projected one, typically far smaller than the orientation's own; measured against that, the
    filter is silent near home and the torque is the unfiltered one (it used to fade two of the
    three directions of arm6's tool at home and let the arm drift)."""
    robot = load(robot_name)
    rng = np.random.default_rng(3)
    probe = Controller(robot, Stack([[JointPosture()]]))
    tool = probe.frame(robot.tool_frame, robot.home_q)

    def split(singular: bool) -> Controller:
        return Controller(robot, Stack([
            Level([Position(robot.tool_frame, tool.position_in_world, singular=singular)]),
            Level([Orientation(robot.tool_frame, tool.rotation_in_world, singular=singular)]),
            Level([JointPosture(robot.home_q)]),
        ]))  # fmt: skip

    on, off = split(True), split(False)
    for _ in range(5):
        q = np.array(robot.home_q) + rng.normal(scale=0.1, size=len(robot.home_q))
        dq = rng.normal(size=len(q))
        record = on.compute(q, dq, 0.0)
        assert all(h == 1.0 for _, h in record.engine.levels[1].directions)
        np.testing.assert_allclose(record.tau, off.compute(q, dq, 0.0).tau, atol=1e-8)


# -- bounded torque ----------------------------------------------------------------------------


def _line(q_star: np.ndarray, seed: int) -> np.ndarray:
    direction = np.random.default_rng(seed).normal(size=len(q_star))
    return direction / np.linalg.norm(direction)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_torque_is_bounded_at_singular_configurations(robot_name):
    """At configurations where the tool's Jacobian loses rank and on lines out of them (1e-4 to
    0.1 rad), with targets out of reach and q̇ up to the velocity limits: within the stated bound
    with the filter; without it, far beyond it just outside the truncated inverse's threshold."""
    singular = singular_configurations(robot_name)
    near = [
        q + s * _line(q, seed)
        for seed, q in enumerate(singular)
        for s in np.geomspace(1e-4, 0.1, 13)
    ]
    filtered = _torque_ratios(robot_name, [*singular, *near], singular=True)
    assert filtered.max() <= TORQUE_BOUND[robot_name]
    unfiltered = _torque_ratios(robot_name, near, singular=False)
    assert unfiltered.max() > 1.5 * TORQUE_BOUND[robot_name]


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_torque_is_continuous_through_a_singular_configuration(robot_name):
    """On a line out of a singular configuration, where the unfiltered inverse drops a direction
    (its rank changes: found by bisection) its torque jumps; the filtered torque does not, and its
    slope along the line (±10 mrad, steps of 10 µrad) stays bounded."""
    robot = load(robot_name)
    q_star = singular_configurations(robot_name)[0]
    line = _line(q_star, 0)
    zero = np.zeros(len(q_star))
    controllers = {}
    for singular in (True, False):
        controller, pose = _readme_stack(robot, singular=singular)
        _set_target_near(controller, pose, q_star, np.random.default_rng(8))
        controllers[singular] = controller

    def tick(singular: bool, s: float):
        return controllers[singular].compute(q_star + s * line, zero, 0.0)

    full = tick(False, 0.1).engine.levels[0].rank
    inside, outside = 0.0, 0.1  # rank < full at the singularity, full away from it
    assert tick(False, inside).engine.levels[0].rank < full
    for _ in range(60):
        middle = 0.5 * (inside + outside)
        inside, outside = (
            (middle, outside)
            if tick(False, middle).engine.levels[0].rank < full
            else (inside, middle)
        )
    jump = np.abs(tick(False, outside).tau - tick(False, inside).tau).max()
    across = np.abs(tick(True, outside).tau - tick(True, inside).tau).max()
    assert jump > 1.0 and across < 1e-6  # N·m, across a change of q of ~1e-17 rad
    taus = np.array([tick(True, s).tau for s in np.arange(-1e-2, 1e-2 + 5e-6, 1e-5)])
    assert np.abs(np.diff(taus, axis=0)).max() < 0.5  # N·m per 10 µrad


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_torque_is_bounded_over_the_joint_range(robot_name):
    robot = load(robot_name)
    model = registry().dynamics.get_obj("pinocchio")(robot).model
    rng = np.random.default_rng(11)
    configurations = rng.uniform(*_limits(model), size=(300, model.nv))
    assert (
        _torque_ratios(robot_name, configurations, singular=True).max()
        <= (TORQUE_BOUND[robot_name])
    )


# -- closed loop -------------------------------------------------------------------------------


def _beyond_reach(robot, controller: Controller, extra: float) -> np.ndarray:
    """A point ``extra`` m beyond the arm's reach along shoulder → tool at home."""
    model = controller.model
    shoulder = model.joint_names[1]
    lower, upper = _limits(model)
    reach = max(
        np.linalg.norm(
            np.array(controller.frame(robot.tool_frame, q).position_in_world)
            - controller.frame(shoulder, q).position_in_world
        )
        for q in np.random.default_rng(0).uniform(lower, upper, size=(1000, model.nv))
    )
    p_shoulder = np.array(controller.frame(shoulder, robot.home_q).position_in_world)
    p_tool = np.array(controller.frame(robot.tool_frame, robot.home_q).position_in_world)
    return p_shoulder + (p_tool - p_shoulder) / np.linalg.norm(p_tool - p_shoulder) * (
        reach + extra
    )


@pytest.mark.parametrize("robot_name", ["arm6", "panda"])
def test_a_target_beyond_reach_settles_with_the_default_stack(robot_name):
    """The README stack sent along a 2 s path to 4 cm beyond reach on MuJoCo: the arm stretches,
    the filter fades the singular direction and the arm comes to rest, its torque within a few
    times the limits. Unfiltered (singular=False), the same run diverges."""
    robot = load(robot_name)
    for singular in (True, False):
        controller, pose = _readme_stack(robot, singular=singular)
        start = np.array(controller.frame(robot.tool_frame, robot.home_q).position_in_world)
        target = _beyond_reach(robot, controller, 0.04)
        pose.set_target(position=MinimumJerk(start, target, duration=2.0, start_time=0.0))
        simulator = registry().simulators.get_obj("mujoco")(robot)
        try:
            if not singular:
                with pytest.raises(DivergenceError):
                    run(controller, simulator, 4.0)
                continue
            log = run(controller, simulator, 4.0)
        finally:
            simulator.close()
        effort = controller.model.effort_limit
        assert np.max(np.abs(log.tau) / effort) < 6.0  # measured 0.96 (arm6), 4.3 (Panda)
        assert np.abs(log.dq[-250:]).max() < 1e-3  # at rest over the last 0.5 s
        assert log.singular_activation["main"][-1].min() < 0.5  # held by the fading direction


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_the_filtered_level_torque_is_bounded_by_its_command(robot_name):
    """``‖τ‖_{A⁻¹} ≤ ‖W f̂‖ / √σ_lo`` for the pose level alone, at singular configurations, near
    them and over the joint range; the unfiltered level breaks it near the singularities."""
    from taskstack.engine import Block, FilteredLevel, solve

    robot = load(robot_name)
    controller, pose = _readme_stack(robot)
    dynamics, model = controller.dynamics, controller.model
    weight = row_scale(dynamics, pose).scale
    singular = singular_configurations(robot_name)
    rng = np.random.default_rng(3)
    states = [
        *singular,
        *(q + s * _line(q, i) for i, q in enumerate(singular) for s in np.geomspace(1e-4, 0.1, 7)),
        *rng.uniform(*_limits(model), size=(50, model.nv)),
    ]
    worst_unfiltered = 0.0
    for q in states:
        dq = rng.uniform(-1.0, 1.0, model.nv) * model.velocity_limit
        _set_target_near(controller, pose, q, rng)
        state = dynamics.compute(q, dq, pose.frames())
        evaluation = pose.evaluate(state, 0.0)
        block = Block(evaluation.jacobian, evaluation.compensated_command)
        bound = np.linalg.norm(weight * block.command) / np.sqrt(AUTO_FILTER.sigma_low)
        for level, filtered in (
            (FilteredLevel([block], AUTO_FILTER, [weight]), True),
            ([block], False),
        ):
            tau = solve(state.mass_matrix, [level]).tau
            size = float(np.sqrt(tau @ state.solve_mass(tau)))
            if filtered:
                assert size <= bound * (1 + 1e-9)
            else:
                worst_unfiltered = max(worst_unfiltered, size / bound)
    assert worst_unfiltered > 1.5  # measured 2.5 (arm6), 17 (UR5, Panda)


@pytest.mark.parametrize("robot_name", ["arm6", "ur5", "panda"])
def test_with_velocity_limits_and_torque_limits_the_arm_stays_within_every_limit(robot_name):
    """The same path to 4 cm beyond reach, with JointVelocityLimits in a top level and the torque
    limits enforced at the controller and at the simulated actuators: no joint exceeds its
    velocity limit (without it: 2–6 times the limit while the arm stretches), no torque its
    effort limit, and the arm comes to rest."""
    from taskstack import JointVelocityLimits

    robot = load(robot_name)
    pose = Pose(robot.tool_frame)
    stack = Stack(
        [
            Level([JointVelocityLimits()], name="limits"),
            Level([pose], name="main"),
            Level([JointPosture()], name="posture"),
        ]
    )
    controller = Controller(robot, stack, torque_limits="enforce")
    start = np.array(controller.frame(robot.tool_frame, robot.home_q).position_in_world)
    target = _beyond_reach(robot, controller, 0.04)
    pose.set_target(position=MinimumJerk(start, target, duration=2.0, start_time=0.0))
    simulator = registry().simulators.get_obj("mujoco")(robot)
    try:
        log = run(controller, simulator, 4.0, saturate=True)
    finally:
        simulator.close()
    model = controller.model
    assert np.max(np.abs(log.dq) / model.velocity_limit) < 1.0  # measured 0.96–0.99
    assert np.all(np.abs(log.tau) <= model.effort_limit * (1 + 1e-9))
    assert np.abs(log.dq[-250:]).max() < 1e-3
