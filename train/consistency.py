"""The filters' consistency test (``vision-guidance consistency``): the average NEES over many
runs at each step against its 95 % chi-square band (Bar-Shalom, Li and Kirubarajan,
*Estimation with Applications to Tracking and Navigation*, 2001, sec. 5.4), per filter, with
EO's and OSA's scores beside it.

At step k, the NEES eps_i = e_i^T P_i^-1 e_i of every point seen in every run (e the true
minus the estimated relative position, P the published covariance) is averaged over the
N_k samples: eps_bar_k. For a consistent filter N_k eps_bar_k is chi-square with 3 N_k degrees
of freedom, so eps_bar_k lies in [chi2(0.025; 3 N_k), chi2(0.975; 3 N_k)] / N_k with
probability 0.95 (the obstacle mission's two points of a run are counted as two samples; they
are nearly independent; the moving target's NEES is of the position block, 3 degrees of
freedom, as for the others). The test applies where the initial error is drawn from the filter's
prior: the random scenarios. The paper scenarios' initial error is a fixed offset (the same in
every run), so their band is only a reference there.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import vision_guidance_env
from policies import make_policy
from train.evaluate import NeesSteps, PolicyResult, run_batch

MISSIONS = (
    "VisionGuidance/Rendezvous-v0",
    "VisionGuidance/ObstacleAvoidance-v0",
    "VisionGuidance/MovingTarget-v0",
)
SCENARIOS = ("random", "paper")
FILTER_NAMES = ("ekf", "idp", "iekf", "bank")
"""Every filter; a mission runs those it has (``Mission.filter_names``: the moving target's
6-state [X; V] filters are ``"ekf"``, ``"idp"`` and ``"iekf"``)."""


def mission_filters(env_id: str) -> tuple[str, ...]:
    """The filters of ``FILTER_NAMES`` the mission ``env_id`` has."""
    names = vision_guidance_env.mission_class(env_id).filter_names()
    return tuple(name for name in FILTER_NAMES if name in names)


POLICIES = ("eo", "osa")
LEVEL = 0.95


def _normal_quantile(p: float) -> float:
    """The standard normal quantile (Acklam's rational approximation, relative error below
    1.2e-9 over (0, 1))."""
    a = (-3.969683028665376e01, 2.209460984245205e02, -2.759285104469687e02,
         1.383577518672690e02, -3.066479806614716e01, 2.506628277459239e00)  # fmt: skip
    b = (-5.447609879822406e01, 1.615858368580409e02, -1.556989798598866e02,
         6.680131188771972e01, -1.328068155288572e01)  # fmt: skip
    c = (-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e00,
         -2.549732539343734e00, 4.374664141464968e00, 2.938163982698783e00)  # fmt: skip
    d = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e00,
         3.754408661907416e00)  # fmt: skip
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p}")
    if p < 0.02425 or p > 1 - 0.02425:
        q = math.sqrt(-2 * math.log(min(p, 1 - p)))
        x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) / (
            (((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1
        )
        return x if p < 0.5 else -x
    q = p - 0.5
    r = q * q
    return (
        (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5])
        * q
        / (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1)
    )


def chi2_quantile(p: float, dof: float) -> float:
    """The chi-square quantile of probability ``p`` with ``dof`` degrees of freedom, by the
    Wilson-Hilferty transform (relative error below 1e-3 from 30 degrees of freedom on,
    tested against mpmath; the band of a single 3-dof value is ``metrics.NEES_BAND_3``)."""
    z = _normal_quantile(p)
    h = 2.0 / (9.0 * dof)
    return float(dof * (1.0 - h + z * math.sqrt(h)) ** 3)


def average_nees_band(samples: int, dof: int = 3, level: float = LEVEL) -> tuple[float, float]:
    """The ``level`` band of the average of ``samples`` consistent ``dof``-dimensional NEES
    values: chi-square(dof x samples) quantiles / samples."""
    if samples < 1:
        raise ValueError(f"samples must be at least 1, got {samples}")
    k = dof * samples
    tail = (1.0 - level) / 2.0
    return chi2_quantile(tail, k) / samples, chi2_quantile(1.0 - tail, k) / samples


def merge(records: Sequence[dict[str, list[Any]]]) -> dict[str, list[Any]]:
    """``NeesSteps.record``s of batches of one policy's episodes as one: per step index the
    latest time, the sums and the counts added."""
    n = max(len(r["time"]) for r in records)
    out: dict[str, list[Any]] = {"time": [], "sum": [], "count": []}
    for k in range(n):
        mine = [r for r in records if k < len(r["time"])]
        out["time"].append(max(r["time"][k] for r in mine))
        out["sum"].append(float(sum(r["sum"][k] for r in mine)))
        out["count"].append(int(sum(r["count"][k] for r in mine)))
    return out


def trace(steps: dict[str, list[Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time [s], average NEES and sample count per step of a ``NeesSteps.record``."""
    count = np.asarray(steps["count"], dtype=int)
    sums = np.asarray(steps["sum"], dtype=float)
    mean = np.full(count.shape, np.nan)
    np.divide(sums, count, out=mean, where=count > 0)
    return np.asarray(steps["time"], dtype=float), mean, count


