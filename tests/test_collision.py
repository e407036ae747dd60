"""Collision avoidance (spec §7): distances and witnesses against closed forms, J_d and drift
against finite differences on arm6, UR5 and Panda, the broad phase, errors, and the closed loop."""

from __future__ import annotations

import coal
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskstack import Controller
from taskstack.collision import (
    Box,
    Capsule,
    CollisionModel,
    ConvexHull,
    FarPair,
    Obstacle,
    PairDistance,
    RobotBody,
    Sphere,
    robot_geometry,
)
from taskstack.errors import TaskError, UnknownFrameError, ValueRangeError
from taskstack.plugins import registry
from taskstack.scenarios import Scenario, ScenarioContext, run_scenario
from taskstack.scenarios.collision import (
    OBSTACLE_RADIUS,
    TOOL_RADIUS,
    collision_stack,
    obstacle_for,
)
from taskstack.stack import Level, Stack
from taskstack.tasks import CollisionAvoidance, JointPosture

EPS = 1e-6


def _dynamics(robot: str):
    description = registry().robots.get_obj(robot)
    return description, registry().dynamics.get_obj("pinocchio")(description)


def _segment_point(point, centre, axis, length):
    """Closest point to ``point`` on the segment ``centre ± axis length/2``."""
    s = np.clip(axis @ (point - centre), -length / 2, length / 2)
    return centre + s * axis


