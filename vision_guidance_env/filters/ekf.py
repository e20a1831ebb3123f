"""The paper's extended Kalman filters of a point seen by a pinhole camera (``filter="ekf"``).

``PositionFilter``: the 3-state EKF of a stationary point's relative position X = X_t - X_v
[ft]; the relative velocity is -V_v, known from the vehicle's own navigation, so the
prediction is exact and adds no process noise (paper V.A: "the EKF is formulated to estimate
only the relative position"). ``PositionVelocityFilter``: the 6-state EKF of a point moving at
an unknown constant velocity, x = [X; V] (the paper's general relative state).

The kernels work on a state's and a covariance's entries (``layout.COV_INDEX`` /
``COV6_INDEX`` order), each a float (the single env) or an array of one shape (the batched
env): ``update_components`` (eqs. 12-16 in U D U^T form), ``predict6_components``,
``update6_components``; the models (``base.Filter``) wrap them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from vision_guidance_env.camera import measurement_rows
from vision_guidance_env.dynamics import propagate_relative_components
from vision_guidance_env.filters._ud6 import update6_ud
from vision_guidance_env.layout import COV6_INDEX
from vision_guidance_env.ops import Real

PIVOT_FLOOR = 2.0**-52
"""Floor of the pivots of P's U D U^T factorisation, relative to P's diagonal entry (plus
``PIVOT_TINY``): a pivot is a conditional variance, computed with a rounding error of about
2^-53 of the diagonal entry, so the floor acts only where rounding has taken a pivot to 0 or
below, and on a state known exactly (``PIVOT_TINY``); ``benchmarks/fuzz.py`` checks that it
does not act otherwise in the valid configuration range."""

PIVOT_TINY = 1e-300
"""Absolute part of the pivot floor: a state known exactly (zero variance, as the target
velocity with ``v0_std = 0``) gets a variance of 1e-300 instead of dividing 0 by 0."""


def _pivot(value: Any, diagonal: Any) -> Real:
    """max(value, PIVOT_FLOOR diagonal + PIVOT_TINY), for floats and arrays alike (no branch,
    no numpy call)."""
    floor = PIVOT_FLOOR * diagonal + PIVOT_TINY
    return 0.5 * (value + floor + abs(value - floor))


def _bierman3(
    u01: Any, u02: Any, u12: Any, d0: Any, d1: Any, d2: Any,
    h0: Any, h1: Any, h2: Any, r: Any,
) -> tuple:  # fmt: skip
    """Bierman's U D U^T update of a 3-state covariance by one scalar measurement with
    Jacobian row ``(h0, h1, h2)`` and noise variance ``r`` > 0 (unrolled).

    Each new pivot is the old one times a ratio of positive sums, so U D U^T stays
    positive definite by construction.

    Returns:
        ``(u01, u02, u12, d0, d1, d2, k0, k1, k2)``: the updated factors and the gain K.
    """
    f0 = h0  # f = U^T h
    f1 = h1 + u01 * h0
    f2 = h2 + u02 * h0 + u12 * h1
    v0, v1, v2 = d0 * f0, d1 * f1, d2 * f2  # v = D f
    a0 = r + f0 * v0
    d0 = d0 * (r / a0)
    b0 = v0
    a1 = a0 + f1 * v1
    d1 = d1 * (a0 / a1)
    lam = -f1 / a0
    u01, b0 = u01 + b0 * lam, b0 + u01 * v1
    b1 = v1
    a2 = a1 + f2 * v2  # h P h^T + r
    d2 = d2 * (a1 / a2)
    lam = -f2 / a1
    u02, b0 = u02 + b0 * lam, b0 + u02 * v2
    u12, b1 = u12 + b1 * lam, b1 + u12 * v2
    return u01, u02, u12, d0, d1, d2, b0 / a2, b1 / a2, v2 / a2


def update_components(
    x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float
) -> tuple[tuple, tuple]:
    """EKF update (eqs. 12-16) written entry by entry, in U D U^T form: the fast kernel.

    Works unchanged on Python floats (one filter: about 150 float operations, no numpy call)
    and on numpy arrays of any common shape (a batch: one vectorised operation per entry), so
    the single and the batched envs share this one implementation.

    With Xc = L_c X_hat, h = [Yc/Xc, Zc/Xc] and M = Hbar L_c (so H = M / Xc, eq. 15) and
    R = sigma^2/Xc^2 I (eq. 16), the depth cancels: the update is that of the measurement
    Xc (z - h) = M (X - X_hat) + noise of covariance sigma^2 I, whose two rows are independent
    and are applied one after the other (exactly the joint update of eqs. 12-14 for this
    linearisation): X_hat' = X_hat + K (z - h) (eq. 12), P' = (I - K H) P (eq. 13).
    P is factored as U D U^T (U unit upper triangular, D diagonal, pivots floored at
    ``PIVOT_FLOOR`` times P's diagonal: ``_pivot``), each row applied by Bierman's update
    (``_bierman3``), which keeps every pivot positive, and P' rebuilt from the factors:
    symmetric and positive definite by construction, where the covariance form
    (I - K H) P (I - K H)^T + K R K^T loses definiteness to rounding once P's condition number
    passes about 1e9 (sigma below about 4e-4 with the default prior).

    Args:
        x: predicted estimate (x, y, z) [ft].
        p: predicted covariance, its 6 entries in ``layout.COV_INDEX`` order
            (P11, P22, P33, P12, P13, P23) [ft^2], positive definite.
        z: image point (zy, zz).
        att: camera attitude L_c row by row (l00, l01, l02, l10, ..., l22).
        sigma: image noise scale.

    Returns:
        ``(x', p')`` in the same layouts.
    """
    # Xc, h (eqs. 4-5), M = Hbar L_c (eq. 15)
    c0, h1, h2, m10, m11, m12, m20, m21, m22 = measurement_rows(x, att)
    # the rows of M with the innovations Xc (z - h) (the depth-scaled measurement), noise sigma^2
    return ud_update2(
        x, p, (m10, m11, m12), (m20, m21, m22), (z[0] - h1) * c0, (z[1] - h2) * c0, sigma * sigma
    )


def ud_update2(
    x: Sequence, p: Sequence, m1: Sequence, m2: Sequence, n1: Any, n2: Any, r: Any
) -> tuple[tuple, tuple]:
    """A 3-state Kalman update by two scalar measurements, in U D U^T form (the kernel of
    every 3-state filter here; floats or arrays, as ``update_components``).

    The measurements are y_i = m_i . (X - x) + noise of variance ``r`` (independent), with
    innovations ``n1``, ``n2`` against the estimate ``x``; they are applied one after the other
    (the second's innovation corrected for the first's update: exactly the joint update).
    P = U D U^T (pivots floored, ``_pivot``), each row by Bierman's update (``_bierman3``),
    P' rebuilt from the factors: symmetric positive definite by construction.

    Args:
        x: estimate (3 entries).
        p: covariance, 6 entries in ``layout.COV_INDEX`` order, positive definite.
        m1, m2: the two measurement rows (3 entries each).
        n1, n2: their innovations against ``x``.
        r: the noise variance of each, > 0.

    Returns:
        ``(x', p')`` in the same layouts.
    """
    x0, x1, x2 = x
    a, d, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    m10, m11, m12 = m1
    m20, m21, m22 = m2
    # P = U D U^T
    d2 = _pivot(f, f)
    u12, u02 = e / d2, c / d2
    d1 = _pivot(d - u12 * e, d)
    u01 = (b - u02 * e) / d1
    d0 = _pivot(a - u01 * u01 * d1 - u02 * c, a)
    # first row
    u01, u02, u12, d0, d1, d2, k0, k1, k2 = _bierman3(u01, u02, u12, d0, d1, d2, m10, m11, m12, r)
    # second row, its innovation against the estimate after the first
    u01, u02, u12, d0, d1, d2, j0, j1, j2 = _bierman3(u01, u02, u12, d0, d1, d2, m20, m21, m22, r)
    n2 = n2 - (m20 * k0 + m21 * k1 + m22 * k2) * n1
    new_x = (x0 + k0 * n1 + j0 * n2, x1 + k1 * n1 + j1 * n2, x2 + k2 * n1 + j2 * n2)
    # P' = U D U^T: P11, P22, P33, P12, P13, P23
    p12, p02 = u12 * d2, u02 * d2
    new_p = (
        d0 + u01 * u01 * d1 + u02 * p02,
        d1 + u12 * p12,
        d2,
        u01 * d1 + u02 * p12,
        p02,
        p12,
    )
    return new_x, new_p


OBSERVED_INFLATION = 1.0 + 2.0**-20
"""Factor on the diagonal of the covariance the observation publishes (``observed_covariance``)."""


def observed_covariance(p: Sequence, size: int) -> tuple:
    """The covariance as the observation publishes it: P with its diagonal times
    ``OBSERVED_INFLATION`` = 1 + 2^-20 (a relative 9.5e-7), so that it stays positive
    definite after the cast to float32.

    The cast changes each entry by at most u = 2^-24 of itself, and |P_ij| <= sqrt(P_ii P_jj),
    so in the correlation scaling D P D (D = diag(P)^-1/2) the rounding is a matrix of entries
    at most u (1 + 2^-20), of norm at most n u (1 + 2^-20), while the inflation adds 2^-20 I:
    PD survives for n <= 15 states (here 3 or 6), whatever P's condition number, as long as
    the entries are float32 normal numbers (variances above 1.2e-38; below, the relative
    rounding bound fails: ``v0_std`` is 0 or at least 1e-3 for that reason).

    Args:
        p: the covariance's entries, its ``size`` diagonal entries first (``COV_INDEX`` or
            ``COV6_INDEX`` order), floats or arrays.
        size: the number of states.

    Returns:
        The entries in the same order.
    """
    g = OBSERVED_INFLATION
    return tuple(v * g for v in p[:size]) + tuple(p[size:])


def nees_components(error: Sequence, p: Sequence) -> Real:
    """NEES e^T P^-1 e from the error (ex, ey, ez) [ft] and P's 6 entries (``COV_INDEX``)
    [ft^2], by P's U D U^T factorisation (the update's, ``ud_update2``: the same order and
    pivot floor): with P = U D U^T (U unit upper triangular) and y = U^-1 e,
    e^T P^-1 e = y0^2/d0 + y1^2/d1 + y2^2/d2 (equal to the quadratic form of the inverse in
    exact arithmetic; a sum of non-negative terms, so never negative).

    Accuracy: the factorisation is backward stable for a positive definite P (the computed
    factors are those of P + dP, ||dP|| of a few u ||P||, u = 2^-53), so the relative error is
    at most a few u cond(P) (|d(e^T P^-1 e)| <= ||dP|| ||P^-1|| e^T P^-1 e);
    ``tests/test_ekf.py`` checks 1e-14 cond(P) against a 50-digit reference on covariances of
    condition 1e5-1e14. The adjugate, P^-1 = adj(P) / det P, loses det P to cancellation
    once cond(P) passes about 1e8 (a negative NEES at 1e9).

    Only + - * / and ``abs``: floats (the single env) and arrays of one shape (the batched
    env) give the same numbers bit for bit, like ``update_components``. A pivot that rounding
    takes to 0 or below (P not numerically positive definite) is floored as in the update
    (``_pivot``), so the result is finite.

    Returns:
        e^T P^-1 e (dimensionless), a float or an array.
    """
    x, y, z = error
    a, d, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    # P = U D U^T (as ud_update2)
    d2 = _pivot(f, f)
    u12, u02 = e / d2, c / d2
    d1 = _pivot(d - u12 * e, d)
    u01 = (b - u02 * e) / d1
    d0 = _pivot(a - u01 * u01 * d1 - u02 * c, a)
    # y = U^-1 e (back substitution, U unit upper triangular)
    y2 = z
    y1 = y - u12 * y2
    y0 = x - u01 * y1 - u02 * y2
    return y0 * y0 / d0 + y1 * y1 / d1 + y2 * y2 / d2


# --------------------------------------------------------------------------------------------
# Filter models: what the envs run for each tracked point (the mission chooses)
# --------------------------------------------------------------------------------------------
class PositionFilter:
    """The paper's 3-state EKF of a stationary point's relative position X (eqs. 10-16).

    State X [ft] (3 entries), covariance 6 entries in ``COV_INDEX`` order [ft^2]; components
    are floats (one filter) or arrays of one shape (a batch), as in ``update_components``.
    """

    name = "ekf"
    size = 3
    """Entries of the estimate the observation publishes (X_hat [ft])."""
    state_size = 3
    """Entries of the state the envs store (``size`` first; more for a filter with an
    internal parametrisation, ``filters.InverseDepthFilter``)."""
    cov_size = 6
    """Entries of the covariance the observation publishes (the first of the stored ones)."""
    unseen_cov: tuple[float, ...] = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    """Placeholder covariance of a point not yet seen (never used, keeps the kernels finite)."""
    q = 0.0
    """No process noise: a stationary point's relative motion is the vehicle's, known."""

    def initial(self, position: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``(x, p)`` at first sight: X_hat = ``position`` [ft], P0 = p0_std^2 I [ft^2]."""
        p0 = p0_std * p0_std
        return tuple(position), (p0, p0, p0, 0.0, 0.0, 0.0)

    def placeholder(self, axis: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """A state the update may run on where its result is discarded (the batched env's
        rows not updated): ``initial``'s state at the point ``axis`` [ft] (the camera's unit
        boresight: 1 ft deep, so every projection is finite), as a point already measured."""
        return tuple(self.initial(axis, vehicle_velocity, p0_std)[0])

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Real
    ) -> tuple:
        """``(x^-, p^-)`` after a step d [s] with V_v(t_k) [ft/s] and a_v [ft/s^2] (eq. 10-11:
        X^- = X - V_v d - a d^2/2, P^- = P)."""
        return propagate_relative_components(x, vehicle_velocity, accel, d), p

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """``(x, p)`` after the image point ``z`` (eqs. 12-16, ``update_components``)."""
        return update_components(x, p, z, att, sigma)

    def position_cov(self, p: Sequence) -> Sequence:
        """The 6 entries (``COV_INDEX``) of the position block of ``p``: ``p`` itself."""
        return p

    def observed_cov(self, p: Sequence) -> tuple:
        """``p`` as the observation publishes it (``observed_covariance``, inlined: this runs
        every step)."""
        g = OBSERVED_INFLATION
        return (p[0] * g, p[1] * g, p[2] * g, p[3], p[4], p[5])


