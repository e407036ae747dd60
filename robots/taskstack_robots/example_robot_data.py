"""UR5 and Panda from the ``example-robot-data`` package, prepared once so every engine reads them.

``example-robot-data`` (pip) ships URDFs and meshes but no Python loader. Its URDFs are written for
ROS: ``package://`` mesh URIs, COLLADA (DAE) visual meshes, links without ``<inertial>``, joint
damping, a gripper. :func:`prepare_urdf` rewrites a source URDF into a *prepared* one that
Pinocchio, MuJoCo and PyBullet all load as is, with the same rigid-body dynamics:

* every mesh filename (``package://``, ``file://`` or relative) becomes the absolute path of an
  existing file (:func:`taskstack.urdf.resolve_mesh`, with the example-robot-data directories as
  package directories);
* a DAE visual (MuJoCo has no DAE decoder: fatal unless it discards visuals) is replaced by a copy
  of the link's first collision element when that is an STL mesh (its origin and geometry); a DAE
  visual of a link without an STL collision (the Panda fingers, whose collisions are boxes) is
  dropped;
* joints listed in ``fixed_joints`` become ``type="fixed"`` (their links, and masses, stay);
* every link gets an explicit ``<inertial>``: a link without one gets zero mass and zero inertia
  (what URDF means by a link without one, written out); masses, centres of mass and tensors are
  kept, but a full tensor is rewritten about its principal axes (diagonal tensor, rotated inertial
  frame), the same body:
  PyBullet would otherwise diagonalise it to 1e-6 of its trace (1e-10 off in the Panda's mass
  matrix). The root link is the exception, its inertial frame stays aligned with the link (see
  :func:`_complete_inertial`);
* every movable joint gets ``<dynamics damping="0" friction="0"/>`` (taskstack applies friction
  explicitly, never through the URDF) and a finite effort limit;

The prepared file carries no simulator settings (a ``<mujoco>`` element of the source is kept as it
is): each simulator backend sets its engine up itself, e.g. the MuJoCo backend forces its compiler
settings (:func:`taskstack_mujoco.model.mujoco_spec`) whatever the URDF says.

Cache. A prepared file is written once into the cache directory (``$XDG_CACHE_HOME/taskstack/robots``
or ``~/.cache/taskstack/robots``), atomically, under a name holding a hash of the source URDF, of
this module's source (the preparation code version), of the preparation options and of the
directory the meshes resolve to. Its second line holds the SHA-256 of the text after that line;
later calls reuse the file only if it matches (a truncated, edited or otherwise corrupted file is
regenerated). If the cache directory cannot be written, the file goes to a temporary directory of
this process instead (created by :func:`tempfile.mkdtemp`, removed at exit; one RuntimeWarning says
so and names ``XDG_CACHE_HOME``).

Older versions (``<name>-<other hash>.urdf``) are never deleted: the hash differs whenever another
installation (another virtual environment with a different taskstack or example-robot-data
version) shares the cache, and a running process of that installation may be about to read its
file, or read it again; a file's age does not tell. They are small (about 13 kB each) and appear
only when the source, the options or this code change; the whole directory can be removed at any
time (its files are regenerated on the next use).
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.metadata
import itertools
import math
import os
import re
import shutil
import site
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from taskstack.errors import MissingDependencyError, TaskError
from taskstack.robots import RobotDescription
from taskstack.urdf import resolve_mesh

__all__ = [
    "CODE_VERSION",
    "PANDA_FINGER_JOINTS",
    "cache_dir",
    "example_robot_data_dir",
    "panda",
    "prepare_urdf",
    "ur5",
]

#: Hash of this module's source: any change to the preparation code regenerates the prepared files.
CODE_VERSION = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]

#: The Panda gripper joints, made fixed so that the arm has exactly 7 DOF.
PANDA_FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")

_PIP_PACKAGE = "example-robot-data"
_XML_DECLARATION = b'<?xml version="1.0" encoding="utf-8"?>\n'
_DIGEST_LINE = (
    "<!-- taskstack_robots: sha256 of the text after this line {}; "
    "do not edit (a file that does not match is regenerated) -->\n"
)
_DIGEST = re.compile(
    rb"<!-- taskstack_robots: sha256 of the text after this line ([0-9a-f]{64}); [^\n]*-->\n"
)

# Manufacturer torque limits, N·m, used only where a source URDF lacks a finite effort limit (both
# shipped sources have them, equal to these figures). UR5 (CB3 datasheet): size-3 joints (base,
# shoulder, elbow) 150, size-1 wrist joints 28. Franka Emika Panda datasheet: joints 1-4 87, 5-7 12.
_UR5_EFFORT = {
    "shoulder_pan_joint": 150.0,
    "shoulder_lift_joint": 150.0,
    "elbow_joint": 150.0,
    "wrist_1_joint": 28.0,
    "wrist_2_joint": 28.0,
    "wrist_3_joint": 28.0,
}
_PANDA_EFFORT = {f"panda_joint{i}": (87.0 if i <= 4 else 12.0) for i in range(1, 8)}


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
                candidates.append(Path(dist.locate_file(file)).parent / "robots")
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


def cache_dir() -> Path:
    """Where prepared URDFs are cached: ``$XDG_CACHE_HOME/taskstack/robots`` (an absolute
    ``XDG_CACHE_HOME``), else ``~/.cache/taskstack/robots``."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "taskstack" / "robots"


