"""The MuJoCo dynamics backend: one :class:`~taskstack.dynamics.DynamicsState` per tick, computed by
MuJoCo's own algorithms on the model the MuJoCo simulator steps.

Per tick, on one ``MjData`` reused every tick (q̇ = 0 first, for g):

* ``mj_kinematics``, ``mj_comPos``, ``mj_makeM`` (CRB), then ``mj_fullM``: A (``mjData.qM`` is gone
  in MuJoCo 4; the inertia lives in the CSR ``mjData.M``);
* ``mj_comVel`` and ``mj_rne`` (q̈ = 0) at q̇: b + g (= ``qfrc_bias``), one pass; g alone (RNE at
  q̇ = 0, on a second ``MjData``) only when something reads ``state.gravity`` or ``state.bias``;
* per frame: ``mj_jacBody`` (world-aligned, at the body origin ``xpos``; rows [linear; angular]) and
  ``mj_jacDot`` at the same point, times q̇: the drift J̇q̇, the classical acceleration at q̈ = 0
  (MuJoCo ≥ 3.3 includes the motion of the point itself, so d/dt(J) is the total derivative).

Frames are MuJoCo bodies (URDF links), named as Pinocchio names its frames: every link, every URDF
joint (the frame of its child link) and ``universe`` (the root link, fixed to the world).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from taskstack.dynamics import DynamicsState, FrameState, ModelInfo, frozen, joint_vector
from taskstack.errors import TaskError
from taskstack.robots import RobotDescription
from taskstack_mujoco.model import JointMap, body_ids, build_model, load_mujoco

if TYPE_CHECKING:
    import mujoco


def joint_space_terms(
    model: mujoco.MjModel, data: mujoco.MjData, joints: JointMap, q: np.ndarray, dq: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A (n, n), b (n,), g (n,) at (q rad, q̇ rad/s), robot joint order; leaves ``data`` at (q, q̇).

    After the call, ``data`` holds the kinematics, ``cdof_dot`` and ``M`` of (q, q̇), ready for
    ``mj_jac*`` and ``mj_jacDot``. ``q`` and ``dq`` must already be checked, shape (n,).
    """
    gravity = gravity_torque(model, data, joints, q)
    mass, nonlinear = mass_and_nonlinear(model, data, joints, q, dq)
    return mass, nonlinear - gravity, gravity


def mass_and_nonlinear(
    model: mujoco.MjModel, data: mujoco.MjData, joints: JointMap, q: np.ndarray, dq: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A (n, n) and b + g (n,) at (q, q̇), robot joint order, in one RNE pass; leaves ``data`` at
    (q, q̇) with its kinematics, ``cdof_dot`` and ``M``."""
    mj = load_mujoco()
    data.qpos[joints.qpos] = q
    data.qvel[:] = 0.0
    data.qvel[joints.dof] = dq
    mj.mj_kinematics(model, data)
    mj.mj_comPos(model, data)
    mj.mj_makeM(model, data)
    mj.mj_comVel(model, data)
    nonlinear = np.zeros(model.nv)
    mj.mj_rne(model, data, 0, nonlinear)  # q̈ = 0: b + g, MuJoCo's qfrc_bias
    full = np.zeros((model.nv, model.nv))
    mj.mj_fullM(model, data, full)
    dof = joints.dof
    return full[np.ix_(dof, dof)], nonlinear[dof]


def gravity_torque(
    model: mujoco.MjModel, data: mujoco.MjData, joints: JointMap, q: np.ndarray
) -> np.ndarray:
    """g (n,) at q: RNE at q̇ = 0, q̈ = 0 (overwrites ``data``)."""
    mj = load_mujoco()
    data.qpos[joints.qpos] = q
    data.qvel[:] = 0.0
    mj.mj_kinematics(model, data)
    mj.mj_comPos(model, data)
    mj.mj_comVel(model, data)
    gravity = np.zeros(model.nv)
    mj.mj_rne(model, data, 0, gravity)
    return gravity[joints.dof]


class MujocoDynamics:
    """Rigid-body dynamics of one robot by MuJoCo (CRB, RNE, body Jacobians and their derivatives).

    Uses the model of :func:`taskstack_mujoco.model.build_model` (no damping, armature or friction,
    which the equation ``A q̈ + b + g = τ`` has no place for).
    """

    def __init__(self, robot: RobotDescription) -> None:
        self._mj = load_mujoco()
        self._model, rigid, self._joints = build_model(robot)
        self._data = self._mj.MjData(self._model)
        self._scratch = self._mj.MjData(self._model)  # for g, on demand
        self._info = rigid.model_info(robot.name)
        self._body = body_ids(self._mj, self._model, rigid, f"robot {robot.name!r}")
        nv = self._model.nv
        self._jacp, self._jacr = np.zeros((3, nv)), np.zeros((3, nv))
        self._dotp, self._dotr = np.zeros((3, nv)), np.zeros((3, nv))

    @property
    def model(self) -> ModelInfo:
        """The static model description."""
        return self._info

    @property
    def mujoco_model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (read it, do not change it)."""
        return self._model

    def compute(self, q: np.ndarray, dq: np.ndarray, frames: Sequence[int] = ()) -> DynamicsState:
        """State at (q (n,) rad, q̇ (n,) rad/s) with the FrameState of each ModelInfo frame id."""
        n = self._info.nv
        q = joint_vector("q", q, n)
        dq = joint_vector("dq", dq, n)
        mj, model, data, dof = self._mj, self._model, self._data, self._joints.dof
        mass, nonlinear = mass_and_nonlinear(model, data, self._joints, q, dq)
        dq_mujoco = data.qvel.copy()
        states = {}
        for frame_id in frames:
            if not isinstance(frame_id, (int, np.integer)) or not 0 <= frame_id < len(self._body):
                raise TaskError(
                    f"frame id {frame_id!r} is not a frame of {self._info.name!r}; ids come from "
                    f"ModelInfo.frame_id(name), names: {', '.join(self._info.frame_names)}"
                )
            body = self._body[frame_id]
            origin = data.xpos[body].copy()
            mj.mj_jacBody(model, data, self._jacp, self._jacr, body)
            mj.mj_jacDot(model, data, self._dotp, self._dotr, origin, body)
            jacobian = np.vstack((self._jacp[:, dof], self._jacr[:, dof]))
            drift = np.concatenate((self._dotp @ dq_mujoco, self._dotr @ dq_mujoco))
            states[int(frame_id)] = FrameState(
                position_in_world=frozen(origin),
                rotation_in_world=frozen(data.xmat[body].reshape(3, 3).copy()),
                velocity_in_world=frozen(jacobian @ dq),
                jacobian_in_world=frozen(jacobian),
                drift_in_world=frozen(drift),
            )
        scratch = self._scratch

        def gravity() -> np.ndarray:  # only when asked: b and g apart are for tests and logs
            return gravity_torque(model, scratch, self._joints, q)

        return DynamicsState.from_backend(q, dq, mass, nonlinear, gravity, states)
