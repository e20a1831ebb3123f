"""What the alternative filters publish: the covariance held below ``CONDITION_BOUND``
(``condition_floor``), and the stored state of a filter that publishes the prior until its
first measurement (``_PublishedFirst``, ``_first_or_tracked``); the float-or-array square
root the kernels share."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from vision_guidance_env.filters.ekf import _K6, OBSERVED_INFLATION, PositionFilter, _pivot
from vision_guidance_env.ops import ops_of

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


def _sqrt(x: Any) -> Any:
    """The square root of a float or an array (``ops.ops_of``): both correctly rounded, so the
    single and the batched env agree bit for bit (numpy's ``x ** 0.5`` and ``x ** 4`` on
    arrays may take vectorised power routines a few ulp off Python's)."""
    return ops_of(x).sqrt(x)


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
    ops = ops_of(pending)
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
