"""Registers the shipped robots through the same hook a third-party robot plugin uses."""

from __future__ import annotations

import numpy as np

from taskstack.errors import RegistryError, TaskstackError
from taskstack.plugins import Registry, hookimpl
from taskstack.robots import RobotDescription
from taskstack_robots import ROBOTS_DIR, example_robot_data


@hookimpl
def taskstack_register_robots(registry: Registry) -> None:
    """Add ``arm6``, ``ur5`` and ``panda``.

    ``ur5`` and ``panda`` come from the example-robot-data package, a required dependency of
    taskstack, loaded by path (see :mod:`taskstack_robots.example_robot_data`). If they cannot
    be loaded (example-robot-data is missing or broken), registering raises RegistryError naming
    the cause, so that ``taskstack.robots.load("ur5")`` (and every other use of the registry) reports
    what is wrong and how to fix it, instead of failing later with an "unknown robot" error that
    hides the cause: a required dependency that is broken is an installation fault, reported as
    soon as taskstack is used, as a failed import of one would be.
    """
    registry.robots.add(
        "arm6",
        RobotDescription(
            name="arm6",
            urdf_path=ROBOTS_DIR / "arm6" / "arm6.urdf",
            tool_frame="tool0",
            home_q=np.array([0.0, 0.4, 1.2, 0.0, 0.9, 0.0]),
            summary="6-DOF anthropomorphic arm, primitive shapes, stand-in for Roman-MD (15.2 kg)",
        ),
        "6-DOF anthropomorphic arm (base yaw, shoulder/elbow pitch, 3-axis wrist), tool0",
    )
    failures: dict[str, list[str]] = {}  # cause → robots
    first: TaskstackError | None = None
    for name, make, description in (
        ("ur5", example_robot_data.ur5, "Universal Robots UR5, 6 DOF (example-robot-data), tool0"),
        (
            "panda",
            example_robot_data.panda,
            "Franka Emika Panda, 7 DOF, fingers fixed (example-robot-data), panda_hand_tcp",
        ),
    ):
        try:
            robot = make()
        except TaskstackError as exc:
            failures.setdefault(str(exc), []).append(name)
            first = first or exc
            continue
        registry.robots.add(name, robot, description)
    if failures:
        causes = []
        for cause, names in failures.items():
            if len(names) == 1 and cause.startswith(f"robot {names[0]!r}: "):
                causes.append(cause)  # names its robot already
            else:
                causes.append(f"{' and '.join(repr(n) for n in names)}: {cause}")
        raise RegistryError(
            f"the shipped robots from example-robot-data cannot be loaded. {'; '.join(causes)}"
        ) from first
