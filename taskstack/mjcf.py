"""MJCF robots: MuJoCo compiles the file, and its compiled model is written out as the URDF every
backend reads (``taskstack.robots.load("arm.xml")``).

Why through a URDF: MuJoCo alone resolves every MJCF feature (defaults, includes, frames, degrees,
Euler sequences, inertia from geometry); Pinocchio's MJCF reader gives wrong dynamics on common
files without a warning (a mesh's inertia left at 1 kg and unit tensor, bodies inside ``<frame>``
dropped, ``eulerseq`` ignored) and PyBullet's ``loadMJCF`` drops joints whose type and axis are
implicit. The compiled model, written with every digit, gives Pinocchio and PyBullet the
dynamics MuJoCo computes from the MJCF itself (tested to 1e-12 in ``tests/test_mjcf.py``).

What the URDF holds, per MuJoCo body: a link whose frame is its joint's (MuJoCo's joint ``ref``
folded into the joint's origin, so the URDF's q is MuJoCo's qpos), the body's inertia, its geoms
(``contype`` or ``conaffinity`` set: ``<collision>``, else ``<visual>``; a capsule as a cylinder
with a sphere at each end, which :func:`taskstack.collision.robot_geometry` reads back as the
capsule; meshes with MuJoCo's recentring undone), and a fixed link per site (frames for tools).
Torque limits: the joint's ``actuatorfrcrange``, else its actuator's ``forcerange`` (× gear), else
a motor's ``ctrlrange`` (× gear × gain). The normalisation every robot gets (no damping, friction
or armature; actuators unused) is applied here and listed in the description's ``notes``.

Refused, naming the element: a body with several joints, ball or free joints (fixed-base arms
with one-degree-of-freedom joints), equality constraints and tendons.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from taskstack.errors import MissingDependencyError, TaskError


@dataclass(frozen=True)
class MjcfExport:
    """The URDF of an MJCF robot.

    Attributes:
        root: the URDF's ``<robot>`` element.
        notes: what the export changed or left out, one line each.
        home_q: the MJCF's keyframe ``home`` (one value per joint, rad or m), else None.
    """

    root: ET.Element
    notes: tuple[str, ...]
    home_q: np.ndarray | None


def export_urdf(path: Path) -> MjcfExport:
    """Compile the MJCF file ``path`` with MuJoCo and write its arm as a URDF (module docstring)."""
    try:
        import mujoco
    except ImportError:
        raise MissingDependencyError(
            f"reading the MJCF robot {path} needs MuJoCo: pip install 'taskstack[mujoco]'"
        ) from None
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        m = spec.compile()
    except (ValueError, RuntimeError) as exc:
        raise TaskError(f"MuJoCo cannot compile the MJCF file {path}: {exc}") from None
    label = f"MJCF file {path.name}"
    if m.neq or m.ntendon:
        raise TaskError(
            f"{label}: {m.neq} equality constraint(s) and {m.ntendon} tendon(s); taskstack drives "
            "independent joints only (remove them, or fix the joints they couple)"
        )
    hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    notes: list[str] = []
    dropped = {
        "armature": m.dof_armature,
        "damping": m.dof_damping,
        "frictionloss": m.dof_frictionloss,
        "stiffness": m.jnt_stiffness,
        "gravcomp": m.body_gravcomp,
    }
    for what, values in dropped.items():
        if np.any(values != 0.0):
            notes.append(f"{what} set to 0 (was up to {float(np.abs(values).max()):.4g})")
    if m.nu:
        notes.append(f"{m.nu} actuator(s) not used (taskstack commands joint torques)")
    effort = _joint_effort(m, mujoco)
    mesh_files = _mesh_files(spec, path)

    robot = ET.Element("robot", name=Path(path).stem)
    ET.SubElement(robot, "link", name="world")
    # per body: its link's name and the body's frame in that link's frame
    in_link: dict[int, tuple[str, pin.SE3]] = {0: ("world", pin.SE3.Identity())}
    links: set[str] = {"world"}  # URDF's two namespaces
    joints: set[str] = set()
    for b in range(1, m.nbody):
        name = _unique(m.body(b).name or f"body{b}", links)
        parent_link, parent_in_link = in_link[int(m.body_parentid[b])]
        body_in_parent = parent_in_link * _se3(m.body_pos[b], m.body_quat[b])
        link = ET.SubElement(robot, "link", name=name)
        joint = ET.SubElement(robot, "joint")
        count = int(m.body_jntnum[b])
        if count == 0:
            joint.set("name", _unique(f"{name}_fixed", joints))
            joint.set("type", "fixed")
            joint_placement, body_in_own = body_in_parent, pin.SE3.Identity()
        else:
            j = int(m.body_jntadr[b])
            kind = int(m.jnt_type[j])
            if count > 1 or kind not in (hinge, slide):
                kinds = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
                raise TaskError(
                    f"{label}: body {name!r} has {count} joint(s), the first a "
                    f"{kinds.get(kind, kind)} joint; taskstack drives fixed-base arms with one "
                    "hinge or slide joint per body"
                )
            axis = m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j])
            ref = float(m.qpos0[m.jnt_qposadr[j]])
            at_joint = body_in_parent * pin.SE3(np.eye(3), m.jnt_pos[j].copy())
            if kind == hinge:
                joint_placement = at_joint * pin.SE3(pin.exp3(-ref * axis), np.zeros(3))
            else:
                joint_placement = at_joint * pin.SE3(np.eye(3), -ref * axis)
            body_in_own = pin.SE3(np.eye(3), -m.jnt_pos[j])
            joint_name = m.joint(j).name
            if not joint_name:
                joint_name = f"{name}_joint"
                notes.append(f"the joint of body {name!r} has no name: {joint_name!r}")
            joint.set("name", _unique(joint_name, joints))
            limited = bool(m.jnt_limited[j])
            joint.set(
                "type", ("revolute" if limited else "continuous") if kind == hinge else "prismatic"
            )
            ET.SubElement(joint, "axis", xyz=_floats(axis))
            limit = {"effort": _number(effort[j]), "velocity": "1e308"}  # ≥ 1e300: none
            if limited:
                low, high = (repr(float(v)) for v in m.jnt_range[j])
                limit.update(lower=low, upper=high)
            elif kind == slide:
                limit.update(lower="-1e308", upper="1e308")
            ET.SubElement(joint, "limit", limit)
        ET.SubElement(joint, "parent", link=parent_link)
        ET.SubElement(joint, "child", link=name)
        _origin(joint, joint_placement)
        inertial = ET.SubElement(link, "inertial")
        _origin(inertial, body_in_own * _se3(m.body_ipos[b], m.body_iquat[b]))
        ET.SubElement(inertial, "mass", value=repr(float(m.body_mass[b])))
        moments = m.body_inertia[b]
        ET.SubElement(
            inertial, "inertia", ixx=repr(float(moments[0])), iyy=repr(float(moments[1])),
            izz=repr(float(moments[2])), ixy="0", ixz="0", iyz="0",
        )  # fmt: skip
        for g in np.flatnonzero(m.geom_bodyid == b):
            _geom(link, m, int(g), body_in_own, mesh_files, notes, name, mujoco)
        in_link[b] = (name, body_in_own)
    for s in range(m.nsite):
        link_name, body_in_own = in_link[int(m.site_bodyid[s])]
        name = _unique(m.site(s).name or f"site{s}", links)
        ET.SubElement(robot, "link", name=name)
        joint = ET.SubElement(robot, "joint", name=_unique(f"{name}_site", joints), type="fixed")
        ET.SubElement(joint, "parent", link=link_name)
        ET.SubElement(joint, "child", link=name)
        _origin(joint, body_in_own * _se3(m.site_pos[s], m.site_quat[s]))
    ET.indent(robot)  # PyBullet refuses long single-line URDFs
    home = None
    for k in range(m.nkey):
        if m.key(k).name == "home":
            home = np.array([m.key_qpos[k][m.jnt_qposadr[j]] for j in range(m.njnt)], dtype=float)
    return MjcfExport(robot, tuple(notes), home)


def _se3(pos: np.ndarray, quat: np.ndarray) -> pin.SE3:
    """The placement of MuJoCo's (pos, quat w x y z)."""
    w, x, y, z = (float(v) for v in quat)
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.array(pos, dtype=float))


