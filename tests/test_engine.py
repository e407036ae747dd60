"""Tests of the engines — :mod:`taskstack.engine` (the fast one) and
:mod:`taskstack.engine_reference` — against independent re-implementations of the spec's math.

Every test runs on both engines (the autouse fixture ``engine`` sets the module's ``solve`` and
``hierarchy``); the tests of one engine's own options name it. The fast engine's own features (the
work bound, agreement with the reference through batches and filters) are in
``tests/test_engine_fast.py``.

Everything the engine computes is recomputed here from ``docs/idva-spec.md`` §2–§3 without touching
the engine's private functions:

* :func:`own_hierarchy`  — the ordinary hierarchical controller τ*(S) by (12′), truncated
  pseudo-inverse via ``eigh`` with a relative threshold;
* :func:`own_idva`       — the memoised IDVA recursion (16) over *all* tasks, every value labelled
  by its exclusion set, τ(∅) = 0, tasks at h = 1 never branch;
* :func:`own_cascade`    — a lexicographic least-squares cascade in u = L⁻¹τ (A = L Lᵀ), by SVD
  null-space parametrisation; it shares nothing with the (12′) recursion;
* :func:`three_task_formulas` — the paper's explicit formulas (13)–(20) for [[c], [t1, t2]].

Random instances come from ``np.random.default_rng(seed)``; each is drawn until its numerical ranks
are unambiguous (every eigenvalue of every level's M A⁻¹ Mᵀ is either ≤ 1e-12 or ≥ 1e-5 times the
level's tr(J A⁻¹ Jᵀ), for every subset of tasks the tests switch), so that "rank" means one thing
for all the solvers compared.
"""

from __future__ import annotations

import functools
import itertools
import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
import pytest
import scipy.linalg

from taskstack import engine as fast_engine
from taskstack import engine_reference
from taskstack.engine import (
    Block,
    EngineResult,
    FilteredLevel,
    LevelDiagnostics,
    SingularFilter,
)
from taskstack.errors import (
    ActivationError,
    MassMatrixError,
    NonFiniteError,
    ShapeError,
    TaskstackError,
    TooManyTransitionsError,
    ValueRangeError,
)

#: Relative tolerance of every identity, relative to the torque (or task-acceleration) scale.
RTOL = 1e-9
#: The engine's default truncation threshold, restated (spec §2: relative eigenvalue threshold).
RANK_RTOL = 1e-9
#: Eigenvalue ratios (to tr(J A⁻¹ Jᵀ)) that an instance must avoid, so numerical rank is clear-cut.
NULL_RATIO, LIVE_RATIO = 1e-12, 1e-5

KINDS = ("feasible", "deficient", "overdetermined", "posture")
SEEDS = range(6)

Key = tuple[int, int]  # (level index, block index within the level)

ENGINES = {"fast": fast_engine, "reference": engine_reference}
solve = fast_engine.solve  # set per test by the fixture ``engine``
hierarchy = fast_engine.hierarchy
ENGINE = "fast"


@pytest.fixture(autouse=True, params=sorted(ENGINES))
def engine(request):
    """Run the test on each engine."""
    global solve, hierarchy, ENGINE
    module = ENGINES[request.param]
    solve, hierarchy, ENGINE = module.solve, module.hierarchy, request.param
    yield request.param
    solve, hierarchy, ENGINE = fast_engine.solve, fast_engine.hierarchy, "fast"


def assert_solves(result: EngineResult, expected: int) -> None:
    """The reference evaluates every subset; the fast engine stops where no degree of freedom is
    left, so it evaluates at most as many (and at least one)."""
    if ENGINE == "reference":
        assert result.subsets_evaluated == expected
    else:
        assert 1 <= result.subsets_evaluated <= expected


# --------------------------------------------------------------------------------------------------
# Instances
# --------------------------------------------------------------------------------------------------


@dataclass
class Task:
    """One task of a test stack: Jacobian J (m, n), compensated command f̂ (m,), activation h."""

    J: np.ndarray
    f: np.ndarray
    h: float = 1.0
    deficient: bool = False


@dataclass
class Instance:
    """A mass matrix and a stack of levels (index 0 highest) of :class:`Task`."""

    A: np.ndarray
    stack: list[list[Task]]
    kind: str = ""
    moving: list[Key] = field(default_factory=list)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def task_keys(self) -> list[Key]:
        return [(k, i) for k, level in enumerate(self.stack) for i in range(len(level))]

    def task(self, key: Key) -> Task:
        return self.stack[key[0]][key[1]]

    def replaced(self, h: dict[Key, float]) -> Instance:
        """Copy with the activations of the keys in ``h`` replaced."""
        stack = [
            [Task(t.J, t.f, h.get((k, i), t.h), t.deficient) for i, t in enumerate(level)]
            for k, level in enumerate(self.stack)
        ]
        return Instance(self.A, stack, self.kind, list(self.moving))

    def without(self, key: Key) -> Instance:
        """Copy with one task removed from the stack (its level may become empty)."""
        stack = [
            [t for i, t in enumerate(level) if (k, i) != key] for k, level in enumerate(self.stack)
        ]
        return Instance(self.A, stack, self.kind)

    def blocks(self) -> list[list[Block]]:
        return [[Block(t.J, t.f, t.h) for t in level] for level in self.stack]

    def engine(self, **options: object) -> EngineResult:
        return solve(self.A, self.blocks(), **options)

    def torque_scale(self) -> float:
        return max(1.0, float(np.linalg.norm(own_star(self, set(self.task_keys())))))


def random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random SPD matrix, condition number 10..100, eigenvalues of order 0.2..100."""
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    eigenvalues = rng.uniform(0.2, 1.0) * np.geomspace(1.0, rng.uniform(10.0, 100.0), n)
    a = (q * eigenvalues) @ q.T
    return 0.5 * (a + a.T)


def random_task(rng: np.random.Generator, m: int, n: int, deficient: bool) -> Task:
    if deficient:  # J = B C with inner dimension r < m: rank r
        r = int(rng.integers(1, m))
        J = rng.standard_normal((m, r)) @ rng.standard_normal((r, n))
    else:
        J = rng.standard_normal((m, n))
    return Task(J, 3.0 * rng.standard_normal(m), 1.0, deficient)


def stacked_rank(levels: Iterable[list[Task]]) -> int:
    rows = [t.J for level in levels for t in level]
    return int(np.linalg.matrix_rank(np.vstack(rows))) if rows else 0


def is_overdetermined(inst: Instance) -> bool:
    """Some level has more rows than the DOF the levels above leave."""
    for k, level in enumerate(inst.stack):
        rows = sum(t.J.shape[0] for t in level)
        if rows > inst.n - stacked_rank(inst.stack[:k]):
            return True
    return False


def _draw(rng: np.random.Generator, kind: str, n_moving: int, n_zero: int) -> Instance | None:
    n = int(rng.integers(5, 10))
    A = random_spd(rng, n)
    n_levels = int(rng.integers(1, 5))
    stack: list[list[Task]] = []
    for _ in range(n_levels):
        level = []
        for _ in range(int(rng.integers(1, 5))):
            if kind == "feasible":
                level.append(random_task(rng, int(rng.choice([1, 1, 2])), n, False))
            else:
                m = int(rng.integers(1, 4))
                deficient = m >= 2 and rng.random() < (0.5 if kind == "deficient" else 0.2)
                level.append(random_task(rng, m, n, deficient))
        stack.append(level)
    if kind == "feasible" and sum(t.J.shape[0] for level in stack for t in level) > n:
        return None
    if kind == "deficient" and not any(t.deficient for level in stack for t in level):
        k = int(rng.integers(n_levels))
        i = int(rng.integers(len(stack[k])))
        stack[k][i] = random_task(rng, int(rng.integers(2, 4)), n, True)
    # Transitioning and dropped tasks, spread round-robin over the (non-posture) levels.
    pools = [[(k, i) for i in rng.permutation(len(level))] for k, level in enumerate(stack)]
    order = [int(k) for k in rng.permutation(len(pools))]
    chosen: list[Key] = []
    while len(chosen) < n_moving + n_zero and any(pools):
        for k in order:
            if pools[k] and len(chosen) < n_moving + n_zero:
                chosen.append((k, int(pools[k].pop()[1])))
    if len(chosen) < n_moving + n_zero:
        return None
    moving, zero = chosen[:n_moving], chosen[n_moving:]
    for k, i in moving:
        stack[k][i].h = float(rng.uniform(0.1, 0.9))
    for k, i in zero:
        stack[k][i].h = 0.0
    if kind == "posture":  # full-rank lowest level, h = 1
        stack.append([Task(np.eye(n), 3.0 * rng.standard_normal(n), 1.0)])
    inst = Instance(A, stack, kind, moving)
    if kind == "overdetermined" and not is_overdetermined(inst):
        return None
    return inst


@functools.cache
def make_instance(seed: int, kind: str, n_moving: int = 0, n_zero: int = 0) -> Instance:
    """Random instance of ``kind``: ``n_moving`` tasks at 0 < h < 1, ``n_zero`` tasks at h = 0.

    Cached (tests share instances), so its arrays are made read-only; tests build modified copies.
    """
    rng = np.random.default_rng([seed, KINDS.index(kind), n_moving, n_zero])
    for _ in range(500):
        inst = _draw(rng, kind, n_moving, n_zero)
        if inst is not None and ranks_unambiguous(inst):
            for array in (inst.A, *(a for lv in inst.stack for t in lv for a in (t.J, t.f))):
                array.setflags(write=False)
            return inst
    raise RuntimeError(f"no instance for seed {seed}, kind {kind}")  # pragma: no cover


def ranks_unambiguous(inst: Instance) -> bool:
    """Each eigenvalue of each level's M A⁻¹ Mᵀ is clearly 0 or clearly not, for every subset."""
    fixed = {key for key in inst.task_keys() if inst.task(key).h == 1.0}
    variable = [key for key in inst.task_keys() if inst.task(key).h < 1.0]
    for r in range(len(variable) + 1):
        for subset in itertools.combinations(variable, r):
            _, info = own_hierarchy(inst.A, select(inst, fixed | set(subset)))
            for ratios in info["ratios"]:
                if np.any((ratios > NULL_RATIO) & (ratios < LIVE_RATIO)):
                    return False
    return True


