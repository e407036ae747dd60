"""FrameHeight: the height of a frame's origin above the world's z = 0 plane, m, tracked by PD."""

from __future__ import annotations

import numpy as np

from taskstack.dynamics import DynamicsState, ModelInfo
from taskstack.tasks import Task
from taskstack.tasks.tracking import DEFAULT_KP, DEFAULT_KV, Tracking

__all__ = ["FrameHeight"]


class FrameHeight(Task):
    """Hold ``frame``'s origin at ``height`` m above z = 0 (a number, a Reference, or None:
    the height it has at the first tick). ``f* = kp (z_d − z) + kv (ż_d − ż) + z̈_d``.

    Args:
        frame: a frame of the robot (a link, a joint, a site).
        height: target height, m.
        kp, kv: gains, 1/s², 1/s.
    """

    dim = 1

    def __init__(
        self, frame: str, height: object = None, *, kp: float = DEFAULT_KP, kv: float = DEFAULT_KV
    ) -> None:
        self.frame = frame  # before super().__init__(): default_name() reads it
        self.tracking = Tracking(height, kp, kv, True, 1, (1,), label=f"height of {frame}")
        super().__init__()

    def default_name(self) -> str:
        return f"height_{self.frame}"

    @classmethod
    def example(cls, model: ModelInfo) -> FrameHeight:
        """The last frame of any robot, holding its height at the first tick."""
        return cls(model.frame_names[-1])

    def on_bind(self, model: ModelInfo) -> None:
        self._frame = model.frame_id(self.frame)  # UnknownFrameError lists the frames

    def frames(self) -> tuple[int, ...]:
        return (self._frame,)

    def jacobian(self, state: DynamicsState) -> np.ndarray:
        return state.frame(self._frame).jacobian_in_world[2:3]  # ż = J q̇, (1, n)

    def drift(self, state: DynamicsState) -> np.ndarray:
        return state.frame(self._frame).drift_in_world[2:3]  # J̇ q̇, (1,)

    def command(self, state: DynamicsState, t: float) -> np.ndarray:
        frame = state.frame(self._frame)
        sample = self.tracking.sample(t, frame.position_in_world[2:3])
        return self.tracking.law(self.error(state, t), frame.velocity_in_world[2:3], sample)

    def error(self, state: DynamicsState, t: float) -> np.ndarray:
        z = state.frame(self._frame).position_in_world[2:3]
        return self.tracking.sample(t, z).value - z

    def coordinates(self, state: DynamicsState) -> np.ndarray:
        return state.frame(self._frame).position_in_world[2:3]

    def coordinate_units(self) -> tuple[str, ...]:
        return ("m",)
