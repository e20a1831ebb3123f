"""The Monte Carlo sweep's tasks on each backend: the same grid serially and on a local Ray.

Usage: ``python benchmarks/bench_sweep.py [--episodes 1000] [--num-cpus 2]
[--chunks 1000 250] [--backends serial ray] [--record PATH]``

Runs the example grid of the docs (``vision-guidance sweep --env VisionGuidance/Rendezvous-v0
--policy eo osa --grid "dt=[0.05,0.1,0.2]" "sigma=[0.3,1,3]" "camera=['inertial','gimbal']"``:
each cell and policy on seeds 0 .. episodes - 1) with ``train.sweep.run_sweep``, serially with
tasks of the first ``--chunks`` size and on a local Ray of ``--num-cpus`` CPUs with each
chunk size, one after the other in one process, and prints the wall time of the tasks [s]
(Ray's start and the tables' bootstraps excluded) with its ratio to the serial run, and the
grid's table (median [95 % CI] of miss and J). Every run's table must be the serial one's byte
for byte (exit status 1 otherwise). Timings depend on the machine and are never tested.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from train.bench_tables import Recorder, Table
from train.sweep import Grid, have_module, run_sweep, sweep_markdown, sweep_rows

AXES = {
    "dt": [0.05, 0.1, 0.2],
    "sigma": [0.3, 1, 3],
    "camera": ["inertial", "gimbal"],
}
"""The example grid's axes (the docs' ``vision-guidance sweep`` command)."""

ENV_ID = "VisionGuidance/Rendezvous-v0"
POLICIES = ("eo", "osa")


def comparisons(rows: list[dict[str, Any]]) -> list[str]:
    """What the grid's table shows, counted from its rows (each a cell and policy, as
    ``train.sweep.sweep_rows`` makes them): where OSA's median J is below EO's and by what
    factor, and where the gimballed camera costs more than the inertial one."""
    cost = {(r["dt"], r["sigma"], r["camera"], r["policy"]): r["cost_median"] for r in rows}
    cells = sorted({k[:3] for k in cost}, key=str)
    ratio = {c: cost[(*c, "eo")] / cost[(*c, "osa")] for c in cells}
    lo, hi = min(ratio, key=ratio.__getitem__), max(ratio, key=ratio.__getitem__)

    def name(c: tuple[Any, ...]) -> str:
        return f"dt = {c[0]}, sigma = {c[1]}, {c[2]}"

    better = sum(r > 1 for r in ratio.values())
    pairs = [(dt, sg, p) for dt, sg, cam, p in cost if cam == "inertial"]
    gimbal = [cost[(dt, sg, "gimbal", p)] / cost[(dt, sg, "inertial", p)] for dt, sg, p in pairs]
    costlier = sum(g > 1 for g in gimbal)
    return [
        f"OSA's median J is below EO's in {better} of {len(cells)} cells; EO's over OSA's "
        f"from {ratio[lo]:.2g} ({name(lo)}) to {ratio[hi]:.2g} ({name(hi)})",
        f"the gimballed camera's median J over the inertial camera's: above 1 in {costlier} "
        f"of {len(gimbal)} (dt, sigma, policy) pairs, from {min(gimbal):.2f} to "
        f"{max(gimbal):.2f}",
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per cell, policy")
    parser.add_argument("--num-cpus", type=int, default=2, help="the local Ray's CPUs")
    parser.add_argument(
        "--chunks", type=int, nargs="+", default=[1000, 250], help="episodes per task"
    )
    parser.add_argument("--backends", nargs="+", default=["serial", "ray"],
                        choices=["serial", "ray"])  # fmt: skip
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    if "ray" in args.backends and not have_module("ray"):
        parser.error('the ray backend needs the ray extra: pip install "vision-guidance[ray]"')
    if args.episodes < 1 or args.num_cpus < 1 or min(args.chunks) < 1:
        parser.error("--episodes, --num-cpus and --chunks must be >= 1")
    recorder = Recorder("bench_sweep.py", argv)
    runs = [("serial", args.chunks[0])] if "serial" in args.backends else []
    runs += [("ray", c) for c in args.chunks] if "ray" in args.backends else []
    timings: list[tuple[str, int, int, float]] = []
    tables: dict[tuple[str, int], str] = {}
    rows_of_first: list[dict[str, Any]] = []
    for backend, chunk in runs:
        grid = Grid(ENV_ID, POLICIES, args.episodes, 0, {}, AXES, chunk)
        t0 = time.perf_counter()
        results = run_sweep(grid, backend, args.num_cpus if backend == "ray" else None)
        wall = time.perf_counter() - t0
        timings.append((backend, chunk, len(grid.tasks()), wall))
        grid_rows = sweep_rows(grid, results)
        tables[backend, chunk] = sweep_markdown(grid, grid_rows)
        rows_of_first = rows_of_first or grid_rows
    first = tables[runs[0]]
    serial = timings[0][3] if runs[0][0] == "serial" else None
    rows = []
    for (backend, chunk, tasks, wall), run in zip(timings, runs, strict=True):
        where = f"local Ray, {args.num_cpus} CPUs" if backend == "ray" else "serial"
        ratio = "" if serial is None else f"{wall / serial:.2f}"
        same = "yes" if tables[run] == first else "NO"
        rows.append([where, str(chunk), str(tasks), f"{wall:.1f}", ratio, same])
    cells = len(Grid(ENV_ID, POLICIES, args.episodes, 0, {}, AXES).cells())
    episodes = cells * len(POLICIES) * args.episodes
    setup = (
        f"{ENV_ID}, {' x '.join(AXES)} ({cells} cells) x {{{', '.join(POLICIES)}}}, "
        f"{args.episodes} episodes per cell and policy (seeds 0-{args.episodes - 1}): "
        f"{episodes} episodes a run; the runs one after the other in one process"
    )
    timing = Table(
        "timings",
        ["backend", "episodes per task", "tasks", "tasks' wall time [s]", "x serial",
         "table = the first run's"],
        rows,
    )  # fmt: skip
    grid_table = Table.from_markdown("grid", first)
    grid_table.notes.extend(comparisons(rows_of_first))
    print(setup + "\n")
    print(timing.markdown() + "\n")
    print(grid_table.markdown())
    print("\n" + "\n".join(f"- {n}" for n in grid_table.notes))
    if args.record:
        recorder.write(args.record, setup, [timing, grid_table])
    return 0 if all(r[-1] == "yes" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
