"""The automatic singular filter: near-singular directions of frame tasks faded by default.

A task with ``handles_singularities`` (every frame task unless built with ``singular=False``)
makes its level filtered (spec §6) when the level's ``singular`` is ``"auto"``, the default. The
thresholds come from the robot, not from the user:

1. The task's Jacobian is sampled at ``SAMPLES`` joint configurations drawn uniformly in the joint
   limits (±π where a joint has none), seeded, at set-up.
2. Its rows are weighted by one factor, so that the median over the samples of the smallest
   eigenvalue of ``J A⁻¹ Jᵀ`` is 1: for a position, σ is then measured in units of the inverse of
   the frame's typical heaviest effective mass. In a level below others, the matrix is the one
   the engine inverts there, projected into the null space of the single-block tasks fully in
   the levels above at set-up (``above``): ``J A⁻¹ Jᵀ − J A⁻¹ J_aᵀ Λ_a J_a A⁻¹ Jᵀ``. An orientation
   below a position is typically far harder to move than alone (the tool must turn about its
   tip), and is measured against that, not faded where it is merely typical. One factor for all
   rows keeps their relative units, so an infeasible level (a pose on a 6-DOF arm below a joint
   lock) trades its rows off exactly as it does unfiltered.

In these units the level's filter is :data:`AUTO_FILTER`: a direction starts fading when it is
about three times harder to move than the task's typical hardest (σ < 0.3), and is gone at twenty
(σ ≤ 0.05); the wide band keeps the fade gradual when the arm sweeps through it at speed. The
weight changes no torque by itself (residuals and the trade-off of an infeasible level stay in the
rows' units); it sets the units in which the filter measures σ. Within the level the filter caps
the task's effective mass at 20 times its typical heaviest, so the level's torque is bounded by
its command, ``‖τ_k‖_{A⁻¹} ≤ ‖W d_k‖ / √0.05`` (W the weight, d_k the level's demand), where the
unfiltered inverse grows like ``1/√σ``. ``docs/safety.md`` states the bound measured on the
shipped robots.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from taskstack.activation import SingularFilter
from taskstack.dynamics import DynamicsBackend
from taskstack.errors import TaskError
from taskstack.tasks.base import Task, TaskBase

#: The filter of an automatically filtered level, in the scaled units above (dimensionless).
AUTO_FILTER = SingularFilter(sigma_high=0.3, sigma_low=0.05)
#: Configurations sampled per task to find its typical σ.
SAMPLES = 64
#: Eigenvalues below this fraction of tr(J A⁻¹ Jᵀ) are a task's structural rank deficiency (a frame
#: that cannot move in some direction at all), left out of its typical σ.
_STRUCTURAL_RTOL = 1e-9


class RowScale(NamedTuple):
    """How a task's rows are weighted in an automatically filtered level.

    Attributes:
        scale: (m,) weight of each row, ``1/√typical_sigma`` (one value: the rows keep their
            relative units, so an infeasible level trades them off as without the filter).
        typical_sigma: the median over the samples of the smallest eigenvalue of the task's
            ``J A⁻¹ Jᵀ`` (1/kg for a position; for a pose, in its mixed rows' units).
    """

    scale: np.ndarray
    typical_sigma: float


def row_scale(
    dynamics: DynamicsBackend,
    task: TaskBase,
    *,
    above: Sequence[Task] = (),
    samples: int = SAMPLES,
    seed: int = 0,
) -> RowScale:
    """The row scale of ``task`` (bound to ``dynamics.model``) for :data:`AUTO_FILTER`, in the
    null space of the tasks ``above`` (of higher levels, bound to the same model).

    Raises TaskError for a task that is not a single block (a TaskGroup: its blocks change from tick
    to tick) and for one whose Jacobian is zero at every sample (a frame fixed to the base).
    """
    if not isinstance(task, Task):
        raise TaskError(
            f"task {task.name!r} ({type(task).__name__}) is in a level filtered automatically "
            "(a frame task of it handles its singular directions), where only a single-block "
            "Task can be weighed; put it in a level of its own, or give the level an explicit "
            "SingularFilter or singular=None"
        )
    model = dynamics.model
    lower = np.where(np.isfinite(model.position_lower), model.position_lower, -np.pi)
    upper = np.where(np.isfinite(model.position_upper), model.position_upper, np.pi)
    rng = np.random.default_rng(seed)
    frames = tuple(sorted({f for t in (task, *above) for f in t.frames()}))
    grams = []
    for q in rng.uniform(lower, upper, size=(samples, model.nv)):
        state = dynamics.compute(q, np.zeros(model.nv), frames)
        J = np.asarray(task.jacobian(state), dtype=float)
        gram = J @ state.solve_mass(J.T)
        if above:  # the level's matrix: projected into the null space of the levels above
            Ja = np.vstack([np.asarray(t.jacobian(state), dtype=float) for t in above])
            AJa = state.solve_mass(Ja.T)  # A⁻¹ J_aᵀ
            Lam = np.linalg.pinv(Ja @ AJa, rcond=_STRUCTURAL_RTOL, hermitian=True)
            coupling = J @ AJa  # J A⁻¹ J_aᵀ
            gram = gram - coupling @ Lam @ coupling.T
        grams.append(0.5 * (gram + gram.T))
    typical = _typical_smallest(np.array(grams), task.name)
    scale = np.full(len(grams[0]), 1.0 / np.sqrt(typical))
    scale.setflags(write=False)
    return RowScale(scale, typical)


def _typical_smallest(grams: np.ndarray, name: str) -> float:
    """Median over the samples of the smallest eigenvalue of each Gram (samples, k, k), leaving
    out eigenvalues that are round-off of a structural zero."""
    smallest = []
    for G in grams:
        sigma = np.linalg.eigvalsh(G)
        live = sigma[sigma > _STRUCTURAL_RTOL * max(float(np.trace(G)), 0.0)]
        if len(live):
            smallest.append(live[0])
    if not smallest:
        raise TaskError(
            f"task {name!r} has a zero Jacobian at every sampled configuration (its frame cannot "
            "move); nothing to filter: build it with singular=False"
        )
    return float(np.median(smallest))
