"""Collision avoidance (spec §7): one 1-D block per body pair, active in a buffer beyond a safety
distance.

For each pair of the :class:`~taskstack.collision.CollisionModel` (robot body × obstacle, declared
robot body × robot body) the block is ``x = d``, the signed distance (m), ``J = J_d`` (1, n), drift
``J̇_d q̇`` (derivation in :mod:`taskstack.collision`), activation ``h(d)`` =
:func:`~taskstack.activation.distance_activation` (1 at or below the safety distance d_s, 0 from
``d_s + β_d``, C¹ between), and command ``f* = kp (d_s + β_d − d) − kv ḋ``: pushed out to the
buffer's outer edge while it fades. Error (logs): ``d_s + β_d − d``; ``x_desired = d_s + β_d``.

A pair no joint can move (J_d below ``NULL_JACOBIAN``: a base link on the table; a capsule turning
about its own axis over a plane) is left out of the hierarchy (h = 0), its distance still logged:
a zero row in the top level only makes its matrix singular (measured: the torque toggling by
20 N·m between ticks on Franka's capsule model, whose link1 capsule reaches below the base).

Put the group at the top level, with the joint limits. Bodies that overlap (a tool sphere and
finger pads inside it) give pairs with nearly parallel J_d rows and different commands: the
level's matrix is then near-singular and its exact inverse blows the torque up (measured on the
UR5 and the Panda); give that level a :class:`~taskstack.activation.SingularFilter` (spec §6), as
:mod:`taskstack.scenarios.collision` does, or declare bodies that do not overlap.

A pair more than ``margin`` apart (≥ d_s + β_d, so its h is 0 anyway) gets no J_d
or drift (the Python part of the narrow phase): it is returned as a block with h = 0, J = 0, no
error and x its distance, so every pair keeps its column in the logs while the hierarchy holds
only the pairs in their buffers.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from taskstack.activation import distance_activation
from taskstack.collision import (
    SMOOTHING,
    Capsule,
    CollisionModel,
    ConvexHull,
    FarPair,
    Obstacle,
    RobotBody,
    RobotGeometry,
    Sphere,
)
from taskstack.collision.model import smoothing_length
from taskstack.dynamics import DynamicsState, ModelInfo, read_only
from taskstack.errors import TaskError, ValueRangeError
from taskstack.tasks.base import TaskBase, TaskGroup, TaskPart
from taskstack.tasks.tracking import DEFAULT_KP, DEFAULT_KV
from taskstack.validation import as_positive

#: Safety distance d_s, m: h = 1 at or below it.
DEFAULT_SAFETY = 0.05
#: Buffer width β_d beyond the safety distance, m: h = 0 from d_s + β_d.
DEFAULT_BUFFER = 0.10
#: A pair whose J_d is below this everywhere, m/rad, is left out (h = 0): no joint moves its
#: distance, and a zero row only makes the level singular (its distance is still logged).
NULL_JACOBIAN = 1e-9


class CollisionAvoidance(TaskGroup):
    """One 1-D block per body pair, active within ``safety + buffer`` of contact.

    Args:
        bodies: robot collision bodies, or a RobotGeometry
            (:func:`taskstack.collision.robot_geometry`: the robot's own, with its self pairs).
        obstacles: static obstacles (spheres, capsules, boxes, convex hulls).
        self_pairs: (body, body) names to keep apart as well (added to a RobotGeometry's).
        ignore_pairs: (body, obstacle) names not to check (a base link standing on a table).
        safety: d_s, m (default 0.05); buffer: β_d, m (default 0.10).
        kp: position gain of the push to the buffer's outer edge, 1/s² (default 400).
        kv: its velocity gain, 1/s (default 40).
        margin: pairs farther apart than this, m, get no J_d or drift (h = 0 for
            them); at least ``safety + buffer`` (the default).
        smoothing: ε, m (default 1 mm): pairs of two shapes with flat features (capsules,
            boxes, hulls; no sphere) are measured between their bodies smoothed over ε, whose
            witnesses do not jump, so the torque stays continuous; their distances are then up
            to a few ε below the exact ones (never above). 0: exact distances everywhere
            (see :class:`~taskstack.collision.CollisionModel`).

    Bodies, obstacles and pairs are checked when the task is bound (frame names need the robot).
    """

    def __init__(
        self,
        bodies: Iterable[RobotBody] | RobotGeometry,
        obstacles: Iterable[Obstacle] = (),
        *,
        self_pairs: Iterable[tuple[str, str]] = (),
        ignore_pairs: Iterable[tuple[str, str]] = (),
        safety: float = DEFAULT_SAFETY,
        buffer: float = DEFAULT_BUFFER,
        kp: float = DEFAULT_KP,
        kv: float = DEFAULT_KV,
        margin: float | None = None,
        smoothing: float = SMOOTHING,
        name: str | None = None,
    ) -> None:
        super().__init__(name=name)
        from_geometry: tuple[tuple[str, str], ...] = ()
        if isinstance(bodies, RobotGeometry):
            from_geometry = bodies.self_pairs
            bodies = bodies.bodies
        self.bodies = _sequence_of("bodies", bodies, RobotBody)
        self.obstacles = _sequence_of("obstacles", obstacles, Obstacle)
        pairs = _sequence_of("self_pairs", self_pairs, Sequence)
        if not all(len(p) == 2 and all(isinstance(b, str) for b in p) for p in pairs):
            raise TaskError(f"self_pairs must be (body name, body name) pairs, got {self_pairs!r}")
        self.self_pairs = from_geometry + tuple(
            (p[0], p[1]) for p in pairs if frozenset(p) not in map(frozenset, from_geometry)
        )
        ignored = _sequence_of("ignore_pairs", ignore_pairs, Sequence)
        self.ignore_pairs = tuple((p[0], p[1]) for p in ignored if len(p) == 2)
        if len(self.ignore_pairs) != len(ignored):
            raise TaskError(f"ignore_pairs must be (body, obstacle) pairs, got {ignore_pairs!r}")
        self.safety = as_positive("safety distance (m)", safety, allow_zero=True)
        self.buffer = as_positive("buffer width (m)", buffer)
        self.kp = as_positive("kp", kp, allow_zero=True)
        self.kv = as_positive("kv", kv, allow_zero=True)
        edge = self.safety + self.buffer
        if margin is None:
            margin = edge
        else:
            margin = as_positive("margin (m)", margin)
            if margin < edge:
                raise ValueRangeError(
                    f"margin must be at least safety + buffer = {edge:.4g} m (pairs "
                    f"beyond it are skipped, so it must hold every pair with h > 0), got {margin}"
                )
        self.margin = margin
        self.smoothing = smoothing_length(smoothing)
        self._collision: CollisionModel | None = None

    @classmethod
    def example(cls, model: ModelInfo) -> TaskBase:
        """A sphere on the last frame, a capsule on a middle one and a convex hull (a skewed
        octahedron) on a frame before it, against a sphere and a capsule obstacle, and the tip
        against the other two as self pairs; every pair is handed to coal at every state (a
        100 m margin), so that the conformance kit checks every block's J and drift."""
        names = model.frame_names
        last, middle, early = names[-1], names[len(names) // 2], names[len(names) // 4]
        tilt = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
        octahedron = np.array(
            [[0.06, 0.0, 0.0], [-0.05, 0.01, 0.0], [0.0, 0.04, 0.01], [0.01, -0.05, 0.0],
             [0.0, 0.0, 0.08], [0.01, 0.0, -0.03]]
        )  # fmt: skip
        bodies = [
            RobotBody("tip", last, Sphere(0.04), np.array([0.0, 0.0, 0.02])),
            RobotBody("arm", middle, Capsule(0.04, 0.15), np.array([0.0, 0.03, 0.05]), tilt),
            RobotBody("link", early, ConvexHull(octahedron), np.array([0.02, 0.0, 0.05]), tilt),
        ]
        obstacles = [
            Obstacle("ball", Sphere(0.1), np.array([0.4, 0.2, 0.3])),
            Obstacle("pole", Capsule(0.03, 0.6), np.array([-0.3, 0.4, 0.4]), tilt),
        ]
        self_pairs = [("tip", "arm"), ("tip", "link")] if early != last else [("tip", "arm")]
        return cls(bodies, obstacles, self_pairs=self_pairs, margin=100.0)

    kind = "distance"

    def default_name(self) -> str:
        return "collision"

    def on_bind(self, model: ModelInfo) -> None:
        self._collision = CollisionModel(
            model, self.bodies, self.obstacles, self.self_pairs, self.ignore_pairs,
            smoothing=self.smoothing,
        )  # fmt: skip
        self._far_jacobian = read_only(np.zeros((1, model.nv)))

    @property
    def collision_model(self) -> CollisionModel:
        """The bound CollisionModel (TaskError before binding)."""
        if self._collision is None:
            raise TaskError(f"task {self.name!r} is not bound to a robot; add it to a Controller")
        return self._collision

    def frames(self) -> tuple[int, ...]:
        return self.collision_model.frames()

    def parts(self, state: DynamicsState, t: float) -> list[TaskPart]:
        edge = self.safety + self.buffer
        out = []
        for pair in self.collision_model.evaluate(state, self.margin):
            if isinstance(pair, FarPair):
                out.append(
                    TaskPart(
                        name=pair.name,
                        jacobian=self._far_jacobian,
                        drift=np.zeros(1),
                        command=np.zeros(1),
                        activation=0.0,
                        x=np.array([pair.distance]),
                        x_units=("m",),
                    )
                )
                continue
            d = pair.distance
            # a pair whose distance no joint can change (a base link on the table, a link turning
            # about its own axis of symmetry) would be a zero row: left out of the hierarchy
            movable = float(np.abs(pair.jacobian).max()) > NULL_JACOBIAN
            out.append(
                TaskPart(
                    name=pair.name,
                    jacobian=pair.jacobian,
                    drift=np.array([pair.drift]),
                    command=np.array([self.kp * (edge - d) - self.kv * pair.rate]),
                    activation=distance_activation(d, self.safety, self.buffer) if movable else 0.0,
                    error=np.array([edge - d]),
                    x=np.array([d]),
                    x_desired=np.array([edge]),
                    x_units=("m",),
                )
            )
        return out


def _sequence_of(what: str, items: object, kind: type) -> tuple:
    """``items`` as a tuple of ``kind``; TaskError naming what was expected otherwise."""
    if isinstance(items, (str, bytes)) or not isinstance(items, Iterable):
        raise TaskError(f"{what} must be an iterable of {kind.__name__}, got {items!r}")
    values = tuple(items)
    wrong = [v for v in values if not isinstance(v, kind)]
    if wrong:
        raise TaskError(f"{what} must hold {kind.__name__} objects, got {wrong[0]!r}")
    return values
