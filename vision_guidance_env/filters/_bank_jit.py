"""The range bank's update and prediction compiled with numba (``bank.RangeBankFilter``):
the same arithmetic as the float form of ``bank.py``, operation for operation, point by point
over a batch's rows.

The kernels it runs are the package's own (``camera.measurement_rows``,
``camera.innovation_terms``, ``ekf.ud_update2`` and its Bierman steps, ``ekf.update_components``,
``iekf.iterated_update``, ``published.condition_floor``), made callable from compiled code
here with ``register_jitable``, so they are written once; the bank's own steps (the first
measurement's components, the tracked update with its log-likelihoods, the mixture) mirror
``RangeBankFilter._first``, ``_tracked`` and ``_mixture`` on Python floats, which stay the
reference form the tests compare them with bit for bit. Python's ``math.log`` / ``exp`` /
``sqrt`` and numba's are the same C library functions, so the compiled bank gives the single
env's floats exactly, on one point and on a batch alike.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import register_jitable
from numpy.typing import NDArray

from vision_guidance_env import camera
from vision_guidance_env.filters import ekf, iekf, published
from vision_guidance_env.filters.bank import (
    BANK_BEHIND,
    BANK_LOG_FLOOR,
    BANK_SIZE,
    BANK_SPAN,
    BANK_SPREAD,
)
from vision_guidance_env.filters.published import DEPTH_FLOOR

for _kernel in (
    camera.measurement_rows,
    camera.innovation_terms,
    ekf._pivot,
    ekf._bierman3,
    ekf.ud_update2,
    ekf.update_components,
    iekf.iterated_update,
    published.condition_floor,
):
    register_jitable(_kernel)

K = BANK_SIZE
STATE = 3 + 4 * K + 1  # X_hat, the components' X_k, their log-weights, the pending flag
COV = 6 * (K + 1)


def _options() -> dict:
    return {"cache": True, "error_model": "numpy"}


@njit(inline="always", **_options())
def _maximum(a: float, b: float) -> float:
    """``ops.FloatOps.maximum``: ``a`` unless ``b`` is larger (a NaN ``a`` kept)."""
    return a if a >= b or a != a else b


@njit(**_options())
def _mixture(xs: NDArray, ps: NDArray, lw: NDArray, w: NDArray, out_x: NDArray,
             out_p: NDArray, j: int) -> None:  # fmt: skip
    """``RangeBankFilter._mixture`` of the components ``xs`` (K, 3), ``ps`` (K, 6) with the
    log-weights ``lw`` (K,), into row ``j`` of ``out_x`` / ``out_p``: the normalised
    log-weights, the mean and the floored covariance, then the components (``w``: scratch
    of K)."""
    top = lw[0]
    for k in range(1, K):
        top = _maximum(top, lw[k])
    for k in range(K):
        lw[k] = _maximum(lw[k] - top, BANK_LOG_FLOOR)
        w[k] = math.exp(lw[k])
    total = w[0]
    for k in range(1, K):
        total = total + w[k]
    log_total = math.log(total)
    for k in range(K):
        lw[k] = lw[k] - log_total
        w[k] = w[k] / total
    m0 = m1 = m2 = 0.0  # each sum over k in order, as the reference form's
    for k in range(K):
        m0 += w[k] * xs[k, 0]
        m1 += w[k] * xs[k, 1]
        m2 += w[k] * xs[k, 2]
    c00 = c11 = c22 = c01 = c02 = c12 = 0.0  # COV_INDEX order
    for k in range(K):
        e0, e1, e2 = xs[k, 0] - m0, xs[k, 1] - m1, xs[k, 2] - m2
        c00 += w[k] * (ps[k, 0] + e0 * e0)
        c11 += w[k] * (ps[k, 1] + e1 * e1)
        c22 += w[k] * (ps[k, 2] + e2 * e2)
        c01 += w[k] * (ps[k, 3] + e0 * e1)
        c02 += w[k] * (ps[k, 4] + e0 * e2)
        c12 += w[k] * (ps[k, 5] + e1 * e2)
    a, d, f, b, c, ee = published.condition_floor((c00, c11, c22, c01, c02, c12))
    out_x[0, j], out_x[1, j], out_x[2, j] = m0, m1, m2
    out_p[0, j], out_p[1, j], out_p[2, j] = a, d, f
    out_p[3, j], out_p[4, j], out_p[5, j] = b, c, ee
    for k in range(K):
        for i in range(3):
            out_x[3 + 3 * k + i, j] = xs[k, i]
        for e in range(6):
            out_p[6 + 6 * k + e, j] = ps[k, e]
        out_x[3 + 3 * K + k, j] = lw[k]


@njit(**_options())
def _first(x: NDArray, p: NDArray, z: tuple, att: tuple, sigma: float, out_x: NDArray,
           out_p: NDArray, j: int, xs: NDArray, ps: NDArray, lw: NDArray,
           w_: NDArray) -> None:  # fmt: skip
    """``RangeBankFilter._first`` on row ``j``: the components placed along the measured line
    of sight and updated by the first image point ``z``."""
    lx = att[0] + att[3] * z[0] + att[6] * z[1]
    ly = att[1] + att[4] * z[0] + att[7] * z[1]
    lz = att[2] + att[5] * z[0] + att[8] * z[1]
    norm = math.sqrt(lx * lx + ly * ly + lz * lz)
    w = (lx / norm, ly / norm, lz / norm)
    pa, pd, pf, pb, pc, pe = p[0, j], p[1, j], p[2, j], p[3, j], p[4, j], p[5, j]
    P = ((pa, pb, pc), (pb, pd, pe), (pc, pe, pf))
    # linalg3.sym3_inverse (the adjugate; a det <= 0 taken as 1)
    i00, i01, i02 = pd * pf - pe * pe, pc * pe - pb * pf, pb * pe - pc * pd
    i11, i12, i22 = pa * pf - pc * pc, pb * pc - pa * pe, pa * pd - pb * pb
    det = pa * i00 + pb * i01 + pc * i02
    det = det if det > 0.0 else 1.0
    ya, yd, yf, yb, yc, ye = i00 / det, i11 / det, i22 / det, i01 / det, i02 / det, i12 / det
    yw = (ya * w[0] + yb * w[1] + yc * w[2], yb * w[0] + yd * w[1] + ye * w[2],
          yc * w[0] + ye * w[1] + yf * w[2])  # fmt: skip
    s2 = 1.0 / (w[0] * yw[0] + w[1] * yw[1] + w[2] * yw[2])  # [ft^2]
    t_star = s2 * (yw[0] * x[0, j] + yw[1] * x[1, j] + yw[2] * x[2, j])  # [ft]
    s = math.sqrt(s2)
    t_min = _maximum(t_star - BANK_SPAN * s, DEPTH_FLOOR)
    t_max = _maximum(t_star + BANK_SPAN * s, t_min + BANK_SPAN * s)
    log_ratio = _maximum(math.log(t_max / t_min), 1e-12) / (K - 1)
    rho = math.exp(log_ratio)
    half_gap = 0.5 * BANK_SPREAD * (rho - 1.0 / rho)
    pw = (P[0][0] * w[0] + P[0][1] * w[1] + P[0][2] * w[2],
          P[1][0] * w[0] + P[1][1] * w[1] + P[1][2] * w[2],
          P[2][0] * w[0] + P[2][1] * w[1] + P[2][2] * w[2])  # fmt: skip
    wpw = w[0] * pw[0] + w[1] * pw[1] + w[2] * pw[2]
    a00 = P[0][0] - w[0] * pw[0] - pw[0] * w[0] + w[0] * w[0] * wpw  # (I - w w^T) P^- (I - w w^T)
    a11 = P[1][1] - w[1] * pw[1] - pw[1] * w[1] + w[1] * w[1] * wpw
    a22 = P[2][2] - w[2] * pw[2] - pw[2] * w[2] + w[2] * w[2] * wpw
    a01 = P[0][1] - w[0] * pw[1] - pw[0] * w[1] + w[0] * w[1] * wpw
    a02 = P[0][2] - w[0] * pw[2] - pw[0] * w[2] + w[0] * w[2] * wpw
    a12 = P[1][2] - w[1] * pw[2] - pw[1] * w[2] + w[1] * w[2] * wpw
    for k in range(K):
        t = t_min * math.exp(log_ratio * k)  # [ft]
        sd = half_gap * t
        xk = (t * w[0], t * w[1], t * w[2])
        pk = (a00 + sd * sd * w[0] * w[0], a11 + sd * sd * w[1] * w[1],
              a22 + sd * sd * w[2] * w[2], a01 + sd * sd * w[0] * w[1],
              a02 + sd * sd * w[0] * w[2], a12 + sd * sd * w[1] * w[2])  # fmt: skip
        new_x, new_p = ekf.update_components(xk, pk, z, att, sigma)
        for i in range(3):
            xs[k, i] = new_x[i]
        for e in range(6):
            ps[k, e] = new_p[e]
        lw[k] = 3.0 * math.log(t) - 0.5 * (t - t_star) * (t - t_star) / s2
    _mixture(xs, ps, lw, w_, out_x, out_p, j)
    out_x[STATE - 1, j] = 0.0 * out_x[0, j]


@njit(**_options())
def _tracked(x: NDArray, p: NDArray, z: tuple, att: tuple, sigma: float, out_x: NDArray,
             out_p: NDArray, j: int, xs: NDArray, ps: NDArray, lw: NDArray,
             w: NDArray) -> None:  # fmt: skip
    """``RangeBankFilter._tracked`` on row ``j``: every component by the iterated EKF, its
    log-weight by its likelihood of ``z``."""
    r = sigma * sigma
    for k in range(K):
        xk = (x[3 + 3 * k, j], x[4 + 3 * k, j], x[5 + 3 * k, j])
        b = 6 + 6 * k
        pk = (p[b, j], p[b + 1, j], p[b + 2, j], p[b + 3, j], p[b + 4, j], p[b + 5, j])
        terms = camera.innovation_terms(xk, pk, att, r)  # (eqs. 4-5, 15)
        c0, h1, h2 = terms[0], terms[1], terms[2]
        s11, s12, s22 = terms[15], terms[16], terms[17]  # M P M^T + sigma^2 I
        ok = c0 > DEPTH_FLOOR * 1e-3
        depth = c0 if ok else 1.0
        n1, n2 = (z[0] - h1) * c0, (z[1] - h2) * c0  # Xc (z - h) (eq. 15)
        det = s11 * s22 - s12 * s12
        quad = (s22 * n1 * n1 - 2.0 * s12 * n1 * n2 + s11 * n2 * n2) / det
        loglik = -0.5 * quad - 0.5 * math.log(det) + 2.0 * math.log(depth)
        new_x, new_p = iekf.iterated_update(xk, pk, z, att, sigma)
        if ok:
            for i in range(3):
                xs[k, i] = new_x[i]
            for e in range(6):
                ps[k, e] = new_p[e]
        else:
            for i in range(3):
                xs[k, i] = xk[i]
            for e in range(6):
                ps[k, e] = pk[e]
        lw[k] = x[3 + 3 * K + k, j] + (loglik if ok else BANK_BEHIND)
    _mixture(xs, ps, lw, w, out_x, out_p, j)
    out_x[STATE - 1, j] = x[STATE - 1, j]


@njit(**_options())
def bank_update(x: NDArray, p: NDArray, z: NDArray, att: NDArray, sigma: float) -> tuple:
    """The bank's update of each row: ``x`` (``STATE``, M), ``p`` (``COV``, M), image points
    ``z`` (2, M), attitudes ``att`` (9, M) row-major; a row whose pending flag is set gets
    its first measurement, the others the tracked update. Returns the new ``(x, p)``."""
    out_x, out_p = np.empty_like(x), np.empty_like(p)
    xs, ps, lw, w = np.empty((K, 3)), np.empty((K, 6)), np.empty(K), np.empty(K)  # scratch
    for j in range(x.shape[1]):
        zj = (z[0, j], z[1, j])
        aj = (att[0, j], att[1, j], att[2, j], att[3, j], att[4, j], att[5, j], att[6, j],
              att[7, j], att[8, j])  # fmt: skip
        if x[STATE - 1, j] > 0.0:
            _first(x, p, zj, aj, sigma, out_x, out_p, j, xs, ps, lw, w)
        else:
            _tracked(x, p, zj, aj, sigma, out_x, out_p, j, xs, ps, lw, w)
    return out_x, out_p


@njit(**_options())
def bank_predict(x: NDArray, v: NDArray, a: NDArray, d: NDArray) -> NDArray:
    """The published estimate and every component moved relative to the vehicle (eq. 10):
    X' = X - V_v d - a d^2 / 2 for rows of ``x`` (``STATE``, M), ``v`` and ``a`` (3, M) [ft/s,
    ft/s^2], ``d`` (M,) [s]; the weights and the flag unchanged."""
    out = x.copy()
    for j in range(x.shape[1]):
        dj = d[j]
        h = 0.5 * dj * dj
        for k in range(K + 1):
            for i in range(3):
                out[3 * k + i, j] = x[3 * k + i, j] - v[i, j] * dj - h * a[i, j]
    return out
