"""taskstack: torque control of robot arms with a stack of prioritised tasks (operational space
control, Khatib) and continuous task transitions (IDVA: Lee, Mansard and Park 2012; Han and Park 2013).

Data flow, one module per arrow: robot description (:mod:`taskstack.robots`) → per-tick dynamics
state (:mod:`taskstack.dynamics`) → tasks (:mod:`taskstack.tasks`) → stack of levels
(:mod:`taskstack.stack`) → IDVA engine (:mod:`taskstack.engine`) → torque
(:mod:`taskstack.controller`) → simulator (:mod:`taskstack.simulation`, :mod:`taskstack.runner`).
"""

from taskstack.controller import Controller, TaskRecord, TorqueRecord
from taskstack.engine import Block, EngineResult, solve
from taskstack.errors import TaskstackError
from taskstack.stack import Level, Stack
from taskstack.tasks import (
    JointLimits,
    JointPosture,
    JointVelocityLimits,
    Orientation,
    Pose,
    Position,
    Task,
    TaskGroup,
)

__version__ = "0.1.0"

__all__ = [
    "Block",
    "Controller",
    "EngineResult",
    "JointLimits",
    "JointPosture",
    "JointVelocityLimits",
    "Level",
    "Orientation",
    "Pose",
    "Position",
    "Stack",
    "Task",
    "TaskGroup",
    "TaskRecord",
    "TaskstackError",
    "TorqueRecord",
    "solve",
]
