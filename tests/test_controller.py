"""Controller: per-tick records, the task-space law, and closed-loop behaviour on the 6-DOF arm."""

from __future__ import annotations

import math

import numpy as np
import pytest

from taskstack import Controller, Level, Stack
from taskstack.errors import NonFiniteError, TaskError, UnknownNameError
from taskstack.plugins import registry
from taskstack.references import MinimumJerk
from taskstack.robots import load
from taskstack.runner import run
from taskstack.tasks import JointPosture, Orientation, Pose, Position

DT = 0.002


@pytest.fixture(scope="module")
def start(arm6, dynamics):
    """Tool pose at the home configuration."""
    fid = dynamics.model.frame_id("tool0")
    frame = dynamics.compute(arm6.home_q, np.zeros(6), (fid,)).frame(fid)
    return np.array(frame.position_in_world), np.array(frame.rotation_in_world)


def _integrator(robot):
    return registry().simulators.get_obj("integrator")(robot, dt=DT)


def test_record_and_task_space_law(arm6, start):
    """For a feasible stack, J A⁻¹ τ = f̂: each task gets exactly its commanded acceleration."""
    p0, R0 = start
    pose = Pose("tool0", p0 + np.array([0.02, 0.0, -0.01]), R0)
    controller = Controller(arm6, Stack([Level([pose], name="main"), Level([JointPosture()])]))
    q, dq = arm6.home_q + 0.05, np.full(6, 0.3)
    record = controller.compute(q, dq, 0.0)
    assert record.tau.shape == (6,) and np.all(np.isfinite(record.tau))
    assert list(record.tasks) == ["pose:tool0", "posture"]
    assert record.tasks["pose:tool0"].level == "main" and record.tasks["posture"].activation == 1.0
    assert record.engine.levels[0].rank == 6 and record.engine.levels[1].rank == 0
    state = controller.dynamics.compute(q, dq, controller.stack.frames())
    ev = pose.evaluate(state, 0.0)
    ddq = state.solve_mass(record.tau - state.bias - state.gravity)
    np.testing.assert_allclose(ev.jacobian @ ddq + ev.drift, ev.command, atol=1e-9)


def test_scheduled_task_holds_what_it_sees_when_its_ramp_starts(arm6):
    """A task with no target, scheduled for later, is not evaluated before its ramp starts, and
    holds the value it sees then (not at t = 0)."""
    stack = Stack([[JointPosture(arm6.home_q + 0.2)]])
    controller = Controller(arm6, stack)
    late = JointPosture(joints=["base_yaw"], name="late")
    stack.insert(late, into="level0", over=0.1, at=0.5)
    log = run(controller, registry().simulators.get_obj("integrator")(arm6), 0.7)
    record = controller.compute(log.q[-1], log.dq[-1], 0.7)
    assert record.tasks["late"].ramp == 1.0
    first = np.flatnonzero(log.activation["late"] > 0)[0]
    assert 0.5 <= log.time[first] <= 0.5 + 2 * DT
    assert np.isnan(log.error["late"][:first]).all()  # not evaluated while scheduled
    held = log.q[first, 0]
    assert abs(held - arm6.home_q[0]) > 0.15  # the base has moved by then
    np.testing.assert_allclose(log.error["late"][first], 0.0, atol=1e-12)
    np.testing.assert_allclose(record.tasks["late"].error, held - log.q[-1, 0], atol=1e-12)


def test_a_reinserted_task_keeps_its_target_unless_it_is_unset(arm6):
    """Insertion captures only an unset target: removed and inserted again, a task holds what it
    held; after set_target(None) it holds where it enters again."""
    stack = Stack([Level([], name="lock"), Level([JointPosture(arm6.home_q + 0.3)])])
    controller = Controller(arm6, stack)
    lock = JointPosture(joints=["base_yaw"], name="lock")
    q = arm6.home_q.copy()
    stack.insert(lock, "lock", over=0.0)
    controller.compute(q, np.zeros(6), 0.0)
    held = lock.target(controller.state(q), 0.0)
    np.testing.assert_allclose(held, q[:1])
    stack.remove(lock, over=0.0)
    controller.compute(q + 0.2, np.zeros(6), 0.1)
    controller.compute(q + 0.2, np.zeros(6), 0.2)  # gone
    stack.insert(lock, "lock", over=0.0)
    record = controller.compute(q + 0.2, np.zeros(6), 0.3)
    np.testing.assert_allclose(record.tasks["lock"].error, -0.2)  # the old hold
    stack.remove(lock, over=0.0)
    controller.compute(q + 0.2, np.zeros(6), 0.4)
    controller.compute(q + 0.2, np.zeros(6), 0.5)
    lock.set_target(None)
    stack.insert(lock, "lock", over=0.0)
    record = controller.compute(q + 0.2, np.zeros(6), 0.6)
    np.testing.assert_allclose(record.tasks["lock"].error, 0.0, atol=1e-12)  # held anew


