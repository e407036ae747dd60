"""The PyBullet simulator: Bullet's Featherstone multibody, stepped by joint torques.

One headless (DIRECT) physics server per instance, so several simulators can run side by side; every
call goes to that server through a :class:`pybullet_utils.bullet_client.BulletClient`, never to
PyBullet's global default client. PyBullet is imported when a simulator is built, not when the
plugin registers it. The joint order (Pinocchio's) and the links without mass come from
:func:`taskstack.robot_model.robot_model`; no other backend is involved.

Set-up that makes Bullet's model the URDF's model (A, b, g agree with Pinocchio to ~1e-13):

* ``URDF_USE_INERTIA_FROM_FILE`` (otherwise Bullet recomputes the inertias from collision shapes);
* a link without ``<inertial>`` has no mass in URDF (and in Pinocchio), but Bullet gives it 1 kg
  and a unit inertia: such links get mass 0 and a zero inertia (``changeDynamics``, before any
  dynamics query, since Bullet caches its inverse-dynamics tree on the first one);
* fixed base; gravity (0, 0, −9.81) m/s², the value Pinocchio uses;
* linear, angular and joint damping 0 on every link and the base (Bullet's defaults are 0.04);
* the velocity motors PyBullet attaches to every joint disabled (zero force), so that
  ``TORQUE_CONTROL`` torques act alone; sleeping disabled, so that a robot held still for more than
  Bullet's 2 s sleep timeout still responds to torques;
* **no joint limits** by default, as on every simulator (see :mod:`taskstack.simulation`): the
  impulse of Bullet's joint-limit constraints is capped at 0 (``jointLimitForce=0``), and Bullet's
  clamp of joint speeds to 100 rad/s (``maxJointVelocity``) is lifted. With ``joint_limits=True``
  both stay as Bullet sets them: hard limit constraints at the URDF position limits (a joint driven
  into a limit stops there) and the 100 rad/s speed clamp, Bullet's own handling;
* for :meth:`PybulletSimulator.dynamics_terms`, gravity expressed in the base's inertial frame,
  which PyBullet's inverse dynamics takes for the world frame.

PyBullet 3.2.7 applies only some of the settings when several are passed to one ``changeDynamics``
call (``jointLimitForce`` is ignored when ``maxJointVelocity`` comes with it): each of these is set
by a call of its own.

Integration: ``stepSimulation`` takes one internal step of dt (``numSubSteps`` 0, no real-time
stepping). Bullet's articulated-body algorithm gives q̈ = A⁻¹(τ − b − g); the velocities are updated
first, q̇ ← q̇ + dt q̈, then the positions with the new velocity, q ← q + dt q̇: semi-implicit Euler,
the scheme of the embedded ``integrator`` (one step agrees with it to ~1e-14). URDF effort limits are
not applied to torques. The solver settings (``numSolverIterations``, ERP, CFM) act only on
constraints and contacts, not on free motion. :meth:`PybulletSimulator.step` raises
DivergenceError when the state stops being finite or runs away.
"""

from __future__ import annotations

import math
import sys
from types import ModuleType
from typing import Any

import numpy as np

from taskstack._fd import captured
from taskstack.errors import DivergenceError, MissingDependencyError, TaskError, TaskstackError
from taskstack.robot_model import RobotModel, robot_model
from taskstack.robots import RobotDescription
from taskstack.simulation import JointSpaceTerms, SimulatorState
from taskstack.validation import as_array, as_positive

DEFAULT_DT = 0.002
GRAVITY = (0.0, 0.0, -9.81)  # m/s², as pinocchio.Model().gravity

_BASE_LINK = -1  # PyBullet's link index of the base
_INFO_NAME, _INFO_TYPE, _INFO_LINK = 1, 2, 12  # fields of getJointInfo
_BODY_BASE_NAME = 0  # field of getBodyInfo
#: Bullet's joint-speed clamp with joint_limits=False: none.
_NO_SPEED_LIMIT = math.inf
_STATE_POSITION, _STATE_VELOCITY = 0, 1  # fields of getJointStates


#: What PyBullet prints on import and on connecting, not passed on.
_BANNERS = ("pybullet build time", "argv[0]")