def select(inst: Instance, on: set[Key], commands: dict[Key, np.ndarray] | None = None) -> list:
    """(J, f̂) pairs per level for the tasks in ``on`` (levels kept, possibly empty)."""
    commands = commands or {}
    return [
        [(t.J, commands.get((k, i), t.f)) for i, t in enumerate(level) if (k, i) in on]
        for k, level in enumerate(inst.stack)
    ]


# --------------------------------------------------------------------------------------------------
# (a) Ordinary hierarchy by (12′)
# --------------------------------------------------------------------------------------------------


def own_hierarchy(
    A: np.ndarray, levels: list[list[tuple[np.ndarray, np.ndarray]]], coupling: bool = True
) -> tuple[np.ndarray, dict]:
    """τ by (12′) (``coupling=False``: the paper's printed (12)). Returns τ and per-level info."""
    n = A.shape[0]
    a_inv = np.linalg.inv(A)
    tau = np.zeros(n)
    N = np.eye(n)
    info: dict[str, list] = {"dim": [], "rank": [], "ratios": []}
    for level in levels:
        if not level:
            info["dim"].append(0)
            info["rank"].append(0)
            info["ratios"].append(np.zeros(0))
            continue
        J = np.vstack([j for j, _ in level])
        f = np.concatenate([c for _, c in level])
        M = J @ N
        phi = M @ a_inv @ M.T
        eigenvalues, vectors = np.linalg.eigh(0.5 * (phi + phi.T))
        scale = float(np.trace(J @ a_inv @ J.T))
        keep = eigenvalues > RANK_RTOL * scale
        V = vectors[:, keep]
        lam = V @ np.diag(1.0 / eigenvalues[keep]) @ V.T
        demand = f - J @ a_inv @ tau if coupling else f
        tau = tau + M.T @ lam @ demand
        N = N - a_inv @ M.T @ lam @ M
        info["dim"].append(J.shape[0])
        info["rank"].append(int(np.count_nonzero(keep)))
        info["ratios"].append(np.abs(eigenvalues) / scale)
    return tau, info


def own_star(inst: Instance, on: set[Key]) -> np.ndarray:
    """τ*(S): the ordinary hierarchy with the tasks of S fully on."""
    return own_hierarchy(inst.A, select(inst, on))[0]


# --------------------------------------------------------------------------------------------------
# (b) Memoised IDVA recursion (16) over all tasks
# --------------------------------------------------------------------------------------------------


def own_idva(inst: Instance) -> tuple[np.ndarray, int]:
    """τ(T) by the recursion (16); returns τ and the number of sub-problems solved.

    f̂ⁱ_n(S) = h_n f̂_n + (1 − h_n) J_n A⁻¹ τ(S ∖ {n}), τ(S) = Hier(S, {f̂ⁱ_n(S)}), τ(∅) = 0.
    Values are labelled by the exclusion set T ∖ S. Every task with h < 1, including h = 0, is kept
    in the stack and branches; tasks at h = 1 use f̂ directly.
    """
    everything = frozenset(inst.task_keys())
    a_inv = np.linalg.inv(inst.A)
    memo: dict[frozenset, np.ndarray] = {}

    def tau(excluded: frozenset) -> np.ndarray:
        if excluded not in memo:
            present = everything - excluded
            if not present:
                memo[excluded] = np.zeros(inst.n)
            else:
                commands = {}
                for key in present:
                    t = inst.task(key)
                    if t.h < 1.0:
                        commands[key] = t.h * t.f + (1.0 - t.h) * (
                            t.J @ a_inv @ tau(excluded | {key})
                        )
                memo[excluded] = own_hierarchy(inst.A, select(inst, set(present), commands))[0]
        return memo[excluded]

    return tau(frozenset()), len(memo)


def own_closed_form(inst: Instance) -> np.ndarray:
    """Σ_P Π h_i Π (1 − h_j) τ*(F ∪ P) over subsets P of the transitioning tasks (spec §3.3)."""
    fixed = {key for key in inst.task_keys() if inst.task(key).h == 1.0}
    moving = [key for key in inst.task_keys() if 0.0 < inst.task(key).h < 1.0]
    total = np.zeros(inst.n)
    for mask in itertools.product((False, True), repeat=len(moving)):
        on = {key for key, bit in zip(moving, mask, strict=True) if bit}
        weight = math.prod(
            inst.task(key).h if bit else 1.0 - inst.task(key).h
            for key, bit in zip(moving, mask, strict=True)
        )
        total += weight * own_star(inst, fixed | on)
    return total


def own_ordered(inst: Instance) -> np.ndarray:
    """The spec's m + 1-solve approximation: Σ_k (h_(k) − h_(k+1)) τ*(F ∪ first k)."""
    fixed = {key for key in inst.task_keys() if inst.task(key).h == 1.0}
    moving = sorted(
        (key for key in inst.task_keys() if 0.0 < inst.task(key).h < 1.0),
        key=lambda key: -inst.task(key).h,
    )
    hs = [1.0, *(inst.task(key).h for key in moving), 0.0]
    return sum(
        (hs[c] - hs[c + 1]) * own_star(inst, fixed | set(moving[:c]))
        for c in range(len(moving) + 1)
    )


# --------------------------------------------------------------------------------------------------
# (c) Lexicographic least-squares cascade, independent of (12′)
# --------------------------------------------------------------------------------------------------


def own_cascade(A: np.ndarray, levels: list[list[tuple[np.ndarray, np.ndarray]]]) -> dict:
    """Lexicographic optimum in u = L⁻¹ τ (A = L Lᵀ, so J A⁻¹ τ = J L⁻ᵀ u and τᵀ A⁻¹ τ = ‖u‖²).

    Level by level: min ‖G_k u − f̂_k‖ over u = u₀ + Z z (Z an orthonormal basis of the directions
    the levels above leave free), min-norm z by truncated SVD; then Z ← Z · null(G_k Z). Finally the
    least-norm u of the optimal set. Returns τ, per-level rank of G_k Z and residual ‖G_k u − f̂_k‖.
    """
    n = A.shape[0]
    L = np.linalg.cholesky(A)
    u = np.zeros(n)
    Z = np.eye(n)
    ranks, residuals, dims = [], [], []
    for level in levels:
        if not level:
            ranks.append(0)
            residuals.append(0.0)
            dims.append(0)
            continue
        J = np.vstack([j for j, _ in level])
        f = np.concatenate([c for _, c in level])
        G = scipy.linalg.solve_triangular(L, J.T, lower=True).T  # J L⁻ᵀ
        tol = 1e-4 * np.linalg.norm(G)  # between √NULL_RATIO and √LIVE_RATIO of ‖G‖_F
        B = G @ Z
        if Z.shape[1] == 0:
            rank = 0
        else:
            U, s, Vt = np.linalg.svd(B, full_matrices=True)
            rank = int(np.linalg.matrix_rank(B, tol=tol))
            assert rank == int(np.count_nonzero(s > tol))
            z = Vt[:rank].T @ ((U[:, :rank].T @ (f - G @ u)) / s[:rank])
            u = u + Z @ z
            Z = Z @ Vt[rank:].T
        ranks.append(rank)
        dims.append(J.shape[0])
        residuals.append(float(np.linalg.norm(f - G @ u)))
    u = u - Z @ (Z.T @ u)  # least ‖u‖ on the optimal set (already so: u ⊥ Z by construction)
    return {"tau": L @ u, "rank": ranks, "residual": residuals, "dim": dims, "free": Z.shape[1]}


