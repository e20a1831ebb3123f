"""The benchmark's straightforward numpy step is the same physics as the env (noise-free)."""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env  # noqa: F401

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from numpy_reference import NumpyRendezvous  # noqa: E402

from tests.extras import needs_train
from train.bench_tables import Table

ENVS = (
    "VisionGuidance/Rendezvous-v0",
    "VisionGuidance/ObstacleAvoidance-v0",
    "VisionGuidance/MovingTarget-v0",
)


class _NoNoise:
    def standard_normal(self, n: int) -> np.ndarray:
        return np.zeros(n)


def test_numpy_reference_step_matches_the_env_over_an_episode() -> None:
    ref = NumpyRendezvous()
    ref.reset(seed=0)
    ref.rng = _NoNoise()
    env = gym.make("VisionGuidance/Rendezvous-v0", noise=False).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(200):
        a = rng.uniform(-0.05, 0.05, 3).astype(np.float32)
        ref.step(a)
        env.step(a)
    truth = env.truth()
    np.testing.assert_allclose(ref.est, truth.estimates[0], atol=1e-9)
    np.testing.assert_allclose(ref.P, truth.covariances[0], atol=1e-9)
    np.testing.assert_allclose(ref.pos, truth.position, atol=1e-12)


def test_benchmark_script_runs_and_prints_its_tables(capsys) -> None:
    """A tiny run of the benchmark (no timing is asserted: the figures depend on the machine):
    every env and law it claims to time has a row with a positive time and its ratio to
    CartPole-v1's, every vector size its rows, and every target a verdict that follows from
    its measured value and bound."""
    from bench_step import ENVS, REFERENCE, main

    main(["--steps", "300", "--repeats", "1", "--sizes", "1", "4"])
    out = capsys.readouterr().out
    assert "| CartPole-v1 step |" in out
    assert "VisionGuidance/Rendezvous-v0 vector N=4, eo batched" in out
    assert "| N=4 rendezvous + EO, us per env-step <= 0.5 |" in out
    single, vector, targets = _printed_tables(out)
    us = {row[0]: _positive(row[1]) for row in single.rows}
    rdv = ENVS[0]
    claimed = {"CartPole-v1 step", REFERENCE, f"{rdv} step, diagnostics=True"}
    claimed |= {f"{e} step" for e in ENVS} | {
        f"{e} {p} predict" for e in ENVS for p in ("eo", "osa")
    }
    claimed |= {f"{rdv} {p} predict" for p in ("aopt", "dopt", "perp", "oracle")}
    assert set(us) == claimed
    (cart,) = [row[1] for row in single.rows if row[0] == "CartPole-v1 step"]
    for name, time, ratio in single.rows:  # the ratio to CartPole-v1's step
        _assert_quotient(ratio, time, cart, name)
    vec = {row[0]: _positive(row[1]) for row in vector.rows}
    for n in (1, 4):
        assert f"CartPole-v1 vector N={n}, random actions" in vec
        assert {f"{rdv} vector N={n}, {p} batched" for p in ("eo", "osa")} <= set(vec)
    assert f"{rdv} sync N=4, eo batched" in vec
    for name, measured, bound, met in targets.rows:
        value, limit = _positive(measured), _positive(bound)
        assert met in ("yes", "no"), name
        if abs(value - limit) > 0.01:  # not decided by the printed rounding
            assert (met == "yes") == (value >= limit if ">=" in name else value <= limit), name


def test_the_step_benchmark_times_older_code_beside_the_current(capsys) -> None:
    """``--old PATH``: the older code's rows (this checkout standing in for it), each with
    its ratio to this run's CartPole-v1, and the note naming the code timed."""
    from bench_step import main, old_names

    root = Path(__file__).resolve().parents[1]
    main(["--steps", "200", "--repeats", "1", "--sizes", "2", "--old", str(root)])
    out = capsys.readouterr().out
    single, vector, _ = _printed_tables(out)
    (cart,) = [row[1] for row in single.rows if row[0] == "CartPole-v1 step"]
    old = {row[0]: row for row in [*single.rows, *vector.rows] if row[0].endswith(" (old)")}
    assert set(old) == {f"{name} (old)" for name in old_names([2])}
    for name, time, ratio in (row for row in single.rows if row[0] in old):
        _assert_quotient(ratio, time, cart, name)
    assert f"(old) = the code at {root} (commit " in out


