"""Frame tasks: position, orientation and full pose of a robot frame, in world axes.

Errors (target − actual):
    position: ``p_d − p`` (3,), m.
    orientation: ``log(R_d Rᵀ)`` (3,), the rotation vector, rad, in world axes (spec §1).
Velocities: linear (m/s) and angular (rad/s) of the frame origin in world axes; the Jacobians are
world-aligned (see :mod:`taskstack.dynamics`).
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from taskstack.dynamics import DynamicsState, FrameState, ModelInfo
from taskstack.errors import TaskError
from taskstack.references import ReferenceSample, Target
from taskstack.tasks.base import DEFAULT_KP, DEFAULT_KV, Coordinates, Task
from taskstack.tasks.tracking import Tracking
from taskstack.validation import as_gain


def rotation_error(rotation_target: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``log(R_d Rᵀ)``: the rotation vector (3,), rad, world axes, turning R onto R_d."""
    return pin.log3(rotation_target @ rotation.T)


def check_rotation(value: np.ndarray) -> None:
    """TaskError unless ``value`` is a rotation matrix (orthonormal, det 1, to 1e-6)."""
    R = value
    det = (
        R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
        - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
        + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0])
    )
    if not (abs(det - 1.0) <= 1e-6 and np.abs(R @ R.T - _EYE3).max() <= 1e-6):
        raise TaskError(
            f"orientation target must be a rotation matrix (orthonormal, det 1), got {value}"
        )


_EYE3 = np.eye(3)


class _FrameTask(Task):
    """A task on rows ``_rows`` of frame ``frame``'s world-aligned Jacobian."""

    _rows: slice

    def __init__(self, frame: str, *, name: str | None = None, singular: bool = True) -> None:
        if not isinstance(frame, str) or not frame:
            raise TaskError(f"frame must be a frame name (str), got {frame!r}")
        if not isinstance(singular, bool):
            raise TaskError(
                f"singular must be True (fade near-singular directions, the default) or False, "
                f"got {singular!r}"
            )
        self.handles_singularities = singular
        self.frame = frame
        self._frame_id = -1
        super().__init__(name=name)

    @classmethod
    def example(cls, model: ModelInfo) -> Task:
        return cls(model.frame_names[-1])

    def on_bind(self, model: ModelInfo) -> None:
        self._frame_id = model.frame_id(self.frame)

    def frames(self) -> tuple[int, ...]:
        return (self._frame_id,)

    def jacobian(self, state: DynamicsState) -> np.ndarray:
        return state.frame(self._frame_id).jacobian_in_world[self._rows]

    def drift(self, state: DynamicsState) -> np.ndarray:
        return state.frame(self._frame_id).drift_in_world[self._rows]


class _TrackedFrameTask(_FrameTask):
    """A frame task following a target by the PD law of :mod:`taskstack.tasks.tracking`.

    Subclasses say what they measure and how the error is formed; the error is computed once per
    tick and shared by ``error`` and ``command``.
    """

    tracking: Tracking
    _units: tuple[str, ...]
    #: (state, t, error, sample) of the last tick: error and command share one sampling.
    _memo: tuple[DynamicsState, float, np.ndarray, ReferenceSample] | None = None

    @abstractmethod
    def _measured(self, frame: FrameState) -> np.ndarray:
        """The current value of the tracked quantity (what a held target holds)."""

    @abstractmethod
    def _difference(self, target: np.ndarray, frame: FrameState) -> np.ndarray:
        """The error target − actual (3,)."""

    def _tracked(self, state: DynamicsState, t: float) -> tuple[np.ndarray, ReferenceSample]:
        memo = self._memo
        if memo is None or memo[0] is not state or memo[1] != t:
            frame = state.frame(self._frame_id)
            sample = self.tracking.sample(t)
            memo = (state, t, self._difference(sample.value, frame), sample)
            self._memo = memo  # holds the state: no id reuse, freed at the next tick
        return memo[2], memo[3]

    def target(self, state: DynamicsState, t: float) -> np.ndarray:
        """The target value at ``t`` (position (3,), m, or rotation (3, 3)), world axes."""
        return self._tracked(state, t)[1].value

    def set_target(self, target: Target) -> None:
        """New target: a value, a Reference, a callable ``t -> value``, or None (none: in a
        Controller's stack the task holds where it is at the next tick)."""
        self.tracking.set_target(target)
        self._memo = None

    @property
    def kp(self) -> np.ndarray:
        """Position gain (3,), 1/s² (set a scalar or (3,))."""
        return self.tracking.kp

    @kp.setter
    def kp(self, value: ArrayLike) -> None:
        self.tracking.kp = as_gain(f"task {self.name!r} kp", value, 3)

    @property
    def kv(self) -> np.ndarray:
        """Velocity gain (3,), 1/s (set a scalar or (3,))."""
        return self.tracking.kv

    @kv.setter
    def kv(self, value: ArrayLike) -> None:
        self.tracking.kv = as_gain(f"task {self.name!r} kv", value, 3)

    @property
    def has_target(self) -> bool:
        return self.tracking.has_target

    def set_target_from_configuration(self, state: DynamicsState) -> None:
        """Hold the frame's current value at ``state`` as the target."""
        self.tracking.hold(self._measured(state.frame(self.model.frame_id(self.frame))))
        self._memo = None

    def error(self, state: DynamicsState, t: float) -> np.ndarray:
        return self._tracked(state, t)[0]

    def coordinates(self, state: DynamicsState, t: float) -> Coordinates:
        actual = self._as_coordinates(self._measured(state.frame(self._frame_id)))
        desired = self._as_coordinates(self._tracked(state, t)[1].value)
        return Coordinates(actual, desired, self._units)

    def _as_coordinates(self, value: np.ndarray) -> np.ndarray:
        """x from a measured or target value (a position as is)."""
        return value

    def command(self, state: DynamicsState, t: float) -> np.ndarray:
        error, sample = self._tracked(state, t)
        velocity = state.frame(self._frame_id).velocity_in_world[self._rows]
        return self.tracking.law(error, velocity, sample)