def test_a_target_unset_in_a_running_stack_holds_where_the_task_is(arm6):
    posture = JointPosture(arm6.home_q)
    controller = Controller(arm6, Stack([[posture]]))
    q = arm6.home_q + 0.1
    np.testing.assert_allclose(controller.compute(q, np.zeros(6), 0.0).tasks["posture"].error, -0.1)
    posture.set_target(None)
    record = controller.compute(q + 0.05, np.zeros(6), 0.002)
    np.testing.assert_allclose(record.tasks["posture"].error, 0.0, atol=1e-12)  # held there
    np.testing.assert_allclose(posture.target(controller.state(q), 0.004), q + 0.05)


def test_controller_state_sets_targets_from_a_configuration(arm6):
    pose = Pose("tool0")
    controller = Controller(arm6, Stack([[pose], [JointPosture()]]))
    q = arm6.home_q + 0.1
    state = controller.state(q)
    np.testing.assert_array_equal(state.q, q)
    np.testing.assert_array_equal(state.dq, 0)
    assert len(state.frames) == len(controller.model.frame_names)  # every frame
    pose.set_target_from_configuration(state)
    record = controller.compute(arm6.home_q, np.zeros(6), 0.0)
    tool = controller.frame("tool0", q)
    np.testing.assert_allclose(
        record.tasks["pose:tool0"].error[:3],
        tool.position_in_world - controller.frame("tool0", arm6.home_q).position_in_world,
    )


def test_acceleration_error_and_time_checks(arm6, start):
    p0, R0 = start
    pose = Pose("tool0", p0, R0)
    lock = JointPosture(arm6.home_q[:1], joints=["base_yaw"], name="lock")
    controller = Controller(arm6, Stack([[lock], [pose], [JointPosture()]]))
    record = controller.compute(arm6.home_q + 0.1, np.zeros(6), 0.0)
    np.testing.assert_allclose(record.tasks["lock"].acceleration_error, 0.0, atol=1e-9)
    # the pose loses one DOF to the lock: the part it cannot get is reported, with the level's
    # residual equal to its norm
    missing = record.tasks["pose:tool0"].acceleration_error
    assert np.linalg.norm(missing) > 1.0
    assert record.engine.levels[1].residual == pytest.approx(np.linalg.norm(missing))
    with pytest.raises(NonFiniteError, match="time t must be finite"):
        controller.compute(arm6.home_q, np.zeros(6), float("nan"))


def test_unknown_names(arm6):
    with pytest.raises(UnknownNameError, match="'arm6'"):
        Controller("arm7", Stack([[JointPosture()]]))
    with pytest.raises(UnknownNameError, match="'pinocchio'"):
        Controller(arm6, Stack([[JointPosture()]]), dynamics="rbdl")
    with pytest.raises(TaskError, match="must be a Stack"):
        Controller(arm6, [[JointPosture()]])


