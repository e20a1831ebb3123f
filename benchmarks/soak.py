"""Soak: a long run of the batched env under a law and a trained agent, watching resident
memory and speed.

Usage: ``python benchmarks/soak.py [--steps 10000000] [--envs 1024]
[--env VisionGuidance/Rendezvous-v0] [--policy eo ppo:agents/Rendezvous-v0/ppo-plain_seed0]
[--samples 100] [--record PATH] [--figure PATH]``

For each policy: ``gym.make_vec(env, num_envs=--envs, vectorization_mode="vector_entry_point")``
reset once with seed 0, then stepped with the policy's deterministic actions (as
``train.evaluate.run_batch`` steps it; the envs reset themselves when an episode ends) for
``--steps`` env-steps (one array step is ``--envs`` env-steps). ``--samples`` times along the
run it reads the process's resident memory (psutil if installed, else ``/proc/self/statm``)
and the env-steps per second since the previous sample. Reports per policy the RSS growth
after warm-up (the first tenth of the steps: from its end to the run's end, and to the peak)
and the speed of the last tenth over the first tenth. Aims: growth <= 1 %, speed ratio within
5 % of 1. Prints a markdown table; ``--record`` writes the numbers and samples as JSON,
``--figure`` memory and speed against env-steps (matplotlib). Timings depend on the machine
and on its load.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from train.evaluate import load_policy
from train.files import atomic_save, machine

GROWTH_AIM = 1.0  # % RSS growth after warm-up
SPEED_AIM = 5.0  # % speed change of the last tenth against the first


def rss_bytes() -> int:
    """This process's resident set size [bytes]."""
    try:
        import psutil

        return int(psutil.Process().memory_info().rss)
    except ImportError:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def soak(env_id: str, spec: str, steps: int, envs: int, samples: int) -> dict[str, Any]:
    """Step ``envs`` envs of ``env_id`` under ``spec`` for ``steps`` env-steps; the samples
    ``[env-steps, RSS MB, env-steps/s since the previous sample]`` and their summary."""
    vec = gym.make_vec(env_id, num_envs=envs, vectorization_mode="vector_entry_point")
    single = gym.make(env_id)
    policy = load_policy(spec, single)
    calls = -(-steps // envs)
    at = np.unique(np.linspace(0, calls, samples + 1).round().astype(int))[1:]
    obs, _ = vec.reset(seed=0)
    start = np.ones(envs, dtype=bool)
    state = None
    rows: list[list[float]] = []
    done_calls, t_prev, t0 = 0, time.perf_counter(), time.perf_counter()
    for stop in at:
        for _ in range(stop - done_calls):
            action, state = policy.predict(
                obs, state=state, episode_start=start, deterministic=True
            )
            obs, _, terminated, truncated, _ = vec.step(action)
            start = np.asarray(terminated | truncated, dtype=bool)
        now = time.perf_counter()
        speed = (stop - done_calls) * envs / (now - t_prev)
        done_calls, t_prev = int(stop), now
        rows.append([done_calls * envs, rss_bytes() / 2**20, speed])
    wall = time.perf_counter() - t0
    vec.close()
    single.close()
    arr = np.array(rows)
    tenth = arr[:, 0] <= arr[-1, 0] / 10  # the warm-up: the first tenth of the steps
    last = arr[:, 0] > arr[-1, 0] * 9 / 10

    def tenth_speed(mask: np.ndarray) -> float:  # env-steps over time of those samples
        idx = np.flatnonzero(mask)
        prev = np.concatenate([[0.0], arr[:-1, 0]])
        env_steps = arr[idx, 0] - prev[idx]
        return float(env_steps.sum() / (env_steps / arr[idx, 2]).sum())

    warm = float(arr[np.flatnonzero(tenth)[-1], 1])
    first, final = tenth_speed(tenth), tenth_speed(last)
    return {
        "policy": spec,
        "env_steps": int(arr[-1, 0]),
        "wall_time_s": wall,
        "rss_mb_first_sample": float(arr[0, 1]),
        "rss_mb_after_warmup": warm,
        "rss_mb_final": float(arr[-1, 1]),
        "rss_mb_peak_after_warmup": float(arr[~tenth, 1].max()),
        "rss_growth_pct": 100 * (float(arr[-1, 1]) - warm) / warm,
        "rss_peak_growth_pct": 100 * (float(arr[~tenth, 1].max()) - warm) / warm,
        "steps_per_s_first_tenth": first,
        "steps_per_s_last_tenth": final,
        "speed_ratio_last_first": final / first,
        "samples": [[int(s), round(m, 3), round(v, 1)] for s, m, v in rows],
    }


def figure(records: list[dict[str, Any]], title: str) -> Any:
    """Resident memory and speed against env-steps, a line per policy (matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_m, ax_s) = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True)
    for rec in records:
        arr = np.array(rec["samples"], dtype=float)
        label = rec["policy"]
        ax_m.plot(arr[:, 0], arr[:, 1], label=label)
        ax_s.plot(arr[:, 0], arr[:, 2], label=label)
    for ax in (ax_m, ax_s):
        ax.axvspan(0, records[0]["env_steps"] / 10, color="0.9", lw=0)  # warm-up
        ax.grid(alpha=0.3)
    ax_m.set_ylabel("resident memory [MB]")
    ax_s.set_ylabel("env-steps / s")
    ax_s.set_xlabel("env-steps (grey: warm-up, the first tenth)")
    ax_s.set_ylim(bottom=0)
    ax_m.legend(fontsize=8)
    ax_m.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=10_000_000, help="env-steps per policy")
    parser.add_argument("--envs", type=int, default=1024, help="envs of the batch")
    parser.add_argument("--env", default="VisionGuidance/Rendezvous-v0")
    parser.add_argument(
        "--policy", nargs="+", default=["eo", "ppo:agents/Rendezvous-v0/ppo-plain_seed0"]
    )
    parser.add_argument("--samples", type=int, default=100, help="measurements along a run")
    parser.add_argument("--record", default=None, help="write the JSON record here")
    parser.add_argument("--figure", default=None, help="write the figure (PNG) here")
    args = parser.parse_args(argv)
    if args.envs < 1 or args.samples < 10 or args.steps < args.envs * args.samples:
        parser.error(
            f"need --envs >= 1, --samples >= 10 and --steps >= envs x samples, got {args.envs}, "
            f"{args.samples} and {args.steps}"
        )
    import torch

    from train.bench_tables import Recorder

    recorder = Recorder("soak.py", argv)
    torch.set_num_threads(1)
    records = []
    for spec in args.policy:
        rec = soak(args.env, spec, args.steps, args.envs, args.samples)
        records.append(rec)
        print(
            f"{spec}: {rec['env_steps']:,} env-steps in {rec['wall_time_s']:.1f} s", file=sys.stderr
        )
    from train.bench_tables import Table

    aims = {
        r["policy"]: {
            "rss_growth": abs(r["rss_growth_pct"]) <= GROWTH_AIM
            and r["rss_peak_growth_pct"] <= GROWTH_AIM,
            "speed": abs(r["speed_ratio_last_first"] - 1) <= SPEED_AIM / 100,
        }
        for r in records
    }
    table = Table(
        "soak",
        ["policy", "env-steps", "RSS after warm-up [MB]", "RSS growth (final / peak)",
         "env-steps/s first tenth", "last tenth", "last / first"],
        [[r["policy"], f"{r['env_steps']:,}", f"{r['rss_mb_after_warmup']:.1f}",
          f"{r['rss_growth_pct']:+.2f} % / {r['rss_peak_growth_pct']:+.2f} %",
          f"{r['steps_per_s_first_tenth']:,.0f}", f"{r['steps_per_s_last_tenth']:,.0f}",
          f"{r['speed_ratio_last_first']:.3f}"] for r in records],
        notes=[
            f"{name}: RSS growth <= {GROWTH_AIM} % {'met' if met['rss_growth'] else 'NOT met'}; "
            f"speed within {SPEED_AIM} % {'met' if met['speed'] else 'NOT met'}"
            for name, met in aims.items()
        ],
    )  # fmt: skip
    print(table.markdown())
    print("\n".join(table.notes))
    title = f"{args.env}, {args.envs} envs, {args.steps:,} env-steps per policy\n{machine()}"
    if args.record:
        setup = (f"{args.env}, {args.envs} batched envs, {args.steps:,} env-steps per policy, "
                 f"{args.samples} samples along each run; warm-up: the first tenth")  # fmt: skip
        recorder.write(args.record, setup, [table])
    if args.figure:
        fig = figure(records, title)
        Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
        atomic_save(args.figure, lambda tmp: fig.savefig(tmp, dpi=110))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
