"""The IDVA engine: joint torque for a hierarchy of prioritised tasks with continuous activations.

This module works on plain arrays; it knows nothing of robots, frames or time. The mathematics is in
``docs/idva-spec.md``; equation numbers are the paper's (Han and Park 2013). It is the fast path;
:mod:`taskstack.engine_reference` is the straightforward implementation it is tested against (same
torque to round-off wherever the work bound below is not reached).

Inputs
    ``A``        joint mass matrix, shape (n, n), symmetric positive definite.
    ``levels``   priority levels, index 0 highest. Each level is a sequence of :class:`Block`, tasks
                 of equal priority. A block holds a task Jacobian ``J`` (m, n), its *compensated*
                 command ``f̂ = f* + J A⁻¹ (b + g) − J̇ q̇`` (m,) (spec §1, eq. 4) and an activation
                 ``h`` in [0, 1].

With f̂ written this way, ``J A⁻¹ τ`` is exactly the acceleration that torque τ gives the task, in f̂
coordinates; that is what makes every identity below hold.

Ordinary hierarchy ``τ*(S)`` (spec §2, the corrected eq. 12′), for the tasks S fully on::

    τ_0 = 0,  N_0 = I
    M_k  = J_k N_{k−1}                      J_k: rows of every block of level k in S
    Λ_k| = pinv(M_k A⁻¹ M_kᵀ)               truncated: eigenvalues ≤ rank_rtol · tr(J_k A⁻¹ J_kᵀ) dropped
    τ_k  = τ_{k−1} + M_kᵀ Λ_k| (f̂_k − J_k A⁻¹ τ_{k−1})
    N_k  = N_{k−1} − A⁻¹ M_kᵀ Λ_k| M_k

the lexicographic optimum of least ``τᵀ A⁻¹ τ``.

IDVA (spec §3). Blocks with h = 0 are dropped exactly, blocks with h = 1 (the set F) are never
branched, and the m transitioning blocks (0 < h < 1) combine by the closed form of the recursion (16)::

    τ = Σ_{P ⊆ M}  Π_{i∈P} h_i · Π_{j∈M∖P} (1 − h_j) · τ*(F ∪ P)

the expectation of the ordinary controller when each transitioning block is on, independently, with
probability h_i. A level with a :class:`SingularFilter` (spec §6) makes each eigen-direction of its
``M A⁻¹ Mᵀ`` a sub-task of activation h(σ); fading directions branch like transitioning blocks.

How it is computed
    * **Whitened coordinates.** With ``A = L Lᵀ`` (one Cholesky factor per tick), ``u = L⁻¹ τ`` and
      ``J̃ = J L⁻ᵀ``, (12′) becomes an ordinary least-norm lexicographic least-squares problem:
      ``M A⁻¹ Mᵀ = J̃ P J̃ᵀ`` with ``P`` the orthogonal projector onto what the levels above leave
      free (``N = L⁻ᵀ P Lᵀ``), ``Δu = (J̃P)ᵀ Λ d``, ``P ← P − (J̃P)ᵀ Λ (J̃P)``, ``τ = L u``.
    * **One tree, batched.** The subsets share every level above their first difference: the engine
      walks the levels once, carrying a batch of partial solutions (u, P, weight) — one per branch
      so far — and multiplies the batch only at a level that holds transitioning blocks or fading
      directions. Each level is one pass over the batch, compiled (:mod:`taskstack._kernels`: the
      loops over branches, which numpy would run as dozens of small calls); blocks that are off in a
      branch have their rows zeroed (regularised on the diagonal), so every branch has the same
      shapes. The torque is the weighted sum of the leaves: ``τ = L Σ_b w_b u_b``.
    * **One factorisation when every level is full rank.** If each level above the lowest has
      rows independent of each other and of the levels above, the hierarchy meets them all and its
      solution is the least-norm one over their stacked rows; the stacked Gram matrix is the same
      in every branch (a branch only switches rows off) and its Cholesky factor holds each level's
      projected Gram matrix as a diagonal block, so one factorisation certifies and solves every
      level at once (:meth:`_Solver._fused`); the lowest level then takes what is left.
    * **Cholesky-class inverses where the rank is certain, eigendecomposition only where it is
      not.** A level whose rows are independent in the free space is inverted through its Gram
      matrix; a level that takes every remaining degree of freedom (a posture level) through the
      regularised normal matrix ``Mᵀ M + c (I − P)``. Each is accepted only with a certificate that
      every eigenvalue is above the truncation threshold (``1 / ‖G⁻¹‖_F``, a lower bound of the
      smallest eigenvalue); a rank-deficient level whose dropped part is round-off through a QR
      factorisation with column pivoting, certified the same way; otherwise, and at every filtered
      level, the branch takes the exact truncated eigendecomposition of the reference. Once no
      degree of freedom is left, the levels below are not solved.

Work bound (``max_subsets``, one bound over every level and filter). Exact IDVA costs 2^m ordinary
solves. The engine evaluates the expectation under a *coupling* of the blocks' on/off draws: every
pattern stands for an interval of one uniform U, its weight the interval's length (:class:`_Split`).
An *exact* block cuts each interval at the fraction h (independent of everything: exact IDVA when
every block is exact); a *chained* block is on iff U < h — the ordered form of spec §3 among the
chained blocks, correlated with the exact ones through the order of the pieces — and costs one
leaf, not twice as many: leaves ``N ← N · 2^e_k + c_k`` level by level (:func:`coupling_cost`).
Any such coupling keeps τ continuous in every h and exact at the vertices of the h-cube (there
the draw is deterministic). A :class:`TransitionPlan` makes a block entering transition exact
while the coupling stays within the bound (times φ, the factor the fading directions multiplied
the last tick's leaves by), else chained, and keeps each block's role while it is in transition,
so that roles change only at h = 0 or 1, where every coupling agrees — or by a *demotion*: while
the cost exceeds the bound, the exact block last in stack order becomes chained, its cut moving
from the exact one to the chained one as λ rises by a cosine step over ``demotion_time`` (no
extra leaves), one block at a time, until the cost is within the bound or every block is
chained (m + 1 leaves, the least a coupling exact at the vertices can cost). A filtered level
combines up to ``DIRECTIONS_EXACT`` fading directions per branch exactly, the rest of that
branch's by the ordered coupling (fewer only when the branches exceed
``EMERGENCY_FACTOR × max_subsets``). Every result says how many items were approximated
(``EngineResult.approximated``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple, cast

import numpy as np

from taskstack import _kernels
from taskstack._kernels import warm_up as warm_up  # re-exported: the controller warms up at set-up
from taskstack.activation import SingularFilter, cosine_step
from taskstack.errors import NonFiniteError, ShapeError, ValueRangeError
from taskstack.linalg import MassMatrix, cholesky_and_inverse
from taskstack.validation import as_activation, as_array

Method = Literal["exact", "ordered"]

#: Relative eigenvalue threshold of the truncated pseudo-inverse (numerical rank, not damping).
DEFAULT_RANK_RTOL = 1e-9
#: Default bound on the leaves (ordinary hierarchical solves) of one tick: exact IDVA up to six
#: blocks in transition; keeps the Panda collision scenario's hardest tick under 2 ms here.
DEFAULT_MAX_SUBSETS = 64
#: Default duration of the blend that demotes an exact block to the ordered coupling, s.
DEFAULT_DEMOTION_TIME = 0.05
#: Fading directions of a filtered level combined exactly in each branch (the rest: the ordered
#: coupling). With at most one more fading at once — every level of a robot arm with ≤ 5 fading
#: directions — the coupling never changes while a direction fades, so the torque is continuous.
DIRECTIONS_EXACT = 4
#: When that would make more than EMERGENCY_FACTOR × max_subsets leaves, the directions get only
#: the room the bound leaves (the coupling may then change with the number of branches).
EMERGENCY_FACTOR = 16


@dataclass(frozen=True)
class Block:
    """One task of a level as the engine sees it.

    Attributes:
        jacobian: task Jacobian J, shape (m, n).
        command: compensated command f̂ (m,), in the task's acceleration units (m/s², rad/s², ...).
        activation: h in [0, 1]; 0 drops the task exactly, 1 keeps it fully on.
        name: optional label used in error messages, diagnostics and :class:`TransitionPlan`.
    """

    jacobian: np.ndarray
    command: np.ndarray
    activation: float = 1.0
    name: str = ""

    def __post_init__(self) -> None:
        label = f"block {self.name!r}" if self.name else "block"
        jacobian = as_array(f"{label} jacobian", self.jacobian, (None, None))
        command = as_array(f"{label} command", self.command, (jacobian.shape[0],))
        if jacobian.shape[0] == 0:
            raise ShapeError(f"{label} has a Jacobian with no rows; a task needs dimension >= 1")
        object.__setattr__(self, "jacobian", jacobian)
        object.__setattr__(self, "command", command)
        object.__setattr__(
            self, "activation", as_activation(f"{label} activation", self.activation)
        )

    @classmethod
    def trusted(
        cls, jacobian: np.ndarray, command: np.ndarray, activation: float, name: str = ""
    ) -> Block:
        """A Block from values already checked (float arrays of shapes (m, n) and (m,), finite,
        h a float in [0, 1]): the control loop's constructor, without re-validation."""
        block = object.__new__(cls)
        object.__setattr__(block, "jacobian", jacobian)
        object.__setattr__(block, "command", command)
        object.__setattr__(block, "activation", activation)
        object.__setattr__(block, "name", name)
        return block

    @property
    def dim(self) -> int:
        """Task dimension m."""
        return self.jacobian.shape[0]


