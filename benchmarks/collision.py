"""Cost of the collision distances per tick: the Panda's whole geometry (9 mesh hulls, 8 finger
boxes, 44 SRDF self pairs) and a table (16 more pairs), at the states of the self_collision run.

    .venv/bin/python benchmarks/collision.py [--ticks 400]

Prints, in µs per tick (median and p99 over the run's ticks, ``time.perf_counter``):

* distances of every pair: the bodies placed, one ``pinocchio.computeDistances`` (coal in C++);
* the task's evaluation: those distances, then J_d and the drift of the pairs within the task's
  margin (safety + buffer);
* baselines measured in the same run: coal's Python binding called pair by pair (distances
  only), every pair with J_d and the drift, and both of those with exact (unsmoothed) pairs.

The scenario's pairs are smoothed (5 mm): J_d and the drift of a smoothed pair cost a few Newton
steps on its vertices (``taskstack.collision.distance``); pairs within the margin plus the
smoothing's bound are evaluated.

Nothing is asserted: the machine is shared and noisy; the figures go in the notes and docs.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable

import coal
import numpy as np

from taskstack import robots
from taskstack.collision import FarPair
from taskstack.dynamics import DynamicsState
from taskstack.errors import VelocityLimitWarning
from taskstack.plugins import registry
from taskstack.scenarios import run_scenario
from taskstack.scenarios.self_collision import BUFFER, SAFETY, self_and_table


def _times(call: Callable[[DynamicsState], object], states: list[DynamicsState]) -> np.ndarray:
    out = []
    for state in states:
        start = time.perf_counter()
        call(state)
        out.append(time.perf_counter() - start)
    return np.array(out) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=400, help="states timed (spread over the run)")
    args = parser.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", VelocityLimitWarning)
        log = run_scenario("self_collision", simulator="mujoco", plots=False).log
    description = robots.load("panda")
    dynamics = registry().dynamics.get_obj("pinocchio")(description)
    task = self_and_table(description)
    task.bind(dynamics.model)
    model = task.collision_model
    exact_task = self_and_table(description, smoothing=0.0)
    exact_task.bind(dynamics.model)
    exact = exact_task.collision_model
    pick = np.linspace(0, len(log.q) - 1, args.ticks).astype(int)
    states = [dynamics.compute(log.q[i], log.dq[i], model.frames()) for i in pick]
    margin = SAFETY + BUFFER  # the task's default
    bodies = {b.name: b for b in model.bodies}
    others = {o.name: o for o in model.obstacles}
    requests = []
    for name in model.pair_names:
        first, second = name.split("~")
        request = coal.DistanceRequest()
        request.enable_signed_distance = True
        requests.append((bodies[first], bodies.get(second) or others[second], request))
    frame_id = {b.name: dynamics.model.frame_id(b.frame) for b in model.bodies}

    def one_by_one(state: DynamicsState) -> None:
        """coal.distance from Python for every pair (the previous code path's distances)."""

        def transform(body: object) -> coal.Transform3s:
            if body.name in others:
                return coal.Transform3s(body.rotation_in_world, body.position_in_world)
            frame = state.frame(frame_id[body.name])
            rotation = frame.rotation_in_world
            return coal.Transform3s(
                rotation @ body.rotation_in_frame,
                frame.position_in_world + rotation @ body.position_in_frame,
            )

        for first, second, request in requests:
            coal.distance(
                first.shape.coal_geometry(), transform(first), second.shape.coal_geometry(),
                transform(second), request, coal.DistanceResult(),
            )  # fmt: skip

    rows = [
        ("distances, every pair (computeDistances)", lambda s: model.evaluate(s, -1.0)),
        ("task: distances + J_d, drift in margin", lambda s: model.evaluate(s, margin)),
        ("baseline: coal pair by pair from Python", one_by_one),
        ("baseline: every pair with J_d and drift", lambda s: model.evaluate(s, np.inf)),
        ("exact (no smoothing): task", lambda s: exact.evaluate(s, margin)),
        ("exact (no smoothing): every pair, J_d, drift", lambda s: exact.evaluate(s, np.inf)),
    ]
    derived = [sum(not isinstance(p, FarPair) for p in model.evaluate(s, margin)) for s in states]
    print(f"Panda, {len(model.pair_names)} pairs, margin {margin:.2f} m, {len(states)} states")
    print(f"pairs with derivatives per tick: median {np.median(derived):.0f}, max {max(derived)}")
    medians = {}
    for label, call in rows:
        call(states[0])  # warm up
        t = _times(call, states)
        medians[label] = float(np.median(t))
        print(f"{label:42s} median {np.median(t):7.0f} µs   p99 {np.percentile(t, 99):7.0f} µs")
    print(
        "ratios: distances / coal pair by pair "
        f"{medians[rows[0][0]] / medians[rows[2][0]]:.2f}; task / every pair with derivatives "
        f"{medians[rows[1][0]] / medians[rows[3][0]]:.2f}; smoothed / exact: task "
        f"{medians[rows[1][0]] / medians[rows[4][0]]:.2f}, every pair "
        f"{medians[rows[3][0]] / medians[rows[5][0]]:.2f}"
    )


if __name__ == "__main__":
    main()