def test_pose_step_is_critically_damped(arm6, start):
    """Paper gains 400/40: a position step converges like (1 + ωt)e^{−ωt}, ω = 20 rad/s, with no
    overshoot; orientation, held, stays put."""
    p0, R0 = start
    step = np.array([0.05, -0.04, 0.06])
    controller = Controller(arm6, Stack([[Pose("tool0", p0 + step, R0)], [JointPosture()]]))
    log = run(controller, _integrator(arm6), 1.0)
    error = log.error["pose:tool0"]
    progress = 1.0 - error[:, :3] @ step / (step @ step)
    ideal = 1.0 - (1.0 + 20.0 * log.time) * np.exp(-20.0 * log.time)
    assert progress.max() <= 1.0 + 0.02  # overshoot < 2 %
    assert np.abs(progress - ideal).max() < 0.02  # Euler at ω dt = 0.04 and one tick of delay
    off_axis = error[:, :3] - np.outer(1.0 - progress, step)
    assert np.abs(off_axis).max() < 1e-3  # a straight line in task space
    assert np.abs(error[:, 3:]).max() < 2e-4
    assert np.linalg.norm(error[-1]) < 1e-6


def _lock_scenario(arm6, start, lock: str, over: float = 0.3) -> Controller:
    """Tool moves 0.25 m sideways; a base_yaw lock at a top level is off, on, or ramped in at 0.6 s
    and out at 1.2 s over ``over`` s. Every target explicit, so controllers agree state by state."""
    p0, R0 = start
    path = MinimumJerk(p0, p0 + np.array([0.0, 0.25, 0.0]), duration=1.5, start_time=0.2)
    levels = [Level([Pose("tool0", path, R0)], name="main"), Level([JointPosture(arm6.home_q)])]
    lock_task = JointPosture(arm6.home_q[:1], joints=["base_yaw"], name="lock")
    if lock == "on":
        levels.insert(0, Level([lock_task], name="lock"))
    stack = Stack(levels)
    controller = Controller(arm6, stack)
    if lock == "ramp":
        stack.add_level("lock", above="main")
        stack.insert(lock_task, into="lock", over=over, at=0.6)
        stack.remove(lock_task, over=over, at=1.2)
    return controller


@pytest.mark.parametrize("over", [0.3, 0.1])
def test_ramped_insertion_and_removal_keep_torque_continuous(arm6, start, over):
    """Mid-motion, the torque step per tick during a ramp stays within what the ramp's rate
    allows: |Δτ| ≤ max ḣ · dt · |τ*(with) − τ*(without)| + the step without transitions."""
    log = run(_lock_scenario(arm6, start, "ramp", over), _integrator(arm6), 2.2)
    on, off = _lock_scenario(arm6, start, "on"), _lock_scenario(arm6, start, "off")
    span = np.array(
        [
            np.abs(on.compute(q, dq, t).tau - off.compute(q, dq, t).tau).max()
            for q, dq, t in zip(log.q, log.dq, log.time, strict=True)
        ]
    )
    h = np.nan_to_num(log.activation["lock"])  # NaN once the task has left the stack
    assert (
        h[log.time < 0.6].max() == 0.0
        and h[(log.time > 0.6 + over) & (log.time < 1.2)].min() == 1.0
    )
    assert np.isnan(log.activation["lock"][log.time > 1.2 + over + DT]).all()
    steps = log.torque_steps()
    moving = (np.diff(h) != 0) | ((h[1:] > 0) & (h[1:] < 1))
    assert 2 * over / DT - 2 <= moving.sum() <= 2 * over / DT + 2
    baseline = steps[~moving].max()
    allowed = math.pi / (2 * over) * DT * np.maximum(span[1:], span[:-1]) + baseline
    assert np.all(steps[moving] <= allowed[moving])
    assert span.max() > 100.0  # the lock matters: with and without differ by > 100 N·m
    # the tool deviates while locked and rejoins its path after
    deviation = np.linalg.norm(log.error["pose:tool0"][:, :3], axis=1)
    assert deviation[(log.time > 0.9) & (log.time < 1.2)].max() > 0.02
    assert deviation[-1] < 1e-3


def test_abrupt_insertion_jumps(arm6, start):
    """The same lock switched at once (over = 0) jumps by far more than anything the ramped run
    shows: the test above can fail."""
    abrupt = run(_lock_scenario(arm6, start, "ramp", over=0.0), _integrator(arm6), 1.4)
    ramped = run(_lock_scenario(arm6, start, "ramp", over=0.3), _integrator(arm6), 1.4)
    h = np.nan_to_num(abrupt.activation["lock"])
    switched = np.flatnonzero(np.diff(h) != 0)
    assert len(switched) == 2  # on at 0.6 s, off at 1.2 s
    assert abrupt.torque_steps()[switched].min() > 20.0
    assert abrupt.torque_steps()[switched].min() > 20 * ramped.max_torque_step()


