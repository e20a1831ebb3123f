"""The paper's guidance laws as policies with Stable-Baselines3's ``predict()``.

A policy asks the mission's problem (``policies.problems``) for the LQ terminal problem an
observation poses (``Problem.terminal_problem``: the aim point, the time to go and weights, and the
EKF of the point the next measurement informs), applies the law to it and returns the action in
units of ``a_max``. It reads only the observation and the mission's static parameters (weights,
step, noise scale, camera mode, speed, separation), never the true state. Every law is written once
for one observation (Python floats) and a batch ``(B, n)`` (the observation's columns as arrays),
with the elementwise operations of ``ops.FLOAT_OPS`` / ``ops.ARRAY_OPS``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from policies.problems import TerminalProblem, problem_of
from vision_guidance_env import camera, guidance
from vision_guidance_env.camera import IDENTITY_ROWS as _IDENTITY
from vision_guidance_env.dynamics import propagate_relative_components
from vision_guidance_env.missions.base import Mission, Range
from vision_guidance_env.ops import ARRAY_OPS, FLOAT_OPS, Ops

Array = NDArray[np.float64]

_FLOAT, _ARRAY = FLOAT_OPS, ARRAY_OPS
_MEMO_SIZE = 4096  # most memoised time terms kept


def mission_of(env: Any) -> Mission:
    """The mission object of ``env``: a ``Mission``, a vision-guidance env (single or batched,
    wrappers allowed), or anything with a ``mission`` attribute that is one."""
    if isinstance(env, Mission):
        return env
    for candidate in (env, getattr(env, "unwrapped", None)):
        mission = getattr(candidate, "mission", None)
        if isinstance(mission, Mission):
            return mission
    raise TypeError(
        f"expected a vision-guidance env, batched env or mission, got {type(env).__name__}"
    )


class ScriptedPolicy:
    """The estimated-optimal law and, with ``osa``, its one-step-ahead maneuver, on the LQ
    terminal problem the mission reads from an observation.

    Args:
        env: a vision-guidance env (single or batched, wrappers allowed) or its mission; only
            the mission's static parameters are read.
        margin: extra radius [ft] of an avoidance geometry (the obstacle mission's collision
            cone's safety circle for the aiming point). 0 is the paper; a positive margin is
            the labelled ``*-margin`` variant.
        confidence: k of the chance-constrained collision cone: each obstacle's cone is that
            of its estimate moved k sigma nearer along the line of sight
            (``guidance.near_point``; the labelled ``*-cc`` variants). 0 is the paper.
    """

    name = "scripted"
    osa = False
    extra_options: tuple[str, ...] = ()
    """Keyword options of this law beyond ``margin`` (``make_policy``)."""

    def __init__(self, env: gym.Env | Any, margin: float = 0.0, confidence: float = 0.0) -> None:
        self.mission = m = mission_of(env)
        self.margin = MARGIN_RANGE.check("margin", margin, what="")
        self.confidence = CONFIDENCE_RANGE.check("confidence", confidence, what="")
        self.layout = m.layout
        self.observation_space, self.action_space = m.spaces()
        self.controlled_axes = list(m.controlled_axes)
        self._axes = tuple(m.controlled_axes)
        self._a_max = m.a_max  # [ft/s^2] (static: read once)
        self._problem = problem_of(m).terminal_problem
        self._time_cache: dict[tuple, tuple] = {}

    # ----------------------------------------------------------------------------------------
    def predict(
        self,
        observation: NDArray[np.floating] | Any,
        state: tuple[NDArray, ...] | None = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], tuple[NDArray, ...] | None]:
        """SB3 ``PolicyPredictor.predict``: observation(s) -> (action(s), state).

        Args:
            observation: ``(n,)`` or ``(B, n)`` raw env observation(s).
            state: unused (the laws are memoryless); returned unchanged.
            episode_start: unused.
            deterministic: unused (the laws are deterministic).

        Returns:
            ``(action, state)``: action ``(n_act,)`` or ``(B, n_act)`` float32 in [-1, 1].
        """
        a_max = self._a_max
        if isinstance(observation, np.ndarray) and observation.shape == (self.layout.size,):
            # one observation: the law in Python floats, no numpy call on tiny arrays
            accel = self.law(observation.tolist(), _FLOAT)
            action: list[float] = []
            for i in self._axes:  # clip to [-1, 1], keeping a NaN (the env then raises)
                c = accel[i] / a_max
                action.append(-1.0 if c < -1.0 else 1.0 if c > 1.0 else c)
            return np.array(action, dtype=np.float32), state
        obs = np.asarray(observation)
        single = obs.ndim == 1
        batch = obs[None, :] if single else obs
        if batch.ndim != 2 or batch.shape[1] != self.layout.size:
            raise ValueError(
                f"observation must have shape ({self.layout.size},) or (B, {self.layout.size}), "
                f"got {obs.shape}"
            )
        accel = self._law_columns(batch)
        command = np.stack(np.broadcast_arrays(*(accel[i] for i in self.controlled_axes)), axis=1)
        actions = np.clip(command / a_max, -1.0, 1.0).astype(np.float32)
        return (actions[0] if single else actions), state

    def acceleration(self, obs: Array) -> Array:
        """Commanded acceleration [ft/s^2], shape ``(B, 3)``, before clipping to ``a_max``;
        0 on the axes the action does not control."""
        accel = np.stack(np.broadcast_arrays(*self._law_columns(obs)), axis=-1)
        return np.where(self.mission.axis_mask > 0.0, accel, 0.0)

    def _law_columns(self, obs: Array) -> tuple:
        """The law on the columns of a batch ``(B, n)``: the acceleration's 3 components."""
        # one copy: float64, contiguous rows of the transpose
        return self.law(list(np.ascontiguousarray(obs.T, dtype=np.float64)), _ARRAY)

    # ----------------------------------------------------------------------------------------
    # the laws
    # ----------------------------------------------------------------------------------------
    def law(self, o: Any, ops: Ops) -> tuple:
        """The commanded acceleration (x, y, z) [ft/s^2] of one observation's entries (floats,
        ``ops = FLOAT_OPS``) or of a batch's columns (arrays, ``ARRAY_OPS``)."""
        p = self._problem(o, ops, self.margin, self.confidence)  # k = 0: the paper's problem
        a_eo = estimated_optimal(p)
        if not self.osa:
            return a_eo
        return self._with_delta(p, a_eo, ops)

    def _next_measurement(self, p: TerminalProblem, a_eo: tuple, ops: Ops) -> tuple:
        """``(d, X*^-_{k+1}, L_c(t_{k+1}), expected)``: the env's next step [s], the predicted
        estimate after it under EO's (clipped) action (eq. 31), the camera attitude then and
        where the env will measure the predicted point."""
        m = self.mission
        d = m.step_length(p.T_episode)  # the env's next step [s]
        a_max = m.a_max
        clip = ops.clip
        a0, a1, a2 = a_eo
        a_next = (clip(a0, -a_max, a_max), clip(a1, -a_max, a_max), clip(a2, -a_max, a_max))
        vel = p.velocity
        closing = vel if p.closing_velocity is None else p.closing_velocity  # V_v - V_point
        pred = propagate_relative_components(p.estimate, closing, a_next, d)  # (eq. 31) X*^-
        if m.camera_mode == "inertial":
            att: tuple = _IDENTITY
        else:
            vel_next = (vel[0] + a_next[0] * d, vel[1] + a_next[1] * d, vel[2] + a_next[2] * d)
            gimbal = None
            if m.camera_mode == "gimbal":
                gimbal = propagate_relative_components(p.gimbal, closing, a_next, d)
            att = self._next_attitude(ops, p.boresight, gimbal, p.gimbal_ok, vel_next)
        c0, c1, c2 = camera.to_camera_components(att, pred)  # (eq. 4)
        expected = camera.visible_components(c0, c1, c2, m.min_depth, m.tan_fov) & p.active
        return d, pred, att, expected

    def _with_delta(self, p: TerminalProblem, a_eo: tuple, ops: Ops) -> tuple:
        """EO plus the OSA maneuver where a measurement is expected (eq. 23, 32)."""
        if not ops.any(p.active):  # e.g. the obstacle mission's waypoint leg
            return a_eo
        m = self.mission
        a0, a1, a2 = a_eo
        d, pred, att, expected = self._next_measurement(p, a_eo, ops)
        if not ops.any(expected):
            return a_eo
        # rows without a measurement: any point on the boresight (their Delta_a is discarded)
        pred = ops.select(expected, tuple(pred), (att[0], att[1], att[2]))
        T1 = ops.maximum(p.T - d, 0.0)
        if p.cross is not None:  # a point with an estimated velocity: the general forms
            # P^-_XX and S_XX = [P^- W P^-]_XX (eqs. 11, 29); B_{k+1} as before (eq. 28, 36)
            p_pred, s_xx = guidance.osa_moving_weights(
                p.covariance, p.cross[0], p.cross[1], d, T1, p.sx, p.sv, m.filter_q
            )
            coeff, scale = self._time_terms(T1, d, p.sx, p.sv)
            weight = self.information_weight(pred, p_pred, att, coeff, ops, s_xx)
            weight = s_xx if weight is None else weight
            grad = guidance.osa_gradient_components(pred, p_pred, weight, att, m.sigma, d)
            m0, m1, m2 = m.mask3
            delta = (scale * grad[0] * m0, scale * grad[1] * m1, scale * grad[2] * m2)
        else:
            delta = self._osa_delta(pred, p.covariance, att, T1, d, p.sx, p.sv, ops)
        where = ops.where
        return (  # (eq. 23)
            a0 + where(expected, delta[0], 0.0),
            a1 + where(expected, delta[1], 0.0),
            a2 + where(expected, delta[2], 0.0),
        )

    def _osa_delta(
        self, pred: tuple, p6: tuple, att: tuple, T1: Any, d: Any, sx: Any, sv: Any, ops: Ops
    ) -> tuple:
        """Delta_a = (Lambda(T1) / (2 beta)) grad f on the controlled axes (eq. 32, 36) for a
        stationary point: ``pred`` X_hat*^-_{k+1} [ft], ``p6`` P^-_{k+1} (6 entries, ``COV_INDEX``)
        [ft^2], ``att`` L_c(t_{k+1}) row-major, ``T1`` and ``d`` [s]; components [ft/s^2]."""
        m = self.mission
        coeff, scale = self._time_terms(T1, d, sx, sv)
        weight = self.information_weight(pred, p6, att, coeff, ops)
        if weight is None:  # S_{k+1} = coeff P E P (eq. 36) enters the kernel as (coeff, E)
            grad = guidance.osa_gradient_components(pred, p6, None, att, m.sigma, d, coeff, m.mask3)
        else:
            grad = guidance.osa_gradient_components(pred, p6, weight, att, m.sigma, d)
        m0, m1, m2 = m.mask3
        return (scale * grad[0] * m0, scale * grad[1] * m1, scale * grad[2] * m2)

    def information_weight(
        self, pred: tuple, cov: tuple, att: tuple, coeff: Any, ops: Ops,
        s_osa: tuple | None = None,
    ) -> tuple | None:  # fmt: skip
        """The weight S of the information term tr[S H^T Gamma^-1 H] the maneuver climbs (eq.
        30), as 6 entries (``COV_INDEX``), from the predicted estimate, P^- (of the position),
        L_c(t_{k+1}) and OSA's coefficient s / Lambda (eq. 36); ``s_osa``: OSA's weight where
        it is not coeff P E P (the 6-state filter's S_XX = [P^- W P^-]_XX, eq. 29). ``None``:
        OSA's weight, the paper's. The information laws (``policies.information``) override
        it."""
        return None

    def _time_terms(self, T1: Any, d: Any, sx: Any, sv: Any) -> tuple:
        """``(s / Lambda(T1), Lambda(T1) / (2 beta))`` of eqs. 36-37 and 32: terms of the times
        and weights only. Memoised for one observation of a mission whose times repeat (the
        rendezvous' T1 takes the values t_f - k d again and again): this saves 0.66 us of a
        6 us decision (benchmarks/bench_tricks.py)."""
        key = (T1, d, sx, sv) if self.mission.repeating_times and isinstance(T1, float) else None
        terms: tuple | None = None if key is None else self._time_cache.get(key)
        if terms is None:
            lam = guidance.lq_lambda(T1, sx, sv)  # Lambda(T1) (eq. 35)
            terms = (guidance.osa_s(T1, sx, sv) / lam, guidance.osa_scale(T1, d, sx, sv, lam))
            if key is not None:
                if len(self._time_cache) > _MEMO_SIZE:
                    self._time_cache.clear()
                self._time_cache[key] = terms
        return terms

    def _next_attitude(
        self, ops: Ops, boresight: tuple, gimbal: Any, gimbal_ok: Any, velocity_next: tuple
    ) -> tuple:
        """L_c(t_{k+1}) row-major (9 entries), held fixed in the OSA gradient (at Delta_a = 0).

        Evaluated at Delta_a = 0 (the gradient of eqs. 38-40 holds L_c(t_{k+1}) fixed): for
        the velocity and gimbal cameras the env's actual attitude also moves a little with
        Delta_a. The gimbal follows ``gimbal`` (the predicted estimate of the mission's
        gimbal point) where ``gimbal_ok`` and it is non-zero, else the camera looks along
        ``velocity_next``, V_v(t_{k+1}); ``los0`` keeps the current ``boresight``.
        """
        mode = self.mission.camera_mode
        if mode == "los0":
            axis = boresight
        elif mode == "gimbal":
            axis = camera.gimbal_axis(gimbal, gimbal_ok, velocity_next, ops)
        else:
            axis = velocity_next
        axis = camera.held_axis(axis, boresight, ops)  # a vehicle at rest: the current axis
        L = camera.attitude_from_boresight(np.stack(np.broadcast_arrays(*axis), axis=-1))
        if L.ndim == 2:
            return tuple(L.ravel().tolist())
        return tuple(L[..., i, j] for i in range(3) for j in range(3))

    def __repr__(self) -> str:
        m = self.mission
        return f"{type(self).__name__}(mission={m.name!r}, camera={m.camera_mode!r})"


def estimated_optimal(p: TerminalProblem) -> tuple:
    """The closed-form LQ terminal law on the estimate (eq. 20, 34, 43):
    a = k1 (X_aim - X_v) - k2 (V_v - V_f) per axis [ft/s^2] (0 on uncontrolled axes, where
    the problem has 0 in ``rel`` and ``dvel``, for a finite time to go)."""
    k1, k2 = guidance.lq_gains(p.T, p.sx, p.sv)  # (eq. 34)
    r, v = p.rel, p.dvel
    return (k1 * r[0] - k2 * v[0], k1 * r[1] - k2 * v[1], k1 * r[2] - k2 * v[2])  # (eq. 20)


class EstimatedOptimalPolicy(ScriptedPolicy):
    """Estimated optimal (EO) law: the LQ terminal law with the EKF estimate (eq. 20, 34, 43).

    Rendezvous: a = k1 X_hat - k2 V_v. Obstacle mission: the waypoint law (eq. 43) on Y and Z,
    or, when a detected obstacle's estimate is critical by the 3-D collision cone, the same law
    towards the cone's aiming point with V_f = [u, 0, 0] (eq. 44), for the closest critical one.
    """

    name = "eo"
    osa = False


class OSASuboptimalPolicy(ScriptedPolicy):
    """One-step-ahead suboptimal law: EO plus the dual-control maneuver Delta_a (eq. 23, 32).

    Delta_a = 1/2 B_{k+1}^-1 grad f, the expected drop in cost from the next measurement, with
    the analytic gradient (eqs. 36-40). Zero where no measurement is expected at t_{k+1}; in the
    obstacle mission only while avoiding, from the avoided obstacle's EKF, on Y and Z.
    """

    name = "osa"
    osa = True


POLICIES: dict[str, type[ScriptedPolicy]] = {
    "eo": EstimatedOptimalPolicy,
    "osa": OSASuboptimalPolicy,
}

MARGIN_VARIANT = 3.0
"""Safety-circle margin [ft] of the labelled ``eo-margin`` / ``osa-margin`` variants."""

MARGIN_RANGE = Range(0.0, 1e3, "ft")
"""Valid margins [ft] (the valid range of the obstacle mission's ``d_min``)."""

CONFIDENCE_RANGE = Range(0.0, 100.0)
"""Valid confidence parameters k of the chance-constrained cone."""

CC_MARGIN = 0.0
"""Geometric margin g [ft] of the labelled ``eo-cc`` / ``osa-cc`` variants."""

CC_CONFIDENCE = 3.0
"""Confidence parameter k of the ``eo-cc`` / ``osa-cc`` variants: the cone of each obstacle
reasons about its estimate 3 sigma nearer along the line of sight (the setting of the
README's Pareto table that meets the paper scenario's aim)."""

CC_BASES = ("eo", "osa")
"""The laws with a chance-constrained ``-cc`` variant."""

POLICY_NAMES: list[str] = ["eo", "osa", "eo-margin", "osa-margin", "eo-cc", "osa-cc"]
"""Every law's name (with its ``-margin`` variant, and ``-cc`` for ``CC_BASES``), in
registration order."""


def register_policy(name: str, policy: type[ScriptedPolicy]) -> None:
    """Make ``make_policy(name)`` (and ``name-margin``) build ``policy``: the one line a new
    law's file adds."""
    if "-" in name or name in POLICIES:
        raise ValueError(f"policy name {name!r} is taken or has a '-'")
    POLICIES[name] = policy
    bases = list(POLICIES)
    # in place: every module that imported the list sees the new law
    POLICY_NAMES[:] = [*bases, *(f"{b}-margin" for b in bases), *(f"{b}-cc" for b in CC_BASES)]


def make_policy(name: str, env: gym.Env | Any, **kwargs: Any) -> ScriptedPolicy:
    """Scripted policy by name for ``env`` (a single or batched env, or a mission).

    ``"eo"`` and ``"osa"`` are the paper's laws; ``"eo-margin"`` and ``"osa-margin"`` add a
    3 ft margin to the collision cone's safety circle (an improved-geometry variant, not the
    paper; identical to the plain laws in the rendezvous); ``"eo-cc"`` and ``"osa-cc"`` use the
    chance-constrained cone (``CC_CONFIDENCE`` sigma nearer along the line of sight; ours).
    ``"aopt"``, ``"dopt"`` and ``"perp"`` are the information laws of
    ``policies.information``, ``"msa"`` and ``"msa20"`` the multi-step laws of
    ``policies.multistep`` (option ``horizon``), ``"msa_net"`` the network that imitates msa
    (``policies.amortised``, option ``weights``): ours, not the paper's.
    """
    base, _, variant = name.partition("-")
    if name not in POLICY_NAMES:
        raise ValueError(f"unknown policy {name!r}; choose from {list(POLICY_NAMES)}")
    cc = ("confidence",) if base in CC_BASES else ()  # the chance cone: eo and osa only
    allowed = ("margin", *cc, *POLICIES[base].extra_options)
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} of policy {name!r}; allowed: {', '.join(allowed)}"
        )
    if variant == "margin":
        kwargs.setdefault("margin", MARGIN_VARIANT)
    elif variant == "cc":
        kwargs.setdefault("margin", CC_MARGIN)
        kwargs.setdefault("confidence", CC_CONFIDENCE)
    policy = POLICIES[base](env, **kwargs)
    policy.name = name
    return policy
