"""The paper's laws in matrix form and the collision cone on arrays: independent reference forms
the tests check the kernels of ``vision_guidance_env.guidance`` against (eqs. 18-44)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vision_guidance_env.guidance import (
    collision_cone_components,
    lq_gains,
)
from vision_guidance_env.ops import ARRAY_OPS

Array = NDArray[np.float64]


def lq_accel(
    rel_aim: Array,
    vehicle_velocity: Array,
    final_velocity: ArrayLike,
    T: ArrayLike,
    sx: float,
    sv: float,
) -> Array:
    """Closed-form LQ terminal acceleration a = k1 (X_aim - X_v) - k2 (V_v - V_f) (eq. 34, 43).

    With the estimate in place of the truth this is the estimated optimal law (eq. 20).

    Args:
        rel_aim: X_aim - X_v (for the rendezvous the estimated relative position X_hat),
            shape ``(..., 3)`` [ft].
        vehicle_velocity: V_v, shape ``(..., 3)`` [ft/s].
        final_velocity: desired terminal vehicle velocity V_f, broadcastable to ``(..., 3)``
            [ft/s] (0 for the rendezvous).
        T: time to go, shape ``(...)`` or scalar [s].
        sx, sv: terminal weights.

    Returns:
        a_v, shape ``(..., 3)`` [ft/s^2], on every axis (mask uncontrolled axes yourself).
    """
    k1, k2 = (np.asarray(k) for k in lq_gains(np.asarray(T, dtype=float), sx, sv))
    dv = vehicle_velocity - np.asarray(final_velocity, dtype=float)
    return np.asarray(k1[..., None] * rel_aim - k2[..., None] * dv)


def state_transition(T: float) -> Array:
    """e^{F T} = [[I, T I], [0, I]] for F = [[0, I], [0, 0]], shape ``(6, 6)`` (eq. 8)."""
    eye = np.eye(3)
    return np.block([[eye, float(T) * eye], [np.zeros((3, 3)), eye]])


def gramian(T: float, b_inv: ArrayLike) -> Array:
    """Gram(T) = int_0^T e^{F s} G B^-1 G^T e^{F^T s} ds (eq. 18), shape ``(6, 6)``.

    For G = [0; -I] this is [[T^3/3, T^2/2], [T^2/2, T]] (x) B^-1.

    Args:
        T: horizon [s].
        b_inv: B^-1, shape ``(3, 3)`` (use diag(0, 1, 1) for B = diag(inf, 1, 1)).
    """
    block = np.array([[T**3 / 3.0, T**2 / 2.0], [T**2 / 2.0, T]])
    return np.kron(block, np.asarray(b_inv, dtype=float))


_G = np.vstack([np.zeros((3, 3)), -np.eye(3)])  # (eq. 8)


def lq_accel_matrix(x: Array, x_f: Array, T: float, s_f: Array, b_inv: Array) -> Array:
    """Matrix form of the LQ terminal law (eq. 18 / 20), one state at a time.

    a = -B^-1 G^T e^{F^T T} S_f (I + Gram(T) S_f)^-1 (e^{F T} x - x_f).

    Args:
        x: relative state [X; V], shape ``(6,)`` [ft, ft/s].
        x_f: desired terminal relative state, shape ``(6,)``.
        T: time to go [s].
        s_f: terminal weight, shape ``(6, 6)``.
        b_inv: B^-1, shape ``(3, 3)``.

    Returns:
        a_v, shape ``(3,)`` [ft/s^2].
    """
    phi = state_transition(T)
    gram = gramian(T, b_inv)
    inner = np.linalg.solve(np.eye(6) + gram @ s_f, phi @ x - x_f)
    return -b_inv @ _G.T @ phi.T @ s_f @ inner  # (eq. 18)


def osa_b_matrix(T1: float, d: float, s_f: Array, b: Array) -> Array:
    """Matrix form of B_{k+1} (eq. 28), for B invertible (the rendezvous), shape ``(3, 3)``.

    B_{k+1} = G_k^T e^{F^T T1} (I + Gram(T1) S_f)^-T S_f e^{F T1} G_k + B d.
    """
    phi = state_transition(T1)
    gram = gramian(T1, np.linalg.inv(b))
    g_k = -np.vstack([0.5 * d * d * np.eye(3), d * np.eye(3)])  # (eq. 9)
    core = np.linalg.inv(np.eye(6) + gram @ s_f).T @ s_f
    return g_k.T @ phi.T @ core @ phi @ g_k + b * d  # (eq. 28)


def osa_s_matrix(P: Array, T1: float, s_f: Array, b_inv: Array) -> Array:
    """Matrix form of S_{k+1} = P^- W P^- (eq. 29), position block, shape ``(3, 3)``.

    W = [e^{F^T T1} S_f Gram(T1) S_f (I + Gram(T1) S_f)^-1 e^{F T1}]_{XX}.
    """
    phi = state_transition(T1)
    gram = gramian(T1, b_inv)
    w = phi.T @ s_f @ gram @ s_f @ np.linalg.inv(np.eye(6) + gram @ s_f) @ phi  # (eq. 29)
    return P @ w[:3, :3] @ P


def osa_weight_components(p: Sequence, coeff: Any, mask: Sequence) -> tuple:
    """S_{k+1} = coeff P E P (eq. 36) from P's 6 entries (``layout.COV_INDEX`` order, as the
    result); E = diag(mask)."""
    a, d, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    e0, e1, e2 = mask
    return (
        coeff * (a * e0 * a + b * e1 * b + c * e2 * c),
        coeff * (b * e0 * b + d * e1 * d + e * e2 * e),
        coeff * (c * e0 * c + e * e1 * e + f * e2 * f),
        coeff * (a * e0 * b + b * e1 * d + c * e2 * e),
        coeff * (a * e0 * c + b * e1 * e + c * e2 * f),
        coeff * (b * e0 * c + d * e1 * e + e * e2 * f),
    )


def collision_cone(
    rel_obstacle: Array,
    vehicle_velocity: Array,
    d_min: float,
    side_hint: Array | None = None,
    margin: float = 0.0,
) -> tuple[Array, Array]:
    """3-D collision cone test and aiming point (paper V.B.2, Fig. 8).

    In the plane of r = X_obs - X_v and V_v, the obstacle is critical when it is ahead
    (r . V_v > 0) and the angle between V_v and r is below the cone half angle
    alpha = asin(d / |r|), d = d_min + margin. The aiming point is the tangent point of the cone
    with the safety circle on the side V_v already leans to:
    X_ap - X_v = r + d (-sin(alpha) e_r + cos(alpha) e_perp).

    Choices the paper leaves open (documented in the obstacle env):
    * side when V_v is parallel to r: the side of ``side_hint`` (e.g. the waypoint), then the
      inertial +Z axis, then +Y, each made perpendicular to r;
    * estimate inside the safety circle (|r| <= d): not critical (the cone is undefined; the
      caller falls back to its nominal law), which reproduces the paper's behaviour of
      cutting slightly inside the circle with perfect estimates;
    * recomputed at every step from the current estimate and velocity (no memory).

    Computed by ``collision_cone_components`` on the components of the arrays.

    Args:
        rel_obstacle: estimated r, shape ``(..., 3)`` [ft].
        vehicle_velocity: V_v, shape ``(..., 3)`` [ft/s].
        d_min: minimum separation [ft].
        side_hint: vector whose perpendicular part picks the side when V_v is parallel to r,
            shape ``(..., 3)``, optional.
        margin: extra radius added to d_min for the aiming point [ft] (0 = the paper).

    Returns:
        ``(critical, rel_aim)``: boolean ``(...)`` and X_ap - X_v of shape ``(..., 3)`` [ft]
        (meaningful where critical; where |r| <= d it is r - d e_r).
    """
    r = np.asarray(rel_obstacle, dtype=float)
    v = np.asarray(vehicle_velocity, dtype=float)
    shape = np.broadcast_shapes(r.shape, v.shape)
    r, v = np.broadcast_to(r, shape), np.broadcast_to(v, shape)
    hint = None
    if side_hint is not None:
        hint = tuple(
            np.broadcast_to(np.asarray(side_hint, dtype=float), shape)[..., i] for i in range(3)
        )
    critical, aim = collision_cone_components(
        tuple(r[..., i] for i in range(3)),
        tuple(v[..., i] for i in range(3)),
        d_min + margin,
        hint,
        ARRAY_OPS,
    )
    return np.asarray(critical), np.stack(np.broadcast_arrays(*aim), axis=-1)