def _pass_on(out: str, err: str) -> None:
    """What PyBullet printed during a capture, its banners left out, to where it was going."""
    for text, stream in ((out, sys.stdout), (err, sys.stderr)):
        kept = [line for line in text.splitlines(keepends=True) if not line.startswith(_BANNERS)]
        if kept and stream is not None:
            stream.write("".join(kept))


def _import_pybullet() -> tuple[ModuleType, type]:
    try:
        with captured(1) as out, captured(2) as err:  # PyBullet prints its build time
            import pybullet
            from pybullet_utils.bullet_client import BulletClient
        _pass_on(out.text, err.text)
    except ImportError as exc:
        raise MissingDependencyError(
            f"the pybullet simulator needs PyBullet ({exc}); install it with "
            "pip install 'taskstack[pybullet]'"
        ) from None
    return pybullet, BulletClient


class PybulletSimulator:
    """Closed-loop simulation of a fixed-base arm in PyBullet, stepped by joint torques.

    Joint vectors are in the order of the robot model (Pinocchio's,
    :func:`taskstack.robot_model.robot_model`); PyBullet's joints are mapped to it by name, its
    fixed joints skipped.

    Args:
        robot: the robot description (PyBullet loads its URDF).
        dt: integration step, s.
        joint_limits: enforce the URDF position limits with Bullet's hard limit constraints and
            keep its 100 rad/s joint-speed clamp. Default False: no joint limits, as on every
            simulator (the controller keeps joints in range).
    """

    #: What loading changed in the robot's model, one line each (``taskstack check`` lists them).
    normalisation: tuple[str, ...]

    def __init__(
        self, robot: RobotDescription, dt: float = DEFAULT_DT, *, joint_limits: bool = False
    ) -> None:
        self._dt = as_positive("dt", dt)
        rigid = robot_model(robot.urdf_path, f"robot {robot.name!r}")
        robot, bullet_changes = _bullet_copy(robot)
        pybullet, bullet_client = _import_pybullet()
        self._pb = pybullet
        self._name = robot.name
        self._joint_names = rigid.info.joint_names
        with captured(1) as out, captured(2) as err:  # and argv[0] on connecting
            self._client: Any = bullet_client(connection_mode=pybullet.DIRECT)
        _pass_on(out.text, err.text)
        try:
            self._body = self._load(robot, rigid)
            self._joints, self._dofs = self._map_joints(robot)
            if not joint_limits:
                self._remove_joint_limits()
        except BaseException:
            self._client.disconnect()
            raise
        self._closed = False
        self.normalisation = (*bullet_changes, *self.normalisation)
        self.reset(np.array(robot.home_q, dtype=float))

    def _load(self, robot: RobotDescription, rigid: RobotModel) -> int:
        pb, client = self._pb, self._client
        client.setGravity(*GRAVITY)
        client.setRealTimeSimulation(0)
        client.setPhysicsEngineParameter(fixedTimeStep=self._dt, numSubSteps=0)
        try:
            body = client.loadURDF(
                str(robot.urdf_path), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE
            )
        except pb.error as exc:
            raise TaskError(
                f"robot {robot.name!r}: PyBullet cannot load {robot.urdf_path} ({exc}); mesh files "
                "must be paths PyBullet resolves (absolute, or relative to the URDF)"
            ) from None
        for link in range(_BASE_LINK, client.getNumJoints(body)):
            for setting in (  # one call each (see the module docstring)
                {"linearDamping": 0.0},
                {"angularDamping": 0.0},
                {"jointDamping": 0.0},
                {"activationState": pb.ACTIVATION_STATE_DISABLE_SLEEPING},
            ):
                client.changeDynamics(body, link, **setting)
        self.normalisation = (
            "every link: Bullet's default linear and angular damping (0.04) and joint damping "
            "set to 0",
            *self._zero_massless_links(body, rigid),
        )
        # calculateInverseDynamics takes the base's frame (in Bullet, the URDF <inertial> frame of the
        # base link) to be the world frame (btMultiBodyTreeCreator sets it to identity), so it must
        # be given gravity in that frame; with the world's gravity, a base with a rotated inertial
        # frame gets g wrong (by 4 N·m on an early Panda URDF). The fixed base never moves.
        self._base_pose = client.getBasePositionAndOrientation(body)  # restored by reset()
        _, orientation = self._base_pose
        world_to_base = np.reshape(client.getMatrixFromQuaternion(orientation), (3, 3)).T
        self._gravity_in_base = tuple(float(x) for x in world_to_base @ np.array(GRAVITY))
        return body

    def _zero_massless_links(self, body: int, rigid: RobotModel) -> list[str]:
        """Mass 0 and zero inertia in Bullet for the links without mass or inertia in the model
        (Bullet gives a link without an ``<inertial>`` 1 kg); one line per link changed."""
        changes = []
        client = self._client
        index = {client.getBodyInfo(body)[_BODY_BASE_NAME].decode(): _BASE_LINK}
        for joint in range(client.getNumJoints(body)):
            index[client.getJointInfo(body, joint)[_INFO_LINK].decode()] = joint
        for link in rigid.links:
            if link.mass > 0.0 or link.has_inertia:
                continue
            if link.name not in index:
                raise TaskError(
                    f"{rigid.path}: PyBullet has no link {link.name!r}; its links: "
                    f"{', '.join(index)}"
                )
            mass = float(client.getDynamicsInfo(body, index[link.name])[0])
            if mass == 0.0:
                continue
            client.changeDynamics(body, index[link.name], mass=0.0)
            client.changeDynamics(body, index[link.name], localInertiaDiagonal=[0.0] * 3)
            changes.append(
                f"link {link.name!r}: no mass in the model, Bullet's {mass:g} kg set to 0"
            )
        return changes

    def _remove_joint_limits(self) -> None:
        """No limit impulses and no joint-speed clamp (each setting in a call of its own)."""
        for joint in self._joints:
            self._client.changeDynamics(self._body, joint, jointLimitForce=0.0)
            self._client.changeDynamics(self._body, joint, maxJointVelocity=_NO_SPEED_LIMIT)

    def _map_joints(self, robot: RobotDescription) -> tuple[list[int], np.ndarray]:
        """Per model joint: PyBullet's joint index and its DoF index (rank among movable joints)."""
        pb, client = self._pb, self._client
        supported = {pb.JOINT_REVOLUTE: "revolute", pb.JOINT_PRISMATIC: "prismatic"}
        movable: dict[str, tuple[int, int]] = {}
        for index in range(client.getNumJoints(self._body)):
            info = client.getJointInfo(self._body, index)
            name, kind = info[_INFO_NAME].decode(), info[_INFO_TYPE]
            if kind == pb.JOINT_FIXED:
                continue
            if kind not in supported:
                raise TaskError(
                    f"robot {robot.name!r}: joint {name!r} has PyBullet joint type {kind}; the "
                    f"pybullet simulator supports fixed, {' and '.join(supported.values())} joints"
                )
            movable[name] = (index, len(movable))
        if set(movable) != set(self._joint_names):
            raise TaskError(
                f"robot {robot.name!r}: PyBullet's movable joints {sorted(movable)} differ from the "
                f"robot model's joints {sorted(self._joint_names)}"
            )
        joints = [movable[name][0] for name in self._joint_names]
        dofs = np.array([movable[name][1] for name in self._joint_names], dtype=int)
        client.setJointMotorControlArray(  # PyBullet's default velocity motors would resist tau
            self._body, joints, pb.VELOCITY_CONTROL, forces=[0.0] * len(joints)
        )
        return joints, dofs

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joints in the order of q, as in the robot model."""
        return self._joint_names

    @property
    def dt(self) -> float:
        """Integration step, s."""
        return self._dt

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        return self._time

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> SimulatorState:
        """Set q (n,) rad and q̇ (n,) rad/s (default 0); time back to 0.

        With ``joint_limits=True`` Bullet enforces the URDF position limits, so q should lie
        within them.
        """
        self._check_open()
        n = len(self._joints)
        q = as_array("q", q, (n,))
        dq = np.zeros(n) if dq is None else as_array("dq", dq, (n,))
        # a diverged step leaves even the fixed base at NaN: put it back where it was loaded
        self._client.resetBasePositionAndOrientation(self._body, *self._base_pose)
        self._client.resetBaseVelocity(self._body, [0.0] * 3, [0.0] * 3)
        for joint, position, velocity in zip(self._joints, q, dq, strict=True):
            self._client.resetJointState(
                self._body, joint, targetValue=float(position), targetVelocity=float(velocity)
            )
        self._time = 0.0
        self._steps = 0
        return self.state()

    def state(self) -> SimulatorState:
        """The current joint state."""
        self._check_open()
        states = self._client.getJointStates(self._body, self._joints)
        q = np.array([s[_STATE_POSITION] for s in states], dtype=float)
        dq = np.array([s[_STATE_VELOCITY] for s in states], dtype=float)
        return SimulatorState(self._time, q, dq)

    def step(self, tau: np.ndarray) -> SimulatorState:
        """Apply tau (n,), N·m, for one step of dt; return the new state.

        Raises DivergenceError (a SimulatorError and a NonFiniteError) if the simulation diverged
        (a joint position or velocity is NaN or infinite after the step, or a joint runs away);
        :meth:`reset` makes the simulator usable again.
        """
        self._check_open()
        tau = as_array("tau", tau, (len(self._joints),))
        self._client.setJointMotorControlArray(
            self._body, self._joints, self._pb.TORQUE_CONTROL, forces=tau.tolist()
        )
        self._client.stepSimulation()  # TORQUE_CONTROL torques act for this one step
        self._steps += 1
        self._time = self._steps * self._dt
        try:
            return self.state()
        except DivergenceError as exc:
            raise DivergenceError(
                f"PyBullet simulation of {self._name!r} diverged at t = {self._time:.6g} s "
                f"(tau = {tau}): {exc}; reset() it to continue"
            ) from None

    def dynamics_terms(self, q: np.ndarray, dq: np.ndarray) -> JointSpaceTerms:
        """A (n, n), b (n,) and g (n,) of Bullet's model at (q (n,) rad, q̇ (n,) rad/s).

        ``calculateMassMatrix`` gives A; ``calculateInverseDynamics`` at q̈ = 0 gives b + g and at
        q̇ = 0 gives g. Both evaluate Bullet's inverse-dynamics tree at the given state, not the
        simulated one, which is left untouched (the world's gravity is set back after the calls).
        """
        self._check_open()
        n = len(self._joints)
        q, dq = as_array("q", q, (n,)), as_array("dq", dq, (n,))
        # PyBullet orders DoFs by joint index: scatter the model's vectors into that order.
        q_pb, dq_pb, zero = np.empty(n), np.empty(n), [0.0] * n
        q_pb[self._dofs], dq_pb[self._dofs] = q, dq
        client, body = self._client, self._body
        mass_pb = np.array(client.calculateMassMatrix(body, q_pb.tolist()), dtype=float)
        client.setGravity(*self._gravity_in_base)  # see _load
        try:
            nonlinear_pb = client.calculateInverseDynamics(
                body, q_pb.tolist(), dq_pb.tolist(), zero
            )
            gravity_pb = client.calculateInverseDynamics(body, q_pb.tolist(), zero, zero)
        finally:
            client.setGravity(*GRAVITY)
        nonlinear = np.array(nonlinear_pb, dtype=float)[self._dofs]
        gravity = np.array(gravity_pb, dtype=float)[self._dofs]
        mass = mass_pb[np.ix_(self._dofs, self._dofs)]
        return JointSpaceTerms(mass, nonlinear - gravity, gravity)

    def close(self) -> None:
        """Disconnect from the physics server (idempotent); the simulator cannot be used after."""
        if not self._closed:
            self._closed = True
            self._client.disconnect()

    def _check_open(self) -> None:
        if self._closed:
            raise TaskstackError(
                "this PyBullet simulator is closed; build a new one with "
                "registry().simulators.get_obj('pybullet')(robot, dt)"
            )


def _bullet_copy(robot: RobotDescription) -> tuple[RobotDescription, list[str]]:
    """``robot`` as Bullet must load it to hold the URDF's dynamics (a URDF copy when anything
    changes), and one line per change:

    * every movable joint's axis of unit length: Bullet steps a joint about a non-unit axis as if
      its speed were scaled (its inverse dynamics normalises it; Pinocchio and MuJoCo do too);
    * every inertia tensor with products of inertia written about its principal axes (the
      inertial frame turned to them, the same body): Bullet keeps only a tensor's diagonal
      (1e-10 off in the Panda's mass matrix otherwise);
    * the root link's inertial frame aligned with the link (its tensor turned into link axes):
      Bullet places a fixed base at its inertial frame and computes gravity torques as if that
      frame were the link's (5 N·m off on the Panda otherwise); a fixed base's inertia does not
      enter the dynamics.
    """
    import dataclasses
    import xml.etree.ElementTree as ET

    from taskstack.urdf import read_urdf_text, write_variant

    root = ET.fromstring(read_urdf_text(robot.urdf_path))
    changes = []
    for element in root.findall("joint"):
        axis = element.find("axis")
        if element.get("type") == "fixed" or axis is None:
            continue
        values = [float(v) for v in axis.get("xyz", "1 0 0").split()]  # Pinocchio read them
        length = math.hypot(*values)
        if abs(length - 1.0) <= 1e-12:
            continue
        axis.set("xyz", " ".join(repr(c / length) for c in values))
        name = element.get("name", "")
        changes.append(f"joint {name!r}: axis of length {length:.6g} made unit (Bullet)")
    children = {child.get("link") for child in root.findall("joint/child")}
    for link in root.findall("link"):
        change = _bullet_inertial(link, is_root=link.get("name") not in children)
        if change:
            changes.append(f"link {link.get('name')!r}: {change}")
    if not changes:
        return robot, []
    path = write_variant(robot.name, robot.urdf_path, root, robot.package_dirs)
    return dataclasses.replace(robot, urdf_path=path), changes


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_INERTIA_INDEX = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _bullet_inertial(link: Any, is_root: bool) -> str:
    """Rewrite ``link``'s ``<inertial>`` as :func:`_bullet_copy` says (in place); what changed,
    or "" if nothing did."""
    import pinocchio as pin

    inertial = link.find("inertial")
    inertia = None if inertial is None else inertial.find("inertia")
    if inertia is None:
        return ""  # no inertial: the massless rule of PybulletSimulator._load
    origin = inertial.find("origin")
    rpy = [float(v) for v in ("0 0 0" if origin is None else origin.get("rpy", "0 0 0")).split()]
    rotation = np.array(pin.rpy.rpyToMatrix(*rpy))
    values = {key: float(inertia.get(key, "0")) for key in _INERTIA_KEYS}
    tensor = np.zeros((3, 3))
    for key, (i, j) in zip(_INERTIA_KEYS, _INERTIA_INDEX, strict=True):
        tensor[i, j] = tensor[j, i] = values[key]
    if origin is None:
        origin = inertial.makeelement("origin", {"xyz": "0 0 0"})
        inertial.insert(0, origin)
    if is_root:
        if np.array_equal(rotation, np.eye(3)):
            return ""
        in_link = rotation @ tensor @ rotation.T
        origin.set("rpy", "0 0 0")
        for key, (i, j) in zip(_INERTIA_KEYS, _INERTIA_INDEX, strict=True):
            inertia.set(key, repr(float(0.5 * (in_link[i, j] + in_link[j, i]))))
        return "root inertial frame aligned with the link (Bullet)"
    if values["ixy"] == values["ixz"] == values["iyz"] == 0.0:
        return ""
    principal, axes = np.linalg.eigh(tensor)  # tensor = axes diag(principal) axesᵀ
    principal, frame = _principal_frame(principal, rotation @ axes)
    origin.set("rpy", " ".join(repr(float(a)) for a in pin.rpy.matrixToRpy(frame)))
    for key, value in zip(("ixx", "iyy", "izz"), principal, strict=True):
        inertia.set(key, repr(float(value)))
    for key in ("ixy", "ixz", "iyz"):
        inertia.set(key, "0")
    return "inertia written about its principal axes (Bullet keeps only the diagonal)"


def _principal_frame(principal: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of the 24 right-handed orderings of the principal axes (columns of ``axes``, in the link
    frame), the one closest to the link frame among those far from the roll-pitch-yaw singularity
    (|pitch| < 64°, so that rpy represents it to machine precision); principal moments to match."""
    import itertools

    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for order in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            frame = axes[:, order] * np.array(signs)
            if np.linalg.det(frame) < 0 or abs(frame[2, 0]) > 0.9:
                continue
            score = float(np.trace(frame))
            if best is None or score > best[0]:
                best = (score, principal[list(order)], frame)
    if best is None:  # cannot happen: some ordering puts a component ≤ 1/√3 at frame[2, 0]
        raise TaskError("no principal frame away from the roll-pitch-yaw singularity")
    return best[1], best[2]
