"""Compiled inner loops of the engine (numba): one call per level over every branch of the tree.

:mod:`taskstack.engine` describes what is computed; these functions are the loops over branches
that numpy would otherwise run as dozens of small batched calls (each costing more in call overhead
than its arithmetic on 7 × 7 matrices). They work on plain float64 arrays and allocate only their
outputs and per-call scratch. Compiled on first use and cached on disk (``cache=True``).

Shapes: B branches, m rows of the level, n joints. Arrays indexed "per branch" may also have a
leading dimension of 1, which then holds for every branch.
"""

from __future__ import annotations

import math

import numba
import numpy as np


def warm_up() -> None:
    """Compile (first use after install) or load (from the disk cache) every kernel now, on tiny
    inputs: a set-up step, so that the first control tick does not pay for it (0.1–0.2 s to load,
    seconds to compile)."""
    eye = np.eye(2)[None].copy()
    cholesky_inverses(eye)
    rows = np.array([[1.0, 0.0], [1.0, 0.0]])  # rank 1 of 2: every form of level_branches runs
    for mask in (np.ones((1, 1)), np.ones((1, 2))):
        m = mask.shape[1]
        level_branches(
            rows[:m], np.ones(m), np.ones(m), mask, np.zeros((1, 2)), eye, np.array([2]), 1e-9
        )
    split_nodes(np.zeros(1), np.ones(1), np.full(3, 0.5), np.arange(3), 0.5)
    filtered_children(
        np.ones((1, 1, 2)), np.ones((1, 1)), np.ones((1, 1, 1)), np.ones((1, 1)), np.ones((1, 1)),
        np.zeros(1, dtype=np.int64), np.zeros((1, 2)), eye,
    )  # fmt: skip
    weighted_sigmas(eye, 0, 2, np.ones(2))
    filter_silent(np.eye(2), np.ones(2), np.ones((1, 2)), eye, 0, 0.5, np.zeros(1))


def _plain(array: np.ndarray) -> np.ndarray:
    """``array`` as a writable C-contiguous array of its dtype (copied only if it is not one), so
    that every call hits the one compiled specialisation."""
    flags = array.flags
    return array if flags.c_contiguous and flags.writeable else np.array(array, order="C")


