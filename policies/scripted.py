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
from vision_guidance_env.dynamics import propagate_relative_position
from vision_guidance_env.envs.base import VisionGuidanceEnv
from vision_guidance_env.envs.obstacle_avoidance import N_OBSTACLES
from vision_guidance_env.layout import unpack_covariance

Array = NDArray[np.float64]


class _FloatOps:
    """min / max / clip / where and the FOV test on Python floats."""

    minimum = staticmethod(min)
    maximum = staticmethod(max)

    @staticmethod
    def clip(v: float, lo: float, hi: float) -> float:
        return lo if v < lo else hi if v > hi else v

    @staticmethod
    def where(c: bool, a: float, b: float) -> float:
        return a if c else b

    @staticmethod
    def expected(c0: float, c1: float, c2: float, min_depth: float, tan_fov: float | None) -> bool:
        if c0 < min_depth:
            return False
        return tan_fov is None or math.hypot(c1, c2) <= c0 * tan_fov


class _ArrayOps:
    """The same operations on numpy arrays of a batch."""

    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    clip = staticmethod(np.clip)
    where = staticmethod(np.where)

    @staticmethod
    def expected(c0: Array, c1: Array, c2: Array, min_depth: float, tan_fov: float | None) -> Array:
        ok = c0 >= min_depth
        if tan_fov is not None:
            ok &= np.hypot(c1, c2) <= c0 * tan_fov
        return ok


