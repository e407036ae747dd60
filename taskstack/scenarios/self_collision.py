"""The self-collision scenario: the tool reaches in toward the robot's own base and down to a
table, with the robot's full collision geometry (every ``<collision>`` element, meshes as convex
hulls) against itself (its SRDF's pairs, else every non-adjacent pair) and against the table.

The tool moves in minimum jerk from where it starts to ``REACH_IN`` of its horizontal distance
from the base axis and ``TARGET_HEIGHT`` above the table top, its orientation held: on that path
the hand would pass through the links near the base and its fingers reach the table. The
collision group is the top level (safety ``SAFETY``, buffer ``BUFFER``: tighter than the
obstacle scenario's, as self pairs of an arm run a few centimetres apart), the pose below it,
the joint posture lowest. The table is a box whose top is at the base's height (z = 0 in the
base frame); the bodies of the base link stand on it and are not checked against it.

The collision level has a SingularFilter (spec §6): pairs of one link against bodies that overlap
(the Panda's four pads per finger) give nearly parallel J_d rows. The pairs are smoothed over
``SMOOTHING_LENGTH`` (5 mm): the torque stays continuous and the joints within their velocity
limits, the pairs kept about a centimetre farther apart than the exact distances would.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from taskstack.activation import SingularFilter
from taskstack.collision import Box, Obstacle, robot_geometry
from taskstack.references import MinimumJerk
from taskstack.robots import RobotDescription
from taskstack.scenarios import Scenario, ScenarioContext
from taskstack.stack import Level, Stack
from taskstack.tasks import CollisionAvoidance, JointPosture, JointVelocityLimits, Pose
from taskstack.tasks.tracking import DEFAULT_KP, DEFAULT_KV

#: Safety distance and buffer of every pair, m.
SAFETY, BUFFER = 0.03, 0.07
#: The tool's target: this fraction of its start distance from the base axis, m above the table.
REACH_IN, TARGET_HEIGHT = 0.35, 0.02
#: Path timing, s.
PATH_START, PATH_DURATION = 0.25, 4.0
#: SingularFilter of the collision level, 1/kg (as the obstacle scenario's).
SIGMA_HIGH, SIGMA_LOW = 0.02, 0.01
#: The table: side lengths, m; its top is at z = 0.
TABLE_SIZE = (1.6, 1.6, 0.05)
#: Smoothing length of the pairs, m (CollisionAvoidance's default is 1 mm). Measured on this run
#: (integrator, MuJoCo and PyBullet alike), ε: largest torque step between ticks, largest joint
#: speed over its limit, median distance bias: exact 19.6 N·m, 2.0×, 0; 1 mm 5.6 N·m, 2.5×,
#: 1.9 mm; 3 mm 3.2 N·m, 1.2×, 7.8 mm; 5 mm 1.2 N·m, 0.85×, 13 mm.
SMOOTHING_LENGTH = 5e-3


def table() -> Obstacle:
    """A 1.6 m × 1.6 m table whose top is at the base's height (z = 0)."""
    return Obstacle("table", Box(TABLE_SIZE), np.array([0.0, 0.0, -0.5 * TABLE_SIZE[2]]))


def self_and_table(
    robot: RobotDescription,
    *,
    kp: float = DEFAULT_KP,
    kv: float = DEFAULT_KV,
    flat: Literal["exact", "capsule"] = "exact",
    smoothing: float = SMOOTHING_LENGTH,
) -> CollisionAvoidance:
    """The scenario's collision group: ``robot``'s own geometry (``flat`` as in
    :func:`robot_geometry`) and its self pairs, and the table (the base link's bodies, standing
    on it, not checked against it); safety SAFETY, buffer BUFFER, gains ``kp``, ``kv``,
    ``smoothing`` as in CollisionAvoidance."""
    geometry = robot_geometry(robot, flat=flat)
    base = [b.name for b in geometry.bodies if geometry.moved_by.get(b.frame) == "universe"]
    return CollisionAvoidance(
        geometry,
        [table()],
        ignore_pairs=[(name, "table") for name in base],
        safety=SAFETY,
        buffer=BUFFER,
        kp=kp,
        kv=kv,
        smoothing=smoothing,
    )


def reach_in_stack(
    context: ScenarioContext,
    *,
    avoid: bool = True,
    guard_velocity: bool = False,
    kp: float = DEFAULT_KP,
    kv: float = DEFAULT_KV,
    flat: Literal["exact", "capsule"] = "exact",
    smoothing: float = SMOOTHING_LENGTH,
) -> Stack:
    """Collision avoidance (if ``avoid``: self pairs and the table; gains ``kp``, ``kv`` of every
    pair; with JointVelocityLimits beside it if ``guard_velocity``) > tool pose reaching in and
    down > joint posture; ``flat`` and ``smoothing`` go to :func:`self_and_table`."""
    start = context.frame()
    p0, rotation0 = np.array(start.position_in_world), np.array(start.rotation_in_world)
    target = np.array([REACH_IN * p0[0], REACH_IN * p0[1], TARGET_HEIGHT])
    path = MinimumJerk(p0, target, PATH_DURATION, PATH_START)
    tool = context.robot.tool_frame
    levels = [
        Level([Pose(tool, position=path, rotation=rotation0)], name="main"),
        Level([JointPosture(context.q0)], name="posture"),
    ]
    if avoid:
        avoidance = self_and_table(context.robot, kp=kp, kv=kv, flat=flat, smoothing=smoothing)
        top = [avoidance, JointVelocityLimits()] if guard_velocity else [avoidance]
        singular = SingularFilter(SIGMA_HIGH, SIGMA_LOW)
        levels.insert(0, Level(top, name="collision", singular=singular))
    return Stack(levels)


SELF_COLLISION = Scenario(
    reach_in_stack,
    duration=PATH_START + PATH_DURATION + 0.75,
    robot="panda",
    summary="tool reaches in to the base and down to a table: full self-collision + table",
)