@pytest.mark.parametrize("name", sorted(registry().scenarios))
def test_fast_engine_equals_reference_through_every_scenario(name):
    """Closed loop on the integrator with the fast engine; at every 5th tick the reference engine
    computes the torque of the same state and stack: equal to 1e-9 relative, and exact IDVA (a
    work bound of 4096 leaves: self_collision has up to 9 pairs in transition at once)."""
    spec = registry().scenarios.get_obj(name)
    robot = load(spec.robot)
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    context = spec.context(robot, dynamics)
    q0, stack = context.q0, spec.build(context)
    fast = Controller(robot, stack, dynamics=dynamics, max_subsets=4096)
    reference = Controller(robot, stack, dynamics=dynamics, engine="reference", max_subsets=4096)
    sim = registry().simulators.get_obj("integrator")(robot, dt=spec.control_period)
    state = sim.reset(q0)
    worst, compared, transitions = 0.0, 0, 0
    for k in range(round(spec.duration_for() / spec.control_period)):
        record = fast.compute(state.q, state.dq, state.time)
        assert record.engine.approximated == 0
        if k % 5 == 0:
            expected = reference.compute(state.q, state.dq, state.time).tau
            worst = max(
                worst, float(np.abs(record.tau - expected).max() / max(1.0, np.abs(expected).max()))
            )
            compared += 1
            transitions += record.engine.subsets_evaluated > 1
        state = sim.step(record.tau)
    assert compared > 100 and worst <= 1e-9, (name, worst)
    distribution = {p.name: p.distribution for p in registry().plugins}
    own = distribution[registry().scenarios[name].plugin] == "taskstack"  # not a plugin's
    if own and name != "pose_step":  # nothing in transition there
        assert transitions > 0, f"{name}: no tick in transition was compared"


def test_work_bound_in_closed_loop_is_reported():
    """The arm6 collision scenario with a tiny work bound: transitions beyond it are combined by
    the ordered coupling, exact blocks are demoted, and the run says so."""
    from taskstack.metrics import summarize

    spec = registry().scenarios.get_obj("collision")
    robot = load(spec.robot)
    results = {}
    for bound in (4, 4096):
        dynamics = registry().dynamics.get_obj("pinocchio")(robot)
        context = spec.context(robot, dynamics)
        q0, stack = context.q0, spec.build(context)
        controller = Controller(robot, stack, dynamics=dynamics, max_subsets=bound)
        sim = registry().simulators.get_obj("integrator")(robot, dt=spec.control_period)
        log = run(controller, sim, spec.duration_for(), control_period=spec.control_period, q0=q0)
        results[bound] = (log, summarize(log, controller.model))
    bounded, exact = results[4][1], results[4096][1]
    assert exact.approximated_ticks == 0 and bounded.approximated_ticks > 0
    log = results[4][0]
    assert log.approximated.shape == log.time.shape and log.approximated.max() > 0
    assert np.all(np.isfinite(log.tau))


