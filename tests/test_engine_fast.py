"""The fast engine's own features: agreement with the reference through batches, filters and
empty levels; the work bound (continuous, exact at the vertices, reported); TransitionPlan.

Every identity of ``tests/test_engine.py`` already runs on both engines; this file covers what only
the fast engine has.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest

from taskstack import engine_reference
from taskstack.engine import (
    DEFAULT_MAX_SUBSETS,
    Block,
    FilteredLevel,
    SingularFilter,
    TransitionPlan,
    solve,
)
from taskstack.errors import ValueRangeError

RTOL = 1e-9


def random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    X = rng.normal(size=(n, n))
    return X @ X.T + n * np.eye(n)


def random_stack(
    rng: np.random.Generator, n: int, shape: list[tuple[int, ...]], moving: int, filtered: set[int]
) -> list:
    """Levels of blocks of the given row counts; ``moving`` random blocks get 0 < h < 1, one gets
    h = 0; the levels in ``filtered`` get a SingularFilter with a band around their smallest σ."""
    blocks = [
        [Block(rng.normal(size=(m, n)), rng.normal(size=m) * 3.0) for m in level] for level in shape
    ]
    keys = [(k, i) for k, level in enumerate(shape) for i in range(len(level))]
    chosen = rng.permutation(len(keys))[: moving + 1]
    for j, index in enumerate(chosen):
        k, i = keys[index]
        h = 0.0 if j == moving else float(rng.uniform(0.05, 0.95))
        b = blocks[k][i]
        blocks[k][i] = Block(b.jacobian, b.command, h)
    levels: list = []
    for k, level in enumerate(blocks):
        if k in filtered:
            levels.append(FilteredLevel(level, SingularFilter(sigma_high=3.0, sigma_low=0.5)))
        else:
            levels.append(level)
    return levels


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b)))


CASES = [
    # n, level shapes (rows per block), moving blocks, filtered levels
    (7, [(1, 1, 1), (3,), (3,), (7,)], 3, set()),
    (7, [(1, 1, 1, 1), (3,), (3,), (7,)], 4, {1}),
    (6, [(2,), (3, 1), (3,), (1,), (6,)], 5, {2}),
    (7, [(1,) * 6, (3,), (3,), (7,)], 6, set()),
    (5, [(2, 2), (3,), (5,)], 2, {0, 1}),
    (7, [(), (3,), (), (3,), (7,)], 1, set()),  # empty levels
    (4, [(3, 2), (4,)], 2, {0}),  # a level with more rows than joints
]


@pytest.mark.parametrize(("seed", "case"), list(itertools.product(range(8), range(len(CASES)))))
def test_fast_engine_equals_reference(seed, case):
    n, shape, moving, filtered = CASES[case]
    rng = np.random.default_rng(100 * case + seed)
    A = random_spd(rng, n)
    levels = random_stack(rng, n, shape, moving, filtered)
    fast = solve(A, levels, max_subsets=4096)
    reference = engine_reference.solve(A, levels)
    assert fast.approximated == 0
    assert relative(fast.tau, reference.tau) <= RTOL
    assert (fast.transitioning, fast.dropped) == (reference.transitioning, reference.dropped)
    for got, want in zip(fast.levels, reference.levels, strict=True):
        assert (got.dim, got.rank) == (want.dim, want.rank)
        assert got.residual == pytest.approx(want.residual, rel=1e-7, abs=1e-9)
        np.testing.assert_allclose(np.array(got.directions), np.array(want.directions), atol=1e-9)


@pytest.mark.parametrize(("seed", "case"), list(itertools.product(range(4), range(len(CASES)))))
def test_level_parts_sum_to_the_torque_of_the_first_levels(seed, case):
    """``parts=True``: each level's part of τ; the first k parts sum to the reference's torque of
    the first k levels alone (the levels below act in their null space), on every path."""
    n, shape, moving, filtered = CASES[case]
    rng = np.random.default_rng(100 * case + seed)
    A = random_spd(rng, n)
    levels = random_stack(rng, n, shape, moving, filtered)
    fast = solve(A, levels, max_subsets=4096, parts=True)
    assert solve(A, levels, max_subsets=4096).level_tau is None  # only when asked
    assert fast.level_tau.shape == (len(levels), n)
    np.testing.assert_allclose(fast.level_tau.sum(axis=0), fast.tau, rtol=1e-9, atol=1e-9)
    cumulative = np.cumsum(fast.level_tau, axis=0)
    for k in range(len(levels)):
        assert relative(cumulative[k], engine_reference.solve(A, levels[: k + 1]).tau) <= RTOL


def test_stops_where_no_freedom_is_left():
    """A full-rank level takes every degree of freedom: the levels below are not solved, and
    their transitions are not branched."""
    rng = np.random.default_rng(3)
    A = random_spd(rng, 5)
    below = [Block(rng.normal(size=(1, 5)), rng.normal(size=1), 0.5) for _ in range(4)]
    levels = [[Block(np.eye(5), rng.normal(size=5))], below]
    fast = solve(A, levels)
    reference = engine_reference.solve(A, levels)
    assert fast.subsets_evaluated == 1 and reference.subsets_evaluated == 16
    assert relative(fast.tau, reference.tau) <= RTOL
    assert [d.rank for d in fast.levels] == [5, 0]


# --------------------------------------------------------------------------------------------------
# The work bound
# --------------------------------------------------------------------------------------------------


def one_level(rng: np.random.Generator, n: int, count: int, h: list[float]) -> tuple:
    """A mass matrix and [[count 1-D blocks named b0..], [posture]], activations h."""
    A = random_spd(rng, n)
    rows = rng.normal(size=(count, n))
    f = rng.normal(size=count) * 5.0
    level = [Block(rows[i : i + 1], f[i : i + 1], h[i], f"b{i}") for i in range(count)]
    return A, [level, [Block(np.eye(n), rng.normal(size=n), 1.0, "posture")]], rows, f


def with_h(levels: list, h: list[float]) -> list:
    top = [Block(b.jacobian, b.command, hi, b.name) for b, hi in zip(levels[0], h, strict=True)]
    return [top, levels[1]]


def test_bound_reached_is_reported_and_bounded():
    rng = np.random.default_rng(5)
    h = [0.3, 0.6, 0.45, 0.8, 0.2]
    A, levels, _, _ = one_level(rng, 7, 5, h)
    result = solve(A, levels, max_subsets=8)
    # 2 exact and 3 chained: 2^2 + 3 = 7 leaves (a third exact block would make 2^3 + 2 = 10).
    assert result.approximated == 3 and result.transitioning == 5
    assert result.subsets_evaluated == 7
    exact = solve(A, levels, max_subsets=32)
    assert exact.approximated == 0 and exact.subsets_evaluated == 32
    reference = engine_reference.solve(A, levels)
    assert relative(exact.tau, reference.tau) <= RTOL
    # The approximation is the expectation under another coupling: close, not equal.
    error = relative(result.tau, reference.tau)
    assert 0.0 < error < 0.2


def test_bound_is_exact_at_the_vertices_and_reports_every_chained_block():
    """At every vertex of the h-cube the draw is deterministic, so any coupling is exact there.
    A chained block is correlated with the exact ones (through the order of their pieces of U):
    reported, even alone; chained blocks alone (no exact one) are exact when there is one."""
    rng = np.random.default_rng(6)
    A, levels, _, _ = one_level(rng, 6, 4, [0.5] * 4)
    plan = {"b0", "b1"}  # b2, b3 chained
    for vertex in itertools.product((0.0, 1.0), repeat=2):
        lv = with_h(levels, [0.3, 0.7, *vertex])
        bounded = solve(A, lv, exact=plan)
        assert relative(bounded.tau, engine_reference.solve(A, lv).tau) <= RTOL
    lv = with_h(levels, [0.3, 0.7, 0.4, 1.0])
    bounded = solve(A, lv, exact=plan)  # 2 exact + 1 chained: 2^2 + 1 leaves
    assert bounded.approximated == 1 and bounded.subsets_evaluated == 5
    assert relative(bounded.tau, engine_reference.solve(A, lv).tau) > 1e-6
    lv = with_h(levels, [1.0, 1.0, 0.4, 1.0])
    alone = solve(A, lv, exact=set())  # one chained block and nothing else: independent
    assert alone.approximated == 0
    assert relative(alone.tau, engine_reference.solve(A, lv).tau) <= RTOL


def test_bound_keeps_the_torque_continuous_in_every_h():
    """Sweep each activation through (0, 1) with the others fixed, over the bound: the torque is
    continuous (refining the grid shrinks the largest step: no jump) and piecewise affine in each
    h, with kinks only where a chained cut crosses the end of a piece of U; an approximated block
    at h = 0 is exactly absent."""
    rng = np.random.default_rng(7)
    h0 = [0.35, 0.6, 0.25, 0.7, 0.5]
    A, levels, _, _ = one_level(rng, 7, 5, h0)
    plan_exact = {"b0", "b1"}  # a plan: b0, b1 exact; b2..b4 in the ordered coupling

    def sweep(j: int, points: int) -> np.ndarray:
        taus = []
        for value in np.linspace(0.0, 1.0, points):
            h = list(h0)
            h[j] = float(value)
            taus.append(solve(A, with_h(levels, h), exact=plan_exact, max_subsets=4).tau)
        return np.array(taus)

    for j in range(5):
        coarse, fine = sweep(j, 41), sweep(j, 161)
        scale = np.abs(fine).max()
        steps_coarse = np.abs(np.diff(coarse, axis=0)).max()
        steps_fine = np.abs(np.diff(fine, axis=0)).max()
        assert steps_coarse <= 0.2 * scale
        assert steps_fine <= 0.3 * steps_coarse  # 4× finer grid, ~4× smaller steps: no jump
        # Piecewise affine: the kinks are few (one per breakpoint of U the swept h crosses).
        kinks = np.abs(np.diff(fine, 2, axis=0)).max(axis=1) > 1e-9 * scale
        assert np.count_nonzero(kinks) <= 2 * 8
    # An approximated block at h = 0 is exactly absent.
    h = list(h0)
    h[4] = 0.0
    reduced = [levels[0][:4], levels[1]]
    bounded = solve(A, with_h(levels, h), exact=plan_exact, max_subsets=4).tau
    np.testing.assert_allclose(
        bounded,
        solve(A, with_h(reduced, h[:4]), exact=plan_exact, max_subsets=4).tau,
        rtol=1e-12,
        atol=1e-12,
    )


def test_bound_error_against_the_exact_form():
    """What the chained coupling costs, measured: over random stacks and activations, the
    relative torque error of 2 exact + 3 chained blocks against exact IDVA (reported in
    docs/performance.md)."""
    errors = []
    for seed in range(20):
        rng = np.random.default_rng(1000 + seed)
        h = list(rng.uniform(0.05, 0.95, size=5))
        A, levels, _, _ = one_level(rng, 7, 5, h)
        bounded = solve(A, levels, exact={"b0", "b1"})
        assert bounded.approximated == 3
        errors.append(relative(bounded.tau, engine_reference.solve(A, levels).tau))
    # measured: median 0.17, max 0.84 (random, strongly conflicting 1-D blocks at one level; the
    # product coupling it replaced, chained blocks independent of the exact ones at 2^e (s + 1)
    # leaves instead of 2^e + s: median 0.048, max 0.57)
    assert 0.0 < float(np.median(errors)) < 0.3 and max(errors) < 1.0


def test_no_hang_with_many_fading_directions_and_blocks():
    """10 + 10 fading directions in two filtered levels and 20 blocks in transition took the
    reference minutes; the bound makes it a bounded, reported approximation."""
    rng = np.random.default_rng(8)
    n = 24
    A = random_spd(rng, n)
    band = SingularFilter(sigma_high=0.02, sigma_low=0.01)

    def fading(count: int) -> np.ndarray:
        U, _ = np.linalg.qr(rng.normal(size=(n, n)))
        sigma = np.linspace(0.012, 0.018, count)
        L = np.linalg.cholesky(A)
        return (U[:count].T * np.sqrt(sigma)).T @ L.T  # J A⁻¹ Jᵀ = diag(σ) for J = √σ Uᵀ Lᵀ

    blocks = [Block(rng.normal(size=(1, n)), rng.normal(size=1), 0.5, f"c{i}") for i in range(20)]
    levels = [
        blocks,
        FilteredLevel([Block(fading(10), np.ones(10))], band),
        FilteredLevel([Block(fading(10), np.ones(10))], band),
        [Block(np.eye(n), np.zeros(n))],
    ]
    start = time.perf_counter()
    result = solve(A, levels)
    elapsed = time.perf_counter() - start
    assert np.all(np.isfinite(result.tau)) and result.approximated > 0
    # The blocks' coupling is bounded (2^5 + 15 chained = 47 leaves for DEFAULT_MAX_SUBSETS =
    # 64); the fading directions multiply each branch by their ordered coupling (measured: 10 633
    # solves, 0.7 s here). In the controller the plan's fading factor makes blocks demote instead.
    assert DEFAULT_MAX_SUBSETS == 64 and result.subsets_evaluated <= 12_000
    assert elapsed < 60.0  # a hang guard, not a benchmark


# --------------------------------------------------------------------------------------------------
# TransitionPlan
# --------------------------------------------------------------------------------------------------


def test_plan_roles_stick_while_in_transition():
    plan = TransitionPlan(max_subsets=8)
    assert plan.update(["a", "b"]).exact == {"a", "b"}
    assert plan.update(["a", "b", "c"]).exact == {"a", "b", "c"}  # 2^3 = 8
    assert plan.update(["a", "b", "c", "d", "e"]).exact == {"a", "b", "c"}
    assert plan.surplus == {"d", "e"}
    # "a" leaves: "d" and "e" keep their role (a promotion would jump); a newcomer takes the room.
    assert plan.update(["b", "c", "d", "e"]).exact == {"b", "c"}
    assert plan.update(["b", "c", "d", "e", "f"]).exact == {"b", "c"}  # 2^3 + 2 > 8: chained
    assert plan.surplus == {"d", "e", "f"}
    assert plan.update([]).exact == frozenset() and plan.surplus == frozenset()
    assert plan.update(["x"]).exact == {"x"}
    plan.reset()
    assert plan.exact == frozenset()
    with pytest.raises(ValueRangeError, match="max_subsets must be >= 1"):
        TransitionPlan(0)
    with pytest.raises(ValueRangeError, match="max_subsets must be an int"):
        TransitionPlan(2.5)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError, match="demotion_time must be a time > 0"):
        TransitionPlan(8, demotion_time=0.0)


def test_plan_demotes_one_block_at_a_time_back_within_the_bound():
    """Bound 8: a, b, c exact (2^3 = 8 leaves); four more enter chained (8 + 4 = 12). With the
    time, the plan blends the exact block last in stack order into the chained coupling over
    demotion_time, then the next, until 2^e + s ≤ 8."""
    plan = TransitionPlan(max_subsets=8, demotion_time=0.1)
    assert plan.update(["a", "b", "c"], t=0.0).exact == {"a", "b", "c"} and plan.cost() == 8
    moving = ["a", "b", "c", "d", "e", "f", "g"]
    roles = plan.update(moving, t=0.0)
    assert plan.surplus == {"d", "e", "f", "g"} and plan.cost() == 12
    assert roles.exact == {"a", "b", "c"} and roles.demoting == "c" and roles.weight == 0.0
    assert plan.update(moving, t=0.05).weight == pytest.approx(0.5)
    roles = plan.update(moving, t=0.1)  # c done: 4 + 5 = 9 > 8, b starts
    assert roles.exact == {"a", "b"} and roles.demoting == "b" and roles.weight == 0.0
    roles = plan.update(moving, t=0.2)  # b done: 2 + 6 = 8
    assert roles == ({"a"}, None, 0.0) and plan.cost() == 8
    # Blocks at lower levels are multiplied by the exact ones above: N ← N 2^e_k + c_k.
    plan = TransitionPlan(max_subsets=64)
    plan.update(["a", "b", "x"], levels=[0, 0, 1])
    assert plan.exact == {"a", "b", "x"} and plan.cost() == 8
    plan = TransitionPlan(max_subsets=6)
    plan.update(["a", "b", "x"], levels=[0, 1, 1])  # a exact (2 · 1 + 2 = 4), b (2 · 2 + 1 = 5)
    assert plan.exact == {"a", "b"} and plan.cost() == 5
    # A block being demoted that leaves transition ends its blend (it is at h = 0 or 1).
    plan = TransitionPlan(max_subsets=8, demotion_time=0.1)
    plan.update(["a", "b", "c"], t=0.0)
    assert plan.update(moving, t=0.0).demoting == "c"
    roles = plan.update(["a", "b", "d", "e", "f", "g"], t=0.05)  # 4 + 4 = 8: within the bound
    assert roles == ({"a", "b"}, None, 0.0) and plan.cost() == 8


def tall_stack(rng: np.random.Generator, n: int, h: list[float]) -> tuple:
    """A mass matrix and three levels that the one-factorisation path cannot take (the upper
    levels have more rows than joints): [lock rows, 2-D blocks b0, b1 (h[0], h[1])], [1-D blocks
    b2.. (h[2:])], [posture]."""
    A = random_spd(rng, n)
    top = [Block(rng.normal(size=(n - 2, n)), rng.normal(size=n - 2), 1.0, "lock")]
    top += [Block(rng.normal(size=(2, n)), rng.normal(size=2), h[i], f"b{i}") for i in (0, 1)]
    middle = [
        Block(rng.normal(size=(1, n)), rng.normal(size=1), hi, f"b{i}")
        for i, hi in enumerate(h[2:], start=2)
    ]
    return A, [top, middle, [Block(np.eye(n), rng.normal(size=n), 1.0, "posture")]]


@pytest.mark.parametrize("stack", ["one level", "tall", "filtered"])
def test_demotion_blend_goes_continuously_from_one_coupling_to_the_other_at_the_cost_of_one(stack):
    """During a demotion the demoting block's cut moves from the exact one to the chained one
    with λ: the torque is τ(before) at λ = 0, τ(after) at λ = 1, continuous in λ between, and
    computed on the first coupling's leaves (no extra work)."""
    rng = np.random.default_rng(12)
    h = [0.3, 0.6, 0.45, 0.8, 0.2]
    if stack == "one level":
        A, levels, _, _ = one_level(rng, 7, 5, h)  # the one-factorisation path
    else:
        A, levels = tall_stack(rng, 6, h)  # the batched tree
        if stack == "filtered":  # fading directions above: the tree's branches are regrouped
            sigma = np.linalg.eigvalsh(
                levels[0][0].jacobian @ np.linalg.solve(A, levels[0][0].jacobian.T)
            )
            band = SingularFilter(
                sigma_high=float(sigma[1]) * 1.01, sigma_low=float(sigma[0]) * 0.5
            )
            levels[0] = FilteredLevel(levels[0], band)
    exact = {"b0", "b1", "b2"}
    first = solve(A, levels, exact=exact, max_subsets=4096)
    before = first.tau
    if stack != "filtered":
        assert first.subsets_evaluated == 2**3 + 2 and first.approximated == 2
    after = solve(A, levels, exact=exact - {"b2"}, max_subsets=4096).tau
    assert np.linalg.norm(after - before) > 1e-3 * np.linalg.norm(before)  # a real change
    blend = dict(exact=exact, demoting="b2", max_subsets=4096)
    start = solve(A, levels, **blend, demotion_weight=0.0).tau
    np.testing.assert_allclose(start, before, rtol=1e-13, atol=1e-12)

    def path(points: int) -> np.ndarray:
        taus = []
        for weight in np.linspace(0.0, 1.0, points):
            middle = solve(A, levels, **blend, demotion_weight=float(weight))
            assert middle.subsets_evaluated <= first.subsets_evaluated
            if 0.0 < weight < 1.0:  # the demoting block is coupled with the chained ones too
                assert middle.approximated == first.approximated + 1
            taus.append(middle.tau)
        return np.array(taus)

    coarse, fine = path(21), path(81)
    np.testing.assert_allclose(fine[-1], after, rtol=1e-11, atol=1e-11)
    steps_coarse = np.abs(np.diff(coarse, axis=0)).max()
    assert np.abs(np.diff(fine, axis=0)).max() <= 0.35 * steps_coarse  # no jump in λ


