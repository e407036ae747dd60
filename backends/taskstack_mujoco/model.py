"""Build a MuJoCo model from a robot description, once, at set-up, and map its joints by name.

The robot's model is Pinocchio's (:func:`taskstack.robot_model.robot_model`: joint order,
frames, limits, each link's mass); MuJoCo's own URDF importer reads the file into an ``MjSpec``,
which :func:`mujoco_spec` then edits so that MuJoCo's model is that rigid-body model (robot
descriptions carry no simulator settings; these are forced here, whatever the URDF's own
``<mujoco>`` element says):

* ``compiler.discardvisual``: collision geometry only (visual meshes, often COLLADA, not loaded);
* ``compiler.fusestatic`` off: links on fixed joints (``tool0``) stay bodies, so they can be frames;
* ``strippath`` off and every mesh file made an absolute path (``package://`` resolved);
* ``compiler.inertiafromgeom`` and ``balanceinertia`` off: the URDF ``<inertial>`` is used unchanged
  (but for a link on a joint without mass, which MuJoCo refuses: it gets :data:`MASSLESS_BODY`);
* collision meshes MuJoCo has no decoder for (COLLADA) deleted from the spec.

Each change to the robot's model is reported in the simulator's ``normalisation``.

After compiling, joint damping, armature and dry friction are zeroed (the controller's model has
none), ``opt.timestep`` is set to dt, and these constraint families are disabled:

* contacts (``mjDSBL_CONTACT``): for now the arm moves in free space, as in the embedded integrator;
  collision geometry stays in the model for the viewer;
* equality constraints (``mjDSBL_EQUALITY``): MuJoCo turns a URDF ``<mimic>`` into a joint equality,
  whereas Pinocchio (and so the controller's model) treats a mimic joint as an independent joint;
* joint range limits (``mjDSBL_LIMIT``), unless ``joint_limits=True``: by default no simulator
  models joint limits (see :mod:`taskstack.simulation`). The ranges stay in the model
  (``jnt_limited``, ``jnt_range``); with ``joint_limits=True`` MuJoCo enforces them its own way, as
  soft constraints that act only once a joint is beyond its range (engine-specific: a joint driven
  into a limit overshoots it a little, by an amount set by ``jnt_solref``/``jnt_solimp``).

MuJoCo's joints are mapped to Pinocchio's order by name, its bodies to the frames by the links
they move with.
"""

from __future__ import annotations

import dataclasses
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from taskstack.errors import MissingDependencyError, SimulatorWarning, TaskError
from taskstack.robot_model import RobotModel, robot_model
from taskstack.robots import RobotDescription
from taskstack.urdf import resolve_mesh
from taskstack.validation import as_positive

if TYPE_CHECKING:
    import mujoco

#: MuJoCo refuses a body on a joint without mass or inertia (Pinocchio and PyBullet take it): such
#: a link gets this mass, kg, and diagonal inertia, kg·m², in MuJoCo's spec (reported), a change of
#: the dynamics far below any tolerance.
MASSLESS_BODY = (1e-12, 1e-14)


#: Oldest mujoco with ``mj_fullM(m, d, dst)`` (3.10) and the corrected ``mj_jacDot`` (3.3.1).
MIN_MUJOCO = (3, 10)


def load_mujoco() -> ModuleType:
    """Import mujoco, or raise MissingDependencyError naming the extra that installs it."""
    try:
        import mujoco
    except ImportError as exc:
        raise MissingDependencyError(
            f"the MuJoCo backends need the mujoco package ({exc}); "
            "install it with: pip install 'taskstack[mujoco]'"
        ) from None
    version = tuple(int(p) for p in re.findall(r"\d+", mujoco.__version__)[:2])
    if version < MIN_MUJOCO:
        wanted = ".".join(map(str, MIN_MUJOCO))
        raise MissingDependencyError(
            f"the MuJoCo backends need mujoco >= {wanted}, found {mujoco.__version__}; "
            f"upgrade with: pip install -U 'mujoco>={wanted}'"
        )
    if mujoco.get_mju_user_warning() is None:  # else MuJoCo writes MUJOCO_LOG.TXT in the cwd
        mujoco.set_mju_user_warning(_warn)
    return mujoco


def _warn(message: str) -> None:
    """MuJoCo's warnings as Python warnings (a handler of the user's own is left in place)."""
    warnings.warn(f"MuJoCo: {message}", SimulatorWarning, stacklevel=2)


