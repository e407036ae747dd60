"""The robot's model, read once by Pinocchio at set-up: its ModelInfo and what set-up needs of it.

Pinocchio's model is the only model of a robot in taskstack. Every backend, the robot loader and
the fault injector ask :func:`robot_model` for the facts they need (the joints in the order of q,
their limits, the frames and the links they move with, each link's own mass, the joint that leads
to it), and no part of taskstack reads the kinematics or the inertias of a URDF itself.

* **Order of q**: Pinocchio's (depth first from the root link; urdfdom visits a link's children
  in the order of their joints' names). The simulators map their joints to it by name.
* **Frames**: every Pinocchio frame, first of a name wins (a link and a joint may share one);
  each moves with a link: a link's frame with itself, a joint's frame with its child link (URDF
  defines the child link's frame by the joint's origin), ``universe`` with the root link.
* **A link's own inertia**: Pinocchio adds a link on a fixed joint to its parent joint's inertia
  and keeps its own in its frame (``Frame.inertia``); a link's own is then its joint's inertia
  minus those of the links fixed to it.

Checks, each a :class:`~taskstack.errors.TaskError` naming the file and what is wrong: the file
must be a URDF Pinocchio reads (urdfdom's own diagnostics are quoted: malformed XML, not a tree,
an unknown joint type, a revolute joint without ``<limit>``, ...); every joint has one degree of
freedom (revolute, continuous, prismatic; a floating or planar joint is named) about an axis that
is not zero; no ``<mimic>``
(each simulator would couple it its own way); every movable joint moves some mass; every link's
mass is ≥ 0 and its inertia one a body can have (positive semi-definite, each principal moment at
most the sum of the other two).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import TypeVar

import numpy as np
import pinocchio as pin

from taskstack._fd import captured
from taskstack.dynamics import ModelInfo
from taskstack.errors import TaskError, UnknownNameError

#: Relative slack of the inertia checks (round-off of inertias written with few digits).
INERTIA_RTOL = 1e-6

_T = TypeVar("_T")
#: Below this, relative to its joint's whole inertia, a link's own mass or moment is round-off of
#: the subtraction that gives it (zero).
ROUND_OFF = 1e-12
#: The URDF types of Pinocchio's joints with more than one degree of freedom.
_URDF_TYPE = {"JointModelFreeFlyer": "floating", "JointModelPlanar": "planar"}


@dataclass(frozen=True)
class LinkFacts:
    """One link of the robot, as Pinocchio holds it.

    Attributes:
        name: the link name.
        parent: its parent link ("" for the root link).
        joint: the joint that leads to it, movable or fixed ("" for the root link).
        movable: whether that joint is movable.
        mass: its own mass, kg (0 without an ``<inertial>``).
        has_inertia: whether its own rotational inertia is not zero.
    """

    name: str
    parent: str
    joint: str
    movable: bool
    mass: float
    has_inertia: bool


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A robot's model as Pinocchio reads it from one URDF file.

    Attributes:
        path: the file (absolute).
        name: its ``<robot name>``.
        info: the ModelInfo tasks bind against (joint order and limits, frame names).
        pinocchio: Pinocchio's model (a fixed base; continuous joints as (cos θ, sin θ)), shared
            by every user of this file's RobotModel: do not change it (copy it: ``pin.Model(m)``).
        pinocchio_frames: per ModelInfo frame, its Pinocchio frame id.
        frame_links: ModelInfo frame → the link it moves with (module docstring).
        links: every link, depth first (Pinocchio's order).
        continuous: per joint of q, whether it is continuous (n,).
    """

    path: Path
    name: str
    info: ModelInfo
    pinocchio: pin.Model
    pinocchio_frames: tuple[int, ...]
    frame_links: Mapping[str, str]
    links: tuple[LinkFacts, ...]
    continuous: tuple[bool, ...]

    @property
    def root(self) -> str:
        """The root link (fixed to the world)."""
        return self.links[0].name

    @property
    def link_names(self) -> tuple[str, ...]:
        """The links' names, depth first."""
        return tuple(link.name for link in self.links)

    def model_info(self, name: str) -> ModelInfo:
        """``info`` under the robot name ``name`` (a description's, not the URDF's)."""
        return self.info if name == self.info.name else dataclasses.replace(self.info, name=name)

    def link(self, name: str) -> LinkFacts:
        """The link called ``name``; UnknownNameError listing the links if there is none."""
        for link in self.links:
            if link.name == name:
                return link
        raise UnknownNameError("link", name, self.link_names)


