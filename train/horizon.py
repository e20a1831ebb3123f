"""Median J against msa's maneuver horizon: ``vision-guidance horizon``.

For each scenario of the rendezvous (paper, random) and each maneuver horizon H [steps] the
multi-step law (``policies.multistep``, maneuvers over the first H steps, then the EO tail;
the information of every measurement to t_f counted either way) runs ``--episodes`` episodes
(seeds ``--seed``..) in the batched env; beside it EO, OSA and the oracle bound on the same
seeds. Writes ``horizon.csv`` (one row per scenario and policy), ``horizon.json`` and
``horizon.png`` (median J with its 95 % bootstrap interval against H, log scales; EO, OSA and
the bound as horizontal lines).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from policies import make_policy
from policies.oracle import ORACLE_LABEL, OracleBound
from train.evaluate import bootstrap_median_ci, run_batch
from train.files import write_study

ENV_ID = "VisionGuidance/Rendezvous-v0"
DEFAULT_HORIZONS = (1, 2, 5, 10, 20, 50, 200)
"""Maneuver horizons [steps] of the default grid (200 steps: to t_f at the default dt)."""
SCENARIOS = ("paper", "random")


def horizon_study(
    out: Path, horizons: Sequence[int] = DEFAULT_HORIZONS, episodes: int = 200, seed: int = 0,
    log: Any = print,
) -> list[dict[str, Any]]:  # fmt: skip
    """The study of the module docstring; returns its rows (also written to ``out``)."""
    rows: list[dict[str, Any]] = []
    for scenario in SCENARIOS:
        vec = gym.make_vec(
            ENV_ID, num_envs=episodes, vectorization_mode="vector_entry_point", scenario=scenario
        )
        runs: list[tuple[str, int | None, Any]] = [
            ("oracle", None, OracleBound(vec)),
            ("eo", None, make_policy("eo", vec)),
            ("osa", None, make_policy("osa", vec)),
        ]
        runs += [(f"msa H={h}", h, make_policy("msa", vec, horizon=h)) for h in horizons]
        for name, h, policy in runs:
            cost = np.array([ep["cost"] for ep in run_batch(vec, policy, seed)])
            lo, hi = bootstrap_median_ci(cost)
            row = {
                "scenario": scenario, "policy": ORACLE_LABEL if name == "oracle" else name,
                "horizon_steps": h, "episodes": episodes, "median_J": float(np.median(cost)),
                "ci_low": lo, "ci_high": hi,
            }  # fmt: skip
            rows.append(row)
            log(f"{scenario} {row['policy']}: median J {row['median_J']:.3f} [{lo:.3f}, {hi:.3f}]")
        vec.close()
    fig = figure(rows)  # drawn before anything is written: a failure leaves no partial set
    write_study(out, "horizon", rows, {"env_id": ENV_ID, "seeds": [seed, seed + episodes - 1]}, fig)
    return rows


def figure(rows: list[dict[str, Any]]) -> Any:
    """The figure of the module docstring from the study's rows (a matplotlib Figure)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import LogLocator, StrMethodFormatter

    fig = Figure(figsize=(10, 4.6), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(SCENARIOS), sharey=False)
    styles = {"eo": ("tab:red", "--"), "osa": ("tab:orange", "-."), ORACLE_LABEL: ("k", ":")}
    for ax, scenario in zip(np.atleast_1d(axes), SCENARIOS, strict=True):
        mine = [r for r in rows if r["scenario"] == scenario]
        msa = [r for r in mine if r["horizon_steps"] is not None]
        h = np.array([r["horizon_steps"] for r in msa], dtype=float)
        med = np.array([r["median_J"] for r in msa])
        err = np.array([[m - r["ci_low"], r["ci_high"] - m] for m, r in zip(med, msa, strict=True)])
        ax.errorbar(h, med, yerr=err.T, marker="o", capsize=3, color="tab:blue", label="msa")
        for r in mine:
            if r["horizon_steps"] is None:
                color, style = styles[r["policy"]]
                ax.axhline(r["median_J"], color=color, linestyle=style, label=r["policy"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("maneuver horizon H [steps of 0.1 s]")
        ax.set_ylabel("median J (95 % CI)")
        ax.set_title(f"rendezvous, {scenario} scenario ({msa[0]['episodes']} episodes)")
        ax.grid(True, which="both", alpha=0.3)
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(StrMethodFormatter("{x:g}"))
        ax.yaxis.set_minor_formatter("")
    handles, labels = np.atleast_1d(axes)[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9)
    return fig


__all__ = ["DEFAULT_HORIZONS", "figure", "horizon_study"]
