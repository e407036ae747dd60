"""The checks of :mod:`taskstack.testing`: a task class, a robot description, a simulator.

Tasks are checked on their ``example(model)`` at random states (``random_state``: inside 80 % of
each joint's range, ~1 rad/s per joint), entered at each state as a Controller enters a task
(``on_insert``: a target left unset holds the value there). Around that target the error is
``target − x``, so ``J v = −d(error)/ds`` along
``q + s v`` (along ``q̇ + s v`` for a velocity-level task), and the drift is
``d/ds J(q + s q̇) q̇``: both are compared with central differences.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from taskstack.dynamics import DynamicsBackend, DynamicsState, ModelInfo
from taskstack.errors import ConformanceError, TaskError
from taskstack.plugins import registry
from taskstack.robots import RobotDescription, load
from taskstack.tasks import Task, TaskBase
from taskstack.tasks.base import TaskEvaluation

#: Finite-difference step, rad (rad/s for a velocity-level task).
FD_STEP = 1e-6
#: Largest |J v − FD| and |drift − FD| taken, in the task's units per rad (per rad/s), relative
#: to the size of J v or the drift where that is above 1.
FD_TOLERANCE = 1e-7


@dataclass(frozen=True)
class TaskConformance:
    """What :func:`check_task` measured.

    Attributes:
        task: the class's name; robot: the robot's name.
        blocks: the block names seen (over every state).
        states: random states checked.
        jacobian_error: largest |J v − FD(error)| over blocks, states and directions.
        drift_error: largest |drift − FD(J) q̇|.
        activation_step: largest change of a block's activation between samples 2e-3 s apart
            along q + s q̇ through the first state (continuity: it shrinks with the spacing,
            checked); NaN for a task that declares ``continuous_activation = False``.
    """

    task: str
    robot: str
    blocks: tuple[str, ...]
    states: int
    jacobian_error: float
    drift_error: float
    activation_step: float


@dataclass(frozen=True)
class RobotConformance:
    """What :func:`check_robot_description` measured: the robot, its joint count, and the
    smallest eigenvalue of its mass matrix at home (kg·m²)."""

    robot: str
    joints: int
    smallest_inertia: float


@dataclass(frozen=True)
class SimulatorConformance:
    """What :func:`check_simulator` measured: the simulator, the robot, and the parity table
    (:meth:`taskstack.check.ParityReport.table`)."""

    simulator: str
    robot: str
    table: str


def registered(kind: str, plugin: str | None = None) -> list[str]:
    """Names registered in catalog ``kind`` ("tasks", "robots", "dynamics", "simulators",
    "scenarios"), sorted; with ``plugin``, only those its entry point (the name in the plugin's
    ``[project.entry-points.taskstack]``) registered."""
    catalogs = registry().catalogs()
    if kind not in catalogs:
        raise TaskError(f"unknown catalog {kind!r}; catalogs: {', '.join(catalogs)}")
    loaded = sorted(p.name for p in registry().plugins)
    if plugin is not None and plugin not in loaded:
        raise TaskError(
            f"no plugin {plugin!r} is loaded; loaded: {', '.join(loaded)} (is it installed? "
            "pip install -e . in the plugin's folder)"
        )
    catalog = catalogs[kind]
    return sorted(n for n, e in catalog.items() if plugin is None or e.plugin == plugin)


def random_state(rng: np.random.Generator, model: ModelInfo) -> tuple[np.ndarray, np.ndarray]:
    """A configuration inside 80 % of each joint's range (±π for a joint without limits), rad,
    and a velocity of up to 1 rad/s per joint."""
    lower = np.where(np.isfinite(model.position_lower), model.position_lower, -np.pi)
    upper = np.where(np.isfinite(model.position_upper), model.position_upper, np.pi)
    middle, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    q = rng.uniform(middle - 0.8 * half, middle + 0.8 * half)
    return q, rng.uniform(-1.0, 1.0, size=len(q))


def check_task(
    task: str | type[TaskBase],
    robot: str | os.PathLike[str] | RobotDescription = "arm6",
    *,
    dynamics: str = "pinocchio",
    states: int = 3,
    seed: int = 0,
    tolerance: float = FD_TOLERANCE,
) -> TaskConformance:
    """Check a task class (or a registered task's name) on ``robot`` through its ``example``.

    At each random state, per block: J (m, n), drift and command (m,) finite, activation in
    [0, 1]; the evaluation a pure function of (state, t); ``f̂ = f* + J A⁻¹(b + g) − J̇q̇`` where
    h > 0 (none where h = 0); an error, zero at the first tick for a one-block task (entered
    there: an unset target holds); J and the drift against central differences (to
    ``tolerance``); the activation continuous along a path. Raises ConformanceError naming the failure."""
    cls = registry().tasks.get_obj(task) if isinstance(task, str) else task
    label = cls.__name__ if isinstance(cls, type) else repr(cls)
    if not (isinstance(cls, type) and issubclass(cls, TaskBase)):
        raise ConformanceError(f"{label}: a task is a subclass of taskstack.tasks.TaskBase")
    description = load(robot)
    backend = registry().dynamics.get_obj(dynamics)(description)
    model = backend.model
    where = f"task {label} on robot {description.name!r}"
    example = inspect.getattr_static(cls, "example")
    if not isinstance(example, classmethod):
        raise ConformanceError(
            f"{where}: {label}.example must be a classmethod (@classmethod, taking cls and the "
            "robot model), got " + type(example).__name__
        )
    if example.__func__ is TaskBase.__dict__["example"].__func__:
        raise ConformanceError(
            f"{where}: {label} defines no example(model); add a classmethod returning a valid "
            "instance for the robot model (a target left unset holds where it enters), e.g.\n"
            f"    @classmethod\n    def example(cls, model):\n        return cls(...)"
        )
    rng = np.random.default_rng(seed)
    blocks: set[str] = set()
    worst_jacobian = worst_drift = 0.0
    worst_step = 0.0 if cls.continuous_activation else float("nan")  # nan: not checked
    blocks_checked_for_continuity = False
    for _ in range(states):
        instance = _example(cls, model, where)
        q, dq = random_state(rng, model)
        frames = _frames(instance, model, where)
        state = backend.compute(q, dq, frames)
        _insert(instance, state, where)
        parts = _evaluate(instance, state, where)
        if isinstance(instance, Task):
            names = [p for p, _ in parts]
            if names != [instance.name]:
                raise ConformanceError(
                    f"{where}: a Task has one block named {instance.name!r}, got {names}"
                )
            _expect(
                parts[0][1].jacobian.shape == (instance.dim, model.nv),
                where,
                f"J has shape {parts[0][1].jacobian.shape}, expected (dim, n) = ({instance.dim}, {model.nv})",
            )
        again = dict(_evaluate(instance, state, where))
        for part, ev in parts:
            blocks.add(part)
            _check_block(part, ev, again[part], state, model.nv, where)
            if isinstance(instance, Task) and ev.error is not None:
                err = float(np.abs(ev.error).max(initial=0.0))
                _expect(
                    err < 1e-12,
                    where,
                    f"block {part!r}: error {err:.3g} at the first tick; "
                    "example() must leave its target unset (held where it enters the stack) "
                    "or set it to the value at the first state",
                )
        j, d = _finite_differences(instance, backend, q, dq, frames, parts, rng, tolerance, where)
        worst_jacobian, worst_drift = max(worst_jacobian, j), max(worst_drift, d)
        if instance.continuous_activation and not blocks_checked_for_continuity:  # 900 calls
            worst_step = _activation_continuity(instance, backend, q, dq, frames, where)
            blocks_checked_for_continuity = True
    return TaskConformance(
        label,
        description.name,
        tuple(sorted(blocks)),
        states,
        worst_jacobian,
        worst_drift,
        worst_step,
    )


def check_robot_description(
    robot: str | os.PathLike[str] | RobotDescription,
    *,
    dynamics: str = "pinocchio",
    torque_limits: bool = True,
) -> RobotConformance:
    """Check a robot: its URDF loads, its tool frame is a frame, its home configuration has one
    angle per joint strictly inside the limits, its mass matrix there is positive definite and
    (with ``torque_limits``) every joint has a finite torque limit."""
    description = load(robot)
    backend: DynamicsBackend = registry().dynamics.get_obj(dynamics)(description)
    model = backend.model
    where = f"robot {description.name!r}"
    _expect(description.urdf_path.is_file(), where, f"URDF {description.urdf_path} is not a file")
    _expect(
        description.tool_frame in model.frame_names,
        where,
        f"tool frame {description.tool_frame!r} is not a frame; frames: {', '.join(model.frame_names)}",
    )
    home = np.asarray(description.home_q)
    _expect(
        home.shape == (model.nv,),
        where,
        f"home_q has shape {home.shape}, expected ({model.nv},) for {list(model.joint_names)}",
    )
    inside = (home > model.position_lower) & (home < model.position_upper)
    _expect(
        bool(np.all(inside)),
        where,
        "home_q is not strictly inside the limits at joints "
        f"{[n for n, ok in zip(model.joint_names, inside, strict=True) if not ok]}",
    )
    state = backend.compute(home, np.zeros(model.nv))
    smallest = float(np.linalg.eigvalsh(state.mass_matrix).min())
    _expect(
        smallest > 0.0, where, f"the mass matrix at home is not positive definite ({smallest:g})"
    )
    if torque_limits:
        missing = [
            n
            for n, e in zip(model.joint_names, model.effort_limit, strict=True)
            if not np.isfinite(e)
        ]
        _expect(
            not missing, where, f"joints without a torque limit (URDF <limit effort>): {missing}"
        )
    return RobotConformance(description.name, model.nv, smallest)


def check_simulator(
    simulator: str,
    robot: str | os.PathLike[str] | RobotDescription = "arm6",
    *,
    states: int = 3,
    seed: int = 0,
) -> SimulatorConformance:
    """Check a simulator against the controller's model on ``robot``: A, b, g at random states
    and one step from the same state and torque against the embedded integrator
    (:func:`taskstack.check.check_robot`, its tolerances)."""
    from taskstack.check import check_robot

    report = check_robot(robot, simulators=[simulator], states=states, seed=seed)
    if not report.passed:
        raise ConformanceError(
            f"simulator {simulator!r} on robot {report.robot!r} does not simulate the "
            f"controller's model:\n{report.table()}"
        )
    return SimulatorConformance(simulator, report.robot, report.table())


# -- the pieces of check_task --------------------------------------------------------------------
def _expect(condition: bool, where: str, message: str) -> None:
    if not condition:
        raise ConformanceError(f"{where}: {message}")


def _example(cls: type[TaskBase], model: ModelInfo, where: str) -> TaskBase:
    try:
        instance = cls.example(model)
    except Exception as exc:
        raise ConformanceError(
            f"{where}: example(model) raised {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(instance, cls):
        raise ConformanceError(
            f"{where}: example(model) returned {instance!r}, not an instance of {cls.__name__}"
        )
    instance.bind(model)
    return instance


def _frames(task: TaskBase, model: ModelInfo, where: str) -> tuple[int, ...]:
    frames = tuple(task.frames())
    bad = [
        f
        for f in frames
        if not (isinstance(f, int | np.integer) and 0 <= f < len(model.frame_names))
    ]
    _expect(not bad, where, f"frames() returned {bad}, not frame ids (model.frame_id(name))")
    return frames


def _insert(task: TaskBase, state: DynamicsState, where: str) -> None:
    """Enter the task at ``state`` as a Controller would; it must then have its target."""
    try:
        task.on_insert(state, 0.0)
    except Exception as exc:
        raise ConformanceError(
            f"{where}: on_insert(state, t) (set_target_from_configuration for an unset target) "
            f"raised {type(exc).__name__}: {exc}"
        ) from exc
    _expect(
        task.has_target,
        where,
        "has_target is still False after on_insert(state, t): set_target_from_configuration "
        "must set the target (or on_insert, if overridden, call super().on_insert(state, t))",
    )


def _evaluate(task: TaskBase, state: DynamicsState, where: str) -> list[tuple[str, TaskEvaluation]]:
    try:
        parts = task.evaluate_parts(state, 0.0)
    except Exception as exc:
        raise ConformanceError(
            f"{where}: evaluating it at a random state raised {type(exc).__name__}: {exc}"
        ) from exc
    _expect(bool(parts), where, "evaluate_parts gave no block")
    return list(parts)


def _check_block(
    part: str, ev: TaskEvaluation, again: TaskEvaluation, state: DynamicsState, n: int, where: str
) -> None:
    m = ev.jacobian.shape[0]
    _expect(
        ev.jacobian.shape == (m, n),
        where,
        f"block {part!r}: J has shape {ev.jacobian.shape}, expected (m, {n})",
    )
    for field, array in (("J", ev.jacobian), ("drift", ev.drift), ("command", ev.command)):
        _expect(bool(np.all(np.isfinite(array))), where, f"block {part!r}: {field} is not finite")
    _expect(
        ev.drift.shape == (m,) and ev.command.shape == (m,),
        where,
        f"block {part!r}: drift {ev.drift.shape} and command {ev.command.shape} must be ({m},)",
    )
    _expect(
        0.0 <= ev.activation <= 1.0,
        where,
        f"block {part!r}: activation {ev.activation} outside [0, 1]",
    )
    for field in ("jacobian", "drift", "command", "compensated_command", "error"):
        # a pure function of the state, to round-off (coal keeps support-point hints)
        first, second = getattr(again, field), getattr(ev, field)
        same = (first is None) == (second is None) and (
            first is None or np.allclose(first, second, rtol=1e-13, atol=1e-15)
        )
        _expect(
            same,
            where,
            f"block {part!r}: {field} differs between two evaluations of one "
            "state; a task must be a function of (state, t) (no state changed in evaluation)",
        )
    if ev.activation == 0.0:
        _expect(ev.compensated_command is None, where, f"block {part!r}: h = 0 but f̂ is formed")
    else:
        expected = (
            ev.command
            + ev.jacobian @ np.linalg.solve(state.mass_matrix, state.bias + state.gravity)
            - ev.drift
        )
        got = ev.compensated_command
        _expect(
            got is not None and got.shape == (m,) and np.allclose(got, expected, atol=1e-9),
            where,
            f"block {part!r}: f̂ is not f* + J A⁻¹(b + g) − J̇q̇",
        )
    _expect(ev.error is not None, where, f"block {part!r}: no error; the kit checks J against it")


def _finite_differences(
    task: TaskBase,
    backend: DynamicsBackend,
    q: np.ndarray,
    dq: np.ndarray,
    frames: Sequence[int],
    parts: list[tuple[str, TaskEvaluation]],
    rng: np.random.Generator,
    tolerance: float,
    where: str,
) -> tuple[float, float]:
    def at(qq: np.ndarray, vv: np.ndarray) -> dict[str, TaskEvaluation]:
        return dict(task.evaluate_parts(backend.compute(qq, vv, frames), 0.0))

    h = FD_STEP
    worst_j = worst_d = 0.0
    for _ in range(3):
        v = rng.normal(size=len(q))
        if task.velocity_level:  # x is a velocity: J maps q̇ to it
            plus, minus = at(q, dq + h * v), at(q, dq - h * v)
        else:
            plus, minus = at(q + h * v, dq), at(q - h * v, dq)
        for part, ev in parts:
            if part not in plus or part not in minus:
                raise ConformanceError(f"{where}: block {part!r} disappears {h:g} rad away")
            e_plus, e_minus = plus[part].error, minus[part].error
            if e_plus is None or e_minus is None:
                raise ConformanceError(f"{where}: block {part!r} has no error {h:g} rad away")
            fd = -(e_plus - e_minus) / (2 * h)
            err = float(np.abs(ev.jacobian @ v - fd).max(initial=0.0))
            allowed = tolerance * _scale(ev.jacobian @ v)
            _expect(
                err <= allowed,
                where,
                f"block {part!r}: J v differs from the finite difference of "
                f"−error by {err:.3g} (tolerance {allowed:.3g}); J = d(x)/dq with error = target − x",
            )
            worst_j = max(worst_j, err)
    ahead, behind = at(q + h * dq, dq), at(q - h * dq, dq)
    for part, ev in parts:
        if part not in ahead or part not in behind:
            raise ConformanceError(f"{where}: block {part!r} disappears {h:g} s along q̇")
        fd = (ahead[part].jacobian - behind[part].jacobian) / (2 * h) @ dq
        err = float(np.abs(ev.drift - fd).max(initial=0.0))
        allowed = tolerance * _scale(ev.drift)
        _expect(
            err <= allowed,
            where,
            f"block {part!r}: drift differs from d/ds J(q + s q̇) q̇ "
            f"by {err:.3g} (tolerance {allowed:.3g}); drift = J̇ q̇",
        )
        worst_d = max(worst_d, err)
    return worst_j, worst_d


def _scale(expected: np.ndarray) -> float:
    """What the finite-difference tolerance is relative to: 1, or the size of the value checked
    when it is larger (a task in large units or with a large Jacobian differs more by round-off)."""
    return max(1.0, float(np.abs(expected).max(initial=0.0)))


def _activation_continuity(
    task: TaskBase,
    backend: DynamicsBackend,
    q: np.ndarray,
    dq: np.ndarray,
    frames: Sequence[int],
    where: str,
) -> float:
    """Largest activation step along q + s q̇ (s in [−0.3, 0.3] s: about ±0.3 rad, through the
    buffers a random state is near) at spacings 2e-3 and 1e-3 s: a continuous h's step halves
    with the spacing, a jump's does not. A block that appears or disappears between two samples
    counts as a step from or to h = 0."""

    def steps(spacing: float) -> dict[str, float]:
        out: dict[str, float] = {}
        previous: dict[str, float] | None = None
        for s in np.arange(-0.3, 0.3 + spacing / 2, spacing):
            parts = dict(task.evaluate_parts(backend.compute(q + s * dq, dq, frames), 0.0))
            now = {name: ev.activation for name, ev in parts.items()}
            if previous is not None:
                for name in now.keys() | previous.keys():
                    step = abs(now.get(name, 0.0) - previous.get(name, 0.0))
                    out[name] = max(out.get(name, 0.0), step)
            previous = now
        return out

    coarse, fine = steps(2e-3), steps(1e-3)
    for name, step in fine.items():
        _expect(
            step < 1e-9 or step <= 0.75 * coarse.get(name, 0.0) + 1e-12,
            where,
            f"block {name!r}: its activation jumps by {step:.3g} between samples 1e-3 s apart "
            f"along q + s q̇ ({coarse.get(name, 0.0):.3g} at 2e-3): h must be continuous (a block "
            "appearing or disappearing counts from h = 0)",
        )
    return max(coarse.values(), default=0.0)
