"""The compiled loop of the narrow phase's derivatives (numba): J_d, ḋ and the drift of every pair
within the margin in one call (the formulas are in :mod:`taskstack.collision.distance`).

This loop finds each witness's free directions (a feature test on its shape) and does the
3-vector algebra of every pair, which in Python floats cost about 40 µs a pair and vectorised in
numpy more (numpy's per-call cost at this size). Compiled on first use and cached on disk (``cache=True``).

Shapes: k pairs, F frames (an obstacle's slot is a frame at rest with J = 0), n joints, up to
MAX_FREE free directions per pair.
"""

from __future__ import annotations

import numba
import numpy as np

from taskstack._kernels import jacobi_diagonalise

#: Free witness directions a pair can have (two per side: a face on each).
MAX_FREE = 4
#: Relative threshold of the pseudo-inverse of GᵀPG (as numpy's pinv rcond).
RCOND = 1e-9
#: Shape kinds of the ``kind`` arrays.
SPHERE, CAPSULE, BOX, HULL = 0, 1, 2, 3


def warm_up() -> None:
    """Compile (first use) or load (disk cache) the kernels now, on tiny inputs."""
    k, n = 1, 1
    pair_derivatives(
        np.array([[0.0, 0.0, 1.0]]), np.zeros((k, 3)), np.array([[0.0, 0.0, 1.0]]), np.ones(k),
        np.zeros((k, 2), dtype=np.int64), np.zeros((k, 2), dtype=np.int64), np.zeros((k, 2, 3)),
        np.tile(np.eye(3), (k, 2, 1, 1)), np.zeros((k, 2, 3)), np.zeros((k, 2), dtype=np.int64),
        np.zeros((k, 2), dtype=np.int64), np.zeros((1, 3)), np.zeros(1), np.zeros((1, 3)),
        np.zeros((1, 6)), np.zeros((1, 6)), np.zeros((1, 6, n)), 1e-7, 1e-9, 1e-3,
    )  # fmt: skip
    smoothed_pairs(
        np.array([[0.0, 0.0, 1.0]]), np.zeros((k, 2), dtype=np.int64), np.zeros((2, 3)),
        np.array([[0, 1]]), np.ones((k, 2), dtype=np.int64), np.ones((k, 2)),
        np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 3.0]]]), np.tile(np.eye(3), (k, 2, 1, 1)),
        np.zeros((1, 3)), np.zeros((1, 6)), np.zeros((1, 6)), np.zeros((1, 6, n)), 1e-3, np.inf,
    )  # fmt: skip


