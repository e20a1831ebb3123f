"""Native batched vector envs: N episodes stepped with array operations over a batch axis.

``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **config)``.
The physics, camera, EKF and costs are the same pure functions as the single envs, called on
arrays of shape ``(N, P, ...)`` (P points per env); the observation layout, configuration and
validation are the single env's. Autoreset follows gymnasium 1.x ``NEXT_STEP`` semantics: the
step after an episode ends resets that env (its action is ignored, reward 0, not terminated).

``info`` holds ``time`` (N,) every step and, where an episode ended this step (mask ``_cost``
etc.), ``cost``, ``terminal_cost``, ``control_cost``, ``safety_cost``, ``miss_distance``,
``estimation_error_norm`` (N, P) [ft] (NaN while a point is unseen) and, for obstacles,
``min_obstacle_distance`` (N, P) and ``safety_violation``; with ``diagnostics=True``,
``measured``, ``detected`` and ``estimation_error_norm`` (N, P, mask all true) every step.
``reset`` returns only ``time``. On an autoreset step the info describes the new episode.
To keep the batched step cheap, the single env's per-step ``nees``, ``estimation_error``,
``accel``, ``action_clipped``, ``reward_terms`` and ``obstacle_distance`` are left out.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from vision_guidance_env import camera, ekf, missions
from vision_guidance_env.camera import IDENTITY_ROWS as _IDENTITY
from vision_guidance_env.dynamics import closest_approach_components, propagate_vehicle
from vision_guidance_env.envs.base import _TIME_EPS, VisionGuidanceEnv
from vision_guidance_env.envs.obstacle_avoidance import ObstacleAvoidanceEnv
from vision_guidance_env.envs.rendezvous import RendezvousEnv
from vision_guidance_env.guidance import ARRAY_OPS

Array = NDArray[np.float64]
_DIAG = [0, 3, 5]  # P11, P22, P33 in the upper-triangle order P11 P12 P13 P22 P23 P33
_OBS_ORDER = [0, 3, 5, 1, 2, 4]  # upper triangle -> the observation's P11 P22 P33 P12 P13 P23


class VisionGuidanceVectorEnv(gym.vector.VectorEnv):
    """Batched twin of a mission env (``single_env_class``); see the module docstring."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}
    single_env_class: type[VisionGuidanceEnv] = VisionGuidanceEnv

    def __init__(self, num_envs: int = 1, **config: Any) -> None:
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if config.pop("render_mode", None) is not None:
            raise ValueError("the batched env does not render; make a single env to render")
        # the single env validates the configuration and holds the static parameters
        self.proto = proto = self.single_env_class(**config)
        self.num_envs = int(num_envs)
        self.config = proto.config
        self.layout = proto.layout
        self.mission = proto.mission
        self.controlled_axes = proto.controlled_axes
        self.single_observation_space = proto.observation_space
        self.single_action_space = proto.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._axes = list(self.controlled_axes)
        self._fields = {f.name: f for f in self.layout.fields}
        self._ready = False

    # ----------------------------------------------------------------------------------------
    # scenario set-up of a subset of envs
    # ----------------------------------------------------------------------------------------
    def _make_scenario(self, rng: np.random.Generator) -> missions.Scenario:
        raise NotImplementedError

    def _known_at_start(self) -> bool:
        return False

    def _allocate(self, n_points: int) -> None:
        n = self.num_envs
        self.pos = np.zeros((n, 3))  # X_v [ft]
        self.vel = np.zeros((n, 3))  # V_v [ft/s]
        self.points = np.zeros((n, n_points, 3))  # true point positions [ft]
        # estimates and covariances component-major, each component a contiguous (N, P) array
        # for the entry-by-entry EKF kernel
        self.est = np.zeros((3, n, n_points))  # X_hat components, relative [ft]
        self.cov = np.zeros((6, n, n_points))  # P upper triangle P11 P12 P13 P22 P23 P33 [ft^2]
        self.cov[_DIAG] = 1.0
        self.detected = np.zeros((n, n_points), dtype=bool)
        self.measured = np.zeros((n, n_points), dtype=bool)
        self.first_noise = np.zeros((n, n_points, 3))
        self.time = np.zeros(n)  # t [s]
        self.control = np.zeros(n)  # J_c
        self.safety = np.zeros(n)  # J_s
        self.los0 = np.zeros((n, 3, 3)) + np.eye(3)
        self.attitude = np.zeros((n, 3, 3)) + np.eye(3)
        self.waypoint = np.zeros((n, 3))
        self.min_d2 = np.full((n, n_points), np.inf)  # squared closest approach so far [ft^2]
        self.rules: list[missions.Scenario | None] = [None] * n
        self.prev_done = np.zeros(n, dtype=bool)

    def _reset_envs(self, idx: NDArray[np.int_]) -> None:
        """New episodes in the envs ``idx``: the draws env by env (the single env's order),
        the rest as array operations over ``idx``."""
        n_points = self.points.shape[1]
        rng = self.np_random
        if self.config["scenario"] == "paper":  # a fixed geometry: nothing drawn but the noise
            scenarios = [self._make_scenario(rng)] * len(idx)
            first_noise = rng.standard_normal((len(idx), n_points, 3))
        else:
            scenarios = []
            first_noise = np.empty((len(idx), n_points, 3))
            for j in range(len(idx)):
                scenarios.append(self._make_scenario(rng))
                first_noise[j] = rng.standard_normal((n_points, 3))
        for i, sc in zip(idx, scenarios, strict=True):
            self.rules[i] = sc
        sc = scenarios[0]  # every env of the batch follows the same estimate rule
        self.pos[idx] = 0.0
        self.vel[idx] = [s.vehicle_velocity for s in scenarios]
        self.points[idx] = [s.points for s in scenarios]
        if sc.waypoint is not None:
            self.waypoint[idx] = [s.waypoint for s in scenarios]
        self.first_noise[idx] = first_noise
        self.time[idx] = 0.0
        self.control[idx] = 0.0
        self.safety[idx] = 0.0
        self.detected[idx] = False
        self.measured[idx] = False
        self.est[:, idx] = 0.0
        self.cov[:, idx] = 0.0
        for c in _DIAG:
            self.cov[c, idx] = 1.0
        rel = self.points[idx] - self.pos[idx, None, :]  # (k, P, 3) [ft]
        if self._known_at_start():
            self._init_points(idx, np.ones((len(idx), n_points), dtype=bool), rel)
        self.los0[idx] = camera.attitude_from_boresight(self._los0_direction(idx))
        att = self._attitude_rows(idx, None)
        cam = camera.to_camera(att[:, None, :, :], rel)
        visible = self._visible(cam)
        self._init_points(idx, visible & ~self.detected[idx], rel)
        self.attitude[idx] = self._attitude_rows(idx, None)
        self.min_d2[idx] = np.inf  # the first step's path starts at X_v(0)

    def _init_points(self, idx: NDArray[np.int_], new: NDArray[np.bool_], rel: Array) -> None:
        """First sight of the points ``new`` (k, P) of the envs ``idx`` at ``rel`` (k, P, 3)."""
        if not new.any():
            return
        p = self.proto
        sc = self.rules[int(idx[0])]
        assert sc is not None
        est = missions.initial_estimate(sc, rel, p.p0_std, self.first_noise[idx])  # (k, P, 3)
        p0 = p.p0_std**2  # P0 [ft^2]
        for c in range(3):
            self.est[c, idx] = np.where(new, est[..., c], self.est[c, idx])
        for c, v in enumerate((p0, 0.0, 0.0, p0, 0.0, p0)):
            self.cov[c, idx] = np.where(new, v, self.cov[c, idx])
        self.detected[idx] |= new

    def _visible(self, cam: Array) -> NDArray[np.bool_]:
        """Measured points (camera.visible_components) of true camera positions (..., 3)."""
        p = self.proto
        return camera.visible_components(
            cam[..., 0], cam[..., 1], cam[..., 2], p.min_depth, p.tan_fov
        )

    def _los0_direction(self, idx: NDArray[np.int_]) -> Array:
        """Direction of the los0 boresight of the envs ``idx``, shape (k, 3)."""
        return self.est[:, idx, 0].T

    # ----------------------------------------------------------------------------------------
    # camera
    # ----------------------------------------------------------------------------------------
    def _gimbal_rows(self, idx: NDArray[np.int_], est: Array) -> tuple[Array, Array]:
        """``(point index, usable)`` of the point the gimbal follows in each env of idx."""
        return np.zeros(len(idx), dtype=int), self.detected[idx, 0]

    def _attitude_rows(self, idx: NDArray[np.int_], predicted: Array | None) -> Array:
        mode = self.proto.camera_mode
        n = len(idx)
        if mode == "inertial":
            return np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        if mode == "los0":
            return self.los0[idx].copy()
        boresight = self.vel[idx]
        if mode == "gimbal":
            current = np.moveaxis(self.est[:, idx], 0, -1)  # (n, P, 3)
            est = current if predicted is None else np.moveaxis(predicted[:, idx], 0, -1)
            k, ok = self._gimbal_rows(idx, current)
            point = est[np.arange(n), k]
            ok = ok & (np.linalg.norm(point, axis=-1) > 0.0)
            boresight = np.where(ok[:, None], point, boresight)
        return camera.attitude_from_boresight(boresight)

    # ----------------------------------------------------------------------------------------
    # gymnasium vector API
    # ----------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every env; ``seed`` seeds the one generator of the whole batch."""
        super().reset(seed=seed)
        self._reset_envs(np.arange(self.num_envs))
        self.prev_done[:] = False
        self._ready = True
        return self._observe(), {"time": self.time.copy()}

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Step all envs with actions of shape ``(N, n_act)``; NEXT_STEP autoreset."""
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        p = self.proto
        try:
            a = np.asarray(actions, dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != self.action_space.shape:
            raise ValueError(
                f"actions must be numbers of shape {self.action_space.shape}, "
                f"got {np.shape(actions)}"
            )
        if not math.isfinite(float(a.sum())) and not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0]
            raise ValueError(f"action of env {bad[0]} must be finite, got {a[bad[0]]!r}")
        if len(self._axes) == 3:
            accel = p.a_max * np.clip(a, -1.0, 1.0)  # [ft/s^2]
        else:
            accel = np.zeros((self.num_envs, 3))
            accel[:, self._axes] = p.a_max * np.clip(a, -1.0, 1.0)
        T = self._time_to_go()
        if T.min() >= p.dt:  # the common case: one full step d for every env [s]
            d: Any = p.dt
            d_rows, d_cols = d, d
        else:  # some envs take a last, shorter step
            d = np.minimum(p.dt, np.maximum(T, 0.0))
            d_rows, d_cols = d[:, None], d[None, :, None]
        # simulate
        old_pos, old_vel = self.pos, self.vel
        self.pos, self.vel = propagate_vehicle(old_pos, old_vel, accel, d_rows)
        self.time = self.time + d
        # filter
        predicted = ekf.predict(  # (eq. 10), component-major (3, N, P)
            self.est, old_vel.T[:, :, None], accel.T[:, :, None], d_cols
        )
        inertial = p.camera_mode == "inertial"
        if inertial:  # L_c = I throughout
            att = self.attitude
        else:
            self.attitude = att = self._attitude_rows(np.arange(self.num_envs), predicted)
        rel = self.points - self.pos[:, None, :]
        cam = rel if inertial else np.einsum("nij,npj->npi", att, rel)  # (eq. 4)
        c0 = cam[..., 0]
        depth = np.where(c0 > 0.0, c0, 1.0)  # [ft], 1 where not in front (z discarded)
        draws = ()
        if p.noise:  # two standard normals per point, in the single env's order (eq. 6)
            noise = self.np_random.standard_normal(c0.shape + (2,))
            draws = (noise[..., 0], noise[..., 1])
        z = camera.measure_components(depth, cam[..., 1], cam[..., 2], p.sigma, *draws)
        visible = self._visible(cam)
        if inertial:
            depth_hat = predicted[0]
            att_c: tuple = _IDENTITY
        else:
            depth_hat = np.einsum("nj,jnp->np", att[:, 0, :], predicted)
            att_c = tuple(att[:, None, i, j] for i in range(3) for j in range(3))
        update = visible & self.detected & (depth_hat > 0.0)
        est, cov = predicted, self.cov
        if update.any():
            # every row through the component kernel (cheaper than gathering the gated rows);
            # rows not updated get a harmless point on the boresight and are discarded
            x_c = predicted
            if not update.all():
                x_c = np.where(update, predicted, att[:, 0, :].T[:, :, None])
            new_x, new_p = ekf.update_components(
                tuple(x_c), tuple(cov), z, att_c, p.sigma
            )  # (eqs. 12-16)
            est, cov = np.stack(new_x), np.stack(new_p)
            if not update.all():
                est = np.where(update, est, predicted)
                cov = np.where(update, cov, self.cov)
        self.est, self.cov = est, cov
        new = visible & ~self.detected
        if new.any():
            rows = np.flatnonzero(np.any(new, axis=1))
            self._init_points(rows, new[rows], rel[rows])
        self.measured = update
        if not math.isfinite(float(self.est.sum()) + float(self.cov.sum())):  # NaN/inf anywhere
            raise FloatingPointError("EKF produced a non-finite state in the batched env")
        # rewards and termination
        ax, ay, az = accel[:, 0], accel[:, 1], accel[:, 2]
        control = 0.5 * (ax * ax + ay * ay + az * az) * d  # 1/2 a^T B a d, as the single env
        safety = self._safety_cost(old_pos, old_vel, accel, d)
        self.control += control
        self.safety += safety
        # an env whose episode ended on the previous step is reset now (NEXT_STEP autoreset):
        # its step above is discarded, it neither ends nor reports an episode again
        terminated = (self._time_to_go() <= _TIME_EPS) & ~self.prev_done
        terminal = np.zeros(self.num_envs)
        end_info: dict[str, Any] = {}
        if terminated.any():
            j_t, miss = self._terminal_cost()
            terminal = np.where(terminated, j_t, 0.0)
            self._end_info(end_info, terminated, j_t, miss)
        reward = -(control + safety + terminal)
        if self.prev_done.any():
            idx = np.flatnonzero(self.prev_done)
            self._reset_envs(idx)
            reward[idx] = 0.0
        self.prev_done = terminated.copy()
        info: dict[str, Any] = {"time": self.time.copy(), **end_info}
        if self.proto.diagnostics or terminated.any():
            # after the resets: info describes obs; without ``diagnostics``, only the envs
            # whose episode ended (the final estimation error), as in the single env
            rel = self.points - self.pos[:, None, :]
            err = np.sqrt(sum((rel[..., c] - self.est[c]) ** 2 for c in range(3)))
            err = np.where(self.detected, err, np.nan)  # NaN: unseen
            if self.proto.diagnostics:
                info["measured"] = self.measured.copy()
                info["detected"] = self.detected.copy()
                info["estimation_error_norm"] = err
                info["_estimation_error_norm"] = np.ones(self.num_envs, dtype=bool)
            else:
                info["estimation_error_norm"] = np.where(terminated[:, None], err, np.nan)
                info["_estimation_error_norm"] = terminated.copy()
        truncated = np.zeros(self.num_envs, dtype=bool)
        return self._observe(), reward, terminated, truncated, info

    def _end_info(self, info: dict[str, Any], done: Array, j_t: Array, miss: Array) -> None:
        values = {
            "terminal_cost": j_t,
            "control_cost": self.control,
            "safety_cost": self.safety,
            "cost": j_t + self.control + self.safety,
            "miss_distance": miss,
        }
        for key, v in values.items():
            info[key] = np.where(done, v, np.nan)
            info[f"_{key}"] = done.copy()

    # ----------------------------------------------------------------------------------------
    # mission hooks
    # ----------------------------------------------------------------------------------------
    def _time_to_go(self) -> Array:
        raise NotImplementedError

    def _safety_cost(self, pos: Array, vel: Array, accel: Array, d: Array | float) -> Array:
        """Safety cost of the last step of duration ``d`` (per env, or one for all) [s]."""
        return np.zeros(self.num_envs)

    def _terminal_cost(self) -> tuple[Array, Array]:
        raise NotImplementedError

    def _observe(self) -> NDArray[np.float32]:
        raise NotImplementedError

    def _put(self, rows: NDArray[np.float32], name: str, values: Any) -> None:
        """Write ``values`` (component-major: (size, N) or (N,)) into the field ``name`` of
        the transposed observation ``rows`` (n, N), clipped to the field's bounds (reached
        only by a diverged filter). Contiguous rows, then one transpose: cheaper than
        writing strided columns."""
        sl = self.layout[name]
        field = self._fields[name]
        out = rows[sl] if field.size > 1 else rows[sl.start]
        np.clip(values, field.low, field.high, out=out)

    def _rows(self) -> NDArray[np.float32]:
        return np.empty((self.layout.size, self.num_envs), dtype=np.float32)


class RendezvousVectorEnv(VisionGuidanceVectorEnv):
    """Batched ``RendezvousEnv`` (same config keys, observation and reward)."""

    single_env_class = RendezvousEnv

    def __init__(self, num_envs: int = 1, **config: Any) -> None:
        super().__init__(num_envs, **config)
        self._allocate(1)
        self.t_f = self.proto.t_f  # type: ignore[attr-defined]

    def _make_scenario(self, rng: np.random.Generator) -> missions.Scenario:
        c = self.config
        return missions.rendezvous_scenario(c["scenario"], rng, c["initial_velocity"])

    def _known_at_start(self) -> bool:
        return True

    def _time_to_go(self) -> Array:
        return self.t_f - self.time

    def _terminal_cost(self) -> tuple[Array, Array]:
        rel = self.points[:, 0] - self.pos  # true X(t_f) [ft]
        p = self.proto
        j_t = 0.5 * (p.sx * np.sum(rel**2, axis=1) + p.sv * np.sum(self.vel**2, axis=1))
        return j_t, np.linalg.norm(rel, axis=1)  # (eq. 7, 33)

    def _observe(self) -> NDArray[np.float32]:
        lay = self.layout
        rows = self._rows()
        self._put(rows, "estimate", self.est[:, :, 0])
        self._put(rows, "covariance", self.cov[_OBS_ORDER, :, 0])
        self._put(rows, "velocity", self.vel.T)
        self._put(rows, "time_to_go", np.maximum(self._time_to_go(), 0.0))
        rows[lay["measured"].start] = self.measured[:, 0]  # flags, unit boresight: in bounds
        rows[lay["boresight"]] = self.attitude[:, 0, :].T
        return np.ascontiguousarray(rows.T)


class ObstacleAvoidanceVectorEnv(VisionGuidanceVectorEnv):
    """Batched ``ObstacleAvoidanceEnv`` (same config keys, observation and reward)."""

    single_env_class = ObstacleAvoidanceEnv

    def __init__(self, num_envs: int = 1, **config: Any) -> None:
        super().__init__(num_envs, **config)
        self._allocate(2)
        p = self.proto
        self.u, self.d_min = p.u, p.d_min  # type: ignore[attr-defined]
        self.final_velocity = np.array([self.u, 0.0, 0.0])

    def _make_scenario(self, rng: np.random.Generator) -> missions.Scenario:
        c = self.config
        return missions.obstacle_scenario(c["scenario"], rng, c["initial_velocity"], self.u)

    def _los0_direction(self, idx: NDArray[np.int_]) -> Array:
        return self.waypoint[idx] - self.pos[idx]

    def _gimbal_rows(self, idx: NDArray[np.int_], est: Array) -> tuple[Array, Array]:
        ahead = self.detected[idx] & (est[..., 0] > 0.0)
        k = np.argmin(np.where(ahead, np.linalg.norm(est, axis=-1), np.inf), axis=1)
        return k, ahead[np.arange(len(idx)), k]

    def _time_to_go(self) -> Array:
        return (self.waypoint[:, 0] - self.pos[:, 0]) / self.u  # (eq. 41) [s]

    def _safety_cost(self, pos: Array, vel: Array, accel: Array, d: Array | float) -> Array:
        n_points = self.points.shape[1]
        points = [tuple(self.points[:, i, c] for c in range(3)) for i in range(n_points)]
        best = closest_approach_components(
            tuple(pos.T), tuple(vel.T), tuple(accel.T), d, points,
            [self.min_d2[:, i] for i in range(n_points)], ARRAY_OPS,
        )  # fmt: skip
        self.min_d2 = np.stack(best, axis=1)
        w = self.proto.safety_weight  # type: ignore[attr-defined]
        return missions.safety_cost_components(
            tuple(self.pos.T), points, self.d_min, w, d, ARRAY_OPS
        )

    def _terminal_cost(self) -> tuple[Array, Array]:
        dx = self.pos - self.waypoint
        dv = self.vel - self.final_velocity
        p = self.proto
        mask = p.axis_mask
        j_t = 0.5 * (p.sx * (dx**2 @ mask) + p.sv * (dv**2 @ mask))  # (eq. 42)
        return j_t, np.linalg.norm(dx, axis=1)

    def _end_info(self, info: dict[str, Any], done: Array, j_t: Array, miss: Array) -> None:
        super()._end_info(info, done, j_t, miss)
        min_dist = np.sqrt(self.min_d2)  # [ft]
        info["min_obstacle_distance"] = np.where(done[:, None], min_dist, np.nan)
        info["_min_obstacle_distance"] = done.copy()
        info["safety_violation"] = done & np.any(min_dist < self.d_min, axis=1)
        info["_safety_violation"] = done.copy()

    def _observe(self) -> NDArray[np.float32]:
        lay = self.layout
        rows = self._rows()
        self._put(rows, "velocity", self.vel.T)
        self._put(rows, "waypoint", (self.waypoint - self.pos).T)
        self._put(rows, "time_to_go", np.maximum(self._time_to_go(), 0.0))
        rows[lay["boresight"]] = self.attitude[:, 0, :].T  # unit: in bounds
        det = self.detected
        for i in range(self.points.shape[1]):
            rows[lay[f"obstacle{i}_detected"].start] = det[:, i]
            rows[lay[f"obstacle{i}_measured"].start] = self.measured[:, i]
            self._put(rows, f"obstacle{i}_estimate", np.where(det[:, i], self.est[:, :, i], 0.0))
            cov = self.cov[_OBS_ORDER, :, i]
            self._put(rows, f"obstacle{i}_covariance", np.where(det[:, i], cov, 0.0))
        return np.ascontiguousarray(rows.T)
