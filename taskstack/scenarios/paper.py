"""The experiments of Han and Park (2013), Section 6 (spec §9), as scenarios.

    taskstack run paper_6_1_joint_limit --sim mujoco --out out
    taskstack run paper_6_2_singularity --sim pybullet --robot panda --out out

Every experiment uses the paper's servo rate (500 Hz) and task gains (k_p = 400, k_v = 40), and the
stack of the paper's (36)–(42), from the top: joint limits (a 1-D block per joint in its buffer),
the tool's orientation, the tool's position (with a SingularFilter in 6.2 and 6.3), and a weak joint
posture (k_p = 25, k_v = 10, the start configuration) as the full-rank lowest level spec §2 asks
for. The posture only acts in what the levels above leave free: on arm6 (6 DOF) that is nothing
until a level loses a direction, and then it pulls that direction back out of the singular region
slowly instead of leaving it to drift (pure damping would leave a faded direction stuck at the
singularity: measured, σ → 0).

======================================  ==========================================================
``paper_6_1_joint_limit``               Figs. 5–7: the tool goes sideways around the base and back,
                                        orientation held; the first joint (base yaw) enters its
                                        buffer, is held inside its limit, the tool leaves its path
                                        while the limit task is active and rejoins it after.
``paper_6_1_beyond_range``              Figs. 8, 10: the tool goes to a target the fourth joint
                                        (wrist roll 1) cannot reach within ±0.78 rad, and stays.
``paper_6_1_potential_field``           Figs. 8–9: the same motion with the potential field
                                        (η = 0.5, ρ₀ = 0.08 rad) in place of the joint-limit task:
                                        registered by the potential-field plugin, with its task,
                                        from :func:`paper_stack` and :func:`paper_scenario`.
``paper_6_2_singularity``               Figs. 11–13: the tool goes outward (the arm stretches
                                        toward the elbow singularity) and sideways, and back.
``paper_6_3_limit_and_singularity``     Figs. 14–17: both at once, joint limit > orientation >
                                        position with the singular split (39)–(42).
======================================  ==========================================================

Where each experiment starts and where its tool goes is robot specific (:data:`SETUPS`): arm6 (the
stand-in for Roman-MD) uses the paper's limits, ±0.78 rad on every joint with β = 0.15 rad, from a
start inside ±0.63 rad; the Panda uses windows of ±0.78 rad around its home configuration. Another
robot runs the same stacks from its home configuration with a window around it and a generic
path: they run, but are not tuned to show anything.

**Singular thresholds** are in the position level's units, 1/kg (σ of ``M A⁻¹ Mᵀ``, the inverse
of an effective mass), so they are robot specific. On arm6 along the 6.2 path the smallest σ is
0.103 at the start (elbow 1.0 rad), 0.049 at elbow 0.52 rad, 0.040 at 0.45, 0.020 at 0.30, 0.0095
at 0.20 and → 0 when stretched; the other two stay in 0.20–0.33 (the Panda's are on the same
scale: 0.089, 0.205, 0.233 at home). The paper's 0.02 → 0.01 would fade the direction only at
elbow 0.3 → 0.2 rad, where the elbow turns several times faster than the tool moves and the fade is
abrupt (torque steps up to 0.87 N·m per tick, measured); 0.04 → 0.02 (25 → 50 kg of effective mass,
elbow ≈ 0.45 → 0.30 rad) fades it earlier and smoothly (0.25 N·m) while staying far below the
well-conditioned directions. See ``docs/paper.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from taskstack.activation import SingularFilter
from taskstack.dynamics import DynamicsBackend, ModelInfo
from taskstack.errors import ShapeError, TaskError, UnknownNameError
from taskstack.log import RunLog
from taskstack.plugins import Registry, registry
from taskstack.references import MinimumJerk, ReferenceSample
from taskstack.robots import RobotDescription, load
from taskstack.scenarios import Scenario, ScenarioContext, ScenarioResult
from taskstack.stack import Level, Stack
from taskstack.tasks import JointLimits, JointPosture, Orientation, Position, TaskBase
from taskstack.tasks.frame import rotation_error
from taskstack.validation import as_positive

#: The paper's joint limits (±, rad) and buffer width β (rad), §6.1.
PAPER_LIMIT, PAPER_BUFFER = 0.78, 0.15
#: The paper's limit window is centred on q = 0 (for arm6's 6 joints: straight up).
PAPER_CENTRE = (0.0,) * 6
#: Gains of the lowest level (joint posture toward the start), 1/s² and 1/s: ω = 5 rad/s, ζ = 1.
POSTURE_KP, POSTURE_KV = 25.0, 10.0


@dataclass(frozen=True)
class Setup:
    """One experiment on one robot.

    Attributes:
        start: start configuration q0 (n,), rad; None: the robot's home configuration.
        displacement: the tool's displacement at the far end of its path (3,), m, world axes.
        limit_centre: the centre (n,), rad, of the ±0.78 rad limit window (clipped to the robot's
            own range): :data:`PAPER_CENTRE` for the paper's ±0.78 rad; None: the robot's home
            configuration.
        sigma_high, sigma_low: the position level's SingularFilter thresholds, 1/kg (6.2, 6.3).
        joint: the joint the experiment drives into its buffer (None: none in particular).
    """

    start: tuple[float, ...] | None
    displacement: tuple[float, float, float]
    limit_centre: tuple[float, ...] | None = None
    sigma_high: float = 0.04
    sigma_low: float = 0.02
    joint: str | None = None


@dataclass(frozen=True)
class Timeline:
    """When the tool's path runs, s: out from ``out_start`` to ``out_end``; back from
    ``back_start`` to ``back_end`` (None: it stays at the far end); the run lasts ``duration``."""

    out_start: float
    out_end: float
    back_start: float | None
    back_end: float | None
    duration: float


class ThereAndBack:
    """Minimum-jerk motion from ``start`` to ``far`` over the timeline's out phase, and back over its
    back phase (if any); held between and after. A :class:`~taskstack.references.Reference`."""

    def __init__(self, start: np.ndarray, far: np.ndarray, timeline: Timeline) -> None:
        self.timeline = timeline
        self._out = MinimumJerk(
            start, far, timeline.out_end - timeline.out_start, timeline.out_start
        )
        self._back = None
        if timeline.back_start is not None and timeline.back_end is not None:
            self._back = MinimumJerk(
                far, start, timeline.back_end - timeline.back_start, timeline.back_start
            )

    def sample(self, t: float) -> ReferenceSample:
        """Position, velocity and acceleration at ``t``, s."""
        if self._back is not None and t >= self._back.start_time:
            return self._back.sample(t)
        return self._out.sample(t)


#: The timeline of each experiment (short versions of the paper's 14 s runs).
TIMELINES: dict[str, Timeline] = {
    "6.1": Timeline(0.2, 1.5, 1.7, 3.0, 3.4),
    "6.1 beyond": Timeline(0.2, 1.5, None, None, 2.4),
    "6.2": Timeline(0.2, 1.7, 1.9, 3.4, 3.8),
    "6.3": Timeline(0.2, 1.9, 2.3, 4.0, 4.4),
}

#: Per experiment, per robot name: where it starts and where the tool goes ("*": any other robot).
SETUPS: dict[str, dict[str, Setup]] = {
    "6.1": {
        # the tool points nearly up (pitches 0.4 + 0.4 − 0.5 rad from vertical), so that the wrist
        # follows a turn of the base mostly with its last roll: only the base reaches its buffer
        "arm6": Setup(
            (0.45, 0.4, 0.4, -0.4, -0.5, 0.4),
            (-0.12, 0.12, 0.0),
            joint="base_yaw",
            limit_centre=PAPER_CENTRE,
        ),
        # redundant: the null space takes most of the sideways motion; the last and the third
        # joints reach their buffers (windows ±0.78 rad around home), the tool keeps tracking
        "panda": Setup(None, (-0.2, 0.35, 0.0), joint="panda_joint7"),
        "*": Setup(None, (0.0, 0.15, 0.0)),
    },
    "6.1 beyond": {
        # at the target the fourth joint would need ≈ 0.85 rad (inverse kinematics), beyond 0.78
        "arm6": Setup(
            (0.3, 0.2, 0.5, 0.3, 0.4, 0.4),
            (0.0, -0.09, 0.0),
            joint="wrist_roll_1",
            limit_centre=PAPER_CENTRE,
        ),
        # 0.3 m up: the elbow (fourth joint) would have to open beyond its window (−1.58 rad)
        "panda": Setup(None, (0.0, 0.0, 0.3), joint="panda_joint4"),
        "*": Setup(None, (0.0, -0.15, 0.0)),
    },
    "6.2": {
        # 0.10 m outward along shoulder → tool (beyond the arm's reach) and 0.05 m sideways
        "arm6": Setup((0.0, 0.3, 1.0, 0.0, 0.6, 0.0), (0.081, 0.05, 0.058)),
        # from a higher start (elbow −1.4 rad, σ_min 0.077 1/kg), up and out past the reach
        "panda": Setup((0.0, -0.785, 0.0, -1.4, 0.0, 1.571, 0.785), (0.04, 0.05, 0.13)),
        "*": Setup(None, (0.15, 0.05, 0.0)),
    },
    "6.3": {
        # sideways (the base reaches its limit) and outward (the arm stretches)
        "arm6": Setup(
            (0.45, 0.3, 0.6, -0.4, -0.5, 0.4),
            (-0.06, 0.16, 0.06),
            joint="base_yaw",
            limit_centre=PAPER_CENTRE,
        ),
        "panda": Setup(None, (-0.1, 0.3, 0.25), joint="panda_joint4"),
        "*": Setup(None, (0.1, 0.1, 0.0)),
    },
}


def setup(experiment: str, robot: str) -> Setup:
    """The Setup of ``experiment`` ("6.1", "6.1 beyond", "6.2", "6.3") on robot ``robot``."""
    if experiment not in SETUPS:
        raise UnknownNameError("experiment", experiment, SETUPS)
    table = SETUPS[experiment]
    return table.get(robot, table["*"])


def timeline(experiment: str, params: Mapping[str, float]) -> Timeline:
    """The experiment's :data:`TIMELINES` entry, stretched to last ``params["schedule"]`` s
    (14: the paper's runs) when that is > 0."""
    base = TIMELINES[experiment]
    length = as_positive("schedule", params.get("schedule", 0.0), allow_zero=True)
    if length == 0:
        return base
    k = length / base.duration
    return Timeline(
        base.out_start * k,
        base.out_end * k,
        None if base.back_start is None else base.back_start * k,
        None if base.back_end is None else base.back_end * k,
        length,
    )


#: Experiments with the joint-limit window (a joint-limit task or the potential field).
LIMITED = ("6.1", "6.1 beyond", "6.3")


def start_window(
    experiment: str, model: ModelInfo, home: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where a start may lie (n,), rad: inside the limit window and outside its buffers in the
    experiments with limits (:data:`LIMITED`), else inside the robot's range shrunk by the
    buffer width."""
    if experiment in LIMITED:
        lower, upper = paper_limits(setup(experiment, model.name), model, home)
    else:
        lower, upper = model.position_lower, model.position_upper
    return lower + PAPER_BUFFER, upper - PAPER_BUFFER


def _start(experiment: str) -> Callable[[ScenarioContext], np.ndarray]:
    def start(context: ScenarioContext) -> np.ndarray:
        robot = context.robot
        chosen = setup(experiment, robot.name).start
        q0 = robot.home_q if chosen is None else np.array(chosen, dtype=float)
        if q0.shape != robot.home_q.shape:
            raise TaskError(
                f"the {experiment} setup for {robot.name!r} starts from {q0.shape[0]} joints; the "
                f"robot has {robot.home_q.shape[0]}"
            )
        spread = as_positive("start_spread", context.param("start_spread"), allow_zero=True)
        # drawn whatever the spread, so that the target's draws that follow do not depend on it
        unit = context.rng.uniform(0.0, 1.0, q0.shape)
        if spread == 0:
            return q0
        lower, upper = start_window(experiment, context.model, robot.home_q)
        if np.any(lower > upper) or np.any(q0 < lower) or np.any(q0 > upper):
            raise TaskError(
                f"the {experiment} start of {robot.name!r}, {np.round(q0, 3)} rad, is not inside "
                f"the window a random start is drawn in ({np.round(lower, 3)} to "
                f"{np.round(upper, 3)} rad: the limits less the {PAPER_BUFFER} rad buffers); "
                "start_spread needs a start inside it"
            )
        # uniform over what of [q0 − spread, q0 + spread] lies in the window, per joint
        low, high = np.maximum(q0 - spread, lower), np.minimum(q0 + spread, upper)
        return low + unit * (high - low)

    return start


def paper_limits(spec: Setup, model: ModelInfo, home: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper limits (n,), rad: ±0.78 rad around the setup's window centre (the robot's
    home configuration ``home`` when it has none), within the robot's own range."""
    centre = np.asarray(home if spec.limit_centre is None else spec.limit_centre, dtype=float)
    lower = np.maximum(centre - PAPER_LIMIT, model.position_lower)
    upper = np.minimum(centre + PAPER_LIMIT, model.position_upper)
    return lower, upper


def _tool_tasks(
    context: ScenarioContext, spec: Setup, timeline: Timeline
) -> tuple[Orientation, Position]:
    """The tool's orientation, held, and its position following the setup's path (its far end
    ``target_scale`` times the setup's displacement, moved by a random point within
    ``target_spread`` m; ``feedforward`` 0: the paper's law (43),
    without the path's velocity and acceleration). The paper's stacks fade singular directions
    only where it says (the position level of 6.2 and 6.3, with its thresholds): the automatic
    filter of frame tasks is off here."""
    start = context.frame()
    p0 = np.array(start.position_in_world)
    far = p0 + context.param("target_scale") * np.array(spec.displacement)
    spread = as_positive("target_spread", context.param("target_spread"), allow_zero=True)
    # a point drawn uniformly in the ball of that radius around the far end (drawn always)
    direction, radius = context.rng.normal(size=3), context.rng.uniform() ** (1 / 3)
    far += spread * radius * direction / np.linalg.norm(direction)
    path = ThereAndBack(p0, far, timeline)
    tool = context.robot.tool_frame
    feedforward = _switch(context, "feedforward")  # off: the paper's law (43)
    return (
        Orientation(tool, np.array(start.rotation_in_world), singular=False),
        Position(tool, path, singular=False, feedforward=feedforward),
    )


def _switch(context: ScenarioContext, name: str) -> bool:
    """A parameter that is 0 or 1, as a bool."""
    value = context.param(name)
    if value not in (0.0, 1.0):
        raise TaskError(f"parameter {name!r} is 0 or 1, got {value}")
    return value == 1.0


def paper_stack(
    context: ScenarioContext,
    experiment: str,
    *,
    limits: TaskBase | None,
    singular: bool,
) -> Stack:
    """The paper's stack for ``experiment``: ``limits`` (a joint-limit task, the potential
    field, or None) > orientation > position (with the experiment's SingularFilter if
    ``singular``, or where the parameter ``singular_filter`` is 1) > joint posture."""
    spec = setup(experiment, context.robot.name)
    orientation, position = _tool_tasks(context, spec, timeline(experiment, context.params))
    levels = [] if limits is None else [Level([limits], name="limits")]
    levels += [
        Level([orientation], name="orientation"),
        Level(
            [position],
            name="position",
            singular=SingularFilter(spec.sigma_high, spec.sigma_low)
            if singular or _switch(context, "singular_filter")
            else None,
        ),
        Level([JointPosture(context.q0, kp=POSTURE_KP, kv=POSTURE_KV)], name="posture"),
    ]
    return Stack(levels)


def _joint_limits(context: ScenarioContext, experiment: str) -> JointLimits:
    spec = setup(experiment, context.robot.name)
    lower, upper = paper_limits(spec, context.model, context.robot.home_q)
    return JointLimits(lower=lower, upper=upper, buffer=PAPER_BUFFER)


def joint_limit(context: ScenarioContext) -> Stack:
    """6.1 (Figs. 5–7): limits > orientation (held) > position (out and back) > posture."""
    return paper_stack(context, "6.1", limits=_joint_limits(context, "6.1"), singular=False)


def beyond_range(context: ScenarioContext) -> Stack:
    """6.1 comparison, IDVA side (Figs. 8, 10): the target lies beyond the fourth joint's range."""
    limits = _joint_limits(context, "6.1 beyond")
    return paper_stack(context, "6.1 beyond", limits=limits, singular=False)


def singularity(context: ScenarioContext) -> Stack:
    """6.2 (Figs. 11–13): orientation > position with a SingularFilter > posture."""
    return paper_stack(context, "6.2", limits=None, singular=True)


def limit_and_singularity(context: ScenarioContext) -> Stack:
    """6.3 (Figs. 14–17): limits > orientation > position with a SingularFilter > posture."""
    return paper_stack(context, "6.3", limits=_joint_limits(context, "6.3"), singular=True)


#: Time after the last constraint activity from which the tool counts as "after", s.
SETTLE = 0.3


def constraint_activity(log: RunLog, tool: str) -> np.ndarray:
    """Ticks (bool) at which a constraint acts: a joint-limit or potential-field block with h > 0,
    or a faded singular direction (h < 1)."""
    active = np.zeros(len(log.time), dtype=bool)
    for name, h in log.activation.items():
        if name.startswith(("joint_limits:", "potential_field_limits:")):
            active |= np.nan_to_num(h) > 0.0
    for h in log.singular_activation.values():
        active |= np.nan_to_num(h, nan=1.0).min(axis=1) < 1.0
    return active


def paper_measurements(result: ScenarioResult) -> dict[str, Any]:
    """Spec §9's measurements of one run: limit margin, torque step, velocity reversals, tool
    error before, during and after the constraints act (mm), and σ, h of the singular direction."""
    log, experiment = result.log, EXPERIMENTS[result.scenario]
    robot = load(result.robot)
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    tool = robot.tool_frame
    errors = tool_errors(log, robot, dynamics)
    error = np.linalg.norm(errors.position, axis=1)
    orientation = errors.orientation
    active = constraint_activity(log, tool)
    out: dict[str, Any] = {
        "max_torque_step": log.max_torque_step(),
        "torque_limit_ratio": result.metrics.torque_limit_ratio,
        "orientation_error_max": float(orientation.max()),
        "final_error": float(error[-1]),
    }
    if active.any():
        on = np.flatnonzero(active)
        settled = np.searchsorted(log.time, log.time[on[-1]] + SETTLE)
        out |= {
            "constraint_start": float(log.time[on[0]]),
            "constraint_end": float(log.time[on[-1]]),
            "error_before": float(error[: on[0]].max()) if on[0] else 0.0,
            "error_during": float(error[active].max()),
            "error_after": float(error[settled:].max()) if settled < len(error) else None,
        }
    spec = setup(experiment, result.robot)
    if spec.joint is not None and experiment != "6.2":
        j = log.joint_names.index(spec.joint)
        lower, upper = (limit[j] for limit in paper_limits(spec, dynamics.model, robot.home_q))
        q, dq = (column[:, j] for column in log.robot_state())
        inside = in_buffer(q, lower, upper, PAPER_BUFFER)
        h = log.activation.get(f"joint_limits:{spec.joint}")
        out |= {
            "joint": spec.joint,
            "limit_margin": float(np.minimum(q - lower, upper - q).min()),
            "time_in_buffer": float(inside.sum() * np.median(np.diff(log.time))),
            "velocity_reversals": velocity_reversals(dq, inside),
            "max_activation": None if h is None else float(np.nanmax(h)),
        }
    if experiment in LIMITED:
        out |= _all_joints(log, spec, dynamics.model, robot.home_q)
    if log.singular_values:
        sigma = log.singular_values["position"][:, 0]
        h = log.singular_activation["position"][:, 0]
        split = singular_split(log, robot, dynamics, errors=errors)
        out |= {
            "sigma_min": float(np.nanmin(sigma)),
            "singular_activation_min": float(np.nanmin(h)),
            "singular_activation_final": float(h[-1]),
            "error_along_singular_max": _nanmax(split.along),
            "error_across_singular_max": _finite_or_none(split.across_while_tracking()),
        }
    return out


def _nanmax(values: np.ndarray) -> float | None:
    """The largest finite value, None if there is none."""
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else None


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _all_joints(
    log: RunLog, spec: Setup, model: ModelInfo, home: np.ndarray
) -> dict[str, Any]:
    """The limit figures over every joint (a random start or target can drive any joint into its
    buffer): the closest approach to a limit of the window (rad, < 0: crossed), the velocity
    reversals in the buffers and the :func:`ringing` (reversals beyond the first of a stay)
    summed over the joints, the fastest :func:`ringing_speed` (rad/s), and how many joints
    entered a buffer."""
    lower, upper = paper_limits(spec, model, home)
    q, dq = log.robot_state()
    inside = in_buffer(q, lower, upper, PAPER_BUFFER)
    joints = range(q.shape[1])
    return {
        "limit_margin_all": float(np.minimum(q - lower, upper - q).min()),
        "velocity_reversals_all": sum(velocity_reversals(dq[:, j], inside[:, j]) for j in joints),
        "ringing_all": sum(ringing(dq[:, j], inside[:, j]) for j in joints),
        "ringing_speed_all": max(ringing_speed(dq[:, j], inside[:, j]) for j in joints),
        "joints_in_buffer": int(inside.any(axis=0).sum()),
    }


class ToolErrors(NamedTuple):
    """The tool's errors of a paper run at every tick: ``position`` (T, 3), m, world axes
    (target − actual), and ``orientation`` (T,), rad (the angle from the held orientation)."""

    position: np.ndarray
    orientation: np.ndarray


def tool_errors(log: RunLog, robot: RobotDescription, dynamics: DynamicsBackend) -> ToolErrors:
    """The robot's own tool errors: the logged task errors, or, where the log holds the robot's
    own state besides what the controller saw (noise, delay), those of that state — against the
    logged path and the orientation held since the start (the paper scenarios hold the start's)."""
    tool = robot.tool_frame
    if not log.q_true.size:
        return ToolErrors(
            log.error[f"position:{tool}"],
            np.linalg.norm(log.error[f"orientation:{tool}"], axis=1),
        )
    frame = dynamics.model.frame_id(tool)
    rest = np.zeros(dynamics.model.nv)
    poses = [dynamics.compute(q, rest, (frame,)).frame(frame) for q in log.q_true]
    held = poses[0].rotation_in_world
    return ToolErrors(
        log.x_desired[f"position:{tool}"] - np.array([p.position_in_world for p in poses]),
        np.array([np.linalg.norm(rotation_error(held, p.rotation_in_world)) for p in poses]),
    )


def paper_scenario(
    build: Callable[[ScenarioContext], Stack],
    experiment: str,
    summary: str,
    parameters: Mapping[str, float] | None = None,
) -> Scenario:
    """A Scenario of ``experiment``'s duration and start configuration, with the paper's
    parameters (:data:`PAPER_PARAMETERS`) and ``parameters`` (name → default) that ``build``
    reads, and the paper's measurements."""
    return Scenario(
        build,
        duration=lambda params: timeline(experiment, params).duration,
        start=_start(experiment),
        summary=summary,
        parameters={**PAPER_PARAMETERS, **(parameters or {})},
        measurements=paper_measurements,
    )


#: Every paper scenario's parameters: the tool's target as a multiple of the setup's displacement
#: (> 1: further beyond the joint's range) and moved by a random point within ``target_spread``
#: (m); the start moved by up to ``start_spread`` (rad) per joint at random (within the limit
#: window, outside its buffers: :func:`start_window`) — the draws come from the run's seed; the
#: position law (1: with the path's velocity and acceleration fed forward; 0: the paper's law
#: (43), which trails a moving target); ``schedule`` (s): the run stretched to that length
#: (14: the paper's; 0: the short schedule of :data:`TIMELINES`); ``singular_filter``: 1 puts
#: the setup's SingularFilter on the position level in 6.1 too (0: the paper's stacks, with it
#: in 6.2 and 6.3 only).
PAPER_PARAMETERS = {
    "target_scale": 1.0,
    "target_spread": 0.0,
    "start_spread": 0.0,
    "feedforward": 1.0,
    "schedule": 0.0,
    "singular_filter": 0.0,
}


JOINT_LIMIT = paper_scenario(
    joint_limit,
    "6.1",
    "paper 6.1: the base enters its joint-limit buffer, the tool rejoins its path",
)
BEYOND_RANGE = paper_scenario(
    beyond_range, "6.1 beyond", "paper 6.1 comparison: target beyond the 4th joint's range, IDVA"
)
SINGULARITY = paper_scenario(
    singularity, "6.2", "paper 6.2: the arm stretches, the singular direction fades and returns"
)
LIMIT_AND_SINGULARITY = paper_scenario(
    limit_and_singularity, "6.3", "paper 6.3: joint limit > orientation > position, singular split"
)

#: Registered name → scenario.
SCENARIOS: dict[str, Scenario] = {
    "paper_6_1_joint_limit": JOINT_LIMIT,
    "paper_6_1_beyond_range": BEYOND_RANGE,
    "paper_6_2_singularity": SINGULARITY,
    "paper_6_3_limit_and_singularity": LIMIT_AND_SINGULARITY,
}


def register(registry: Registry) -> None:
    """Add every paper scenario (called by :mod:`taskstack.scenarios.plugin`)."""
    for name, scenario in SCENARIOS.items():
        registry.scenarios.add(name, scenario, scenario.summary)


# -- measurements shared by tests/test_paper.py and docs/generate_paper.py --------------------------

#: Velocity below which a sign change is not counted as a reversal, rad/s.
REVERSAL_THRESHOLD = 0.01


def in_buffer(
    q: np.ndarray, lower: float | np.ndarray, upper: float | np.ndarray, buffer: float
) -> np.ndarray:
    """Ticks (bool, like ``q``: (T,) for one joint, (T, n) with limits (n,)) at which a joint is
    in either buffer (or beyond its limit)."""
    q = np.asarray(q, dtype=float)
    return (q < lower + buffer) | (q > upper - buffer)


def reversal_ticks(
    dq: np.ndarray, inside: np.ndarray, threshold: float = REVERSAL_THRESHOLD
) -> list[list[int]]:
    """The ticks at which one joint's velocity reverses, per uninterrupted stay in its buffer.

    Within a stay (``inside``, bool per tick) the ticks with ``|q̇| ≤ threshold`` (rad/s) are
    dropped; a reversal is a pair of consecutive remaining ticks whose q̇ have opposite signs: a
    sign change of q̇ with |q̇| > threshold on both sides (its tick: the second of the pair).
    """
    dq, inside = np.asarray(dq, dtype=float), np.asarray(inside, dtype=bool)
    if dq.shape != inside.shape or dq.ndim != 1:
        raise ShapeError(f"dq and inside must be (T,) arrays, got {dq.shape} and {inside.shape}")
    stays: list[list[int]] = []
    last, was_inside = 0.0, False
    for k, (velocity, here) in enumerate(zip(dq, inside, strict=True)):
        if here and not was_inside:
            stays.append([])
        was_inside = bool(here)
        if not here:
            last = 0.0
        elif abs(velocity) > threshold:
            sign = float(np.sign(velocity))
            if last != 0.0 and sign != last:
                stays[-1].append(k)
            last = sign
    return stays


def reversals_per_stay(
    dq: np.ndarray, inside: np.ndarray, threshold: float = REVERSAL_THRESHOLD
) -> list[int]:
    """Velocity reversals of one joint in each stay in its buffer (:func:`reversal_ticks`)."""
    return [len(ticks) for ticks in reversal_ticks(dq, inside, threshold)]


def velocity_reversals(
    dq: np.ndarray, inside: np.ndarray, threshold: float = REVERSAL_THRESHOLD
) -> int:
    """Velocity reversals of one joint inside its buffer, over every stay
    (:func:`reversal_ticks`)."""
    return sum(reversals_per_stay(dq, inside, threshold))


def ringing(dq: np.ndarray, inside: np.ndarray, threshold: float = REVERSAL_THRESHOLD) -> int:
    """Reversals beyond the first of each stay in the buffer, summed: 0 for a joint that enters,
    turns once (held, pushed back out, or leaving when the path comes back) and leaves; each
    further turn within the same stay is an oscillation."""
    return sum(max(n - 1, 0) for n in reversals_per_stay(dq, inside, threshold))


def ringing_speed(
    dq: np.ndarray, inside: np.ndarray, threshold: float = REVERSAL_THRESHOLD
) -> float:
    """How fast one joint oscillates in its buffer, rad/s: the largest |q̇| from the first to the
    last reversal of a stay with two or more (0 if none rings)."""
    dq = np.asarray(dq, dtype=float)
    swings = [
        float(np.abs(dq[ticks[0] : ticks[-1] + 1]).max())
        for ticks in reversal_ticks(dq, inside, threshold)
        if len(ticks) >= 2
    ]
    return max(swings, default=0.0)


@dataclass(frozen=True)
class SingularSplit:
    """The tool's position error of a paper run, split along the position level's directions.

    At each sampled tick the matrix the engine inverts at the position level, ``M A⁻¹ Mᵀ`` with
    ``M = J_p N`` and N the null space of the levels above (the joint-limit rows active at that
    tick and the orientation), is decomposed; u is the direction of its smallest σ that the
    levels above leave (σ above the engine's rank threshold), the one the filter fades.

    Attributes:
        time: sampled ticks, s (K,).
        sigma: σ of u, 1/kg (K,).
        along: |e · u|, m (K,): the error along the singular direction.
        across: ‖e‖ in the span of the other directions the level keeps, m (K,).
            All three are NaN at a tick where the levels above leave the position no direction.
        rejoining: True (K,) within ``settle`` s after a joint-limit block left: the direction it
            blocked is back among the kept ones with the error it gathered, which then decays
            (the tool rejoining its path, not a failure to track across u).
    """

    time: np.ndarray
    sigma: np.ndarray
    along: np.ndarray
    across: np.ndarray
    rejoining: np.ndarray

    def across_while_tracking(self) -> float:
        """Largest error across u outside the ``rejoining`` ticks, m (NaN if none)."""
        kept = self.across[~self.rejoining]
        return float(np.nanmax(kept)) if np.isfinite(kept).any() else math.nan


def singular_split(
    log: RunLog,
    robot: RobotDescription,
    dynamics: DynamicsBackend,
    *,
    stride: int = 5,
    settle: float = 0.3,
    errors: ToolErrors | None = None,
) -> SingularSplit:
    """The :class:`SingularSplit` of ``log`` (a 6.2 or 6.3 run on ``robot``), every ``stride``
    ticks; ``dynamics`` is a dynamics backend of that robot (e.g. Pinocchio's); ``settle``, s:
    see :attr:`SingularSplit.rejoining`. The robot's own state and errors (``errors``, if the
    caller has them: :func:`tool_errors`)."""
    model = dynamics.model
    frame = model.frame_id(robot.tool_frame)
    error = (tool_errors(log, robot, dynamics) if errors is None else errors).position
    q, dq = log.robot_state()
    limits = [
        (model.joint_id(name.split(":", 1)[1]), h)
        for name, h in log.activation.items()
        if name.startswith("joint_limits:")
    ]
    rows = np.eye(model.nv)
    ticks = np.arange(0, len(log.time), stride)
    sigma, along, across = (np.empty(len(ticks)) for _ in range(3))
    for i, k in enumerate(ticks):
        state = dynamics.compute(q[k], dq[k], (frame,))
        jacobian = state.frame(frame).jacobian_in_world
        above = [rows[j] for j, h in limits if h[k] > 0.0] + list(jacobian[3:])
        J = np.array(above)
        A_inv_Jt = state.solve_mass(J.T)
        null = np.eye(model.nv) - A_inv_Jt @ np.linalg.pinv(J @ A_inv_Jt, hermitian=True) @ J
        M = jacobian[:3] @ null
        values, vectors = np.linalg.eigh(M @ state.solve_mass(M.T))
        kept = np.flatnonzero(
            values > 1e-9 * float(np.trace(jacobian[:3] @ state.solve_mass(jacobian[:3].T)))
        )
        if kept.size == 0:  # the levels above take every direction of the position
            sigma[i] = along[i] = across[i] = np.nan
            continue
        u, others = vectors[:, kept[0]], vectors[:, kept[1:]]
        sigma[i] = values[kept[0]]
        along[i] = abs(float(error[k] @ u))
        across[i] = float(np.linalg.norm(others.T @ error[k]))
    limited = np.zeros(len(log.time), dtype=bool)
    for _, h in limits:
        limited |= np.nan_to_num(h) > 0.0
    left = log.time[1:][limited[:-1] & ~limited[1:]]  # ticks at which a limit block left
    time = log.time[ticks]
    rejoining = np.zeros(len(ticks), dtype=bool)
    for t in left:
        rejoining |= (time >= t) & (time < t + settle)
    return SingularSplit(time, sigma, along, across, rejoining)


#: Scenario → the experiment key of SETUPS it runs (paper_6_1_potential_field: the potential-field
#: plugin's).
EXPERIMENTS = {
    "paper_6_1_joint_limit": "6.1",
    "paper_6_1_beyond_range": "6.1 beyond",
    "paper_6_1_potential_field": "6.1 beyond",
    "paper_6_2_singularity": "6.2",
    "paper_6_3_limit_and_singularity": "6.3",
}


def paper_figure(result: ScenarioResult, path: Path) -> Path:
    """The analogue of the paper's figure: the guarded joint (angle with its buffer and limit,
    velocity, activation), σ and h of the singular direction, and the tool's x, y, z (desired
    dashed, actual solid, in mm from where the tool starts); legends right of the panels. The
    robot's own joints and tool where the log holds them (noise, delay)."""
    from taskstack.plots import _pyplot
    from taskstack.robots import load

    plt = _pyplot()
    log, experiment = result.log, EXPERIMENTS[result.scenario]
    robot = load(result.robot)
    dynamics = registry().dynamics.get_obj("pinocchio")(robot)
    model = dynamics.model
    spec = setup(experiment, result.robot)
    panels: list[str] = []
    if spec.joint is not None and experiment != "6.2":
        panels += ["angle", "velocity", "activation"]
    if log.singular_values:
        panels += ["sigma", "h"]
    panels += ["x", "y", "z"]
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(8, 1.35 * len(panels)), sharex=True, layout="constrained"
    )
    t = log.time
    tool = robot.tool_frame
    outside = {"fontsize": 6, "loc": "upper left", "bbox_to_anchor": (1.01, 1.0)}
    start = log.x_desired[f"position:{tool}"][0]
    q_own, dq_own = log.robot_state()  # the robot's, not a noisy view of it
    tool_at = log.x_desired[f"position:{tool}"] - tool_errors(log, robot, dynamics).position
    for ax, panel in zip(axes, panels, strict=True):
        if panel in ("angle", "velocity", "activation"):
            j = log.joint_names.index(spec.joint)
            lower, upper = (limit[j] for limit in paper_limits(spec, model, robot.home_q))
            if panel == "angle":
                ax.plot(t, q_own[:, j], color="C0")
                side = (
                    upper
                    if abs(q_own[:, j] - upper).min() < abs(q_own[:, j] - lower).min()
                    else lower
                )
                edge = side - PAPER_BUFFER if side == upper else side + PAPER_BUFFER
                ax.axhline(side, color="k", linewidth=0.9, label=f"limit {side:.2f}")
                ax.axhline(
                    edge, color="k", linestyle="--", linewidth=0.8, label=f"buffer {edge:.2f}"
                )
                ax.set_ylabel(f"{spec.joint}\n[rad]", fontsize=7)
                ax.legend(**outside)
            elif panel == "velocity":
                ax.plot(t, dq_own[:, j], color="C1")
                ax.set_ylabel("velocity\n[rad/s]", fontsize=7)
            else:
                for name, h in log.activation.items():
                    if (
                        name.startswith(("joint_limits:", "potential_field_limits:"))
                        and np.nanmax(h) > 0
                    ):
                        ax.plot(t, np.nan_to_num(h), label=name.split(":", 1)[1])
                ax.set_ylim(-0.05, 1.05)
                ax.set_ylabel("activation h", fontsize=7)
                ax.legend(**outside)
        elif panel == "sigma":
            ax.plot(t, log.singular_values["position"][:, 0], color="C3", label="smallest σ")
            ax.axhline(spec.sigma_high, color="k", linestyle="--", linewidth=0.8, label="σ_hi")
            ax.axhline(spec.sigma_low, color="k", linestyle=":", linewidth=0.8, label="σ_lo")
            ax.set_ylabel("σ min\n[1/kg]", fontsize=7)
            ax.legend(**outside)
        elif panel == "h":
            ax.plot(t, log.singular_activation["position"][:, 0], color="C3")
            ax.set_ylim(-0.05, 1.05)
            ax.set_ylabel("h(σ)", fontsize=7)
        else:
            i = "xyz".index(panel)
            desired = 1000 * (log.x_desired[f"position:{tool}"][:, i] - start[i])
            actual = 1000 * (tool_at[:, i] - start[i])
            ax.plot(t, desired, "--", color="k", linewidth=0.9, label="desired")
            ax.plot(t, actual, color="C0", label="actual")
            origin = round(float(start[i]), 3) + 0.0  # + 0.0: no "-0.000"
            ax.set_ylabel(f"tool {panel} [mm]\nfrom {origin:.3f} m", fontsize=7)
            ax.ticklabel_format(axis="y", useOffset=False)
            if panel == "x":
                ax.legend(**outside)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("time [s]", fontsize=7)
    fig.suptitle(f"{result.scenario} — {result.robot} on {result.simulator}", fontsize=9)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
