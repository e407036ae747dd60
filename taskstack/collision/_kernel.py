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

__all__ = ["BOX", "CAPSULE", "HULL", "MAX_FREE", "SPHERE", "pair_derivatives", "warm_up"]

#: Free witness directions a pair can have (two per side: a face on each).
MAX_FREE = 4
#: Relative threshold of the pseudo-inverse of GᵀPG (as numpy's pinv rcond).
RCOND = 1e-9
#: Shape kinds of the ``kind`` arrays.
SPHERE, CAPSULE, BOX, HULL = 0, 1, 2, 3


def warm_up() -> None:
    """Compile (first use) or load (disk cache) the kernel now, on tiny inputs."""
    k, n = 1, 1
    pair_derivatives(
        np.array([[0.0, 0.0, 1.0]]), np.zeros((k, 3)), np.array([[0.0, 0.0, 1.0]]), np.ones(k),
        np.zeros((k, 2), dtype=np.int64), np.zeros((k, 2), dtype=np.int64), np.zeros((k, 2, 3)),
        np.tile(np.eye(3), (k, 2, 1, 1)), np.zeros((k, 2, 3)), np.zeros((k, 2), dtype=np.int64),
        np.zeros((k, 2), dtype=np.int64), np.zeros((1, 3)), np.zeros(1), np.zeros((1, 3)),
        np.zeros((1, 6)), np.zeros((1, 6)), np.zeros((1, 6, n)), 1e-7, 1e-9, 1e-3,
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
    offset = np.empty((2, 3))
    velocity = np.empty((2, 3))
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
                offset[s, c] = (a1[i, c] if s == 0 else a2[i, c]) - origins[f, c]
                omega[s, c] = twists[f, 3 + c]
            ox, oy, oz = offset[s, 0], offset[s, 1], offset[s, 2]
            wx, wy, wz = omega[s, 0], omega[s, 1], omega[s, 2]
            # the row nᵀ J(a) = nᵀ J_lin + (offset × n)ᵀ J_ang
            cx, cy, cz = oy * nz - oz * ny, oz * nx - ox * nz, ox * ny - oy * nx
            for j in range(n):
                jac[i, j] += sign * (
                    nx * jacobians[f, 0, j] + ny * jacobians[f, 1, j] + nz * jacobians[f, 2, j]
                    + cx * jacobians[f, 3, j] + cy * jacobians[f, 4, j] + cz * jacobians[f, 5, j]
                )  # fmt: skip
            # v(a) = v + ω × offset; γ(a) = γ_lin + γ_ang × offset + ω × (ω × offset)
            vx = twists[f, 0] + wy * oz - wz * oy
            vy = twists[f, 1] + wz * ox - wx * oz
            vz = twists[f, 2] + wx * oy - wy * ox
            velocity[s, 0], velocity[s, 1], velocity[s, 2] = vx, vy, vz
            gx, gy, gz = drifts[f, 3], drifts[f, 4], drifts[f, 5]
            px, py, pz = wy * oz - wz * oy, wz * ox - wx * oz, wx * oy - wy * ox  # ω × offset
            ax = drifts[f, 0] + gy * oz - gz * oy + wy * pz - wz * py
            ay = drifts[f, 1] + gz * ox - gx * oz + wz * px - wx * pz
            az = drifts[f, 2] + gx * oy - gy * ox + wx * py - wy * px
            r_dot[0] += sign * vx
            r_dot[1] += sign * vy
            r_dot[2] += sign * vz
            r_ddot[0] += sign * ax
            r_ddot[1] += sign * ay
            r_ddot[2] += sign * az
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
        hx, hy, hz = (1.0, 0.0, 0.0) if abs(n0[0]) < 0.9 else (0.0, 1.0, 0.0)
        ux, uy, uz = n0[1] * hz - n0[2] * hy, n0[2] * hx - n0[0] * hz, n0[0] * hy - n0[1] * hx
        length = np.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / length, uy / length, uz / length
        directions[0, 0], directions[0, 1], directions[0, 2] = ux, uy, uz
        directions[1, 0] = n0[1] * uz - n0[2] * uy
        directions[1, 1] = n0[2] * ux - n0[0] * uz
        directions[1, 2] = n0[0] * uy - n0[1] * ux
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
