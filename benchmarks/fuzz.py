"""Fuzz the envs over random valid configurations: ``python benchmarks/fuzz.py --steps N``.

Draws configurations of every registered mission from the documented valid ranges
(``Mission.config_ranges``: each numeric key log-uniform over its range, often at an end of
it; every camera mode, a field of view or none, noise on and off, both scenarios, an initial
velocity or the scenario's), runs them in the single env and in the native batched env with
random, saturated or out-of-range actions or those of a policy (``ACTION_KINDS``: EO, OSA, perp,
msa, msa_net, eo-cc, a shipped agent; a policy that does not plan on a config runs random
actions instead, counted as such), and checks at every step:

- no exception;
- the observation is finite and in the observation space;
- every seen point's covariance (symmetric by construction: its distinct entries are stored)
  is positive definite, a Cholesky factor exists, in the filter's state and in the
  observation (float32, after ``observed_covariance``), and in the reset observations too;
  with ``v0_std = 0`` (a known target velocity) the position block only;
- the pivots of the stored covariance's U D U^T factorisation (in the update's state order)
  stay above twice the update's floor (``ekf.PIVOT_FLOOR``): the floor never acts (except,
  by design, on the velocity states with ``v0_std = 0``, which are not checked);
- at each episode's end, the return (sum of rewards) equals -J (``info["cost"]``) to 1e-9
  relative;
- every NEES in ``info`` (each step with ``diagnostics``, else at an episode's end) equals
  e^T P^-1 e of ``truth()`` computed in extended precision (``np.longdouble``, a 64-bit
  mantissa on x86-64) to 1e-12 cond(P) relative;
- the alternative filters' position covariance stays within ``filters.CONDITION_BOUND``
  (1e11, to the eigenvalues' rounding; the paper's EKF is not floored: its bound is in
  ``missions.base.MAX_CONDITION``);
- in a batch, env 0 equals a single env run on the same seed and actions, bit for bit
  (observations and NEES), through its first episode;
- no warning at all.

Every ``filter`` of each mission is drawn (``Mission.filter_names``).

Prints one summary line (and the first failures, each with its env id, config and seed, to
reproduce it); exits 1 if anything failed. ``--refused`` prints instead the table of hostile
inputs and the error each gets. ``--record PATH`` also writes the summary's counts (or that
table) as JSON (``train.bench_tables``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import vision_guidance_env
from train.bench_tables import Recorder, Table
from vision_guidance_env import camera
from vision_guidance_env.filters import CONDITION_BOUND, ekf
from vision_guidance_env.layout import unpack_covariance
from vision_guidance_env.missions.base import MAX_CONDITION
from vision_guidance_env.missions.moving_target import MIN_V0_STD

MAX_EPISODE_STEPS = 500
"""Episodes are drawn no longer than this (t_f, u and dt together), so that most end."""

STEPS_PER_CONFIG = 600
"""Steps run in one configuration before the next is drawn."""

CHECKS = (
    "exception",
    "non-finite observation",
    "observation outside its space",
    "non-PD state covariance",
    "non-PD observed covariance",
    "pivot floor",
    "return != -J",
    "NEES off",
    "condition bound",
    "batched != single",
    "warning",
)

NEES_TOLERANCE = 1e-12
"""The NEES's relative error allowed, times cond(P)."""


@dataclass
class Tally:
    """Counts of the checks that failed, and the first failures in detail."""

    steps: int = 0
    configs: int = 0
    episodes: int = 0
    counts: Counter[str] = field(default_factory=Counter)
    first: list[str] = field(default_factory=list)
    nees_checked: int = 0
    """Steps whose NEES was checked."""
    kinds: Counter[str] = field(default_factory=Counter)
    """Configs run per action kind (``ACTION_KINDS``)."""
    worst_nees: float = 0.0
    """Largest NEES error, relative and divided by cond(P)."""

    def fail(self, check: str, where: str) -> None:
        self.counts[check] += 1
        if len(self.first) < 10:
            self.first.append(f"{check}: {where}")

    def summary(self) -> str:
        parts = ", ".join(f"{self.counts[c]} {c}" for c in CHECKS)
        return (
            f"fuzz: {self.steps} steps in {self.configs} configs, {self.episodes} episodes "
            f"ended: {parts} (NEES checked on {self.nees_checked} steps, largest error "
            f"{self.worst_nees:.2g} cond(P) relative)"
        )