def prepare_urdf(
    source: Path,
    name: str,
    *,
    fixed_joints: Iterable[str] = (),
    effort_limits: Mapping[str, float] | None = None,
    cache: Path | None = None,
) -> Path:
    """The prepared URDF of ``source`` (see the module docstring), written once and then reused.

    Args:
        source: the upstream URDF file.
        name: robot name, the prefix of the cached file name.
        fixed_joints: joints to turn into fixed joints (each must exist in ``source``).
        effort_limits: torque limits, N·m, by joint name, for movable joints whose source lacks a
            finite positive effort limit.
        cache: directory of the prepared files (created if needed); default :func:`cache_dir`.

    Returns:
        Absolute path of ``<cache>/<name>-<hash>.urdf``. When ``cache`` is not given and the
        default cache directory cannot be written, the file is in a temporary directory instead
        (see the module docstring); a ``cache`` given explicitly must be writable (TaskError
        otherwise), unless it already holds the intact file.
    """
    source = Path(source).resolve()
    try:
        content = source.read_bytes()
    except OSError as exc:
        raise TaskError(f"robot {name!r}: cannot read the source URDF {source}: {exc}") from None
    data_dir = example_robot_data_dir()
    fixed = tuple(sorted(set(fixed_joints)))
    efforts = dict(sorted((effort_limits or {}).items()))
    digest = hashlib.sha256()
    for part in (
        content,
        CODE_VERSION,
        repr(fixed),
        repr(efforts),
        str(source.parent),
        str(data_dir),
    ):
        digest.update(part if isinstance(part, bytes) else part.encode())
        digest.update(b"\0")
    directory = Path(cache) if cache is not None else cache_dir()
    filename = f"{name}-{digest.hexdigest()[:12]}.urdf"
    if _is_intact(directory / filename):
        return (directory / filename).resolve()

    data = _seal(_prepare(content, source, data_dir, name, fixed, efforts))
    try:
        return _write(directory / filename, data)
    except OSError as exc:
        if cache is not None:
            raise TaskError(
                f"robot {name!r}: cannot write the prepared URDF into {directory}: {exc}; "
                "pass a writable cache directory"
            ) from None
        cause = exc
    try:
        fallback = _temporary_cache(directory, cause)
        if _is_intact(fallback / filename):
            return (fallback / filename).resolve()
        return _write(fallback / filename, data)
    except OSError as exc:
        raise TaskError(
            f"robot {name!r}: cannot write the prepared URDF, neither into the cache directory "
            f"{directory} ({cause}) nor into a temporary directory under {tempfile.gettempdir()} "
            f"({exc}); set XDG_CACHE_HOME to a writable directory"
        ) from None


