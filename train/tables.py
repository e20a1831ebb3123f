"""The tables the docs show, each from committed cells (``train/results.py``).

``BLOCKS`` maps a block's name to its cells and its rendering. A page shows a block by
carrying its markers::

    <!-- generated: NAME (vision-guidance results --render) -->
    <!-- end: NAME -->

and ``vision-guidance results`` writes the rendering between them. Every cell is 1000
episodes, seeds 0-999 (the held-out blocks say their seeds). The blocks:

- ``headline``: the demo's policies on each mission and scenario (the README and home page);
- ``results/<Mission>/<scenario>``: every law and every shipped agent (all training seeds);
- ``tails/<Mission>/<scenario>``: the same policies' 95th percentile and worst episode;
- ``straight-in``: EO and OSA on the rendezvous with V_v(0) = [10, 2, 2];
- ``pareto/<filter>/<scenario>``: EO's family on the obstacle mission (its paper law, the fixed
  margins, the chance-constrained cone; ``train.pareto.settings``) with one filter;
- ``cone-held-out``: the cone's chosen settings on held-out seeds;
- ``consistency/<Mission>``: the filters' consistency test (``train.consistency``);
- ``horizon/<scenario>``: msa's maneuver horizon on the rendezvous (``train.horizon``);
- ``best``: each mission and scenario's best law and best agent kind (its worst seed);
- ``who-wins/<Mission>``: each scenario's policies ranked by median J.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from train.results import ROOT, Cell, summary_of


@dataclass(frozen=True)
class Block:
    """A generated table: the cells it reads and its markdown (ending in a newline)."""

    cells: Callable[[], list[Cell]]
    render: Callable[[], str]


def _mission(env_id: str) -> str:
    return env_id.split("/")[-1]


def _seeds(cell: Cell) -> str:
    return f"seeds {cell.seed}-{cell.seed + cell.episodes - 1}"


def _summaries(cells: list[Cell]) -> list[dict[str, Any]]:
    """The cells' summaries with each agent's folder as a path the report can open."""
    out = []
    for cell in cells:
        summary = dict(summary_of(cell))
        if cell.policy.startswith("ppo:"):
            summary["policy"] = "ppo:" + str(ROOT / cell.policy[4:])
        out.append(summary)
    return out


# --------------------------------------------------------------------------------------------
# the demo's and every law's tables
# --------------------------------------------------------------------------------------------
def policy_cells(env_id: str, scenario: str, full: bool) -> list[Cell]:
    """The demo's policies (``full``: every law and every shipped agent) on one mission and
    scenario."""
    from train.demo import demo_policies, env_kwargs_of

    config = env_kwargs_of(scenario)
    return [Cell.of(env_id, config, spec) for spec in demo_policies(env_id, full=full)]


def _headline_cells() -> list[Cell]:
    from train.demo import DEMO_ENVS, SCENARIOS

    return [c for e in DEMO_ENVS for s in SCENARIOS for c in policy_cells(e, s, full=False)]


def _headline() -> str:
    """Per mission, each demo policy's median J [95 % CI] per scenario (the obstacle mission:
    J_t + J_c and the share of runs nearer an obstacle than d_min)."""
    from train.demo import DEMO_ENVS, SCENARIOS, headline, markdown_rows
    from train.demo import Cell as DemoCell

    demo_cells = []
    for env_id in DEMO_ENVS:
        for scenario in SCENARIOS:
            cells = policy_cells(env_id, scenario, full=False)
            stored = [_Stored(s) for s in _summaries(cells)]
            demo_cells.append(DemoCell(env_id, scenario, stored))
    first = _headline_cells()[0]
    parts = []
    for title, header, rows in headline(demo_cells):
        parts.append(f"**{title.split(' (')[0]}** ({_seeds(first)}): median [95 % CI]\n")
        parts.append(markdown_rows(header, rows) + "\n")
    return "\n".join(parts).rstrip() + "\n"


class _Stored:
    """A stored summary in the place of a ``PolicyResult`` (``name``, ``summary()``)."""

    def __init__(self, summary: dict[str, Any]) -> None:
        self.name = summary["policy"]
        self._summary = summary

    def summary(self) -> dict[str, Any]:
        return self._summary


def _report(cells: list[Cell]) -> str:
    """``vision-guidance report``'s table of ``cells`` (one mission and config)."""
    from train.report import report_lines

    meta = {"env_id": cells[0].env_id, "summary": _summaries(cells)}
    return (
        f"{cells[0].episodes} episodes, {_seeds(cells[0])}:\n\n"
        + "\n".join(report_lines(meta)).strip("\n")
        + "\n"
    )


