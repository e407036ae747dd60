"""The plugin's own conformance tests, through taskstack.testing (the law's numbers, the
additive torque and the closed loop are tested in taskstack's tests/test_potential_field.py)."""

from __future__ import annotations

import pytest

from taskstack.testing import check_task, registered


@pytest.mark.parametrize("robot", registered("robots"))
@pytest.mark.parametrize("task", registered("tasks", plugin="potential_field"))
def test_the_task_conforms(task, robot):
    report = check_task(task, robot)
    assert report.blocks and report.jacobian_error < 1e-7 and report.drift_error < 1e-7