def _draw_number(rng: np.random.Generator, low: float, high: float) -> float:
    """Log-uniform over [low, high] (over [high * 1e-6, high] and 0 for a range from 0), with
    a fifth of the draws at an end."""
    u = rng.random()
    if u < 0.1:
        return low
    if u < 0.2:
        return high
    lo = low if low > 0.0 else high * 1e-6
    value = float(math.exp(rng.uniform(math.log(lo), math.log(high))))
    return min(max(value, low), high)


def random_config(
    env_id: str, rng: np.random.Generator, max_episode_steps: int = MAX_EPISODE_STEPS
) -> dict[str, Any]:
    """A random valid configuration of ``env_id`` (see the module docstring), its episodes
    at most ``max_episode_steps`` long."""
    mission = vision_guidance_env.mission_class(env_id)
    defaults = mission.default_config()
    ranges = mission.config_ranges()
    config: dict[str, Any] = {}
    for key, valid in ranges.items():
        if key in ("initial_velocity", "target_velocity", "fov_deg"):
            continue
        config[key] = _draw_number(rng, valid.low, valid.high)
    # episodes of at most MAX_EPISODE_STEPS steps
    dt = config["dt"]
    if "t_f" in config:
        config["t_f"] = min(max(config["t_f"], dt), dt * max_episode_steps, ranges["t_f"].high)
    if "u" in config:  # the episode lasts X_wp,x / u = 100 / u [s]
        config["u"] = max(config["u"], 100.0 / (dt * max_episode_steps))
    # the prior within the filter's condition bound (often at it)
    steps = math.ceil(mission.episode_duration(config) / dt - 1e-9)
    largest = config["sigma"] * math.sqrt(MAX_CONDITION / steps)
    config["p0_std"] = min(config["p0_std"], largest * (1.0 - 1e-12))
    config["camera"] = str(rng.choice(camera.CAMERA_MODES))
    config["fov_deg"] = None if rng.random() < 0.4 else _draw_number(rng, 0.1, 89.9)
    config["noise"] = bool(rng.random() < 0.8)
    config["scenario"] = "paper" if rng.random() < 0.3 else "random"
    if rng.random() < 0.3:
        valid = ranges["initial_velocity"]
        v = rng.normal(0.0, 1.0, 3) * _draw_number(rng, 1e-3, valid.high)
        config["initial_velocity"] = np.clip(v, valid.low, valid.high).tolist()
        if config["camera"] == "velocity" and np.linalg.norm(v) < 1e-2:
            config["initial_velocity"] = [10.0, 0.0, 0.0]
    if "target_velocity" in defaults and rng.random() < 0.5:
        valid = ranges["target_velocity"]
        config["target_velocity"] = rng.uniform(valid.low, valid.high, 3).tolist()
    config["diagnostics"] = bool(rng.random() < 0.2)
    if 0.0 < config.get("v0_std", 0.0) < MIN_V0_STD:  # v0_std is 0 or at least MIN_V0_STD
        config["v0_std"] = MIN_V0_STD
    config["filter"] = str(rng.choice(mission.filter_names()))
    if config["filter"] == "idp" and "process_noise" in config:  # idp's V_t is constant
        config["process_noise"] = 0.0
    return config


def nees_reference(error: np.ndarray, P: np.ndarray) -> float:
    """e^T P^-1 e in extended precision (``np.longdouble``): an LDL^T elimination of the 3 x 3
    P, its rounding a relative 5e-20 cond(P) on x86-64 (an independent check of
    ``ekf.nees_components``, which works in float64 on U D U^T factors)."""
    L = np.longdouble
    A = [[L(float(P[i, j])) for j in range(3)] for i in range(3)]
    y = [L(float(v)) for v in error]
    total = L(0.0)
    for k in range(3):  # eliminate state k: its pivot, the update of the rest
        piv = A[k][k]
        total += y[k] * y[k] / piv
        for i in range(k + 1, 3):
            m = A[i][k] / piv
            y[i] -= m * y[k]
            for j in range(k + 1, 3):
                A[i][j] -= m * A[k][j]
    return float(total)


