"""``vision-guidance demo``: the laws a user compares first on every mission, then a report.

The quick demo (the default, ``make demo``): on each mission and scenario (paper, random),
``DEMO_EPISODES`` episodes on the seeds ``seed .. seed + N - 1`` (the same episodes for every
policy: common random numbers), the laws of ``QUICK_LAWS`` and one shipped PPO agent of each
kind (``QUICK_AGENT_SEED``); then the paper's figures, the learning curves, and one report
(``report.md`` and ``report.html`` with the figures inline). The full demo (``--full``,
``make demo-full``) scores every law of ``FULL_LAWS`` and every shipped agent, as the
project's long-form tables do.
"""

from __future__ import annotations

import base64
import datetime
import html
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import vision_guidance_env

DEMO_ENVS = (
    "VisionGuidance/Rendezvous-v0",
    "VisionGuidance/ObstacleAvoidance-v0",
    "VisionGuidance/MovingTarget-v0",
)

SCENARIOS = ("paper", "random")
"""The scenarios of every mission: the paper's geometry and the random distribution."""

DEMO_EPISODES = 200
"""Episodes per mission, scenario and policy of the quick demo."""

QUICK_LAWS = {
    "lq": ("oracle", "eo", "osa", "msa", "msa_net"),
    "avoidance": ("eo", "osa", "eo-cc"),
}
"""The quick demo's laws: on the missions with an LQ goal (the rendezvous, the moving target)
the perfect-information bound, the paper's EO and OSA, the multi-step law msa and its network
msa_net (ours); on the obstacle mission EO, OSA and the chance-constrained cone eo-cc (ours)."""

FULL_LAWS = {
    "lq": ("oracle", "eo", "osa", "aopt", "dopt", "perp", "msa", "msa20", "msa_net"),
    "avoidance": (
        "eo", "osa", "aopt", "dopt", "perp", "eo-margin", "osa-margin", "eo-cc", "osa-cc",
    ),
}  # fmt: skip
"""The full demo's laws (every law that plans for the mission)."""

QUICK_AGENT_SEED = "0"
"""The training seed of the one shipped agent per kind the quick demo scores."""


def mission_kind(env_id: str) -> str:
    """``"avoidance"`` for a mission that avoids its points, ``"lq"`` otherwise."""
    return "avoidance" if vision_guidance_env.mission_class(env_id).avoids_points else "lq"


def shipped_agents(env_id: str, seed: str | None = None) -> list[str]:
    """``ppo:RUN_DIR`` specs of the agents shipped in ``agents/`` for ``env_id`` (of the
    training ``seed`` only, if given), in name order."""
    from train.parsing import run_folder_parts

    root = Path(__file__).resolve().parents[1] / "agents" / env_id.split("/")[-1]
    runs = sorted(p for p in root.glob("ppo-*") if (p / "best_model.zip").exists())
    if seed is not None:
        runs = [p for p in runs if run_folder_parts(p.name)[1] == seed]
    return [f"ppo:{p}" for p in runs]


def demo_policies(env_id: str, full: bool, with_agents: bool = True) -> list[str]:
    """The policies the demo scores on ``env_id``: the laws, then the shipped agents."""
    laws = (FULL_LAWS if full else QUICK_LAWS)[mission_kind(env_id)]
    agents = shipped_agents(env_id, None if full else QUICK_AGENT_SEED) if with_agents else []
    return [*laws, *agents]


def env_kwargs_of(scenario: str) -> dict[str, Any]:
    """The env config of a scenario (the paper scenario is the default config)."""
    return {} if scenario == "paper" else {"scenario": scenario}


@dataclass
class Cell:
    """One evaluation of the demo: a mission and scenario, its policies' results."""

    env_id: str
    scenario: str
    results: list[Any] = field(default_factory=list)
    wall_s: float = 0.0
    paths: list[Path] = field(default_factory=list)


def label(spec: str) -> str:
    """A policy's row name in the demo's tables: ``PPO residual (seed 0)`` for a shipped
    agent, the oracle's label, or the law's name."""
    from train.evaluate import short_name
    from train.parsing import run_folder_parts

    if spec.startswith("ppo:"):
        agent, seed = run_folder_parts(Path(spec[4:]).name)
        return f"PPO {agent} (seed {seed})"
    return short_name(spec)


