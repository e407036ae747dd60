"""A URDF reader that needs no physics engine: links, joints, the order of q, mesh files.

Every backend reads the robot's URDF with its own engine; this module is the one place where
taskstack itself reads it (standard library ``xml.etree`` only), for what the engines do not agree
on or do not expose:

* the movable joints in **Pinocchio's order**, which is the order of q everywhere in taskstack:
  depth first from the root link, the children of a link visited in the order of their joints'
  *names* (urdfdom keeps a robot's joints in a name-sorted ``std::map`` and builds each link's child
  list from it), not in file order (MuJoCo and PyBullet use file order);
* which links have an ``<inertial>`` (URDF says: none means no mass; PyBullet invents 1 kg);
* joint types, axes and limits, read as urdfdom reads them (taskstack drives fixed-base arms with
  revolute and prismatic joints: one entry of q per movable joint);
* mesh filenames resolved to files: ``package://pkg/rest`` against the robot's package directories
  (the first ``dir/pkg/rest`` that exists, as Pinocchio resolves it), ``file://`` URIs, paths
  relative to the URDF's folder and absolute paths.

Errors are :class:`~taskstack.errors.TaskError` naming the file and what is wrong with it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

from taskstack.errors import TaskError

__all__ = [
    "JOINT_TYPES",
    "MOVABLE_TYPES",
    "UNSUPPORTED_TYPES",
    "UrdfJoint",
    "UrdfLink",
    "UrdfTree",
    "parse_urdf",
    "read_urdf",
    "read_urdf_text",
    "resolve_mesh",
    "write_variant",
]

#: The movable joint types taskstack supports: one degree of freedom, one entry of q (a continuous
#: joint's angle, unbounded; Pinocchio's (cos, sin) stays inside its backend).
MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
#: Every joint type of the URDF specification.
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
#: Valid URDF joint types that taskstack does not support: floating and planar joints have several
#: degrees of freedom (taskstack drives fixed-base arms).
UNSUPPORTED_TYPES = ("floating", "planar")


@dataclass(frozen=True)
class UrdfLink:
    """One URDF link.

    Attributes:
        name: the link name.
        has_inertial: whether it has an ``<inertial>`` element (without one its mass is zero).
        mass: its mass, kg (0 without an ``<inertial>``).
        has_inertia: whether its inertia tensor is not zero.
    """

    name: str
    has_inertial: bool
    mass: float = 0.0
    has_inertia: bool = False


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint.

    Attributes:
        name, type: as in the URDF (``revolute``, ``prismatic`` or ``fixed``, the types taskstack
            supports).
        parent, child: link names.
        axis: the ``<axis xyz>`` of a movable joint, in the joint frame, as written (default
            (1, 0, 0), as urdfdom); (1, 0, 0) for other joints, which have no axis.
        lower, upper: position limits, rad (m for prismatic); ±inf for fixed joints and for
            bounds of 1e300 or more (as Pinocchio reports them).
        effort: N·m (N); velocity: rad/s (m/s); inf when the URDF gives none.
    """

    name: str
    type: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float

    @property
    def movable(self) -> bool:
        """Whether the joint has one degree of freedom (revolute, continuous or prismatic)."""
        return self.type in MOVABLE_TYPES


