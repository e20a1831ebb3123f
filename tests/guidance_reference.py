"""The paper's laws in matrix form and the collision cone on arrays: independent reference forms
the tests check the kernels of ``vision_guidance_env.guidance`` against (eqs. 18-44)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from policies.scripted import OSASuboptimalPolicy
from vision_guidance_env.camera import hbar, inv2, project, to_camera
from vision_guidance_env.guidance import (
    collision_cone_components,
    lq_gains,
    lq_lambda,
    osa_gradient_components,
    osa_s,
    osa_scale,
)
from vision_guidance_env.layout import COV_INDEX, unpack_covariance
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


# --------------------------------------------------------------------------------------------
# The one-step-ahead maneuver in matrix form, and with a finite-difference gradient
# --------------------------------------------------------------------------------------------
def osa_weight(P: Array, T1: ArrayLike, sx: float, sv: float, axis_mask: ArrayLike) -> Array:
    """Scalar form S_{k+1} = (s / Lambda(T1)) P E P (eq. 36), shape ``(..., 3, 3)``.

    Args:
        P: predicted position covariance P^-_{k+1}, shape ``(..., 3, 3)`` [ft^2].
        T1: time to go after the step, shape ``(...)`` or scalar [s].
        axis_mask: diagonal of E, shape ``(3,)`` (1 on controlled axes).
    """
    T1a = np.asarray(T1, dtype=float)
    coeff = np.asarray(osa_s(T1a, sx, sv) / lq_lambda(T1a, sx, sv))
    pe = P * np.asarray(axis_mask, dtype=float)  # P E
    return np.asarray(coeff[..., None, None] * (pe @ P))


def _osa_terms(
    pred_estimate: Array, P: Array, S: Array, attitude: Array, sigma: float
) -> tuple[Array, Array, Array, Array, Array]:
    xc = to_camera(attitude, pred_estimate)
    hb = hbar(project(xc))  # (..., 2, 3)
    pc = attitude @ P @ np.swapaxes(attitude, -1, -2)  # Pc = L_c P L_c^T
    sc = attitude @ S @ np.swapaxes(attitude, -1, -2)  # Sc = L_c S L_c^T
    hbt = np.swapaxes(hb, -1, -2)
    gamma = hb @ pc @ hbt  # Gamma = Hbar Pc Hbar^T + sigma^2 I
    gamma[..., 0, 0] += sigma**2
    gamma[..., 1, 1] += sigma**2
    return xc, hb, pc, sc, gamma


def osa_objective(pred_estimate: Array, P: Array, S: Array, attitude: Array, sigma: float) -> Array:
    """Expected cost decrease of the next update, f = tr[Sc Hbar^T Gamma^-1 Hbar] (eq. 30, 38).

    Equal to tr[S H^T (H P H^T + R)^-1 H] because the 1/Xc factors cancel when R uses the
    predicted depth.

    Args:
        pred_estimate: X_hat^-_{k+1}(Delta_a), shape ``(..., 3)`` [ft].
        P: P^-_{k+1}, shape ``(..., 3, 3)`` [ft^2].
        S: S_{k+1}, shape ``(..., 3, 3)``.
        attitude: L_c(t_{k+1}), shape ``(..., 3, 3)``.
        sigma: image noise scale.

    Returns:
        f, shape ``(...)``.
    """
    _, hb, _, sc, gamma = _osa_terms(pred_estimate, P, S, attitude, sigma)
    m = sc @ np.swapaxes(hb, -1, -2) @ inv2(gamma) @ hb
    return np.trace(m, axis1=-2, axis2=-1)


def _entries(M: Array) -> tuple:
    """The 6 entries of symmetric ``(..., 3, 3)`` matrices in ``COV_INDEX`` order."""
    return tuple(M[..., i, j] for i, j in COV_INDEX)


def osa_gradient(
    pred_estimate: Array, P: Array, S: Array, attitude: Array, sigma: float, d: ArrayLike
) -> Array:
    """Analytic gradient of f with respect to Delta_a (eqs. 38-40, corrected), on arrays.

    X_hat^-(Delta_a) = X_hat*^- - (d^2/2) Delta_a, so with dHbar_i = d^2/(2 Xc) [Hbar L_c e_i,
    0, 0] and dGamma_i = dHbar_i Pc Hbar^T + Hbar Pc dHbar_i^T:
    df/dDelta_a_i = 2 tr[Sc Hbar^T Gamma^-1 dHbar_i] - tr[Hbar Sc Hbar^T Gamma^-1 dGamma_i
    Gamma^-1]. Writing dHbar_i = v_i e_1^T, both traces reduce to vector products:
    grad = (d^2 / Xc) (Hbar L_c)^T (Gamma^-1 Hbar Sc e_1 - Q Hbar Pc e_1),
    Q = Gamma^-1 Hbar Sc Hbar^T Gamma^-1. L_c is held fixed. Computed by
    ``osa_gradient_components``.

    Returns:
        grad f, shape ``(..., 3)`` [1/(ft/s^2) units of f].
    """
    x = np.moveaxis(np.asarray(pred_estimate, dtype=float), -1, 0)
    L = np.asarray(attitude, dtype=float)
    att = tuple(L[..., i, j] for i in range(3) for j in range(3))
    grad = osa_gradient_components(
        tuple(x),
        _entries(np.asarray(P, float)),
        _entries(np.asarray(S, float)),
        att,
        sigma,
        np.asarray(d, dtype=float),
    )
    return np.stack(np.broadcast_arrays(*grad), axis=-1)


def osa_gradient_fd(
    pred_estimate: Array,
    P: Array,
    S: Array,
    attitude: Array,
    sigma: float,
    d: float,
    step: float | None = None,
) -> Array:
    """Central finite-difference gradient of f (test path for ``osa_gradient``), one filter.

    Args:
        step: perturbation of Delta_a [ft/s^2]; ``None`` scales it to the geometry,
            2e-5 |Xc| / d^2 (a relative perturbation of the predicted position of 1e-5).

    Returns:
        grad f, shape ``(3,)``.
    """
    if step is None:
        depth = abs(float(to_camera(attitude, pred_estimate)[..., 0]))
        step = 2e-5 * max(depth, 1.0) / (d * d)
    grad = np.empty(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = step
        plus = osa_objective(pred_estimate - 0.5 * d * d * e, P, S, attitude, sigma)
        minus = osa_objective(pred_estimate + 0.5 * d * d * e, P, S, attitude, sigma)
        grad[i] = (plus - minus) / (2.0 * step)
    return grad


def osa_delta_a(
    pred_estimate: Array,
    P: Array,
    attitude: Array,
    T1: ArrayLike,
    d: float,
    sx: float,
    sv: float,
    sigma: float,
    axis_mask: ArrayLike = (1.0, 1.0, 1.0),
    gradient: str = "analytic",
) -> Array:
    """OSA extra maneuver Delta_a = 1/2 B_{k+1}^-1 grad f |_{Delta_a=0} (eq. 32, 36-38).

    Per controlled axis Delta_a = (Lambda(T1) / (2 beta)) df/dDelta_a; zero on uncontrolled
    axes. The caller sets it to zero where no measurement is expected at t_{k+1}. At the last
    step T1 = 0, so s = 0 and Delta_a = 0.

    Args:
        pred_estimate: X_hat*^-_{k+1}, the prediction under the EO acceleration, ``(..., 3)``.
        P: P^-_{k+1} = P_k, shape ``(..., 3, 3)`` [ft^2].
        attitude: L_c(t_{k+1}), shape ``(..., 3, 3)``.
        T1: t_f - t_{k+1} >= 0, shape ``(...)`` or scalar [s].
        d: step [s].
        sx, sv: terminal weights.
        sigma: image noise scale.
        axis_mask: diagonal of E (1 on controlled axes).
        gradient: ``"analytic"`` or ``"fd"`` (central differences; one filter only).

    Returns:
        Delta_a, shape ``(..., 3)`` [ft/s^2].
    """
    mask = np.asarray(axis_mask, dtype=float)
    T1a = np.maximum(np.asarray(T1, dtype=float), 0.0)
    S = osa_weight(P, T1a, sx, sv, mask)  # (eq. 36)
    if gradient == "analytic":
        grad = osa_gradient(pred_estimate, P, S, attitude, sigma, d)
    elif gradient == "fd":
        grad = osa_gradient_fd(pred_estimate, P, S, attitude, sigma, d)
    else:
        raise ValueError(f"gradient must be 'analytic' or 'fd', got {gradient!r}")
    scale = np.asarray(osa_scale(T1a, d, sx, sv))  # (eq. 32, 36)
    return scale[..., None] * grad * mask


class FiniteDifferenceOSA(OSASuboptimalPolicy):
    """The OSA law with Delta_a from ``osa_delta_a(gradient="fd")``: central differences of
    the matrix objective, one filter at a time, in place of the analytic kernel (3-state
    filter only)."""

    def _osa_delta(
        self, pred: tuple, p6: tuple, att: tuple, T1: Any, d: Any, sx: Any, sv: Any, ops: Any
    ) -> tuple:
        n = int(np.size(pred[0]))

        def rows(values: tuple) -> Array:
            return np.stack([np.broadcast_to(np.asarray(v, float), (n,)) for v in values], -1)

        P = unpack_covariance(rows(tuple(p6)))
        L, x = rows(att).reshape(n, 3, 3), rows(pred)
        T1a, da = rows((T1,))[:, 0], rows((d,))[:, 0]
        sxa, sva = rows((sx,))[:, 0], rows((sv,))[:, 0]
        m = self.mission
        out = np.stack(
            [
                osa_delta_a(
                    x[i], P[i], L[i], T1a[i], float(da[i]), float(sxa[i]), float(sva[i]),
                    m.sigma, m.axis_mask, gradient="fd",
                )
                for i in range(n)
            ]
        )  # fmt: skip
        if isinstance(pred[0], float):
            return tuple(float(v) for v in out[0])
        return tuple(out[:, i] for i in range(3))
