"""Decision cost of every law on the rendezvous and the moving target: one observation (warm as
in an episode, and cold) and per env of a batch; with ``--old``, the multi-step laws of an older
commit beside them in the same run.

Usage: ``python benchmarks/bench_planners.py [--observations 400] [--n 1024] [--n-moving 128]
[--n-moving-large 1024] [--repeats 1] [--old /tmp/old-vg]
[--record PATH]``

For each law (EO, the yardstick; OSA, the information laws, the planning laws ``msa``,
``msa20``, ``msa_net`` and the oracle bound, which reads the env's truth), on each mission's
random distribution (the rendezvous and the moving target, each with its own msa_net):

- one observation, warm: the median wall time of ``predict`` over the decisions of the law's
  own episode (seed 0, at most ``--observations`` of them), the state carried from decision to
  decision as SB3's ``evaluate_policy`` does (msa's receding-horizon warm start; the other laws
  ignore it). One episode runs first: the times to go repeat in every episode, so the plans
  msa memoises per time to go are built once (an evaluation of many episodes is in that state);
- one observation, cold: the median of ``predict(obs)`` without state at the same observations;
- per env of a batch: the batched ``predict`` wall time per env over one whole episode of
  ``--n`` envs (``--n-moving`` on the moving target; the decision only, not the env step; its
  times to go run from t_f to 0, so the horizon msa plans over shrinks along the episode as in
  use), the state carried and ``episode_start`` set from the done flags.

``--old PATH`` (a git worktree of an older commit, ``git worktree add /tmp/old-vg e5606f4``):
``msa`` and ``msa20`` are timed the same way by that code in a subprocess (``PYTHONPATH=PATH``)
and printed as ``msa (old)``; the moving target's ``--n-moving-large`` batch is timed for the
current msa only (the old one takes about ten minutes an episode there). For the current msa,
the Newton iterations per decision (median, max) and the fraction of decisions that met the
gradient test (``policies.multistep.GRAD_TOL``), over the warm episode and the batch.

The aims (issue 27) [us]: msa's warm decision at most 500 (rendezvous) and 5000 (moving
target); per env at most 30 at N = 1024 (rendezvous) and 300 at N = 128 (moving target);
msa_net under 50 us a decision (both missions).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np

import vision_guidance_env  # noqa: F401
from policies import make_policy
from policies.oracle import OracleBound
from train.bench_tables import Recorder, Table

RDV, MT = "VisionGuidance/Rendezvous-v0", "VisionGuidance/MovingTarget-v0"
MISSIONS = {
    RDV: ("eo", "osa", "aopt", "dopt", "perp", "msa", "msa20", "msa_net", "oracle"),
    MT: ("eo", "osa", "aopt", "dopt", "perp", "msa", "msa20", "msa_net", "oracle"),
}
"""The laws timed on each mission."""
LAWS = MISSIONS[RDV]
OLD_LAWS = ("msa", "msa20")
"""The laws ``--old`` times with the older code."""
AIMS = {
    (RDV, "msa", "warm"): 500.0,
    (MT, "msa", "warm"): 5000.0,
    (RDV, "msa", "batched"): 30.0,
    (MT, "msa", "batched"): 300.0,
    (RDV, "msa_net", "warm"): 50.0,
    (MT, "msa_net", "warm"): 50.0,
}
"""The aims [us] (issue 27; msa_net's of the earlier issue)."""


def _policy(env: Any, law: str) -> Any:
    return OracleBound(env) if law == "oracle" else make_policy(law, env)


def _stats(policy: Any, into: dict[str, list]) -> None:
    """Collect the current msa's iterations and convergence of the last decision."""
    iterations = getattr(policy, "iterations", None)
    converged = getattr(policy, "converged", None)
    if iterations is not None and converged is not None and hasattr(policy, "warm"):
        into["iterations"].extend(np.asarray(iterations).tolist())
        into["converged"].extend(np.asarray(converged).tolist())


def single_us(env_id: str, law: str, observations: int) -> dict[str, Any]:
    """Median ``predict`` wall times [us] on one observation: warm along the law's episode
    (seed 0, state carried, after one episode that memoises the plans) and cold (no state) at
    the same observations; with the current msa, its iterations and convergence."""
    env = gym.make(env_id, scenario="random")
    policy = _policy(env, law)
    stats: dict[str, list] = {"iterations": [], "converged": []}
    warm: list[float] = []
    cold: list[float] = []
    for timed in (False, True):
        obs, _ = env.reset(seed=0)
        state, start, done, k = None, np.ones(1, dtype=bool), False, 0
        while not done and k < observations:
            t0 = time.perf_counter()
            action, state = policy.predict(obs, state=state, episode_start=start)
            elapsed = time.perf_counter() - t0
            if timed:
                _stats(policy, stats)
                if k > 0:  # the first decision of an episode is cold
                    warm.append(elapsed)
                t0 = time.perf_counter()
                policy.predict(obs)
                cold.append(time.perf_counter() - t0)
            start = np.zeros(1, dtype=bool)
            obs, _, terminated, truncated, _ = env.step(action)
            done = bool(terminated or truncated)
            k += 1
    return {"warm": 1e6 * float(np.median(warm or [np.nan])),
            "cold": 1e6 * float(np.median(cold)), **stats}  # fmt: skip


def batched_us(env_id: str, law: str, n: int) -> dict[str, Any]:
    """Batched ``predict`` wall time per env over one episode of ``n`` envs [us] (the state
    carried, ``episode_start`` from the done flags); with the current msa, its iterations."""
    vec = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario="random"
    )
    policy = _policy(vec, law)
    stats: dict[str, list] = {"iterations": [], "converged": []}
    obs, _ = vec.reset(seed=0)
    done = np.zeros(n, dtype=bool)
    state, start = None, np.ones(n, dtype=bool)
    decision, steps = 0.0, 0
    while not done.all():
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=start)
        decision += time.perf_counter() - t0
        _stats(policy, stats)
        steps += 1
        obs, _, terminated, truncated, _ = vec.step(action)
        start = np.asarray(terminated | truncated, dtype=bool)
        done |= start
    vec.close()
    return {"batched": 1e6 * decision / (steps * n), **stats}


