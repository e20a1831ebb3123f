"""Position-only extended Kalman filter of a stationary point seen by a pinhole camera.

The state is the relative position X = X_t - X_v [ft] (3 states); the relative velocity is
-V_v, known from the vehicle's own navigation, so the prediction is exact and adds no process
noise (paper V.A: "the EKF is formulated to estimate only the relative position").

Structure follows the usual predict / update split. Both steps broadcast over leading batch
axes: an estimate has shape ``(..., 3)`` [ft], a covariance ``(..., 3, 3)`` [ft^2], an image
point ``(..., 2)``, a camera attitude ``(..., 3, 3)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.camera import innovation_terms, to_camera
from vision_guidance_env.dynamics import propagate_relative_components, propagate_relative_position
from vision_guidance_env.layout import COV6_INDEX, COV_INDEX

Array = NDArray[np.float64]


def predict(estimate: Array, vehicle_velocity: Array, accel: Array, dt: float) -> Array:
    """EKF prediction of the relative position (eq. 10): X^- = X + V d - a d^2/2, V = -V_v.

    The position covariance is unchanged (eq. 11 with the position-only state: P^- = P).

    Args:
        estimate: updated estimate X_hat_k, shape ``(..., 3)`` [ft].
        vehicle_velocity: V_v(t_k), shape ``(..., 3)`` [ft/s].
        accel: a_v(t_k) held over the step, shape ``(..., 3)`` [ft/s^2].
        dt: step d [s].

    Returns:
        X_hat^-_{k+1}, shape ``(..., 3)`` [ft].
    """
    return propagate_relative_position(estimate, vehicle_velocity, accel, dt)


def update_components(
    x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float
) -> tuple[tuple, tuple]:
    """EKF update (eqs. 12-16, Joseph form) written entry by entry: the fast kernel.

    Works unchanged on Python floats (one filter: about 250 float operations, no numpy call)
    and on numpy arrays of any common shape (a batch: one vectorised operation per entry), so
    the single and the batched envs share this one implementation.

    With Xc = L_c X_hat, h = [Yc/Xc, Zc/Xc] and M = Hbar L_c (so H = M / Xc, eq. 15) and
    R = sigma^2/Xc^2 I (eq. 16), the depth cancels: G = M P M^T + sigma^2 I = Xc^2 (H P H^T + R),
    K = Xc P M^T G^-1 (eq. 14), K H = Q M with Q = P M^T G^-1, K R K^T = sigma^2 Q Q^T, so
    X_hat' = X_hat + Xc Q (z - h) (eq. 12) and P' = (I - Q M) P (I - Q M)^T + sigma^2 Q Q^T
    (eq. 13, Joseph form), symmetric by construction (only the upper triangle is computed).

    Args:
        x: predicted estimate (x, y, z) [ft].
        p: predicted covariance, its 6 entries in ``layout.COV_INDEX`` order
            (P11, P22, P33, P12, P13, P23) [ft^2].
        z: image point (zy, zz).
        att: camera attitude L_c row by row (l00, l01, l02, l10, ..., l22).
        sigma: image noise scale.

    Returns:
        ``(x', p')`` in the same layouts.
    """
    x0, x1, x2 = x
    a, d, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    s2 = sigma * sigma
    # Xc, h (eqs. 4-5), M = Hbar L_c (eq. 15), U = P M^T, G = M P M^T + sigma^2 I
    c0, h1, h2, m10, m11, m12, m20, m21, m22, u01, u11, u21, u02, u12, u22, g11, g12, g22 = (
        innovation_terms(x, p, att, s2)
    )
    det = g11 * g22 - g12 * g12
    i11, i12, i22 = g22 / det, -g12 / det, g11 / det  # G^-1
    # Q = U G^-1 = K / Xc (eq. 14)
    q01, q02 = u01 * i11 + u02 * i12, u01 * i12 + u02 * i22
    q11, q12 = u11 * i11 + u12 * i12, u11 * i12 + u12 * i22
    q21, q22 = u21 * i11 + u22 * i12, u21 * i12 + u22 * i22
    n1 = (z[0] - h1) * c0  # Xc (z - h)
    n2 = (z[1] - h2) * c0
    new_x = (x0 + q01 * n1 + q02 * n2, x1 + q11 * n1 + q12 * n2, x2 + q21 * n1 + q22 * n2)
    # A = I - Q M (= I - K H)
    a00 = 1.0 - (q01 * m10 + q02 * m20)
    a01 = -(q01 * m11 + q02 * m21)
    a02 = -(q01 * m12 + q02 * m22)
    a10 = -(q11 * m10 + q12 * m20)
    a11 = 1.0 - (q11 * m11 + q12 * m21)
    a12 = -(q11 * m12 + q12 * m22)
    a20 = -(q21 * m10 + q22 * m20)
    a21 = -(q21 * m11 + q22 * m21)
    a22 = 1.0 - (q21 * m12 + q22 * m22)
    # B = A P
    b00, b01, b02 = (
        a00 * a + a01 * b + a02 * c,
        a00 * b + a01 * d + a02 * e,
        a00 * c + a01 * e + a02 * f,
    )
    b10, b11, b12 = (
        a10 * a + a11 * b + a12 * c,
        a10 * b + a11 * d + a12 * e,
        a10 * c + a11 * e + a12 * f,
    )
    b20, b21, b22 = (
        a20 * a + a21 * b + a22 * c,
        a20 * b + a21 * d + a22 * e,
        a20 * c + a21 * e + a22 * f,
    )
    # P' = B A^T + sigma^2 Q Q^T (eq. 13, Joseph form): P11, P22, P33, P12, P13, P23
    new_p = (
        b00 * a00 + b01 * a01 + b02 * a02 + s2 * (q01 * q01 + q02 * q02),
        b10 * a10 + b11 * a11 + b12 * a12 + s2 * (q11 * q11 + q12 * q12),
        b20 * a20 + b21 * a21 + b22 * a22 + s2 * (q21 * q21 + q22 * q22),
        b00 * a10 + b01 * a11 + b02 * a12 + s2 * (q01 * q11 + q02 * q12),
        b00 * a20 + b01 * a21 + b02 * a22 + s2 * (q01 * q21 + q02 * q22),
        b10 * a20 + b11 * a21 + b12 * a22 + s2 * (q11 * q21 + q12 * q22),
    )
    return new_x, new_p


def update(
    estimate: Array,
    covariance: Array,
    measurement: Array,
    attitude: Array,
    sigma: float,
) -> tuple[Array, Array]:
    """EKF measurement update with the pinhole model (eqs. 12-16), Joseph form, on arrays.

    H = (1/Xc_hat) [-h, I] L_c (eq. 15) and R = sigma^2/Xc_hat^2 I (eq. 16) use the predicted
    depth Xc_hat. K = P H^T (H P H^T + R)^-1 (eq. 14), X_hat = X_hat^- + K (z - h(X_c_hat))
    (eq. 12), P = (I - K H) P (I - K H)^T + K R K^T (eq. 13 in Joseph form, which keeps P
    symmetric positive definite); the result is exactly symmetric. Computed by
    ``update_components`` on the entries of the arrays.

    The caller gates the update: it must only be applied where the predicted depth is positive
    (and the point was seen); elsewhere keep the prediction.

    Args:
        estimate: predicted estimate X_hat^-, shape ``(..., 3)`` [ft].
        covariance: predicted covariance P^-, shape ``(..., 3, 3)`` [ft^2].
        measurement: image point z, shape ``(..., 2)``.
        attitude: camera attitude L_c at the measurement time, shape ``(..., 3, 3)``.
        sigma: image noise scale (R = sigma^2/Xc^2 I).

    Returns:
        ``(estimate, covariance)`` after the update, shapes ``(..., 3)`` and ``(..., 3, 3)``.
    """
    x = np.moveaxis(np.asarray(estimate, dtype=float), -1, 0)
    P = np.asarray(covariance, dtype=float)
    p = tuple(P[..., i, j] for i, j in COV_INDEX)
    z = np.moveaxis(np.asarray(measurement, dtype=float), -1, 0)
    L = np.asarray(attitude, dtype=float)
    att = tuple(L[..., i, j] for i in range(3) for j in range(3))
    new_x, new_p = update_components(tuple(x), p, tuple(z), att, sigma)
    shape = np.broadcast_shapes(*(np.shape(v) for v in new_p))
    out_x = np.stack(np.broadcast_arrays(*new_x), axis=-1)
    out_p = np.empty(shape + (3, 3))
    for (i, j), v in zip(COV_INDEX, new_p, strict=True):
        out_p[..., i, j] = v
        out_p[..., j, i] = v
    return out_x, out_p


def nees_components(error: Sequence, p: Sequence) -> Any:
    """NEES e^T P^-1 e from the error (ex, ey, ez) and P's 6 entries (``COV_INDEX``), by the
    adjugate.

    Works on floats and on arrays, like ``update_components``.
    """
    x, y, z = error
    a, d, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    i00, i01, i02 = d * f - e * e, c * e - b * f, b * e - c * d
    i11, i12, i22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * i00 + b * i01 + c * i02
    quad = i00 * x * x + i11 * y * y + i22 * z * z + 2.0 * (i01 * x * y + i02 * x * z + i12 * y * z)
    return quad / det


def nees(error: Array, covariance: Array) -> Array:
    """Normalised estimation error squared e^T P^-1 e, shapes ``(..., 3)``, ``(..., 3, 3)``."""
    e = np.moveaxis(np.asarray(error, dtype=float), -1, 0)
    P = np.asarray(covariance, dtype=float)
    p = tuple(P[..., i, j] for i, j in COV_INDEX)
    return np.asarray(nees_components(tuple(e), p))


def expected_depth(attitude: Array, estimate: Array) -> Array:
    """Predicted depth Xc_hat = (L_c X_hat)_x [ft], shape ``(...)``."""
    return to_camera(attitude, estimate)[..., 0]


# --------------------------------------------------------------------------------------------
# Filter models: what the envs run for each tracked point (the mission chooses)
# --------------------------------------------------------------------------------------------
class PositionFilter:
    """The paper's 3-state EKF of a stationary point's relative position X (eqs. 10-16).

    State X [ft] (3 entries), covariance 6 entries in ``COV_INDEX`` order [ft^2]; components
    are floats (one filter) or arrays of one shape (a batch), as in ``update_components``.
    """

    size = 3
    """Entries of the state."""
    unseen_cov: tuple[float, ...] = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    """Placeholder covariance of a point not yet seen (never used, keeps the kernels finite)."""

    def initial(self, position: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``(x, p)`` at first sight: X_hat = ``position`` [ft], P0 = p0_std^2 I [ft^2]."""
        p0 = p0_std * p0_std
        return tuple(position), (p0, p0, p0, 0.0, 0.0, 0.0)

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Any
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


