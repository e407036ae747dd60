"""The template's tests: taskstack.testing's checks on its task, robot and scenario (the checks
taskstack runs on its own), and one closed-loop run. Copy them with the plugin."""

from __future__ import annotations

from importlib.metadata import entry_points

import numpy as np
import pytest
import taskstack_template

from taskstack.scenarios import run_scenario
from taskstack.testing import check_robot_description, check_simulator, check_task, registered

#: This package's entry point in the taskstack group (its name in pyproject.toml), found by the
#: package it points into: renaming the package renames nothing here.
PLUGIN = next(
    ep.name
    for ep in entry_points(group="taskstack")
    if ep.value.split(".")[0] == taskstack_template.__name__
)


@pytest.mark.parametrize("robot", ["template_arm", "arm6"])
@pytest.mark.parametrize("task", registered("tasks", plugin=PLUGIN))
def test_the_tasks_conform(task, robot):
    """Shapes, finiteness, J and drift against finite differences, activation continuous."""
    report = check_task(task, robot)
    assert report.jacobian_error < 1e-7 and report.drift_error < 1e-7


@pytest.mark.parametrize("robot", registered("robots", plugin=PLUGIN))
def test_the_robots_conform(robot):
    check_robot_description(robot)


@pytest.mark.parametrize("simulator", registered("simulators"))
def test_every_simulator_simulates_the_robot(simulator):
    """A, b, g and one step of every installed simulator against the controller's model."""
    check_simulator(simulator, "template_arm")


def test_the_scenario_reaches_its_target(taskstack_dynamics):
    result = run_scenario("template_height", simulator="integrator", plots=False)
    model = taskstack_dynamics("template_arm").model
    tool = model.frame_id("tool0")
    start, end = (
        taskstack_dynamics("template_arm").compute(q, np.zeros(3), (tool,)).frame(tool)
        for q in (result.log.q[0], result.log.q[-1])
    )
    rise = end.position_in_world[2] - start.position_in_world[2]
    assert rise == pytest.approx(0.05, abs=1e-3)