def significant(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, without an exponent below 1e7: 0.0123, 5.45,
    87.0, 48,200 (the headline's compact numbers; the figures' cost tables with 4)."""
    if not math.isfinite(x):
        return "nan"
    if x == 0.0:
        return "0"
    places = digits - 1 - math.floor(math.log10(abs(x)))
    r = round(x, places)
    if abs(r) >= 1e7:
        return f"{r:.{digits}g}"
    return f"{r:,.0f}" if places <= 0 else f"{r:.{places}f}"


def g3(x: float) -> str:
    """``significant(x, 3)``."""
    return significant(x, 3)


def _median_ci(summary: dict[str, Any], key: str) -> str:
    v = summary.get(key)
    if v is None:
        return "-"
    lo, hi = v["ci95"]
    return f"{g3(v['median'])} [{g3(lo)}, {g3(hi)}]"


def _rate_ci(summary: dict[str, Any]) -> str:
    rate = summary.get("violation_rate")
    if rate is None:
        return "-"
    lo, hi = summary["violation_ci95"]
    return f"{100 * rate:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def headline(cells: Sequence[Cell]) -> list[tuple[str, list[str], list[list[str]]]]:
    """The headline tables, one per mission: ``(title, header, rows)``. The LQ missions give
    each policy's median J [95 % CI] per scenario; the obstacle mission the paper's cost
    J_t + J_c and the share of runs that come nearer an obstacle than d_min [Wilson 95 %]."""
    tables = []
    for env_id in dict.fromkeys(c.env_id for c in cells):
        mine = [c for c in cells if c.env_id == env_id]
        avoid = mission_kind(env_id) == "avoidance"
        header = ["policy"]
        for c in mine:
            if avoid:
                header += [f"{c.scenario}: J_t+J_c", "d < d_min"]
            else:
                header += [f"{c.scenario}: J"]
        rows = []
        specs = [r.name for r in mine[0].results]
        for i, spec in enumerate(specs):
            row = [label(spec)]
            for c in mine:
                s = c.results[i].summary()
                row += (
                    [_median_ci(s, "cost_paper"), _rate_ci(s)] if avoid else [_median_ci(s, "cost")]
                )
            rows.append(row)
        n = mine[0].results[0].summary()["episodes"]
        tables.append((f"{env_id.split('/')[-1]} ({n} episodes per cell)", header, rows))
    return tables


def text_table(header: list[str], rows: list[list[str]]) -> str:
    """Columns padded to their widest cell (the terminal's table)."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])


def markdown_rows(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join([*lines, *("| " + " | ".join(r) + " |" for r in rows)])


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _markdown_to_rows(md: str) -> tuple[list[str], list[list[str]]]:
    """The header and rows of a markdown table (``|``-separated lines, the second a rule)."""
    lines = [ln.strip().strip("|").split(" | ") for ln in md.strip().splitlines()]
    return [c.strip() for c in lines[0]], [[c.strip() for c in ln] for ln in lines[2:]]


def write_report(
    out: Path, cells: Sequence[Cell], figures: Sequence[Path], meta: dict[str, Any]
) -> list[Path]:
    """``report.md`` and ``report.html`` (figures inline, as data) in ``out``: the headline
    tables, every cell's full table (median [95 % CI] (5-95 %) of each metric) and the
    figures. Returns the two paths."""
    from train.evaluate import markdown_table
    from train.files import atomic_write_text

    intro = (
        f"{meta['episodes']} episodes per mission, scenario and policy on the seeds "
        f"{meta['seed']}-{meta['seed'] + meta['episodes'] - 1} (the same episodes for every "
        f"policy); {meta['machine']}; {meta['wall_s']:.0f} s; `{meta['command']}`, "
        f"version {meta['version']}, {meta['date']}."
    )
    note = (
        "J = J_t + J_c (+ J_s on the obstacle mission) is the episode's cost (the return is "
        "-J); the CI is the bootstrap 95 % interval of the median; a violation is a run "
        "whose closest approach to an obstacle is below d_min, its interval Wilson's. The "
        "oracle reads the true state: a bound, not a policy."
    )
    md = ["# vision-guidance demo", "", intro, "", note, ""]
    body = [f"<h1>vision-guidance demo</h1><p>{html.escape(intro)}</p><p>{html.escape(note)}</p>"]
    md.append("## Headline")
    body.append("<h2>Headline</h2>")
    for title, header, rows in headline(cells):
        md += ["", f"### {title}", "", markdown_rows(header, rows)]
        body.append(f"<h3>{html.escape(title)}</h3>{_html_table(header, rows)}")
    md += ["", "## Every metric", ""]
    body.append("<h2>Every metric</h2>")
    for c in cells:
        table = markdown_table(c.results)
        title = f"{c.env_id}, {c.scenario} scenario ({c.wall_s:.0f} s)"
        md += [f"### {title}", "", "median [95 % CI] (5-95 %)", "", table, ""]
        header, rows = _markdown_to_rows(table)
        body.append(f"<h3>{html.escape(title)}</h3>{_html_table(header, rows)}")
    md += ["## Figures", ""]
    body.append("<h2>Figures</h2>")
    for path in figures:
        rel = path.relative_to(out)
        md += [f"![{path.stem}]({rel.as_posix()})", ""]
        data = base64.b64encode(path.read_bytes()).decode()
        body.append(
            f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(path.stem)}">'
            f"<figcaption>{html.escape(rel.as_posix())}</figcaption></figure>"
        )
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:0.5em 0 1.5em}"
        "td,th{border:1px solid #bbb;padding:3px 8px;font-size:13px;text-align:left}"
        "th{background:#eee}img{max-width:100%}figure{margin:1em 0}"
    )
    page = (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        f"<title>vision-guidance demo</title><style>{style}</style></head><body>"
        + "\n".join(body)
        + "</body></html>\n"
    )
    md_path, html_path = out / "report.md", out / "report.html"
    atomic_write_text(md_path, "\n".join(md) + "\n")
    atomic_write_text(html_path, page)
    return [md_path, html_path]


