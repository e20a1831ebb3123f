"""msa's solve compiled (numba): the objective and the trust-region Newton, one env at a time.

The same problem and the same iteration as ``policies.multistep`` (``Objective.evaluate`` and
``minimise``, its reference form, which tests compare this against), written as loops over one
env's nodes with scalar 3 x 3 algebra (a few small workspaces per call, no array per node) and
no Python between iterations. A batch is a loop over its envs, so a batched decision is the
single decisions' arithmetic, bit for bit. Compiled on first use (about 20-30 s here) and cached
on disk beside this file (``cache=True``), so later processes load it; one thread.

Both problems: the 3-state filter's (a stationary point: the rendezvous) and the 6-state
[X; V] filter's (a moving point: the moving target).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit as _njit
from numpy.typing import NDArray

Array = NDArray[np.float64]


def njit(function: Any) -> Any:
    """numba's ``njit``, cached on disk, with numpy's float semantics (a division by 0 gives
    inf or NaN, as in the reference form, not an exception)."""
    return _njit(cache=True, error_model="numpy")(function)


def njit_inline(function: Any) -> Any:
    """``njit`` for a small helper, inlined where it is called."""
    return _njit(cache=True, error_model="numpy", inline="always")(function)


# the 6 entries of a symmetric 3 x 3 (COV_INDEX): 00 11 22 01 02 12
_PI = (0, 1, 2, 0, 0, 1)
_PJ = (0, 1, 2, 1, 2, 2)

PARAMETERS = (
    "a_max", "sx", "sv", "sigma2", "depth_lo", "depth_span", "tan_fov", "bound_penalty",
    "gate_fov",
)  # fmt: skip
"""The objective's scalars, in the order of its ``par`` array: a_max [ft/s^2], the terminal
weights sx, sv, sigma^2 (the image noise's variance), the depth gate's lower end and span [ft],
tan(FOV) (< 0: no field of view), ``BOUND_PENALTY`` and ``GATE_FOV``."""


@njit_inline
def _smoothstep(x: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """(s, ds/dx) of s = 3x^2 - 2x^3 on [0, 1], 0 below, 1 above."""
    if x < 0.0:
        x = 0.0
    elif x > 1.0:
        x = 1.0
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)


@njit
def _objective(
    theta: Array,  # (3, nb) [ft/s^2]
    grad: Array,  # (3, nb) out
    rf: Array,  # (3, K + 1) free rollout r [ft]
    af: Array,  # (3, K) free a [ft/s^2]
    vf: Array,  # (3,) free v(t_f) [ft/s]
    y0: Array,  # (6,) Y_0 [1/ft^2]; the 6-state's (21,): Y_XX 6, Y_XV 9 row-major, Y_VV 6
    Lc: Array,  # (3, 3, K) L_c by row, entry and node (unused without has_lc)
    has_lc: bool,
    rg: Array,  # (K + 1, nb)
    ag: Array,  # (K, nb)
    vg: Array,  # (nb,)
    d: Array,  # (K,) [s]
    beta: Array,  # (K,)
    mask: Array,  # (3,)
    par: Array,  # PARAMETERS' values
    six: bool,  # the 6-state [X; V] problem (a moving point)
    tau: Array,  # (K,) the time from now to the nodes [s] (the 6-state's)
    beta_pv: Array,  # (K,) (the 6-state's)
    beta_vv: Array,  # (K,) (the 6-state's)
    work: Array,  # (K, WORK_COLUMNS) workspace
    gradient: bool,
) -> float:  # pragma: no cover - compiled
    """J(theta); with ``gradient``, dJ/dtheta into ``grad`` (``Objective.evaluate``)."""
    a_max, sx, sv, sigma2 = par[0], par[1], par[2], par[3]
    depth_lo, depth_span, tan_fov, rho_b, fov_in = par[4], par[5], par[6], par[7], par[8]
    nb = theta.shape[1]
    K = d.shape[0]
    cost = 0.0
    if gradient:
        for i in range(3):
            for b in range(nb):
                grad[i, b] = 0.0
    # control and the soft bound (eq. 7)
    for j in range(K):
        for i in range(3):
            a = af[i, j]
            for b in range(nb):
                a += theta[i, b] * ag[j, b]
            ex = abs(a) - a_max
            if ex < 0.0:
                ex = 0.0
            cost += 0.5 * d[j] * (a * a + rho_b * ex * ex)
            if gradient:
                sgn = 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)
                f = d[j] * (a + rho_b * ex * sgn)
                for b in range(nb):
                    grad[i, b] += f * ag[j, b]
    # J* at t_f (eq. 33)
    for i in range(3):
        re = rf[i, K]
        ve = vf[i]
        for b in range(nb):
            re += theta[i, b] * rg[K, b]
            ve += theta[i, b] * vg[b]
        cost += 0.5 * (sx * re * re + sv * ve * ve)
        if gradient:
            for b in range(nb):
                grad[i, b] += sx * re * rg[K, b] + sv * ve * vg[b]
    # the predicted information at the nodes 1..K: dY_n (its 6 entries) into work[:, 0:6];
    # the node's geometry for the gradient pass into work[:, 27:40]: c_0 [ft], the gate and
    # its derivatives, h_1, h_2 and the measurement rows m (2, 3)
    x = np.empty(3)
    c = np.empty(3)
    m = np.empty((2, 3))
    for k in range(K):
        _node(theta, rf, rg, Lc, has_lc, k, x, c)
        gate, dgate0, dg1, dg2, h1, h2 = _gate(c, depth_lo, depth_span, tan_fov, fov_in)
        _rows(Lc, has_lc, k, h1, h2, m)
        if gradient:
            work[k, 27], work[k, 28], work[k, 29] = c[0], gate, dgate0
            work[k, 30], work[k, 31], work[k, 32], work[k, 33] = dg1, dg2, h1, h2
            work[k, 34], work[k, 35], work[k, 36] = m[0, 0], m[0, 1], m[0, 2]
            work[k, 37], work[k, 38], work[k, 39] = m[1, 0], m[1, 1], m[1, 2]
        s = gate / sigma2
        work[k, 0] = s * (m[0, 0] * m[0, 0] + m[1, 0] * m[1, 0])
        work[k, 1] = s * (m[0, 1] * m[0, 1] + m[1, 1] * m[1, 1])
        work[k, 2] = s * (m[0, 2] * m[0, 2] + m[1, 2] * m[1, 2])
        work[k, 3] = s * (m[0, 0] * m[0, 1] + m[1, 0] * m[1, 1])
        work[k, 4] = s * (m[0, 0] * m[0, 2] + m[1, 0] * m[1, 2])
        work[k, 5] = s * (m[0, 1] * m[0, 2] + m[1, 1] * m[1, 2])
    # its cost term, and dJ/d(dY_n) into work[:, 0:6] with the gradient
    if six:
        cost += _information6(y0, tau, beta, beta_pv, beta_vv, mask, work, gradient)
    else:
        cost += _information3(y0, beta, mask, work, gradient)
    if not gradient:
        return cost
    dc = np.empty(3)
    q = np.empty(2)
    for k in range(K):
        c0, gate, dgate0 = work[k, 27], work[k, 28], work[k, 29]
        dg1, dg2, h1, h2 = work[k, 30], work[k, 31], work[k, 32], work[k, 33]
        s = gate / sigma2
        g00, g11, g22 = work[k, 0], work[k, 1], work[k, 2]
        g01, g02, g12 = work[k, 3], work[k, 4], work[k, 5]
        quad = 0.0
        for r in range(2):
            m0, m1, m2 = work[k, 34 + 3 * r], work[k, 35 + 3 * r], work[k, 36 + 3 * r]
            gm0 = g00 * m0 + g01 * m1 + g02 * m2
            gm1 = g01 * m0 + g11 * m1 + g12 * m2
            gm2 = g02 * m0 + g12 * m1 + g22 * m2
            quad += m0 * gm0 + m1 * gm1 + m2 * gm2  # tr(G S)
            if has_lc:
                q[r] = gm0 * Lc[0, 0, k] + gm1 * Lc[0, 1, k] + gm2 * Lc[0, 2, k]
            else:
                q[r] = gm0
        dh1 = -2.0 * s * q[0]  # dJ/dh_k
        dh2 = -2.0 * s * q[1]
        dquad = quad / sigma2  # dJ/dgate
        depth = c0 if c0 > depth_lo else depth_lo
        inv_depth = 1.0 / depth
        dc[1] = dh1 * inv_depth + dquad * dg1
        dc[2] = dh2 * inv_depth + dquad * dg2
        dc[0] = -(dh1 * h1 + dh2 * h2) * inv_depth if c0 > depth_lo else 0.0
        dc[0] += dquad * dgate0
        for i in range(3):
            if has_lc:  # dJ/dx = L^T dJ/dc
                dxi = Lc[0, i, k] * dc[0] + Lc[1, i, k] * dc[1] + Lc[2, i, k] * dc[2]
            else:
                dxi = dc[i]
            for b in range(nb):
                grad[i, b] += dxi * rg[k + 1, b]
    for i in range(3):
        for b in range(nb):
            grad[i, b] *= mask[i]
    return cost


@njit_inline
def _sym_inverse(a: Array, out: Array) -> None:  # pragma: no cover - compiled
    """The inverse of the symmetric 3 x 3 with the 6 entries ``a`` into ``out`` by the
    adjugate (``linalg3.sym3_inverse``: where det <= 0 the adjugate itself)."""
    a00, a11, a22, a01, a02, a12 = a[0], a[1], a[2], a[3], a[4], a[5]
    c00 = a11 * a22 - a12 * a12
    c11 = a00 * a22 - a02 * a02
    c22 = a00 * a11 - a01 * a01
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c12 = a01 * a02 - a00 * a12
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not det > 0.0:
        det = 1.0
    out[0], out[1], out[2] = c00 / det, c11 / det, c22 / det
    out[3], out[4], out[5] = c01 / det, c02 / det, c12 / det


@njit
def inverse3_rows(y: Array) -> Array:  # pragma: no cover - compiled
    """The inverses of symmetric 3 x 3, one per row of ``y`` ``(B, 6)`` (their 6 entries,
    ``COV_INDEX``), the same layout (``linalg3.sym3_inverse``'s arithmetic)."""
    out = np.empty_like(y)
    for b in range(y.shape[0]):
        _sym_inverse(y[b], out[b])
    return out


@njit_inline
def _full(a: Array, out: Array) -> None:  # pragma: no cover - compiled
    """The symmetric 3 x 3 of the 6 entries ``a`` into ``out`` (3, 3)."""
    for e in range(6):
        out[_PI[e], _PJ[e]] = a[e]
        out[_PJ[e], _PI[e]] = a[e]


@njit
def _information3(
    y0: Array, beta: Array, mask: Array, work: Array, gradient: bool
) -> float:  # pragma: no cover - compiled
    """sum_n beta_n tr[E P_n], P_n = (Y_0 + sum_{m <= n} dY_m)^-1, for dY_n in
    ``work[n, 0:6]``; with ``gradient``, G_n = dJ/d(dY_n) = -sum_{m >= n} beta_m P_m E P_m
    into ``work[n, 0:6]`` (``Objective.evaluate``)."""
    K = beta.shape[0]
    y = y0[:6].copy()
    cost = 0.0
    for k in range(K):
        for e in range(6):
            y[e] += work[k, e]
        _sym_inverse(y, work[k, 6:12])
        cost += beta[k] * (mask[0] * work[k, 6] + mask[1] * work[k, 7] + mask[2] * work[k, 8])
    if not gradient:
        return cost
    e0, e1, e2 = mask[0], mask[1], mask[2]
    g00 = g11 = g22 = g01 = g02 = g12 = 0.0
    for k in range(K - 1, -1, -1):  # from the last node back
        p00, p11, p22 = work[k, 6], work[k, 7], work[k, 8]
        p01, p02, p12 = work[k, 9], work[k, 10], work[k, 11]
        bk = beta[k]
        # (P E P)_ij = sum_l P_il e_l P_lj
        g00 -= bk * (e0 * p00 * p00 + e1 * p01 * p01 + e2 * p02 * p02)
        g11 -= bk * (e0 * p01 * p01 + e1 * p11 * p11 + e2 * p12 * p12)
        g22 -= bk * (e0 * p02 * p02 + e1 * p12 * p12 + e2 * p22 * p22)
        g01 -= bk * (e0 * p00 * p01 + e1 * p01 * p11 + e2 * p02 * p12)
        g02 -= bk * (e0 * p00 * p02 + e1 * p01 * p12 + e2 * p02 * p22)
        g12 -= bk * (e0 * p01 * p02 + e1 * p11 * p12 + e2 * p12 * p22)
        work[k, 0], work[k, 1], work[k, 2] = g00, g11, g22
        work[k, 3], work[k, 4], work[k, 5] = g01, g02, g12
    return cost


@njit
def _information6(
    y0: Array,
    tau: Array,
    b1: Array,
    b2: Array,
    b3: Array,
    mask: Array,
    work: Array,
    gradient: bool,
) -> float:  # pragma: no cover - compiled
    """The 6-state information term (``Objective._information6``): sum_n tr[B_n P0_n] with
    P0_n = Y0_n^-1 by blocks, Y0_n = Y_0 + sum_{m <= n} [I; tau_m I] S_m [I, tau_m I], S_n in
    ``work[n, 0:6]``; with ``gradient``, dJ/dS_m = [I, tau_m I] (sum_{n >= m} -P0_n B_n P0_n)
    [I; tau_m I] into ``work[m, 0:6]``."""
    K = tau.shape[0]
    A6 = y0[0:6].copy()  # Y_XX
    Bf = np.empty((3, 3))  # Y_XV
    for i in range(3):
        for j in range(3):
            Bf[i, j] = y0[6 + 3 * i + j]
    C6 = y0[15:21].copy()  # Y_VV
    Ai6 = np.empty(6)
    Ai = np.empty((3, 3))
    F = np.empty((3, 3))
    S6 = np.empty(6)
    Z6 = np.empty(6)
    Z = np.empty((3, 3))
    Y = np.empty((3, 3))
    X6 = np.empty(6)
    cost = 0.0
    for k in range(K):
        t = tau[k]
        for e in range(6):
            inc = work[k, e]
            A6[e] += inc
            C6[e] += t * t * inc
            i, j = _PI[e], _PJ[e]
            Bf[i, j] += t * inc
            if i != j:
                Bf[j, i] += t * inc
        _sym_inverse(A6, Ai6)  # Y_XX^-1
        _full(Ai6, Ai)
        for i in range(3):  # F = Y_XX^-1 Y_XV
            for j in range(3):
                F[i, j] = Ai[i, 0] * Bf[0, j] + Ai[i, 1] * Bf[1, j] + Ai[i, 2] * Bf[2, j]
        for e in range(6):  # the Schur complement Y_VV - Y_XV^T F, symmetrised
            i, j = _PI[e], _PJ[e]
            bij = Bf[0, i] * F[0, j] + Bf[1, i] * F[1, j] + Bf[2, i] * F[2, j]
            bji = Bf[0, j] * F[0, i] + Bf[1, j] * F[1, i] + Bf[2, j] * F[2, i]
            S6[e] = C6[e] - 0.5 * (bij + bji)
        _sym_inverse(S6, Z6)  # P_VV
        _full(Z6, Z)
        for i in range(3):  # P_XV = -F P_VV
            for j in range(3):
                Y[i, j] = -(F[i, 0] * Z[0, j] + F[i, 1] * Z[1, j] + F[i, 2] * Z[2, j])
        for e in range(6):  # P_XX = Y_XX^-1 + F P_VV F^T = Y_XX^-1 - sym(P_XV F^T)
            i, j = _PI[e], _PJ[e]
            yij = Y[i, 0] * F[j, 0] + Y[i, 1] * F[j, 1] + Y[i, 2] * F[j, 2]
            yji = Y[j, 0] * F[i, 0] + Y[j, 1] * F[i, 1] + Y[j, 2] * F[i, 2]
            X6[e] = Ai6[e] - 0.5 * (yij + yji)
        for i in range(3):
            cost += mask[i] * (b1[k] * X6[i] + 2.0 * b2[k] * Y[i, i] + b3[k] * Z6[i])
        for e in range(6):
            work[k, 6 + e] = X6[e]
            work[k, 12 + e] = Z6[e]
        for i in range(3):
            for j in range(3):
                work[k, 18 + 3 * i + j] = Y[i, j]
    if not gradient:
        return cost
    X = np.empty((3, 3))
    L1 = np.empty((3, 3))
    L2 = np.empty((3, 3))
    M1 = np.empty((3, 3))
    M2 = np.empty((3, 3))
    rc = np.zeros((3, 6))  # the sums from node m to the end of the blocks XX, XV + VX, VV
    for k in range(K - 1, -1, -1):
        _full(work[k, 6:12], X)
        _full(work[k, 12:18], Z)
        for i in range(3):
            for j in range(3):
                Y[i, j] = work[k, 18 + 3 * i + j]
        for i in range(3):  # the rows of P B, B = [[b1 E, b2 E], [b2 E, b3 E]]
            for j in range(3):
                ej = mask[j]
                L1[i, j] = (b1[k] * X[i, j] + b2[k] * Y[i, j]) * ej
                L2[i, j] = (b2[k] * X[i, j] + b3[k] * Y[i, j]) * ej
                M1[i, j] = (b1[k] * Y[j, i] + b2[k] * Z[i, j]) * ej
                M2[i, j] = (b2[k] * Y[j, i] + b3[k] * Z[i, j]) * ej
        for e in range(6):
            i, j = _PI[e], _PJ[e]
            dxx = 0.0
            dxv_ij = 0.0
            dxv_ji = 0.0
            dvv = 0.0
            for ll in range(3):
                dxx += L1[i, ll] * X[ll, j] + L2[i, ll] * Y[j, ll]
                dxv_ij += L1[i, ll] * Y[ll, j] + L2[i, ll] * Z[ll, j]
                dxv_ji += L1[j, ll] * Y[ll, i] + L2[j, ll] * Z[ll, i]
                dvv += M1[i, ll] * Y[ll, j] + M2[i, ll] * Z[ll, j]
            rc[0, e] += dxx
            rc[1, e] += dxv_ij + dxv_ji
            rc[2, e] += dvv
        t = tau[k]
        for e in range(6):
            work[k, e] = -(rc[0, e] + t * rc[1, e] + t * t * rc[2, e])
    return cost


@njit_inline
def _node(
    theta: Array, rf: Array, rg: Array, Lc: Array, has_lc: bool, k: int, x: Array, c: Array
) -> None:  # pragma: no cover - compiled
    """x = r at node k + 1 [ft] and c = L_c x (eq. 4), into ``x`` and ``c``."""
    nb = theta.shape[1]
    for i in range(3):
        v = rf[i, k + 1]
        for b in range(nb):
            v += theta[i, b] * rg[k + 1, b]
        x[i] = v
    if has_lc:
        for r in range(3):
            c[r] = Lc[r, 0, k] * x[0] + Lc[r, 1, k] * x[1] + Lc[r, 2, k] * x[2]
    else:
        c[0], c[1], c[2] = x[0], x[1], x[2]


@njit_inline
def _gate(
    c: Array, depth_lo: float, depth_span: float, tan_fov: float, fov_in: float
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """(g, dg/dc0, dg/dc1, dg/dc2, h1, h2): the smooth gate and the image point (eq. 5)."""
    c0 = c[0]
    gate, dgate0 = _smoothstep((c0 - depth_lo) / depth_span)
    dgate0 = dgate0 / depth_span
    depth = c0 if c0 > depth_lo else depth_lo
    inv_depth = 1.0 / depth
    dg1 = 0.0
    dg2 = 0.0
    if tan_fov >= 0.0:
        kk = tan_fov * tan_fov * depth * depth
        rho = math.sqrt((c[1] * c[1] + c[2] * c[2]) / kk)
        fov, dfov = _smoothstep((1.0 - rho) / (1.0 - fov_in))
        dfov = -dfov / (1.0 - fov_in)
        drho0 = -rho * inv_depth if c0 > depth_lo else 0.0
        gd = gate * dfov
        dgate0 = dgate0 * fov + gd * drho0
        f = gd / (kk * max(rho, 1e-300))
        dg1 = f * c[1]
        dg2 = f * c[2]
        gate = gate * fov
    return gate, dgate0, dg1, dg2, c[1] * inv_depth, c[2] * inv_depth


@njit_inline
def _rows(
    Lc: Array, has_lc: bool, k: int, h1: float, h2: float, m: Array
) -> None:  # pragma: no cover - compiled
    """The measurement rows m_r = L_{r+1} - h_r L_0 of node k + 1, into ``m`` (2, 3)."""
    if has_lc:
        for i in range(3):
            l0 = Lc[0, i, k]
            m[0, i] = Lc[1, i, k] - h1 * l0
            m[1, i] = Lc[2, i, k] - h2 * l0
    else:
        m[0, 0], m[0, 1], m[0, 2] = -h1, 1.0, 0.0
        m[1, 0], m[1, 1], m[1, 2] = -h2, 0.0, 1.0


WORK_COLUMNS = 40
"""The width of ``_objective``'s workspace ``(K, WORK_COLUMNS)``: dY_n and then G_n in 0:6,
the 6-state's P_n blocks (the 3-state's P_n in 6:12) in 6:27, the node's geometry in 27:40."""

SOLVER = ("tol", "accept", "rounding", "refresh_ratio", "fd_step")
"""The solver's scalars, in the order of its ``sol`` array (``multistep``'s ``GRAD_TOL``,
``ACCEPT``, ``ROUNDING``, ``REFRESH_RATIO``, ``FD_STEP``)."""


@njit
def _cholesky_solve(A: Array, g: Array, L: Array, s: Array) -> bool:  # pragma: no cover
    """s = -A^-1 g by Cholesky (``L`` its workspace); False where A is not positive definite
    or not finite."""
    n = A.shape[0]
    for j in range(n):
        v = A[j, j]
        for k in range(j):
            v -= L[j, k] * L[j, k]
        if not v > 0.0 or not math.isfinite(v):
            return False
        ljj = math.sqrt(v)
        L[j, j] = ljj
        for i in range(j + 1, n):
            w = A[i, j]
            for k in range(j):
                w -= L[i, k] * L[j, k]
            L[i, j] = w / ljj
    for i in range(n):  # L z = -g
        w = -g[i]
        for k in range(i):
            w -= L[i, k] * s[k]
        s[i] = w / L[i, i]
    for i in range(n - 1, -1, -1):  # L^T s = z
        w = s[i]
        for k in range(i + 1, n):
            w -= L[k, i] * s[k]
        s[i] = w / L[i, i]
    return True


@njit
def _fd_hessian(
    theta: Array,
    g: Array,
    H: Array,
    free: NDArray[np.int64],
    fd_step: float,
    args: tuple[Any, ...],
) -> None:  # pragma: no cover - compiled
    """H = the symmetrised forward differences of the gradient along each free maneuver
    (``multistep.fd_hessian``); the other rows and columns 0."""
    n = theta.size
    nb = n // 3
    trial = theta.copy()
    gt = np.empty(n)
    H[:, :] = 0.0
    for kf in range(free.size):
        col = free[kf]
        h = fd_step * (1.0 + abs(theta[col]))
        trial[col] = theta[col] + h
        _evaluate(trial, gt, nb, args)
        trial[col] = theta[col]
        for i in range(n):
            H[col, i] = (gt[i] - g[i]) / h
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (H[i, j] + H[j, i])
            H[i, j] = v
            H[j, i] = v


@njit
def _evaluate(
    theta: Array, g: Array, nb: int, args: tuple[Any, ...]
) -> float:  # pragma: no cover - compiled
    """J and g (into ``g``, ``(3 nb,)``) at ``theta`` ``(3 nb,)``; ``args`` ``_objective``'s
    arrays after ``grad``."""
    return _objective(theta.reshape(3, nb), g.reshape(3, nb), *args, True)


@njit
def solve_batch(
    theta: Array,  # (B, n) in: the start, out: the plan [ft/s^2]
    H: Array,  # (B, n, n) in: the model Hessian (NaN rows: cold), out: the model there
    cost: Array,  # (B,) out
    count: NDArray[np.int64],  # (B,) out: iterations
    converged: NDArray[np.bool_],  # (B,) out
    stats: NDArray[np.int64],  # (2,) out: objective rows, finite-difference Hessians
    # the problem (multistep.compiled_problem): per env (leading axis B), then shared
    rf: Array,
    af: Array,
    vf: Array,
    y0: Array,
    Lc: Array,
    has_lc: bool,
    rg: Array,
    ag: Array,
    vg: Array,
    d: Array,
    beta: Array,
    mask: Array,
    par: Array,
    six: bool,
    tau: Array,
    beta_pv: Array,
    beta_vv: Array,
    H0: Array,  # (n, n) the control + J* part's Hessian, fixed directions' rows I
    H0_inv: Array,  # (n, n)
    free: NDArray[np.int64],  # the controlled axes' maneuvers
    fixed: NDArray[np.int64],  # the others
    sol: Array,  # SOLVER's values
    max_iterations: int,
    max_damping: int,
) -> None:  # pragma: no cover - compiled
    """Trust-region Newton per env (``multistep.minimise``, step for step)."""
    tol, accept_ratio, rounding, refresh_ratio, fd_step = sol[0], sol[1], sol[2], sol[3], sol[4]
    B, n = theta.shape
    nb = n // 3
    K = d.shape[0]
    work = np.empty((K, WORK_COLUMNS))
    g = np.empty(n)
    g_new = np.empty(n)
    trial = np.empty(n)
    s = np.empty(n)
    A = np.empty((n, n))
    L = np.empty((n, n))
    Hs = np.empty(n)
    for e in range(B):
        Lce = Lc[e] if has_lc else Lc[0]
        args = (
            rf[e], af[e], vf[e], y0[e], Lce, has_lc, rg, ag, vg, d, beta, mask, par, six, tau,
            beta_pv, beta_vv, work,
        )  # fmt: skip
        th = theta[e]
        He = H[e]
        c = _evaluate(th, g, nb, args)
        stats[0] += 1
        cold = False
        for i in range(n):
            for j in range(n):
                if not math.isfinite(He[i, j]):
                    cold = True
        exact = cold
        radius = math.inf
        if cold:
            _fd_hessian(th, g, He, free, fd_step, args)
            stats[0] += free.size
            stats[1] += 1
            r2 = 0.0  # the length of H0's Newton step in H0's metric: sqrt(g^T H0^-1 g)
            for i in range(n):
                w = 0.0
                for j in range(n):
                    w += H0_inv[i, j] * g[j]
                r2 += w * g[i]
            radius = math.sqrt(r2)
        mu = 0.0
        it = 0
        refresh = False
        done = _max_abs(g) <= tol * (1.0 + abs(c))
        for _ in range(max_iterations):
            if done:
                break
            if refresh and not exact:  # the exact Hessian where the model's steps were poor
                _fd_hessian(th, g, He, free, fd_step, args)
                stats[0] += free.size
                stats[1] += 1
                exact = True
                refresh = False
            m = 0.1 * mu  # the damping decays unless needed again
            if m < 1e-6:
                m = 0.0
            found = False
            for _k in range(max_damping):  # raise mu where H + mu H0 is not positive definite
                for i in range(n):
                    for j in range(n):
                        A[i, j] = He[i, j] + m * H0[i, j]
                for f in fixed:  # the uncontrolled axes' maneuvers stay 0
                    for j in range(n):
                        A[f, j] = 0.0
                        A[j, f] = 0.0
                    A[f, f] = 1.0 + m * H0[f, f]
                if _cholesky_solve(A, g, L, s):
                    slope = 0.0
                    for i in range(n):
                        slope += s[i] * g[i]
                    if math.isfinite(slope) and slope < 0.0:
                        found = True
                        break
                m = max(10.0 * m, 0.1)
            if not found:  # the control + J* part's Newton step: always a descent direction
                for i in range(n):
                    w = 0.0
                    for j in range(n):
                        w -= H0_inv[i, j] * g[j]
                    s[i] = w
            mu = m
            length2 = 0.0  # |s|_H0^2
            for i in range(n):
                w = 0.0
                for j in range(n):
                    w += H0[i, j] * s[j]
                length2 += w * s[i]
            length = math.sqrt(length2)
            cut = min(1.0, radius / max(length, 1e-300))
            slope = 0.0
            for i in range(n):
                s[i] *= cut
                slope += s[i] * g[i]
                trial[i] = th[i] + s[i]
            predicted = (1.0 - 0.5 * cut) * slope
            c_new = _evaluate(trial, g_new, nb, args)
            stats[0] += 1
            change = c_new - c
            flat = abs(change) <= rounding * (1.0 + abs(c))
            better_g = _max_abs(g_new) < _max_abs(g)
            ratio = change / min(predicted, -1e-300)
            accept = math.isfinite(c_new) and (ratio >= accept_ratio or (flat and better_g))
            it += 1
            if accept and ratio > 0.75 and cut < 1.0:
                radius = 2.0 * radius
            if not accept:
                radius = 0.25 * length * cut
                if not exact:  # refused on an updated model
                    refresh = True
                continue
            sHs = 0.0
            sy = 0.0
            ss = 0.0
            for i in range(n):
                w = 0.0
                for j in range(n):
                    w += He[i, j] * s[j]
                Hs[i] = w
                sHs += s[i] * w
                y = g_new[i] - g[i]
                sy += s[i] * y
                ss += s[i] * s[i]
            if sy > 1e-12 * ss and sHs > 1e-12 * ss:  # BFGS on the Hessian: H s = y after
                for i in range(n):
                    yi = g_new[i] - g[i]
                    for j in range(n):
                        yj = g_new[j] - g[j]
                        He[i, j] += yi * yj / sy - Hs[i] * Hs[j] / sHs
            g_norm = 0.0
            g_new_norm = 0.0
            for i in range(n):
                g_norm += g[i] * g[i]
                g_new_norm += g_new[i] * g_new[i]
            exact = False
            # a full step that cut |g| too little: the model is poor (a cut step may be slow)
            refresh = math.sqrt(g_new_norm) > refresh_ratio * math.sqrt(g_norm) and cut >= 1.0
            for i in range(n):
                th[i] = trial[i]
                g[i] = g_new[i]
            c = c_new
            done = _max_abs(g) <= tol * (1.0 + abs(c))
        cost[e] = c
        count[e] = it
        converged[e] = done


@njit
def shift_start(
    theta_in: Array,  # (R_in, 3, NB_MAX) the previous decision's plans [ft/s^2]
    hessian_in: Array,  # (R_in, 3 NB_MAX, 3 NB_MAX) their model Hessians
    src: NDArray[np.int64],  # (S,) the rows of the inputs to shift
    sel: NDArray[np.int64],  # (S,) the rows of the outputs they start
    M: Array,  # (nb_new, nb_old) ``multistep.shift_maps``
    A: Array,  # (nb_old, nb_new)
    H3_old: Array,  # (3 nb_old, 3 nb_old) the old plan's control + J* Hessian
    H0_new: Array,  # (3 nb_new, 3 nb_new) the new plan's
    theta0: Array,  # (R, 3, nb_new) out
    hessian0: Array,  # (R, 3 nb_new, 3 nb_new) out
) -> None:  # pragma: no cover - compiled
    """The receding-horizon warm start (``MultiStepPolicy._warm_start``): Delta_new =
    M Delta_old per axis, and H_new = H0_new + A^T (H_old - H0_old) A per axis pair."""
    nb_new, nb_old = M.shape
    nb_max = theta_in.shape[2]
    info = np.empty((3 * nb_old, 3 * nb_old))
    half = np.empty((3 * nb_old, 3 * nb_new))
    for q in range(src.size):
        r_in, r_out = src[q], sel[q]
        for i in range(3):
            for b in range(nb_new):
                v = 0.0
                for p in range(nb_old):
                    v += M[b, p] * theta_in[r_in, i, p]
                theta0[r_out, i, b] = v
        for a in range(3):
            for p in range(nb_old):
                for c in range(3):
                    for r in range(nb_old):
                        info[a * nb_old + p, c * nb_old + r] = (
                            hessian_in[r_in, a * nb_max + p, c * nb_max + r]
                            - H3_old[a * nb_old + p, c * nb_old + r]
                        )
        for row in range(3 * nb_old):  # (H_old - H0_old) A, per axis block of the columns
            for c in range(3):
                for t in range(nb_new):
                    v = 0.0
                    for r in range(nb_old):
                        v += info[row, c * nb_old + r] * A[r, t]
                    half[row, c * nb_new + t] = v
        for a in range(3):  # A^T of that, per axis block of the rows
            for u in range(nb_new):
                for col in range(3 * nb_new):
                    v = 0.0
                    for p in range(nb_old):
                        v += A[p, u] * half[a * nb_old + p, col]
                    hessian0[r_out, a * nb_new + u, col] = H0_new[a * nb_new + u, col] + v


@njit
def _max_abs(v: Array) -> float:  # pragma: no cover - compiled
    out = 0.0
    for x in v:
        a = abs(x)
        if a > out or not math.isfinite(a):
            out = a if math.isfinite(a) else math.inf
    return out
