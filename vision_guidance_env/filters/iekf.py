"""The iterated EKF (``filter="iekf"``): the paper's Cartesian state and prediction, the
update relinearised ``ITERATIONS`` times at the new estimate (Gauss-Newton on the
measurement); ``IteratedFilter`` (3-state) and ``IteratedPositionVelocityFilter`` (the moving
target's [X; V])."""

from __future__ import annotations

from collections.abc import Sequence

from vision_guidance_env.camera import measurement_rows
from vision_guidance_env.filters._ud6 import update6_rows
from vision_guidance_env.filters.ekf import (
    PositionFilter,
    PositionVelocityFilter,
    _pivot,
    predict6_components,
    ud_update2,
)
from vision_guidance_env.filters.published import _floor6, condition_floor
from vision_guidance_env.ops import Real

ITERATIONS = 3
"""Linearisations of the ``"iekf"`` update (1 would be the EKF)."""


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
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Real
    ) -> tuple:
        """The EKF's prediction (``predict6_components``), P_XX floored to the condition bound
        (``_floor6``: Phi P Phi^T + Q may raise it)."""
        new_x, new_p = predict6_components(x, p, accel, d, self.q)
        return new_x, _floor6(new_p)
