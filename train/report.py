"""The compact tables of ``vision-guidance report`` and the docs: median [95 % CI] per policy
from the summaries ``evaluate`` writes (``PolicyResult.summary``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

import vision_guidance_env
from train.parsing import run_folder_parts

REPORT_COLUMNS = {
    "tracking": ["miss_distance", "terminal_cost", "control_cost", "cost"],
    "avoidance": [
        "cost_paper",
        "safety_cost",
        "cost",
        "min_obstacle_distance",
        "violation_rate",
    ],
}


REPORT_EXTRA = ["final_velocity_error"]
"""Columns a mission reports on top of its kind's (the moving target's velocity estimate)."""


def report_lines(meta: dict[str, Any], decision: bool = False) -> list[str]:
    """The markdown table of one summary file of ``evaluate`` (``meta``: its JSON, with
    ``env_id`` and ``summary``, one entry per policy): a row per law, a row per trained agent
    over its seeds (the median over seeds of each seed's median, with the lowest and highest
    seed's), the gap to the oracle when the oracle and EO are in it, and a line naming every
    seed's median J; ``decision``: with the decision time [us per step and env].

    Raises:
        ValueError: an agent's training seed listed twice, or a summary without a column the
            mission reports.
    """
    from train.evaluate import _fmt
    from train.metrics import METRICS, VIOLATION_HEADER

    mission = vision_guidance_env.mission_class(meta["env_id"])
    lines: list[str] = []
    out = lines.append

    cols = REPORT_COLUMNS["avoidance" if mission.avoids_points else "tracking"]
    cols = cols + [c for c in REPORT_EXTRA if c in meta["summary"][0]]
    if decision and all("decision_us" in m for m in meta["summary"]):
        cols = cols + ["decision_us"]
    names = [VIOLATION_HEADER if c == "violation_rate" else METRICS[c] for c in cols]
    grouped = rows(meta["summary"])
    # with the oracle and EO: the normalised gap (J - J_oracle) / (J_EO - J_oracle) of medians
    medians = {
        s["policy"]: s["cost"]["median"] for s in meta["summary"] if "cost" in s
    }  # fmt: skip
    bounds: tuple[float, float] | None = None
    if "oracle" in medians and "eo" in medians and medians["eo"] > medians["oracle"]:
        bounds = (medians["oracle"], medians["eo"])
    out("| policy | " + " | ".join(names) + " |" + (" gap to oracle |" if bounds else ""))
    out("|---" * (len(cols) + 1 + (1 if bounds else 0)) + "|")
    per_seed = []
    for name, members in grouped:
        gap = ""
        if bounds:
            j_med = float(np.median([m["cost"]["median"] for m in members]))
            gap = f" {(j_med - bounds[0]) / (bounds[1] - bounds[0]):.3f} |"
        if len(members) == 1:
            row = " | ".join(_report_cell(members[0], c) for c in cols)
            out(f"| {name} | {row} |{gap}")
            continue
        cells = [_seeds_cell([m.get(c) for m in members], c) for c in cols]
        out(f"| {name}, {len(members)} seeds | " + " | ".join(cells) + f" |{gap}")
        seeds = [_seed_of(m["policy"]) for m in members]
        costs = [_fmt(m["cost"]["median"]) for m in members]
        per_seed.append(f"{name} seeds {'/'.join(seeds)}: median J {' / '.join(costs)}")
    if per_seed:
        out(
            "\nRows over seeds: the median over the training seeds of each seed's median, "
            "(min-max across seeds). " + "; ".join(per_seed) + "."
        )
    return lines


def rows(summaries: list[dict[str, Any]]) -> list[tuple[str, list[dict[str, Any]]]]:
    """The table rows of ``summaries`` (``evaluate``'s, one per policy), in order: a law's
    summary is a row of its own, the training seeds of one trained agent (``ppo:`` run folders
    of one agent name in one parent folder) share a row; each row's label (``PPO <agent>
    (<steps> steps)`` for an agent, the oracle labelled a bound) and its summaries.

    Raises:
        ValueError: an agent's training seed listed twice.
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for j, summary in enumerate(summaries):  # a law: a row of its own
        key = (
            _agent_key(summary["policy"])
            if summary["policy"].startswith("ppo:")
            else ("", f"{summary['policy']}#{j}")
        )
        groups.setdefault(key, []).append(summary)
    labels = [
        f"PPO {agent}{_trained_steps(members)}" if folder else _law_label(agent.split("#")[0])
        for (folder, agent), members in groups.items()
    ]
    for (folder, agent), members in groups.items():
        seeds = [_seed_of(m["policy"]) for m in members]
        if folder and len(set(seeds)) < len(seeds):
            raise ValueError(f"{folder}: seed listed twice for {agent}: {seeds}")
    out = []
    for (key, members), label in zip(groups.items(), labels, strict=True):
        out.append((label if labels.count(label) == 1 else f"{label} ({key[0]})", members))
    return out


def _trained_steps(members: list[dict[str, Any]]) -> str:
    """`` (2.0M steps)``: the env-steps the agents of a row trained for (their run folders'
    ``meta.json``; a range when the seeds differ, nothing when no folder says)."""
    steps = []
    for m in members:
        try:
            meta = json.loads((Path(m["policy"][4:]) / "meta.json").read_text())
            steps.append(int(meta["timesteps"]))
        except (OSError, ValueError, KeyError, TypeError):
            return ""
    if not steps:
        return ""

    def short(n: int) -> str:
        return f"{n / 1e6:.1f}M" if n >= 1e6 else f"{n / 1e3:.0f}k" if n >= 1e3 else str(n)

    lo, hi = short(min(steps)), short(max(steps))
    return f" ({lo} steps)" if lo == hi else f" ({lo}-{hi} steps)"


def _law_label(name: str) -> str:
    """A law's row name; the oracle's says it is a bound."""
    from policies.oracle import ORACLE_LABEL, ORACLE_NAME

    return ORACLE_LABEL if name == ORACLE_NAME else name


def _agent_key(policy: str) -> tuple[str, str]:
    """(run folder's parent, agent) of a ``ppo:DIR/ppo-<agent>_seed<S>`` policy: the seeds of
    one agent share it (the same agent name in two folders does not)."""
    run = Path(policy[4:])
    return str(run.parent), run_folder_parts(run.name)[0]


def _seed_of(policy: str) -> str:
    """The training seed of a ``ppo:`` policy's run folder (its name's ``_seed<S>``)."""
    return run_folder_parts(Path(policy[4:]).name)[1]


def _report_cell(summary: dict[str, Any], column: str) -> str:
    """One policy's cell: median [95 % CI] (the violation rate as a fraction)."""
    from train.evaluate import _fmt, single_value

    v = summary.get(column)
    if column == "violation_rate":
        from train.evaluate import _violation_cell

        return _violation_cell(summary)
    if v is None:
        raise ValueError(f"no {column!r} in the summary of {summary['policy']}")
    lo, hi = v["ci95"]
    if single_value(v):  # one value over the episodes (a batch's decision time)
        return _fmt(v["median"])
    return f"{_fmt(v['median'])} [{_fmt(lo)}, {_fmt(hi)}]"


def _seeds_cell(values: list[Any], column: str) -> str:
    """Several training seeds' cell: the median over seeds of their medians (min-max)."""
    from train.evaluate import _fmt

    if column == "violation_rate":
        if any(v is None for v in values):
            return "-"
        rates = [float(v) for v in values]
        return f"{np.median(rates):.2f} ({min(rates):.2f}-{max(rates):.2f})"
    medians = [float(v["median"]) for v in values]
    return f"{_fmt(float(np.median(medians)))} ({_fmt(min(medians))}-{_fmt(max(medians))})"