def test_fading_directions_keep_their_coupling_when_a_block_above_starts_fading():
    """Three fading directions of a filtered level, a block above entering transition: the
    directions are combined the same way before and after (a fixed number per branch), so the
    torque is continuous as the block's h leaves 0."""
    rng = np.random.default_rng(11)
    n = 6
    A = random_spd(rng, n)
    L = np.linalg.cholesky(A)
    U, _ = np.linalg.qr(rng.normal(size=(n, n)))
    sigma = np.array([0.012, 0.015, 0.018])
    J = (U[:3].T * np.sqrt(sigma)).T @ L.T  # J A⁻¹ Jᵀ = diag(σ): three directions in the band
    band = SingularFilter(sigma_high=0.02, sigma_low=0.01)
    above = rng.normal(size=(1, n)) * 1e-3  # a weak row: barely changes the directions below

    def tau(h: float, max_subsets: int) -> np.ndarray:
        levels = [
            [Block(above, np.ones(1), h, "above")],
            FilteredLevel([Block(J, rng_f)], band),
            [Block(np.eye(n), np.zeros(n))],
        ]
        return solve(A, levels, max_subsets=max_subsets).tau

    rng_f = np.array([1.0, -2.0, 0.5])
    for bound in (2, 4, 256):  # tight bounds included: the directions' room does not depend on it
        at_zero, just_in = tau(0.0, bound), tau(1e-9, bound)
        assert np.abs(just_in - at_zero).max() <= 1e-6 * max(1.0, np.abs(at_zero).max())
        reference = engine_reference.solve(
            A,
            [[Block(above, np.ones(1), 1e-9)], FilteredLevel([Block(J, rng_f)], band),
             [Block(np.eye(n), np.zeros(n))]],
        ).tau  # fmt: skip
        assert relative(just_in, reference) <= 1e-6