def nees_run(
    env_id: str, policy_name: str, env_kwargs: dict[str, Any], episodes: int, seed: int
) -> tuple[PolicyResult, dict[str, list[Any]]]:
    """``episodes`` runs of ``policy_name`` (seeds ``seed ..``, the native batched env with
    ``diagnostics``): the episodes' metrics and their ``NeesSteps.record``."""
    kwargs = {**env_kwargs, "diagnostics": True}
    vec = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point", **kwargs)
    policy = make_policy(policy_name, gym.make(env_id, **kwargs))
    steps = NeesSteps()
    result = PolicyResult(policy_name, run_batch(vec, policy, seed, steps))
    vec.close()
    return result, steps.record()


def nees_trace(
    env_id: str, policy_name: str, env_kwargs: dict[str, Any], episodes: int, seed: int
) -> tuple[PolicyResult, np.ndarray, np.ndarray, np.ndarray]:
    """``nees_run``'s metrics and, per step, the time [s], the average NEES of the points seen
    and its sample count, shapes ``(steps,)``."""
    result, steps = nees_run(env_id, policy_name, env_kwargs, episodes, seed)
    return (result, *trace(steps))


def row_of(
    summary: dict[str, Any],
    steps: dict[str, list[Any]],
    env_id: str,
    scenario: str,
    filter_name: str,
    policy_name: str,
) -> dict[str, Any]:
    """One row of the consistency test from a policy's summary (``PolicyResult.summary``)
    and its ``NeesSteps.record``: the steps with the average NEES inside its band, the median
    and largest average NEES over the steps, beside the policy's median miss, J and violation
    rate."""
    _, mean, count = trace(steps)
    ok = count > 0
    bands = np.array([average_nees_band(int(c)) for c in count[ok]])
    inside = (mean[ok] >= bands[:, 0]) & (mean[ok] <= bands[:, 1])
    return {
        "env_id": env_id, "scenario": scenario, "filter": filter_name,
        "policy": policy_name, "episodes": summary["episodes"],
        "steps": int(ok.sum()), "steps_in_band": int(inside.sum()),
        "avg_nees_median": float(np.median(mean[ok])),
        "avg_nees_max": float(np.max(mean[ok])),
        "nees_in_band_median": summary["nees_in_band"]["median"],
        "miss_median": summary["miss_distance"]["median"],
        "cost_median": summary["cost"]["median"],
        "cost_ci95_lo": summary["cost"]["ci95"][0],
        "cost_ci95_hi": summary["cost"]["ci95"][1],
        "violation_rate": summary.get("violation_rate", float("nan")),
    }  # fmt: skip


