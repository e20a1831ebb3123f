"""Kill a training at random moments and resume it: does every resumed run end as the run
that was never interrupted?

Usage: ``python benchmarks/kill_resume.py [--kills 10] [--seed 0] [--steps 4096]
[--env VisionGuidance/Rendezvous-v0] [--agent residual] [--out DIR]``

Trains one run of ``--smoke`` hyperparameters with ``--steps`` env-steps to its end (the
reference), then ``--kills`` times: starts the same run in a fresh folder, kills it
(SIGKILL) at a moment drawn uniformly from 10-95 % of the reference's wall time (the draws
seeded by ``--seed``), and resumes it with ``--resume`` (or starts it anew when it died before
its first checkpoint). Prints a markdown table: the moment [s], the checkpoint step it
resumed from, the env-steps redone (estimated: the killed run's pace between its own
checkpoints times the time from its last checkpoint to the kill, at most one checkpoint
interval; before the first checkpoint, from the reference's pace), the final median J on the
random scenario (final_eval.json), and whether the run equals the reference bit for bit
(evaluations.csv, the final and best models' parameters and optimizer state, the
normalisation statistics). Timings depend on the machine and load.
"""

from __future__ import annotations

import argparse
import json
import pickle
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _command(args: argparse.Namespace, out: Path) -> list[str]:
    return [
        sys.executable, "-m", "train", "train", "--env", args.env, "--agent", args.agent,
        "--seed", str(args.train_seed), "--smoke", "--steps", str(args.steps),
        "--no-progress", "--out", str(out),
    ]  # fmt: skip


def _run_dir(args: argparse.Namespace, out: Path) -> Path:
    from train.parsing import run_folder

    return run_folder(out, args.env, args.agent, args.train_seed)


def _checkpoint_step(run: Path) -> int | None:
    from train.ppo import read_checkpoint

    try:
        return int(read_checkpoint(run / "checkpoint.pkl", state=False)["timesteps"])
    except ValueError:
        return None


def _watch(
    proc: subprocess.Popen[bytes], run: Path, until: float | None
) -> list[tuple[float, int]]:
    """Poll the run's checkpoint until the process ends (or ``until`` s after its start, when
    it is killed); the (time [s], step) of each checkpoint seen."""
    t0, seen = time.monotonic(), [(0.0, 0)]
    while proc.poll() is None:
        now = time.monotonic() - t0
        if until is not None and now >= until:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            break
        step = _checkpoint_step(run)
        if step is not None and step != seen[-1][1]:
            seen.append((now, step))
        time.sleep(0.005)
    return seen


def _pace(seen: list[tuple[float, int]], every: int) -> tuple[float, float] | None:
    """(env-steps per second between checkpoints, the time learning began [s]) of a run's
    checkpoint timeline; ``None`` before its second checkpoint."""
    if len(seen) < 3:
        return None
    t = np.array([x for x, _ in seen[1:]])
    s = np.array([x for _, x in seen[1:]])
    rate = float((s[-1] - s[0]) / (t[-1] - t[0]))
    return rate, float(t[0] - s[0] / rate)


def _redone(
    seen: list[tuple[float, int]],
    moment: float,
    ref: tuple[float, float] | None,
    every: int,
    total: int,
) -> float:
    """The env-steps a run killed at ``moment`` [s] had trained past its last checkpoint
    (estimated, at most ``every``): its own pace (else the reference's) times the time since
    that checkpoint (or since learning began)."""
    rate, began = _pace(seen, every) or ref or (0.0, 0.0)
    last_t, last = seen[-1]
    if last >= total:  # learning was done: the final evaluation is redone, no step
        return 0.0
    since = moment - (last_t if last > 0 else began)
    return float(np.clip(since * rate, 0.0, every))