def learning_curve_path(fig_dir: Path, env_id: str) -> Path:
    """The learning-curve figure of ``env_id``'s shipped agents in ``fig_dir``
    (``rendezvous_learning_curve.png``, ``obstacleavoidance_...``, ``movingtarget_...``)."""
    return fig_dir / f"{env_id.split('/')[-1].split('-')[0].lower()}_learning_curve.png"


def figure_paths(fig_dir: Path) -> list[Path]:
    """Every file ``write_figures`` may write in ``fig_dir``."""
    from train.figures import FIGURES

    paths = [fig_dir / f"{m}_{f}.png" for m, figs in FIGURES.items() for f in figs]
    return paths + [learning_curve_path(fig_dir, env_id) for env_id in DEMO_ENVS]


def write_figures(
    fig_dir: Path, seed: int, update: Callable[[float], Any] | None = None, **env_kwargs: Any
) -> list[Path]:
    """The paper's figures (one seeded run per mission and law, ``train.figures``) and the
    learning curves of every mission's shipped agents; the paths written. ``update(1)`` after
    the paper's figures and after each mission's curves, if given."""
    from train.figures import learning_curve, make_figures

    figures = make_figures(fig_dir, seed=seed, **env_kwargs)
    if update is not None:
        update(1)
    for env_id in DEMO_ENVS:
        runs = [Path(s[4:]) for s in shipped_agents(env_id)]
        if runs:
            title = f"{env_id.split('/')[-1]}: PPO learning curves"
            figures.append(learning_curve(runs, learning_curve_path(fig_dir, env_id), title))
        if update is not None:
            update(1)
    return figures


def planned_outputs(out: Path, env_ids: Sequence[str]) -> list[Path]:
    """Every file the demo writes in ``out`` (checked before any work)."""
    from train.files import result_stem

    paths = [
        out / f"{result_stem(env_id, env_kwargs_of(s))}.{ext}"
        for env_id in env_ids
        for s in SCENARIOS
        for ext in ("csv", "json")
    ]
    return [*paths, *figure_paths(out / "figures"), out / "report.md", out / "report.html"]


def run_demo(
    out: Path,
    episodes: int,
    seed: int,
    full: bool,
    with_agents: bool,
    log: Callable[[str], None],
    progress: Callable[[float, str], Any],
    meta: dict[str, Any],
) -> tuple[list[Cell], list[Path]]:
    """Every cell's evaluation (results written as ``evaluate`` writes them), the figures and
    the report; ``(cells, paths written)``. ``progress(total, desc)`` is a context manager
    yielding ``update`` (``train.progress.progress``)."""
    from train.evaluate import evaluate, write_results
    from train.files import result_stem, results_meta

    t_start = time.perf_counter()
    cells: list[Cell] = []
    written: list[Path] = []
    for env_id in DEMO_ENVS:
        specs = demo_policies(env_id, full, with_agents)
        for scenario in SCENARIOS:
            kwargs = env_kwargs_of(scenario)
            cell = Cell(env_id, scenario)
            t0 = time.perf_counter()
            desc = f"{env_id.split('/')[-1]} {scenario}"
            with progress(episodes * len(specs), desc) as update:
                cell.results = evaluate(env_id, specs, episodes, seed, kwargs, update)
            cell.wall_s = time.perf_counter() - t0
            record = results_meta(env_id, kwargs, specs, episodes, seed, True, cell.wall_s)
            cell.paths = write_results(cell.results, out, result_stem(env_id, kwargs), record)
            written += cell.paths
            cells.append(cell)
            log(f"{desc}: {len(specs)} policies x {episodes} episodes in {cell.wall_s:.0f} s")
    fig_dir = out / "figures"
    t0 = time.perf_counter()
    with progress(len(DEMO_ENVS) + 1, "figures") as update:
        figures = write_figures(fig_dir, seed, update)
    log(f"figures: {len(figures)} in {time.perf_counter() - t0:.0f} s")
    written += figures
    meta = {**meta, "wall_s": time.perf_counter() - t_start, "episodes": episodes, "seed": seed}
    meta.setdefault("date", datetime.date.today().isoformat())
    written += write_report(out, cells, figures, meta)
    return cells, written
