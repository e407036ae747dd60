"""The hooks taskstack calls once, when its registry is built (the ``template`` entry point)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from taskstack.plugins import Registry, hookimpl
from taskstack.robots import RobotDescription
from taskstack.scenarios import Scenario, ScenarioContext
from taskstack.stack import Level, Stack
from taskstack.tasks import JointPosture
from taskstack_template.task import FrameHeight

#: The robot's URDF, shipped in the package (package-data in pyproject.toml).
URDF = Path(__file__).parent / "robots" / "template_arm.urdf"


@hookimpl
def taskstack_register_tasks(registry: Registry) -> None:
    registry.tasks.add("frame_height", FrameHeight, "height of a frame above z = 0, m (template)")


@hookimpl
def taskstack_register_robots(registry: Registry) -> None:
    robot = RobotDescription(
        name="template_arm",
        urdf_path=URDF,
        tool_frame="tool0",
        home_q=np.array([0.0, 0.5, 1.0]),  # bent: away from the stretched singularity
        summary="three-joint arm of the plugin template",
    )
    registry.robots.add("template_arm", robot, "3-joint arm (plugin template), tool0")


def height_step(context: ScenarioContext) -> Stack:
    """A height task 5 cm above the tool is inserted at t = 0.2 s over 0.5 s, above a joint
    posture: the tool rises 5 cm, the torque continuous through the insertion (IDVA)."""
    z0 = float(context.frame().position_in_world[2])
    stack = Stack([Level([], name="height"), Level([JointPosture(context.q0)], name="posture")])
    stack.insert(FrameHeight(context.robot.tool_frame, z0 + 0.05), "height", over=0.5, at=0.2)
    return stack


@hookimpl
def taskstack_register_scenarios(registry: Registry) -> None:
    registry.scenarios.add(
        "template_height",
        Scenario(height_step, duration=1.6, robot="template_arm", summary="tool rises 5 cm"),
        "plugin template: the tool rises 5 cm above a joint posture",
    )
