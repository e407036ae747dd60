"""Build a Pinocchio model from a robot description, once, at set-up.

taskstack's q has one angle per joint; Pinocchio gives a continuous joint (``JointModelRUB*``) two
configuration coordinates, (cos θ, sin θ). :class:`Configuration` maps one to the other, here and
nowhere else; velocities and torques are the same vectors in both (one entry per joint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from taskstack.dynamics import ModelInfo
from taskstack.robot_model import robot_model
from taskstack.robots import RobotDescription


def build_model(robot: RobotDescription) -> pin.Model:
    """Pinocchio's model of ``robot``'s URDF (fixed base, one DOF per joint), as
    :func:`taskstack.robot_model.robot_model` reads and checks it (TaskError naming the file and
    the fault: not a URDF, unsupported joints, impossible inertias, ...)."""
    return pin.Model(robot_model(robot.urdf_path, f"robot {robot.name!r}").pinocchio)  # a copy


@dataclass(frozen=True)
class Configuration:
    """taskstack's q (n,), one angle per joint, and Pinocchio's configuration (nq,).

    Attributes:
        index: each joint's first entry in Pinocchio's configuration (n,).
        continuous: whether each joint is continuous, (cos θ, sin θ) in Pinocchio (n,).
        nq: the size of Pinocchio's configuration.
    """

    index: np.ndarray
    continuous: np.ndarray
    nq: int

    @classmethod
    def of(cls, model: pin.Model) -> Configuration:
        joints = [model.joints[j] for j in range(1, model.njoints)]
        return cls(
            np.array([j.idx_q for j in joints], dtype=int),
            np.array([j.nq == 2 for j in joints], dtype=bool),
            int(model.nq),
        )

    @property
    def identity(self) -> bool:
        """No continuous joint: the two are the same vector."""
        return not self.continuous.any()

    def to_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration (nq,) of the angles q (n,)."""
        if self.identity:
            return q
        out = np.empty(self.nq)
        plain = ~self.continuous
        out[self.index[plain]] = q[plain]
        out[self.index[self.continuous]] = np.cos(q[self.continuous])
        out[self.index[self.continuous] + 1] = np.sin(q[self.continuous])
        return out

    def position_limits(self, model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position limits per joint (n,); ∓inf for a continuous joint."""
        lower = np.array(model.lowerPositionLimit, dtype=float)[self.index]
        upper = np.array(model.upperPositionLimit, dtype=float)[self.index]
        lower[self.continuous], upper[self.continuous] = -np.inf, np.inf
        return lower, upper


def model_info(robot: RobotDescription) -> tuple[ModelInfo, tuple[int, ...]]:
    """The ModelInfo of ``robot`` and, per ModelInfo frame index, the Pinocchio frame id
    (:class:`taskstack.robot_model.RobotModel`: frame names unique, the first in model order
    wins)."""
    model = robot_model(robot.urdf_path, f"robot {robot.name!r}")
    return model.model_info(robot.name), model.pinocchio_frames