def robot_model(path: str | os.PathLike[str], label: str = "") -> RobotModel:
    """The model of the URDF file at ``path``, read by Pinocchio once per file version (cached
    by path, size and modification time) and checked as the module docstring says.

    Args:
        path: the URDF file.
        label: what error messages start with, e.g. ``"robot 'ur5'"``.
    """
    file = Path(path).expanduser().absolute()
    try:
        stat = file.stat()
    except OSError as exc:
        raise TaskError(f"{_prefix(label)}cannot read the URDF {file}: {exc.strerror}") from None
    try:
        return _cached(file, stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns, stat.st_ino)
    except TaskError as exc:  # the file's faults, told with the caller's label
        raise TaskError(f"{_prefix(label)}{exc}") from None


@lru_cache(maxsize=64)
def _cached(file: Path, *version: int) -> RobotModel:
    del version  # the cache key (size, times, inode): a file rewritten is read again
    where = str(file)
    try:
        model = _quoting_stderr(lambda: pin.buildModelFromUrdf(str(file), mimic=True))
    except _ReadError as exc:
        hint = _mimic_hint(file) if "mimic" in str(exc) else ""
        raise TaskError(f"{where}: Pinocchio cannot read it as a URDF: {exc}{hint}") from None
    _check_joints(model, where)
    links = _links(model, where)
    _check_every_joint_moves_mass(model, links, where)
    names: list[str] = []
    frame_ids: list[int] = []
    for fid, frame in enumerate(model.frames):
        if frame.name not in names:
            names.append(frame.name)
            frame_ids.append(fid)
    continuous = tuple(model.joints[j].nq == 2 for j in range(1, model.njoints))
    index_q = np.array([model.joints[j].idx_q for j in range(1, model.njoints)], dtype=int)

    def limit(values: np.ndarray, default: float) -> np.ndarray:
        out = np.array(values, dtype=float)
        out[~np.isfinite(out) | (np.abs(out) >= 1e300)] = default  # Pinocchio's "no bound"
        return out

    lower = limit(np.array(model.lowerPositionLimit)[index_q], -np.inf)
    upper = limit(np.array(model.upperPositionLimit)[index_q], np.inf)
    lower[list(continuous)], upper[list(continuous)] = -np.inf, np.inf
    info = ModelInfo(
        name=model.name,
        joint_names=tuple(model.names[j] for j in range(1, model.njoints)),
        frame_names=tuple(names),
        position_lower=lower,
        position_upper=upper,
        velocity_limit=limit(model.velocityLimit, np.inf),
        effort_limit=limit(model.effortLimit, np.inf),
    )
    return RobotModel(
        path=file,
        name=model.name,
        info=info,
        pinocchio=model,
        pinocchio_frames=tuple(frame_ids),
        frame_links=MappingProxyType(_frame_links(model, names, frame_ids)),
        links=links,
        continuous=continuous,
    )


class _ReadError(Exception):
    pass


def _quoting_stderr(call: Callable[[], _T]) -> _T:
    """``call()``, with what C++ writes to the standard error meanwhile captured: quoted in a
    _ReadError if it raises or if urdfdom reported an error there (it says what is wrong; a
    ``<inertial>`` it cannot parse it drops, and Pinocchio builds the link without mass),
    written through if neither."""
    failure: BaseException | None = None
    with captured(2) as stderr:
        try:
            result = call()
        except (ValueError, RuntimeError) as exc:
            failure = exc
    text = stderr.text
    lines = [line.strip() for line in text.splitlines() if line.strip().startswith("Error:")]
    if failure is None and not lines:
        if text and sys.stderr is not None:
            sys.stderr.write(text)
        return result
    reasons = [line.removeprefix("Error:").strip() for line in lines]
    generic = {"joint xml is not initialized correctly", "link xml is not initialized correctly"}
    told = [r for r in reasons if r not in generic] or reasons or [str(failure)]
    raise _ReadError("; ".join(dict.fromkeys(told)))