# --------------------------------------------------------------------------------------------------
# Paper formulas (13)–(20) for [[c], [t1, t2]]
# --------------------------------------------------------------------------------------------------


def three_task_formulas(A: np.ndarray, c: Task, t1: Task, t2: Task, coupling: bool) -> np.ndarray:
    """The explicit three-task IDVA torque (13)–(20), written out.

    ``coupling=True`` substitutes (12′) for the printed (12): the second level's demand gets the
    term − J_t A⁻¹ τ_c. (18) contains only h_t2 f̂_t2 because τ({t2}) = h_t2 J_t2ᵀ Λ_t2 f̂_t2, as
    τ(∅) = 0.
    """
    Jc, fc, hc = c.J, c.f, c.h
    J1, f1, h1 = t1.J, t1.f, t1.h
    J2, f2, h2 = t2.J, t2.f, t2.h
    n = A.shape[0]
    ai = np.linalg.inv(A)

    def lam(J: np.ndarray) -> np.ndarray:  # (2)
        return np.linalg.inv(J @ ai @ J.T)

    lam_c, lam_1, lam_2 = lam(Jc), lam(J1), lam(J2)
    Nc = np.eye(n) - ai @ Jc.T @ lam_c @ Jc  # N_c = I − J̄_c J_c (6); N_cᵀ as in (15)
    Jt = np.vstack([J1, J2])  # (14)

    def lam_given_c(J: np.ndarray) -> np.ndarray:  # Λ_{·|c} of (15)
        return np.linalg.inv(J @ Nc @ ai @ Nc.T @ J.T)

    def second_level(J: np.ndarray, fi: np.ndarray, tau_c: np.ndarray) -> np.ndarray:
        demand = fi - J @ ai @ tau_c if coupling else fi
        return Nc.T @ J.T @ lam_given_c(J) @ demand

    # (17)–(18): τ[/c], t1 and t2 at one level.
    fi_t1 = h1 * f1 + (1 - h1) * J1 @ ai @ (J2.T @ (h2 * lam_2 @ f2))
    fi_t2 = h2 * f2 + (1 - h2) * J2 @ ai @ (J1.T @ (h1 * lam_1 @ f1))
    tau_no_c = Jt.T @ lam(Jt) @ np.concatenate([fi_t1, fi_t2])

    # (19)–(20): τ[/t1], c above t2.
    fi_c = hc * fc + (1 - hc) * Jc @ ai @ (J2.T @ (h2 * lam_2 @ f2))
    fi_t2 = h2 * f2 + (1 - h2) * J2 @ ai @ (Jc.T @ (hc * lam_c @ fc))
    tau_c = Jc.T @ lam_c @ fi_c
    tau_no_t1 = tau_c + second_level(J2, fi_t2, tau_c)

    # (19)–(20) with t1 and t2 exchanged: τ[/t2], c above t1.
    fi_c = hc * fc + (1 - hc) * Jc @ ai @ (J1.T @ (h1 * lam_1 @ f1))
    fi_t1 = h1 * f1 + (1 - h1) * J1 @ ai @ (Jc.T @ (hc * lam_c @ fc))
    tau_c = Jc.T @ lam_c @ fi_c
    tau_no_t2 = tau_c + second_level(J1, fi_t1, tau_c)

    # (16), then (13).
    fi_c = hc * fc + (1 - hc) * Jc @ ai @ tau_no_c
    fi_t1 = h1 * f1 + (1 - h1) * J1 @ ai @ tau_no_t1
    fi_t2 = h2 * f2 + (1 - h2) * J2 @ ai @ tau_no_t2
    tau_c = Jc.T @ lam_c @ fi_c
    return tau_c + second_level(Jt, np.concatenate([fi_t1, fi_t2]), tau_c)


def three_task_instance(seed: int) -> tuple[Instance, Task, Task, Task]:
    rng = np.random.default_rng([seed, 99])
    n = int(rng.integers(6, 10))
    A = random_spd(rng, n)
    c, t1, t2 = (random_task(rng, m, n, False) for m in (2, 2, int(rng.integers(1, 3))))
    for t in (c, t1, t2):
        t.h = float(rng.uniform(0.1, 0.9))
    return Instance(A, [[c], [t1, t2]], "three"), c, t1, t2


# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------


def assert_close(
    actual: np.ndarray, expected: np.ndarray, scale: float, rtol: float = RTOL
) -> None:
    error = float(np.linalg.norm(np.asarray(actual) - np.asarray(expected)))
    assert error <= rtol * scale, f"‖Δ‖ = {error:.3g} > {rtol:g} × {scale:.3g}"


def distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))


def instance_cases(kinds: Iterable[str] = KINDS, seeds: Iterable[int] = SEEDS) -> list:
    return [pytest.param(seed, kind, id=f"{kind}-{seed}") for kind in kinds for seed in seeds]


# --------------------------------------------------------------------------------------------------
# The generator itself produces what the tests claim to cover
# --------------------------------------------------------------------------------------------------


def test_instances_cover_required_features():
    insts = [make_instance(seed, kind, 1 + seed % 5) for kind in KINDS for seed in SEEDS]
    assert all(5 <= inst.n <= 9 for inst in insts)
    assert {len(inst.stack) for inst in insts} >= {1, 2, 3, 4, 5}
    assert {len(level) for inst in insts for level in inst.stack} == {1, 2, 3, 4}
    deficient = [t for inst in insts for level in inst.stack for t in level if t.deficient]
    assert deficient and all(np.linalg.matrix_rank(t.J) < t.J.shape[0] for t in deficient)
    assert all(is_overdetermined(inst) for inst in insts if inst.kind == "overdetermined")
    posture = [inst for inst in insts if inst.kind == "posture"]
    assert all(np.array_equal(inst.stack[-1][0].J, np.eye(inst.n)) for inst in posture)
    assert all(
        own_cascade(inst.A, select(inst, set(inst.task_keys())))["free"] == 0 for inst in posture
    )
    for inst in insts:  # A is SPD with moderate condition number
        eigenvalues = np.linalg.eigvalsh(inst.A)
        assert eigenvalues.min() > 0 and eigenvalues.max() / eigenvalues.min() <= 100.0 + 1e-9
    spread = [inst for inst in insts if len({k for k, _ in inst.moving}) >= 3]
    assert spread, "transitioning tasks must be spread over several levels in some instances"


# --------------------------------------------------------------------------------------------------
# 1. All h = 1: solve == own (12′) == hierarchy()
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_all_on_equals_ordinary_hierarchy(seed, kind):
    inst = make_instance(seed, kind)
    scale = inst.torque_scale()
    expected = own_star(inst, set(inst.task_keys()))
    result = inst.engine()
    assert result.transitioning == 0 and result.dropped == 0 and result.subsets_evaluated == 1
    assert result.tau.shape == (inst.n,)
    assert_close(result.tau, expected, scale)
    assert_close(hierarchy(inst.A, inst.blocks()).tau, expected, scale)
    # hierarchy() ignores h in (0, 1]: every block with h > 0 is fully on.
    rng = np.random.default_rng(seed)
    partial = inst.replaced({key: float(rng.uniform(0.05, 1.0)) for key in inst.task_keys()})
    on = hierarchy(partial.A, partial.blocks())
    assert_close(on.tau, expected, scale)
    assert on.transitioning == 0


# --------------------------------------------------------------------------------------------------
# 2. h = 0 drops a task exactly
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_zero_activation_is_removal(seed, kind):
    inst = make_instance(seed, kind, n_moving=2, n_zero=1)
    zero = next(key for key in inst.task_keys() if inst.task(key).h == 0.0)
    result = inst.engine()
    removed = inst.without(zero).engine()
    scale = inst.torque_scale()
    assert result.dropped == 1 and removed.dropped == 0
    assert result.transitioning == removed.transitioning == 2
    assert_close(result.tau, removed.tau, scale, rtol=1e-12)
    # The identity itself, from the recursion with the h = 0 task kept in the stack.
    assert_close(own_idva(inst)[0], removed.tau, scale)
    # The dropped block's rows are not counted in its level's diagnostics.
    k = zero[0]
    assert result.levels[k].dim == removed.levels[k].dim
    assert result.levels[k].dim == sum(t.J.shape[0] for t in inst.stack[k] if t.h > 0)