def _printed_tables(out: str) -> list[Table]:
    """Every markdown table printed in ``out``, in order."""
    blocks: list[list[str]] = []
    previous = ""
    for line in out.splitlines():
        if line.startswith("|"):
            if not previous.startswith("|"):
                blocks.append([])
            blocks[-1].append(line)
        previous = line
    return [Table.from_markdown(str(i), "\n".join(b)) for i, b in enumerate(blocks)]


def _half_ulp(cell: str) -> float:
    """Half a unit in the last printed digit of ``cell`` (the rounding error of its figure)."""
    digits = cell.replace(",", "").split()[0].removesuffix("x")
    return 0.5 * 10.0 ** -len(digits.partition(".")[2])


def _assert_quotient(ratio: str, num: str, den: str, what: str, scale: float = 1.0) -> None:
    """The printed ``ratio`` is ``scale`` x the printed ``num`` / ``den``, to the rounding of
    the three figures."""
    n, d, r = _positive(num), _positive(den), _positive(ratio)
    en, ed, er = _half_ulp(num), _half_ulp(den), _half_ulp(ratio)
    low, high = scale * (n - en) / (d + ed) - er, scale * (n + en) / (d - ed) + er
    assert low <= r <= high, (what, ratio, num, den)


def _positive(cell: str) -> float:
    """A printed figure (thousands separated by commas, an optional unit after a space or an
    ``x``), checked finite and positive."""
    value = float(cell.replace(",", "").split()[0].removesuffix("x"))
    assert np.isfinite(value) and value > 0, cell
    return value


def test_each_speed_trick_computes_what_its_plain_form_computes() -> None:
    """The tricks of bench_tricks.py beside their plain forms: the same results (the noise
    cases draw different numbers by design and are compared by shape only)."""
    from bench_tricks import cases

    rows = cases()
    names = [name for name, _, _ in rows]
    assert names and len(set(names)) == len(names)  # each its own row: main keys them by name
    for name, fast, plain in rows:
        a, b = fast(), plain()
        if "noise" in name:
            assert np.isfinite(a) and np.isfinite(b)
            assert np.shape(a) == np.shape(b), name
            continue
        np.testing.assert_allclose(_flat(a), _flat(b), rtol=1e-12, err_msg=name)


def _flat(value: object) -> np.ndarray:
    """Every number of nested tuples, lists and arrays, in order, as one float array."""
    if isinstance(value, (tuple, list)):
        return np.concatenate([_flat(v) for v in value]) if value else np.zeros(0)
    return np.ravel(np.asarray(value, dtype=float))


@pytest.mark.slow
@needs_train
def test_training_benchmark_runs_and_prints_its_table(capsys) -> None:
    """A tiny run of the training-throughput benchmark (no timing is asserted)."""
    from bench_training import CASES, main

    main(["--timesteps", "64", "--repeats", "1", "--agent", "residual"])
    out = capsys.readouterr().out
    assert "| dummy x 8, n_steps 1024, batch 256, 10 epochs, [64, 64] |" in out
    (table,) = _printed_tables(out)
    assert [row[0] for row in table.rows] == [case.label for case in CASES]  # each case, once
    base = table.rows[0][1]
    for label, rate, ratio, env, share in table.rows:
        assert ratio.endswith("x") and share.endswith(" %"), label
        _assert_quotient(ratio, rate, base, label)  # to the DummyVecEnv x 8 case's rate
        _assert_quotient(share, rate, env, label, scale=100.0)  # of the env stepped alone
    assert table.rows[0][2] == "1.00x"  # the DummyVecEnv x 8 case is the reference


