"""Body-fixed pinhole camera: attitude, projection, Jacobian, field of view, noise.

Conventions (paper Sec. II): L_c is the rotation from the inertial frame to the camera frame,
the optical axis is the camera X axis, X_c = L_c X = [Xc, Yc, Zc] (eq. 4), and the pinhole
model with focal length f = 1 gives h(X_c) = [Yc/Xc, Zc/Xc] (eq. 5).

The array functions broadcast over leading batch axes: a vector has shape ``(..., 3)``, an
attitude ``(..., 3, 3)``. The entry-by-entry functions (``innovation_terms``,
``measure_components``, ``visible_components``) take components, as Python floats (one
point, no numpy call) or arrays of one shape (a batch).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.ops import Ops

Array = NDArray[np.float64]

CAMERA_MODES = ("inertial", "los0", "gimbal", "velocity")
"""Attitude modes: ``inertial`` L_c = I; ``los0`` boresight fixed along the initial estimated
line of sight (the waypoint's in the obstacle mission); ``gimbal`` boresight on the predicted
estimate of the tracked point; ``velocity`` boresight along the vehicle velocity V_v."""

IDENTITY_ROWS = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
"""L_c = I (the inertial camera) as a row-major 9-tuple, the layout of the float kernels."""


def attitude_from_boresight(boresight: Array) -> Array:
    """Rotation L_c whose first row is the unit boresight (optical axis).

    The camera Z axis is the inertial Z axis made perpendicular to the boresight (inertial Y
    when the boresight is vertical), and Y completes a right-handed frame, so a boresight along
    inertial X gives L_c = I.

    Computed entry by entry on the last axis (only + - * / and a correctly rounded square
    root, no ``dot`` or BLAS call), so a boresight gives the same L_c bit for bit whatever the
    shape of the batch it is in: the single env's (3,) and the batched env's (N, 3) attitudes
    agree exactly, and with them every filter state.

    Args:
        boresight: optical axis in the inertial frame, shape ``(..., 3)``, any non-zero length.

    Returns:
        L_c, shape ``(..., 3, 3)``; rows are the camera axes in inertial coordinates.
    """
    b = np.asarray(boresight, dtype=float)
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    norm = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if np.any(norm == 0.0) or not np.all(np.isfinite(norm)):
        raise ValueError(f"camera boresight must be finite and non-zero, got {b!r}")
    b0, b1, b2 = b0 / norm, b1 / norm, b2 / norm
    vertical = np.abs(b2) > 1.0 - 1e-9
    r1 = np.where(vertical, 1.0, 0.0)  # the reference: inertial Y (vertical) or Z
    r2 = 1.0 - r1
    dot = r1 * b1 + r2 * b2  # ref . b (its X component is 0)
    z0, z1, z2 = -dot * b0, r1 - dot * b1, r2 - dot * b2  # ref made perpendicular to b
    zn = np.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
    z0, z1, z2 = z0 / zn, z1 / zn, z2 / zn
    y0, y1, y2 = z1 * b2 - z2 * b1, z2 * b0 - z0 * b2, z0 * b1 - z1 * b0  # y = z x b
    rows = (b0, b1, b2, y0, y1, y2, z0, z1, z2)
    return np.stack(rows, axis=-1).reshape(b.shape[:-1] + (3, 3))


def to_camera(attitude: Array, rel_position: Array) -> Array:
    """X_c = L_c X (eq. 4). Shapes ``(..., 3, 3)`` and ``(..., 3)`` -> ``(..., 3)`` [ft]."""
    return np.einsum("...ij,...j->...i", attitude, rel_position)


def project(cam_position: Array) -> Array:
    """Pinhole image point h(X_c) = [Yc/Xc, Zc/Xc] (eq. 5), f = 1.

    Args:
        cam_position: X_c, shape ``(..., 3)`` [ft]; Xc must be non-zero.

    Returns:
        h, shape ``(..., 2)`` [dimensionless image units].
    """
    return cam_position[..., 1:] / cam_position[..., :1]


def hbar(image_point: Array) -> Array:
    """Hbar = [-h, I] (eq. 15 without the 1/Xc and L_c factors), shape ``(..., 2, 3)``."""
    out = np.zeros(image_point.shape[:-1] + (2, 3))
    out[..., 0, 0] = -image_point[..., 0]
    out[..., 1, 0] = -image_point[..., 1]
    out[..., 0, 1] = 1.0
    out[..., 1, 2] = 1.0
    return out


def measurement_jacobian(attitude: Array, rel_position: Array) -> Array:
    """H = dh/dX = (1/Xc) [-h, I] L_c (eq. 15), shape ``(..., 2, 3)`` [1/ft]."""
    xc = to_camera(attitude, rel_position)
    return hbar(project(xc)) @ attitude / xc[..., 0, None, None]


def inv2(m: Array) -> Array:
    """Inverse of 2x2 matrices by the adjugate, shape ``(..., 2, 2)`` (no LAPACK call)."""
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    out = np.empty_like(m)
    out[..., 0, 0] = m[..., 1, 1]
    out[..., 1, 1] = m[..., 0, 0]
    out[..., 0, 1] = -m[..., 0, 1]
    out[..., 1, 0] = -m[..., 1, 0]
    return out / det[..., None, None]


def in_fov(cam_position: Array, fov_deg: float | None) -> NDArray[np.bool_]:
    """Whether a point is in front of the camera and inside its circular field of view.

    Args:
        cam_position: X_c, shape ``(..., 3)`` [ft].
        fov_deg: half angle of the field of view [deg]; ``None`` for no limit (any point with
            Xc > 0 is seen).

    Returns:
        Boolean array of shape ``(...)``.
    """
    depth = cam_position[..., 0]
    if fov_deg is None:
        return depth > 0.0
    lateral = np.hypot(cam_position[..., 1], cam_position[..., 2])
    return (depth > 0.0) & (lateral <= depth * np.tan(np.radians(fov_deg)))


def to_camera_components(att: Sequence, x: Sequence) -> tuple:
    """X_c = L_c X (eq. 4) entry by entry: ``att`` is L_c row-major (9 entries), ``x`` the
    components of X [ft] (floats or arrays); L_c = ``IDENTITY_ROWS`` returns ``x`` as is."""
    if att is IDENTITY_ROWS:
        return tuple(x)
    x0, x1, x2 = x
    return (
        att[0] * x0 + att[1] * x1 + att[2] * x2,
        att[3] * x0 + att[4] * x1 + att[5] * x2,
        att[6] * x0 + att[7] * x1 + att[8] * x2,
    )


def gimbal_axis(target: Sequence, ok: Any, velocity: Sequence, ops: Ops) -> tuple:
    """The gimbal camera's boresight, (x, y, z): the ``target`` it follows where ``ok`` and the
    target is not at the origin, else along ``velocity`` (V_v). Floats (``ops`` =
    ``ops.FLOAT_OPS``) or arrays of one shape (``ARRAY_OPS``); the single env, the batched
    env and the OSA law's prediction of L_c(t_{k+1}) all use this one rule."""
    t0, t1, t2 = target[0], target[1], target[2]
    ok = ok & ((t0 != 0.0) | (t1 != 0.0) | (t2 != 0.0))
    return tuple(ops.select(ok, (t0, t1, t2), tuple(velocity)))


MIN_AXIS = 1e-12
"""Smallest length of a boresight direction [ft or ft/s]: below it (a vehicle at rest with
the velocity camera) the camera holds its previous axis."""


def held_axis(axis: Sequence, previous: Sequence, ops: Ops) -> tuple:
    """``axis`` where it has a length of at least ``MIN_AXIS``, else ``previous`` (the
    boresight the camera had): the velocity camera of a vehicle that comes to rest, or the
    gimbal's fallback along such a V_v, keeps looking where it looked. Floats or arrays, as
    ``gimbal_axis``; the single env, the batched env and the OSA law's prediction use it."""
    a0, a1, a2 = axis[0], axis[1], axis[2]
    ok = a0 * a0 + a1 * a1 + a2 * a2 >= MIN_AXIS * MIN_AXIS
    return tuple(ops.select(ok, (a0, a1, a2), tuple(previous)))


def visible_components(c0: Any, c1: Any, c2: Any, min_depth: float, tan_fov: float | None) -> Any:
    """Whether the camera measures a point at X_c = (c0, c1, c2) [ft]: at least ``min_depth``
    deep (> 0) and, with a field of view of half angle atan(``tan_fov``), inside it:
    Yc^2 + Zc^2 <= (Xc tan_fov)^2. On floats (a bool) or arrays of one shape; the single and
    the batched envs and the policies' expected measurement all use this one test."""
    deep = c0 >= min_depth
    if tan_fov is None:
        return deep
    limit = c0 * tan_fov
    return deep & (c1 * c1 + c2 * c2 <= limit * limit)


def noise_std(depth: Array, sigma: float) -> Array:
    """Image noise standard deviation sigma/|Xc| (eq. 6, R = sigma^2/Xc^2 I) [image units]."""
    return sigma / np.abs(depth)


def measure(cam_position: Array, sigma: float, rng: np.random.Generator | None) -> Array:
    """Noisy image point z = h(X_c) + nu, nu ~ N(0, sigma^2/Xc^2 I) with the TRUE depth (eq. 6).

    Args:
        cam_position: true X_c, shape ``(..., 3)`` [ft] with Xc > 0.
        sigma: noise scale [ft in image units at unit depth].
        rng: generator for the noise; ``None`` gives the noise-free image point.

    Returns:
        z, shape ``(..., 2)``.
    """
    c = np.asarray(cam_position, dtype=float)
    draws: tuple[Array, ...] = ()
    if rng is not None:
        noise = rng.standard_normal(c.shape[:-1] + (2,))
        draws = (noise[..., 0], noise[..., 1])
    z1, z2 = measure_components(c[..., 0], c[..., 1], c[..., 2], sigma, *draws)
    return np.stack((z1, z2), axis=-1)


def measure_components(
    c0: Any, c1: Any, c2: Any, sigma: float, n1: Any = None, n2: Any = None
) -> tuple[Any, Any]:
    """``measure`` entry by entry, on floats (one point) or arrays of one shape (a batch).

    z = [Yc/Xc, Zc/Xc] (eq. 5) + (sigma/|Xc|) [n1, n2] (eq. 6), with n1, n2 standard normal
    draws, or no noise when they are ``None``.

    Args:
        c0, c1, c2: the components of the true X_c [ft], Xc = c0 non-zero (the envs measure
            only points at least min_depth > 0 deep).
        sigma: noise scale [image units at unit depth].
        n1, n2: standard normal draws, or ``None``.

    Returns:
        ``(z1, z2)`` [image units].
    """
    z1, z2 = c1 / c0, c2 / c0  # (eq. 5)
    if n1 is None:
        return z1, z2
    std = sigma / abs(c0)  # (eq. 6)
    return z1 + std * n1, z2 + std * n2


# --------------------------------------------------------------------------------------------
# entry-by-entry pieces shared by the EKF and OSA kernels (floats or arrays alike)
# --------------------------------------------------------------------------------------------
def measurement_rows(x: Sequence, att: Sequence) -> tuple:
    """The pinhole measurement at the estimate ``x``: Xc = (L_c x)_1 (eq. 4) [ft],
    h = [Yc/Xc, Zc/Xc] (eq. 5) and the rows of M = [-h, I] L_c (H = M / Xc, eq. 15).

    Floats or arrays of one shape, like ``innovation_terms``.

    Returns:
        The flat 9-tuple ``(Xc, h1, h2, m10, m11, m12, m20, m21, m22)``.
    """
    x0, x1, x2 = x
    if att is IDENTITY_ROWS:  # L_c = I: without the products by 0 and 1
        h1, h2 = x1 / x0, x2 / x0  # (eq. 5)
        return x0, h1, h2, -h1, 1.0, 0.0, -h2, 0.0, 1.0
    l00, l01, l02, l10, l11, l12, l20, l21, l22 = att
    c0 = l00 * x0 + l01 * x1 + l02 * x2  # Xc (eq. 4) [ft]
    h1 = (l10 * x0 + l11 * x1 + l12 * x2) / c0  # (eq. 5)
    h2 = (l20 * x0 + l21 * x1 + l22 * x2) / c0
    # M = [-h, I] L_c
    return (
        c0, h1, h2,
        l10 - h1 * l00, l11 - h1 * l01, l12 - h1 * l02,
        l20 - h2 * l00, l21 - h2 * l01, l22 - h2 * l02,
    )  # fmt: skip


def innovation_terms(x: Sequence, p: Sequence, att: Sequence, s2: Any) -> tuple:
    """The pinhole measurement terms shared by the EKF update and the OSA gradient.

    With Xc = (L_c x)_1 (eq. 4), h = [Yc/Xc, Zc/Xc] (eq. 5) and M = [-h, I] L_c, the
    measurement Jacobian is H = M / Xc (eq. 15); U = P M^T and G = M P M^T + s2 I.

    Args:
        x: relative position (x, y, z) [ft].
        p: P's 6 entries in ``layout.COV_INDEX`` order (P11, P22, P33, P12, P13, P23) [ft^2].
        att: L_c row-major (9 entries).
        s2: sigma^2, added to the diagonal of G.

    Returns:
        The flat 18-tuple ``(Xc, h1, h2, m10, m11, m12, m20, m21, m22, u01, u11, u21, u02,
        u12, u22, g11, g12, g22)`` (one tuple: this runs per filter step, where every call
        and intermediate tuple costs as much as a dozen float operations).
    """
    x0, x1, x2 = x
    a, d, f, b, c, e = p  # P11, P22, P33, P12, P13, P23
    # L_c = I (the inertial camera): the same terms without the products by 0 and 1; saves
    # 0.35 us of a 2.5 us EKF update (benchmarks/bench_tricks.py)
    if att is IDENTITY_ROWS:
        h1, h2 = x1 / x0, x2 / x0  # (eq. 5)
        u01, u11, u21 = b - h1 * a, d - h1 * b, e - h1 * c  # U = P M^T, M = [-h, I]
        u02, u12, u22 = c - h2 * a, e - h2 * b, f - h2 * c
        g11 = u11 - h1 * u01 + s2  # G = M U + s2 I
        g12 = u12 - h1 * u02
        g22 = u22 - h2 * u02 + s2
        return x0, h1, h2, -h1, 1.0, 0.0, -h2, 0.0, 1.0, u01, u11, u21, u02, u12, u22, g11, g12, g22
    c0, h1, h2, m10, m11, m12, m20, m21, m22 = measurement_rows(x, att)  # (eqs. 4-5, 15)
    u01 = a * m10 + b * m11 + c * m12  # U = P M^T
    u11 = b * m10 + d * m11 + e * m12
    u21 = c * m10 + e * m11 + f * m12
    u02 = a * m20 + b * m21 + c * m22
    u12 = b * m20 + d * m21 + e * m22
    u22 = c * m20 + e * m21 + f * m22
    g11 = m10 * u01 + m11 * u11 + m12 * u21 + s2  # G = M U + s2 I
    g12 = m10 * u02 + m11 * u12 + m12 * u22
    g22 = m20 * u02 + m21 * u12 + m22 * u22 + s2
    return c0, h1, h2, m10, m11, m12, m20, m21, m22, u01, u11, u21, u02, u12, u22, g11, g12, g22
