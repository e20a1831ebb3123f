"""The kernels of the paper's guidance laws (eqs. 18-44), float-or-array (``ops``).

The finite-horizon LQ terminal law (estimated optimal, EO) in closed form and its sampled
(zero-order-hold) bound, the one-step-ahead (OSA) suboptimal extra maneuver with its analytic
gradient, and the 3-D collision cone with its aiming point; the matrix forms and the
finite-difference gradient the tests check them against are in ``tests/guidance_reference.py``.
A time to go ``T`` [s] may be a float or an array of the batch shape.

Notation follows the paper: terminal weight S_f = diag(sx I, sv I), control weight B (I
for the rendezvous; diag(inf, 1, 1) in the obstacle mission, i.e. an axis mask E = diag(0,1,1)),
step d, time to go T, T1 = T - d.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vision_guidance_env.camera import innovation_terms
from vision_guidance_env.linalg3 import mul3, sym3
from vision_guidance_env.ops import Ops, Real

Array = NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# Estimated optimal (LQ terminal) law
# --------------------------------------------------------------------------------------------
def lq_lambda(T: Real, sx: Real, sv: Real) -> Real:
    """Lambda(T) = 1 + sv T + sx T^3/3 + sx sv T^4/12 (eq. 35). T [s], a float or an array."""
    # (eq. 35) in Horner form: products only (a power costs ~10 array operations)
    return 1.0 + T * (sv + T * T * (sx / 3.0 + (sx * sv / 12.0) * T))


def lq_gains(T: Real, sx: Real, sv: Real) -> tuple[Real, Real]:
    """Per-axis gains of the closed-form LQ terminal law (eq. 34, 43).

    a = k1 (X_aim - X_v) - k2 (V_v - V_f) with
    k1 = (sx T + sx sv T^2/2) / Lambda [1/s^2] and k2 = (sx T^2 + sx sv T^3/3 + sv) / Lambda
    [1/s]. (The extracted eq. 34 reads ``sx T^2/2`` in k2; eq. 18 gives ``sx T^2``.)

    Args:
        T: time to go, scalar or array [s], T >= 0.
        sx: terminal position weight [1/ft^2 units of cost].
        sv: terminal velocity weight.

    Returns:
        ``(k1, k2)`` with the shape of ``T`` (floats for a float ``T``).
    """
    lam = lq_lambda(T, sx, sv)
    k1 = sx * T * (1.0 + (0.5 * sv) * T) / lam  # (eq. 34) [1/s^2]
    k2 = (sv + sx * T * T * (1.0 + (sv / 3.0) * T)) / lam  # (eq. 34, corrected) [1/s]
    return k1, k2


# --------------------------------------------------------------------------------------------
# One-step-ahead suboptimal law
# --------------------------------------------------------------------------------------------
def osa_beta(T1: Real, d: Real, sx: Real, sv: Real, lam: Real | None = None) -> Real:
    """beta_{k+1} of the scalar form B_{k+1} = (beta / Lambda(T1)) I (eq. 36-37).

    beta = Lambda(T1) d + sx d^2 (T1 + d/2)^2 + sx sv d^2 T1 (T1^2/3 + T1 d/2 + d^2/4)
    + sv d^2 (the last term is dropped by the extracted text).

    Args:
        T1: time to go after the step, t_f - t_{k+1} [s].
        d: step [s].
        lam: Lambda(T1) if already computed.
    """
    lam = lq_lambda(T1, sx, sv) if lam is None else lam
    return (
        lam * d
        + sx * d**2 * (T1 + 0.5 * d) ** 2
        + sx * sv * d**2 * T1 * (T1**2 / 3.0 + T1 * d / 2.0 + d**2 / 4.0)
        + sv * d**2
    )  # (eq. 37, corrected)


def osa_s(T1: Real, sx: Real, sv: Real) -> Real:
    """s_{k+1} = sx^2 T1^3/3 (1 + sv T1/4) of S_{k+1} = (s / Lambda(T1)) P E P (eq. 36-37)."""
    return sx**2 * T1**3 / 3.0 * (1.0 + sv * T1 / 4.0)  # (eq. 37)


def osa_scale(T1: Real, d: Real, sx: Real, sv: Real, lam: Real | None = None) -> Real:
    """Lambda(T1) / (2 beta): Delta_a per unit of grad f on a controlled axis (eq. 32, 36).

    0 where the step d is 0 (beta = 0: an episode that has ended has no next measurement).
    Floats or arrays; ``lam`` is Lambda(T1) if already computed.
    """
    lam = lq_lambda(T1, sx, sv) if lam is None else lam
    beta = osa_beta(T1, d, sx, sv, lam)
    if isinstance(beta, np.ndarray):
        safe = np.where(beta > 0.0, beta, 1.0)
        return np.where(beta > 0.0, lam / (2.0 * safe), 0.0)
    return lam / (2.0 * beta) if beta > 0.0 else 0.0


def osa_gradient_components(
    x: Sequence,
    p: Sequence,
    w: Sequence | None,
    att: Sequence,
    sigma: float,
    d: Real,
    coeff: Real | None = None,
    mask: Sequence | None = None,
) -> tuple:
    """Analytic OSA gradient (eqs. 38-40, corrected) entry by entry: the fast kernel.

    Works on floats and on arrays alike (see ``ekf.update_components``). With M = Hbar L_c
    (2 x 3) and l = the boresight (first row of L_c), the camera-frame products reduce to
    Hbar Pc Hbar^T = M P M^T, Hbar Pc e_1 = M P l, Hbar Sc Hbar^T = M S M^T,
    Hbar Sc e_1 = M S l, and grad = (d^2 / Xc) M^T (Gamma^-1 M S l - Q M P l) with
    Gamma = M P M^T + sigma^2 I and Q = Gamma^-1 M S M^T Gamma^-1 (the matrix form's derivation:
    ``osa_gradient`` in ``tests/guidance_reference.py``).
    S enters only through V = S M^T; for the OSA weight S = coeff P E P (eq. 36) that is
    V = coeff P E U with U = P M^T, cheaper than forming S.

    Args:
        x: predicted estimate X_hat*^-_{k+1} (x, y, z) [ft].
        p: P^-_{k+1}, 6 entries in ``layout.COV_INDEX`` order (P11, P22, P33, P12, P13, P23)
            [ft^2].
        w: S_{k+1}, same order; or ``None`` with ``coeff`` and ``mask``.
        att: L_c(t_{k+1}) row-major (9 entries).
        sigma: image noise scale.
        d: step [s].
        coeff, mask: S_{k+1} = coeff P diag(mask) P (eq. 36), used when ``w`` is ``None``.

    Returns:
        The gradient (g_x, g_y, g_z).
    """
    l00, l01, l02 = att[0], att[1], att[2]  # boresight l
    # Xc, M = Hbar L_c (eqs. 4-5, 15), U = P M^T, Gamma = M P M^T + sigma^2 I (eq. 38)
    c0, _h1, _h2, m10, m11, m12, m20, m21, m22, u01, u11, u21, u02, u12, u22, g11, g12, g22 = (
        innovation_terms(x, p, att, sigma * sigma)
    )
    det = g11 * g22 - g12 * g12
    i11, i12, i22 = g22 / det, -g12 / det, g11 / det  # Gamma^-1
    # V = A Y with A symmetric: A = P, Y = coeff E U (S = coeff P E P), or A = S, Y = M^T
    if w is None:
        assert mask is not None
        e0, e1, e2 = mask
        ce0, ce1, ce2 = coeff * e0, coeff * e1, coeff * e2
        y01, y11, y21, y02, y12, y22 = (
            ce0 * u01,
            ce1 * u11,
            ce2 * u21,
            ce0 * u02,
            ce1 * u12,
            ce2 * u22,
        )
        a, dd, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    else:
        y01, y11, y21, y02, y12, y22 = m10, m11, m12, m20, m21, m22
        a, dd, f, b, c, e = w
    v01 = a * y01 + b * y11 + c * y21
    v11 = b * y01 + dd * y11 + e * y21
    v21 = c * y01 + e * y11 + f * y21
    v02 = a * y02 + b * y12 + c * y22
    v12 = b * y02 + dd * y12 + e * y22
    v22 = c * y02 + e * y12 + f * y22
    n11 = m10 * v01 + m11 * v11 + m12 * v21  # M S M^T = M V
    n12 = m10 * v02 + m11 * v12 + m12 * v22
    n22 = m20 * v02 + m21 * v12 + m22 * v22
    w1 = u01 * l00 + u11 * l01 + u21 * l02  # M P l = U^T l
    w2 = u02 * l00 + u12 * l01 + u22 * l02
    t1 = v01 * l00 + v11 * l01 + v21 * l02  # M S l = V^T l
    t2 = v02 * l00 + v12 * l01 + v22 * l02
    # y = Gamma^-1 w, then Q w = Gamma^-1 (M S M^T) y
    y1, y2 = i11 * w1 + i12 * w2, i12 * w1 + i22 * w2
    r1, r2 = t1 - (n11 * y1 + n12 * y2), t2 - (n12 * y1 + n22 * y2)
    u1, u2 = i11 * r1 + i12 * r2, i12 * r1 + i22 * r2  # Gamma^-1 (M S l - M S M^T Gamma^-1 M P l)
    k = d * d / c0
    return (k * (m10 * u1 + m20 * u2), k * (m11 * u1 + m21 * u2), k * (m12 * u1 + m22 * u2))


# --------------------------------------------------------------------------------------------
# Collision cone (eq. 44 and Fig. 8)
# --------------------------------------------------------------------------------------------
def _normal_part(a: Sequence, e: Sequence) -> tuple:
    """The part of ``a`` normal to the unit vector ``e``, by components."""
    s = a[0] * e[0] + a[1] * e[1] + a[2] * e[2]
    return a[0] - s * e[0], a[1] - s * e[1], a[2] - s * e[2]


def _norm(a: Sequence, ops: Ops) -> Real:
    return ops.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def collision_cone_components(
    r: Sequence, v: Sequence, radius: float, side_hint: Sequence | None, ops: Ops
) -> tuple:
    """The collision cone test and aiming point (paper V.B.2, Fig. 8) entry by entry, on floats
    or arrays (its array form, ``collision_cone``, is in ``tests/guidance_reference.py``).

    Args:
        r: (x, y, z) of the estimated X_obs - X_v [ft].
        v: (x, y, z) of V_v [ft/s].
        radius: d_min + margin [ft].
        side_hint: (x, y, z) of the side hint, or ``None``.
        ops: ``FLOAT_OPS`` for floats, ``ARRAY_OPS`` for arrays of one common shape.

    Returns:
        ``(critical, (ax, ay, az))``: as in the array form, the aim point X_ap - X_v [ft]
        (on floats it is not computed when the obstacle is not critical: it is then r).
    """
    rx, ry, rz = r
    vx, vy, vz = v
    dist = _norm(r, ops)  # |r| [ft]
    n = ops.where(dist > 0.0, dist, 1.0)
    ex, ey, ez = rx / n, ry / n, rz / n  # e_r
    speed = _norm(v, ops)  # [ft/s]
    along = vx * ex + vy * ey + vz * ez  # V_v . e_r
    outside = dist > radius
    sin_alpha = ops.where(outside, radius / n, 1.0)  # sin(alpha) = radius / |r|
    cos_alpha = ops.sqrt(ops.maximum(1.0 - sin_alpha * sin_alpha, 0.0))
    # angle(V_v, r) < alpha  <=>  cos(angle) > cos(alpha), with the obstacle ahead
    cos_angle = along / ops.where(speed > 0.0, speed, 1.0)
    critical = (along > 0.0) & outside & (cos_angle > cos_alpha)
    if critical is False:  # one obstacle on floats, not critical: no aim point needed
        return critical, (rx, ry, rz)

    e = (ex, ey, ez)
    tol = 1e-9 * ops.maximum(speed, 1.0)
    side = (vx - along * ex, vy - along * ey, vz - along * ez)  # V_v's part normal to r
    ok = _norm(side, ops) > tol
    if ok is not True:  # fall back (where needed) on the hint's, then +Z's, then +Y's part
        fallback = _normal_part((0.0, 1.0, 0.0), e)
        for vec in ((0.0, 0.0, 1.0), side_hint) if side_hint is not None else ((0.0, 0.0, 1.0),):
            cand = _normal_part(vec, e)
            fallback = ops.select(_norm(cand, ops) > tol, cand, fallback)
        side = ops.select(ok, side, fallback)
    px, py, pz = perp = _normal_part(side, e)  # re-orthogonalise
    pn = _norm(perp, ops)
    pn = ops.where(pn > 0.0, pn, 1.0)
    px, py, pz = px / pn, py / pn, pz / pn  # e_perp
    s_r, s_p = radius * sin_alpha, radius * cos_alpha
    aim = (rx - s_r * ex + s_p * px, ry - s_r * ey + s_p * py, rz - s_r * ez + s_p * pz)
    return critical, aim


NEAR_POINT_CAP = 0.9
"""The safety circle's radius is at most this fraction of the near point's distance."""


def near_point(r: Sequence, p: Sequence, radius: Any, confidence: float, ops: Ops) -> tuple:
    """The chance-constrained cone's point: the estimate moved along its line of sight to the
    near end of its k-sigma range interval (ours, not the paper's). Floats or arrays.

    A bearing-only estimate is poorly known in range: sigma_los = sqrt(e^T P e) along
    e = r / |r| (r the estimate X_obs - X_v [ft], P its covariance, 6 entries ``COV_INDEX``
    [ft^2]). The cone's half angle asin(radius / rho) grows as the point comes nearer, so the
    cone of the point at rho = |r| - k sigma_los is the widest of the interval: the aim point
    then clears the circle wherever in the interval the obstacle is. rho is kept at least
    radius / ``NEAR_POINT_CAP`` (the circle never swallows the point: the cone would call it
    "not critical" and fly at it) and at most |r|. k = ``confidence`` = 0 returns r.

    Returns:
        the near point (x, y, z) [ft].
    """
    rx, ry, rz = r
    a, d, f, b, c, g = p
    dist = ops.sqrt(rx * rx + ry * ry + rz * rz)  # |r| [ft]
    n = ops.where(dist > 0.0, dist, 1.0)
    ex, ey, ez = rx / n, ry / n, rz / n
    var = ex * (a * ex + b * ey + c * ez) + ey * (b * ex + d * ey + g * ez)
    var = var + ez * (c * ex + g * ey + f * ez)  # e^T P e [ft^2]
    sigma_los = ops.sqrt(ops.maximum(var, 0.0))  # [ft]
    rho = ops.maximum(dist - confidence * sigma_los, radius / NEAR_POINT_CAP)
    scale = ops.minimum(rho, dist) / n
    return (rx * scale, ry * scale, rz * scale)


def lq_cost_to_go(
    rel_aim: Array,
    rel_velocity: Array,
    T: ArrayLike,
    sx: float,
    sv: float,
    axis_mask: ArrayLike = (1.0, 1.0, 1.0),
) -> Array:
    """Optimal cost to go J* of the LQ terminal problem with full information (eq. 19).

    J* = 1/2 (e^{F T} x - x_f)^T (I + Gram(T) S_f)^-T S_f (e^{F T} x - x_f), per axis with
    position error p = X_aim - X_v and velocity error v = V_f - V_v (relative motion):
    e^{F T} x - x_f = [p + T v; v]. Summed over the controlled axes of ``axis_mask``.

    Args:
        rel_aim: p, shape ``(..., 3)`` [ft].
        rel_velocity: v, shape ``(..., 3)`` [ft/s].
        T: time to go, shape ``(...)`` or scalar [s].

    Returns:
        J*, shape ``(...)``.
    """
    T = np.asarray(T, dtype=float)[..., None]
    p = rel_aim + T * rel_velocity  # e^{F T} x, position part
    v = rel_velocity
    # M = (I + Gram S_f)^-1 ... per axis: A = I + [[T^3/3, T^2/2], [T^2/2, T]] diag(sx, sv)
    a11, a12 = 1.0 + sx * T**3 / 3.0, sv * T**2 / 2.0
    a21, a22 = sx * T**2 / 2.0, 1.0 + sv * T
    det = a11 * a22 - a12 * a21  # = Lambda(T)
    # y = A^-1 [p; v]; J = 1/2 [p; v]^T S_f y   (A^-T S_f = S_f A^-1, both symmetric forms)
    y1 = (a22 * p - a12 * v) / det
    y2 = (-a21 * p + a11 * v) / det
    per_axis = 0.5 * (sx * p * y1 + sv * v * y2)
    return np.sum(per_axis * np.asarray(axis_mask, dtype=float), axis=-1)  # (eq. 19)


def zoh_lq_riccati(durations: Sequence[float], sx: float, sv: float) -> Array:
    """The cost-to-go matrix S_0 (2 x 2, per axis) of the sampled LQ terminal problem.

    The problem the envs pose on the true state: piecewise-constant (zero-order hold)
    accelerations a_k over steps of ``durations`` d_k, the position and velocity errors of one
    axis s = [e; w] moving as s' = A s + B a with A = [[1, d], [0, 1]], B = [d^2/2; d] (eq. 9),
    the cost sum_k 1/2 a_k^2 d_k + 1/2 s_N^T diag(sx, sv) s_N (eq. 7 with the control cost
    integrated exactly over each step). Backward Riccati recursion: S_N = diag(sx, sv),
    S <- A^T S A - A^T S B (d + B^T S B)^-1 B^T S A. The minimum over every action sequence
    (unbounded) from s_0 is 1/2 s_0^T S_0 s_0: no policy, whatever it knows, does better.

    Args:
        durations: the steps d_k [s] of the episode from now to its end.
        sx, sv: terminal weights.

    Returns:
        S_0, shape ``(2, 2)``.
    """
    s11, s12, s22 = float(sx), 0.0, float(sv)
    for d in reversed(list(durations)):
        h = 0.5 * d * d
        # A^T S A
        t11 = s11
        t12 = s11 * d + s12
        t22 = s11 * d * d + 2.0 * s12 * d + s22
        # A^T S B and d + B^T S B
        g1 = s11 * h + s12 * d
        g2 = (s11 * d + s12) * h + (s12 * d + s22) * d
        m = d + h * (s11 * h + s12 * d) + d * (s12 * h + s22 * d)
        s11, s12, s22 = t11 - g1 * g1 / m, t12 - g1 * g2 / m, t22 - g2 * g2 / m
    return np.array([[s11, s12], [s12, s22]])


def zoh_lq_gain(durations: Sequence[float], sx: float, sv: float) -> tuple[float, float]:
    """The first step's optimal feedback of the sampled LQ terminal problem
    (``zoh_lq_riccati``): a_0 = -(k_e e + k_w w) per axis, K = (d + B^T S_1 B)^-1 B^T S_1 A
    with S_1 the cost-to-go matrix of the steps after the first.

    Args:
        durations: the steps d_k [s] from now to the episode's end (at least one).
        sx, sv: terminal weights.

    Returns:
        ``(k_e [1/s^2], k_w [1/s])``.
    """
    d = float(durations[0])
    S = zoh_lq_riccati(durations[1:], sx, sv)
    s11, s12, s22 = S[0, 0], S[0, 1], S[1, 1]
    h = 0.5 * d * d
    b1, b2 = h, d  # B
    sb1, sb2 = s11 * b1 + s12 * b2, s12 * b1 + s22 * b2  # S B
    m = d + b1 * sb1 + b2 * sb2  # d + B^T S B
    # B^T S A with A = [[1, d], [0, 1]]: [sb1, sb1 d + sb2]
    return sb1 / m, (sb1 * d + sb2) / m


def zoh_lq_bound(
    position_error: ArrayLike,
    velocity_error: ArrayLike,
    durations: Sequence[float],
    sx: float,
    sv: float,
    axis_mask: ArrayLike = (1.0, 1.0, 1.0),
) -> Array:
    """The smallest cost any policy can reach from a true state: 1/2 s_0^T S_0 s_0 summed over
    the controlled axes (``zoh_lq_riccati``).

    Args:
        position_error: X_v - X_goal, shape ``(..., 3)`` [ft].
        velocity_error: V_v - V_goal, shape ``(..., 3)`` [ft/s].
        durations: the episode's steps d_k [s]; sx, sv: terminal weights.

    Returns:
        J*, shape ``(...)``.
    """
    S = zoh_lq_riccati(durations, sx, sv)
    e = np.asarray(position_error, dtype=float)
    w = np.asarray(velocity_error, dtype=float)
    per_axis = 0.5 * (S[0, 0] * e * e + 2.0 * S[0, 1] * e * w + S[1, 1] * w * w)
    return np.sum(per_axis * np.asarray(axis_mask, dtype=float), axis=-1)


# --------------------------------------------------------------------------------------------
# One-step-ahead law for a point with an estimated velocity (6-state [X; V])
# --------------------------------------------------------------------------------------------
def osa_w_components(T1: Real, sx: Real, sv: Real) -> tuple[Real, Real, Real]:
    """Per-axis 2 x 2 blocks of W (eq. 29) for B = I: W = Phi^T S_f Gram S_f (I + Gram S_f)^-1
    Phi with Phi = [[1, T1], [0, 1]], Gram = [[T1^3/3, T1^2/2], [T1^2/2, T1]], S_f = diag(sx,
    sv), written out: ``(w_pp, w_pv, w_vv)`` (W is symmetric; w_pp = s/Lambda of eq. 36).
    Floats or arrays."""
    T = T1
    T2 = T * T
    lam = lq_lambda(T, sx, sv)  # det(I + Gram S_f) = Lambda(T1) (eq. 35)
    m11, m12, m22 = sx * sx * T2 * T / 3.0, sx * sv * T2 / 2.0, sv * sv * T  # S_f Gram S_f
    n11, n12 = (1.0 + sv * T) / lam, -sv * T2 / 2.0 / lam  # (I + Gram S_f)^-1
    n21, n22 = -sx * T2 / 2.0 / lam, (1.0 + sx * T2 * T / 3.0) / lam
    y11, y12 = m11 * n11 + m12 * n21, m11 * n12 + m12 * n22
    y22 = m12 * n12 + m22 * n22
    return y11, T * y11 + y12, T * (T * y11 + y12) + T * y12 + y22  # Phi^T Y Phi


def osa_moving_weights(
    pxx: Sequence, pxv: Sequence, pvv: Sequence, d: Real, T1: Real, sx: Real, sv: Real,
    q: float = 0.0,
) -> tuple[tuple, tuple]:  # fmt: skip
    """P^-_XX and S_XX of the one-step-ahead law for the 6-state [X; V] (eqs. 11, 29).

    P^- = Phi P Phi^T + Q over the step d (``ekf.predict6_components``), and the position block
    of S_{k+1} = P^- W P^- (eq. 29): with P^- = [[A, B], [B^T, C]] and W's per-axis blocks
    (``osa_w_components``), S_XX = w_pp A A + w_pv (B A + A B^T) + w_vv B B^T. With B = C = 0
    this is the stationary (s/Lambda) P E P of eq. 36.

    Args:
        pxx: P_XX at t_k, 6 entries (``COV_INDEX``) [ft^2]; pxv: P_XV row-major, 9 entries
            [ft^2/s]; pvv: P_VV, 6 entries [ft^2/s^2]; d: step [s]; T1: t_f - t_{k+1} [s];
            sx, sv: terminal weights; q: the filter's white acceleration density [ft^2/s^3].

    Returns:
        ``(P^-_XX, S_XX)``, 6 entries each in ``COV_INDEX`` order.
    """
    A, C = sym3(pxx), sym3(pvv)
    B = [list(pxv[0:3]), list(pxv[3:6]), list(pxv[6:9])]
    d2 = d * d
    qxx, qxv = q * d2 * d / 3.0, q * d2 / 2.0
    Ap = [[A[i][j] + d * (B[i][j] + B[j][i]) + d2 * C[i][j] + (qxx if i == j else 0.0)
           for j in range(3)] for i in range(3)]  # fmt: skip
    Bp = [[B[i][j] + d * C[i][j] + (qxv if i == j else 0.0) for j in range(3)] for i in range(3)]
    wpp, wpv, wvv = osa_w_components(T1, sx, sv)
    AA, BA = mul3(Ap, Ap), mul3(Bp, Ap)
    BBt = mul3(Bp, [[Bp[j][i] for j in range(3)] for i in range(3)])
    S = [[wpp * AA[i][j] + wpv * (BA[i][j] + BA[j][i]) + wvv * BBt[i][j] for j in range(3)]
         for i in range(3)]  # fmt: skip
    entries = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    return tuple(Ap[i][j] for i, j in entries), tuple(S[i][j] for i, j in entries)
