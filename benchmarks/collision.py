"""Cost of the collision distances per tick: the Panda's whole geometry (9 mesh hulls, 8 finger
boxes, 44 SRDF self pairs) and a table (16 more pairs), at the states of the self_collision run.

    .venv/bin/python benchmarks/collision.py [--ticks 400]

Prints, in µs per tick (median and p99 over the run's ticks, ``time.perf_counter``):

* the broad phase alone (bounding capsules, every pair at once);
* distances: the broad phase, then coal for the pairs it keeps (no derivatives), with the
  task's margin (safety + buffer + 0.05 m);
* the task's evaluation: distances, then J_d and the drift of the pairs within the margin;
* baselines measured in the same run: every pair given to coal with J_d and the drift (no broad
  phase), and the distances alone of every pair (coal for all 60).

Nothing is asserted: the machine is shared and noisy; the figures go in the notes and docs.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable

import numpy as np

from taskstack import robots
from taskstack.collision import CollisionModel, FarPair, robot_geometry
from taskstack.dynamics import DynamicsState
from taskstack.errors import VelocityLimitWarning
from taskstack.plugins import registry
from taskstack.scenarios import run_scenario
from taskstack.scenarios.self_collision import BUFFER, SAFETY, table
from taskstack.tasks.collision import DEFAULT_MARGIN_BEYOND_BUFFER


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
    geometry = robot_geometry(description)
    base = [b.name for b in geometry.bodies if geometry.moved_by[b.frame] == "universe"]
    model = CollisionModel(
        dynamics.model,
        geometry.bodies,
        [table()],
        geometry.self_pairs,
        [(b, "table") for b in base],
    )
    pick = np.linspace(0, len(log.q) - 1, args.ticks).astype(int)
    states = [dynamics.compute(log.q[i], log.dq[i], model.frames()) for i in pick]
    margin = SAFETY + BUFFER + DEFAULT_MARGIN_BEYOND_BUFFER
    frame_ids = [dynamics.model.frame_id(b.frame) for b in model.bodies]

    def broad(state: DynamicsState) -> None:
        model.lower_bounds([state.frame(i) for i in frame_ids])

    rows = [
        ("broad phase (bounding capsules)", broad),
        ("distances: broad phase + coal", lambda s: model.evaluate(s, margin, -1.0)),
        ("task: distances + J_d, drift in margin", lambda s: model.evaluate(s, margin, margin)),
        ("baseline: every pair, coal only", lambda s: model.evaluate(s, np.inf, -1.0)),
        ("baseline: every pair, J_d and drift", lambda s: model.evaluate(s, np.inf, np.inf)),
    ]
    kept = [sum(not isinstance(p, FarPair) or p.distance is not None
                for p in model.evaluate(s, margin, -1.0)) for s in states]  # fmt: skip
    derived = [sum(not isinstance(p, FarPair) for p in model.evaluate(s, margin, margin))
               for s in states]  # fmt: skip
    print(f"Panda, {len(model.pair_names)} pairs, margin {margin:.2f} m, {len(states)} states")
    print(f"pairs given to coal per tick: median {np.median(kept):.0f}, max {max(kept)}")
    print(f"pairs with derivatives per tick: median {np.median(derived):.0f}, max {max(derived)}")
    baseline = None
    for label, call in rows:
        call(states[0])  # warm up
        t = _times(call, states)
        baseline = float(np.median(t)) if label.startswith("baseline: every pair, J") else baseline
        print(f"{label:42s} median {np.median(t):7.0f} µs   p99 {np.percentile(t, 99):7.0f} µs")
    task = float(np.median(_times(lambda s: model.evaluate(s, margin, margin), states)))
    if baseline:
        print(f"task / every pair with derivatives: {task / baseline:.2f}")


if __name__ == "__main__":
    main()
