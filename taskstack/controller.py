"""The controller: joint state and time in, joint torque out.

    controller = Controller("arm6", stack)                  # Pinocchio dynamics by default
    record = controller.compute(q, dq, t)
    record.tau                                              # (n,), N·m
    record.tasks["pose:tool0"].activation, .error

Per tick: the dynamics backend computes one read-only state; every task in the stack is evaluated
(Jacobian, compensated command, own activation), its activation multiplied by the stack's ramp; the
engine (:func:`taskstack.engine.solve`) turns the levels into τ.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike

from taskstack import engine_reference
from taskstack.activation import SingularFilter
from taskstack.dynamics import DynamicsBackend, DynamicsState, FrameState, ModelInfo
from taskstack.engine import (
    DEFAULT_MAX_SUBSETS,
    DEFAULT_RANK_RTOL,
    Block,
    EngineResult,
    FilteredLevel,
    Method,
    TransitionPlan,
    check_options,
    solve,
    warm_up,
)
from taskstack.errors import (
    EmptyStackWarning,
    NonFiniteError,
    TaskError,
    TimeError,
    VelocityLimitWarning,
)
from taskstack.plugins import registry
from taskstack.robots import RobotDescription
from taskstack.robots import load as load_robot
from taskstack.saturation import TorqueLimits
from taskstack.singularity import AUTO_FILTER, row_scale
from taskstack.stack import Level, Stack
from taskstack.tasks.base import TaskBase, TaskEvaluation


class TaskRecord(NamedTuple):
    """One task at one tick.

    Attributes:
        level: name of the level holding the task.
        activation: h used by the engine = the task's own activation × its stack ramp.
        ramp: the stack's insertion/removal ramp alone.
        error: task error (target − actual) (m,), task units; None if the task defines none or
            was not evaluated (its ramp is 0: scheduled for later, or leaving).
        acceleration_error: f̂ − J A⁻¹ τ (m,), the part of the task's commanded acceleration the
            torque does not give it (m/s², rad/s², ...): nonzero when higher levels take the DOF it
            needs, or while it is in transition; None if not evaluated or at h = 0.
        x, x_desired: the task's coordinates and their desired value (flat), for logs; None if the
            task defines none or was not evaluated. x_units: their units ("m", "rad", ...).
    """

    level: str
    activation: float
    ramp: float
    error: np.ndarray | None
    acceleration_error: np.ndarray | None
    x: np.ndarray | None = None
    x_desired: np.ndarray | None = None
    x_units: tuple[str, ...] = ()
    kind: str = "tracking"


@dataclass(frozen=True)
class TorqueRecord:
    """What the controller computed at one tick.

    Attributes:
        time: s.
        tau: joint torque (n,), N·m, finite.
        tasks: TaskRecord by block name, in priority order (a TaskGroup's blocks are named
            ``"<group>:<part>"``).
        engine: the engine's diagnostics (per-level rank and residual, subsets evaluated).
        over_limit: the joints whose torque limit the stack's torque exceeded at this tick
            (before any enforcement), by name.
        over_velocity: the joints whose |q̇| exceeded their velocity limit at this tick, by name
            (the first such tick of a run also warns: VelocityLimitWarning).
        level_scale: with ``torque_limits="enforce"``, the share of each level's part of the
            torque that was kept (one per level, then one for the additive tasks), 1.0 where it
            fit whole; () when nothing had to give way.
    """

    time: float
    tau: np.ndarray
    tasks: Mapping[str, TaskRecord]
    engine: EngineResult
    over_limit: tuple[str, ...] = ()
    level_scale: tuple[float, ...] = ()
    over_velocity: tuple[str, ...] = ()


class Controller:
    """Operational-space control of a stack of prioritised tasks with IDVA transitions.

    Args:
        robot: a RobotDescription or the name of a registered robot.
        stack: the task stack; its tasks are bound (names resolved) here.
        dynamics: name of a registered dynamics backend, or a DynamicsBackend instance.
        method: passed to :func:`taskstack.engine.solve`.
        rank_rtol: passed to :func:`taskstack.engine.solve`.
        max_subsets: the bound on a tick's work (leaves of the engine's branch tree); transitions
            beyond it are combined by the ordered coupling, continuously, and reported in
            ``record.engine.approximated`` (see :mod:`taskstack.engine`).
        engine: ``"fast"`` (:mod:`taskstack.engine`) or ``"reference"``
            (:mod:`taskstack.engine_reference`, the straightforward implementation, exact at any m
            and slow: for checking and benchmarking; it raises beyond its own max_transitioning).
        torque_limits: ``"report"`` (every tick names the joints whose limit the torque exceeds:
            ``record.over_limit``) or ``"enforce"`` (also bring the torque within the limits,
            lower priorities giving way first, continuously: :mod:`taskstack.saturation`).
        effort_limits: the limits, N·m: None for the robot's (its URDF's ``effort``), a mapping
            joint name → limit overriding some, or one per joint.
    """

    def __init__(
        self,
        robot: RobotDescription | str,
        stack: Stack,
        *,
        dynamics: str | DynamicsBackend = "pinocchio",
        method: Method = "exact",
        rank_rtol: float = DEFAULT_RANK_RTOL,
        max_subsets: int = DEFAULT_MAX_SUBSETS,
        engine: Literal["fast", "reference"] = "fast",
        torque_limits: Literal["report", "enforce"] = "report",
        effort_limits: Mapping[str, float] | Sequence[float] | None = None,
    ) -> None:
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        if not isinstance(self.robot, RobotDescription):
            raise TaskError(f"robot must be a RobotDescription or a robot name, got {robot!r}")
        if not isinstance(stack, Stack):
            raise TaskError(f"stack must be a Stack, got {type(stack).__name__}")
        if isinstance(dynamics, str):
            dynamics = registry().dynamics.get_obj(dynamics)(self.robot)
        self.dynamics: DynamicsBackend = dynamics
        self.stack = stack
        self.stack.bind(self.dynamics.model)
        check_options(method, rank_rtol, max_subsets)
        if engine not in ("fast", "reference"):
            raise TaskError(f"engine must be 'fast' or 'reference', got {engine!r}")
        self.engine = engine
        if torque_limits not in ("report", "enforce"):
            raise TaskError(f"torque_limits must be 'report' or 'enforce', got {torque_limits!r}")
        self.torque_limits = TorqueLimits.from_model(self.dynamics.model, effort_limits)
        self.enforce_limits = torque_limits == "enforce"
        self._plan = TransitionPlan(max_subsets)
        if engine == "fast":
            warm_up()  # set-up, not the first tick, pays for loading the compiled kernels
        self._fading = 1.0  # φ of the last tick: how much fading directions multiplied its leaves
        self._last_time = -math.inf  # ticks come at non-decreasing times
        self._warned_empty = False
        self._warned_velocity = False
        self._method, self._rank_rtol, self._max_subsets = method, rank_rtol, max_subsets
        # Row scales of the tasks in automatically filtered levels, by id (the task kept alive).
        # (the objects kept alive: ids stay theirs)
        self._row_scales: dict[
            tuple[int, tuple[int, ...]], tuple[TaskBase, tuple[TaskBase, ...], np.ndarray]
        ] = {}
        self._level_scales: dict[int, tuple[Any, ...]] = {}
        for level in self.stack.levels:
            self._scales_of(level)

    def singular_filter(self, level: Level | str) -> SingularFilter | None:
        """The filter this controller applies to ``level`` (object or name) now: its own
        SingularFilter; :data:`~taskstack.singularity.AUTO_FILTER` (σ in units of each task's
        typical smallest σ) when it is ``"auto"`` and a task of it handles singularities; None."""
        level = self.stack.level(level)
        if self._scales_of(level) is not None:  # cached while the level's tasks stay the same
            return AUTO_FILTER
        return level.singular if isinstance(level.singular, SingularFilter) else None

    def _scales_of(self, level: Level) -> dict[int, np.ndarray] | None:
        """The row scale of each task of an automatically filtered level, in the null space of
        the tasks fully in the levels above (sampled at set-up or, when the level's tasks or the
        steady tasks above it change — an insertion, a move —, at that tick); None if the level
        is not filtered automatically."""
        version = self.stack.version
        cached = self._level_scales.get(id(level))
        if cached is not None and cached[0] is level and cached[3] == version:
            return cached[2]
        tasks = level.tasks
        above = self.stack.steady_tasks_above(level)
        above_key = tuple(id(t) for t in above)
        if (
            cached is not None
            and cached[0] is level
            and cached[1] == tasks
            and cached[4] == above_key
        ):
            self._level_scales[id(level)] = (level, tasks, cached[2], version, above_key)
            return cached[2]
        scales: dict[int, np.ndarray] | None = None
        if _automatic(level):
            scales = {}
            for task in tasks:
                key = (id(task), above_key)
                if key not in self._row_scales:
                    scale = row_scale(self.dynamics, task, above=above).scale
                    self._row_scales[key] = (task, above, scale)
                scales[id(task)] = self._row_scales[key][2]
        self._level_scales[id(level)] = (level, tasks, scales, version, above_key)
        return scales

    @property
    def transition_plan(self) -> TransitionPlan:
        """Which transitioning blocks the work bound combines exactly (read it, do not change it)."""
        return self._plan

    @property
    def model(self) -> ModelInfo:
        """The robot model the tasks are bound to."""
        return self.dynamics.model

    def frame(self, name: str, q: np.ndarray, dq: np.ndarray | None = None) -> FrameState:
        """Kinematics of frame ``name`` at (q, q̇) (q̇ = 0 by default): forward kinematics for
        setting targets. Not for the control loop (it computes a full state)."""
        frame_id = self.model.frame_id(name)
        velocity = np.zeros(self.model.nv) if dq is None else dq
        return self.dynamics.compute(q, velocity, (frame_id,)).frame(frame_id)

    def state(self, q: ArrayLike, dq: ArrayLike | None = None) -> DynamicsState:
        """The dynamics state at (q (n,) rad, q̇ (n,) rad/s; 0 by default) with every frame of the
        model: for setting targets (``task.set_target_from_configuration(controller.state(q))``)
        and inspecting, not for the control loop."""
        velocity = np.zeros(self.model.nv) if dq is None else dq
        every = tuple(range(len(self.model.frame_names)))
        return self.dynamics.compute(q, velocity, every)  # type: ignore[arg-type]

    def compute(self, q: np.ndarray, dq: np.ndarray, t: float) -> TorqueRecord:
        """Torque at joint state (q (n,) rad, q̇ (n,) rad/s) and time t (s)."""
        t = float(t)
        if not math.isfinite(t):
            raise NonFiniteError(f"time t must be finite, got {t}")
        if t < self._last_time:
            raise TimeError(
                f"time went backwards: t = {t} s after a tick at {self._last_time} s (ticks must "
                f"come at non-decreasing times; Controller.reset() starts a new run)"
            )
        self._last_time = t
        self.stack.advance(t)
        active = self.stack.active(t)
        state = self.dynamics.compute(q, dq, self.stack.frames())
        self.stack.enter(state, t)  # tasks entering now capture their unset targets
        too_fast = np.abs(state.dq) > self.model.velocity_limit
        over_velocity = self._over_velocity(too_fast, state.dq, t) if too_fast.any() else ()
        levels: list[Sequence[Block]] = []
        additive: list[tuple[float, TaskEvaluation]] = []
        evaluated: list[tuple[str, str, float, TaskEvaluation | None, str]] = []
        moving: list[str] = []
        moving_levels: list[int] = []  # the level index of each
        dropped = 0  # blocks at h = 0: left out here, counted in the engine's diagnostics
        parts_of: dict[int, list[tuple[str, TaskEvaluation]]] = {}  # a moved task: evaluated once
        for k, (level, row) in enumerate(zip(self.stack.levels, active, strict=True)):
            blocks: list[Block] = []
            weights: list[np.ndarray] = []
            level_name = str(level.name)
            scales = self._scales_of(level)
            singular = AUTO_FILTER if scales is not None else level.singular
            for item in row:
                suffix = item.suffix  # "@<old level>": the copy of a moved task leaving it
                if item.ramp == 0.0:  # not yet in, or gone: not evaluated (a hold target waits)
                    evaluated.append(
                        (item.task.name + suffix, level_name, 0.0, None, item.task.kind)
                    )
                    continue
                task_parts = parts_of.get(id(item.task))
                if task_parts is None:
                    task_parts = parts_of[id(item.task)] = item.task.evaluate_parts(state, t)
                for part, evaluation in task_parts:
                    name = part + suffix
                    evaluated.append((name, level_name, item.ramp, evaluation, item.task.kind))
                    h = evaluation.activation * item.ramp
                    if h == 0.0:
                        dropped += not item.task.additive
                        continue
                    if item.task.additive:
                        additive.append((h, evaluation))
                        continue
                    if h < 1.0:
                        moving.append(name)
                        moving_levels.append(k)
                    if scales is not None:  # σ in units of the task's typical smallest σ
                        weights.append(scales[id(item.task)])
                    command = cast(np.ndarray, evaluation.compensated_command)  # formed: h > 0
                    blocks.append(Block.trusted(evaluation.jacobian, command, h, name))
            if isinstance(singular, SingularFilter):
                levels.append(FilteredLevel.trusted(blocks, singular, weights if scales else None))
            else:
                levels.append(blocks)
        if not self._warned_empty and not additive and not any(levels):
            self._warned_empty = True
            warnings.warn(
                f"no task is active at t = {t} s: the torque is 0 and gravity is not compensated "
                f"(the arm falls); put a task (a JointPosture, say) in the stack from the start",
                EmptyStackWarning,
                stacklevel=2,
            )
        try:
            if self.engine == "fast":
                roles = self._plan.update(moving, t, self._fading, moving_levels)
                result = solve(
                    state.mass,
                    levels,
                    exact=roles.exact,
                    demoting=roles.demoting,
                    demotion_weight=roles.weight,
                    left_out=dropped,
                    parts=self.enforce_limits,
                    method=self._method,
                    rank_rtol=self._rank_rtol,
                    max_subsets=self._max_subsets,
                    check=False,
                )
                self._fading = self._plan.fading_factor(result)
            else:
                result = self._reference_solve(state, levels)
                result = dataclasses.replace(result, dropped=result.dropped + dropped)
        except NonFiniteError:
            _blame_non_finite(evaluated)
            raise
        tau = result.tau
        extra = np.zeros(len(tau))  # the additive tasks' torque: the lowest part below
        for h, evaluation in additive:  # without priority: τ += h Jᵀ Λ f*  (spec §8)
            J = evaluation.jacobian
            Lam = np.linalg.pinv(J @ state.solve_mass(J.T), rcond=1e-9, hermitian=True)
            extra = extra + h * (J.T @ (Lam @ evaluation.command))
        if additive:
            tau = tau + extra
            if not np.all(np.isfinite(tau)):
                _blame_non_finite(evaluated)
                raise NonFiniteError(f"additive tasks made the torque non-finite: {tau}")
        over = self.torque_limits.over(tau)
        scale: tuple[float, ...] = ()
        if over and self.enforce_limits:
            parts = self._level_parts(state, levels, result)
            limited = self.torque_limits.enforce(np.vstack([parts, extra[None]]))
            tau, scale = limited.tau, limited.scale
        acceleration = state.solve_mass(tau)  # A⁻¹ τ
        records = {}
        for name, level_name, ramp, ev, kind in evaluated:
            if ev is None:
                records[name] = TaskRecord(level_name, 0.0, ramp, None, None, kind=kind)
                continue
            f = ev.compensated_command
            records[name] = TaskRecord(
                level=level_name,
                activation=ev.activation * ramp,
                ramp=ramp,
                error=ev.error,
                acceleration_error=None if f is None else f - ev.jacobian @ acceleration,
                x=ev.x,
                x_desired=ev.x_desired,
                x_units=ev.x_units,
                kind=kind,
            )
        names = self.torque_limits.joint_names
        return TorqueRecord(
            time=t,
            tau=tau,
            tasks=MappingProxyType(records),
            engine=result,
            over_limit=tuple(names[j] for j in over) if over else (),
            level_scale=scale,
            over_velocity=over_velocity,
        )

    def _over_velocity(self, too_fast: np.ndarray, dq: np.ndarray, t: float) -> tuple[str, ...]:
        """The joints faster than their velocity limit; warns at the first such tick of a run."""
        joints = tuple(self.model.joint_names[j] for j in np.flatnonzero(too_fast))
        if not self._warned_velocity:
            self._warned_velocity = True
            j = int(np.argmax(np.abs(dq) / self.model.velocity_limit))
            warnings.warn(
                f"at t = {t} s joint {self.model.joint_names[j]!r} moves at {dq[j]:.4g} rad/s, "
                f"beyond its velocity limit {self.model.velocity_limit[j]:.4g} rad/s "
                f"({len(joints)} joint(s) over): the torque is outside the bound the default "
                "stacks keep (docs/safety.md); record.over_velocity names them every tick",
                VelocityLimitWarning,
                stacklevel=3,
            )
        return joints

    def _level_parts(
        self, state: DynamicsState, levels: Sequence[Sequence[Block]], result: EngineResult
    ) -> np.ndarray:
        """Each level's part of the engine's τ (levels, n): the fast engine's, or for the
        reference engine the differences of the torques of the first k levels."""
        if result.level_tau is not None:
            return result.level_tau
        cumulative = [np.zeros(len(result.tau))]
        for k in range(1, len(levels) + 1):
            cumulative.append(self._reference_solve(state, levels[:k]).tau)
        return np.diff(np.array(cumulative), axis=0)

    def _reference_solve(
        self, state: DynamicsState, levels: Sequence[Sequence[Block]]
    ) -> EngineResult:
        return engine_reference.solve(
            state.mass, levels, method=self._method, rank_rtol=self._rank_rtol
        )

    def reset(self) -> None:
        """Forget the transition plan (which blocks the work bound combines exactly): call
        between runs that reuse this controller."""
        self._plan.reset()
        self._fading = 1.0
        self._last_time = -math.inf
        self._warned_velocity = False


def _automatic(level: Level) -> bool:
    """Whether ``level`` gets the automatic filter: left at "auto", a task of it asking."""
    return isinstance(level.singular, str) and any(
        task.handles_singularities for task in level.tasks
    )


def _blame_non_finite(
    evaluated: Sequence[tuple[str, str, float, TaskEvaluation | None, str]],
) -> None:
    """Raise NonFiniteError naming the first task whose Jacobian or command is not finite."""
    for name, _, _, ev, _ in evaluated:
        if ev is None:
            continue
        for what, value in (
            ("jacobian", ev.jacobian),
            ("drift", ev.drift),
            ("command", ev.command),
            ("compensated command", ev.compensated_command),
        ):
            if value is not None and not np.all(np.isfinite(value)):
                raise NonFiniteError(f"task {name!r} {what} holds non-finite values: {value}")
