"""The single env: one episode's state in Python floats, the fixed step order, autoreset-free.

Every mission rule (configuration, scenario, time to go, observation, costs, end info, camera
targets) comes from the env's mission object (``vision_guidance_env.missions``); this module
keeps only what is the single env's own: storing the state, stepping it, the noise stream,
rendering. ``vision_guidance_env.envs.mission_envs`` makes each mission's env
(``RendezvousEnv``, ...) as this class with its mission.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from vision_guidance_env import camera
from vision_guidance_env.camera import IDENTITY_ROWS as _IDENTITY
from vision_guidance_env.dynamics import (
    propagate_vehicle_components,
)
from vision_guidance_env.filters import ekf
from vision_guidance_env.layout import BOUND_VELOCITY, ObservationLayout, unpack_covariance
from vision_guidance_env.missions.base import TIME_EPS, Mission, Scenario, initial_estimate
from vision_guidance_env.noise import NoiseStream
from vision_guidance_env.ops import FLOAT_OPS

Array = NDArray[np.float64]

_NAN_ROW = (math.nan,) * 5


def action_array(action: Any, shape: tuple[int, ...], what: str = "action") -> Array:
    """``action`` as a float64 array of ``shape``, or a ``ValueError`` saying what is wrong:
    not real numbers (strings, objects, complex, bool), the wrong shape, or not finite (the
    first non-finite entry). The one check of the single and the batched envs."""
    arr = np.asarray(action) if not isinstance(action, (str, bytes)) else None
    if arr is None or arr.dtype.kind not in "fiu":
        got = f"{type(action).__name__} {action!r}" if arr is None else f"dtype {arr.dtype}"
        raise ValueError(f"{what} must be real numbers of shape {shape} (in [-1, 1]), got {got}")
    if arr.shape != shape:
        if len(shape) == 1 and arr.size == shape[0]:  # e.g. (1, n): one env's action
            arr = arr.reshape(shape)
        else:
            raise ValueError(f"{what} must have shape {shape}, got shape {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    if not math.isfinite(float(arr.sum())) and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        if len(shape) == 1:
            raise ValueError(f"{what} must be finite, got {arr!r}")
        raise ValueError(f"action of env {bad[0]} must be finite, got {arr[bad[0]]!r}")
    return arr


def _flat(attitude: Array) -> tuple[float, ...]:
    """A (3, 3) attitude as a row-major 9-tuple of floats."""
    return tuple(np.asarray(attitude, dtype=float).ravel().tolist())


@dataclass(frozen=True)
class Truth:
    """The true state of one episode and the filter's, read-only (``env.unwrapped.truth()``).

    For analysis, figures and tests; a policy must not read it (policies act on the
    observation). Arrays are copies.

    Attributes:
        time: t [s].
        position: X_v, shape ``(3,)`` [ft]; velocity: V_v, ``(3,)`` [ft/s].
        points: true inertial positions of the tracked points, ``(P, 3)`` [ft].
        estimates: EKF states of the points, ``(P, S)``: X_hat relative to the vehicle [ft]
            first (S = 3), then V_hat [ft/s] for a 6-state filter (meaningful where
            ``detected``).
        covariances: EKF covariances, ``(P, S, S)`` (meaningful where ``detected``).
        detected: ``(P,)`` whether each point has an estimate; measured: ``(P,)`` whether it was
            measured on the last step.
        attitude: camera attitude L_c (rows: optical axis, image y, image z), ``(3, 3)``.
        image_points: last measured image point of each point, ``(P, 2)``.
        waypoint: X_wp ``(3,)`` [ft], or ``None`` for a mission without one.
        point_velocities: the points' velocities ``(P, 3)`` [ft/s], or ``None`` (stationary).
    """

    time: float
    position: Array
    velocity: Array
    points: Array
    estimates: Array
    covariances: Array
    detected: NDArray[np.bool_]
    measured: NDArray[np.bool_]
    attitude: Array
    image_points: Array
    waypoint: Array | None
    point_velocities: Array | None = None

    @property
    def inertial_estimates(self) -> Array:
        """X_hat + X_v, ``(P, 3)`` [ft]."""
        return self.estimates[:, :3] + self.position


class VisionGuidanceEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """One vision-guidance episode; the mission (``mission_class``) says what differs.

    Step order, fixed for every mission (``step``):

    1. action -> acceleration: validate (NaN/inf raise), clip to [-1, 1], scale by ``a_max``;
    2. simulate: exact constant-acceleration propagation of the vehicle over d (eq. 9);
    3. filter: EKF prediction of every tracked point (eq. 10-11), camera attitude at t_{k+1},
       measurement where the point is visible (eq. 6) and EKF update (eqs. 12-16);
    4. observe (the mission's writer); 5. reward terms (control, the mission's safety and
       terminal costs); 6. terminated / truncated; 7. info.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}
    mission_class: ClassVar[type[Mission]] = Mission

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Configuration keys and defaults (units in the mission's ``default_config``)."""
        return cls.mission_class.default_config()

    @classmethod
    def observation_layout(cls) -> ObservationLayout:
        """The mission's observation layout."""
        return cls.mission_class.layout

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.mission: Mission = self.mission_class(**config)
        m = self.mission
        self.config = m.config
        self.layout = m.layout
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / m.dt))}
        obs_space, self.action_space = m.spaces()
        self.observation_space = obs_space
        self._low, self._high = obs_space.low, obs_space.high  # (the clip of a diverged filter)
        self.controlled_axes = m.controlled_axes
        self._avoids = m.avoids_points
        self._renderer: Any = None
        self._scenario: Scenario | None = None
        self._noise: NoiseStream | None = None  # the episode's image noise (eq. 6)
        self._noise_buf: list[float] = []  # its block, flat (NoiseStream.block)
        self._noise_at = 0  # next unused entry of _noise_buf

    # ----------------------------------------------------------------------------------------
    # gymnasium API
    # ----------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if seed is None and self._noise is not None:
            # the last episode may have ended early (a reset mid-episode, a time limit): the
            # noise drawn for steps it never took goes back to the generator
            self._noise.give_back(self._noise_at // (2 * self._noise.n_points))
        super().reset(seed=seed)
        m = self.mission
        self._scenario = sc = m.draw_scenario(self.np_random)
        # the state is kept in Python floats: one filter step is ~250 float operations, far
        # cheaper than the same math as numpy calls on 3x3 arrays (~1 us each)
        self._pos = [0.0, 0.0, 0.0]  # X_v [ft]
        self._vel = [float(v) for v in sc.vehicle_velocity]  # V_v [ft/s]
        self._pts = [[float(v) for v in pt] for pt in sc.points]  # true points [ft]
        self._ptv = (  # true point velocities [ft/s], None: stationary
            None
            if sc.point_velocities is None
            else [[float(v) for v in pv] for pv in sc.point_velocities]
        )
        self._wp = None if sc.waypoint is None else tuple(float(v) for v in sc.waypoint)
        n = len(self._pts)
        self._time = 0.0  # t_k [s]
        filt = m.filter
        # per point: the filter state (X_hat [ft] first) and covariance (cov_index order)
        self._est: list[Sequence[float]] = [[0.0] * filt.state_size for _ in range(n)]
        # a filter with an internal parametrisation stores more than the estimate it
        # publishes (filters.InverseDepthFilter): the missions see the first ``size`` entries
        self._sliced = filt.state_size != filt.size
        self._cov: list[Sequence[float]] = [filt.unseen_cov] * n
        self._det = [False] * n
        self._meas = [False] * n
        self._img = [[0.0, 0.0] for _ in range(n)]  # last measured image points z
        self._control_cost = 0.0  # J_c
        self._safety_cost_total = 0.0
        self._terminal = 0.0
        self._miss = float("nan")
        self._acc = [0.0, 0.0, 0.0]
        self._min_d2 = [math.inf] * n  # squared closest approach so far [ft^2]
        self._noise = NoiseStream(self.np_random, n, m.dt)
        self._noise_buf = []
        self._noise_at = 0
        # estimate errors at first sight, drawn now so that the noise stream that follows
        # does not depend on when a point is first seen
        self._first_sight_noise = self.np_random.standard_normal((n, 3))
        # a point is known from the start (a prior), or once the camera sees it (t = 0 too)
        rel = [[pt[j] - self._pos[j] for j in range(3)] for pt in self._pts]
        if m.known_at_start:
            for i in range(n):
                self._init_point(i, rel[i])
        direction = m.los0_direction(self._published(self._est), self._pos, self._wp)
        self._los0 = _flat(camera.attitude_from_boresight(np.array(direction)))
        self._att: tuple[float, ...] = _IDENTITY  # the axis held if there is none (V_v = 0)
        self._att = self._camera_attitude(None)
        for i in range(n):
            c0, c1, c2 = camera.to_camera_components(self._att, rel[i])
            if not self._det[i] and camera.visible_components(c0, c1, c2, m.min_depth, m.tan_fov):
                self._init_point(i, rel[i])
        self._att = self._camera_attitude(None)
        self._trajectory = [tuple(self._pos)]
        self._estimate_history = [self._inertial_estimates()]
        obs = self._checked_observation(m.time_to_go(self._time, self._pos, self._wp))
        info = self._info(done=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _init_point(self, i: int, rel: list[float]) -> None:
        assert self._scenario is not None
        m = self.mission
        est = initial_estimate(self._scenario, np.array(rel), m.p0_std, self._first_sight_noise[i])
        self._est[i], self._cov[i] = m.filter.initial(est.tolist(), self._vel, m.p0_std)
        self._det[i] = True

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._scenario is None:
            raise RuntimeError("call reset() before step()")
        m = self.mission
        T = m.time_to_go(self._time, self._pos, self._wp)
        if T <= TIME_EPS:
            raise RuntimeError("episode has ended: call reset() before step()")
        # 1. action -> acceleration [ft/s^2]
        accel, clipped = self._action_to_accel(action)
        d = m.step_length(T)  # [s]
        # 2. simulate (eq. 9)
        old_pos, old_vel = self._pos, self._vel
        self._pos, self._vel = propagate_vehicle_components(old_pos, old_vel, accel, d)
        self._time += d
        if self._ptv is not None:  # points moving at constant velocity
            self._pts = [[q + v * d for q, v in zip(pt, pv, strict=True)]
                         for pt, pv in zip(self._pts, self._ptv, strict=True)]  # fmt: skip
        # 3. filter
        self._filter(old_vel, accel, d, T)
        if self.render_mode is not None:  # histories are only drawn
            self._trajectory.append(tuple(self._pos))
            self._estimate_history.append(self._inertial_estimates())
        # 4. observe
        T = m.time_to_go(self._time, self._pos, self._wp)
        obs = self._checked_observation(T)
        # 5-6. reward terms, terminated
        terminated = T <= TIME_EPS
        control = m.control_cost(accel, d)
        safety = 0.0
        if self._avoids:
            safety, self._min_d2 = m.safety_cost(
                old_pos, old_vel, accel, d, self._pos, self._pts, self._min_d2, FLOAT_OPS
            )
        self._control_cost += control
        self._safety_cost_total += safety
        terminal = 0.0
        if terminated:
            terminal, self._miss = m.terminal_cost(
                self._pos, self._vel, self._pts, self._wp, FLOAT_OPS, self._ptv
            )
            self._terminal = terminal
        reward = -(control + safety + terminal)
        # 7. info
        self._acc = accel
        info = self._info(done=terminated)
        info["action_clipped"] = clipped
        info["reward_terms"] = {"control": -control, "safety": -safety, "terminal": -terminal}
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    # ----------------------------------------------------------------------------------------
    # pieces of the step
    # ----------------------------------------------------------------------------------------
    def _action_to_accel(self, action: Any) -> tuple[list[float], bool]:
        """Validated action -> a_v [ft/s^2] on the inertial axes, and whether it was clipped."""
        axes = self.controlled_axes
        n = len(axes)
        if isinstance(action, np.ndarray) and action.shape == (n,) and action.dtype.kind == "f":
            a = action.tolist()
        else:
            a = action_array(action, (n,)).tolist()
        a_max = self.mission.a_max
        if n == 3:  # all axes in range without the loop: saves 0.4 us (bench_tricks.py)
            a0, a1, a2 = a
            if -1.0 <= a0 <= 1.0 and -1.0 <= a1 <= 1.0 and -1.0 <= a2 <= 1.0:  # False for NaN
                return [a_max * a0, a_max * a1, a_max * a2], False
        clipped = False
        accel = [0.0, 0.0, 0.0]
        for axis, v in zip(axes, a, strict=True):
            if not math.isfinite(v):
                raise ValueError(f"action must be finite, got {np.asarray(action)!r}")
            if v > 1.0 or v < -1.0:
                clipped = True
                v = 1.0 if v > 1.0 else -1.0
            accel[axis] = a_max * v  # [ft/s^2]
        return accel, clipped

    def _camera_attitude(self, predicted: list[list[float]] | None) -> tuple[float, ...]:
        """L_c (row-major 9-tuple) at the current time; ``predicted``: predicted estimates."""
        mode = self.mission.camera_mode
        if mode == "inertial":
            return _IDENTITY
        if mode == "los0":
            return self._los0
        axis: Sequence[float] = self._vel
        if mode == "gimbal":
            est = self._est if predicted is None else predicted
            target, ok = self.mission.gimbal_target(
                self._published(self._est), self._det, self._published(est), FLOAT_OPS
            )
            axis = camera.gimbal_axis(target, ok, self._vel, FLOAT_OPS)
        axis = camera.held_axis(axis, self._att[:3], FLOAT_OPS)  # a vehicle at rest
        return _flat(camera.attitude_from_boresight(np.array(axis)))

    def _filter(self, old_vel: list[float], accel: list[float], d: float, T: float) -> None:
        """EKF predict for every known point, then measure and update where visible.

        ``T`` is the time to go at the start of the step [s] (sizes the noise blocks).
        """
        m = self.mission
        pts = self._pts
        predict = m.filter.predict
        if len(pts) == 1:  # (eq. 10-11); one point without a comprehension: saves 0.13 us
            x, p = predict(self._est[0], self._cov[0], old_vel, accel, d)
            predicted, pred_cov = [x], [p]
        else:
            pairs = [
                predict(e, c, old_vel, accel, d) for e, c in zip(self._est, self._cov, strict=True)
            ]
            predicted, pred_cov = [x for x, _ in pairs], [p for _, p in pairs]
        att = _IDENTITY if m.camera_mode == "inertial" else self._camera_attitude(predicted)
        self._att = att
        if m.noise:
            noise, k = self._noise_buf, self._noise_at
            if k == len(noise):  # draw the next block (vs a draw per step: saves 0.54 us)
                assert self._noise is not None
                noise = self._noise_buf = self._noise.block(T).ravel().tolist()
                k = 0
            self._noise_at = k + 2 * len(pts)
        pos = self._pos
        px, py, pz = pos
        min_depth, tan_fov, sigma = m.min_depth, m.tan_fov, m.sigma
        meas, det, cov, img = self._meas, self._det, self._cov, self._img
        update = m.filter.update
        for i, pt in enumerate(pts):
            cov[i] = pred_cov[i]  # P^-
            rel = [pt[0] - px, pt[1] - py, pt[2] - pz]
            cam = rel if att is _IDENTITY else camera.to_camera_components(att, rel)  # (eq. 4)
            depth = cam[0]
            if not camera.visible_components(depth, cam[1], cam[2], min_depth, tan_fov):
                meas[i] = False
                self._est[i] = predicted[i]
                continue
            if m.noise:  # nu ~ N(0, sigma^2/Xc^2 I), true depth (eqs. 5-6)
                z = camera.measure_components(
                    depth, cam[1], cam[2], sigma, noise[k + 2 * i], noise[k + 2 * i + 1]
                )
            else:
                z = camera.measure_components(depth, cam[1], cam[2], sigma)
            img[i] = list(z)
            est: Sequence[float] = predicted[i]
            meas[i] = False
            if det[i]:
                depth_hat = att[0] * est[0] + att[1] * est[1] + att[2] * est[2]
                if depth_hat > 0.0:  # gated update (eqs. 12-16)
                    est, cov[i] = update(est, cov[i], z, att, sigma)
                    meas[i] = True
                self._est[i] = est
            else:
                self._est[i] = est
                self._init_point(i, rel)

    def _checked_observation(self, T: float) -> NDArray[np.float32]:
        observed_cov = self.mission.filter.observed_cov
        cov = self._cov
        # one point without a comprehension: saves 0.1 us
        published = [observed_cov(cov[0])] if len(cov) == 1 else [observed_cov(p) for p in cov]
        values = self.mission.observe(
            self._published(self._est), published, self._det, self._meas, self._pos,
            self._vel, self._wp, T, self._att[:3], FLOAT_OPS,
        )  # fmt: skip
        # the common case in one pass: everything finite (a NaN fails the comparison) and
        # within BOUND_VELOCITY, the smallest bound of the fields that are not in bounds by
        # construction (flags, boresight); vs a clip every step: saves 1.1 us (bench_tricks.py)
        if sum(map(abs, values)) <= BOUND_VELOCITY:
            return np.array(values, dtype=np.float32)
        for e, p in zip(self._est, self._cov, strict=True):
            if not all(map(math.isfinite, e)) or not all(map(math.isfinite, p)):
                raise FloatingPointError(
                    f"EKF produced a non-finite state at t={self._time:.3f} s: "
                    f"estimates={self._est!r}, covariances={self._cov!r}"
                )
        obs = np.array(values, dtype=np.float32)
        # flags, boresight and time to go are in bounds by construction; clip the rest
        np.clip(obs, self._low, self._high, out=obs)
        return obs

    def _published(self, est: Sequence[Sequence[float]]) -> Sequence[Sequence[float]]:
        """The estimates the missions and the observation see: the first ``filter.size``
        entries of each stored state (the whole state for the EKF: no copy)."""
        if not self._sliced:
            return est
        n = self.mission.filter.size
        return [e[:n] for e in est]

    def _inertial_estimates(self) -> list[tuple[float, float, float]]:
        pos = self._pos
        return [(e[0] + pos[0], e[1] + pos[1], e[2] + pos[2]) for e in self._est]

    def _info(self, done: bool) -> dict[str, Any]:
        info: dict[str, Any] = {"time": self._time, "control_cost": self._control_cost}
        m = self.mission
        diagnostics = done or m.diagnostics
        if diagnostics:
            self._diagnostics(info)
            info.update(m.step_info(self._pos, self._pts))
        if done:
            info["terminal_cost"] = self._terminal
            info["miss_distance"] = self._miss
            info["safety_cost"] = self._safety_cost_total
            info["cost"] = self._terminal + self._control_cost + self._safety_cost_total
            point_vel = None if self._ptv is None else np.array(self._ptv)
            end = m.end_info(
                np.array(self._min_d2),
                np.array(self._published(self._est)),
                np.array(self._vel),
                point_vel,
            )
            for key, value in end.items():
                info[key] = value.item() if np.ndim(value) == 0 else value
        return info

    def _diagnostics(self, info: dict[str, Any]) -> None:
        """The per-point truth diagnostics (see the ``diagnostics`` config key)."""
        px, py, pz = self._pos
        rows = []  # per point: error (3), its norm, NEES
        for pt, e, p, det in zip(self._pts, self._est, self._cov, self._det, strict=True):
            if det:
                ex, ey, ez = pt[0] - px - e[0], pt[1] - py - e[1], pt[2] - pz - e[2]
                rows.append(
                    (ex, ey, ez, math.sqrt(ex * ex + ey * ey + ez * ez),
                     ekf.nees_components((ex, ey, ez), self.mission.filter.position_cov(p)))
                )  # fmt: skip
            else:
                rows.append(_NAN_ROW)
        diag = np.array(rows)
        flags = np.array((self._meas, self._det))
        info["estimation_error"] = diag[:, :3]  # true minus estimated X [ft]
        info["estimation_error_norm"] = diag[:, 3]  # [ft]
        info["nees"] = diag[:, 4]
        info["measured"] = flags[0]
        info["detected"] = flags[1]
        info["accel"] = np.array(self._acc)  # [ft/s^2]

    # ----------------------------------------------------------------------------------------
    # the true state, read-only
    # ----------------------------------------------------------------------------------------
    def truth(self) -> Truth:
        """The current true state and the filter's (copies; see ``Truth``).

        Raises:
            RuntimeError: before the first ``reset``.
        """
        if self._scenario is None:
            raise RuntimeError("call reset() before truth()")
        return Truth(
            time=self._time,
            position=np.array(self._pos),
            velocity=np.array(self._vel),
            points=np.array(self._pts),
            estimates=np.array(self._published(self._est)),
            covariances=unpack_covariance(
                np.array([c[: self.mission.filter.cov_size] for c in self._cov])
            ),
            detected=np.array(self._det),
            measured=np.array(self._meas),
            attitude=np.array(self._att).reshape(3, 3),
            image_points=np.array(self._img),
            waypoint=None if self._wp is None else np.array(self._wp),
            point_velocities=None if self._ptv is None else np.array(self._ptv),
        )

    # ----------------------------------------------------------------------------------------
    # rendering
    # ----------------------------------------------------------------------------------------
    def render_data(self) -> dict[str, Any]:
        """Snapshot of what a frame shows (inertial frame unless noted)."""
        t = self.truth()
        m = self.mission
        return {
            "title": m.name.replace("_", " "),
            "point_names": m.point_names,
            "time": t.time,
            "trajectory": np.array(self._trajectory),  # (K, 3) [ft]
            "estimate_history": np.array(self._estimate_history),  # (K, N, 3) [ft]
            "points": t.points,  # (N, 3) true [ft]
            "estimates": t.inertial_estimates,  # (N, 3) [ft]
            "rel_estimates": t.estimates[:, :3],  # (N, 3) [ft]
            "covariances": t.covariances[:, :3, :3],  # (N, 3, 3) position blocks [ft^2]
            "detected": t.detected,
            "measured": t.measured,
            "image_points": t.image_points,  # (N, 2) last measured z
            "attitude": t.attitude,  # L_c (3, 3)
            "fov_deg": m.fov_deg,
            "velocity": t.velocity,
            "waypoint": t.waypoint,
            "safety_radius": m.safety_radius,
        }

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        from vision_guidance_env import render as render_module

        frame = render_module.render_frame(self.render_data())
        if self.render_mode == "rgb_array":
            return frame
        if self._renderer is None:
            self._renderer = render_module.HumanWindow()
        self._renderer.show(frame)
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
