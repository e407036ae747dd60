"""Rigid-body dynamics as the tasks see it: a static model description and a read-only per-tick state.

A :class:`DynamicsBackend` (Pinocchio's in ``backends/taskstack_pinocchio``, others by plugin) turns a
joint state (q, q̇) into a :class:`DynamicsState`, computed once per control tick: the mass matrix A
(factored once), the Coriolis/centrifugal vector b, gravity g, and for each frame a task asked for, its
pose, world-aligned Jacobian and drift J̇q̇. Every array in the state is read-only.

Conventions, used everywhere in taskstack:
    * ``*_in_world``: expressed in the world frame's axes. Frame Jacobians are *world-aligned* at the
      frame origin (Pinocchio's LOCAL_WORLD_ALIGNED): rows 0–2 map q̇ to the origin's linear velocity
      (m/s), rows 3–5 to the angular velocity (rad/s), both in world axes.
    * Units: SI. Angles rad, lengths m, torques N·m, masses kg.
    * Joint vectors are ordered as ``ModelInfo.joint_names``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from taskstack.errors import TaskError, UnknownFrameError, UnknownJointError
from taskstack.linalg import MassMatrix
from taskstack.validation import as_array


def read_only(array: np.ndarray) -> np.ndarray:
    """Return ``array`` as a float array flagged non-writeable (a copy when it is not one already)."""
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


def frozen(array: np.ndarray) -> np.ndarray:
    """Flag a fresh float array (a backend's own output, referenced nowhere else) non-writeable, in
    place, without a copy; returns it."""
    array.setflags(write=False)
    return array


def joint_vector(name: str, value: ArrayLike, n: int) -> np.ndarray:
    """A read-only copy of ``value`` as a finite float vector (n,): the check a backend makes on
    the joint state it is given (ShapeError / NonFiniteError naming ``name``)."""
    out = np.array(as_array(name, value, (n,)))
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class ModelInfo:
    """The static facts of a robot model that tasks bind against.

    Attributes:
        name: robot name.
        joint_names: actuated joints in the order of q, shape (n,).
        frame_names: every frame a task may refer to (links, joints' frames, fixed frames).
        position_lower: lower joint limits (n,), rad (m for prismatic joints); -inf if none.
        position_upper: upper joint limits (n,), rad; +inf if none.
        velocity_limit: (n,), rad/s; inf if none.
        effort_limit: torque limits (n,), N·m; inf if none.
    """

    name: str
    joint_names: tuple[str, ...]
    frame_names: tuple[str, ...]
    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    _frame_ids: dict[str, int] = field(init=False, repr=False, compare=False)
    _joint_ids: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        for attr in ("position_lower", "position_upper", "velocity_limit", "effort_limit"):
            value = read_only(getattr(self, attr))
            if value.shape != (n,):
                raise TaskError(f"ModelInfo.{attr} must have shape ({n},), got {value.shape}")
            object.__setattr__(self, attr, value)
        object.__setattr__(self, "_frame_ids", {f: i for i, f in enumerate(self.frame_names)})
        object.__setattr__(self, "_joint_ids", {j: i for i, j in enumerate(self.joint_names)})

    @property
    def nv(self) -> int:
        """Number of joints n (degrees of freedom)."""
        return len(self.joint_names)

    def frame_id(self, name: str) -> int:
        """Index of frame ``name`` in ``frame_names``; UnknownFrameError lists the valid frames."""
        try:
            return self._frame_ids[name]
        except KeyError:
            raise UnknownFrameError("frame", name, self.frame_names) from None

    def joint_id(self, name: str) -> int:
        """Index of joint ``name`` in q; UnknownJointError lists the valid joints."""
        try:
            return self._joint_ids[name]
        except KeyError:
            raise UnknownJointError("joint", name, self.joint_names) from None


@dataclass(frozen=True)
class FrameState:
    """Kinematics of one frame at the current state (world axes, see the module docstring).

    Attributes:
        position_in_world: origin position (3,), m.
        rotation_in_world: rotation matrix frame → world (3, 3).
        velocity_in_world: [linear (m/s), angular (rad/s)] (6,), = J q̇.
        jacobian_in_world: world-aligned Jacobian J (6, n).
        drift_in_world: J̇ q̇ (6,): classical linear (m/s²) and angular (rad/s²) acceleration at q̈ = 0.
    """

    position_in_world: np.ndarray
    rotation_in_world: np.ndarray
    velocity_in_world: np.ndarray
    jacobian_in_world: np.ndarray
    drift_in_world: np.ndarray


@dataclass(frozen=True)
class DynamicsState:
    """Everything the tasks and the engine read in one tick; all arrays are read-only.

    ``A q̈ + b + g = τ``.

    Attributes:
        q: joint positions (n,), rad.
        dq: joint velocities (n,), rad/s.
        mass_matrix: A (n, n), symmetric positive definite.
        bias: b (n,), Coriolis and centrifugal torque, N·m.
        gravity: g (n,), gravity torque, N·m.
        frames: FrameState by frame id, for the frames requested in ``compute``.
        mass: A validated and Cholesky-factored, once per tick (the engine reuses it).
    """

    q: np.ndarray
    dq: np.ndarray
    mass_matrix: np.ndarray
    bias: np.ndarray
    gravity: np.ndarray
    frames: Mapping[int, FrameState]
    mass: MassMatrix = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for attr in ("q", "dq", "mass_matrix", "bias", "gravity"):
            object.__setattr__(self, attr, read_only(getattr(self, attr)))
        object.__setattr__(self, "mass", MassMatrix(self.mass_matrix))
        object.__setattr__(self, "frames", MappingProxyType(dict(self.frames)))

    @classmethod
    def from_backend(
        cls,
        q: np.ndarray,
        dq: np.ndarray,
        mass_matrix: np.ndarray,
        nonlinear: np.ndarray,
        gravity: np.ndarray | Callable[[], np.ndarray],
        frames: dict[int, FrameState],
    ) -> DynamicsState:
        """A state from a backend's fresh arrays, without copies: q, q̇ read-only already (see
        :func:`joint_vector`), A (n, n), b + g and g (n,) float arrays that nothing else references
        (they are flagged read-only here). A is still checked (symmetric, positive definite).
        ``gravity`` may be a function computing g when first read (then ``bias`` too): the control
        loop needs only b + g."""
        state = object.__new__(cls)
        setattr_ = object.__setattr__
        setattr_(state, "q", q)
        setattr_(state, "dq", dq)
        setattr_(state, "mass_matrix", frozen(mass_matrix))
        if callable(gravity):
            setattr_(state, "_gravity_of", gravity)  # gravity and bias: see __getattr__
        else:
            setattr_(state, "bias", frozen(nonlinear - gravity))
            setattr_(state, "gravity", frozen(gravity))
        setattr_(state, "frames", MappingProxyType(frames))
        setattr_(state, "mass", MassMatrix(mass_matrix, trusted=True))
        setattr_(state, "_nonlinear", frozen(nonlinear))
        return state

    def __getattr__(self, name: str) -> np.ndarray:
        """``gravity`` and ``bias`` of a state whose backend computes g only on demand."""
        compute = self.__dict__.get("_gravity_of")
        if name not in ("gravity", "bias") or compute is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        gravity = read_only(compute())
        object.__setattr__(self, "gravity", gravity)
        object.__setattr__(self, "bias", frozen(self.__dict__["_nonlinear"] - gravity))
        return self.__dict__[name]

    @property
    def nonlinear(self) -> np.ndarray:
        """b + g (n,), N·m."""
        value = self.__dict__.get("_nonlinear")
        return self.bias + self.gravity if value is None else value

    @functools.cached_property
    def nonlinear_acceleration(self) -> np.ndarray:
        """A⁻¹ (b + g) (n,), rad/s², computed once per state (every task's f̂ uses it)."""
        return frozen(self.mass.solve(self.nonlinear))

    def solve_mass(self, rhs: np.ndarray) -> np.ndarray:
        """A⁻¹ rhs, by the Cholesky factor computed once for this state. rhs: (n,) or (n, k)."""
        return self.mass.solve(rhs)

    def frame(self, frame_id: int) -> FrameState:
        """The FrameState of ``frame_id``; TaskError if it was not requested for this tick."""
        try:
            return self.frames[frame_id]
        except KeyError:
            raise TaskError(
                f"frame id {frame_id} was not computed this tick (computed: {sorted(self.frames)}); "
                "a task must report the frames it reads in Task.frames()"
            ) from None


@runtime_checkable
class DynamicsBackend(Protocol):
    """Computes the per-tick :class:`DynamicsState` of one robot model.

    A backend is built from a robot description by the factory registered under its name through the
    ``taskstack_register_dynamics`` hook.
    """

    @property
    def model(self) -> ModelInfo:
        """The static model description."""
        ...

    def compute(self, q: np.ndarray, dq: np.ndarray, frames: Sequence[int] = ()) -> DynamicsState:
        """The state at (q, q̇), with the FrameState of every frame id in ``frames``."""
        ...
