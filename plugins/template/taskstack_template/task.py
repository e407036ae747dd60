"""FrameHeight: the height of a frame's origin above the world's z = 0 plane, m.

The whole contract of a task with a target: its Jacobian, its drift and its error; the base class
derives the PD command ``f* = kp (z_d − z) − kv ż`` from the error, with the ``kp`` and ``kv`` set
here. The target is explicit: given, set with ``set_target``, or held where the task enters a
Controller's stack (``has_target`` False until then: the Controller calls
``set_target_from_configuration``).
"""

from __future__ import annotations

import numpy as np

from taskstack.dynamics import DynamicsState, ModelInfo
from taskstack.tasks import Coordinates, Task
from taskstack.validation import as_array, as_gain


class FrameHeight(Task):
    """Hold ``frame``'s origin at ``height`` m above z = 0 (m = 1).

    Args:
        frame: a frame of the robot (a link, a joint, a site).
        height: target height, m; None: the height where the task enters the stack is held.
        kp, kv: gains of the derived PD command, 1/s², 1/s.
    """

    dim = 1

    def __init__(
        self, frame: str, height: float | None = None, *, kp: float = 400.0, kv: float = 40.0
    ) -> None:
        self.frame = frame  # before super().__init__(): default_name() reads it
        super().__init__()
        self.kp, self.kv = as_gain("kp", kp, 1), as_gain("kv", kv, 1)
        self.height: float | None = None
        if height is not None:
            self.set_target(height)

    def default_name(self) -> str:
        return f"height_{self.frame}"

    @classmethod
    def example(cls, model: ModelInfo) -> FrameHeight:
        """The last frame of any robot, its height held where the task enters the stack."""
        return cls(model.frame_names[-1])

    # -- the target -------------------------------------------------------------------------------
    def set_target(self, height: float) -> None:
        """Hold the frame at ``height``, m."""
        self.height = float(as_array("height", height, ()))

    @property
    def has_target(self) -> bool:
        return self.height is not None

    def set_target_from_configuration(self, state: DynamicsState) -> None:
        self.set_target(state.frame(self.model.frame_id(self.frame)).position_in_world[2])

    # -- what the engine needs --------------------------------------------------------------------
    def on_bind(self, model: ModelInfo) -> None:
        self._frame = model.frame_id(self.frame)  # UnknownFrameError lists the frames

    def frames(self) -> tuple[int, ...]:
        return (self._frame,)

    def jacobian(self, state: DynamicsState) -> np.ndarray:
        return state.frame(self._frame).jacobian_in_world[2:3]  # ż = J q̇, (1, n)

    def drift(self, state: DynamicsState) -> np.ndarray:
        return state.frame(self._frame).drift_in_world[2:3]  # J̇ q̇, (1,)

    def error(self, state: DynamicsState, t: float) -> np.ndarray:
        if self.height is None:
            raise self.no_target()
        return self.height - state.frame(self._frame).position_in_world[2:3]  # (1,), m

    def coordinates(self, state: DynamicsState, t: float) -> Coordinates:
        """z and z_d, m, for logs and plots."""
        z = state.frame(self._frame).position_in_world[2:3]
        return Coordinates(z, np.array([self.height]), ("m",))
