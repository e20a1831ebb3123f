"""The paper's guidance laws as policies with Stable-Baselines3's ``predict()``.

A policy decodes the observation (the EKF output and the vehicle's own state) with the env's
observation layout, calls the pure math of ``vision_guidance_env.guidance`` and returns the
action in units of ``a_max``. It reads only the observation and static mission parameters
(weights, step, noise scale, camera mode, speed, separation), never the true state. Every
method takes one observation ``(n,)`` or a batch ``(B, n)``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from vision_guidance_env import camera, guidance
from vision_guidance_env.camera import IDENTITY_ROWS as _IDENTITY
from vision_guidance_env.dynamics import propagate_relative_components
from vision_guidance_env.envs.base import VisionGuidanceEnv
from vision_guidance_env.envs.obstacle_avoidance import N_OBSTACLES
from vision_guidance_env.layout import unpack_covariance

Array = NDArray[np.float64]


_FLOAT, _ARRAY = guidance.FLOAT_OPS, guidance.ARRAY_OPS
_OBSTACLE_FIELDS = ("detected", "estimate", "covariance")


def _base_env(env: Any) -> VisionGuidanceEnv:
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, VisionGuidanceEnv):
        raise TypeError(
            f"expected a vision-guidance env (or a wrapper of one), got {type(env).__name__}"
        )
    return base


class ScriptedPolicy:
    """Common decoding and ``predict()`` of the scripted guidance laws.

    Args:
        env: a ``RendezvousEnv`` or ``ObstacleAvoidanceEnv`` (wrappers allowed); only its
            static parameters are read.
        osa: add the one-step-ahead maneuver Delta_a (eq. 23, 32).
        gradient: ``"analytic"`` (eqs. 38-40) or ``"fd"`` (central differences, for tests).
        margin: obstacle mission only: extra radius [ft] of the collision cone's safety circle
            for the aiming point. 0 is the paper; a positive margin is the labelled
            ``*-margin`` variant.
    """

    name = "scripted"
    osa = False

    def __init__(self, env: gym.Env | Any, gradient: str = "analytic", margin: float = 0.0) -> None:
        base = _base_env(env)
        if gradient not in ("analytic", "fd"):
            raise ValueError(f"gradient must be 'analytic' or 'fd', got {gradient!r}")
        self.gradient = gradient
        if not np.isfinite(margin) or margin < 0.0:
            raise ValueError(f"margin must be a finite number >= 0 [ft], got {margin!r}")
        self.margin = float(margin)
        self.mission = base.mission
        self.layout = base.layout
        self.observation_space = base.observation_space
        self.action_space = base.action_space
        self.controlled_axes = list(base.controlled_axes)
        self.axis_mask = base.axis_mask.copy()
        self.dt = base.dt
        self.sigma = base.sigma
        self.sx, self.sv = base.sx, base.sv
        self.a_max = base.a_max
        self.camera_mode = base.camera_mode
        self.fov_deg = base.fov_deg
        self.min_depth = base.min_depth
        self._tan_fov = None if self.fov_deg is None else math.tan(math.radians(self.fov_deg))
        self._mask3 = tuple(float(m) for m in self.axis_mask)
        self._slices = self.layout.slices
        self._time_cache: dict[tuple[float, float], tuple[float, float]] = {}
        # the obstacle mission's time to the aim point is continuous: nothing to memoise
        self._memo_times = self.mission == "rendezvous"
        if self.mission == "rendezvous":
            self._starts = tuple(
                self._slices[k].start
                for k in ("estimate", "covariance", "velocity", "time_to_go", "boresight")
            )
        if self.mission == "obstacle_avoidance":
            self._starts = tuple(
                self._slices[k].start for k in ("velocity", "waypoint", "time_to_go", "boresight")
            )
            self._obstacle_starts = tuple(
                tuple(self._slices[f"obstacle{i}_{k}"].start for k in _OBSTACLE_FIELDS)
                for i in range(N_OBSTACLES)
            )
            self.u = base.u  # type: ignore[attr-defined]
            self.d_min = base.d_min  # type: ignore[attr-defined]
            self.sx_ap = base.sx_ap  # type: ignore[attr-defined]
            self.sv_ap = base.sv_ap  # type: ignore[attr-defined]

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
            state, episode_start: unused (the laws are memoryless); ``state`` is returned.
            deterministic: unused (the laws are deterministic).

        Returns:
            ``(action, state)``: action ``(n_act,)`` or ``(B, n_act)`` float32 in [-1, 1].
        """
        if isinstance(observation, np.ndarray) and observation.shape == (self.layout.size,):
            # one observation: the law in Python floats, no numpy call on tiny arrays
            o = observation.tolist()
            accel = (
                self._rendezvous_law(o) if self.mission == "rendezvous" else self._obstacle_law(o)
            )
            clip, a_max = _FLOAT.clip, self.a_max  # (clip keeps a NaN: the env then raises)
            action = [clip(accel[i] / a_max, -1.0, 1.0) for i in self.controlled_axes]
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
        action = np.clip(command / self.a_max, -1.0, 1.0).astype(np.float32)
        return (action[0] if single else action), state

    def acceleration(self, obs: Array) -> Array:
        """Commanded acceleration [ft/s^2], shape ``(B, 3)``, before clipping to ``a_max``."""
        return np.stack(np.broadcast_arrays(*self._law_columns(obs)), axis=-1)

    def _law_columns(self, obs: Array) -> tuple:
        """The law on the columns of a batch ``(B, n)``: the acceleration's 3 components."""
        # one copy: float64, contiguous rows of the transpose
        columns = list(np.ascontiguousarray(obs.T, dtype=np.float64))
        if self.mission == "rendezvous":
            return self._rendezvous_law(columns)
        return self._obstacle_law(columns)

    # ----------------------------------------------------------------------------------------
    # ----------------------------------------------------------------------------------------
    def _rendezvous_law(self, o: list) -> tuple:
        """EO (eq. 20, 34) and OSA (eq. 23, 32) for the rendezvous, entry by entry.

        ``o`` is one observation as floats, or the observation's columns as arrays of a batch;
        the same code serves both: the elementwise operations come from ``guidance.FLOAT_OPS``
        or ``guidance.ARRAY_OPS``, and on floats a row without OSA maneuver returns early.
        """
        ops = _FLOAT if isinstance(o[0], float) else _ARRAY
        i_est, i_cov, i_vel, i_t, i_bore = self._starts
        ex, ey, ez = o[i_est], o[i_est + 1], o[i_est + 2]  # X_hat [ft]
        vx, vy, vz = o[i_vel], o[i_vel + 1], o[i_vel + 2]  # V_v [ft/s]
        T = o[i_t]  # [s]
        k1, k2 = guidance.lq_gains(T, self.sx, self.sv)  # (eq. 34)
        a_eo = (k1 * ex - k2 * vx, k1 * ey - k2 * vy, k1 * ez - k2 * vz)  # (eq. 20)
        if not self.osa:
            return a_eo
        d = ops.minimum(self.dt, T)  # the env's next step [s]
        a_max = self.a_max
        a0, a1, a2 = a_eo
        if (
            ops is _FLOAT
            and -a_max <= a0 <= a_max
            and -a_max <= a1 <= a_max
            and -a_max <= a2 <= a_max
        ):
            a_next = a_eo  # what the env applies at Delta_a = 0: within the bound as it is
        else:
            a_next = (
                ops.clip(a0, -a_max, a_max),
                ops.clip(a1, -a_max, a_max),
                ops.clip(a2, -a_max, a_max),
            )
        pred = propagate_relative_components((ex, ey, ez), (vx, vy, vz), a_next, d)  # (eq. 31)
        if self.camera_mode == "inertial":
            att = _IDENTITY
        else:
            att = self._next_attitude_components(
                ops, o[i_bore : i_bore + 3], pred,
                (vx + a_next[0] * d, vy + a_next[1] * d, vz + a_next[2] * d),
            )  # fmt: skip
        expected = self._expected(ops, att, pred)
        cov = o[i_cov : i_cov + 6]
        return self._with_delta(ops, a_eo, expected, pred, cov, att, T, d, self.sx, self.sv)

    def _with_delta(self, ops, a_eo, expected, pred, cov, att, T, d, sx: float, sv: float) -> tuple:
        """EO plus the OSA maneuver where a measurement is expected (eq. 23, 32).

        Args:
            a_eo: the EO acceleration [ft/s^2]; expected: where the env will measure.
            pred: X*^-_{k+1} [ft]; att: L_c(t_{k+1}) row-major.
            cov: the observation's P11, P22, P33, P12, P13, P23 of that point [ft^2].
            T: time to go of the law's terminal condition [s]; d: the next step [s].
            sx, sv: the law's terminal weights.
        """
        if ops is _FLOAT and not expected:
            return a_eo
        c11, c22, c33, c12, c13, c23 = cov
        p6 = (c11, c12, c13, c22, c23, c33)  # P^-_{k+1} = P_k, upper triangle [ft^2]
        if ops is _ARRAY:  # rows without a measurement: any point on the boresight (discarded)
            pred = tuple(np.where(expected, pred[i], att[i]) for i in range(3))
        T1 = ops.maximum(T - d, 0.0)
        if self.gradient == "fd":
            delta = self._delta_fd(pred, p6, att, T1, d, sx, sv)
        else:  # Delta_a = (Lambda(T1) / (2 beta)) grad f on the controlled axes (eq. 32, 36)
            key = (T1, d) if self._memo_times and ops is _FLOAT else None
            terms = None if key is None else self._time_cache.get(key)
            coeff, scale = self._time_terms(T1, d, sx, sv, key) if terms is None else terms
            # S_{k+1} = coeff P E P (eq. 36) enters the kernel as (coeff, E)
            grad = guidance.osa_gradient_components(
                pred, p6, None, att, self.sigma, d, coeff, self._mask3
            )
            m0, m1, m2 = self._mask3
            delta = (scale * grad[0] * m0, scale * grad[1] * m1, scale * grad[2] * m2)
        if ops is _FLOAT:  # (eq. 23)
            return (a_eo[0] + delta[0], a_eo[1] + delta[1], a_eo[2] + delta[2])
        return tuple(a_eo[i] + np.where(expected, delta[i], 0.0) for i in range(3))

    def _expected(self, ops: Any, att: tuple, pred: Any) -> Any:
        """Whether the env will measure the predicted point at t_{k+1}: X_c = L_c X*^-
        (eq. 4) in the field of view and at least ``min_depth`` deep."""
        c0, c1, c2 = camera.to_camera_components(att, pred)  # (eq. 4)
        return camera.visible_components(c0, c1, c2, self.min_depth, self._tan_fov)

    def _delta_fd(self, pred, p6, att, T1, d, sx: float, sv: float) -> tuple:
        """Delta_a with a central-difference gradient, one filter at a time (the test path)."""
        n = int(np.size(pred[0]))

        def rows(values: tuple) -> Array:
            return np.stack([np.broadcast_to(np.asarray(v, float), (n,)) for v in values], -1)

        P = unpack_covariance(rows(tuple(p6[k] for k in (0, 3, 5, 1, 2, 4))))
        L, x = rows(att).reshape(n, 3, 3), rows(pred)
        T1a, da = rows((T1,))[:, 0], rows((d,))[:, 0]
        out = np.stack(
            [
                guidance.osa_delta_a(
                    x[i], P[i], L[i], T1a[i], float(da[i]), sx, sv, self.sigma,
                    self.axis_mask, gradient="fd",
                )
                for i in range(n)
            ]
        )  # fmt: skip
        if isinstance(pred[0], float):
            return tuple(float(v) for v in out[0])
        return tuple(out[:, i] for i in range(3))

    def _time_terms(self, T1: Any, d: Any, sx: float, sv: float, key: Any = None) -> tuple:
        """``(s / Lambda(T1), Lambda(T1) / (2 beta))`` of eqs. 36-37 and 32: terms that depend
        on the times only; memoised under ``key`` (one rendezvous observation: its T1 takes
        the values t_f - k d again and again)."""
        lam = guidance.lq_lambda(T1, sx, sv)  # Lambda(T1) (eq. 35)
        terms = (guidance.osa_s(T1, sx, sv) / lam, guidance.osa_scale(T1, d, sx, sv, lam))
        if key is not None:
            if len(self._time_cache) > 4096:
                self._time_cache.clear()
            self._time_cache[key] = terms
        return terms

    def _next_attitude_components(
        self, ops, boresight, pred, velocity_next, gimbal_ok: Any = None
    ) -> tuple:
        """L_c(t_{k+1}) row-major (9 entries), held fixed in the OSA gradient (at Delta_a = 0).

        Evaluated at Delta_a = 0 (the gradient of eqs. 38-40 holds L_c(t_{k+1}) fixed): for
        the velocity and gimbal cameras the env's actual attitude also moves a little with
        Delta_a. ``pred`` is the predicted estimate the gimbal follows (where ``gimbal_ok``
        and it is non-zero, if ``gimbal_ok`` is given), else the camera looks along
        ``velocity_next``, V_v(t_{k+1}).
        """
        mode = self.camera_mode
        if mode == "inertial":
            return _IDENTITY
        if mode == "los0":
            axis = boresight
        elif mode == "gimbal":
            axis = pred
            if gimbal_ok is not None:
                ok = gimbal_ok & ((pred[0] != 0.0) | (pred[1] != 0.0) | (pred[2] != 0.0))
                axis = ops.select(ok, tuple(pred), tuple(velocity_next))
        else:
            axis = velocity_next
        L = camera.attitude_from_boresight(np.stack(np.broadcast_arrays(*axis), axis=-1))
        if ops is _FLOAT:
            return tuple(L.ravel().tolist())
        return tuple(L[..., i, j] for i in range(3) for j in range(3))

    def _obstacle_law(self, o: list) -> tuple:
        """EO (eq. 43, 44) and OSA (eq. 23, 32) for the obstacle mission, entry by entry.

        Like ``_rendezvous_law``: ``o`` is one observation as floats or the observation's
        columns as arrays. The waypoint law on Y and Z, or, when a detected obstacle's
        estimate is critical by the collision cone, the law towards the aiming point of the
        closest critical one; OSA adds Delta_a from that obstacle's EKF.
        """
        ops = _FLOAT if isinstance(o[0], float) else _ARRAY
        i_vel, i_wp, i_t, i_bore = self._starts
        vel = (o[i_vel], o[i_vel + 1], o[i_vel + 2])  # V_v [ft/s]
        wp = (o[i_wp], o[i_wp + 1], o[i_wp + 2])  # X_wp - X_v [ft]
        T_wp = o[i_t]  # [s]
        radius = self.d_min + self.margin  # [ft]
        # the closest critical obstacle (the first on ties) and the nearest detected one
        # ahead (the gimbal camera's, the env's rule), searched in obstacle order
        avoid = gimbal_ok = False
        best = best_g = math.inf
        aim = (0.0, 0.0, 0.0)
        avoided_est = gimbal_est = (0.0, 0.0, 0.0)  # X_hat_obs - X_v [ft]
        avoided_cov = (0.0,) * 6
        for i_det, i_est, i_cov in self._obstacle_starts:
            det = o[i_det] > 0.5
            if ops is _FLOAT and not det:
                continue
            est = (o[i_est], o[i_est + 1], o[i_est + 2])
            dist = ops.sqrt(est[0] * est[0] + est[1] * est[1] + est[2] * est[2])
            critical, aim_i = guidance.collision_cone_components(est, vel, radius, wp, ops)
            critical = critical & det & (aim_i[0] > 0.0)
            closer = critical & (dist < best)
            best = ops.where(closer, dist, best)
            aim = ops.select(closer, aim_i, aim)
            avoided_est = ops.select(closer, est, avoided_est)
            avoided_cov = ops.select(closer, tuple(o[i_cov : i_cov + 6]), avoided_cov)
            avoid = avoid | critical
            ahead = det & (est[0] > 0.0)
            nearer = ahead & (dist < best_g)
            best_g = ops.where(nearer, dist, best_g)
            gimbal_est = ops.select(nearer, est, gimbal_est)
            gimbal_ok = gimbal_ok | ahead
        k1, k2 = guidance.lq_gains(T_wp, self.sx, self.sv)  # (eq. 43), V_f = [u, 0, 0]
        a_wp = (k1 * wp[1] - k2 * vel[1], k1 * wp[2] - k2 * vel[2])
        if ops is _FLOAT and not avoid:
            return (0.0, a_wp[0], a_wp[1])
        # aim point reached when X_v,x = X_ap,x (eq. 44): T_ap = t_ap - t_k [s]
        T_ap = ops.where(avoid, aim[0], 0.0) / self.u
        k1, k2 = guidance.lq_gains(T_ap, self.sx_ap, self.sv_ap)
        a_eo = (  # (eq. 43, 44) on Y and Z; X is not controlled
            0.0,
            ops.where(avoid, k1 * aim[1] - k2 * vel[1], a_wp[0]),
            ops.where(avoid, k1 * aim[2] - k2 * vel[2], a_wp[1]),
        )
        if not self.osa:
            return a_eo
        d = ops.minimum(self.dt, T_wp)  # the env's next step [s]
        a_max = self.a_max
        a_next = (0.0, ops.clip(a_eo[1], -a_max, a_max), ops.clip(a_eo[2], -a_max, a_max))
        pred = propagate_relative_components(avoided_est, vel, a_next, d)  # (eq. 31) X*^-
        att = self._next_attitude_components(
            ops, o[i_bore : i_bore + 3], propagate_relative_components(gimbal_est, vel, a_next, d),
            tuple(vel[i] + a_next[i] * d for i in range(3)), gimbal_ok,
        )  # fmt: skip
        expected = self._expected(ops, att, pred) & avoid
        return self._with_delta(
            ops, a_eo, expected, pred, avoided_cov, att, T_ap, d, self.sx_ap, self.sv_ap
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}(mission={self.mission!r}, camera={self.camera_mode!r})"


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

POLICY_NAMES = ("eo", "osa", "eo-margin", "osa-margin")


def make_policy(name: str, env: gym.Env | Any, **kwargs: Any) -> ScriptedPolicy:
    """Scripted policy by name for ``env``.

    ``"eo"`` and ``"osa"`` are the paper's laws; ``"eo-margin"`` and ``"osa-margin"`` add a
    3 ft margin to the collision cone's safety circle (an improved-geometry variant, not the
    paper; identical to the plain laws in the rendezvous).
    """
    base, _, variant = name.partition("-")
    if base not in POLICIES or variant not in ("", "margin"):
        raise ValueError(f"unknown policy {name!r}; choose from {list(POLICY_NAMES)}")
    if variant == "margin":
        kwargs.setdefault("margin", MARGIN_VARIANT)
    policy = POLICIES[base](env, **kwargs)
    policy.name = name
    return policy