def test_zero_activation_every_task_and_empty_level():
    inst = make_instance(3, "overdetermined")
    scale = inst.torque_scale()
    for key in inst.task_keys():
        zeroed = inst.replaced({key: 0.0})
        assert_close(zeroed.engine().tau, inst.without(key).engine().tau, scale, rtol=1e-12)
        assert_close(own_idva(zeroed)[0], own_star(inst, set(inst.task_keys()) - {key}), scale)
    # A level whose only block is at h = 0 reports dim 0, rank 0, residual 0.
    single = next(k for k, level in enumerate(inst.stack) if len(level) == 1)
    result = inst.replaced({(single, 0): 0.0}).engine()
    assert result.levels[single] == LevelDiagnostics(dim=0, rank=0, residual=0.0)
    everything_off = inst.replaced(dict.fromkeys(inst.task_keys(), 0.0)).engine()
    assert np.array_equal(everything_off.tau, np.zeros(inst.n))
    assert everything_off.dropped == len(inst.task_keys())


# --------------------------------------------------------------------------------------------------
# 3. Engine == memoised recursion (16)
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases(seeds=range(10)))
def test_engine_equals_recursion(seed, kind):
    n_moving = 1 + seed % 5  # 1..5 transitioning tasks, each count twice per kind
    inst = make_instance(seed, kind, n_moving=n_moving, n_zero=seed % 2)
    result = inst.engine()
    expected, subproblems = own_idva(inst)
    assert result.transitioning == n_moving
    assert_solves(result, 2**n_moving)
    assert result.dropped == seed % 2
    assert subproblems == 2 ** (n_moving + seed % 2)
    assert_close(result.tau, expected, inst.torque_scale())


# --------------------------------------------------------------------------------------------------
# 4. The paper's explicit three-task formulas (13)–(20)
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(8))
def test_three_task_formulas(seed):
    inst, c, t1, t2 = three_task_instance(seed)
    expected = three_task_formulas(inst.A, c, t1, t2, coupling=True)
    scale = max(1.0, float(np.linalg.norm(expected)))
    result = inst.engine()
    assert result.transitioning == 3 and result.subsets_evaluated == 8
    assert_close(result.tau, expected, scale)
    assert_close(own_idva(inst)[0], expected, scale)
    # The formulas are not trivially satisfied: the printed (12) gives another torque.
    assert distance(three_task_formulas(inst.A, c, t1, t2, coupling=False), expected) > 1e-3 * scale


# --------------------------------------------------------------------------------------------------
# 5. Multilinearity
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_affine_in_each_activation(seed, kind):
    inst = make_instance(seed, kind, n_moving=3)
    rng = np.random.default_rng([seed, 5])
    scale = inst.torque_scale()
    for key in inst.moving:
        a, b, c = rng.uniform(0.0, 1.0, size=3)

        def tau(h: float, key: Key = key) -> np.ndarray:
            return inst.replaced({key: h}).engine().tau

        ta, tb = tau(a), tau(b)
        assert_close(tau(0.5 * (a + b)), 0.5 * (ta + tb), scale)
        assert_close(tau(c), ta + (c - a) / (b - a) * (tb - ta), scale)
        # ... and the same line reaches the vertices h = 0 (task dropped) and h = 1.
        assert_close(tau(0.0), ta - a / (b - a) * (tb - ta), scale)
        assert_close(tau(1.0), ta + (1 - a) / (b - a) * (tb - ta), scale)


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_not_jointly_affine(seed, kind):
    inst = make_instance(seed, kind, n_moving=2)
    i, j = inst.moving
    fixed = {key for key in inst.task_keys() if inst.task(key).h == 1.0}
    # Bilinear coefficient of h_i h_j: the mixed second difference of τ* over the 2 x 2 vertices.
    bilinear = (
        own_star(inst, fixed | {i, j})
        - own_star(inst, fixed | {i})
        - own_star(inst, fixed | {j})
        + own_star(inst, fixed)
    )
    scale = inst.torque_scale()
    a, b = 0.2, 0.7

    def tau(hi: float, hj: float) -> np.ndarray:
        return inst.replaced({i: hi, j: hj}).engine().tau

    mixed = tau(b, b) - tau(a, b) - tau(b, a) + tau(a, a)
    assert_close(mixed, (b - a) ** 2 * bilinear, scale)
    # Jointly affine would mean τ(midpoint of the diagonal) = mean of the ends; it is not.
    diagonal_gap = tau(0.5 * (a + b), 0.5 * (a + b)) - 0.5 * (tau(a, a) + tau(b, b))
    assert_close(diagonal_gap, -0.25 * (b - a) ** 2 * bilinear, scale)
    if kind == "feasible":  # elsewhere a saturated level can leave one of the two without effect
        assert np.linalg.norm(bilinear) > 1e-3 * scale


def test_bilinear_term_is_nonzero_for_equal_priority_tasks():
    inst, *_ = three_task_instance(0)
    inst = inst.replaced({(0, 0): 1.0})
    bilinear = own_star(inst, {(0, 0), (1, 0), (1, 1)}) - own_star(inst, {(0, 0), (1, 0)})
    bilinear -= own_star(inst, {(0, 0), (1, 1)}) - own_star(inst, {(0, 0)})
    scale = inst.torque_scale()
    assert np.linalg.norm(bilinear) > 1e-2 * scale
    tau = {
        h: inst.replaced({(1, 0): h[0], (1, 1): h[1]}).engine().tau
        for h in itertools.product((0.25, 0.75), repeat=2)
    }
    mixed = tau[0.75, 0.75] - tau[0.25, 0.75] - tau[0.75, 0.25] + tau[0.25, 0.25]
    assert_close(mixed, 0.25 * bilinear, scale)


# --------------------------------------------------------------------------------------------------
# 6. Closed form = expectation over subsets
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_closed_form_is_expectation(seed, kind):
    inst = make_instance(seed, kind, n_moving=1 + seed % 5, n_zero=1)
    scale = inst.torque_scale()
    expected = own_closed_form(inst)
    assert_close(inst.engine().tau, expected, scale)
    assert_close(own_idva(inst)[0], expected, scale)
    # Monte Carlo reading: weights are a probability distribution over subsets.
    moving = [key for key in inst.task_keys() if 0.0 < inst.task(key).h < 1.0]
    weights = [
        math.prod(
            inst.task(k).h if bit else 1 - inst.task(k).h
            for k, bit in zip(moving, mask, strict=True)
        )
        for mask in itertools.product((False, True), repeat=len(moving))
    ]
    assert math.isclose(sum(weights), 1.0, rel_tol=1e-12)


# --------------------------------------------------------------------------------------------------
# 7. Invariance under permutation within a level and sign flips
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_permutation_and_sign_flip_invariance(seed, kind):
    inst = make_instance(seed, kind, n_moving=1 + seed % 4)
    rng = np.random.default_rng([seed, 7])
    reference = inst.engine()
    permuted = Instance(
        inst.A,
        [
            [
                Task(-t.J, -t.f, t.h) if rng.random() < 0.5 else Task(t.J, t.f, t.h)
                for t in (level[p] for p in rng.permutation(len(level)))
            ]
            for level in inst.stack
        ],
    )
    result = permuted.engine()
    scale = inst.torque_scale()
    assert_close(result.tau, reference.tau, scale)
    for ours, theirs in zip(result.levels, reference.levels, strict=True):
        assert (ours.dim, ours.rank) == (theirs.dim, theirs.rank)
        assert math.isclose(ours.residual, theirs.residual, rel_tol=1e-9, abs_tol=1e-9 * scale)
    # Flipping the sign of every row of one block separately, too.
    for key in inst.task_keys():
        t = inst.task(key)
        flipped = Instance(inst.A, [list(level) for level in inst.stack])
        flipped.stack[key[0]][key[1]] = Task(-t.J, -t.f, t.h)
        assert_close(flipped.engine().tau, reference.tau, scale)


# --------------------------------------------------------------------------------------------------
# 8. Task-space law
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(10))
def test_feasible_stack_meets_every_task(seed):
    inst = make_instance(seed, "feasible")
    tau = inst.engine().tau
    a_inv = np.linalg.inv(inst.A)
    for key in inst.task_keys():
        t = inst.task(key)
        assert_close(t.J @ a_inv @ tau, t.f, max(1.0, float(np.linalg.norm(t.f))))
    assert all(level.residual <= 1e-9 * inst.torque_scale() for level in inst.engine().levels)


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("n_moving", [1, 3])
def test_transition_task_law(seed, n_moving):
    """ẍ_n = h_n f̂_n + (1 − h_n) J_n A⁻¹ τ(T ∖ {n}) for a feasible transitioning task n."""
    inst = make_instance(seed, "feasible", n_moving=n_moving)
    tau = inst.engine().tau
    a_inv = np.linalg.inv(inst.A)
    for key in inst.moving:
        t = inst.task(key)
        tau_without = inst.without(key).engine().tau
        expected = t.h * t.f + (1.0 - t.h) * (t.J @ a_inv @ tau_without)
        assert_close(t.J @ a_inv @ tau, expected, max(1.0, float(np.linalg.norm(t.f))))
    for key in inst.task_keys():  # tasks fully on are still met exactly
        t = inst.task(key)
        if t.h == 1.0:
            assert_close(t.J @ a_inv @ tau, t.f, max(1.0, float(np.linalg.norm(t.f))))