def test_demotion_changes_the_torque_continuously_in_time():
    """Two joints in their limit buffers at a fixed state (fixed h), bound 4: both exact (2^2 = 4
    leaves). Three more limits are inserted at once (a one-tick ramp) and enter chained (4 + 3 =
    7 leaves): the plan demotes the exact blocks one at a time over demotion_time; the torque
    moves continuously from the first roles' value to the last ones'."""
    from taskstack.engine import DEFAULT_DEMOTION_TIME
    from taskstack.tasks import JointLimits, Orientation

    robot = load("panda")
    q = np.array(robot.home_q)
    names = Controller(robot, Stack([[JointPosture()]])).model.joint_names
    upper = {name: float(q[i] + 0.05 + 0.013 * i) for i, name in enumerate(names)}  # in buffer
    first = {names[i]: upper[names[i]] for i in (0, 2)}
    # (With joints 0, 1 first and 2, 3, 4 later the couplings happen to give the same torque at
    # this state; these do not.)
    later = {names[i]: upper[names[i]] for i in (1, 3, 5)}
    stack = Stack(
        [
            Level([JointLimits(upper=first, buffer=0.15, name="limits a")], name="limits"),
            Level([Orientation(robot.tool_frame)], name="orientation"),
            Level([Position(robot.tool_frame)], name="position"),
            Level([JointPosture()], name="posture"),
        ]
    )
    controller = Controller(robot, stack, max_subsets=4)
    dq = np.zeros(len(q))
    dt = 0.002
    assert controller.compute(q, dq, 0.0).engine.subsets_evaluated == 4
    later_limits = JointLimits(upper=later, buffer=0.15, name="limits b")
    stack.insert(later_limits, "limits", over=dt / 2, at=dt)  # fully in from t = 2 dt
    controller.compute(q, dq, dt)
    taus, demoting = [], []
    for k in range(2, 200):
        record = controller.compute(q, dq, k * dt)
        assert record.engine.transitioning == 5 and record.engine.subsets_evaluated <= 7
        taus.append(record.tau)
        demoting.append(controller.transition_plan.demoting is not None)
    taus = np.array(taus)
    assert demoting[0] and not demoting[-1]  # demotions start at once and end
    total = np.abs(taus[-1] - taus[0]).max()
    assert total > 1e-3  # the coupling did change the torque
    steps = np.abs(np.diff(taus, axis=0)).max(axis=1)
    # Two blends of demotion_time each, a cosine step: no step near a jump of the total change.
    assert steps.max() <= 2.0 * total * (np.pi / 2) * dt / DEFAULT_DEMOTION_TIME
    # All five chained: m + 1 = 6 leaves, the least a coupling exact at the vertices of the h-cube
    # can cost (the bound, 4, is below it: the plan goes as far as it can).
    plan = controller.transition_plan
    assert plan.exact == frozenset() and plan.cost() == 6


def test_time_must_not_go_backwards_within_a_run(arm6):
    from taskstack.errors import TimeError

    controller = Controller(arm6, Stack([[JointPosture()]]))
    q, dq = np.array(arm6.home_q), np.zeros(6)
    controller.compute(q, dq, 0.1)
    controller.compute(q, dq, 0.1)  # the same time again is allowed (a repeated tick)
    with pytest.raises(TimeError, match=r"time went backwards: t = 0.05 s after a tick at 0.1 s"):
        controller.compute(q, dq, 0.05)
    controller.reset()  # a new run
    controller.compute(q, dq, 0.0)