def _seal(text: str) -> bytes:
    """The bytes of a prepared file: XML declaration, digest line, ``text``."""
    body = text.encode("utf-8")
    digest = hashlib.sha256(body).hexdigest()
    return _XML_DECLARATION + _DIGEST_LINE.format(digest).encode("ascii") + body


def _is_intact(path: Path) -> bool:
    """Whether ``path`` is a prepared file whose text matches its digest line."""
    try:
        data = path.read_bytes()
    except OSError:
        return False
    if not data.startswith(_XML_DECLARATION):
        return False
    match = _DIGEST.match(data, len(_XML_DECLARATION))
    if match is None:
        return False
    body = data[match.end() :]
    return hashlib.sha256(body).hexdigest() == match.group(1).decode("ascii")


def _write(target: Path, data: bytes) -> Path:
    """Write ``data`` to ``target`` atomically (a temporary file renamed over it); OSError if the
    directory cannot be created or written."""
    directory = target.parent
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}-", suffix=".urdf.tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, target)  # readers see the old file or the new one, never a part
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target.resolve()


_temporary_dirs: list[Path] = []  # this process's temporary cache directory, once created


def _temporary_cache(unwritable: Path, cause: OSError) -> Path:
    """This process's temporary directory for prepared URDFs (created once, removed at exit)."""
    if _temporary_dirs and _temporary_dirs[0].is_dir():
        return _temporary_dirs[0]
    directory = Path(tempfile.mkdtemp(prefix="taskstack-robots-"))
    atexit.register(shutil.rmtree, directory, ignore_errors=True)
    _temporary_dirs[:] = [directory]
    warnings.warn(
        f"the robot cache directory {unwritable} cannot be written ({cause}); the prepared URDFs "
        f"of this process are in the temporary directory {directory}, removed at exit, and are "
        "prepared again by every process. Set XDG_CACHE_HOME to a writable directory to keep them",
        RuntimeWarning,
        stacklevel=3,
    )
    return directory


def ur5(cache: Path | None = None) -> RobotDescription:
    """Universal Robots UR5 (CB3), 6 DOF, from ``ur_description/urdf/ur5_robot.urdf``.

    Tool frame ``tool0``: the flange frame of the UR controller (z out of the flange). Home: shoulder
    lifted, elbow bent 1.5 rad (elbow singularity at 0), wrist 2 at −π/2 (wrist singularity at 0, π),
    wrist centre well off the base axis (shoulder singularity).
    """
    source = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    urdf = prepare_urdf(source, "ur5", effort_limits=_UR5_EFFORT, cache=cache)
    return RobotDescription(
        name="ur5",
        urdf_path=urdf,
        tool_frame="tool0",
        home_q=[0.0, -1.2, 1.5, -1.9, -math.pi / 2, 0.0],
        summary="Universal Robots UR5 (CB3), 6 DOF, from example-robot-data (17.0 kg)",
        srdf_path=example_robot_data_dir() / "ur_description" / "srdf" / "ur5.srdf",
    )


def panda(cache: Path | None = None) -> RobotDescription:
    """Franka Emika Panda arm with hand, 7 DOF (fingers fixed), from ``panda_description``.

    Tool frame ``panda_hand_tcp``: Franka's default end-effector frame, 0.1034 m along the flange z
    between the fingertips (where a grasp is controlled). Home: Franka's "ready" pose
    [0, −π/4, 0, −3π/4, 0, π/2, π/4].
    """
    source = example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
    urdf = prepare_urdf(
        source,
        "panda",
        fixed_joints=PANDA_FINGER_JOINTS,
        effort_limits=_PANDA_EFFORT,
        cache=cache,
    )
    pi = math.pi
    return RobotDescription(
        name="panda",
        urdf_path=urdf,
        tool_frame="panda_hand_tcp",
        home_q=[0.0, -pi / 4, 0.0, -3 * pi / 4, 0.0, pi / 2, pi / 4],
        summary="Franka Emika Panda, 7 DOF, hand with fixed fingers, from example-robot-data (16.8 kg)",
        srdf_path=example_robot_data_dir() / "panda_description" / "srdf" / "panda.srdf",
    )


