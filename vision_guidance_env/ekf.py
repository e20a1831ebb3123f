"""Position-only extended Kalman filter of a stationary point seen by a pinhole camera.

The state is the relative position X = X_t - X_v [ft] (3 states); the relative velocity is
-V_v, known from the vehicle's own navigation, so the prediction is exact and adds no process
noise (paper V.A: "the EKF is formulated to estimate only the relative position").

Structure follows the usual predict / update split. Both steps broadcast over leading batch
axes: an estimate has shape ``(..., 3)`` [ft], a covariance ``(..., 3, 3)`` [ft^2], an image
point ``(..., 2)``, a camera attitude ``(..., 3, 3)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.camera import hbar, inv2, project, to_camera
from vision_guidance_env.dynamics import propagate_relative_position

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


def update(
    estimate: Array,
    covariance: Array,
    measurement: Array,
    attitude: Array,
    sigma: float,
) -> tuple[Array, Array]:
    """EKF measurement update with the pinhole model (eqs. 12-16), Joseph form.

    H = (1/Xc_hat) [-h, I] L_c (eq. 15) and R = sigma^2/Xc_hat^2 I (eq. 16) use the predicted
    depth Xc_hat. K = P H^T (H P H^T + R)^-1 (eq. 14), X_hat = X_hat^- + K (z - h(X_c_hat))
    (eq. 12), P = (I - K H) P (I - K H)^T + K R K^T (eq. 13 in Joseph form, which keeps P
    symmetric positive definite); the result is symmetrised exactly.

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
    xc = to_camera(attitude, estimate)
    depth = xc[..., 0]
    h = project(xc)
    jac = hbar(h) @ attitude / depth[..., None, None]  # (eq. 15) [1/ft]
    r = (sigma / depth) ** 2  # (eq. 16), R = r I
    pht = covariance @ np.swapaxes(jac, -1, -2)  # (..., 3, 2)
    s = jac @ pht  # H P H^T, (..., 2, 2)
    s[..., 0, 0] += r
    s[..., 1, 1] += r
    s_inv = inv2(s)
    gain = pht @ s_inv  # (eq. 14), (..., 3, 2)
    innovation = measurement - h
    new_estimate = estimate + np.einsum("...ij,...j->...i", gain, innovation)  # (eq. 12)
    ikh = np.eye(3) - gain @ jac
    new_cov = ikh @ covariance @ np.swapaxes(ikh, -1, -2)  # (eq. 13), Joseph form
    new_cov = new_cov + r[..., None, None] * (gain @ np.swapaxes(gain, -1, -2))
    new_cov = 0.5 * (new_cov + np.swapaxes(new_cov, -1, -2))
    return new_estimate, new_cov


def nees(error: Array, covariance: Array) -> Array:
    """Normalised estimation error squared e^T P^-1 e, shapes ``(..., 3)``, ``(..., 3, 3)``."""
    sol = np.linalg.solve(covariance, error[..., None])[..., 0]
    return np.sum(error * sol, axis=-1)


def expected_depth(attitude: Array, estimate: Array) -> Array:
    """Predicted depth Xc_hat = (L_c X_hat)_x [ft], shape ``(...)``."""
    return to_camera(attitude, estimate)[..., 0]