def _pd(matrix: np.ndarray) -> bool:
    if not np.array_equal(matrix, matrix.T):
        return False
    try:
        np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        return False
    return True


FACTOR_ORDER = {3: [0, 1, 2], 6: [3, 4, 5, 0, 1, 2]}
"""The state order of the update's factorisation (the 6-state filter: velocity first)."""


def _pivots_ok(P: np.ndarray) -> bool:
    """The pivots of P's U D U^T factorisation (in the update's state order) above the floor."""
    order = FACTOR_ORDER[P.shape[0]]
    P = P[np.ix_(order, order)]
    n = P.shape[0]
    d = np.zeros(n)
    U = np.eye(n)
    for j in range(n - 1, -1, -1):
        d[j] = P[j, j] - np.sum(d[j + 1 :] * U[j, j + 1 :] ** 2)
        if not d[j] > 2.0 * ekf.PIVOT_FLOOR * P[j, j]:
            return False
        for i in range(j):
            U[i, j] = (P[i, j] - np.sum(d[j + 1 :] * U[i, j + 1 :] * U[j, j + 1 :])) / d[j]
    return True


class Checker:
    """The per-step checks of one env (single, or env ``i`` of a batch)."""

    def __init__(self, env_id: str, config: dict[str, Any], layout: Any, space: Any) -> None:
        self.env_id, self.config, self.layout, self.space = env_id, config, layout, space
        self.cov_fields = [k for k in layout.slices if k.endswith("covariance")]
        self.velocity_known = config.get("v0_std", 1.0) == 0.0
        self.floored = config.get("filter", "ekf") != "ekf"  # filters.condition_floor

    def observation(self, tally: Tally, obs: np.ndarray, where: str) -> None:
        if not np.all(np.isfinite(obs)):
            tally.fail("non-finite observation", where)
            return
        if not self.space.contains(obs.astype(np.float32)):
            tally.fail("observation outside its space", where)
        for key in self.cov_fields:
            entries = obs[self.layout.slices[key]]
            if not entries.any():  # a point not seen yet
                continue
            P = unpack_covariance(entries.astype(np.float64))
            if self.velocity_known:
                P = P[:3, :3]
            if not _pd(P):
                tally.fail("non-PD observed covariance", f"{where} {key}")

    def state(self, tally: Tally, truth: Any, where: str) -> None:
        for P, seen in zip(truth.covariances, truth.detected, strict=True):
            if not seen:
                continue
            block = P[:3, :3] if self.velocity_known else P
            if not _pd(block):
                tally.fail("non-PD state covariance", where)
            elif not self.velocity_known and not _pivots_ok(P):  # (v0_std = 0: by design)
                tally.fail("pivot floor", where)
            if self.floored:
                ev = np.linalg.eigvalsh(P[:3, :3])
                if not (ev[0] > 0.0 and ev[-1] <= CONDITION_BOUND * (1.0 + 1e-4) * ev[0]):
                    tally.fail("condition bound", f"{where}: eigenvalues {ev.tolist()}")

    def nees(self, tally: Tally, values: Any, truth: Any, where: str) -> None:
        """The NEES of ``info`` (one per point, NaN: unseen) against ``nees_reference``."""
        tally.nees_checked += 1
        for i, value in enumerate(np.asarray(values, dtype=float)):
            if not truth.detected[i]:
                if not np.isnan(value):
                    tally.fail("NEES off", f"{where}: point {i} unseen, NEES {value!r}")
                continue
            e = truth.points[i] - truth.position - truth.estimates[i][:3]
            P = truth.covariances[i][:3, :3]
            ref = nees_reference(e, P)
            ev = np.linalg.eigvalsh(P)
            cond = ev[-1] / ev[0]
            tally.worst_nees = max(tally.worst_nees, abs(value - ref) / (cond * ref or 1.0))
            if not (value >= 0.0 and abs(value - ref) <= NEES_TOLERANCE * cond * ref):
                tally.fail("NEES off", f"{where}: point {i} NEES {value!r}, reference {ref!r}")