class FilteredLevel(Sequence):
    """A level (a sequence of Block) whose near-singular directions a SingularFilter fades.

    ``weights``: one row weight (m_i,) > 0 per block, or None for ones: the filter decomposes
    ``W M A⁻¹ Mᵀ W`` (W = diag of the weights), so that σ is in the weighted rows' units (the
    automatic filter's, :mod:`taskstack.singularity`). A weight changes neither a feasible
    level's torque nor the diagnostics (residuals are in the rows' own units).
    """

    def __init__(
        self,
        blocks: Sequence[Block],
        singular: SingularFilter,
        weights: Sequence[np.ndarray] | None = None,
    ) -> None:
        if not isinstance(singular, SingularFilter):
            raise ShapeError(f"FilteredLevel needs a SingularFilter, got {singular!r}")
        self.blocks = list(blocks)
        self.singular = singular
        self.weights: list[np.ndarray] | None = None
        if weights is not None:
            if len(weights) != len(self.blocks):
                raise ShapeError(
                    f"FilteredLevel needs one row weight per block ({len(self.blocks)}), "
                    f"got {len(weights)}"
                )
            self.weights = []
            for block, weight in zip(self.blocks, weights, strict=True):
                w = as_array(f"row weight of block {block.name!r}", weight, (block.dim,))
                if not np.all(w > 0.0):
                    raise ValueRangeError(f"row weights must be > 0, got {w}")
                self.weights.append(w)

    @classmethod
    def trusted(
        cls, blocks: list[Block], singular: SingularFilter, weights: list[np.ndarray] | None
    ) -> FilteredLevel:
        """A FilteredLevel from values already checked (weights (m_i,) > 0 per block, or None):
        the control loop's constructor, without re-validation."""
        level = object.__new__(cls)
        level.blocks, level.singular, level.weights = blocks, singular, weights
        return level

    def row_weights(self, indices: Sequence[int]) -> np.ndarray | None:
        """The weights of the blocks ``indices``' rows, concatenated; None if unweighted."""
        if self.weights is None or not indices:
            return None
        if len(indices) == 1:
            return self.weights[indices[0]]
        return np.concatenate([self.weights[i] for i in indices])

    def __getitem__(self, index: int) -> Block:  # type: ignore[override]
        return self.blocks[index]

    def __iter__(self) -> Iterator[Block]:
        return iter(self.blocks)

    def __len__(self) -> int:
        return len(self.blocks)


class LevelDiagnostics(NamedTuple):
    """What one priority level got, in the ordinary hierarchy with every active block fully on.

    Attributes:
        dim: rows of the level's active blocks (blocks with h > 0).
        rank: rank of the level in the null space of the levels above (≤ dim).
        residual: ‖f̂_k − J_k A⁻¹ τ*‖, the part of the level's command the levels above leave
            unachievable, in task-acceleration units.
        directions: for a FilteredLevel, (σ_i, h(σ_i)) of each direction (ascending σ); else ().
    """

    dim: int
    rank: int
    residual: float
    directions: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class EngineResult:
    """Torque and diagnostics of one :func:`solve`.

    Attributes:
        tau: joint torque, shape (n,), N·m (or the units of ``A q̈``).
        levels: one :class:`LevelDiagnostics` per input level, highest first.
        transitioning: number m of blocks with 0 < h < 1.
        dropped: number of blocks with h = 0 (left out exactly).
        subsets_evaluated: ordinary hierarchical solves, i.e. leaves of the branch tree (2^m for
            exact IDVA without fading directions).
        approximated: transitioning blocks and fading directions combined by the ordered coupling
            instead of independently (0: the torque is exact IDVA).
        level_tau: each level's part of τ (levels, n), N·m: the expectation of the torque it adds
            to the levels above it, in their dynamically consistent null space; the rows sum to
            τ, and the first k sum to the torque of the first k levels alone. None where not
            asked for (``solve(parts=True)``) or not computed (the reference engine).
    """

    tau: np.ndarray
    levels: tuple[LevelDiagnostics, ...]
    transitioning: int
    dropped: int
    subsets_evaluated: int
    approximated: int = 0
    level_tau: np.ndarray | None = None


class TransitionRoles(NamedTuple):
    """How the transitioning blocks are combined at one tick (:meth:`TransitionPlan.update`).

    Attributes:
        exact: names of the blocks combined independently (exact IDVA among them).
        demoting: an exact block being moved to the ordered coupling (chained), or None; the
            exact block last in stack order.
        weight: λ in [0, 1] of that move: from τ(exact) at 0 to τ(exact ∖ {demoting}) at 1.
    """

    exact: frozenset[str]
    demoting: str | None = None
    weight: float = 0.0


