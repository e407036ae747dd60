"""Faults in the loop: a simulated robot that differs from the controller's model, and what the
controller sees and sends going wrong — noisy, late or lost.

    faults = Faults(mass_scale=1.2, q_noise=1e-3, dq_noise=1e-2, delay=3, drop=0.05, seed=1)
    simulator = registry().simulators.get_obj("mujoco")(faults.simulated(robot))
    log = run(controller, simulator, 3.0, faults=faults)

``mass_scale`` (one factor, or one per link name) scales the masses and inertias of the simulated
robot's links — written to a copy of its URDF that every simulator loads the same way; the
controller keeps the nominal model. ``q_noise`` / ``dq_noise`` add Gaussian noise (standard
deviations, rad and rad/s) to the state the controller is given; ``delay`` gives it the state of
``delay`` ticks before; a dropped tick (probability ``drop``) leaves the last torque applied. The
draws come from ``numpy.random.default_rng(seed)``: a run with the same faults is the same run.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from taskstack.errors import UnknownNameError, ValueRangeError
from taskstack.robot_model import robot_model
from taskstack.robots import RobotDescription
from taskstack.urdf import read_urdf_text, write_variant


@dataclass(frozen=True)
class Faults:
    """What goes wrong in a closed-loop run (module docstring). Attributes, all off by default:

    Attributes:
        mass_scale: factor (> 0) on every simulated link's mass and inertia, or link name → factor.
        q_noise, dq_noise: standard deviation of the noise on the measured q (rad) and q̇ (rad/s).
        delay: the controller sees the state of this many ticks before (≥ 0).
        drop: probability in [0, 1) that a tick's torque does not reach the robot (the last one
            is held).
        seed: of the random draws.
    """

    mass_scale: float | Mapping[str, float] = 1.0
    q_noise: float = 0.0
    dq_noise: float = 0.0
    delay: int = 0
    drop: float = 0.0
    seed: int = 0
    _scales: tuple[tuple[str, float], ...] = field(default=(), init=False, repr=False)

    def __post_init__(self) -> None:
        scales = (
            dict(self.mass_scale)
            if isinstance(self.mass_scale, Mapping)
            else {"*": self.mass_scale}
        )
        for link, value in scales.items():
            if not (isinstance(value, (int, float)) and 0.0 < float(value) < math.inf):
                raise ValueRangeError(f"mass_scale of {link!r} must be a number > 0, got {value!r}")
        object.__setattr__(self, "_scales", tuple((k, float(v)) for k, v in scales.items()))
        for name, value in (("q_noise", self.q_noise), ("dq_noise", self.dq_noise)):
            if not (isinstance(value, (int, float)) and 0.0 <= value < math.inf):
                raise ValueRangeError(f"{name} must be a standard deviation >= 0, got {value!r}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or self.delay < 0:
            raise ValueRangeError(f"delay must be a whole number of ticks >= 0, got {self.delay!r}")
        if not (isinstance(self.drop, (int, float)) and 0.0 <= self.drop < 1.0):
            raise ValueRangeError(f"drop must be a probability in [0, 1), got {self.drop!r}")

    @property
    def changes_the_model(self) -> bool:
        """Whether the simulated robot differs from the nominal one."""
        return any(value != 1.0 for _, value in self._scales)

    def simulated(self, robot: RobotDescription) -> RobotDescription:
        """``robot`` as the simulator should load it: with the link masses and inertias scaled
        (a URDF copy in a cache folder, meshes pointing at the original files), or ``robot``
        itself when nothing is scaled."""
        if not self.changes_the_model:
            return robot
        links = list(robot_model(robot.urdf_path, f"robot {robot.name!r}").link_names)
        scales = dict(self._scales)
        for link in scales:
            if link != "*" and link not in links:
                raise UnknownNameError("link", link, links, "in mass_scale")
        text = read_urdf_text(robot.urdf_path, f"robot {robot.name!r}")
        root = ET.fromstring(text)
        for element in root.findall("link"):
            factor = scales.get(element.get("name", ""), scales.get("*", 1.0))
            inertial = element.find("inertial")
            if inertial is None or factor == 1.0:
                continue
            mass = inertial.find("mass")
            if mass is not None:
                mass.set("value", repr(float(mass.get("value", "0")) * factor))
            inertia = inertial.find("inertia")
            if inertia is not None:
                for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                    inertia.set(key, repr(float(inertia.get(key, "0")) * factor))
        path = write_variant(robot.name, robot.urdf_path, root, robot.package_dirs)
        return dataclasses.replace(robot, urdf_path=path)

    def feedback(self, n: int) -> FaultyFeedback:
        """A fresh :class:`FaultyFeedback` for a run of a robot with n joints."""
        return FaultyFeedback(self, n)


class FaultyFeedback:
    """The faults of one run, tick by tick: :meth:`seen` the state the controller gets,
    :meth:`sent` the torque the robot gets."""

    def __init__(self, faults: Faults, n: int) -> None:
        self.faults = faults
        noise, drops = np.random.SeedSequence(faults.seed).spawn(2)
        self._noise = np.random.default_rng(noise)  # separate streams: turning one fault on
        self._drops = np.random.default_rng(drops)  # does not change the other's draws
        self._states: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=faults.delay + 1)
        self._held: np.ndarray | None = None
        self._n = n
        self.dropped = 0

    def seen(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (q, q̇) the controller is given now: ``delay`` ticks old (the oldest kept at the
        start of a run), plus noise."""
        self._states.append((np.array(q), np.array(dq)))
        q_seen, dq_seen = self._states[0]
        faults = self.faults
        if faults.q_noise:
            q_seen = q_seen + self._noise.normal(0.0, faults.q_noise, self._n)
        if faults.dq_noise:
            dq_seen = dq_seen + self._noise.normal(0.0, faults.dq_noise, self._n)
        return q_seen, dq_seen

    def sent(self, tau: np.ndarray) -> np.ndarray:
        """The torque the robot applies this tick: ``tau``, or the last one if the tick drops."""
        if self._held is not None and self.faults.drop and self._drops.random() < self.faults.drop:
            self.dropped += 1
            return self._held
        self._held = np.array(tau)  # a copy: the caller may reuse its array
        return tau
