"""Safety against cost on the obstacle mission: ``vision-guidance pareto``.

For each scenario (paper, random) and each setting of the avoidance geometry it runs
``--episodes`` noisy episodes (seeds ``--seed``..) in the batched env and records the
violation rate (any obstacle closer than d_min along the path; Wilson 95 % interval), the
median J_t + J_c (the paper's cost, eq. 42; bootstrap 95 % interval), the median safety cost
J_s and the closest approach (its 5 % quantile beside the median). The settings:

- the paper's laws ``eo`` and ``osa`` (margin 0, k = 0);
- the fixed margins (``eo-margin``, ``osa-margin`` families): the safety circle d_min + g for
  g in ``MARGINS``;
- the chance-constrained cone (``eo-cc``, ``osa-cc``; ``guidance.near_point``): each obstacle's
  cone is that of its estimate moved k sigma nearer along the line of sight, k in
  ``CONFIDENCES`` (g = 0).

Every cell runs with the filter ``filter_name`` (the ``filter`` config key: the paper's EKF
by default; the cone's k sigma is only calibrated by a consistent filter). Writes
``pareto.csv``, ``pareto.json`` and ``pareto.png`` (violation rate against median J_t + J_c,
one panel per scenario, one line per family; the violation axis is symlog: it spans 0 to
100 %); ``markdown`` gives EO's family as a table per scenario.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from policies import make_policy
from train.evaluate import PolicyResult, run_batch
from train.files import write_study

ENV_ID = "VisionGuidance/ObstacleAvoidance-v0"
SCENARIOS = ("paper", "random")
MARGINS = (1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0)
"""Fixed margins g [ft] of the margin families."""
CONFIDENCES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)
"""Confidence parameters k of the chance-constrained families."""


def settings() -> list[tuple[str, str, dict[str, float]]]:
    """``(family, law, options)`` of every cell of the grid."""
    out: list[tuple[str, str, dict[str, float]]] = []
    for law in ("eo", "osa"):
        out.append(("paper law", law, {}))
        out += [(f"{law}-margin", law, {"margin": g}) for g in MARGINS]
        out += [(f"{law}-cc", law, {"confidence": k}) for k in CONFIDENCES]
    return out


def pareto_study(
    out: Path, episodes: int = 1000, seed: int = 0, log: Any = print, filter_name: str = "ekf"
) -> list[dict[str, Any]]:
    """The study of the module docstring; returns its rows (also written to ``out``)."""
    rows: list[dict[str, Any]] = []
    for scenario in SCENARIOS:
        vec = gym.make_vec(
            ENV_ID, num_envs=episodes, vectorization_mode="vector_entry_point",
            scenario=scenario, filter=filter_name,
        )  # fmt: skip
        for family, law, options in settings():
            eps = run_batch(vec, make_policy(law, vec, **options), seed)
            result = PolicyResult(law, eps)
            row = row_of(result.summary(), scenario, filter_name, family, law, options)
            rows.append(row)
            log(
                f"{scenario} {family} {law} g={row['margin_ft']:g} k={row['k']:g}: violations "
                f"{row['violations']}/{len(eps)}, median J_t+J_c {row['median_Jt_Jc']:.1f}"
            )
        vec.close()
    fig = figure(rows)  # drawn before anything is written: a failure leaves no partial set
    meta = {"env_id": ENV_ID, "filter": filter_name, "seeds": [seed, seed + episodes - 1]}
    write_study(out, "pareto", rows, meta, fig)
    return rows


def row_of(
    summary: dict[str, Any],
    scenario: str,
    filter_name: str,
    family: str,
    law: str,
    options: dict[str, float],
) -> dict[str, Any]:
    """One cell's row of the study from its summary (``PolicyResult.summary``): the violations
    (the mission's own rule) with their Wilson 95 % interval, the median J_t + J_c with its
    bootstrap 95 % interval, the median J_s, the closest approach's 5 % quantile and median."""
    n = int(summary["episodes"])
    lo, hi = summary["violation_ci95"]
    paper, closest = summary["cost_paper"], summary["min_obstacle_distance"]
    return {
        "scenario": scenario, "filter": filter_name, "family": family, "law": law,
        "margin_ft": options.get("margin", 0.0), "k": options.get("confidence", 0.0),
        "episodes": n, "violations": round(summary["violation_rate"] * n),
        "violation_rate": summary["violation_rate"], "violation_low": lo,
        "violation_high": hi, "median_Jt_Jc": paper["median"],
        "Jt_Jc_low": paper["ci95"][0], "Jt_Jc_high": paper["ci95"][1],
        "median_Js": summary["safety_cost"]["median"],
        "closest_p05_ft": closest["p05"], "closest_median_ft": closest["median"],
    }  # fmt: skip


def markdown(rows: list[dict[str, Any]], scenario: str, law: str = "eo") -> str:
    """``law``'s family (its paper law, margins and cone) in ``scenario`` as a markdown table:
    violations with their Wilson 95 % interval, median J_t + J_c with its 95 % CI, closest
    approach 5 % quantile / median."""
    head = ("| setting | g [ft] | k | violations in {n} [Wilson 95 %, %] | median J_t+J_c [95 %] "
            "| closest approach 5 % / median [ft] |")  # fmt: skip
    mine = [r for r in rows if r["scenario"] == scenario and r["law"] == law]
    lines = [head.format(n=mine[0]["episodes"]), "|---|---|---|---|---|---|"]
    for r in mine:
        name = f"{law} (paper)" if r["family"] == "paper law" else r["family"]
        lines.append(
            f"| {name} | {r['margin_ft']:g} | {r['k']:g} | {r['violations']} "
            f"[{100 * r['violation_low']:.2f}, {100 * r['violation_high']:.2f}] | "
            f"{r['median_Jt_Jc']:.1f} [{r['Jt_Jc_low']:.1f}, {r['Jt_Jc_high']:.1f}] | "
            f"{r['closest_p05_ft']:.2f} / {r['closest_median_ft']:.2f} |"
        )
    return "\n".join(lines)


def figure(rows: list[dict[str, Any]]) -> Any:
    """The figure of the module docstring from the study's rows (a matplotlib Figure)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import PercentFormatter

    fig = Figure(figsize=(10, 4.6), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(SCENARIOS))
    styles = {
        "eo-margin": ("tab:red", "s", "--"), "osa-margin": ("tab:orange", "s", "--"),
        "eo-cc": ("tab:blue", "o", "-"), "osa-cc": ("tab:green", "o", "-"),
    }  # fmt: skip
    for ax, scenario in zip(np.atleast_1d(axes), SCENARIOS, strict=True):
        mine = [r for r in rows if r["scenario"] == scenario]
        for family, (color, marker, style) in styles.items():
            cells = [r for r in mine if r["family"] == family]
            x = [r["median_Jt_Jc"] for r in cells]
            y = [100.0 * r["violation_rate"] for r in cells]
            ax.plot(x, y, marker=marker, linestyle=style, color=color, label=family, ms=4)
        for r in (r for r in mine if r["family"] == "paper law"):
            ax.plot(r["median_Jt_Jc"], 100.0 * r["violation_rate"], marker="*", ms=12,
                    linestyle="none", color="k" if r["law"] == "eo" else "tab:gray",
                    label=f"{r['law']} (paper)")  # fmt: skip
        ax.axhline(1.0, color="k", linewidth=0.8, linestyle=":", label="1 %")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_ylim(-0.05, 110.0)
        ax.yaxis.set_major_formatter(PercentFormatter(decimals=0))
        ax.set_xlabel("median J_t + J_c (eq. 42)")
        ax.set_ylabel("violation rate (any obstacle < d_min)")
        ax.set_title(
            f"obstacles, {scenario} scenario, {mine[0]['episodes']} episodes, "
            f"filter {mine[0]['filter']}", fontsize=10,
        )  # fmt: skip
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = np.atleast_1d(axes)[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8)
    return fig


__all__ = ["CONFIDENCES", "MARGINS", "figure", "markdown", "pareto_study", "settings"]
