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
from vision_guidance_env.dynamics import propagate_vehicle
from vision_guidance_env.layout import ObservationLayout
from vision_guidance_env.missions import Scenario, initial_estimate

Array = NDArray[np.float64]

_TIME_EPS = 1e-9  # [s] time-to-go below which the episode has ended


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
        if not isinstance(config["noise"], (bool, np.bool_)):
            raise ValueError(f"config 'noise' must be True or False, got {config['noise']!r}")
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

    def _mission_info(self, info: dict[str, Any], done: bool) -> None:
        """Add mission-specific entries to ``info``."""

    # ----------------------------------------------------------------------------------------
    # gymnasium API
    # ----------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        self._scenario = sc = self._make_scenario()
        self._position = np.zeros(3)  # X_v [ft]
        self._velocity = np.array(sc.vehicle_velocity, dtype=float)  # V_v [ft/s]
        self._points = np.array(sc.points, dtype=float)  # true point positions [ft]
        n = len(self._points)
        self._time = 0.0  # t_k [s]
        self._steps = 0
        self._estimates = np.zeros((n, 3))  # X_hat, relative [ft]
        self._covs = np.zeros((n, 3, 3)) + np.eye(3)  # P [ft^2]
        self._detected = np.zeros(n, dtype=bool)
        self._measured = np.zeros(n, dtype=bool)
        self._image = np.zeros((n, 2))  # last measured image points z
        self._control_cost = 0.0  # J_c
        self._safety_cost_total = 0.0
        self._terminal = 0.0
        self._miss = float("nan")
        self._accel = np.zeros(3)
        # estimate errors at first sight, drawn now so that the noise stream that follows
        # does not depend on when a point is first seen
        self._first_sight_noise = self.np_random.standard_normal((n, 3))
        # a point is known from the start (a prior), or once the camera sees it (t = 0 too)
        rel = self._points - self._position
        for i in np.flatnonzero(self._known_at_start()):
            self._init_point(i, rel[i])
        self._los0 = camera.attitude_from_boresight(self._los0_direction())
        self._attitude = self._camera_attitude(None)
        cam = camera.to_camera(self._attitude, rel)
        visible = camera.in_fov(cam, self.fov_deg) & (cam[:, 0] >= self.min_depth)
        for i in np.flatnonzero(visible & ~self._detected):
            self._init_point(i, rel[i])
        self._attitude = self._camera_attitude(None)
        self._trajectory = [self._position.copy()]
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
        return np.zeros(len(self._points), dtype=bool)

    def _init_point(self, i: int, rel: Array) -> None:
        assert self._scenario is not None
        self._estimates[i] = initial_estimate(
            self._scenario, rel, self.p0_std, self._first_sight_noise[i]
        )
        self._covs[i] = self.p0_std**2 * np.eye(3)  # P0 [ft^2]
        self._detected[i] = True

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._scenario is None:
            raise RuntimeError("call reset() before step()")
        if self._time_to_go() <= _TIME_EPS:
            raise RuntimeError("episode has ended: call reset() before step()")
        # 1. action -> acceleration
        accel, clipped = self._action_to_accel(action)
        d = min(self.dt, self._time_to_go())  # the last step may be shorter [s]
        # 2. simulate
        old_velocity = self._velocity
        self._step_start = (self._position, old_velocity, accel)  # for in-step geometry
        self._position, self._velocity = propagate_vehicle(self._position, self._velocity, accel, d)
        self._time += d
        self._steps += 1
        # 3. filter
        self._filter(old_velocity, accel, d)
        self._trajectory.append(self._position.copy())
        self._estimate_history.append(self._inertial_estimates())
        # 4. observe
        obs = self._checked_observation()
        # 5-6. reward terms, terminated
        terminated = bool(self._time_to_go() <= _TIME_EPS)
        control = 0.5 * float(accel @ accel) * d  # 1/2 a^T B a d (B = I on controlled axes)
        safety = self._safety_cost(d)
        self._control_cost += control
        self._safety_cost_total += safety
        terminal = 0.0
        if terminated:
            terminal, self._miss = self._terminal_cost()
            self._terminal = terminal
        reward = -(control + safety + terminal)
        # 7. info
        self._accel = accel
        info = self._info(done=terminated)
        info["action_clipped"] = clipped
        info["reward_terms"] = {"control": -control, "safety": -safety, "terminal": -terminal}
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    # ----------------------------------------------------------------------------------------
    # pieces of the step
    # ----------------------------------------------------------------------------------------
    def _action_to_accel(self, action: Any) -> tuple[Array, bool]:
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be numbers, got {action!r}") from None
        n = len(self.controlled_axes)
        if a.shape != (n,):
            a = a.reshape(-1) if a.size == n else a
            if a.shape != (n,):
                raise ValueError(f"action must have shape ({n},), got shape {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {np.asarray(action)!r}")
        clipped_a = np.clip(a, -1.0, 1.0)
        accel = np.zeros(3)
        accel[list(self.controlled_axes)] = self.a_max * clipped_a  # [ft/s^2]
        return accel, bool(np.any(clipped_a != a))

    def _camera_attitude(self, predicted: Array | None) -> Array:
        """L_c at the current time; ``predicted`` are the predicted relative estimates."""
        mode = self.camera_mode
        if mode == "inertial":
            return np.eye(3)
        if mode == "los0":
            return self._los0
        if mode == "gimbal":
            idx = self._gimbal_index()
            est = self._estimates if predicted is None else predicted
            if idx is not None and self._detected[idx] and np.linalg.norm(est[idx]) > 0.0:
                return camera.attitude_from_boresight(est[idx])
        return camera.attitude_from_boresight(self._velocity)

    def _filter(self, old_velocity: Array, accel: Array, d: float) -> None:
        """EKF predict for every known point, then measure and update where visible."""
        predicted = ekf.predict(self._estimates, old_velocity, accel, d)  # (eq. 10)
        self._attitude = attitude = self._camera_attitude(predicted)
        rel = self._points - self._position
        cam = camera.to_camera(attitude, rel)
        rng = self.np_random if self.noise else None
        z = camera.measure(np.where(cam[:, :1] > 0.0, cam, 1.0), self.sigma, rng)  # (eq. 6)
        visible = camera.in_fov(cam, self.fov_deg) & (cam[:, 0] >= self.min_depth)
        depth_hat = ekf.expected_depth(attitude, predicted)
        update = visible & self._detected & (depth_hat > 0.0)
        new_est, new_cov = predicted, self._covs
        if np.any(update):
            new_est, new_cov = predicted.copy(), self._covs.copy()
            new_est[update], new_cov[update] = ekf.update(  # gated rows only
                predicted[update], self._covs[update], z[update], attitude, self.sigma
            )
        self._estimates, self._covs = new_est, new_cov
        for i in np.flatnonzero(visible & ~self._detected):
            self._init_point(i, rel[i])
        self._measured = update
        self._image = np.where(visible[:, None], z, self._image)

    def _checked_observation(self) -> NDArray[np.float32]:
        if not (np.all(np.isfinite(self._estimates)) and np.all(np.isfinite(self._covs))):
            raise FloatingPointError(
                f"EKF produced a non-finite state at t={self._time:.3f} s: "
                f"estimates={self._estimates!r}, covariances={self._covs!r}"
            )
        if not np.array_equal(self._covs, np.swapaxes(self._covs, -1, -2)):
            raise FloatingPointError(f"EKF covariance lost symmetry at t={self._time:.3f} s")
        obs = self._observe()
        return np.clip(obs, self.observation_space.low, self.observation_space.high, out=obs)

    def _inertial_estimates(self) -> Array:
        return self._estimates + self._position

    def _info(self, done: bool) -> dict[str, Any]:
        rel = self._points - self._position
        err = rel - self._estimates  # estimation error [ft]
        err = np.where(self._detected[:, None], err, np.nan)
        nees = np.full(len(rel), np.nan)
        if np.any(self._detected):
            det = self._detected
            nees[det] = ekf.nees(err[det], self._covs[det])
        info: dict[str, Any] = {
            "time": self._time,
            "estimation_error": err,
            "estimation_error_norm": np.linalg.norm(err, axis=-1),
            "nees": nees,
            "measured": self._measured.copy(),
            "detected": self._detected.copy(),
            "accel": self._accel.copy(),
            "control_cost": self._control_cost,
        }
        self._mission_info(info, done)
        if done:
            info["terminal_cost"] = self._terminal
            info["miss_distance"] = self._miss
            info["safety_cost"] = self._safety_cost_total
            info["cost"] = self._terminal + self._control_cost + self._safety_cost_total
        return info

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
            "estimates": self._inertial_estimates(),  # (N, 3) [ft]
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