class TransitionPlan:
    """Which transitioning blocks are combined exactly, remembered from tick to tick.

    A block entering transition (0 < h < 1) is made *exact* (independent of every other) if the
    coupling then stays within ``max_subsets`` leaves (:func:`coupling_cost` × φ); otherwise it
    is *chained* (on iff a shared uniform U < h: one leaf more, spec §3's ordered form). It keeps
    that role until it leaves transition or is demoted: roles change at h = 0 or 1, where every
    coupling gives the same torque, or by a demotion blended over ``demotion_time`` s.

    Demotion (when ``update`` is given the time): while the coupling costs more than the bound
    (chained blocks entered when it was full, or φ grew), the exact block last in stack order
    becomes chained, the torque being the blend ``(1 − λ) τ(before) + λ τ(after)`` with λ the
    cosine step from 0 to 1 over ``demotion_time``; one block at a time, until the cost is within
    the bound. The blend is one coupling on the leaves of the first (no extra work). The torque
    stays continuous in time, and in every h at each λ.

    φ ≥ 1 (``fading`` in :meth:`update`) is the factor by which fading singular directions
    multiply the leaves, measured on the last tick (:meth:`fading_factor`), so that the one bound
    covers the blocks and the filters together.
    """

    def __init__(
        self, max_subsets: int = DEFAULT_MAX_SUBSETS, demotion_time: float = DEFAULT_DEMOTION_TIME
    ) -> None:
        self.max_subsets = _check_budget(max_subsets)
        if not (isinstance(demotion_time, (int, float)) and 0.0 < demotion_time < math.inf):
            raise ValueRangeError(f"demotion_time must be a time > 0 in s, got {demotion_time!r}")
        self.demotion_time = float(demotion_time)
        self._exact: dict[str, None] = {}
        self._surplus: dict[str, None] = {}
        self._level: dict[str, int] = {}  # level index of each block in transition
        self._order: list[str] = []  # the blocks in transition, in stack order
        self._demoting: tuple[str, float] | None = None  # (name, start time)
        self._fading = 1.0

    @property
    def exact(self) -> frozenset[str]:
        """Names of the blocks currently combined exactly."""
        return frozenset(self._exact)

    @property
    def surplus(self) -> frozenset[str]:
        """Names of the blocks currently chained (the ordered coupling)."""
        return frozenset(self._surplus)

    @property
    def demoting(self) -> str | None:
        """The exact block being demoted to the ordered coupling, or None."""
        return None if self._demoting is None else self._demoting[0]

    def cost(self, exact: Collection[str] | None = None) -> int:
        """Leaves of the blocks' coupling (:func:`coupling_cost`), with ``exact`` (default: the
        current ones) exact and the others in transition chained."""
        exact = self._exact if exact is None else exact
        counts: dict[int, list[int]] = {}
        for name in self._order:
            counts.setdefault(self._level.get(name, 0), [0, 0])[name not in exact] += 1
        return coupling_cost(counts)

    def fading_factor(self, result: EngineResult) -> float:
        """φ ≥ 1 of a tick's result: its leaves over the cost of its blocks' coupling."""
        if result.transitioning != len(self._order):
            return 1.0  # roles and result disagree (not this plan's tick): no information
        return max(1.0, result.subsets_evaluated / self.cost())

    def update(
        self,
        moving: Sequence[str],
        t: float | None = None,
        fading: float = 1.0,
        levels: Sequence[int] | None = None,
    ) -> TransitionRoles:
        """Forget blocks no longer in transition, place new ones (in the order given, the
        stack's), and with the time ``t`` (s) advance or start a demotion; the roles of this tick.

        Args:
            moving: names of the blocks in transition, in stack order.
            t: the time, s; None: no demotion is started or advanced.
            fading: φ of the last tick (:meth:`fading_factor`).
            levels: the level index of each block of ``moving`` (None: all in one level).
        """
        self._fading = max(1.0, float(fading))
        if self._order != list(moving):  # blocks entered or left transition: place them
            if levels is not None:
                self._level = dict(zip(moving, levels, strict=True))
            current = set(moving)
            for role in (self._exact, self._surplus):
                for name in [name for name in role if name not in current]:
                    del role[name]
            if self._demoting is not None and self._demoting[0] not in current:
                self._demoting = None  # it left transition: nothing left to blend
            self._order = list(moving)
            for name in moving:
                if name in self._exact or name in self._surplus:
                    continue
                if self._demoting is None and (  # during a demotion newcomers are chained
                    self.cost({*self._exact, name}) * self._fading <= self.max_subsets
                ):
                    self._exact[name] = None
                else:
                    self._surplus[name] = None
        if t is None:
            return TransitionRoles(frozenset(self._exact))
        while True:
            if self._demoting is None:
                if self.cost() * self._fading <= self.max_subsets or not self._exact:
                    return TransitionRoles(frozenset(self._exact))
                last = [name for name in self._order if name in self._exact][-1]
                self._demoting = (last, t)
            name, start = self._demoting
            weight = cosine_step((t - start) / self.demotion_time)
            if weight < 1.0:
                return TransitionRoles(frozenset(self._exact), name, weight)
            del self._exact[name]  # the blend is over: the block is chained
            self._surplus[name] = None
            self._demoting = None

    def reset(self) -> None:
        """Forget every role (a new run)."""
        self._exact.clear()
        self._surplus.clear()
        self._level.clear()
        self._order.clear()
        self._demoting = None
        self._fading = 1.0


def solve(
    mass_matrix: np.ndarray | MassMatrix,
    levels: Sequence[Sequence[Block]],
    *,
    method: Method = "exact",
    rank_rtol: float = DEFAULT_RANK_RTOL,
    max_subsets: int = DEFAULT_MAX_SUBSETS,
    exact: Collection[str] | None = None,
    demoting: str | None = None,
    demotion_weight: float = 0.0,
    paper_literal: bool = False,
    check: bool = True,
    left_out: int = 0,
    parts: bool = False,
) -> EngineResult:
    """Joint torque of IDVA over ``levels`` (index 0 highest), see the module docstring.

    Args:
        mass_matrix: A, shape (n, n), symmetric positive definite, or a
            :class:`~taskstack.linalg.MassMatrix` already factored this tick.
        levels: sequence of levels, each a sequence of :class:`Block` of equal priority (a
            :class:`FilteredLevel` for a level with a SingularFilter).
        method: ``"exact"`` (closed form over the subsets of transitioning blocks, within
            ``max_subsets``) or ``"ordered"`` (every transitioning block chained: the ordered
            coupling, m + 1 solves, an approximation; spec §3).
        rank_rtol: relative eigenvalue threshold of the truncated pseudo-inverse.
        max_subsets: bound on the leaves (see the module docstring).
        exact: names of the transitioning blocks to combine exactly, the others chained (a
            :class:`TransitionRoles` from :meth:`TransitionPlan.update`); None: in stack order,
            each exact if the whole coupling then stays within the bound.
        demoting, demotion_weight: the block of ``exact`` last in stack order, being moved to
            the chained coupling, and λ in [0, 1]: its cut moves from the exact one (λ = 0, the
            torque with ``exact``) to the chained one (λ = 1, with ``exact ∖ {demoting}``),
            continuously and on the first coupling's leaves. Ignored for another block.
        paper_literal: the paper's printed eq. (12) and recursion (16), for comparison only
            (computed by the reference engine, every block exact).
        check: validate the inputs (shapes, finiteness, ranges); the controller passes False for
            blocks it built from values it already checked.
        left_out: blocks at h = 0 the caller did not pass (counted in ``dropped``).
        parts: also give each level's part of τ (``EngineResult.level_tau``; a few µs).

    Raises:
        ShapeError, NonFiniteError, ActivationError, MassMatrixError: invalid input.
    """
    mass = mass_matrix if isinstance(mass_matrix, MassMatrix) else MassMatrix(mass_matrix)
    if check:
        check_options(method, rank_rtol, max_subsets)
        levels = _check_levels(levels, mass.n)
    if paper_literal:
        from taskstack import engine_reference

        return engine_reference.solve(
            mass, levels, method=method, rank_rtol=rank_rtol, paper_literal=True
        )
    if exact is None or demoting not in exact:
        demoting, demotion_weight = None, 0.0
    solver = _Solver(
        mass,
        levels,
        method,
        rank_rtol,
        max_subsets,
        exact,
        demoting,
        float(demotion_weight),
        parts,
    )
    solver.dropped += left_out
    return solver.run()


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


def all_on(levels: Sequence[Sequence[Block]]) -> list[Sequence[Block]]:
    """``levels`` with every block of h > 0 at h = 1 and those at h = 0 left out (filters kept):
    the input of the ordinary hierarchy τ*(S), for either engine."""
    return [_same_kind(level, _fully_on) for level in _check_levels(levels)]


# --------------------------------------------------------------------------------------------------
# The solver
# --------------------------------------------------------------------------------------------------


@dataclass
class _Rows:
    """One level's active rows, whitened: J̃ = J L⁻ᵀ (m, n) and f̂ (m,), with who switches which."""

    J: np.ndarray
    f: np.ndarray
    norms2: np.ndarray  # ‖row of J̃‖² (m,)
    singular: SingularFilter | None
    # Transitioning blocks in stack order: rows, h, role ("exact", "demoting" or "chained").
    moving: list[tuple[slice, float, str]]
    weights: np.ndarray | None = None  # a FilteredLevel's row weights (m,)

    def count(self, *roles: str) -> int:
        """Transitioning blocks of this level with one of ``roles``."""
        return sum(role in roles for _, _, role in self.moving)


