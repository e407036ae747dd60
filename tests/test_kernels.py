"""The engine's compiled loops against plain numpy: each form of a level (Gram, normal matrix,
pivoted QR, eigendecomposition), the certificates that choose between them, and the filtered
children."""

from __future__ import annotations

import numpy as np
import pytest

from taskstack import _kernels
from taskstack._kernels import QR_DROP_RTOL, cholesky_inverses, filtered_children, level_branches


def truncated(M: np.ndarray, d: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray, int]:
    """The reference's form: Δu = Mᵀ G⁺ d, ΔP = Mᵀ G⁺ M with G = M Mᵀ truncated at threshold."""
    sigma, U = np.linalg.eigh(M @ M.T)
    kept = sigma > threshold
    K = M.T @ (U[:, kept] / sigma[kept]) @ U[:, kept].T
    return K @ d, K @ M, int(kept.sum())


def projector(rng: np.random.Generator, n: int, removed: int) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(n, removed)))
    return np.eye(n) - Q @ Q.T


def test_cholesky_inverses_and_failures():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(5, 4, 6))
    G = X @ X.transpose(0, 2, 1)
    G[2] = np.diag([1.0, -1.0, 1.0, 1.0])  # not positive definite
    ok, R_inv = cholesky_inverses(G)
    assert ok.tolist() == [True, True, False, True, True]
    for b in (0, 1, 3, 4):
        np.testing.assert_allclose(R_inv[b].T @ R_inv[b] @ G[b], np.eye(4), atol=1e-10)
        assert np.allclose(np.triu(R_inv[b], 1), 0.0)
    np.testing.assert_array_equal(R_inv[2], np.eye(4))


@pytest.mark.parametrize("case", ["wide", "tall", "rank deficient", "uncertain"])
def test_level_branches_matches_the_truncated_eigendecomposition(case):
    """Every branch of a batch equals the reference's truncated pseudo-inverse, whichever form
    the kernel takes; the rank returned is the number of eigenvalues kept."""
    rng = np.random.default_rng({"wide": 1, "tall": 2, "rank deficient": 3, "uncertain": 4}[case])
    n, size = 7, 12
    m = {"wide": 3, "tall": 6, "rank deficient": 5, "uncertain": 4}[case]
    J = rng.normal(size=(m, n))
    if case == "rank deficient":  # a row in the span of two others, to round-off
        J[4] = 0.3 * J[0] - 2.0 * J[1]
    if case == "uncertain":  # two eigenvalues 1.5× the threshold: kept, but not certified
        small = 1.5e-9 * 3.0 / (1.0 - 3e-9)  # 1.5 · rtol · trace, trace = 3 + 2 · small
        V, _ = np.linalg.qr(rng.normal(size=(n, m)))
        W, _ = np.linalg.qr(rng.normal(size=(m, m)))
        J = W @ (np.sqrt([2.0, 1.0, small, small])[:, None] * V.T)
    f = rng.normal(size=m)
    norms2 = np.einsum("ij,ij->i", J, J)
    removed = {"wide": 2, "tall": 3, "rank deficient": 1, "uncertain": 0}[case]
    P = np.array([projector(rng, n, removed) for _ in range(size)])
    free = np.full(size, n - removed)
    mask = (rng.random((size, m)) < 0.8).astype(float)
    mask[0] = 1.0
    if case == "uncertain":
        mask[:] = 1.0
    u = rng.normal(size=(size, n))
    rtol = 1e-9
    u_new, P_new, rank, rows_on = level_branches(J, f, norms2, mask, u, P, free, rtol)
    # Kept eigenvalues at 1.5× the threshold make Δu ill-conditioned (κ ≈ 1/rtol): two LAPACK
    # eigendecompositions agree to ~κ ε there, elsewhere to round-off.
    tolerance = 1e-5 if case == "uncertain" else 1e-9
    for b in range(size):
        on = mask[b] > 0
        M = J[on] @ P[b]
        threshold = rtol * norms2[on].sum()
        du, dP, kept = truncated(M, f[on] - J[on] @ u[b], threshold)
        np.testing.assert_allclose(u_new[b], u[b] + du, rtol=tolerance, atol=1e-9)
        np.testing.assert_allclose(P_new[b], P[b] - dP, rtol=tolerance, atol=1e-9)
        assert rank[b] == min(kept, free[b]) and rows_on[b] == on.sum()


def test_rank_deficient_form_is_certified_only_for_round_off_drops():
    """The pivoted QR keeps what the eigendecomposition keeps when the dropped part is round-off;
    a dropped part that is small but not round-off (here 1e-6 of the kept) is refused, so that
    the eigendecomposition decides."""
    rng = np.random.default_rng(5)
    n, m = 7, 5
    M = rng.normal(size=(m, n))
    M[4] = M[0] - M[2]
    d = rng.normal(size=m)
    du, dP = np.empty(n), np.empty((n, n))
    A, scratch = np.empty((n, m)), np.empty((6 + 2 * n, n))
    threshold = 1e-9 * float(np.sum(M * M))
    rank = _kernels._rank_deficient(M, d, threshold, du, dP, A, scratch)
    expected_du, expected_dP, kept = truncated(M, d, threshold)
    assert rank == kept == 4
    np.testing.assert_allclose(du, expected_du, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dP, expected_dP, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dP @ dP, dP, atol=1e-12)  # a projector
    M[4] += 1e-6 * rng.normal(size=n)  # σ² ≈ 1e-12 ≤ threshold, but far above round-off
    assert _kernels._rank_deficient(M, d, threshold, du, dP, A, scratch) == -1
    assert QR_DROP_RTOL <= 1e-12


