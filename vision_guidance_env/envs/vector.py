"""Native batched vector env: N episodes stepped with array operations over a batch axis.

``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **config)``.
The physics, camera, EKF and every mission rule are the same functions as the single env's
(the kernels and the mission object, written once for floats and arrays), called on arrays of
shape ``(N,)`` or ``(N, P)`` (P points per env); this module keeps only what is the batched
env's own: the component-major state, the step over the batch and the autoreset. Autoreset
follows gymnasium 1.x ``NEXT_STEP`` semantics by default: the step after an episode ends resets
that env (its action is ignored, reward 0, not terminated); ``autoreset_mode=SAME_STEP`` resets
it on the step it ends instead (the observation is the new episode's, the last one is in
``info["final_obs"]`` and the end-of-episode entries in ``info["final_info"]``, as gymnasium's
sync vector env).

Randomness: env ``i`` has its own generator, seeded as gymnasium's sync vector env (and SB3's
``DummyVecEnv``) seed their envs: ``reset(seed=s)`` seeds env ``i`` with ``s + i``, a list seeds
each env with its entry, ``None`` continues each stream. Env ``i`` then draws exactly what a
single env reset with that seed draws, in the same order (the scenario, the first-sight
errors, two image-noise normals per point per step, episode after episode), so with the same
seeds the batch reproduces the single envs' episodes, noise included.

``info`` holds ``time`` (N,) every step and, where an episode ended this step (mask ``_cost``
etc.), ``cost``, ``terminal_cost``, ``control_cost``, ``safety_cost``, ``miss_distance``,
``estimation_error_norm`` (N, P) [ft] and ``nees`` (N, P) (NaN while a point is unseen) and
the mission's end entries (for obstacles ``min_obstacle_distance`` (N, P) and
``safety_violation``); with ``diagnostics=True``, ``measured``, ``detected``,
``estimation_error_norm`` and ``nees`` (N, P, mask all true) every step. ``reset`` returns
only ``time``. On an autoreset step the info describes the new episode. To keep the batched
step cheap, the single env's per-step ``estimation_error``, ``accel``, ``action_clipped``,
``reward_terms`` and the mission's per-step diagnostics are left out. ``truth(i)`` gives env
i's true state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils.seeding import np_random as _np_random
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from vision_guidance_env import camera
from vision_guidance_env.camera import IDENTITY_ROWS as _IDENTITY
from vision_guidance_env.dynamics import propagate_vehicle
from vision_guidance_env.envs.single import TIME_EPS, Truth, action_array
from vision_guidance_env.filters import ekf
from vision_guidance_env.layout import BOUND_VELOCITY, unpack_covariance
from vision_guidance_env.missions.base import Mission, Scenario, initial_estimate
from vision_guidance_env.noise import BLOCK, NoiseStream
from vision_guidance_env.ops import ARRAY_OPS

Array = NDArray[np.float64]


def _to_camera(att: Array, rel: Array) -> Array:
    """X_c = L_c X (eq. 4) of the points ``rel`` (k, P, 3) [ft] with the attitudes ``att``
    (k, 3, 3): shape (k, P, 3) [ft], each entry l_i0 x + l_i1 y + l_i2 z in that order, as the
    single env's ``camera.to_camera_components`` (an ``einsum`` may sum in another order or
    fuse the products, a last-bit difference the filters would carry on)."""
    x, y, z = rel[..., 0], rel[..., 1], rel[..., 2]
    rows = [
        att[:, i, 0, None] * x + att[:, i, 1, None] * y + att[:, i, 2, None] * z for i in range(3)
    ]
    return np.stack(rows, axis=-1)


class VisionGuidanceVectorEnv(gym.vector.VectorEnv):
    """Batched twin of a mission env (``mission_class``); see the module docstring."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP}
    mission_class: ClassVar[type[Mission]] = Mission

    def __init__(
        self,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **config: Any,
    ) -> None:
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in modes:
            raise ValueError(
                f"autoreset_mode must be one of {[m.value for m in modes]}, got {autoreset_mode!r}"
            )
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        if config.pop("render_mode", None) is not None:
            raise ValueError("the batched env does not render; make a single env to render")
        self.mission: Mission = self.mission_class(**config)
        m = self.mission
        self.num_envs = int(num_envs)
        self.config = m.config
        self.layout = m.layout
        self.controlled_axes = m.controlled_axes
        self.single_observation_space, self.single_action_space = m.spaces()
        low, high = self.single_observation_space.low, self.single_observation_space.high
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._axes = list(self.controlled_axes)
        self._action_shape = (self.num_envs, len(self._axes))
        self._low, self._high = low[:, None], high[:, None]  # (n, 1) for the transposed rows
        self._ready = False
        self._allocate(m.n_points)

    # ----------------------------------------------------------------------------------------
    # state
    # ----------------------------------------------------------------------------------------
    def _allocate(self, n_points: int) -> None:
        n = self.num_envs
        self.pos = np.zeros((n, 3))  # X_v [ft]
        self.vel = np.zeros((n, 3))  # V_v [ft/s]
        self.points = np.zeros((n, n_points, 3))  # true point positions [ft]
        self.point_vel = np.zeros((n, n_points, 3))  # their velocities [ft/s] (moving points)
        # filter states and covariances component-major, each component a contiguous (N, P)
        # array for the entry-by-entry EKF kernels (state: X_hat [ft] first; cov_index order)
        filt = self.mission.filter
        self.est = np.zeros((filt.state_size, n, n_points))  # X_hat first (filt.size entries)
        self.cov = np.zeros((len(filt.unseen_cov), n, n_points))
        self.cov[:] = np.array(filt.unseen_cov)[:, None, None]
        self.detected = np.zeros((n, n_points), dtype=bool)
        self.measured = np.zeros((n, n_points), dtype=bool)
        self.image = np.zeros((n, n_points, 2))  # last measured image point z
        self.first_noise = np.zeros((n, n_points, 3))
        self.time = np.zeros(n)  # t [s]
        self.control = np.zeros(n)  # J_c
        self.safety = np.zeros(n)  # J_s
        self.los0 = np.zeros((n, 3, 3)) + np.eye(3)
        self.attitude = np.zeros((n, 3, 3)) + np.eye(3)
        self.waypoint = np.zeros((n, 3))  # X_wp [ft] (missions with a waypoint)
        self.min_d2 = np.full((n, n_points), np.inf)  # squared closest approach so far [ft^2]
        self.rules: list[Scenario | None] = [None] * n
        self.prev_done = np.zeros(n, dtype=bool)
        # one generator per env (see the module docstring), its image noise a NoiseStream as
        # in the single env: noise[k, i] is env i's draw for the k-th step of its block
        # (step-major: envs in step read one contiguous row), noise_at[i] the steps of it used,
        # noise_len[i] its steps
        self.streams = [NoiseStream(_np_random()[0], n_points, self.mission.dt) for _ in range(n)]
        self.noise = np.zeros((BLOCK, n, n_points, 2))
        self.noise_at = np.zeros(n, dtype=np.intp)
        self.noise_len = np.zeros(n, dtype=np.intp)
        self.rows = np.arange(n)

    # the state as the mission rules take it: per-point component tuples of (N,) arrays
    def _points_c(self, rows: Any = slice(None)) -> list[tuple]:
        return [
            tuple(self.points[rows, i, c] for c in range(3)) for i in range(self.mission.n_points)
        ]

    def _est_c(self, rows: Any = slice(None), est: Array | None = None) -> list[tuple]:
        e = (self.est if est is None else est)[: self.mission.filter.size]  # the estimate
        return [tuple(v[rows, i] for v in e) for i in range(self.mission.n_points)]

    def _waypoint_c(self, rows: Any = slice(None)) -> tuple | None:
        return tuple(self.waypoint[rows].T) if self.mission.has_waypoint else None

    def _time_to_go(self) -> Array:
        return self.mission.time_to_go(self.time, tuple(self.pos.T), self._waypoint_c())

    def _reset_envs(self, idx: NDArray[np.int_]) -> None:
        """New episodes in the envs ``idx``: the draws env by env (the single env's order),
        the rest as array operations over ``idx``."""
        m = self.mission
        n_points = m.n_points
        scenarios = []
        first_noise = np.empty((len(idx), n_points, 3))
        for j, i in enumerate(idx):  # env i's own stream, in the single env's order
            stream = self.streams[i]
            stream.give_back(int(self.noise_at[i]))  # what an episode cut short did not use
            rng = stream.rng
            scenarios.append(m.draw_scenario(rng))
            first_noise[j] = rng.standard_normal((n_points, 3))
        self.noise_at[idx] = 0
        self.noise_len[idx] = 0
        for i, sc in zip(idx, scenarios, strict=True):
            self.rules[i] = sc
        self.pos[idx] = 0.0
        self.vel[idx] = [s.vehicle_velocity for s in scenarios]
        self.points[idx] = [s.points for s in scenarios]
        if m.moving_points:
            self.point_vel[idx] = [s.point_velocities for s in scenarios]
        if m.has_waypoint:
            self.waypoint[idx] = [s.waypoint for s in scenarios]
        self.first_noise[idx] = first_noise
        self.time[idx] = 0.0
        self.control[idx] = 0.0
        self.safety[idx] = 0.0
        self.detected[idx] = False
        self.measured[idx] = False
        self.image[idx] = 0.0
        self.est[:, idx] = 0.0
        self.cov[:, idx] = np.array(m.filter.unseen_cov)[:, None, None]
        rel = self.points[idx] - self.pos[idx, None, :]  # (k, P, 3) [ft]
        if m.known_at_start:
            self._init_points(idx, np.ones((len(idx), n_points), dtype=bool), rel)
        direction = m.los0_direction(
            self._est_c(idx), tuple(self.pos[idx].T), self._waypoint_c(idx)
        )
        self.los0[idx] = camera.attitude_from_boresight(np.stack(direction, axis=-1))
        self.attitude[idx] = np.eye(3)  # the axis a camera holds if it has none, as the single env
        att = self._attitude_rows(idx, None)
        cam = _to_camera(att, rel)
        visible = self._visible(cam)
        self._init_points(idx, visible & ~self.detected[idx], rel)
        self.attitude[idx] = self._attitude_rows(idx, None)
        self.min_d2[idx] = np.inf  # the first step's path starts at X_v(0)

    def _init_points(self, idx: NDArray[np.int_], new: NDArray[np.bool_], rel: Array) -> None:
        """First sight of the points ``new`` (k, P) of the envs ``idx`` at ``rel`` (k, P, 3)."""
        if not new.any():
            return
        m = self.mission
        sc = self.rules[int(idx[0])]  # every env of the batch follows the same estimate rule
        assert sc is not None
        est = initial_estimate(sc, rel, m.p0_std, self.first_noise[idx])  # (k, P, 3)
        x0, p0 = m.filter.initial(
            tuple(est[..., c] for c in range(3)), tuple(self.vel[idx, None, c] for c in range(3)),
            m.p0_std,
        )  # fmt: skip
        for c, v in enumerate(x0):
            self.est[c, idx] = np.where(new, v, self.est[c, idx])
        for c, v in enumerate(p0):
            self.cov[c, idx] = np.where(new, v, self.cov[c, idx])
        self.detected[idx] |= new

    def _visible(self, cam: Array) -> NDArray[np.bool_]:
        """Measured points (camera.visible_components) of true camera positions (..., 3)."""
        m = self.mission
        return camera.visible_components(
            cam[..., 0], cam[..., 1], cam[..., 2], m.min_depth, m.tan_fov
        )

    def _attitude_rows(self, idx: Any, predicted: Array | None) -> Array:
        """L_c (k, 3, 3) of the envs ``idx`` (a slice for all), from the ``predicted``
        component-major estimates (3, N, P) or, if ``None``, the current ones."""
        m = self.mission
        n = len(self.time[idx])
        if m.camera_mode == "inertial":
            return np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        if m.camera_mode == "los0":
            return self.los0[idx].copy()
        boresight = self.vel[idx]
        if m.camera_mode == "gimbal":
            current = self._est_c(idx)
            candidates = current if predicted is None else self._est_c(idx, predicted)
            dets = [self.detected[idx, i] for i in range(m.n_points)]
            target, ok = m.gimbal_target(current, dets, candidates, ARRAY_OPS)
            axis = camera.gimbal_axis(target, ok, tuple(boresight.T), ARRAY_OPS)
            boresight = np.stack(np.broadcast_arrays(*axis), axis=-1)
        # a vehicle at rest: the axis the camera had
        held = camera.held_axis(tuple(boresight.T), tuple(self.attitude[idx, 0, :].T), ARRAY_OPS)
        return camera.attitude_from_boresight(np.stack(np.broadcast_arrays(*held), axis=-1))

    # ----------------------------------------------------------------------------------------
    # gymnasium vector API
    # ----------------------------------------------------------------------------------------
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every env. ``seed``: an int ``s`` seeds env ``i`` with ``s + i``, a list of
        ``num_envs`` ints (or ``None``) seeds each env, ``None`` continues each env's stream.
        (The per-env generators are ``streams[i].rng``; the ``VectorEnv`` attributes
        ``np_random`` and ``np_random_seed`` are not used.)"""
        n, m = self.num_envs, self.mission
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int, None or {n} seeds, got {len(seeds)}")
        for i, s in enumerate(seeds):
            if s is not None and not isinstance(s, (int, np.integer)):
                raise ValueError(f"seed of env {i} must be an integer or None, got {s!r}")
            if s is not None:  # a new stream: nothing to give back to the old one
                self.streams[i] = NoiseStream(_np_random(int(s))[0], m.n_points, m.dt)
                self.noise_at[i] = self.noise_len[i] = 0
        self._reset_envs(np.arange(n))
        self.prev_done[:] = False
        self._ready = True
        return self._observe(), {"time": self.time.copy()}

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Step all envs with actions of shape ``(N, n_act)``; autoreset as ``autoreset_mode``
        says (see the module docstring)."""
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        m = self.mission
        a = action_array(actions, self._action_shape, "actions")
        if len(self._axes) == 3:
            accel = m.a_max * np.clip(a, -1.0, 1.0)  # [ft/s^2]
        else:
            accel = np.zeros((self.num_envs, 3))
            accel[:, self._axes] = m.a_max * np.clip(a, -1.0, 1.0)
        T = self._time_to_go()
        # the common case: one full step d for every env [s]; a scalar d saves 12 us of the
        # vehicle propagation at N = 1024 (bench_tricks.py)
        if T.min() >= m.dt:
            d: Any = m.dt
            d_rows = d
        else:  # some envs take a last, shorter step
            d = m.step_length(T)
            d_rows = d[:, None]
        # simulate
        old_pos, old_vel = self.pos, self.vel
        self.pos, self.vel = propagate_vehicle(old_pos, old_vel, accel, d_rows)
        self.time = self.time + d
        if m.moving_points:  # points moving at constant velocity
            self.points = self.points + self.point_vel * (
                d if np.ndim(d) == 0 else d[:, None, None]
            )
        # filter: prediction (eq. 10-11), component-major (S, N, P)
        filt = m.filter
        cov_in = tuple(self.cov)
        x_pred, p_pred = filt.predict(
            tuple(self.est), cov_in, tuple(old_vel.T[:, :, None]), tuple(accel.T[:, :, None]),
            d_rows,
        )  # fmt: skip
        predicted = np.stack(x_pred)
        cov_pred = self.cov if p_pred is cov_in else np.stack(p_pred)  # P^- = P: no copy
        inertial = m.camera_mode == "inertial"
        if inertial:  # L_c = I throughout
            att = self.attitude
        else:
            self.attitude = att = self._attitude_rows(slice(None), predicted)
        rel = self.points - self.pos[:, None, :]
        cam = rel if inertial else _to_camera(att, rel)  # (eq. 4)
        c0 = cam[..., 0]
        depth = np.where(c0 > 0.0, c0, 1.0)  # [ft], 1 where not in front (z discarded)
        draws: tuple[Array, ...] = ()
        if m.noise:  # two standard normals per point, in the single env's order (eq. 6)
            noise = self._step_noise(T)
            draws = (noise[..., 0], noise[..., 1])
        z = camera.measure_components(depth, cam[..., 1], cam[..., 2], m.sigma, *draws)
        visible = self._visible(cam)
        if inertial:
            depth_hat = predicted[0]
            att_c: tuple = _IDENTITY
        else:
            depth_hat = (  # (L_c X_hat)_x, the single env's order of operations
                att[:, 0, 0, None] * predicted[0]
                + att[:, 0, 1, None] * predicted[1]
                + att[:, 0, 2, None] * predicted[2]
            )
            att_c = tuple(att[:, None, i, j] for i in range(3) for j in range(3))
        update = visible & self.detected & (depth_hat > 0.0)
        est, cov = predicted, cov_pred
        if update.any():
            # every row through the component kernel (cheaper than gathering the gated rows);
            # rows not updated get a harmless state (the filter's ``placeholder``: a point on
            # the boresight, 1 ft deep) and are discarded: a point not seen yet holds zeros,
            # whose projection would be 0/0
            x_c = predicted
            if not update.all():
                harmless = filt.placeholder(
                    tuple(att[:, 0, c, None] for c in range(3)),
                    tuple(self.vel[:, c, None] for c in range(3)),
                    m.p0_std,
                )
                x_c = np.stack(
                    [np.where(update, a, b) for a, b in zip(predicted, harmless, strict=True)]
                )
            new_x, new_p = filt.update(
                tuple(x_c), tuple(cov_pred), z, att_c, m.sigma
            )  # (eqs. 12-16)
            est, cov = np.stack(new_x), np.stack(new_p)
            if not update.all():
                est = np.where(update, est, predicted)
                cov = np.where(update, cov, cov_pred)
        self.est, self.cov = est, cov
        # the last measured image points, in place (7 us less than a stack and a where)
        np.copyto(self.image[..., 0], z[0], where=visible)
        np.copyto(self.image[..., 1], z[1], where=visible)
        new = visible & ~self.detected
        if new.any():
            rows = np.flatnonzero(np.any(new, axis=1))
            self._init_points(rows, new[rows], rel[rows])
        self.measured = update
        if not math.isfinite(float(self.est.sum()) + float(self.cov.sum())):  # NaN/inf anywhere
            raise FloatingPointError("EKF produced a non-finite state in the batched env")
        # rewards and termination
        control = m.control_cost((accel[:, 0], accel[:, 1], accel[:, 2]), d)
        self.control += control
        safety: Any = 0.0
        if m.avoids_points:
            safety, best = m.safety_cost(
                tuple(old_pos.T), tuple(old_vel.T), tuple(accel.T), d, tuple(self.pos.T),
                self._points_c(), [self.min_d2[:, i] for i in range(m.n_points)], ARRAY_OPS,
            )  # fmt: skip
            self.min_d2 = np.stack(best, axis=1)
            self.safety += safety
        # an env whose episode ended on the previous step is reset now (NEXT_STEP autoreset):
        # its step above is discarded, it neither ends nor reports an episode again
        terminated = (self._time_to_go() <= TIME_EPS) & ~self.prev_done
        terminal: Any = 0.0
        end_info: dict[str, Any] = {}
        if terminated.any():
            point_vel = None
            if m.moving_points:
                point_vel = [tuple(self.point_vel[:, i].T) for i in range(m.n_points)]
            j_t, miss = m.terminal_cost(
                tuple(self.pos.T), tuple(self.vel.T), self._points_c(), self._waypoint_c(),
                ARRAY_OPS, point_vel,
            )  # fmt: skip
            terminal = np.where(terminated, j_t, 0.0)
            self._end_info(end_info, terminated, j_t, miss)
        reward = -(control + safety + terminal)
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            info: dict[str, Any] = {}
            if terminated.any():  # the last observation and the end entries, then reset
                final_info = dict(end_info)
                self._error_info(final_info, terminated, every_env=False)
                final = self._observe()
                idx = np.flatnonzero(terminated)
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in idx:
                    final_obs[i] = final[i]
                info.update(
                    final_obs=final_obs, _final_obs=terminated.copy(),
                    final_info=final_info, _final_info=terminated.copy(),
                )  # fmt: skip
                self._reset_envs(idx)
            info["time"] = self.time.copy()
            if m.diagnostics:
                self._error_info(info, terminated, every_env=True)
            return self._observe(), reward, terminated, truncated, info
        if self.prev_done.any():
            idx = np.flatnonzero(self.prev_done)
            self._reset_envs(idx)
            reward[idx] = 0.0
        self.prev_done = terminated.copy()
        info = {"time": self.time.copy(), **end_info}
        if m.diagnostics or terminated.any():
            # after the resets: info describes obs; without ``diagnostics``, only the envs
            # whose episode ended (the final estimation error), as in the single env
            self._error_info(info, terminated, every_env=m.diagnostics)
        return self._observe(), reward, terminated, truncated, info

    def _error_info(
        self, info: dict[str, Any], terminated: NDArray[np.bool_], every_env: bool
    ) -> None:
        """``estimation_error_norm`` (N, P) [ft] and ``nees`` (N, P) (the position error's
        NEES against the published position covariance, as the single env's; NaN: unseen) of
        every env, with ``measured`` and ``detected`` (``every_env``, the per-step
        diagnostics), or of the ``terminated`` envs only (NaN elsewhere)."""
        rel = self.points - self.pos[:, None, :]
        error = tuple(rel[..., c] - self.est[c] for c in range(3))
        err = np.sqrt(error[0] ** 2 + error[1] ** 2 + error[2] ** 2)
        err = np.where(self.detected, err, np.nan)  # NaN: unseen
        # (unseen points hold the filter's ``unseen_cov``: positive definite, a finite NEES)
        nees = ekf.nees_components(error, self.mission.filter.position_cov(tuple(self.cov)))
        nees = np.where(self.detected, nees, np.nan)
        if every_env:
            info["measured"] = self.measured.copy()
            info["detected"] = self.detected.copy()
            info["estimation_error_norm"] = err
            info["_estimation_error_norm"] = np.ones(self.num_envs, dtype=bool)
            info["nees"] = nees
            info["_nees"] = np.ones(self.num_envs, dtype=bool)
        else:
            info["estimation_error_norm"] = np.where(terminated[:, None], err, np.nan)
            info["_estimation_error_norm"] = terminated.copy()
            info["nees"] = np.where(terminated[:, None], nees, np.nan)
            info["_nees"] = terminated.copy()

    def _step_noise(self, T: Array) -> Array:
        """Each env's image noise of this step (N, P, 2), from its own block
        (``NoiseStream.block``). An env reset this step (NEXT_STEP) draws nothing: its step is
        discarded and the stream is the new episode's."""
        empty = self.noise_at >= self.noise_len
        if empty.any():
            for i in np.flatnonzero(empty & ~self.prev_done):
                block = self.streams[i].block(float(T[i]))
                steps = len(block)
                self.noise[:steps, i] = block
                self.noise_at[i] = 0
                self.noise_len[i] = steps
        at = self.noise_at
        k = int(at[0])
        if k < BLOCK and (at == k).all():  # envs in step: one row (bench_tricks.py)
            noise = self.noise[k]
        else:  # defensive: the missions' envs of a batch end together, so stay in step
            noise = self.noise[np.minimum(at, BLOCK - 1), self.rows]
        self.noise_at += 1
        if self.prev_done.any():  # a discarded step uses no noise
            self.noise_at[self.prev_done] -= 1
        return noise

    def _end_info(
        self, info: dict[str, Any], done: NDArray[np.bool_], j_t: Array, miss: Array
    ) -> None:
        values = {
            "terminal_cost": j_t,
            "control_cost": self.control,
            "safety_cost": self.safety,
            "cost": j_t + self.control + self.safety,
            "miss_distance": miss,
        }
        m = self.mission
        point_vel = self.point_vel if m.moving_points else None
        est = np.moveaxis(self.est[: m.filter.size], 0, -1)
        values.update(m.end_info(self.min_d2, est, self.vel, point_vel))
        for key, value in values.items():
            v = np.asarray(value)
            mask = done.reshape(done.shape + (1,) * (v.ndim - 1))
            info[key] = (mask & v) if v.dtype == bool else np.where(mask, v, np.nan)
            info[f"_{key}"] = done.copy()

    def _observe(self) -> NDArray[np.float32]:
        """The mission's observation, written row by row into the transposed batch (n, N)
        (contiguous rows, then one transpose: 12 us less than writing strided columns at
        N = 1024, bench_tricks.py) and
        clipped to the layout's bounds (reached only by a diverged filter)."""
        m = self.mission
        n_points = m.n_points
        values = m.observe(
            self._est_c(),
            [m.filter.observed_cov(tuple(v[:, i] for v in self.cov)) for i in range(n_points)],
            [self.detected[:, i] for i in range(n_points)],
            [self.measured[:, i] for i in range(n_points)],
            tuple(self.pos.T), tuple(self.vel.T), self._waypoint_c(), self._time_to_go(),
            tuple(self.attitude[:, 0, :].T), ARRAY_OPS,
        )  # fmt: skip
        rows = np.empty((self.layout.size, self.num_envs), dtype=np.float32)
        for j, v in enumerate(values):
            rows[j] = v
        # as in the single env: within BOUND_VELOCITY (the smallest bound of the fields not
        # in bounds by construction) nothing is clipped; the check costs 5 us, a clip 20 us
        if not (rows.max() <= BOUND_VELOCITY and rows.min() >= -BOUND_VELOCITY):
            np.clip(rows, self._low, self._high, out=rows)
        return np.ascontiguousarray(rows.T)

    # ----------------------------------------------------------------------------------------
    # the true state, read-only
    # ----------------------------------------------------------------------------------------
    def vehicle_and_points(self) -> tuple[Array, Array, Array, Array, Array | None]:
        """The true state of every env at once, for analysis and bounds (never a policy's
        input): ``(time (N,) [s], X_v (N, 3) [ft], V_v (N, 3) [ft/s], points (N, P, 3) [ft],
        point velocities (N, P, 3) [ft/s] or None)``, copies.

        Raises:
            RuntimeError: before the first ``reset``.
        """
        if not self._ready:
            raise RuntimeError("call reset() before vehicle_and_points()")
        moving = self.point_vel.copy() if self.mission.moving_points else None
        return self.time.copy(), self.pos.copy(), self.vel.copy(), self.points.copy(), moving

    def truth(self, i: int) -> Truth:
        """Env ``i``'s current true state and the filter's (copies; see ``Truth``).

        Raises:
            RuntimeError: before the first ``reset``; IndexError: ``i`` not in [0, num_envs).
        """
        if not self._ready:
            raise RuntimeError("call reset() before truth()")
        if not 0 <= int(i) < self.num_envs:
            raise IndexError(f"env index must be in [0, {self.num_envs}), got {i!r}")
        return Truth(
            time=float(self.time[i]),
            position=self.pos[i].copy(),
            velocity=self.vel[i].copy(),
            points=self.points[i].copy(),
            estimates=self.est[: self.mission.filter.size, i, :].T.copy(),
            covariances=unpack_covariance(self.cov[: self.mission.filter.cov_size, i, :].T),
            detected=self.detected[i].copy(),
            measured=self.measured[i].copy(),
            attitude=self.attitude[i].copy(),
            image_points=self.image[i].copy(),
            waypoint=self.waypoint[i].copy() if self.mission.has_waypoint else None,
            point_velocities=self.point_vel[i].copy() if self.mission.moving_points else None,
        )
