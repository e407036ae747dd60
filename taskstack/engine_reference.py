"""The reference IDVA engine: the straightforward implementation every fast path is tested against.

The records (:class:`~taskstack.engine.Block`, :class:`~taskstack.engine.EngineResult`, ...) are
those of :mod:`taskstack.engine`, the fast engine the controller uses.

Inputs, records and the mathematics (the corrected eq. 12′, the closed form of IDVA, the spectral
filter) are those of :mod:`taskstack.engine`'s docstring and ``docs/idva-spec.md``; this module
computes them the straightforward way: every subset of transitioning blocks solved on its own by the
(12′) recursion with a null-space projector N and ``eigh`` at every level.

The pseudo-inverse drops eigenvalues ≤ ``rank_rtol · tr(J_k A⁻¹ J_kᵀ)``: directions a level has
lost to the levels above (numerical rank, not damping; near-singular directions are the business
of a singular-direction task, spec §6).

It is the lexicographic optimum: each level's accelerations are met as well as the levels above
allow, and among the torques that do so the one of least ``τᵀ A⁻¹ τ`` is returned. The paper prints
eq. (12) without the coupling term ``− J_k A⁻¹ τ_{k−1}``; ``paper_literal=True`` reproduces that
printed form for comparison only (no IDVA identity holds for it).

IDVA (spec §3): h = 0 dropped, h = 1 never branched, the m transitioning blocks combined by the
closed form over all 2^m subsets (``max_transitioning`` guards m; beyond it TooManyTransitionsError);
``method="ordered"`` the spec's m + 1-solve approximation.

This is the straightforward reference implementation, kept simple on purpose: a fast path must be
tested against it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np

from taskstack.activation import SingularFilter
from taskstack.engine import (
    Block,
    EngineResult,
    FilteredLevel,
    LevelDiagnostics,
    _check_levels,
    all_on,
)
from taskstack.errors import NonFiniteError, TooManyTransitionsError, ValueRangeError
from taskstack.linalg import MassMatrix

Method = Literal["exact", "ordered"]

#: Relative eigenvalue threshold of the truncated pseudo-inverse (numerical rank, not damping).
DEFAULT_RANK_RTOL = 1e-9
#: Default bound on the number of blocks in transition at once (2**12 = 4096 solves).
DEFAULT_MAX_TRANSITIONING = 12

#: One level's (dim, rank, ((σ, h), ...)) along the branch with every fading direction on.
_Diagnostics = tuple[int, int, tuple[tuple[float, float], ...]]


def _hierarchy(
    mass: MassMatrix,
    levels: Sequence[Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]],
    filters: Sequence[SingularFilter | None],
    rank_rtol: float,
    paper_literal: bool,
    max_fading: int = DEFAULT_MAX_TRANSITIONING,
) -> tuple[np.ndarray, list[_Diagnostics]]:
    """τ*(S) by (12′): ``levels`` holds (J, f̂, row weight) of the blocks of S.

    A level with a SingularFilter inverts ``M A⁻¹ Mᵀ = U Σ Uᵀ`` direction by direction, each
    direction a sub-task of activation h(σ_i) (spec §6): directions at h = 1 are kept, at h = 0
    dropped, and the levels below are the expectation over the fading ones under the filter's
    :meth:`~taskstack.activation.SingularFilter.coupling` (independent sub-tasks as in spec §3,
    bonded where their σ nearly coincide). Returns τ and, per level, (dim, rank, ((σ, h), ...)) along
    the branch with every fading direction on.
    """
    n, A_inv = mass.n, mass.inverse
    diagnostics: list[_Diagnostics] = []

    def descend(k: int, tau: np.ndarray, N: np.ndarray, record: bool) -> np.ndarray:
        if k == len(levels):
            return tau
        level = levels[k]
        if not level:
            if record:
                diagnostics.append((0, 0, ()))
            return descend(k + 1, tau, N, record)
        J = np.vstack([jacobian for jacobian, _, _ in level])
        f = np.concatenate([command for _, command, _ in level])
        singular = filters[k]
        if singular is not None:  # the filter's metric: rows weighted (FilteredLevel.weights)
            w = np.concatenate([weight for _, _, weight in level])
            J, f = w[:, None] * J, w * f
        M = J @ N
        A_inv_Mt = A_inv @ M.T
        scale = float(np.einsum("ij,ji->", J, A_inv @ J.T))  # tr(J A⁻¹ Jᵀ) > 0 unless J = 0
        demand = f if paper_literal else f - J @ (A_inv @ tau)
        sigma, U = np.linalg.eigh(M @ A_inv_Mt)
        kept = sigma > rank_rtol * scale
        sigma, U = sigma[kept], U[:, kept]
        h = np.ones(len(sigma)) if singular is None else singular.activation(sigma)
        fading = np.flatnonzero((h > 0.0) & (h < 1.0))  # ascending σ
        if len(fading) > max_fading:
            raise TooManyTransitionsError(
                f"level {k}: {len(fading)} near-singular directions fade at once, more than "
                f"max_transitioning = {max_fading}; raise it or widen the filter's band"
            )
        if record:
            directions = (
                () if singular is None else tuple(zip(sigma.tolist(), h.tolist(), strict=True))
            )
            diagnostics.append((J.shape[0], int(np.count_nonzero(h > 0.0)), directions))
        total = np.zeros(n)
        # The fading directions' joint law (independent unless their σ nearly coincide).
        patterns, weights = (
            singular.coupling(sigma[fading])
            if singular is not None and len(fading)
            else (np.zeros((1, 0), bool), [1.0])
        )
        for mask, weight in zip(patterns, weights, strict=True):
            on = h == 1.0
            on[fading] = mask
            Lam = (U[:, on] / sigma[on]) @ U[:, on].T
            below = descend(
                k + 1,
                tau + M.T @ (Lam @ demand),
                N - A_inv_Mt @ Lam @ M,
                record and bool(np.all(mask)),
            )
            total = total + weight * below
        return total

    tau = descend(0, np.zeros(n), np.eye(n), True)
    return tau, diagnostics


def hierarchy(
    mass_matrix: np.ndarray | MassMatrix,
    levels: Sequence[Sequence[Block]],
    *,
    rank_rtol: float = DEFAULT_RANK_RTOL,
    paper_literal: bool = False,
) -> EngineResult:
    """The ordinary hierarchical controller τ*(S): every block with h > 0 fully on, h ignored.

    Same inputs and result as :func:`solve`; blocks with h = 0 are still left out.
    """
    return solve(mass_matrix, all_on(levels), rank_rtol=rank_rtol, paper_literal=paper_literal)


def solve(
    mass_matrix: np.ndarray | MassMatrix,
    levels: Sequence[Sequence[Block]],
    *,
    method: Method = "exact",
    rank_rtol: float = DEFAULT_RANK_RTOL,
    max_transitioning: int = DEFAULT_MAX_TRANSITIONING,
    paper_literal: bool = False,
) -> EngineResult:
    """Joint torque of exact IDVA over ``levels`` (index 0 highest), see the module docstring.

    Args:
        mass_matrix: A, shape (n, n), symmetric positive definite, or a
            :class:`~taskstack.linalg.MassMatrix` already factored this tick.
        levels: sequence of levels, each a sequence of :class:`Block` of equal priority.
        method: ``"exact"`` (closed form over the 2^m subsets of transitioning blocks) or
            ``"ordered"`` (m + 1 solves, an approximation; spec §3).
        rank_rtol: relative eigenvalue threshold of the truncated pseudo-inverse.
        max_transitioning: largest m accepted by ``"exact"``; beyond it TooManyTransitionsError.
        paper_literal: use the paper's printed eq. (12) (no coupling term) and its recursion (16),
            for comparison only.

    Raises:
        ShapeError, NonFiniteError, ActivationError, MassMatrixError: invalid input.
        TooManyTransitionsError: more than ``max_transitioning`` blocks in transition.
    """
    mass = mass_matrix if isinstance(mass_matrix, MassMatrix) else MassMatrix(mass_matrix)
    checked = _check_levels(levels, mass.n)
    filters = [level.singular if isinstance(level, FilteredLevel) else None for level in levels]
    levels = checked
    _check_options(method, rank_rtol, max_transitioning)

    # Classify: h = 0 dropped, h = 1 fixed (F), 0 < h < 1 transitioning (M), keyed (level, index).
    # The paper's recursion has no such shortcut: there an h = 0 task is branched like any other.
    lowest = -1.0 if paper_literal else 0.0
    moving = [
        (k, i)
        for k, level in enumerate(levels)
        for i, b in enumerate(level)
        if lowest < b.activation < 1
    ]
    dropped = 0 if paper_literal else sum(b.activation == 0.0 for level in levels for b in level)
    m = len(moving)

    def row_weight(k: int, i: int) -> np.ndarray:
        level = levels[k]
        if isinstance(level, FilteredLevel) and level.weights is not None:
            return level.weights[i]
        return np.ones(level[i].dim)

    def subset_levels(on: set[tuple[int, int]], commands: dict | None = None) -> list[list]:
        """(J, f̂, row weight) per level for F ∪ ``on``; ``commands`` overrides f̂ by key (the
        recursion)."""
        return [
            [
                (b.jacobian, (commands or {}).get((k, i), b.command), row_weight(k, i))
                for i, b in enumerate(level)
                if b.activation == 1.0 or (k, i) in on
            ]
            for k, level in enumerate(levels)
        ]

    solved: dict[frozenset[tuple[int, int]], tuple[np.ndarray, list[_Diagnostics]]] = {}

    def tau_star(on: set[tuple[int, int]]) -> tuple[np.ndarray, list[_Diagnostics]]:
        """τ*(F ∪ on) and its (dim, rank) per level; each subset solved once per call of solve."""
        key = frozenset(on)
        if key not in solved:
            solved[key] = _hierarchy(
                mass, subset_levels(on), filters, rank_rtol, paper_literal, max_transitioning
            )
        return solved[key]

    if m > max_transitioning and method == "exact":
        raise TooManyTransitionsError(
            f"{m} blocks are in transition at once; exact IDVA enumerates 2^m = {2**m} "
            f"subsets and max_transitioning is {max_transitioning}. Raise max_transitioning, "
            "use method='ordered' (m + 1 solves, approximate), or stagger the transitions."
        )
    if paper_literal:
        if method != "exact":
            raise ValueRangeError(
                "paper_literal=True evaluates the paper's recursion; use method='exact'"
            )
        tau, solves = _recursion(mass, levels, filters, moving, subset_levels, rank_rtol)
    elif method == "exact":
        tau = np.zeros(mass.n)
        for mask in itertools.product((False, True), repeat=m):
            weight = math.prod(
                levels[k][i].activation if on else 1.0 - levels[k][i].activation
                for (k, i), on in zip(moving, mask, strict=True)
            )
            tau = (
                tau
                + weight * tau_star({key for key, on in zip(moving, mask, strict=True) if on})[0]
            )
        solves = 2**m
    else:  # ordered: τ ≈ Σ_k (h_(k) − h_(k+1)) τ*(F ∪ first k), h sorted descending
        order = sorted(moving, key=lambda key: -levels[key[0]][key[1]].activation)
        h_sorted = [1.0] + [levels[k][i].activation for k, i in order] + [0.0]
        tau = np.zeros(mass.n)
        for count in range(m + 1):
            tau = tau + (h_sorted[count] - h_sorted[count + 1]) * tau_star(set(order[:count]))[0]
        solves = m + 1

    if not np.all(np.isfinite(tau)):
        raise NonFiniteError(f"engine produced a non-finite torque {tau}; inputs were finite")

    # Diagnostics from the all-on hierarchy τ*(F ∪ M) (already solved by "exact" and "ordered").
    tau_all, ranks = tau_star({(k, i) for k, i in moving if levels[k][i].activation > 0.0})
    diagnostics = []
    for level, (dim, rank, directions) in zip(levels, ranks, strict=True):
        active = [b for b in level if b.activation > 0.0]
        residual = 0.0
        if active:
            J = np.vstack([b.jacobian for b in active])
            f = np.concatenate([b.command for b in active])
            residual = float(np.linalg.norm(f - J @ (mass.inverse @ tau_all)))
        diagnostics.append(LevelDiagnostics(dim, rank, residual, directions))

    return EngineResult(
        tau=tau,
        levels=tuple(diagnostics),
        transitioning=m,
        dropped=dropped,
        subsets_evaluated=solves,
    )


def _recursion(
    mass: MassMatrix,
    levels: Sequence[Sequence[Block]],
    filters: Sequence[SingularFilter | None],
    moving: Sequence[tuple[int, int]],
    subset_levels: Callable[..., list],
    rank_rtol: float,
) -> tuple[np.ndarray, int]:
    """The paper's recursion (16), memoised over subsets of M, with the printed hierarchy (12)."""
    memo: dict[frozenset, np.ndarray] = {}

    def tau_of(on: frozenset) -> np.ndarray:
        if on not in memo:
            commands = {}
            for k, i in on:
                block = levels[k][i]
                others = mass.inverse @ tau_of(on - {(k, i)})
                commands[(k, i)] = block.activation * block.command + (1.0 - block.activation) * (
                    block.jacobian @ others
                )
            memo[on] = _hierarchy(mass, subset_levels(on, commands), filters, rank_rtol, True)[0]
        return memo[on]

    return tau_of(frozenset(moving)), len(memo) or 1


def _check_options(method: object, rank_rtol: object, max_transitioning: object) -> None:
    if method not in ("exact", "ordered"):
        raise ValueRangeError(f"method must be 'exact' or 'ordered', got {method!r}")
    if not isinstance(rank_rtol, (int, float)) or not 0.0 <= rank_rtol < 1e-3:
        raise ValueRangeError(
            f"rank_rtol must be a number in [0, 1e-3) (a numerical-rank threshold relative to "
            f"tr(J A⁻¹ Jᵀ); default {DEFAULT_RANK_RTOL}), got {rank_rtol!r}"
        )
    if isinstance(max_transitioning, bool) or not isinstance(max_transitioning, int):
        raise ValueRangeError(f"max_transitioning must be an int >= 0, got {max_transitioning!r}")
    if max_transitioning < 0:
        raise ValueRangeError(f"max_transitioning must be >= 0, got {max_transitioning}")
