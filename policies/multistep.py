"""Multi-step dual control: the maneuvers that minimise the predicted cost to the end.

Ours, not the paper's (the paper names the multi-step stochastic optimum as future work). OSA
(eq. 23, 32) weighs the information of the next measurement only; ``msa`` plans extra
maneuvers Delta over blocks of steps from now to t_f and weighs the information of every
measurement the rollout predicts. At each decision:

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
  the objective smooth; the env clips the applied action as for every policy. J and its
  analytic gradient (an adjoint pass: reverse sums of dJ/dY_n, then the chain rule through
  the image point and the linear rollout) are evaluated for a batch of envs at once, every
  node quantity a stacked array (``Objective.evaluate``);
- minimised by trust-region Newton per env (``minimise``, batched in numpy, is the reference
  form; the policy runs ``minimise_compiled``, the same iteration compiled with numba one env
  at a time in ``policies.multistep_jit``, tested against it): each iteration solves
  (H + mu H0) s = -g per env (one dense (3 nb, 3 nb) solve), H0 the exact Hessian of the
  control + J* part (the same for every env and axis of one time to go; for one block of one
  step with the next measurement's information only, H0's step is OSA's: that Hessian is
  OSA's B_{k+1} of eq. 28, 36 up to the sampled EO tail, tested), H the model Hessian of J:
  exact (forward differences of the analytic gradient, ``fd_hessian``) at a cold start and
  wherever a full step cut |g| by less than ``REFRESH_RATIO``, else BFGS-updated; mu > 0
  only where H is not positive definite; the step is limited to a trust radius in H0's
  metric (a cold start's begins at the length of H0's Newton step, so the first steps stay
  in the basin the BFGS this replaced reached). An env's solve has converged when
  max |dJ/dDelta| <= ``GRAD_TOL`` (1 + |J|). The action is EO(T_0) + Delta_1.

The receding-horizon warm start (SB3's ``predict(obs, state, episode_start)``): the state
holds each env's plan (Delta per block, the model Hessian and the time to go it was made at).
The next decision, one step later, starts from that plan one step on: the per-step maneuver
profile less its first step, averaged over the new blocks (``shift_maps``), with the model
Hessian's information part H - H0 carried by the same map (measured: within 1.4 % of the
exact Hessian at the new optimum on the rendezvous). ``episode_start`` rows, ``state=None``
(the memoryless call) and a state of another time to go start cold from Delta = 0. J is not
convex: on the rendezvous the warm and the memoryless solves reach the same plan (to 1e-6
ft/s^2, tested); on the moving target, where Delta = 0 can sit on a plateau with no predicted
measurement (J about 5000 where a maneuvering plan costs 25-90), the warm start keeps the
maneuvering minimum the memoryless solve (and the old BFGS from Delta = 0) cannot reach, and
elsewhere can settle in a neighbouring minimum (within 1 % of J, tested).

Measured (``benchmarks/bench_planners.py``, tests): ``GRAD_TOL`` / 100 moves no action by more
than 9e-9 a_max (1e-6 tested); a warm decision takes a median 3-5 Newton iterations (about 6
objective rows per env with the occasional exact Hessian), a cold one 5-15 on the rendezvous
and up to about 70 on the moving target (``MAX_ITERATIONS`` = 200 bounds both). Every
decision of the benchmark's single-observation episodes met the gradient test, and every one
of the rendezvous' batched decisions; on the moving target's batches a few hit the iteration
bound first (99.99 % of 204,800 decisions met it at N = 1024; msa20 99.98 % at N = 128).

The moving target (a point at an unknown constant velocity, the 6-state [X; V] filter): the
same rollout (r = X_hat, v = V_v - V_hat_t: the relative motion under a is the same), the
information about the state now, x_0 = [X_0; V_0], whose measurement at node n has the rows
M_n [I, tau_n I] (tau_n the time from now), so Y0_n = Y_0 + sum_m [I; tau_m I] S_m [I, tau_m I]
with S_m the position information above; each update's drop weighed by W(T_n) of eq. 29 (per
axis the 2 x 2 of ``guidance.osa_w_components``; its XX entry is the rendezvous' w): J's
information term is -1/2 sum_n tr[Phi(tau_n)^T W(T_n) Phi(tau_n) (P0_{n-1} - P0_n)]
(``Objective._information6``). Without process noise this is the EKF's recursion (tested); the
filter's ``process_noise`` q must be 0 (its default): the prediction has none (refused
otherwise). The predicted vehicle velocity (the velocity camera's axis) adds the target's
estimated velocity.

The obstacle mission's problem is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies import multistep_jit
from policies.scripted import ScriptedPolicy, estimated_optimal, register_policy
from vision_guidance_env import camera, guidance
from vision_guidance_env.layout import COV6_INDEX
from vision_guidance_env.ops import ARRAY_OPS, Ops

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

GRAD_TOL = 1e-8
"""An env's solve has converged when max |dJ/dDelta| <= GRAD_TOL x (1 + |J|) [J per ft/s^2]."""

MAX_ITERATIONS = 200
"""Newton iterations per decision at most (measured: warm decisions a median 3-5, max about 50
on one observation; a cold start on the moving target up to about 70; a few of the moving
target's batched decisions reach this bound)."""

FD_STEP = 1e-6
"""Relative step of the finite-difference Hessian (of the analytic gradient): within 1e-5 of
central differences (measured on the rendezvous)."""

ACCEPT = 0.1
"""A Newton step is accepted where J falls by at least this fraction of the predicted decrease."""

ROUNDING = 1e-13
"""Changes of J below this x (1 + |J|) are rounding (measured: about 5e-12 at J = 48 on the
moving target): there a step is accepted if max |g| falls."""

REFRESH_RATIO = 0.5
"""The model Hessian is recomputed exactly after an accepted full step that reduced |g| by
less than this factor (0.1: 11.3 objective rows per env and decision on a batch of the
rendezvous, 0.5: 5.9, 1.0: some envs then take 200 iterations)."""


MAX_DAMPING = 6
"""Raises of the damping mu (x 10, from at least 0.1) until H + mu H0 is positive definite,
before the step falls back to H0's."""

_TINY = 1e-300

CHUNK = 32
"""Rows of the batch the objective evaluates at once."""

SHIFT_TOL = 1e-6
"""A plan made at T_old [s] warm-starts the decision at T where |T_old - d_0 - T| <= SHIFT_TOL x
max(1, T) (d_0 its first step; the observation's times to go are float32)."""