def _tails(env_id: str, scenario: str) -> str:
    """Each policy's median, 95th percentile and worst episode of J and of the miss (the
    obstacle mission: of J_t + J_c and of the closest approach, whose worst is its least);
    an agent's row per training seed."""
    from train.demo import label, significant
    from train.metrics import METRICS

    cells = policy_cells(env_id, scenario, full=True)
    avoids = "violation_rate" in summary_of(cells[0])
    metrics = ("cost_paper", "min_obstacle_distance") if avoids else ("cost", "miss_distance")
    head = " | ".join(f"{METRICS[m]}: median / {'5' if m.startswith('min') else '95'} % / worst"
                      for m in metrics)  # fmt: skip
    lines = [f"| policy | {head} |", "|---|---|---|"]
    for cell, s in zip(cells, _summaries(cells), strict=True):
        parts = []
        for m in metrics:
            low = m.startswith("min")  # a clearance: its bad tail is its low end
            v = s[m]
            tail, worst = (v["p05"], v["min"]) if low else (v["p95"], v["max"])
            parts.append(f"{significant(v['median'])} / {significant(tail)} / {significant(worst)}")
        lines.append(f"| {label(cell.policy)} | " + " | ".join(parts) + " |")
    return f"{_seeds(cells[0])}:\n\n" + "\n".join(lines) + "\n"


def _straight_in_cells() -> list[Cell]:
    config = {"initial_velocity": [10.0, 2.0, 2.0]}
    return [Cell.of("VisionGuidance/Rendezvous-v0", config, p) for p in ("eo", "osa")]


# --------------------------------------------------------------------------------------------
# the obstacle mission's safety against cost
# --------------------------------------------------------------------------------------------
PARETO_FILTERS = ("ekf", "iekf", "bank")
"""The filters of the Pareto tables (the paper's EKF, the iterated EKF, the range bank)."""


def _config(scenario: str, filter_name: str) -> dict[str, Any]:
    from train.demo import env_kwargs_of

    config = env_kwargs_of(scenario)
    return config if filter_name == "ekf" else {**config, "filter": filter_name}


def pareto_cells(filter_name: str, scenario: str, law: str = "eo") -> list[Cell]:
    """``law``'s family of the Pareto study (``train.pareto.settings``) with one filter."""
    from train.pareto import ENV_ID, settings

    return [
        Cell.of(ENV_ID, _config(scenario, filter_name), name, options)
        for _, name, options in settings()
        if name == law
    ]


def _pareto(filter_name: str, scenario: str) -> str:
    from train.pareto import markdown, row_of, settings

    cells = pareto_cells(filter_name, scenario)
    families = [(f, n, o) for f, n, o in settings() if n == "eo"]
    rows = [
        row_of(s, scenario, filter_name, f, n, o)
        for s, (f, n, o) in zip(_summaries(cells), families, strict=True)
    ]
    return f"{_seeds(cells[0])}:\n\n{markdown(rows, scenario)}\n"


HELD_OUT = 5000
"""The first of the held-out seeds of the cone's chosen settings (chosen on seeds 0-999)."""


def _held_out_cells() -> list[Cell]:
    from train.pareto import ENV_ID

    cells = []
    for seed in (0, HELD_OUT):
        for scenario in ("paper", "random"):
            cells += [Cell.of(ENV_ID, _config(scenario, "ekf"), p, seed=seed)
                      for p in ("eo-cc", "osa-cc")]  # fmt: skip
        for filter_name in ("iekf", "idp"):
            cells.append(
                Cell.of(ENV_ID, _config("random", filter_name), "eo", {"confidence": 10.0},
                        seed=seed)
            )  # fmt: skip
    return cells