def cholesky_inverses(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For symmetric G (B, k, k) float: whether each is positive definite (B,) bool and the
    inverse R⁻¹ of its lower Cholesky factor (B, k, k), identity where it is not (G⁻¹ = R⁻ᵀ R⁻¹)."""
    return _cholesky_inverses(_plain(G))


def weighted_sigmas(L_inv: np.ndarray, start: int, stop: int, w: np.ndarray) -> np.ndarray:
    """σ (B, m) ascending of ``W L_kk L_kkᵀ W`` for the diagonal block rows ``start:stop`` of
    lower-triangular inverse factors ``L_inv`` (B, k, k) (``L_kk⁻¹`` is that block of ``L⁻¹``) and
    row weights w (m,) > 0: ``σ_i = 1 / s_i(L_kk⁻¹ W⁻¹)²``."""
    return _weighted_sigmas(_plain(L_inv), int(start), int(stop), _plain(w))


@numba.njit(cache=True, nogil=True)
def _weighted_sigmas(L_inv: np.ndarray, start: int, stop: int, w: np.ndarray) -> np.ndarray:
    size, m = L_inv.shape[0], stop - start
    out = np.empty((size, m))
    X = np.empty((m, m))
    S = np.empty((m, m))
    for b in range(size):
        for i in range(m):
            for j in range(m):
                X[i, j] = L_inv[b, start + i, start + j] / w[j]
        for i in range(m):  # S = Xᵀ X, whose eigenvalues are s_i(X)²
            for j in range(m):
                total = 0.0
                for k in range(m):
                    total += X[k, i] * X[k, j]
                S[i, j] = total
        eigenvalues = _jacobi_eigenvalues(S)
        for i in range(m):
            out[b, i] = 1.0 / eigenvalues[m - 1 - i]
    return out


@numba.njit(cache=True, nogil=True)
def _jacobi_eigenvalues(S: np.ndarray) -> np.ndarray:
    """Eigenvalues (ascending) of a small symmetric matrix by cyclic Jacobi rotations (accurate to
    round-off; S is overwritten)."""
    m = S.shape[0]
    jacobi_diagonalise(S, np.eye(m))
    values = np.empty(m)
    for i in range(m):
        values[i] = S[i, i]
    return np.sort(values)


@numba.njit(cache=True, nogil=True)
def jacobi_diagonalise(S: np.ndarray, V: np.ndarray) -> None:
    """Diagonalise the small symmetric matrix S in place by cyclic Jacobi rotations (its diagonal
    then holds the eigenvalues, unsorted, to round-off), accumulating the rotations into V (pass
    the identity: its columns become the eigenvectors)."""
    m = S.shape[0]
    for _ in range(50):
        off = 0.0
        scale = 0.0
        for i in range(m):
            scale += S[i, i] * S[i, i]
            for j in range(i + 1, m):
                off += S[i, j] * S[i, j]
        if off <= 1e-32 * scale:
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                if S[p, q] == 0.0:
                    continue
                theta = (S[q, q] - S[p, p]) / (2.0 * S[p, q])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):  # columns p, q
                    a, b = S[k, p], S[k, q]
                    S[k, p], S[k, q] = c * a - s * b, s * a + c * b
                for k in range(m):  # rows p, q
                    a, b = S[p, k], S[q, k]
                    S[p, k], S[q, k] = c * a - s * b, s * a + c * b
                for k in range(m):  # the eigenvectors
                    a, b = V[k, p], V[k, q]
                    V[k, p], V[k, q] = c * a - s * b, s * a + c * b


#: filter_silent counts a direction as dropped (kept) by both forms only this far below (above)
#: the rank threshold: near it the two forms' rank decisions may differ.
SILENT_DROP_RATIO = 1e-3


def filter_silent(
    J: np.ndarray,
    w: np.ndarray,
    mask: np.ndarray,
    P: np.ndarray,
    all_on: int,
    sigma_high: float,
    threshold: np.ndarray,
) -> np.ndarray | None:
    """Whether a filtered level changes nothing in any branch: every eigenvalue of its weighted
    Gram ``W M_b M_bᵀ W`` (M_b = J P_b over the rows on in ``mask`` (B or 1, m), whitened J (m, n),
    weights w (m,), projectors P (B or 1, n, n)) is either ≥ ``sigma_high`` and ≥ the branch's rank
    ``threshold`` (B or 1,) / SILENT_DROP_RATIO (both forms keep it whole), or ≤ SILENT_DROP_RATIO ×
    the threshold (a direction the levels above took: both forms certainly drop it). Certified by a Cholesky
    factor R (``1/‖R⁻¹‖_F² ≥ sigma_high``) where it suffices, else by the eigenvalues (Jacobi).
    Returns the kept eigenvalues (ascending) of branch ``all_on`` when it holds, else None."""
    ok, sigma, count = _filter_silent(
        _plain(J),
        _plain(w),
        _plain(mask),
        _plain(P),
        int(all_on),
        float(sigma_high),
        _plain(threshold),
    )
    return sigma[:count] if ok else None


@numba.njit(cache=True, nogil=True)
def _filter_silent(
    J: np.ndarray,
    w: np.ndarray,
    mask: np.ndarray,
    P: np.ndarray,
    all_on: int,
    sigma_high: float,
    threshold: np.ndarray,
) -> tuple[bool, np.ndarray, int]:
    m, n = J.shape
    size = max(mask.shape[0], P.shape[0], threshold.shape[0])
    sigma = np.zeros(m)
    M = np.empty((m, n))
    G = np.empty((m, m))
    R = np.empty((m, m))
    X = np.empty((m, m))
    on = np.empty(m, dtype=np.int64)
    count_all_on = 0
    for b in range(size):
        mb = mask[b if mask.shape[0] > 1 else 0]
        Pb = P[b if P.shape[0] > 1 else 0]
        tb = threshold[b if threshold.shape[0] > 1 else 0]
        k = 0
        for i in range(m):
            if mb[i] != 0.0:
                on[k] = i
                k += 1
        if k == 0:
            continue
        for a in range(k):
            i = on[a]
            for j in range(n):
                total = 0.0
                for c in range(n):
                    total += J[i, c] * Pb[c, j]
                M[a, j] = w[i] * total
        for a in range(k):
            for c in range(a + 1):
                total = 0.0
                for j in range(n):
                    total += M[a, j] * M[c, j]
                G[a, c] = total
                G[c, a] = total
        certified = _factor_inverse(G[:k, :k], R[:k, :k], X[:k, :k])
        if certified:
            certified = sigma_high * _lower_norm2(X[:k, :k]) <= 1.0
        if not certified or b == all_on or size == 1:
            values = _jacobi_eigenvalues(G[:k, :k].copy())
            kept = 0
            for a in range(k):
                if values[a] > SILENT_DROP_RATIO * tb:
                    if values[a] < sigma_high or values[a] * SILENT_DROP_RATIO < tb:
                        return False, sigma, 0  # in or below the band, or near the threshold
                    if b == all_on or size == 1:
                        sigma[kept] = values[a]
                    kept += 1
            if b == all_on or size == 1:
                count_all_on = kept
    return True, sigma, count_all_on


def level_branches(
    J: np.ndarray,
    f: np.ndarray,
    norms2: np.ndarray,
    mask: np.ndarray,
    u: np.ndarray,
    P: np.ndarray,
    free: np.ndarray,
    rank_rtol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One unfiltered level in every branch: see :func:`_level_branches` (float arrays; ``free``
    int)."""
    return _level_branches(
        _plain(J), _plain(f), _plain(norms2), _plain(mask), _plain(u), _plain(P),
        _plain(free), float(rank_rtol),
    )  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _factor_inverse(G: np.ndarray, R: np.ndarray, X: np.ndarray) -> bool:
    """Lower Cholesky factor R of G (k, k) and X = R⁻¹ (lower triangular), in place; False
    (R, X undefined) when G is not positive definite."""
    k = G.shape[0]
    for j in range(k):
        pivot = G[j, j]
        for i in range(j):
            pivot -= R[j, i] * R[j, i]
        if not pivot > 0.0:
            return False
        r = math.sqrt(pivot)
        R[j, j] = r
        for i in range(j + 1, k):
            s = G[i, j]
            for col in range(j):
                s -= R[i, col] * R[j, col]
            R[i, j] = s / r
    for i in range(k):
        for j in range(i + 1):
            s = 1.0 if i == j else 0.0
            for col in range(j, i):
                s -= R[i, col] * X[col, j]
            X[i, j] = s / R[i, i]
        for j in range(i + 1, k):
            X[i, j] = 0.0
    return True


@numba.njit(cache=True, nogil=True)
def _lower_norm2(X: np.ndarray) -> float:
    """‖X‖_F² of a lower-triangular X."""
    total = 0.0
    for i in range(X.shape[0]):
        for j in range(i + 1):
            total += X[i, j] * X[i, j]
    return total


@numba.njit(cache=True, nogil=True)
def _cholesky_inverses(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cholesky_inverses`, compiled."""
    size, k = G.shape[0], G.shape[1]
    ok = np.zeros(size, dtype=np.bool_)
    X = np.zeros((size, k, k))
    R = np.empty((k, k))
    for b in range(size):
        ok[b] = _factor_inverse(G[b], R, X[b])
        if not ok[b]:
            X[b] = np.eye(k)
    return ok, X


#: The pivoted-QR form is taken only when the rows it drops are this small relative to the kept
#: ones (‖R₂₂‖ ‖R₁₁⁻¹‖), so that it agrees with the reference's eigendecomposition to round-off.
QR_DROP_RTOL = 1e-12


@numba.njit(cache=True, nogil=True)
def _rank_deficient(
    M: np.ndarray,
    d: np.ndarray,
    threshold: float,
    du: np.ndarray,
    dP: np.ndarray,
    A: np.ndarray,
    scratch: np.ndarray,
) -> int:
    """Δu = M⁺ d (n,) and ΔP = M⁺ M (n, n), into ``du`` and ``dP``, for M (m, n) of numerical
    rank r < m, by a QR factorisation of Mᵀ with column pivoting, ``Mᵀ Π = Q R``: r is where the
    trailing block's ‖R₂₂‖_F² falls to ``threshold``.

    Certified to keep what the reference's truncated eigendecomposition of M Mᵀ keeps: its r
    largest eigenvalues are ≥ σ_min(R₁₁)² ≥ 1/‖R₁₁⁻¹‖_F² > threshold and the others
    ≤ ‖R₂₂‖_F² ≤ threshold; taken only when ‖R₂₂‖_F ‖R₁₁⁻¹‖_F ≤ QR_DROP_RTOL, i.e. the dropped
    part is round-off, so that the two rank-r truncations agree to round-off. Returns r, or −1
    (``du``, ``dP`` undefined) when not certified. Scratch: A (n, m), scratch (6 + 2n, m).
    """
    m, n = M.shape
    for i in range(n):  # A = Mᵀ; Householder vectors end up below the diagonal
        for j in range(m):
            A[i, j] = M[j, i]
    piv = scratch[0]  # the column order Π, as floats
    diagonal = scratch[1]  # R_kk
    vnorm2 = scratch[2]  # vᵀv of each reflector
    d_pivoted = scratch[3]
    y = scratch[4]
    z = scratch[5]
    Q = scratch[6 : 6 + n]  # (n, ≥ r)
    R = scratch[6 + n : 6 + 2 * n]  # [R₁₁ R₁₂] (≥ r, m); rows below r unused
    for j in range(m):
        piv[j] = j
        vnorm2[j] = 0.0
    rank = min(m, n)
    drop = 0.0
    for k in range(min(m, n)):
        best, best_norm, rest = k, -1.0, 0.0
        for j in range(k, m):
            s = 0.0
            for i in range(k, n):
                s += A[i, j] * A[i, j]
            rest += s
            if s > best_norm:
                best, best_norm = j, s
        if rest <= threshold:  # the trailing block R₂₂ (rows k:, columns k:) is dropped
            rank, drop = k, rest
            break
        if best != k:
            for i in range(n):
                A[i, k], A[i, best] = A[i, best], A[i, k]
            piv[k], piv[best] = piv[best], piv[k]
        alpha = -math.sqrt(best_norm) if A[k, k] > 0.0 else math.sqrt(best_norm)
        vnorm2[k] = 2.0 * (best_norm - alpha * A[k, k])
        A[k, k] -= alpha  # v = x − α e₁, H = I − 2 v vᵀ / vᵀv
        diagonal[k] = alpha
        if vnorm2[k] > 0.0:
            for j in range(k + 1, m):
                s = 0.0
                for i in range(k, n):
                    s += A[i, k] * A[i, j]
                s *= 2.0 / vnorm2[k]
                for i in range(k, n):
                    A[i, j] -= s * A[i, k]
    r = rank
    if r == 0 or r == m:
        return -1  # nothing kept, or full rank: not this form's case
    for i in range(r):
        for j in range(m):
            R[i, j] = 0.0 if j < i else (diagonal[i] if j == i else A[i, j])
    # ‖R₁₁⁻¹‖_F²: R₁₁⁻¹ (upper triangular) by back substitution, column by column into Q[:r, j].
    inv2 = 0.0
    for j in range(r):
        Q[j, j] = 1.0 / R[j, j]
        inv2 += Q[j, j] * Q[j, j]
        for i in range(j - 1, -1, -1):
            s = 0.0
            for col in range(i + 1, j + 1):
                s += R[i, col] * Q[col, j]
            Q[i, j] = -s / R[i, i]
            inv2 += Q[i, j] * Q[i, j]
    if not (math.isfinite(inv2) and inv2 * threshold < 1.0 and drop * inv2 <= QR_DROP_RTOL**2):
        return -1
    for i in range(n):  # Q_r = H_0 ⋯ H_{r−1} I[:, :r]
        for j in range(r):
            Q[i, j] = 1.0 if i == j else 0.0
    for k in range(r - 1, -1, -1):
        if vnorm2[k] <= 0.0:
            continue
        for j in range(r):
            s = 0.0
            for i in range(k, n):
                s += A[i, k] * Q[i, j]
            s *= 2.0 / vnorm2[k]
            for i in range(k, n):
                Q[i, j] -= s * A[i, k]
    # M ≈ Π Rᵀ Q_rᵀ: Δu = Q_r (R Rᵀ)⁻¹ R Πᵀ d, ΔP = Q_r Q_rᵀ. (R Rᵀ)⁻¹ by Cholesky into dP's
    # corner (scratch until the end): S = C Cᵀ in the lower triangle, then C y' = R Πᵀ d, Cᵀ z = y'.
    for j in range(m):
        d_pivoted[j] = d[int(piv[j])]
    for i in range(r):
        s = 0.0
        for j in range(m):
            s += R[i, j] * d_pivoted[j]
        y[i] = s
    C = dP
    for i in range(r):
        for j in range(i + 1):
            s = 0.0
            for col in range(m):
                s += R[i, col] * R[j, col]
            for col in range(j):
                s -= C[i, col] * C[j, col]
            if i == j:
                if not s > 0.0:
                    return -1
                C[i, i] = math.sqrt(s)
            else:
                C[i, j] = s / C[j, j]
    for i in range(r):
        s = y[i]
        for col in range(i):
            s -= C[i, col] * z[col]
        z[i] = s / C[i, i]
    for i in range(r - 1, -1, -1):
        s = z[i]
        for col in range(i + 1, r):
            s -= C[col, i] * z[col]
        z[i] = s / C[i, i]
    for i in range(n):
        s = 0.0
        for j in range(r):
            s += Q[i, j] * z[j]
        du[i] = s
        for col in range(n):
            s = 0.0
            for j in range(r):
                s += Q[i, j] * Q[col, j]
            dP[i, col] = s
    return r


@numba.njit(cache=True, nogil=True)
def _level_branches(
    J: np.ndarray,
    f: np.ndarray,
    norms2: np.ndarray,
    mask: np.ndarray,
    u: np.ndarray,
    P: np.ndarray,
    free: np.ndarray,
    rank_rtol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One unfiltered level solved in every branch (engine, "How it is computed").

    Args:
        J, f, norms2: the level's whitened rows J̃ (m, n), f̂ (m,) and ‖row‖² (m,).
        mask: which rows are on, 1.0 or 0.0, per branch (B or 1, m).
        u, P, free: each branch's partial solution u (B, n), free-space projector P (B or 1, n, n)
            and free degrees of freedom (B,) int.
        rank_rtol: the truncation threshold relative to the trace of the branch's on rows.

    Returns:
        u + Δu (B, n), the new P (B, n, n), the level's rank (B,) and its rows on (B,), by the three
        forms of the engine: G = M Mᵀ (+ c on off rows) when the rows fit the free space, the
        regularised normal matrix Mᵀ M + c (I − P) when they exceed it, each only with the
        certificate λ_min ≥ 1/‖R⁻¹‖_F² > threshold; otherwise the truncated eigendecomposition.
    """
    size, n = u.shape
    m = J.shape[0]
    u_out = np.empty((size, n))
    P_out = np.empty((size, n, n))
    rank = np.empty(size, dtype=np.int64)
    rows_on = np.empty(size, dtype=np.int64)
    M = np.empty((m, n))
    d = np.empty(m)
    G = np.empty((m, m))
    R = np.empty((m, m))
    X = np.empty((m, m))
    H = np.empty((n, n))
    Rn = np.empty((n, n))
    Xn = np.empty((n, n))
    du_qr = np.empty(n)
    dP_qr = np.empty((n, n))
    A_qr = np.empty((n, m))
    scratch_qr = np.empty((6 + 2 * n, max(m, n)))
    for b in range(size):
        on = mask[b if mask.shape[0] > 1 else 0]
        Pb = P[b if P.shape[0] > 1 else 0]
        scale = 0.0
        m_on = 0
        for i in range(m):
            w = on[i]
            scale += w * norms2[i]
            if w > 0.0:
                m_on += 1
            for j in range(n):
                s = 0.0
                for col in range(n):
                    s += J[i, col] * Pb[col, j]
                M[i, j] = w * s
            s = f[i]
            for col in range(n):
                s -= J[i, col] * u[b, col]
            d[i] = w * s
        rows_on[b] = m_on
        if not scale > 0.0:  # no row on, or every row on is zero: the level does nothing here
            for j in range(n):
                u_out[b, j] = u[b, j]
                for col in range(n):
                    P_out[b, j, col] = Pb[j, col]
            rank[b] = 0
            continue
        threshold = rank_rtol * scale
        c = scale  # regulariser of off rows: decoupled, above the threshold
        done = False
        if m_on <= free[b]:  # rows independent in the free space: Δu = Mᵀ G⁻¹ d, ΔP = Mᵀ G⁻¹ M
            for i in range(m):
                for j in range(i + 1):
                    s = 0.0
                    for col in range(n):
                        s += M[i, col] * M[j, col]
                    G[i, j] = s
                    G[j, i] = s
                G[i, i] += c * (1.0 - on[i])
            if _factor_inverse(G, R, X):
                norm2 = _lower_norm2(X)
                if math.isfinite(norm2) and norm2 * threshold < 1.0:
                    W = X @ M  # (m, n): G⁻¹ = Xᵀ X
                    y = X @ d
                    for j in range(n):
                        s = u[b, j]
                        for i in range(m):
                            s += W[i, j] * y[i]
                        u_out[b, j] = s
                        for col in range(n):
                            s = 0.0
                            for i in range(m):
                                s += W[i, j] * W[i, col]
                            P_out[b, j, col] = Pb[j, col] - s
                    rank[b] = m_on
                    done = True
        else:  # the rows take every free degree of freedom: H = Mᵀ M + c (I − P), P ← 0
            for i in range(n):
                for j in range(i + 1):
                    s = c * ((1.0 if i == j else 0.0) - Pb[i, j])
                    for row in range(m):
                        s += M[row, i] * M[row, j]
                    H[i, j] = s
                    H[j, i] = s
            if _factor_inverse(H, Rn, Xn):
                norm2 = _lower_norm2(Xn)
                if math.isfinite(norm2) and norm2 * threshold < 1.0:
                    du = Xn.T @ (Xn @ (M.T @ d))
                    for j in range(n):
                        u_out[b, j] = u[b, j] + du[j]
                        for col in range(n):
                            P_out[b, j, col] = 0.0
                    rank[b] = free[b]
                    done = True
        if not done:  # rank-deficient rows: pivoted QR where it is certified
            r = _rank_deficient(M, d, threshold, du_qr, dP_qr, A_qr, scratch_qr)
            if r >= 0:
                for j in range(n):
                    u_out[b, j] = u[b, j] + du_qr[j]
                    for col in range(n):
                        P_out[b, j, col] = Pb[j, col] - dP_qr[j, col]
                rank[b] = r
                done = True
        if not done:  # rank not certain: the reference's truncated eigendecomposition
            for i in range(m):
                for j in range(i + 1):
                    s = 0.0
                    for col in range(n):
                        s += M[i, col] * M[j, col]
                    G[i, j] = s
                    G[j, i] = s
            sigma, V = np.linalg.eigh(G)
            kept = 0
            for j in range(m):
                inverse = 0.0
                if sigma[j] > threshold:
                    kept += 1
                    inverse = 1.0 / sigma[j]
                for i in range(m):
                    R[i, j] = V[i, j] * inverse
            K = M.T @ (R @ V.T)  # Mᵀ Λ (n, m)
            du = K @ d
            dP = K @ M
            for j in range(n):
                u_out[b, j] = u[b, j] + du[j]
                for col in range(n):
                    P_out[b, j, col] = Pb[j, col] - dP[j, col]
            rank[b] = kept
    return u_out, P_out, rank, rows_on


def filtered_children(
    M: np.ndarray,
    d: np.ndarray,
    U: np.ndarray,
    sigma: np.ndarray,
    on: np.ndarray,
    parent: np.ndarray,
    u: np.ndarray,
    P: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The children of a filtered level: see :func:`_filtered_children` (float arrays;
    ``parent`` int)."""
    return _filtered_children(
        _plain(M), _plain(d), _plain(U), _plain(sigma), _plain(on), _plain(parent), _plain(u),
        _plain(P),
    )  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _filtered_children(
    M: np.ndarray,
    d: np.ndarray,
    U: np.ndarray,
    sigma: np.ndarray,
    on: np.ndarray,
    parent: np.ndarray,
    u: np.ndarray,
    P: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Each child c of a filtered level keeps the directions ``on[c]`` of its parent branch
    b = ``parent[c]``: with Λ = U diag(on / σ) Uᵀ and K = M_bᵀ Λ, u_c = u_b + K d_b and
    P_c = P_b − K M_b.

    Args:
        M, d: each branch's projected rows M = J̃ P (masked) (B, m, n) and residual command (B, m).
        U, sigma: eigenvectors (B, m, m) and eigenvalues (B, m) of M Mᵀ per branch.
        on: 1.0 for each direction a child keeps (C, m); parent: its branch (C,) int.
        u, P: the branches' u (B, n) and P (B or 1, n, n).

    Returns:
        the children's u (C, n) and P (C, n, n).
    """
    count = parent.shape[0]
    m, n = M.shape[1], M.shape[2]
    u_out = np.empty((count, n))
    P_out = np.empty((count, n, n))
    Lam = np.empty((m, m))
    K = np.empty((n, m))
    for c in range(count):
        b = parent[c]
        Pb = P[b if P.shape[0] > 1 else 0]
        for i in range(m):
            for j in range(i + 1):
                s = 0.0
                for k in range(m):
                    if on[c, k] > 0.0:
                        s += U[b, i, k] * U[b, j, k] / sigma[b, k]
                Lam[i, j] = s
                Lam[j, i] = s
        for i in range(n):
            for j in range(m):
                s = 0.0
                for k in range(m):
                    s += M[b, k, i] * Lam[k, j]
                K[i, j] = s
        for i in range(n):
            s = u[b, i]
            for k in range(m):
                s += K[i, k] * d[b, k]
            u_out[c, i] = s
            for j in range(n):
                s = Pb[i, j]
                for k in range(m):
                    s -= K[i, k] * M[b, k, j]
                P_out[c, i, j] = s
    return u_out, P_out


def split_nodes(
    lower: np.ndarray, upper: np.ndarray, h: np.ndarray, role: np.ndarray, weight: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The coupling's nodes after one level: see :func:`_split_nodes` (``role`` int: 0 exact,
    1 chained, 2 demoting)."""
    return _split_nodes(_plain(lower), _plain(upper), _plain(h), _plain(role), float(weight))


@numba.njit(cache=True, nogil=True)
def _split_nodes(
    lower: np.ndarray, upper: np.ndarray, h: np.ndarray, role: np.ndarray, weight: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cut each node [lower, upper) (N,) by each block j in turn into an "on" piece (first) and
    an "off" piece: at the fraction h_j of the piece (exact), at U = h_j (chained), or at the
    blend (1 − λ) · exact + λ · chained of the two lengths (demoting, λ = ``weight``). Empty
    pieces are dropped, except the first (every block on).

    Returns:
        each piece's node of origin (P,) int, its interval lower and upper (P,), and which blocks
        are on in it (P, t) bool.
    """
    size, t = lower.shape[0], h.shape[0]
    parent = np.arange(size)
    lo = lower.copy()
    hi = upper.copy()
    on = np.zeros((size, t), dtype=np.bool_)
    for j in range(t):
        new_parent = np.empty(2 * size, dtype=np.int64)
        new_lo = np.empty(2 * size)
        new_hi = np.empty(2 * size)
        new_on = np.empty((2 * size, t), dtype=np.bool_)
        count = 0
        for i in range(size):
            width = hi[i] - lo[i]
            if role[j] == 0:
                cut = lo[i] + h[j] * width
            elif role[j] == 1:
                cut = min(max(h[j], lo[i]), hi[i])
            else:
                cut = (
                    lo[i]
                    + (1.0 - weight) * h[j] * width
                    + weight * min(max(h[j] - lo[i], 0.0), width)
                )
            for piece in range(2):
                a, b = (lo[i], cut) if piece == 0 else (cut, hi[i])
                if b > a or (i == 0 and piece == 0):
                    new_parent[count] = parent[i]
                    new_lo[count] = a
                    new_hi[count] = b
                    new_on[count] = on[i]
                    new_on[count, j] = piece == 0
                    count += 1
        parent, lo, hi, on = new_parent[:count], new_lo[:count], new_hi[:count], new_on[:count]
        size = count
    return parent, lo, hi, on
