"""Training variants over several seeds, and their table: the ablations the README reports.

``python -m train.ablation run --env ENV --agent AGENT --variants A B --seeds 0 1 2 --out DIR``
trains each variant of ``train/hyperparams/ablation.yml`` (a name, the hyperparameter
overrides on top of ``ppo.yml``, a note) with each seed, one run after the other, into
``DIR/<variant>/<Env>/ppo-<agent>_seed<S>``; ``python -m train.ablation report DIR`` prints
the markdown table of every variant found there: per scenario the median over seeds of the
per-seed final median J (``final_eval.json``: seeds 20000-20099) with its min-max across
seeds, the steps, each seed's step of the best evaluation (the checkpoint kept) and the
training wall time (median over seeds).
"""

from __future__ import annotations

import argparse
import json
import sys
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from train.parsing import run_folder, run_folder_parts


def load_variants() -> dict[str, dict[str, Any]]:
    """The variants of ``train/hyperparams/ablation.yml``: name -> {overrides, note}."""
    import yaml

    text = resources.files("train").joinpath("hyperparams/ablation.yml").read_text()
    table: dict[str, dict[str, Any]] = yaml.safe_load(text)
    return table


def _overrides(variant: dict[str, Any]) -> list[str]:
    return [f"{k}={v!r}" for k, v in (variant.get("overrides") or {}).items()]


def cmd_run(args: argparse.Namespace) -> int:
    """Train every variant x seed (skipping runs whose final_eval.json exists; an unfinished
    run with a checkpoint is resumed)."""
    from train.ppo import load_hyperparams, resumable, train

    variants = load_variants()
    unknown = [v for v in args.variants if v not in variants]
    if unknown:
        print(
            f"error: unknown variant(s) {unknown}; choose from {sorted(variants)}", file=sys.stderr
        )
        return 2
    plans = []
    for name in args.variants:  # check every configuration before any training
        try:
            hp = load_hyperparams(args.env, args.agent, False, _overrides(variants[name]))
        except ValueError as exc:
            print(f"error: variant {name!r}: {exc}", file=sys.stderr)
            return 2
        plans.append((name, hp))
    for name, hp in plans:
        for seed in args.seeds:
            out = Path(args.out) / name
            run = run_folder(out, args.env, args.agent, seed)
            if (run / "final_eval.json").exists() and (run / "meta.json").exists():
                print(f"{run}: done already", flush=True)
                continue
            train(args.env, args.agent, seed, dict(hp), out, False, resume=resumable(run))
            final = json.loads((run / "final_eval.json").read_text())
            print(
                f"{run}: paper {final['paper']['median_cost']:.4g}, "
                f"random {final['random']['median_cost']:.4g}",
                flush=True,
            )
    return 0


def _cell(values: list[float]) -> str:
    if not values:
        return "-"
    fmt = "{:.3g}".format
    if len(values) == 1:
        return fmt(values[0])
    return f"{fmt(float(np.median(values)))} ({fmt(min(values))}-{fmt(max(values))})"


def summarise(root: Path) -> list[dict[str, Any]]:
    """One row per (variant, env, agent) under ``root``, from the runs' JSON files."""
    rows = []
    for variant in sorted(p for p in root.iterdir() if p.is_dir()):
        groups: dict[tuple[str, str], list[Path]] = {}
        for run in sorted(variant.glob("*/ppo-*_seed*")):
            if (run / "final_eval.json").exists() and (run / "meta.json").exists():
                agent = "ppo-" + run_folder_parts(run.name)[0]
                groups.setdefault((run.parent.name, agent), []).append(run)
        for (env, agent), runs in groups.items():
            finals = [json.loads((r / "final_eval.json").read_text()) for r in runs]
            metas = [json.loads((r / "meta.json").read_text()) for r in runs]
            rows.append(
                {
                    "variant": variant.name,
                    "env": env,
                    "agent": agent,
                    "seeds": [int(run_folder_parts(r.name)[1]) for r in runs],
                    "paper": [f["paper"]["median_cost"] for f in finals],
                    "random": [f["random"]["median_cost"] for f in finals],
                    "eo": (
                        finals[0]["paper"]["eo_median_cost"],
                        finals[0]["random"]["eo_median_cost"],
                    ),
                    "osa": (
                        finals[0]["paper"]["osa_median_cost"],
                        finals[0]["random"]["osa_median_cost"],
                    ),
                    "steps": float(np.median([m["timesteps"] for m in metas])),
                    "best_at": [_best_step(r) for r in runs],
                    "wall": float(np.median([m["wall_time_s"] for m in metas])),
                }
            )
    return rows


def _best_step(run: Path) -> int:
    """Env steps of a run's best evaluation (the checkpoint kept), from evaluations.csv."""
    import csv

    rows = list(csv.DictReader((run / "evaluations.csv").open()))
    best = min(rows, key=lambda r: float(r["median_cost"]))
    return int(float(best["timesteps"]))


def cmd_report(args: argparse.Namespace) -> int:
    """The markdown table of the runs under ``args.root``."""
    root = Path(args.root)
    if not root.is_dir():
        print(f"error: no folder {str(root)!r}", file=sys.stderr)
        return 2
    rows = summarise(root)
    if not rows:
        print(f"error: no finished runs under {str(root)!r}", file=sys.stderr)
        return 2
    notes = load_variants()
    print("| variant | env, agent | seeds | paper J | random J | steps | best at | wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        seeds = ",".join(map(str, r["seeds"]))
        print(
            f"| {r['variant']} | {r['env']}, {r['agent']} | {seeds} | {_cell(r['paper'])} | "
            f"{_cell(r['random'])} | {r['steps']:,.0f} | "
            f"{'/'.join(f'{b / 1e6:.2g}M' for b in r['best_at'])} | {r['wall']:.0f} |"
        )
    print("\nEO / OSA on the same seeds: " + "; ".join(
        sorted({f"{r['env']}: paper {r['eo'][0]:.3g} / {r['osa'][0]:.3g}, random "
                f"{r['eo'][1]:.3g} / {r['osa'][1]:.3g}" for r in rows})
    ))  # fmt: skip
    for name in sorted({r["variant"] for r in rows}):
        if name in notes:
            print(f"- {name}: {notes[name].get('note', '')}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m train.ablation {run, report}``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="train variants x seeds")
    run.add_argument("--env", required=True)
    run.add_argument("--agent", default="residual", choices=["plain", "residual"])
    run.add_argument("--variants", nargs="+", required=True)
    run.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    run.add_argument("--out", default="runs/ablation")
    run.set_defaults(func=cmd_run)
    rep = sub.add_parser("report", help="markdown table of the runs in a folder")
    rep.add_argument("root")
    rep.set_defaults(func=cmd_report)
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    rc: int = args.func(args)
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
