"""Per-tick cost of the taskstack controller: state in, torque out, dynamics included.

    .venv/bin/python benchmarks/tick.py                                # full mode, a few minutes
    .venv/bin/python benchmarks/tick.py --short                        # quick mode (CI), < 1 min
    .venv/bin/python benchmarks/tick.py --write-docs docs/performance.md

Every figure is a wall-clock time from ``time.perf_counter`` around one call, after a warm-up, in
µs: min, median and p99 over the timed calls (the garbage collector left on, as in a control loop;
in the short mode p99 is close to the max of ~100 calls).
Nothing here asserts on timing: the script prints tables and, with ``--write-docs``, writes them to
a Markdown file with a description of the machine and the targets, met or not.

Sections (robots arm6, ur5, panda unless said otherwise):

1. stacks "pose+posture" and "limits>ori>pos>posture" at the home configuration (none in
   transition), and the latter with two joints in their limit buffers (narrow custom limits);
2. six levels, and stacks of 2..8 levels with the slope per level;
3. m blocks in transition, exact (``max_subsets=1024``), m = 0..10;
4. the collision scenario on the Panda in closed loop, every tick timed, the worst one;
5. baselines: ``pinocchio.computeAllTerms`` and a pink IK step, and the ratios to them and to the
   reference engine (``engine="reference"``, timed beside the fast one in sections 1 and 3);
6. closed loop: the ramped_lock scenario (arm6, 500 Hz) on every simulator.

Every timed controller call of sections 1–3 is at the same state (q, q̇, t), chosen so that each
ramped task is in the middle of its ramp; repeated calls at one time are allowed (times only need to
be non-decreasing) and give the same work each time.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import importlib.metadata
import math
import os
import platform
import re
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import taskstack.scenarios as scenarios_module
from taskstack import (
    Controller,
    JointLimits,
    JointPosture,
    Level,
    Orientation,
    Pose,
    Position,
    Stack,
    TorqueRecord,
)
from taskstack.errors import TooManyTransitionsError
from taskstack.plugins import registry
from taskstack.robots import RobotDescription, load
from taskstack.scenarios import run_scenario
from taskstack.tasks.base import TaskBase

ROBOTS = ("arm6", "ur5", "panda")
#: Frames between the base and the tool, for the extra Position tasks (three per robot).
MIDDLE_FRAMES = {
    "arm6": ("link3", "link4", "link5"),
    "ur5": ("forearm_link", "wrist_1_link", "wrist_2_link"),
    "panda": ("panda_link4", "panda_link3", "panda_link5"),
}
#: The joint-limit buffer of every case, rad (the paper's).
BETA = 0.15
#: Time of every timed call of sections 1–3, s: ramped tasks start at 0 and last ≥ 1 s.
T_TIMED = 0.5
#: Bound on the engine's leaves for the exact m cases: 2^10.
EXACT_SUBSETS = 1024
#: The targets (per tick, median), µs, and the closed-loop real-time factor.
TARGET_NONE, TARGET_M3, TARGET_M6, TARGET_M10, TARGET_LEVEL = 50.0, 150.0, 600.0, 2000.0, 8.0
#: The collision scenario's worst tick, µs: the 500 Hz control period.
TARGET_COLLISION_US = 2000.0
TARGET_RATIO, TARGET_RTF = 15.0, 15.0
PINK_MISSING = "pink not installed (pip install -e .[bench])"


# -- settings and timing --------------------------------------------------------------------------
@dataclass(frozen=True)
class Mode:
    """How much to measure.

    Attributes:
        name: "full" or "short".
        warmup: calls before timing (fewer if ``warmup_budget`` s run out first).
        calls: timed calls per case (fewer if ``budget`` s run out first, at least ``min_calls``).
        m_values: the m of section 3; ``reference_max_m``: the largest m also run on the reference.
        level_counts: stack depths of section 2's scans.
        repeats: closed-loop runs per case (the best is kept for the real-time factor).
        loop_duration: simulated seconds of ramped_lock (None: the scenario's own).
    """

    name: str
    warmup: int
    warmup_budget: float
    calls: int
    min_calls: int
    budget: float
    m_values: tuple[int, ...]
    reference_max_m: int
    level_counts: tuple[int, ...]
    repeats: int
    loop_duration: float | None


FULL = Mode(
    "full", 100, 1.0, 2000, 20, 2.0, (0, 1, 2, 3, 4, 6, 8, 10), 8, tuple(range(2, 9)), 3, None
)
SHORT = Mode("short", 20, 0.1, 100, 5, 0.1, (0, 1, 2, 3, 6, 10), 3, (2, 4, 6, 8), 1, 1.5)


@dataclass(frozen=True)
class Timing:
    """Per-call wall time, µs."""

    min: float
    median: float
    p99: float
    calls: int

    @classmethod
    def of(cls, seconds: Sequence[float]) -> Timing:
        """Statistics of call times given in s."""
        us = np.asarray(seconds, dtype=float) * 1e6
        return cls(float(us.min()), float(np.median(us)), float(np.percentile(us, 99)), len(us))


def time_calls(fn: Callable[[], object], mode: Mode) -> Timing:
    """Warm ``fn`` up, then time calls one by one with ``time.perf_counter``."""
    start = time.perf_counter()
    for _ in range(mode.warmup):
        fn()
        if time.perf_counter() - start > mode.warmup_budget:
            break
    samples: list[float] = []
    start = time.perf_counter()
    while len(samples) < mode.calls:
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
        if len(samples) >= mode.min_calls and time.perf_counter() - start > mode.budget:
            break
    return Timing.of(samples)


# -- building the cases ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """A stack to time, built fresh for each controller (tasks are bound to one stack).

    Attributes:
        label: what the table shows.
        build: ``robot -> Stack``.
        q: configuration of the timed calls (None: the robot's home), rad.
        expect_transitioning: the m the record must show (checked, reported).
        sources: what is in transition, for the table.
    """

    label: str
    build: Callable[[RobotDescription], Stack]
    q: np.ndarray | None = None
    expect_transitioning: int = 0
    sources: str = ""


@dataclass(frozen=True)
class TickResult:
    """One timed controller case.

    Attributes:
        robot, case, engine: what was timed.
        timing: per call of ``controller.compute``; None if the engine raised (``error`` says why).
        transitioning, subsets_evaluated, approximated: the last record's engine diagnostics.
        expected: the transitioning count the case was built for.
        tau: the last torque (to compare engines).
    """

    robot: str
    case: str
    engine: str
    timing: Timing | None
    transitioning: int = -1
    subsets_evaluated: int = -1
    approximated: int = -1
    expected: int = 0
    sources: str = ""
    tau: np.ndarray | None = field(default=None, repr=False)
    error: str = ""

    @property
    def check(self) -> str:
        """Says "ok" when the record shows the intended m, exactly (and no approximation)."""
        if self.timing is None:
            return "raised"
        good = self.transitioning == self.expected and self.approximated == 0
        return "ok" if good else f"MISMATCH (m={self.transitioning}, approx={self.approximated})"


def _state(robot: RobotDescription, q: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The timed state: q (home by default) and a small, fixed joint velocity, rad/s."""
    q = np.array(robot.home_q if q is None else q, dtype=float)
    dq = 0.1 * np.cos(np.arange(len(q), dtype=float))
    return q, dq


def time_case(
    robot: RobotDescription,
    case: Case,
    mode: Mode,
    *,
    engine: str = "fast",
    max_subsets: int | None = None,
) -> TickResult:
    """Time ``controller.compute`` on ``case``'s stack at its state, all calls at ``T_TIMED``."""
    options: dict[str, object] = {"engine": engine}
    if max_subsets is not None:
        options["max_subsets"] = max_subsets
    controller = Controller(robot, case.build(robot), **options)
    q, dq = _state(robot, case.q)
    try:
        record = controller.compute(q, dq, T_TIMED)
    except TooManyTransitionsError as exc:
        return TickResult(
            robot.name,
            case.label,
            engine,
            None,
            expected=case.expect_transitioning,
            sources=case.sources,
            error=str(exc),
        )
    timing = time_calls(lambda: controller.compute(q, dq, T_TIMED), mode)
    record = controller.compute(q, dq, T_TIMED)
    return TickResult(
        robot.name,
        case.label,
        engine,
        timing,
        record.engine.transitioning,
        record.engine.subsets_evaluated,
        record.engine.approximated,
        case.expect_transitioning,
        case.sources,
        np.array(record.tau),
    )


def _joint(robot: RobotDescription, i: int) -> str:
    """Name of joint ``i`` (negative: from the end)."""
    return _joint_names(robot)[i]


_NAMES: dict[str, tuple[str, ...]] = {}


def _joint_names(robot: RobotDescription) -> tuple[str, ...]:
    """The robot's joint names, in model order (cached; read from a throw-away controller)."""
    if robot.name not in _NAMES:
        probe = Controller(robot, Stack([Level([JointPosture()])]))
        _NAMES[robot.name] = tuple(probe.model.joint_names)
    return _NAMES[robot.name]


def _limits(robot: RobotDescription, in_buffer: Sequence[int] = ()) -> JointLimits:
    """The robot's joint limits with buffer BETA; each joint of ``in_buffer`` (the k-th of them)
    gets an upper limit (0.35 + 0.1 k) β above its home angle, so that it sits inside its buffer
    with 0 < h < 1 (h = ½(1 + cos(π d/β)), d the distance to the limit)."""
    q = np.asarray(robot.home_q, dtype=float)
    upper = {
        _joint(robot, i): float(q[i] + (0.35 + 0.1 * k) * BETA) for k, i in enumerate(in_buffer)
    }
    return JointLimits(upper=upper or None, buffer=BETA)


def pose_posture(robot: RobotDescription) -> Stack:
    """Level([Pose(tool)]) > Level([JointPosture()])."""
    return Stack(
        [Level([Pose(robot.tool_frame)], name="pose"), Level([JointPosture()], name="posture")]
    )


def four_levels(robot: RobotDescription, in_buffer: Sequence[int] = ()) -> Stack:
    """Joint limits > orientation > position > posture (tool frame), joints ``in_buffer`` in their
    buffers."""
    tool = robot.tool_frame
    return Stack(
        [
            Level([_limits(robot, in_buffer)], name="limits"),
            Level([Orientation(tool)], name="orientation"),
            Level([Position(tool)], name="position"),
            Level([JointPosture()], name="posture"),
        ]
    )


def _extra_levels(robot: RobotDescription) -> list[Level]:
    """The levels added one by one below "position" in the level scan (none in transition)."""
    frames = MIDDLE_FRAMES[robot.name]
    return [
        Level([Position(frames[0], name=f"middle:{frames[0]}")], name="middle"),
        Level([JointPosture(joints=[_joint(robot, -1)], name="lock_a")], name="lock_a"),
        Level([JointPosture(joints=[_joint(robot, -2)], name="lock_b")], name="lock_b"),
        Level([Position(frames[1], name=f"middle:{frames[1]}")], name="middle_b"),
    ]


def deep_stack(robot: RobotDescription, count: int) -> Stack:
    """``count`` levels (2..8): the first ``count − 1`` of limits, orientation, position, a middle
    frame's Position, a lock of the last joint, a lock of the one before, a second middle frame's
    Position; then the posture. count = 4 is :func:`four_levels`, count = 6 the "six levels"."""
    tool = robot.tool_frame
    upper = [
        Level([_limits(robot)], name="limits"),
        Level([Orientation(tool)], name="orientation"),
        Level([Position(tool)], name="position"),
        *_extra_levels(robot),
    ]
    return Stack([*upper[: count - 1], Level([JointPosture()], name="posture")])


def lock_stack(robot: RobotDescription, count: int) -> Stack:
    """``count`` levels: ``count − 1`` single-joint locks (joints 0, 1, ...), each its own level
    and each taking a degree of freedom, then the posture."""
    locks = [
        Level([JointPosture(joints=[_joint(robot, i)], name=f"lock_{i}")], name=f"lock_{i}")
        for i in range(count - 1)
    ]
    return Stack([*locks, Level([JointPosture()], name="posture")])


#: The order in which section 3 adds transitioning blocks: ("limit", joint), ("lock", joint from
#: the end), ("position", middle frame index). 4 + 3 + 3 = 10.
TRANSITION_ORDER: tuple[tuple[str, int], ...] = (
    ("limit", 0),
    ("limit", 1),
    ("lock", -1),
    ("position", 0),
    ("limit", 2),
    ("lock", -2),
    ("position", 1),
    ("limit", 3),
    ("lock", -3),
    ("position", 2),
)


def transition_sources(m: int) -> str:
    """Short description of the first m sources: "2 limits + 1 lock + 1 pos"."""
    chosen = TRANSITION_ORDER[:m]
    parts = []
    for kind, short in (("limit", "lim"), ("lock", "lock"), ("position", "pos")):
        count = sum(1 for k, _ in chosen if k == kind)
        if count:
            parts.append(f"{count} {short}")
    return " + ".join(parts) or "none"


def transition_stack(robot: RobotDescription, m: int) -> Stack:
    """The four-level stack with m blocks in transition at ``T_TIMED``: the first m of
    TRANSITION_ORDER. Joints in their limit buffers (narrow custom upper limits); single-joint
    locks ramped into a "locks" level below the limits; Positions of middle frames ramped into the
    position level. Ramps start at t = 0 and last 1.0, 1.2, ... s, so at T_TIMED each is mid-ramp
    (distinct activations)."""
    chosen = TRANSITION_ORDER[:m]
    limited = [i for kind, i in chosen if kind == "limit"]
    stack = four_levels(robot, limited)
    stack.add_level("locks", below="limits")
    ramped: list[tuple[TaskBase, str]] = []
    for kind, i in chosen:
        if kind == "lock":
            joint = _joint(robot, i)
            ramped.append((JointPosture(joints=[joint], name=f"lock:{joint}"), "locks"))
        elif kind == "position":
            frame = MIDDLE_FRAMES[robot.name][i]
            ramped.append((Position(frame, name=f"middle:{frame}"), "position"))
    for k, (task, level) in enumerate(ramped):
        stack.insert(task, into=level, over=1.0 + 0.2 * k, at=0.0)
    return stack


# -- section 1: the basic stacks ------------------------------------------------------------------
BASIC_CASES = (
    Case("pose+posture", pose_posture),
    Case("limits>ori>pos>posture", four_levels),
    Case(
        "limits>ori>pos>posture, 2 in buffer",
        lambda robot: four_levels(robot, (0, 1)),
        expect_transitioning=2,
        sources="2 lim",
    ),
)


def bench_basic(mode: Mode, robots: Sequence[str] = ROBOTS) -> list[TickResult]:
    """Section 1: the three basic cases per robot, fast engine, and the first two on the reference."""
    results = []
    for name in robots:
        robot = load(name)
        for case in BASIC_CASES:
            results.append(time_case(robot, case, mode))
        for case in BASIC_CASES[:2]:
            results.append(time_case(robot, case, mode, engine="reference"))
    return results


# -- section 2: levels ----------------------------------------------------------------------------
@dataclass(frozen=True)
class LevelScan:
    """Stacks of growing depth on one robot.

    Attributes:
        kind: "stack" (:func:`deep_stack`) or "locks" (:func:`lock_stack`).
        counts, results: depth and timing of each stack.
        slope_median, slope_min: least-squares slope of the median (min) time vs depth, µs/level.
    """

    robot: str
    kind: str
    counts: tuple[int, ...]
    results: tuple[TickResult, ...]
    slope_median: float
    slope_min: float

    def at(self, count: int) -> TickResult | None:
        """The result of depth ``count``, if measured."""
        return dict(zip(self.counts, self.results, strict=True)).get(count)

    def six_minus_four(self, which: str = "min") -> float | None:
        """(six-level − four-level time) / 2, µs, on the "min" or the "median", when both depths
        were measured."""
        four, six = self.at(4), self.at(6)
        if four is None or six is None or four.timing is None or six.timing is None:
            return None
        return (getattr(six.timing, which) - getattr(four.timing, which)) / 2


def _slope(counts: Sequence[int], values: Sequence[float]) -> float:
    """Least-squares slope of values vs counts."""
    return float(np.polyfit(np.asarray(counts, float), np.asarray(values, float), 1)[0])


def bench_levels(mode: Mode, robots: Sequence[str] = ROBOTS) -> list[LevelScan]:
    """Section 2: per robot, the deep_stack scan (its depth 6 is the "six levels" case) and the
    lock scan (every level takes a degree of freedom), with the slope per level."""
    scans = []
    for name in robots:
        robot = load(name)
        n = len(_joint_names(robot))
        plans: list[tuple[str, Callable[[RobotDescription, int], Stack], tuple[int, ...]]] = [
            ("stack", deep_stack, mode.level_counts),
            ("locks", lock_stack, tuple(c for c in mode.level_counts if c <= n + 1)),
        ]
        for kind, builder, counts in plans:
            results = tuple(
                time_case(
                    robot,
                    Case(f"{count} levels", lambda r, c=count, b=builder: b(r, c)),
                    mode,
                )
                for count in counts
            )
            medians = [r.timing.median for r in results if r.timing is not None]
            minima = [r.timing.min for r in results if r.timing is not None]
            scans.append(
                LevelScan(
                    name, kind, counts, results, _slope(counts, medians), _slope(counts, minima)
                )
            )
    return scans


# -- section 3: m in transition -------------------------------------------------------------------
def bench_transitions(mode: Mode, robots: Sequence[str] = ROBOTS) -> list[TickResult]:
    """Section 3: m blocks in transition, exact (max_subsets = 1024), fast engine for every m and
    the reference engine up to ``mode.reference_max_m``."""
    results = []
    for name in robots:
        robot = load(name)
        for m in mode.m_values:
            case = Case(
                f"m={m}",
                lambda r, m=m: transition_stack(r, m),
                expect_transitioning=m,
                sources=transition_sources(m),
            )
            results.append(time_case(robot, case, mode, max_subsets=EXACT_SUBSETS))
            if m <= mode.reference_max_m:
                results.append(time_case(robot, case, mode, engine="reference"))
    return results


# -- section 4: the collision scenario ------------------------------------------------------------
#: One closed-loop tick: compute time (s), time (s), transitioning, subsets_evaluated, approximated.
TickSample = tuple[float, float, int, int, int]


@dataclass(frozen=True)
class TickLog:
    """Every tick of one closed-loop run: compute time, s, and the engine diagnostics."""

    seconds: np.ndarray
    times: np.ndarray
    transitioning: np.ndarray
    subsets: np.ndarray
    approximated: np.ndarray


@contextmanager
def timed_compute(sink: list[TickSample]) -> Iterator[None]:
    """While open, every ``Controller.compute`` call appends a :class:`TickSample` (its wall time
    and the record's engine diagnostics; not the record itself, whose objects would slow the
    garbage collector down as they pile up) to ``sink``. It wraps the method on the class, which is
    how to reach the controller that :func:`run_scenario` builds inside (there is no public hook
    for it)."""
    original = Controller.compute

    def compute(self: Controller, q: np.ndarray, dq: np.ndarray, t: float) -> TorqueRecord:
        t0 = time.perf_counter()
        record = original(self, q, dq, t)
        seconds = time.perf_counter() - t0
        engine = record.engine
        sink.append(
            (
                seconds,
                record.time,
                engine.transitioning,
                engine.subsets_evaluated,
                engine.approximated,
            )
        )
        return record

    Controller.compute = compute  # type: ignore[method-assign]
    try:
        yield
    finally:
        Controller.compute = original  # type: ignore[method-assign]


@contextmanager
def timed_loop(sink: list[float]) -> Iterator[None]:
    """While open, the wall time (s) of each closed loop ``run_scenario`` runs (``runner.run``,
    the simulator included, set-up and metrics excluded) is appended to ``sink``."""
    original = scenarios_module.run

    def run(*args: object, **kwargs: object) -> object:
        t0 = time.perf_counter()
        log = original(*args, **kwargs)
        sink.append(time.perf_counter() - t0)
        return log

    scenarios_module.run = run  # type: ignore[assignment]
    try:
        yield
    finally:
        scenarios_module.run = original


def _tick_log(ticks: list[TickSample]) -> TickLog:
    """The arrays of a run's ticks."""
    columns = list(zip(*ticks, strict=True))
    return TickLog(*(np.array(column) for column in columns))


@dataclass(frozen=True)
class WorstTick:
    """One tick of a run: its index, time (s), compute time (µs) and engine diagnostics."""

    label: str
    index: int
    time: float
    us: float
    transitioning: int
    subsets: int
    approximated: int


@dataclass(frozen=True)
class CollisionResult:
    """Section 4: the "collision" scenario on the Panda, MuJoCo, default controller.

    Attributes:
        ticks, runs: ticks per run and runs (the trajectory is the same each run).
        median_us, p99_us: median and p99 compute time over every tick of every run.
        worst: the worst tick of the first run; the worst after its first tick (the cold one); and
            the worst of the per-tick minimum over the runs (OS noise removed).
        max_transitioning, max_subsets, approximated_ticks: over the first run.
        over_period: ticks of the first run whose compute took longer than the control period.
    """

    robot: str
    simulator: str
    ticks: int
    runs: int
    median_us: float
    p99_us: float
    worst: tuple[WorstTick, ...]
    max_transitioning: int
    max_subsets: int
    approximated_ticks: int
    over_period: int
    accuracy: Accuracy | None = None


@dataclass(frozen=True)
class Accuracy:
    """The default controller's torque against exact IDVA at the same states (one more run, not
    timed): ``|τ − τ_exact|`` max over every tick and median over the approximated ones, N·m;
    the largest exact |τ|; the largest step of τ between ticks, bounded and exact, N·m."""

    ticks: int
    approximated: int
    max_error: float
    median_error: float
    max_tau: float
    max_step: float
    max_step_exact: float


@contextmanager
def exact_shadow(sink: list[tuple[np.ndarray, np.ndarray, int]]) -> Iterator[None]:
    """While open, every ``Controller.compute`` of a default controller also runs a controller
    with the same robot, stack and options but an unlimited bound at the same (q, q̇, t), and
    appends (τ, τ_exact, approximated) to ``sink``."""
    original_init, original_compute = Controller.__init__, Controller.compute
    shadows: dict[int, Controller] = {}

    def init(self: Controller, *args: object, **kwargs: object) -> None:
        original_init(self, *args, **kwargs)
        if "max_subsets" not in kwargs:
            shadow = object.__new__(Controller)
            original_init(shadow, *args, **{**kwargs, "max_subsets": 1 << 14})
            shadows[id(self)] = shadow

    def compute(self: Controller, q: np.ndarray, dq: np.ndarray, t: float) -> TorqueRecord:
        record = original_compute(self, q, dq, t)
        shadow = shadows.get(id(self))
        if shadow is not None:
            exact = original_compute(shadow, q, dq, t)
            sink.append((record.tau, exact.tau, record.engine.approximated))
        return record

    Controller.__init__ = init  # type: ignore[method-assign]
    Controller.compute = compute  # type: ignore[method-assign]
    try:
        yield
    finally:
        Controller.__init__ = original_init  # type: ignore[method-assign]
        Controller.compute = original_compute  # type: ignore[method-assign]


def collision_accuracy() -> Accuracy:
    """One more run of the collision scenario with an exact shadow controller (not timed)."""
    sink: list[tuple[np.ndarray, np.ndarray, int]] = []
    with exact_shadow(sink):
        run_scenario("collision", simulator="mujoco", robot="panda", plots=False)
    tau = np.array([x[0] for x in sink])
    exact = np.array([x[1] for x in sink])
    approximated = np.array([x[2] > 0 for x in sink])
    error = np.abs(tau - exact).max(axis=1)
    return Accuracy(
        len(sink),
        int(approximated.sum()),
        float(error.max()),
        float(np.median(error[approximated])) if approximated.any() else 0.0,
        float(np.abs(exact).max()),
        float(np.abs(np.diff(tau, axis=0)).max()),
        float(np.abs(np.diff(exact, axis=0)).max()),
    )


def _worst(label: str, log: TickLog, seconds: np.ndarray, first: int = 0) -> WorstTick:
    """The tick of largest ``seconds`` from index ``first`` on."""
    k = first + int(np.argmax(seconds[first:]))
    return WorstTick(
        label,
        k,
        float(log.times[k]),
        float(seconds[k] * 1e6),
        int(log.transitioning[k]),
        int(log.subsets[k]),
        int(log.approximated[k]),
    )


def bench_collision(mode: Mode) -> CollisionResult:
    """Section 4: run the registered "collision" scenario on the Panda (MuJoCo, the scenario's
    controller, full duration) ``mode.repeats`` times, timing every ``controller.compute``."""
    logs = []
    for _ in range(mode.repeats):
        ticks: list[TickSample] = []
        gc.collect()  # every run starts from the same, clean heap
        with timed_compute(ticks):
            run_scenario("collision", simulator="mujoco", robot="panda", plots=False)
        logs.append(_tick_log(ticks))
    period = registry().scenarios.get_obj("collision").control_period
    first = logs[0]
    length = min(len(log.seconds) for log in logs)
    per_tick_min = np.min([log.seconds[:length] for log in logs], axis=0)
    worst = [_worst("worst tick (run 1)", first, first.seconds)]
    if worst[0].index == 0:  # the cold first tick: show the worst of the others too
        worst.append(_worst("worst tick after tick 0 (run 1)", first, first.seconds, first=1))
    if mode.repeats > 1:
        worst.append(_worst(f"worst of per-tick min over {mode.repeats} runs", first, per_tick_min))
    return CollisionResult(
        "panda",
        "mujoco",
        len(first.seconds),
        mode.repeats,
        float(np.median(np.concatenate([log.seconds for log in logs])) * 1e6),
        float(np.percentile(np.concatenate([log.seconds for log in logs]), 99) * 1e6),
        tuple(worst),
        int(first.transitioning.max()),
        int(first.subsets.max()),
        int(np.count_nonzero(first.approximated)),
        int(np.count_nonzero(first.seconds > period)),
        collision_accuracy(),
    )


# -- section 5: baselines -------------------------------------------------------------------------
@dataclass(frozen=True)
class Baseline:
    """A reference point on one robot: ``what`` ("computeAllTerms", "pink IK step") and its timing
    (None with ``note`` when it could not be run)."""

    robot: str
    what: str
    timing: Timing | None
    note: str = ""


def _pink() -> object | None:
    """The pink module, or None if it (or qpsolvers with a solver) is missing."""
    try:
        pink = importlib.import_module("pink")
        qpsolvers = importlib.import_module("qpsolvers")
    except ImportError:
        return None
    return pink if qpsolvers.available_solvers else None


def bench_baselines(mode: Mode, robots: Sequence[str] = ROBOTS) -> list[Baseline]:
    """Section 5: ``pinocchio.computeAllTerms`` at the timed state, and one pink IK step (a
    FrameTask on the tool and a PostureTask; ``Configuration.update`` + ``solve_ik``) if pink is
    installed."""
    import pinocchio

    from taskstack_pinocchio.model import build_model

    pink = _pink()
    results = []
    for name in robots:
        robot = load(name)
        model = build_model(robot)
        data = model.createData()
        q, dq = _state(robot, None)
        timing = time_calls(
            lambda m=model, d=data, q=q, dq=dq: pinocchio.computeAllTerms(m, d, q, dq), mode
        )
        results.append(Baseline(name, "computeAllTerms", timing))
        if pink is None:
            results.append(Baseline(name, "pink IK step", None, PINK_MISSING))
            continue
        results.append(_pink_step(pink, robot, model, q, mode))
    return results


def _pink_step(
    pink: object, robot: RobotDescription, model: object, q: np.ndarray, mode: Mode
) -> Baseline:
    """Time one pink differential-IK step at q: update the configuration, solve the QP."""
    import qpsolvers
    from pink.tasks import FrameTask, PostureTask

    solver = "daqp" if "daqp" in qpsolvers.available_solvers else qpsolvers.available_solvers[0]
    configuration = pink.Configuration(model, model.createData(), q)
    frame_task = FrameTask(robot.tool_frame, position_cost=1.0, orientation_cost=1.0)
    posture_task = PostureTask(cost=1e-3)
    start = configuration.get_transform_frame_to_world(robot.tool_frame)
    target = start.copy()
    target.translation = target.translation + np.array([0.0, 0.05, 0.0])
    frame_task.set_target(target)
    posture_task.set_target(q)
    tasks = [frame_task, posture_task]

    def step() -> np.ndarray:
        configuration.update(q)
        return pink.solve_ik(configuration, tasks, 0.002, solver=solver)

    return Baseline(robot.name, "pink IK step", time_calls(step, mode), f"solver {solver}")


# -- section 6: closed loop -----------------------------------------------------------------------
@dataclass(frozen=True)
class LoopResult:
    """ramped_lock on one simulator: the best of ``runs`` runs.

    Attributes:
        ticks, simulated: control ticks and simulated seconds per run.
        loop_s: wall time of the run loop (``runner.run``: controller + simulator + logging), s.
        total_s: wall time of the whole ``run_scenario`` call (set-up and metrics too), s.
        compute_share: fraction of the loop spent in ``controller.compute``.
    """

    scenario: str
    robot: str
    simulator: str
    runs: int
    ticks: int
    simulated: float
    loop_s: float
    total_s: float
    compute_share: float

    @property
    def ticks_per_second(self) -> float:
        """Control ticks per wall second."""
        return self.ticks / self.loop_s

    @property
    def real_time_factor(self) -> float:
        """Simulated time / wall time of the loop."""
        return self.simulated / self.loop_s


def bench_closed_loop(
    mode: Mode, simulators: Sequence[str] = ("mujoco", "pybullet", "integrator")
) -> list[LoopResult]:
    """Section 6: run_scenario("ramped_lock") (arm6, 500 Hz) on each simulator, ``mode.repeats``
    times, timing the run loop."""
    results = []
    for simulator in simulators:
        best: LoopResult | None = None
        for _ in range(mode.repeats):
            loops: list[float] = []
            ticks: list[TickSample] = []
            gc.collect()
            t0 = time.perf_counter()
            with timed_loop(loops), timed_compute(ticks), _quiet_stdout():  # pybullet prints
                result = run_scenario(
                    "ramped_lock",
                    simulator=simulator,
                    robot="arm6",
                    duration=mode.loop_duration,
                    plots=False,
                )
            total = time.perf_counter() - t0
            count = len(result.log.time)
            period = float(np.median(np.diff(result.log.time)))
            share = sum(sample[0] for sample in ticks) / loops[0]
            run = LoopResult(
                "ramped_lock",
                "arm6",
                simulator,
                mode.repeats,
                count,
                count * period,
                loops[0],
                total,
                share,
            )
            if best is None or run.loop_s < best.loop_s:
                best = run
        assert best is not None
        results.append(best)
    return results


# -- the machine ----------------------------------------------------------------------------------
#: Load average when this module was imported (the machine may be shared).
_LOAD = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence writes to file descriptor 1 from C code (pybullet prints "argv[0]=" there on
    connecting; its "build time" line goes to stderr and is left alone)."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stream without a descriptor
        fd = -1
    if fd < 0:
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w", encoding="utf-8") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _version(module: str, distribution: str | None = None) -> str:
    """``module.__version__``, else the installed distribution's version, else "not installed"."""
    try:
        with _quiet_stdout():
            imported = importlib.import_module(module)
    except ImportError:
        return "not installed"
    version = getattr(imported, "__version__", None)
    if version:
        return str(version)
    try:
        return importlib.metadata.version(distribution or module)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def cpu_model() -> str:
    """The CPU model from /proc/cpuinfo (else platform's guess)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "Hardware", "cpu model") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine(*, finished: bool = False) -> dict[str, str]:
    """CPU, cores, OS, the versions that matter and the load average (which counts this
    benchmark's own process: about 1 while it runs), at start and, if ``finished``, now."""
    info = {
        "CPU": cpu_model(),
        "cores (os.cpu_count())": str(os.cpu_count()),
        "OS": f"{platform.system()} {platform.release()} ({platform.machine()})",
        "Python": platform.python_version(),
        "numpy": _version("numpy"),
        "pinocchio": _version("pinocchio", "pin"),
        "mujoco": _version("mujoco"),
        "pybullet": _version("pybullet"),
        "pink": _version("pink", "pin-pink"),
        "load average at start (1, 5, 15 min)": ", ".join(f"{x:.2f}" for x in _LOAD),
    }
    if finished and hasattr(os, "getloadavg"):
        info["load average at the end"] = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return info


# -- tables ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Table:
    """A titled table of strings, printed with fixed-width columns or written as Markdown."""

    title: str
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    notes: tuple[str, ...] = ()

    def _numeric(self) -> list[bool]:
        """Per column: right-aligned (every non-empty cell starts like a number)?"""
        return [
            bool(self.rows) and all(not r[i] or _NUMBER.match(r[i]) for r in self.rows)
            for i in range(len(self.headers))
        ]

    def text(self) -> str:
        """Fixed-width text."""
        widths = [
            max(len(h), *(len(r[i]) for r in self.rows)) if self.rows else len(h)
            for i, h in enumerate(self.headers)
        ]
        right = self._numeric()

        def line(cells: Sequence[str]) -> str:
            return "  ".join(
                c.rjust(w) if r else c.ljust(w)
                for c, w, r in zip(cells, widths, right, strict=True)
            ).rstrip()

        out = [
            self.title,
            "=" * len(self.title),
            line(self.headers),
            line(["-" * w for w in widths]),
        ]
        out += [line(r) for r in self.rows]
        out += [f"  {n}" for n in self.notes]
        return "\n".join(out)

    def markdown(self) -> str:
        """A Markdown section (### title, pipe table, notes as a list)."""

        def row(cells: Sequence[str]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

        out = [
            f"### {self.title}",
            "",
            row(self.headers),
            "|" + "|".join(" ---: " if r else " --- " for r in self._numeric()) + "|",
        ]
        out += [row(r) for r in self.rows]
        if self.notes:
            out += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(out)


_NUMBER = re.compile(r"^[-+]?[\d.—]")


def _us(value: float | None) -> str:
    """µs with sensible precision; "—" for None."""
    if value is None or not math.isfinite(value):
        return "—"
    return f"{value:.1f}" if value < 1000 else f"{value:.0f}"


def _signed(value: float | None) -> str:
    """The value with its sign, e.g. "+12.3"; "—" for None."""
    return "—" if value is None else f"{value:+.1f}"


def _ratio(a: float | None, b: float | None) -> str:
    """a / b as "12.3×"."""
    if a is None or b is None or b == 0:
        return "—"
    return f"{a / b:.1f}×"


def _timing_cells(timing: Timing | None) -> tuple[str, str, str, str]:
    """min, median, p99, calls."""
    if timing is None:
        return ("—", "—", "—", "0")
    return (_us(timing.min), _us(timing.median), _us(timing.p99), str(timing.calls))


def _find(
    results: Sequence[TickResult], robot: str, case: str, engine: str = "fast"
) -> TickResult | None:
    """The result of (robot, case, engine), if any."""
    for r in results:
        if (r.robot, r.case, r.engine) == (robot, case, engine):
            return r
    return None


def _max_dtau(a: TickResult | None, b: TickResult | None) -> str:
    """max |τ_a − τ_b|, N·m."""
    if a is None or b is None or a.tau is None or b.tau is None:
        return "—"
    return f"{float(np.max(np.abs(a.tau - b.tau))):.1e}"


def table_basic(results: Sequence[TickResult]) -> Table:
    """Section 1's table."""
    rows = []
    for r in results:
        fast = _find(results, r.robot, r.case) if r.engine == "reference" else None
        rows.append(
            (
                r.robot,
                r.case,
                r.engine,
                *_timing_cells(r.timing),
                str(r.transitioning),
                str(r.subsets_evaluated),
                r.check,
                _max_dtau(r, fast) if fast else "",
            )
        )
    return Table(
        "1. Basic stacks: controller.compute per tick (µs)",
        (
            "robot",
            "stack",
            "engine",
            "min",
            "median",
            "p99",
            "calls",
            "m",
            "subsets",
            "check",
            "|Δτ| vs fast",
        ),
        tuple(rows),
        (
            "At the robot's home configuration, q̇ = 0.1 cos(i) rad/s; m = transitioning blocks in "
            "the record.",
            "2 in buffer: joints 0 and 1 get an upper limit 0.35β and 0.45β above their home angle "
            "(β = 0.15 rad).",
            "|Δτ| vs fast: max |τ_reference − τ_fast|, N·m, at the same state.",
        ),
    )


def table_levels(scans: Sequence[LevelScan]) -> list[Table]:
    """Section 2's tables: the depth scans and the per-level figures."""
    rows = []
    for scan in scans:
        for count, r in zip(scan.counts, scan.results, strict=True):
            rows.append(
                (
                    scan.robot,
                    scan.kind,
                    str(count),
                    *_timing_cells(r.timing),
                    str(r.transitioning),
                    r.check,
                )
            )
    summary = []
    for scan in scans:
        six = scan.at(6) if scan.kind == "stack" else None
        summary.append(
            (
                scan.robot,
                scan.kind,
                "—" if six is None else _us(_stat(six.timing, "min")),
                "—" if six is None else _us(_stat(six.timing, "median")),
                "—" if six is None else _signed(scan.six_minus_four("min")),
                "—" if six is None else _signed(scan.six_minus_four("median")),
                f"{scan.slope_min:+.1f}",
                f"{scan.slope_median:+.1f}",
            )
        )
    return [
        Table(
            "2a. Levels: stacks of growing depth, controller.compute per tick (µs)",
            ("robot", "scan", "levels", "min", "median", "p99", "calls", "m", "check"),
            tuple(rows),
            (
                "scan 'stack': limits > orientation > position > middle-frame Position > "
                "lock(last joint) > lock(joint before) > second middle-frame Position, the first "
                "(levels − 1) of them, then the posture;",
                '  4 levels = limits>ori>pos>posture, 6 levels = the "six levels" case. None in transition.',
                "scan 'locks': (levels − 1) single-joint JointPosture levels on joints 0, 1, ..., "
                "then the posture: every level takes a degree of freedom.",
                "On a 6-DOF arm orientation + position take every DOF, so the levels below them are "
                "not solved (the engine stops once no DOF is left); on the Panda one DOF is left for "
                "the next level.",
            ),
        ),
        Table(
            "2b. Each extra level (µs)",
            (
                "robot",
                "scan",
                "six levels min",
                "median",
                "(six − four)/2 min",
                "median",
                "slope min",
                "median",
            ),
            tuple(summary),
            (
                "slope: least-squares fit of the time against the number of levels over the scan, "
                "µs per level, on the per-case min and on the median.",
                "The min is the figure to read here: medians move by ±100 µs from case to case when "
                "the machine is busy, which swamps a per-level difference.",
            ),
        ),
    ]


def table_transitions(results: Sequence[TickResult]) -> Table:
    """Section 3's table: fast and reference side by side."""
    rows = []
    for r in results:
        if r.engine != "fast":
            continue
        ref = _find(results, r.robot, r.case, "reference")
        ref_cell = (
            "—" if ref is None else ("raised" if ref.timing is None else _us(ref.timing.median))
        )
        ratio = (
            _ratio(ref.timing.median, r.timing.median) if ref and ref.timing and r.timing else "—"
        )
        rows.append(
            (
                r.robot,
                str(r.expected),
                r.sources,
                *_timing_cells(r.timing),
                str(r.subsets_evaluated),
                str(r.approximated),
                r.check,
                ref_cell,
                ratio,
                _max_dtau(ref, r) if ref else "—",
            )
        )
    return Table(
        "3. m blocks in transition, exact (max_subsets = 1024): controller.compute per tick (µs)",
        (
            "robot",
            "m",
            "in transition",
            "min",
            "median",
            "p99",
            "calls",
            "subsets",
            "approx",
            "check",
            "reference median",
            "ref/fast",
            "|Δτ|",
        ),
        tuple(rows),
        (
            "Stack: limits > locks > orientation > position > posture (tool frame), at the home "
            "configuration.",
            "lim: a joint in its limit buffer (narrow custom upper limit); lock: a single-joint "
            "JointPosture ramped into the locks level; pos: a middle frame's Position ramped into "
            "the position level.",
            "Order of addition: lim0, lim1, lock(n−1), pos, lim2, lock(n−2), pos, lim3, lock(n−3), "
            "pos. Every ramp is mid-way at the timed t.",
            "check: the record shows exactly m transitioning and approximated = 0. "
            "|Δτ|: max |τ_ref − τ_fast|, N·m.",
        ),
    )


def table_collision(result: CollisionResult) -> Table:
    """Section 4's table."""
    rows = [
        (
            w.label,
            str(w.index),
            f"{w.time:.3f}",
            _us(w.us),
            str(w.transitioning),
            str(w.subsets),
            str(w.approximated),
        )
        for w in result.worst
    ]
    return Table(
        "4. Collision scenario (Panda, MuJoCo, default controller): controller.compute per tick (µs)",
        ("tick", "index", "t (s)", "µs", "m", "subsets", "approx"),
        tuple(rows),
        (
            f"{result.ticks} ticks per run (3 s at 500 Hz), {result.runs} run(s); over every tick: "
            f"median {_us(result.median_us)} µs, p99 {_us(result.p99_us)} µs.",
            "Per-tick min over runs: every run follows the same trajectory, so the min over runs "
            "of each tick removes one-off delays of the machine; its worst tick is the cost of the "
            "hardest tick itself.",
            f"Over run 1: max transitioning {result.max_transitioning}, max subsets {result.max_subsets}, "
            f"ticks with approximated > 0: {result.approximated_ticks}; ticks whose compute took "
            f"longer than the 2 ms control period: {result.over_period}.",
            "m counts transitioning blocks; fading directions of the collision level's "
            "SingularFilter also branch.",
            *_accuracy_notes(result.accuracy),
        ),
    )


def _accuracy_notes(accuracy: Accuracy | None) -> tuple[str, ...]:
    if accuracy is None:
        return ()
    return (
        f"Against exact IDVA at the same states (one more run, an unlimited bound beside the "
        f"default controller): {accuracy.approximated} of {accuracy.ticks} ticks approximated; "
        f"|τ − τ_exact| max {accuracy.max_error:.2f} N·m, median over the approximated ticks "
        f"{accuracy.median_error:.2f} N·m, where the largest exact |τ| is {accuracy.max_tau:.1f} "
        f"N·m; largest torque step between ticks {accuracy.max_step:.2f} N·m (exact: "
        f"{accuracy.max_step_exact:.2f} N·m).",
    )


def table_baselines(baselines: Sequence[Baseline]) -> Table:
    """Section 5's table: the baselines."""
    rows = tuple((b.robot, b.what, *_timing_cells(b.timing), b.note) for b in baselines)
    return Table(
        "5. Baselines (µs)",
        ("robot", "baseline", "min", "median", "p99", "calls", "note"),
        rows,
        (
            "computeAllTerms: pinocchio.computeAllTerms(model, data, q, q̇) at the same state (the "
            "controller's dynamics backend calls it once per tick).",
            "pink IK step: Configuration.update(q) + solve_ik([FrameTask(tool), PostureTask], dt = 2 ms) "
            "with pink's default limits (velocity IK: no dynamics, no torque).",
        ),
    )


def _stat(timing: Timing | None, which: str) -> float | None:
    """``timing.median`` or ``timing.min``; None without a timing."""
    return None if timing is None else getattr(timing, which)


def table_ratios(baselines: Sequence[Baseline], basic: Sequence[TickResult]) -> Table:
    """Section 5b: fast vs computeAllTerms, reference and pink, on medians and on minima."""
    cat = {b.robot: b.timing for b in baselines if b.what == "computeAllTerms" and b.timing}
    pink = {b.robot: b.timing for b in baselines if b.what.startswith("pink") and b.timing}
    rows = []
    for robot in dict.fromkeys(b.robot for b in baselines):
        for case in ("pose+posture", "limits>ori>pos>posture"):
            fast, ref = _find(basic, robot, case), _find(basic, robot, case, "reference")
            ft, rt = (fast.timing if fast else None), (ref.timing if ref else None)
            cells = [robot, case]
            for other, numerator_is_fast in (
                (cat.get(robot), True),
                (rt, False),
                (pink.get(robot), True),
            ):
                for which in ("median", "min"):
                    f, o = _stat(ft, which), _stat(other, which)
                    cells.append(_ratio(f, o) if numerator_is_fast else _ratio(o, f))
            rows.append(tuple(cells))
    return Table(
        "5b. Ratios",
        (
            "robot",
            "stack",
            "fast/computeAllTerms median",
            "min",
            "reference/fast median",
            "min",
            "fast/pink median",
            "min",
        ),
        tuple(rows),
        ("reference/fast for the m cases: section 3.",),
    )


def table_loop(results: Sequence[LoopResult]) -> Table:
    """Section 6's table."""
    rows = [
        (
            r.simulator,
            str(r.ticks),
            f"{r.simulated:.2f}",
            f"{r.loop_s:.3f}",
            f"{r.ticks_per_second:.0f}",
            f"{r.real_time_factor:.1f}",
            f"{100 * r.compute_share:.0f} %",
            f"{r.total_s:.3f}",
        )
        for r in results
    ]
    runs = results[0].runs if results else 0
    return Table(
        "6. Closed loop: ramped_lock (arm6, 500 Hz)",
        (
            "simulator",
            "ticks",
            "sim (s)",
            "loop (s)",
            "ticks/s",
            "real-time factor",
            "in compute",
            "run_scenario (s)",
        ),
        tuple(rows),
        (
            f"Best of {runs} run(s). loop: runner.run (controller + simulator + logging); real-time factor = "
            "simulated time / loop wall time.",
            "run_scenario: the whole call (robot, dynamics and simulator set-up, the loop, the metrics).",
        ),
    )


# -- targets --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """One row of the targets table."""

    case: str
    target: str
    measured: str
    met: bool | None  # None: not measured

    @property
    def status(self) -> str:
        """One of "met", "not met", "not measured"."""
        return "not measured" if self.met is None else ("met" if self.met else "not met")


def _median_and_min(timing: Timing | None) -> str:
    """The median with the min beside it, e.g. "343.8 µs (min 272.2)"."""
    return "not measured" if timing is None else f"{_us(timing.median)} µs (min {_us(timing.min)})"


def targets(report: Report) -> list[Target]:
    """The targets against the figures: Panda unless said, per-tick medians of
    ``controller.compute`` (the min shown beside), m cases counted only when exact."""
    four = _find(report.basic, "panda", "limits>ori>pos>posture")
    tick = four.timing if four else None
    cat = next(
        (b.timing for b in report.baselines if b.robot == "panda" and b.what == "computeAllTerms"),
        None,
    )
    pink = next(
        (b.timing for b in report.baselines if b.robot == "panda" and b.what.startswith("pink")),
        None,
    )
    label = "joint limits > orientation > position > posture, none in transition (Panda)"
    rows = [
        Target(
            label,
            f"≤ {TARGET_NONE:.0f} µs per tick",
            _median_and_min(tick),
            None if tick is None else tick.median <= TARGET_NONE,
        )
    ]
    if tick is not None and cat is not None:
        ratio = tick.median / cat.median
        shown = f"{ratio:.1f}× (computeAllTerms {_us(cat.median)} µs, min {_us(cat.min)})"
        rows.append(
            Target(label, f"≤ {TARGET_RATIO:.0f}× computeAllTerms", shown, ratio <= TARGET_RATIO)
        )
    else:
        rows.append(Target(label, f"≤ {TARGET_RATIO:.0f}× computeAllTerms", "not measured", None))
    if tick is not None and pink is not None:
        shown = f"pink {_us(pink.median)} µs (min {_us(pink.min)})"
        rows.append(Target(label, "faster than a pink IK step", shown, tick.median < pink.median))
    else:
        rows.append(Target(label, "faster than a pink IK step", PINK_MISSING, None))
    for m, limit, text in (
        (3, TARGET_M3, "the same with m = 3 in transition (exact)"),
        (6, TARGET_M6, "m = 6 (exact)"),
        (10, TARGET_M10, "m = 10 (exact)"),
    ):
        r = _find(report.transitions, "panda", f"m={m}")
        goal = f"≤ {limit:.0f} µs" if limit < 1000 else f"≤ {limit / 1000:.0f} ms"
        if r is None or r.timing is None:
            rows.append(Target(text, goal, "not measured", None))
        elif r.check != "ok":
            rows.append(Target(text, goal, f"not exact: {r.check}", None))
        else:
            rows.append(Target(text, goal, _median_and_min(r.timing), r.timing.median <= limit))
    scan = next((s for s in report.levels if s.robot == "panda" and s.kind == "stack"), None)
    locks = next((s for s in report.levels if s.robot == "panda" and s.kind == "locks"), None)
    goal = f"≤ +{TARGET_LEVEL:.0f} µs"
    if scan is None:
        rows.append(Target("each extra level (Panda)", goal, "not measured", None))
    else:
        shown = [f"slope {scan.slope_min:+.1f} µs (median {scan.slope_median:+.1f})"]
        six_four = scan.six_minus_four("min")
        if six_four is not None:
            shown.append(f"(six − four)/2 {six_four:+.1f} µs")
        slopes = [scan.slope_min]
        if locks is not None:
            shown.append(f"1-D lock levels: slope {locks.slope_min:+.1f} µs")
            slopes.append(locks.slope_min)
        rows.append(
            Target("each extra level (Panda)", goal, "; ".join(shown), max(slopes) <= TARGET_LEVEL)
        )
    mujoco = next((r for r in report.loops if r.simulator == "mujoco"), None)
    rows.append(
        Target(
            "closed loop, ramped_lock on MuJoCo, 500 Hz",
            f"real-time factor ≥ {TARGET_RTF:.0f}",
            "not measured" if mujoco is None else f"{mujoco.real_time_factor:.1f}",
            None if mujoco is None else mujoco.real_time_factor >= TARGET_RTF,
        )
    )
    rows.append(collision_target(report.collision))
    return rows


def collision_target(result: CollisionResult | None) -> Target:
    """The Panda collision scenario's hardest tick with the default bound: judged on the worst
    per-tick min over the runs (the tick's own cost; a single run's worst adds the machine's
    one-off delays, shown beside it)."""
    text, goal = "Panda collision scenario, default bound: worst tick", "< 2 ms (the period)"
    if result is None:
        return Target(text, goal, "not measured", None)
    hardest = next(
        (w for w in result.worst if w.label.startswith("worst of per-tick min")), result.worst[-1]
    )
    raw = result.worst[0]
    shown = (
        f"{_us(hardest.us)} µs ({hardest.subsets} leaves); one run's worst {_us(raw.us)} µs, "
        f"{result.over_period} of {result.ticks} ticks over 2 ms"
    )
    return Target(text, goal, shown, hardest.us < TARGET_COLLISION_US)


def table_targets(rows: Sequence[Target]) -> Table:
    """The targets table."""
    return Table(
        "Targets",
        ("case", "target", "measured", "status"),
        tuple((t.case, t.target, t.measured, t.status) for t in rows),
        (
            "Judged on the per-tick median of controller.compute (the min beside it), Panda, except "
            "'each extra level': judged on the slope of the per-case min (section 2b), met when both "
            "scans (stack and 1-D lock levels) are within the target.",
            "m cases count only when the record shows exactly m in transition and approximated = 0.",
        ),
    )


# -- the whole run --------------------------------------------------------------------------------
@dataclass
class Report:
    """Everything measured, section by section (empty lists for skipped sections)."""

    mode: Mode
    basic: list[TickResult] = field(default_factory=list)
    levels: list[LevelScan] = field(default_factory=list)
    transitions: list[TickResult] = field(default_factory=list)
    collision: CollisionResult | None = None
    baselines: list[Baseline] = field(default_factory=list)
    loops: list[LoopResult] = field(default_factory=list)
    seconds: float = 0.0

    def tables(self) -> list[Table]:
        """Every section's table, in order."""
        out = [
            table_basic(self.basic),
            *table_levels(self.levels),
            table_transitions(self.transitions),
        ]
        if self.collision is not None:
            out.append(table_collision(self.collision))
        out += [
            table_baselines(self.baselines),
            table_ratios(self.baselines, self.basic),
            table_loop(self.loops),
        ]
        return out


def run_all(mode: Mode, echo: Callable[[str], None] = print) -> Report:
    """Run every section, printing each table as soon as it is measured."""
    start = time.perf_counter()
    report = Report(mode)
    report.basic = bench_basic(mode)
    echo(table_basic(report.basic).text() + "\n")
    report.levels = bench_levels(mode)
    for table in table_levels(report.levels):
        echo(table.text() + "\n")
    report.transitions = bench_transitions(mode)
    echo(table_transitions(report.transitions).text() + "\n")
    report.collision = bench_collision(mode)
    echo(table_collision(report.collision).text() + "\n")
    report.baselines = bench_baselines(mode)
    echo(table_baselines(report.baselines).text() + "\n")
    echo(table_ratios(report.baselines, report.basic).text() + "\n")
    report.loops = bench_closed_loop(mode)
    echo(table_loop(report.loops).text() + "\n")
    echo(table_targets(targets(report)).text() + "\n")
    report.seconds = time.perf_counter() - start
    return report


#: The hand-written analysis of the figures (why each target is met or not), placed after the
#: targets in the docs page; it names the run it was written against.
WHY_FILE = Path(__file__).with_name("why.md")


def why_section() -> str:
    """The analysis section of the docs page (``benchmarks/why.md``)."""
    if WHY_FILE.is_file():
        return WHY_FILE.read_text(encoding="utf-8").rstrip() + "\n"
    return "## Why\n\n(no analysis: benchmarks/why.md is missing)\n"


def markdown(report: Report, command: str) -> str:
    """The docs page: the machine, the targets, the placeholder, then every table."""
    lines = [
        "# Performance",
        "",
        f"Measured by `{command}` ({report.mode.name} mode, {report.seconds:.0f} s). Times are wall-clock "
        "µs per call of `controller.compute` (state to torque, dynamics included) unless said, from "
        "`time.perf_counter` around each call after a warm-up; min, median and p99 over the timed calls.",
        "",
        "## Machine",
        "",
        *[f"- {key}: {value}" for key, value in machine(finished=True).items()],
        "",
        "## Targets",
        "",
        table_targets(targets(report)).markdown().split("\n", 2)[2],
        "",
        why_section(),
        "## Figures",
        "",
    ]
    for table in report.tables():
        lines += [table.markdown(), ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: run the benchmarks, print the tables, optionally write the docs page."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument(
        "--short", action="store_true", help="quick mode (CI): few calls, fewer cases"
    )
    parser.add_argument(
        "--write-docs", metavar="PATH", type=Path, help="write the tables as Markdown to PATH"
    )
    args = parser.parse_args(argv)
    mode = SHORT if args.short else FULL
    print(f"taskstack tick benchmark, {mode.name} mode")
    for key, value in machine().items():
        print(f"  {key}: {value}")
    print(
        f"  timing: warm-up {mode.warmup} calls, up to {mode.calls} timed calls or {mode.budget} s per case; "
        "gc enabled\n"
    )
    sys.stdout.flush()
    report = run_all(mode, lambda text: print(text, flush=True))
    print(f"total {report.seconds:.1f} s")
    end = machine(finished=True).get("load average at the end")
    if end:
        print(f"load average at the end (1, 5, 15 min; this process included): {end}")
    if args.write_docs is not None:
        args.write_docs.parent.mkdir(parents=True, exist_ok=True)
        command = (
            "python benchmarks/tick.py" + (" --short" if args.short else "") + " --write-docs PATH"
        )
        args.write_docs.write_text(markdown(report, command), encoding="utf-8")
        print(f"wrote {args.write_docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
