"""Joint posture: drive (some of) the joints to a target configuration.

Full posture (all joints) has J = I and is full rank: use it as the lowest level of every stack so
that null-space motion is defined (spec §2).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from taskstack.dynamics import DynamicsState, ModelInfo
from taskstack.errors import TaskError
from taskstack.references import Target
from taskstack.tasks.base import DEFAULT_KP, DEFAULT_KV, Coordinates, Task
from taskstack.tasks.tracking import Tracking
from taskstack.validation import as_gain, as_joint_names


class JointPosture(Task):
    """Joint positions q_j of the selected joints (m = number of joints), rad.

    Args:
        target: joint positions (m,), rad, in the order of ``joints``; a Reference or callable
            ``t -> (m,)``; None: the configuration where the task enters a Controller's stack is
            held (or call ``set_target`` / ``set_target_from_configuration``).
        joints: joint names; None = every joint in model order.
        kp: position gain, scalar or (m,), 1/s².
        kv: velocity gain, scalar or (m,), 1/s.
        feedforward: add the reference's velocity and acceleration.
    """

    def __init__(
        self,
        target: Target = None,
        *,
        joints: Sequence[str] | None = None,
        kp: ArrayLike = DEFAULT_KP,
        kv: ArrayLike = DEFAULT_KV,
        feedforward: bool = True,
        name: str | None = None,
    ) -> None:
        self.joints = as_joint_names(joints)
        super().__init__(name=name)
        self._target, self._kp, self._kv, self._feedforward = target, kp, kv, feedforward
        self._indices = np.zeros(0, dtype=int)
        self.tracking: Tracking | None = None
        if self.joints is not None:  # dimension known now: validate early
            self.tracking = self._make_tracking(len(self.joints))

    @classmethod
    def example(cls, model: ModelInfo) -> Task:
        return cls()

    def default_name(self) -> str:
        return "posture" if self.joints is None else "posture:" + ",".join(self.joints)

    @property
    def dim(self) -> int:  # type: ignore[override]
        """Number of joints controlled (known once bound when ``joints`` is None)."""
        if self.joints is not None:
            return len(self.joints)
        return self.model.nv

    def on_bind(self, model: ModelInfo) -> None:
        names = self.joints if self.joints is not None else model.joint_names
        self._indices = np.array([model.joint_id(name) for name in names], dtype=int)
        self._selection = np.eye(model.nv)[self._indices]
        self._units = ("rad",) * len(names)
        if self.tracking is None:  # all joints: the dimension is known now
            self.tracking = self._make_tracking(len(names))

    def _make_tracking(self, m: int) -> Tracking:
        return Tracking(
            self._target,
            self._kp,
            self._kv,
            self._feedforward,
            m,
            (m,),
            label=f"task {self.name!r}",
        )

    def set_target(self, target: Target) -> None:
        """New target (see the class docstring)."""
        if self.tracking is None:
            self._target = target
        else:
            self.tracking.set_target(target)

    @property
    def has_target(self) -> bool:
        return self._target is not None if self.tracking is None else self.tracking.has_target

    def set_target_from_configuration(self, state: DynamicsState) -> None:
        """Hold the joints' positions at ``state``."""
        self.model  # noqa: B018 - TaskError "not bound" before the joints are resolved
        self._tracking().hold(state.q[self._indices])

    @property
    def kp(self) -> ArrayLike:
        """Position gain, 1/s²: (m,) once the dimension is known, else as given."""
        return self._kp if self.tracking is None else self.tracking.kp

    @kp.setter
    def kp(self, value: ArrayLike) -> None:
        if self.tracking is None:
            self._kp = value  # checked when bound
        else:
            self.tracking.kp = as_gain(f"task {self.name!r} kp", value, self.dim)

    @property
    def kv(self) -> ArrayLike:
        """Velocity gain, 1/s: (m,) once the dimension is known, else as given."""
        return self._kv if self.tracking is None else self.tracking.kv

    @kv.setter
    def kv(self, value: ArrayLike) -> None:
        if self.tracking is None:
            self._kv = value
        else:
            self.tracking.kv = as_gain(f"task {self.name!r} kv", value, self.dim)

    def jacobian(self, state: DynamicsState) -> np.ndarray:
        return self._selection

    def drift(self, state: DynamicsState) -> np.ndarray:
        return np.zeros(len(self._indices))

    def target(self, state: DynamicsState, t: float) -> np.ndarray:
        """The target joint positions (m,), rad, at ``t``."""
        return self._tracking().sample(t).value

    def error(self, state: DynamicsState, t: float) -> np.ndarray:
        return self.target(state, t) - state.q[self._indices]

    def coordinates(self, state: DynamicsState, t: float) -> Coordinates:
        return Coordinates(state.q[self._indices], self.target(state, t), self._units)

    def command(self, state: DynamicsState, t: float) -> np.ndarray:
        tracking = self._tracking()
        q = state.q[self._indices]
        sample = tracking.sample(t)
        return tracking.law(sample.value - q, state.dq[self._indices], sample)

    def _tracking(self) -> Tracking:
        if self.tracking is None:
            raise TaskError(f"task {self.name!r} is not bound to a robot; add it to a Controller")
        return self.tracking
