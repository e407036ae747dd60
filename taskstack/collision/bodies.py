"""Robot collision bodies and static obstacles: a shape placed on a robot frame or in the world."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from taskstack.collision.shapes import Box, Capsule, ConvexHull, Shape, Sphere
from taskstack.dynamics import read_only
from taskstack.errors import TaskError, ValueRangeError
from taskstack.validation import as_array

_SHAPES = (Sphere, Capsule, Box, ConvexHull)


def check_name(kind: str, name: object) -> str:
    """``name`` if it can name a body or an obstacle, else a TaskError saying why not."""
    if not isinstance(name, str) or not name or any(c in name for c in "~:/"):
        raise TaskError(
            f"{kind} name must be a non-empty string without '~', ':' or '/' (they separate the "
            f"names of pairs and blocks), got {name!r}"
        )
    return name


def _rotation(label: str, value: object) -> np.ndarray:
    rotation = as_array(label, value, (3, 3))
    if abs(np.linalg.det(rotation) - 1.0) > 1e-6 or not np.allclose(
        rotation @ rotation.T, np.eye(3), atol=1e-6
    ):
        raise ValueRangeError(
            f"{label} must be a rotation matrix (orthonormal, det 1), got {value}"
        )
    return read_only(rotation)


def _check_shape(owner: str, shape: object) -> None:
    if not isinstance(shape, _SHAPES):
        raise TaskError(
            f"{owner}: shape must be a Sphere, a Capsule, a Box or a ConvexHull, got {shape!r}"
        )


@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class RobotBody:
    """A collision body attached to a robot frame.

    Attributes:
        name: unique among bodies and obstacles (no '~', ':' or '/').
        frame: the frame it moves with (``ModelInfo.frame_names``).
        shape: a Sphere, a Capsule, a Box or a ConvexHull. Spheres and capsules are strictly
            convex and keep J_d continuous; flat faces do not (spec §7).
        position_in_frame: the shape's origin in the frame (3,), m.
        rotation_in_frame: the shape's axes in the frame's (3, 3) (a capsule lies along its z).
    """

    name: str
    frame: str
    shape: Shape
    position_in_frame: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation_in_frame: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        check_name("collision body", self.name)
        if not isinstance(self.frame, str) or not self.frame:
            raise TaskError(f"body {self.name!r}: frame must be a frame name, got {self.frame!r}")
        _check_shape(f"body {self.name!r}", self.shape)
        position = as_array(f"body {self.name!r} position_in_frame", self.position_in_frame, (3,))
        object.__setattr__(self, "position_in_frame", read_only(position))
        label = f"body {self.name!r} rotation_in_frame"
        object.__setattr__(self, "rotation_in_frame", _rotation(label, self.rotation_in_frame))


@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class Obstacle:
    """A static obstacle.

    Attributes:
        name: unique among bodies and obstacles (no '~', ':' or '/').
        shape: a Sphere, a Capsule, a Box or a ConvexHull.
        position_in_world: its origin (3,), m.
        rotation_in_world: its axes in world axes (3, 3).
    """

    name: str
    shape: Shape
    position_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation_in_world: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        check_name("obstacle", self.name)
        _check_shape(f"obstacle {self.name!r}", self.shape)
        position = as_array(
            f"obstacle {self.name!r} position_in_world", self.position_in_world, (3,)
        )
        object.__setattr__(self, "position_in_world", read_only(position))
        label = f"obstacle {self.name!r} rotation_in_world"
        object.__setattr__(self, "rotation_in_world", _rotation(label, self.rotation_in_world))
