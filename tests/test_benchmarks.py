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
    """A tiny run of the benchmark (no timing is asserted: the figures depend on the machine)."""
    from bench_step import main

    main(["--steps", "300", "--repeats", "1", "--sizes", "1", "4"])
    out = capsys.readouterr().out
    assert "| CartPole-v1 step |" in out
    assert "VisionGuidance/Rendezvous-v0 vector N=4, eo batched" in out
    assert "| N=4 rendezvous + EO, us per env-step <= 0.5 |" in out
    assert out.count("| yes |") + out.count("| no |") == 8


def test_each_speed_trick_computes_what_its_plain_form_computes() -> None:
    """The tricks of bench_tricks.py beside their plain forms: the same results (the noise
    cases draw different numbers by design and are compared by shape only)."""
    from bench_tricks import cases

    rows = cases()
    assert len(rows) == 9
    for name, fast, plain in rows:
        a, b = fast(), plain()
        if "noise" in name:
            assert np.isfinite(a) and np.isfinite(b)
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
    assert out.count("x |") >= len(CASES)  # one row per case, with its ratio
    assert "| dummy x 8, n_steps 1024, batch 256, 10 epochs, [64, 64] |" in out
    assert "1.00x" in out


@pytest.mark.slow
def test_planner_benchmark_runs_and_prints_its_table(capsys) -> None:
    """A tiny run of bench_planners.py (no timing asserted): a row per law, the aims judged."""
    from bench_planners import MISSIONS, main

    main(["--observations", "5", "--n", "2", "--n-moving", "2", "--repeats", "1"])
    out = capsys.readouterr().out
    for env_id, laws in MISSIONS.items():
        table = out.split(env_id)[1].split("VisionGuidance/")[0]
        for law in laws:
            assert f"| {law} |" in table
    assert out.count(": met") + out.count(": NOT met") == 6  # msa twice, msa_net once: each


def test_filter_benchmark_runs_and_prints_its_table(capsys) -> None:
    """A tiny run of bench_filters.py (no timing asserted): a row per mission and filter."""
    from bench_filters import main

    main(["--steps", "50", "--repeats", "1", "--n", "4"])
    out = capsys.readouterr().out
    for name in ("ekf", "idp", "iekf"):
        assert out.count(f"| {name} |") == 3  # the three missions
    assert out.count("| bank |") == 2  # the 3-state missions only
    assert "| Rendezvous-v0 | ekf |" in out and "| MovingTarget-v0 | idp |" in out
    assert "| 1.00 |" in out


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
