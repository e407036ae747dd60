"""Scenarios: a robot, a task stack with its references, a duration and a control period, run in
closed loop on any registered simulator.

    result = run_scenario("ramped_lock", simulator="mujoco", out="out")
    result.metrics.max_torque_step, result.files

From the command line: ``taskstack run ramped_lock --sim pybullet --robot panda --out out``.
Scenarios register through the ``taskstack_register_scenarios`` hook, so a plugin can ship its own.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from taskstack.controller import Controller
from taskstack.dynamics import DynamicsBackend, FrameState, ModelInfo
from taskstack.errors import DataError, TaskError, UnknownNameError
from taskstack.faults import Faults
from taskstack.log import RunLog
from taskstack.metrics import RunMetrics, summarize
from taskstack.plugins import registry
from taskstack.robots import RobotDescription
from taskstack.robots import load as load_robot
from taskstack.runner import partial_log, run
from taskstack.scenarios.viewer import live_view
from taskstack.simulation import JointFriction
from taskstack.stack import Stack
from taskstack.validation import as_positive

__all__ = ["Scenario", "ScenarioContext", "ScenarioResult", "run_scenario"]

DEFAULT_SIMULATOR = "mujoco"


@dataclass(frozen=True)
class ScenarioContext:
    """What a scenario's ``build`` gets: the robot, its model, the start configuration, and
    forward kinematics to place targets relative to where the robot starts.

    Attributes:
        robot: the robot description.
        model: its ModelInfo (joint names and limits, frame names).
        q0: start configuration (n,), rad.
        params: the scenario's parameters (its ``Scenario.parameters`` defaults, with the run's
            values over them), name → value.
        rng: random numbers for the run (targets or starts drawn at random), seeded by
            ``run_scenario(seed=...)``: the same seed, the same run.
    """

    robot: RobotDescription
    model: ModelInfo
    q0: np.ndarray
    dynamics: DynamicsBackend = field(repr=False)
    params: Mapping[str, float] = field(default_factory=dict)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0), repr=False)

    def param(self, name: str) -> float:
        """The value of parameter ``name``; UnknownNameError lists the parameters."""
        if name not in self.params:
            raise UnknownNameError("scenario parameter", name, sorted(self.params))
        return self.params[name]

    def frame(self, name: str | None = None, q: np.ndarray | None = None) -> FrameState:
        """Kinematics of frame ``name`` (default: the robot's tool frame) at q (default q0), at rest."""
        frame_id = self.model.frame_id(self.robot.tool_frame if name is None else name)
        q = self.q0 if q is None else q
        return self.dynamics.compute(q, np.zeros(self.model.nv), (frame_id,)).frame(frame_id)


@dataclass(frozen=True)
class Scenario:
    """A closed-loop experiment.

    Attributes:
        build: ``ScenarioContext -> Stack``, called once per run (fresh tasks each time).
        duration: s, or ``parameters -> s`` where a parameter sets it (the paper scenarios'
            ``schedule``); the run's ``duration`` overrides either.
        robot: default robot name (``run_scenario(robot=...)`` overrides it).
        control_period: s (the paper's 500 Hz by default).
        sim_dt: simulator step, s; a whole divisor of control_period (default: equal to it).
        start: optional ``ScenarioContext -> q0`` (n,), rad, given the context with ``q0`` the
            robot's home configuration (its ``params`` and ``rng`` can place a random start);
            default the home configuration.
        friction: joint friction applied in simulation (see JointFriction); None: none.
        summary: one line for ``taskstack list``.
        parameters: what a run (and a sweep, :mod:`taskstack.sweep`) may set, name → default;
            ``build`` reads them with ``context.param(name)``. Besides these every scenario
            takes the run's own (:data:`RUN_PARAMETERS`): the duration and the faults.
        measurements: optional ``ScenarioResult -> {name: value}``, the experiment's own figures
            of a run (the paper's: velocity reversals in a buffer, the tool's error while a
            constraint acts, ...); a sweep's rows carry them as ``measured/<name>``.
    """

    build: Callable[[ScenarioContext], Stack]
    duration: float | Callable[[Mapping[str, float]], float]
    robot: str = "arm6"
    control_period: float = 0.002
    sim_dt: float | None = None
    start: Callable[[ScenarioContext], np.ndarray] | None = None
    friction: JointFriction | None = None
    summary: str = ""
    parameters: Mapping[str, float] = field(default_factory=dict)
    measurements: Callable[[ScenarioResult], Mapping[str, object]] | None = None

    def duration_for(self, params: Mapping[str, float] | None = None) -> float:
        """The run's length, s, with ``params`` over the scenario's defaults."""
        values = {**self.parameters, **(params or {})}
        return as_positive(
            "duration", self.duration(values) if callable(self.duration) else self.duration
        )

    def context(
        self,
        robot: RobotDescription,
        dynamics: DynamicsBackend,
        params: Mapping[str, float] | None = None,
        seed: int | None = None,
    ) -> ScenarioContext:
        """What ``build`` gets for a run on ``robot`` (``dynamics``: a dynamics backend of it):
        ``params`` over the scenario's defaults, ``rng`` seeded by ``seed`` (None: 0), and the
        start configuration placed (``start``, given the home configuration, may draw from it)."""
        context = ScenarioContext(
            robot, dynamics.model, np.array(robot.home_q, dtype=float), dynamics,
            params={**self.parameters, **(params or {})},
            rng=np.random.default_rng(0 if seed is None else seed),
        )  # fmt: skip
        if self.start is None:
            return context
        return dataclasses.replace(context, q0=_start(self.start, context))


#: Parameters every scenario takes: the run's duration (s) and the faults
#: (:class:`~taskstack.faults.Faults`: mass_scale, q_noise rad, dq_noise rad/s, delay ticks,
#: drop probability).
RUN_PARAMETERS = ("duration", "mass_scale", "q_noise", "dq_noise", "delay", "drop")


@dataclass(frozen=True)
class ScenarioResult:
    """A finished run: the log, its metrics and the files written (empty without ``out``)."""

    scenario: str
    robot: str
    simulator: str
    log: RunLog
    metrics: RunMetrics
    files: tuple[Path, ...]


def run_scenario(
    scenario: Scenario | str,
    *,
    simulator: str = DEFAULT_SIMULATOR,
    robot: str | os.PathLike[str] | RobotDescription | None = None,
    dynamics: str = "pinocchio",
    duration: float | None = None,
    out: str | Path | None = None,
    plots: bool = True,
    progress: Callable[[float], None] | None = None,
    view: bool = False,
    torque_limits: Literal["report", "enforce"] = "report",
    saturate: bool = False,
    faults: Faults | None = None,
    params: Mapping[str, float] | None = None,
    seed: int | None = None,
) -> ScenarioResult:
    """Run ``scenario`` (a Scenario or a registered name) on ``simulator``.

    Args:
        robot: a registered robot's name, the path of a URDF file or a RobotDescription
            (:func:`taskstack.robots.load`); default the scenario's robot.
        dynamics: dynamics backend of the controller.
        duration: s, default the scenario's.
        out: directory for ``log.npz``, ``log.csv``, ``metrics.json`` and (with ``plots``) the
            figures; nothing is written when None.
        progress: called with the fraction done.
        view: watch the run in the simulator's viewer at real-time pace (needs a display).
        torque_limits: ``"report"`` or ``"enforce"`` the robot's torque limits in the controller
            (:class:`~taskstack.controller.Controller`).
        saturate: the simulated actuators saturate at those limits (:func:`~taskstack.runner.run`).
        faults: a simulated robot that differs from the controller's model, noise, delay and
            dropped ticks (:class:`~taskstack.faults.Faults`).
        params: values of the scenario's parameters (``Scenario.parameters``) and of the run's
            (:data:`RUN_PARAMETERS`: ``duration``, and the faults' fields, which then override
            ``faults``'s); UnknownNameError lists them.
        seed: of ``context.rng`` and of the faults' random draws (None: 0 for the former,
            ``faults.seed`` for the latter).
    """
    name = scenario if isinstance(scenario, str) else "scenario"
    spec: Scenario = (
        registry().scenarios.get_obj(scenario) if isinstance(scenario, str) else scenario
    )
    if not isinstance(spec, Scenario):
        raise TaskError(f"a scenario must be a Scenario or a registered name, got {scenario!r}")
    values = _parameters(spec, name, params)
    if "duration" in values:
        duration = values["duration"]
    faults = _faults(faults, values, seed)
    description = load_robot(spec.robot if robot is None else robot)
    controller_dynamics = registry().dynamics.get_obj(dynamics)(description)
    scenario_params = {k: v for k, v in values.items() if k in spec.parameters}
    context = spec.context(description, controller_dynamics, scenario_params, seed)
    q0 = context.q0
    if duration is None:
        duration = spec.duration_for(scenario_params)
    stack = spec.build(context)
    controller = Controller(
        description, stack, dynamics=controller_dynamics, torque_limits=torque_limits
    )
    folder = None if out is None else _output_folder(out)
    sim_dt = spec.control_period if spec.sim_dt is None else spec.sim_dt
    simulated = description if faults is None else faults.simulated(description)
    sim = registry().simulators.get_obj(simulator)(simulated, dt=sim_dt)
    on_tick = None
    viewer = None
    summary: dict[str, object] = {
        "scenario": name,
        "robot": description.name,
        "simulator": simulator,
    }
    try:
        if view:
            viewer, on_tick = live_view(sim)
        log = run(
            controller,
            sim,
            as_positive("duration", duration),
            control_period=spec.control_period,
            q0=q0,
            on_tick=on_tick,
            progress=progress,
            friction=spec.friction,
            saturate=saturate,
            faults=faults,
        )
    except BaseException as exc:  # Ctrl-C, divergence, any error: write what ran, then re-raise
        partial = partial_log(exc)
        if folder is not None and partial is not None:
            for stale in (folder / "metrics.json", *folder.glob("*.png")):  # an earlier run's
                stale.unlink(missing_ok=True)
            written = _write_outputs(folder, partial, controller, summary | {"stopped": True})
            exc.partial_files = tuple(written)  # type: ignore[attr-defined]
            if hasattr(exc, "add_note"):
                exc.add_note("partial log written: " + ", ".join(str(p) for p in written))
        raise
    finally:
        if viewer is not None:
            viewer.close()
        sim.close()
    metrics = summarize(log, controller.model, controller.torque_limits.limit)
    files: list[Path] = []
    if folder is not None:
        files = _write_outputs(folder, log, controller, summary, metrics)
        if plots:
            from taskstack.plots import plot_run, write_report

            title = f"{name} — {description.name} on {simulator}"
            figures = plot_run(log, controller.model, folder, title=title)
            files.extend(figures)
            files.append(write_report(folder, title, metrics.table(), figures))
    return ScenarioResult(name, description.name, simulator, log, metrics, tuple(files))


def _start(
    start: Callable[[ScenarioContext], np.ndarray], context: ScenarioContext
) -> np.ndarray:
    """The scenario's start configuration, checked: (n,) and finite."""
    q0 = np.array(start(context), dtype=float)
    n = len(context.model.joint_names)
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise TaskError(
            f"the scenario's start must be {n} finite joint angles (rad) for "
            f"{context.robot.name!r}, got {q0!r}"
        )
    return q0


def _parameters(spec: Scenario, name: str, params: Mapping[str, float] | None) -> dict[str, float]:
    """``params`` checked against the scenario's parameters and the run's, as floats."""
    values: dict[str, float] = {}
    known = [*spec.parameters, *RUN_PARAMETERS]
    for key, value in (params or {}).items():
        if key not in known:
            raise UnknownNameError("parameter", key, known)
        try:
            values[key] = float(value)
        except (TypeError, ValueError):
            raise TaskError(f"parameter {key!r} must be a number, got {value!r}") from None
    return values


def _faults(
    faults: Faults | None, values: Mapping[str, float], seed: int | None
) -> Faults | None:
    """``faults`` with the fault parameters among ``values`` over its fields, and ``seed`` (None:
    its own)."""
    fields: dict[str, object] = {
        k: v for k, v in values.items() if k in RUN_PARAMETERS and k != "duration"
    }
    if "delay" in fields:
        fields["delay"] = round(values["delay"])
    if seed is not None:
        fields["seed"] = seed
    if not fields or (faults is None and set(fields) == {"seed"}):
        return faults
    return dataclasses.replace(faults if faults is not None else Faults(), **fields)  # type: ignore[arg-type]


def _write_outputs(
    folder: Path,
    log: RunLog,
    controller: Controller,
    summary: Mapping[str, object],
    metrics: RunMetrics | None = None,
) -> list[Path]:
    """``log.npz``, ``log.csv`` and (with at least one tick) ``metrics.json`` under ``folder``."""
    files = [log.save_npz(folder / "log.npz"), log.save_csv(folder / "log.csv")]
    if len(log.time) == 0:
        return files
    if metrics is None:
        metrics = summarize(log, controller.model, controller.torque_limits.limit)
    (folder / "metrics.json").write_text(
        json.dumps({**summary, **metrics.as_dict()}, indent=2, allow_nan=False) + "\n",
        encoding="utf-8",
    )
    files.append(folder / "metrics.json")
    return files


def _output_folder(out: str | Path) -> Path:
    """``out`` created as a writable directory, checked before the run rather than after it."""
    folder = Path(out)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".taskstack-write-test"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise DataError(f"cannot write the run's files under {folder}: {exc}") from None
    return folder