def coupling_cost(counts: Mapping[int, Sequence[int]] | Sequence[Sequence[int]]) -> int:
    """Leaves of the coupling (:class:`_Split`) for ``counts``: per level, in priority order
    (a dict keyed by level index, or a sequence), its (exact, chained) transitioning blocks, a
    demoting block counted as exact. Each level multiplies the nodes by 2^exact and adds one per
    chained block: ``N ← N · 2^e_k + c_k`` from N = 1."""
    items = [counts[k] for k in sorted(counts)] if isinstance(counts, Mapping) else counts
    leaves = 1
    for exact, chained in items:
        leaves = leaves * 2**exact + chained
    return leaves


class _Batch:
    """Partial solutions of the branches so far: u (B, n), P (B, n, n) or None (= I for all),
    weights (B,), free degrees of freedom (B,), each branch's node of the coupling (B,) (the
    U-interval its blocks' pattern stands for, :class:`_Split`), the all-on branch."""

    def __init__(self, n: int) -> None:
        self.u = np.zeros((1, n))
        self.P: np.ndarray | None = None
        self.w = np.ones(1)
        self.free = np.full(1, n)
        self.node = np.zeros(1, dtype=int)  # the root: U anywhere in [0, 1)
        self.all_on = 0

    @property
    def size(self) -> int:
        return len(self.w)

    def split(self, before: _Split | None, after: _Split) -> None:
        """Each branch into its node's children in ``after`` (nodes whose parent is the branch's
        node in ``before``, None: the root), weights times the children's share of the node."""
        first = np.searchsorted(after.parent, self.node, side="left")
        counts = np.searchsorted(after.parent, self.node, side="right") - first
        branch = np.repeat(np.arange(self.size), counts)
        offsets = np.cumsum(counts) - counts
        child = first[branch] + np.arange(len(branch)) - offsets[branch]
        width = (after.upper - after.lower)[child]
        parent_width = (
            np.ones(1) if before is None else (before.upper - before.lower)[self.node[branch]]
        )
        share = np.divide(width, parent_width, out=np.zeros_like(width), where=parent_width > 0.0)
        self.all_on = int(offsets[self.all_on])  # the first child of the all-on branch: U = 0
        self.u = self.u[branch]
        if self.P is not None:
            self.P = self.P[branch]
        self.w = self.w[branch] * share  # an empty node (h products below 1e-308) weighs 0
        self.free = self.free[branch]
        self.node = child


class _Split(NamedTuple):
    """The coupling of the transitioning blocks after one level that holds some (spec §3).

    Every pattern of on/off blocks stands for an interval [lower, upper) of one uniform U; its
    weight is the interval's length. At a level, each node of the level above is cut in turn by
    each of the level's blocks, in stack order, into an "on" piece (first) and an "off" piece:
    an *exact* block at the fraction h of the piece (independent of everything else), a *chained*
    block where U = h (on iff U < h: the ordered coupling with every other chained block, and
    correlated with the exact ones through the order of the pieces; one node more, not twice as
    many), a *demoting* block by the blend of the two cuts. Empty pieces are dropped. The node at
    U = 0 (index 0) has every block on.

    Attributes:
        parent: index of each node's node at the level above (N,) (0: the root).
        lower, upper: its interval (N,) each.
        on: which of the level's transitioning blocks are on (N, t), in ``_Rows.moving`` order.
    """

    parent: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    on: np.ndarray


_ROLE_CODES = {"exact": 0, "chained": 1, "demoting": 2}


def _split(above: _Split | None, moving: list[tuple[slice, float, str]], weight: float) -> _Split:
    """The nodes after a level whose transitioning blocks are ``moving`` (rows, h, role), from
    the nodes ``above`` (None: the root, [0, 1)); λ = ``weight`` for a demoting block."""
    if above is None:
        lower, upper = np.zeros(1), np.ones(1)
    else:
        lower, upper = above.lower, above.upper
    h = np.array([hk for _, hk, _ in moving])
    role = np.array([_ROLE_CODES[r] for _, _, r in moving])
    return _Split(*_kernels.split_nodes(lower, upper, h, role, weight))


_MASKS: dict[int, np.ndarray] = {}


def _subset_masks(count: int) -> np.ndarray:
    """Every on/off pattern of ``count`` items (2^count, count), the all-on pattern last."""
    if count not in _MASKS:
        _MASKS[count] = np.array(list(itertools.product((False, True), repeat=count)), dtype=bool)
    return _MASKS[count]


def _subset_weights(h: np.ndarray) -> np.ndarray:
    """Π h_i (on) · Π (1 − h_j) (off) of every pattern of :func:`_subset_masks` (2^len(h),)."""
    masks = _subset_masks(len(h))
    return np.prod(np.where(masks, h, 1.0 - h), axis=1)


