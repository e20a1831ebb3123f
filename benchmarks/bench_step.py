"""Per-step cost of the envs and the policies, against CartPole-v1, in one process.

Usage: ``python benchmarks/bench_step.py [--steps 20000] [--repeats 5]``

Prints a markdown table: microseconds per env step (single env through ``gymnasium.make``,
with pre-generated actions) and per policy decision, and the ratios against CartPole-v1.
Each figure is the best of ``--repeats`` runs (the least disturbed by the rest of the
machine). Never a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import vision_guidance_env  # noqa: F401
from policies import make_policy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # numpy_reference.py

ENVS = ("VisionGuidance/Rendezvous-v0", "VisionGuidance/ObstacleAvoidance-v0")
VEC = "vector_entry_point"
EPISODE_STEPS = 200  # a rendezvous episode (t_f / dt)


def best_of(fn: Callable[[], float], repeats: int) -> float:
    return min(fn() for _ in range(repeats))


def env_step_us(env_id: str, steps: int, **kwargs) -> float:
    """Mean wall time of ``env.step`` [us], actions drawn beforehand, resets excluded."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    step = env.step
    total = 0.0
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            t1 = time.perf_counter()
            env.reset()
            t0 += time.perf_counter() - t1
    total = time.perf_counter() - t0
    env.close()
    return 1e6 * total / steps


def numpy_reference_us(steps: int) -> float:
    """Mean wall time of the straightforward numpy step [us] (no gymnasium wrappers)."""
    from numpy_reference import NumpyRendezvous

    env = NumpyRendezvous()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.05, 0.05, size=(steps, 3))
    t0 = time.perf_counter()
    for k, a in enumerate(actions):
        if k % 200 == 199:
            t1 = time.perf_counter()
            env.reset(seed=k)
            t0 += time.perf_counter() - t1
        env.step(a)
    return 1e6 * (time.perf_counter() - t0) / steps


def decision_us(env_id: str, policy: str, steps: int) -> float:
    """Mean wall time of ``policy.predict`` on single observations [us]."""
    env = gym.make(env_id)
    pol = make_policy(policy, env)
    observations = []
    obs, _ = env.reset(seed=0)
    while len(observations) < min(steps, 2000):
        observations.append(obs)
        obs, _, terminated, truncated, _ = env.step(pol.predict(obs)[0])
        if terminated or truncated:
            obs, _ = env.reset()
    reps = max(1, steps // len(observations))
    predict = pol.predict
    t0 = time.perf_counter()
    for _ in range(reps):
        for o in observations:
            predict(o)
    return 1e6 * (time.perf_counter() - t0) / (reps * len(observations))


def vector_step_us(env_id: str, n: int, mode: str, steps: int, policy: str | None) -> float:
    """Wall time per env-step [us] of a vector env of ``n`` envs (``policy`` decides, batched,
    inside the timing; ``None``: pre-drawn random actions). Autoresets are inside the timing:
    use ``steps`` of at least an episode for the aggregate throughput."""
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode)
    obs, _ = vec.reset(seed=0)
    vec.action_space.seed(0)
    pol = None
    if policy is not None:
        single = vec.unwrapped.proto if mode == "vector_entry_point" else gym.make(env_id)
        pol = make_policy(policy, single)
    actions = [vec.action_space.sample() for _ in range(min(steps, 50))]
    t0 = time.perf_counter()
    for k in range(steps):
        action = pol.predict(obs)[0] if pol is not None else actions[k % len(actions)]
        obs, *_ = vec.step(action)
    elapsed = time.perf_counter() - t0
    vec.close()
    return 1e6 * elapsed / (steps * n)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    n, r = args.steps, args.repeats

    cart = best_of(lambda: env_step_us("CartPole-v1", n), r)
    rows = [("CartPole-v1 step", cart, 1.0)]
    for env_id in ENVS:
        us = best_of(lambda env_id=env_id: env_step_us(env_id, n), r)
        rows.append((f"{env_id} step", us, us / cart))
    ref = best_of(lambda: numpy_reference_us(n), r)
    rows.append(("straightforward numpy rendezvous step (benchmarks/numpy_reference.py)", ref,
                 ref / cart))  # fmt: skip
    for env_id in ENVS:
        for policy in ("eo", "osa"):
            us = best_of(lambda e=env_id, p=policy: decision_us(e, p, n), r)
            rows.append((f"{env_id} {policy} predict", us, us / cart))

    rdv = ENVS[0]
    vector_rows: list[tuple[str, float, float | None]] = []
    for n_envs in (1, 64, 1024):
        k = max(EPISODE_STEPS + 2, 20000 // n_envs)  # whole episodes, autoresets included
        cp = best_of(lambda n=n_envs, k=k: vector_step_us("CartPole-v1", n, VEC, k, None), r)
        vector_rows.append((f"CartPole-v1 vector N={n_envs}, random actions", cp, None))
        for pol in ("eo", "osa"):
            us = best_of(lambda n=n_envs, k=k, p=pol: vector_step_us(rdv, n, VEC, k, p), r)
            vector_rows.append((f"{rdv} vector N={n_envs}, {pol} batched", us, cp))
    sync = best_of(lambda: vector_step_us(rdv, 1024, "sync", EPISODE_STEPS + 2, "eo"), r)
    native = next(us for name, us, _ in vector_rows if name.endswith("N=1024, eo batched"))
    vector_rows.append((f"{rdv} sync N=1024, eo batched", sync, None))

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, numpy {np.__version__}, gymnasium {gym.__version__}"
    )
    print(f"best of {r} runs of {n} steps\n")
    print("| what | us per call | x CartPole-v1 step |")
    print("|---|---|---|")
    for name, us, ratio in rows:
        print(f"| {name} | {us:.1f} | {ratio:.2f} |")
    print("\n| vector env | us per env-step | x CartPole-v1 vector, same N |")
    print("|---|---|---|")
    for name, us, base_us in vector_rows:
        print(f"| {name} | {us:.3f} | {'' if base_us is None else f'{us / base_us:.2f}'} |")
    print(f"\nnative batched vs sync at N=1024 (EO): {sync / native:.0f}x the throughput")
    env_us = rows[1][1]
    print(f"Rendezvous-v0 step vs the straightforward numpy step: {env_us / ref:.2f}x the time")


if __name__ == "__main__":
    main()
