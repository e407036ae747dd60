"""The collision model: bodies, obstacles and pairs bound to one robot, and the broad phase.

**Broad phase.** Each shape has a bounding capsule
(:func:`~taskstack.collision.shapes.bounding_capsule`: itself for a sphere or a capsule, along the
longest side of a box, along the principal axis of a hull); the distance of two bounding
capsules, ``|s1 − s2| − R1 − R2`` with ``|s1 − s2|`` the distance of their segments, is a lower
bound of d, computed for all pairs at once (numpy). A pair whose bound exceeds the margin gets no
coal call (:class:`FarPair`); capsules follow an arm's links far more closely than spheres (on
the Panda they leave a third of the pairs that bounding spheres leave). coal's own broad-phase
managers pay off for hundreds of objects, not the tens of bodies of an arm.

**Derivatives where they are used.** J_d and the drift (the Python part of the narrow phase) are
formed only for pairs at most ``derivatives_within`` apart (the task passes its
``safety + buffer``: beyond it h = 0 and the block is left out); a pair measured farther is a
FarPair holding its exact distance.

Each pair keeps its coal request and result. The GJK of each call starts from coal's default
guess, not the previous tick's (spec §7 suggests the cached one): the distance then depends on
the state alone, so the controller stays a function of (q, q̇, t) (the conformance suite checks
it bit for bit); measured on the Panda, the warm start would save about 1 µs per pair.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import coal
import numpy as np

from taskstack.collision.bodies import Obstacle, RobotBody
from taskstack.collision.distance import PairDistance, Placed, pair_distance
from taskstack.collision.shapes import bounding_capsule
from taskstack.dynamics import DynamicsState, FrameState, ModelInfo
from taskstack.errors import TaskError, UnknownFrameError

__all__ = ["CollisionModel", "FarPair"]

#: Taken off the segments' distance in the broad phase, m: for nearly parallel segments the
#: closest-point parameters lose digits and the distance comes out up to ~1e-7 m long.
SEGMENT_SLACK = 1e-6
#: GJK tolerance of coal's requests (pairs without a closed form: those with a box or a hull), m.
GJK_TOLERANCE = 1e-10


@dataclass(frozen=True)
class FarPair:
    """A pair with no derivatives: beyond the broad-phase margin (no coal call), or measured
    beyond ``derivatives_within``.

    Attributes:
        name: ``"<body>~<obstacle or body>"``.
        distance_lower_bound: the bounding capsules' gap ≤ d, or d itself when measured, m.
        distance: d, m, when coal measured it, else None.
    """

    name: str
    distance_lower_bound: float
    distance: float | None = None


@dataclass(frozen=True)
class _Pair:
    name: str
    first: int  # body index
    second: int  # body index (self pair) or obstacle index
    second_is_body: bool
    request: coal.DistanceRequest = field(compare=False)
    result: coal.DistanceResult = field(compare=False)


class CollisionModel:
    """Robot bodies, obstacles and self-collision pairs, bound to one robot model.

    Pairs: every body × every obstacle (in that order, named ``"<body>~<obstacle>"``) but the
    ignored ones, then the declared self pairs ``"<body>~<body>"``, both bodies moving.

    Args:
        model: the robot's ModelInfo; frame names are resolved here, once.
        bodies: robot collision bodies.
        obstacles: static obstacles.
        self_pairs: (body name, body name) pairs to keep apart.
        ignore_pairs: (body name, obstacle name) pairs not to check (a base link standing on
            the table: its distance never changes).
    """

    def __init__(
        self,
        model: ModelInfo,
        bodies: Iterable[RobotBody],
        obstacles: Iterable[Obstacle] = (),
        self_pairs: Iterable[tuple[str, str]] = (),
        ignore_pairs: Iterable[tuple[str, str]] = (),
    ) -> None:
        self.bodies = tuple(bodies)
        self.obstacles = tuple(obstacles)
        for body in self.bodies:
            if not isinstance(body, RobotBody):
                raise TaskError(f"bodies must be RobotBody records, got {body!r}")
        for obstacle in self.obstacles:
            if not isinstance(obstacle, Obstacle):
                raise TaskError(f"obstacles must be Obstacle records, got {obstacle!r}")
        names = [b.name for b in self.bodies] + [o.name for o in self.obstacles]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise TaskError(
                f"collision body and obstacle names must be unique; repeated: {repeated}"
            )
        if not self.bodies:
            raise TaskError("a CollisionModel needs at least one robot body")
        self.model = model
        self._frame_ids = tuple(self._resolve(model, body) for body in self.bodies)
        self._body_geometry = tuple(b.shape.coal_geometry() for b in self.bodies)
        index = {b.name: i for i, b in enumerate(self.bodies)}
        ignored = set()
        for pair in ignore_pairs:
            if isinstance(pair, str) or len(tuple(pair)) != 2:
                raise TaskError(f"an ignored pair is (body name, obstacle name), got {pair!r}")
            body, obstacle = tuple(pair)
            if body not in index or obstacle not in {o.name for o in self.obstacles}:
                raise TaskError(
                    f"ignore_pairs {pair!r}: expected (body, obstacle); bodies: "
                    f"{', '.join(index)}; obstacles: {', '.join(o.name for o in self.obstacles)}"
                )
            ignored.add((body, obstacle))
        pairs = [
            self._new_pair(f"{b.name}~{o.name}", i, j, False)
            for i, b in enumerate(self.bodies)
            for j, o in enumerate(self.obstacles)
            if (b.name, o.name) not in ignored
        ]
        seen: set[frozenset[str]] = set()
        for pair in self_pairs:
            if isinstance(pair, str) or len(tuple(pair)) != 2:
                raise TaskError(f"a self pair is two body names, got {pair!r}")
            first, second = tuple(pair)
            for name in (first, second):
                if name not in index:
                    raise TaskError(
                        f"self pair {pair!r}: unknown body {name!r}; bodies: {', '.join(index)}"
                    )
            if first == second or frozenset(pair) in seen:
                problem = "a body with itself" if first == second else "declared twice"
                raise TaskError(f"self pair {pair!r} is {problem}")
            if self._frame_ids[index[first]] == self._frame_ids[index[second]]:
                raise TaskError(
                    f"self pair {pair!r}: both bodies are on frame {self.bodies[index[first]].frame!r}"
                    ", their distance never changes"
                )
            seen.add(frozenset(pair))
            pairs.append(self._new_pair(f"{first}~{second}", index[first], index[second], True))
        self._pairs = tuple(pairs)
        nb = len(self.bodies)
        self._first = np.array([p.first for p in pairs], dtype=int)
        self._second_stacked = np.array(
            [p.second if p.second_is_body else nb + p.second for p in pairs], dtype=int
        )
        # bounding capsules: segment ends in each body's frame (bodies, 2, 3), in the world for
        # the obstacles (obstacles, 2, 3); radii of both, stacked
        capsules = [bounding_capsule(s.shape) for s in (*self.bodies, *self.obstacles)]
        self._bounds = np.array([c.radius for c in capsules])
        self._ends_in_frame = np.array(
            [
                [
                    b.position_in_frame + b.rotation_in_frame @ np.array(end)
                    for end in (c.start, c.end)
                ]
                for b, c in zip(self.bodies, capsules, strict=False)
            ]
        )
        self._obstacle_ends = np.array(
            [
                [
                    o.position_in_world + o.rotation_in_world @ np.array(end)
                    for end in (c.start, c.end)
                ]
                for o, c in zip(self.obstacles, capsules[len(self.bodies) :], strict=True)
            ],
            dtype=float,
        ).reshape(-1, 2, 3)
        # None: the body sits at its frame's origin with the frame's axes (no per-tick products)
        self._in_frame = [
            None
            if not b.position_in_frame.any() and np.array_equal(b.rotation_in_frame, np.eye(3))
            else b.position_in_frame
            for b in self.bodies
        ]
        self._placed_obstacles = [
            Placed(
                o.shape,
                o.shape.coal_geometry(),
                coal.Transform3s(o.rotation_in_world, o.position_in_world),
                o.position_in_world,
                o.rotation_in_world,
                None,
            )
            for o in self.obstacles
        ]

    @staticmethod
    def _resolve(model: ModelInfo, body: RobotBody) -> int:
        try:
            return model.frame_id(body.frame)
        except UnknownFrameError as exc:
            raise UnknownFrameError(
                "frame", body.frame, model.frame_names, hint=f"collision body {body.name!r}"
            ) from exc

    @staticmethod
    def _new_pair(name: str, first: int, second: int, second_is_body: bool) -> _Pair:
        request = coal.DistanceRequest()
        request.enable_signed_distance = True
        request.gjk_tolerance = GJK_TOLERANCE
        request.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess  # module docstring
        return _Pair(name, first, second, second_is_body, request, coal.DistanceResult())

    @property
    def pair_names(self) -> tuple[str, ...]:
        """Every pair's name, in evaluation order."""
        return tuple(p.name for p in self._pairs)

    def frames(self) -> tuple[int, ...]:
        """Frame ids the bodies move with (ask the dynamics backend for them)."""
        return tuple(sorted(set(self._frame_ids)))

    # -- evaluation -------------------------------------------------------------------------------
    def evaluate(
        self,
        state: DynamicsState,
        margin: float = math.inf,
        derivatives_within: float = math.inf,
    ) -> list[PairDistance | FarPair]:
        """Every pair at ``state``, in ``pair_names`` order: a FarPair without a coal call where
        the bounding capsules' gap exceeds ``margin`` m; a FarPair with its distance where d
        exceeds ``derivatives_within`` m; else a PairDistance (d, J_d, drift)."""
        frames = [state.frame(i) for i in self._frame_ids]
        bounds = self.lower_bounds(frames)
        placed: dict[int, Placed] = {}
        out: list[PairDistance | FarPair] = []
        nv = self.model.nv
        for pair, bound in zip(self._pairs, bounds.tolist(), strict=True):
            if bound > margin:
                out.append(FarPair(pair.name, bound))
                continue
            first = self._place_body(pair.first, frames, placed)
            second = (
                self._place_body(pair.second, frames, placed)
                if pair.second_is_body
                else self._placed_obstacles[pair.second]
            )
            d = None
            if derivatives_within < math.inf:
                pair.result.clear()
                d = float(
                    coal.distance(
                        first.geometry, first.transform, second.geometry, second.transform,
                        pair.request, pair.result,
                    )
                )  # fmt: skip
                if d > derivatives_within:
                    out.append(FarPair(pair.name, d, d))
                    continue
            out.append(pair_distance(pair.name, first, second, pair.request, pair.result, nv, d))
        return out

    def _place_body(self, i: int, frames: list[FrameState], cache: dict[int, Placed]) -> Placed:
        if i not in cache:
            body, frame = self.bodies[i], frames[i]
            rotation, origin = frame.rotation_in_world, frame.position_in_world
            if self._in_frame[i] is not None:
                origin = origin + rotation @ body.position_in_frame
                rotation = rotation @ body.rotation_in_frame
            transform = coal.Transform3s(rotation, origin)
            cache[i] = Placed(
                body.shape, self._body_geometry[i], transform, origin, rotation, frame
            )
        return cache[i]

    def lower_bounds(self, frames: list[FrameState]) -> np.ndarray:
        """The bounding capsules' gap ``|s1 − s2| − R1 − R2`` ≤ d for every pair (pairs,), m,
        from the bodies' frames (one FrameState per body, in ``bodies`` order)."""
        rotations = np.array([f.rotation_in_world for f in frames])
        positions = np.array([f.position_in_world for f in frames])
        body_ends = positions[:, None, :] + np.einsum(
            "bij,bkj->bki", rotations, self._ends_in_frame
        )
        ends = np.concatenate([body_ends, self._obstacle_ends])
        first, second = ends[self._first], ends[self._second_stacked]
        gap = segment_distances(first[:, 0], first[:, 1], second[:, 0], second[:, 1])
        radii = self._bounds[self._first] + self._bounds[self._second_stacked]
        return gap - radii - SEGMENT_SLACK


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distances (k,) m between the segments p1–q1 and p2–q2 (each (k, 3), m), all at once
    (the clamped closest-point parameters of Ericson, Real-Time Collision Detection §5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    b = np.einsum("ij,ij->i", d1, d2)
    c = np.einsum("ij,ij->i", d1, r)
    f = np.einsum("ij,ij->i", d2, r)
    tiny = 1e-18
    safe_a, safe_e = np.where(a > tiny, a, 1.0), np.where(e > tiny, e, 1.0)
    denom = a * e - b * b
    # s on the first segment where the lines are not parallel, else 0; then t, then s again
    s = np.where(
        denom > 1e-12 * a * e,
        (b * f - c * e) / np.where(denom > 0, denom, 1.0),
        0.0,
    )
    s = np.where(a > tiny, np.clip(s, 0.0, 1.0), 0.0)
    t = np.where(e > tiny, (b * s + f) / safe_e, 0.0)
    s = np.where(
        t < 0.0,
        np.clip(-c / safe_a, 0.0, 1.0),
        np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s),
    )
    s = np.where(e > tiny, s, np.clip(-c / safe_a, 0.0, 1.0))  # a point for a second segment
    s = np.where(a > tiny, s, 0.0)
    t = np.clip(t, 0.0, 1.0)
    gap = (p1 + s[:, None] * d1) - (p2 + t[:, None] * d2)
    return np.sqrt(np.einsum("ij,ij->i", gap, gap))