@dataclass(frozen=True)
class UrdfTree:
    """The kinematic tree of a URDF, in Pinocchio's depth-first order.

    Attributes:
        name: the ``<robot name>``.
        path: the file it was read from (absolute).
        root: the root link (fixed to the world).
        links: every link, depth first.
        joints: every joint, depth first (the joint leading to a link comes right before it).
        movable: the one-DOF joints, in the order of q.
    """

    name: str
    path: Path
    root: str
    links: tuple[UrdfLink, ...]
    joints: tuple[UrdfJoint, ...]
    movable: tuple[UrdfJoint, ...]

    @property
    def link_names(self) -> tuple[str, ...]:
        """Names of the links, depth first."""
        return tuple(link.name for link in self.links)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the movable joints, in the order of q."""
        return tuple(j.name for j in self.movable)

    def link(self, name: str) -> UrdfLink:
        """The link called ``name``; TaskError listing the links if there is none."""
        for link in self.links:
            if link.name == name:
                return link
        raise TaskError(f"{self.path}: no link {name!r}; links: {', '.join(self.link_names)}")

    def frames(self) -> dict[str, str]:
        """Frame name → the link whose origin and axes it has, Pinocchio's frame names and order.

        ``universe`` is the world; a URDF joint's frame is its child link's frame (URDF defines the
        child link frame by the joint origin). Where a link and a joint share a name, the first wins.
        """
        by_child = {j.child: j.name for j in self.joints}
        frames = {"universe": self.root}  # the root link is fixed to the world
        for link in self.link_names:
            if link in by_child:
                frames.setdefault(by_child[link], link)
            frames.setdefault(link, link)
        return frames


def read_urdf_text(path: Path, label: str = "") -> str:
    """The text of the URDF file ``path``; TaskError naming the file if it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise TaskError(f"{_prefix(label)}cannot read the URDF {path}: {reason}") from None


def read_urdf(path: Path, label: str = "") -> UrdfTree:
    """The kinematic tree of the URDF file at ``path`` (see :func:`parse_urdf`).

    Args:
        path: the URDF file.
        label: what the messages of errors start with, e.g. ``"robot 'ur5'"``.
    """
    return parse_urdf(read_urdf_text(path, label), path, label)


