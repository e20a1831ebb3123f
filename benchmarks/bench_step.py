"""Per-step cost of the envs and the policies, against CartPole-v1, in one process.

Usage: ``python benchmarks/bench_step.py [--steps 20000] [--repeats 5] [--sizes 1 64 1024]
[--old PATH] [--record PATH]``

Prints markdown tables: microseconds per env step (single env through ``gymnasium.make``,
with pre-generated actions) and per policy decision, with the ratios against CartPole-v1;
the vector envs' cost per env-step; and the speed targets, met or not. Each figure is the best
of ``--repeats`` interleaved runs (the least disturbed by the rest of the machine). The
suite only checks that the script runs: timings depend on the machine and are never tested.

``--old PATH`` (a git worktree of an older commit, ``git worktree add /tmp/old-vg 479bc34``)
also times the missions' steps, EO's and OSA's decisions and the largest batch with that code,
in a subprocess once per round of the same interleaved runs; its rows are marked ``(old)``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import vision_guidance_env  # noqa: F401
from policies import make_policy
from policies.oracle import OracleBound
from train.bench_tables import Recorder, Table

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # numpy_reference.py

ENVS = (
    "VisionGuidance/Rendezvous-v0",
    "VisionGuidance/ObstacleAvoidance-v0",
    "VisionGuidance/MovingTarget-v0",
)
VEC = "vector_entry_point"
REFERENCE = "straightforward numpy rendezvous step (benchmarks/numpy_reference.py)"
EPISODE_STEPS = 200  # a rendezvous episode (t_f / dt)


def interleaved_best(cases: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """Best (least disturbed) of ``repeats`` runs of every case, the cases taken in turn in
    each round, so that a slow spell of a shared machine hits all of them alike."""
    best = dict.fromkeys(cases, math.inf)
    for _ in range(repeats):
        for name, fn in cases.items():
            best[name] = min(best[name], fn())
    return best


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
    """Mean wall time of ``policy.predict`` on single observations [us] (the oracle bound
    reads the env's truth: at the last recorded step)."""
    env = gym.make(env_id)
    pol = OracleBound(env) if policy == "oracle" else make_policy(policy, env)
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


def vector_step_us(
    env_id: str, n: int, mode: str, steps: int, policy: str | None, **kwargs: object
) -> float:
    """Wall time per env-step [us] of a vector env of ``n`` envs of config ``kwargs``
    (``policy`` decides, batched, inside the timing; ``None``: pre-drawn random actions).
    Autoresets are inside the timing: use ``steps`` of at least an episode for the aggregate
    throughput."""
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **kwargs)
    obs, _ = vec.reset(seed=0)
    vec.action_space.seed(0)
    pol = None
    if policy is not None:
        single = vec.unwrapped if mode == "vector_entry_point" else gym.make(env_id, **kwargs)
        pol = make_policy(policy, single)
    actions = [vec.action_space.sample() for _ in range(min(steps, 50))]
    t0 = time.perf_counter()
    for k in range(steps):
        action = pol.predict(obs)[0] if pol is not None else actions[k % len(actions)]
        obs, *_ = vec.step(action)
    elapsed = time.perf_counter() - t0
    vec.close()
    return 1e6 * elapsed / (steps * n)


def single_cases(n: int) -> dict[str, Callable[[], float]]:
    """The single env's cases [us per call] of ``n`` steps, by row name."""
    rdv = ENVS[0]
    cases: dict[str, Callable[[], float]] = {
        "CartPole-v1 step": lambda: env_step_us("CartPole-v1", n)
    }
    for env_id in ENVS:
        cases[f"{env_id} step"] = lambda e=env_id: env_step_us(e, n)
    cases[f"{rdv} step, diagnostics=True"] = lambda: env_step_us(rdv, n, diagnostics=True)
    cases[REFERENCE] = lambda: numpy_reference_us(n)
    for env_id in ENVS:
        for policy in ("eo", "osa"):
            cases[f"{env_id} {policy} predict"] = lambda e=env_id, p=policy: decision_us(e, p, n)
    for policy in ("aopt", "dopt", "perp", "oracle"):  # the information laws and the bound
        cases[f"{rdv} {policy} predict"] = lambda p=policy: decision_us(rdv, p, n)
    return cases


