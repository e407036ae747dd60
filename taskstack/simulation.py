"""The simulator backend protocol: what the closed-loop runner needs from a physics engine.

A simulator is built from a robot description by the factory registered under its name through the
``taskstack_register_simulators`` hook, e.g. ``registry().simulators.get_obj("integrator")(robot)``.
Joint vectors are ordered as the robot's ``ModelInfo.joint_names`` (backends map their own joints
by name).

What a simulator models, by default: the rigid-body dynamics of the URDF and nothing else, so that
every simulator steps the controller's model ``A q̈ + b + g = τ``. **Simulators model no joint
limits, damping, friction or contacts unless asked**: no joint position limits and no joint speed
clamp (the URDF limits are for the controller and for tasks to respect, not a hidden constraint of
one engine), no joint damping or armature, no friction (friction a user wants is the runner's
:class:`JointFriction`, applied the same way on every simulator), no contacts, and the torques are
not clamped to the URDF effort limits. An engine-specific option may switch one on, documented by its
backend: e.g. ``joint_limits=True`` on the ``mujoco`` simulator (soft limit constraints) and on the
``pybullet`` simulator (hard limit constraints and Bullet's joint-speed clamp); the embedded
``integrator`` has none. Backends load the URDF themselves; the order of q is Pinocchio's
(:func:`taskstack.robot_model.robot_model`), their joints mapped to it by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from taskstack.errors import DivergenceError, ShapeError, ValueRangeError
from taskstack.validation import as_array

#: A joint speed above this (rad/s, about 160 turns a second) is a simulation that diverged.
RUNAWAY_SPEED = 1e3


@dataclass(frozen=True)
class SimulatorState:
    """Measured joint state. Every simulator returns its state as one, so every simulator
    detects divergence the same way: a non-finite state, or a joint faster than
    :data:`RUNAWAY_SPEED`, raises :class:`~taskstack.errors.DivergenceError` (a SimulatorError)
    naming the time and the state.

    Attributes:
        time: simulated time, s.
        q: joint positions (n,), rad.
        dq: joint velocities (n,), rad/s.
    """

    time: float
    q: np.ndarray
    dq: np.ndarray

    def __post_init__(self) -> None:
        finite = bool(np.isfinite(self.q).all() and np.isfinite(self.dq).all())
        if not math.isfinite(self.time):
            raise DivergenceError(f"the simulation's time is not finite: {self.time}")
        if finite and float(np.max(np.abs(self.dq), initial=0.0)) <= RUNAWAY_SPEED:
            return
        with np.printoptions(precision=4):
            state = f"q = {np.asarray(self.q)} rad, q̇ = {np.asarray(self.dq)} rad/s"
        if not finite:
            raise DivergenceError(f"the simulation diverged at t = {self.time:.6g} s: {state}")
        j = int(np.argmax(np.abs(self.dq)))
        raise DivergenceError(
            f"the simulation diverged at t = {self.time:.6g} s: joint {j} moves at "
            f"{float(self.dq[j]):.4g} rad/s (runaway above {RUNAWAY_SPEED:g} rad/s); {state}"
        )


@dataclass(frozen=True)
class JointSpaceTerms:
    """The engine's own ``A q̈ + b + g = τ`` at one state, for parity checks against the controller's
    dynamics model (joint order of the robot model).

    Attributes:
        mass_matrix: A (n, n).
        bias: b (n,), Coriolis and centrifugal, N·m.
        gravity: g (n,), N·m.
    """

    mass_matrix: np.ndarray
    bias: np.ndarray
    gravity: np.ndarray


@runtime_checkable
class ReportsDynamics(Protocol):
    """Optional: a simulator that can report its own joint-space dynamics (all shipped ones do)."""

    def dynamics_terms(self, q: np.ndarray, dq: np.ndarray) -> JointSpaceTerms:
        """A, b, g of the simulated model at (q, q̇); does not change the simulation state."""
        ...


@runtime_checkable
class SimulatorBackend(Protocol):
    """A closed-loop physics engine driven by joint torques.

    Built by ``factory(robot: RobotDescription, dt: float = 0.002)`` from the registry; it loads the
    robot's URDF itself (the same file the dynamics backend reads) and maps joints by name.
    """

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joints in the order of q, as in the robot model."""
        ...

    @property
    def dt(self) -> float:
        """Integration step, s."""
        ...

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        ...

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> SimulatorState:
        """Set the joint state (time back to 0) and return it."""
        ...

    def state(self) -> SimulatorState:
        """The current joint state."""
        ...

    def step(self, tau: np.ndarray) -> SimulatorState:
        """Apply joint torques tau (n,), N·m, for one step of dt; return the new state."""
        ...

    def close(self) -> None:
        """Release the engine's resources."""
        ...


@dataclass(frozen=True)
class JointFriction:
    """Joint friction as an explicit torque, applied the same way on every simulator.

    Simulators are loaded with all their own damping, armature and friction set to zero (so that
    they match the controller's model); friction a user wants is this term instead, which the
    runner subtracts from the commanded torque before each simulator step::

        τ_applied = τ − viscous ⊙ q̇ − coulomb ⊙ tanh(q̇ / velocity_scale)

    Applied explicitly (from the measured q̇), it is stable only while ``dt · c / I < 2`` for each
    joint, with c = viscous + coulomb / velocity_scale its effective damping and I the joint's
    smallest effective inertia: light wrist joints need small coefficients or a smaller dt.

    Attributes:
        viscous: (n,) or scalar, N·m·s/rad.
        coulomb: (n,) or scalar, N·m (smoothed by tanh so the torque stays continuous).
        velocity_scale: rad/s, width of the Coulomb smoothing.
    """

    viscous: np.ndarray | float = 0.0
    coulomb: np.ndarray | float = 0.0
    velocity_scale: float = 0.01

    def __post_init__(self) -> None:
        for name in ("viscous", "coulomb"):
            value = as_array(f"friction {name}", np.atleast_1d(getattr(self, name)), (None,))
            if np.any(value < 0):
                raise ValueRangeError(f"friction {name} must be >= 0, got {value}")
            object.__setattr__(self, name, value)
        if not self.velocity_scale > 0:
            raise ValueRangeError(f"velocity_scale must be > 0, got {self.velocity_scale}")

    def check(self, n: int) -> None:
        """ShapeError unless the coefficients are scalars or have one entry per joint (n)."""
        for name in ("viscous", "coulomb"):
            value = getattr(self, name)
            if value.shape not in ((1,), (n,)):
                raise ShapeError(
                    f"friction {name} must be a scalar or have shape ({n},) (one per joint), "
                    f"got {value.shape}"
                )

    def torque(self, dq: np.ndarray) -> np.ndarray:
        """Friction torque (n,), N·m, opposing q̇ (n,), rad/s."""
        return self.viscous * dq + self.coulomb * np.tanh(dq / self.velocity_scale)
