"""Property tests (hypothesis): for random SPD mass matrices, random levels and activations, the
engine's torque is finite, affine in each transitioning block's h (exact IDVA), equal to the
strict hierarchy at the vertices of the h-cube, and equal to the reference engine; the torque
limits keep every limit and change nothing that fits."""

from __future__ import annotations

import functools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taskstack import engine_reference
from taskstack.engine import Block, hierarchy, solve
from taskstack.saturation import TorqueLimits

SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


@st.composite
def stacks(draw: st.DrawFn) -> tuple[np.ndarray, list[list[Block]]]:
    """(A, levels): n in 2..7, 1..4 levels of 1..3 blocks of 1..3 rows, activations in [0, 1]
    with exact 0 and 1 likely, commands up to 10."""
    n = draw(st.integers(2, 7))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n))
    A = X @ X.T + draw(st.floats(0.05, 5.0)) * np.eye(n)
    h_values = st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 1.0))
    levels = []
    for k in range(draw(st.integers(1, 4))):
        level = []
        for i in range(draw(st.integers(1, 3))):
            m = draw(st.integers(1, 3))
            level.append(
                Block(
                    rng.normal(size=(m, n)), rng.normal(size=m) * 10.0, draw(h_values), f"{k}.{i}"
                )
            )
        levels.append(level)
    return A, levels


def _with(levels: list[list[Block]], name: str, h: float) -> list[list[Block]]:
    return [
        [Block(b.jacobian, b.command, h if b.name == name else b.activation, b.name) for b in lv]
        for lv in levels
    ]


def _scale(tau: np.ndarray) -> float:
    return max(1.0, float(np.abs(tau).max()))


@SETTINGS
@given(stacks())
def test_torque_is_finite_and_the_reference_torque(stack):
    A, levels = stack
    fast = solve(A, levels, max_subsets=4096)
    assert np.all(np.isfinite(fast.tau)) and fast.approximated == 0
    reference = engine_reference.solve(A, levels)
    assert np.abs(fast.tau - reference.tau).max() <= 1e-8 * _scale(reference.tau)


@SETTINGS
@given(stacks(), st.data())
def test_torque_is_affine_in_each_activation(stack, data):
    """τ(h) along one block's h, the others fixed: three points on a line (exact IDVA is
    multilinear in the activations)."""
    A, levels = stack
    blocks = [b for lv in levels for b in lv]
    name = data.draw(st.sampled_from([b.name for b in blocks]))
    a, b = sorted(data.draw(st.tuples(st.floats(0.01, 0.99), st.floats(0.01, 0.99))))
    if b - a < 0.05:
        b = min(0.99, a + 0.05)
    taus = [solve(A, _with(levels, name, h), max_subsets=4096).tau for h in (a, (a + b) / 2, b)]
    assert np.abs(taus[1] - 0.5 * (taus[0] + taus[2])).max() <= 1e-7 * _scale(taus[1])


@SETTINGS
@given(stacks(), st.data())
def test_vertices_of_the_h_cube_are_the_strict_hierarchy(stack, data):
    """Every activation at 0 or 1: the torque is the ordinary hierarchy of the blocks at 1."""
    A, levels = stack
    vertex = [
        [Block(b.jacobian, b.command, float(data.draw(st.booleans())), b.name) for b in lv]
        for lv in levels
    ]
    tau = solve(A, vertex).tau
    strict = hierarchy(A, vertex).tau
    assert np.abs(tau - strict).max() <= 1e-9 * _scale(strict)


@SETTINGS
@given(
    st.integers(1, 5),
    st.integers(1, 7),
    st.integers(0, 2**32 - 1),
    st.floats(0.1, 20.0),
)
def test_limits_are_kept_and_what_fits_is_unchanged(count, n, seed, spread):
    rng = np.random.default_rng(seed)
    parts = rng.normal(size=(count, n)) * spread
    limit = np.abs(rng.normal(size=n)) * 5.0 + 0.1
    limits = TorqueLimits(tuple(f"j{i}" for i in range(n)), limit)
    out = limits.enforce(parts)
    assert np.all(np.abs(out.tau) <= limit * (1 + 1e-12))
    assert all(0.0 <= s <= 1.0 for s in out.scale)
    total = parts.sum(axis=0)
    if np.all(np.abs(total) <= limit):
        np.testing.assert_array_equal(out.tau, total)
    else:
        np.testing.assert_allclose(out.tau, np.array(out.scale) @ parts, atol=1e-9)


# -- random states of the shipped robots, default stacks ------------------------------------------

#: The stated bound (docs/safety.md, tests/test_singularity.py): max |τ_i| / effort_i, README stack;
#: with the first joint locked above the pose (the ramped_lock stack at full lock). Measured maxima
#: over 600 states: 5.0, 27.8, 11.0 and 25.3, 418, 22.7: at |q̇| near the velocity limits the PD
#: law's damping alone asks for decelerations of thousands of m/s² (gains 400 / 40).
TORQUE_BOUND = {"arm6": 8.0, "ur5": 40.0, "panda": 15.0}
TORQUE_BOUND_LOCKED = {"arm6": 40.0, "ur5": 600.0, "panda": 35.0}


@functools.cache
def _default_controller(robot_name: str, lock: bool):
    """The README stack (pose + posture), or the ramped_lock scenario's with its lock fully on."""
    from taskstack import Controller, JointPosture, Level, Pose, Stack
    from taskstack.robots import load

    robot = load(robot_name)
    pose = Pose(robot.tool_frame)
    stack = Stack([Level([pose], name="main"), Level([JointPosture()], name="posture")])
    controller = Controller(robot, stack)
    if lock:  # holds the first joint where it is, at full activation
        first = controller.model.joint_names[0]
        stack.add_level(Level([JointPosture(joints=[first], name="lock")]), above="main")
    return controller, pose


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    robot_name=st.sampled_from(sorted(TORQUE_BOUND)),
    lock=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
    speed=st.floats(0.0, 1.0),
    reach=st.floats(0.0, 1.0),
)
def test_default_stacks_keep_the_stated_torque_bound(robot_name, lock, seed, speed, reach):
    """Anywhere in the joint range, |q̇| up to the velocity limits, targets up to 0.1 m and 0.3 rad
    away (out of reach where the arm is stretched): τ finite and within the stated bound."""
    controller, pose = _default_controller(robot_name, lock)
    model = controller.model
    rng = np.random.default_rng(seed)
    lower = np.where(np.isfinite(model.position_lower), model.position_lower, -np.pi)
    upper = np.where(np.isfinite(model.position_upper), model.position_upper, np.pi)
    q = rng.uniform(lower, upper)
    dq = speed * rng.uniform(-1.0, 1.0, model.nv) * model.velocity_limit
    frame = controller.frame(pose.frame, q)
    offset, axis = rng.normal(size=3), rng.normal(size=3)
    angle = 0.3 * reach
    c, s = np.cos(angle), np.sin(angle)
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    turn = np.eye(3) + s * K + (1 - c) * K @ K
    pose.set_target(
        position=np.array(frame.position_in_world) + 0.1 * reach * offset / np.linalg.norm(offset),
        rotation=turn @ np.array(frame.rotation_in_world),
    )
    controller.reset()
    tau = controller.compute(q, dq, 0.0).tau
    assert np.all(np.isfinite(tau))
    bound = (TORQUE_BOUND_LOCKED if lock else TORQUE_BOUND)[robot_name]
    assert np.max(np.abs(tau) / model.effort_limit) <= bound
