"""The self_collision scenario (taskstack.scenarios.self_collision): the Panda with its whole
collision geometry (mesh hulls, finger boxes, 44 SRDF pairs) and a table, in closed loop on both
simulators: every pair held above the safety distance; without the group the links run through
one another."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from taskstack import robots
from taskstack.errors import VelocityLimitWarning
from taskstack.plugins import registry
from taskstack.scenarios import Scenario, run_scenario
from taskstack.scenarios.self_collision import (
    SAFETY,
    SELF_COLLISION,
    reach_in_stack,
    self_and_table,
)


def _smallest_distances(log) -> dict[str, float]:
    """The exact distance of every pair (no broad phase, no smoothing), smallest over every 5th
    tick, m."""
    description = robots.load("panda")
    dynamics = registry().dynamics.get_obj("pinocchio")(description)
    task = self_and_table(description, smoothing=0.0)
    task.bind(dynamics.model)
    model = task.collision_model
    smallest: dict[str, float] = {}
    for q in log.q[::5]:
        for pair in model.evaluate(dynamics.compute(q, np.zeros(7), model.frames())):
            smallest[pair.name] = min(smallest.get(pair.name, np.inf), pair.distance)
    return smallest


@pytest.mark.parametrize("simulator", ["mujoco", "pybullet"])
def test_the_panda_holds_every_self_pair_and_the_table_apart(simulator):
    """Measured on both: smallest exact distance 0.062 m (link2–link5) against d_s = 0.03 m,
    fingers 0.080 m above the table; no joint over its velocity limit (0.85 of it at most)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", VelocityLimitWarning)
        result = run_scenario("self_collision", simulator=simulator, plots=False)
    smallest = _smallest_distances(result.log)
    assert len(smallest) == 44 + 16  # SRDF pairs, and every moving body against the table
    assert min(smallest.values()) > SAFETY
    assert min(v for k, v in smallest.items() if k.endswith("~table")) > SAFETY
    assert np.all(np.isfinite(result.log.tau))


def test_without_the_group_the_links_collide():
    """The same reach without collision avoidance: link2 runs 13 cm into link5."""
    scenario = Scenario(
        lambda context: reach_in_stack(context, avoid=False),
        duration=SELF_COLLISION.duration,
        robot="panda",
    )
    result = run_scenario(scenario, simulator="integrator", plots=False)
    smallest = _smallest_distances(result.log)
    assert smallest["panda_link2_0~panda_link5_0"] < -0.1


def test_the_torque_is_continuous_on_the_hulls():
    """Smoothed pairs (the scenario's ε = 5 mm): halving the control period halves the largest
    torque step between ticks (continuous; measured 1.16 → 0.58 N·m; at ε = 1 mm 5.6 → 3.0).
    Exact pairs (smoothing 0) jump where hull edges trade places: 19.6 N·m at 2 ms and 20.8 at
    1 ms (not run here)."""
    steps = []
    for period in (0.002, 0.001):
        scenario = Scenario(
            reach_in_stack, duration=SELF_COLLISION.duration, robot="panda", control_period=period
        )
        tau = run_scenario(scenario, simulator="integrator", plots=False).log.tau
        steps.append(float(np.abs(np.diff(tau, axis=0)).max()))
    assert steps[1] < 0.65 * steps[0] and steps[0] < 2.0, steps
