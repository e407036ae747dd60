"""The exceptions of taskstack: one root, :class:`TaskstackError`, and a subclass per kind of fault.

Every message names what was wrong and what would have been valid, so that a user can fix the input
without reading the source.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class TaskstackError(Exception):
    """Root of every error raised by taskstack."""


class ShapeError(TaskstackError, ValueError):
    """An array has the wrong shape."""


class NonFiniteError(TaskstackError, ValueError):
    """An array holds NaN or inf where finite numbers are required."""


class ValueRangeError(TaskstackError, ValueError):
    """A number or option lies outside its valid range (a negative gain, an unknown method, ...)."""


class ActivationError(ValueRangeError):
    """An activation h lies outside [0, 1] or is not finite."""


class MassMatrixError(TaskstackError, ValueError):
    """The joint mass matrix is not symmetric positive definite."""


class UnknownNameError(TaskstackError, KeyError):
    """A name (frame, joint, task, level, plugin entry) is not known; the message lists valid ones."""

    def __init__(self, kind: str, name: str, valid: Iterable[str], hint: str = "") -> None:
        self.kind, self.name, self.valid = kind, name, tuple(valid)
        listed = ", ".join(repr(v) for v in self.valid) or "(none)"
        close = (
            difflib.get_close_matches(name, [str(v) for v in self.valid], n=3, cutoff=0.6)
            if isinstance(name, str)
            else []
        )
        guess = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
        message = f"unknown {kind} {name!r}; valid {kind}s: {listed}{guess}"
        super().__init__(message + (f". {hint}" if hint else ""))

    def __str__(self) -> str:  # KeyError would quote the message otherwise
        return str(self.args[0])


class UnknownFrameError(UnknownNameError):
    """A frame name is not in the robot model."""


class UnknownJointError(UnknownNameError):
    """A joint name is not in the robot model."""


class RegistryError(TaskstackError):
    """A plugin registered something twice, or a plugin failed to load."""


class SimulatorError(TaskstackError):
    """A simulator does not match the controller (joints), or failed (diverged)."""


class DivergenceError(SimulatorError, NonFiniteError):
    """A simulation diverged: its state is not finite, or a joint runs away (every simulator)."""


class TimeError(TaskstackError, ValueError):
    """Time went backwards: the controller's ticks must come at non-decreasing times."""


class DataError(TaskstackError, ValueError):
    """A file is missing or is not what taskstack wrote (a run log, ...)."""


class MissingDependencyError(TaskstackError, ImportError):
    """An optional dependency is not installed; the message names the extra that installs it."""


class StackError(TaskstackError, ValueError):
    """An invalid change to a task stack (a task inserted twice, removed when absent, ...)."""


class TooManyTransitionsError(TaskstackError):
    """More tasks are in transition at once than exact IDVA is allowed to enumerate."""


class TaskError(TaskstackError, ValueError):
    """A task was defined or used wrongly (bad gain, target of the wrong shape, not bound, ...)."""


class TargetError(TaskError):
    """A task was evaluated with no target set (give one, call ``set_target``, or
    ``set_target_from_configuration``; a Controller captures unset targets at insertion)."""

    @classmethod
    def missing(cls, task: str, *, set_target: bool = True) -> TargetError:
        """The error for ``task`` (e.g. "task 'pose:tool0'") evaluated without a target;
        ``set_target``: whether the task has a ``set_target`` method to name."""
        setter = "call set_target(...), " if set_target else ""
        return cls(
            f"{task} has no target: pass one when building it, {setter}or "
            "set_target_from_configuration(state) (a Controller does this when the task enters "
            "its stack)"
        )


class ConformanceError(TaskstackError, AssertionError):
    """A plugin's task, robot or simulator fails a check of :mod:`taskstack.testing`."""


class EmptyStackWarning(UserWarning):
    """A tick with no active task: the torque is 0, gravity is not compensated."""


class VelocityLimitWarning(UserWarning):
    """The joint state given to the controller moves a joint faster than its velocity limit: the
    torque is then outside the bound the default stacks keep (docs/safety.md)."""


class CollisionGeometryWarning(UserWarning):
    """Collision geometry of the robot's description that did not become a collision body (a
    mesh), named in the message."""


class SimulatorWarning(UserWarning):
    """A simulator's own warning (MuJoCo's "simulation is unstable", ...), passed on: no log file
    is written in the working directory."""


class ModelRepairWarning(UserWarning):
    """A robot description was changed to be loadable (an impossible inertia repaired), named in
    the message."""
