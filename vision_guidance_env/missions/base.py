"""The mission interface: everything that differs between missions, written once.

A mission object (``Rendezvous``, ``ObstacleAvoidance``) owns its configuration keys (defaults
and units), the scenario draws, the time to go, the observation layout and writer, the
terminal and safety costs, the end-of-episode info, the camera rules (the ``los0`` direction,
the point the gimbal follows) and which points are known at the start: the env's rules only.
The single env (Python floats), the batched env (arrays over a batch axis) and the laws'
problems (``policies.problems``) all read it; none of them restates a mission rule.

The rules are written once for floats and for arrays, like the kernels: every component
argument is a Python float (one env) or a numpy array of one common shape (a batch), and
``ops`` is ``ops.FLOAT_OPS`` or ``ops.ARRAY_OPS``. Per-point arguments are sequences
with one entry per point; a point's vector is its ``(x, y, z)`` components and its covariance
its 6 entries in ``layout.COV_INDEX`` order (P11, P22, P33, P12, P13, P23), the one order used
end to end (observation, filter kernels, policies).

Units: ft, s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces as gym_spaces
from numpy.typing import NDArray

from vision_guidance_env import camera
from vision_guidance_env.filters import Filter, filter_model, filter_names
from vision_guidance_env.layout import ObservationLayout
from vision_guidance_env.ops import Ops

Array = NDArray[np.float64]

TIME_EPS = 1e-9
"""Time to go [s] at or below which an episode has ended."""

VECTOR_KEYS = frozenset({"initial_velocity", "target_velocity"})
"""Configuration keys whose value is 3 numbers (each component in the key's range)."""

RANDOM_MIN_DEPTH_FRACTION = 0.25  # initial estimate depth >= 25 % of the true depth


@dataclass(frozen=True)
class Scenario:
    """Initial truth of one episode.

    Attributes:
        vehicle_velocity: V_v(0), shape ``(3,)`` [ft/s]; the vehicle starts at the origin.
        points: true inertial positions of the tracked points (the target, or the obstacles),
            shape ``(P, 3)`` [ft].
        waypoint: X_wp for the obstacle mission, shape ``(3,)`` [ft], else ``None``.
        point_velocities: the points' constant inertial velocities, shape ``(P, 3)``
            [ft/s], or ``None`` for stationary points.
        estimate_rule: how an estimate is initialised when a point is first seen:
            ``"offset"`` X_hat = X + ``estimate_offset``; ``"scale"`` X_hat = scale X (a pure
            range error); ``"gaussian"`` X_hat = X + N(0, P0).
        estimate_offset: the ``"offset"`` rule's error, shape ``(3,)`` [ft].
        estimate_scale: the ``"scale"`` rule's factor.
    """

    vehicle_velocity: Array
    points: Array
    waypoint: Array | None = None
    point_velocities: Array | None = None
    estimate_rule: str = "gaussian"
    estimate_offset: Array | None = None
    estimate_scale: float = 1.0


def initial_estimate(scenario: Scenario, rel_position: Array, p0_std: float, noise: Array) -> Array:
    """Initial estimate of relative positions X when their points are first seen.

    Follows ``scenario.estimate_rule``. The Gaussian rule uses X + p0_std * ``noise`` (a
    standard normal draw made at reset); where that estimate's X depth would be below 25 % of
    the true one (an estimate behind the camera is never updated), the sign of the X error is
    flipped, which keeps the error's size and distribution of directions.

    Args:
        scenario: gives the rule (the same for a batch of envs of one config).
        rel_position: X, shape ``(..., 3)`` [ft].
        p0_std: initial standard deviation [ft].
        noise: standard normal draws, shape ``(..., 3)``.

    Returns:
        X_hat, shape ``(..., 3)`` [ft].
    """
    rel_position = np.asarray(rel_position, dtype=float)
    if scenario.estimate_rule == "offset":
        assert scenario.estimate_offset is not None
        return rel_position + scenario.estimate_offset
    if scenario.estimate_rule == "scale":
        return scenario.estimate_scale * rel_position
    error = p0_std * np.array(noise, dtype=float)
    depth = rel_position[..., 0]
    flip = depth + error[..., 0] < RANDOM_MIN_DEPTH_FRACTION * depth
    error[..., 0] = np.where(flip, np.abs(error[..., 0]), error[..., 0])
    return rel_position + error


# --------------------------------------------------------------------------------------------
# configuration checks
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Range:
    """The valid range ``[low, high]`` of a numeric configuration key (of each component,
    for a vector key), in the key's unit.

    The bounds are where the numerics hold: inside them the filter's covariance stays
    positive definite, every cost stays finite and the observation stays within its space
    (``benchmarks/fuzz.py`` draws configurations from these ranges and checks exactly that).
    """

    low: float
    high: float
    unit: str = "-"

    def __str__(self) -> str:
        return f"[{self.low:g}, {self.high:g}]"

    def check(self, key: str, value: Any, what: str = "config ") -> float:
        """``value`` as a float in the range.

        Raises:
            ValueError: naming ``key`` (after ``what``), the value and the range.
        """
        name = f"{what}{key!r}" if what else key
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f"{name} must be a number in {self}, got {value!r}")
        try:
            number = float(value)
        except OverflowError:  # an int beyond the float range
            number = math.inf if value > 0 else -math.inf
        if not (self.low <= number <= self.high):  # also refuses NaN
            unit = "" if self.unit == "-" else f" [{self.unit}]"
            raise ValueError(f"{name} must be in {self}{unit} (its valid range), got {value!r}")
        return number