class Position(_TrackedFrameTask):
    """Position of ``frame``'s origin in world axes (m = 3).

    Args:
        frame: frame name.
        target: position in world (3,), m; a Reference or callable ``t -> (3,)``; None: the
            position where the task enters a Controller's stack is held (or call
            ``set_target`` / ``set_target_from_configuration``).
        kp: position gain, scalar or (3,), 1/s².
        kv: velocity gain, scalar or (3,), 1/s.
        feedforward: add the reference's velocity and acceleration (ẋ_d, ẍ_d); False is the
            paper's law (43), ``kp (x_d − x) − kv ẋ``, which trails a moving target.
        singular: fade the task's near-singular directions (spec §6) with thresholds derived
            from the robot (:mod:`taskstack.singularity`); False inverts them as they come.
    """

    dim = 3
    _rows = slice(0, 3)
    _units = ("m", "m", "m")

    def __init__(
        self,
        frame: str,
        target: Target = None,
        *,
        kp: ArrayLike = DEFAULT_KP,
        kv: ArrayLike = DEFAULT_KV,
        feedforward: bool = True,
        singular: bool = True,
        name: str | None = None,
    ) -> None:
        super().__init__(frame, name=name, singular=singular)
        label = f"task {self.name!r}"
        self.tracking = Tracking(target, kp, kv, feedforward, 3, (3,), label=label)

    def default_name(self) -> str:
        return f"position:{self.frame}"

    def _measured(self, frame: FrameState) -> np.ndarray:
        return frame.position_in_world

    def _difference(self, target: np.ndarray, frame: FrameState) -> np.ndarray:
        return target - frame.position_in_world


class Orientation(_TrackedFrameTask):
    """Orientation of ``frame`` (m = 3), error ``log(R_d Rᵀ)`` in world axes, rad.

    Args:
        frame: frame name.
        target: rotation matrix frame → world (3, 3); a Reference (e.g.
            :class:`~taskstack.references.RotationMinimumJerk`) or callable ``t -> (3, 3)`` whose
            velocity / acceleration are the angular velocity / acceleration in world axes; None:
            the orientation where the task enters a Controller's stack is held.
        kp: position gain, scalar or (3,), 1/s².
        kv: velocity gain, scalar or (3,), 1/s.
        feedforward: add the reference's angular velocity and acceleration.
        singular: as for :class:`Position`.
    """

    dim = 3
    _rows = slice(3, 6)
    _units = ("rad", "rad", "rad")

    def __init__(
        self,
        frame: str,
        target: Target = None,
        *,
        kp: ArrayLike = DEFAULT_KP,
        kv: ArrayLike = DEFAULT_KV,
        feedforward: bool = True,
        singular: bool = True,
        name: str | None = None,
    ) -> None:
        super().__init__(frame, name=name, singular=singular)
        self.tracking = Tracking(
            target,
            kp,
            kv,
            feedforward,
            3,
            (3, 3),
            label=f"task {self.name!r}",
            check=check_rotation,
        )
        self._coordinate_origin: np.ndarray | None = None

    def default_name(self) -> str:
        return f"orientation:{self.frame}"

    def on_insert(self, state: DynamicsState, t: float) -> None:
        """Capture an unset target, and take the orientation here as the logs' origin."""
        super().on_insert(state, t)
        self._coordinate_origin = np.array(state.frame(self._frame_id).rotation_in_world)

    def _measured(self, frame: FrameState) -> np.ndarray:
        return frame.rotation_in_world

    def _difference(self, target: np.ndarray, frame: FrameState) -> np.ndarray:
        return rotation_error(target, frame.rotation_in_world)

    def _as_coordinates(self, value: np.ndarray) -> np.ndarray:
        """x of an orientation, for logs: the rotation vector of R R₀ᵀ (3,), rad, world axes, with
        R₀ the orientation where the task entered the stack (or was first logged): continuous
        (no 2π wrap) while within π of R₀."""
        if self._coordinate_origin is None:
            self._coordinate_origin = np.array(value)
        return rotation_error(value, self._coordinate_origin)