def _mimic_hint(file: Path) -> str:
    """Where Pinocchio cannot couple a ``<mimic>`` joint (its mimicked joint later in its
    order), the joints to fix: the message is all this scan of the file is for."""
    import xml.etree.ElementTree as ET

    try:
        joints = ET.parse(file).getroot().findall("joint")
    except (ET.ParseError, OSError):
        return ""
    mimic = [j.get("name", "") for j in joints if j.find("mimic") is not None]
    return f"; joints with a <mimic>: load the robot with fixed_joints={mimic!r}" if mimic else ""


def _check_joints(model: pin.Model, where: str) -> None:
    pairs = [
        (model.names[a], model.names[b])
        for a, b in zip(model.mimicking_joints, model.mimicked_joints, strict=True)
    ]
    if pairs:
        mimic, mimicked = pairs[0]
        fixed = list(dict.fromkeys(name for pair in pairs for name in pair))
        raise TaskError(
            f"{where}: joint {mimic!r} mimics joint {mimicked!r}; taskstack drives independent "
            "joints only (Pinocchio and the simulators would each couple it their own way, or "
            f"not): load the robot with fixed_joints={fixed!r} (a gripper's fingers), or remove "
            "the <mimic>"
        )
    multi = [
        f"{model.names[j]} ({_URDF_TYPE.get(model.joints[j].shortname(), model.joints[j].shortname())})"
        for j in range(1, model.njoints)
        if model.joints[j].nv != 1 or model.joints[j].nq not in (1, 2)
    ]
    if multi:
        raise TaskError(
            f"{where}: taskstack supports fixed-base arms with one-DOF joints (revolute, "
            "continuous, prismatic) and fixed joints, one entry of q per movable joint; "
            f"unsupported joints: {', '.join(multi)}"
        )
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        data = model.joints[j].createData()
        model.joints[j].calc(data, q)
        motion = np.asarray(data.S).ravel()
        if not np.all(np.isfinite(motion)) or not np.any(motion):
            raise TaskError(
                f"{where}: joint {model.names[j]!r} has a zero <axis>; an axis is three finite "
                "numbers, not all zero"
            )


def _links(model: pin.Model, where: str) -> tuple[LinkFacts, ...]:
    """Every link (BODY frame) with its own inertia, checked."""
    frames = model.frames
    bodies = [fid for fid, frame in enumerate(frames) if frame.type == pin.FrameType.BODY]
    fixed_by_joint: dict[int, list[int]] = {}  # the fixed joints' frames: their links' inertia
    for fid in bodies:
        via = frames[fid].parentFrame
        if via != 0 and frames[via].type == pin.FrameType.FIXED_JOINT:
            fixed_by_joint.setdefault(frames[fid].parentJoint, []).append(via)
    out = []
    for fid in bodies:
        frame = frames[fid]
        via = frames[frame.parentFrame]
        composite = model.inertias[frame.parentJoint]
        if frame.parentFrame == 0 or via.type == pin.FrameType.JOINT:
            # the root link, on the universe, or a link on a movable joint: the joint's inertia
            # less that of the links fixed to it (6 × 6 matrices: the difference may be massless)
            root = frame.parentFrame == 0
            parent_name = "" if root else frames[via.parentFrame].name
            joint, movable = ("", False) if root else (via.name, True)
            matrix = np.array(composite.matrix())
            for other in fixed_by_joint.get(frame.parentJoint, ()):
                matrix -= np.array(frames[other].placement.act(frames[other].inertia).matrix())
            matrix = _moved(matrix, frame.placement)
        else:  # on a fixed joint: its inertia is kept in the joint's frame, = the link's frame
            parent_name, joint, movable = frames[via.parentFrame].name, via.name, False
            matrix = np.array(via.inertia.matrix())
            composite = via.inertia  # nothing subtracted: no round-off beyond its own
        scale = (
            max(float(composite.mass), 1e-300),
            max(float(np.abs(np.array(composite.inertia)).max()), 1e-300),
        )
        mass, has_inertia = _checked_inertia(matrix, frame.name, scale, where)
        out.append(LinkFacts(frame.name, parent_name, joint, movable, mass, has_inertia))
    return tuple(out)


def _moved(matrix: np.ndarray, placement: pin.SE3) -> np.ndarray:
    """A spatial inertia matrix (6, 6) expressed in the joint's frame, in the frame at
    ``placement`` in it (the link's frame)."""
    adjoint = np.array(placement.toActionMatrix())  # motions: frame → joint
    return adjoint.T @ matrix @ adjoint