def test_filtered_children_keep_the_chosen_directions():
    rng = np.random.default_rng(6)
    size, m, n = 3, 3, 6
    M = rng.normal(size=(size, m, n))
    d = rng.normal(size=(size, m))
    sigma, U = np.linalg.eigh(M @ M.transpose(0, 2, 1))
    u = rng.normal(size=(size, n))
    P = np.array([projector(rng, n, 1) for _ in range(size)])
    parent = np.array([0, 0, 1, 2, 2, 2])
    on = np.array([[1, 1, 1], [0, 1, 1], [1, 1, 1], [0, 0, 1], [1, 0, 1], [0, 0, 0]], dtype=float)
    u_new, P_new = filtered_children(M, d, U, sigma, on, parent, u, P)
    for c, b in enumerate(parent):
        keep = on[c] > 0
        K = M[b].T @ (U[b][:, keep] / sigma[b][keep]) @ U[b][:, keep].T
        np.testing.assert_allclose(u_new[c], u[b] + K @ d[b], atol=1e-10)
        np.testing.assert_allclose(P_new[c], P[b] - K @ M[b], atol=1e-10)


def test_read_only_and_strided_inputs_are_taken():
    """Views (read-only, broadcast, transposed) are copied to the one compiled specialisation."""
    J = np.ones((2, 3))
    J.setflags(write=False)
    P = np.broadcast_to(np.eye(3), (1, 3, 3))
    u = np.zeros((3, 1)).T
    free = np.array([3])
    _, _, rank, rows_on = level_branches(
        J, np.ones(2), np.full(2, 3.0), np.ones((1, 2)), u, P, free, 1e-9
    )
    assert rank.tolist() == [1] and rows_on.tolist() == [2]


def test_weighted_sigmas_match_numpy():
    """σ of W L_kk L_kkᵀ W from the inverse factor's diagonal block, against eigvalsh."""
    rng = np.random.default_rng(0)
    for _ in range(300):
        k = int(rng.integers(2, 9))
        X = rng.normal(size=(k, k))
        G = X @ X.T * 10.0 ** rng.uniform(-3, 3) + 1e-3 * np.eye(k)
        L = np.linalg.cholesky(G)
        L_inv = np.linalg.inv(L)[None]
        start = int(rng.integers(0, k - 1))
        stop = int(rng.integers(start + 1, k + 1))
        w = rng.uniform(0.1, 10.0, stop - start)
        block = L[start:stop, start:stop]
        expected = np.linalg.eigvalsh((w[:, None] * block) @ (w[:, None] * block).T)
        got = _kernels.weighted_sigmas(L_inv, start, stop, w)[0]
        np.testing.assert_allclose(got, expected, rtol=1e-8, atol=1e-12 * expected.max())


def test_filter_silent_certifies_every_branch_or_none():
    """filter_silent: the on rows' weighted projected Gram has every eigenvalue ≥ sigma_high in
    every branch (then the all-on branch's eigenvalues), else None."""
    rng = np.random.default_rng(2)
    n, m = 6, 3
    J = rng.normal(size=(m, n))
    w = np.array([1.0, 2.0, 0.5])
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    P = np.stack([np.eye(n), Q[:, :5] @ Q[:, :5].T])  # two branches: free, and one DOF taken
    mask = np.array([[1.0, 1.0, 1.0], [1.0, 0.0, 1.0]])
    grams = []
    for b in range(2):
        on = mask[b] > 0
        M = (w[:, None] * J)[on] @ P[b]
        grams.append(np.linalg.eigvalsh(M @ M.T))
    smallest = min(g[0] for g in grams)
    none = np.zeros(1)
    got = _kernels.filter_silent(J, w, mask, P, 1, 0.5 * smallest / m, none)  # certified
    np.testing.assert_allclose(got, grams[1], rtol=1e-10)
    assert _kernels.filter_silent(J, w, mask, P, 0, 1.01 * smallest, none) is None  # one below
    # a direction at or below the rank threshold is dropped by both forms: still silent
    P0 = np.stack([np.eye(n) - np.outer(J[0], J[0]) / (J[0] @ J[0])])  # row 0 taken above
    got = _kernels.filter_silent(J, w, np.ones((1, m)), P0, 0, 1e-3, np.full(1, 1e-6))
    M = (w[:, None] * J) @ P0[0]
    expected = np.linalg.eigvalsh(M @ M.T)
    np.testing.assert_allclose(got, expected[1:], rtol=1e-9)  # the zero one left out
    assert _kernels.filter_silent(J, w, np.ones((1, m)), P0, 0, 1e-3, np.full(1, -1.0)) is None
