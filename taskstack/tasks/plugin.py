"""Registers the built-in tasks through the same hook a third-party task plugin uses."""

from __future__ import annotations

from taskstack.plugins import Registry, hookimpl
from taskstack.tasks import (
    JointLimits,
    JointPosture,
    JointVelocityLimits,
    Orientation,
    Pose,
    Position,
)
from taskstack.tasks.collision import CollisionAvoidance


@hookimpl
def taskstack_register_tasks(registry: Registry) -> None:
    """Add ``position``, ``orientation``, ``pose``, ``joint_posture``, ``joint_limits``,
    ``joint_velocity_limits`` and ``collision_avoidance``."""
    registry.tasks.add("position", Position, "position of a frame origin, world axes (3)")
    registry.tasks.add("orientation", Orientation, "orientation of a frame, log-map error (3)")
    registry.tasks.add("pose", Pose, "position and orientation of a frame (6)")
    registry.tasks.add("joint_posture", JointPosture, "joint positions, all or a subset (m)")
    registry.tasks.add(
        "joint_limits", JointLimits, "joint-limit avoidance: a 1-D block per joint in its buffer"
    )
    registry.tasks.add(
        "joint_velocity_limits",
        JointVelocityLimits,
        "joint velocity limits: a 1-D block per joint near its velocity limit",
    )
    registry.tasks.add("collision_avoidance", CollisionAvoidance, "a 1-D block per body pair")
