"""C¹ activation profiles (spec §4): the cosine step and the insertion/removal ramp."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from taskstack.errors import ValueRangeError
from taskstack.validation import as_activation, as_positive


def cosine_step(s: float) -> float:
    """``½(1 − cos(π s))`` for s in [0, 1], 0 below, 1 above: C¹, monotone, slope ≤ π/2."""
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return 0.5 * (1.0 - math.cos(math.pi * s))


def joint_limit_activation(q: float, lower: float, upper: float, buffer: float) -> float:
    """Spec §4, (24)–(26): 1 at or beyond a limit, 0 inside ``[lower + buffer, upper − buffer]``,
    ``½(1 + cos(π d/β))`` in a buffer, d the distance to its limit. C¹, slope ≤ π/(2β)."""
    if q <= lower or q >= upper:
        return 1.0
    if q < lower + buffer:
        return 0.5 * (1.0 + math.cos(math.pi * (q - lower) / buffer))
    if q > upper - buffer:
        return 0.5 * (1.0 + math.cos(math.pi * (upper - q) / buffer))
    return 0.0


def distance_activation(distance: float, safety: float, buffer: float) -> float:
    """Spec §7: 1 at or below the safety distance, 0 beyond ``safety + buffer``, the cosine step
    between (the joint-limit shape with the buffer on the free side)."""
    if distance <= safety:
        return 1.0
    if distance >= safety + buffer:
        return 0.0
    return 0.5 * (1.0 + math.cos(math.pi * (distance - safety) / buffer))


#: Width of the σ gap below which two fading directions of a filtered level start being coupled,
#: as a fraction of the filter's band ``sigma_high − sigma_low`` (see SingularFilter.coupling).
COUPLING_WIDTH = 0.1


class DirectionCoupling(NamedTuple):
    """How a level's fading directions are switched on together (SingularFilter.coupling).

    Attributes:
        patterns: (P, c) bool, row p the directions on in pattern p (all-on last).
        weights: (P,), ≥ 0, summing to 1; the marginal of direction i is its h_i.
    """

    patterns: np.ndarray
    weights: np.ndarray


@dataclass(frozen=True)
class SingularFilter:
    """Fade a level's near-singular directions (spec §6) instead of inverting a small σ.

    Each eigen-direction u_i of the matrix the engine inverts at the level, ``M A⁻¹ Mᵀ = U Σ Uᵀ``,
    is a sub-task of activation ``h(σ_i)``: 1 for σ ≥ sigma_high, 0 for σ ≤ sigma_low, the cosine
    step between. Within the level this is the spectral filter ``U diag(h(σ)/σ) Uᵀ``, bounded by
    1/sigma_low. Thresholds are in the level's own units (1/kg for positions, 1/(kg·m²) for
    orientations) and robot specific; the paper uses 0.02 → 0.01 on Roman-MD.
    """

    sigma_high: float = 0.02
    sigma_low: float = 0.01

    def __post_init__(self) -> None:
        for name in ("sigma_high", "sigma_low"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ValueRangeError(f"SingularFilter.{name} must be a number, got {value!r}")
        if not (
            math.isfinite(self.sigma_low) and 0.0 < self.sigma_low < self.sigma_high < math.inf
        ):
            raise ValueRangeError(
                "SingularFilter needs 0 < sigma_low < sigma_high (finite), got "
                f"sigma_low={self.sigma_low}, sigma_high={self.sigma_high}"
            )

    def activation(self, sigma: np.ndarray) -> np.ndarray:
        """h(σ) for an array of σ, elementwise."""
        s = np.clip((np.asarray(sigma) - self.sigma_low) / (self.sigma_high - self.sigma_low), 0, 1)
        return 0.5 - 0.5 * np.cos(np.pi * s)

    def coupling(self, sigma: np.ndarray, independent: int | None = None) -> DirectionCoupling:
        """The joint on/off law of c fading directions, σ (c,) ascending, each on with
        probability h(σ_i) (the marginals are exact, so within the level the filter is the
        spectral filter whatever the coupling).

        Far apart in σ, directions are independent sub-tasks (exact IDVA, spec §3). Two directions
        whose σ nearly coincide have ill-defined eigenvectors, and the levels below them would
        depend on the basis ``eigh`` picks; so neighbours in σ are *bonded* with probability
        ``γ = 1 − cosine_step(gap / (COUPLING_WIDTH · (sigma_high − sigma_low)))``, and a run of
        bonded directions is switched by one shared uniform U (direction i on iff U < h_i, the
        ordered coupling). Then the patterns that separate two directions weigh
        |h_i − h_j| + O((gap / width)²) ∝ gap, so the torque below the level stays continuous,
        with a slope bounded independently of the gap, when σ cross or nearly cross (an avoided
        crossing).

        ``independent``: directions beyond the first ``independent`` are bonded to each other
        for certain (a work bound: fewer patterns); None bonds only by the gaps.
        """
        sigma = np.asarray(sigma, dtype=float)
        h = self.activation(sigma)
        c = len(sigma)
        width = COUPLING_WIDTH * (self.sigma_high - self.sigma_low)
        bond = np.array([1.0 - cosine_step(float(g) / width) for g in np.diff(sigma)])
        if independent is not None:
            bond[max(independent, 0) :] = 1.0  # bond b joins directions b and b + 1
        law: dict[tuple[bool, ...], float] = {}
        for state in itertools.product((False, True), repeat=c - 1 if c else 0):
            weight = math.prod(g if on else 1.0 - g for g, on in zip(bond, state, strict=True))
            if weight == 0.0:
                continue
            cuts = [0, *(b + 1 for b, on in enumerate(state) if not on), c]
            runs = [_ordered(h[a:z], a, c) for a, z in itertools.pairwise(cuts)]
            for combination in itertools.product(*runs):
                pattern = tuple(np.any([p for p, _ in combination], axis=0)) if c else ()
                w = weight * math.prod(w for _, w in combination)
                if w > 0.0:
                    law[pattern] = law.get(pattern, 0.0) + w
        everything = (True,) * c
        law.setdefault(everything, 0.0)
        patterns = sorted(law, key=lambda p: (p == everything, p))  # all-on last
        return DirectionCoupling(
            np.array(patterns, dtype=bool).reshape(len(patterns), c),
            np.array([law[p] for p in patterns]),
        )


def _ordered(h: np.ndarray, start: int, c: int) -> list[tuple[np.ndarray, float]]:
    """The ordered coupling of one run of directions (``start`` … ``start + len(h) − 1`` of c):
    one uniform U, direction i on iff U < h_i; the (pattern (c,), weight) of each atom."""
    order = np.argsort(-h, kind="stable")
    levels = np.concatenate(([1.0], h[order], [0.0]))
    atoms = []
    for k in range(len(h) + 1):
        pattern = np.zeros(c, dtype=bool)
        pattern[start + order[:k]] = True
        atoms.append((pattern, float(levels[k] - levels[k + 1])))
    return atoms


class Ramp:
    """An activation moving from one value to another over ``duration`` s with a cosine step.

    ``start=None`` starts the ramp at the next control tick: :meth:`begin` (called by the stack when
    it advances to a tick) fixes it; until then the ramp holds its starting value. ``previous`` (the
    ramp being interrupted) gives the value until ``start`` and the starting value at that moment,
    so that an insertion turns into a removal without a jump. The peak rate of change is
    ``π |h_to − h_from| / (2 duration)`` per second; ``duration = 0`` switches at once.
    :meth:`value` and :meth:`finished` are pure queries.
    """

    def __init__(
        self,
        h_to: float,
        duration: float,
        *,
        h_from: float = 0.0,
        start: float | None = None,
        previous: Ramp | None = None,
    ) -> None:
        self.h_to = as_activation("ramp target", h_to)
        self.h_from = as_activation("ramp start value", h_from)
        self.duration = as_positive("ramp duration", duration, allow_zero=True)
        self.start = None if start is None else float(start)
        self._previous = previous

    def begin(self, t: float) -> None:
        """Start a ramp scheduled for "the next tick" at ``t``, s (no effect once started)."""
        if self.start is None:
            self.start = float(t)

    def _from(self) -> float:
        """The value the ramp starts from (the interrupted ramp's value at the start)."""
        if self._previous is None or self.start is None:
            return self.h_from
        return self._previous.value(self.start)

    def value(self, t: float) -> float:
        """Activation at time ``t``, s."""
        if self.start is None or t < self.start:  # not started: the interrupted ramp still runs
            return self._previous.value(t) if self._previous is not None else self.h_from
        h_from = self._from()
        if self.duration == 0.0:
            return self.h_to
        s = cosine_step((t - self.start) / self.duration)
        return h_from + (self.h_to - h_from) * s

    def finished(self, t: float) -> bool:
        """True once the ramp has reached its target (it has started and t ≥ start + duration)."""
        return self.start is not None and t >= self.start + self.duration
