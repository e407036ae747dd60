"""Bring your own arm: by path, or as a robot plugin that registers it by name.

Run: ``python examples/robot_plugin.py``. Loads the UR10 of example-robot-data by the path of its
URDF, checks that every simulator simulates the controller's model of it, registers it under a
name through the robot hook (as a plugin package would), and runs the pose step on it.

A plugin package registers its robots through the ``taskstack`` entry-point group; in its
``pyproject.toml``::

    [project.entry-points.taskstack]
    my_arms = "my_arms.plugin"

and ``my_arms/plugin.py`` holds a ``taskstack_register_robots`` hook like the one below. Then
``taskstack run pose_step --robot ur10_lab`` and ``taskstack.robots.load("ur10_lab")`` find it.
"""

from __future__ import annotations

import sys

from taskstack.check import check_robot
from taskstack.plugins import Registry, build_registry, hookimpl
from taskstack.robots import RobotDescription, load
from taskstack.scenarios import run_scenario
from taskstack_robots.example_robot_data import example_robot_data_dir


def ur10() -> RobotDescription:
    """The UR10, from its URDF (meshes resolve through ``package://`` from the file's folders);
    home: elbow bent, off the stretched (singular) neutral configuration."""
    urdf = example_robot_data_dir() / "ur_description" / "urdf" / "ur10_robot.urdf"
    return load(urdf, tool_frame="tool0", home_q=[0.0, -1.2, 1.5, -1.9, -1.57, 0.0])


@hookimpl
def taskstack_register_robots(registry: Registry) -> None:
    """What a robot plugin writes: one description per robot, under a name."""
    registry.robots.add("ur10_lab", ur10(), "UR10 of the lab, from example-robot-data, tool0")


def main() -> None:
    robot = ur10()
    report = check_robot(robot, states=3)
    print(report.table())
    plugins = build_registry([sys.modules[__name__]])  # entry points + this module as a plugin
    registered = plugins.robots.get_obj("ur10_lab")
    result = run_scenario("pose_step", simulator="mujoco", robot=registered, duration=1.5)
    error = result.metrics.tasks["pose:tool0"].final_error
    print(f"pose step on {registered.name}: final error {error:.2e} (m and rad)")


if __name__ == "__main__":
    main()