@pytest.mark.slow
def test_planner_benchmark_runs_and_prints_its_table(capsys) -> None:
    """A tiny run of bench_planners.py (no timing asserted): a row per law, the aims judged."""
    from bench_planners import AIMS, MISSIONS, main

    main(["--observations", "5", "--n", "2", "--n-moving", "2", "--repeats", "1"])
    out = capsys.readouterr().out
    for env_id, laws in MISSIONS.items():
        table = out.split(env_id)[1].split("VisionGuidance/")[0]
        for law in laws:
            assert f"| {law} |" in table
    tables = _printed_tables(out)
    for env_id, table in zip(MISSIONS, tables, strict=True):  # a table per mission
        assert [row[0] for row in table.rows] == list(MISSIONS[env_id])
        for law, warm, cold, batched, aims in table.rows:
            values = {"warm": _positive(warm), "batched": _positive(batched)}
            _positive(cold)
            judged = [(k, AIMS[env_id, law, k]) for k in values if (env_id, law, k) in AIMS]
            items = [item.split(": ") for item in aims.split("; ")] if aims else []
            # every aim of the law, and no other, with the verdict its value gives
            assert [item[0] for item in items] == [f"{k} <= {a:g} us" for k, a in judged], law
            for (kind, aim), (_, verdict) in zip(judged, items, strict=True):
                assert verdict in ("met", "NOT met"), (env_id, law)
                if abs(values[kind] - aim) > 0.05:  # not decided by the printed rounding
                    assert verdict == ("met" if values[kind] <= aim else "NOT met"), (env_id, law)
    assert {(env, law) for env, law, _ in AIMS} <= {
        (e, law) for e in MISSIONS for law in MISSIONS[e]
    }  # every aim concerns a law the script times


def test_filter_benchmark_runs_and_prints_its_table(capsys) -> None:
    """A tiny run of bench_filters.py (no timing asserted): a row per mission and filter."""
    from bench_filters import main

    main(["--steps", "50", "--repeats", "1", "--n", "4"])
    out = capsys.readouterr().out
    assert "| Rendezvous-v0 | ekf |" in out and "| MovingTarget-v0 | idp |" in out
    (table,) = _printed_tables(out)
    measured = [(row[0], row[1]) for row in table.rows]
    assert measured == [  # each mission's filters, in order, the EKF first
        (env_id.split("/")[1], name)
        for env_id in ENVS
        for name in vision_guidance_env.mission_class(env_id).filter_names()
    ]
    ekf = {row[0]: (row[2], row[4]) for row in table.rows if row[1] == "ekf"}
    for env, name, single, ratio, batched, batched_ratio in table.rows:
        s0, b0 = ekf[env]  # the ratios are to the mission's EKF
        _assert_quotient(ratio, single, s0, f"{env} {name} single")
        _assert_quotient(batched_ratio, batched, b0, f"{env} {name} batched")
        if name == "ekf":
            assert (ratio, batched_ratio) == ("1.00", "1.00"), env


@pytest.mark.slow
def test_sweep_benchmark_runs_records_and_counts_the_grid(tmp_path: Path, capsys) -> None:
    """A tiny serial run of bench_sweep.py (no timing asserted): the timings row, the grid's
    rows, the counts of the grid, and its record."""
    from bench_sweep import AXES, POLICIES, main

    from train.bench_tables import load_record

    path = tmp_path / "sweep.json"
    assert main(["--episodes", "2", "--chunks", "2", "--backends", "serial",
                 "--record", str(path)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "| serial | 2 | 36 |" in out
    record = load_record(path)
    timings, grid = record["tables"]
    assert [r[-1] for r in timings["rows"]] == ["yes"]
    assert len(grid["rows"]) == len(POLICIES) * len(AXES["dt"]) * len(AXES["sigma"]) * 2
    assert any(n.startswith("OSA's median J is below EO's in ") for n in grid["notes"])