def check_vector(key: str, value: Any, valid: Range) -> Array:
    """``value`` as 3 floats, each in ``valid``; raises ``ValueError`` naming ``key``, the
    value and the range otherwise."""
    arr: Array | None
    try:
        raw = np.asarray(value)
        arr = np.asarray(value, dtype=float) if raw.dtype.kind in "iuf" else None
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is None or arr.shape != (3,) or not np.all((arr >= valid.low) & (arr <= valid.high)):
        raise ValueError(
            f"config {key!r} must be 3 numbers, each in {valid} [{valid.unit}], got {value!r}"
        )
    return arr


COMMON_RANGES: dict[str, Range] = {
    "dt": Range(1e-3, 1.0, "s"),
    "sigma": Range(1e-4, 100.0),
    "fov_deg": Range(0.1, 89.9, "deg"),
    "min_depth": Range(1e-3, 1e3, "ft"),
    "initial_velocity": Range(-1e3, 1e3, "ft/s"),
    "a_max": Range(1e-3, 1e6, "ft/s^2"),
    "sx": Range(1e-6, 1e6),
    "sv": Range(0.0, 1e6),
    "p0_std": Range(1e-3, 1e3, "ft"),
}
"""Valid ranges of the numeric keys of every mission (``Mission.config_ranges``)."""

MAX_CONDITION = 1e11
"""Largest (p0_std / sigma)^2 x steps of an episode, the order of the condition number the
filter's covariance reaches (the prior's variance p0_std^2 along an unobserved depth against
sigma^2 / steps across the line of sight). What holds per filter (position covariance):

- ``"idp"``, ``"iekf"``, ``"bank"`` (and the moving target's ``"iekf"``, ``"idp"``): at most
  1e11 by construction (``filters.condition_floor``, a floor on the smallest eigenvalue
  relative to the trace; without it the fuzz found 3.3e12 and 1.9e15).
- the paper's ``"ekf"`` (not floored: its equations stay the paper's): in exact arithmetic
  P_k^-1 = P_0^-1 + sum_j M_j^T M_j / sigma^2 with ||M_j||^2 = 1 + |h_j|^2 (eq. 15; h_j the
  image point predicted at the estimate), so cond(P_k) <= 1 + (p0_std / sigma)^2 x
  sum_j (1 + |h_j|^2) <= 1 + 1e11 (1 + tan^2 theta), theta the largest angle between the
  boresight and an estimate at its update: 1e11 only for estimates near the boresight (the
  fuzz found 2.4e11 at a field of view of 89.9 deg). The moving target's prediction (Phi P
  Phi^T + Q) has no such bound (measured up to 1.1e10).

Past 1e11 nothing breaks: the U D U^T update keeps every covariance positive definite, the
published one stays positive definite after the float32 cast (``ekf.observed_covariance``),
and the NEES's relative error is a few u cond(P) (``ekf.nees_components``)."""

MIN_CAMERA_SPEED = 1e-3
"""Smallest |V_v(0)| [ft/s] with ``camera="velocity"`` (the boresight is along V_v)."""


COMMON_CONFIG: dict[str, Any] = {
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
    "filter": "ekf",  # the points' filter: the paper's "ekf", or "idp" / "iekf" / "bank"
}
"""Configuration keys of every mission, with their defaults (units in the comments)."""