# --- preparation -------------------------------------------------------------------------------


def _prepare(
    content: bytes,
    source: Path,
    data_dir: Path,
    name: str,
    fixed_joints: tuple[str, ...],
    effort_limits: Mapping[str, float],
) -> str:
    """The text of the prepared URDF (deterministic), without XML declaration and digest line."""
    try:
        root = ET.fromstring(content)
    except ET.ParseError as exc:
        raise TaskError(f"robot {name!r}: {source} is not valid XML: {exc}") from None
    if root.tag != "robot":
        raise TaskError(f"robot {name!r}: {source} has root <{root.tag}>, expected <robot>")

    # package "example-robot-data" lives in .../share; "ur_description" etc. in .../robots
    package_dirs = (data_dir.parent.parent, data_dir)
    label = f"robot {name!r}"
    for mesh in root.iter("mesh"):
        try:
            path = resolve_mesh(mesh.get("filename", ""), source, package_dirs, label)
        except TaskError as exc:
            raise TaskError(f"{exc} (reinstall {_PIP_PACKAGE})") from None
        mesh.set("filename", str(path))
    children = {child.get("link") for child in root.findall("joint/child")}
    for link in root.findall("link"):
        _replace_dae_visuals(link)
        _complete_inertial(link, root=link.get("name") not in children)

    joints = {joint.get("name"): joint for joint in root.findall("joint")}
    unknown = sorted(set(fixed_joints) - set(joints))
    if unknown:
        raise TaskError(
            f"robot {name!r}: joints to fix {unknown} are not in {source}; "
            f"valid joints: {sorted(joints)}"
        )
    for joint_name, joint in joints.items():
        if joint_name in fixed_joints:
            joint.set("type", "fixed")
            for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
                for element in joint.findall(tag):
                    joint.remove(element)
        if joint.get("type") != "fixed":
            _prepare_movable_joint(joint, effort_limits, name)

    ET.indent(root, space="  ")
    header = (
        f"<!-- Prepared by taskstack_robots.example_robot_data from {source.name} of "
        f"example-robot-data; do not edit (regenerated when the source or the code changes) -->\n"
    )
    return header + ET.tostring(root, encoding="unicode") + "\n"


def _replace_dae_visuals(link: ET.Element) -> None:
    """Replace each DAE visual by a copy of the link's first collision if that is an STL mesh,
    else drop it."""
    stl = None
    for collision in link.findall("collision"):
        mesh = collision.find("geometry/mesh")
        if mesh is not None and mesh.get("filename", "").lower().endswith(".stl"):
            stl = collision
            break
    for visual in link.findall("visual"):
        mesh = visual.find("geometry/mesh")
        if mesh is None or not mesh.get("filename", "").lower().endswith(".dae"):
            continue
        if stl is None:
            link.remove(visual)
            continue
        for tag in ("origin", "geometry"):
            for element in visual.findall(tag):
                visual.remove(element)
        for position, tag in enumerate(("origin", "geometry")):
            element = stl.find(tag)
            if element is not None:
                visual.insert(position, _copy(element))


def _copy(element: ET.Element) -> ET.Element:
    return ET.fromstring(ET.tostring(element))


