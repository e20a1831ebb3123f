"""The paper's 3-state EKF on arrays of any leading batch shape, for the tests: an estimate
``(..., 3)`` [ft], a covariance ``(..., 3, 3)`` [ft^2], an image point ``(..., 2)``, a camera
attitude ``(..., 3, 3)``; each computed by the filter's own component kernels
(``vision_guidance_env.filters.ekf``) on the arrays' entries."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.camera import to_camera
from vision_guidance_env.dynamics import propagate_relative_position
from vision_guidance_env.filters.ekf import nees_components, update_components
from vision_guidance_env.layout import COV_INDEX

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
    """EKF measurement update with the pinhole model (eqs. 12-16) on arrays.

    H = (1/Xc_hat) [-h, I] L_c (eq. 15) and R = sigma^2/Xc_hat^2 I (eq. 16) use the predicted
    depth Xc_hat. K = P H^T (H P H^T + R)^-1 (eq. 14), X_hat = X_hat^- + K (z - h(X_c_hat))
    (eq. 12), P = (I - K H) P (eq. 13), computed in U D U^T form, which keeps P symmetric
    positive definite; the result is exactly symmetric. Computed by ``update_components`` on
    the entries of the arrays.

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


def nees(error: Array, covariance: Array) -> Array:
    """Normalised estimation error squared e^T P^-1 e, shapes ``(..., 3)``, ``(..., 3, 3)``."""
    e = np.moveaxis(np.asarray(error, dtype=float), -1, 0)
    P = np.asarray(covariance, dtype=float)
    p = tuple(P[..., i, j] for i, j in COV_INDEX)
    return np.asarray(nees_components(tuple(e), p))


def expected_depth(attitude: Array, estimate: Array) -> Array:
    """Predicted depth Xc_hat = (L_c X_hat)_x [ft], shape ``(...)``."""
    return to_camera(attitude, estimate)[..., 0]
