"""The task base class: a subclass writes its Jacobian, its drift and its command (or only its
error, and the base derives a PD command); the base binds names, validates shapes and forms the
compensated command the engine needs.

A task's coordinates x (dimension m) obey ``ẍ = J q̈ + J̇ q̇``. Its *command* is the desired unit-mass
task acceleration f* (m,); the base derives the compensated command of spec §1, eq. (4)::

    f̂ = f* + J A⁻¹ (b + g) − J̇ q̇

so that ``J A⁻¹ τ = f̂`` is exactly "task k accelerates at f*" under torque τ.

Write a task (a complete one: ``plugins/template/taskstack_template/task.py``)::

    class Height(Task):
        '''Height of a frame above the floor, m.'''
        dim = 1
        def __init__(self, frame, height, *, name=None):
            self.frame, self.height = frame, height   # before super().__init__: default_name reads them
            super().__init__(name=name)
        def on_bind(self, model):          # resolve names once
            self._fid = model.frame_id(self.frame)
        def frames(self):                  # frames read each tick
            return (self._fid,)
        def jacobian(self, state):         # (m, n)
            return state.frame(self._fid).jacobian_in_world[2:3]
        def drift(self, state):            # J̇ q̇ (m,)
            return state.frame(self._fid).drift_in_world[2:3]
        def error(self, state, t):         # target − actual (m,): f* = kp e − kv J q̇ derived
            return np.array([self.height - state.frame(self._fid).position_in_world[2]])

Optional: ``command`` (f* itself, instead of the derived PD law), ``activation``, ``coordinates``
(x and x_d for logs), ``example`` (required to register the class: the conformance kit checks it),
and, for a task with a target, ``has_target`` / ``set_target_from_configuration``, through which a
Controller captures a target left unset when the task enters its stack (:meth:`TaskBase.on_insert`).
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from taskstack.dynamics import DynamicsState, ModelInfo
from taskstack.errors import ShapeError, TargetError, TaskError
from taskstack.validation import as_activation, as_array, as_gain

#: Gains of the PD command a Task derives from its error: kp 1/s², kv 1/s (ω = 20 rad/s,
#: critically damped; the built-in tasks' defaults too).
DEFAULT_KP = 400.0
DEFAULT_KV = 40.0


class Coordinates(NamedTuple):
    """A task's coordinates at one tick, for logs and plots.

    Attributes:
        actual: x, a flat array (k,) in the task's units.
        desired: x_d at this tick (k,), or None.
        units: the unit of each entry ("m", "rad", ...), or () if unknown.
    """

    actual: np.ndarray
    desired: np.ndarray | None = None
    units: tuple[str, ...] = ()


class TaskEvaluation(NamedTuple):
    """One task at one tick.

    Attributes:
        jacobian: J (m, n).
        drift: J̇ q̇ (m,).
        command: f*, desired task acceleration (m,).
        compensated_command: f̂ = f* + J A⁻¹ (b + g) − J̇ q̇ (m,), what the engine receives; None
            for a block at h = 0 (left out of the hierarchy, so never formed).
        activation: the task's own activation h in [0, 1] (stack ramps multiply it).
        error: task error (m,) in the task's units (target − actual), or None if undefined.
        x: the task's coordinates (for logs and plots), or None if undefined.
        x_desired: their desired value at this tick (same shape as x), or None.
    """

    jacobian: np.ndarray
    drift: np.ndarray
    command: np.ndarray
    compensated_command: np.ndarray | None
    activation: float
    error: np.ndarray | None
    x: np.ndarray | None = None
    x_desired: np.ndarray | None = None
    x_units: tuple[str, ...] = ()


class TaskBase(ABC):
    """What a stack holds: a named object bound once to a robot model that turns each tick's state
    into one or more engine blocks. Subclass :class:`Task` (one block) or :class:`TaskGroup`
    (several blocks, each with its own activation)."""

    #: Not in the hierarchy: an additive task's torque Jᵀ Λ f* is added to the hierarchy's without
    #: priority or null-space projection (the paper's potential-field baseline, spec §8).
    additive: bool = False
    #: Fade this task's near-singular directions (spec §6) in a level left at ``singular="auto"``,
    #: with thresholds derived from the robot (:mod:`taskstack.singularity`). Frame tasks: on
    #: unless built with ``singular=False``.
    handles_singularities: bool = False
    #: The task's coordinates are velocities (x = J q̇, its command an acceleration of them, as for
    #: joint velocity limits) rather than positions (ẋ = J q̇): the conformance kit checks its
    #: Jacobian against finite differences of its error in q̇ instead of q.
    velocity_level: bool = False
    #: What the run's summary reports of the task's blocks (taskstack.metrics): "tracking" (error
    #: figures over the ticks at h = 1), "position_limit" or "velocity_limit" (closest approach to
    #: the limit of the joint named after the block's ":"), "distance" (x a distance kept above a
    #: safety value: the smallest). Each also gets its peak activation and time active.
    kind: str = "tracking"
    #: Its blocks' activations are continuous functions of the state (what IDVA needs for a
    #: continuous torque; taskstack.testing checks it). False only for a baseline that is not,
    #: documented (the potential field: its blocks change with the joints in range).
    continuous_activation: bool = True

    def __init__(self, *, name: str | None = None) -> None:
        if name is not None and (not isinstance(name, str) or not name):
            raise TaskError(f"task name must be a non-empty string, got {name!r}")
        if not isinstance(inspect.getattr_static(type(self), "has_target"), property):
            raise TaskError(
                f"task class {type(self).__name__}: has_target must be a property (put @property "
                "above def has_target(self)); as a method it is always true and an unset target "
                "is never captured"
            )
        self._model: ModelInfo | None = None
        if name is None:
            try:
                name = self.default_name()
            except AttributeError as exc:
                missing = getattr(exc, "name", None)
                if getattr(exc, "obj", None) is not self or not missing or hasattr(self, missing):
                    raise  # another fault of default_name(): its own traceback
                raise TaskError(  # it reads what __init__ sets after calling us
                    f"{type(self).__name__}.default_name() reads the attribute {missing!r}, which "
                    f"is not set yet: in {type(self).__name__}.__init__, set it before calling "
                    "super().__init__(), or pass name=... to it"
                ) from exc
        self.name = name

    @classmethod
    def example(cls, model: ModelInfo) -> TaskBase:
        """A valid instance for ``model`` (a target left unset holds where it enters the stack),
        through which the conformance kit (:func:`taskstack.testing.check_task`) checks the class.
        A registered task class must override this."""
        raise TaskError(
            f"task class {cls.__name__} defines no example(model); registered tasks must, so that "
            "the conformance kit (taskstack.testing.check_task) can check them: add\n"
            "    @classmethod\n    def example(cls, model):\n"
            "        return cls(...)  # valid for the robot model (an unset target holds where it enters)"
        )

    def default_name(self) -> str:
        """The name used when none is given: the class name in lower case."""
        return type(self).__name__.lower()

    # -- targets --------------------------------------------------------------------------------
    @property
    def has_target(self) -> bool:
        """Whether the task has what it needs to be evaluated: False for a task whose target is
        not set yet (a Controller then calls :meth:`set_target_from_configuration` when the task
        enters its stack). True for tasks without targets."""
        return True

    def set_target_from_configuration(self, state: DynamicsState) -> None:
        """Set the target to what the task measures at ``state`` (hold it there): e.g. the frame's
        pose at ``state`` for a frame task. ``state``: a DynamicsState holding the task's frames,
        as from :meth:`taskstack.controller.Controller.state`. Tasks without a target raise."""
        raise TaskError(
            f"task {self.name!r} ({type(self).__name__}) has no target to set from a configuration"
        )

    def no_target(self) -> TargetError:
        """The error to raise when the task is evaluated without a target: it names the task
        and the ways to give one."""
        return TargetError.missing(
            f"task {self.name!r} ({type(self).__name__})", set_target=hasattr(self, "set_target")
        )

    def on_insert(self, state: DynamicsState, t: float) -> None:
        """Called by the Controller once per insertion, at the first tick the task is in its stack
        (activation ramp above 0), with that tick's state and time (s): a target left unset is
        captured here, so that the task holds where it enters. Override to reset other state
        (call ``super().on_insert(state, t)``)."""
        if not self.has_target:
            self.set_target_from_configuration(state)

    # -- binding --------------------------------------------------------------------------------
    def bind(self, model: ModelInfo) -> None:
        """Resolve names against ``model``, once, before the first tick (the stack calls this)."""
        if self._model is not None and self._model is not model:
            raise TaskError(
                f"task {self.name!r} is already bound to robot {self._model.name!r}; "
                "create a new task for another controller"
            )
        self.on_bind(model)
        self._model = model

    def on_bind(self, model: ModelInfo) -> None:  # noqa: B027 - optional, empty by default
        """Resolve frame and joint names here (raise UnknownFrameError / UnknownJointError)."""

    @property
    def model(self) -> ModelInfo:
        """The model this task is bound to; TaskError before binding."""
        if self._model is None:
            raise TaskError(f"task {self.name!r} is not bound to a robot; add it to a Controller")
        return self._model

    def frames(self) -> tuple[int, ...]:
        """Frame ids (``ModelInfo.frame_id``) this task reads from the state each tick."""
        return ()

    @abstractmethod
    def evaluate_parts(self, state: DynamicsState, t: float) -> list[tuple[str, TaskEvaluation]]:
        """(block name, evaluation) of every block this task contributes at this tick."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"

    @staticmethod
    def _checked(label: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
        """``value`` as a float array of ``shape``: as is when it already is one (the control
        loop's case; finiteness is checked once, on the torque), else converted and checked."""
        if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == shape:
            return value
        try:
            return as_array(label, value, shape)
        except ShapeError as exc:
            raise ShapeError(f"{exc} (the task's dim is {shape[0]})") from None

    def _evaluation(
        self,
        label: str,
        state: DynamicsState,
        parts: tuple[
            Any, Any, Any, Any, Any, Any, Any, tuple[str, ...]
        ],  # as computed: checked here
    ) -> TaskEvaluation:
        """Check what a subclass computed and derive f̂ = f* + J A⁻¹ (b + g) − J̇ q̇ (not for a block
        at h = 0, which the engine leaves out: its compensated command is None)."""
        jacobian, drift, command, activation, error, x, x_desired, units = parts
        n = self.model.nv
        if type(jacobian) is np.ndarray and jacobian.ndim == 2 and jacobian.shape[1] == n:
            m = jacobian.shape[0]
            jacobian = self._checked(f"{label} jacobian", jacobian, (m, n))
        else:
            jacobian = as_array(f"{label} jacobian", jacobian, (None, n))
            m = jacobian.shape[0]
        drift = self._checked(f"{label} drift", drift, (m,))
        command = self._checked(f"{label} command", command, (m,))
        if error is not None:
            error = self._checked(f"{label} error", error, (m,))
        if x is not None and not (type(x) is np.ndarray and x.ndim == 1):
            x = as_array(f"{label} coordinates", np.ravel(x), (None,))
        if x_desired is not None and not (
            type(x_desired) is np.ndarray
            and x_desired.ndim == 1
            and (x is None or x_desired.shape == x.shape)
        ):
            shape = (None,) if x is None else x.shape
            x_desired = as_array(f"{label} desired coordinates", np.ravel(x_desired), shape)
        if units and (x is None or len(units) != len(x)):
            raise ShapeError(
                f"{label} coordinate units: {len(units)} given for "
                f"{0 if x is None else len(x)} coordinates (one unit per entry, or none)"
            )
        if not (type(activation) is float and 0.0 <= activation <= 1.0):
            activation = as_activation(f"{label} activation", activation)
        compensated = (
            None if activation == 0.0 else command + jacobian @ state.nonlinear_acceleration - drift
        )
        return TaskEvaluation(
            jacobian, drift, command, compensated, activation, error, x, x_desired, tuple(units)
        )


def _same(cached: np.ndarray, value: ArrayLike) -> bool:
    """Whether a gain still equals its cached copy (cheap for scalars)."""
    if isinstance(value, float | int):
        return cached.ndim == 0 and float(cached) == value
    return bool(np.array_equal(cached, value))


class Task(TaskBase):
    """One block. Subclasses set ``dim`` and write ``jacobian``, ``drift`` and either ``command``
    (f*) or ``error`` (target − actual; the base then commands ``f* = kp ⊙ e − kv ⊙ J q̇`` with the
    task's ``kp``, ``kv``). Optional: ``on_bind`` (resolve names), ``frames`` (frames read),
    ``activation``, ``coordinates`` (logged x and x_d) and ``example``.
    """

    #: Task dimension m (a class attribute or a property).
    dim: int
    #: Gains of the derived PD command (used only when ``command`` is not written): scalars or
    #: (dim,), kp in 1/s², kv in 1/s; checked when the task is bound.
    kp: ArrayLike = DEFAULT_KP
    kv: ArrayLike = DEFAULT_KV

    _derived_gains: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def __init__(self, *, name: str | None = None) -> None:
        cls = type(self)
        writes_command = cls.command is not Task.command
        if not writes_command and cls.error is Task.error:
            raise TaskError(
                f"task class {cls.__name__} writes neither command(state, t) (the desired task "
                "acceleration f*) nor error(state, t) (target − actual, from which the base "
                "derives f* = kp e − kv J q̇): write one of them"
            )
        old = [m for m in ("desired_coordinates", "coordinate_units") if hasattr(cls, m)]
        if old:
            raise TaskError(
                f"task class {cls.__name__} defines {' and '.join(old)}, which taskstack no longer "
                "calls: return Coordinates(actual, desired, units) from coordinates(state, t)"
            )
        if not writes_command and cls.velocity_level:
            raise TaskError(
                f"task class {cls.__name__} is velocity-level: write command(state, t) (the base "
                "derives a PD command only for position-level tasks)"
            )
        super().__init__(name=name)

    # -- what a subclass writes ------------------------------------------------------------------
    @abstractmethod
    def jacobian(self, state: DynamicsState) -> np.ndarray:
        """Task Jacobian J (m, n)."""

    @abstractmethod
    def drift(self, state: DynamicsState) -> np.ndarray:
        """J̇ q̇ (m,), the task acceleration at q̈ = 0."""

    def command(self, state: DynamicsState, t: float) -> np.ndarray:
        """Desired task acceleration f* (m,) at time t, s. Unless overridden, the PD law on the
        error: ``kp ⊙ e − kv ⊙ J q̇``."""
        return self._pd(self.error(state, t), self.jacobian(state), state)

    def activation(self, state: DynamicsState, t: float) -> float:
        """The task's own activation h in [0, 1]; 1 unless the task fades itself."""
        return 1.0

    def error(self, state: DynamicsState, t: float) -> np.ndarray | None:
        """Task error (target − actual) (m,): logged, summarised, and the source of the derived
        command; None if not defined (then ``command`` must be written)."""
        return None

    def coordinates(self, state: DynamicsState, t: float) -> Coordinates | None:
        """The task's coordinates x, their desired value and units, for logs and plots; None
        (the default) logs none."""
        return None

    # -- derived --------------------------------------------------------------------------------
    def bind(self, model: ModelInfo) -> None:
        super().bind(model)
        self._derived_gains = None
        if type(self).command is Task.command:  # the derived PD law: its gains checked once
            self._gains()

    def evaluate(self, state: DynamicsState, t: float) -> TaskEvaluation:
        """Jacobian, drift, command, compensated command, activation and error at this tick."""
        label = f"task {self.name!r} ({type(self).__name__})"
        n = self.model.nv  # TaskError if not bound
        jacobian = self._checked(f"{label} jacobian", self.jacobian(state), (self.dim, n))
        error = self.error(state, t)
        if type(self).command is Task.command:
            command = self._pd(error, jacobian, state)
        else:
            command = self.command(state, t)
        coordinates = self.coordinates(state, t)
        units: tuple[str, ...] = ()
        if coordinates is None:
            x, x_desired = None, None
        elif type(coordinates) is Coordinates:
            x, x_desired, units = coordinates
        else:
            raise TaskError(
                f"{label}.coordinates(state, t) returned {type(coordinates).__name__}; it returns "
                "taskstack.tasks.Coordinates(actual, desired=None, units=()) or None"
            )
        parts = (jacobian, self.drift(state), command, self.activation(state, t), error, x,
                 x_desired, units)  # fmt: skip
        return self._evaluation(label, state, parts)

    def evaluate_parts(self, state: DynamicsState, t: float) -> list[tuple[str, TaskEvaluation]]:
        """One block, named as the task."""
        return [(self.name, self.evaluate(state, t))]

    def _pd(self, error: object, jacobian: np.ndarray, state: DynamicsState) -> np.ndarray:
        """``kp ⊙ e − kv ⊙ J q̇`` (m,)."""
        if error is None:
            raise TaskError(f"task {self.name!r}: error(state, t) returned None")
        error = self._checked(f"task {self.name!r} error", error, (self.dim,))
        kp, kv = self._gains()
        return kp * error - kv * (jacobian @ state.dq)

    def _gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kv) as checked (dim,) arrays, converted again only when ``kp`` or ``kv`` changed
        (set anew, or an array of them edited in place)."""
        kp, kv, cache = self.kp, self.kv, self._derived_gains
        if cache is None or not (_same(cache[0], kp) and _same(cache[1], kv)):
            label = f"task {self.name!r}"
            cache = (np.array(kp, dtype=float), np.array(kv, dtype=float),
                     as_gain(f"{label} kp", kp, self.dim), as_gain(f"{label} kv", kv, self.dim))  # fmt: skip
            self._derived_gains = cache
        return cache[2], cache[3]


class TaskPart(NamedTuple):
    """One block of a :class:`TaskGroup` at one tick, as the subclass computes it.

    Attributes:
        name: the part's name within the group (a joint, a body pair); the block is called
            ``"<group>:<name>"``.
        jacobian: J (m, n); drift: J̇ q̇ (m,); command: f* (m,).
        activation: the part's own h in [0, 1] (0: not in the stack this tick).
        error, x, x_desired, x_units: as for a Task (None / () if undefined).
    """

    name: str
    jacobian: np.ndarray
    drift: np.ndarray
    command: np.ndarray
    activation: float = 1.0
    error: np.ndarray | None = None
    x: np.ndarray | None = None
    x_desired: np.ndarray | None = None
    x_units: tuple[str, ...] = ()


class TaskGroup(TaskBase):
    """Several blocks of one level, each with its own activation, from one object: one 1-D block
    per joint for joint limits, one per body pair for collision avoidance. A subclass writes
    ``parts`` (and ``on_bind``, ``frames``, ``example`` as a Task would); the base derives f̂ for
    each part. Parts at h = 0 are exactly absent from the hierarchy (spec §3)."""

    @abstractmethod
    def parts(self, state: DynamicsState, t: float) -> list[TaskPart]:
        """Every part at this tick, including those at h = 0 (so that logs stay aligned)."""

    def evaluate_parts(self, state: DynamicsState, t: float) -> list[tuple[str, TaskEvaluation]]:
        """(``"<group>:<part>"``, evaluation) per part. A part at h = 0 is left out of the
        hierarchy, so it is passed on for the logs as it is, unchecked and without f̂."""
        out = []
        prefix = self.name + ":"
        for part in self.parts(state, t):
            name = prefix + part.name
            if type(part.activation) is float and part.activation == 0.0:
                out.append((name, TaskEvaluation(
                    part.jacobian, part.drift, part.command, None, 0.0,
                    part.error, part.x, part.x_desired, part.x_units,
                )))  # fmt: skip
                continue
            fields = (
                part.jacobian, part.drift, part.command, part.activation,
                part.error, part.x, part.x_desired, part.x_units,
            )  # fmt: skip
            out.append((name, self._evaluation(f"task {name!r}", state, fields)))
        return out
