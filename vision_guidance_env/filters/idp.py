"""The anchored inverse-depth filter (``filter="idp"``; Civera, Davison and Montiel, IEEE
T-RO 2008): ``InverseDepthFilter`` (3-state) and ``InverseDepthPositionVelocityFilter`` (the
moving target's [X; V], its velocity scaled by the inverse depth); the package docstring
gives the parametrisation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from vision_guidance_env.camera import measurement_rows
from vision_guidance_env.dynamics import propagate_relative_components
from vision_guidance_env.filters._ud6 import idp6_congruence, recentre6_congruence, update6_full
from vision_guidance_env.filters.ekf import (
    _K6,
    PositionVelocityFilter,
    _pivot,
    predict6_components,
    ud_update2,
)
from vision_guidance_env.filters.published import (
    DEPTH_FLOOR,
    _first_or_tracked,
    _floor6,
    _PublishedFirst,
    _sqrt,
    condition_floor,
)

RHO_MIN = 1e-5
"""Smallest inverse depth the ``"idp"`` filter keeps [1/ft] (100,000 ft): an update that
would take rho to 0 or below (the point at or beyond infinity) is floored here; its covariance
is not changed."""


RHO_PUBLISHED = 1e-3
"""Smallest inverse depth the ``"idp"`` filter publishes [1/ft] (1000 ft; ``idp_cartesian``)."""


SPREAD_PUBLISHED = 0.1
"""The published inverse depth is at least this times its std (``idp_cartesian``)."""


RHO_MIN_MOVING = RHO_PUBLISHED
"""Smallest inverse depth the moving target's ``"idp"`` filter keeps [1/ft] (1000 ft; the
missions' points are within about 200 ft). Its depth-scaled noise sigma^2 rho^2 makes a point
the filter puts far away look nearly noiseless: with this set to ``RHO_MIN`` (1e5 ft), EO's
runs with the gimbal camera reached published covariances of condition 1e13 (a negative
NEES in the batched env's diagnostics, seed 3)."""


def _congruence(j: Sequence, p: Sequence) -> tuple:
    """J P J^T of a 3x3 ``j`` (9 entries row by row) and a symmetric ``p`` (6 entries), as
    6 entries (``COV_INDEX``); written out (the single env's step: no loop, no call)."""
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = j
    a, d, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    # W = J P, row by row
    w00, w01, w02 = (
        j00 * a + j01 * b + j02 * c,
        j00 * b + j01 * d + j02 * e,
        j00 * c + j01 * e + j02 * f,
    )
    w10, w11, w12 = (
        j10 * a + j11 * b + j12 * c,
        j10 * b + j11 * d + j12 * e,
        j10 * c + j11 * e + j12 * f,
    )
    w20, w21, w22 = (
        j20 * a + j21 * b + j22 * c,
        j20 * b + j21 * d + j22 * e,
        j20 * c + j21 * e + j22 * f,
    )
    return (
        w00 * j00 + w01 * j01 + w02 * j02,
        w10 * j10 + w11 * j11 + w12 * j12,
        w20 * j20 + w21 * j21 + w22 * j22,
        w00 * j10 + w01 * j11 + w02 * j12,
        w00 * j20 + w01 * j21 + w02 * j22,
        w10 * j20 + w11 * j21 + w12 * j22,
    )


def anchor_frame(x: Any, y: Any, z: Any) -> tuple:
    """An orthonormal frame (u0, v1, v2) with u0 along (x, y, z) (nonzero): v1 across it and
    the helper axis (Z, or X where u0 is within 26 deg of Z), v2 = u0 x v1. 9 entries."""
    r = _sqrt(x * x + y * y + z * z)
    u = (x / r, y / r, z / r)
    w = (abs(u[2]) < 0.9) * 1.0  # helper axis: Z (w = 1) or X (w = 0), no branch
    a = (1.0 - w, 0.0 * w, w)
    v1 = (a[1] * u[2] - a[2] * u[1], a[2] * u[0] - a[0] * u[2], a[0] * u[1] - a[1] * u[0])
    n = _sqrt(v1[0] * v1[0] + v1[1] * v1[1] + v1[2] * v1[2])
    v1 = (v1[0] / n, v1[1] / n, v1[2] / n)
    v2 = (u[1] * v1[2] - u[2] * v1[1], u[2] * v1[0] - u[0] * v1[2], u[0] * v1[1] - u[1] * v1[0])
    return (*u, *v1, *v2)


def idp_cartesian(s: Sequence, anchor: Sequence, frame: Sequence, ps: Sequence) -> tuple:
    """``(X_hat, P)``: the Cartesian relative estimate [ft] and its covariance [ft^2] (6
    entries) of an inverse-depth state ``s`` = (alpha, beta, rho), anchor B [ft], frame
    (u0, v1, v2) (9 entries) and covariance ``ps`` of s: X = B + (u0 + alpha v1 + beta v2) /
    rho, P = J P_s J^T (first order), both at rho_pub = max(rho, ``RHO_PUBLISHED``,
    ``SPREAD_PUBLISHED`` std(rho)): a point the filter puts beyond 1000 ft (none of the
    missions' points is beyond about 200 ft), or whose inverse depth is within a tenth of its
    std of 0 (the point at infinity), is published nearer, which bounds the published depth
    std by 1e4 ft (variances within the observation's 1e9 ft^2, where a clip would break
    definiteness) and keeps P's condition within about 1e6 times P_s's (with the frame
    centred on the estimate, alpha = beta = 0, J is a rotation times diag(1/rho, 1/rho,
    1/rho^2)); the filter's own state s is unchanged."""
    al, be, rho = s
    u0x, u0y, u0z, v1x, v1y, v1z, v2x, v2y, v2z = frame
    floor = SPREAD_PUBLISHED * _sqrt(ps[2])  # a tenth of the std of rho [1/ft]
    floor = 0.5 * (floor + RHO_PUBLISHED + abs(floor - RHO_PUBLISHED))
    rho = 0.5 * (rho + floor + abs(rho - floor))  # max(rho, floor), no branch
    inv = 1.0 / rho
    mx = (u0x + al * v1x + be * v2x) * inv  # (X - B), the anchor-to-point vector
    my = (u0y + al * v1y + be * v2y) * inv
    mz = (u0z + al * v1z + be * v2z) * inv
    x = (anchor[0] + mx, anchor[1] + my, anchor[2] + mz)
    jac = (
        v1x * inv, v2x * inv, -mx * inv,
        v1y * inv, v2y * inv, -my * inv,
        v1z * inv, v2z * inv, -mz * inv,
    )  # fmt: skip
    return x, _congruence(jac, ps)


def recentre(s: Sequence, frame: Sequence, ps: Sequence) -> tuple:
    """``(s', frame', P_s')``: the same point with the frame turned onto its bearing, so that
    alpha' = beta' = 0 (the tangent-plane bearing covers only the half space around u0, and
    its Jacobian degrades as the bearing drifts from u0).

    With m = u0 + alpha v1 + beta v2 and n = |m|: u0' = m / n, (v1', v2') from
    ``anchor_frame``, rho' = rho / n (the depth along u0' of the same point), and P_s' =
    T P_s T^T with T = ds'/ds = [[v1.v1', v2.v1', 0] / n, [v1.v2', v2.v2', 0] / n,
    [-rho v1.u0' / n^2, -rho v2.u0' / n^2, 1 / n]], so that the published Cartesian
    estimate and covariance are unchanged (J' T = J)."""
    al, be, rho = s
    new, inv, (a1, a2, c1, c2, u1, u2) = _turned_frame(al, be, frame)
    t = (
        a1 * inv, a2 * inv, 0.0 * inv,
        c1 * inv, c2 * inv, 0.0 * inv,
        -rho * u1 * inv * inv, -rho * u2 * inv * inv, inv,
    )  # fmt: skip
    zero = 0.0 * rho
    return (zero, zero, rho * inv), new, _congruence(t, ps)


def _turned_frame(al: Any, be: Any, frame: Sequence) -> tuple:
    """The frame turned onto the bearing m = u0 + alpha v1 + beta v2 (``anchor_frame``, 9
    entries), 1 / |m|, and the dot products (v1.v1', v2.v1', v1.v2', v2.v2', v1.u0', v2.u0')
    of the old tangent axes with the new frame (``recentre``, ``recentre6``)."""
    u0x, u0y, u0z, v1x, v1y, v1z, v2x, v2y, v2z = frame
    mx, my, mz = u0x + al * v1x + be * v2x, u0y + al * v1y + be * v2y, u0z + al * v1z + be * v2z
    n = _sqrt(mx * mx + my * my + mz * mz)
    new = anchor_frame(mx, my, mz)
    ux, uy, uz, ax, ay, az, cx, cy, cz = new
    dots = (
        v1x * ax + v1y * ay + v1z * az, v2x * ax + v2y * ay + v2z * az,
        v1x * cx + v1y * cy + v1z * cz, v2x * cx + v2y * cy + v2z * cz,
        v1x * ux + v1y * uy + v1z * uz, v2x * ux + v2y * uy + v2z * uz,
    )  # fmt: skip
    return new, 1.0 / n, dots


class InverseDepthFilter(_PublishedFirst):
    """The anchored inverse-depth filter (``filter="idp"``; module docstring), initialised
    at the point's first measurement (Civera et al.'s undelayed initialisation): until then
    the published estimate and covariance are the prior's, X_hat_0 and P0 = p0^2 I; the first
    image point z fixes the anchor (the vehicle then), the frame (u0 along the measured line of
    sight L_c^T (1, z1, z2)), the bearing (alpha = beta = 0, std sigma rho0 across the image
    radius and sigma rho0 / l along it, l = |(1, z1, z2)|: the image noise sigma / Xc seen as
    angles) and the inverse depth from
    the prior along that line (rho0 = 1 / t, t = u0 . X_hat^- floored at ``DEPTH_FLOOR``, its
    variance u0^T P^- u0 / t^4). Components are floats or arrays, as the EKF's; the state's
    last entry marks a point not yet measured (1), and where a batch holds both kinds both
    updates are computed and each point's kept (no branch per point)."""

    name = "idp"
    state_size = 19
    """Entries of the stored state (the first ``size`` = 3 are X_hat; the last is 1 until the
    first measurement, then 0)."""
    unseen_cov: tuple[float, ...] = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0) * 2

    def placeholder(self, axis: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``initial``'s state at the point ``axis`` [ft] with the not-yet-measured flag 0
        (``PositionFilter.placeholder``: a harmless state, its update discarded)."""
        x = self.initial(axis, vehicle_velocity, p0_std)[0]
        return (*x[:-1], 0.0 * x[-1])

    def initial(self, position: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``(x, p)`` at first sight: the prior X_hat_0 = ``position`` [ft], P0 = p0^2 I, to be
        replaced at the first measurement; the inverse-depth part holds a valid placeholder
        (anchor B = 0, u0 along X_hat_0, s = (0, 0, 1/|X_hat_0|)) so that the kernels stay
        finite."""
        x0, x1, x2 = position
        frame = anchor_frame(x0, x1, x2)
        rho = 1.0 / _sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        p0 = p0_std * p0_std
        zero = 0.0 * rho
        sa = p0 * rho * rho  # placeholder variances (a bearing std of p0 / r)
        sr = sa * rho * rho
        x = (x0, x1, x2, zero, zero, rho, zero, zero, zero, *frame, zero + 1.0)
        return x, (p0 + zero, p0 + zero, p0 + zero, zero, zero, zero, sa, sa, sr, zero, zero, zero)

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Any
    ) -> tuple:
        """The point and the anchor move relative to the vehicle (eq. 10); s, P_s and the
        published P are unchanged (the point is stationary)."""
        xc = propagate_relative_components(x[:3], vehicle_velocity, accel, d)
        anchor = propagate_relative_components(x[6:9], vehicle_velocity, accel, d)
        return (*xc, x[3], x[4], x[5], *anchor, *x[9:]), p

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """``(x, p)`` after the image point ``z``: the depth-scaled update of s (rows M G,
        noise sigma^2 rho^2; module docstring) by ``ekf.ud_update2``, rho floored at
        ``RHO_MIN``, then the Cartesian estimate and covariance of the new s; at the point's
        first measurement, the initialisation from ``z`` and the prior instead."""
        return _first_or_tracked(
            x[18],
            lambda: self._first_measurement(x, p, z, att, sigma),
            lambda: self._tracked_update(x, p, z, att, sigma),
        )

    @staticmethod
    def _first_measurement(
        x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float
    ) -> tuple:
        """The state and covariance (without the flag) initialised from the first image point
        (class docstring)."""
        s, frame, ps = InverseDepthFilter._first_bearing_and_depth(x, p, z, att, sigma)
        anchor = (0.0 * s[2], 0.0 * s[2], 0.0 * s[2])  # the vehicle now
        xc, pc = idp_cartesian(s, anchor, frame, ps)
        return (*xc, *s, *anchor, *frame), (*condition_floor(pc), *ps)

    @staticmethod
    def _first_bearing_and_depth(
        x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float
    ) -> tuple:
        """``(s, frame, P_s)`` from the first image point ``z`` and the prior X_hat^- = ``x[:3]``
        [ft], P^- = ``p[:6]`` (class docstring); the anchor is the vehicle then."""
        # the measured line of sight L_c^T (1, z1, z2) (camera rows: L_c X = camera coords)
        lx = att[0] + att[3] * z[0] + att[6] * z[1]
        ly = att[1] + att[4] * z[0] + att[7] * z[1]
        lz = att[2] + att[5] * z[0] + att[8] * z[1]
        frame = anchor_frame(lx, ly, lz)
        u0x, u0y, u0z = frame[0], frame[1], frame[2]
        along = u0x * x[0] + u0y * x[1] + u0z * x[2]  # the prior's depth on that line [ft]
        t = _pivot(along - DEPTH_FLOOR, 0.0) + DEPTH_FLOOR
        a, d, f, b, c, e = p[:6]  # the prior's Cartesian P^-
        var_t = (
            a * u0x * u0x + d * u0y * u0y + f * u0z * u0z
            + 2.0 * (b * u0x * u0y + c * u0x * u0z + e * u0y * u0z)
        )  # fmt: skip
        rho = 1.0 / t
        # the bearing: the image noise sigma / Xc (Xc = t / l, l = |(1, z)|) is an angle of
        # std sigma rho across the line of sight and sigma rho / l along the image radius
        # (the pinhole's dz = l^2 d(angle) radially, l d(angle) tangentially); w, the
        # boresight's part across u0 in (v1, v2), has |w|^2 = 1 - 1/l^2, so the bearing
        # covariance (sigma rho)^2 (I - w w^T) has exactly those two variances
        v = sigma * rho
        v = v * v
        bx, by, bz = att[0], att[1], att[2]  # the boresight (L_c's first row)
        w1 = bx * frame[3] + by * frame[4] + bz * frame[5]
        w2 = bx * frame[6] + by * frame[7] + bz * frame[8]
        zero = 0.0 * rho
        s = (zero, zero, rho)
        rho2 = rho * rho
        ps = (v * (1.0 - w1 * w1), v * (1.0 - w2 * w2), var_t * (rho2 * rho2),
              -v * w1 * w2, zero, zero)  # fmt: skip
        return s, frame, ps

    @staticmethod
    def _tracked_update(
        x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float
    ) -> tuple:
        """The update of a point already measured (state and covariance, without the flag):
        the EKF update of s in its depth-scaled form; an update that would put the point
        behind the camera is not taken (as the iterated EKF's iterates; Gauss-Newton
        iterations of this update, tried, made both missions less consistent)."""
        al, be, rho = x[3], x[4], x[5]
        b0, b1, b2 = x[6], x[7], x[8]
        frame = x[9:18]
        u0x, u0y, u0z, v1x, v1y, v1z, v2x, v2y, v2z = frame
        # q = rho X = rho B + u0 + alpha v1 + beta v2: the projection of q is that of X
        q = (
            rho * b0 + u0x + al * v1x + be * v2x,
            rho * b1 + u0y + al * v1y + be * v2y,
            rho * b2 + u0z + al * v1z + be * v2z,
        )
        c0, h1, h2, m10, m11, m12, m20, m21, m22 = measurement_rows(q, att)  # (eqs. 4-5, 15)
        g1 = (  # M G, G = [v1, v2, B]: the rows of d(c0 h)/ds
            m10 * v1x + m11 * v1y + m12 * v1z,
            m10 * v2x + m11 * v2y + m12 * v2z,
            m10 * b0 + m11 * b1 + m12 * b2,
        )
        g2 = (
            m20 * v1x + m21 * v1y + m22 * v1z,
            m20 * v2x + m21 * v2y + m22 * v2z,
            m20 * b0 + m21 * b1 + m22 * b2,
        )
        s, ps = ud_update2(
            (al, be, rho), p[6:], g1, g2, (z[0] - h1) * c0, (z[1] - h2) * c0,
            sigma * sigma * rho * rho,
        )  # fmt: skip
        s = (s[0], s[1], _pivot(s[2] - RHO_MIN, 0.0) + RHO_MIN)  # rho >= RHO_MIN
        depth = (  # the new estimate's depth in the camera times its rho (> 0: ahead)
            att[0] * (s[2] * b0 + u0x + s[0] * v1x + s[1] * v2x)
            + att[1] * (s[2] * b1 + u0y + s[0] * v1y + s[1] * v2y)
            + att[2] * (s[2] * b2 + u0z + s[0] * v1z + s[1] * v2z)
        )
        ok = (depth > 0.0) * 1.0  # 1: take the update, 0: keep the prediction (no branch)
        keep = 1.0 - ok
        s = (ok * s[0] + keep * al, ok * s[1] + keep * be, ok * s[2] + keep * rho)
        q0, q1, q2, q3, q4, q5 = p[6:]
        ps = (ok * ps[0] + keep * q0, ok * ps[1] + keep * q1, ok * ps[2] + keep * q2,
              ok * ps[3] + keep * q3, ok * ps[4] + keep * q4, ok * ps[5] + keep * q5)  # fmt: skip
        s, frame, ps = recentre(s, frame, ps)
        xc, pc = idp_cartesian(s, (b0, b1, b2), frame, ps)
        return (*xc, *s, b0, b1, b2, *frame), (*condition_floor(pc), *ps)


