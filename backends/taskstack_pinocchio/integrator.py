"""The embedded simulator: Pinocchio forward dynamics (ABA) and semi-implicit Euler.

``q̈ = A⁻¹(τ − b − g)``, then ``q̇ ← q̇ + dt q̈``, ``q ← q + dt q̇`` (new velocity): symplectic, the
scheme MuJoCo's default Euler integrator also uses for the positions.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from taskstack.robots import RobotDescription
from taskstack.simulation import JointSpaceTerms, SimulatorState
from taskstack.validation import as_array, as_positive
from taskstack_pinocchio.model import Configuration, build_model

DEFAULT_DT = 0.002


class EulerIntegrator:
    """Closed-loop simulation of a fixed-base arm without contacts, stepped by joint torques."""

    def __init__(self, robot: RobotDescription, dt: float = DEFAULT_DT) -> None:
        self._model = build_model(robot)
        self._data = self._model.createData()
        self._dt = as_positive("dt", dt)
        self._joint_names = tuple(self._model.names[j] for j in range(1, self._model.njoints))
        self._configuration = Configuration.of(self._model)
        #: What the set-up changed in the robot's model: nothing (it is the controller's model).
        self.normalisation: tuple[str, ...] = ()
        self.reset(np.array(robot.home_q, dtype=float))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joints in the order of q."""
        return self._joint_names

    @property
    def dt(self) -> float:
        """Integration step, s."""
        return self._dt

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        return self._time

    def dynamics_terms(self, q: np.ndarray, dq: np.ndarray) -> JointSpaceTerms:
        """A, b, g of the integrated model at (q, q̇)."""
        n = self._model.nv
        q, dq = as_array("q", q, (n,)), as_array("dq", dq, (n,))
        data = self._model.createData()
        q = self._configuration.to_pinocchio(q)
        upper = pin.crba(self._model, data, q)
        gravity = pin.computeGeneralizedGravity(self._model, data, q).copy()
        bias = pin.nonLinearEffects(self._model, data, q, dq) - gravity
        return JointSpaceTerms(np.triu(upper) + np.triu(upper, 1).T, bias, gravity)

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> SimulatorState:
        """Set q (n,) rad and q̇ (n,) rad/s (default 0); time back to 0."""
        n = self._model.nv
        self._q = as_array("q", q, (n,)).copy()
        self._dq = np.zeros(n) if dq is None else as_array("dq", dq, (n,)).copy()
        self._time = 0.0
        self._steps = 0
        return self.state()

    def state(self) -> SimulatorState:
        """The current joint state (copies)."""
        return SimulatorState(self._time, self._q.copy(), self._dq.copy())

    def step(self, tau: np.ndarray) -> SimulatorState:
        """Apply tau (n,), N·m, for one step."""
        tau = as_array("tau", tau, (self._model.nv,))
        ddq = pin.aba(
            self._model, self._data, self._configuration.to_pinocchio(self._q), self._dq, tau
        )
        self._dq = self._dq + self._dt * ddq
        self._q = (
            self._q + self._dt * self._dq
        )  # pin.integrate for one-DOF joints, angles unwrapped
        self._steps += 1
        self._time = self._steps * self._dt
        return self.state()

    def close(self) -> None:
        """Nothing to release."""