def _complete_inertial(link: ET.Element, root: bool) -> None:
    """Give ``link`` an explicit inertial (zero if absent), its tensor about principal axes.

    The root link keeps (or gets) an inertial frame aligned with the link frame instead: PyBullet
    places a fixed base at its inertial frame and then computes gravity torques as if that frame
    were the link's (a rotated base inertial frame rotates gravity; 5 N·m off on the Panda).
    """
    inertial = link.find("inertial")
    if inertial is None:
        inertial = ET.SubElement(link, "inertial")
    origin = inertial.find("origin")
    if origin is None:
        origin = ET.SubElement(inertial, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
    if inertial.find("mass") is None:
        ET.SubElement(inertial, "mass", {"value": "0"})
    inertia = inertial.find("inertia")
    if inertia is None:
        inertia = ET.SubElement(inertial, "inertia", dict.fromkeys(_INERTIA_KEYS, "0"))
    values = {key: float(inertia.get(key, "0")) for key in _INERTIA_KEYS}
    rotation = _rpy_matrix(_floats(origin.get("rpy", "0 0 0")))
    diagonal = values["ixy"] == values["ixz"] == values["iyz"] == 0.0
    if (diagonal and not root) or (root and np.array_equal(rotation, np.eye(3))):
        return
    tensor = np.array(
        [
            [values["ixx"], values["ixy"], values["ixz"]],
            [values["ixy"], values["iyy"], values["iyz"]],
            [values["ixz"], values["iyz"], values["izz"]],
        ]
    )
    if root:  # the same tensor in link axes: R I Rᵀ
        in_link = rotation @ tensor @ rotation.T
        in_link = (in_link + in_link.T) / 2
        origin.set("rpy", "0 0 0")
        for key, (i, j) in zip(_INERTIA_KEYS, _INERTIA_INDEX, strict=True):
            inertia.set(key, repr(float(in_link[i, j])))
        return
    principal, axes = np.linalg.eigh(tensor)  # tensor = axes @ diag(principal) @ axes.T
    principal, frame = _principal_frame(principal, rotation @ axes)
    origin.set("rpy", " ".join(repr(float(a)) for a in _matrix_rpy(frame)))
    for key, value in zip(("ixx", "iyy", "izz"), principal, strict=True):
        inertia.set(key, repr(float(value)))
    for key in ("ixy", "ixz", "iyz"):
        inertia.set(key, "0")


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_INERTIA_INDEX = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _floats(text: str) -> tuple[float, float, float]:
    """The three numbers of a URDF ``rpy``/``xyz`` attribute."""
    values = [float(v) for v in text.split()]
    if len(values) != 3:
        raise TaskError(f"a URDF rpy/xyz attribute needs three numbers, got {text!r}")
    return values[0], values[1], values[2]


def _principal_frame(principal: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of the 24 right-handed orderings of the principal axes (columns of ``axes``, in the link
    frame), the one closest to the link frame among those far from the roll-pitch-yaw singularity
    (|pitch| < 64°, so that rpy represents it to machine precision); principal moments to match."""
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for order in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            frame = axes[:, order] * np.array(signs)
            if np.linalg.det(frame) < 0 or abs(frame[2, 0]) > 0.9:
                continue
            score = float(np.trace(frame))
            if best is None or score > best[0]:
                best = (score, principal[list(order)], frame)
    assert best is not None  # some column order puts a component <= 1/sqrt(3) at frame[2, 0]
    return best[1], best[2]


def _rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll) (Pinocchio's)."""
    return np.array(pin.rpy.rpyToMatrix(*rpy))


def _matrix_rpy(rotation: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`_rpy_matrix`, for |pitch| < π/2 (Pinocchio's)."""
    roll, pitch, yaw = (float(a) for a in pin.rpy.matrixToRpy(rotation))
    return roll, pitch, yaw


def _prepare_movable_joint(
    joint: ET.Element, effort_limits: Mapping[str, float], robot: str
) -> None:
    """Zero damping and friction; a finite positive effort limit."""
    name = joint.get("name")
    for element in joint.findall("dynamics"):
        joint.remove(element)
    ET.SubElement(joint, "dynamics", {"damping": "0", "friction": "0"})
    limit = joint.find("limit")
    if limit is None:  # URDF parsers also need a velocity limit: not something to invent
        raise TaskError(
            f"robot {robot!r}: movable joint {name!r} has no <limit> in the source URDF; "
            "taskstack needs effort (and URDF velocity) limits on every movable joint"
        )
    try:
        effort = float(limit.get("effort", "nan"))
    except ValueError:
        effort = math.nan
    if math.isfinite(effort) and effort > 0:
        return
    if name not in effort_limits:
        raise TaskError(
            f"robot {robot!r}: joint {name!r} has no finite effort limit in the source URDF and "
            f"none is given; joints with given limits: {sorted(effort_limits)}"
        )
    limit.set("effort", repr(float(effort_limits[name])))