_K6 = [[0] * 6 for _ in range(6)]  # entry (i, j) of a 6 x 6 covariance -> its COV6_INDEX slot
for _k, (_i, _j) in enumerate(COV6_INDEX):
    _K6[_i][_j] = _K6[_j][_i] = _k


def predict6_components(
    x: Sequence, p: Sequence, accel: Sequence, d: Any, q: float = 0.0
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
    """EKF update of the 6-state [X; V] with the pinhole image of X (eqs. 12-16, H = [H_X, 0]).

    With M = [-h, I] L_c (H_X = M / Xc), U = P [M, 0]^T (6 x 2), G = M P_XX M^T + sigma^2 I
    and Q = U G^-1 (= K / Xc): x' = x + Xc Q (z - h); the Joseph form
    (I - Q [M, 0]) P (I - Q [M, 0])^T + sigma^2 Q Q^T, evaluated through its rank-2 structure
    as P - Q U^T - U Q^T + Q G Q^T (the same matrix; only the upper triangle is computed).
    Floats or arrays, as ``update_components``.
    """
    K = _K6
    pxx = (p[0], p[1], p[2], p[K[0][1]], p[K[0][2]], p[K[1][2]])  # P_XX
    c0, h1, h2, m10, m11, m12, m20, m21, m22, u01, u11, u21, u02, u12, u22, g11, g12, g22 = (
        innovation_terms(x[:3], pxx, att, sigma * sigma)
    )
    # the velocity rows of U = P [M, 0]^T
    u1 = [u01, u11, u21]
    u2 = [u02, u12, u22]
    for i in range(3, 6):
        pi0, pi1, pi2 = p[K[i][0]], p[K[i][1]], p[K[i][2]]
        u1.append(pi0 * m10 + pi1 * m11 + pi2 * m12)
        u2.append(pi0 * m20 + pi1 * m21 + pi2 * m22)
    det = g11 * g22 - g12 * g12
    i11, i12, i22 = g22 / det, -g12 / det, g11 / det  # G^-1
    q1 = [a * i11 + b * i12 for a, b in zip(u1, u2, strict=True)]  # Q = U G^-1
    q2 = [a * i12 + b * i22 for a, b in zip(u1, u2, strict=True)]
    n1, n2 = (z[0] - h1) * c0, (z[1] - h2) * c0  # Xc (z - h)
    new_x = tuple(x[i] + q1[i] * n1 + q2[i] * n2 for i in range(6))  # (eq. 12)
    # Q G (row i): G symmetric
    r1 = [a * g11 + b * g12 for a, b in zip(q1, q2, strict=True)]
    r2 = [a * g12 + b * g22 for a, b in zip(q1, q2, strict=True)]
    new_p = tuple(
        p[k]
        - (q1[i] * u1[j] + q2[i] * u2[j])
        - (u1[i] * q1[j] + u2[i] * q2[j])
        + (r1[i] * q1[j] + r2[i] * q2[j])
        for k, (i, j) in enumerate(COV6_INDEX)
    )  # (eq. 13, Joseph form)
    return new_x, new_p


class PositionVelocityFilter:
    """6-state EKF of a point moving at an unknown constant velocity: x = [X; V], X = X_t - X_v
    [ft], V = V_t - V_v [ft/s] (the paper's general relative state, eqs. 3, 8-16).

    Covariance: 21 entries in ``COV6_INDEX`` order. At first sight V_hat = -V_v (the prior
    mean of the target velocity is 0) with std ``v0_std`` [ft/s]; ``q`` is the spectral
    density of a white target acceleration [ft^2/s^3] in the prediction (0: none).
    """

    size = 6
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

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Any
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


Filter = PositionFilter | PositionVelocityFilter
"""The filter models a mission may run for its points."""