# --------------------------------------------------------------------------------------------------
# 9. Lexicographic optimality and diagnostics
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases(seeds=range(10)))
def test_lexicographic_cascade(seed, kind):
    inst = make_instance(seed, kind)
    levels = select(inst, set(inst.task_keys()))
    cascade = own_cascade(inst.A, levels)
    result = inst.engine()
    scale = inst.torque_scale()
    assert_close(result.tau, cascade["tau"], scale)
    assert len(result.levels) == len(inst.stack)
    f_scale = max(1.0, max(float(np.linalg.norm(t.f)) for lv in inst.stack for t in lv))
    for diag, dim, rank, residual in zip(
        result.levels, cascade["dim"], cascade["rank"], cascade["residual"], strict=True
    ):
        assert isinstance(diag, LevelDiagnostics)
        assert diag.dim == dim
        assert diag.rank == rank
        assert abs(diag.residual - residual) <= 1e-9 * f_scale
    if kind in ("overdetermined", "posture"):
        assert any(d.rank < d.dim for d in result.levels)
    if kind == "overdetermined":
        assert max(d.residual for d in result.levels) > 1e-3
    if kind == "feasible":
        assert all(d.rank == d.dim for d in result.levels)
    if kind == "deficient":  # a rank-deficient block leaves its level rank-deficient
        k = next(k for k, lv in enumerate(inst.stack) if any(t.deficient for t in lv))
        assert result.levels[k].rank < result.levels[k].dim


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_diagnostics_with_transitions(seed, kind):
    """Diagnostics describe the ordinary hierarchy of the active blocks (h > 0) all fully on."""
    inst = make_instance(seed, kind, n_moving=3, n_zero=1)
    active = {key for key in inst.task_keys() if inst.task(key).h > 0.0}
    cascade = own_cascade(inst.A, select(inst, active))
    result = inst.engine()
    f_scale = max(1.0, max(float(np.linalg.norm(t.f)) for lv in inst.stack for t in lv))
    got = [(d.dim, d.rank) for d in result.levels]
    assert got == list(zip(cascade["dim"], cascade["rank"], strict=True))
    for diag, residual in zip(result.levels, cascade["residual"], strict=True):
        assert abs(diag.residual - residual) <= 1e-9 * f_scale
    assert (result.transitioning, result.dropped) == (3, 1)
    assert_solves(result, 8)


@pytest.mark.parametrize(("seed", "kind"), instance_cases(seeds=range(5)))
def test_lexicographic_optimality_by_perturbation(seed, kind):
    """No move within the optimal set of the levels above improves a level; none shortens u last.

    In u = L⁻¹ τ the set left optimal by levels 1..k−1 is u + null([G_1; …; G_{k−1}]), where
    G_j = J_j L⁻ᵀ, found here with scipy.linalg.null_space; level k's residual is convex on it and
    must be minimal at u.
    """
    inst = make_instance(seed, kind)
    levels = [lv for lv in select(inst, set(inst.task_keys())) if lv]
    L = np.linalg.cholesky(inst.A)
    u = scipy.linalg.solve_triangular(L, inst.engine().tau, lower=True)
    G = [
        scipy.linalg.solve_triangular(L, np.vstack([j for j, _ in lv]).T, lower=True).T
        for lv in levels
    ]
    f = [np.concatenate([c for _, c in lv]) for lv in levels]
    rng = np.random.default_rng([seed, 9])
    f_scale = max(1.0, *(float(np.linalg.norm(c)) for c in f))
    for k in range(len(levels) + 1):
        free = scipy.linalg.null_space(np.vstack(G[:k]), rcond=1e-8) if k else np.eye(inst.n)
        if free.shape[1] == 0:
            break
        for step in (1e-4, 1e-1):
            for _ in range(20):
                delta = step * (free @ rng.standard_normal(free.shape[1]))
                for j in range(k):  # the levels above are untouched
                    assert_close(G[j] @ (u + delta), G[j] @ u, f_scale)
                if k < len(levels):
                    before = np.linalg.norm(G[k] @ u - f[k])
                    after = np.linalg.norm(G[k] @ (u + delta) - f[k])
                    assert after >= before - 1e-9 * f_scale
                else:  # least τᵀ A⁻¹ τ = ‖u‖² among the lexicographic optima
                    assert np.linalg.norm(u + delta) >= np.linalg.norm(u) - 1e-12 * f_scale


# --------------------------------------------------------------------------------------------------
# 10. method="ordered"
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_ordered_method(seed, kind):
    scale_of = Instance.torque_scale
    # m = 0 (every h at a vertex of the cube) and m = 1: exact.
    for n_moving in (0, 1):
        inst = make_instance(seed, kind, n_moving=n_moving, n_zero=1)
        ordered, exact = inst.engine(method="ordered"), inst.engine()
        assert_solves(ordered, n_moving + 1)
        assert_close(ordered.tau, exact.tau, scale_of(inst))
    # m = 2, 3: m + 1 solves, the spec's formula, not the exact torque in general.
    for n_moving in (2, 3):
        inst = make_instance(seed, kind, n_moving=n_moving)
        ordered, exact = inst.engine(method="ordered"), inst.engine()
        assert_solves(ordered, n_moving + 1)
        assert_solves(exact, 2**n_moving)
        assert ordered.transitioning == exact.transitioning == n_moving
        assert_close(ordered.tau, own_ordered(inst), scale_of(inst))
    # m = 2: ordered − exact = h_low (1 − h_high) · (bilinear coefficient of h_i h_j), so the two
    # differ exactly when the tasks interact (always, for a generic feasible stack).
    inst = make_instance(seed, kind, n_moving=2)
    i, j = sorted(inst.moving, key=lambda key: -inst.task(key).h)
    fixed = {key for key in inst.task_keys() if inst.task(key).h == 1.0}
    bilinear = (
        own_star(inst, fixed | {i, j})
        - own_star(inst, fixed | {i})
        - own_star(inst, fixed | {j})
        + own_star(inst, fixed)
    )
    gap = inst.engine(method="ordered").tau - inst.engine().tau
    h_high, h_low = inst.task(i).h, inst.task(j).h
    assert_close(gap, h_low * (1.0 - h_high) * bilinear, scale_of(inst))
    if kind == "feasible":
        assert np.linalg.norm(gap) > 1e-3 * scale_of(inst)


@pytest.mark.parametrize("seed", range(6))
def test_ordered_method_is_continuous(seed):
    inst = make_instance(seed, "overdetermined", n_moving=3)
    i, j, k = inst.moving
    scale = inst.torque_scale()

    def tau(h: dict[Key, float]) -> np.ndarray:
        return inst.replaced(h).engine(method="ordered").tau

    eps = 1e-9
    # Across a change of order (h_i = h_j), towards h = 0 and h = 1, and anywhere in between.
    assert (
        distance(tau({i: 0.5 - eps, j: 0.5 + eps}), tau({i: 0.5 + eps, j: 0.5 - eps}))
        < 1e-7 * scale
    )
    assert distance(tau({i: eps}), tau({i: 0.0})) < 1e-7 * scale
    assert distance(tau({k: 1.0 - eps}), tau({k: 1.0})) < 1e-7 * scale
    h0 = {key: inst.task(key).h for key in inst.moving}
    assert distance(tau({key: h + eps for key, h in h0.items()}), tau(h0)) < 1e-7 * scale
    # ... and it agrees with exact at every vertex of the h-cube of the three tasks.
    for vertex in itertools.product((0.0, 1.0), repeat=3):
        h = dict(zip(inst.moving, vertex, strict=True))
        assert_close(tau(h), inst.replaced(h).engine().tau, scale)


# --------------------------------------------------------------------------------------------------
# 11. Continuity at h → 0 and h → 1
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), instance_cases())
def test_continuity_at_the_ends(seed, kind):
    inst = make_instance(seed, kind, n_moving=3)
    assert len({k for k, _ in inst.moving}) >= min(3, len(inst.stack) - (kind == "posture"))
    scale = inst.torque_scale()
    eps = 1e-9
    # Every transitioning task, and the first block of every level (posture excluded).
    keys = set(inst.moving) | {(k, 0) for k in range(len(inst.stack))}
    for key in sorted(keys):
        if kind == "posture" and key[0] == len(inst.stack) - 1:
            continue
        near0 = inst.replaced({key: eps}).engine().tau
        at0 = inst.replaced({key: 0.0}).engine().tau
        near1 = inst.replaced({key: 1.0 - eps}).engine().tau
        at1 = inst.replaced({key: 1.0}).engine().tau
        local = max(scale, *(float(np.linalg.norm(t)) for t in (at0, at1)))
        assert distance(near0, at0) <= 1e-7 * local
        assert distance(near1, at1) <= 1e-7 * local