def idp6_cartesian(
    s: Sequence, anchor: Sequence, w_off: Sequence, tau: Any, frame: Sequence, ps: Sequence
) -> tuple:
    """``(x, P)``: the relative estimate [X; V] [ft, ft/s] (6) and its covariance (21 entries,
    ``COV6_INDEX``) of a moving point's inverse-depth state ``s`` = (alpha, beta, rho, w)
    (``InverseDepthPositionVelocityFilter``): X = B + (u0 + alpha v1 + beta v2 + tau w) /
    rho, V = w / rho + W, P = J P_s J^T (first order), at rho_pub as ``idp_cartesian``'s (the
    published point nearer, V_t = w / rho_pub with it).

    Args:
        s: (alpha, beta, rho [1/ft], w (3) [1/s]); anchor: B (3) [ft]; w_off: W = -V_v (3)
            [ft/s]; tau: time since the anchor [s]; frame: (u0, v1, v2) (9); ps: P_s (21).
    """
    al, be, rho, w0, w1, w2 = s
    u0x, u0y, u0z, v1x, v1y, v1z, v2x, v2y, v2z = frame
    floor = SPREAD_PUBLISHED * _sqrt(ps[2])  # a tenth of the std of rho [1/ft]
    floor = 0.5 * (floor + RHO_PUBLISHED + abs(floor - RHO_PUBLISHED))
    rho = 0.5 * (rho + floor + abs(rho - floor))  # max(rho, floor), no branch
    inv = 1.0 / rho
    mx = (u0x + al * v1x + be * v2x + tau * w0) * inv  # X - B [ft]
    my = (u0y + al * v1y + be * v2y + tau * w1) * inv
    mz = (u0z + al * v1z + be * v2z + tau * w2) * inv
    vx, vy, vz = w0 * inv, w1 * inv, w2 * inv  # V_t [ft/s]
    x = (anchor[0] + mx, anchor[1] + my, anchor[2] + mz,
         vx + w_off[0], vy + w_off[1], vz + w_off[2])  # fmt: skip
    ti = tau * inv
    jac = (  # d[X; V]/ds, the nonzero entries row by row (_ud6.idp6_congruence)
        v1x * inv, v2x * inv, -mx * inv, ti,
        v1y * inv, v2y * inv, -my * inv, ti,
        v1z * inv, v2z * inv, -mz * inv, ti,
        -vx * inv, inv, -vy * inv, inv, -vz * inv, inv,
    )  # fmt: skip
    return x, idp6_congruence(jac, ps)