def vector_cases(
    n: int, sizes: list[int]
) -> tuple[dict[str, Callable[[], float]], dict[str, str], str]:
    """The vector envs' cases [us per env-step] by row name, each batched row's CartPole
    baseline, and the name of the sync-vs-native row (at the largest size)."""
    rdv, big = ENVS[0], sizes[-1]
    cases: dict[str, Callable[[], float]] = {}
    baselines: dict[str, str] = {}
    for n_envs in sizes:
        k = max(EPISODE_STEPS + 2, n // n_envs)  # whole episodes, autoresets included
        cp = f"CartPole-v1 vector N={n_envs}, random actions"
        cases[cp] = lambda n=n_envs, k=k: vector_step_us("CartPole-v1", n, VEC, k, None)
        for pol in ("eo", "osa"):
            name = f"{rdv} vector N={n_envs}, {pol} batched"
            cases[name] = lambda n=n_envs, k=k, p=pol: vector_step_us(rdv, n, VEC, k, p)
            baselines[name] = cp
    sync_name = f"{rdv} sync N={big}, eo batched"
    cases[sync_name] = lambda: vector_step_us(rdv, big, "sync", EPISODE_STEPS + 2, "eo")
    return cases, baselines, sync_name


def old_names(sizes: list[int]) -> list[str]:
    """The rows ``--old`` times with the older code: the missions' steps, EO's and OSA's
    decisions, and the batched EO and OSA at the largest size."""
    rdv = ENVS[0]
    names = [f"{e} step" for e in ENVS]
    names += [f"{e} {p} predict" for e in ENVS for p in ("eo", "osa")]
    names += [f"{rdv} vector N={sizes[-1]}, {p} batched" for p in ("eo", "osa")]
    return names


def old_round(path: str, job: dict) -> dict[str, float]:
    """One run of ``job["names"]``'s cases by the code at ``path`` (a subprocess)."""
    env = dict(os.environ, PYTHONPATH=os.path.abspath(path))
    done = subprocess.run(
        [sys.executable, os.path.abspath(__file__), "--worker", json.dumps(job)],
        env=env, capture_output=True, text=True, check=True, cwd=path,
    )  # fmt: skip
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def _worker(job: dict) -> None:
    import policies

    cases = {**single_cases(job["steps"]), **vector_cases(job["steps"], job["sizes"])[0]}
    out: dict[str, object] = {name: cases[name]() for name in job["names"]}
    out["(code)"] = os.path.dirname(os.path.dirname(policies.__file__))
    print(json.dumps(out))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[1, 64, 1024], help="vector env sizes N"
    )
    parser.add_argument("--old", default=None, help="a git worktree of the older code")
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        _worker(json.loads(args.worker))
        return
    recorder = Recorder("bench_step.py", argv)
    n, r = args.steps, args.repeats
    sizes = sorted(args.sizes)
    big = sizes[-1]  # the size of the batched-vs-sync comparison and of the 0.5 us target

    rdv, obs_id, mt = ENVS
    cases = single_cases(n)
    vcases, baselines, sync_name = vector_cases(n, sizes)
    old: dict[str, float] = {}
    old_code = ""
    if args.old:
        job = {"names": old_names(sizes), "steps": n, "sizes": sizes}

        def one_old_round() -> float:  # a round of the old code, interleaved with the rest
            nonlocal old_code
            for name, us in old_round(args.old, job).items():
                if name == "(code)":
                    old_code = str(us)
                else:
                    old[name] = min(old.get(name, math.inf), float(us))
            return 0.0

        cases["(old code)"] = one_old_round
    single = interleaved_best(cases, r)
    single.pop("(old code)", None)
    cart = single["CartPole-v1 step"]
    rows = [(name, us, us / cart) for name, us in single.items()]
    rows += [(f"{name} (old)", old[name], old[name] / cart) for name in single if name in old]

    vector = interleaved_best(vcases, r)
    vector_rows = [
        (name, us, vector[baselines[name]] if name in baselines else None)
        for name, us in vector.items()
    ]
    vector_rows += [
        (f"{name} (old)", old[name], vector[baselines[name]]) for name in vector if name in old
    ]
    native = vector[f"{rdv} vector N={big}, eo batched"]
    sync = vector[sync_name]
    ref = single[REFERENCE]

    env_us = single[f"{rdv} step"]
    eo, osa = single[f"{rdv} eo predict"], single[f"{rdv} osa predict"]
    obs_step = single[f"{obs_id} step"]
    obs_eo, obs_osa = single[f"{obs_id} eo predict"], single[f"{obs_id} osa predict"]
    targets = [
        ("Rendezvous-v0 step <= 1.3x CartPole-v1 step", env_us / cart, 1.3),
        ("Rendezvous OSA predict <= 3x EO predict", osa / eo, 3.0),
        ("ObstacleAvoidance OSA predict <= 3x EO predict", obs_osa / obs_eo, 3.0),
        ('Rendezvous OSA predict / its step ("well under": <= 0.5)', osa / env_us, 0.5),
        (
            'ObstacleAvoidance OSA predict / its step ("well under": <= 0.5)',
            obs_osa / obs_step,
            0.5,
        ),
        (
            "MovingTarget-v0 step (6-state EKF) <= 3x Rendezvous-v0 step",
            single[f"{mt} step"] / env_us,
            3.0,
        ),  # fmt: skip
        (f"N={big} rendezvous + EO, us per env-step <= 0.5", native, 0.5),
        (f"native vs sync throughput at N={big} >= 20x", sync / native, 20.0),
    ]
    target_rows = []
    for name, value, bound in targets:
        met = value >= bound if name.endswith(">= 20x") else value <= bound
        target_rows.append([name, f"{value:.2f}", f"{bound:g}", "yes" if met else "no"])
    tables = [
        Table("single", ["what", "us per call", "x CartPole-v1 step"],
              [[name, f"{us:.1f}", f"{ratio:.2f}"] for name, us, ratio in rows]),
        Table(
            "vector", ["vector env", "us per env-step", "x CartPole-v1 vector, same N"],
            [[name, f"{us:.3f}", "" if base_us is None else f"{us / base_us:.2f}"]
             for name, us, base_us in vector_rows],
            notes=[
                f"native batched vs sync at N={big} (EO): {sync / native:.0f}x the throughput",
                f"Rendezvous-v0 step vs the straightforward numpy step: {env_us / ref:.2f}x "
                "the time",
            ],
        ),
        Table("targets", ["target", "measured", "bound", "met"], target_rows),
    ]  # fmt: skip
    setup = f"best of {r} interleaved runs of {n} steps (vector envs: whole episodes)"
    if old:
        commit = subprocess.run(
            ["git", "-C", args.old, "rev-parse", "--short=12", "HEAD"],
            capture_output=True, text=True, check=False,
        ).stdout.strip()  # fmt: skip
        tables[0].notes.append(f"(old) = the code at {old_code} (commit {commit or '?'})")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, numpy {np.__version__}, gymnasium {gym.__version__}"
    )
    print(setup + "\n")
    for table in tables:
        print(table.markdown())
        if table.notes:
            print("\n" + "\n".join(table.notes))
        if table is not tables[-1]:
            print()
    if args.record:
        recorder.write(args.record, setup, tables)


if __name__ == "__main__":
    main()