def mujoco_spec(
    mj: ModuleType, robot: RobotDescription, model: RobotModel, label: str
) -> tuple[mujoco.MjSpec, list[str]]:
    """MuJoCo's spec of ``robot``'s URDF, edited as the module docstring says, and one line per
    change to the robot's model."""
    path = Path(robot.urdf_path)
    try:
        spec = mj.MjSpec.from_file(str(path))
    except ValueError as exc:
        raise TaskError(f"{label}: MuJoCo could not read {path}: {exc}") from None
    spec.compiler.discardvisual = True
    spec.compiler.fusestatic = False
    spec.compiler.inertiafromgeom = mj.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.balanceinertia = False
    spec.strippath = False
    changes: list[str] = []
    undecodable = set()
    for mesh in spec.meshes:
        mesh.file = str(resolve_mesh(mesh.file, path, tuple(robot.package_dirs), label))
        if mesh.file.lower().endswith(UNDECODABLE_MESHES):
            undecodable.add(mesh.name)
    for geom in list(spec.geoms):
        if geom.type == mj.mjtGeom.mjGEOM_MESH and geom.meshname in undecodable:
            body = geom.parent.name
            changes.append(
                f"link {body!r}: collision mesh {geom.meshname}.dae left out (MuJoCo reads no "
                "COLLADA; contacts are off, the viewer shows no collision)"
            )
            spec.delete(geom)
    for mesh in [m for m in spec.meshes if m.name in undecodable]:
        spec.delete(mesh)
    links = {link.name: link for link in model.links}
    for body in spec.bodies:
        link = links.get(body.name)
        if link is None or not len(body.joints):
            continue
        if link.mass == 0.0:
            body.mass = MASSLESS_BODY[0]
            changes.append(
                f"link {body.name!r}: no mass in the model, on a joint; MuJoCo, which needs "
                f"one, gets {MASSLESS_BODY[0]:g} kg"
            )
        if not link.has_inertia:
            body.fullinertia = [MASSLESS_BODY[1]] * 3 + [0.0] * 3
            changes.append(
                f"link {body.name!r}: no inertia in the model, on a joint; MuJoCo, which needs "
                f"one, gets {MASSLESS_BODY[1]:g} kg·m²"
            )
    return spec, changes


@dataclass(frozen=True)
class JointMap:
    """Where the robot's joints (in the order of q) sit in MuJoCo's vectors.

    Attributes:
        names: joint names in the order of q, (n,).
        qpos: index into ``MjData.qpos`` per joint, (n,).
        dof: index into ``MjData.qvel``, ``qfrc_*`` and Jacobian columns per joint, (n,).
        changes: what :func:`build_model` changed on the joints to match the controller's model
            (a URDF's damping, armature or friction loss set to 0), one line each.
    """

    names: tuple[str, ...]
    qpos: np.ndarray
    dof: np.ndarray
    changes: tuple[str, ...] = ()


def build_model(
    robot: RobotDescription, dt: float = 0.002, *, joint_limits: bool = False
) -> tuple[mujoco.MjModel, RobotModel, JointMap]:
    """The MuJoCo model of ``robot``'s URDF (see the module docstring), the robot's model
    (Pinocchio's) and the joint map.

    Args:
        robot: the robot description.
        dt: integration step ``opt.timestep``, s.
        joint_limits: keep MuJoCo's joint range constraints enabled (default: disabled).
    """
    mj = load_mujoco()
    dt = as_positive("dt", dt)
    label = f"robot {robot.name!r}"
    path = Path(robot.urdf_path)
    rigid = robot_model(path, label)
    spec, changes = mujoco_spec(mj, robot, rigid, label)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise TaskError(f"{label}: MuJoCo could not compile {path}: {exc}") from None
    for what, values in (
        ("damping", model.dof_damping),
        ("armature", model.dof_armature),
        ("friction loss", model.dof_frictionloss),
    ):
        for dof in np.flatnonzero(values):
            joint = mj.mj_id2name(model, mj.mjtObj.mjOBJ_JOINT, int(model.dof_jntid[dof]))
            changes.append(f"joint {joint!r}: {what} {float(values[dof]):g} set to 0")
        values[:] = 0.0
    model.opt.timestep = dt
    model.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_CONTACT)
    model.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_EQUALITY)
    if not joint_limits:
        model.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_LIMIT)
    joints = _joint_map(mj, model, rigid, label)
    return model, rigid, dataclasses.replace(joints, changes=tuple(changes))


#: Mesh formats MuJoCo cannot read (visuals are discarded anyway; contacts are off).
UNDECODABLE_MESHES = (".dae",)


def body_ids(mj: ModuleType, model: mujoco.MjModel, rigid: RobotModel, label: str) -> list[int]:
    """MuJoCo body id per ModelInfo frame: the body of the link it moves with."""
    ids = []
    for frame, link in rigid.frame_links.items():
        body = mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, link)
        if body < 0:
            raise TaskError(
                f"{label}: MuJoCo has no body for link {link!r} (frame {frame!r}); bodies: "
                f"{', '.join(model.body(i).name for i in range(model.nbody))}"
            )
        ids.append(body)
    return ids


def _joint_map(mj: ModuleType, model: mujoco.MjModel, rigid: RobotModel, label: str) -> JointMap:
    names = rigid.info.joint_names
    mujoco_names = [model.joint(i).name for i in range(model.njnt)]
    if sorted(mujoco_names) != sorted(names):
        raise TaskError(
            f"{label}: MuJoCo's joints {mujoco_names} are not the robot's one-DOF joints "
            f"{list(names)}"
        )
    one_dof = (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
    qpos, dof = [], []
    for name in names:
        jid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, name)
        if int(model.jnt_type[jid]) not in one_dof:
            raise TaskError(f"{label}: MuJoCo imported joint {name!r} with more than one DOF")
        qpos.append(int(model.jnt_qposadr[jid]))
        dof.append(int(model.jnt_dofadr[jid]))
    return JointMap(names, np.array(qpos), np.array(dof))
