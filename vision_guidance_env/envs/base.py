"""Base environment: configuration, the fixed step order, the camera/EKF loop, reward terms.

The missions (``rendezvous.py``, ``obstacle_avoidance.py``) override only what differs: the
scenario, the observation layout and contents, the time to go, the terminal and safety costs,
and which point the camera follows.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from vision_guidance_env import camera, ekf
from vision_guidance_env.camera import IDENTITY_ROWS as _IDENTITY
from vision_guidance_env.dynamics import (
    propagate_relative_components,
    propagate_vehicle_components,
)
from vision_guidance_env.layout import BOUND_VELOCITY, ObservationLayout, unpack_covariance
from vision_guidance_env.missions import Scenario, initial_estimate

Array = NDArray[np.float64]

_TIME_EPS = 1e-9  # [s] time-to-go below which the episode has ended
_NOISE_BLOCK = 256  # most steps of image noise drawn at once


def _flat(attitude: Array) -> tuple[float, ...]:
    """A (3, 3) attitude as a row-major 9-tuple of floats."""
    return tuple(np.asarray(attitude, dtype=float).ravel().tolist())


def _check_number(key: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"config {key!r} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"config {key!r} must be finite, got {value!r}")
    if positive and value <= 0.0:
        raise ValueError(f"config {key!r} must be > 0, got {value!r}")
    if nonneg and value < 0.0:
        raise ValueError(f"config {key!r} must be >= 0, got {value!r}")
    return value


def _check_vector(key: str, value: Any) -> Array:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"config {key!r} must be 3 finite numbers [ft/s], got {value!r}")
    return arr


_NAN_ROW = (math.nan,) * 5


class VisionGuidanceEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Common machinery of the vision-guidance missions (see the mission classes' docstrings).

    Step order, fixed for every mission (``step``):

    1. action -> acceleration: validate (NaN/inf raise), clip to [-1, 1], scale by ``a_max``;
    2. simulate: exact constant-acceleration propagation of the vehicle over d (eq. 9);
    3. filter: EKF prediction of every tracked point (eq. 10-11), camera attitude at t_{k+1},
       measurement where the point is visible (eq. 6) and EKF update (eqs. 12-16);
    4. observe; 5. reward terms; 6. terminated / truncated; 7. info.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    mission: str = ""
    controlled_axes: tuple[int, ...] = (0, 1, 2)
    """Inertial axes the action controls (the obstacle mission has no X control)."""

    # ----------------------------------------------------------------------------------------
    # configuration
    # ----------------------------------------------------------------------------------------
    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Keys common to every mission, with their defaults and units."""
        return {
            "dt": 0.1,  # guidance and measurement step d [s]
            "sigma": 1.0,  # image noise scale, R = sigma^2/Xc^2 I (eq. 6)
            "camera": "inertial",  # attitude mode, one of camera.CAMERA_MODES
            "fov_deg": None,  # half angle of the field of view [deg], None = unlimited
            "noise": True,  # measurement noise on/off
            "min_depth": 1.0,  # no measurement when the true depth is below this [ft]
            "scenario": "paper",  # "paper" geometry or a "random" draw
            "initial_velocity": None,  # override of V_v(0) [ft/s], None = scenario's
            "a_max": 10.0,  # acceleration bound per axis, the action's unit [ft/s^2]
            "sx": 100.0,  # terminal position weight s_x
            "sv": 10.0,  # terminal velocity weight s_v
            "p0_std": 20.0,  # initial estimate standard deviation, P0 = p0_std^2 I [ft]
            "diagnostics": False,  # truth diagnostics in every step's info (else: last only)
        }

    def _validate(self, user: dict[str, Any]) -> dict[str, Any]:
        config = self.default_config()
        unknown = sorted(set(user) - set(config))
        if unknown:
            given = {k: user[k] for k in unknown}
            raise ValueError(
                f"unknown config key(s) {unknown} for {type(self).__name__} (given {given}); "
                f"allowed: {sorted(config)}"
            )
        config.update(user)
        for key in ("dt", "sigma", "a_max", "p0_std", "sx", "min_depth"):
            config[key] = _check_number(key, config[key], positive=True)
        for key in ("sv",):
            config[key] = _check_number(key, config[key], nonneg=True)
        if config["camera"] not in camera.CAMERA_MODES:
            raise ValueError(
                f"config 'camera' must be one of {list(camera.CAMERA_MODES)}, "
                f"got {config['camera']!r}"
            )
        if config["fov_deg"] is not None:
            fov = _check_number("fov_deg", config["fov_deg"], positive=True)
            if fov >= 90.0:
                raise ValueError(f"config 'fov_deg' (half angle) must be in (0, 90), got {fov!r}")
            config["fov_deg"] = fov
        for key in ("noise", "diagnostics"):
            if not isinstance(config[key], (bool, np.bool_)):
                raise ValueError(f"config {key!r} must be True or False, got {config[key]!r}")
        if config["scenario"] not in ("paper", "random"):
            raise ValueError(
                f"config 'scenario' must be 'paper' or 'random', got {config['scenario']!r}"
            )
        if config["initial_velocity"] is not None:
            config["initial_velocity"] = _check_vector(
                "initial_velocity", config["initial_velocity"]
            )
            if config["camera"] == "velocity" and not np.any(config["initial_velocity"]):
                raise ValueError(
                    "config 'initial_velocity' must be non-zero with camera='velocity' "
                    f"(the boresight is along V_v), got {config['initial_velocity']!r}"
                )
        return config

    # ----------------------------------------------------------------------------------------
    # construction
    # ----------------------------------------------------------------------------------------
    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.config = self._validate(config)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.config["dt"]))}
        c = self.config
        self.dt: float = c["dt"]
        self.sigma: float = c["sigma"]
        self.camera_mode: str = c["camera"]
        self.fov_deg: float | None = c["fov_deg"]
        self.noise: bool = bool(c["noise"])
        self.diagnostics: bool = bool(c["diagnostics"])
        self.min_depth: float = c["min_depth"]
        self.a_max: float = c["a_max"]
        self.sx: float = c["sx"]
        self.sv: float = c["sv"]
        self.p0_std: float = c["p0_std"]
        self.axis_mask = np.zeros(3)
        self.axis_mask[list(self.controlled_axes)] = 1.0
        self.layout: ObservationLayout = self.observation_layout()
        low, high = self.layout.bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        n = len(self.controlled_axes)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self._renderer: Any = None
        self._scenario: Scenario | None = None
        self._noise_buf: list[float] = []  # image noise of the coming steps (_draw_noise)
        self._noise_at = 0  # next unused entry of _noise_buf
        self._noise_state: dict[str, Any] = {}  # generator state before _noise_buf was drawn
        self.tan_fov: float | None = (
            None if self.fov_deg is None else math.tan(math.radians(self.fov_deg))
        )  # tan of the FOV half angle, None: unlimited

    # ----------------------------------------------------------------------------------------
    # mission hooks
    # ----------------------------------------------------------------------------------------
    @classmethod
    def observation_layout(cls) -> ObservationLayout:
        raise NotImplementedError

    def _make_scenario(self) -> Scenario:
        raise NotImplementedError

    def _time_to_go(self) -> float:
        """Time to go T [s] of the mission at the current state."""
        raise NotImplementedError

    def _observe(self) -> NDArray[np.float32]:
        raise NotImplementedError

    def _terminal_cost(self) -> tuple[float, float]:
        """``(J_t, miss_distance)`` on the TRUE state at the end of the episode."""
        raise NotImplementedError

    def _safety_cost(self, d: float) -> float:
        """Safety cost accumulated over the last step of duration d (0 unless overridden)."""
        return 0.0

    def _gimbal_index(self) -> int | None:
        """Index of the point the gimbal camera follows, or ``None`` (then: along V_v)."""
        return 0

    def _los0_direction(self) -> Array:
        """Direction of the los0 camera's fixed boresight: the initial ESTIMATED line of sight
        to the first point (the camera is pointed with what the vehicle knows)."""
        return self._estimates[0]

    def _mission_info(self, info: dict[str, Any], done: bool, diagnostics: bool) -> None:
        """Add mission-specific entries to ``info`` (``diagnostics``: also the per-step ones
        that ``diagnostics`` asks for)."""

    # ----------------------------------------------------------------------------------------
    # gymnasium API
    # ----------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if seed is None and self._noise_at < len(self._noise_buf):
            # the last episode ended early (a reset mid-episode, a time limit): give back the
            # noise drawn for steps it never took, so the stream goes on as if drawn per step
            self.np_random.bit_generator.state = self._noise_state
            self.np_random.standard_normal(self._noise_at)
        super().reset(seed=seed)
        self._scenario = sc = self._make_scenario()
        # the state is kept in Python floats: one filter step is ~250 float operations, far
        # cheaper than the same math as numpy calls on 3x3 arrays (~1 us each)
        self._pos = [0.0, 0.0, 0.0]  # X_v [ft]
        self._vel = [float(v) for v in sc.vehicle_velocity]  # V_v [ft/s]
        self._pts = [[float(v) for v in pt] for pt in sc.points]  # true points [ft]
        n = len(self._pts)
        self._time = 0.0  # t_k [s]
        self._steps = 0
        self._est = [[0.0, 0.0, 0.0] for _ in range(n)]  # X_hat, relative [ft]
        self._cov = [(1.0, 0.0, 0.0, 1.0, 0.0, 1.0)] * n  # P upper triangle [ft^2]
        self._det = [False] * n
        self._meas = [False] * n
        self._img = [[0.0, 0.0] for _ in range(n)]  # last measured image points z
        self._control_cost = 0.0  # J_c
        self._safety_cost_total = 0.0
        self._terminal = 0.0
        self._miss = float("nan")
        self._acc = [0.0, 0.0, 0.0]
        self._noise_buf = []
        self._noise_at = 0
        # estimate errors at first sight, drawn now so that the noise stream that follows
        # does not depend on when a point is first seen
        self._first_sight_noise = self.np_random.standard_normal((n, 3))
        # a point is known from the start (a prior), or once the camera sees it (t = 0 too)
        rel = [[pt[j] - self._pos[j] for j in range(3)] for pt in self._pts]
        for i in np.flatnonzero(self._known_at_start()):
            self._init_point(int(i), rel[i])
        self._los0 = _flat(camera.attitude_from_boresight(self._los0_direction()))
        self._att = self._camera_attitude(None)
        for i in range(n):
            cam = camera.to_camera_components(self._att, rel[i])
            if not self._det[i] and camera.visible_components(*cam, self.min_depth, self.tan_fov):
                self._init_point(i, rel[i])
        self._att = self._camera_attitude(None)
        self._trajectory = [tuple(self._pos)]
        self._estimate_history = [self._inertial_estimates()]
        self._on_reset()
        obs = self._checked_observation()
        info = self._info(done=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _on_reset(self) -> None:
        """Mission-specific state after the common reset."""

    def _known_at_start(self) -> NDArray[np.bool_]:
        """Points with a prior estimate at t = 0 even if not in view (default: none)."""
        return np.zeros(len(self._pts), dtype=bool)

    def _init_point(self, i: int, rel: list[float]) -> None:
        assert self._scenario is not None
        est = initial_estimate(
            self._scenario, np.array(rel), self.p0_std, self._first_sight_noise[i]
        )
        self._est[i] = [float(v) for v in est]
        p0 = self.p0_std**2  # P0 = p0_std^2 I [ft^2]
        self._cov[i] = (p0, 0.0, 0.0, p0, 0.0, p0)
        self._det[i] = True

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._scenario is None:
            raise RuntimeError("call reset() before step()")
        T = self._time_to_go()
        if T <= _TIME_EPS:
            raise RuntimeError("episode has ended: call reset() before step()")
        # 1. action -> acceleration [ft/s^2]
        accel, clipped = self._action_to_accel(action)
        d = self.dt if self.dt < T else T  # the last step may be shorter [s]
        # 2. simulate (eq. 9)
        old_pos, old_vel = self._pos, self._vel
        self._step_start = (old_pos, old_vel, accel)  # for in-step geometry
        self._pos, self._vel = propagate_vehicle_components(old_pos, old_vel, accel, d)
        self._time += d
        self._steps += 1
        # 3. filter
        self._filter(old_vel, accel, d, T)
        if self.render_mode is not None:  # histories are only drawn
            self._trajectory.append(tuple(self._pos))
            self._estimate_history.append(self._inertial_estimates())
        # 4. observe
        obs = self._checked_observation()
        # 5-6. reward terms, terminated
        terminated = self._time_to_go() <= _TIME_EPS
        ax, ay, az = accel
        control = 0.5 * (ax * ax + ay * ay + az * az) * d  # 1/2 a^T B a d (B = I on axes)
        safety = self._safety_cost(d)
        self._control_cost += control
        self._safety_cost_total += safety
        terminal = 0.0
        if terminated:
            terminal, self._miss = self._terminal_cost()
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
        n = len(self.controlled_axes)
        if isinstance(action, np.ndarray) and action.shape == (n,):
            a = action.tolist()
        else:
            try:
                arr = np.asarray(action, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"action must be numbers, got {action!r}") from None
            if arr.size != n:
                raise ValueError(f"action must have shape ({n},), got shape {np.shape(action)}")
            a = arr.reshape(-1).tolist()
        a_max = self.a_max
        if n == 3:
            a0, a1, a2 = a
            if -1.0 <= a0 <= 1.0 and -1.0 <= a1 <= 1.0 and -1.0 <= a2 <= 1.0:  # False for NaN
                return [a_max * a0, a_max * a1, a_max * a2], False
        clipped = False
        accel = [0.0, 0.0, 0.0]
        for axis, v in zip(self.controlled_axes, a, strict=True):
            if not math.isfinite(v):
                raise ValueError(f"action must be finite, got {np.asarray(action)!r}")
            if v > 1.0 or v < -1.0:
                clipped = True
                v = 1.0 if v > 1.0 else -1.0
            accel[axis] = a_max * v  # [ft/s^2]
        return accel, clipped

    def _camera_attitude(self, predicted: list[list[float]] | None) -> tuple[float, ...]:
        """L_c (row-major 9-tuple) at the current time; ``predicted``: predicted estimates."""
        mode = self.camera_mode
        if mode == "inertial":
            return _IDENTITY
        if mode == "los0":
            return self._los0
        if mode == "gimbal":
            idx = self._gimbal_index()
            est = self._est if predicted is None else predicted
            if idx is not None and self._det[idx] and any(est[idx]):
                return _flat(camera.attitude_from_boresight(np.array(est[idx])))
        return _flat(camera.attitude_from_boresight(np.array(self._vel)))

    def _filter(self, old_vel: list[float], accel: list[float], d: float, T: float) -> None:
        """EKF predict for every known point, then measure and update where visible.

        ``T`` is the time to go at the start of the step [s] (sizes the noise blocks).
        """
        pts = self._pts
        if len(pts) == 1:  # (eq. 10); the common case without a comprehension's frame
            predicted = [propagate_relative_components(self._est[0], old_vel, accel, d)]
        else:
            predicted = [propagate_relative_components(e, old_vel, accel, d) for e in self._est]
        att = _IDENTITY if self.camera_mode == "inertial" else self._camera_attitude(predicted)
        self._att = att
        if self.noise:
            noise, k = self._noise_buf, self._noise_at
            if k == len(noise):  # draw the next block
                noise, k = self._draw_noise(T), 0
            self._noise_at = k + 2 * len(pts)
        pos = self._pos
        px, py, pz = pos
        min_depth, tan_fov, sigma = self.min_depth, self.tan_fov, self.sigma
        meas, det, cov, img = self._meas, self._det, self._cov, self._img
        for i, pt in enumerate(pts):
            rel = [pt[0] - px, pt[1] - py, pt[2] - pz]
            cam = rel if att is _IDENTITY else camera.to_camera_components(att, rel)  # (eq. 4)
            depth = cam[0]
            if not camera.visible_components(depth, cam[1], cam[2], min_depth, tan_fov):
                meas[i] = False
                self._est[i] = predicted[i]
                continue
            if self.noise:  # nu ~ N(0, sigma^2/Xc^2 I), true depth (eqs. 5-6)
                z = camera.measure_components(
                    depth, cam[1], cam[2], sigma, noise[k + 2 * i], noise[k + 2 * i + 1]
                )
            else:
                z = camera.measure_components(depth, cam[1], cam[2], sigma)
            img[i] = z
            est = predicted[i]
            meas[i] = False
            if det[i]:
                depth_hat = att[0] * est[0] + att[1] * est[1] + att[2] * est[2]
                if depth_hat > 0.0:  # gated update (eqs. 12-16)
                    est, cov[i] = ekf.update_components(est, cov[i], z, att, sigma)
                    meas[i] = True
                self._est[i] = est
            else:
                self._est[i] = est
                self._init_point(i, rel)

    def _draw_noise(self, T: float) -> list[float]:
        """The next block of image noise: 2 standard normals per point per step, for as many
        steps as surely remain (at least one, at most ``_NOISE_BLOCK``). The numbers are those
        a per-step draw from ``np_random`` would give, in the same order; no more are drawn
        than a full episode uses, and ``reset`` gives back what an episode ended early did not
        use, so the stream continues identically into the next episode."""
        steps = min(max(1, int((T - _TIME_EPS) / self.dt)), _NOISE_BLOCK)
        self._noise_state = self.np_random.bit_generator.state
        self._noise_buf = self.np_random.standard_normal(2 * len(self._pts) * steps).tolist()
        return self._noise_buf

    def _checked_observation(self) -> NDArray[np.float32]:
        values = self._observe()
        # the common case in one pass: everything finite (a NaN fails the comparison) and
        # within BOUND_VELOCITY, the smallest bound of the fields that are not in bounds by
        # construction (flags, boresight)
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
        np.clip(obs, self.observation_space.low, self.observation_space.high, out=obs)
        return obs

    def _inertial_estimates(self) -> list[tuple[float, float, float]]:
        pos = self._pos
        return [(e[0] + pos[0], e[1] + pos[1], e[2] + pos[2]) for e in self._est]

    def _info(self, done: bool) -> dict[str, Any]:
        info: dict[str, Any] = {"time": self._time, "control_cost": self._control_cost}
        diagnostics = done or self.diagnostics
        if diagnostics:
            self._diagnostics(info)
        self._mission_info(info, done, diagnostics)
        if done:
            info["terminal_cost"] = self._terminal
            info["miss_distance"] = self._miss
            info["safety_cost"] = self._safety_cost_total
            info["cost"] = self._terminal + self._control_cost + self._safety_cost_total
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
                     ekf.nees_components((ex, ey, ez), p))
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
    # the state as arrays (for missions' once-per-episode code, rendering and analysis)
    # ----------------------------------------------------------------------------------------
    @property
    def _position(self) -> Array:
        return np.array(self._pos)

    @property
    def _velocity(self) -> Array:
        return np.array(self._vel)

    @property
    def _points(self) -> Array:
        return np.array(self._pts)

    @property
    def _estimates(self) -> Array:
        return np.array(self._est)

    @_estimates.setter
    def _estimates(self, value: Array) -> None:
        self._est = [[float(v) for v in row] for row in np.asarray(value)]

    @property
    def _covs(self) -> Array:
        return unpack_covariance(np.array(self._cov)[:, [0, 3, 5, 1, 2, 4]])

    @property
    def _detected(self) -> NDArray[np.bool_]:
        return np.array(self._det)

    @property
    def _measured(self) -> NDArray[np.bool_]:
        return np.array(self._meas)

    @property
    def _attitude(self) -> Array:
        return np.array(self._att).reshape(3, 3)

    @property
    def _image(self) -> Array:
        return np.array(self._img)

    # ----------------------------------------------------------------------------------------
    # rendering
    # ----------------------------------------------------------------------------------------
    def render_data(self) -> dict[str, Any]:
        """Snapshot of what a frame shows (inertial frame unless noted)."""
        return {
            "mission": self.mission,
            "time": self._time,
            "trajectory": np.array(self._trajectory),  # (K, 3) [ft]
            "estimate_history": np.array(self._estimate_history),  # (K, N, 3) [ft]
            "points": self._points.copy(),  # (N, 3) true [ft]
            "estimates": np.array(self._inertial_estimates()),  # (N, 3) [ft]
            "rel_estimates": self._estimates.copy(),  # (N, 3) [ft]
            "covariances": self._covs.copy(),  # (N, 3, 3) [ft^2]
            "detected": self._detected.copy(),
            "measured": self._measured.copy(),
            "image_points": self._image.copy(),  # (N, 2) last measured z
            "attitude": self._attitude.copy(),  # L_c (3, 3)
            "fov_deg": self.fov_deg,
            "velocity": self._velocity.copy(),
            "waypoint": None if self._scenario is None else self._scenario.waypoint,
            "safety_radius": getattr(self, "d_min", None),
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