def _ordered_atoms(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ordered coupling of items with activations h (s,): one shared uniform U, item i on iff
    U < h_i. Returns the on-patterns (k, s) and their weights (k,), zero-weight atoms dropped but
    the all-on pattern kept (last)."""
    s = len(h)
    order = np.argsort(-h, kind="stable")
    h_sorted = np.concatenate(([1.0], h[order], [0.0]))
    weights = h_sorted[:-1] - h_sorted[1:]  # atom k: the first k of the order on
    patterns = np.zeros((s + 1, s), dtype=bool)
    for k in range(1, s + 1):
        patterns[k, order[:k]] = True
    keep = weights > 0.0
    keep[-1] = True
    return patterns[keep], weights[keep]


class _Solver:
    def __init__(
        self,
        mass: MassMatrix,
        levels: Sequence[Sequence[Block]],
        method: Method,
        rank_rtol: float,
        max_subsets: int,
        exact: Collection[str] | None,
        demoting: str | None = None,
        demotion_weight: float = 0.0,
        parts: bool = False,
    ) -> None:
        self.mass = mass
        self.parts = parts  # compute each level's part of τ (EngineResult.level_tau)
        self.rank_rtol = rank_rtol
        self.max_subsets = max_subsets
        self.levels = levels
        self.approximated = 0
        self.transitioning = 0
        self.dropped = 0
        self.demotion_weight = float(demotion_weight)  # λ of the demoting block, if any
        self._classify(method, exact, demoting if demotion_weight > 0.0 else None)

    def _classify(
        self, method: Method, exact: Collection[str] | None, demoting: str | None
    ) -> None:
        """Whiten the active rows of every level; give each transitioning block its role in the
        coupling (exact, chained or demoting)."""
        whiten = self.mass.whitening  # L⁻¹
        moving: list[tuple[int, int, Block]] = []
        for k, level in enumerate(self.levels):
            for i, block in enumerate(level):
                if 0.0 < block.activation < 1.0:
                    moving.append((k, i, block))
                elif block.activation == 0.0:
                    self.dropped += 1
        self.transitioning = len(moving)
        roles: dict[tuple[int, int], str] = {}
        if method == "ordered":
            roles = {(k, i): "chained" for k, i, _ in moving}
        elif exact is None:  # in stack order, exact while the whole coupling fits the bound
            counts: dict[int, list[int]] = {}
            for k, _, _ in moving:
                counts.setdefault(k, [0, 0])[1] += 1
            for k, i, _ in moving:
                counts[k][0] += 1
                counts[k][1] -= 1
                if coupling_cost(counts) <= self.max_subsets:
                    roles[(k, i)] = "exact"
                else:
                    counts[k][0] -= 1
                    counts[k][1] += 1
                    roles[(k, i)] = "chained"
        else:
            for k, i, block in moving:
                roles[(k, i)] = "exact" if block.name in exact else "chained"
            last_exact = [(k, i) for k, i, _ in moving if roles[(k, i)] == "exact"]
            for k, i, block in moving:  # the demoting block: the last exact one in stack order
                if block.name == demoting and last_exact and last_exact[-1] == (k, i):
                    roles[(k, i)] = "demoting"
        self.rows: list[_Rows | None] = []
        # Every active row of every level, stacked and whitened at once; levels take slices.
        actives = [
            [(i, b) for i, b in enumerate(level) if b.activation > 0.0] for level in self.levels
        ]
        blocks = [b for active in actives for _, b in active]
        if blocks:
            J_all = (
                blocks[0].jacobian if len(blocks) == 1 else np.vstack([b.jacobian for b in blocks])
            ) @ whiten.T
            f_all = (
                blocks[0].command
                if len(blocks) == 1
                else np.concatenate([b.command for b in blocks])
            )
        else:
            J_all, f_all = np.zeros((0, self.mass.n)), np.zeros(0)
        norms2_all = np.einsum("ij,ij->i", J_all, J_all)
        self.J_all, self.f_all, self.offsets = J_all, f_all, [0]
        offset = 0
        for k, active in enumerate(actives):
            if not active:
                self.rows.append(None)
                self.offsets.append(offset)
                continue
            m = sum(b.dim for _, b in active)
            here = slice(offset, offset + m)
            offset += m
            self.offsets.append(offset)
            level = self.levels[k]
            rows = _Rows(
                J_all[here],
                f_all[here],
                norms2_all[here],
                getattr(level, "singular", None),
                [],
                level.row_weights([i for i, _ in active])
                if isinstance(level, FilteredLevel)
                else None,
            )
            start = 0
            for i, block in active:
                span = slice(start, start + block.dim)
                start = span.stop
                if (k, i) in roles:
                    rows.moving.append((span, block.activation, roles[(k, i)]))
            self.rows.append(rows)
        # Blocks not combined independently: chained ones (and one being demoted) when they are
        # correlated with anything — another chained block or an exact one.
        coupled = sum(role != "exact" for role in roles.values())
        self.approximated = coupled if coupled > 1 or (coupled and coupled < len(roles)) else 0
        # The coupling's nodes after each level with transitioning blocks.
        self.splits: list[_Split | None] = []
        above: _Split | None = None
        for level_rows in self.rows:
            if level_rows is not None and level_rows.moving:
                above = _split(above, level_rows.moving, self.demotion_weight)
                self.splits.append(above)
            else:
                self.splits.append(None)
        self.leaves = above  # the last split (None: no block in transition)

    def run(self) -> EngineResult:
        fused = self._fused()
        if fused is not None:
            return fused
        n = self.mass.n
        batch = _Batch(n)
        exact_below = list(
            itertools.accumulate(
                [r.count("exact", "demoting") if r else 0 for r in self.rows][::-1]
            )
        )[::-1]
        diagnostics: list[tuple[int, int, tuple[tuple[float, float], ...]]] = []
        level_u = np.zeros((len(self.rows), n))  # each level's part of Σ_b w_b u_b
        total = np.zeros(n)
        above: _Split | None = None
        for k, rows in enumerate(self.rows):
            if rows is None:
                diagnostics.append((0, 0, ()))
                continue
            if not batch.free.any():  # no degree of freedom left in any branch: nothing to solve
                diagnostics.append((rows.J.shape[0], 0, ()))
                continue
            split = self.splits[k]
            mask = None
            if split is not None:
                batch.split(above, split)
                above = split
                mask = np.ones((batch.size, rows.J.shape[0]))
                on = split.on[batch.node]
                for j, (span, _, _) in enumerate(rows.moving):
                    mask[:, span] = on[:, j : j + 1]
            later = int(exact_below[k + 1]) if k + 1 < len(exact_below) else 0
            diagnostics.append(self._level(rows, batch, later, mask))
            if self.parts:  # children inherit u and split their parent's weight
                after = batch.w @ batch.u
                level_u[k] = after - total
                total = after
        if batch.size == 1:
            u_all = batch.u[0]
        else:  # every transitioning block on (any fading directions): the node at U = 0
            on = batch.w * (batch.node == 0) if above is not None else batch.w
            total = on.sum()
            u_all = on @ batch.u / total if total > 0.0 else batch.u[batch.all_on]
        return self._result(batch.w @ batch.u, u_all, diagnostics, batch.size, level_u)

    def _result(
        self,
        u: np.ndarray,
        u_all: np.ndarray,
        diagnostics: list[tuple[int, int, tuple[tuple[float, float], ...]]],
        leaves: int,
        level_u: np.ndarray,
    ) -> EngineResult:
        """τ = L u, with per-level diagnostics; ``u_all`` is the hierarchy with every block on,
        ``level_u`` (levels, n) each level's part of u."""
        tau = self.mass.factor @ u
        if not math.isfinite(float(tau.sum())):  # NaN or inf anywhere makes the sum non-finite
            raise NonFiniteError(f"engine produced a non-finite torque {tau}; inputs were finite")
        r = self.f_all - self.J_all @ u_all
        squares = (r * r).tolist()
        offsets = self.offsets
        levels = []
        for k, (dim, rank, directions) in enumerate(diagnostics):
            residual = math.sqrt(math.fsum(squares[offsets[k] : offsets[k + 1]]))
            levels.append(LevelDiagnostics(dim, rank, residual, directions))
        return EngineResult(
            tau=tau,
            levels=tuple(levels),
            transitioning=self.transitioning,
            dropped=self.dropped,
            subsets_evaluated=leaves,
            approximated=self.approximated,
            level_tau=level_u @ self.mass.factor.T if self.parts else None,
        )

    # -- every level at once -------------------------------------------------------------------
    def _fused(self) -> EngineResult | None:
        """The whole hierarchy in one factorisation, or None when its conditions fail.

        When every level above the lowest takes rows independent of each other and of the levels
        above (certified below), the lexicographic optimum satisfies them all, and it is the
        least-norm u meeting them: ``u = J̃ᵀ G⁻¹ f̂`` over their stacked rows, ``G = J̃ J̃ᵀ``. The
        Cholesky factor of the stacked G holds every level's projected Gram matrix
        ``M_k M_kᵀ = L_kk L_kkᵀ`` (Schur complements), so the per-level certificate
        ``λ_min ≥ 1/‖L_kk⁻¹‖_F²`` reads off ``L⁻¹`` (its diagonal blocks are ``L_kk⁻¹``). G is one
        matrix for every branch (a branch only switches rows off), so the branches cost one
        batched factorisation. The lowest level then takes what is left, as a level that uses every
        free degree of freedom (:func:`_solve_branch`'s second form), or joins the stacked rows.
        Filtered levels, rank-deficient levels and any failed certificate: None (level by level).
        """
        rows = {k: r for k, r in enumerate(self.rows) if r is not None}  # levels with active rows
        present = list(rows)
        if not present or rows[present[-1]].singular is not None:
            return None  # a filtered level is taken here only above the lowest, when silent
        n = self.mass.n
        if sum(rows[k].J.shape[0] for k in present[:-1]) > n:
            return None  # the all-on branch's upper levels cannot all be full rank
        leaves = self.leaves
        if leaves is None:
            return self._fused_plain(rows)
        # Branches: the coupling's leaves; each level's rows on by the leaf's node at that level.
        weights = leaves.upper - leaves.lower
        size = len(weights)
        level_masks: dict[int, np.ndarray] = {}
        node = np.arange(size)
        for k in reversed(present):
            split = self.splits[k]
            if split is None:
                continue
            mask = level_masks[k] = np.ones((size, rows[k].J.shape[0]))
            on = split.on[node]
            for j, (span, _, _) in enumerate(rows[k].moving):
                mask[:, span] = on[:, j : j + 1]
            node = split.parent[node]
        last = present[-1]
        top = present[:-1]
        on_top = sum(
            (level_masks[k].sum(axis=1) if k in level_masks else rows[k].J.shape[0]) for k in top
        )
        on_last = level_masks[last].sum(axis=1) if last in level_masks else rows[last].J.shape[0]
        free_after_top = n - np.asarray(on_top, dtype=float) * np.ones(size)
        if np.all(on_last > free_after_top):
            tall = True
        elif np.all(free_after_top - on_last >= 0):
            tall, top = False, present
        else:
            return None
        diagnostics: list[tuple[int, int, tuple[tuple[float, float], ...]]] = [
            (0, 0, ()) for _ in self.rows
        ]
        u = np.zeros((size, n))
        level_u = np.zeros((len(self.rows), n))  # each level's part of Σ_b w_b u_b
        P: np.ndarray | None = None
        if top:
            top_rows = slice(self.offsets[top[0]], self.offsets[top[-1] + 1])  # contiguous
            J, f = self.J_all[top_rows], self.f_all[top_rows]
            spans, start = [], 0
            for k in top:
                spans.append(slice(start, start + rows[k].J.shape[0]))
                start = spans[-1].stop
            masked = any(k in level_masks for k in top)
            G0 = J @ J.T
            if not masked:  # one branch pattern for the top rows
                L_inv = _certified_blocks(G0, [rows[k].norms2.sum() for k in top], spans, self)
                if L_inv is None:
                    return None
                silent = self._silent_filters(top, spans, L_inv[None])
                if silent is None:
                    return None
                W = L_inv @ J
                y = L_inv @ f
                u[:] = W.T @ y
                if self.parts:
                    for k, span in zip(top, spans, strict=True):
                        level_u[k] = W[span].T @ y[span]  # Σ_b w_b = 1
                if tall:
                    P = _eye(n) - W.T @ W  # (n, n): the same in every branch
            else:
                mask = np.hstack(
                    [level_masks.get(k, np.ones((size, rows[k].J.shape[0]))) for k in top]
                )
                scales = [
                    (level_masks[k] @ rows[k].norms2) if k in level_masks
                    else np.full(size, rows[k].norms2.sum())
                    for k in top
                ]  # fmt: skip
                c = np.concatenate(
                    [np.repeat(np.where(sc > 0, sc, 1.0)[:, None], sp.stop - sp.start, axis=1)
                     for sc, sp in zip(scales, spans, strict=True)], axis=1,
                )  # fmt: skip
                G = G0 * (mask[:, :, None] * mask[:, None, :])
                G[:, np.arange(start), np.arange(start)] += c * (1.0 - mask)
                ok, L_inv = _kernels.cholesky_inverses(G)
                if not ok.all():
                    return None
                for scale, span in zip(scales, spans, strict=True):
                    block = L_inv[:, span, span]
                    norms2 = np.einsum("bij,bij->b", block, block)
                    if not np.all(norms2 * (self.rank_rtol * scale) < 1.0):
                        return None
                silent = self._silent_filters(top, spans, L_inv)
                if silent is None:
                    return None
                W = L_inv @ (J[None] * mask[:, :, None])
                y = (L_inv @ (f * mask)[:, :, None])[:, :, 0]  # (B, rows)
                u = np.einsum("brn,br->bn", W, y)
                if self.parts:
                    for k, span in zip(top, spans, strict=True):
                        level_u[k] = weights @ np.einsum("brn,br->bn", W[:, span], y[:, span])
                if tall:
                    P = _eye(n) - W.transpose(0, 2, 1) @ W
            for k in top:
                m_k = rows[k].J.shape[0]
                diagnostics[k] = (m_k, m_k, silent.get(k, ()))
        if tall:
            level = rows[last]
            last_mask = level_masks.get(last)
            if size == 1 and last_mask is None:  # one branch: 2-D arrays, LAPACK directly
                P1 = None if P is None else (P if P.ndim == 2 else P[0])
                du, _, _ = _solve_branch(
                    level.J, level.f, float(level.norms2.sum()), u[0], P1, n, self.rank_rtol, True
                )
                if du is None:
                    return None
                u = u + du
                level_u[last] = weights[0] * du
            else:
                scale = (
                    np.full(size, level.norms2.sum())
                    if last_mask is None
                    else last_mask @ level.norms2
                )
                if not np.all(scale > 0.0):
                    return None  # a branch whose rows of this level are all zero or off
                M = (
                    level.J @ P
                    if P is not None
                    else np.broadcast_to(level.J, (size, *level.J.shape))
                )
                if M.ndim == 2:
                    M = np.broadcast_to(M, (size, *M.shape))
                d = level.f - u @ level.J.T
                if last_mask is not None:
                    M = M * last_mask[:, :, None]
                    d = d * last_mask
                H = M.transpose(0, 2, 1) @ M
                if P is not None:
                    H = H + np.where(scale > 0, scale, 1.0)[:, None, None] * (_eye(n) - P)
                ok, R_inv = _certified_factor_inverses(H, self.rank_rtol * scale)
                if not ok.all():
                    return None
                rhs = M.transpose(0, 2, 1) @ d[:, :, None]
                du = (R_inv.transpose(0, 2, 1) @ (R_inv @ rhs))[:, :, 0]
                u = u + du
                level_u[last] = weights @ du
            diagnostics[last] = (level.J.shape[0], int(free_after_top[0]), ())
        # leaf 0: every block on
        return self._result(weights @ u, u[0], diagnostics, size, level_u)

    def _silent_filters(
        self, top: list[int], spans: list[slice], L_inv: np.ndarray
    ) -> dict[int, tuple[tuple[float, float], ...]] | None:
        """For the filtered levels among the stacked ``top`` (rows ``spans`` of the factor's
        inverse ``L_inv``, (B, rows, rows)), their (σ, 1.0) diagnostics when every direction of
        every branch is at or above the filter's sigma_high — the filter then changes nothing —
        else None. The level's projected Gram is ``L_kk L_kkᵀ`` (``L_kk⁻¹`` is the diagonal block of
        ``L⁻¹``), so its weighted σ are ``1 / s_i(L_kk⁻¹ W⁻¹)²``."""
        silent: dict[int, tuple[tuple[float, float], ...]] = {}
        for k, span in zip(top, spans, strict=True):
            rows = self.rows[k]
            if rows is None or rows.singular is None:
                continue
            m = span.stop - span.start
            w = np.ones(m) if rows.weights is None else rows.weights
            sigma = _kernels.weighted_sigmas(L_inv, span.start, span.stop, w)  # (B, m) ascending
            # every direction kept whole: above the band and above the weighted rank threshold
            high = max(rows.singular.sigma_high, self.rank_rtol * float(rows.norms2 @ w**2))
            if (sigma[0, 0] < high) if len(sigma) == 1 else not np.all(sigma[:, 0] >= high):
                return None
            silent[k] = tuple(zip(sigma[0].tolist(), [1.0] * m, strict=True))  # leaf 0: all on
        return silent

    def _fused_plain(self, rows: dict[int, _Rows]) -> EngineResult | None:
        """:meth:`_fused` with no transition anywhere: one branch, 2-D arrays only; ``rows``: the
        levels with active rows, by index."""
        n = self.mass.n
        present = list(rows)
        last, top = present[-1], present[:-1]
        m_top = self.offsets[last] - self.offsets[0]  # rows above the lowest level (contiguous)
        m_last = rows[last].J.shape[0]
        tall = m_last > n - m_top
        if not tall:
            top = present
            m_top += m_last
        diagnostics: list[tuple[int, int, tuple[tuple[float, float], ...]]] = [
            (0, 0, ()) for _ in self.rows
        ]
        level_u = np.zeros((len(self.rows), n))
        u = np.zeros(n)
        P = None
        if top:
            J, f = self.J_all[:m_top], self.f_all[:m_top]  # levels before ``present[0]`` are empty
            spans = [slice(self.offsets[k], self.offsets[k + 1]) for k in top]
            L_inv = _certified_blocks(J @ J.T, [rows[k].norms2.sum() for k in top], spans, self)
            if L_inv is None:
                return None
            silent = self._silent_filters(top, spans, L_inv[None])
            if silent is None:
                return None
            W = L_inv @ J
            y = L_inv @ f
            u = W.T @ y
            if tall:
                P = _eye(n) - W.T @ W
            for k, span in zip(top, spans, strict=True):
                diagnostics[k] = (rows[k].J.shape[0], rows[k].J.shape[0], silent.get(k, ()))
                if self.parts:
                    level_u[k] = W[span].T @ y[span]  # the level's rows of the stacked solution
        if tall:
            level = rows[last]
            du, _, _ = _solve_branch(
                level.J, level.f, float(level.norms2.sum()), u, P, n, self.rank_rtol, True
            )
            if du is None:
                return None
            u = u + du
            level_u[last] = du
            diagnostics[last] = (m_last, n - m_top, ())
        return self._result(u, u, diagnostics, 1, level_u)

    # -- one level ------------------------------------------------------------------------------
    def _level(
        self, rows: _Rows, batch: _Batch, exact_later: int, mask: np.ndarray | None
    ) -> tuple[int, int, tuple[tuple[float, float], ...]]:
        """Solve one level in every branch, its rows on where ``mask`` (B, m) is 1 (None: every
        row); returns the all-on branch's (dim, rank, directions)."""
        n = self.mass.n
        silent: np.ndarray | None = None
        if rows.singular is not None:  # no direction in or below the band: the filter is a no-op
            m = rows.J.shape[0]
            w = np.ones(m) if rows.weights is None else rows.weights
            norms2 = rows.norms2 * w**2
            silent = _kernels.filter_silent(
                rows.J,
                w,
                np.ones((1, m)) if mask is None else mask,
                np.eye(n)[None] if batch.P is None else batch.P,
                batch.all_on,
                rows.singular.sigma_high,
                self.rank_rtol * (np.full(1, norms2.sum()) if mask is None else mask @ norms2),
            )
        if rows.singular is not None and silent is None:
            J, m, size = rows.J, rows.J.shape[0], batch.size
            M = np.broadcast_to(J, (size, m, n)) if batch.P is None else np.matmul(J, batch.P)
            d = rows.f - batch.u @ J.T  # (B, m)
            norms2 = rows.norms2
            if rows.weights is not None:  # the filter's metric
                M = M * rows.weights[:, None]
                d = d * rows.weights
                norms2 = norms2 * rows.weights**2
            if mask is not None:
                M = M * mask[:, :, None]
                d = d * mask
                scale = mask @ norms2
                m_on = mask.sum(axis=1).astype(int)
            else:
                scale = np.full(size, norms2.sum())
                m_on = np.full(size, m)
            threshold = self.rank_rtol * scale
            return self._filtered(rows.singular, batch, M, d, threshold, m_on, exact_later)
        J, f, norms2 = rows.J, rows.f, rows.norms2
        if silent is not None and rows.weights is not None:  # the filter's metric, as the
            w = rows.weights  # reference solves it (a level that drops a direction depends on it)
            J, f, norms2 = J * w[:, None], f * w, norms2 * w**2
        batch.u, batch.P, rank, m_on = _kernels.level_branches(
            J,
            f,
            norms2,
            np.ones((1, rows.J.shape[0])) if mask is None else mask,
            batch.u,
            np.eye(n)[None] if batch.P is None else batch.P,
            batch.free,
            self.rank_rtol,
        )
        batch.free = batch.free - rank
        a = batch.all_on
        directions = (
            () if silent is None else tuple(zip(silent.tolist(), [1.0] * len(silent), strict=True))
        )
        return int(m_on[a]), int(rank[a]), directions

    def _filtered(
        self,
        singular: SingularFilter,
        batch: _Batch,
        M: np.ndarray,
        d: np.ndarray,
        threshold: np.ndarray,
        m_on: np.ndarray,
        exact_later: int,
    ) -> tuple[int, int, tuple[tuple[float, float], ...]]:
        """A level with a SingularFilter: every direction of M A⁻¹ Mᵀ a sub-task of activation h(σ);
        each branch splits over its fading directions (ragged: branches differ in their count)."""
        n = self.mass.n
        live = np.flatnonzero(batch.free > 0)  # branches with a degree of freedom left
        if len(live) == len(batch.free):
            sigmas, Us = np.linalg.eigh(M @ M.transpose(0, 2, 1))
        else:  # the others have M = 0: no direction
            m = M.shape[1]
            sigmas = np.zeros((len(batch.free), m))
            Us = np.broadcast_to(np.eye(m), (len(batch.free), m, m)).copy()
            if len(live):
                M_live = M[live]
                sigmas[live], Us[live] = np.linalg.eigh(M_live @ M_live.transpose(0, 2, 1))
        kept_all = sigmas > threshold[:, None]
        h_all = np.where(kept_all, singular.activation(sigmas), 0.0)
        # (B,); numpy types a reduction over an axis as "np.bool or an array"
        fading_any = cast(np.ndarray, ((h_all > 0.0) & (h_all < 1.0)).any(axis=1))
        # Children in chunks (order is free: the torque is their weighted sum): first every branch
        # with no fading direction (one child each), then the fading branches' children; one
        # compiled pass computes them all.
        parents: list[np.ndarray] = []
        weights_out: list[np.ndarray] = []
        on_out: list[np.ndarray] = []
        all_on_child = -1
        count = 0

        def add(members: np.ndarray, w: np.ndarray, on: np.ndarray) -> None:
            """Children of ``members`` (one per row) with the directions ``on`` (c, r) kept."""
            nonlocal count
            parents.append(members)
            weights_out.append(w)
            on_out.append(on)
            count += len(members)

        plain = np.flatnonzero(~fading_any)
        if len(plain):
            add(plain, np.ones(len(plain)), h_all[plain] == 1.0)
            if not fading_any[batch.all_on]:
                all_on_child = int(np.searchsorted(plain, batch.all_on))
        # Fading directions combined exactly per branch: a fixed number, so that the choice does
        # not change when another task's transition changes the number of branches; fewer only
        # when even that would exceed EMERGENCY_FACTOR × max_subsets leaves.
        branches = batch.size * 2**exact_later
        room = DIRECTIONS_EXACT
        if branches * 2**room > EMERGENCY_FACTOR * self.max_subsets:
            room = max(0, math.floor(math.log2(max(self.max_subsets / branches, 1.0))))
        members: list[np.ndarray] = []
        member_weights: list[np.ndarray] = []
        member_on: list[np.ndarray] = []
        fading = (h_all > 0.0) & (h_all < 1.0)
        single = np.flatnonzero(fading.sum(axis=1) == 1)  # one fading direction: two children
        if len(single):
            h_one = h_all[single][fading[single]]  # (s,) the fading direction's h
            full = h_all[single] == 1.0
            on = np.stack([full, full | fading[single]], axis=1).reshape(-1, h_all.shape[1])
            position = np.flatnonzero(single == batch.all_on)
            if len(position):  # the all-on child: the second of its branch
                all_on_child = count + 2 * int(position[0]) + 1
            members.append(np.repeat(single, 2))
            member_weights.append(np.stack([1.0 - h_one, h_one], axis=1).ravel())
            member_on.append(on)
        several = fading.sum(axis=1) > 1
        for b in np.flatnonzero(several).tolist():
            h = h_all[b]
            index_fading = np.flatnonzero((h > 0.0) & (h < 1.0))  # ascending σ
            patterns, weights = singular.coupling(sigmas[b][index_fading], room)
            if len(index_fading) - room > 1:  # one alone is coupled with nothing: exact
                self.approximated += len(index_fading) - room
            on = np.repeat((h == 1.0)[None, :], len(patterns), axis=0)
            on[:, index_fading] = patterns
            if b == batch.all_on:  # the all-on pattern is last
                all_on_child = count + sum(len(x) for x in members) + len(patterns) - 1
            members.append(np.full(len(patterns), b))
            member_weights.append(weights)
            member_on.append(on)
        if members:
            add(np.concatenate(members), np.concatenate(member_weights), np.vstack(member_on))
        a = batch.all_on
        kept = kept_all[a]
        directions = tuple(zip(sigmas[a][kept].tolist(), h_all[a][kept].tolist(), strict=True))
        result = (int(m_on[a]), int(np.count_nonzero(h_all[a][kept] > 0.0)), directions)
        index = np.concatenate(parents)
        on = np.vstack(on_out)
        batch.u, batch.P = _kernels.filtered_children(
            M, d, Us, sigmas, on.astype(float), index, batch.u,
            np.eye(n)[None] if batch.P is None else batch.P,
        )  # fmt: skip
        batch.w = batch.w[index] * np.concatenate(weights_out)
        batch.free = batch.free[index] - on.sum(axis=1)
        batch.node = batch.node[index]
        batch.all_on = all_on_child
        return result


def _solve_branch(
    J: np.ndarray,
    f: np.ndarray,
    scale: float,
    u: np.ndarray,
    P: np.ndarray | None,
    free: int,
    rank_rtol: float,
    tall_only: bool = False,
) -> tuple[np.ndarray, np.ndarray, int]:
    """One level in one branch, 2-D: the level's on rows J̃ (m, n) and f̂ (m,), tr = ``scale``,
    the branch's u (n,) and P (n, n) (None: I) with ``free`` degrees of freedom. Returns Δu, the
    new P and the level's rank, by the same three forms as the batch, the inverses by a Cholesky
    factor ``G = R Rᵀ`` (``G⁻¹ = R⁻ᵀ R⁻¹``; certificate ``λ_min(G) ≥ 1/‖R⁻¹‖_F²``).
    ``tall_only`` asks for the second form only: (None, None, 0) if it is not certified."""
    n = J.shape[1]
    m = J.shape[0]
    M = J if P is None else J @ P
    d = f - J @ u
    threshold = rank_rtol * scale
    if m <= free and not tall_only:  # rows independent in the free space: Δu = Mᵀ G⁻¹ d
        R_inv = _certified_factor_inverse(M @ M.T, threshold)
        if R_inv is not None:
            W = R_inv @ M
            dP = W.T @ W
            return W.T @ (R_inv @ d), (_eye(n) - dP) if P is None else P - dP, m
    else:  # the level takes every free degree of freedom: H = Mᵀ M + c (I − P), P ← 0
        H = M.T @ M
        if P is not None:
            H = H + scale * (_eye(n) - P)
        R_inv = _certified_factor_inverse(H, threshold)
        if R_inv is not None:
            return R_inv.T @ (R_inv @ (M.T @ d)), np.zeros((n, n)), free
        if tall_only:
            return None, None, 0  # type: ignore[return-value]
    # Rank not certain: the reference's truncated eigendecomposition.
    sigma, U = np.linalg.eigh(M @ M.T)
    kept = sigma > threshold
    K = M.T @ ((U[:, kept] / sigma[kept]) @ U[:, kept].T)
    dP = K @ M
    return K @ d, (_eye(n) - dP) if P is None else P - dP, int(np.count_nonzero(kept))


_EYES: dict[int, np.ndarray] = {}


def _eye(n: int) -> np.ndarray:
    """I (n, n), read-only, made once per size."""
    if n not in _EYES:
        eye = np.eye(n)
        eye.setflags(write=False)
        _EYES[n] = eye
    return _EYES[n]


def _certified_factor_inverse(G: np.ndarray, threshold: float) -> np.ndarray | None:
    """R⁻¹ for the Cholesky factor R of G (``G⁻¹ = R⁻ᵀ R⁻¹``) when every eigenvalue of G is
    certainly above ``threshold`` (``λ_min(G) = 1/‖R⁻¹‖₂² ≥ 1/‖R⁻¹‖_F²``), else None."""
    _, R_inv = cholesky_and_inverse(G)
    if R_inv is None:
        return None
    flat = R_inv.ravel()
    norm2 = float(flat @ flat)
    return R_inv if norm2 * threshold < 1.0 and math.isfinite(norm2) else None


def _certified_blocks(
    G: np.ndarray, scales: list[float], spans: list[slice], solver: _Solver
) -> np.ndarray | None:
    """L⁻¹ of the Cholesky factor of one SPD matrix G when every diagonal block k (rows
    ``spans[k]``) certainly has all eigenvalues above ``rank_rtol · scales[k]``, else None."""
    _, L_inv = cholesky_and_inverse(G)
    if L_inv is None:
        return None
    for scale, span in zip(scales, spans, strict=True):
        block = L_inv[span, span].ravel()
        if not float(block @ block) * (solver.rank_rtol * float(scale)) < 1.0:
            return None
    return L_inv


def _certified_factor_inverses(
    G: np.ndarray, threshold: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Batched :func:`_certified_factor_inverse`: for SPD matrices G (b, k, k), R⁻¹ of their
    Cholesky factors (b, k, k) and, per matrix, whether every eigenvalue is certainly above
    ``threshold`` (b,). A matrix that is not positive definite fails."""
    ok, R_inv = _kernels.cholesky_inverses(G)
    norms2 = np.einsum("bij,bij->b", R_inv, R_inv)
    return ok & np.isfinite(norms2) & (norms2 * threshold < 1.0), R_inv


# --------------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------------


def _check_budget(max_subsets: object) -> int:
    if isinstance(max_subsets, bool) or not isinstance(max_subsets, (int, np.integer)):
        raise ValueRangeError(f"max_subsets must be an int >= 1, got {max_subsets!r}")
    if max_subsets < 1:
        raise ValueRangeError(f"max_subsets must be >= 1, got {max_subsets}")
    return int(max_subsets)


def check_options(method: object, rank_rtol: object, max_subsets: object) -> None:
    if method not in ("exact", "ordered"):
        raise ValueRangeError(f"method must be 'exact' or 'ordered', got {method!r}")
    if not isinstance(rank_rtol, (int, float)) or not 0.0 <= rank_rtol < 1e-3:
        raise ValueRangeError(
            f"rank_rtol must be a number in [0, 1e-3) (a numerical-rank threshold relative to "
            f"tr(J A⁻¹ Jᵀ); default {DEFAULT_RANK_RTOL}), got {rank_rtol!r}"
        )
    _check_budget(max_subsets)


def _same_kind(level: Sequence[Block], change: Callable[[Block], Block]) -> Sequence[Block]:
    """``change`` applied to every block of ``level`` with h > 0, the others left out; a
    FilteredLevel stays one (its filter and the kept blocks' weights)."""
    kept = [i for i, b in enumerate(level) if b.activation > 0.0]
    blocks = [change(level[i]) for i in kept]
    if isinstance(level, FilteredLevel):
        weights = None if level.weights is None else [level.weights[i] for i in kept]
        return FilteredLevel(blocks, level.singular, weights)
    return blocks


def _fully_on(block: Block) -> Block:
    return Block(block.jacobian, block.command, 1.0, block.name)


def _check_levels(levels: object, n: int | None = None) -> list[Sequence[Block]]:
    """Levels as lists of Blocks (FilteredLevels kept), Jacobians with n columns."""
    if isinstance(levels, Block) or not isinstance(levels, Sequence):
        raise ShapeError("levels must be a sequence of levels, each a sequence of Block")
    checked: list[Sequence[Block]] = []
    for k, level in enumerate(levels):
        if isinstance(level, Block) or not isinstance(level, Sequence):
            raise ShapeError(f"level {k} must be a sequence of Block, got {type(level).__name__}")
        for i, block in enumerate(level):
            if not isinstance(block, Block):
                raise ShapeError(f"level {k} item {i} must be a Block, got {type(block).__name__}")
            if n is not None and block.jacobian.shape[1] != n:
                raise ShapeError(
                    f"level {k} block {i} ({block.name or 'unnamed'}): Jacobian must have shape "
                    f"({block.dim}, {n}) to match A ({n}×{n}), got {block.jacobian.shape}"
                )
        checked.append(level if isinstance(level, FilteredLevel) else list(level))
    return checked
