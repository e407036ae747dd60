"""``taskstack check ROBOT``: does every simulator simulate the controller's model of this robot?

For a robot (a registered name, a URDF path or a description), at random states in its joint
limits: the joint-space dynamics each simulator reports (A, b, g, :class:`ReportsDynamics`) against
the controller's (Pinocchio), and one step from the same state and torque against the embedded
integrator; with what each simulator's set-up changed in the robot's model (``normalisation``:
damping zeroed, links without inertia made massless, ...). A simulator that cannot load the robot
is reported with its error.

    report = check_robot("ur5")
    print(report.table()); report.passed
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from taskstack.dynamics import DynamicsBackend
from taskstack.errors import TaskstackError, ValueRangeError
from taskstack.robots import RobotDescription
from taskstack.robots import load as load_robot
from taskstack.simulation import ReportsDynamics

#: A, b, g must agree to this, relative to the largest entry of the controller's.
DYNAMICS_RTOL = 1e-8
#: One step must agree with the integrator's to this, rad and rad/s.
STEP_ATOL = 1e-9


@dataclass(frozen=True)
class SimulatorParity:
    """One simulator against the controller's model.

    Attributes:
        simulator: its registry name.
        mass_error, bias_error, gravity_error: max |X_sim − X| / max |X| over the states
            (NaN where the simulator does not report its dynamics).
        step_error: max over the states of |q − q_int| (rad) and |q̇ − q̇_int| (rad/s) after one
            step of dt from the same state and torque as the integrator.
        normalisation: what its set-up changed in the robot's model, one line each.
        error: why it could not load or step the robot (None when it could).
        passed: every figure within the tolerances.
    """

    simulator: str
    mass_error: float
    bias_error: float
    gravity_error: float
    step_error: float
    normalisation: tuple[str, ...]
    error: str | None
    passed: bool


@dataclass(frozen=True)
class ParityReport:
    """:func:`check_robot`'s result."""

    robot: str
    states: int
    simulators: tuple[SimulatorParity, ...]
    dynamics_rtol: float
    step_atol: float
    loading: tuple[str, ...] = ()  # what loading the robot changed (RobotDescription.notes)

    @property
    def passed(self) -> bool:
        """Every simulator passed."""
        return all(s.passed for s in self.simulators)

    def table(self) -> str:
        """A readable report."""
        lines = [
            f"robot {self.robot}: {self.states} random states; A, b, g relative error (tolerance "
            f"{self.dynamics_rtol:g}), one step against the integrator (tolerance "
            f"{self.step_atol:g} rad, rad/s)",
        ]
        lines.extend(f"  loaded: {note}" for note in self.loading)
        lines.append(f"  {'simulator':<12} {'A':>9} {'b':>9} {'g':>9} {'step':>9}  result")
        for s in self.simulators:
            if s.error is not None:
                lines.append(f"  {s.simulator:<12} {'—':>9} {'—':>9} {'—':>9} {'—':>9}  FAIL")
                lines.append(f"      cannot run: {s.error}")
                continue
            figures = " ".join(
                f"{x:9.1e}" if math.isfinite(x) else f"{'n/a':>9}"
                for x in (s.mass_error, s.bias_error, s.gravity_error, s.step_error)
            )
            lines.append(f"  {s.simulator:<12} {figures}  {'pass' if s.passed else 'FAIL'}")
            lines.extend(f"      normalised: {change}" for change in s.normalisation)
        lines.append("passed" if self.passed else "FAILED")
        return "\n".join(lines)


def check_robot(
    robot: str | os.PathLike[str] | RobotDescription,
    *,
    simulators: Sequence[str] | None = None,
    states: int = 5,
    seed: int = 0,
    dynamics_rtol: float = DYNAMICS_RTOL,
    step_atol: float = STEP_ATOL,
) -> ParityReport:
    """The parity of every simulator (default: every registered one) with the controller's model
    of ``robot`` (:func:`taskstack.robots.load`), at ``states`` (≥ 1) random states. A, b, g are
    compared relative to the largest entry of each, or of A (N·m per rad/s²) where that is larger
    (b or g may vanish: a base joint, a horizontal arm)."""
    from taskstack.plugins import registry

    if isinstance(states, bool) or not isinstance(states, int) or states < 1:
        raise ValueRangeError(
            f"states must be an int >= 1 (random states to check), got {states!r}"
        )
    description = load_robot(robot)
    reg = registry()
    dynamics = reg.dynamics.get_obj("pinocchio")(description)
    model = dynamics.model
    rng = np.random.default_rng(seed)
    lower = np.where(np.isfinite(model.position_lower), model.position_lower, -np.pi)
    upper = np.where(np.isfinite(model.position_upper), model.position_upper, np.pi)
    effort = np.where(np.isfinite(model.effort_limit), model.effort_limit, 10.0)
    samples = [
        (
            rng.uniform(lower, upper),
            rng.uniform(-1.0, 1.0, model.nv),
            rng.uniform(-0.1, 0.1) * effort,
        )
        for _ in range(states)
    ]
    reference = reg.simulators.get_obj("integrator")(description)
    expected_steps = []
    for q, dq, tau in samples:
        reference.reset(q, dq)
        after = reference.step(tau)
        expected_steps.append((after.q, after.dq))
    reference.close()
    names = list(reg.simulators) if simulators is None else list(simulators)
    rows = []
    for name in names:
        rows.append(
            _check_one(
                name, description, dynamics, samples, expected_steps, dynamics_rtol, step_atol
            )
        )
    return ParityReport(
        description.name, states, tuple(rows), dynamics_rtol, step_atol, description.notes
    )


def _check_one(
    name: str,
    description: RobotDescription,
    dynamics: DynamicsBackend,
    samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    expected_steps: list[tuple[np.ndarray, np.ndarray]],
    dynamics_rtol: float,
    step_atol: float,
) -> SimulatorParity:
    from taskstack.plugins import registry

    try:
        sim = registry().simulators.get_obj(name)(description)
    except TaskstackError as exc:
        return SimulatorParity(name, *(math.nan,) * 4, (), str(exc), False)
    try:
        errors = {"A": 0.0, "b": 0.0, "g": 0.0}
        reporting = sim if isinstance(sim, ReportsDynamics) else None
        reports = reporting is not None
        step = 0.0
        for (q, dq, tau), (q_next, dq_next) in zip(samples, expected_steps, strict=True):
            if reporting is not None:
                ours = dynamics.compute(q, dq)
                theirs = reporting.dynamics_terms(q, dq)
                torque = float(np.abs(ours.mass_matrix).max())  # A · 1 rad/s²: a torque scale
                for key, mine, other in (
                    ("A", ours.mass_matrix, theirs.mass_matrix),
                    ("b", ours.bias, theirs.bias),
                    ("g", ours.gravity, theirs.gravity),
                ):
                    scale = max(float(np.abs(mine).max()), torque, 1e-12)
                    errors[key] = max(errors[key], float(np.abs(other - mine).max()) / scale)
            sim.reset(q, dq)
            after = sim.step(tau)
            step = max(
                step, float(np.abs(after.q - q_next).max()), float(np.abs(after.dq - dq_next).max())
            )
    except TaskstackError as exc:
        sim.close()
        return SimulatorParity(name, *(math.nan,) * 4, (), str(exc), False)
    sim.close()
    figures = (errors["A"], errors["b"], errors["g"]) if reports else (math.nan,) * 3
    passed = all(not x > dynamics_rtol for x in figures) and step <= step_atol
    changes = tuple(getattr(sim, "normalisation", ()))
    return SimulatorParity(name, *figures, step, changes, None, passed)
