"""The collision scenario (spec §7): the tool's path passes an obstacle.

The tool sweeps an arc of ``ARC_LENGTH`` about the world's vertical axis (the robot's base axis:
the whole arm would turn rigidly with its first joint), at its start height, in minimum jerk from
``PATH_START`` to ``PATH_START + PATH_DURATION`` s, its orientation turning with it. A sphere
obstacle sits ``OBSTACLE_BELOW_PATH`` below the middle of the arc: on the nominal path the tool's
collision sphere would run 4 cm into it (d = −0.04 m). The collision-avoidance group (the tool
sphere and the URDF's primitive collision bodies, against the obstacle; safety 0.05 m, buffer
0.10 m) is the top level, above the pose, the joint posture lowest: the tool rises over the
obstacle while a pair is in its buffer and rejoins its path after. The path starts and ends
farther than the buffer from the obstacle.

Works on every robot: the path and the obstacle are placed from where the tool starts. The robot
bodies are the tool sphere and the primitive collision elements of the robot's description (the
UR5's 1 cm ``ee_link`` box, the Panda's finger pads), some in or beside the sphere; the link
meshes' hulls are left out and named in a CollisionGeometryWarning (``robot_bodies="all"`` takes
them; the ``self_collision`` scenario is the one about the whole robot). Bodies that overlap
give nearly parallel distance Jacobians, a near-singular top
level whose exact inverse makes the torque blow up (measured on the UR5 and the Panda); the
collision level therefore has a SingularFilter (spec §6) that fades those directions.
"""

from __future__ import annotations

import math
import warnings
from typing import Literal

import numpy as np

from taskstack.activation import SingularFilter
from taskstack.collision import ConvexHull, Obstacle, RobotBody, Sphere, robot_geometry
from taskstack.errors import CollisionGeometryWarning
from taskstack.references import MinimumJerk, ReferenceSample, RotationMinimumJerk
from taskstack.scenarios import Scenario, ScenarioContext
from taskstack.stack import Level, Stack
from taskstack.tasks import CollisionAvoidance, JointPosture, Pose

#: Arc length of the tool's path, m.
ARC_LENGTH = 0.6
#: Path timing, s.
PATH_START, PATH_DURATION = 0.25, 2.0
#: Radius of the tool's collision sphere (at the tool frame's origin) and of the obstacle, m.
TOOL_RADIUS, OBSTACLE_RADIUS = 0.04, 0.04
#: Obstacle centre below the middle of the path, m: the nominal path runs 4 cm into it.
OBSTACLE_BELOW_PATH = 0.04
#: SingularFilter of the collision level, 1/kg (the paper's 0.02 → 0.01; J_d A⁻¹ J_dᵀ of one pair
#: is 1/(the effective mass along n), 0.2–3 1/kg on the shipped arms; nearly parallel pairs ~1e-6).
SIGMA_HIGH, SIGMA_LOW = 0.02, 0.01
_Z = np.array([0.0, 0.0, 1.0])


def _turn(angle: float) -> np.ndarray:
    """Rotation by ``angle`` rad about world z (3, 3)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class VerticalArc:
    """A point turning about the world z axis through the origin by ``angle`` rad, minimum jerk
    over ``duration`` s from ``start_time`` s: ``p = Rz(θ s(τ)) p0``, with its velocity (m/s) and
    acceleration (m/s²)."""

    def __init__(self, start: np.ndarray, angle: float, duration: float, start_time: float) -> None:
        self.start = np.array(start, dtype=float)
        self._angle = MinimumJerk(np.zeros(1), np.array([angle]), duration, start_time)

    def sample(self, t: float) -> ReferenceSample:
        """Position, velocity and acceleration at ``t``, s."""
        angle = self._angle.sample(t)
        theta = float(angle.value[0])
        rate = 0.0 if angle.velocity is None else float(angle.velocity[0])
        rate_dot = 0.0 if angle.acceleration is None else float(angle.acceleration[0])
        p = _turn(theta) @ self.start
        tangent = np.array([-p[1], p[0], 0.0])  # z × p
        inward = np.array([-p[0], -p[1], 0.0])  # z × (z × p)
        return ReferenceSample(p, rate * tangent, rate_dot * tangent + rate**2 * inward)


def _arc_angle(context: ScenarioContext) -> float:
    """The angle of the tool's arc, rad: ARC_LENGTH at the tool's distance from the axis."""
    p0 = np.array(context.frame().position_in_world)
    return ARC_LENGTH / float(np.hypot(p0[0], p0[1]))


def obstacle_for(context: ScenarioContext) -> Obstacle:
    """The obstacle: a sphere below the middle of the tool's arc."""
    p0 = np.array(context.frame().position_in_world)
    centre = _turn(0.5 * _arc_angle(context)) @ p0 - OBSTACLE_BELOW_PATH * _Z
    return Obstacle("obstacle", Sphere(OBSTACLE_RADIUS), centre)