def _actions(
    kind: str, rng: np.random.Generator, obs: np.ndarray, shape: tuple, policy: Any
) -> np.ndarray:
    if kind == "random":
        return rng.uniform(-1.0, 1.0, shape).astype(np.float32)
    if kind == "saturated":
        return rng.choice([-1.0, 1.0], shape).astype(np.float32)
    if kind == "out of range":  # clipped by the env
        return rng.uniform(-5.0, 5.0, shape).astype(np.float32)
    return np.asarray(policy.predict(obs)[0])


ACTION_KINDS = (
    "random", "saturated", "out of range", "eo", "osa", "perp", "msa", "msa_net", "eo-cc",
    "agent",
)  # fmt: skip
"""How a config's actions are chosen: drawn, or a policy's: the paper's laws, an information
law, the multi-step law and its network, the chance-constrained cone, a shipped agent."""

AGENT = "ppo:agents/{mission}/ppo-plain_seed0"
"""The shipped agent a config of ``kind = "agent"`` runs (of the config's mission)."""


def _policy(kind: str, env_id: str, env: Any, tally: Tally) -> tuple[str, Any]:
    """The policy of action kind ``kind`` on ``env`` (``None`` for drawn actions) and the kind
    that runs: a law that does not plan on this mission or config (a ``ValueError``) falls back
    to random actions, counted as such."""
    from train.evaluate import load_policy

    if kind in ("random", "saturated", "out of range"):
        policy = None
    else:
        spec = AGENT.format(mission=env_id.split("/")[-1]) if kind == "agent" else kind
        try:
            policy = load_policy(spec, env)
        except ValueError:
            kind, policy = "random", None
    tally.kinds[kind] += 1
    return kind, policy


def run_single(env_id: str, config: dict, seed: int, steps: int, tally: Tally) -> None:
    where = f"{env_id} single seed={seed} config={config}"
    rng = np.random.default_rng(seed)
    kind = str(rng.choice(ACTION_KINDS))
    try:
        env = gym.make(env_id, **config)
        base = env.unwrapped
        kind, policy = _policy(kind, env_id, env, tally)
        check = Checker(env_id, config, base.layout, env.observation_space)
        obs, _ = env.reset(seed=seed)
        check.observation(tally, obs, where + " at reset")
        ret = 0.0
        for _ in range(steps):
            action = _actions(kind, rng, obs, env.action_space.shape, policy)
            obs, reward, terminated, truncated, info = env.step(action)
            tally.steps += 1
            ret += float(reward)
            check.observation(tally, obs, where)
            truth = base.truth()
            check.state(tally, truth, where)
            if "nees" in info:
                check.nees(tally, info["nees"], truth, where)
            if terminated or truncated:
                tally.episodes += 1
                if not math.isclose(ret, -info["cost"], rel_tol=1e-9, abs_tol=1e-12):
                    tally.fail("return != -J", f"{where}: {ret!r} vs J={info['cost']!r}")
                ret = 0.0
                obs, _ = env.reset()
                check.observation(tally, obs, where + " at reset")
    except Exception as exc:  # noqa: BLE001 - counting every exception is the point
        tally.fail("exception", f"{where}: {type(exc).__name__}: {exc}")