class Mission:
    """One mission: its configuration and every rule that differs between missions.

    Construct with the env's configuration keywords (``default_config()`` lists them);
    construction validates them, and the attributes hold the static parameters a policy may
    read (``dt``, ``sigma``, ``camera_mode``, ``tan_fov``, ``min_depth``, ``a_max``, ``sx``,
    ``sv``, ``p0_std`` and the mission's own).

    Subclasses set the class attributes and override the rules; see ``Rendezvous`` and
    ``ObstacleAvoidance``.
    """

    name: ClassVar[str] = ""
    """Short name, e.g. ``"rendezvous"`` (labels, file names)."""
    n_points: ClassVar[int] = 1
    """Number of tracked points (each with its own EKF)."""
    point_names: ClassVar[tuple[str, ...]] = ("point",)
    """Label of each point (figures, rendering)."""
    controlled_axes: ClassVar[tuple[int, ...]] = (0, 1, 2)
    """Inertial axes the action controls."""
    layout: ClassVar[ObservationLayout]
    """The observation layout."""
    known_at_start: ClassVar[bool] = False
    """Whether every point has a prior estimate at t = 0 (else: from its first sight)."""
    has_waypoint: ClassVar[bool] = False
    """Whether the scenario has a waypoint (the env then keeps X_wp)."""
    avoids_points: ClassVar[bool] = False
    """Whether the env tracks the closest approach to each point (safety cost, violations)."""
    moving_points: ClassVar[bool] = False
    """Whether the points move (the scenario's ``point_velocities``; the batched env then
    moves them every step)."""
    filter_states: ClassVar[int] = 3
    """The state size of a point's filter (3: its relative position X; 6: [X; V], a moving
    point): the ``filters.FILTERS`` models the ``filter`` key chooses from."""
    repeating_times: ClassVar[bool] = False
    """Whether the laws' times to go repeat from step to step (t_f - k d): a policy may then
    memoise terms of the times."""
    safety_radius: float | None = None
    """Separation to keep from each point [ft] (drawn around the points), or ``None``."""

    def __init__(self, **config: Any) -> None:
        self.config = self._validate(config)
        c = self.config
        self.dt: float = c["dt"]
        self.sigma: float = c["sigma"]
        self.camera_mode: str = c["camera"]
        self.fov_deg: float | None = c["fov_deg"]
        self.tan_fov: float | None = (
            None if self.fov_deg is None else math.tan(math.radians(self.fov_deg))
        )  # tan of the FOV half angle, None: unlimited
        self.noise: bool = bool(c["noise"])
        self.diagnostics: bool = bool(c["diagnostics"])
        self.min_depth: float = c["min_depth"]  # [ft]
        self.a_max: float = c["a_max"]  # [ft/s^2]
        self.sx: float = c["sx"]
        self.sv: float = c["sv"]
        self.p0_std: float = c["p0_std"]  # [ft]
        self.axis_mask = np.zeros(3)
        self.axis_mask[list(self.controlled_axes)] = 1.0
        self.mask3 = tuple(float(m) for m in self.axis_mask)
        self.filter: Filter = self.make_filter()
        """The EKF model run for every point (its state size and kernels)."""

    @property
    def filter_q(self) -> float:
        """The filter's white acceleration density of the points [ft^2/s^3] (0: none)."""
        return float(self.filter.q)

    @classmethod
    def filter_names(cls) -> tuple[str, ...]:
        """The ``filter`` values of the mission: the registered filters of its points'
        ``filter_states`` (``filters.FILTERS``)."""
        return filter_names(cls.filter_states)

    def make_filter(self) -> Filter:
        """The filter model of the points (``filter`` config key): the paper's 3-state
        position EKF by default, or another of ``filters.FILTERS``."""
        return filter_model(self.config["filter"], self.filter_states)()

    def spaces(self) -> tuple[gym_spaces.Box[np.float32], gym_spaces.Box[np.float32]]:
        """``(observation space, action space)`` of one env: the layout's bounds (float32)
        and ``Box(-1, 1)`` on the controlled axes (units of ``a_max``)."""
        low, high = self.layout.bounds()
        n = len(self.controlled_axes)
        return (
            gym_spaces.Box(low, high, dtype=np.float32),
            gym_spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32),
        )

    # ----------------------------------------------------------------------------------------
    # configuration
    # ----------------------------------------------------------------------------------------
    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Every configuration key with its default (units in ``COMMON_CONFIG``'s comments and
        the mission's ``mission_config``)."""
        return {**COMMON_CONFIG, **cls.mission_config()}

    @classmethod
    def mission_config(cls) -> dict[str, Any]:
        """The mission's own keys and its overrides of ``COMMON_CONFIG``."""
        return {}

    @classmethod
    def config_ranges(cls) -> dict[str, Range]:
        """The valid range of every numeric key (of each component of a vector key)."""
        return {**COMMON_RANGES, **cls.mission_ranges()}

    @classmethod
    def mission_ranges(cls) -> dict[str, Range]:
        """The valid ranges of the mission's own numeric keys."""
        return {}

    def _validate(self, user: dict[str, Any]) -> dict[str, Any]:
        config = self.default_config()
        unknown = sorted(set(user) - set(config))
        if unknown:
            given = {k: user[k] for k in unknown}
            raise ValueError(
                f"unknown config key(s) {unknown} for the {self.name} mission (given {given}); "
                f"allowed: {sorted(config)}"
            )
        config.update(user)
        ranges = self.config_ranges()
        for key, valid in ranges.items():
            if key in VECTOR_KEYS or (key == "fov_deg" and config[key] is None):
                continue
            config[key] = valid.check(key, config[key])
        filters = self.filter_names()
        if not isinstance(config["filter"], str) or config["filter"] not in filters:
            raise ValueError(
                f"config 'filter' must be one of {list(filters)} for the {self.name} mission, "
                f"got {config['filter']!r}"
            )
        if not isinstance(config["camera"], str) or config["camera"] not in camera.CAMERA_MODES:
            raise ValueError(
                f"config 'camera' must be one of {list(camera.CAMERA_MODES)}, "
                f"got {config['camera']!r}"
            )
        for key in ("noise", "diagnostics"):
            if not isinstance(config[key], (bool, np.bool_)):
                raise ValueError(f"config {key!r} must be True or False, got {config[key]!r}")
        if not isinstance(config["scenario"], str) or config["scenario"] not in (
            "paper",
            "random",
        ):
            raise ValueError(
                f"config 'scenario' must be 'paper' or 'random', got {config['scenario']!r}"
            )
        if config["initial_velocity"] is not None:
            config["initial_velocity"] = check_vector(
                "initial_velocity", config["initial_velocity"], ranges["initial_velocity"]
            )
            speed = float(np.linalg.norm(self.start_velocity(config)))
            if config["camera"] == "velocity" and not speed >= MIN_CAMERA_SPEED:
                raise ValueError(
                    f"config 'initial_velocity' must have a norm >= {MIN_CAMERA_SPEED:g} ft/s "
                    f"with camera='velocity' (the boresight is along V_v), got "
                    f"{config['initial_velocity'].tolist()!r}"
                )
        self.validate_mission(config)
        steps = math.ceil(self.episode_duration(config) / config["dt"] - 1e-9)
        condition = (config["p0_std"] / config["sigma"]) ** 2 * steps
        if not condition <= MAX_CONDITION:
            largest = config["sigma"] * math.sqrt(MAX_CONDITION / steps)
            raise ValueError(
                f"config 'p0_std' = {config['p0_std']!r} ft is too large for sigma = "
                f"{config['sigma']!r} over {steps} steps: (p0_std / sigma)^2 x steps must be "
                f"<= {MAX_CONDITION:g} (the filter's covariance would reach that condition "
                f"number), got {condition:.3g}; p0_std <= {largest:.3g} ft here"
            )
        return config

    def validate_mission(self, config: dict[str, Any]) -> None:
        """Check (and normalise in place) the mission's own keys of ``config``."""

    @classmethod
    def start_velocity(cls, config: dict[str, Any]) -> Array:
        """V_v(0) [ft/s] that ``config``'s ``initial_velocity`` gives (the mission may
        override components of it)."""
        return np.asarray(config["initial_velocity"], dtype=float)

    @classmethod
    def episode_duration(cls, config: dict[str, Any]) -> float:
        """The longest episode of ``config`` [s]."""
        raise NotImplementedError

    # ----------------------------------------------------------------------------------------
    # scenario (one env at a time: the batched env draws env by env, in the single env's order)
    # ----------------------------------------------------------------------------------------
    def draw_scenario(self, rng: np.random.Generator) -> Scenario:
        """The initial truth of one episode, drawn from ``rng`` (paper or random scenario)."""
        raise NotImplementedError

    # ----------------------------------------------------------------------------------------
    # rules on floats or arrays
    # ----------------------------------------------------------------------------------------
    def time_to_go(self, t: Any, position: Sequence, waypoint: Sequence | None) -> Any:
        """Time to go T [s] at time ``t`` [s], vehicle position X_v [ft], waypoint [ft]."""
        raise NotImplementedError

    def los0_direction(
        self, estimates: Sequence, position: Sequence, waypoint: Sequence | None
    ) -> tuple:
        """Boresight of the ``los0`` camera, fixed at t = 0: (x, y, z) of a direction [ft]."""
        raise NotImplementedError

    def gimbal_target(
        self, estimates: Sequence, detected: Sequence, candidates: Sequence, ops: Ops
    ) -> tuple[tuple, Any]:
        """The point the gimbal camera follows, chosen by the current ``estimates`` and
        ``detected`` flags: ``(candidates[chosen][:3], ok)``; ``ok`` False where there is
        none (the camera then looks along V_v). ``candidates`` are per-point states (e.g. the
        predicted estimates; their first 3 entries are the relative position)."""
        return tuple(candidates[0][:3]), detected[0]

    def observe(
        self,
        estimates: Sequence,
        covariances: Sequence,
        detected: Sequence,
        measured: Sequence,
        position: Sequence,
        velocity: Sequence,
        waypoint: Sequence | None,
        T: Any,
        boresight: Sequence,
        ops: Ops,
    ) -> list:
        """The observation's entries in layout order (floats or arrays; bools for flags),
        before the clip to the layout's bounds."""
        raise NotImplementedError

    def terminal_cost(
        self, position: Sequence, velocity: Sequence, points: Sequence, waypoint: Sequence | None,
        ops: Ops, point_velocities: Sequence | None = None,
    ) -> tuple[Any, Any]:  # fmt: skip
        """``(J_t, miss_distance [ft])`` on the TRUE state at the end of the episode
        (``point_velocities``: the points' [ft/s], ``None`` when they are stationary)."""
        raise NotImplementedError

    def control_cost(self, accel: Sequence, d: Any) -> Any:
        """The control cost of a step, 1/2 a^T B a d (eq. 7; B = I on the controlled axes, the
        others' a = 0), from a_v's 3 components (floats, or ``(B,)`` arrays) [ft/s^2] and the
        step ``d`` [s]."""
        ax, ay, az = accel
        return 0.5 * (ax * ax + ay * ay + az * az) * d

    def safety_cost(
        self, start: Sequence, velocity: Sequence, accel: Sequence, d: Any, position: Sequence,
        points: Sequence, min_d2: Sequence, ops: Ops,
    ) -> tuple[Any, list]:  # fmt: skip
        """``(cost of the step, updated squared closest approaches [ft^2])`` of a step of
        ``d`` [s] from ``start`` with ``velocity`` and ``accel`` to ``position``; the base
        mission has none."""
        return 0.0, list(min_d2)

    def end_info(
        self, min_d2: NDArray[np.float64], estimates: Array | None = None,
        velocity: Array | None = None, point_velocities: Array | None = None,
    ) -> dict[str, Any]:  # fmt: skip
        """End-of-episode info entries of the mission (numpy; one env or a batch) from the
        squared closest approaches ``(..., P)`` [ft^2] (all inf unless ``avoids_points``),
        the filter states ``(..., P, S)``, V_v ``(..., 3)`` [ft/s] and the points' velocities
        ``(..., P, 3)`` [ft/s] (``None`` for stationary points)."""
        return {}

    def step_info(self, position: Sequence, points: Sequence) -> dict[str, Any]:
        """Per-step truth diagnostics of the mission from X_v (3 floats) and the points (P
        triples) [ft] (single env, with ``diagnostics``)."""
        return {}

    # ----------------------------------------------------------------------------------------
    # the steps (the env's rule; the laws predict with it)
    # ----------------------------------------------------------------------------------------
    def step_length(self, T: Any) -> Any:
        """The env's next step d = min(dt, T) [s] from the time to go ``T`` [s], 0 past the
        end (T <= 0; NaN for NaN): a float for a float, an array for a batch's ``(B,)``. The
        last step of an episode is the shorter one."""
        dt = self.dt
        if isinstance(T, (float, np.floating)):  # a NaN stays NaN, as in the array form
            return dt if dt < T else (T if T > 0.0 or T != T else 0.0)
        return np.minimum(dt, np.maximum(T, 0.0))

    def step_durations(self, T: float) -> list[float]:
        """The steps d_k [s] the env takes from a time to go ``T`` [s] to the episode's end:
        d = min(dt, T) while T > ``TIME_EPS`` (the env's rule and arithmetic, for a time to go
        that falls by d each step)."""
        durations = []
        t = 0.0
        while T - t > TIME_EPS:
            d = self.step_length(T - t)
            durations.append(d)
            t += d
        return durations

    def __repr__(self) -> str:
        return f"{type(self).__name__}(camera={self.camera_mode!r}, dt={self.dt})"
