"""Robot descriptions, loadable by name or path: ``taskstack.robots.load("arm6")``,
``load("path/to/arm.urdf", tool_frame="tool0")``.

Robots are registered by plugins (the shipped ones by ``robots/taskstack_robots``) through the
``taskstack_register_robots`` hook; any fixed-base arm's URDF can also be loaded by path. A
description is only data: where the URDF is and a few facts a scenario wants (the tool frame, a
home configuration); dynamics backends and simulators build their own models from it.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import numpy as np
from numpy.typing import ArrayLike

from taskstack.errors import TaskError, UnknownNameError

if TYPE_CHECKING:
    from xml.etree.ElementTree import Element

    from taskstack.dynamics import ModelInfo
    from taskstack.robot_model import RobotModel


@dataclass(frozen=True)
class RobotDescription:
    """Where a robot's model is and how to use it.

    Attributes:
        name: registry name.
        urdf_path: absolute path of the URDF file.
        tool_frame: name of the end-effector frame.
        home_q: a comfortable, non-singular configuration (n,), rad.
        package_dirs: directories against which ``package://`` URIs resolve (meshes).
        summary: one line for ``taskstack list``.
        srdf_path: the robot's SRDF (MoveIt's semantic description), if it has one: its
            ``<disable_collisions>`` say which self pairs need no check
            (:func:`taskstack.collision.robot_geometry`).
        notes: what loading changed, one line each (an MJCF file's armature set to 0, ...).
    """

    name: str
    urdf_path: Path
    tool_frame: str
    home_q: np.ndarray
    package_dirs: tuple[Path, ...] = field(default=())
    summary: str = ""
    srdf_path: Path | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        path = Path(self.urdf_path)
        if not path.is_file():
            raise TaskError(f"robot {self.name!r}: URDF not found at {path}")
        object.__setattr__(self, "urdf_path", path.resolve())
        if self.srdf_path is not None:
            srdf = Path(self.srdf_path).expanduser()
            if not srdf.is_file():
                raise TaskError(f"robot {self.name!r}: SRDF not found at {srdf}")
            object.__setattr__(self, "srdf_path", srdf.resolve())
        home = np.array(self.home_q, dtype=float)
        home.setflags(write=False)
        object.__setattr__(self, "home_q", home)


class _Overrides(TypedDict, total=False):
    """The fields of a RobotDescription that :func:`load` may replace."""

    tool_frame: str
    home_q: np.ndarray
    package_dirs: tuple[Path, ...]
    srdf_path: Path


#: File suffixes read as robot descriptions by :func:`load`.
URDF_SUFFIXES = (".urdf",)
MJCF_SUFFIXES = (".xml", ".mjcf")


def load(
    robot: str | os.PathLike[str] | RobotDescription,
    *,
    tool_frame: str | None = None,
    home_q: Sequence[float] | np.ndarray | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] | None = None,
    fixed_joints: Sequence[str] = (),
    repair_inertia: bool = False,
    srdf: str | os.PathLike[str] | None = None,
) -> RobotDescription:
    """A robot description: a registered robot's name, the path of a URDF file, or a
    RobotDescription (returned as is, but for the overrides).

    Args:
        robot: ``"panda"``, ``"path/to/arm.urdf"``, ``"path/to/arm.xml"`` (MJCF: MuJoCo compiles
            it and every backend reads its compiled model as a URDF, :mod:`taskstack.mjcf`), or a
            RobotDescription.
        tool_frame: the end-effector frame; default the registered robot's, or for a file the
            deepest link named like one (``tcp``, ``tool``, ``grasp``, ``end_effector``, ``eef``,
            ``ee``, ``flange``), else the last link after the last movable joint before the tree
            branches.
        home_q: a configuration (n,), rad; default the registered robot's, or for a file its
            MJCF keyframe ``home`` if it has one, else the neutral configuration (0) clipped
            into the joint limits.
        package_dirs: directories against which ``package://`` mesh URIs resolve; default for a
            file: its folder and every folder above it (ROS's layout, ``<pkg>/urdf/arm.urdf``).
        fixed_joints: joints of a file to make fixed (a gripper's fingers, a mimic joint): every
            backend then loads a copy of the URDF with them fixed.
        repair_inertia: an inertia tensor of a file that breaks the triangle inequality (a
            principal moment above the sum of the others, as CAD exports often have by a few %)
            gets its two smaller moments raised to match, in a copy every backend loads; each
            repair is named in a ModelRepairWarning. Default: such a file is refused.
        srdf: the robot's SRDF (self-collision pairs to skip); default the registered robot's,
            or for a file ``<name>.srdf`` beside it or in ``../srdf/`` (ROS's layout), if there.

    Raises UnknownNameError (listing the registered robots) for a name that is neither registered
    nor a file, TaskError for a file taskstack cannot read (naming the file and the fault).
    """
    from taskstack.plugins import registry

    if isinstance(robot, RobotDescription):
        description = robot
    elif isinstance(robot, str) and robot in registry().robots:
        description = registry().robots.get_obj(robot)
    elif isinstance(robot, (str, os.PathLike)) and (
        Path(robot).expanduser().suffix.lower() in URDF_SUFFIXES + MJCF_SUFFIXES
        or Path(robot).expanduser().exists()
    ):
        return from_urdf(
            robot,
            tool_frame=tool_frame,
            home_q=home_q,
            package_dirs=package_dirs,
            fixed_joints=fixed_joints,
            repair_inertia=repair_inertia,
            srdf=srdf,
        )
    elif isinstance(robot, str):
        raise UnknownNameError(
            "robot",
            robot,
            names(),
            hint="or give the path of a URDF or MJCF file (robot.urdf, robot.xml)",
        )
    else:
        raise TaskError(
            f"a robot is a registered name, a path to a URDF file or a RobotDescription, "
            f"got {robot!r}"
        )
    if _names("fixed_joints", fixed_joints) or repair_inertia:
        raise TaskError(
            f"fixed_joints and repair_inertia apply to a robot loaded from a file; "
            f"{description.name!r} is a description already (load its URDF by path)"
        )
    changes: _Overrides = {}
    if tool_frame is not None or home_q is not None:
        from taskstack.robot_model import robot_model

        info = robot_model(description.urdf_path, f"robot {description.name!r}").info
        if tool_frame is not None:
            if tool_frame not in info.frame_names:
                raise UnknownNameError("tool frame", tool_frame, info.frame_names)
            changes["tool_frame"] = tool_frame
        if home_q is not None:
            changes["home_q"] = _checked_home(home_q, info, description.urdf_path)
    if package_dirs is not None:
        changes["package_dirs"] = _paths(package_dirs)
    if srdf is not None:
        changes["srdf_path"] = Path(srdf)
    return dataclasses.replace(description, **changes) if changes else description


def from_urdf(
    path: str | os.PathLike[str],
    *,
    name: str | None = None,
    tool_frame: str | None = None,
    home_q: Sequence[float] | np.ndarray | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] | None = None,
    fixed_joints: Sequence[str] = (),
    repair_inertia: bool = False,
    srdf: str | os.PathLike[str] | None = None,
    summary: str | None = None,
) -> RobotDescription:
    """The description of the fixed-base arm in the URDF or MJCF file ``path``, with the
    defaults of :func:`load` (``name``: the URDF's ``<robot name>``, the MJCF's file name;
    ``summary``: where it comes from)."""
    from taskstack.robot_model import robot_model

    file = Path(path).expanduser()
    fixed_joints = _names("fixed_joints", fixed_joints)
    if not file.is_file():
        raise TaskError(f"robot file {file} does not exist (or is not a file)")
    file = file.resolve()
    label = f"robot file {file.name!r}"
    dirs = tuple(file.parents) if package_dirs is None else _paths(package_dirs)
    source = file
    notes: tuple[str, ...] = ()
    mjcf_home = None
    if file.suffix.lower() in MJCF_SUFFIXES:
        from taskstack.mjcf import export_urdf
        from taskstack.urdf import write_variant

        export = export_urdf(file)
        notes, mjcf_home = export.notes, export.home_q
        file = write_variant(file.stem, file, export.root, dirs)
    if fixed_joints or repair_inertia:
        file = _variant(file, tuple(fixed_joints), repair_inertia, dirs, label)
    rigid = robot_model(file, label)
    info = rigid.info
    if not info.joint_names:
        raise TaskError(f"{file}: the robot has no movable joint; taskstack drives arms")
    if tool_frame is None:
        tool_frame = _last_frame(rigid)
    elif tool_frame not in info.frame_names:
        raise UnknownNameError("tool frame", tool_frame, info.frame_names)
    lower, upper = np.array(info.position_lower), np.array(info.position_upper)
    if home_q is None and mjcf_home is not None and len(mjcf_home) == info.nv:
        home = np.clip(mjcf_home, lower, upper)  # the MJCF's keyframe "home"
    elif home_q is None:
        bounded = np.isfinite(lower) & np.isfinite(upper)
        middle = 0.5 * (np.where(bounded, lower, 0.0) + np.where(bounded, upper, 0.0))
        # 0 when the range holds it, else the middle of a bounded range, else the finite bound
        home = np.where(bounded, middle, np.clip(0.0, lower, upper))
        home = np.where((lower <= 0.0) & (upper >= 0.0), 0.0, home)
    else:
        home = _checked_home(home_q, info, file)
    return RobotDescription(
        name=name or rigid.name or file.stem,
        urdf_path=file,
        tool_frame=tool_frame,
        home_q=home,
        package_dirs=dirs,
        summary=summary
        or f"{rigid.name or file.stem} from {source}"
        + (f", fixed: {', '.join(fixed_joints)}" if fixed_joints else ""),
        srdf_path=Path(srdf) if srdf is not None else _srdf_beside(source),
        notes=notes,
    )


def _srdf_beside(urdf: Path) -> Path | None:
    """``<stem>.srdf`` next to the URDF or in ``../srdf/`` (ROS's ``<pkg>/urdf``, ``<pkg>/srdf``)."""
    for candidate in (urdf.with_suffix(".srdf"), urdf.parent.parent / "srdf" / f"{urdf.stem}.srdf"):
        if candidate.is_file():
            return candidate
    return None


def _variant(
    file: Path,
    joints: tuple[str, ...],
    repair_inertia: bool,
    package_dirs: tuple[Path, ...],
    label: str,
) -> Path:
    """A copy of the URDF ``file`` with ``joints`` fixed (their axis, limits, mimic and dynamics
    dropped; links and masses kept) and, with ``repair_inertia``, impossible inertias repaired."""
    import warnings
    import xml.etree.ElementTree as ET

    from taskstack.errors import ModelRepairWarning
    from taskstack.urdf import read_urdf_text, write_variant

    root = ET.fromstring(read_urdf_text(file, label))
    elements = {j.get("name"): j for j in root.findall("joint")}
    unknown = [j for j in joints if j not in elements]
    if unknown:
        raise UnknownNameError(
            "joint", unknown[0], sorted(n for n in elements if n), "in fixed_joints"
        )
    for name in joints:
        joint = elements[name]
        joint.set("type", "fixed")
        for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
            for element in joint.findall(tag):
                joint.remove(element)
    repairs = _repair_inertias(root) if repair_inertia else []
    if repairs:
        warnings.warn(
            f"{file.name}: inertia tensors repaired (every backend loads the repaired copy): "
            + "; ".join(repairs),
            ModelRepairWarning,
            stacklevel=3,
        )
    return write_variant(file.stem, file, root, package_dirs)


#: A repaired tensor's largest principal moment is this much below the sum of the others.
_REPAIR_MARGIN = 1e-9


def _repair_inertias(root: Element) -> list[str]:
    """Raise the two smaller principal moments of every ``<inertia>`` that breaks the triangle
    inequality so that their sum exceeds the largest by a relative 1e-9 (in place); one line per
    repair."""
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    repairs = []
    for link in root.findall("link"):
        inertia = link.find("inertial/inertia")
        if inertia is None:
            continue
        try:
            v = {k: float(inertia.get(k, "0")) for k in keys}
        except ValueError:
            continue  # not numbers: Pinocchio's reading of the copy names them
        if not all(np.isfinite(list(v.values()))):
            continue
        tensor = np.array(
            [[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
             [v["ixz"], v["iyz"], v["izz"]]]
        )  # fmt: skip
        moments, axes = np.linalg.eigh(tensor)
        largest = float(moments[2])
        if largest <= 0.0 or moments[0] < -1e-9 * largest:
            continue  # zero, or not positive semi-definite: taskstack.robot_model refuses it
        moments = np.maximum(moments, 0.0)  # round-off below 0
        if moments[0] + moments[1] >= largest:
            continue
        repaired = moments.copy()
        if moments[0] + moments[1] > 0.0:
            factor = largest * (1.0 + _REPAIR_MARGIN) / (moments[0] + moments[1])
            repaired[:2] *= factor
            change = f"the two smaller × {factor:.6g}"
        else:  # a rod: the two smaller become half the largest each
            repaired[:2] = 0.5 * largest * (1.0 + _REPAIR_MARGIN)
            change = "the two smaller set to half the largest"
        fixed = axes @ np.diag(repaired) @ axes.T
        for key, (i, j) in zip(keys, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)), strict=True):
            inertia.set(key, repr(float(fixed[i, j])))
        repairs.append(
            f"link {link.get('name')!r}: principal moments {moments[0]:.6g}, {moments[1]:.6g}, "
            f"{moments[2]:.6g} kg·m² → {change}"
        )
    return repairs


def _checked_home(home_q: ArrayLike, info: ModelInfo, file: Path) -> np.ndarray:
    """``home_q`` as finite angles (n,) inside the joint limits of ``info``; TaskError else."""
    joints = info.joint_names
    try:
        home = np.array(home_q, dtype=float)
    except (TypeError, ValueError):
        home = np.full(1, np.nan) if np.ndim(home_q) else np.array(np.nan)
    if home.shape != (len(joints),) or not np.all(np.isfinite(home)):
        raise TaskError(
            f"home_q must be {len(joints)} finite numbers (rad, m) for the joints "
            f"{list(joints)} of {file.name}, got {home_q!r}"
        )
    for name, value, lower, upper in zip(
        joints, home, info.position_lower, info.position_upper, strict=True
    ):
        if not lower <= value <= upper:
            raise TaskError(
                f"home_q[{name!r}] = {value:g} is outside the joint's limits "
                f"[{lower:g}, {upper:g}] in {file.name}"
            )
    return home


def _names(what: str, value: str | Iterable[str]) -> tuple[str, ...]:
    """A sequence of names (a single string is one name); TaskError for anything else."""
    if isinstance(value, str):
        return (value,)
    try:
        names = tuple(value)
    except TypeError:
        raise TaskError(f"{what} must be a sequence of joint names, got {value!r}") from None
    if not all(isinstance(n, str) for n in names):
        raise TaskError(f"{what} must be a sequence of joint names, got {value!r}")
    return names


def _paths(
    value: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
) -> tuple[Path, ...]:
    """Directories: one path, or a sequence of them."""
    if isinstance(value, (str, os.PathLike)):
        return (Path(value).expanduser(),)
    return tuple(Path(p).expanduser() for p in value)


#: Link names that say "end effector", by preference (matched as words or word parts).
TOOL_NAMES = ("tcp", "tool", "grasp", "end_effector", "eef", "ee", "flange", "attachment")


def _last_frame(rigid: RobotModel) -> str:
    """The default tool frame: the deepest link whose name says it is one (:data:`TOOL_NAMES`,
    in that order of preference); else, from the child of the last movable joint down through
    fixed joints, the last link before the tree branches (a gripper's base, not a finger)."""
    depth: dict[str, int] = {}
    for link in rigid.links:  # depth first: parents come first
        depth[link.name] = depth[link.parent] + 1 if link.parent else 0
    for word in TOOL_NAMES:
        pattern = re.compile(rf"(^|[^a-z]){word}", re.IGNORECASE)  # a word that starts so
        matches = [name for name in depth if pattern.search(name) and name != rigid.root]
        if matches:
            return max(matches, key=lambda name: depth[name])
    fixed_children: dict[str, list[str]] = {}
    for link in rigid.links:
        if link.parent and not link.movable:
            fixed_children.setdefault(link.parent, []).append(link.name)
    last = rigid.info.joint_names[-1]
    name = next(link.name for link in rigid.links if link.joint == last)
    while len(fixed_children.get(name, ())) == 1:
        name = fixed_children[name][0]
    return name


def names() -> list[str]:
    """Names of the registered robots."""
    from taskstack.plugins import registry

    return sorted(registry().robots)
