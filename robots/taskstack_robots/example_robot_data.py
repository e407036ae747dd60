"""UR5 and Panda from the ``example-robot-data`` package, loaded by path like any other arm.

``example-robot-data`` (pip) ships URDFs, meshes and SRDFs but no Python loader. Its URDFs are
written for ROS (``package://`` mesh URIs, COLLADA visuals, joint damping, a gripper); every
backend reads them as they are, through the same normalisation as any URDF
(:func:`taskstack.robots.load`: the simulators zero the damping and friction, the massless-link
rule, and the edits each simulator needs, listed by ``taskstack check``). Only the Panda's
fingers are made fixed (a copy with those joints fixed), so that the arm has 7 DOF.
"""

from __future__ import annotations

import importlib.metadata
import math
import site
import sys
from pathlib import Path

from taskstack.errors import MissingDependencyError
from taskstack.robots import RobotDescription, from_urdf

#: The Panda gripper joints, made fixed so that the arm has exactly 7 DOF.
PANDA_FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")

_PIP_PACKAGE = "example-robot-data"


def example_robot_data_dir() -> Path:
    """The ``robots`` directory of the installed example-robot-data, ``.../share/example-robot-data/robots``.

    Looked up through the distribution's file list, then on ``sys.path`` (``cmeel.prefix``) and under
    ``sys.prefix/share``. Raises MissingDependencyError naming the pip package when it is absent.
    """
    candidates: list[Path] = []
    try:
        dist = importlib.metadata.distribution(_PIP_PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        dist = None
    if dist is not None:
        for file in dist.files or ():
            if file.as_posix().endswith("share/example-robot-data/package.xml"):
                # a filesystem path for an installed distribution (typed as a SimplePath)
                candidates.append(Path(str(dist.locate_file(file))).parent / "robots")
    roots = [*sys.path, *site.getsitepackages(), site.getusersitepackages()]
    candidates += [
        Path(r) / "cmeel.prefix" / "share" / "example-robot-data" / "robots" for r in roots
    ]
    candidates.append(Path(sys.prefix) / "share" / "example-robot-data" / "robots")
    for candidate in candidates:
        if candidate.is_dir():
            return candidate.resolve()
    raise MissingDependencyError(
        f"the UR5 and Panda robots need the URDFs and meshes of the pip package {_PIP_PACKAGE!r} "
        f"(>= 6.0), which is not installed: pip install {_PIP_PACKAGE}"
    )


def ur5() -> RobotDescription:
    """Universal Robots UR5 (CB3), 6 DOF, from ``ur_description/urdf/ur5_robot.urdf``, with its
    SRDF. Torque limits from the URDF (the CB3 datasheet's: 150 N·m base, shoulder and elbow,
    28 N·m wrist).

    Tool frame ``tool0``: the flange frame of the UR controller (z out of the flange). Home: shoulder
    lifted, elbow bent 1.5 rad (elbow singularity at 0), wrist 2 at −π/2 (wrist singularity at 0, π),
    wrist centre well off the base axis (shoulder singularity).
    """
    base = example_robot_data_dir() / "ur_description"
    return from_urdf(
        base / "urdf" / "ur5_robot.urdf",
        name="ur5",
        tool_frame="tool0",
        home_q=[0.0, -1.2, 1.5, -1.9, -math.pi / 2, 0.0],
        srdf=base / "srdf" / "ur5.srdf",
        summary="Universal Robots UR5 (CB3), 6 DOF, from example-robot-data (17.0 kg)",
    )


def panda() -> RobotDescription:
    """Franka Emika Panda arm with hand, 7 DOF (fingers fixed), from ``panda_description``, with
    its SRDF. Torque limits from the URDF (Franka's datasheet: 87 N·m joints 1–4, 12 N·m 5–7).

    Tool frame ``panda_hand_tcp``: Franka's default end-effector frame, 0.1034 m along the flange z
    between the fingertips (where a grasp is controlled). Home: Franka's "ready" pose
    [0, −π/4, 0, −3π/4, 0, π/2, π/4].
    """
    base = example_robot_data_dir() / "panda_description"
    pi = math.pi
    return from_urdf(
        base / "urdf" / "panda.urdf",
        name="panda",
        tool_frame="panda_hand_tcp",
        home_q=[0.0, -pi / 4, 0.0, -3 * pi / 4, 0.0, pi / 2, pi / 4],
        fixed_joints=PANDA_FINGER_JOINTS,
        srdf=base / "srdf" / "panda.srdf",
        summary="Franka Emika Panda, 7 DOF, hand with fixed fingers, from example-robot-data (16.8 kg)",
    )