def parse_urdf(text: str, path: Path, label: str = "") -> UrdfTree:
    """The kinematic tree of the URDF ``text``, read from (or meant for) the file ``path``.

    Raises TaskError, naming ``path``, if the text is not well-formed XML, not a ``<robot>``, not a
    tree (a link with two parent joints, no single root link, links not connected to the root), has
    joints of an unknown type, joints between links that do not exist, non-numeric limits or axes,
    or joints taskstack does not support (:data:`UNSUPPORTED_TYPES`).
    """
    path = Path(path).absolute()
    where = f"{_prefix(label)}{path}"
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise TaskError(f"{where} is not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise TaskError(f"{where} is not a URDF (root element <{root.tag}>, not <robot>)")
    links: dict[str, UrdfLink] = {}
    for element in root.findall("link"):
        name = element.get("name", "")
        if not name or name in links:
            problem = "a <link> without a name" if not name else f"two links named {name!r}"
            raise TaskError(f"{where} has {problem}; every link needs a unique name")
        inertial = element.find("inertial")
        mass, inertia = (0.0, False) if inertial is None else _check_inertial(inertial, name, where)
        links[name] = UrdfLink(name, inertial is not None, mass, inertia)
    joints: list[UrdfJoint] = []
    names: set[str] = set()
    for element in root.findall("joint"):
        joint = _parse_joint(element, links, where)
        if joint.name in names:
            raise TaskError(f"{where} has two joints named {joint.name!r}; joint names are unique")
        names.add(joint.name)
        joints.append(joint)

    children: dict[str, list[UrdfJoint]] = {link: [] for link in links}
    parent_of: dict[str, str] = {}
    for joint in joints:
        if joint.child in parent_of:
            raise TaskError(
                f"{where}: link {joint.child!r} is the child of two joints "
                f"({parent_of[joint.child]!r} and {joint.name!r}); a URDF must be a tree"
            )
        parent_of[joint.child] = joint.name
        children[joint.parent].append(joint)
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        raise TaskError(
            f"{where}: a URDF needs exactly one root link (a link that is no joint's child), "
            f"found {roots}"
        )
    order_links: list[UrdfLink] = []
    order_joints: list[UrdfJoint] = []
    stack: list[tuple[str, UrdfJoint | None]] = [(roots[0], None)]
    while stack:
        link, via = stack.pop()
        if via is not None:
            order_joints.append(via)
        order_links.append(links[link])
        # urdfdom sorts joints by name (std::map): visit the children in that order, depth first
        for joint in sorted(children[link], key=lambda j: j.name, reverse=True):
            stack.append((joint.child, joint))
    if len(order_links) != len(links):  # a cycle among the links that are not the root
        unreachable = sorted(set(links) - {link.name for link in order_links})
        raise TaskError(f"{where}: links not connected to the root {roots[0]!r}: {unreachable}")
    unsupported = [f"{j.name} ({j.type})" for j in order_joints if j.type in UNSUPPORTED_TYPES]
    if unsupported:
        raise TaskError(
            f"{where}: taskstack supports fixed-base arms with one-DOF joints "
            f"({', '.join(MOVABLE_TYPES)}) and fixed joints, one entry of q per movable joint; "
            f"unsupported joints: {', '.join(unsupported)}"
        )
    movable = tuple(j for j in order_joints if j.movable)
    _check_every_joint_moves_mass(movable, children, links, where)
    return UrdfTree(
        root.get("name", ""), path, roots[0], tuple(order_links), tuple(order_joints), movable
    )


def _check_every_joint_moves_mass(
    movable: Iterable[UrdfJoint],
    children: dict[str, list[UrdfJoint]],
    links: dict[str, UrdfLink],
    where: str,
) -> None:
    """TaskError naming the joint if a movable joint moves nothing (every link beyond it without
    mass and inertia): its column of the mass matrix would be zero, and no backend could simulate
    or control it (Pinocchio's A singular, MuJoCo refusing the body, PyBullet inventing 1 kg). (A
    point mass on the joint's axis also gives a zero column; that shows at the first tick.)"""
    for joint in movable:
        beyond, pending = [], [joint.child]
        while pending:
            link = pending.pop()
            beyond.append(link)
            pending.extend(j.child for j in children[link])
        if not any(links[link].mass > 0.0 or links[link].has_inertia for link in beyond):
            raise TaskError(
                f"{where}: joint {joint.name!r} moves no mass: no link beyond it "
                f"({', '.join(beyond)}) has an <inertial> with a mass or an inertia, so its row of "
                "the mass matrix is zero; give its child link an <inertial>, or make the joint "
                "fixed"
            )


def resolve_mesh(
    filename: str, urdf_path: Path, package_dirs: Iterable[Path] = (), label: str = ""
) -> Path:
    """The absolute path of the existing mesh file that a URDF ``<mesh filename>`` names.

    * ``package://pkg/rest``: the first ``dir/pkg/rest`` that exists, ``dir`` in ``package_dirs``
      (``RobotDescription.package_dirs``), in order;
    * ``file:///abs/path`` (percent-escapes decoded) and absolute paths: as they are;
    * any other path: relative to the folder of the URDF ``urdf_path``.

    Raises TaskError naming the URDF, the mesh and the places looked at, if no file exists there.
    """
    urdf_path = Path(urdf_path).absolute()
    if filename.startswith("package://"):
        relative = filename[len("package://") :]
        candidates = [Path(directory) / relative for directory in package_dirs]
        if not candidates:
            raise TaskError(
                f"{_prefix(label)}mesh {filename!r} of {urdf_path} not found: no package "
                "directories to resolve package:// against (RobotDescription.package_dirs)"
            )
    else:
        if filename.startswith("file://"):
            filename = unquote(filename[len("file://") :])
        path = Path(filename)
        candidates = [path if path.is_absolute() else urdf_path.parent / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    raise TaskError(
        f"{_prefix(label)}mesh {filename!r} of {urdf_path} not found; looked at "
        f"{', '.join(str(c) for c in candidates)}"
    )


def write_variant(
    robot_name: str, urdf_path: Path, root: ET.Element, package_dirs: Iterable[Path] = ()
) -> Path:
    """Write the edited URDF ``root`` of the file ``urdf_path`` as a copy every backend loads the
    same way, and return its path: mesh filenames made absolute (the copy lives elsewhere), in a
    per-user folder of the temporary directory, named by a hash of its text (rewritten
    atomically when absent or not what it should be)."""
    import hashlib
    import os
    import tempfile

    dirs = tuple(package_dirs)
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename:  # package:// too: not every simulator is given the package folders
            mesh.set("filename", str(resolve_mesh(filename, urdf_path, dirs)))
    text = ET.tostring(root, encoding="unicode")
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
    user = os.getuid() if hasattr(os, "getuid") else "user"
    folder = Path(tempfile.gettempdir()) / f"taskstack-robots-{user}"
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in robot_name) or "robot"
    path = folder / f"{safe}-{digest}.urdf"
    try:
        current = path.read_text(encoding="utf-8") if path.is_file() else None
    except (OSError, UnicodeDecodeError):
        current = None
    if current != text:
        handle, partial = tempfile.mkstemp(dir=folder, prefix=path.stem, suffix=".tmp")
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(partial, path)  # readers see the old file or the new one, never half
    return path


def _prefix(label: str) -> str:
    return f"{label}: " if label else ""


def _parse_joint(element: ET.Element, links: dict[str, UrdfLink], where: str) -> UrdfJoint:
    name, kind = element.get("name", ""), element.get("type", "")
    if not name:
        raise TaskError(f"{where} has a <joint> without a name; every joint needs a unique name")
    if kind not in JOINT_TYPES:
        raise TaskError(
            f"{where}: joint {name!r} has type {kind!r}; valid URDF types: {', '.join(JOINT_TYPES)}"
        )
    mimic = element.find("mimic")
    if mimic is not None and kind in MOVABLE_TYPES:
        raise TaskError(
            f"{where}: joint {name!r} mimics joint {mimic.get('joint', '')!r}; taskstack drives "
            "independent joints only (Pinocchio and the simulators would each couple it their "
            f"own way, or not): load the robot with fixed_joints=[{name!r}, ...] (a gripper's "
            "fingers), or remove the <mimic>"
        )
    parent_el, child_el = element.find("parent"), element.find("child")
    parent = "" if parent_el is None else parent_el.get("link", "")
    child = "" if child_el is None else child_el.get("link", "")
    for role, link in (("parent", parent), ("child", child)):
        if link not in links:
            raise TaskError(
                f"{where}: joint {name!r} has {role} link {link!r}, which is not a link; "
                f"links: {', '.join(links)}"
            )
    axis = (1.0, 0.0, 0.0)
    axis_el = element.find("axis")
    if axis_el is not None and kind in MOVABLE_TYPES:
        axis = _axis(axis_el.get("xyz", "1 0 0"), name, where)
    limit = element.find("limit")
    lower, upper, effort, velocity = -math.inf, math.inf, math.inf, math.inf
    if kind in ("revolute", "prismatic") and limit is None:
        raise TaskError(
            f"{where}: joint {name!r} ({kind}) has no <limit>; a URDF {kind} joint needs one "
            "(lower, upper, effort, velocity), or make it continuous"
        )
    if kind in MOVABLE_TYPES and limit is not None:
        effort = _limit_value(limit, "effort", math.inf, name, where)
        velocity = _limit_value(limit, "velocity", math.inf, name, where)
        if kind != "continuous":  # a continuous joint has no position limits
            lower = _limit_value(limit, "lower", 0.0, name, where)  # urdfdom's defaults: 0
            upper = _limit_value(limit, "upper", 0.0, name, where)
    return UrdfJoint(name, kind, parent, child, axis, lower, upper, effort, velocity)


#: Relative slack of the inertia checks (round-off of inertias written with few digits).
INERTIA_RTOL = 1e-6


def _check_inertial(inertial: ET.Element, link: str, where: str) -> tuple[float, bool]:
    """A link's ``<inertial>``: a finite mass ≥ 0 and a finite inertia tensor that a body can
    have (positive semi-definite, each principal moment at most the sum of the other two); else
    TaskError naming the link. (Pinocchio accepts what it is given, MuJoCo refuses some of it and
    PyBullet simulates a negative mass: one rule, here, for every backend.)"""
    mass_el = inertial.find("mass")
    raw = "0" if mass_el is None else mass_el.get("value", "0")
    try:
        mass = float(raw)
    except ValueError:
        mass = math.nan
    if not math.isfinite(mass) or mass < 0.0:
        raise TaskError(
            f"{where}: link {link!r} has <mass value={raw!r}>; a mass is a finite number >= 0 (kg)"
        )
    inertia_el = inertial.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    raw_values = {k: "0" if inertia_el is None else inertia_el.get(k, "0") for k in keys}
    try:
        values = {k: float(v) for k, v in raw_values.items()}
    except ValueError:
        values = {k: math.nan for k in keys}
    shown = " ".join(f"{k}={v!r}" for k, v in raw_values.items())
    if not all(math.isfinite(v) for v in values.values()):
        raise TaskError(f"{where}: link {link!r} has <inertia {shown}>; not finite numbers")
    xx, xy, xz = values["ixx"], values["ixy"], values["ixz"]
    yy, yz, zz = values["iyy"], values["iyz"], values["izz"]
    # Eigenvalues of the symmetric 3×3 tensor (closed form): the principal moments.
    moments = _symmetric_eigenvalues(xx, yy, zz, xy, xz, yz)
    slack = INERTIA_RTOL * max(1e-12, max(abs(m) for m in moments))
    a, b, c = moments
    if a < -slack or a + b < c - slack:
        problem = (
            "is not positive semi-definite"
            if a < -slack
            else "breaks the triangle inequality (a principal moment exceeds the sum of the others)"
        )
        hint = (
            ""
            if a < -slack
            else "; load the robot with repair_inertia=True to raise the two "
            "smaller moments to match (a copy every backend loads)"
        )
        raise TaskError(
            f"{where}: link {link!r} has <inertia {shown}>, whose principal moments "
            f"{a:.6g}, {b:.6g}, {c:.6g} kg·m² {problem}: no body has that inertia{hint}"
        )
    return mass, any(v != 0.0 for v in values.values())


def _symmetric_eigenvalues(
    xx: float, yy: float, zz: float, xy: float, xz: float, yz: float
) -> tuple[float, float, float]:
    """Ascending eigenvalues of [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]] (trigonometric form)."""
    off = xy * xy + xz * xz + yz * yz
    if off == 0.0:
        ordered = sorted((xx, yy, zz))
        return ordered[0], ordered[1], ordered[2]
    mean = (xx + yy + zz) / 3.0
    p = math.sqrt(((xx - mean) ** 2 + (yy - mean) ** 2 + (zz - mean) ** 2 + 2.0 * off) / 6.0)
    bxx, byy, bzz = (xx - mean) / p, (yy - mean) / p, (zz - mean) / p
    bxy, bxz, byz = xy / p, xz / p, yz / p
    det = (
        bxx * (byy * bzz - byz * byz)
        - bxy * (bxy * bzz - byz * bxz)
        + bxz * (bxy * byz - byy * bxz)
    )
    phi = math.acos(max(-1.0, min(1.0, det / 2.0))) / 3.0
    largest = mean + 2.0 * p * math.cos(phi)
    smallest = mean + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    return smallest, 3.0 * mean - largest - smallest, largest


def _axis(text: str, joint: str, where: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values) or not any(values):
        raise TaskError(
            f"{where}: joint {joint!r} has <axis xyz={text!r}>; an axis is three finite numbers, "
            "not all zero"
        )
    return values[0], values[1], values[2]


def _limit_value(limit: ET.Element, key: str, default: float, joint: str, where: str) -> float:
    raw = limit.get(key)
    if raw is None:
        return default
    try:
        value = float(raw)
    except ValueError:
        raise TaskError(
            f"{where}: joint {joint!r} has <limit {key}={raw!r}>, not a number"
        ) from None
    if math.isnan(value):
        raise TaskError(f"{where}: joint {joint!r} has <limit {key}={raw!r}>, not a number")
    if abs(value) >= 1e300:  # how Pinocchio reports an absent bound
        return math.copysign(math.inf, value)
    return value