# --------------------------------------------------------------------------------------------------
# Regressions found in review
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(12))
def test_a_level_of_zero_rows_does_nothing(seed):
    """A task whose Jacobian is zero (a frame fixed to the base) has rank 0: the levels below
    keep every degree of freedom, with more of its rows than free ones, on every path."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 8))
    k = int(rng.integers(1, n))
    X = rng.normal(size=(n, n))
    A = X @ X.T + n * np.eye(n)
    top = Block(rng.normal(size=(k, n)), rng.normal(size=k))
    bottom = Block(np.eye(n), rng.normal(size=n))
    for h_top, h_zero in ((1.0, 1.0), (0.4, 1.0), (1.0, 0.7)):
        levels = [
            [Block(top.jacobian, top.command, h_top)],
            [Block(np.zeros((n - k + 1, n)), np.ones(n - k + 1), h_zero)],
            [bottom],
        ]
        fast, reference = solve(A, levels), engine_reference.solve(A, levels)
        assert relative(fast.tau, reference.tau) <= RTOL
        assert [d.rank for d in fast.levels] == [d.rank for d in reference.levels]


def test_vanishing_activations_give_finite_torque():
    """Products of activations below the smallest double: empty nodes weigh 0, no 0/0."""
    rng = np.random.default_rng(2)
    A = random_spd(rng, 4)

    def block(h: float) -> Block:
        return Block(rng.normal(size=(1, 4)), rng.normal(size=1), h)

    levels = [[block(1e-170), block(1e-170)], [block(0.5)], [block(1.0), block(1.0)]]
    fast, reference = solve(A, levels), engine_reference.solve(A, levels)
    assert np.all(np.isfinite(fast.tau)) and relative(fast.tau, reference.tau) <= RTOL
    assert all(math.isfinite(d.residual) for d in fast.levels)


def test_no_block_is_made_exact_during_a_demotion():
    """A block entering transition while another is being demoted is chained, so that the
    demoting block stays the last exact one in stack order and its blend goes on."""
    plan = TransitionPlan(max_subsets=9, demotion_time=0.1)
    plan.update(["w", "x", "z"], t=0.0, levels=[0, 0, 1], fading=1.2)  # z: 8 · 1.2 > 9, chained
    assert plan.exact == {"w", "x"} and plan.surplus == {"z"}
    roles = plan.update(["w", "x", "z"], t=0.01, levels=[0, 0, 1], fading=2.0)  # 5 · 2 > 9
    assert roles.demoting == "x" and roles.weight == 0.0
    # φ falls back and y enters after x in stack order: y exact would cost 2^3 + 1 = 9 ≤ 9, but
    # x would no longer be the last exact block and its blend would stop with a jump.
    roles = plan.update(["w", "x", "y", "z"], t=0.03, levels=[0, 0, 0, 1], fading=1.0)
    assert "y" in plan.surplus and roles.demoting == "x" and 0.0 < roles.weight < 1.0


def test_a_silent_filter_takes_the_fused_path_with_the_references_result():
    """A filtered level whose every direction is above sigma_high (in every branch) changes
    nothing: the one-factorisation path takes it, with the reference's τ and (σ, 1) diagnostics,
    with and without transitions and row weights."""
    rng = np.random.default_rng(12)
    n = 7
    A = random_spd(rng, n)
    for h, weights in (
        (1.0, None),
        (0.4, None),
        (1.0, [np.full(3, 2.0)]),
        (0.6, [np.array([1.0, 2.0, 3.0])]),
    ):
        J = rng.normal(size=(3, n))
        band = SingularFilter(sigma_high=1e-4, sigma_low=1e-5)
        levels = [
            [Block(rng.normal(size=(1, n)), rng.normal(size=1), 0.5, "top")],
            FilteredLevel([Block(J, rng.normal(size=3), h, "pose")], band, weights),
            [Block(np.eye(n), rng.normal(size=n), 1.0, "posture")],
        ]
        fast = solve(A, levels)
        reference = engine_reference.solve(A, levels)
        np.testing.assert_allclose(fast.tau, reference.tau, rtol=RTOL, atol=1e-10)
        np.testing.assert_allclose(
            [s for s, _ in fast.levels[1].directions],
            [s for s, _ in reference.levels[1].directions],
            rtol=1e-8,
        )
        assert all(h_dir == 1.0 for _, h_dir in fast.levels[1].directions)


def test_silent_filters_keep_the_row_weights_metric():
    """Regressions (a review's): where a silent filtered level drops a direction, or its weights
    move a direction across the rank threshold, the fast paths solve it in the weighted metric,
    as the reference does (before: the unweighted least-squares compromise, and a direction kept
    or dropped by the unweighted threshold — τ off by O(1), or 1e4)."""
    # two rows that coincide in the null space of the level above, weights 1 and 3
    levels = [
        [Block(np.array([[1.0, 0, 0]]), np.array([0.5]))],
        FilteredLevel(
            [Block(np.array([[1.0, 1.0, 0]]), np.array([1.0])),
             Block(np.array([[2.0, 1.0, 0]]), np.array([0.0]))],
            SingularFilter(sigma_high=0.02, sigma_low=0.01),
            [np.array([1.0]), np.array([3.0])],
        ),
        [Block(np.eye(3), np.zeros(3))],
    ]  # fmt: skip
    A = np.diag([1.0, 2.0, 3.0])
    np.testing.assert_allclose(solve(A, levels).tau, engine_reference.solve(A, levels).tau)
    # weights that put one row below (or above) the weighted rank threshold
    band = SingularFilter(sigma_high=0.02, sigma_low=0.01)
    J, f = np.array([[1.0, 0, 0], [0, 1.0, 0]]), np.array([1.0, 1.0])
    for w, rows in ((np.array([1e5, 1.0]), J), (np.array([1.0, 1e5]), J * [[1.0], [1e-5]])):
        for below in ([], [[Block(np.eye(3), np.zeros(3))]]):
            lv = [FilteredLevel([Block(rows, f)], band, [w]), *below]
            fast, ref = solve(np.eye(3), lv), engine_reference.solve(np.eye(3), lv)
            np.testing.assert_allclose(fast.tau, ref.tau, atol=1e-9)
            np.testing.assert_allclose(fast.levels[0].directions, ref.levels[0].directions)