def _checked_inertia(
    matrix: np.ndarray, link: str, scale: tuple[float, float], where: str
) -> tuple[float, bool]:
    """A link's own mass ≥ 0 and rotational inertia a body can have (from its spatial inertia
    matrix (6, 6) in its frame), else TaskError naming it; what is below round-off of the
    subtraction (relative to ``scale``, its joint's whole mass, kg, and largest moment, kg·m²)
    is zero (ROUND_OFF); the inertia checks have a relative slack of INERTIA_RTOL (inertias
    written with few digits). Returns its mass and whether it has a rotational inertia."""
    mass = float(matrix[0, 0])
    if not np.all(np.isfinite(matrix)):
        raise TaskError(f"{where}: link {link!r} has a mass or an inertia that is not finite")
    if mass < -ROUND_OFF * scale[0]:
        raise TaskError(f"{where}: link {link!r} has mass {mass:g} kg; a mass is >= 0")
    mass = mass if mass > ROUND_OFF * scale[0] else 0.0
    moment = matrix[3:, :3]  # m [c]×
    lever = np.array([moment[2, 1], moment[0, 2], moment[1, 0]])
    tensor = matrix[3:, 3:]  # about the frame's origin
    if mass > 0.0:
        c = lever / mass
        cross = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
        tensor = tensor + mass * cross @ cross  # about the centre of mass
    moments = np.linalg.eigvalsh(0.5 * (tensor + tensor.T))
    slack = max(INERTIA_RTOL * float(np.abs(moments).max()), ROUND_OFF * scale[1])
    a, b, c3 = (float(m) for m in moments)
    if a < -slack or a + b < c3 - slack:
        positive = a >= -slack
        problem = (
            "breaks the triangle inequality (a principal moment exceeds the sum of the others)"
            if positive
            else "is not positive semi-definite"
        )
        hint = (
            "; load the robot with repair_inertia=True to raise the two smaller moments to match "
            "(a copy every backend loads)"
            if positive
            else ""
        )
        raise TaskError(
            f"{where}: link {link!r} has principal moments of inertia {a:.6g}, {b:.6g}, "
            f"{c3:.6g} kg·m², which {problem}: no body has that inertia{hint}"
        )
    return mass, bool(c3 > slack)


def _check_every_joint_moves_mass(
    model: pin.Model, links: tuple[LinkFacts, ...], where: str
) -> None:
    """TaskError naming the joint if a movable joint moves nothing (no mass, no inertia beyond
    it): its row of the mass matrix is zero, and no backend could simulate or control it
    (Pinocchio's A singular, MuJoCo refusing the body, PyBullet inventing 1 kg)."""
    data = model.createData()
    pin.crba(model, data, pin.neutral(model))
    for j in range(1, model.njoints):
        composite = data.Ycrb[j]
        if composite.mass == 0.0 and not np.any(np.array(composite.inertia)):
            beyond = _beyond(links, model.names[j])
            raise TaskError(
                f"{where}: joint {model.names[j]!r} moves no mass: no link beyond it "
                f"({', '.join(beyond)}) has an <inertial> with a mass or an inertia, so its row "
                "of the mass matrix is zero; give its child link an <inertial>, or make the "
                "joint fixed"
            )


def _beyond(links: tuple[LinkFacts, ...], joint: str) -> list[str]:
    """The links a joint moves: its child and every link below it."""
    start = [link.name for link in links if link.joint == joint]
    out, pending = [], list(start)
    while pending:
        name = pending.pop()
        out.append(name)
        pending.extend(link.name for link in links if link.parent == name)
    return out


def _frame_links(model: pin.Model, names: list[str], frame_ids: list[int]) -> dict[str, str]:
    frames = model.frames
    child_of: dict[int, str] = {}
    root = ""
    for frame in frames:
        if frame.type == pin.FrameType.BODY:
            child_of.setdefault(frame.parentFrame, frame.name)
            if not root:
                root = frame.name
    out = {}
    for name, fid in zip(names, frame_ids, strict=True):
        frame = frames[fid]
        if fid == 0:
            out[name] = root
        elif frame.type == pin.FrameType.BODY:
            out[name] = frame.name
        else:
            out[name] = child_of.get(fid, frames[frame.parentFrame].name)
    return out


def _prefix(label: str) -> str:
    return f"{label}: " if label else ""