def recentre6(s: Sequence, frame: Sequence, ps: Sequence) -> tuple:
    """``recentre`` of a moving point's state (alpha, beta, rho, w): the same point and
    velocity with alpha' = beta' = 0, rho' = rho / n and w' = w / n (n = |u0 + alpha v1 +
    beta v2|), P_s' = T P_s T^T with ``recentre``'s rows for (alpha, beta, rho) and dw'/ds =
    [-w v1.u0' / n^2, -w v2.u0' / n^2, 0, I / n]."""
    al, be, rho, w0, w1, w2 = s
    new, inv, (a1, a2, c1, c2, u1, u2) = _turned_frame(al, be, frame)
    zero = 0.0 * inv
    g1 = -u1 * inv * inv  # d(1/n)/d alpha
    g2 = -u2 * inv * inv
    t = (  # ds'/ds, the nonzero entries row by row (_ud6.recentre6_congruence)
        a1 * inv, a2 * inv, c1 * inv, c2 * inv,
        rho * g1, rho * g2, inv,
        w0 * g1, w0 * g2, inv, w1 * g1, w1 * g2, inv, w2 * g1, w2 * g2, inv,
    )  # fmt: skip
    s_new = (zero, zero, rho * inv, w0 * inv, w1 * inv, w2 * inv)
    return s_new, new, recentre6_congruence(t, ps)