class Pose(_FrameTask):
    """Position and orientation of ``frame`` together (m = 6): rows [position; orientation].

    Args:
        frame: frame name.
        position: target as for :class:`Position`.
        rotation: target as for :class:`Orientation`.
        kp: position gain, scalar or (6,) ([position; orientation]), 1/s².
        kv: velocity gain, scalar or (6,), 1/s.
        feedforward: add the references' velocities and accelerations.
        singular: as for :class:`Position` (the six rows are filtered together, position and
            orientation rows each in units of their typical σ).
    """

    dim = 6
    _rows = slice(0, 6)

    def __init__(
        self,
        frame: str,
        position: Target = None,
        rotation: Target = None,
        *,
        kp: ArrayLike = DEFAULT_KP,
        kv: ArrayLike = DEFAULT_KV,
        feedforward: bool = True,
        singular: bool = True,
        name: str | None = None,
    ) -> None:
        super().__init__(frame, name=name, singular=singular)
        kp6 = as_gain(f"task {self.name!r} kp", kp, 6)
        kv6 = as_gain(f"task {self.name!r} kv", kv, 6)
        self.position = Position(  # named after the pose, in its messages
            frame, position, kp=kp6[:3], kv=kv6[:3], feedforward=feedforward,
            name=f"{self.name} position",
        )  # fmt: skip
        self.orientation = Orientation(
            frame, rotation, kp=kp6[3:], kv=kv6[3:], feedforward=feedforward,
            name=f"{self.name} orientation",
        )  # fmt: skip

    def default_name(self) -> str:
        return f"pose:{self.frame}"

    @property
    def kp(self) -> np.ndarray:
        """Gain (6,) [position; orientation], 1/s² (set a scalar or (6,))."""
        return np.concatenate([self.position.kp, self.orientation.kp])

    @kp.setter
    def kp(self, value: ArrayLike) -> None:
        kp = as_gain(f"task {self.name!r} kp", value, 6)
        self.position.kp, self.orientation.kp = kp[:3], kp[3:]

    @property
    def kv(self) -> np.ndarray:
        """Velocity gain (6,) [position; orientation], 1/s (set a scalar or (6,))."""
        return np.concatenate([self.position.kv, self.orientation.kv])

    @kv.setter
    def kv(self, value: ArrayLike) -> None:
        kv = as_gain(f"task {self.name!r} kv", value, 6)
        self.position.kv, self.orientation.kv = kv[:3], kv[3:]

    def on_bind(self, model: ModelInfo) -> None:
        super().on_bind(model)
        self.position.bind(model)
        self.orientation.bind(model)

    def command(self, state: DynamicsState, t: float) -> np.ndarray:
        return np.concatenate([self.position.command(state, t), self.orientation.command(state, t)])

    def error(self, state: DynamicsState, t: float) -> np.ndarray:
        return np.concatenate([self.position.error(state, t), self.orientation.error(state, t)])

    def coordinates(self, state: DynamicsState, t: float) -> Coordinates:
        """[position (3,), m; rotation vector (3,), rad], world axes (as Position, Orientation)."""
        position = self.position.coordinates(state, t)
        rotation = self.orientation.coordinates(state, t)
        return Coordinates(
            np.concatenate([position.actual, rotation.actual]),
            np.concatenate([position.desired, rotation.desired]),
            position.units + rotation.units,
        )

    @property
    def has_target(self) -> bool:
        return self.position.has_target and self.orientation.has_target

    def set_target_from_configuration(self, state: DynamicsState) -> None:
        """Hold the frame's current position and orientation at ``state``."""
        self.position.set_target_from_configuration(state)
        self.orientation.set_target_from_configuration(state)

    def on_insert(self, state: DynamicsState, t: float) -> None:
        """Each of position and orientation captures its own target if unset."""
        self.position.on_insert(state, t)
        self.orientation.on_insert(state, t)

    def set_target(self, position: Target = None, rotation: Target = None) -> None:
        """New position and/or rotation target; an argument left None keeps its current target."""
        if position is not None:
            self.position.set_target(position)
        if rotation is not None:
            self.orientation.set_target(rotation)