# --------------------------------------------------------------------------------------------------
# Spec §2: with a full-rank lowest level, per-task compensation = Hier(f* − J̇q̇) + b + g
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("n_moving", [0, 2])
def test_compensation_shift_with_full_rank_lowest_level(seed, n_moving):
    """f̂_k = f_k + J_k A⁻¹ c for every task (c = b + g) gives τ = τ(f) + c, transitions or not."""
    inst = make_instance(seed, "posture", n_moving=n_moving)
    c = 10.0 * np.random.default_rng([seed, 2]).standard_normal(inst.n)
    a_inv = np.linalg.inv(inst.A)
    shifted = Instance(
        inst.A, [[Task(t.J, t.f + t.J @ a_inv @ c, t.h) for t in lv] for lv in inst.stack]
    )
    scale = inst.torque_scale() + float(np.linalg.norm(c))
    assert_close(shifted.engine().tau, inst.engine().tau + c, scale)
    # Without the full-rank level the shift is only partly reproduced (the stack leaves DOF free).
    partial = Instance(inst.A, shifted.stack[:-1])
    unshifted = Instance(inst.A, inst.stack[:-1])
    if own_cascade(inst.A, select(unshifted, set(unshifted.task_keys())))["free"] > 0:
        assert distance(partial.engine().tau, unshifted.engine().tau + c) > 1e-3 * scale


# --------------------------------------------------------------------------------------------------
# 12. paper_literal
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_paper_literal_reproduces_printed_formulas(seed):
    inst, c, t1, t2 = three_task_instance(seed)
    printed = three_task_formulas(inst.A, c, t1, t2, coupling=False)
    exact = three_task_formulas(inst.A, c, t1, t2, coupling=True)
    scale = max(1.0, float(np.linalg.norm(exact)))
    literal = inst.engine(paper_literal=True)
    assert_close(literal.tau, printed, scale)
    assert distance(literal.tau, inst.engine().tau) > 1e-3 * scale


@pytest.mark.parametrize("seed", range(6))
def test_paper_literal_two_levels_all_on(seed):
    """Printed (12) for two levels: τ = J_1ᵀ Λ_1 f̂_1 + N_1ᵀ J_2ᵀ Λ_2|1 f̂_2 — no coupling term."""
    rng = np.random.default_rng([seed, 12])
    n = int(rng.integers(5, 10))
    A = random_spd(rng, n)
    t1, t2 = random_task(rng, 2, n, False), random_task(rng, 2, n, False)
    inst = Instance(A, [[t1], [t2]])
    ai = np.linalg.inv(A)
    lam1 = np.linalg.inv(t1.J @ ai @ t1.J.T)
    N1 = np.eye(n) - ai @ t1.J.T @ lam1 @ t1.J
    lam21 = np.linalg.inv(t2.J @ N1 @ ai @ N1.T @ t2.J.T)
    tau1 = t1.J.T @ lam1 @ t1.f
    printed = tau1 + N1.T @ t2.J.T @ lam21 @ t2.f
    corrected = tau1 + N1.T @ t2.J.T @ lam21 @ (t2.f - t2.J @ ai @ tau1)
    scale = max(1.0, float(np.linalg.norm(corrected)))
    assert_close(inst.engine(paper_literal=True).tau, printed, scale)
    assert_close(
        own_hierarchy(A, select(inst, set(inst.task_keys())), coupling=False)[0], printed, scale
    )
    assert_close(inst.engine().tau, corrected, scale)
    assert distance(printed, corrected) > 1e-3 * scale
    # With the printed law the level-2 task is not decoupled: it does not get f̂_2.
    assert distance(t2.J @ ai @ printed, t2.f) > 1e-3 * max(1.0, float(np.linalg.norm(t2.f)))
    assert_close(t2.J @ ai @ corrected, t2.f, max(1.0, float(np.linalg.norm(t2.f))))


@pytest.mark.parametrize("seed", range(6))
def test_paper_literal_vanishing_task_is_not_removal(seed):
    """With the printed (12), a task whose h → 0 still changes τ by O(1); with (12′) it does not."""
    inst, c, t1, t2 = three_task_instance(seed)
    for key in inst.task_keys():
        faded = inst.replaced({key: 1e-12})
        removed = inst.without(key)
        scale = inst.torque_scale()
        literal_faded = faded.engine(paper_literal=True).tau
        literal_removed = removed.engine(paper_literal=True).tau
        assert distance(literal_faded, literal_removed) > 1e-3 * scale
        assert_close(faded.engine().tau, removed.engine().tau, scale, rtol=1e-9)
    # The printed formulas at h_c = 0 keep c in the stack and give another torque than without c.
    zero_c = Task(c.J, c.f, 0.0)
    printed_zero = three_task_formulas(inst.A, zero_c, t1, t2, coupling=False)
    literal_without = inst.without((0, 0)).engine(paper_literal=True).tau
    assert distance(printed_zero, literal_without) > 1e-3 * inst.torque_scale()
    # ... and the paper_literal engine, which branches h = 0 tasks, reproduces those printed formulas
    literal_zero = inst.replaced({(0, 0): 0.0}).engine(paper_literal=True)
    assert_close(literal_zero.tau, printed_zero, inst.torque_scale())
    assert literal_zero.dropped == 0


# --------------------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------------------


def _valid(n: int = 5) -> tuple[np.ndarray, list[list[Block]]]:
    rng = np.random.default_rng(0)
    A = random_spd(rng, n)
    return A, [[Block(rng.standard_normal((2, n)), rng.standard_normal(2), 1.0)]]


def _solve_with_A(A: object) -> Callable[[], object]:
    _, levels = _valid()
    return lambda: solve(A, levels)  # type: ignore[arg-type]


def _block(**overrides: object) -> Callable[[], object]:
    arguments = {"jacobian": np.ones((2, 5)), "command": np.zeros(2), "activation": 1.0}
    arguments.update(overrides)
    return lambda: Block(**arguments)  # type: ignore[arg-type]


def _solve_levels(levels: object) -> Callable[[], object]:
    A, _ = _valid()
    return lambda: solve(A, levels)  # type: ignore[arg-type]


def _too_many(n_moving: int, **options: object) -> Callable[[], object]:
    """The reference engine's bound (the fast engine has a work bound instead, and goes on)."""
    A, _ = _valid()
    rng = np.random.default_rng(1)
    solve = engine_reference.solve
    level = [
        Block(rng.standard_normal((1, 5)), rng.standard_normal(1), 0.5) for _ in range(n_moving)
    ]
    return lambda: solve(A, [level], **options)  # type: ignore[arg-type]


_asymmetric = np.eye(5)
_asymmetric[0, 1] = 0.5
_nan_A = np.eye(5)
_nan_A[2, 3] = _nan_A[3, 2] = np.nan
_valid_block = _valid()[1][0][0]