def _state(run: Path) -> dict[str, np.ndarray | str]:
    """What must be equal: the learning curve, every parameter and optimizer entry of the
    final and the best model, the normalisation statistics."""
    from stable_baselines3 import PPO

    out: dict[str, np.ndarray | str] = {"curve": (run / "evaluations.csv").read_text()}
    for kind in ("final", "best"):
        model = PPO.load(run / f"{kind}_model.zip", device="cpu")
        out |= {f"{kind}.{k}": v.numpy() for k, v in model.policy.state_dict().items()}
        for i, st in model.policy.optimizer.state_dict()["state"].items():
            out |= {f"{kind}.adam.{i}.{k}": np.asarray(v) for k, v in st.items()}
        norm = run / f"{kind}_vecnormalize.pkl"
        if norm.exists():
            with open(norm, "rb") as fh:
                vn = pickle.load(fh)
            for name, rms in (("obs", vn.obs_rms), ("ret", vn.ret_rms)):
                out |= {
                    f"{kind}.{name}.{k}": np.asarray(getattr(rms, k))
                    for k in ("mean", "var", "count")
                }
    return out


def _equal(a: dict[str, np.ndarray | str], b: dict[str, np.ndarray | str]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--kills", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    parser.add_argument("--steps", type=int, default=4096, help="env-steps of each run")
    parser.add_argument("--env", default="VisionGuidance/Rendezvous-v0")
    parser.add_argument("--agent", default="residual")
    parser.add_argument("--train-seed", type=int, default=0, help="the runs' training seed")
    parser.add_argument("--out", default=None, help="folder of the runs (default: a temporary one)")
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    from train.bench_tables import Recorder, Table

    recorder = Recorder("kill_resume.py", argv)
    if args.kills < 1 or args.steps < 1:
        parser.error(f"--kills and --steps must be >= 1, got {args.kills} and {args.steps}")
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="kill-resume-"))

    ref_out = root / "reference"
    ref = _run_dir(args, ref_out)
    proc = subprocess.Popen(
        _command(args, ref_out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    t0 = time.monotonic()
    timeline = _watch(proc, ref, None)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        print(proc.stderr.read().decode() if proc.stderr else "", file=sys.stderr)
        return 1
    reference = _state(ref)
    steps = np.array([s for _, s in timeline])
    ref_j = json.loads((ref / "final_eval.json").read_text())["random"]["median_cost"]
    print(f"reference: {args.steps:,} env-steps, {wall:.1f} s, final median J {ref_j:.6g}; "
          f"checkpoints at {', '.join(str(s) for s in steps[1:])}", file=sys.stderr)  # fmt: skip

    every = int(steps[1]) if len(steps) > 1 else args.steps
    pace = _pace(timeline, every)
    rng = np.random.default_rng(args.seed)
    moments = np.sort(rng.uniform(0.10 * wall, 0.95 * wall, size=args.kills))
    header = ["moment [s]", "resumed from step", "steps redone (est.)", "final median J", "equal"]
    cells: list[list[str]] = []
    same = 0
    for k, moment in enumerate(moments):
        out = root / f"kill{k}"
        run = _run_dir(args, out)
        proc = subprocess.Popen(
            _command(args, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        seen = _watch(proc, run, float(moment))
        finished = (run / "meta.json").exists()
        start = _checkpoint_step(run)
        if not finished:
            again = _command(args, out) + (["--resume"] if start is not None else [])
            done = subprocess.run(again, capture_output=True, text=True)
            if done.returncode != 0:
                print(done.stderr, file=sys.stderr)
                return 1
        redone = 0.0 if finished else _redone(seen, float(moment), pace, every, args.steps)
        final_j = json.loads((run / "final_eval.json").read_text())["random"]["median_cost"]
        equal = _equal(_state(run), reference)
        same += equal
        origin = "finished" if finished else ("none: anew" if start is None else f"{start:,}")
        cells.append([f"{moment:.2f}", origin, f"{redone:,.0f}", f"{final_j:.6g}",
                      "yes" if equal else "no"])  # fmt: skip
    note = f"{same} of {args.kills} resumed runs equal the uninterrupted run bit for bit"
    table = Table("kills", header, cells, notes=[note])
    print(table.markdown())
    print(f"\n{note}; runs in {root}")
    if args.record:
        setup = (f"{args.agent} agent on {args.env}, --smoke, {args.steps:,} env-steps, a "
                 f"checkpoint every {every:,}; reference {wall:.1f} s, final median J "
                 f"{ref_j:.6g}; kill moments seeded {args.seed}")  # fmt: skip
        recorder.write(args.record, setup, [table])
    return 0 if same == args.kills else 1


if __name__ == "__main__":
    raise SystemExit(main())
