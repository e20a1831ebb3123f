"""What ``train.heap.keep_heap`` buys: the same msa evaluation in two fresh processes, with the
heap thresholds raised and with glibc's defaults, in one run (wall, user and system seconds).

    python benchmarks/bench_heap.py [--episodes 50] [--env VisionGuidance/MovingTarget-v0]
        [--record PATH]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time

from train.bench_tables import Recorder, Table

WORKER = """
import sys, time
from train import heap
if sys.argv[1] == "keep":
    assert heap.keep_heap()
from train.evaluate import evaluate
evaluate(sys.argv[2], [sys.argv[4]], int(sys.argv[3]), 0)
"""


def run(mode: str, env_id: str, episodes: int, policy: str) -> tuple[float, float, float]:
    """(wall, user, system) seconds of one worker process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", WORKER, mode, env_id, str(episodes), policy], check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime, after.ru_stime - before.ru_stime


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="VisionGuidance/MovingTarget-v0")
    parser.add_argument("--policy", default="msa")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    recorder = Recorder("bench_heap.py", argv)
    rows = {m: run(m, args.env, args.episodes, args.policy) for m in ("default", "keep")}
    setup = f"{args.policy} on {args.env}, {args.episodes} episodes (batched), one run"
    table = Table(
        "heap", ["heap", "wall [s]", "user [s]", "system [s]"],
        [["glibc defaults" if mode == "default" else "keep_heap", f"{wall:.1f}", f"{user:.1f}",
          f"{system:.1f}"] for mode, (wall, user, system) in rows.items()],
        notes=[f"keep_heap: {rows['default'][0] / rows['keep'][0]:.2f}x faster (wall)"],
    )  # fmt: skip
    print(setup + "\n")
    print(table.markdown())
    print("\n" + table.notes[0])
    if args.record:
        recorder.write(args.record, setup, [table])


if __name__ == "__main__":
    main()