def _held_out() -> str:
    from policies.scripted import CC_CONFIDENCE
    from train.demo import significant

    lines = [
        "| law | k | filter | scenario | seeds | violations [Wilson 95 %, %] | "
        "median J_t+J_c [95 %] |",
        "|---|---|---|---|---|---|---|",
    ]
    for cell, s in zip(_held_out_cells(), _summaries(_held_out_cells()), strict=True):
        config = cell.env_kwargs
        k = dict(cell.options).get("confidence", CC_CONFIDENCE)
        law = "eo-cc" if cell.policy == "eo" else cell.policy
        lo, hi = s["violation_ci95"]
        n = round(s["violation_rate"] * s["episodes"])
        paper = s["cost_paper"]
        lines.append(
            f"| {law} | {k:g} | {config.get('filter', 'ekf')} | "
            f"{config.get('scenario', 'paper')} | {cell.seed}-{cell.seed + cell.episodes - 1} | "
            f"{n} in {s['episodes']} [{100 * lo:.2f}, {100 * hi:.2f}] | "
            f"{significant(paper['median'])} [{significant(paper['ci95'][0])}, "
            f"{significant(paper['ci95'][1])}] |"
        )
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# who wins where
# --------------------------------------------------------------------------------------------
def _who_wins(env_id: str) -> str:
    """Each scenario's policies (every law, every agent over its seeds) ranked by median J;
    an agent's J is the median over its seeds with the lowest and highest seed's; on the
    obstacle mission the share of runs violating d_min beside it."""
    import numpy as np

    from train.demo import SCENARIOS, significant
    from train.report import rows

    columns = []
    for scenario in SCENARIOS:
        ranked = []
        for label, members in rows(_summaries(policy_cells(env_id, scenario, full=True))):
            costs = [m["cost"]["median"] for m in members]
            text = f"{label} {significant(float(np.median(costs)))}"
            if len(members) > 1:
                text += f" ({significant(min(costs))}-{significant(max(costs))})"
            if "violation_rate" in members[0]:
                rate = float(np.median([m["violation_rate"] for m in members]))
                text += f", {100 * rate:.0f} %"
            ranked.append((float(np.median(costs)), text))
        columns.append([t for _, t in sorted(ranked, key=lambda r: r[0])])
    header = (
        "| rank | "
        + " | ".join("paper scenario" if s == "paper" else "random distribution" for s in SCENARIOS)
        + " |"
    )
    lines = [header, "|---" * (len(SCENARIOS) + 1) + "|"]
    for i in range(max(len(c) for c in columns)):
        cells = [c[i] if i < len(c) else "" for c in columns]
        lines.append(f"| {i + 1} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


SAFE_RATE = 0.01
"""Largest share of runs violating d_min of a policy that counts on the obstacle mission in
``best``."""


def _best_cells() -> list[Cell]:
    """Every mission and scenario's policies (``policy_cells``, full), and on the obstacle
    mission EO's Pareto families with each of ``PARETO_FILTERS`` too."""
    from train.demo import DEMO_ENVS, SCENARIOS
    from train.pareto import ENV_ID

    cells = [c for e in DEMO_ENVS for s in SCENARIOS for c in policy_cells(e, s, full=True)]
    if ENV_ID in DEMO_ENVS:
        cells += [c for f in PARETO_FILTERS for s in SCENARIOS for c in pareto_cells(f, s)]
    return cells


def _law_name(cell: Cell) -> str:
    """A law's cell as the tables name it: the law (a Pareto setting by its family: ``-cc``
    with its k, ``-margin`` with its margin), its filter if not the EKF."""
    from train.demo import label

    options = dict(cell.options)
    name, extra = label(cell.policy), []
    if "confidence" in options:
        name, extra = f"{cell.policy}-cc", [f"k = {options['confidence']:g}"]
    elif "margin" in options:
        name, extra = f"{cell.policy}-margin", [f"{options['margin']:g} ft"]
    filter_name = cell.env_kwargs.get("filter", "ekf")
    if filter_name != "ekf":
        extra.append(f"{filter_name} filter")
    return name + (f" ({', '.join(extra)})" if extra else "")


def _best() -> str:
    """For each mission and scenario the best law and the best agent kind by median J (the
    obstacle mission: J_t + J_c, among those whose share of runs violating d_min is at most
    ``SAFE_RATE``), an agent kind counted by its worst training seed (its highest median, its
    highest violation rate); the oracle is a bound, not a law, and is left out. The lower of
    the two wins where their 95 % CIs are apart."""
    from train.demo import DEMO_ENVS, SCENARIOS, significant
    from train.report import rows

    def safe(s: dict[str, Any]) -> bool:  # no violation rate: a mission without obstacles
        return s.get("violation_rate", 0.0) <= SAFE_RATE

    def text(name: str, s: dict[str, Any], metric: str) -> str:
        v = s[metric]
        out = f"{name}: {significant(v['median'])} [{significant(v['ci95'][0])}, "
        out += f"{significant(v['ci95'][1])}]"
        if "violation_rate" in s:
            out += f", {100 * s['violation_rate']:.1f} % violating"
        return out

    lines = [
        "| mission | scenario | best law: median [95 % CI] | best agent kind, its worst seed: "
        "median [95 % CI] | lower |",
        "|---|---|---|---|---|",
    ]
    all_cells = _best_cells()
    summaries = dict(zip(map(id, all_cells), _summaries(all_cells), strict=True))
    for env_id in DEMO_ENVS:
        for scenario in SCENARIOS:
            config = policy_cells(env_id, scenario, full=True)[0].env_kwargs
            cells = [c for c in all_cells if c.env_id == env_id
                     and c.env_kwargs.get("scenario") == config.get("scenario")]  # fmt: skip
            first = summaries[id(cells[0])]
            avoid = "violation_rate" in first
            metric = "cost_paper" if avoid else "cost"

            laws = [(c, summaries[id(c)]) for c in cells
                    if not c.policy.startswith("ppo:") and c.policy != "oracle"]  # fmt: skip
            laws = [(c, s) for c, s in laws if safe(s)]
            agents = [c for c in cells if c.policy.startswith("ppo:")]
            kinds = []
            for label, members in rows([summaries[id(c)] for c in agents]):
                worst = max(members, key=lambda m: m[metric]["median"])
                if all(safe(m) for m in members):
                    kinds.append((label, worst))
            law = min(laws, key=lambda cs: cs[1][metric]["median"], default=None)
            agent = min(kinds, key=lambda ks: ks[1][metric]["median"], default=None)
            law_text = "none" if law is None else text(_law_name(law[0]), law[1], metric)
            agent_text = "none" if agent is None else text(agent[0], agent[1], metric)
            if law is None or agent is None:
                lower = (
                    "law"
                    if agent is None and law is not None
                    else ("agent" if agent is not None else "-")
                )
            else:
                (l_lo, l_hi), (a_lo, a_hi) = law[1][metric]["ci95"], agent[1][metric]["ci95"]
                lower = "law" if l_hi < a_lo else "agent" if a_hi < l_lo else "within CIs"
            head = f"{_mission(env_id).removesuffix('-v0')}"
            if avoid:
                head += " (J_t+J_c)"
            lines.append(f"| {head} | {scenario} | {law_text} | {agent_text} | {lower} |")
    first_cell = all_cells[0]
    note = (f"\nOn the obstacle mission only policies with at most {100 * SAFE_RATE:g} % of runs "
            "violating d_min count (\"none\": no such policy); its laws include EO's Pareto "
            "settings with each filter, the best of which is chosen on these seeds, not held "
            "out.")  # fmt: skip
    return f"{_seeds(first_cell)}:\n\n" + "\n".join(lines) + "\n" + note + "\n"


# --------------------------------------------------------------------------------------------
# the filters' consistency and msa's horizon
# --------------------------------------------------------------------------------------------
def consistency_cells(env_id: str) -> list[Cell]:
    """The consistency test's runs on one mission (``train.consistency``): every scenario,
    filter and policy, with the env's diagnostics (the NEES) on."""
    from train import consistency

    return [
        Cell.of(env_id, {"scenario": s, "filter": f, "diagnostics": True}, p)
        for s in consistency.SCENARIOS
        for f in consistency.mission_filters(env_id)
        for p in consistency.POLICIES
    ]


def _consistency(env_id: str) -> str:
    from train import consistency

    rows = []
    for cell, summary in zip(consistency_cells(env_id), _summaries(consistency_cells(env_id)),
                             strict=True):  # fmt: skip
        config = cell.env_kwargs
        steps = summary["nees_steps"]
        rows.append(
            consistency.row_of(
                summary, steps, env_id, config["scenario"], config["filter"], cell.policy
            )
        )
    first = consistency_cells(env_id)[0]
    return f"{_seeds(first)}:\n\n{consistency.consistency_markdown(rows)}\n"


def horizon_cells(scenario: str) -> list[Cell]:
    """msa's maneuver horizons on the rendezvous (``train.horizon``) beside the oracle, EO and
    OSA."""
    from train.demo import env_kwargs_of
    from train.horizon import DEFAULT_HORIZONS, ENV_ID

    config = env_kwargs_of(scenario)
    cells = [Cell.of(ENV_ID, config, p) for p in ("oracle", "eo", "osa")]
    return cells + [Cell.of(ENV_ID, config, "msa", {"horizon": h}) for h in DEFAULT_HORIZONS]


def _horizon(scenario: str) -> str:
    from train.demo import label, significant

    lines = ["| policy | maneuver horizon H [steps] | median J [95 % CI] |", "|---|---|---|"]
    cells = horizon_cells(scenario)
    for cell, s in zip(cells, _summaries(cells), strict=True):
        h = dict(cell.options).get("horizon")
        lo, hi = s["cost"]["ci95"]
        median = significant(s["cost"]["median"])
        lines.append(
            f"| {label(cell.policy)} | {'' if h is None else h} | {median} "
            f"[{significant(lo)}, {significant(hi)}] |"
        )
    return f"{_seeds(cells[0])}:\n\n" + "\n".join(lines) + "\n"


def _mission_cells(env_id: str) -> list[Cell]:
    from train.demo import SCENARIOS

    return [c for s in SCENARIOS for c in policy_cells(env_id, s, full=True)]


def _full_report(env_id: str, scenario: str) -> str:
    return _report(policy_cells(env_id, scenario, full=True))


def _blocks() -> dict[str, Block]:
    from functools import partial

    from train.demo import DEMO_ENVS, SCENARIOS

    blocks = {"headline": Block(_headline_cells, _headline)}
    for env_id in DEMO_ENVS:
        for scenario in SCENARIOS:
            blocks[f"results/{_mission(env_id)}/{scenario}"] = Block(
                partial(policy_cells, env_id, scenario, True),
                partial(_full_report, env_id, scenario),
            )
            blocks[f"tails/{_mission(env_id)}/{scenario}"] = Block(
                partial(policy_cells, env_id, scenario, True),
                partial(_tails, env_id, scenario),
            )
    blocks["straight-in"] = Block(_straight_in_cells, lambda: _report(_straight_in_cells()))
    for filter_name in PARETO_FILTERS:
        for scenario in SCENARIOS:
            blocks[f"pareto/{filter_name}/{scenario}"] = Block(
                partial(pareto_cells, filter_name, scenario),
                partial(_pareto, filter_name, scenario),
            )
    blocks["cone-held-out"] = Block(_held_out_cells, _held_out)
    for env_id in DEMO_ENVS:
        blocks[f"consistency/{_mission(env_id)}"] = Block(
            partial(consistency_cells, env_id), partial(_consistency, env_id)
        )
    for scenario in SCENARIOS:
        blocks[f"horizon/{scenario}"] = Block(
            partial(horizon_cells, scenario), partial(_horizon, scenario)
        )
    blocks["best"] = Block(_best_cells, _best)
    for env_id in DEMO_ENVS:
        blocks[f"who-wins/{_mission(env_id)}"] = Block(
            partial(_mission_cells, env_id), partial(_who_wins, env_id)
        )
    from train.agent_tables import blocks as agent_blocks

    blocks.update(agent_blocks())
    from train.bench_tables import blocks as bench_blocks

    blocks.update(bench_blocks())
    return blocks


BLOCKS: dict[str, Block] = _blocks()
"""Every generated block by name."""