def run_batched(env_id: str, config: dict, seed: int, steps: int, tally: Tally) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    where = f"{env_id} batched N={n} seed={seed} config={config}"
    kind = str(rng.choice(ACTION_KINDS))
    try:
        vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **config)
        base = vec.unwrapped
        kind, policy = _policy(kind, env_id, vec, tally)
        check = Checker(env_id, config, base.layout, base.single_observation_space)
        obs, _ = vec.reset(seed=seed)
        shadow: Any = gym.make(env_id, **config)  # env 0's episode in the single env
        shadow_obs, _ = shadow.reset(seed=seed)
        if not np.array_equal(shadow_obs, obs[0]):
            tally.fail("batched != single", f"{where} at reset")
        for i in range(n):
            check.observation(tally, obs[i], f"{where} env {i} at reset")
        ret = np.zeros(n)
        starting = np.zeros(n, dtype=bool)  # NextStep autoreset: the step after a done resets
        for _ in range(max(1, steps // n)):
            action = _actions(kind, rng, obs, vec.action_space.shape, policy)
            obs, reward, terminated, truncated, info = vec.step(action)
            tally.steps += n
            ret = np.where(starting, 0.0, ret + reward)
            for i in range(n):
                check.observation(tally, obs[i], f"{where} env {i}")
                truth = base.truth(i)
                check.state(tally, truth, f"{where} env {i}")
                if "nees" in info and info["_nees"][i]:
                    check.nees(tally, info["nees"][i], truth, f"{where} env {i}")
            if shadow is not None:
                s_obs, _, s_term, s_trunc, s_info = shadow.step(np.asarray(action)[0])
                same = np.array_equal(s_obs, obs[0])
                if "nees" in info and info["_nees"][0]:
                    same &= np.array_equal(s_info["nees"], info["nees"][0], equal_nan=True)
                if not same:
                    tally.fail("batched != single", f"{where} env 0")
                if s_term or s_trunc:
                    shadow = None
            done = terminated | truncated
            for i in np.flatnonzero(done):
                tally.episodes += 1
                cost = float(info["cost"][i])
                if not math.isclose(ret[i], -cost, rel_tol=1e-9, abs_tol=1e-12):
                    tally.fail("return != -J", f"{where} env {i}: {ret[i]!r} vs J={cost!r}")
            starting = done
    except Exception as exc:  # noqa: BLE001
        tally.fail("exception", f"{where}: {type(exc).__name__}: {exc}")


def fuzz(
    steps: int,
    seed: int = 0,
    env_ids: list[str] | None = None,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    steps_per_config: int = STEPS_PER_CONFIG,
) -> Tally:
    """Run about ``steps`` env-steps over random valid configs; returns the tally."""
    ids = list(env_ids or vision_guidance_env.ENV_IDS)
    rng = np.random.default_rng(seed)
    tally = Tally()
    while tally.steps < steps:
        env_id = ids[tally.configs % len(ids)]
        config = random_config(env_id, rng, max_episode_steps)
        run_seed = int(rng.integers(2**31))
        budget = min(steps_per_config, steps - tally.steps)
        tally.configs += 1
        run = run_single if tally.configs % 2 else run_batched
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            run(env_id, config, run_seed, budget, tally)
        for w in caught:
            tally.fail(
                "warning",
                f"{env_id} {run.__name__} seed={run_seed} config={config}: "
                f"{w.filename}:{w.lineno}: {w.message}",
            )
    return tally


# --------------------------------------------------------------------------------------------
# refused inputs
# --------------------------------------------------------------------------------------------
HOSTILE: list[tuple[str, dict[str, Any]]] = [
    ("VisionGuidance/Rendezvous-v0", {"sigma": 1e-9}),
    ("VisionGuidance/Rendezvous-v0", {"sigma": 1e-300}),
    ("VisionGuidance/Rendezvous-v0", {"sx": 1e300}),
    ("VisionGuidance/Rendezvous-v0", {"p0_std": 1e300}),
    ("VisionGuidance/Rendezvous-v0", {"p0_std": 1e-300}),
    ("VisionGuidance/ObstacleAvoidance-v0", {"sx_ap": 1e300}),
    ("VisionGuidance/Rendezvous-v0", {"a_max": 1e300}),
    ("VisionGuidance/Rendezvous-v0", {"initial_velocity": [1e300, 0, 0]}),
    ("VisionGuidance/ObstacleAvoidance-v0", {"d_min": 1e300}),
    ("VisionGuidance/Rendezvous-v0", {"t_f": 1e-10}),
    ("VisionGuidance/Rendezvous-v0", {"camera": "velocity", "initial_velocity": [1e-320, 0, 0]}),
    ("VisionGuidance/Rendezvous-v0", {"camera": np.array(["gimbal"])}),
    ("VisionGuidance/Rendezvous-v0", {"dt": float("nan")}),
    ("VisionGuidance/MovingTarget-v0", {"v0_std": 1e3}),
    ("VisionGuidance/Rendezvous-v0", {"sigma": 1e-3, "p0_std": 100.0}),
]


def make_batched(env_id: str, **kwargs: Any) -> gym.vector.VectorEnv:
    """The native batched env of 2 envs."""
    return gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


HOSTILE_ACTIONS: list[tuple[str, Any]] = [
    ("'up'", "up"),
    ("3 strings", np.full(3, "a")),
    ("3 objects", np.array([object()] * 3)),
    ("complex", np.zeros(3, dtype=complex)),
    ("bool", np.zeros(3, dtype=bool)),
    ("NaN", np.array([0.0, np.nan, 0.0])),
    ("shape (4,)", np.zeros(4)),
]


def _error(call: Any) -> str:
    try:
        call()
    except Exception as exc:  # noqa: BLE001
        return f"{type(exc).__name__}: {exc}"
    return "accepted"


def refused_table() -> Table:
    """Each hostile input and the error it gets now, in the single env and (the same, or
    shown) in the batched env."""
    rows: list[list[str]] = []

    def row(env: str, shown: str, single: str, batched: str) -> None:
        same = "the same" if batched == single else f"`{batched}`"
        rows.append([env, f"`{shown}`", f"`{single}`", same])

    for env_id, kwargs in HOSTILE:
        shown = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
        single = _error(lambda: gym.make(env_id, **kwargs))  # noqa: B023 - called at once
        batched = _error(lambda: make_batched(env_id, **kwargs))  # noqa: B023
        row(env_id.split("/")[1], shown, single, batched)
    env_id = "VisionGuidance/Rendezvous-v0"
    env, vec = gym.make(env_id), make_batched(env_id)
    for shown, action in HOSTILE_ACTIONS:
        env.reset(seed=0)
        vec.reset(seed=0)
        batch = action if isinstance(action, str) else np.stack([action, action])
        single = _error(lambda: env.step(action))  # noqa: B023
        batched = _error(lambda: vec.step(batch))  # noqa: B023
        row("Rendezvous-v0", f"step({shown})", single, batched)
    return Table("refused", ["env", "input", "error", "batched env"], rows)


def tally_table(tally: Tally) -> Table:
    """The run's counts: steps, configs, episodes ended, each check's failures and the NEES
    checks, with the first failures as notes."""
    rows = [["steps", str(tally.steps)], ["configs", str(tally.configs)],
            ["episodes ended", str(tally.episodes)]]  # fmt: skip
    rows += [[f"failures: {c}", str(tally.counts[c])] for c in CHECKS]
    rows += [
        ["steps whose NEES was checked", str(tally.nees_checked)],
        ["largest NEES error [cond(P) relative]", f"{tally.worst_nees:.2g}"],
    ]
    rows += [[f"configs run with {k} actions", str(tally.kinds[k])] for k in ACTION_KINDS]
    return Table("summary", ["what", "count"], rows, notes=list(tally.first))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="env-steps to run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the configuration draws")
    parser.add_argument(
        "--max-episode-steps", type=int, default=MAX_EPISODE_STEPS,
        help="longest episode drawn (t_f, u and dt together)",
    )  # fmt: skip
    parser.add_argument(
        "--steps-per-config", type=int, default=STEPS_PER_CONFIG,
        help="steps run in one configuration",
    )  # fmt: skip
    parser.add_argument("--refused", action="store_true", help="print the refused-input table")
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    recorder = Recorder("fuzz.py", argv)
    if args.refused:
        table = refused_table()
        print(table.markdown())
        if args.record:
            recorder.write(args.record, "hostile inputs and the errors they get", [table])
        return 0
    for name in ("steps", "max_episode_steps", "steps_per_config"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    start = time.perf_counter()
    tally = fuzz(args.steps, args.seed, None, args.max_episode_steps, args.steps_per_config)
    print(
        tally.summary() + f" ({time.perf_counter() - start:.0f} s, seed {args.seed}, episodes "
        f"of at most {args.max_episode_steps} steps, {args.steps_per_config} steps a config)"
    )
    for line in tally.first:
        print("  " + line)
    if args.record:
        setup = (
            f"seed {args.seed}, episodes of at most "
            f"{args.max_episode_steps} steps, {args.steps_per_config} steps a config"
        )
        recorder.write(args.record, setup, [tally_table(tally)])
    return 1 if sum(tally.counts.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