_FLOAT, _ARRAY = _FloatOps(), _ArrayOps()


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
        if self.mission == "rendezvous":
            self._starts = tuple(
                self._slices[k].start
                for k in ("estimate", "covariance", "velocity", "time_to_go", "boresight")
            )
        if self.mission == "obstacle_avoidance":
            self.u = base.u  # type: ignore[attr-defined]
            self.d_min = base.d_min  # type: ignore[attr-defined]
            self.sx_ap = base.sx_ap  # type: ignore[attr-defined]
            self.sv_ap = base.sv_ap  # type: ignore[attr-defined]
            self.final_velocity = np.array([self.u, 0.0, 0.0])  # V_f [ft/s]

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
        if (
            self.mission == "rendezvous"
            and isinstance(observation, np.ndarray)
            and observation.shape == (self.layout.size,)
        ):  # one observation: the law in Python floats, no numpy call on tiny arrays
            accel = self._rendezvous_law(observation.tolist())
            a_max = self.a_max
            action = [max(-1.0, min(1.0, v / a_max)) for v in accel]
            return np.array(action, dtype=np.float32), state
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs[None, :] if single else obs
        if batch.ndim != 2 or batch.shape[1] != self.layout.size:
            raise ValueError(
                f"observation must have shape ({self.layout.size},) or (B, {self.layout.size}), "
                f"got {obs.shape}"
            )
        accel = self.acceleration(batch)
        action = np.clip(accel[:, self.controlled_axes] / self.a_max, -1.0, 1.0)
        action = action.astype(np.float32)
        return (action[0] if single else action), state

    def acceleration(self, obs: Array) -> Array:
        """Commanded acceleration [ft/s^2], shape ``(B, 3)``, before clipping to ``a_max``."""
        if self.mission == "rendezvous":
            return self._rendezvous(obs)
        return self._obstacle(obs)

    # ----------------------------------------------------------------------------------------
    def _next_attitude(
        self,
        boresight: Array,
        velocity_next: Array,
        gimbal_point: Array | None = None,
        gimbal_ok: Array | None = None,
    ) -> Array:
        """Camera attitude L_c(t_{k+1}) the env will use, held fixed in the OSA gradient.

        Evaluated at Delta_a = 0 (EQUATIONS.md: hold L_c(t_{k+1}) fixed): for the velocity and
        gimbal cameras the env's actual attitude also moves a little with Delta_a.

        Args:
            boresight: observed boresight at t_k, ``(B, 3)`` (los0 keeps it).
            velocity_next: V_v(t_{k+1}) under the EO acceleration, ``(B, 3)`` [ft/s].
            gimbal_point: predicted estimate the gimbal points at, ``(B, 3)`` [ft].
            gimbal_ok: where the gimbal has a point to follow (else it looks along V_v).
        """
        b = boresight.shape[0]
        if self.camera_mode == "inertial":
            return np.broadcast_to(np.eye(3), (b, 3, 3))
        if self.camera_mode == "los0":
            return camera.attitude_from_boresight(boresight)
        if self.camera_mode == "gimbal" and gimbal_point is not None:
            ok = np.ones(b, dtype=bool) if gimbal_ok is None else gimbal_ok
            ok = ok & (np.linalg.norm(gimbal_point, axis=-1) > 0.0)
            return camera.attitude_from_boresight(
                np.where(ok[:, None], gimbal_point, velocity_next)
            )
        return camera.attitude_from_boresight(velocity_next)

    def _expected_measurement(self, attitude: Array, pred_estimate: Array) -> Array:
        """Whether a measurement is expected at t_{k+1} (in FOV, depth >= min_depth)."""
        cam = camera.to_camera(attitude, pred_estimate)
        return camera.in_fov(cam, self.fov_deg) & (cam[..., 0] >= self.min_depth)

    def _delta_a(
        self,
        pred_estimate: Array,
        P: Array,
        attitude: Array,
        T1: Array,
        d: Array,
        sx: float,
        sv: float,
    ) -> Array:
        if self.gradient == "fd":
            return np.stack(
                [
                    guidance.osa_delta_a(
                        pred_estimate[i],
                        P[i],
                        attitude[i],
                        T1[i],
                        float(d[i]),
                        sx,
                        sv,
                        self.sigma,
                        self.axis_mask,
                        gradient="fd",
                    )
                    for i in range(len(d))
                ]
            )
        return guidance.osa_delta_a(
            pred_estimate, P, attitude, T1, d, sx, sv, self.sigma, self.axis_mask
        )

    # ----------------------------------------------------------------------------------------
    def _rendezvous(self, obs: Array) -> Array:
        accel = self._rendezvous_law(list(obs.T))  # columns: the same law on arrays
        return np.stack(np.broadcast_arrays(*accel), axis=-1)

    def _rendezvous_law(self, o: list) -> tuple:
        """EO (eq. 20, 34) and OSA (eq. 23, 32) for the rendezvous, entry by entry.

        ``o`` is one observation as floats, or the observation's columns as arrays of a batch;
        the same code serves both (only min/clip/where differ, see ``_Ops``).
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
        a_next = (  # what the env applies at Delta_a = 0
            ops.clip(a_eo[0], -a_max, a_max),
            ops.clip(a_eo[1], -a_max, a_max),
            ops.clip(a_eo[2], -a_max, a_max),
        )
        hd2 = 0.5 * d * d
        pred = (
            ex - vx * d - hd2 * a_next[0],
            ey - vy * d - hd2 * a_next[1],
            ez - vz * d - hd2 * a_next[2],
        )  # (eq. 31) X*^-, fmt: skip
        att = self._next_attitude_components(
            ops, o[i_bore : i_bore + 3], pred,
            (vx + a_next[0] * d, vy + a_next[1] * d, vz + a_next[2] * d),
        )  # fmt: skip
        c0 = att[0] * pred[0] + att[1] * pred[1] + att[2] * pred[2]
        c1 = att[3] * pred[0] + att[4] * pred[1] + att[5] * pred[2]
        c2 = att[6] * pred[0] + att[7] * pred[1] + att[8] * pred[2]
        expected = ops.expected(c0, c1, c2, self.min_depth, self._tan_fov)
        if ops is _FLOAT and not expected:
            return a_eo
        c11, c22, c33, c12, c13, c23 = o[i_cov : i_cov + 6]
        p6 = (c11, c12, c13, c22, c23, c33)  # P^-_{k+1} = P_k, upper triangle [ft^2]
        if ops is _ARRAY:  # rows without a measurement: any point on the boresight (discarded)
            pred = tuple(np.where(expected, pred[i], att[i]) for i in range(3))
        T1 = ops.maximum(T - d, 0.0)
        delta = self._delta_components(pred, p6, att, T1, d, self.sx, self.sv)  # (eq. 32)
        if ops is _FLOAT:  # (eq. 23)
            return (a_eo[0] + delta[0], a_eo[1] + delta[1], a_eo[2] + delta[2])
        return tuple(a_eo[i] + np.where(expected, delta[i], 0.0) for i in range(3))

    def _delta_components(self, pred, p6, att, T1, d, sx: float, sv: float) -> tuple:
        """Delta_a = (Lambda(T1) / (2 beta)) grad f on the controlled axes (eq. 32, 36)."""
        if self.gradient == "fd":  # test path: central differences, one filter at a time
            n = int(np.size(pred[0]))

            def rows(values: tuple) -> Array:
                return np.stack([np.broadcast_to(np.asarray(v, float), (n,)) for v in values], -1)

            P = unpack_covariance(rows(tuple(p6[k] for k in (0, 3, 5, 1, 2, 4))))
            L, x = rows(att).reshape(n, 3, 3), rows(pred)
            T1a, da = rows((T1,))[:, 0], rows((d,))[:, 0]
            out = self._delta_a(x, P, L, T1a, da, sx, sv)
            if isinstance(pred[0], float):
                return tuple(float(v) for v in out[0])
            return tuple(out[:, i] for i in range(3))
        coeff, scale = self._time_terms(T1, d, sx, sv)
        w6 = guidance.osa_weight_components(p6, coeff, self._mask3)  # S_{k+1} (eq. 36)
        grad = guidance.osa_gradient_components(pred, p6, w6, att, self.sigma, d)
        m0, m1, m2 = self._mask3
        return (scale * grad[0] * m0, scale * grad[1] * m1, scale * grad[2] * m2)

    def _time_terms(self, T1: Any, d: Any, sx: float, sv: float) -> tuple:
        """``(s / Lambda(T1), Lambda(T1) / (2 beta))`` of eqs. 36-37 and 32: terms that depend
        on the times only, memoised for one observation (T takes the values t_f - k d)."""
        key = (T1, d) if isinstance(T1, float) else None
        if key is not None and key in self._time_cache:
            return self._time_cache[key]
        lam = guidance.lq_lambda(T1, sx, sv)  # Lambda(T1) (eq. 35)
        terms = (guidance.osa_s(T1, sx, sv) / lam, guidance.osa_scale(T1, d, sx, sv, lam))
        if key is not None:
            if len(self._time_cache) > 4096:
                self._time_cache.clear()
            self._time_cache[key] = terms
        return terms

    def _next_attitude_components(self, ops, boresight, pred, velocity_next) -> tuple:
        """L_c(t_{k+1}) row-major (9 entries), held fixed in the OSA gradient (at Delta_a = 0)."""
        mode = self.camera_mode
        if mode == "inertial":
            return _IDENTITY
        if mode == "los0":
            axis = boresight
        elif mode == "gimbal":
            axis = pred
        else:
            axis = velocity_next
        L = camera.attitude_from_boresight(np.stack(np.broadcast_arrays(*axis), axis=-1))
        if ops is _FLOAT:
            return tuple(L.ravel().tolist())
        return tuple(L[..., i, j] for i in range(3) for j in range(3))

    def _obstacle(self, obs: Array) -> Array:
        lay = self.layout
        b = obs.shape[0]
        vel = obs[:, lay["velocity"]]  # V_v [ft/s]
        rel_wp = obs[:, lay["waypoint"]]  # X_wp - X_v [ft]
        T_wp = obs[:, lay["time_to_go"].start]  # [s]
        det = np.stack(
            [obs[:, lay[f"obstacle{i}_detected"].start] > 0.5 for i in range(N_OBSTACLES)], 1
        )
        est = np.stack([obs[:, lay[f"obstacle{i}_estimate"]] for i in range(N_OBSTACLES)], 1)
        cov = np.stack([obs[:, lay[f"obstacle{i}_covariance"]] for i in range(N_OBSTACLES)], 1)
        critical, rel_aim = guidance.collision_cone(
            est, vel[:, None, :], self.d_min, side_hint=rel_wp[:, None, :], margin=self.margin
        )
        critical &= det & (rel_aim[..., 0] > 0.0)
        dist = np.where(critical, np.linalg.norm(est, axis=-1), np.inf)
        j = np.argmin(dist, axis=1)  # closest critical obstacle
        rows = np.arange(b)
        avoid = critical[rows, j]
        aim = rel_aim[rows, j]  # X_ap - X_v [ft]
        T_ap = aim[:, 0] / self.u  # (eq. 44) t_ap - t_k [s]
        a_ap = guidance.lq_accel(aim, vel, self.final_velocity, T_ap, self.sx_ap, self.sv_ap)
        a_wp = guidance.lq_accel(rel_wp, vel, self.final_velocity, T_wp, self.sx, self.sv)
        a_eo = np.where(avoid[:, None], a_ap, a_wp) * self.axis_mask  # (eq. 43, 44)
        if not self.osa:
            return a_eo
        d = np.minimum(self.dt, T_wp)  # the env's next step [s]
        a_next = self._applied(a_eo)  # what the env will apply at Delta_a = 0
        pred_all = propagate_relative_position(
            est, vel[:, None, :], a_next[:, None, :], d[:, None, None]
        )
        pred = pred_all[rows, j]
        P = unpack_covariance(cov[rows, j])
        # the gimbal follows the nearest detected obstacle ahead (the env's rule)
        ahead = det & (est[..., 0] > 0.0)
        k = np.argmin(np.where(ahead, np.linalg.norm(est, axis=-1), np.inf), axis=1)
        attitude = self._next_attitude(
            obs[:, lay["boresight"]], vel + a_next * d[:, None], pred_all[rows, k], ahead[rows, k]
        )
        T1 = np.maximum(T_ap - d, 0.0)
        expected = self._expected_measurement(attitude, pred) & avoid
        pred = self._safe(pred, expected, attitude)
        delta = self._delta_a(pred, P, attitude, T1, d, self.sx_ap, self.sv_ap)  # (eq. 32)
        return a_eo + np.where(expected[:, None], delta, 0.0)  # (eq. 23)

    def _applied(self, accel: Array) -> Array:
        """The acceleration the env applies for a command: clipped to +-a_max [ft/s^2]."""
        return np.clip(accel, -self.a_max, self.a_max) * self.axis_mask

    @staticmethod
    def _safe(pred: Array, expected: Array, attitude: Array) -> Array:
        """Replace predictions where no measurement is expected (their Delta_a is discarded)
        by the unit boresight, so that no division by a zero depth happens."""
        return np.where(expected[:, None], pred, attitude[:, 0, :])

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