class InverseDepthPositionVelocityFilter(PositionVelocityFilter):
    """The anchored inverse-depth filter of a moving point (``filter="idp"`` on the moving
    target; ours, the stationary form of Civera et al. extended by the target's velocity).

    The target's relative position at time t, a time tau after the anchor (its first
    measurement), is X = B + (u0 + alpha v1 + beta v2 + tau w) / rho: B the anchor (the
    vehicle's position then) relative to the vehicle [ft], (alpha, beta, rho) the bearing and
    inverse depth of the target's position then in the frame (u0, v1, v2), as ``"idp"``'s, and
    w = rho V_t [1/s] its inertial velocity scaled by the inverse depth. The state is s =
    (alpha, beta, rho, w), constant between measurements (the target's velocity is constant;
    ``process_noise`` must be 0). rho X = rho B + u0 + alpha v1 + beta v2 + tau w is linear in
    s, so the depth-scaled measurement is c0 (z - h) = M [v1, v2, B, tau I] (s - s_hat) +
    noise, of variance sigma^2 rho^2 (as ``"idp"``'s), applied by ``_ud6.update6_full``; an
    update that would put the point behind the camera is not taken, rho is floored at
    ``RHO_MIN_MOVING``, and the frame is recentred (``recentre6``; rho / n, so a floored rho
    may end a part of a percent below it). The anchor stays at the first measurement:
    re-anchoring at the vehicle after every update (the same point and velocity, first
    order) was tried and put fewer steps in the consistency band; not kept.

    The observation's [X; V] and covariance are the first-order transform of (s, P_s)
    (``idp6_cartesian``; V = w / rho + W with W = -V_v, the vehicle's velocity, propagated as
    the EKF's V: W - a d). The prediction moves the published Gaussian as the EKF's does
    (``ekf.predict6_components``): exact for the transform, whose Jacobian at tau + d is Phi
    times the one at tau. Until the first measurement it publishes the EKF's prior; that
    measurement sets the frame, bearing and inverse depth as ``"idp"``'s do (from the image
    point and the predicted position block P_XX^-) and w = rho V_t^- (V_t^- = V^- - W, 0
    before any update), to first order of covariance rho^2 P_VV^- + V_t^- V_t^-^T var(rho)
    and cross-covariance V_t^- var(rho) with rho, none with the bearing (P_XV^- is dropped
    there).

    State (29 entries): X_hat, V_hat (the published 6), alpha, beta, rho, w (3), B (3), W (3),
    tau, u0, v1, v2 (9), the not-yet-measured flag; covariance (42): the published P (21),
    P_s (21), both in ``COV6_INDEX`` order.
    """

    name = "idp"
    state_size = 29
    unseen_cov: tuple[float, ...] = ((1.0,) * 6 + (0.0,) * 15) * 2

    def placeholder(self, axis: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``initial``'s state at the point ``axis`` [ft] with the not-yet-measured flag 0
        (``PositionFilter.placeholder``: a harmless state, its update discarded)."""
        x = self.initial(axis, vehicle_velocity, p0_std)[0]
        return (*x[:-1], 0.0 * x[-1])

    def __init__(self, v0_std: float, q: float = 0.0) -> None:
        if q != 0.0:
            raise ValueError(
                f"config 'process_noise' must be 0 with filter 'idp' on the moving target (its "
                f"state holds the target's constant velocity), got {q!r}"
            )
        super().__init__(v0_std, q)

    def initial(self, position: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``(x, p)`` at first sight: the EKF's prior (``PositionVelocityFilter.initial``),
        W = -V_v, tau = 0, and a valid placeholder inverse-depth part (u0 along X_hat_0, s =
        (0, 0, 1/|X_hat_0|, 0)) replaced at the first measurement."""
        x_pub, p_pub = super().initial(position, vehicle_velocity, p0_std)
        x0, x1, x2 = position
        frame = anchor_frame(x0, x1, x2)
        rho = 1.0 / _sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        zero = 0.0 * rho
        p0 = p0_std * p0_std
        sa = p0 * rho * rho  # placeholder variances (a bearing std of p0 / r)
        sw = self.v0_std * self.v0_std * rho * rho
        ps = (sa, sa, sa * rho * rho, sw, sw, sw) + (zero,) * 15
        w_off = tuple(-v + zero for v in vehicle_velocity)
        x = (*x_pub, zero, zero, rho, zero, zero, zero, zero, zero, zero, *w_off, zero, *frame,
             zero + 1.0)  # fmt: skip
        return x, (*p_pub, *ps)

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Any
    ) -> tuple:
        """The published [X; V] and P as the EKF's (``predict6_components``); the anchor moves
        relative to the vehicle (eq. 10), W by -a d, tau by d; s and P_s are unchanged."""
        x_pub, p_pub = predict6_components(x[:6], p[:21], accel, d, 0.0)
        p_pub = _floor6(p_pub)  # the condition bound (Phi P Phi^T may raise P_XX's)
        anchor = propagate_relative_components(x[12:15], vehicle_velocity, accel, d)
        w_off = (x[15] - accel[0] * d, x[16] - accel[1] * d, x[17] - accel[2] * d)
        return (*x_pub, *x[6:12], *anchor, *w_off, x[18] + d, *x[19:]), (*p_pub, *p[21:])

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """``(x, p)`` after the image point ``z`` (class docstring); at the point's first
        measurement the initialisation instead (both computed where a batch holds both)."""
        return _first_or_tracked(
            x[28],
            lambda: self._first(x, p, z, att, sigma),
            lambda: self._tracked(x, p, z, att, sigma),
        )

    def _first(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """The state and covariance (without the flag) at the first image point."""
        s3, frame, ps3 = InverseDepthFilter._first_bearing_and_depth(
            x[:3], self.position_cov(p), z, att, sigma
        )
        sa, sb, sr, sab = ps3[0], ps3[1], ps3[2], ps3[3]
        rho = s3[2]
        w_off = x[15:18]
        vt = (x[3] - w_off[0], x[4] - w_off[1], x[5] - w_off[2])  # V_t^- [ft/s]
        w = (rho * vt[0], rho * vt[1], rho * vt[2])
        K = _K6
        r2 = rho * rho
        vv = [  # cov(w) = rho^2 P_VV^- + V_t V_t^T var(rho), first order
            [r2 * p[K[3 + i][3 + j]] + vt[i] * vt[j] * sr for j in range(3)] for i in range(3)
        ]
        zero = 0.0 * rho
        # P_s in COV6_INDEX order: the diagonal, then (0,1..5), (1,2..5), (2,3..5), (3,4..5), (4,5)
        ps = (
            sa, sb, sr, vv[0][0], vv[1][1], vv[2][2],
            sab, zero, zero, zero, zero,
            zero, zero, zero, zero,
            vt[0] * sr, vt[1] * sr, vt[2] * sr,
            vv[0][1], vv[0][2],
            vv[1][2],
        )  # fmt: skip
        s = (zero, zero, rho, *w)
        anchor = (zero, zero, zero)  # the vehicle now
        tau = zero
        xc, pc = idp6_cartesian(s, anchor, w_off, tau, frame, ps)
        return (*xc, *s, *anchor, *w_off, tau, *frame), (*_floor6(pc), *ps)

    @staticmethod
    def _tracked(x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """The update of a point measured before (state and covariance, without the flag)."""
        al, be, rho, w0, w1, w2 = x[6:12]
        b0, b1, b2 = x[12:15]
        w_off, tau, frame = x[15:18], x[18], x[19:28]
        u0x, u0y, u0z, v1x, v1y, v1z, v2x, v2y, v2z = frame
        q = (  # rho X = rho B + u0 + alpha v1 + beta v2 + tau w
            rho * b0 + u0x + al * v1x + be * v2x + tau * w0,
            rho * b1 + u0y + al * v1y + be * v2y + tau * w1,
            rho * b2 + u0z + al * v1z + be * v2z + tau * w2,
        )
        c0, h1, h2, m10, m11, m12, m20, m21, m22 = measurement_rows(q, att)  # (eqs. 4-5, 15)
        g1 = (  # M [v1, v2, B, tau I]: the rows of d(c0 h)/ds
            m10 * v1x + m11 * v1y + m12 * v1z, m10 * v2x + m11 * v2y + m12 * v2z,
            m10 * b0 + m11 * b1 + m12 * b2, tau * m10, tau * m11, tau * m12,
        )  # fmt: skip
        g2 = (
            m20 * v1x + m21 * v1y + m22 * v1z, m20 * v2x + m21 * v2y + m22 * v2z,
            m20 * b0 + m21 * b1 + m22 * b2, tau * m20, tau * m21, tau * m22,
        )  # fmt: skip
        s_old, ps_old = x[6:12], p[21:]
        s, ps = update6_full(
            s_old, ps_old, g1, g2, (z[0] - h1) * c0, (z[1] - h2) * c0, sigma * sigma * rho * rho,
            _pivot,
        )  # fmt: skip
        floor = RHO_MIN_MOVING
        s = (s[0], s[1], _pivot(s[2] - floor, 0.0) + floor, s[3], s[4], s[5])
        depth = (  # the new estimate's depth in the camera times its rho (> 0: ahead)
            att[0] * (s[2] * b0 + u0x + s[0] * v1x + s[1] * v2x + tau * s[3])
            + att[1] * (s[2] * b1 + u0y + s[0] * v1y + s[1] * v2y + tau * s[4])
            + att[2] * (s[2] * b2 + u0z + s[0] * v1z + s[1] * v2z + tau * s[5])
        )
        ok = (depth > 0.0) * 1.0  # 1: take the update, 0: keep the prediction (no branch)
        keep = 1.0 - ok
        s = tuple(ok * a + keep * b for a, b in zip(s, s_old, strict=True))
        ps = tuple(ok * a + keep * b for a, b in zip(ps, ps_old, strict=True))
        s, frame, ps = recentre6(s, frame, ps)
        xc, pc = idp6_cartesian(s, (b0, b1, b2), w_off, tau, frame, ps)
        return (*xc, *s, b0, b1, b2, *w_off, tau, *frame), (*_floor6(pc), *ps)

    def position_cov(self, p: Sequence) -> Sequence:
        """The 6 entries (``COV_INDEX``) of the published position block P_XX."""
        return super().position_cov(p[:21])

    def observed_cov(self, p: Sequence) -> tuple:
        """The published P as the observation publishes it (``observed_covariance``)."""
        return super().observed_cov(p[:21])
