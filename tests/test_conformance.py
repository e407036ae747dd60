"""Conformance: the kit's checks (taskstack.testing) on every registered task (built-in or
plugin), robot and simulator, and the kit's own failures on broken tasks."""

from __future__ import annotations

import numpy as np
import pytest

from taskstack.errors import ConformanceError
from taskstack.tasks import Task, TaskBase
from taskstack.testing import (
    check_robot_description,
    check_simulator,
    check_task,
    registered,
)

TASKS = registered("tasks")
ROBOTS = registered("robots")


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("name", TASKS)
def test_task_conformance(name, robot):
    """Per block: shapes, finiteness, determinism, f̂ = f* + J A⁻¹(b + g) − J̇q̇, activation in
    [0, 1] and continuous, J and drift against finite differences (to 1e-7)."""
    report = check_task(name, robot)
    assert report.blocks and report.jacobian_error <= 1e-7 and report.drift_error <= 1e-7


@pytest.mark.parametrize("robot", ROBOTS)
def test_robot_conformance(robot):
    report = check_robot_description(robot)
    assert report.smallest_inertia > 0.0


@pytest.mark.parametrize("simulator", registered("simulators"))
def test_simulator_conformance(simulator):
    """Every registered simulator simulates the controller's model of the shipped arm."""
    assert "pass" in check_simulator(simulator, "arm6").table.lower()


class _Height(Task):
    """A frame's height, m: what a plugin author writes first (made wrong by each test)."""

    dim = 1
    sign = 1.0
    scale = 1.0  # the unit: 1 for m, 1000 for mm

    def __init__(self, frame: str = "tool0") -> None:
        self.frame = frame
        super().__init__()
        self.height: float | None = None

    @classmethod
    def example(cls, model):
        return cls(model.frame_names[-1])

    @property
    def has_target(self):
        return self.height is not None

    def set_target_from_configuration(self, state):
        self.height = self.scale * state.frame(self.model.frame_id(self.frame)).position_in_world[2]

    def on_bind(self, model):
        self._fid = model.frame_id(self.frame)

    def frames(self):
        return (self._fid,)

    def jacobian(self, state):
        return self.sign * self.scale * state.frame(self._fid).jacobian_in_world[2:3]

    def drift(self, state):
        return self.scale * state.frame(self._fid).drift_in_world[2:3]

    def error(self, state, t):
        return np.array([self.height - self.scale * state.frame(self._fid).position_in_world[2]])


def test_a_correct_plugin_task_passes():
    report = check_task(_Height)
    assert report.blocks == ("_height",) and report.jacobian_error < 1e-8


def test_the_finite_difference_tolerance_is_relative_to_large_values():
    """In mm (values 1000 × larger) the round-off of the differences is 1000 × larger too: the
    tolerance scales with the size of J v and of the drift, not only in absolute terms."""

    class HeightMm(_Height):
        scale = 1000.0

    class WrongHeightMm(HeightMm):
        sign = 1.001  # 0.1 % off: far beyond round-off at any scale

    report = check_task(HeightMm, "panda")
    assert report.jacobian_error > 1e-9  # round-off in mm, above what metres would see
    with pytest.raises(ConformanceError, match=r"WrongHeightMm.*J v differs from the finite"):
        check_task(WrongHeightMm, "panda")


def test_the_kit_names_what_is_wrong():
    class NoExample(_Height):
        example = TaskBase.__dict__["example"]  # TaskBase's own, as if none were written

    class PlainExample(_Height):
        def example(self, model):  # @classmethod forgotten
            return _Height()

    class WrongJacobian(_Height):
        sign = -1.0

    class WrongDrift(_Height):
        def drift(self, state):
            return np.zeros(1)

    with pytest.raises(ConformanceError, match=r"NoExample defines no example\(model\)"):
        check_task(NoExample)
    with pytest.raises(ConformanceError, match=r"PlainExample.example must be a classmethod"):
        check_task(PlainExample)
    with pytest.raises(ConformanceError, match=r"WrongJacobian.*J v differs from the finite"):
        check_task(WrongJacobian)
    with pytest.raises(ConformanceError, match=r"WrongDrift.*drift differs from d/ds J"):
        check_task(WrongDrift)
    with pytest.raises(
        ConformanceError, match=r"a task is a subclass of taskstack\.tasks\.TaskBase"
    ):
        check_task(dict)  # type: ignore[arg-type]


def test_a_jumping_activation_is_caught():
    """A block whose h steps from 0 to 1 where the frame crosses a height: the kit finds the
    jump on its path (a continuous h's steps halve with the spacing; this one's do not)."""

    class Step(_Height):
        def activation(self, state, t):
            z = state.frame(self._fid).position_in_world[2]
            return 1.0 if z > self.height + 0.02 else 0.0

    with pytest.raises(ConformanceError, match=r"activation jumps by 1"):
        check_task(Step)
