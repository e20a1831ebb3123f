"""Multi-step dual control: the maneuvers that minimise the predicted cost to the end.

Ours, not the paper's (the paper names the multi-step stochastic optimum as future work). OSA
(eq. 23, 32) weighs the information of the next measurement only; ``msa`` plans extra
maneuvers Delta over blocks of steps from now to t_f and weighs the information of every
measurement the rollout predicts. At each decision, memoryless (re-solved from Delta = 0; the
SB3 ``state`` argument is returned unchanged):

- blocks of ``MSA_BLOCKS`` = 1, 1, 2, 4, 8 steps, then the rest of the maneuver horizon (t_f
  for ``msa``; ``MSA_SHORT_HORIZON`` = 20 steps for ``msa20``, then Delta = 0: the EO tail),
  one Delta per block and controlled axis [ft/s^2];
- the predicted mean rolled out under a_j = EO(T_j) + Delta_blk(j) (eq. 9, 20, 34; the
  rendezvous' relative state r = X_hat, v = V_v), linear in Delta: the rollout's maps are
  memoised per time to go;
- the predicted information Y_{n+1} = Y_n + g_n M_n^T M_n / sigma^2 at the predicted mean of
  each measurement (M = [-h, I] L_c, h the image point: with R = sigma^2 / Xc^2 I the depth
  cancels, so P_n = Y_n^-1 is exactly the EKF's covariance recursion on the predicted
  geometry), g_n a smooth gate: the depth gate 0 at ``GATE_DEPTH[0]`` x min_depth and 1 at
  ``GATE_DEPTH[1]`` x min_depth (without it the on/off visibility and the 0/0 line of sight at
  the end make the objective jagged), times, with a field of view, 1 inside ``GATE_FOV`` of
  the FOV's tangent and 0 at its edge. The camera attitude along the Delta = 0 rollout is
  held fixed (as OSA holds L_c(t_{k+1}) fixed, for the same reason);
- the predicted cost
  J(Delta) = sum_j 1/2 |a_j|^2 d_j + J*(predicted mean at t_f)
             - 1/2 sum_n w(T_n) tr[E (P_{n-1} - P_n)] + ``BOUND_PENALTY`` terms,
  w = s / Lambda (eq. 35-37): the expected terminal-cost drop of each update under a
  certainty-equivalent tail (eq. 36's weight of OSA). The bound |a| <= a_max enters as
  1/2 rho sum_j d_j max(|a_j| - a_max, 0)^2 (rho = ``BOUND_PENALTY``), a soft form that keeps
  the objective smooth; the env clips the applied action as for every policy;
- minimised by BFGS (batched over envs, analytic gradient by an adjoint pass: reverse sums of
  dJ/dY_n, then the chain rule through the image point and the linear rollout), from Delta = 0,
  the inverse-Hessian preconditioned by the exact Hessian of the control + J* part (the same
  for every env and axis of one time to go): for one block of one step, with the information
  of the next measurement only, the first step is OSA's (that Hessian is OSA's B_{k+1} of
  eq. 28, 36 up to the sampled EO tail; tested); ``msa`` itself counts every measurement. The
  action is EO(T_0) + Delta_1.

``MAX_ITERATIONS`` = 10 BFGS iterations reach the optimum to 4 digits at the defaults; where
a_max is small enough for the soft bound to dominate (a_max = 0.5 ft/s^2: the EO tail of the
rollout is not clipped, so the penalty carries most of the cost) they can stop short of it.

Written for the rendezvous (a stationary target and the 3-state filter); the moving target's
and the obstacle mission's problems are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.scripted import ScriptedPolicy, estimated_optimal, register_policy
from vision_guidance_env import camera, guidance
from vision_guidance_env.guidance import ARRAY_OPS

Array = NDArray[np.float64]

MSA_BLOCKS = (1, 1, 2, 4, 8)
"""Lengths [steps] of the first maneuver blocks; one last block covers the rest of the horizon."""

MSA_SHORT_HORIZON = 20
"""Maneuver horizon [steps] of ``msa20`` (the EO tail after it; its information still counts)."""

GATE_DEPTH = (2.0, 5.0)
"""Predicted depth [min_depth units] where the information gate is 0 and where it reaches 1."""

GATE_FOV = 0.8
"""Fraction of the FOV's tangent inside which the field-of-view gate is 1 (0 at the edge)."""

