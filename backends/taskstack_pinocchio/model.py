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
from taskstack.errors import TaskError
from taskstack.robots import RobotDescription
from taskstack.urdf import read_urdf


def build_model(robot: RobotDescription) -> pin.Model:
    """The Pinocchio model of ``robot``'s URDF (fixed base, one DOF per joint).

    The file is checked by :func:`taskstack.urdf.read_urdf` first (TaskError naming the file and the
    fault: malformed XML, not a tree, unsupported joint types, ...), and Pinocchio's joint order must
    be the one that reader gives, which the other backends use.
    """
    label = f"robot {robot.name!r}"
    tree = read_urdf(robot.urdf_path, label)
    try:
        model = pin.buildModelFromUrdf(str(robot.urdf_path))
    except ValueError as exc:
        raise TaskError(f"{label}: Pinocchio cannot read {robot.urdf_path}: {exc}") from None
    multi = [
        model.names[j]
        for j in range(1, model.njoints)
        if model.joints[j].nv != 1 or model.joints[j].nq not in (1, 2)
    ]
    if multi:
        raise TaskError(
            f"{label}: taskstack supports fixed-base arms with one-DOF joints "
            f"(revolute, continuous, prismatic); joints with other parametrisations: {multi}"
        )
    names = tuple(model.names[j] for j in range(1, model.njoints))
    if names != tree.joint_names:
        raise TaskError(
            f"{label}: Pinocchio {pin.__version__} orders the joints of {robot.urdf_path} as "
            f"{list(names)}, taskstack.urdf as {list(tree.joint_names)}; the simulators follow "
            "taskstack.urdf, so this Pinocchio version is not supported"
        )
    return model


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


def model_info(robot: RobotDescription, model: pin.Model) -> tuple[ModelInfo, list[int]]:
    """The ModelInfo of ``model`` and, per ModelInfo frame index, the Pinocchio frame id.

    Frame names are unique in ModelInfo; where Pinocchio holds a joint frame and a body frame of the
    same name, the first (in model order) wins.
    """
    names: list[str] = []
    pin_ids: list[int] = []
    for fid, frame in enumerate(model.frames):
        if frame.name not in names:
            names.append(frame.name)
            pin_ids.append(fid)

    def limit(values: np.ndarray, default: float) -> np.ndarray:
        out = np.array(values, dtype=float)
        out[~np.isfinite(out) | (np.abs(out) >= 1e300)] = default
        return out

    info = ModelInfo(
        name=robot.name,
        joint_names=tuple(model.names[j] for j in range(1, model.njoints)),
        frame_names=tuple(names),
        position_lower=limit(Configuration.of(model).position_limits(model)[0], -np.inf),
        position_upper=limit(Configuration.of(model).position_limits(model)[1], np.inf),
        velocity_limit=limit(model.velocityLimit, np.inf),
        effort_limit=limit(model.effortLimit, np.inf),
    )
    return info, pin_ids
