"""Step cost of each filter (``filter`` config key) against the paper's EKF, in one process.

Usage: ``python benchmarks/bench_filters.py [--steps 20000] [--repeats 5] [--n 1024]
[--record PATH]``

Prints a markdown table: microseconds per single-env step (``gymnasium.make``, pre-drawn random
actions) and per env-step of the native batched env of ``--n`` envs (EO deciding, batched),
for every mission and each of its filters (``Mission.filter_names``: the moving target's are
the 6-state ones), with each filter's ratio to the EKF's (the aim: at most 2x). Each figure
is the best of ``--repeats`` interleaved runs. The suite only checks that the script runs:
timings are never tested.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from collections.abc import Callable

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_step import env_step_us, interleaved_best, vector_step_us  # noqa: E402

import vision_guidance_env  # noqa: E402
from train.bench_tables import Recorder, Table  # noqa: E402

ENVS = (
    "VisionGuidance/Rendezvous-v0",
    "VisionGuidance/ObstacleAvoidance-v0",
    "VisionGuidance/MovingTarget-v0",
)


def filter_names(env_id: str) -> tuple[str, ...]:
    """The mission's filters, the EKF first."""
    return vision_guidance_env.mission_class(env_id).filter_names()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--n", type=int, default=1024, help="batched env size")
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    recorder = Recorder("bench_filters.py", argv)
    vec_steps = max(2, args.steps // args.n) * 10  # a few hundred batched steps
    cases: dict[str, Callable[[], float]] = {}
    for env_id in ENVS:
        for name in filter_names(env_id):
            cases[f"{env_id}|single|{name}"] = lambda e=env_id, f=name: env_step_us(
                e, args.steps, filter=f, scenario="random"
            )
            cases[f"{env_id}|batched|{name}"] = lambda e=env_id, f=name: vector_step_us(
                e, args.n, "vector_entry_point", vec_steps, "eo", filter=f, scenario="random"
            )
    best = interleaved_best(cases, args.repeats)
    rows = []
    for env_id in ENVS:
        s0, b0 = best[f"{env_id}|single|ekf"], best[f"{env_id}|batched|ekf"]
        for name in filter_names(env_id):
            s, b = best[f"{env_id}|single|{name}"], best[f"{env_id}|batched|{name}"]
            rows.append([env_id.split("/")[1], name, f"{s:.1f}", f"{s / s0:.2f}", f"{b:.3f}",
                         f"{b / b0:.2f}"])  # fmt: skip
    columns = ["env", "filter", "single step [us]", "x EKF",
               f"batched N={args.n}, EO [us/env-step]", "x EKF"]  # fmt: skip
    table = Table("filters", columns, rows)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, numpy {np.__version__}; best of {args.repeats} runs\n"
    )
    print(table.markdown())
    if args.record:
        setup = (
            f"best of {args.repeats} interleaved runs: {args.steps} single-env steps (random "
            f"actions, random distribution), {vec_steps} steps of the batched env of {args.n}"
        )
        recorder.write(args.record, setup, [table])


if __name__ == "__main__":
    main()