def _origin(parent: ET.Element, placement: pin.SE3) -> None:
    """A URDF ``<origin xyz rpy>`` of ``placement`` under ``parent``, every digit."""
    rpy = pin.rpy.matrixToRpy(placement.rotation)
    ET.SubElement(parent, "origin", xyz=_floats(placement.translation), rpy=_floats(rpy))


def _geom(
    link: ET.Element, m: Any, g: int, body_in_own: pin.SE3, mesh_files: dict[str, Path],
    notes: list[str], body: str, mujoco: Any,
) -> None:  # fmt: skip
    """One MuJoCo geom as URDF ``<collision>`` or ``<visual>`` elements of ``link``."""
    kind = int(m.geom_type[g])
    size = m.geom_size[g]
    placement = body_in_own * _se3(m.geom_pos[g], m.geom_quat[g])
    tag = "collision" if (m.geom_contype[g] or m.geom_conaffinity[g]) else "visual"
    types = mujoco.mjtGeom

    def add(shape: str, attributes: dict[str, str], where: pin.SE3) -> None:
        element = ET.SubElement(link, tag)
        _origin(element, where)
        ET.SubElement(ET.SubElement(element, "geometry"), shape, attributes)

    radius = repr(float(size[0]))
    if kind == types.mjGEOM_BOX:
        add("box", {"size": _floats(2.0 * np.array(size))}, placement)
    elif kind == types.mjGEOM_SPHERE:
        add("sphere", {"radius": radius}, placement)
    elif kind == types.mjGEOM_CYLINDER:
        add("cylinder", {"radius": radius, "length": repr(2.0 * float(size[1]))}, placement)
    elif kind == types.mjGEOM_CAPSULE:  # URDF has no capsule: a cylinder and its two end spheres
        add("cylinder", {"radius": radius, "length": repr(2.0 * float(size[1]))}, placement)
        for end in (1.0, -1.0):
            shift = pin.SE3(np.eye(3), np.array([0.0, 0.0, end * float(size[1])]))
            add("sphere", {"radius": radius}, placement * shift)
    elif kind == types.mjGEOM_MESH:
        mesh = int(m.geom_dataid[g])
        # MuJoCo moved the mesh's vertices to its inertial frame: undo that
        placement = placement * _se3(m.mesh_pos[mesh], m.mesh_quat[mesh]).inverse()
        name = m.mesh(mesh).name
        if name not in mesh_files:
            notes.append(f"body {body!r}: mesh {name!r} has no file (left out)")
            return
        add(
            "mesh",
            {"filename": str(mesh_files[name]), "scale": _floats(m.mesh_scale[mesh])},
            placement,
        )
    else:
        notes.append(f"body {body!r}: a geom of type {kind} (URDF has no such shape) left out")


