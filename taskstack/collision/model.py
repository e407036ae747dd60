"""The collision model: bodies, obstacles and pairs bound to one robot.

**Distances of every pair, in one C++ call.** The bodies and obstacles form a Pinocchio
``GeometryModel`` (their coal shapes) and every pair a ``CollisionPair``; each tick the bodies'
world placements are set and ``pinocchio.computeDistances`` runs coal over every pair in C++.
Measured on the Panda (17 bodies, 60 pairs): 47 µs for all pairs, against about 4 µs per pair
for coal's Python binding and 78 µs for a numpy bounding-capsule broad phase alone, so no broad
phase is run: on an arm's few tens of bodies it costs more than it saves.

**Derivatives where they are used.** J_d and the drift are formed only for pairs at most
``margin`` apart (the task passes ``safety + buffer``: beyond it h = 0 and the block is left
out), all of them in one compiled call (:mod:`taskstack.collision._kernel`) from per-object
tables gathered by index; a pair farther is a FarPair holding its distance.

The GJK of each pair starts from coal's default guess, not the previous tick's (spec §7 suggests
the cached one): the distance then depends on the state alone, so the controller stays a function
of (q, q̇, t). Only to round-off: coal's solvers keep support-point hints from one call to the
next, which can move the last bit of a witness (measured 1e-16 m; a fresh GeometryData per tick
would cost 35 µs).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from taskstack.collision._kernel import SPHERE, pair_derivatives, smoothed_pairs, warm_up
from taskstack.collision.bodies import Obstacle, RobotBody
from taskstack.collision.distance import PairDistance, ShapeTable, unit_normals
from taskstack.collision.shapes import COPLANAR_ANGLE, FEATURE_TOLERANCE, HULL_FEATURE_TOLERANCE
from taskstack.dynamics import DynamicsState, ModelInfo
from taskstack.errors import TaskError, UnknownFrameError, ValueRangeError

#: EPA tolerance (penetration depth) of coal's requests, m, and its iteration bound. coal's 1e-6
#: default puts the witness on the wrong feature often enough to make drifts wrong by m/s²
#: (measured on the Panda's hulls in penetration; 1e-9 costs 15 % more per penetrating pair).
EPA_TOLERANCE, EPA_MAX_ITERATIONS = 1e-9, 256
#: GJK tolerance of coal's requests (pairs without a closed form: those with a box or a hull), m.
GJK_TOLERANCE = 1e-10
#: Default smoothing length ε of the pairs whose witnesses can jump (no sphere in them), m.
SMOOTHING = 1e-3
#: The smallest ε taken, m (below it the softmax's exponents lose the digits Newton needs).
MIN_SMOOTHING = 1e-5


def smoothing_length(value: object) -> float:
    """``value`` as a smoothing length ε, m: 0 (exact distances) or at least MIN_SMOOTHING;
    ValueRangeError naming what was given otherwise."""
    length = math.nan
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        length = float(value)
    if not (length == 0.0 or MIN_SMOOTHING <= length < math.inf):
        raise ValueRangeError(
            f"smoothing must be 0 (exact distances) or a length of at least {MIN_SMOOTHING:g} m, "
            f"got {value!r}"
        )
    return length


class FarPair(NamedTuple):
    """A pair farther apart than the margin: its distance, no derivatives.

    Attributes:
        name: ``"<body>~<obstacle or body>"``.
        distance: signed distance d, m.
    """

    name: str
    distance: float


@dataclass(frozen=True)
class _Pair:
    name: str
    first: int  # body index
    second: int  # body index (self pair) or obstacle index
    second_is_body: bool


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
        smoothing: ε, m: a pair of two shapes with flat features (no sphere in it: capsules,
            boxes, hulls) is measured between their smoothed bodies (their support functions
            smoothed over ε, :mod:`taskstack.collision.distance`), whose witnesses move
            continuously, so J_d and the torque do too; its distance is at most
            ``ε (ln k₁ + ln k₂)`` below the exact one (k: the cores' vertex counts), never
            above. 0: every pair exact (J_d jumps where the witnesses jump).
    """

    def __init__(
        self,
        model: ModelInfo,
        bodies: Iterable[RobotBody],
        obstacles: Iterable[Obstacle] = (),
        self_pairs: Iterable[tuple[str, str]] = (),
        ignore_pairs: Iterable[tuple[str, str]] = (),
        smoothing: float = SMOOTHING,
    ) -> None:
        self.smoothing = smoothing_length(smoothing)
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
        ignored: set[tuple[str, str]] = set()
        for pair in ignore_pairs:
            if isinstance(pair, str) or len(tuple(pair)) != 2:
                raise TaskError(f"an ignored pair is (body name, obstacle name), got {pair!r}")
            body_name, obstacle_name = tuple(pair)
            if body_name not in index or obstacle_name not in {o.name for o in self.obstacles}:
                raise TaskError(
                    f"ignore_pairs {pair!r}: expected (body, obstacle); bodies: "
                    f"{', '.join(index)}; obstacles: {', '.join(o.name for o in self.obstacles)}"
                )
            ignored.add((body_name, obstacle_name))
        pairs = [
            _Pair(f"{b.name}~{o.name}", i, j, False)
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
            pairs.append(_Pair(f"{first}~{second}", index[first], index[second], True))
        self._pairs = tuple(pairs)
        # one GeometryModel: bodies first, then obstacles (placed once, they do not move)
        self._geometry = pin.GeometryModel()
        for body in self.bodies:
            self._geometry.addGeometryObject(
                pin.GeometryObject(body.name, 0, pin.SE3.Identity(), body.shape.coal_geometry())
            )
        for obstacle in self.obstacles:
            placement = pin.SE3(obstacle.rotation_in_world, obstacle.position_in_world)
            self._geometry.addGeometryObject(
                pin.GeometryObject(obstacle.name, 0, placement, obstacle.shape.coal_geometry())
            )
        nb = len(self.bodies)
        for entry in pairs:
            other = entry.second if entry.second_is_body else nb + entry.second
            self._geometry.addCollisionPair(pin.CollisionPair(entry.first, other))
        self._data = pin.GeometryData(self._geometry)
        for request in self._data.distanceRequests:
            request.enable_signed_distance = True
            request.gjk_tolerance = GJK_TOLERANCE
            request.epa_tolerance, request.epa_max_iterations = EPA_TOLERANCE, EPA_MAX_ITERATIONS
            request.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess  # module docstring
        for j, obstacle in enumerate(self.obstacles):
            self._data.oMg[nb + j] = pin.SE3(obstacle.rotation_in_world, obstacle.position_in_world)
        # wrappers of the C++ elements, made once (making them per tick costs 0.5 µs each)
        self._results = list(self._data.distanceResults)
        self._placements = list(self._data.oMg)[:nb]
        # body placements in their frames, stacked (bodies, 3, 3) and (bodies, 3)
        self._rotation_in_frame = np.array([b.rotation_in_frame for b in self.bodies])
        self._position_in_frame = np.array([b.position_in_frame for b in self.bodies])
        # per object (bodies, then obstacles), what the compiled derivatives need of it
        self._shapes = ShapeTable(
            [b.shape for b in self.bodies] + [o.shape for o in self.obstacles]
        )
        # frame slots: 0 is a frame at rest (obstacles), then the bodies' frames, each once
        self._unique_frames = tuple(dict.fromkeys(self._frame_ids))
        slot_of = {f: i + 1 for i, f in enumerate(self._unique_frames)}
        self._slot = np.array(
            [slot_of[f] for f in self._frame_ids] + [0] * len(self.obstacles), dtype=np.int64
        )
        self._obstacle_origins = np.array(
            [o.position_in_world for o in self.obstacles], dtype=float
        ).reshape(-1, 3)
        self._obstacle_rotations = np.array(
            [o.rotation_in_world for o in self.obstacles], dtype=float
        ).reshape(-1, 3, 3)
        self._pair_objects = np.array(
            [(p.first, p.second if p.second_is_body else nb + p.second) for p in pairs],
            dtype=np.int64,
        ).reshape(-1, 2)
        kinds = self._shapes.kind[self._pair_objects]
        self._smoothed = (smoothing > 0.0) & np.all(kinds != SPHERE, axis=1)
        # how far below the exact distance a smoothed one can be, m (0: exact pairs)
        self._smoothing_bound = np.where(
            self._smoothed,
            smoothing * self._shapes.log_vertex_count[self._pair_objects].sum(axis=1),
            0.0,
        ).tolist()
        warm_up()  # set-up, not the first tick, pays for loading (or compiling) the kernel

    @staticmethod
    def _resolve(model: ModelInfo, body: RobotBody) -> int:
        try:
            return model.frame_id(body.frame)
        except UnknownFrameError as exc:
            raise UnknownFrameError(
                "frame", body.frame, model.frame_names, hint=f"collision body {body.name!r}"
            ) from exc

    @property
    def pair_names(self) -> tuple[str, ...]:
        """Every pair's name, in evaluation order."""
        return tuple(p.name for p in self._pairs)

    def frames(self) -> tuple[int, ...]:
        """Frame ids the bodies move with (ask the dynamics backend for them)."""
        return tuple(sorted(set(self._frame_ids)))

    # -- evaluation -------------------------------------------------------------------------------
    def evaluate(
        self, state: DynamicsState, margin: float = math.inf
    ) -> list[PairDistance | FarPair]:
        """Every pair at ``state``, in ``pair_names`` order: a PairDistance (d, J_d, drift) where
        d is at most ``margin`` m, else a FarPair (d alone)."""
        frames = [state.frame(i) for i in self._frame_ids]
        rotations = np.array([f.rotation_in_world for f in frames])
        positions = np.array([f.position_in_world for f in frames])
        body_rotations = rotations @ self._rotation_in_frame
        body_origins = positions + np.einsum("bij,bj->bi", rotations, self._position_in_frame)
        for placement, rotation, origin in zip(
            self._placements, body_rotations, body_origins, strict=True
        ):
            placement.rotation, placement.translation = rotation, origin
        pin.computeDistances(self._geometry, self._data)
        out: list[PairDistance | FarPair | None] = []
        near: list[int] = []
        for k, (pair, result, bound) in enumerate(
            zip(self._pairs, self._results, self._smoothing_bound, strict=True)
        ):
            distance = result.min_distance
            if distance > margin + bound:
                out.append(FarPair(pair.name, distance))
            else:
                near.append(k)
                out.append(None)  # filled in below, in order
        if not near:
            return out  # type: ignore[return-value]
        origins = np.concatenate([body_origins, self._obstacle_origins])
        axes = np.concatenate([body_rotations, self._obstacle_rotations])
        derived = iter(self._derivatives(state, near, origins, axes, margin))
        return [next(derived) if p is None else p for p in out]

    def _derivatives(
        self,
        state: DynamicsState,
        near: list[int],
        origins: np.ndarray,
        axes: np.ndarray,
        margin: float,
    ) -> list[PairDistance | FarPair]:
        """PairDistance of the pairs ``near`` (indices), coal having measured them: witnesses
        and normals read here, J_d, ḋ and the drift in one compiled call for the exact pairs and
        one for the smoothed pairs (the objects' world ``origins`` (objects, 3) and ``axes``
        (objects, 3, 3), bodies then obstacles). A smoothed pair found farther than ``margin``
        is a FarPair with coal's (exact) distance, as every far pair."""
        results = [self._results[k] for k in near]
        distance = np.array([r.min_distance for r in results])
        p1 = np.array([r.getNearestPoint1() for r in results])
        p2 = np.array([r.getNearestPoint2() for r in results])
        objects = self._pair_objects[near]  # (k, 2)
        normal = unit_normals(
            np.array([r.normal for r in results]),
            p1,
            p2,
            origins[objects[:, 0]],
            origins[objects[:, 1]],
        )
        frames = [state.frame(f) for f in self._unique_frames]
        slots = len(frames) + 1
        frame_origins, twists, drifts = (
            np.zeros((slots, 3)),
            np.zeros((slots, 6)),
            np.zeros((slots, 6)),
        )
        jacobians = np.zeros((slots, 6, self.model.nv))
        frame_origins[1:] = [f.position_in_world for f in frames]
        twists[1:] = [f.velocity_in_world for f in frames]
        drifts[1:] = [f.drift_in_world for f in frames]
        jacobians[1:] = [f.jacobian_in_world for f in frames]
        jacobian = np.empty((len(near), self.model.nv))
        rate, drift = np.empty(len(near)), np.empty(len(near))
        shapes = self._shapes
        smoothed = self._smoothed[near]
        if not smoothed.all():
            exact = ~smoothed
            pick = objects[exact]
            r1, r2 = shapes.radius[pick[:, 0]], shapes.radius[pick[:, 1]]
            n = normal[exact]
            a1 = p1[exact] - r1[:, None] * n  # core witnesses: a1 = p1 − r1 n, a2 = p2 + r2 n
            a2 = p2[exact] + r2[:, None] * n
            rho = distance[exact] + r1 + r2  # core distance, = nᵀ(a2 − a1)
            jacobian[exact], rate[exact], drift[exact] = pair_derivatives(
                n, a1, a2, rho, self._slot[pick], shapes.kind[pick], origins[pick], axes[pick],
                shapes.size[pick], shapes.face_start[pick], shapes.face_count[pick],
                shapes.face_normals, shapes.face_offsets, frame_origins, twists, drifts, jacobians,
                FEATURE_TOLERANCE, HULL_FEATURE_TOLERANCE, COPLANAR_ANGLE,
            )  # fmt: skip
        far = np.zeros(len(near), dtype=bool)
        if smoothed.any():
            pick = objects[smoothed]
            within, *values = smoothed_pairs(
                normal[smoothed], self._slot[pick], shapes.vertices, shapes.vertex_start[pick],
                shapes.vertex_count[pick], shapes.radius[pick], origins[pick], axes[pick],
                frame_origins, twists, drifts, jacobians, self.smoothing, margin,
            )  # fmt: skip
            rows = np.flatnonzero(smoothed)
            far[rows[~within]] = True
            keep = rows[within]
            for target, value in zip(
                (distance, p1, p2, normal, jacobian, rate, drift), values, strict=True
            ):
                target[keep] = value[within]
            far[keep[distance[keep] > margin]] = True
        for array in (jacobian, p1, p2, normal):
            array.setflags(write=False)
        rates, drift_values, distances = rate.tolist(), drift.tolist(), distance.tolist()
        return [
            FarPair(self._pairs[k].name, results[i].min_distance)
            if far[i]
            else PairDistance(
                name=self._pairs[k].name,
                distance=distances[i],
                point_on_body_in_world=p1[i],
                point_on_other_in_world=p2[i],
                normal_in_world=normal[i],
                jacobian=jacobian[i : i + 1],
                rate=rates[i],
                drift=drift_values[i],
            )
            for i, k in enumerate(near)
        ]