@numba.njit(cache=True, nogil=True)
def pair_derivatives(
    normal: np.ndarray,
    a1: np.ndarray,
    a2: np.ndarray,
    rho: np.ndarray,
    slot: np.ndarray,
    kind: np.ndarray,
    shape_origin: np.ndarray,
    shape_rotation: np.ndarray,
    shape_size: np.ndarray,
    face_start: np.ndarray,
    face_count: np.ndarray,
    face_normals: np.ndarray,
    face_offsets: np.ndarray,
    origins: np.ndarray,
    twists: np.ndarray,
    drifts: np.ndarray,
    jacobians: np.ndarray,
    feature_tolerance: float,
    hull_tolerance: float,
    coplanar_angle: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """J_d (k, n), ḋ (k,) and the drift (k,) of core witnesses ``a1`` (on the first body) and
    ``a2`` (on the second), ``rho`` apart along ``normal`` (each (k, 3)).

    Per pair and side (k, 2): the frame ``slot`` it moves with, the shape ``kind`` (SPHERE,
    CAPSULE, BOX, HULL), its origin (3,) and axes (3, 3) in the world, ``shape_size`` (a capsule's
    segment length, a box's sides) and, for a hull, its faces ``face_start``, ``face_count`` in
    ``face_normals`` (F, 3) and ``face_offsets`` (F,) (``n·x + offset = 0`` in its frame). Frames:
    ``origins`` (S, 3), twists [v, ω] and drifts [γ_lin, γ_ang] (S, 6), Jacobians (S, 6, n)."""
    k, n = normal.shape[0], jacobians.shape[2]
    jac = np.zeros((k, n))
    rates = np.empty(k)
    out_drift = np.empty(k)
    omega = np.empty((2, 3))
    columns = np.empty((MAX_FREE, 3))
    column_side = np.empty(MAX_FREE, dtype=np.int64)
    for i in range(k):
        count = 0
        for s in range(2):
            core = a1[i] if s == 0 else a2[i]
            count = _free_directions(
                kind[i, s], core, shape_origin[i, s], shape_rotation[i, s], shape_size[i, s],
                face_normals, face_offsets, face_start[i, s], face_count[i, s],
                feature_tolerance, hull_tolerance, coplanar_angle, columns, column_side, count, s,
            )  # fmt: skip
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        r_dot = np.zeros(3)  # ṙ = v(a2) − v(a1)
        r_ddot = np.zeros(3)  # r̈ = γ(a2) − γ(a1)
        for s in range(2):
            f = slot[i, s]
            sign = -1.0 if s == 0 else 1.0
            for c in range(3):
                omega[s, c] = twists[f, 3 + c]
            velocity, acceleration = _point_row(
                a1[i] if s == 0 else a2[i], normal[i], sign, origins[f], twists[f], drifts[f],
                jacobians[f], jac[i],
            )  # fmt: skip
            for c in range(3):
                r_dot[c] += sign * velocity[c]
                r_ddot[c] += sign * acceleration[c]
        rate = nx * r_dot[0] + ny * r_dot[1] + nz * r_dot[2]
        drift = nx * r_ddot[0] + ny * r_ddot[1] + nz * r_ddot[2]
        if abs(rho[i]) > 1e-9:  # cores apart: the normal turns, the witnesses slide
            speed2 = r_dot[0] ** 2 + r_dot[1] ** 2 + r_dot[2] ** 2
            drift += (speed2 - rate * rate) / rho[i]
            m = count
            if m > 0:
                b = np.empty(m)
                along = np.empty(m)
                for j in range(m):
                    g = columns[j]
                    s = column_side[j]
                    # ġ = ω × g of the body it slides on
                    rx = omega[s, 1] * g[2] - omega[s, 2] * g[1]
                    ry = omega[s, 2] * g[0] - omega[s, 0] * g[2]
                    rz = omega[s, 0] * g[1] - omega[s, 1] * g[0]
                    b[j] = (rx * nx + ry * ny + rz * nz) + (
                        g[0] * r_dot[0] + g[1] * r_dot[1] + g[2] * r_dot[2]
                    ) / rho[i]
                    along[j] = g[0] * nx + g[1] * ny + g[2] * nz
                M = np.empty((m, m))  # Gᵀ P G, P = I − n nᵀ
                for p in range(m):
                    for q in range(m):
                        gp, gq = columns[p], columns[q]
                        M[p, q] = (
                            gp[0] * gq[0] + gp[1] * gq[1] + gp[2] * gq[2] - along[p] * along[q]
                        )
                drift -= rho[i] * _pinv_form(M, b)
        rates[i] = rate
        out_drift[i] = drift
    return jac, rates, out_drift


@numba.njit(cache=True, nogil=True)
def _free_directions(
    kind: int,
    core: np.ndarray,
    origin: np.ndarray,
    rotation: np.ndarray,
    size: np.ndarray,
    face_normals: np.ndarray,
    face_offsets: np.ndarray,
    start: int,
    faces: int,
    feature_tolerance: float,
    hull_tolerance: float,
    coplanar_angle: float,
    columns: np.ndarray,
    column_side: np.ndarray,
    count: int,
    side: int,
) -> int:
    """Append the world directions along which the core witness ``core`` slides on its shape to
    ``columns`` (from ``count``; ``column_side`` set to ``side``); return the new count. A
    capsule's axis inside its segment; a box's axes along which it is not at a face; a hull's
    face (two) or edge (one) directions, the null space of the normals of the faces through the
    point (within ``hull_tolerance`` of it, or 1.5 times the nearest face's gap), nearest first.
    Normals closer than ``coplanar_angle`` are one plane: an edge between faces that close is
    taken for a face, and the drift there is not exact (the witness leaves such an edge within
    microseconds; measured on the Panda's hulls: 2 of 17 000 pair states near contact)."""
    if kind == SPHERE:
        return count
    rel = core - origin
    if kind in (CAPSULE, BOX):
        for j in range(3 if kind == BOX else 1):
            axis = 2 if kind == CAPSULE else j
            along = (
                rotation[0, axis] * rel[0] + rotation[1, axis] * rel[1] + rotation[2, axis] * rel[2]
            )
            if abs(along) < 0.5 * size[j] - feature_tolerance:
                for c in range(3):
                    columns[count, c] = rotation[c, axis]
                column_side[count] = side
                count += 1
        return count
    local = np.empty(3)  # Rᵀ rel
    for c in range(3):
        local[c] = rotation[0, c] * rel[0] + rotation[1, c] * rel[1] + rotation[2, c] * rel[2]
    gaps = np.empty(faces)
    nearest = np.inf
    for f in range(faces):
        nf = face_normals[start + f]
        gaps[f] = abs(
            nf[0] * local[0] + nf[1] * local[1] + nf[2] * local[2] + face_offsets[start + f]
        )
        nearest = min(nearest, gaps[f])
    tolerance = max(hull_tolerance, 1.5 * nearest)
    # the faces through the point (a few of the hull's hundreds), sorted by gap, nearest first
    on = np.empty(faces, dtype=np.int64)
    m = 0
    for f in range(faces):
        if gaps[f] < tolerance:
            j = m
            while j > 0 and gaps[on[j - 1]] > gaps[f]:
                on[j] = on[j - 1]
                j -= 1
            on[j] = f
            m += 1
    n0 = face_normals[start + on[0]]
    edge = np.zeros(3)
    has_edge = False
    for r in range(1, m):
        nf = face_normals[start + on[r]]
        if not has_edge:
            cx = n0[1] * nf[2] - n0[2] * nf[1]
            cy = n0[2] * nf[0] - n0[0] * nf[2]
            cz = n0[0] * nf[1] - n0[1] * nf[0]
            length = np.sqrt(cx * cx + cy * cy + cz * cz)
            if length > coplanar_angle:
                edge[0], edge[1], edge[2] = cx / length, cy / length, cz / length
                has_edge = True
        elif abs(edge[0] * nf[0] + edge[1] * nf[1] + edge[2] * nf[2]) > coplanar_angle:
            return count  # a third plane: a vertex
    directions = np.empty((2, 3))
    if has_edge:
        directions[0] = edge
        m = 1
    else:  # a face: two unit tangents of n0
        basis = np.empty((3, 2))
        _tangents(n0, basis)
        for c in range(3):
            directions[0, c], directions[1, c] = basis[c, 0], basis[c, 1]
        m = 2
    for d in range(m):
        for c in range(3):  # world = R g
            columns[count, c] = (
                rotation[c, 0] * directions[d, 0]
                + rotation[c, 1] * directions[d, 1]
                + rotation[c, 2] * directions[d, 2]
            )
        column_side[count] = side
        count += 1
    return count


@numba.njit(cache=True, nogil=True)
def _pinv_form(M: np.ndarray, b: np.ndarray) -> float:
    """bᵀ M⁺ b for a small symmetric positive semi-definite M (M is overwritten): eigenvalues
    below RCOND times the largest count as zero."""
    m = M.shape[0]
    if m == 1:
        return b[0] * b[0] / M[0, 0] if M[0, 0] > 1e-12 else 0.0
    V = np.eye(m)
    jacobi_diagonalise(M, V)  # M's diagonal: the eigenvalues; V's columns: the eigenvectors
    largest = 0.0
    for p in range(m):
        largest = max(largest, M[p, p])
    total = 0.0
    for p in range(m):
        if M[p, p] > RCOND * largest and M[p, p] > 0.0:
            projection = 0.0
            for r in range(m):
                projection += V[r, p] * b[r]
            total += projection * projection / M[p, p]
    return total


# -- smoothed pairs -------------------------------------------------------------------------------
#: Newton iterations of the smoothed pair's normal, at most, and the tangential gap at which it
#: stops, m (the distance is then exact to its square over the curvature: far below 1e-15 m).
NEWTON_ITERATIONS, NEWTON_TOLERANCE = 60, 1e-14
#: A normal whose tangential gap is below this, m, with φ's Hessian negative definite there, is
#: taken; else the pair is started again from other normals (:func:`_candidate`), the best kept.
NEWTON_ACCEPT = 1e-9
#: Starting normals of that second try (:func:`_candidate`).
CANDIDATES = 14
#: Softmax exponents below this (relative to the largest) are left out: exp(−38) = 3e-17.
NEGLIGIBLE = -38.0


@numba.njit(cache=True, nogil=True)
def _smoothed_support(
    vertices: np.ndarray,
    start: int,
    count: int,
    radius: float,
    origin: np.ndarray,
    rotation: np.ndarray,
    direction: np.ndarray,
    eps: float,
    weights: np.ndarray,
    point: np.ndarray,
    curvature: np.ndarray,
) -> float:
    """The support function h(u) of a smoothed shape in the unit world ``direction`` u; writes
    its support point (3,) to ``point`` and its radius-of-curvature tensor (3, 3) to
    ``curvature`` (to be restricted to the plane ⊥ u).

    The shape's core vertices v_i (local, ``vertices[start:start + count]``) swept by ``radius``
    r: ``h(u) = ε log Σ exp(uᵀv_i / ε) + r`` for unit u (world: v_i → R v_i + o), extended
    positively homogeneously. With σ = softmax(uᵀv/ε), m = Σ σ_i v_i, C = Cov_σ(v) and
    H = −Σ σ log σ: point = m + (εH + r) u, curvature = C/ε + (εH + r) I (positive definite on
    the tangent plane: the smoothed body is strictly convex; it contains the shape and lies
    within ε log(count) of it)."""
    lx = (
        rotation[0, 0] * direction[0]
        + rotation[1, 0] * direction[1]
        + rotation[2, 0] * direction[2]
    )
    ly = (
        rotation[0, 1] * direction[0]
        + rotation[1, 1] * direction[1]
        + rotation[2, 1] * direction[2]
    )
    lz = (
        rotation[0, 2] * direction[0]
        + rotation[1, 2] * direction[1]
        + rotation[2, 2] * direction[2]
    )
    top = -np.inf
    for i in range(count):
        v = vertices[start + i]
        weights[i] = (lx * v[0] + ly * v[1] + lz * v[2]) / eps
        top = max(top, weights[i])
    total = 0.0
    mean = np.zeros(3)
    expected = 0.0  # Σ w (z − top)
    for i in range(count):
        z = weights[i] - top
        if z < NEGLIGIBLE:  # a weight below round-off of the top one's
            weights[i] = 0.0
            continue
        w = np.exp(z)
        weights[i] = w
        total += w
        expected += w * z
        v = vertices[start + i]
        for c in range(3):
            mean[c] += w * v[c]
    for c in range(3):
        mean[c] /= total
    entropy = np.log(total) - expected / total
    cov = np.zeros((3, 3))
    for i in range(count):
        if weights[i] == 0.0:
            continue
        w = weights[i] / total
        v = vertices[start + i]
        dx, dy, dz = v[0] - mean[0], v[1] - mean[1], v[2] - mean[2]
        cov[0, 0] += w * dx * dx
        cov[0, 1] += w * dx * dy
        cov[0, 2] += w * dx * dz
        cov[1, 1] += w * dy * dy
        cov[1, 2] += w * dy * dz
        cov[2, 2] += w * dz * dz
    cov[1, 0], cov[2, 0], cov[2, 1] = cov[0, 1], cov[0, 2], cov[1, 2]
    swept = eps * entropy + radius
    for r in range(3):
        point[r] = origin[r] + swept * direction[r]
        for c in range(3):
            point[r] += rotation[r, c] * mean[c]
    for r in range(3):  # R C Rᵀ / ε + swept I
        for c in range(3):
            total_rc = 0.0
            for p in range(3):
                for s in range(3):
                    total_rc += rotation[r, p] * cov[p, s] * rotation[c, s]
            curvature[r, c] = total_rc / eps + (swept if r == c else 0.0)
    shift = direction[0] * origin[0] + direction[1] * origin[1] + direction[2] * origin[2]
    return eps * (top + np.log(total)) + radius + shift


@numba.njit(cache=True, nogil=True)
def _tangents(n: np.ndarray, basis: np.ndarray) -> None:
    """Two unit vectors ⊥ the unit n and each other, as the columns of ``basis`` (3, 2)."""
    hx, hy, hz = (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0)
    ux, uy, uz = n[1] * hz - n[2] * hy, n[2] * hx - n[0] * hz, n[0] * hy - n[1] * hx
    length = np.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / length, uy / length, uz / length
    basis[0, 0], basis[1, 0], basis[2, 0] = ux, uy, uz
    basis[0, 1] = n[1] * uz - n[2] * uy
    basis[1, 1] = n[2] * ux - n[0] * uz
    basis[2, 1] = n[0] * uy - n[1] * ux


@numba.njit(cache=True, nogil=True)
def _tangent_form(basis: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Tᵀ K T (2, 2) for the tangent basis T (3, 2)."""
    out = np.zeros((2, 2))
    for p in range(2):
        for q in range(2):
            for r in range(3):
                for c in range(3):
                    out[p, q] += basis[r, p] * K[r, c] * basis[c, q]
    return out


@numba.njit(cache=True, nogil=True)
def _solve2(M: np.ndarray, b0: float, b1: float) -> tuple[float, float, bool]:
    """M⁻¹ b for a symmetric 2 × 2 M; False (and zeros) unless M is positive definite."""
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    scale = max(abs(M[0, 0]), abs(M[1, 1]), 1e-300)
    if not (M[0, 0] > 0.0 and det > 1e-12 * scale * scale):  # NaN: not definite
        return 0.0, 0.0, False
    return (M[1, 1] * b0 - M[0, 1] * b1) / det, (M[0, 0] * b1 - M[1, 0] * b0) / det, True


@numba.njit(cache=True, nogil=True)
def _smoothed_distance(
    i: int,
    n: np.ndarray,
    vertices: np.ndarray,
    vertex_start: np.ndarray,
    vertex_count: np.ndarray,
    radius: np.ndarray,
    shape_origin: np.ndarray,
    shape_rotation: np.ndarray,
    eps: float,
    weights: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    KA: np.ndarray,
    KB: np.ndarray,
) -> float:
    """φ(n) = −h_A(n) − h_B(−n) of pair i; its support points to ``a``, ``b`` and their
    curvature tensors to ``KA``, ``KB``."""
    minus = np.empty(3)
    for c in range(3):
        minus[c] = -n[c]
    hA = _smoothed_support(
        vertices, vertex_start[i, 0], vertex_count[i, 0], radius[i, 0], shape_origin[i, 0],
        shape_rotation[i, 0], n, eps, weights, a, KA,
    )  # fmt: skip
    hB = _smoothed_support(
        vertices, vertex_start[i, 1], vertex_count[i, 1], radius[i, 1], shape_origin[i, 1],
        shape_rotation[i, 1], minus, eps, weights, b, KB,
    )  # fmt: skip
    return -hA - hB


@numba.njit(cache=True, nogil=True)
def smoothed_pairs(
    normal: np.ndarray,
    slot: np.ndarray,
    vertices: np.ndarray,
    vertex_start: np.ndarray,
    vertex_count: np.ndarray,
    radius: np.ndarray,
    shape_origin: np.ndarray,
    shape_rotation: np.ndarray,
    origins: np.ndarray,
    twists: np.ndarray,
    drifts: np.ndarray,
    jacobians: np.ndarray,
    eps: float,
    cutoff: float,
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]:
    """Whether each pair is within ``cutoff`` (k,), and its distance (k,), witnesses a on the
    first body and b on the second (k, 3), normal (k, 3), J_d (k, n), ḋ (k,) and drift (k,): k
    pairs of smoothed shapes (the derivation is in :mod:`taskstack.collision.distance`).

    Per pair and side (k, 2): frame ``slot``, core vertices ``vertex_start``/``vertex_count``
    into ``vertices`` (V, 3, local), sweeping ``radius``, the shape's world origin (3,) and axes
    (3, 3). ``normal`` (k, 3): the unit normals to start from (coal's, of the exact shapes).
    The normal maximises ``φ(n) = −h_A(n) − h_B(−n)`` on the unit sphere (Newton's method, the
    step halved until φ does not decrease); then ``d = φ(n)`` and ``b − a = d n``. A pair whose
    φ at the starting normal exceeds ``cutoff`` is farther (d ≥ φ(n) for every n) and left there:
    False, its other outputs unset."""
    k, dof = normal.shape[0], jacobians.shape[2]
    largest = 1
    for i in range(k):
        largest = max(largest, vertex_count[i, 0], vertex_count[i, 1])
    weights = np.empty(largest)
    distance = np.empty(k)
    out_a, out_b, out_n = np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 3))
    jac, rates, out_drift = np.zeros((k, dof)), np.empty(k), np.empty(k)
    within = np.zeros(k, dtype=np.bool_)
    a, b, KA, KB = np.empty(3), np.empty(3), np.empty((3, 3)), np.empty((3, 3))
    n, basis = np.empty(3), np.empty((3, 2))
    work = (np.empty(3), np.empty(3), np.empty(3), np.empty((3, 3)), np.empty((3, 3)))
    other_n, other_a, other_b = np.empty(3), np.empty(3), np.empty(3)
    other_KA, other_KB = np.empty((3, 3)), np.empty((3, 3))
    for i in range(k):
        for c in range(3):
            n[c] = normal[i, c]
        phi = _smoothed_distance(
            i, n, vertices, vertex_start, vertex_count, radius, shape_origin, shape_rotation, eps,
            weights, a, b, KA, KB,
        )  # fmt: skip
        if not phi <= cutoff:  # farther (or not a number: the exact pair's distance is logged)
            continue
        within[i] = True
        phi, good = _newton(
            i, n, phi, a, b, KA, KB, vertices, vertex_start, vertex_count, radius, shape_origin,
            shape_rotation, eps, weights, work,
        )  # fmt: skip
        if not good:  # a saddle (coal gave no normal: cores that meet) or no convergence
            for candidate in range(CANDIDATES):
                _candidate(i, candidate, shape_rotation, other_n)
                value = _smoothed_distance(
                    i, other_n, vertices, vertex_start, vertex_count, radius, shape_origin,
                    shape_rotation, eps, weights, other_a, other_b, other_KA, other_KB,
                )  # fmt: skip
                value, fine = _newton(
                    i, other_n, value, other_a, other_b, other_KA, other_KB, vertices,
                    vertex_start, vertex_count, radius, shape_origin, shape_rotation, eps,
                    weights, work,
                )  # fmt: skip
                if fine and (not good or value > phi):
                    phi, good = value, True
                    n[:], a[:], b[:] = other_n, other_a, other_b
                    KA[:, :], KB[:, :] = other_KA, other_KB
        distance[i] = phi
        for c in range(3):
            out_n[i, c], out_a[i, c], out_b[i, c] = n[c], a[c], b[c]
        # J_d, ḋ and the terms of the drift, side by side (A: sign −1, B: +1)
        _tangents(n, basis)
        rate = 0.0
        drift = 0.0
        gap_rate = np.zeros(3)  # ṙ − K_B (n × ω_B) − K_A (n × ω_A), projected below
        for s in range(2):
            f = slot[i, s]
            sign = -1.0 if s == 0 else 1.0
            point = a if s == 0 else b
            K = KA if s == 0 else KB
            velocity, acceleration = _point_row(
                point, n, sign, origins[f], twists[f], drifts[f], jacobians[f], jac[i]
            )
            wx, wy, wz = twists[f, 3], twists[f, 4], twists[f, 5]
            turn = np.array([n[1] * wz - n[2] * wy, n[2] * wx - n[0] * wz, n[0] * wy - n[1] * wx])
            bent = K @ turn
            for c in range(3):
                rate += sign * n[c] * velocity[c]
                drift += sign * n[c] * acceleration[c] - turn[c] * bent[c]
                gap_rate[c] += sign * velocity[c] - bent[c]
        M = _tangent_form(basis, KA) + _tangent_form(basis, KB)
        M[0, 0] += distance[i]
        M[1, 1] += distance[i]
        g0 = basis[0, 0] * gap_rate[0] + basis[1, 0] * gap_rate[1] + basis[2, 0] * gap_rate[2]
        g1 = basis[0, 1] * gap_rate[0] + basis[1, 1] * gap_rate[1] + basis[2, 1] * gap_rate[2]
        s0, s1, definite = _solve2(M, g0, g1)
        if definite:  # the normal's turning (singular only where two vertices meet)
            drift += g0 * s0 + g1 * s1
        rates[i] = rate
        out_drift[i] = drift
    return within, distance, out_a, out_b, out_n, jac, rates, out_drift


@numba.njit(cache=True, nogil=True)
def _newton(
    i: int,
    n: np.ndarray,
    phi: float,
    a: np.ndarray,
    b: np.ndarray,
    KA: np.ndarray,
    KB: np.ndarray,
    vertices: np.ndarray,
    vertex_start: np.ndarray,
    vertex_count: np.ndarray,
    radius: np.ndarray,
    shape_origin: np.ndarray,
    shape_rotation: np.ndarray,
    eps: float,
    weights: np.ndarray,
    work: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[float, bool]:
    """Newton's method for the normal of pair i from ``n`` (φ(n) = ``phi``, its support points
    and tensors in ``a``, ``b``, ``KA``, ``KB``; all updated in place): the step halved until φ
    does not decrease. Returns φ and whether n is a maximum (gradient below NEWTON_ACCEPT, the
    Hessian negative definite)."""
    trial, ta, tb, TKA, TKB = work
    basis = np.empty((3, 2))
    for _ in range(NEWTON_ITERATIONS):
        _tangents(n, basis)
        g0 = g1 = 0.0  # Tᵀ(b − a): the tangential gap, the gradient of φ on the sphere
        for c in range(3):
            g0 += basis[c, 0] * (b[c] - a[c])
            g1 += basis[c, 1] * (b[c] - a[c])
        if np.sqrt(g0 * g0 + g1 * g1) < NEWTON_TOLERANCE:
            break
        M = _tangent_form(basis, KA) + _tangent_form(basis, KB)
        M[0, 0] += phi
        M[1, 1] += phi
        s0, s1, definite = _solve2(M, g0, g1)
        if not definite:  # a gradient step the size of the gap over the largest radius
            scale = max(M[0, 0], M[1, 1], abs(phi), 1e-6)
            s0, s1 = g0 / scale, g1 / scale
        step = 1.0
        accepted = False
        value = phi
        while step > 1e-12:
            for c in range(3):
                trial[c] = n[c] + step * (basis[c, 0] * s0 + basis[c, 1] * s1)
            length = np.sqrt(trial[0] ** 2 + trial[1] ** 2 + trial[2] ** 2)
            for c in range(3):
                trial[c] /= length
            value = _smoothed_distance(
                i, trial, vertices, vertex_start, vertex_count, radius, shape_origin,
                shape_rotation, eps, weights, ta, tb, TKA, TKB,
            )  # fmt: skip
            if value >= phi - 1e-15 * (1.0 + abs(phi)):
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        phi = value
        for c in range(3):
            n[c], a[c], b[c] = trial[c], ta[c], tb[c]
            for r in range(3):
                KA[c, r], KB[c, r] = TKA[c, r], TKB[c, r]
    _tangents(n, basis)  # where it stopped: the gap, and whether φ is a maximum there
    g0 = g1 = 0.0
    for c in range(3):
        g0 += basis[c, 0] * (b[c] - a[c])
        g1 += basis[c, 1] * (b[c] - a[c])
    M = _tangent_form(basis, KA) + _tangent_form(basis, KB)
    M[0, 0] += phi
    M[1, 1] += phi
    _, _, definite = _solve2(M, 0.0, 0.0)
    return phi, bool(definite and np.sqrt(g0 * g0 + g1 * g1) < NEWTON_ACCEPT)


@numba.njit(cache=True, nogil=True)
def _candidate(i: int, k: int, shape_rotation: np.ndarray, out: np.ndarray) -> None:
    """Starting normal k of pair i into ``out``: ± each axis of either shape (k < 12), then ± the
    cross product of their z axes (a capsule's axis: where two cores cross, the normal is it)."""
    if k < 12:
        side, axis, sign = k // 6, (k % 6) // 2, 1.0 if k % 2 == 0 else -1.0
        for c in range(3):
            out[c] = sign * shape_rotation[i, side, c, axis]
        return
    za, zb = shape_rotation[i, 0, :, 2], shape_rotation[i, 1, :, 2]
    cx = za[1] * zb[2] - za[2] * zb[1]
    cy = za[2] * zb[0] - za[0] * zb[2]
    cz = za[0] * zb[1] - za[1] * zb[0]
    length = np.sqrt(cx * cx + cy * cy + cz * cz)
    if length < 1e-9:  # parallel axes: the first shape's x, ⊥ them
        cx, cy, cz = (
            shape_rotation[i, 0, 0, 0],
            shape_rotation[i, 0, 1, 0],
            shape_rotation[i, 0, 2, 0],
        )
        length = 1.0
    sign = 1.0 if k == 12 else -1.0
    out[0], out[1], out[2] = sign * cx / length, sign * cy / length, sign * cz / length


@numba.njit(cache=True, nogil=True)
def _point_row(
    point: np.ndarray,
    n: np.ndarray,
    sign: float,
    origin: np.ndarray,
    twist: np.ndarray,
    frame_drift: np.ndarray,
    jacobian: np.ndarray,
    row: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Add ``sign · nᵀ J(point)`` to ``row`` (n,) for a point moving with the frame at
    ``origin`` (its twist [v, ω], drift [γ_lin, γ_ang], Jacobian (6, n)); return the point's
    velocity and its acceleration at q̈ = 0 (3,) each."""
    ox, oy, oz = point[0] - origin[0], point[1] - origin[1], point[2] - origin[2]
    nx, ny, nz = n[0], n[1], n[2]
    cx, cy, cz = oy * nz - oz * ny, oz * nx - ox * nz, ox * ny - oy * nx  # offset × n
    for j in range(row.shape[0]):
        row[j] += sign * (
            nx * jacobian[0, j] + ny * jacobian[1, j] + nz * jacobian[2, j]
            + cx * jacobian[3, j] + cy * jacobian[4, j] + cz * jacobian[5, j]
        )  # fmt: skip
    wx, wy, wz = twist[3], twist[4], twist[5]
    px, py, pz = wy * oz - wz * oy, wz * ox - wx * oz, wx * oy - wy * ox  # ω × offset
    gx, gy, gz = frame_drift[3], frame_drift[4], frame_drift[5]
    velocity = np.array([twist[0] + px, twist[1] + py, twist[2] + pz])
    acceleration = np.array([
        frame_drift[0] + gy * oz - gz * oy + wy * pz - wz * py,
        frame_drift[1] + gz * ox - gx * oz + wz * px - wx * pz,
        frame_drift[2] + gx * oy - gy * ox + wx * py - wy * px,
    ])  # fmt: skip
    return velocity, acceleration