def measure(env_id: str, law: str, observations: int, n: int, repeats: int) -> dict[str, Any]:
    """Best of ``repeats`` of the single and batched timings, with the msa statistics."""
    best: dict[str, Any] = {}
    for _ in range(repeats):
        one = single_us(env_id, law, observations)
        many = batched_us(env_id, law, n)
        for key in ("warm", "cold"):
            best[key] = min(best.get(key, np.inf), one[key])
        best["batched"] = min(best.get("batched", np.inf), many["batched"])
        best["single_stats"] = (one["iterations"], one["converged"])
        best["batched_stats"] = (many["iterations"], many["converged"])
    return best


def old_rows(path: str, env_id: str, observations: int, n: int, repeats: int) -> dict:
    """``measure`` of ``OLD_LAWS`` by the code at ``path`` (a subprocess)."""
    job = json.dumps({"env_id": env_id, "observations": observations, "n": n,
                      "repeats": repeats})  # fmt: skip
    env = dict(os.environ, PYTHONPATH=os.path.abspath(path))
    done = subprocess.run(
        [sys.executable, os.path.abspath(__file__), "--worker", job],
        env=env, capture_output=True, text=True, check=True, cwd=path,
    )  # fmt: skip
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def _worker(job: dict) -> None:
    import policies

    out = {"policies": os.path.dirname(policies.__file__)}
    for law in OLD_LAWS:
        row = measure(job["env_id"], law, job["observations"], job["n"], job["repeats"])
        out[law] = {k: row[k] for k in ("warm", "cold", "batched")}
    print(json.dumps(out))


def _verdicts(env_id: str, law: str, values: dict[str, float]) -> str:
    aims = []
    for kind in ("warm", "batched"):
        aim = AIMS.get((env_id, law, kind))
        if aim is not None:
            verdict = "met" if values[kind] <= aim else "NOT met"
            aims.append(f"{kind} <= {aim:g} us: {verdict}")
    return "; ".join(aims)


def _describe(name: str, stats: tuple[list, list]) -> str:
    iterations, converged = stats
    if not iterations:
        return ""
    it = np.asarray(iterations)
    return (f"{name}: Newton iterations per decision median {np.median(it):g}, max {it.max()}; "
            f"converged {np.mean(converged):.4f} of {it.size} decisions")  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--observations", type=int, default=400,
                        help="most decisions of the single episode timed")  # fmt: skip
    parser.add_argument("--n", type=int, default=1024, help="batch size of the batched row")
    parser.add_argument("--n-moving", type=int, default=128, help="the moving target's batch")
    parser.add_argument(
        "--n-moving-large", type=int, default=0,
        help="a second moving-target batch for the current msa only (0: none)",
    )  # fmt: skip
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--old", default=None, help="a git worktree of the older code")
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    if args.worker is not None:
        _worker(json.loads(args.worker))
        return
    recorder = Recorder("bench_planners.py", argv)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, numpy {np.__version__}"
    )
    setup = (f"one observation: median over the decisions of the law's own episode (random "
             f"distribution, seed 0, at most {args.observations}); one episode of N envs; best "
             f"of {args.repeats}")  # fmt: skip
    print(setup)
    tables = []
    for env_id, laws in MISSIONS.items():
        n = args.n_moving if env_id == MT else args.n
        old = old_rows(args.old, env_id, args.observations, n, args.repeats) if args.old else {}
        columns = ["law", "one observation, warm [us]", "one observation, cold [us]",
                   f"per env at N = {n} [us]", "aims"]  # fmt: skip
        rows = []
        notes = []
        for law in laws:
            row = measure(env_id, law, args.observations, n, args.repeats)
            rows.append([law, f"{row['warm']:.1f}", f"{row['cold']:.1f}",
                         f"{row['batched']:.1f}", _verdicts(env_id, law, row)])  # fmt: skip
            if law in old:
                o = old[law]
                rows.append([f"{law} (old)", f"{o['warm']:.1f}", f"{o['cold']:.1f}",
                             f"{o['batched']:.1f}", ""])  # fmt: skip
            for name, key in (("one observation", "single_stats"), (f"N = {n}", "batched_stats")):
                text = _describe(f"{law}, {name}", row[key])
                if text:
                    notes.append(text)
        large = ""
        if env_id == MT and args.n_moving_large:
            big = batched_us(env_id, "msa", args.n_moving_large)
            large = f"msa per env at N = {args.n_moving_large}: {big['batched']:.1f} us"
            notes.append(_describe(f"msa, N = {args.n_moving_large}",
                                   (big["iterations"], big["converged"])))  # fmt: skip
        if old:
            commit = subprocess.run(
                ["git", "-C", args.old, "rev-parse", "--short=12", "HEAD"],
                capture_output=True, text=True, check=False,
            ).stdout.strip() or "unknown"  # fmt: skip
            notes.append(f"(old) = the code at {old['policies']} (commit {commit})")
        table = Table(env_id.split("/")[1], columns, rows, env_id, notes)
        tables.append(table)
        print(f"\n{env_id}\n")
        print(table.markdown())
        if large:
            print("\n" + large)
            table.notes.insert(0, large)
        print("\n" + "\n".join(f"- {t}" for t in notes))
    if args.record:
        recorder.write(args.record, setup, tables)


if __name__ == "__main__":
    main()
