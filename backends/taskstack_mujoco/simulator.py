"""The MuJoCo simulator: the robot's URDF compiled by MuJoCo, stepped by joint torques.

The torques go to ``MjData.qfrc_applied`` (mapped by joint name), so they are not clamped to the
URDF effort limits (MuJoCo imports those as ``actuatorfrcrange``, which only bounds actuators),
exactly as in the embedded integrator. The model is the one of
:func:`taskstack_mujoco.model.build_model`: no damping, armature or friction, no contacts and, by
default, **no joint limits** (``mjDSBL_LIMIT``), as every simulator (see
:mod:`taskstack.simulation`). ``MujocoSimulator(robot, dt, joint_limits=True)`` keeps MuJoCo's own
limit handling: soft constraints, active only while a joint is beyond its URDF range, which let a
joint driven into its limit overshoot it slightly (engine-specific; the other simulators handle
limits differently).

Integration: MuJoCo's default ``Euler`` integrator. With no joint damping its implicit-damping
correction is skipped and it is plain semi-implicit Euler, as the embedded integrator:
``q̈ = A⁻¹(τ − b − g + τ_constraint)``, ``q̇ ← q̇ + dt q̈``, ``q ← q + dt q̇`` (the new velocity);
``τ_constraint`` is zero unless ``joint_limits=True`` and a joint is beyond its range.
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from taskstack.errors import DivergenceError, MissingDependencyError, TaskstackError
from taskstack.robots import RobotDescription
from taskstack.simulation import JointSpaceTerms, SimulatorState
from taskstack.validation import as_array
from taskstack_mujoco.dynamics import joint_space_terms
from taskstack_mujoco.model import build_model, load_mujoco

if TYPE_CHECKING:
    import mujoco

DEFAULT_DT = 0.002


class NoDisplayError(TaskstackError, RuntimeError):
    """The MuJoCo viewer was asked for where no display is available."""


class MujocoSimulator:
    """Closed-loop MuJoCo simulation of a fixed-base arm in free space, stepped by joint torques.

    Args:
        robot: the robot description (its URDF is compiled by MuJoCo).
        dt: integration step, s.
        joint_limits: enforce the URDF joint ranges with MuJoCo's soft limit constraints. Default
            False: no joint limits, as on every simulator (the controller keeps joints in range).
    """

    def __init__(
        self, robot: RobotDescription, dt: float = DEFAULT_DT, *, joint_limits: bool = False
    ) -> None:
        self._mj = load_mujoco()
        self._model, _, self._joints = build_model(robot, dt, joint_limits=joint_limits)
        #: What the set-up changed in the robot's model to make it the controller's, one line each.
        self.normalisation: tuple[str, ...] = self._joints.changes
        self._data = self._mj.MjData(self._model)
        self._scratch = self._mj.MjData(self._model)  # for dynamics_terms: the state stays intact
        self._model.opt.disableflags |= int(self._mj.mjtDisableBit.mjDSBL_AUTORESET)
        self._dt = float(self._model.opt.timestep)
        self._name = robot.name
        self._viewer: Any = None
        self.reset(np.array(robot.home_q, dtype=float))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joints in the order of q."""
        return self._joints.names

    @property
    def dt(self) -> float:
        """Integration step, s."""
        return self._dt

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        return self._steps * self._dt

    @property
    def mujoco_model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (e.g. to change ``opt``; joint maps stay valid)."""
        return self._model

    @property
    def mujoco_data(self) -> mujoco.MjData:
        """The simulation's MjData (read it; :meth:`reset` and :meth:`step` write it)."""
        return self._data

    def dynamics_terms(self, q: np.ndarray, dq: np.ndarray) -> JointSpaceTerms:
        """A (n, n), b (n,), g (n,) of the simulated model at (q rad, q̇ rad/s), on a scratch MjData."""
        n = len(self._joints.names)
        q, dq = as_array("q", q, (n,)), as_array("dq", dq, (n,))
        mass, bias, gravity = joint_space_terms(self._model, self._scratch, self._joints, q, dq)
        return JointSpaceTerms(mass, bias, gravity)

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> SimulatorState:
        """Set q (n,) rad and q̇ (n,) rad/s (default 0); time back to 0."""
        n = len(self._joints.names)
        q = as_array("q", q, (n,))
        dq = np.zeros(n) if dq is None else as_array("dq", dq, (n,))
        mj, data = self._mj, self._data
        mj.mj_resetData(self._model, data)
        data.qpos[self._joints.qpos] = q
        data.qvel[self._joints.dof] = dq
        mj.mj_forward(self._model, data)  # consistent kinematics for viewers and readers
        self._steps = 0
        return self.state()

    def state(self) -> SimulatorState:
        """The current joint state (copies)."""
        data = self._data
        return SimulatorState(
            self.time, data.qpos[self._joints.qpos].copy(), data.qvel[self._joints.dof].copy()
        )

    def step(self, tau: np.ndarray) -> SimulatorState:
        """Apply tau (n,), N·m, for one step of dt (``mj_step``); return the new state.

        Raises DivergenceError (a SimulatorError and a NonFiniteError) if the simulation
        diverged: MuJoCo flagged a position, velocity or acceleration as NaN or beyond 1e10 (its
        silent auto-reset is disabled), the state is not finite, or a joint runs away.
        """
        tau = as_array("tau", tau, (len(self._joints.names),))
        data = self._data
        flagged = self._bad_state_warnings()
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[self._joints.dof] = tau
        self._mj.mj_step(self._model, data)
        self._steps += 1
        data.time = self.time  # steps · dt, as the embedded integrator counts it
        finite = np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
        if self._bad_state_warnings() != flagged or not finite:
            raise DivergenceError(
                f"MuJoCo simulation of {self._name!r} diverged at t = {self.time:.6g} s "
                f"(tau = {tau}, q̈ = {data.qacc[self._joints.dof]}); reset() it to continue"
            )
        return self.state()

    def _bad_state_warnings(self) -> int:
        warnings = self._data.warning
        kinds = self._mj.mjtWarning
        return sum(
            int(warnings[int(kind)].number)
            for kind in (kinds.mjWARN_BADQPOS, kinds.mjWARN_BADQVEL, kinds.mjWARN_BADQACC)
        )

    def launch_viewer(self) -> Any:
        """Open MuJoCo's passive viewer on this simulation and return its handle.

        The caller refreshes it with ``handle.sync()`` after steps (``sync`` also copies GUI edits,
        e.g. option flags and mouse perturbations, back into the simulation); :meth:`close` closes
        it. On macOS the script must run under ``mjpython``. Raises
        NoDisplayError when no display is available (Linux without ``DISPLAY`` / ``WAYLAND_DISPLAY``,
        or a viewer that fails to start), MissingDependencyError if mujoco has no viewer.
        """
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            raise NoDisplayError(
                "the MuJoCo viewer needs a display: neither DISPLAY nor WAYLAND_DISPLAY is set. "
                "Run on a desktop session (or under xvfb-run), or simulate without a viewer"
            )
        try:
            import mujoco.viewer
        except ImportError as exc:
            raise MissingDependencyError(
                f"the MuJoCo viewer is not available ({exc}); install it with: "
                "pip install 'taskstack[mujoco]'"
            ) from None
        try:
            self._viewer = mujoco.viewer.launch_passive(self._model, self._data)
        except Exception as exc:  # GLFW without a usable display, macOS without mjpython, ...
            raise NoDisplayError(f"the MuJoCo viewer failed to start: {exc}") from exc
        return self._viewer

    def close(self) -> None:
        """Close the viewer, if one was launched (MjModel and MjData are freed with the object)."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
