"""Tasks: what the robot should do, as Jacobian, drift, command and activation.

Built in: :class:`Position`, :class:`Orientation`, :class:`Pose` of a frame, :class:`JointPosture`,
:class:`JointLimits` and :class:`JointVelocityLimits` (TaskGroups: one block per joint in its
buffer).
Write your own by subclassing :class:`Task` (see :mod:`taskstack.tasks.base`) and register it with the
``taskstack_register_tasks`` hook.
"""

from taskstack.tasks.base import Coordinates, Task, TaskBase, TaskEvaluation, TaskGroup, TaskPart
from taskstack.tasks.collision import CollisionAvoidance
from taskstack.tasks.frame import Orientation, Pose, Position
from taskstack.tasks.limits import JointLimits, JointVelocityLimits
from taskstack.tasks.posture import JointPosture

__all__ = [
    "CollisionAvoidance",
    "Coordinates",
    "JointLimits",
    "JointPosture",
    "JointVelocityLimits",
    "Orientation",
    "Pose",
    "Position",
    "Task",
    "TaskBase",
    "TaskEvaluation",
    "TaskGroup",
    "TaskPart",
]