def consistency_rows(
    episodes: int, seed: int, log: Callable[[str], None] = lambda line: None
) -> tuple[list[dict[str, Any]], dict[tuple[str, str, str], tuple]]:
    """Every mission x scenario x filter x policy: a row of the consistency test (``row_of``);
    and the EO traces for the figure."""
    rows: list[dict[str, Any]] = []
    traces: dict[tuple[str, str, str], tuple] = {}
    for env_id in MISSIONS:
        for scenario in SCENARIOS:
            for name in mission_filters(env_id):
                for policy_name in POLICIES:
                    kwargs = {"scenario": scenario, "filter": name}
                    result, steps = nees_run(env_id, policy_name, kwargs, episodes, seed)
                    row = row_of(result.summary(), steps, env_id, scenario, name, policy_name)
                    rows.append(row)
                    if policy_name == "eo":
                        t, mean, count = trace(steps)
                        ok = count > 0
                        bands = np.array([average_nees_band(int(c)) for c in count[ok]])
                        traces[(env_id, scenario, name)] = (t[ok], mean[ok], bands)
                    log(
                        f"{env_id.split('/')[1]} {scenario} {name} {policy_name}: "
                        f"{row['steps_in_band']}/{row['steps']} steps in band, median avg NEES "
                        f"{row['avg_nees_median']:.3g}, median J {row['cost_median']:.4g}"
                    )
    return rows, traces


def consistency_figure(traces: dict[tuple[str, str, str], tuple]) -> Any:
    """Average NEES against time, a panel per mission and scenario, a line per filter (EO's
    runs), the 95 % band shaded (log scale: the EKF's average spans decades)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 3.3 * len(MISSIONS) + 0.4), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(MISSIONS), len(SCENARIOS), squeeze=False)
    colors = {"ekf": "tab:red", "idp": "tab:blue", "iekf": "tab:green", "bank": "tab:purple"}
    labels = {"ekf": "EKF (paper)", "idp": "inverse depth", "iekf": "iterated EKF",
              "bank": "range bank of iterated EKFs"}  # fmt: skip
    for r, env_id in enumerate(MISSIONS):
        for c, scenario in enumerate(SCENARIOS):
            ax = axes[r, c]
            for name in mission_filters(env_id):
                t, mean, bands = traces[(env_id, scenario, name)]
                ax.plot(t, mean, color=colors[name], lw=1.3, label=labels[name])
                if name == "ekf":
                    ax.fill_between(t, bands[:, 0], bands[:, 1], color="0.6", alpha=0.45,
                                    lw=0, label="95 % band")  # fmt: skip
            ax.axhline(3.0, color="k", lw=0.8, ls=":")
            ax.set_yscale("log")
            ax.set_title(f"{env_id.split('/')[1]}, {scenario} scenario", fontsize=10)
            ax.set_xlabel("time [s]")
            ax.set_ylabel("average NEES (EO's runs)")
            ax.grid(True, which="both", alpha=0.3)
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=5, frameon=False, fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig


def consistency_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The study's table: a row per mission, scenario, filter and policy."""
    from train.evaluate import _fmt

    head = ("| mission | scenario | filter | policy | steps with the average NEES in the 95 % "
            "band | average NEES, median / max over steps | median J [95 % CI] | median miss "
            "[ft] | violation rate |")  # fmt: skip
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        violation = "-" if math.isnan(r["violation_rate"]) else f"{r['violation_rate']:.3f}"
        lines.append(
            f"| {r['env_id'].split('/')[1]} | {r['scenario']} | {r['filter']} | {r['policy']} | "
            f"{r['steps_in_band']} of {r['steps']} | {_fmt(r['avg_nees_median'])} / "
            f"{_fmt(r['avg_nees_max'])} | {_fmt(r['cost_median'])} [{_fmt(r['cost_ci95_lo'])}, "
            f"{_fmt(r['cost_ci95_hi'])}] | {_fmt(r['miss_median'])} | {violation} |"
        )
    return "\n".join(lines)


def consistency_study(
    out: Path, episodes: int = 1000, seed: int = 0, log: Callable[[str], None] = print
) -> list[dict[str, Any]]:
    """Run the study and write ``consistency.csv``, ``.json``, ``.png`` and ``.md`` in
    ``out`` (each whole or not at all); its rows."""
    import platform
    import time

    from train.files import atomic_write_text, write_study

    t0 = time.perf_counter()
    rows, traces = consistency_rows(episodes, seed, log)
    fig = consistency_figure(traces)
    meta = {
        "episodes": episodes, "seeds": [seed, seed + episodes - 1],
        "wall_time_s": time.perf_counter() - t0,
        "machine": f"{platform.machine()}, Python {platform.python_version()}",
    }  # fmt: skip
    write_study(out, "consistency", rows, meta, fig)
    atomic_write_text(out / "consistency.md", consistency_markdown(rows) + "\n")
    return rows
