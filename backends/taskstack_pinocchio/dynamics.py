"""The Pinocchio dynamics backend: one :class:`~taskstack.dynamics.DynamicsState` per tick."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from taskstack.dynamics import DynamicsState, FrameState, ModelInfo, frozen, joint_vector
from taskstack.errors import TaskError
from taskstack.robots import RobotDescription
from taskstack_pinocchio.model import Configuration, build_model, model_info

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class PinocchioDynamics:
    """Rigid-body dynamics of one robot by Pinocchio: one ``computeAllTerms`` pass per tick (CRBA
    for A, RNEA for b + g and g, joint Jacobians, and the joint accelerations at q̈ = 0 that give
    the frame drifts J̇q̇), then the frame placements of the frames asked for."""

    def __init__(self, robot: RobotDescription) -> None:
        self._model = build_model(robot)
        self._data = self._model.createData()
        self._info, self._pin_frame = model_info(robot)
        self._n = self._model.nv
        self._configuration = Configuration.of(self._model)
        # Pinocchio < 4 fills only the upper triangle of data.M.
        self._symmetrise = int(pin.__version__.split(".")[0]) < 4

    @property
    def model(self) -> ModelInfo:
        """The static model description."""
        return self._info

    def compute(self, q: np.ndarray, dq: np.ndarray, frames: Sequence[int] = ()) -> DynamicsState:
        """State at (q (n,) rad, q̇ (n,) rad/s) with the FrameState of each ModelInfo frame id."""
        n = self._n
        q = joint_vector("q", q, n)
        dq = joint_vector("dq", dq, n)
        model, data = self._model, self._data
        pin.computeAllTerms(model, data, self._configuration.to_pinocchio(q), dq)
        mass = np.triu(data.M) + np.triu(data.M, 1).T if self._symmetrise else data.M.copy()
        states = {}
        if frames:
            pin.updateFramePlacements(model, data)
        for frame_id in frames:
            if not isinstance(frame_id, (int, np.integer)) or not 0 <= frame_id < len(
                self._pin_frame
            ):
                raise TaskError(
                    f"frame id {frame_id!r} is not a frame of {self._info.name!r}; ids come from "
                    f"ModelInfo.frame_id(name), names: {', '.join(self._info.frame_names)}"
                )
            pin_id = self._pin_frame[frame_id]
            placement = data.oMf[pin_id]
            states[frame_id] = FrameState(
                position_in_world=frozen(placement.translation.copy()),  # views into data: copy
                rotation_in_world=frozen(placement.rotation.copy()),
                velocity_in_world=frozen(
                    pin.getFrameVelocity(model, data, pin_id, _WORLD_ALIGNED).vector.copy()
                ),
                jacobian_in_world=frozen(pin.getFrameJacobian(model, data, pin_id, _WORLD_ALIGNED)),
                drift_in_world=frozen(
                    pin.getFrameClassicalAcceleration(
                        model, data, pin_id, _WORLD_ALIGNED
                    ).vector.copy()
                ),
            )
        return DynamicsState.from_backend(q, dq, mass, data.nle.copy(), data.g.copy(), states)
