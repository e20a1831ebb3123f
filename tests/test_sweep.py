"""The Monte Carlo sweep (train/sweep.py, ``vision-guidance sweep``): its grid, its tasks, and
that chunking the episodes into tasks changes no number (a sweep equals ``evaluate`` of each
cell). The Ray backend's equality with the serial one is in tests/test_ray.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cli_runner import run_cli
from tests.extras import HAVE_RLLIB, HAVE_TRAIN
from tests.test_packaging import torch_pin
from train.evaluate import evaluate
from train.sweep import Grid, Task, run_sweep, sweep_rows

ENV = "VisionGuidance/Rendezvous-v0"
ROOT = Path(__file__).resolve().parents[1]


def _without_timing(episodes: list[dict[str, float]]) -> list[dict[str, float]]:
    return [{k: v for k, v in ep.items() if k not in ("decision_us", "index")} for ep in episodes]


def test_grid_cells_and_tasks() -> None:
    grid = Grid(ENV, ("eo", "osa"), 7, seed=3, base={"dt": 0.2}, axes={"sigma": [1, 2],
                "camera": ["inertial", "gimbal", "los0"]}, chunk=3)  # fmt: skip
    cells = grid.cells()
    assert len(cells) == 6
    assert cells[0] == {"dt": 0.2, "sigma": 1, "camera": "inertial"}
    assert cells[1] == {"dt": 0.2, "sigma": 1, "camera": "gimbal"}  # the last axis fastest
    assert cells[-1] == {"dt": 0.2, "sigma": 2, "camera": "los0"}
    tasks = grid.tasks()
    assert len(tasks) == 6 * 2 * 3  # chunks of 3, 3 and 1 episodes
    assert tasks[:3] == [Task(0, "eo", 3, 3), Task(0, "eo", 6, 3), Task(0, "eo", 9, 1)]
    assert sum(t.episodes for t in tasks) == 6 * 2 * 7
    assert Grid(ENV, ("eo",), 5).cells() == [{}]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"axes": {"sigma": 1.0}}, "grid axis 'sigma' must be a non-empty list"),
        ({"axes": {"sigma": []}}, "grid axis 'sigma' must be a non-empty list"),
        ({"axes": {"dt": [0.1]}, "base": {"dt": 0.2}}, "'dt' is both a grid axis"),
        ({"chunk": 0}, "chunk = 0"),
        ({"episodes": 0}, "episodes = 0"),
        ({"seed": -1}, "seed = -1"),
        ({"axes": {"sigma": [1.0, 1.0]}}, "grid axis 'sigma' lists a value twice"),
    ],
)
def test_grid_refuses(kwargs: dict, message: str) -> None:
    args = {"episodes": 4, **kwargs}
    with pytest.raises(ValueError, match=message):
        Grid(ENV, ("eo",), **args)


def test_sweep_equals_evaluate_of_each_cell() -> None:
    """Chunks of 3 of 7 episodes, two cells, two policies: every episode's metrics equal those
    of ``evaluate`` of the cell (one batch of 7), the decision time apart."""
    grid = Grid(ENV, ("eo", "osa"), 7, seed=11, base={"scenario": "random"},
                axes={"sigma": [0.5, 2.0]}, chunk=3)  # fmt: skip
    done: list[float] = []
    results = run_sweep(grid, progress=done.append)
    assert sum(done) == pytest.approx(2 * 2 * 7)  # fed per step, as fractions of episodes
    assert len(done) > 2 * 2 * 3  # more often than once per task
    for cell, cell_results in zip(grid.cells(), results, strict=True):
        reference = evaluate(ENV, ["eo", "osa"], 7, seed=11, env_kwargs=cell)
        for got, want in zip(cell_results, reference, strict=True):
            assert got.name == want.name
            assert [ep["seed"] for ep in got.episodes] == list(range(11, 18))
            assert _without_timing(got.episodes) == _without_timing(want.episodes)
    rows = sweep_rows(grid, results)
    assert [(r["sigma"], r["policy"]) for r in rows] == [
        (0.5, "eo"), (0.5, "osa"), (2.0, "eo"), (2.0, "osa")
    ]  # fmt: skip
    assert rows[0]["cost_median"] == pytest.approx(results[0][0].summary()["cost"]["median"])


def test_sweep_obstacles_has_violation_rate() -> None:
    grid = Grid("VisionGuidance/ObstacleAvoidance-v0", ("eo-cc",), 4, axes={"noise": [True]})
    rows = sweep_rows(grid, run_sweep(grid))
    assert 0.0 <= rows[0]["violation_rate"] <= 1.0


def test_grid_refuses_a_policy_twice() -> None:
    with pytest.raises(ValueError, match="policy listed twice: \\['eo'\\]"):
        Grid(ENV, ("eo", "osa", "eo"), 3)


def test_sweep_refuses_unknown_backend() -> None:
    with pytest.raises(ValueError, match="backend must be one of"):
        run_sweep(Grid(ENV, ("eo",), 1), backend="dask")


def test_cli_sweep_writes_cells_and_table(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    proc = run_cli(
        "sweep", "--policy", "eo", "osa", "--grid", "dt=[0.1,0.2]", "--episodes", "5",
        "--chunk", "2", "--env-kwargs", "scenario=random", "--out", str(out),
        cwd=ROOT, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "| dt | policy | miss [ft] | J |" in proc.stdout
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "rendezvous-v0_dt-0.1_scenario-random.csv", "rendezvous-v0_dt-0.1_scenario-random.json",
        "rendezvous-v0_dt-0.2_scenario-random.csv", "rendezvous-v0_dt-0.2_scenario-random.json",
        "sweep.csv", "sweep.md",
    ]  # fmt: skip
    meta = json.loads((out / "rendezvous-v0_dt-0.2_scenario-random.json").read_text())
    assert meta["env_kwargs"] == {"scenario": "random", "dt": 0.2}
    assert meta["sweep"]["backend"] == "serial"
    assert [s["episodes"] for s in meta["summary"]] == [5, 5]
    report = run_cli("report", str(out), cwd=ROOT, timeout=120)  # evaluate's reader reads them
    assert report.returncode == 0, report.stderr
    # every cell's file reported, with the medians the sweep's own table printed for the cell
    swept = {(row[0], row[1]): (row[2], row[3]) for row in _table_rows(proc.stdout, "| dt |")}
    assert set(swept) == {(dt, p) for dt in ("0.1", "0.2") for p in ("eo", "osa")}
    sections = report.stdout.split("\n`")[1:]
    for dt in ("0.1", "0.2"):
        name = f"rendezvous-v0_dt-{dt}_scenario-random.json"
        (section,) = [s for s in sections if s.startswith(f"{name}`: ")]
        assert f"{{'scenario': 'random', 'dt': {dt}}}" in section.splitlines()[0]
        rows = {row[0]: (row[1], row[-1]) for row in _table_rows(section, "| policy |")}
        assert rows == {p: swept[dt, p] for p in ("eo", "osa")}, (name, rows)


def _table_rows(text: str, header: str) -> list[list[str]]:
    """The cells of every row of the first markdown table in ``text`` whose header line starts
    with ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
    return rows


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--grid", "sigma=1"], "grid axis 'sigma' must be a non-empty list"),
        (["--grid", "sigma=[1,-2]"], "sigma"),  # the env's range check, naming the cell
        (["--grid", "sigma=[1]", "--policy", "nope"], "unknown policy 'nope'"),
        (["--env", "VisionGuidance/Nope-v0"], "unknown env id"),
        (["--address", "auto"], "--address is an option of --backend ray"),
        (["--num-cpus", "2"], "--num-cpus is an option of the parallel backends"),
        (["--chunk", "0"], "chunk = 0"),
        (["--policy", "eo", "eo"], "policy listed twice"),
        (["--grid", "dt=[0.1,0.1]"], "lists a value twice"),
        (["--env-kwargs", "max_episode_steps=5"], "max_episode_steps"),  # the batched env's
        (["--backend", "ray", "--address", "x:1", "--num-cpus", "2"], "not with --address"),
    ],
)
def test_cli_sweep_refuses_before_any_work(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "never"
    proc = run_cli("sweep", "--episodes", "2", "--out", str(out), *args, cwd=ROOT, timeout=120)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert not out.exists()


def test_cli_sweep_names_the_ray_extra(tmp_path: Path) -> None:
    from tests.extras import HAVE_RAY

    if HAVE_RAY:
        pytest.skip("ray is installed here (tests/test_ray.py runs the backend)")
    proc = run_cli("sweep", "--backend", "ray", "--out", str(tmp_path / "x"), cwd=ROOT)
    assert proc.returncode == 2
    assert 'pip install "vision-guidance[ray]"' in proc.stderr


@pytest.mark.skipif(HAVE_RLLIB, reason="RLlib is installed here")
def test_rllib_example_names_the_extra_when_missing() -> None:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "train.rllib", "--iterations", "1"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2
    assert (
        proc.stderr.strip()
        == 'error: RLlib needs the rllib extra: pip install "vision-guidance[rllib]"'
    )


@pytest.mark.skipif(HAVE_TRAIN, reason="SB3 is installed here")
def test_zoo_module_names_the_extra_when_missing() -> None:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "train.zoo", "hyperparams"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 1
    (line,) = proc.stderr.splitlines()  # one line, naming pyproject's torch pin
    assert line.startswith("error: ") and f'pip install "torch=={torch_pin()}"' in line, line


def test_cli_sweep_reports_a_failing_task_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A task that fails after the checks (here a stand-in error) ends the command with exit
    status 2 and one error line naming it; no result file is written."""
    import train.sweep
    from train.cli import main

    def broken(*args: object) -> list:
        raise FloatingPointError("EKF produced a non-finite state")

    monkeypatch.setattr(train.sweep, "run_task", broken)
    out = tmp_path / "sweep"
    assert main(["sweep", "--episodes", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        "error: a sweep task failed (FloatingPointError: EKF produced a non-finite state)"
    )
    assert list(out.iterdir()) == []
