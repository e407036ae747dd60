"""Property tests (hypothesis): for random SPD mass matrices, random levels and activations, the
engine's torque is finite, affine in each transitioning block's h (exact IDVA), equal to the
strict hierarchy at the vertices of the h-cube, and equal to the reference engine; the torque
limits keep every limit and change nothing that fits."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taskstack import engine_reference
from taskstack.engine import Block, hierarchy, solve
from taskstack.saturation import TorqueLimits

SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


@st.composite
def stacks(draw: st.DrawFn) -> tuple[np.ndarray, list[list[Block]]]:
    """(A, levels): n in 2..7, 1..4 levels of 1..3 blocks of 1..3 rows, activations in [0, 1]
    with exact 0 and 1 likely, commands up to 10."""
    n = draw(st.integers(2, 7))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n))
    A = X @ X.T + draw(st.floats(0.05, 5.0)) * np.eye(n)
    h_values = st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 1.0))
    levels = []
    for k in range(draw(st.integers(1, 4))):
        level = []
        for i in range(draw(st.integers(1, 3))):
            m = draw(st.integers(1, 3))
            level.append(
                Block(
                    rng.normal(size=(m, n)), rng.normal(size=m) * 10.0, draw(h_values), f"{k}.{i}"
                )
            )
        levels.append(level)
    return A, levels


def _with(levels: list[list[Block]], name: str, h: float) -> list[list[Block]]:
    return [
        [Block(b.jacobian, b.command, h if b.name == name else b.activation, b.name) for b in lv]
        for lv in levels
    ]


def _scale(tau: np.ndarray) -> float:
    return max(1.0, float(np.abs(tau).max()))


@SETTINGS
@given(stacks())
def test_torque_is_finite_and_the_reference_torque(stack):
    A, levels = stack
    fast = solve(A, levels, max_subsets=4096)
    assert np.all(np.isfinite(fast.tau)) and fast.approximated == 0
    reference = engine_reference.solve(A, levels)
    assert np.abs(fast.tau - reference.tau).max() <= 1e-8 * _scale(reference.tau)


@SETTINGS
@given(stacks(), st.data())
def test_torque_is_affine_in_each_activation(stack, data):
    """τ(h) along one block's h, the others fixed: three points on a line (exact IDVA is
    multilinear in the activations)."""
    A, levels = stack
    blocks = [b for lv in levels for b in lv]
    name = data.draw(st.sampled_from([b.name for b in blocks]))
    a, b = sorted(data.draw(st.tuples(st.floats(0.01, 0.99), st.floats(0.01, 0.99))))
    if b - a < 0.05:
        b = min(0.99, a + 0.05)
    taus = [solve(A, _with(levels, name, h), max_subsets=4096).tau for h in (a, (a + b) / 2, b)]
    assert np.abs(taus[1] - 0.5 * (taus[0] + taus[2])).max() <= 1e-7 * _scale(taus[1])


@SETTINGS
@given(stacks(), st.data())
def test_vertices_of_the_h_cube_are_the_strict_hierarchy(stack, data):
    """Every activation at 0 or 1: the torque is the ordinary hierarchy of the blocks at 1."""
    A, levels = stack
    vertex = [
        [Block(b.jacobian, b.command, float(data.draw(st.booleans())), b.name) for b in lv]
        for lv in levels
    ]
    tau = solve(A, vertex).tau
    strict = hierarchy(A, vertex).tau
    assert np.abs(tau - strict).max() <= 1e-9 * _scale(strict)


@SETTINGS
@given(
    st.integers(1, 5),
    st.integers(1, 7),
    st.integers(0, 2**32 - 1),
    st.floats(0.1, 20.0),
)
def test_limits_are_kept_and_what_fits_is_unchanged(count, n, seed, spread):
    rng = np.random.default_rng(seed)
    parts = rng.normal(size=(count, n)) * spread
    limit = np.abs(rng.normal(size=n)) * 5.0 + 0.1
    limits = TorqueLimits(tuple(f"j{i}" for i in range(n)), limit)
    out = limits.enforce(parts)
    assert np.all(np.abs(out.tau) <= limit * (1 + 1e-12))
    assert all(0.0 <= s <= 1.0 for s in out.scale)
    total = parts.sum(axis=0)
    if np.all(np.abs(total) <= limit):
        np.testing.assert_array_equal(out.tau, total)
    else:
        np.testing.assert_allclose(out.tau, np.array(out.scale) @ parts, atol=1e-9)