def test_a_tick_with_no_active_task_warns_once(arm6):
    from taskstack.errors import EmptyStackWarning

    stack = Stack([[JointPosture()]])
    controller = Controller(arm6, stack)
    stack.remove("posture", over=0.01, at=0.0)
    q, dq = np.array(arm6.home_q), np.zeros(6)
    with pytest.warns(EmptyStackWarning, match="no task is active at t = 0.02 s"):
        record = controller.compute(q, dq, 0.02)
    np.testing.assert_array_equal(record.tau, 0.0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # only once per controller
        controller.compute(q, dq, 0.03)


def test_joints_beyond_their_velocity_limit_are_named_and_warned_once_per_run(arm6):
    import warnings

    from taskstack.errors import VelocityLimitWarning

    controller = Controller(arm6, Stack([[JointPosture()]]))
    q = np.array(arm6.home_q)
    limit = controller.model.velocity_limit
    assert controller.compute(q, 0.99 * limit, 0.0).over_velocity == ()
    fast = 0.5 * limit
    fast[[1, 4]] = [1e3, -2.0 * limit[4]]
    with pytest.warns(VelocityLimitWarning, match=r"joint 'shoulder_pitch' moves at 1000 rad/s"):
        record = controller.compute(q, fast, 0.01)
    assert record.over_velocity == ("shoulder_pitch", "wrist_pitch")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per run
        assert controller.compute(q, fast, 0.02).over_velocity == record.over_velocity
    controller.reset()
    with pytest.warns(VelocityLimitWarning):
        controller.compute(q, fast, 0.0)


def _move_scenario(
    arm6, start, over: float = 0.3, *, lock_at: str = "low", order=("top", "main", "low")
) -> Controller:
    """Level "main" drives base_yaw and shoulder_pitch along a path (0.4 and 0.2 rad in 1.5 s); a
    lock of base_yaw (at home) and wrist_pitch (0.3 rad off) sits in level ``lock_at``: "low",
    below main (it then holds only the wrist: the base is main's), or "top", above it (it holds
    the base against main's path). Joint-space tasks: the hierarchy is exact, nothing singular."""
    home = arm6.home_q
    path = MinimumJerk(home[:2], home[:2] + np.array([0.4, 0.2]), duration=1.5, start_time=0.2)
    main = JointPosture(path, joints=["base_yaw", "shoulder_pitch"], name="main")
    lock = JointPosture(home[[0, 4]] + [0.0, 0.3], joints=["base_yaw", "wrist_pitch"], name="lock")
    levels = {name: Level([lock] if name == lock_at else [], name=name) for name in ("top", "low")}
    levels["main"] = Level([main], name="main")
    posture = Level([JointPosture(home)], name="posture")
    return Controller(arm6, Stack([levels[name] for name in order] + [posture]))


def _step_at(log, t: float) -> float:
    """The largest torque step between ticks within one tick of ``t``, N·m."""
    near = np.abs(log.time[1:] - t) <= 1.5 * DT
    return float(log.torque_steps()[near].max())


def _vertex_torques(controller, q, dq, t) -> dict[tuple[bool, bool], np.ndarray]:
    """τ* of the plain hierarchy with the lock at the top, below the pose, in both or neither
    (keys (top, low)), from the tasks' own evaluations at (q, q̇, t)."""
    from taskstack import engine_reference
    from taskstack.engine import Block

    stack = controller.stack
    state = controller.dynamics.compute(q, dq, stack.frames())
    ev = {task.name: task.evaluate(state, t) for task in stack.tasks}

    def block(name, label=None):
        return Block(ev[name].jacobian, ev[name].compensated_command, 1.0, label or name)

    out = {}
    for top in (False, True):
        for low in (False, True):
            levels = [
                [block("lock")] if top else [],
                [block("main")],
                [block("lock", "lock@low")] if low else [],
                [block("posture")],
            ]
            out[top, low] = engine_reference.solve(state.mass, levels).tau
    return out


def test_moving_a_task_is_two_idva_transitions_exact_and_continuous(arm6, start):
    """stack.move: at every tick the torque is the bilinear blend of the four plain hierarchies
    (the lock above the pose, below it, both, neither) by the two copies' activations (the IDVA
    closed form); the torque steps stay within what the ramps' rates allow, far below the jump
    of an abrupt move; after the move the torque is exactly that of the lock inserted on top."""
    over = 0.3
    controller = _move_scenario(arm6, start, over)
    controller.stack.move("lock", to="top", over=over, at=0.6)
    log = run(controller, _integrator(arm6), 1.4)
    check = _move_scenario(arm6, start, over)  # the same move, replayed state by state
    check.stack.move("lock", to="top", over=over, at=0.6)
    on_top = _move_scenario(arm6, start, lock_at="top")  # where the move ends
    worst_blend = worst_end = 0.0
    spans, vertex_log = [], []
    for q, dq, t in zip(log.q, log.dq, log.time, strict=True):
        record = check.compute(q, dq, t)
        if t > 0.6 + over + 2 * DT:
            worst_end = max(worst_end, np.abs(record.tau - on_top.compute(q, dq, t).tau).max())
        vertices = _vertex_torques(check, q, dq, t)
        vertex_log.append(vertices)
        lock = record.tasks["lock"]  # the task in its current level; "lock@low": its old copy
        b = lock.activation if lock.level == "top" else 0.0
        old = record.tasks.get("lock@low")  # gone once the move is over
        a = lock.activation if lock.level == "low" else 0.0 if old is None else old.activation
        blend = sum(
            (b if top else 1 - b) * (a if low else 1 - a) * tau
            for (top, low), tau in vertices.items()
        )
        worst_blend = max(worst_blend, float(np.abs(record.tau - blend).max()))
        spans.append(max(np.abs(u - v).max() for u in vertices.values() for v in vertices.values()))
    assert worst_blend < 1e-8
    h = np.nan_to_num(log.activation["lock"])
    leaving = np.nan_to_num(log.activation["lock@low"])
    during = (log.time > 0.6) & (log.time < 0.6 + over)
    np.testing.assert_allclose((h + leaving)[during], 1.0, atol=1e-12)  # 1 − h out, h in
    assert np.isnan(log.activation["lock@low"][log.time > 0.6 + over + DT]).all()  # gone
    steps = log.torque_steps()
    moving = during[1:] | during[:-1]
    span = np.array(spans)
    allowed = math.pi / (2 * over) * DT * 2 * np.maximum(span[1:], span[:-1]) + steps[~moving].max()
    assert np.all(steps[moving] <= allowed[moving])
    low = [np.abs(v[False, True] - v[False, False]).max() for v in vertex_log]
    assert span.max() > 50.0 and max(low) > 1.0  # the lock's place matters, and so does the copy
    # left below (it acts in the position's null space)
    abrupt = _move_scenario(arm6, start)
    abrupt.stack.move("lock", to="top", over=0.0, at=0.6)
    jump = _step_at(run(abrupt, _integrator(arm6), 0.7), 0.6)
    assert jump > 5.0 and jump > 10 * steps[moving].max()
    assert worst_end < 1e-9  # the end state: exactly the lock inserted on top
    assert [lv.name for lv in check.stack.levels] == ["top", "main", "low", "posture"]
    assert check.stack.level_of("lock").name == "top" and log.levels["lock"] == "top"


def test_swapping_two_levels_is_continuous_and_ends_exactly_swapped(arm6, start):
    over = 0.3
    controller = _move_scenario(arm6, start, over, lock_at="top")
    controller.stack.swap("top", "main", over=over, at=0.6)
    log = run(controller, _integrator(arm6), 1.4)
    names = [lv.name for lv in controller.stack.levels]
    assert names == ["main", "top", "low", "posture"]  # the temporary levels are gone
    assert {"lock@top", "main@main"} <= set(log.task_names)
    abrupt = _move_scenario(arm6, start, lock_at="top")
    abrupt.stack.swap("top", "main", over=0.0, at=0.6)
    jump = _step_at(run(abrupt, _integrator(arm6), 0.7), 0.6)
    during = (log.time[1:] > 0.6 - DT) & (log.time[1:] < 0.6 + over + 2 * DT)
    assert jump > 5.0 and jump > 10 * log.torque_steps()[during].max()
    swapped = _move_scenario(arm6, start, lock_at="top", order=("main", "top", "low"))
    replay = _move_scenario(arm6, start, over, lock_at="top")
    replay.stack.swap("top", "main", over=over, at=0.6)
    worst = 0.0
    for q, dq, t in zip(log.q, log.dq, log.time, strict=True):
        tau = replay.compute(q, dq, t).tau
        if t > 0.6 + over + 2 * DT:
            worst = max(worst, np.abs(tau - swapped.compute(q, dq, t).tau).max())
    assert worst < 1e-9


def test_after_a_move_the_filters_are_those_of_the_stack_built_that_way(arm6):
    """The automatic filter's scales are measured in the null space of the steady tasks above:
    after a move they are measured again, so the torque equals that of the stack built with the
    task there, at any configuration (the filters fading or not)."""
    def stack(orientation_on_top: bool):
        ori, pos = Orientation("tool0", np.eye(3)), Position("tool0", [0.3, 0.1, 0.5])
        top = Level([ori] if orientation_on_top else [], name="top")
        low = Level([] if orientation_on_top else [ori], name="low")
        return Stack([top, Level([pos], name="main"), low, Level([JointPosture(arm6.home_q)])])

    moved = Controller(arm6, stack(False))
    moved.stack.move("orientation:tool0", to="top", over=0.0)
    moved.compute(arm6.home_q, np.zeros(6), 0.0)
    built = Controller(arm6, stack(True))
    rng = np.random.default_rng(0)
    for k in range(20):
        q = rng.uniform(-2.0, 2.0, size=6)
        t = 0.01 * (k + 1)
        np.testing.assert_allclose(
            moved.compute(q, np.zeros(6), t).tau, built.compute(q, np.zeros(6), t).tau,
            rtol=1e-9, atol=1e-8,
        )  # fmt: skip
