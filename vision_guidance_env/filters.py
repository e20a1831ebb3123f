"""Alternative filters beside the paper's EKF (``filter`` config key).

The paper's EKF (``"ekf"``, ``ekf.PositionFilter``) is Cartesian and linearised at the
estimate; with a large range error and little parallax it becomes overconfident (its average
NEES far above the chi-square band). Three alternatives for the 3-state missions
(``Rendezvous``, ``ObstacleAvoidance``), each written once in the kernels' float-or-array style
(floats for the single env, arrays of one shape for the batched env):

- ``"idp"``, ``InverseDepthFilter``: the inverse-depth parametrisation of monocular SLAM
  (Civera, Davison and Montiel, IEEE T-RO 2008), anchored at the vehicle's position at the
  point's first measurement. The point is X = B + (u0 + alpha v1 + beta v2) / rho, with B the
  anchor relative to the vehicle [ft], (u0, v1, v2) an orthonormal frame, alpha, beta the
  point's bearing in that frame's tangent plane and rho the inverse depth along u0 [1/ft];
  the filter state is s = (alpha, beta, rho). rho X = rho B + u0 + alpha v1 + beta v2 is
  linear in s and the pinhole projection is scale-free, so the measurement is smooth down to
  rho = 0 (a point at infinity): with c = L_c (rho X) the depth-scaled measurement
  c0 (z - h) = M G (s - s_hat) + noise, M = Hbar L_c (eq. 15), G = [v1, v2, B], of variance
  sigma^2 rho^2 (eq. 16's R = sigma^2/Xc^2 I times c0^2, c0 = rho Xc). After each update the
  frame is turned onto the new bearing (``recentre``: alpha = beta = 0, the same point and
  first-order covariance). Initialised at the first measurement from the image point and the
  prior (``InverseDepthFilter``'s docstring); until then it publishes the prior.
- ``"iekf"``, ``IteratedFilter``: the iterated EKF (Gauss-Newton on the measurement), the
  paper's Cartesian state and prediction, the update relinearised ``ITERATIONS`` times at the
  new estimate (an iterate behind the camera is not taken).
- ``"bank"``, ``RangeBankFilter``: a range-parameterised bank of ``BANK_SIZE`` iterated EKFs
  (a Gaussian sum; Peach 1995), placed at the first measurement along the measured line of
  sight at geometrically spaced depths over the prior's, weighted by each one's likelihood of
  the image points; it publishes the mixture's mean and covariance.

The moving target's 6-state [X; V] filter has two alternatives: ``"iekf"``
(``IteratedPositionVelocityFilter``, the same iteration on the 6-state update) and ``"idp"``
(``InverseDepthPositionVelocityFilter``: the anchored inverse depth of the target's position
at its first measurement and its velocity scaled by that inverse depth, w = rho V_t, so that
rho X stays linear in the state; ``_ud6.update6_full``).

The observation keeps its meaning with any filter: the Cartesian relative estimate X_hat and
its covariance. For ``"idp"`` they are the first-order transform of (s, P_s): X_hat = B +
(u0 + alpha v1 + beta v2) / rho, P = J P_s J^T, J = dX/ds = [v1 / rho, v2 / rho,
-(X_hat - B) / rho] (tested against a Monte Carlo of the filter's own Gaussian).

State layout (what the envs store per point, ``size`` observable entries first): ``"idp"``
x = (X_hat (3) [ft], alpha, beta, rho [1/ft], B (3) [ft], u0 (3), v1 (3), v2 (3), the
not-yet-measured flag), 19 entries; its covariance (P (6) [ft^2], P_s (6)), both in
``layout.COV_INDEX`` order, 12 entries.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from vision_guidance_env._ud6 import (
    idp6_congruence,
    recentre6_congruence,
    update6_full,
    update6_rows,
)
from vision_guidance_env.camera import innovation_terms, measurement_rows
from vision_guidance_env.dynamics import propagate_relative_components
from vision_guidance_env.ekf import (
    _K6,
    OBSERVED_INFLATION,
    PositionFilter,
    PositionVelocityFilter,
    _pivot,
    predict6_components,
    ud_update2,
    update_components,
)
from vision_guidance_env.guidance import ARRAY_OPS, FLOAT_OPS, sym3_inverse
from vision_guidance_env.layout import COV_INDEX

RHO_MIN = 1e-5
"""Smallest inverse depth the ``"idp"`` filter keeps [1/ft] (100,000 ft): an update that
would take rho to 0 or below (the point at or beyond infinity) is floored here; its covariance
is not changed."""

RHO_PUBLISHED = 1e-3
"""Smallest inverse depth the ``"idp"`` filter publishes [1/ft] (1000 ft; ``idp_cartesian``)."""

SPREAD_PUBLISHED = 0.1
"""The published inverse depth is at least this times its std (``idp_cartesian``)."""

ITERATIONS = 3
"""Linearisations of the ``"iekf"`` update (1 would be the EKF)."""

RHO_MIN_MOVING = RHO_PUBLISHED
"""Smallest inverse depth the moving target's ``"idp"`` filter keeps [1/ft] (1000 ft; the
missions' points are within about 200 ft). Its depth-scaled noise sigma^2 rho^2 makes a point
the filter puts far away look nearly noiseless: with this set to ``RHO_MIN`` (1e5 ft), EO's
runs with the gimbal camera reached published covariances of condition 1e13 (a negative
NEES in the batched env's diagnostics, seed 3)."""


CONDITION_BOUND = 1e11
"""Largest condition number of the published position covariance of the alternative filters
(``"idp"``, ``"iekf"``, ``"bank"``; of the position block P_XX on the moving target),
enforced by ``condition_floor``: the valid configuration range's bound (``missions.base.
MAX_CONDITION``). The paper's EKF is not floored (its equations stay the paper's)."""

_FLOOR = 1.0 / (CONDITION_BOUND - 3.0)
"""``condition_floor``'s c: (1 + 3 c) / c = ``CONDITION_BOUND`` exactly."""


def condition_floor(p: Sequence) -> tuple:
    """The 6 entries (``COV_INDEX``) [ft^2] of a positive definite P with eps I added, eps =
    max(0, c tr(P) - 1 / tr(P^-1)), c = 1 / (``CONDITION_BOUND`` - 3): after it lambda_min >=
    max(lambda_min(P), c tr(P)) (as lambda_min(P) >= 1 / tr(P^-1)) and lambda_max <=
    lambda_max(P) (1 + 3 c), so cond <= (1 + 3 c) / c = ``CONDITION_BOUND`` (exact
    arithmetic; in floats within the eigenvalues' rounding, a relative u cond). It acts only
    where cond(P) is above about ``CONDITION_BOUND`` / 9 (lambda_min(P) < 3 c tr(P)); elsewhere
    P is returned unchanged, bit for bit. tr(P^-1) comes from P's U D U^T factors (the
    update's, ``ekf.ud_update2``): with W = U^-1, P^-1 = W^T D^-1 W. A covariance inflation,
    not an identity: used on the alternative filters only. Floats or arrays, as the kernels.
    """
    a, d, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    d2 = _pivot(f, f)  # P = U D U^T (as ud_update2)
    u12, u02 = e / d2, c / d2
    d1 = _pivot(d - u12 * e, d)
    u01 = (b - u02 * e) / d1
    d0 = _pivot(a - u01 * u01 * d1 - u02 * c, a)
    w02 = u01 * u12 - u02  # W = U^-1 = [[1, -u01, w02], [0, 1, -u12], [0, 0, 1]]
    trace_inv = (1.0 + u01 * u01 + w02 * w02) / d0 + (1.0 + u12 * u12) / d1 + 1.0 / d2
    eps = _FLOOR * (a + d + f) - 1.0 / trace_inv
    eps = 0.5 * (eps + abs(eps))  # max(eps, 0), no branch
    return (a + eps, d + eps, f + eps, b, c, e)


def _floor6(p: Sequence) -> tuple:
    """``condition_floor`` of the position block P_XX of a 6-state covariance (21 entries,
    ``COV6_INDEX``): eps added to P11, P22, P33 (a positive semidefinite addition, so the
    whole matrix stays positive definite); the other entries unchanged."""
    K = _K6
    a, d, f, b, c, e = condition_floor((p[0], p[1], p[2], p[K[0][1]], p[K[0][2]], p[K[1][2]]))
    return (a, d, f, *p[3:])


def _ops(value: Any) -> Any:
    """The kernels' elementwise operations for ``value``: ``guidance.FLOAT_OPS`` for a float
    (the single env), ``guidance.ARRAY_OPS`` for an array (the batched env)."""
    return FLOAT_OPS if isinstance(value, float) else ARRAY_OPS


def _sqrt(x: Any) -> Any:
    """The square root of a float or an array (``_ops``): both correctly rounded, so the
    single and the batched env agree bit for bit (numpy's ``x ** 0.5`` and ``x ** 4`` on
    arrays may take vectorised power routines a few ulp off Python's)."""
    return _ops(x).sqrt(x)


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


DEPTH_FLOOR = 1.0
"""Smallest depth [ft] the ``"idp"`` filter's first measurement starts from (the prior
projected on the measured line of sight, where that is nearer or behind)."""


def _first_or_tracked(
    pending: Any, first: Callable[[], tuple], tracked: Callable[[], tuple]
) -> tuple:
    """``(x, p)`` of an inverse-depth update: ``tracked()`` where the point was measured
    before (its not-yet-measured flag ``pending`` 0), ``first()`` where this is its first
    measurement (1), each giving the state without the flag and the covariance; where a batch
    holds both, both are computed and each point's kept (no branch per point). The flag of the
    result is 0."""
    ops = _ops(pending)
    if not ops.any(pending):  # every point measured before (the common case)
        new_x, new_p = tracked()
        return (*new_x, pending), new_p
    one = first()
    if ops.all(pending):
        return (*one[0], 0.0 * pending), one[1]
    other = tracked()
    keep = 1.0 - pending
    new_x = tuple(keep * a + pending * b for a, b in zip(other[0], one[0], strict=True))
    new_p = tuple(keep * a + pending * b for a, b in zip(other[1], one[1], strict=True))
    return (*new_x, 0.0 * pending), new_p


class _PublishedFirst(PositionFilter):
    """A 3-state filter that stores more than it publishes: the published Cartesian covariance
    is the first 6 of its stored entries."""

    def position_cov(self, p: Sequence) -> Sequence:
        """The published covariance's 6 entries: the Cartesian P."""
        return p[:6]

    def observed_cov(self, p: Sequence) -> tuple:
        """The Cartesian P as the observation publishes it (``ekf.observed_covariance``)."""
        g = OBSERVED_INFLATION
        return (p[0] * g, p[1] * g, p[2] * g, p[3], p[4], p[5])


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


class IteratedFilter(PositionFilter):
    """The iterated EKF (``filter="iekf"``): the paper's state, covariance and prediction; the
    update relinearised ``ITERATIONS`` times. Iterate i+1 is x^- + K_i (Xc_i (z - h(x_i)) -
    M_i (x^- - x_i)) with K_i and P_i of the rows M_i at x_i (the depth-scaled form of
    the EKF's update, ``ekf.ud_update2`` from x^-, P^-); an iterate with a depth <= 0 is not
    taken (the previous one is kept). The first iterate is the EKF's update."""

    name = "iekf"

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """``(x, p)`` after the image point ``z`` (``iterated_update``), P floored to the
        condition bound (``condition_floor``)."""
        new_x, new_p = iterated_update(x, p, z, att, sigma)
        return new_x, condition_floor(new_p)


def iterated_update(x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
    """``(x, p)`` of the 3-state iterated EKF's update (``IteratedFilter``)."""
    r = sigma * sigma
    xi, pi = x, p
    for _ in range(ITERATIONS):
        c0, h1, h2, m10, m11, m12, m20, m21, m22 = measurement_rows(xi, att)
        dx = (x[0] - xi[0], x[1] - xi[1], x[2] - xi[2])  # x^- - x_i
        n1 = (z[0] - h1) * c0 - (m10 * dx[0] + m11 * dx[1] + m12 * dx[2])
        n2 = (z[1] - h2) * c0 - (m20 * dx[0] + m21 * dx[1] + m22 * dx[2])
        new_x, new_p = ud_update2(x, p, (m10, m11, m12), (m20, m21, m22), n1, n2, r)
        depth = att[0] * new_x[0] + att[1] * new_x[1] + att[2] * new_x[2]
        ok = (depth > 0.0) * 1.0  # 1: take the iterate, 0: keep the last (no branch)
        keep = 1.0 - ok
        xi = (ok * new_x[0] + keep * xi[0], ok * new_x[1] + keep * xi[1],
              ok * new_x[2] + keep * xi[2])  # fmt: skip
        pi = (ok * new_p[0] + keep * pi[0], ok * new_p[1] + keep * pi[1],
              ok * new_p[2] + keep * pi[2], ok * new_p[3] + keep * pi[3],
              ok * new_p[4] + keep * pi[4], ok * new_p[5] + keep * pi[5])  # fmt: skip
    return xi, pi


BANK_SIZE = 12
"""Components of the ``"bank"`` filter (on EO's random obstacle runs, seeds 0-299, with EKF
components and a spread of 1: the median over the steps of the average NEES 8.5 at 5, 3.4 at
8, 3.19 at 12, 3.14 at 16 components; with iterated components, spread 0.6, seeds 0-999:
3.03 at 12)."""

BANK_SPAN = 3.0
"""The bank's depths span the prior's depth on the first line of sight +- this many of its
std (nearer than ``DEPTH_FLOOR`` left out)."""

BANK_SPREAD = 0.4
"""A component's depth std, as a fraction of half the gap to its neighbours' depths (chosen on
EO's random runs, seeds 0-999: the steps in the band of the obstacle mission / the
rendezvous were 57/104 at 0.2, 95/160 at 0.3, 88/188 at 0.4, 88/158 at 0.5, 88/176 at 0.6,
81/172 at 0.8, of 100/200)."""

BANK_LOG_FLOOR = -700.0
"""Smallest log-weight of a component relative to the largest (exp stays a normal float)."""

BANK_BEHIND = -1.0e3
"""Log-likelihood given to a component behind the camera when the point is measured."""


class RangeBankFilter(_PublishedFirst):
    """A range-parameterised bank of iterated EKFs (``filter="bank"``; module docstring): a
    Gaussian sum whose ``BANK_SIZE`` components are placed at the point's first measurement
    along the measured line of sight, at depths geometrically spaced over the prior's
    (Peach, IEE Proc. Radar Sonar Navig. 1995; the Gaussian sum of Alspach and Sorenson, IEEE
    TAC 1972). Until then the published estimate and covariance are the prior's, as the EKF's.

    At the first image point z: with w the unit line of sight L_c^T (1, z1, z2) / |.|, the prior
    N(X_hat^-, P^-) on the line X = t w has the depth t* = w^T Y X_hat^- / w^T Y w and variance
    s^2 = 1 / w^T Y w (Y = P^-^-1); the components' depths t_k run geometrically from t_min =
    max(t* - ``BANK_SPAN`` s, ``DEPTH_FLOOR``) to max(t*, t_min) + ``BANK_SPAN`` s (a prior
    whose depth on the line is nearer than the floor still gets a span), ratio rho; component k
    starts at t_k w with the prior's covariance across w and the depth std ``BANK_SPREAD`` x
    (rho - 1/rho) / 2 x t_k along it, updated by z (the EKF's update, its innovation 0 on the
    line), and its log-weight 3 log t_k - (t_k - t*)^2 / (2 s^2) (the prior density on the line;
    t^2 from the image noise: z's density has the factor t^2 / sigma^2 of its std sigma / t,
    while the points near the line that z admits have a cross-section of sigma^2 at every depth;
    and t for the geometric spacing). Each later image point updates every component by the
    iterated EKF (``iterated_update``) and adds to its log-weight the log-likelihood of z under
    its prediction: the density of Xc (z - h) ~ N(0, M P M^T + sigma^2 I) (the depth-scaled form
    of eq. 15-16), times Xc^2 for the change of variable; a component behind the camera keeps
    its state and gets ``BANK_BEHIND``. The log-weights are normalised (floored at
    ``BANK_LOG_FLOOR`` below the largest). Published: the mixture's mean and covariance, X_hat =
    sum w_k X_k, P = sum w_k (P_k + (X_k - X_hat)(X_k - X_hat)^T).

    State: X_hat (3), X_1 .. X_K (3 each), the log-weights (K), the not-yet-measured flag;
    covariance: P (6), P_1 .. P_K (6 each), ``COV_INDEX`` order. Floats or arrays, as the
    other kernels; where a batch holds both measured and unmeasured points both updates are
    computed and each point's kept.
    """

    name = "bank"
    state_size = 3 + 4 * BANK_SIZE + 1
    unseen_cov: tuple[float, ...] = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0) * (BANK_SIZE + 1)

    def placeholder(self, axis: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``initial``'s state at the point ``axis`` [ft] with the not-yet-measured flag 0
        (``PositionFilter.placeholder``: a harmless state, its update discarded)."""
        x = self.initial(axis, vehicle_velocity, p0_std)[0]
        return (*x[:-1], 0.0 * x[-1])

    def initial(self, position: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """The prior X_hat_0 = ``position`` [ft], P0 = p0^2 I, in the published slots and in
        every component (equal weights) until the first measurement."""
        p0 = p0_std * p0_std
        zero = 0.0 * position[0]
        lw = zero - math.log(BANK_SIZE)
        prior = (p0 + zero, p0 + zero, p0 + zero, zero, zero, zero)
        x = (*position, *(tuple(position) * BANK_SIZE), *((lw,) * BANK_SIZE), zero + 1.0)
        return x, prior * (BANK_SIZE + 1)

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Any
    ) -> tuple:
        """Every component and the published estimate move relative to the vehicle (eq. 10);
        the covariances and weights are unchanged (the point is stationary)."""
        out: list[Any] = []
        for k in range(BANK_SIZE + 1):
            out += propagate_relative_components(x[3 * k : 3 * k + 3], vehicle_velocity, accel, d)
        return (*out, *x[3 * BANK_SIZE + 3 :]), p

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """``(x, p)`` after the image point ``z`` (class docstring)."""
        pending = x[-1]
        ops = _ops(pending)
        if not ops.any(pending):
            return self._tracked(x, p, z, att, sigma)
        first = self._first(p, x, z, att, sigma)
        if ops.all(pending):
            return first
        tracked = self._tracked(x, p, z, att, sigma)
        on = pending > 0.0
        return ops.select(on, first[0], tracked[0]), ops.select(on, first[1], tracked[1])

    @staticmethod
    def _mixture(xs: list, ps: list, lw: list, ops: Any) -> tuple:
        """The normalised log-weights and the mixture's mean and covariance (6 entries)."""
        top = lw[0]
        for v in lw[1:]:
            top = ops.maximum(top, v)
        lw = [ops.maximum(v - top, BANK_LOG_FLOOR) for v in lw]
        w = [ops.exp(v) for v in lw]
        total = sum(w[1:], w[0])
        lw = [v - ops.log(total) for v in lw]
        w = [v / total for v in w]
        m = tuple(sum(w[k] * xs[k][i] for k in range(BANK_SIZE)) for i in range(3))
        cov = tuple(
            sum(w[k] * (ps[k][e] + (xs[k][i] - m[i]) * (xs[k][j] - m[j])) for k in range(BANK_SIZE))
            for e, (i, j) in enumerate(COV_INDEX)
        )
        return lw, m, cov

    @staticmethod
    def _first(p: Sequence, x: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        lx = att[0] + att[3] * z[0] + att[6] * z[1]  # the measured line of sight L_c^T (1, z)
        ly = att[1] + att[4] * z[0] + att[7] * z[1]
        lz = att[2] + att[5] * z[0] + att[8] * z[1]
        ops = _ops(lx)
        norm = ops.sqrt(lx * lx + ly * ly + lz * lz)
        w = (lx / norm, ly / norm, lz / norm)
        P = [[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]]  # the prior's P^-
        (ya, yd, yf, yb, yc, ye), _ = sym3_inverse(p[:6], ops)
        yw = (ya * w[0] + yb * w[1] + yc * w[2], yb * w[0] + yd * w[1] + ye * w[2],
              yc * w[0] + ye * w[1] + yf * w[2])  # fmt: skip
        s2 = 1.0 / (w[0] * yw[0] + w[1] * yw[1] + w[2] * yw[2])  # [ft^2]
        t_star = s2 * (yw[0] * x[0] + yw[1] * x[1] + yw[2] * x[2])  # [ft]
        s = ops.sqrt(s2)
        t_min = ops.maximum(t_star - BANK_SPAN * s, DEPTH_FLOOR)
        t_max = ops.maximum(t_star + BANK_SPAN * s, t_min + BANK_SPAN * s)
        log_ratio = ops.maximum(ops.log(t_max / t_min), 1e-12) / (BANK_SIZE - 1)
        rho = ops.exp(log_ratio)
        half_gap = 0.5 * BANK_SPREAD * (rho - 1.0 / rho)
        pw = [P[i][0] * w[0] + P[i][1] * w[1] + P[i][2] * w[2] for i in range(3)]
        wpw = w[0] * pw[0] + w[1] * pw[1] + w[2] * pw[2]
        across = [[P[i][j] - w[i] * pw[j] - pw[i] * w[j] + w[i] * w[j] * wpw for j in range(3)]
                  for i in range(3)]  # (I - w w^T) P^- (I - w w^T)  # fmt: skip
        xs, ps, lw = [], [], []
        for k in range(BANK_SIZE):
            t = t_min * ops.exp(log_ratio * k)  # [ft]
            sd = half_gap * t
            xk = (t * w[0], t * w[1], t * w[2])
            pk = tuple(across[i][j] + sd * sd * w[i] * w[j] for i, j in COV_INDEX)
            new_x, new_p = update_components(xk, pk, z, att, sigma)
            xs.append(new_x)
            ps.append(new_p)
            lw.append(3.0 * ops.log(t) - 0.5 * (t - t_star) * (t - t_star) / s2)
        lw, m, cov = RangeBankFilter._mixture(xs, ps, lw, ops)
        cov = condition_floor(cov)
        zero = 0.0 * m[0]
        return (*m, *(e for xk in xs for e in xk), *lw, zero), (*cov, *(e for pk in ps for e in pk))

    @staticmethod
    def _tracked(x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        r = sigma * sigma
        ops = _ops(x[0])
        xs, ps, lw = [], [], []
        for k in range(BANK_SIZE):
            xk = tuple(x[3 + 3 * k : 6 + 3 * k])
            pk = tuple(p[6 + 6 * k : 12 + 6 * k])
            terms = innovation_terms(xk, pk, att, r)  # (eqs. 4-5, 15)
            c0, h1, h2 = terms[0], terms[1], terms[2]
            s11, s12, s22 = terms[15], terms[16], terms[17]  # M P M^T + sigma^2 I
            ok = c0 > DEPTH_FLOOR * 1e-3
            depth = ops.where(ok, c0, 1.0)
            n1, n2 = (z[0] - h1) * c0, (z[1] - h2) * c0  # Xc (z - h) (eq. 15)
            det = s11 * s22 - s12 * s12
            quad = (s22 * n1 * n1 - 2.0 * s12 * n1 * n2 + s11 * n2 * n2) / det
            loglik = -0.5 * quad - 0.5 * ops.log(det) + 2.0 * ops.log(depth)
            new_x, new_p = iterated_update(xk, pk, z, att, sigma)
            xs.append(ops.select(ok, new_x, xk))
            ps.append(ops.select(ok, new_p, pk))
            lw.append(x[3 + 3 * BANK_SIZE + k] + ops.where(ok, loglik, BANK_BEHIND))
        lw, m, cov = RangeBankFilter._mixture(xs, ps, lw, ops)
        cov = condition_floor(cov)
        return (*m, *(e for xk in xs for e in xk), *lw, x[-1]), (
            *cov,
            *(e for pk in ps for e in pk),
        )


FILTERS: dict[str, type[PositionFilter]] = {
    "ekf": PositionFilter,
    "idp": InverseDepthFilter,
    "iekf": IteratedFilter,
    "bank": RangeBankFilter,
}
"""The ``filter`` config values of the 3-state missions and their models."""


class IteratedPositionVelocityFilter(PositionVelocityFilter):
    """The iterated EKF of a moving point (``filter="iekf"`` on the moving target): the
    6-state [X; V] EKF's state, covariance and prediction (``ekf.PositionVelocityFilter``),
    the update relinearised ``ITERATIONS`` times as ``IteratedFilter``'s: iterate i+1 is
    x^- + K_i (Xc_i (z - h(x_i)) - M_i (X^- - X_i)) with K_i and P_i of the rows [M_i, 0]
    at x_i (``_ud6.update6_rows`` from x^-, P^-, the U D U^T update of the EKF); an iterate
    with a depth <= 0 is not taken. The first iterate is the EKF's update."""

    name = "iekf"

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        r = sigma * sigma
        xi, pi = tuple(x), tuple(p)
        for _ in range(ITERATIONS):
            c0, h1, h2, m10, m11, m12, m20, m21, m22 = measurement_rows(xi[:3], att)
            dx = (x[0] - xi[0], x[1] - xi[1], x[2] - xi[2])  # X^- - X_i
            n1 = (z[0] - h1) * c0 - (m10 * dx[0] + m11 * dx[1] + m12 * dx[2])
            n2 = (z[1] - h2) * c0 - (m20 * dx[0] + m21 * dx[1] + m22 * dx[2])
            new_x, new_p = update6_rows(x, p, (m10, m11, m12), (m20, m21, m22), n1, n2, r, _pivot)
            depth = att[0] * new_x[0] + att[1] * new_x[1] + att[2] * new_x[2]
            ok = (depth > 0.0) * 1.0  # 1: take the iterate, 0: keep the last (no branch)
            keep = 1.0 - ok
            xi = tuple(ok * a + keep * b for a, b in zip(new_x, xi, strict=True))
            pi = tuple(ok * a + keep * b for a, b in zip(new_p, pi, strict=True))
        return xi, _floor6(pi)

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Any
    ) -> tuple:
        """The EKF's prediction (``predict6_components``), P_XX floored to the condition bound
        (``_floor6``: Phi P Phi^T + Q may raise it)."""
        new_x, new_p = predict6_components(x, p, accel, d, self.q)
        return new_x, _floor6(new_p)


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


FILTERS6: dict[str, type[PositionVelocityFilter]] = {
    "ekf": PositionVelocityFilter,
    "iekf": IteratedPositionVelocityFilter,
    "idp": InverseDepthPositionVelocityFilter,
}
"""The ``filter`` config values of the 6-state [X; V] mission (the moving target)."""
