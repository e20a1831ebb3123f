"""The range-parameterised bank (``filter="bank"``): a Gaussian sum of ``BANK_SIZE`` iterated
EKFs placed along the first measured line of sight (Peach 1995), publishing the mixture's
mean and covariance.

What the envs run is compiled (``_bank_jit``: numba, point by point over a batch's rows); the
float-or-array form here (``update_reference``, ``predict_reference``) is the reference it
equals bit for bit (``tests/test_filters.py``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.camera import innovation_terms
from vision_guidance_env.dynamics import propagate_relative_components
from vision_guidance_env.filters.ekf import update_components
from vision_guidance_env.filters.iekf import iterated_update
from vision_guidance_env.filters.published import (
    DEPTH_FLOOR,
    _PublishedFirst,
    condition_floor,
)
from vision_guidance_env.layout import COV_INDEX
from vision_guidance_env.linalg3 import sym3_inverse
from vision_guidance_env.ops import Ops, Real, ops_of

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
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Real
    ) -> tuple:
        """Every component and the published estimate move relative to the vehicle (eq. 10);
        the covariances and weights are unchanged (the point is stationary). Compiled
        (``_bank_jit.bank_predict``); ``predict_reference`` is its reference form."""
        from vision_guidance_env.filters._bank_jit import bank_predict

        if isinstance(x[0], float):  # one point (the single env)
            out = bank_predict(
                np.array(x)[:, None], np.array(vehicle_velocity, dtype=float)[:, None],
                np.array(accel, dtype=float)[:, None], np.array([d], dtype=float),
            )  # fmt: skip
            return tuple(out[:, 0].tolist()), p
        shape = np.broadcast_shapes(np.shape(x[0]), *(np.shape(v) for v in vehicle_velocity),
                                    *(np.shape(a) for a in accel), np.shape(d))  # fmt: skip
        out = bank_predict(
            _rows(x, shape), _rows(vehicle_velocity, shape), _rows(accel, shape),
            np.broadcast_to(np.asarray(d, dtype=float), shape).reshape(-1),
        )  # fmt: skip
        return tuple(out.reshape(-1, *shape)), p

    def predict_reference(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Real
    ) -> tuple:
        """``predict`` in the float-or-array form (the reference of the compiled one)."""
        out: list[Any] = []
        for k in range(BANK_SIZE + 1):
            out += propagate_relative_components(x[3 * k : 3 * k + 3], vehicle_velocity, accel, d)
        return (*out, *x[3 * BANK_SIZE + 3 :]), p

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """``(x, p)`` after the image point ``z`` (class docstring). Compiled
        (``_bank_jit.bank_update``); ``update_reference`` is its reference form."""
        from vision_guidance_env.filters._bank_jit import bank_update

        if isinstance(x[0], float):  # one point (the single env)
            new_x, new_p = bank_update(
                np.array(x)[:, None], np.array(p)[:, None], np.array(z, dtype=float)[:, None],
                np.array(att, dtype=float)[:, None], sigma,
            )  # fmt: skip
            return tuple(new_x[:, 0].tolist()), tuple(new_p[:, 0].tolist())
        shape = np.broadcast_shapes(np.shape(x[0]), np.shape(z[0]), *(np.shape(a) for a in att))
        new_x, new_p = bank_update(
            _rows(x, shape), _rows(p, shape), _rows(z, shape), _rows(att, shape), sigma
        )
        return tuple(new_x.reshape(-1, *shape)), tuple(new_p.reshape(-1, *shape))

    def update_reference(
        self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float
    ) -> tuple:
        """``update`` in the float-or-array form (the reference of the compiled one)."""
        pending = x[-1]
        ops = ops_of(pending)
        if not ops.any(pending):
            return self._tracked(x, p, z, att, sigma)
        first = self._first(p, x, z, att, sigma)
        if ops.all(pending):
            return first
        tracked = self._tracked(x, p, z, att, sigma)
        on = pending > 0.0
        return ops.select(on, first[0], tracked[0]), ops.select(on, first[1], tracked[1])

    @staticmethod
    def _mixture(xs: list, ps: list, lw: list, ops: Ops) -> tuple:
        """The normalised log-weights and the mixture's mean and covariance (6 entries)."""
        top = lw[0]
        for v in lw[1:]:
            top = ops.maximum(top, v)
        lw = [ops.maximum(v - top, BANK_LOG_FLOOR) for v in lw]
        w = [ops.exp(v) for v in lw]
        total = w[0]
        for v in w[1:]:  # left to right (Python 3.12's sum() of floats is compensated)
            total = total + v
        lw = [v - ops.log(total) for v in lw]
        w = [v / total for v in w]
        m_: list[Any] = []
        for i in range(3):
            acc: Any = 0.0
            for k in range(BANK_SIZE):
                acc = acc + w[k] * xs[k][i]
            m_.append(acc)
        m = tuple(m_)
        cov_: list[Any] = []
        for e, (i, j) in enumerate(COV_INDEX):
            acc = 0.0
            for k in range(BANK_SIZE):
                acc = acc + w[k] * (ps[k][e] + (xs[k][i] - m[i]) * (xs[k][j] - m[j]))
            cov_.append(acc)
        return lw, m, tuple(cov_)

    @staticmethod
    def _first(p: Sequence, x: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        lx = att[0] + att[3] * z[0] + att[6] * z[1]  # the measured line of sight L_c^T (1, z)
        ly = att[1] + att[4] * z[0] + att[7] * z[1]
        lz = att[2] + att[5] * z[0] + att[8] * z[1]
        ops = ops_of(lx)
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
        ops = ops_of(x[0])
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


def _rows(values: Sequence, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``values`` (floats or arrays broadcastable to ``shape``) as the rows of one float64
    array of shape ``(len(values), prod(shape))``."""
    return np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in values]).reshape(
        len(values), -1
    )