INVALID = [
    pytest.param(_solve_with_A(np.ones((5, 4))), ShapeError, r"square", id="A-not-square"),
    pytest.param(_solve_with_A(np.ones(5)), ShapeError, r"shape \(any, any\)", id="A-1d"),
    pytest.param(_solve_with_A(_asymmetric), MassMatrixError, r"symmetric", id="A-asymmetric"),
    pytest.param(
        _solve_with_A(np.diag([1.0, 2.0, -1.0, 1.0, 1.0])),
        MassMatrixError,
        r"positive definite.*-1",
        id="A-indefinite",
    ),
    pytest.param(
        _solve_with_A(np.diag([1.0, 2.0, 0.0, 1.0, 1.0])),
        MassMatrixError,
        r"positive definite",
        id="A-singular",
    ),
    pytest.param(_solve_with_A(_nan_A), NonFiniteError, r"non-finite", id="A-nan"),
    pytest.param(
        _solve_levels([[Block(np.ones((2, 4)), np.zeros(2))]]),
        ShapeError,
        re.escape("must have shape (2, 5)"),
        id="J-wrong-columns",
    ),
    pytest.param(_block(command=np.zeros(3)), ShapeError, r"shape \(2,\), got \(3,\)", id="f-len"),
    pytest.param(_block(jacobian=np.ones(5)), ShapeError, r"shape \(any, any\)", id="J-1d"),
    pytest.param(
        _block(jacobian=np.full((2, 5), np.inf)), NonFiniteError, r"non-finite", id="J-inf"
    ),
    pytest.param(_block(command=[0.0, np.nan]), NonFiniteError, r"non-finite", id="f-nan"),
    pytest.param(_block(activation=1.5), ActivationError, r"\[0, 1\].*1\.5", id="h-1.5"),
    pytest.param(_block(activation=-0.1), ActivationError, r"\[0, 1\].*-0\.1", id="h-neg"),
    pytest.param(_block(activation=np.nan), ActivationError, r"\[0, 1\].*nan", id="h-nan"),
    pytest.param(_block(activation="high"), ActivationError, r"\[0, 1\]", id="h-str"),
    pytest.param(
        _solve_levels([[_valid_block], _valid_block]),
        ShapeError,
        r"level 1 must be a sequence of Block, got Block",
        id="level-is-block",
    ),
    pytest.param(
        _solve_levels([[_valid_block], 3]),
        ShapeError,
        r"level 1 must be a sequence of Block, got int",
        id="level-is-int",
    ),
    pytest.param(
        _solve_levels([[_valid_block, "x"]]),
        ShapeError,
        r"level 0 item 1 must be a Block",
        id="item-not-block",
    ),
    pytest.param(_solve_levels(_valid_block), ShapeError, r"levels must be a sequence", id="bare"),
    pytest.param(
        _too_many(3, max_transitioning=2),
        TooManyTransitionsError,
        r"3 blocks.*max_transitioning is 2.*method='ordered'",
        id="too-many-2",
    ),
    pytest.param(
        _too_many(13),
        TooManyTransitionsError,
        r"13 blocks.*2\^m = 8192.*method='ordered'",
        id="too-many-default",
    ),
]


@pytest.mark.parametrize(("call", "error", "match"), INVALID)
def test_invalid_input(call, error, match):
    assert issubclass(error, TaskstackError)
    with pytest.raises(error, match=match) as caught:
        call()
    assert isinstance(caught.value, TaskstackError)


def test_error_hierarchy():
    for error in (
        ShapeError,
        NonFiniteError,
        ActivationError,
        MassMatrixError,
        TooManyTransitionsError,
    ):
        assert issubclass(error, TaskstackError)
    for error in (ShapeError, NonFiniteError, ActivationError, MassMatrixError):
        assert issubclass(error, ValueError)


def test_too_many_transitions_has_ordered_escape_hatch():
    """The reference engine raises beyond max_transitioning, and says what to do."""
    solve = engine_reference.solve
    A, _ = _valid()
    rng = np.random.default_rng(2)
    level = [Block(rng.standard_normal((1, 5)), rng.standard_normal(1), 0.5) for _ in range(13)]
    ordered = solve(A, [level], method="ordered")
    assert ordered.subsets_evaluated == 14 and ordered.transitioning == 13
    exact = solve(A, [level[:3]], max_transitioning=3)
    assert exact.subsets_evaluated == 8
    with pytest.raises(ValueRangeError, match=r"method must be 'exact' or 'ordered'"):
        solve(A, [level[:1]], method="fast")  # type: ignore[arg-type]
    # the paper's recursion is bounded the same way, and has no 'ordered' variant
    with pytest.raises(TooManyTransitionsError, match="max_transitioning is 2"):
        solve(A, [level[:3]], paper_literal=True, max_transitioning=2)
    with pytest.raises(ValueRangeError, match="paper_literal"):
        solve(A, [level[:3]], paper_literal=True, method="ordered")


def test_solve_leaves_inputs_untouched():
    """solve() must neither change nor freeze the caller's arrays (a controller may update A in place
    every tick)."""
    rng = np.random.default_rng(4)
    A = random_spd(rng, 6)
    J, f = rng.standard_normal((2, 6)), rng.standard_normal(2)
    originals = [A.copy(), J.copy(), f.copy()]
    levels = [[Block(J, f, 0.5)], [Block(np.eye(6), np.zeros(6))]]
    solve(A, levels)
    hierarchy(A, levels)
    for array, original in zip((A, J, f), originals, strict=True):
        assert np.array_equal(array, original)
    assert [a.flags.writeable for a in (A, J, f)] == [True, True, True], "input made read-only"
    A[0, 0] += 1.0  # the next tick's mass matrix, written in place


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"rank_rtol": float("nan")}, "rank_rtol must be a number in"),
        ({"rank_rtol": -1.0}, "rank_rtol must be a number in"),
        ({"rank_rtol": 2.0}, "rank_rtol must be a number in"),
        ({"max_transitioning": "x"}, "max_transitioning must be an int"),
        ({"max_transitioning": -1}, "max_transitioning must be >= 0"),
        ({"max_subsets": "x"}, "max_subsets must be an int"),
        ({"max_subsets": 0}, "max_subsets must be >= 1"),
    ],
)
def test_invalid_options(options, match):
    A, levels = _valid()
    option = next(iter(options))
    bounds = {"max_subsets": "fast", "max_transitioning": "reference"}  # each engine's own bound
    if bounds.get(option, ENGINE) != ENGINE:
        with pytest.raises(TypeError, match="unexpected keyword"):
            solve(A, levels, **options)
        return
    with pytest.raises(ValueRangeError, match=match):
        solve(A, levels, **options)


# --------------------------------------------------------------------------------------------------
# Singular-direction filter (spec §6)
# --------------------------------------------------------------------------------------------------


def _near_singular(rng: np.random.Generator, n: int, smallest: float):
    """A (3, n) Jacobian whose J A⁻¹ Jᵀ has eigenvalues (smallest, 0.3, 1.0), and A."""
    A = random_spd(rng, n)
    L = np.linalg.cholesky(A)
    Q, _ = np.linalg.qr(rng.standard_normal((n, 3)))  # orthonormal columns
    R, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    # J = R diag(√λ) Qᵀ Lᵀ gives J A⁻¹ Jᵀ = R diag(λ) Rᵀ
    J = R @ np.diag(np.sqrt([smallest, 0.3, 1.0])) @ Q.T @ L.T
    return A, J


FILTER = SingularFilter(sigma_high=0.2, sigma_low=0.1)