NB_MAX = len(MSA_BLOCKS) + 1
"""Most maneuver blocks of a plan (the state's layout)."""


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
        beta_pv, beta_vv: for the 6-state [X; V], the coefficients of tr[E P0_n,XV] (each of
            the two off-diagonal blocks) and tr[E P0_n,VV] for the nodes 1..K, shape ``(K,)``:
            1/2 of the differences of Phi(tau_n)^T W(T_n) Phi(tau_n) (``make_plan``).
        elapsed: tau_n = T - T_n, the time from now to the nodes 1..K [s], shape ``(K,)``.
        hessian_inv: the inverse Hessian of the control + J* part in the nb maneuvers of one
            axis, shape ``(nb, nb)``; ``hessian`` itself.
        blocks: the maneuver block of each step (-1 past the maneuver horizon), ``(K,)``.
        hessian3: ``hessian`` for the 3 axes, ``(3 nb, 3 nb)`` (axis-major, as
            ``theta.reshape(B, 3 nb)``).
        derived: arrays derived from these once, by name (``minimise_compiled``'s).
    """

    durations: Array
    position: Array
    velocity: Array
    accel: Array
    beta: Array
    beta_pv: Array
    beta_vv: Array
    elapsed: Array
    hessian: Array
    hessian_inv: Array
    blocks: NDArray[np.int64]
    hessian3: Array
    derived: dict[Any, Any] = field(default_factory=dict, compare=False, repr=False)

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

    def half_difference(v: Array) -> Array:  # 1/2 (v_n - v_{n+1}), v_{K+1} = 0
        return np.asarray(0.5 * (v - np.concatenate((v[1:], [0.0]))))

    beta = half_difference(w)
    # the 6-state [X; V]: the drop of update n is 1/2 tr[W(T_n) (P^-_n - P_n)] (eq. 29), and
    # P_n = Phi(tau_n) P0_n Phi(tau_n)^T with P0_n the covariance of the state now given the
    # measurements to node n, so its weight on P0_n is Phi^T W Phi (per axis, Phi = [[1, tau],
    # [0, 1]]): the XX entry w_pp (= w), XV tau w_pp + w_pv, VV tau^2 w_pp + 2 tau w_pv + w_vv
    elapsed = T - times[1:]  # tau_n [s]
    wpp, wpv, wvv = (np.asarray(c) for c in guidance.osa_w_components(times[1:], sx, sv))
    beta_pv = half_difference(elapsed * wpp + wpv)
    beta_vv = half_difference(elapsed * (elapsed * wpp + 2.0 * wpv) + wvv)
    ag, rg, vg = accel[:, 2:], position[K, 2:], velocity[K, 2:]
    hessian = ag.T @ (d[:, None] * ag) + sx * np.outer(rg, rg) + sv * np.outer(vg, vg)
    return Plan(
        d, position, velocity, accel, beta, beta_pv, beta_vv, elapsed, hessian,
        np.linalg.inv(hessian), blocks, np.kron(np.eye(3), hessian),
    )  # fmt: skip


def shift_maps(old: Plan, new: Plan, shift: float) -> tuple[Array, Array] | None:
    """The receding-horizon maps from the plan of one decision to that of the next, ``shift``
    [s] later: ``(M, A)`` with M ``(nb_new, nb_old)`` and A ``(nb_old, nb_new)`` (``None``
    where either plan has no maneuver).

    The old plan's maneuver profile per step (Delta of each step's block, 0 past the horizon)
    is resampled at the new steps (the old step holding each new step's midpoint) and
    averaged over the new blocks, weighted by the steps' durations: Delta_new = M Delta_old
    (the warm start). A maps the other way (each old block's mean of the new profile, the old
    steps now past getting 0): a model Hessian's information part H - H0 in the old maneuvers
    carries over as A^T (H - H0) A (per axis pair). By time, not step index: a time to go
    read from the float32 observation can add a last step of a few microseconds.
    """
    nb_old, nb_new = old.n_blocks, new.n_blocks
    if nb_old == 0 or nb_new == 0:
        return None
    d_old, d_new = old.durations, new.durations
    start_old = np.concatenate(([0.0], np.cumsum(d_old)[:-1]))  # [s] from the old decision
    start_new = np.concatenate(([0.0], np.cumsum(d_new)[:-1]))  # [s] from the new decision

    def step_at(t: Array, starts: Array) -> NDArray[np.intp]:
        return np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)

    # the old step of each new step (midpoints), and the new step of each old step
    bo = old.blocks[step_at(shift + start_new + 0.5 * d_new, start_old)]
    bn = new.blocks
    both = (bo >= 0) & (bn >= 0)
    M = np.zeros((nb_new, nb_old))
    np.add.at(M, (bn[both], bo[both]), d_new[both])
    M /= np.bincount(bn[bn >= 0], weights=d_new[bn >= 0], minlength=nb_new)[:, None]
    mid_old = start_old + 0.5 * d_old - shift  # [s] from the new decision
    bn_old = np.where(mid_old >= 0.0, new.blocks[step_at(mid_old, start_new)], -1)
    bo_all = old.blocks
    pair = (bo_all >= 0) & (bn_old >= 0)
    A = np.zeros((nb_old, nb_new))
    np.add.at(A, (bo_all[pair], bn_old[pair]), d_old[pair])
    weight = np.bincount(bo_all[bo_all >= 0], weights=d_old[bo_all >= 0], minlength=nb_old)
    A /= weight[:, None]
    return M, A


_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))  # COV_INDEX order
_I6, _J6 = np.array([i for i, _ in _PAIRS]), np.array([j for _, j in _PAIRS])
_SYM = np.array([[0, 3, 4], [3, 1, 5], [4, 5, 2]])  # the 3 x 3 from the 6 entries
# the adjugate of [[a, b, c], [b, d, e], [c, e, f]] (entries a d f b c e): cof = C1 C2 - C3 C4
_C1, _C2 = np.array([1, 0, 0, 4, 3, 3]), np.array([2, 2, 1, 5, 5, 4])
_C3, _C4 = np.array([5, 4, 3, 3, 4, 0]), np.array([5, 4, 3, 2, 1, 5])


class Objective:
    """The predicted cost J(Delta) of one time to go for a batch of observations and its
    gradient (module docstring).

    Args:
        plan: the rollout maps (``make_plan``).
        rel, vel: r_0 = X_hat and v_0 = V_v - V_point (the rendezvous: V_v; the moving
            target: -V_hat), shape ``(B, 3)`` [ft, ft/s].
        cov: the observed covariance P_0 (of X), 6 entries each ``(B,)``, or their
            ``(B, 6)`` array [ft^2].
        attitude: L_c at the nodes 1..K, shape ``(B, K, 3, 3)``, or ``None`` (inertial: I).
        mission: the static parameters (sigma, a_max, sx, sv, min_depth, tan_fov, mask3).
        cross: for the 6-state [X; V] (a moving point), the observed P_XV (9 entries,
            row-major) [ft^2/s] and P_VV (6 entries) [ft^2/s^2], each ``(B,)``; ``None``: the
            3-state filter (X only).
    """

    def __init__(
        self, plan: Plan, rel: Array, vel: Array, cov: tuple | Array, attitude: Array | None,
        mission: Any, cross: tuple[tuple, tuple] | None = None,
    ) -> None:  # fmt: skip
        self.plan = plan
        z_part = plan.position[:, :2]  # (K+1, 2)
        self.r_free = rel[:, :, None] * z_part[:, 0] + vel[:, :, None] * z_part[:, 1]  # (B,3,K+1)
        self.a_free = rel[:, :, None] * plan.accel[:, 0] + vel[:, :, None] * plan.accel[:, 1]
        ve = plan.velocity[-1]
        self.v_end_free = rel * ve[0] + vel * ve[1]  # (B, 3)
        if cross is None:  # Y_0 = P_0^-1 [1/ft^2], (B, 6)
            rows = cov if isinstance(cov, np.ndarray) else np.stack(cov, axis=1).astype(float)
            self._y0: Array = multistep_jit.inverse3_rows(np.ascontiguousarray(rows))
            self.y0 = tuple(self._y0.T)
        else:
            pxx = tuple(cov.T) if isinstance(cov, np.ndarray) else cov
            self._y0 = information6(pxx, *cross)  # (B, 21)
            self.y0 = tuple(self._y0.T)
        self.six = cross is not None
        self.attitude = attitude
        self.mask = np.asarray(mission.mask3, dtype=float)
        self.sigma2 = mission.sigma**2
        self.a_max = mission.a_max
        self.sx, self.sv = mission.sx, mission.sv
        lo, hi = GATE_DEPTH
        self.depth_lo, self.depth_span = lo * mission.min_depth, (hi - lo) * mission.min_depth
        self.tan_fov = mission.tan_fov
        self.recorded: dict[str, Any] = {}
        # stacked layouts of the evaluation: Y_0's entries (B, 6 or 21) above, and L_c by row,
        # entry and node, (B, 3, 3, K) (None: the inertial camera)
        self._Lc = (
            None if attitude is None else np.ascontiguousarray(attitude.transpose(0, 2, 3, 1))
        )

    def __call__(
        self,
        theta: Array,
        gradient: bool = True,
        rows: NDArray[np.intp] | None = None,
        record: bool = False,
    ) -> tuple[Array, Array | None]:
        """``evaluate`` on chunks of at most ``CHUNK`` rows (the same numbers; arrays of a
        chunk's nodes stay in the CPU's cache: ``bench_planners.py``)."""
        n = theta.shape[0]
        if n <= CHUNK or record:
            return self.evaluate(theta, gradient, rows, record)
        index = np.arange(n) if rows is None else np.asarray(rows)
        parts = [
            self.evaluate(theta[i : i + CHUNK], gradient, index[i : i + CHUNK])
            for i in range(0, n, CHUNK)
        ]
        cost = np.concatenate([c for c, _ in parts])
        if not gradient:
            return cost, None
        return cost, np.concatenate([g for _, g in parts if g is not None])

    def evaluate(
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
        P_n at the nodes 1..K (6 entries ``(B, K)`` [ft^2]; the 6-state problem's 21, its
        ``COV6_INDEX``) and ``gate`` g_n ``(B, K)``.

        The nodes' quantities are stacked arrays (3-vectors ``(B, 3, K)``, the measurement
        rows m_k ``(B, 2, 3, K)``, symmetric 3 x 3 as their 6 entries ``(B, 6, K)`` or full
        ``(B, 3, 3, K)``), so one numpy call covers every entry (``bench_planners.py``)."""
        plan = self.plan
        d = plan.durations
        rg, ag, vg = plan.position[:, 2:], plan.accel[:, 2:], plan.velocity[-1, 2:]
        r_free, a_free, v_free, Lc = self.r_free, self.a_free, self.v_end_free, self._Lc
        y0 = self._y0
        if rows is not None:
            r_free, a_free, v_free = r_free[rows], a_free[rows], v_free[rows]
            y0 = y0[rows]
            Lc = None if Lc is None else Lc[rows]
        r = r_free + theta @ rg.T  # (B, 3, K+1) [ft]
        a = a_free + theta @ ag.T  # (B, 3, K) [ft/s^2]
        v_end = v_free + theta @ vg  # (B, 3)
        r_end = r[:, :, -1]
        # control + J* (eq. 7, 33) and the soft bound
        excess = np.maximum(np.abs(a) - self.a_max, 0.0)
        cost = 0.5 * np.einsum("bij,j->b", a * a + BOUND_PENALTY * excess * excess, d)
        cost = cost + 0.5 * (self.sx * (r_end * r_end).sum(1) + self.sv * (v_end * v_end).sum(1))
        # the predicted information at the nodes 1..K
        x = r[:, :, 1:]  # (B, 3, K)
        c = x if Lc is None else np.einsum("brik,bik->brk", Lc, x)  # (eq. 4)
        c0 = c[:, 0]
        gate, dgate0 = smoothstep((c0 - self.depth_lo) / self.depth_span)
        dgate0 = dgate0 / self.depth_span
        depth = np.maximum(c0, self.depth_lo)
        inv_depth = 1.0 / depth
        dgate12 = None
        if self.tan_fov is not None:
            c12 = c[:, 1:]
            k = self.tan_fov**2 * depth * depth
            rho = np.sqrt((c12 * c12).sum(1) / k)
            fov, dfov = smoothstep((1.0 - rho) / (1.0 - GATE_FOV))
            dfov = -dfov / (1.0 - GATE_FOV)  # d fov / d rho
            drho0 = np.where(c0 > self.depth_lo, -rho * inv_depth, 0.0)
            gd = gate * dfov
            dgate0 = dgate0 * fov + gd * drho0
            dgate12 = (gd / (k * np.maximum(rho, _TINY)))[:, None] * c12
            gate = gate * fov
        h = c[:, 1:] * inv_depth[:, None]  # the image point (eq. 5), (B, 2, K)
        n_rows, K = c0.shape
        if Lc is None:  # m_k = L_k - h_k L_0 in inertial coordinates
            m = np.zeros((n_rows, 2, 3, K))
            m[:, 0, 1] = 1.0
            m[:, 1, 2] = 1.0
            m[:, :, 0] = -h
        else:
            m = Lc[:, 1:] - h[:, :, None] * Lc[:, None, 0]
        scale = gate / self.sigma2
        inc = scale[:, None] * (m[:, :, _I6] * m[:, :, _J6]).sum(1)  # dY_n, (B, 6, K)
        if self.six:
            info, covariance, G6 = self._information6(y0, inc, gradient, record)
            cost = cost + info
        else:
            p = _sym3_inverse(y0[:, :, None] + np.cumsum(inc, axis=2))  # P_n = Y_n^-1 [ft^2]
            covariance = tuple(p[:, e] for e in range(6))
            trace = np.einsum("bik,i->bk", p[:, :3], self.mask)  # tr[E P_n]
            cost = cost + trace @ plan.beta
        if record:
            self.recorded = {"position": r, "covariance": covariance, "gate": gate}
        if not gradient:
            return cost, None
        if self.six:
            assert G6 is not None
            G = G6
        else:  # adjoint: dJ/dY_n = -beta_n P_n E P_n, dJ/d(dY_m) = sum_{n >= m} dJ/dY_n
            P = p[:, _SYM]  # (B, 3, 3, K)
            pep = np.einsum("bikn,k,bkjn->bijn", P, self.mask, P) * plan.beta
            G = -np.cumsum(pep[..., ::-1], axis=-1)[..., ::-1]
        # tr(G dY) with dY = (gate / sigma^2) (m1 m1^T + m2 m2^T), dm_k = -dh_k L_0
        Gm = np.einsum("bijn,bkjn->bkin", G, m)  # G m_k, (B, 2, 3, K)
        quad = np.einsum("bkin,bkin->bn", m, Gm)  # tr(G S)
        q = Gm[:, :, 0] if Lc is None else np.einsum("bkin,bin->bkn", Gm, Lc[:, 0])
        dh = (-2.0 * scale)[:, None] * q  # dJ/dh_k
        dquad = quad / self.sigma2  # dJ/dgate
        dc = np.empty_like(c)
        dc[:, 1:] = dh * inv_depth[:, None]
        dc[:, 0] = np.where(c0 > self.depth_lo, -(dh * h).sum(1) * inv_depth, 0.0)
        dc[:, 0] += dquad * dgate0
        if dgate12 is not None:
            dc[:, 1:] += dquad[:, None] * dgate12
        dx = dc if Lc is None else np.einsum("brik,brk->bik", Lc, dc)  # dJ/dx = L^T dJ/dc
        grad = dx @ rg[1:]  # (B, 3, nb)
        grad = grad + (d * (a + BOUND_PENALTY * excess * np.sign(a))) @ ag
        grad = grad + self.sx * r_end[:, :, None] * rg[-1] + self.sv * v_end[:, :, None] * vg
        return cost, grad * self.mask[None, :, None]

    def _information6(
        self, y0: Array, inc: Array, gradient: bool, record: bool = False
    ) -> tuple[Array, tuple, Array | None]:
        """The 6-state information term: ``(its cost (B,), P_n at the nodes 1..K (21 entries,
        ``COV6_INDEX``, each (B, K)) [ft^2, ft^2/s, ft^2/s^2] with ``record``, else (), G)``
        with G ``(B, 3, 3, K)`` the dJ/dS_m, S_m = the measurement's position information
        (``None`` without ``gradient``), for Y_0's 21 entries ``y0`` ``(B, 21)`` (Y_XX 6,
        Y_XV 9 row-major, Y_VV 6) and the S_m's 6 entries ``inc`` ``(B, 6, K)``.

        The information about the state now, x_0 = [X_0; V_0]: a measurement at node m sees
        X_m = X_0 + tau_m V_0 + (known control terms), so its rows are M_m [I, tau_m I] and
        Y0_n = Y_0 + sum_{m <= n} [I; tau_m I] S_m [I, tau_m I] (exactly the EKF recursion
        of Phi = [[I, d I], [0, I]] without process noise, which msa requires); P0_n =
        Y0_n^-1 by blocks (the 3 x 3 adjugate and its Schur complement), J's term sum_n
        tr[B_n P0_n] (``Plan.beta*``), dJ/dY0_n = -P0_n B_n P0_n, and dJ/dS_m = [I, tau_m I]
        (sum_{n >= m} dJ/dY0_n) [I; tau_m I]. The 3 x 3 blocks are stacked ``(B, 3, 3, K)``.
        """
        plan = self.plan
        tau = plan.elapsed  # (K,) [s]
        n_rows = y0.shape[0]
        moments = np.cumsum(inc[:, None] * np.stack((np.ones_like(tau), tau, tau * tau))[:, None],
                            axis=-1)  # fmt: skip
        A6 = y0[:, 0:6, None] + moments[:, 0]  # Y_XX, (B, 6, K)
        Bm = y0[:, 6:15].reshape(n_rows, 3, 3)[..., None] + moments[:, 1][:, _SYM]  # Y_XV
        C6 = y0[:, 15:21, None] + moments[:, 2]  # Y_VV
        Ai6 = _sym3_inverse(A6)  # Y_XX^-1
        Ai = Ai6[:, _SYM]
        F = _mul3(Ai, Bm)  # Y_XX^-1 Y_XV
        BtF = _mul3(Bm.transpose(0, 2, 1, 3), F)
        S6 = C6 - 0.5 * (BtF[:, _I6, _J6] + BtF[:, _J6, _I6])
        Z6 = _sym3_inverse(S6)  # P_VV = Schur^-1
        Z = Z6[:, _SYM]
        Y = -_mul3(F, Z)  # P_XV = -Y_XX^-1 Y_XV P_VV
        YFt = _mul3(Y, F.transpose(0, 2, 1, 3))
        X6 = Ai6 - 0.5 * (YFt[:, _I6, _J6] + YFt[:, _J6, _I6])  # P_XX = Y_XX^-1 + F P_VV F^T
        X = X6[:, _SYM]
        e = self.mask
        b1, b2, b3 = plan.beta, plan.beta_pv, plan.beta_vv
        diag = np.arange(3)
        info = (e @ X6[:, :3]) @ b1 + 2.0 * ((e @ Y[:, diag, diag]) @ b2) + (e @ Z6[:, :3]) @ b3
        covariance: tuple = ()
        if record:  # P_n at node n: Phi(tau_n) P0_n Phi(tau_n)^T
            full = np.empty((n_rows, 6, 6, tau.size))
            full[:, :3, :3] = X + tau * (Y + Y.transpose(0, 2, 1, 3)) + (tau * tau) * Z
            full[:, :3, 3:] = Y + tau * Z
            full[:, 3:, :3] = full[:, :3, 3:].transpose(0, 2, 1, 3)
            full[:, 3:, 3:] = Z
            covariance = tuple(full[:, i, j] for i, j in COV6_INDEX)
        if not gradient:
            return info, covariance, None
        # P B P blocks with B = [[b1 E, b2 E], [b2 E, b3 E]]: the rows of P B are
        # [L1, L2] = [(b1 X + b2 Y) E, (b2 X + b3 Y) E] and [M1, M2] = [(b1 Yt + b2 Z) E, ...]
        Yt = Y.transpose(0, 2, 1, 3)
        E = e[:, None]
        L1, L2 = (b1 * X + b2 * Y) * E, (b2 * X + b3 * Y) * E
        M1, M2 = (b1 * Yt + b2 * Z) * E, (b2 * Yt + b3 * Z) * E
        dxx = _mul3(L1, X) + _mul3(L2, Yt)
        dxv = _mul3(L1, Y) + _mul3(L2, Z)
        dvv = _mul3(M1, Y) + _mul3(M2, Z)
        parts = np.stack(
            (dxx[:, _I6, _J6], dxv[:, _I6, _J6] + dxv[:, _J6, _I6], dvv[:, _I6, _J6]), axis=1
        )  # (B, 3, 6, K)
        rc = np.cumsum(parts[..., ::-1], axis=-1)[..., ::-1]  # sums from node m to the end
        G6 = -(rc[:, 0] + tau * rc[:, 1] + (tau * tau) * rc[:, 2])
        return info, covariance, G6[:, _SYM]


def _columns(entries: tuple, n: int) -> Array:
    """The entries (floats or ``(n,)`` arrays) as the columns of an ``(n, len)`` float array."""
    out = np.empty((n, len(entries)))
    for i, e in enumerate(entries):
        out[:, i] = e
    return out


def _sym3_inverse(y: Array) -> Array:
    """The inverses of symmetric 3 x 3 given as their 6 entries (``COV_INDEX``) ``(B, 6, K)``,
    the same layout, by the adjugate (``linalg3.sym3_inverse``: where det <= 0 the adjugate
    itself)."""
    cof = y[:, _C1] * y[:, _C2] - y[:, _C3] * y[:, _C4]
    det = y[:, 0] * cof[:, 0] + y[:, 3] * cof[:, 3] + y[:, 4] * cof[:, 4]
    return np.asarray(cof / np.where(det > 0.0, det, 1.0)[:, None])


def _mul3(a: Array, b: Array) -> Array:
    """The 3 x 3 products a_n b_n of stacked ``(B, 3, 3, K)``."""
    return np.asarray(np.einsum("bikn,bkjn->bijn", a, b))


def _reverse_cumsum(x: Array) -> Array:
    """sum_{n >= m} x_n along the last axis."""
    return np.cumsum(x[..., ::-1], axis=-1)[..., ::-1]


def _transpose(a: list) -> list[list[Any]]:
    return [[a[j][i] for j in range(3)] for i in range(3)]


def _add(a: list, b: list) -> list[list[Any]]:
    return [[a[i][j] + b[i][j] for j in range(3)] for i in range(3)]


EIGEN_FLOOR = 1e-12
"""Smallest eigenvalue of the observed 6 x 6 covariance msa inverts, relative to its largest: a
known target velocity (``v0_std`` = 0, P_VV = 0) and float32 rounding give a finite Y_0."""


# the 6 x 6 [[P_XX, P_XV], [P_XV^T, P_VV]] row-major from its 21 entries (P_XX 6 (COV_INDEX),
# P_XV 9 row-major, P_VV 6), and those 21 entries' places in the 6 x 6
_SYM_OF = {(i, j): k for k, (i, j) in enumerate(_PAIRS)} | {(j, i): k for k, (i, j) in
                                                          enumerate(_PAIRS)}  # fmt: skip
_FROM21 = np.array(
    [_SYM_OF[i, j] if i < 3 and j < 3 else 6 + 3 * i + (j - 3) if i < 3
     else 6 + 3 * j + (i - 3) if j < 3 else 15 + _SYM_OF[i - 3, j - 3]
     for i in range(6) for j in range(6)]
)  # fmt: skip
_TO21 = np.array(
    [6 * i + j for i, j in _PAIRS] + [6 * i + 3 + j for i in range(3) for j in range(3)]
    + [6 * (3 + i) + 3 + j for i, j in _PAIRS]
)  # fmt: skip


def information6(pxx: tuple, pxv: tuple, pvv: tuple) -> Array:
    """Y_0 = P_0^-1 of the observed 6 x 6 covariance, its eigenvalues floored at
    ``EIGEN_FLOOR`` x the largest: its 21 entries ``(B, 21)`` (Y_XX 6 (``COV_INDEX``), Y_XV 9
    row-major, Y_VV 6).

    Args:
        pxx: P_XX, 6 entries (``COV_INDEX``) [ft^2]; pxv: P_XV, 9 entries row-major [ft^2/s];
            pvv: P_VV, 6 entries [ft^2/s^2]; each ``(B,)``.
    """
    flat = np.stack(np.broadcast_arrays(*pxx, *pxv, *pvv), axis=1).astype(float)  # (B, 21)
    n = flat.shape[0]
    P = flat[:, _FROM21].reshape(n, 6, 6)
    lam, vec = np.linalg.eigh(P)
    lam = np.maximum(lam, EIGEN_FLOOR * np.maximum(lam[:, -1:], _TINY))
    Y = (vec / lam[:, None, :]) @ vec.transpose(0, 2, 1)
    return np.asarray(Y.reshape(n, 36)[:, _TO21])


@dataclass
class Solution:
    """What ``minimise`` leaves for a batch of ``B`` envs with ``n = 3 nb`` maneuvers.

    Attributes:
        theta: the maneuvers Delta, shape ``(B, 3, nb)`` [ft/s^2].
        cost: J there, shape ``(B,)``.
        hessian: the model Hessian of J there (exact or secant-updated), shape ``(B, n, n)``
            [1/(ft/s^2)^2 J units], in the order of ``theta.reshape(B, n)``.
        iterations: the Newton iterations each env took, shape ``(B,)``.
        converged: each env met max |g| <= tol (1 + |J|), shape ``(B,)``.
        evaluations: the objective's rows (cost and gradient) per env, the finite-difference
            Hessians' included.
        hessians: the finite-difference Hessians per env.
    """

    theta: Array
    cost: Array
    hessian: Array
    iterations: NDArray[np.int64]
    converged: NDArray[np.bool_]
    evaluations: float
    hessians: float


def _free_directions(objective: Objective) -> NDArray[np.bool_]:
    """The maneuvers of the controlled axes, ``(3 nb,)`` (the others stay 0)."""
    return np.repeat(objective.mask > 0.0, objective.plan.n_blocks)


def _control_hessian(plan: Plan, fixed: NDArray[np.intp]) -> Array:
    """H0: the control + J* part's Hessian ``(3 nb, 3 nb)`` with the ``fixed`` maneuvers' rows
    and columns those of I (they stay 0)."""
    H0 = plan.hessian3.copy()
    H0[fixed, :] = 0.0
    H0[:, fixed] = 0.0
    H0[fixed, fixed] = 1.0
    return H0


def fd_hessian(objective: Objective, theta: Array, grad: Array, rows: NDArray[np.intp]) -> Array:
    """The Hessian of J by forward differences of the analytic gradient along each controlled
    maneuver (steps ``FD_STEP`` x (1 + |Delta|)), symmetrised: ``(R, n, n)`` for ``theta`` and
    ``grad`` ``(R, n)`` of the batch's ``rows``; one objective call of R x (free directions)
    rows. The other axes' rows and columns are 0."""
    nb = objective.plan.n_blocks
    R, n = theta.shape
    free = np.flatnonzero(_free_directions(objective))
    f = free.size
    h = FD_STEP * (1.0 + np.abs(theta[:, free]))  # (R, f) [ft/s^2]
    trial = np.repeat(theta[:, None, :], f, axis=1)  # (R, f, n)
    trial[:, np.arange(f), free] += h
    _, g = objective(trial.reshape(R * f, 3, nb), rows=np.repeat(rows, f))
    assert g is not None
    diff = (g.reshape(R, f, n) - grad[:, None, :]) / h[:, :, None]  # row k: column free[k]
    H = np.zeros((R, n, n))
    H[:, free, :] = diff
    return 0.5 * (H + H.transpose(0, 2, 1))


def minimise(
    objective: Objective,
    n_batch: int,
    iterations: int = MAX_ITERATIONS,
    theta0: Array | None = None,
    hessian0: Array | None = None,
    tol: float = GRAD_TOL,
) -> Solution:
    """Trust-region Newton on ``objective`` for each env of the batch, at most
    ``iterations`` iterations.

    Start: ``theta0`` ``(B, 3, nb)`` (``None``: Delta = 0) and the model Hessian
    ``hessian0`` ``(B, n, n)`` (``None``, or NaN rows: the exact one, ``fd_hessian``; such a
    cold row's trust radius starts at the length of the control + J* part's Newton step,
    the first step of the BFGS this replaced, a warm row's is unbounded). Each iteration
    solves (H + mu H0) s = -g per env (one dense ``(n, n)`` solve; H0 the control + J*
    part's exact Hessian, its metric |s|_H0 = sqrt(s^T H0 s) the trust region's; mu >= 0 is
    raised only where H is indefinite enough to give no descent direction), shortens s to
    the radius and evaluates J and g at theta + s. The step is accepted where J falls by at
    least ``ACCEPT`` x the model's predicted decrease (or, within rounding of J, where
    max |g| falls): the radius then doubles if the step reached it and the model predicted
    well; a refused step quarters it. An accepted step updates H by BFGS's secant formula;
    where it cut |g| by less than ``REFRESH_RATIO``, or a step on an updated H was refused,
    H is recomputed exactly. An env stops when max |g| <= ``tol`` (1 + |J|).
    """
    plan = objective.plan
    nb = plan.n_blocks
    n = 3 * nb
    free = _free_directions(objective)
    fixed = np.flatnonzero(~free)
    H0 = _control_hessian(plan, fixed)
    all_rows = np.arange(n_batch)
    theta = np.zeros((n_batch, n)) if theta0 is None else theta0.reshape(n_batch, n).copy()
    cost, g3 = objective(theta.reshape(n_batch, 3, nb))
    assert g3 is not None
    g = g3.reshape(n_batch, n)
    rows_evaluated = float(n_batch)
    n_hessians = 0
    H = np.zeros((n_batch, n, n)) if hessian0 is None else hessian0.copy()
    cold = np.ones(n_batch, bool) if hessian0 is None else ~np.isfinite(H).all(axis=(1, 2))
    exact = cold.copy()
    radius = np.full(n_batch, np.inf)
    if cold.any():  # the exact Hessian where none is given
        rows = all_rows[cold]
        H[rows] = fd_hessian(objective, theta[rows], g[rows], rows)
        rows_evaluated += rows.size * int(free.sum())
        n_hessians += rows.size
        h0_step = np.linalg.solve(H0, g[rows].T).T
        radius[rows] = np.sqrt(np.einsum("bi,bi->b", h0_step, g[rows]))
    mu = np.zeros(n_batch)
    count = np.zeros(n_batch, dtype=np.int64)
    refresh = np.zeros(n_batch, dtype=bool)
    converged = np.abs(g).max(axis=1) <= tol * (1.0 + np.abs(cost))
    for _ in range(iterations):
        active = np.flatnonzero(~converged)
        if active.size == 0:
            break
        todo = active[refresh[active] & ~exact[active]]
        if todo.size:  # the exact Hessian where the model's steps were poor
            H[todo] = fd_hessian(objective, theta[todo], g[todo], todo)
            rows_evaluated += todo.size * int(free.sum())
            n_hessians += todo.size
            exact[todo] = True
            refresh[todo] = False
        ga = g[active]
        model = H[active]
        if fixed.size:  # the uncontrolled axes' maneuvers stay 0
            model[:, fixed, :] = 0.0
            model[:, :, fixed] = 0.0
            model[:, fixed, fixed] = 1.0
        m = 0.1 * mu[active]  # the damping decays unless needed again
        m[m < 1e-6] = 0.0
        step = np.zeros_like(ga)
        pending = np.arange(active.size)
        for _ in range(MAX_DAMPING):  # raise mu where H + mu H0 is not positive definite
            A = model[pending] + m[pending, None, None] * H0
            pd = _positive_definite(A)
            s = np.zeros((pending.size, n))
            if pd.any():
                with np.errstate(all="ignore"):
                    s[pd] = -np.linalg.solve(A[pd], ga[pending[pd]][:, :, None])[:, :, 0]
            slope = np.einsum("bi,bi->b", s, ga[pending])
            ok = pd & np.isfinite(slope) & (slope < 0.0)
            step[pending[ok]] = s[ok]
            pending = pending[~ok]
            if pending.size == 0:
                break
            m[pending] = np.maximum(10.0 * m[pending], 0.1)
        if pending.size:  # the control + J* part's Newton step: always a descent direction
            step[pending] = -np.linalg.solve(H0, ga[pending].T).T
        mu[active] = m
        length = np.sqrt(((step @ H0) * step).sum(axis=1))  # |s|_H0
        cut = np.minimum(1.0, radius[active] / np.maximum(length, _TINY))
        step *= cut[:, None]
        slope = np.einsum("bi,bi->b", step, ga)
        # the damped model's decrease along t s_N (s_N its minimiser): (t - t^2 / 2) g.s_N
        predicted = (1.0 - 0.5 * cut) * slope
        every = active.size == n_batch  # all rows: no gather
        new_cost, g3 = objective(
            (theta[active] + step).reshape(-1, 3, nb), rows=None if every else active
        )
        assert g3 is not None
        rows_evaluated += active.size
        g_new = g3.reshape(active.size, n)
        change = new_cost - cost[active]
        flat = np.abs(change) <= ROUNDING * (1.0 + np.abs(cost[active]))
        better_g = np.abs(g_new).max(axis=1) < np.abs(ga).max(axis=1)
        ratio = change / np.minimum(predicted, -_TINY)
        accept = np.isfinite(new_cost) & ((ratio >= ACCEPT) | (flat & better_g))
        count[active] += 1
        r = radius[active]
        grow = accept & (ratio > 0.75) & (cut < 1.0)
        r = np.where(grow, 2.0 * r, r)
        r = np.where(accept, r, 0.25 * length * cut)
        radius[active] = r
        refresh[active[~accept & ~exact[active]]] = True  # refused on an updated model
        rows_a = active[accept]
        if rows_a.size:
            s_a, y_a = step[accept], g_new[accept] - ga[accept]
            H_a = H[rows_a]
            Hs = np.einsum("bij,bj->bi", H_a, s_a)
            sHs = np.einsum("bi,bi->b", s_a, Hs)
            sy = np.einsum("bi,bi->b", s_a, y_a)
            scale = 1e-12 * np.einsum("bi,bi->b", s_a, s_a)
            upd = (sy > scale) & (sHs > scale)
            if upd.any():  # BFGS on the Hessian: H s = y afterwards
                u, Hu, yu = H_a[upd], Hs[upd], y_a[upd]
                H_a[upd] = (
                    u
                    + yu[:, :, None] * yu[:, None, :] / sy[upd][:, None, None]
                    - Hu[:, :, None] * Hu[:, None, :] / sHs[upd][:, None, None]
                )
            H[rows_a] = H_a
            g_norm = np.linalg.norm(ga[accept], axis=1)
            g_new_norm = np.linalg.norm(g_new[accept], axis=1)
            exact[rows_a] = False
            # a full step that cut |g| too little: the model is poor (a cut step may be slow)
            refresh[rows_a] = (g_new_norm > REFRESH_RATIO * g_norm) & (cut[accept] >= 1.0)
            theta[rows_a] += s_a
            cost[rows_a] = new_cost[accept]
            g[rows_a] = g_new[accept]
            converged[rows_a] = np.abs(g[rows_a]).max(axis=1) <= tol * (1.0 + np.abs(cost[rows_a]))
    return Solution(
        theta.reshape(n_batch, 3, nb), cost, H, count, converged,
        rows_evaluated / max(n_batch, 1), n_hessians / max(n_batch, 1),
    )  # fmt: skip


def compiled_problem(objective: Objective) -> tuple[tuple, tuple]:
    """The problem's arrays as ``multistep_jit`` takes them: ``(per env, shared)``.

    Per env (leading axis B): r_free ``(B, 3, K + 1)``, a_free ``(B, 3, K)``, v_end_free
    ``(B, 3)``, Y_0's entries ``(B, 6)`` (the 6-state's ``(B, 21)``), L_c ``(B, 3, 3, K)``
    (``(1, 3, 3, 1)`` zeros for the inertial camera) and whether it is given. Shared: the
    plan's maps rg ``(K + 1, nb)``, ag ``(K, nb)`` and vg ``(nb,)``, the steps ``(K,)`` [s],
    beta ``(K,)``, the mask ``(3,)``, the scalars (``multistep_jit.PARAMETERS``), whether it
    is the 6-state problem, tau ``(K,)`` [s], beta_pv and beta_vv ``(K,)``, H0 ``(n, n)``
    with the uncontrolled maneuvers' rows I, its inverse, and the controlled and the
    uncontrolled maneuvers' indices."""
    plan = objective.plan
    free = _free_directions(objective)
    key = ("compiled", free.tobytes())
    maps = plan.derived.get(key)
    if maps is None:  # per plan and set of controlled axes, once
        fixed = np.flatnonzero(~free)
        H0 = _control_hessian(plan, fixed)
        maps = (
            np.ascontiguousarray(plan.position[:, 2:]), np.ascontiguousarray(plan.accel[:, 2:]),
            np.ascontiguousarray(plan.velocity[-1, 2:]), H0, np.linalg.inv(H0),
            np.flatnonzero(free), fixed,
        )  # fmt: skip
        plan.derived[key] = maps
    rg, ag, vg, H0, H0_inv, free_index, fixed = maps
    m = objective
    par = np.array([
        m.a_max, m.sx, m.sv, m.sigma2, m.depth_lo, m.depth_span,
        -1.0 if m.tan_fov is None else m.tan_fov, BOUND_PENALTY, GATE_FOV,
    ])  # fmt: skip  # multistep_jit.PARAMETERS
    Lc = m._Lc
    per_env = (
        np.ascontiguousarray(m.r_free), np.ascontiguousarray(m.a_free),
        np.ascontiguousarray(m.v_end_free), np.ascontiguousarray(m._y0),
        np.zeros((1, 3, 3, 1)) if Lc is None else Lc, Lc is not None,
    )  # fmt: skip
    shared = (
        rg, ag, vg, plan.durations, plan.beta, m.mask, par, m.six, plan.elapsed, plan.beta_pv,
        plan.beta_vv, H0, H0_inv, free_index, fixed,
    )  # fmt: skip
    return per_env, shared


def minimise_compiled(
    objective: Objective,
    n_batch: int,
    iterations: int = MAX_ITERATIONS,
    theta0: Array | None = None,
    hessian0: Array | None = None,
    tol: float = GRAD_TOL,
) -> Solution:
    """``minimise`` compiled (``policies.multistep_jit``): the same iteration one env at a
    time, so a batched decision is the single decisions' arithmetic."""
    n = 3 * objective.plan.n_blocks
    theta = np.zeros((n_batch, n)) if theta0 is None else theta0.reshape(n_batch, n).copy()
    H = np.full((n_batch, n, n), np.nan) if hessian0 is None else hessian0.copy()
    cost = np.empty(n_batch)
    count = np.zeros(n_batch, dtype=np.int64)
    converged = np.zeros(n_batch, dtype=bool)
    stats = np.zeros(2, dtype=np.int64)
    per_env, shared = compiled_problem(objective)
    sol = np.array([tol, ACCEPT, ROUNDING, REFRESH_RATIO, FD_STEP])  # multistep_jit.SOLVER
    multistep_jit.solve_batch(
        theta, H, cost, count, converged, stats, *per_env, *shared, sol, int(iterations),
        MAX_DAMPING,
    )  # fmt: skip
    return Solution(
        theta.reshape(n_batch, 3, n // 3), cost, H, count, converged,
        float(stats[0]) / max(n_batch, 1), float(stats[1]) / max(n_batch, 1),
    )  # fmt: skip


def _positive_definite(A: Array) -> NDArray[np.bool_]:
    """Whether each of the symmetric ``A`` ``(B, n, n)`` is positive definite (Cholesky)."""
    try:
        np.linalg.cholesky(A)
        return np.ones(A.shape[0], dtype=bool)
    except np.linalg.LinAlgError:  # one by one
        out = np.zeros(A.shape[0], dtype=bool)
        for i, a in enumerate(A):
            try:
                np.linalg.cholesky(a)
                out[i] = np.isfinite(a).all()
            except np.linalg.LinAlgError:
                pass
        return out


def check_plannable(name: str, mission: Any, moving_ok: bool = True) -> None:
    """Refuse a mission msa's problem does not cover: it needs one point to meet, stationary
    with the 3-state filter (the rendezvous) or, with ``moving_ok``, moving with the 6-state
    [X; V] filter (the moving target); ``ValueError`` naming the policy and the mission."""
    m = mission
    three = m.filter.size == 3 and not m.moving_points  # the rendezvous
    six = m.filter.size == 6 and m.moving_points  # the moving target
    if m.avoids_points or m.n_points != 1 or not (three or (six and moving_ok)):
        what = "the rendezvous (a stationary point and the 3-state filter)"
        if moving_ok:
            what += " and the moving target (a moving point and the 6-state filter)"
        raise ValueError(f"policy {name!r} is written for {what}; the {m.name} mission is not")


def _distinct(T: Array) -> Array:
    """The distinct values of the times to go ``T`` ``(n,)`` [s], sorted; one value (a single
    observation, a batch in step) without a sort."""
    return T[:1] if (T == T[0]).all() else np.unique(T)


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
        if self.mission.filter_q > 0.0:
            raise ValueError(
                f"policy {self.name!r} predicts the information without process noise; the "
                f"{self.mission.name} mission's process_noise must be 0 for it, got "
                f"{self.mission.filter_q!r} [ft^2/s^3]"
            )
        self._plans: dict[float, Plan] = {}
        self._shifts: dict[tuple[float, float], tuple[Array, Array] | None] = {}
        self._state_in: tuple[Array, Array, Array] | None = None
        self._state_out: tuple[Array, Array, Array] | None = None
        self.evaluations = 0.0  # objective rows per env of the last decision
        self.iterations = np.zeros(0, dtype=np.int64)  # per row of the last decision
        self.converged = np.zeros(0, dtype=bool)  # per row of the last decision
        self.warm = np.zeros(0, dtype=bool)  # per row of the last decision
        self.cost = np.zeros(0)  # the predicted J of each row's plan, the last decision

    def predict(
        self,
        observation: NDArray[np.floating] | Any,
        state: tuple[NDArray, ...] | None = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], tuple[NDArray, ...] | None]:
        """SB3 ``predict`` with the receding-horizon warm start (module docstring).

        Args:
            observation: ``(n,)`` or ``(B, n)`` raw env observation(s).
            state: ``None`` (every row starts cold: the memoryless answer) or the state an
                earlier call returned for the same rows: ``(Delta (B, 3, NB_MAX) [ft/s^2],
                model Hessian (B, 3 NB_MAX, 3 NB_MAX), T (B,) [s])``, one row per env (a
                single observation: B = 1), T NaN where the row has no plan.
            episode_start: ``(B,)`` bool; True rows start cold (``None``: none).
            deterministic: unused (the law is deterministic).

        Returns:
            ``(action, state)``: the action as ``ScriptedPolicy.predict``'s and the plan of
            this decision for the next one (the same layout).
        """
        obs = np.asarray(observation)
        n = 1 if obs.ndim == 1 else int(obs.shape[0])
        self._state_in = self._incoming(state, episode_start, n)
        self._state_out = None
        try:
            action, _ = super().predict(observation, None, None, deterministic)
        finally:
            self._state_in = None
        out, self._state_out = self._state_out, None
        return action, out

    @staticmethod
    def _incoming(
        state: tuple[NDArray, ...] | None, episode_start: NDArray[np.bool_] | None, n: int
    ) -> tuple[Array, Array, Array] | None:
        """The warm start's input: ``state`` checked, with ``episode_start`` rows cleared."""
        if state is None:
            return None
        if not isinstance(state, tuple) or len(state) != 3:
            raise ValueError("state must be None or the 3-tuple an earlier msa predict returned")
        theta, hessian, T = (np.asarray(a, dtype=float) for a in state)
        nh = 3 * NB_MAX
        if theta.shape != (n, 3, NB_MAX) or hessian.shape != (n, nh, nh) or T.shape != (n,):
            raise ValueError(
                f"state for {n} observation(s) must have shapes ({n}, 3, {NB_MAX}), "
                f"({n}, {nh}, {nh}), ({n},); got {theta.shape}, {hessian.shape}, {T.shape}"
            )
        T = T.copy()
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
            if start.shape != (n,):
                raise ValueError(f"episode_start must have shape ({n},), got {start.shape}")
            T[start] = np.nan
        return theta, hessian, T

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

    def law(self, o: Any, ops: Ops) -> tuple:
        p = self._problem(o, ops, self.margin)
        a_eo = estimated_optimal(p)
        single = isinstance(p.T, float)
        delta = self.maneuver(p, 1 if single else None)
        if single:
            return tuple(a + float(dl[0]) for a, dl in zip(a_eo, delta, strict=True))
        return tuple(a + dl for a, dl in zip(a_eo, delta, strict=True))

    def maneuver(self, p: Any, n: int | None = None) -> tuple[Array, Array, Array]:
        """The first block's Delta [ft/s^2] for a batch's terminal problems (columns: floats
        or ``(n,)`` arrays; ``n`` ``None``: the entries' broadcast length)."""
        if n is None:
            n = int(np.broadcast(*p.rel, *p.dvel, p.T).shape[0])
        rel, vel = _columns(p.rel, n), _columns(p.dvel, n)  # (n, 3) [ft, ft/s]
        T = _columns((p.T,), n)[:, 0]
        cov = _columns(p.covariance, n)  # (n, 6) [ft^2]
        bore = _columns(p.boresight, n)
        # V_v - (V_v - V_point): the point's estimated velocity (0 for a stationary one) [ft/s]
        offset = _columns(p.velocity, n) - vel
        cross = None
        if p.cross is not None:
            cross = (tuple(_columns(p.cross[0], n).T), tuple(_columns(p.cross[1], n).T))
        out = np.zeros((n, 3))
        nh = 3 * NB_MAX
        theta_out = np.zeros((n, 3, NB_MAX))
        hessian_out = np.zeros((n, 3, NB_MAX, 3, NB_MAX))
        T_out = np.full(n, np.nan)
        self.evaluations = 0.0
        self.iterations = np.zeros(n, dtype=np.int64)
        self.converged = np.ones(n, dtype=bool)
        self.warm = np.zeros(n, dtype=bool)
        self.cost = np.full(n, np.nan)
        incoming = self._state_in
        if incoming is not None and incoming[0].shape[0] != n:
            incoming = None  # not this batch's state (e.g. acceleration() inside predict)
        times = _distinct(T)
        for t in times:
            if times.size == 1:  # every row (one time to go): no gathers
                rows, sel = np.arange(n), slice(None)
            else:
                rows = np.nonzero(T == t)[0]
                sel = rows  # type: ignore[assignment]
            plan = self.plan(float(t))
            nb = plan.n_blocks
            if nb == 0:
                continue
            attitude = self._attitudes(plan, rel[sel], vel[sel], bore[sel], offset[sel])
            part = None
            if cross is not None:
                part = (tuple(c[sel] for c in cross[0]), tuple(c[sel] for c in cross[1]))
            objective = Objective(
                plan, rel[sel], vel[sel], cov[sel] if part is None else tuple(cov[sel].T),
                attitude, self.mission, part,
            )  # fmt: skip
            theta0, hessian0, warm = self._warm_start(plan, float(t), rows, incoming)
            solution = minimise_compiled(objective, len(rows), MAX_ITERATIONS, theta0, hessian0)
            self.evaluations += solution.evaluations * len(rows) / n
            self.iterations[sel] = solution.iterations
            self.converged[sel] = solution.converged
            self.warm[sel] = warm
            self.cost[sel] = solution.cost
            out[sel] = solution.theta[:, :, 0]
            theta_out[sel, :, :nb] = solution.theta
            hessian_out[sel, :, :nb, :, :nb] = solution.hessian.reshape(-1, 3, nb, 3, nb)
            T_out[sel] = t
        self._state_out = (theta_out, hessian_out.reshape(n, nh, nh), T_out)
        return out[:, 0], out[:, 1], out[:, 2]

    def _warm_start(
        self, plan: Plan, T: float, rows: NDArray[np.intp], incoming: tuple | None
    ) -> tuple[Array | None, Array | None, NDArray[np.bool_]]:
        """``(theta0 (R, 3, nb), hessian0 (R, n, n), warm (R,))`` for the ``rows`` of one time
        to go ``T`` [s]: the previous plan one step on (``shift_maps``) where the state holds
        the plan of the decision one step before, else Delta = 0 and NaN (the exact Hessian
        there); ``(None, None, all False)`` without any warm row."""
        R = rows.size
        warm = np.zeros(R, dtype=bool)
        if incoming is None:
            return None, None, warm
        theta_in, hessian_in, T_in = incoming
        nb = plan.n_blocks
        n = 3 * nb
        theta0 = np.zeros((R, 3, nb))
        hessian0 = np.full((R, n, n), np.nan)
        H0_new = plan.hessian3
        previous = T_in[rows]
        known = previous[np.isfinite(previous)]
        if known.size == 0:
            return None, None, warm
        olds = _distinct(known)  # the earlier decisions' times to go
        for t_old in olds:
            old = self.plan(float(t_old))
            if abs(float(t_old) - float(old.durations[0]) - T) > SHIFT_TOL * max(1.0, T):
                continue  # not the decision one step before this one
            key = (float(t_old), T)
            if key not in self._shifts:
                if len(self._shifts) > 4096:
                    self._shifts.clear()
                self._shifts[key] = shift_maps(old, plan, float(t_old) - T)
            maps = self._shifts[key]
            if maps is None:
                continue
            M, A = maps
            if olds.size == 1 and known.size == R:  # every row: no gathers
                sel = np.arange(R)
            else:
                sel = np.nonzero(previous == t_old)[0]
            multistep_jit.shift_start(
                theta_in, hessian_in, rows[sel], sel, M, A, old.hessian3, H0_new, theta0,
                hessian0,
            )  # fmt: skip
            warm[sel] = True
        if not warm.any():
            return None, None, warm
        return theta0, hessian0, warm

    def _attitudes(
        self, plan: Plan, rel: Array, vel: Array, bore: Array, offset: Array | None = None
    ) -> Array | None:
        """L_c at the nodes 1..K along the Delta = 0 rollout, ``(B, K, 3, 3)`` (``None``: the
        inertial camera, L_c = I). ``vel`` is V_v - V_point and ``offset`` the point's
        estimated velocity (``None``: 0), so V_v = vel + offset [ft/s]."""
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

        velocity = at_nodes(plan.velocity)  # predicted V_v - V_point [ft/s]
        if offset is not None:
            velocity = tuple(velocity[i] + offset[:, None, i] for i in range(3))  # V_v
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
