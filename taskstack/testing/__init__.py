"""The conformance kit: the checks taskstack runs on every registered task, robot and simulator,
for a plugin's own test suite.

Installed with taskstack and registered as a pytest plugin (``pytest11`` entry point), so a plugin
in its own repository needs no copy of taskstack's tests::

    # tests/test_my_plugin.py
    import pytest
    from taskstack.testing import check_robot_description, check_simulator, check_task, registered

    @pytest.mark.parametrize("name", registered("tasks", plugin="my_plugin"))
    def test_my_tasks(name):
        check_task(name, robot="arm6")    # shapes, finiteness, J and drift by finite differences

Every check raises :class:`~taskstack.errors.ConformanceError` (an AssertionError: pytest shows
it as a failed assertion) naming the task or robot, the block, what was measured and the
tolerance, and returns a record of what it measured when everything passes. Fixtures of the
pytest plugin: ``taskstack_registry`` (the registry, every installed plugin loaded) and
``taskstack_dynamics`` (``taskstack_dynamics("arm6")``: a robot's Pinocchio dynamics, cached).
"""

from taskstack.testing.checks import (
    RobotConformance,
    SimulatorConformance,
    TaskConformance,
    check_robot_description,
    check_simulator,
    check_task,
    random_state,
    registered,
)

__all__ = [
    "RobotConformance",
    "SimulatorConformance",
    "TaskConformance",
    "check_robot_description",
    "check_simulator",
    "check_task",
    "random_state",
    "registered",
]
