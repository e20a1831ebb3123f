"""Decision cost of every law on the rendezvous and the moving target: one observation and per
env of a batch.

Usage: ``python benchmarks/bench_planners.py [--observations 400] [--n 1024] [--repeats 3]``

For each law (EO, OSA, the information laws, the planning laws ``msa``, ``msa20``,
``msa_net`` and the oracle bound, which reads the env's truth), on each mission's random
distribution (the rendezvous and the moving target, each with its own msa_net): the mean
wall time of ``predict`` on single observations (those of the first
episodes of seeds 0.., best of ``--repeats``) and the wall time of the batched ``predict`` per
env over one whole episode of ``--n`` envs (the decision only, not the env step; its times to
go run from t_f to 0, so the horizon msa plans over shrinks along the episode as in use).
The aims: msa at most 5 ms on one observation and 1 ms per env at N = 1024 (judged on both
missions; the moving target's batch is ``--n-moving``, 128 by default: its msa would take
about ten minutes for an episode of 1024 envs, and the cost per env falls with N); msa_net
under 50 us a decision (both missions).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import vision_guidance_env  # noqa: F401
from policies import make_policy
from policies.oracle import OracleBound

MISSIONS = {
    "VisionGuidance/Rendezvous-v0": (
        "eo", "osa", "aopt", "dopt", "perp", "msa", "msa20", "msa_net", "oracle",
    ),
    "VisionGuidance/MovingTarget-v0": (
        "eo", "osa", "aopt", "dopt", "perp", "msa", "msa20", "msa_net", "oracle",
    ),
}  # fmt: skip
"""The laws timed on each mission."""
LAWS = MISSIONS["VisionGuidance/Rendezvous-v0"]
AIMS = {("msa", "single"): 5000.0, ("msa", "batched"): 1000.0, ("msa_net", "single"): 50.0}
"""The aims [us] (issue: stronger baselines)."""


def observations(env_id: str, n: int) -> list[np.ndarray]:
    """``n`` observations of EO episodes of the random distribution (seeds 0..)."""
    env = gym.make(env_id, scenario="random")
    eo = make_policy("eo", env)
    out: list[np.ndarray] = []
    seed = 0
    while len(out) < n:
        obs, _ = env.reset(seed=seed)
        done = False
        while not done and len(out) < n:
            out.append(obs)
            obs, _, terminated, truncated, _ = env.step(eo.predict(obs)[0])
            done = terminated or truncated
        seed += 1
    return out


def single_us(env_id: str, law: str, obs: list[np.ndarray], repeats: int) -> float:
    """Best of ``repeats`` mean ``predict`` wall times on single observations [us]."""
    env = gym.make(env_id, scenario="random")
    env.reset(seed=0)
    policy = OracleBound(env) if law == "oracle" else make_policy(law, env)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for o in obs:
            policy.predict(o)
        best = min(best, (time.perf_counter() - t0) / len(obs))
    return 1e6 * best


def batched_us(env_id: str, law: str, n: int) -> float:
    """Batched ``predict`` wall time per env over one episode of ``n`` envs [us]."""
    vec = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario="random"
    )
    policy = OracleBound(vec) if law == "oracle" else make_policy(law, vec)
    obs, _ = vec.reset(seed=0)
    done = np.zeros(n, dtype=bool)
    decision, steps = 0.0, 0
    while not done.all():
        t0 = time.perf_counter()
        action, _ = policy.predict(obs)
        decision += time.perf_counter() - t0
        steps += 1
        obs, _, terminated, truncated, _ = vec.step(action)
        done |= terminated | truncated
    vec.close()
    return 1e6 * decision / (steps * n)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--observations", type=int, default=400)
    parser.add_argument("--n", type=int, default=1024, help="batch size of the batched row")
    parser.add_argument(
        "--n-moving", type=int, default=128,
        help="the moving target's batch size (its msa takes about 10 min an episode at 1024)",
    )  # fmt: skip
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, numpy {np.__version__}"
    )
    print(f"{args.observations} single observations (best of {args.repeats}); one episode of "
          f"N = {args.n} (random distribution, seed 0)")  # fmt: skip
    for env_id, laws in MISSIONS.items():
        obs = observations(env_id, args.observations)
        n = args.n_moving if "MovingTarget" in env_id else args.n
        print(f"\n{env_id}\n")
        print(f"| law | one observation [us] | per env at N = {n} [us] | aims |")
        print("|---|---|---|---|")
        for law in laws:
            one = single_us(env_id, law, obs, args.repeats)
            per_env = batched_us(env_id, law, n)
            aims = []
            for kind, value in (("single", one), ("batched", per_env)):
                aim = AIMS.get((law, kind))
                if aim is not None:
                    verdict = "met" if value <= aim else "NOT met"
                    aims.append(f"{kind} <= {aim:g} us: {verdict}")
            print(f"| {law} | {one:.1f} | {per_env:.1f} | {'; '.join(aims)} |")


if __name__ == "__main__":
    main()