def collision_stack(
    context: ScenarioContext,
    *,
    avoid: bool = True,
    robot_bodies: Literal["primitives", "all"] | None = "primitives",
    path_start: float = PATH_START,
    path_duration: float = PATH_DURATION,
) -> Stack:
    """Collision avoidance (if ``avoid``) > tool pose along the arc > joint posture; the arc from
    ``path_start`` s over ``path_duration`` s. The robot bodies are the tool sphere and, with
    ``robot_bodies``, the robot's own collision geometry (:func:`robot_geometry`; no self pairs:
    this scenario is about the obstacle): ``"primitives"`` its spheres, capsules, cylinders and
    boxes, the boxes as enclosing capsules (the meshes left out, named in a
    CollisionGeometryWarning), ``"all"`` every element as it is, meshes as convex hulls, None the
    tool sphere alone."""
    start = context.frame()
    p0, rotation0 = np.array(start.position_in_world), np.array(start.rotation_in_world)
    angle = _arc_angle(context)
    path = VerticalArc(p0, angle, path_duration, path_start)
    turn = RotationMinimumJerk(rotation0, _turn(angle) @ rotation0, path_duration, path_start)
    tool = context.robot.tool_frame
    levels = [
        Level([Pose(tool, position=path, rotation=turn)], name="main"),
        Level([JointPosture(context.q0)], name="posture"),
    ]
    if avoid:
        bodies = [RobotBody("tool", tool, Sphere(TOOL_RADIUS))]
        if robot_bodies is not None:
            # boxes as enclosing capsules: strictly convex, so J_d stays continuous (spec §7)
            flat: Literal["exact", "capsule"] = (
                "capsule" if robot_bodies == "primitives" else "exact"
            )
            own = robot_geometry(context.robot, self_collision=False, flat=flat).bodies
            if robot_bodies == "primitives":
                meshes = robot_geometry(context.robot, self_collision=False).bodies
                hulls = [b.name for b in meshes if isinstance(b.shape, ConvexHull)]
                own = tuple(b for b in own if b.name not in hulls)
                if hulls:
                    warnings.warn(
                        f"collision scenario: the mesh hulls of {', '.join(hulls)} are left out "
                        "(robot_bodies='primitives'; 'all' takes them, the self_collision "
                        "scenario uses them)",
                        CollisionGeometryWarning,
                        stacklevel=2,
                    )
            bodies += own
        avoidance = CollisionAvoidance(bodies, [obstacle_for(context)])
        # bodies inside one another (the tool sphere, the Panda's finger pads, the UR5's ee box)
        # give nearly parallel J_d rows: the filter fades the near-singular directions (spec §6)
        singular = SingularFilter(SIGMA_HIGH, SIGMA_LOW)
        levels.insert(0, Level([avoidance], name="collision", singular=singular))
    return Stack(levels)


def collision_path(context: ScenarioContext) -> Stack:
    """The registered scenario's stack: :func:`collision_stack` with avoidance."""
    return collision_stack(context)


COLLISION = Scenario(
    collision_path,
    duration=PATH_START + PATH_DURATION + 0.75,
    summary="tool arc past an obstacle sphere, collision avoidance above the pose",
)