def _mesh_files(spec: Any, path: Path) -> dict[str, Path]:
    """Mesh name → its file, resolved as MuJoCo does (against ``meshdir``, else the file's folder)."""
    folder = Path(path).resolve().parent
    meshdir = getattr(spec, "meshdir", "") or ""
    base = folder / meshdir if meshdir else folder
    files = {}
    for mesh in spec.meshes:
        if mesh.file:
            files[mesh.name or Path(mesh.file).stem] = (base / mesh.file).resolve()
    return files


def _joint_effort(m: Any, mujoco: Any) -> np.ndarray:
    """Per joint, its torque bound (N·m or N), inf if the file gives none."""
    njnt = m.njnt
    effort = np.full(njnt, np.inf)
    for j in range(njnt):
        if m.jnt_actfrclimited[j]:
            effort[j] = float(np.abs(m.jnt_actfrcrange[j]).max())
    for a in range(m.nu):
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        j = int(m.actuator_trnid[a, 0])
        gear = abs(float(m.actuator_gear[a, 0]))
        if m.actuator_forcelimited[a]:
            bound = gear * float(np.abs(m.actuator_forcerange[a]).max())
        elif (
            m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
            and m.actuator_ctrllimited[a]
        ):  # a motor
            gain = abs(float(m.actuator_gainprm[a, 0]))
            bound = gear * gain * float(np.abs(m.actuator_ctrlrange[a]).max())
        else:
            continue
        effort[j] = min(effort[j], bound)
    return effort


def _floats(values: Any) -> str:
    return " ".join(repr(float(v)) for v in values)


def _number(value: float) -> str:
    return repr(float(value)) if np.isfinite(value) else "1e308"


def _unique(name: str, used: set[str]) -> str:
    """``name``, or ``name_2``, ``name_3``... if taken in ``used`` (which it joins)."""
    out, i = name, 2
    while out in used:
        out, i = f"{name}_{i}", i + 1
    used.add(out)
    return out