BOUND_PENALTY = 100.0
"""rho of the soft bound 1/2 rho sum_j d_j max(|a_j| - a_max, 0)^2 (the control weight is 1)."""

MAX_ITERATIONS = 10
"""BFGS iterations per decision."""

MAX_HALVINGS = 8
"""Backtracking steps of the Armijo line search (step 1, 1/2, ...)."""

ARMIJO = 1e-4
"""The Armijo condition's fraction of the predicted decrease."""

DECREASE_TOL = 1e-7
"""An env's BFGS stops when the predicted decrease -g^T H g is below this x (1 + |J|)."""

_TINY = 1e-300


def smoothstep(x: Array) -> tuple[Array, Array]:
    """``(s, ds/dx)`` of s = 3x^2 - 2x^3 on [0, 1], 0 below, 1 above."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)


@dataclass(frozen=True)
class Plan:
    """The rollout's linear maps from a time to go (memoised: the rendezvous' times repeat).

    Per axis the relative state z = (r, v) under a = k1 r - k2 v + Delta is linear in the basis
    (r_0, v_0, Delta_1 .. Delta_nb); the rows hold the coefficients.

    Attributes:
        durations: the env's steps d_j [s], shape ``(K,)``.
        position: r at the nodes 0..K, shape ``(K + 1, 2 + nb)`` [ft per basis unit].
        velocity: v at the nodes 0..K, shape ``(K + 1, 2 + nb)`` (its last row gives v(t_f),
            the others the velocity camera's axis).
        accel: a at the steps 0..K-1, shape ``(K, 2 + nb)``.
        beta: the coefficient of tr[E P_n] in J for the nodes 1..K, shape ``(K,)``:
            1/2 (w_n - w_{n+1}), w_{K+1} = 0.
        hessian_inv: the inverse Hessian of the control + J* part in the nb maneuvers of one
            axis, shape ``(nb, nb)``; ``hessian`` itself.
    """

    durations: Array
    position: Array
    velocity: Array
    accel: Array
    beta: Array
    hessian: Array
    hessian_inv: Array

    @property
    def n_blocks(self) -> int:
        return int(self.accel.shape[1] - 2)


def block_index(n_steps: int, horizon: int | None) -> NDArray[np.int64]:
    """The maneuver block of each of ``n_steps`` steps (-1 past the maneuver horizon):
    ``MSA_BLOCKS`` then one block for the rest of the horizon (``None``: all steps)."""
    limit = n_steps if horizon is None else min(horizon, n_steps)
    index = np.full(n_steps, -1, dtype=np.int64)
    start = 0
    for b, length in enumerate((*MSA_BLOCKS, limit)):
        stop = min(start + length, limit)
        index[start:stop] = b
        start = stop
        if start >= limit:
            break
    return index


def make_plan(durations: list[float], T: float, sx: float, sv: float, horizon: int | None) -> Plan:
    """The rollout maps for the steps ``durations`` [s] from a time to go ``T`` [s]."""
    d = np.asarray(durations, dtype=float)
    K = len(d)
    blocks = block_index(K, horizon)
    nb = int(blocks.max()) + 1 if K else 0
    times = T - np.concatenate(([0.0], np.cumsum(d)))  # T_n at the nodes 0..K [s]
    gains = guidance.lq_gains(times[:K], sx, sv)  # (eq. 34)
    k1, k2 = np.asarray(gains[0]), np.asarray(gains[1])
    cr = np.zeros(2 + nb)
    cv = np.zeros(2 + nb)
    cr[0], cv[1] = 1.0, 1.0
    position = np.empty((K + 1, 2 + nb))
    velocity = np.empty((K + 1, 2 + nb))
    accel = np.empty((K, 2 + nb))
    position[0], velocity[0] = cr, cv
    for j in range(K):
        a = k1[j] * cr - k2[j] * cv  # (eq. 20) a = k1 X_hat - k2 V_v
        if blocks[j] >= 0:
            a[2 + blocks[j]] += 1.0
        accel[j] = a
        dj = d[j]
        cr = cr - dj * cv - 0.5 * dj * dj * a  # (eq. 9)
        cv = cv + dj * a
        position[j + 1], velocity[j + 1] = cr, cv
    w = np.asarray(guidance.osa_s(times[1:], sx, sv) / guidance.lq_lambda(times[1:], sx, sv))
    # w = s / Lambda at the nodes 1..K (eq. 36)
    beta = 0.5 * (w - np.concatenate((w[1:], [0.0])))
    ag, rg, vg = accel[:, 2:], position[K, 2:], velocity[K, 2:]
    hessian = ag.T @ (d[:, None] * ag) + sx * np.outer(rg, rg) + sv * np.outer(vg, vg)
    return Plan(d, position, velocity, accel, beta, hessian, np.linalg.inv(hessian))


_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))  # COV_INDEX order


class Objective:
    """The predicted cost J(Delta) of one time to go for a batch of observations and its
    gradient (module docstring).

    Args:
        plan: the rollout maps (``make_plan``).
        rel, vel: r_0 = X_hat and v_0 = V_v, shape ``(B, 3)`` [ft, ft/s].
        cov: the observed covariance P_0, 6 entries each ``(B,)`` [ft^2].
        attitude: L_c at the nodes 1..K, shape ``(B, K, 3, 3)``, or ``None`` (inertial: I).
        mission: the static parameters (sigma, a_max, sx, sv, min_depth, tan_fov, mask3).
    """

    def __init__(
        self, plan: Plan, rel: Array, vel: Array, cov: tuple, attitude: Array | None,
        mission: Any,
    ) -> None:  # fmt: skip
        self.plan = plan
        z_part = plan.position[:, :2]  # (K+1, 2)
        self.r_free = rel[:, :, None] * z_part[:, 0] + vel[:, :, None] * z_part[:, 1]  # (B,3,K+1)
        self.a_free = rel[:, :, None] * plan.accel[:, 0] + vel[:, :, None] * plan.accel[:, 1]
        ve = plan.velocity[-1]
        self.v_end_free = rel * ve[0] + vel * ve[1]  # (B, 3)
        self.y0 = guidance.sym3_inverse(cov, ARRAY_OPS)[0]  # Y_0 = P_0^-1 [1/ft^2]
        self.attitude = attitude
        self.mask = np.asarray(mission.mask3, dtype=float)
        self.sigma2 = mission.sigma**2
        self.a_max = mission.a_max
        self.sx, self.sv = mission.sx, mission.sv
        lo, hi = GATE_DEPTH
        self.depth_lo, self.depth_span = lo * mission.min_depth, (hi - lo) * mission.min_depth
        self.tan_fov = mission.tan_fov
        self.recorded: dict[str, Any] = {}

    def __call__(
        self,
        theta: Array,
        gradient: bool = True,
        rows: NDArray[np.intp] | None = None,
        record: bool = False,
    ) -> tuple[Array, Array | None]:
        """J and dJ/dDelta of maneuvers ``theta`` ``(B, 3, nb)`` [ft/s^2]: ``(B,)`` and
        ``(B, 3, nb)`` (``None`` without ``gradient``); with ``rows``, of those rows of the
        batch only (``theta`` then has ``len(rows)`` rows). ``record`` keeps the rollout in
        ``recorded``: ``position`` r at the nodes 0..K ``(B, 3, K + 1)`` [ft], ``covariance``
        P_n at the nodes 1..K (6 entries ``(B, K)``) [ft^2] and ``gate`` g_n ``(B, K)``."""
        plan = self.plan
        d = plan.durations
        rg, ag = plan.position[:, 2:], plan.accel[:, 2:]
        r_free, a_free, v_free, y0, L = (
            self.r_free,
            self.a_free,
            self.v_end_free,
            self.y0,
            self.attitude,
        )
        if rows is not None:
            r_free, a_free, v_free = r_free[rows], a_free[rows], v_free[rows]
            y0 = tuple(e[rows] for e in y0)
            L = None if L is None else L[rows]
        r = r_free + theta @ rg.T  # (B, 3, K+1) [ft]
        a = a_free + theta @ ag.T  # (B, 3, K) [ft/s^2]
        v_end = v_free + theta @ plan.velocity[-1, 2:]  # (B, 3)
        r_end = r[:, :, -1]
        # control + J* (eq. 7, 33) and the soft bound
        excess = np.maximum(np.abs(a) - self.a_max, 0.0)
        cost = 0.5 * np.einsum("bij,j->b", a * a + BOUND_PENALTY * excess * excess, d)
        cost = cost + 0.5 * (self.sx * (r_end * r_end).sum(1) + self.sv * (v_end * v_end).sum(1))
        # the predicted information at the nodes 1..K
        x = r[:, :, 1:]  # (B, 3, K)
        if L is None:
            c0, c1, c2 = x[:, 0], x[:, 1], x[:, 2]
        else:
            c0, c1, c2 = (np.einsum("bki,bik->bk", L[:, :, row], x) for row in range(3))  # (eq. 4)
        gate, dgate0 = smoothstep((c0 - self.depth_lo) / self.depth_span)
        dgate0 = dgate0 / self.depth_span
        dgate1 = dgate2 = None
        if self.tan_fov is not None:
            depth = np.maximum(c0, self.depth_lo)
            rho2 = (c1 * c1 + c2 * c2) / (depth * depth * self.tan_fov**2)
            rho = np.sqrt(rho2)
            fov, dfov = smoothstep((1.0 - rho) / (1.0 - GATE_FOV))
            dfov = -dfov / (1.0 - GATE_FOV)  # d fov / d rho
            safe_rho = np.maximum(rho, _TINY)
            k = self.tan_fov**2 * depth * depth
            drho1, drho2 = c1 / (k * safe_rho), c2 / (k * safe_rho)
            drho0 = np.where(c0 > self.depth_lo, -rho / depth, 0.0)
            dgate0 = dgate0 * fov + gate * dfov * drho0
            dgate1, dgate2 = gate * dfov * drho1, gate * dfov * drho2
            gate = gate * fov
        depth = np.maximum(c0, self.depth_lo)
        h1, h2 = c1 / depth, c2 / depth  # the image point (eq. 5)
        if L is None:  # m_k = L_k - h_k L_0 in inertial coordinates
            zero = np.zeros_like(h1)
            one = np.ones_like(h1)
            m1 = (-h1, one, zero)
            m2 = (-h2, zero, one)
        else:
            m1 = tuple(L[:, :, 1, i] - h1 * L[:, :, 0, i] for i in range(3))
            m2 = tuple(L[:, :, 2, i] - h2 * L[:, :, 0, i] for i in range(3))
        scale = gate / self.sigma2
        inc = tuple(scale * (m1[i] * m1[j] + m2[i] * m2[j]) for i, j in _PAIRS)  # dY_n
        y = tuple(e0[:, None] + np.cumsum(e, axis=1) for e0, e in zip(y0, inc, strict=True))
        p = guidance.sym3_inverse(y, ARRAY_OPS)[0]  # P_n = Y_n^-1 [ft^2]
        if record:
            self.recorded = {"position": r, "covariance": p, "gate": gate}
        m0_, m1_, m2_ = self.mask
        trace = m0_ * p[0] + m1_ * p[1] + m2_ * p[2]  # tr[E P_n]
        cost = cost + trace @ plan.beta
        if not gradient:
            return cost, None
        # adjoint: dJ/dY_n = -beta_n P_n E P_n, dJ/d(dY_m) = sum_{n >= m} dJ/dY_n
        P = guidance.sym3(p)
        PE = [[P[i][k] * self.mask[k] for k in range(3)] for i in range(3)]
        beta = plan.beta
        G: list[list[Any]] = [[None] * 3 for _ in range(3)]
        for i in range(3):
            for j in range(i, 3):
                pep = PE[i][0] * P[0][j] + PE[i][1] * P[1][j] + PE[i][2] * P[2][j]
                g = -np.cumsum((pep * beta)[:, ::-1], axis=1)[:, ::-1]
                G[i][j] = G[j][i] = g
        # tr(G dY) with dY = (gate / sigma^2) (m1 m1^T + m2 m2^T), dm_k = -dh_k L_0
        Gm1 = [G[i][0] * m1[0] + G[i][1] * m1[1] + G[i][2] * m1[2] for i in range(3)]
        Gm2 = [G[i][0] * m2[0] + G[i][1] * m2[1] + G[i][2] * m2[2] for i in range(3)]
        quad = (m1[0] * Gm1[0] + m1[1] * Gm1[1] + m1[2] * Gm1[2]) + (
            m2[0] * Gm2[0] + m2[1] * Gm2[1] + m2[2] * Gm2[2]
        )  # tr(G S)
        if L is None:
            q1, q2 = Gm1[0], Gm2[0]  # m_k^T G L_0 with L_0 = e_x
        else:
            q1 = Gm1[0] * L[:, :, 0, 0] + Gm1[1] * L[:, :, 0, 1] + Gm1[2] * L[:, :, 0, 2]
            q2 = Gm2[0] * L[:, :, 0, 0] + Gm2[1] * L[:, :, 0, 1] + Gm2[2] * L[:, :, 0, 2]
        dh1, dh2 = -2.0 * scale * q1, -2.0 * scale * q2  # dJ/dh_k
        dquad = quad / self.sigma2  # dJ/dgate
        deep = c0 > self.depth_lo
        inv_depth = 1.0 / depth
        dc1, dc2 = dh1 * inv_depth, dh2 * inv_depth
        dc0 = np.where(deep, -(dh1 * h1 + dh2 * h2) * inv_depth, 0.0) + dquad * dgate0
        if dgate1 is not None:
            dc1 = dc1 + dquad * dgate1
            dc2 = dc2 + dquad * dgate2
        if L is None:
            dx = np.stack((dc0, dc1, dc2), axis=1)  # (B, 3, K)
        else:  # dJ/dx = L^T dJ/dc
            dx = np.stack(
                [dc0 * L[:, :, 0, i] + dc1 * L[:, :, 1, i] + dc2 * L[:, :, 2, i] for i in range(3)],
                axis=1,
            )
        grad = dx @ rg[1:]  # (B, 3, nb)
        da = d * (a + BOUND_PENALTY * excess * np.sign(a))
        grad = grad + da @ ag
        grad = grad + self.sx * r_end[:, :, None] * rg[-1]
        grad = grad + self.sv * v_end[:, :, None] * plan.velocity[-1, 2:]
        return cost, grad * self.mask[None, :, None]


def minimise(objective: Objective, n_batch: int) -> tuple[Array, Array, float]:
    """Batched BFGS on ``objective`` from Delta = 0: ``(theta (B, 3, nb), J (B,),
    evaluations per env)``.

    The inverse Hessian starts at the control + J* part's, one ``(nb, nb)`` block per axis;
    each iteration takes the quasi-Newton direction with an Armijo backtracking line search
    (``MAX_HALVINGS``), evaluating only the envs still searching. An env stops when its
    predicted decrease is below ``DECREASE_TOL`` x (1 + |J|) or its line search fails.
    """
    plan = objective.plan
    nb = plan.n_blocks
    n = 3 * nb
    h0 = np.kron(np.eye(3), plan.hessian_inv)
    theta = np.zeros((n_batch, n))
    h_inv = np.broadcast_to(h0, (n_batch, n, n)).copy()
    cost, g3 = objective(theta.reshape(n_batch, 3, nb))
    assert g3 is not None
    g = g3.reshape(n_batch, n)
    active = np.arange(n_batch)
    evaluations = float(n_batch)
    for _ in range(MAX_ITERATIONS):
        step = -np.einsum("bij,bj->bi", h_inv[active], g[active])
        slope = np.einsum("bi,bi->b", step, g[active])
        bad = slope >= 0.0  # not a descent direction: restart from the preconditioner
        if np.any(bad):
            h_inv[active[bad]] = h0
            step[bad] = -g[active[bad]] @ h0
            slope = np.einsum("bi,bi->b", step, g[active])
        keep = -slope > DECREASE_TOL * (1.0 + np.abs(cost[active]))
        active, step, slope = active[keep], step[keep], slope[keep]
        if active.size == 0:
            break
        alpha = np.ones(active.size)
        accepted = np.zeros(active.size, dtype=bool)
        for _ in range(MAX_HALVINGS):
            todo = np.nonzero(~accepted)[0]
            rows = active[todo]
            trial = theta[rows] + alpha[todo, None] * step[todo]
            c, _ = objective(trial.reshape(-1, 3, nb), gradient=False, rows=rows)
            evaluations += rows.size
            ok = c <= cost[rows] + ARMIJO * alpha[todo] * slope[todo]
            accepted[todo[ok]] = True
            if accepted.all():
                break
            alpha[todo[~ok]] *= 0.5
        active, step, alpha = active[accepted], step[accepted], alpha[accepted]
        if active.size == 0:
            break
        s = alpha[:, None] * step
        theta[active] += s
        new_cost, g3 = objective(theta[active].reshape(-1, 3, nb), rows=active)
        evaluations += active.size
        assert g3 is not None
        g_new = g3.reshape(active.size, n)
        y = g_new - g[active]
        sy = np.einsum("bi,bi->b", s, y)
        update = sy > 1e-12 * np.maximum(np.abs(new_cost), 1.0)
        if update.any():  # the BFGS inverse-Hessian update
            rows, s_u, y_u = active[update], s[update], y[update]
            rho = (1.0 / sy[update])[:, None, None]
            hy = np.einsum("bij,bj->bi", h_inv[rows], y_u)
            yhy = np.einsum("bi,bi->b", y_u, hy)[:, None, None]
            ss = s_u[:, :, None] * s_u[:, None]  # s s^T
            hys = hy[:, :, None] * s_u[:, None]  # (H y) s^T
            h_inv[rows] += (1.0 + rho * yhy) * rho * ss - rho * (hys + hys.transpose(0, 2, 1))
        cost[active], g[active] = new_cost, g_new
    return theta.reshape(n_batch, 3, nb), cost, evaluations / max(n_batch, 1)


def check_plannable(name: str, mission: Any) -> None:
    """Refuse a mission msa's problem does not cover: it needs one stationary point and the
    3-state filter (the rendezvous); ``ValueError`` naming the policy and the mission."""
    m = mission
    if m.filter.size != 3 or m.avoids_points or m.moving_points or m.n_points != 1:
        raise ValueError(
            f"policy {name!r} is written for the rendezvous (one stationary point, the "
            f"3-state filter); the {m.name} mission is not"
        )


class MultiStepPolicy(ScriptedPolicy):
    """Multi-step dual control to t_f (module docstring): EO plus the first block's Delta.

    Args:
        env: a vision-guidance env, batched env or mission (the rendezvous).
        horizon: the maneuver horizon [steps] (``None``: the class's, to t_f for ``msa``),
            then the EO tail; at least 1.
    """

    name = "msa"
    osa = True
    extra_options = ("horizon",)
    horizon: int | None = None

    def __init__(self, env: Any, horizon: int | None = None, **kwargs: Any) -> None:
        super().__init__(env, **kwargs)
        if horizon is not None:
            if (
                isinstance(horizon, bool)
                or not isinstance(horizon, (int, np.integer))
                or horizon < 1
            ):
                raise ValueError(f"horizon must be a whole number of steps >= 1, got {horizon!r}")
            self.horizon = int(horizon)
        check_plannable(self.name, self.mission)
        if self.gradient != "analytic":
            raise ValueError(
                f"policy {self.name!r} has the analytic gradient only, got {self.gradient!r}"
            )
        self._plans: dict[float, Plan] = {}
        self.evaluations = 0.0  # objective evaluations per env of the last decision

    def plan(self, T: float) -> Plan:
        """The rollout maps from the time to go ``T`` [s] (memoised)."""
        plan = self._plans.get(T)
        if plan is None:
            m = self.mission
            if len(self._plans) > 4096:
                self._plans.clear()
            plan = make_plan(m.step_durations(T), T, m.sx, m.sv, self.horizon)
            self._plans[T] = plan
        return plan

    def law(self, o: Any, ops: Any) -> tuple:
        p = self._problem(o, ops, self.margin)
        a_eo = estimated_optimal(p)
        single = isinstance(p.T, float)
        if single:
            p = p._replace(
                rel=tuple(np.array([v]) for v in p.rel), dvel=tuple(np.array([v]) for v in p.dvel),
                T=np.array([p.T]), covariance=tuple(np.array([v]) for v in p.covariance),
                boresight=tuple(np.array([v]) for v in p.boresight),
            )  # fmt: skip
        delta = self.maneuver(p)
        if single:
            return tuple(a + float(dl[0]) for a, dl in zip(a_eo, delta, strict=True))
        return tuple(a + dl for a, dl in zip(a_eo, delta, strict=True))

    def maneuver(self, p: Any) -> tuple[Array, Array, Array]:
        """The first block's Delta [ft/s^2] for a batch's terminal problems (columns)."""
        rel = np.stack(np.broadcast_arrays(*p.rel), axis=1).astype(float)
        vel = np.stack(np.broadcast_arrays(*p.dvel), axis=1).astype(float)
        n = rel.shape[0]
        T = np.broadcast_to(np.asarray(p.T, dtype=float), (n,))
        cov = tuple(np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in p.covariance)
        bore = np.stack(np.broadcast_arrays(*p.boresight), axis=1).astype(float)
        out = np.zeros((n, 3))
        self.evaluations = 0.0
        for t in np.unique(T):
            rows = np.nonzero(T == t)[0]
            plan = self.plan(float(t))
            if plan.n_blocks == 0:
                continue
            attitude = self._attitudes(plan, rel[rows], vel[rows], bore[rows])
            objective = Objective(
                plan, rel[rows], vel[rows], tuple(c[rows] for c in cov), attitude, self.mission
            )
            theta, _, evaluations = minimise(objective, len(rows))
            self.evaluations += evaluations * len(rows) / n
            out[rows] = theta[:, :, 0]
        return out[:, 0], out[:, 1], out[:, 2]

    def _attitudes(self, plan: Plan, rel: Array, vel: Array, bore: Array) -> Array | None:
        """L_c at the nodes 1..K along the Delta = 0 rollout, ``(B, K, 3, 3)`` (``None``: the
        inertial camera, L_c = I)."""
        mode = self.mission.camera_mode
        if mode == "inertial":
            return None
        K = len(plan.durations)
        if mode == "los0":
            L = camera.attitude_from_boresight(bore)
            return np.broadcast_to(L[:, None], (len(rel), K, 3, 3))

        def at_nodes(coeff: Array) -> tuple[Array, ...]:  # (x, y, z) at the nodes 1..K, (B, K)
            v = rel[:, None, :] * coeff[1:, 0, None] + vel[:, None, :] * coeff[1:, 1, None]
            return tuple(v[..., i] for i in range(3))

        velocity = at_nodes(plan.velocity)  # predicted V_v [ft/s]
        axis = velocity
        if mode == "gimbal":  # the mission's gimbal point, the env's gimbal rule
            estimate = at_nodes(plan.position)  # predicted X_hat [ft]
            seen = np.ones(estimate[0].shape, dtype=bool)
            target, ok = self.mission.gimbal_target([estimate], [seen], [estimate], ARRAY_OPS)
            axis = camera.gimbal_axis(target, ok, velocity, ARRAY_OPS)
        # a vanishing axis keeps the current boresight (as OSA's prediction does)
        held = camera.held_axis(axis, tuple(bore[:, None, i] for i in range(3)), ARRAY_OPS)
        return camera.attitude_from_boresight(np.stack(np.broadcast_arrays(*held), axis=-1))


class MultiStepShortPolicy(MultiStepPolicy):
    """``msa`` with a maneuver horizon of ``MSA_SHORT_HORIZON`` steps, then the EO tail."""

    name = "msa20"
    horizon = MSA_SHORT_HORIZON


register_policy("msa", MultiStepPolicy)
register_policy("msa20", MultiStepShortPolicy)

__all__ = ["MSA_BLOCKS", "MSA_SHORT_HORIZON", "MultiStepPolicy", "MultiStepShortPolicy"]
