"""One evaluation harness for scripted laws and trained agents (common random numbers).

Every policy is run on the same seeds ``seed, seed + 1, ...``: episode ``i`` of every policy
starts from the same scenario draw and, as far as the trajectories agree, the same noise.
Anything with SB3's ``predict(obs, state, episode_start, deterministic)`` can be scored.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import vision_guidance_env  # noqa: F401  (registers the ids)
from policies import POLICY_NAMES, make_policy
from policies.oracle import ORACLE_LABEL, ORACLE_NAME, OracleBound
from policies.scripted import mission_of
from train import rollout
from train.files import atomic_open, atomic_write_text
from train.metrics import METRICS, NEES_BAND_3, VIOLATION_HEADER, episode_metrics


@dataclass
class PolicyResult:
    """Per-episode metrics of one policy."""

    name: str
    episodes: list[dict[str, float]] = field(default_factory=list)
    _summary: tuple[int, dict[str, Any]] | None = field(default=None, repr=False, compare=False)

    def column(self, key: str) -> np.ndarray:
        """One metric over the episodes that have it, shape ``(episodes,)``."""
        return np.array([ep[key] for ep in self.episodes if key in ep], dtype=float)

    def summary(self) -> dict[str, Any]:
        """Median with its bootstrap 95 % confidence interval, the 5-95 % range and the extremes
        (the worst episode's value: ``max`` of a cost or miss, ``min`` of a clearance) of each
        metric, and the safety violation rate (computed once per number of episodes: the
        bootstraps are most of a summary's cost)."""
        if self._summary is not None and self._summary[0] == len(self.episodes):
            return self._summary[1]
        out: dict[str, Any] = {"policy": self.name, "episodes": len(self.episodes)}
        for key in METRICS:
            values = self.column(key)
            if values.size:
                lo, hi = bootstrap_median_ci(values)
                out[key] = {
                    "median": float(np.median(values)),
                    "ci95": [lo, hi],
                    "p05": float(np.percentile(values, 5)),
                    "p95": float(np.percentile(values, 95)),
                    "min": float(values.min()),
                    "max": float(values.max()),
                }
        violations = self.column("violation")
        if violations.size:
            out["violation_rate"] = float(violations.mean())
            out["violation_ci95"] = list(wilson_interval(int(violations.sum()), violations.size))
            per_point = sorted(k for k in self.episodes[0] if k.startswith("violation_point"))
            out["violation_rate_per_point"] = [float(self.column(k).mean()) for k in per_point]
        self._summary = (len(self.episodes), out)
        return out


def wilson_interval(k: int, n: int, level_z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a rate of ``k`` events in ``n`` trials (95 % by default): the
    interval that stays inside [0, 1] and keeps its coverage near 0 and 1, where the normal
    interval fails (a violation rate of 3 in 1000)."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    p, z2 = k / n, level_z * level_z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = level_z * np.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return float(lo), float(hi)


def bootstrap_median_ci(
    values: np.ndarray, n_boot: int = 2000, level: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of the median (fixed resampling seed)."""
    values = np.asarray(values, dtype=float)
    if values.size == 1:
        return float(values[0]), float(values[0])
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, values.size, size=(n_boot, values.size))
    medians = np.median(values[idx], axis=1)
    alpha = 100.0 * (1.0 - level) / 2.0
    return float(np.percentile(medians, alpha)), float(np.percentile(medians, 100.0 - alpha))


def load_policy(spec: str, env: gym.Env) -> Any:
    """A policy from its command-line spec: one of ``POLICY_NAMES``, ``ppo:RUN_DIR``, or
    ``oracle`` (the perfect-information bound: it reads the truth of the env it runs in)."""
    if spec in POLICY_NAMES:
        return make_policy(spec, env)
    if spec == ORACLE_NAME:
        return OracleBound(env)
    if spec.startswith("ppo:"):
        from policies.trained import TrainedAgent

        try:
            return TrainedAgent(Path(spec[4:]), env=env)
        except FileNotFoundError as exc:
            raise ValueError(str(exc)) from None
    raise ValueError(_unknown_policy(spec))


def _unknown_policy(spec: str) -> str:
    return (
        f"unknown policy {spec!r}; choose from {list(POLICY_NAMES)}, ppo:RUN_DIR or "
        f"{ORACLE_NAME} (a bound)"
    )


def check_policy_spec(spec: str, env_id: str) -> None:
    """Check a ``--policy`` spec for ``env_id`` without loading a model: a law's name, or a
    ``ppo:RUN_DIR`` folder with its model and a readable ``config.json`` of the same env id
    (or an rl-baselines3-zoo run folder of that env, ``policies.zoo``).

    Raises:
        ValueError: naming the spec and what is wrong.
    """
    if spec in POLICY_NAMES:
        return
    if spec == ORACLE_NAME:  # its mission check is OracleBound's own (load_policy)
        return
    if not spec.startswith("ppo:"):
        raise ValueError(_unknown_policy(spec))
    run = Path(spec[4:])
    from policies.trained import read_run_config
    from policies.zoo import is_zoo_run, read_zoo_run

    if is_zoo_run(run):  # an rl-baselines3-zoo run folder: its model files are found there
        trained_on = read_zoo_run(run).config["env_id"]
    else:
        trained_on = read_run_config(run)["env_id"]
        if not (run / "best_model.zip").is_file():
            raise ValueError(f"no trained run in {str(run)!r}: {run / 'best_model.zip'} missing")
    if trained_on != env_id:
        raise ValueError(f"{spec} was trained on {trained_on}, not {env_id}")


class NeesRecord:
    """The consistency metrics of episodes from the per-step ``info["nees"]`` (the
    ``diagnostics`` config key): per episode, the time average of the NEES of the points
    seen (``nees_time_avg``; 3 for a consistent filter) and the fraction of the per-step,
    per-point values inside the 95 % chi-square(3) band (``nees_in_band``; 0.95 for a
    consistent filter). Shapes: ``add`` takes the NEES of one step, ``(N, P)`` or ``(P,)``
    (NaN: unseen), and ``live`` ``(N,)``, the envs still in their first episode."""

    def __init__(self, n: int) -> None:
        self.total = np.zeros(n)
        self.count = np.zeros(n)
        self.inside = np.zeros(n)

    def add(self, nees: Any, live: Any = True) -> None:
        values = np.asarray(nees, dtype=float).reshape(len(self.total), -1)
        seen = np.isfinite(values) & np.reshape(live, (-1, 1))
        lo, hi = NEES_BAND_3
        self.total += np.where(seen, values, 0.0).sum(axis=1)
        self.count += seen.sum(axis=1)
        self.inside += (seen & (values >= lo) & (values <= hi)).sum(axis=1)

    def metrics(self, i: int) -> dict[str, float]:
        """Env ``i``'s two metrics (none if it never saw a point)."""
        if not self.count[i]:
            return {}
        return {
            "nees_time_avg": float(self.total[i] / self.count[i]),
            "nees_in_band": float(self.inside[i] / self.count[i]),
        }


def run_episode(env: gym.Env, policy: Any, seed: int) -> dict[str, float]:
    """Run one episode with ``policy.predict`` (``rollout.run``) and return its metrics; with
    the env's ``diagnostics`` on, its NEES metrics too (``NeesRecord``)."""
    record = NeesRecord(1)
    calls = [0]

    def on_step(info: dict[str, Any]) -> None:  # after the reset, then after every step
        calls[0] += 1
        if calls[0] > 1 and "nees" in info:  # the steps' values, as the batched env's
            record.add(info["nees"])

    ep = rollout.run(env, policy, seed, on_step)
    metrics = episode_metrics(ep.info, seed, ep.total_reward, ep.steps, mission_of(env))
    metrics["decision_us"] = 1e6 * ep.decision_s / ep.steps
    if mission_of(env).diagnostics:
        metrics.update(record.metrics(0))
    return metrics


BATCH = 1000
"""Largest batch of the vectorised evaluation."""

SEED_END = 2**63
"""Seeds are below this: the episode seeds ``seed .. seed + episodes - 1`` fit a signed 64-bit
integer (the CSV's and the tables' integer columns; the env itself takes any seed >= 0)."""


def seed_problem(seed: Any, episodes: int) -> str | None:
    """``None`` if the episode seeds ``seed .. seed + episodes - 1`` are integers in
    [0, ``SEED_END``), else a one-line message naming the value and the valid range."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        return f"seed must be an integer in [0, 2**63 - episodes], got {seed!r}"
    last = SEED_END - max(int(episodes), 1)
    if not 0 <= int(seed) <= last:
        return (
            f"seed must be in [0, {last}] (with {episodes} episodes the seeds seed .. seed + "
            f"{episodes - 1} must be below 2**63), got {seed}"
        )
    return None


def run_batch(
    vec: gym.vector.VectorEnv,
    policy: Any,
    seed: int,
    on_step: Callable[[dict[str, Any], np.ndarray], None] | None = None,
) -> list[dict[str, float]]:
    """Run one episode in each env of a batched vector env; metrics of each, in env order.

    Env ``i`` is reset with ``seed + i`` (the single env's episode of that seed, noise
    included); the batch is stepped until each env has ended its first episode (later,
    autoreset episodes are not scored). With the env's ``diagnostics`` on, each episode's
    NEES metrics too (``NeesRecord``). ``on_step(info, live)`` is called after every step
    (``live`` (N,): the envs whose first episode the step belongs to).
    """
    mission = mission_of(vec)
    n = vec.num_envs
    if getattr(policy, "reads_truth", False):  # a bound (policies.oracle): this env's truth
        policy.attach(vec)
    obs, _ = vec.reset(seed=seed)
    done = np.zeros(n, dtype=bool)
    out: list[dict[str, float] | None] = [None] * n
    returns = np.zeros(n)
    steps = np.zeros(n)
    decision = 0.0
    n_steps = 0
    record = NeesRecord(n)
    state = None
    episode_start = np.ones(n, dtype=bool)
    while not np.all(done):
        t0 = time.perf_counter()
        action, state = policy.predict(
            obs, state=state, episode_start=episode_start, deterministic=True
        )
        decision += time.perf_counter() - t0
        n_steps += 1
        obs, reward, terminated, truncated, info = vec.step(action)
        episode_start = np.asarray(terminated | truncated, dtype=bool)  # autoreset rows
        live = ~done
        if mission.diagnostics and "nees" in info:
            record.add(info["nees"], live)
        if on_step is not None:
            on_step(info, live)
        returns[live] += reward[live]
        steps[live] += 1
        ended = live & (terminated | truncated)
        for i in np.flatnonzero(ended):
            final = {k: v[i] for k, v in info.items() if not k.startswith("_")}
            m = episode_metrics(final, seed + int(i), float(returns[i]), int(steps[i]), mission)
            m["index"] = int(i)
            if mission.diagnostics:
                m.update(record.metrics(int(i)))
            out[i] = m
        done |= ended
    per_step = 1e6 * decision / (n_steps * n)
    done_metrics: list[dict[str, float]] = []
    for metrics in out:
        assert metrics is not None
        metrics["decision_us"] = per_step
        done_metrics.append(metrics)
    return done_metrics


class _BatchProgress:
    """``run_batch``'s ``on_step`` that feeds ``progress`` the episodes done as fractions: each
    live env's step is 1/``n_steps`` of an episode, so a long batch shows an ETA before its
    end; ``finish`` adds what is left of the batch's ``n`` episodes."""

    def __init__(self, progress: Callable[[float], Any] | None, n: int, n_steps: int) -> None:
        self.progress, self.n, self.n_steps, self.done = progress, n, n_steps, 0.0

    def __call__(self, info: dict[str, Any], live: np.ndarray) -> None:
        if self.progress is not None:
            part = min(float(np.count_nonzero(live)) / self.n_steps, self.n - self.done)
            self.done += part
            self.progress(part)

    def finish(self) -> None:
        if self.progress is not None and self.n - self.done > 0:
            self.progress(self.n - self.done)
        self.done = float(self.n)


def decisions_per_episode(env: gym.Env) -> int:
    """The decisions of one full episode of ``env``'s mission (the progress' unit of work)."""
    mission = mission_of(env)
    return max(len(mission.step_durations(mission.episode_duration(mission.config))), 1)


class NeesSteps:
    """``run_batch``'s ``on_step`` that keeps, per step, the time [s] and the sum and count of
    the finite NEES of the points seen by the live envs (the env's ``diagnostics``);
    ``record()`` as lists, which add up over batches of the same episodes' steps
    (``train.consistency.merge``)."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.sums: list[float] = []
        self.counts: list[int] = []

    def __call__(self, info: dict[str, Any], live: np.ndarray) -> None:
        values = np.asarray(info["nees"], dtype=float)[live]
        seen = np.isfinite(values)
        self.times.append(float(np.asarray(info["time"])[live].max()))
        self.counts.append(int(seen.sum()))
        self.sums.append(float(values[seen].sum()) if seen.any() else 0.0)

    def record(self) -> dict[str, list[Any]]:
        return {"time": self.times, "sum": self.sums, "count": self.counts}


def run_chunk(
    env_id: str,
    env_kwargs: dict[str, Any],
    spec: str,
    seed: int,
    n: int,
    progress: Callable[[float], Any] | None = None,
    options: dict[str, Any] | None = None,
    on_step: Callable[[dict[str, Any], np.ndarray], None] | None = None,
) -> list[dict[str, float]]:
    """One chunk of a long run: the single env's episodes of seeds ``seed .. seed + n - 1`` of
    policy ``spec`` (with the law's ``options``, if any) in one native batch of ``n`` envs;
    per-episode metrics in seed order (``run_batch``). ``progress`` is fed the episodes done as
    fractions while the batch runs (``n`` in all); ``on_step`` sees every step's info."""
    env = gym.make(env_id, **env_kwargs)
    policy = make_policy(spec, env, **options) if options else load_policy(spec, env)
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs)
    ticks = _BatchProgress(progress, n, decisions_per_episode(env))

    def step(info: dict[str, Any], live: np.ndarray) -> None:
        ticks(info, live)
        if on_step is not None:
            on_step(info, live)

    try:
        episodes = run_batch(vec, policy, seed, step)
    finally:
        vec.close()
        env.close()
    ticks.finish()
    return episodes


def evaluate(
    env_id: str,
    policy_specs: Sequence[str],
    episodes: int,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    progress: Callable[[float], Any] | None = None,
    vectorized: bool = True,
) -> list[PolicyResult]:
    """Score each policy on the same episodes (common random numbers).

    Episode ``i`` is the single env's episode of seed ``seed + i`` (scenario draw and
    measurement noise), for every policy. ``vectorized=True`` (the default) runs them in the
    native batched env, in batches of at most ``BATCH`` (env ``j`` of the batch starting at
    episode ``s`` is reset with ``seed + s + j``); ``vectorized=False`` runs the single env
    episode by episode (the same episodes; decision time then is that of one observation).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    problem = seed_problem(seed, episodes)
    if problem:
        raise ValueError(problem)
    kwargs = env_kwargs or {}
    env = gym.make(env_id, **kwargs)
    n_steps = decisions_per_episode(env)
    results = []
    for spec in policy_specs:
        policy = load_policy(spec, env)
        result = PolicyResult(spec)
        if vectorized:
            for start in range(0, episodes, BATCH):
                n = min(BATCH, episodes - start)
                vec = gym.make_vec(
                    env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs
                )
                ticks = _BatchProgress(progress, n, n_steps)
                result.episodes += run_batch(vec, policy, seed + start, ticks)
                vec.close()
                ticks.finish()
        else:
            for i in range(episodes):
                result.episodes.append(run_episode(env, policy, seed + i))
                if progress is not None:
                    progress(1)
        results.append(result)
    env.close()
    return results


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "nan"
    ax = abs(x)
    if ax >= 1e4 or (0 < ax < 1e-2):
        return f"{x:.3g}"
    if ax >= 100:
        return f"{x:.0f}"
    return f"{x:.3g}" if ax < 1 else f"{x:.2f}"


def single_value(entry: dict[str, Any]) -> bool:
    """Whether a metric's summary entry (``PolicyResult.summary``) is one value over all the
    episodes (its range and CI collapsed), which tables give without a CI. An entry without
    its 5-95 % range (a summary written by hand) is not."""
    lo, hi = entry["ci95"]
    return "p05" in entry and entry["p05"] == entry.get("p95") == lo == hi


def short_name(spec: str) -> str:
    """A policy's name in tables: a law's own, the oracle's label, ``ppo:<run folder name>``
    for ``ppo:PATH`` (the CSV and JSON keep the whole spec)."""
    if spec == ORACLE_NAME:
        return ORACLE_LABEL
    if spec.startswith("ppo:"):
        return "ppo:" + (Path(spec[4:]).name or spec[4:])
    return spec


def markdown_table(results: Sequence[PolicyResult]) -> str:
    """``median [95 % CI of the median] (5-95 % range)`` of each metric, a row per policy
    (``short_name``); a metric with one value over the episodes (the decision time of a
    batch) as that value alone."""
    summaries = [r.summary() for r in results]
    keys = [k for k in METRICS if any(k in s for s in summaries)]
    has_violation = any("violation_rate" in s for s in summaries)
    header = ["policy"] + [METRICS[k] for k in keys] + ([VIOLATION_HEADER] if has_violation else [])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for s in summaries:
        cells = [short_name(s["policy"])]
        for k in keys:
            v = s.get(k)
            if v is None:
                cells.append("-")
                continue
            lo, hi = v["ci95"]
            if single_value(v):  # one value (a batch's decision time): no CI
                cells.append(_fmt(v["median"]))
                continue
            cells.append(
                f"{_fmt(v['median'])} [{_fmt(lo)}, {_fmt(hi)}] ({_fmt(v['p05'])}-{_fmt(v['p95'])})"
            )
        if has_violation:
            cells.append(_violation_cell(s))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _violation_cell(summary: dict[str, Any]) -> str:
    """The violation rate [Wilson 95 %] and, for several points, the rate of each."""
    rate = summary.get("violation_rate")
    if rate is None:
        return "-"
    lo, hi = summary.get("violation_ci95", (float("nan"), float("nan")))
    cell = f"{rate:.3f} [{lo:.3f}, {hi:.3f}]"
    per_point = summary.get("violation_rate_per_point") or []
    if len(per_point) > 1:
        cell += " (" + " / ".join(f"{r:.3f}" for r in per_point) + ")"
    return cell


def write_results(
    results: Sequence[PolicyResult], out_dir: Path, stem: str, meta: dict[str, Any]
) -> list[Path]:
    """Per-episode CSV and summary JSON under ``out_dir``; returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / f"{stem}.csv"
    keys = sorted({k for r in results for ep in r.episodes for k in ep})
    with atomic_open(csv_path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["policy", *keys])
        for r in results:
            for ep in r.episodes:
                writer.writerow([r.name, *[ep.get(k, "") for k in keys]])
    json_path = out_dir / f"{stem}.json"
    payload = {**meta, "summary": [r.summary() for r in results]}
    atomic_write_text(json_path, json.dumps(payload, indent=2))
    return [csv_path, json_path]