# -- closed forms -------------------------------------------------------------------------------
def test_capsule_convention_matches_coal():
    """Capsule(radius, length): a segment of that length along local z (coal's lz; halfLength is
    half of it): the brief's 0.35 m case, and the end cap when the sphere is beyond the segment."""
    assert coal.Capsule(0.05, 0.3).halfLength == pytest.approx(0.15)
    _, dynamics = _dynamics("arm6")
    model = dynamics.model
    body = RobotBody("ball", "base_link", Sphere(0.1), np.array([0.0, 0.0, 1.0]))
    side = Obstacle("side", Capsule(0.05, 0.3), np.array([0.5, 0.0, 1.0]))
    above = Obstacle("above", Capsule(0.05, 0.3), np.array([0.0, 0.0, 1.5]))
    collision = CollisionModel(model, [body], [side, above])
    state = dynamics.compute(np.zeros(6), np.zeros(6), collision.frames())
    at_side, at_top = collision.evaluate(state)
    assert at_side.distance == pytest.approx(0.35, abs=1e-12)
    np.testing.assert_allclose(at_side.point_on_body_in_world, [0.1, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(at_side.point_on_other_in_world, [0.45, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(at_side.normal_in_world, [1.0, 0.0, 0.0], atol=1e-12)
    assert at_top.distance == pytest.approx(0.5 - 0.15 - 0.05 - 0.1, abs=1e-12)  # the end cap
    np.testing.assert_allclose(at_top.point_on_other_in_world, [0.0, 0.0, 1.3], atol=1e-12)


@pytest.mark.parametrize("gap", [0.17, -0.03])  # apart, and in penetration
def test_sphere_sphere_and_sphere_capsule_closed_forms(gap):
    """d, p1, p2 and n of a moving sphere against a sphere and a tilted capsule, with the
    relation p2 = p1 + d n, in the open and in penetration (coal's signed distance)."""
    description, dynamics = _dynamics("arm6")
    model = dynamics.model
    rng = np.random.default_rng(3)
    q = description.home_q + rng.uniform(-0.3, 0.3, 6)
    tool = dynamics.compute(q, np.zeros(6), (model.frame_id("tool0"),)).frame(
        model.frame_id("tool0")
    )
    offset = np.array([0.01, -0.02, 0.03])
    centre = tool.position_in_world + tool.rotation_in_world @ offset
    r1, r2, rc = 0.05, 0.08, 0.03
    direction = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    ball_centre = centre + (r1 + r2 + gap) * direction
    axis = Rotation.from_rotvec([0.4, 0.9, -0.2]).as_matrix()[:, 2]
    normal_to_axis = np.cross(axis, [1.0, 0.0, 0.0])
    normal_to_axis /= np.linalg.norm(normal_to_axis)
    rod_centre = centre + (r1 + rc + gap) * normal_to_axis + 0.07 * axis  # inside the segment
    bodies = [RobotBody("tip", "tool0", Sphere(r1), offset)]
    obstacles = [
        Obstacle("ball", Sphere(r2), ball_centre),
        Obstacle(
            "rod", Capsule(rc, 0.4), rod_centre, Rotation.from_rotvec([0.4, 0.9, -0.2]).as_matrix()
        ),
    ]
    collision = CollisionModel(model, bodies, obstacles)
    ball, rod = collision.evaluate(dynamics.compute(q, np.zeros(6), collision.frames()))
    assert [ball.name, rod.name] == ["tip~ball", "tip~rod"]
    for pair, other, radius in ((ball, ball_centre, r2), (rod, None, rc)):
        closest = other if other is not None else _segment_point(centre, rod_centre, axis, 0.4)
        u = (closest - centre) / np.linalg.norm(closest - centre)
        expected = np.linalg.norm(closest - centre) - r1 - radius
        assert expected == pytest.approx(gap, abs=1e-12)
        assert pair.distance == pytest.approx(expected, abs=1e-9)
        np.testing.assert_allclose(pair.normal_in_world, u, atol=1e-9)
        np.testing.assert_allclose(pair.point_on_body_in_world, centre + r1 * u, atol=1e-9)
        np.testing.assert_allclose(pair.point_on_other_in_world, closest - radius * u, atol=1e-9)
        np.testing.assert_allclose(
            pair.point_on_other_in_world,
            pair.point_on_body_in_world + pair.distance * pair.normal_in_world,
            atol=1e-9,
        )


# -- derivatives by finite differences ----------------------------------------------------------
def _scene(robot: str, smoothing: float = 0.0):
    """A sphere on the last frame and a tilted capsule on a middle one, against a sphere, a capsule
    and a box around where the tool starts, plus the self pair: every witness kind at once (the
    capsule's pairs with the capsule and the box smoothed by ``smoothing``)."""
    description, dynamics = _dynamics(robot)
    model = dynamics.model
    last, middle = model.frame_names[-1], model.frame_names[len(model.frame_names) // 2]
    tilt = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    bodies = [
        RobotBody("tip", last, Sphere(0.05), np.array([0.01, 0.02, 0.03])),
        RobotBody("arm", middle, Capsule(0.04, 0.2), np.array([0.0, 0.05, 0.1]), tilt),
    ]
    fid = model.frame_id(last)
    tool = dynamics.compute(description.home_q, np.zeros(model.nv), (fid,)).frame(fid)
    p = tool.position_in_world
    rod_axes = Rotation.from_rotvec([1.0, 0.0, 0.2]).as_matrix()
    box_axes = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    obstacles = [
        Obstacle("ball", Sphere(0.1), p + np.array([0.2, 0.1, 0.0])),
        Obstacle("rod", Capsule(0.03, 0.4), p + np.array([0.0, 0.25, 0.1]), rod_axes),
        Obstacle("box", Box((0.2, 0.3, 0.1)), p + np.array([0.1, -0.1, -0.25]), box_axes),
    ]
    return (
        description,
        dynamics,
        CollisionModel(model, bodies, obstacles, [("tip", "arm")], smoothing=smoothing),
    )


def _fd_errors(dynamics, collision, q, dq, rng):
    """Per pair: |J v − FD(d)|, |drift − FD(J) q̇|, |ḋ − J q̇| for a random v."""
    frames = collision.frames()

    def at(qq):
        return collision.evaluate(dynamics.compute(qq, dq, frames))

    v = rng.normal(size=len(q))
    base, plus, minus = at(q), at(q + EPS * v), at(q - EPS * v)
    ahead, behind = at(q + EPS * dq), at(q - EPS * dq)
    out = {}
    for b, p, m, a, c in zip(base, plus, minus, ahead, behind, strict=True):
        jac = abs((b.jacobian @ v)[0] - (p.distance - m.distance) / (2 * EPS))
        drift = abs(b.drift - ((a.jacobian - c.jacobian) / (2 * EPS) @ dq)[0])
        rate = abs(b.rate - (b.jacobian @ dq)[0])
        out[b.name] = (jac, drift, rate, b.distance)
    return out


@pytest.mark.parametrize("smoothing", [0.0, 1e-3])
@pytest.mark.parametrize("robot", ["arm6", "ur5", "panda"])
def test_jacobian_and_drift_against_finite_differences(robot, smoothing):
    """Robot sphere and capsule against obstacle sphere, capsule and box, and a self pair; states
    in penetration and apart; exact and smoothed. Measured: J and drift errors ≤ ~2e-9 (FD noise
    at ε = 1e-6)."""
    description, dynamics, collision = _scene(robot, smoothing)
    rng = np.random.default_rng(7)
    worst = {name: [0.0, 0.0, 0.0] for name in collision.pair_names}
    distances = []
    for _ in range(6):
        q = description.home_q + rng.uniform(-0.3, 0.3, len(description.home_q))
        dq = rng.uniform(-1.0, 1.0, len(q))
        for name, (jac, drift, rate, d) in _fd_errors(dynamics, collision, q, dq, rng).items():
            worst[name] = [max(w, e) for w, e in zip(worst[name], (jac, drift, rate), strict=True)]
            distances.append(d)
    for name, (jac, drift, rate) in worst.items():
        assert jac < 1e-7 and drift < 1e-7 and rate < 1e-12, (name, jac, drift, rate)
    assert min(distances) < 0.0 < max(distances)  # penetration and separation were both checked


@pytest.mark.parametrize(
    "local_centre, free",
    [([0.0, 0.0, 0.2], "face"), ([0.15, 0.0, 0.15], "edge"), ([0.15, 0.14, 0.16], "vertex")],
)
def test_drift_on_box_faces_edges_and_vertices(local_centre, free):
    """The tool sphere over a tilted box's face, beside an edge and off a vertex (two, one and no
    free witness coordinates), and a capsule whose axis passes an edge: J and drift against FD,
    and the naive drift nᵀ(γ(p2) − γ(p1)) of the witness points is measurably wrong."""
    description, dynamics = _dynamics("arm6")
    model = dynamics.model
    q = description.home_q
    fid = model.frame_id("tool0")
    tool = dynamics.compute(q, np.zeros(6), (fid,)).frame(fid)
    rotation = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix()
    box_centre = tool.position_in_world - rotation @ np.array(local_centre)
    bodies = [
        RobotBody("tip", "tool0", Sphere(0.03)),
        RobotBody("wrist", "link5", Capsule(0.03, 0.3), rotation_in_frame=np.eye(3)),
    ]
    collision = CollisionModel(
        model, bodies, [Obstacle("box", Box((0.2, 0.2, 0.2)), box_centre, rotation)]
    )
    rng = np.random.default_rng(11)
    dq = rng.uniform(-1.0, 1.0, 6)
    errors = _fd_errors(dynamics, collision, q, dq, rng)
    for name, (jac, drift, _, _) in errors.items():
        assert jac < 1e-7 and drift < 1e-7, (free, name, jac, drift)
    # the naive drift: the witness points' accelerations as body points, no normal rotation
    state = dynamics.compute(q, dq, collision.frames())
    pair = collision.evaluate(state)[0]
    offset = pair.point_on_body_in_world - tool.position_in_world
    omega, gamma = state.frame(fid).velocity_in_world[3:], state.frame(fid).drift_in_world
    naive = -pair.normal_in_world @ (
        gamma[:3] + np.cross(gamma[3:], offset) + np.cross(omega, np.cross(omega, offset))
    )
    assert abs(naive - pair.drift) > 1e-3, (free, naive, pair.drift)


def test_capsule_against_a_box_in_penetration():
    """A capsule (coal's GJK/EPA pair) sunk into tilted boxes, its core partly inside them
    (ρ < 0): J and drift against FD (measured ≤ 3e-10)."""
    description, dynamics = _dynamics("arm6")
    model = dynamics.model
    fid = model.frame_id("link5")
    rng = np.random.default_rng(2)
    distances = []
    for _ in range(4):
        q = description.home_q + rng.uniform(-0.2, 0.2, 6)
        dq = rng.uniform(-1.0, 1.0, 6)
        centre = dynamics.compute(q, np.zeros(6), (fid,)).frame(fid).position_in_world
        axes = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        below = np.array([0.0, 0.0, -0.1 - rng.uniform(-0.02, 0.05)])
        box = Obstacle("box", Box((0.2, 0.2, 0.2)), centre + axes @ below, axes)
        tilt = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        body = RobotBody("wrist", "link5", Capsule(0.03, 0.3), rotation_in_frame=tilt)
        collision = CollisionModel(model, [body], [box], smoothing=0.0)
        jac, drift, _, d = _fd_errors(dynamics, collision, q, dq, rng)["wrist~box"]
        assert jac < 1e-7 and drift < 1e-7, (d, jac, drift)
        distances.append(d)
    assert max(distances) < 0.0 and min(distances) < -0.03  # core inside the box: d < −r


# -- broad phase --------------------------------------------------------------------------------
def test_far_pairs_get_no_derivatives_and_are_absent(monkeypatch, arm6, dynamics):
    """A pair farther apart than the margin gets its distance but no J_d or drift; its block has
    h = 0, J = 0, no error; τ is exactly that of the stack without the group."""
    import taskstack.collision.model as collision_model

    derived = []
    original = collision_model.CollisionModel._derivatives

    def counting(self, state, near, origins, axes, margin):
        derived.extend(self.pair_names[k] for k in near)
        return original(self, state, near, origins, axes, margin)

    monkeypatch.setattr(collision_model.CollisionModel, "_derivatives", counting)
    far = Obstacle("far", Sphere(0.1), np.array([5.0, 5.0, 5.0]))
    fid = dynamics.model.frame_id("tool0")
    near_centre = dynamics.compute(arm6.home_q, np.zeros(6), (fid,)).frame(fid).position_in_world
    near = Obstacle("near", Sphere(0.05), near_centre + np.array([0.0, 0.0, -0.15]))
    task = CollisionAvoidance([RobotBody("tip", "tool0", Sphere(0.04))], [far, near])
    task.bind(dynamics.model)
    state = dynamics.compute(arm6.home_q, np.zeros(6), task.frames())
    parts = dict(task.evaluate_parts(state, 0.0))
    assert derived == ["tip~near"]
    far_part = parts["collision:tip~far"]
    assert far_part.activation == 0.0 and far_part.error is None
    np.testing.assert_array_equal(far_part.jacobian, np.zeros((1, 6)))
    pairs = task.collision_model.evaluate(state, task.margin)
    assert isinstance(pairs[0], FarPair) and isinstance(pairs[1], PairDistance)
    expected = np.linalg.norm(near_centre - [5.0, 5.0, 5.0]) - 0.14
    assert pairs[0].distance == pytest.approx(expected, abs=1e-9)
    np.testing.assert_allclose(far_part.x, [expected], atol=1e-9)  # logged
    # in a controller: only the far obstacle → the group is exactly absent
    alone = CollisionAvoidance([RobotBody("tip", "tool0", Sphere(0.04))], [far])
    posture = arm6.home_q + 0.1
    with_group = Controller(arm6, Stack([Level([alone]), [JointPosture(posture)]]))
    without = Controller(arm6, Stack([[JointPosture(posture)]]))
    derived.clear()
    record = with_group.compute(arm6.home_q, np.zeros(6), 0.0)
    np.testing.assert_array_equal(record.tau, without.compute(arm6.home_q, np.zeros(6), 0.0).tau)
    assert derived == [] and record.tasks["collision:tip~far"].activation == 0.0


def test_activation_command_and_logs_at_a_known_distance(arm6, dynamics):
    """d = 0.1 m with d_s = 0.05, β = 0.1: h = ½(1 + cos(π/2)) = 0.5, f* = kp(0.15 − d) − kv ḋ."""
    fid = dynamics.model.frame_id("tool0")
    tool = dynamics.compute(arm6.home_q, np.zeros(6), (fid,)).frame(fid).position_in_world
    ball = Obstacle("ball", Sphere(0.06), tool + np.array([0.0, 0.0, -0.2]))
    task = CollisionAvoidance([RobotBody("tip", "tool0", Sphere(0.04))], [ball], kp=400, kv=40)
    task.bind(dynamics.model)
    dq = np.array([0.1, -0.2, 0.3, 0.0, 0.1, 0.0])
    ((name, part),) = task.evaluate_parts(dynamics.compute(arm6.home_q, dq, task.frames()), 0.0)
    rate = (part.jacobian @ dq)[0]
    assert name == "collision:tip~ball" and part.activation == pytest.approx(0.5)
    np.testing.assert_allclose(part.x, [0.1], atol=1e-12)
    np.testing.assert_allclose(part.command, [400 * 0.05 - 40 * rate], atol=1e-9)
    np.testing.assert_allclose(part.error, [0.05], atol=1e-12)
    assert part.x_desired.tolist() == [pytest.approx(0.15)] and part.x_units == ("m",)


# -- errors ---------------------------------------------------------------------------------------
def test_errors(dynamics):
    model = dynamics.model
    tip = RobotBody("tip", "tool0", Sphere(0.04))
    ball = Obstacle("ball", Sphere(0.1), np.zeros(3))
    with pytest.raises(
        UnknownFrameError, match=r"unknown frame 'tool'.*'tool0'.*collision body 'tip'"
    ):
        CollisionModel(model, [RobotBody("tip", "tool", Sphere(0.04))], [ball])
    with pytest.raises(ValueRangeError, match=r"Sphere radius \(m\) must be > 0, got -0.1"):
        Sphere(-0.1)
    with pytest.raises(ValueRangeError, match="Capsule length"):
        Capsule(0.1, 0.0)
    with pytest.raises(ValueRangeError, match="Box size must be three"):
        Box((0.1, 0.2))
    with pytest.raises(TaskError, match="shape must be a Sphere, a Capsule, a Box or a Convex"):
        RobotBody("slab", "tool0", (0.1, 0.1, 0.1))  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match=r"array \(k, 3\) of k ≥ 4 points"):
        ConvexHull(np.zeros((3, 3)))
    with pytest.raises(ValueRangeError, match="lie in a plane"):
        ConvexHull([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.5, 0]])
    with pytest.raises(TaskError, match="without '~'"):
        Obstacle("a~b", Sphere(0.1))
    with pytest.raises(ValueRangeError, match="rotation matrix"):
        Obstacle("ball", Sphere(0.1), rotation_in_world=2 * np.eye(3))
    with pytest.raises(TaskError, match=r"unique; repeated: \['tip'\]"):
        CollisionModel(model, [tip], [Obstacle("tip", Sphere(0.1))])
    with pytest.raises(TaskError, match=r"unknown body 'elbow'; bodies: tip"):
        CollisionModel(model, [tip], [ball], self_pairs=[("tip", "elbow")])
    with pytest.raises(TaskError, match="both bodies are on frame 'tool0'"):
        CollisionModel(
            model, [tip, RobotBody("tip2", "tool0", Sphere(0.02))], [], [("tip", "tip2")]
        )
    with pytest.raises(ValueRangeError, match=r"at least safety \+ buffer = 0.15 m"):
        CollisionAvoidance([tip], [ball], margin=0.1)
    with pytest.raises(ValueRangeError, match="buffer width"):
        CollisionAvoidance([tip], [ball], buffer=0.0)


# -- closed loop --------------------------------------------------------------------------------
#: Tolerances of the closed-loop test, stated: the distance may dip below d_s by at most this, m.
DISTANCE_TOLERANCE = 0.005
#: Largest torque change between two 2 ms ticks, N·m (measured 1.0 with, 0.04 without).
TORQUE_STEP_BOUND = 2.0
#: The tool back on its path after passing (pose position error at the end), m.
REJOIN_TOLERANCE = 1e-3


def _tool_distance(dynamics, description, log, obstacle):
    """The tool sphere's distance to the obstacle at every tick of ``log``, m."""
    fid = dynamics.model.frame_id(description.tool_frame)
    centres = [
        dynamics.compute(q, np.zeros(len(q)), (fid,)).frame(fid).position_in_world for q in log.q
    ]
    return (
        np.linalg.norm(np.array(centres) - obstacle.position_in_world, axis=1)
        - TOOL_RADIUS
        - OBSTACLE_RADIUS
    )


def test_closed_loop_tool_passes_the_obstacle(arm6, dynamics):
    """arm6 in the integrator, the tool's arc over 1.5 s past a sphere its nominal path runs 4 cm
    into. With the collision group above the pose: d ≥ d_s − 5 mm throughout (measured min 0.084),
    no torque step above 2 N·m (measured 1.0), the tool back on its path after (error < 1 mm).
    Without it the same path goes 4 cm into the obstacle (d < d_s − 5 cm)."""
    start, duration = 0.1, 1.5
    context = ScenarioContext(arm6, dynamics.model, np.array(arm6.home_q), dynamics)
    obstacle = obstacle_for(context)

    def stack(avoid):
        return lambda c: collision_stack(
            c, avoid=avoid, robot_bodies=None, path_start=start, path_duration=duration
        )

    passing = run_scenario(
        Scenario(stack(True), duration=start + duration + 0.6), simulator="integrator"
    )
    log = passing.log
    d = log.x["collision:tool~obstacle"][:, 0]
    h = log.activation["collision:tool~obstacle"]
    true_d = _tool_distance(dynamics, arm6, log, obstacle)
    np.testing.assert_allclose(d, true_d, atol=1e-9)  # every tick, within the margin or not
    assert true_d.min() >= 0.05 - DISTANCE_TOLERANCE, true_d.min()
    assert h[0] == 0.0 and h.max() > 0.5 and h[-1] == 0.0  # in and out of the buffer
    assert log.max_torque_step() < TORQUE_STEP_BOUND, log.max_torque_step()
    pose = log.error["pose:tool0"][:, :3]
    assert np.linalg.norm(pose, axis=1).max() > 0.05  # it left its path to pass...
    assert np.linalg.norm(pose[-1]) < REJOIN_TOLERANCE  # ...and came back

    # the same path without the group: up to just past the closest approach
    blind = run_scenario(
        Scenario(stack(False), duration=start + duration / 2 + 0.1), simulator="integrator"
    )
    assert _tool_distance(dynamics, arm6, blind.log, obstacle).min() < 0.05 - 0.05


def test_task_arguments_are_checked():
    from taskstack.errors import TaskError
    from taskstack.tasks import CollisionAvoidance

    with pytest.raises(TaskError, match="bodies must be an iterable of RobotBody"):
        CollisionAvoidance(5)  # type: ignore[arg-type]
    with pytest.raises(TaskError, match="bodies must hold RobotBody objects"):
        CollisionAvoidance([1])  # type: ignore[list-item]
    with pytest.raises(TaskError, match="self_pairs must"):
        CollisionAvoidance([], self_pairs=[1])  # type: ignore[list-item]


# -- convex hulls -------------------------------------------------------------------------------
def test_hull_pairs_against_finite_differences():
    """The Panda's own geometry (link meshes as convex hulls, finger boxes) against a sphere, a
    tilted box and a hull obstacle, and its SRDF self pairs, at random states near its home and
    in penetration: J and drift against FD (hull witnesses on faces, edges and vertices; exact
    distances: smoothing 0)."""
    description, dynamics = _dynamics("panda")
    geometry = robot_geometry(description)
    model = dynamics.model
    fid = model.frame_id(description.tool_frame)
    tool = dynamics.compute(description.home_q, np.zeros(7), (fid,)).frame(fid).position_in_world
    tilt = Rotation.from_rotvec([0.2, -0.3, 0.1]).as_matrix()
    rock = ConvexHull(np.random.default_rng(3).normal(scale=0.05, size=(12, 3)))
    obstacles = [
        Obstacle("ball", Sphere(0.06), tool + np.array([0.05, 0.0, -0.05])),
        Obstacle("slab", Box((0.4, 0.3, 0.05)), tool + np.array([0.0, 0.1, -0.12]), tilt),
        Obstacle("rock", rock, tool + np.array([-0.05, -0.08, 0.0]), tilt),
    ]
    collision = CollisionModel(
        model, geometry.bodies, obstacles, geometry.self_pairs, smoothing=0.0
    )
    rng = np.random.default_rng(5)
    worst_jac = worst_drift = 0.0
    distances = []
    kinds = set()
    for _ in range(4):
        q = description.home_q + rng.uniform(-0.4, 0.4, 7)
        dq = rng.uniform(-1.0, 1.0, 7)
        state = dynamics.compute(q, dq, collision.frames())
        for pair in collision.evaluate(state, margin=0.1):
            if isinstance(pair, PairDistance):
                kinds.add(len(_witness_faces(collision, state, pair)))
        for name, (jac, drift, rate, d) in _fd_errors(dynamics, collision, q, dq, rng).items():
            worst_jac, worst_drift = max(worst_jac, jac), max(worst_drift, drift)
            assert jac < 1e-6 and drift < 1e-5 and rate < 1e-12, (name, d, jac, drift)
            distances.append(d)
    assert min(distances) < 0.0 < max(distances)
    assert {1, 2} <= kinds  # witnesses on faces (1) and edges (2) of hulls were checked


def _witness_faces(collision, state, pair) -> list[int]:
    """Indices of the faces of the robot body's hull through its witness (empty: not a hull)."""
    body = next(b for b in collision.bodies if pair.name.startswith(b.name + "~"))
    if not isinstance(body.shape, ConvexHull):
        return [0]
    frame = state.frame(collision.model.frame_id(body.frame))
    rotation = frame.rotation_in_world @ body.rotation_in_frame
    origin = frame.position_in_world + frame.rotation_in_world @ body.position_in_frame
    local = rotation.T @ (pair.point_on_body_in_world - origin)
    gap = body.shape.face_normals @ local + body.shape.face_offsets
    normals = body.shape.face_normals[np.abs(gap) < 1e-6]
    return list(range(np.linalg.matrix_rank(normals, tol=1e-6))) if len(normals) else []


# -- smoothed pairs -----------------------------------------------------------------------------
def _panda_scene(smoothing: float) -> tuple:
    """The Panda's geometry and SRDF pairs against a tilted slab and a hull near its tool."""
    description, dynamics = _dynamics("panda")
    geometry = robot_geometry(description)
    fid = dynamics.model.frame_id(description.tool_frame)
    tool = dynamics.compute(description.home_q, np.zeros(7), (fid,)).frame(fid).position_in_world
    tilt = Rotation.from_rotvec([0.2, -0.3, 0.1]).as_matrix()
    rock = ConvexHull(np.random.default_rng(3).normal(scale=0.05, size=(12, 3)))
    obstacles = [
        Obstacle("slab", Box((0.4, 0.3, 0.05)), tool + np.array([0.0, 0.1, -0.12]), tilt),
        Obstacle("rock", rock, tool + np.array([-0.05, -0.08, 0.0]), tilt),
    ]
    collision = CollisionModel(
        dynamics.model, geometry.bodies, obstacles, geometry.self_pairs, smoothing=smoothing
    )
    return description, dynamics, collision


def test_smoothed_pairs_against_finite_differences_and_the_exact_distance():
    """Smoothed hulls and boxes (ε = 1 mm): J and drift are the smoothed distance's (FD), in
    penetration and apart; ``b − a = d n``; the smoothed distance is below the exact one by at
    most ε (ln k₁ + ln k₂) (measured: up to 4 mm, two flat faces of many vertices)."""
    description, dynamics, smoothed = _panda_scene(1e-3)
    exact = _panda_scene(0.0)[2]
    counts = {b.name: len(_core(b.shape)) for b in (*smoothed.bodies, *smoothed.obstacles)}
    rng = np.random.default_rng(5)
    gaps, distances = [], []
    for _ in range(4):
        q = description.home_q + rng.uniform(-0.4, 0.4, 7)
        dq = rng.uniform(-1.0, 1.0, 7)
        for name, (jac, drift, rate, d) in _fd_errors(dynamics, smoothed, q, dq, rng).items():
            assert jac < 1e-6 and drift < 1e-5 and rate < 1e-12, (name, d, jac, drift)
            distances.append(d)
        state = dynamics.compute(q, dq, smoothed.frames())
        for pair, reference in zip(smoothed.evaluate(state), exact.evaluate(state), strict=True):
            first, second = pair.name.split("~")
            bound = 1e-3 * (np.log(counts[first]) + np.log(counts[second]))
            # never above the exact one, to coal's GJK tolerance (1e-10)
            assert reference.distance - bound <= pair.distance <= reference.distance + 1e-9
            gaps.append(reference.distance - pair.distance)
            np.testing.assert_allclose(
                pair.point_on_other_in_world - pair.point_on_body_in_world,
                pair.distance * pair.normal_in_world,
                atol=1e-12,
            )
    assert min(distances) < 0.0 < max(distances)
    assert 1e-4 < max(gaps) < 1e-2


def _core(shape):
    from taskstack.collision.distance import core_vertices

    return core_vertices(shape)


def test_smoothing_keeps_j_d_continuous_where_the_exact_one_jumps():
    """A capsule on arm6's last link turned through parallel over a box's face by the last joint:
    the exact witness jumps from one end of the segment to the other, so J_d jumps (its largest
    step between samples does not shrink with the spacing); the smoothed J_d steps shrink in
    proportion to the spacing (Lipschitz: continuous), and ε → 0 tends to the exact distance."""
    description, dynamics = _dynamics("arm6")
    model = dynamics.model
    frame = model.frame_names[-1]
    fid = model.frame_id(frame)
    home = dynamics.compute(description.home_q, np.zeros(6), (fid,)).frame(fid)
    axes = home.rotation_in_world  # the capsule along the frame's x, the face normal its y
    along_x = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # local z → x
    body = RobotBody("rod", frame, Capsule(0.02, 0.2), rotation_in_frame=along_x)
    face_up = axes @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # z → y
    centre = home.position_in_world - (0.05 + 0.02 + 0.05) * axes[:, 1]
    box = Obstacle("box", Box((0.6, 0.6, 0.1)), centre, face_up)

    def jacobians(smoothing: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        collision = CollisionModel(model, [body], [box], smoothing=smoothing)
        rows, values = [], []
        for s in np.arange(-0.01, 0.01 + spacing / 2, spacing):
            q = description.home_q.copy()
            q[-1] += s
            (pair,) = collision.evaluate(dynamics.compute(q, np.zeros(6), collision.frames()))
            rows.append(pair.jacobian[0])
            values.append(pair.distance)
        return np.array(rows), np.array(values)

    def largest_step(smoothing: float, spacing: float) -> float:
        return float(np.abs(np.diff(jacobians(smoothing, spacing)[0], axis=0)).max())

    exact = [largest_step(0.0, h) for h in (1e-3, 2.5e-4)]
    smooth = [largest_step(1e-3, h) for h in (1e-3, 2.5e-4)]
    assert exact[1] > 0.5 * exact[0] > 0.0  # a jump: as large at a quarter of the spacing
    assert smooth[1] < 0.3 * smooth[0]  # continuous: steps shrink with the spacing
    assert smooth[0] < 0.5 * exact[0]
    d_exact = jacobians(0.0, 1e-3)[1]
    for eps in (1e-4, 1e-5):  # the bound: ε (ln 2 + ln 8), a segment and a box
        d_smooth, tolerance = jacobians(eps, 1e-3)[1], eps * np.log(16)
        assert np.all(d_smooth <= d_exact + 1e-12) and np.all(d_exact - d_smooth <= tolerance)


def test_smoothing_leaves_sphere_pairs_exact_and_is_checked(arm6, dynamics):
    """A pair with a sphere is C¹ already: the same with and without smoothing. A negative or
    non-numeric smoothing is refused, naming it."""
    description, dynamics_p, exact = _scene("panda", 0.0)
    smoothed = _scene("panda", 1e-3)[2]
    state = dynamics_p.compute(description.home_q, np.ones(7) * 0.3, exact.frames())
    for a, b in zip(exact.evaluate(state), smoothed.evaluate(state), strict=True):
        if a.name.startswith("tip~") or a.name.endswith("~ball") or a.name == "tip~arm":
            assert a.distance == b.distance and np.array_equal(a.jacobian, b.jacobian)
        else:
            assert b.distance < a.distance
    body = RobotBody("tip", arm6.tool_frame, Sphere(0.05))
    for bad in (-1e-3, float("nan"), "1mm", True, 1e-7, float("inf")):
        with pytest.raises(ValueRangeError, match="smoothing"):
            CollisionModel(dynamics.model, [body], smoothing=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="smoothing"):
        CollisionAvoidance([body], smoothing=-1.0)


def test_a_pair_no_joint_moves_is_left_out(arm6, dynamics):
    """A base-link body inside an obstacle: J_d = 0 at every state, so h = 0 (no zero row in the
    top level), its distance still logged, τ exactly that of the stack without it."""
    base = RobotBody("plinth", "base_link", Sphere(0.05))
    table = Obstacle("table", Box((1.0, 1.0, 0.1)), np.array([0.0, 0.0, -0.02]))
    task = CollisionAvoidance([base], [table])
    posture = arm6.home_q + 0.1
    with_group = Controller(arm6, Stack([Level([task]), [JointPosture(posture)]]))
    without = Controller(arm6, Stack([[JointPosture(posture)]]))
    record = with_group.compute(arm6.home_q, np.zeros(6), 0.0)
    part = record.tasks["collision:plinth~table"]
    assert part.activation == 0.0 and part.x[0] < 0.0  # in penetration, and left out
    np.testing.assert_array_equal(record.tau, without.compute(arm6.home_q, np.zeros(6), 0.0).tau)


def test_a_mesh_obstacle_from_its_file(tmp_path):
    """ConvexHull.from_file: the hull of an STL's vertices, scaled; a missing file is named."""
    from taskstack import robots

    stl = robots.load("panda").srdf_path.parents[1] / "meshes" / "collision" / "link4.stl"
    hull = ConvexHull.from_file(stl)
    half = ConvexHull.from_file(stl, scale=0.5)
    np.testing.assert_allclose(np.ptp(half.vertices, axis=0), 0.5 * np.ptp(hull.vertices, axis=0))
    obstacle = Obstacle("part", half, np.array([0.5, 0.0, 0.3]))
    assert obstacle.shape is half
    with pytest.raises(TaskError, match=r"cannot read the mesh .*none\.stl"):
        ConvexHull.from_file(tmp_path / "none.stl")
    with pytest.raises(ValueRangeError, match="mesh scale must be positive"):
        ConvexHull.from_file(stl, scale=0.0)


def test_crossing_capsules_are_smoothed_from_the_right_normal(arm6, dynamics):
    """Two capsules whose axes cross (coal gives no normal: the cores meet): the smoothed
    distance is the smoothed bodies' (Newton restarted from other normals when it ends on a
    saddle), within its bound of the exact one, and moving the bar 1 µm changes it by less
    than 1 µm."""
    model = dynamics.model
    frame = model.frame_names[-1]
    fid = model.frame_id(frame)
    home = dynamics.compute(arm6.home_q, np.zeros(6), (fid,)).frame(fid)
    rotation = home.rotation_in_world
    offset = np.array([0.0, 0.0, 0.05])
    body = RobotBody("rod", frame, Capsule(0.02, 0.2), offset)
    centre = home.position_in_world + rotation @ offset
    across = rotation @ Rotation.from_rotvec([np.pi / 2, 0.0, 0.0]).as_matrix()
    distances = []
    for shift in (0.0, 1e-6):
        bar = Obstacle("bar", Capsule(0.02, 0.3), centre + shift * rotation[:, 0], across)
        collision = CollisionModel(model, [body], [bar], smoothing=1e-3)
        state = dynamics.compute(arm6.home_q, np.zeros(6), collision.frames())
        (pair,) = collision.evaluate(state)
        distances.append(pair.distance)
        assert abs(abs(rotation[:, 0] @ pair.normal_in_world) - 1.0) < 1e-6  # ⊥ both axes
    assert -0.04 - 1e-3 * 2 * np.log(2) <= distances[0] <= -0.04
    assert abs(distances[1] - distances[0]) < 1e-6