_K6 = [[0] * 6 for _ in range(6)]  # entry (i, j) of a 6 x 6 covariance -> its COV6_INDEX slot
for _k, (_i, _j) in enumerate(COV6_INDEX):
    _K6[_i][_j] = _K6[_j][_i] = _k


def predict6_components(
    x: Sequence, p: Sequence, accel: Sequence, d: Real, q: float = 0.0
) -> tuple[tuple, tuple]:
    """Prediction of the relative state x = [X; V] of a point moving at constant velocity (eq.
    3, 8-11 with V = V_t - V_v unknown): X^- = X + V d - a d^2/2, V^- = V - a d, P^- = Phi P
    Phi^T + Q with Phi = [[I, d I], [0, I]] and, for a white target acceleration of spectral
    density ``q`` [ft^2/s^3], Q = q [[d^3/3 I, d^2/2 I], [d^2/2 I, d I]].

    Args:
        x: (X, Y, Z, Vx, Vy, Vz) [ft, ft/s], floats or arrays; p: 21 entries (COV6_INDEX).
        accel: a_v held over the step [ft/s^2]; d: step [s].

    Returns:
        ``(x^-, p^-)`` in the same layouts.
    """
    x0, x1, x2, v0, v1, v2 = x
    a0, a1, a2 = accel
    h = 0.5 * d * d
    new_x = (
        x0 + v0 * d - h * a0, x1 + v1 * d - h * a1, x2 + v2 * d - h * a2,
        v0 - a0 * d, v1 - a1 * d, v2 - a2 * d,
    )  # fmt: skip
    K = _K6
    d2 = d * d
    out = list(p)
    for k, (i, j) in enumerate(COV6_INDEX):
        if i < 3 and j < 3:  # A' = A + d (B + B^T) + d^2 C
            out[k] = p[k] + d * (p[K[i][3 + j]] + p[K[j][3 + i]]) + d2 * p[K[3 + i][3 + j]]
        elif i < 3:  # B' = B + d C
            out[k] = p[k] + d * p[K[3 + i][j]]
    if q:
        for i in range(3):
            out[K[i][i]] = out[K[i][i]] + q * d2 * d / 3.0
            out[K[i][3 + i]] = out[K[i][3 + i]] + q * h
            out[K[3 + i][3 + i]] = out[K[3 + i][3 + i]] + q * d
    return new_x, tuple(out)