@pytest.mark.parametrize("smallest", [0.5, 0.15, 0.12, 0.05, 1e-6])
def test_filtered_level_is_the_spectral_filter(smallest):
    rng = np.random.default_rng(11)
    A, J = _near_singular(rng, 6, smallest)
    f = rng.standard_normal(3)
    result = solve(A, [FilteredLevel([Block(J, f)], FILTER)])
    sigma, U = np.linalg.eigh(J @ np.linalg.solve(A, J.T))
    h = FILTER.activation(sigma)
    spectral = U @ np.diag(np.where(h > 0, h / np.maximum(sigma, 1e-300), 0.0)) @ U.T
    np.testing.assert_allclose(result.tau, J.T @ spectral @ f, atol=1e-10)
    assert np.abs(result.tau).max() <= np.abs(J).max() * np.abs(f).sum() * 3 / FILTER.sigma_low
    got = result.levels[0].directions
    np.testing.assert_allclose([s for s, _ in got], sigma, atol=1e-12)
    np.testing.assert_allclose([x for _, x in got], h, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_filtered_level_equals_idva_over_its_directions(seed):
    """A filtered top level above a posture level = the exact IDVA engine with the level replaced
    by one block per eigen-direction u_iᵀJ, u_iᵀf̂ at activation h(σ_i) (spec §6 → §3)."""
    rng = np.random.default_rng(seed)
    n = 7
    A, J = _near_singular(rng, n, rng.uniform(0.11, 0.19))
    f = rng.standard_normal(3)
    J2, f2 = rng.standard_normal((2, n)), rng.standard_normal(2)
    below = [[Block(J2, f2, 0.7)], [Block(np.eye(n), rng.standard_normal(n))]]
    filtered = solve(A, [FilteredLevel([Block(J, f)], FILTER), *below])
    sigma, U = np.linalg.eigh(J @ np.linalg.solve(A, J.T))
    directions = [
        Block((U[:, i] @ J)[None], np.array([U[:, i] @ f]), float(FILTER.activation(sigma[i])))
        for i in range(3)
    ]
    assert 0 < directions[0].activation < 1  # one direction is fading
    explicit = solve(A, [directions, *below])
    np.testing.assert_allclose(filtered.tau, explicit.tau, atol=1e-9)


def test_filter_is_invariant_to_row_order_and_sign():
    rng = np.random.default_rng(5)
    A, J = _near_singular(rng, 6, 0.13)
    f = rng.standard_normal(3)
    posture = [Block(np.eye(6), rng.standard_normal(6))]
    base = solve(A, [FilteredLevel([Block(J, f)], FILTER), posture]).tau
    order = [2, 0, 1]
    flips = np.array([1.0, -1.0, -1.0])
    permuted = solve(A, [FilteredLevel([Block(J[order], f[order])], FILTER), posture]).tau
    flipped = solve(A, [FilteredLevel([Block(flips[:, None] * J, flips * f)], FILTER), posture]).tau
    np.testing.assert_allclose(permuted, base, atol=1e-10)
    np.testing.assert_allclose(flipped, base, atol=1e-10)


def test_filter_keeps_torque_bounded_and_continuous_through_the_singularity():
    rng = np.random.default_rng(8)
    n = 6
    A = random_spd(rng, n)
    f = rng.standard_normal(3)
    taus, raw = [], []
    for smallest in np.geomspace(0.5, 1e-6, 60):
        _, J = _near_singular(np.random.default_rng(3), n, smallest)
        taus.append(solve(A, [FilteredLevel([Block(J, f)], FILTER)]).tau)
        raw.append(solve(A, [[Block(J, f)]]).tau)
    taus, raw = np.array(taus), np.array(raw)
    assert np.abs(raw).max() > 100 * np.abs(taus).max()  # unfiltered, τ grows like 1/√σ
    assert np.abs(np.diff(taus, axis=0)).max() < 0.5 * np.abs(taus).max()  # no jump


def test_singular_filter_validation():
    for low, high in ((0.0, 0.1), (0.2, 0.1), (0.1, float("inf")), (float("nan"), 0.1)):
        with pytest.raises(ValueRangeError, match="sigma_low < sigma_high"):
            SingularFilter(sigma_high=high, sigma_low=low)
    with pytest.raises(ShapeError, match="needs a SingularFilter"):
        FilteredLevel([], 0.1)  # type: ignore[arg-type]


@pytest.mark.parametrize("angle", [0.0, 0.3, np.pi / 4])
def test_repeated_fading_sigma_does_not_depend_on_the_basis(angle):
    """Two directions fading at the same σ are one sub-task: rotating the basis inside their
    eigenspace (here by the rows of J) leaves τ of the levels below unchanged."""
    n = 4
    A = np.eye(n)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s], [s, c]])
    J = np.sqrt(0.015) * rotation @ np.eye(n)[:2]  # J A⁻¹ Jᵀ = 0.015 I₂, h = 0.5
    f = rotation @ np.array([1.0, -2.0])
    below = [
        [Block(np.array([[1.0, 1.0, 1.0, 0.0]]), np.array([3.0]))],
        [Block(np.eye(n), np.ones(n))],
    ]
    result = solve(A, [FilteredLevel([Block(J, f)], FILTER), *below])
    reference = solve(
        A,
        [
            FilteredLevel([Block(np.sqrt(0.015) * np.eye(n)[:2], np.array([1.0, -2.0]))], FILTER),
            *below,
        ],
    )
    np.testing.assert_allclose(result.tau, reference.tau, atol=1e-9)


def test_fading_directions_count_against_max_transitioning():
    """The reference engine counts fading directions against its max_transitioning."""
    solve = engine_reference.solve
    n = 4
    J = np.sqrt([[0.012, 0, 0, 0], [0, 0.014, 0, 0], [0, 0, 0.016, 0]]) @ np.eye(n)
    level = FilteredLevel([Block(J, np.ones(3))], SingularFilter(sigma_high=0.02, sigma_low=0.01))
    assert solve(np.eye(n), [level], max_transitioning=3).tau.shape == (n,)
    with pytest.raises(TooManyTransitionsError, match="3 near-singular directions fade at once"):
        solve(np.eye(n), [level], max_transitioning=2)
    with pytest.raises(ValueRangeError, match="must be a number"):
        SingularFilter("a", 0.01)  # type: ignore[arg-type]


def _avoided_crossing_torques(solver: Callable, gap: float) -> np.ndarray:
    """τ along s ∈ [−0.02, 0.02] (step 2e-4) for a filtered level whose two fading directions go
    through an avoided crossing: ``J A⁻¹ Jᵀ = [[1.5 + s, gap], [gap, 1.5 − s]]`` (σ = 1.5 ±
    √(s² + gap²), band 1 → 2), two generic levels below."""
    rng = np.random.default_rng(1)
    n = 6
    A = random_spd(rng, n)
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    below = [[Block(rng.normal(size=(2, n)), rng.normal(size=2))] for _ in range(2)]
    root = np.linalg.cholesky(A)  # A = L Lᵀ, so J = S [I 0] Qᵀ Lᵀ has J A⁻¹ Jᵀ = S²
    band = SingularFilter(sigma_high=2.0, sigma_low=1.0)
    taus = []
    for s in np.arange(-0.02, 0.02 + 1e-4, 2e-4):
        sigma, U = np.linalg.eigh(np.array([[1.5 + s, gap], [gap, 1.5 - s]]))
        J = (U * np.sqrt(sigma)) @ U.T @ np.eye(n)[:2] @ Q.T @ root.T
        level = FilteredLevel([Block(J, np.array([1.0, 0.5]))], band)
        taus.append(solver(A, [level, *below]).tau)
    return np.array(taus)


@pytest.mark.parametrize("gap", [1e-2, 1e-4, 1e-6, 1e-9, 0.0])
def test_fading_directions_through_an_avoided_crossing_keep_the_torque_continuous(gap):
    """Two fading σ that cross or nearly cross: eigh's eigenvectors turn by 90° over a change of
    s of about the gap, which an independent pair of sub-tasks passes on to the levels below as a
    spike (steeper the narrower the crossing, a jump in the limit). The filter's coupling bonds
    them there: the largest step of τ over the path does not depend on the gap."""
    taus = _avoided_crossing_torques(solve, gap)
    wide = _avoided_crossing_torques(engine_reference.solve, 0.05)  # eigenvectors turn slowly
    steepest = np.abs(np.diff(wide, axis=0)).max()
    assert np.abs(np.diff(taus, axis=0)).max() < 2.0 * steepest
    assert np.abs(taus).max() < 2.0 * np.abs(wide).max()


def test_independent_directions_spike_through_an_avoided_crossing(monkeypatch):
    """The check above can fail: with the bonds switched off (independent sub-tasks at any gap)
    the same crossing makes τ jump."""
    monkeypatch.setattr("taskstack.activation.COUPLING_WIDTH", 1e-15)
    wide = _avoided_crossing_torques(solve, 0.05)
    narrow = _avoided_crossing_torques(solve, 1e-6)
    assert np.abs(np.diff(narrow, axis=0)).max() > 50 * np.abs(np.diff(wide, axis=0)).max()


def test_row_weights_set_the_filters_metric_only():
    """FilteredLevel weights: a feasible level's τ and every residual unchanged; σ in the
    weighted rows' units (W M A⁻¹ Mᵀ W); fading directions the same on both engines."""
    rng = np.random.default_rng(4)
    n = 6
    A = random_spd(rng, n)
    J, f = rng.normal(size=(3, n)), rng.normal(size=3)
    posture = [Block(np.eye(n), rng.normal(size=n))]
    wide = SingularFilter(sigma_high=1e-6, sigma_low=1e-7)  # nothing fades
    w = np.array([0.5, 2.0, 3.0])
    plain = solve(A, [FilteredLevel([Block(J, f)], wide), posture])
    weighted = solve(A, [FilteredLevel([Block(J, f)], wide, [w]), posture])
    np.testing.assert_allclose(weighted.tau, plain.tau, atol=1e-10)
    assert weighted.levels[0].residual == pytest.approx(plain.levels[0].residual, abs=1e-9)
    sigma = np.linalg.eigvalsh((w[:, None] * J) @ np.linalg.solve(A, (w[:, None] * J).T))
    np.testing.assert_allclose([s for s, _ in weighted.levels[0].directions], sigma, rtol=1e-9)
    # a band over the weighted σ: directions fade, both engines agree
    band = SingularFilter(sigma_high=float(sigma[1]) * 1.2, sigma_low=float(sigma[0]) * 0.8)
    levels = [FilteredLevel([Block(J, f, 0.7)], band, [w]), posture]
    fast_tau = fast_engine.solve(A, levels).tau
    np.testing.assert_allclose(engine_reference.solve(A, levels).tau, fast_tau, atol=1e-9)
    assert 0.0 < weighted_h(solve(A, levels)) < 1.0
    with pytest.raises(ShapeError, match="one row weight per block"):
        FilteredLevel([Block(J, f)], band, [w, w])
    with pytest.raises(ValueRangeError, match="row weights must be > 0"):
        FilteredLevel([Block(J, f)], band, [np.array([1.0, 0.0, 1.0])])


def weighted_h(result: EngineResult) -> float:
    """The smallest h of the first level's directions."""
    return min(h for _, h in result.levels[0].directions)
