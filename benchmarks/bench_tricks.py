"""What each speed trick of the envs and the laws buys: the trick against its plain form.

``python benchmarks/bench_tricks.py`` times, in one process and interleaved (best of
``--repeats``), each trick kept in the code beside the straightforward code it replaces, on
the inputs the env or the law meets, and prints the saving per call in us. The comments at the
tricks quote these numbers; a trick that saves nothing measurable is removed. ``--record PATH``
also writes the table as JSON (``train.bench_tables``).
"""

from __future__ import annotations

import argparse
import math
import platform
import timeit
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import vision_guidance_env  # noqa: F401  (registers the ids)
from policies import make_policy
from train.bench_tables import Recorder, Table
from vision_guidance_env import camera, guidance
from vision_guidance_env.camera import IDENTITY_ROWS
from vision_guidance_env.dynamics import propagate_relative_components, propagate_vehicle
from vision_guidance_env.filters import ekf
from vision_guidance_env.layout import BOUND_VELOCITY
from vision_guidance_env.ops import FLOAT_OPS


def _best(fn: Callable[[], object], number: int, repeats: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeats)) / number * 1e6  # [us]


def cases() -> list[tuple[str, Callable[[], object], Callable[[], object]]]:
    """``(trick, with it, without it)`` on inputs of a rendezvous episode."""
    env = gym.make("VisionGuidance/Rendezvous-v0")
    policy = make_policy("osa", env)
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, *_ = env.step(policy.predict(obs)[0])
    base = env.unwrapped
    truth = base.truth()
    est = truth.estimates[0].tolist()
    cov = tuple(obs[base.layout["covariance"]].astype(float).tolist())
    rel = (truth.points[0] - truth.position).tolist()
    z = camera.measure_components(rel[0], rel[1], rel[2], 1.0)
    general = tuple(float(v) for v in np.eye(3).ravel())  # L_c = I, not the shared constant
    rng = np.random.default_rng(0)
    block: list[float] = []
    at = [0]

    def noise_block() -> float:  # the env's draw: 2 normals of a block of 256 steps
        if at[0] == len(block):
            block[:] = rng.standard_normal(2 * 256).tolist()
            at[0] = 0
        at[0] += 2
        return block[at[0] - 2] + block[at[0] - 1]

    def noise_per_step() -> float:
        n = rng.standard_normal(2)
        return float(n[0]) + float(n[1])

    values = base.mission.observe(
        [est], [cov], [True], [True], truth.position.tolist(), truth.velocity.tolist(), None,
        5.0, truth.attitude[0].tolist(), FLOAT_OPS,
    )  # fmt: skip
    low, high = base.layout.bounds()

    def observe_checked() -> object:  # the env's: one pass over the floats, then the array
        if sum(map(abs, values)) <= BOUND_VELOCITY:
            return np.array(values, dtype=np.float32)
        return np.clip(np.array(values, dtype=np.float32), low, high)

    def observe_clipped() -> object:
        return np.clip(np.array(values, dtype=np.float32), low, high)

    action = np.array([0.1, -0.2, 0.3], dtype=np.float32)

    def action_fast() -> object:  # the env's: 3 axes all in range
        a0, a1, a2 = action.tolist()
        if -1.0 <= a0 <= 1.0 and -1.0 <= a1 <= 1.0 and -1.0 <= a2 <= 1.0:
            return [10.0 * a0, 10.0 * a1, 10.0 * a2], False
        return None

    def action_loop() -> object:
        accel, clipped = [0.0, 0.0, 0.0], False
        for axis, v in zip((0, 1, 2), action.tolist(), strict=True):
            if not math.isfinite(v):
                raise ValueError
            if v > 1.0 or v < -1.0:
                clipped, v = True, (1.0 if v > 1.0 else -1.0)
            accel[axis] = 10.0 * v
        return accel, clipped

    vel, acc = truth.velocity.tolist(), [0.1, 0.2, 0.3]
    ests = [est]

    def predict_one() -> object:  # the env's single-point case
        return [propagate_relative_components(ests[0], vel, acc, 0.1)]

    def predict_comprehension() -> object:
        return [propagate_relative_components(e, vel, acc, 0.1) for e in ests]

    T1, d = 9.9, 0.1
    memo: dict[tuple, tuple] = {}

    def terms_memo() -> object:  # the OSA law's memo of the time terms (rendezvous)
        key = (T1, d, 100.0, 10.0)
        terms = memo.get(key)
        if terms is None:
            lam = guidance.lq_lambda(T1, 100.0, 10.0)
            terms = memo[key] = (
                guidance.osa_s(T1, 100.0, 10.0) / lam,
                guidance.osa_scale(T1, d, 100.0, 10.0, lam),
            )
        return terms

    def terms_computed() -> object:
        lam = guidance.lq_lambda(T1, 100.0, 10.0)
        return guidance.osa_s(T1, 100.0, 10.0) / lam, guidance.osa_scale(T1, d, 100.0, 10.0, lam)

    n = 1024  # the batched env's tricks at N = 1024 (per batch step)
    pos, bvel, bacc = (np.random.default_rng(1).normal(size=(n, 3)) for _ in range(3))
    d_all = np.full(n, 0.1)
    cols = [np.random.default_rng(2).normal(size=n) for _ in range(17)]

    def scalar_d() -> object:  # one step length for every env (vector.py)
        return propagate_vehicle(pos, bvel, bacc, 0.1)

    def array_d() -> object:
        return propagate_vehicle(pos, bvel, bacc, d_all[:, None])

    def rows_then_transpose() -> object:  # observation rows (n_obs, N), one transpose
        rows = np.empty((17, n), dtype=np.float32)
        for j, v in enumerate(cols):
            rows[j] = v
        return np.ascontiguousarray(rows.T)

    draws = np.random.default_rng(3).normal(size=(256, n, 1, 2))  # (steps, N, P, 2)
    draws_at, env_rows = np.full(n, 17, dtype=np.intp), np.arange(n)

    def draws_one_row() -> object:  # envs in step: their draws are one row (vector.py)
        k = int(draws_at[0])
        if k < 256 and (draws_at == k).all():
            return draws[k]
        return draws[np.minimum(draws_at, 255), env_rows]

    def draws_gathered() -> object:
        return draws[np.minimum(draws_at, 255), env_rows]

    def strided_columns() -> object:
        out = np.empty((n, 17), dtype=np.float32)
        for j, v in enumerate(cols):
            out[:, j] = v
        return out

    return [
        (
            "EKF update, inertial camera: L_c = I shortcut (camera.innovation_terms)",
            lambda: ekf.update_components(est, cov, z, IDENTITY_ROWS, 1.0),
            lambda: ekf.update_components(est, cov, z, general, 1.0),
        ),
        ("image noise drawn in blocks of 256 steps (envs/single.py)", noise_block, noise_per_step),
        (
            "observation: one bounds check, clip only beyond (envs/single.py)",
            observe_checked,
            observe_clipped,
        ),  # fmt: skip
        ("action: 3 axes in range without the loop (envs/single.py)", action_fast, action_loop),
        (
            "EKF predict: one point without a comprehension (envs/single.py)",
            predict_one,
            predict_comprehension,
        ),  # fmt: skip
        (
            "OSA: memoised time terms, rendezvous (policies/scripted.py)",
            terms_memo,
            terms_computed,
        ),
        ("batched, N=1024: one scalar step length (envs/vector.py)", scalar_d, array_d),
        (
            "batched, N=1024: observation as rows, one transpose (envs/vector.py)",
            rows_then_transpose,
            strided_columns,
        ),
        (
            "batched, N=1024: envs in step read their draws as one row (envs/vector.py)",
            draws_one_row,
            draws_gathered,
        ),
    ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=20000, help="calls per timing")
    parser.add_argument("--repeats", type=int, default=7, help="timings per case (best kept)")
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    recorder = Recorder("bench_tricks.py", argv)
    print(
        f"machine: {platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; best of {args.repeats} x {args.number} calls, interleaved\n"
    )
    rows = cases()
    best = {name: [math.inf, math.inf] for name, _, _ in rows}
    for _ in range(args.repeats):
        for name, fast, plain in rows:
            best[name][0] = min(best[name][0], _best(fast, args.number, 1))
            best[name][1] = min(best[name][1], _best(plain, args.number, 1))
    table = Table(
        "tricks", ["trick", "with it [us]", "without [us]", "saves [us per call]"],
        [[name, f"{fast:.3f}", f"{plain:.3f}", f"{plain - fast:.3f}"]
         for name, (fast, plain) in best.items()],
    )  # fmt: skip
    print(table.markdown())
    if args.record:
        setup = f"best of {args.repeats} x {args.number} calls, interleaved"
        recorder.write(args.record, setup, [table])


if __name__ == "__main__":
    main()