def update6_components(
    x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float
) -> tuple[tuple, tuple]:
    """EKF update of the 6-state [X; V] with the pinhole image of X (eqs. 12-16, H = [H_X, 0]),
    in U D U^T form: the construction of ``update_components`` (the scaled measurement
    Xc (z - h) = M X + noise of covariance sigma^2 I, its two rows applied in turn by
    Bierman's update, pivots floored at ``PIVOT_FLOOR``), P factored with the velocity states
    first so that the rows [M, 0] leave them out of the update's sums. Symmetric positive
    definite by construction, where the covariance form P - K H P loses definiteness at small
    sigma. Written out entry by entry in ``_ud6`` (generated by ``gen_ud6.py``); floats
    or arrays, as ``update_components``.

    Args:
        x: (X, Y, Z, Vx, Vy, Vz) [ft, ft/s]; p: 21 entries (COV6_INDEX) [ft^2, ft^2/s,
            ft^2/s^2], positive definite; z: image point; att: L_c row-major; sigma: image
            noise scale.

    Returns:
        ``(x', p')`` in the same layouts.
    """
    return update6_ud(x, p, z, att, sigma, _pivot)


class PositionVelocityFilter:
    """6-state EKF of a point moving at an unknown constant velocity: x = [X; V], X = X_t - X_v
    [ft], V = V_t - V_v [ft/s] (the paper's general relative state, eqs. 3, 8-16).

    Covariance: 21 entries in ``COV6_INDEX`` order. At first sight V_hat = -V_v (the prior
    mean of the target velocity is 0) with std ``v0_std`` [ft/s]; ``q`` is the spectral
    density of a white target acceleration [ft^2/s^3] in the prediction (0: none).
    """

    name = "ekf"
    size = 6
    state_size = 6
    cov_size = 21
    unseen_cov: tuple[float, ...] = (1.0,) * 6 + (0.0,) * 15

    def __init__(self, v0_std: float, q: float = 0.0) -> None:
        self.v0_std = float(v0_std)
        self.q = float(q)

    def initial(self, position: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``(x, p)`` at first sight: X_hat = ``position`` [ft], V_hat = -V_v [ft/s],
        P0 = diag(p0_std^2 I, v0_std^2 I)."""
        p0, v0 = p0_std * p0_std, self.v0_std * self.v0_std
        x = (*position, *(-v for v in vehicle_velocity))
        return x, (p0, p0, p0, v0, v0, v0) + (0.0,) * 15

    def placeholder(self, axis: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``PositionFilter.placeholder``: ``initial``'s state at the point ``axis`` [ft]."""
        return tuple(self.initial(axis, vehicle_velocity, p0_std)[0])

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Real
    ) -> tuple:
        """``(x^-, p^-)`` after a step (``predict6_components``; V_v is not needed: the
        relative velocity is part of the state)."""
        return predict6_components(x, p, accel, d, self.q)

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """``(x, p)`` after the image point ``z`` (``update6_components``)."""
        return update6_components(x, p, z, att, sigma)

    def position_cov(self, p: Sequence) -> Sequence:
        """The 6 entries (``COV_INDEX``) of the position block P_XX of ``p``."""
        K = _K6
        return (p[0], p[1], p[2], p[K[0][1]], p[K[0][2]], p[K[1][2]])

    def observed_cov(self, p: Sequence) -> tuple:
        """``p`` as the observation publishes it (``observed_covariance``)."""
        return observed_covariance(p, 6)


Filter = PositionFilter | PositionVelocityFilter
"""The filter models a mission may run for its points."""
