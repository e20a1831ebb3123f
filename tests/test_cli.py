"""The ``vision-guidance`` command line, run as a subprocess like a user would."""

from __future__ import annotations

import base64
import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from tests.cli_runner import run_cli, run_cli_process
from tests.extras import HAVE_PLOT, needs_plot, needs_train

RDV = "VisionGuidance/Rendezvous-v0"


def test_evaluate_writes_table_csv_and_json(tmp_path: Path) -> None:
    """The command as a subprocess (the entry point ``python -m train``)."""
    out = tmp_path / "res"
    proc = run_cli_process(
        "evaluate",
        "--env",
        "VisionGuidance/Rendezvous-v0",
        "--policy",
        "eo",
        "osa",
        "--episodes",
        "3",
        "--seed",
        "5",
        "--out",
        str(out),
        "--no-vectorized",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "| policy | miss [ft] |" in proc.stdout
    assert "| eo |" in proc.stdout and "| osa |" in proc.stdout
    rows = list(csv.DictReader((out / "rendezvous-v0.csv").open()))
    assert [r["policy"] for r in rows] == ["eo"] * 3 + ["osa"] * 3
    assert [float(r["seed"]) for r in rows[:3]] == [5.0, 6.0, 7.0]  # same seeds for all
    meta = json.loads((out / "rendezvous-v0.json").read_text())
    assert meta["episodes"] == 3 and meta["seeds"] == [5, 7] and not meta["vectorized"]
    eo = meta["summary"][0]
    med = sorted(float(r["miss_distance"]) for r in rows[:3])[1]
    assert eo["miss_distance"]["median"] == pytest.approx(med)


def test_evaluate_obstacle_mission_reports_violations(tmp_path: Path) -> None:
    proc = run_cli(
        "evaluate",
        "--env",
        "VisionGuidance/ObstacleAvoidance-v0",
        "--policy",
        "osa-margin",
        "--episodes",
        "2",
        "--env-kwargs",
        "noise=False",
        "--out",
        str(tmp_path),
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "violation rate" in proc.stdout and "min obstacle dist" in proc.stdout
    meta = json.loads((tmp_path / "obstacleavoidance-v0_noise-False.json").read_text())
    assert meta["env_kwargs"] == {"noise": False}
    assert meta["summary"][0]["violation_rate"] == 0.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["evaluate", "--env", "VisionGuidance/Nope-v0", "--episodes", "1"], "Nope-v0"),
        (["evaluate", "--policy", "lqr", "--episodes", "1"], "unknown policy 'lqr'"),
        (["evaluate", "--episodes", "0"], "episodes must be >= 1"),
        (
            ["evaluate", "--env-kwargs", "dt=-1", "--episodes", "1"],
            "'dt' must be in [0.001, 1] [s]",
        ),
        (["evaluate", "--env-kwargs", "nokey", "--episodes", "1"], "'nokey' is not key=value"),
        (["evaluate", "--seed", "-1", "--episodes", "1"], "error: "),
    ],
)
def test_bad_cli_input_exits_nonzero_naming_it(
    tmp_path: Path, args: list[str], message: str
) -> None:
    proc = run_cli(*args, "--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_vectorized_evaluation_runs_the_single_env_episodes_of_its_seeds(tmp_path: Path) -> None:
    """The batched evaluation's episode i is the single env's episode of seed + i: the same
    per-episode costs as ``--no-vectorized``, noise included."""
    costs = {}
    for flag in ("--vectorized", "--no-vectorized"):
        out = tmp_path / flag.strip("-")
        proc = run_cli(
            "evaluate", "--policy", "eo", "osa", "--episodes", "40", "--seed", "2",
            "--env-kwargs", "scenario=random", "--out", str(out), flag, cwd=tmp_path,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        rows = list(csv.DictReader((out / "rendezvous-v0_scenario-random.csv").open()))
        assert len(rows) == 80
        costs[flag] = {(r["policy"], float(r["seed"])): float(r["cost"]) for r in rows}
    assert "single env, seeds 2-41" in proc.stdout
    expected = {(p, float(s)) for p in ("eo", "osa") for s in range(2, 42)}
    assert set(costs["--vectorized"]) == expected
    for key, cost in costs["--no-vectorized"].items():
        assert costs["--vectorized"][key] == pytest.approx(cost, rel=1e-9)


@needs_train
@needs_plot
@pytest.mark.slow
def test_demo_scores_the_main_laws_and_one_agent_per_kind_then_writes_a_report(
    tmp_path: Path,
) -> None:
    from train.demo import DEMO_ENVS, figure_paths, planned_outputs

    out = tmp_path / "demo"
    proc = run_cli("demo", "--episodes", "3", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    agents = {  # one shipped agent per kind, training seed 0
        "rendezvous-v0": ["ppo-plain_seed0", "ppo-residual_seed0"],
        "obstacleavoidance-v0": ["ppo-plain_seed0", "ppo-residual-cc_seed0", "ppo-residual_seed0"],
        "movingtarget-v0": ["ppo-plain_seed0", "ppo-residual_seed0"],
    }
    lq = ["oracle", "eo", "osa", "msa", "msa_net"]
    laws_of = {"rendezvous-v0": lq, "obstacleavoidance-v0": ["eo", "osa", "eo-cc"],
               "movingtarget-v0": lq}  # fmt: skip
    for stem, runs in agents.items():
        for suffix in ("", "_scenario-random"):
            meta = json.loads((out / f"{stem}{suffix}.json").read_text())
            names = [s["policy"] for s in meta["summary"]]
            assert names[: len(laws_of[stem])] == laws_of[stem]
            assert all(n.startswith("ppo:") for n in names[len(laws_of[stem]) :])
            assert [Path(n[4:]).name for n in names[len(laws_of[stem]) :]] == runs
            assert meta["seeds"] == [0, 2]
    # every file the demo plans (checked before its work) written, and nothing else
    written = sorted(p for p in out.rglob("*") if p.is_file())
    assert written == sorted(planned_outputs(out, DEMO_ENVS))
    figures = sorted(figure_paths(out / "figures"))  # the paper's figures, the curves
    for path in figures:
        data = path.read_bytes()
        assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 10_000, path
    report = (out / "report.md").read_text()
    assert "## Headline" in report and "### Rendezvous-v0 (3 episodes per cell)" in report
    links = re.findall(r"^!\[([^]]*)\]\(([^)]*)\)$", report, re.M)  # each figure, once
    assert sorted(links) == sorted((p.stem, p.relative_to(out).as_posix()) for p in figures)
    page = (out / "report.html").read_text()
    inline = re.findall(r'<img src="data:image/png;base64,([^"]*)" alt="([^"]*)">', page)
    assert sorted(inline) == sorted((base64.b64encode(p.read_bytes()).decode(), p.stem)
                                    for p in figures)  # fmt: skip
    # the headline on stdout: every law of every mission, no line over 100 columns
    assert "PPO residual-cc (seed 0)" in proc.stdout and "msa_net" in proc.stdout
    lines = proc.stdout.splitlines()
    assert lines[-1] == str(out / "report.html")  # the report's path, last
    assert max(len(line) for line in lines[:-2]) <= 100  # the tables
    # not a terminal: progress as log lines with an ETA
    assert "MovingTarget-v0 random: " in proc.stderr and "ETA" in proc.stderr
    # a second run refuses to replace the first's files, before any work
    again = run_cli("demo", "--episodes", "3", "--out", str(out), cwd=tmp_path)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert "ETA" not in again.stderr


def test_evaluate_refuses_to_replace_results_without_overwrite(tmp_path: Path) -> None:
    args = ("evaluate", "--policy", "eo", "--episodes", "2", "--out", str(tmp_path / "r"))
    first = run_cli(*args, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    table = (tmp_path / "r" / "rendezvous-v0.csv").read_text()
    second = run_cli(*args[:-2], "--seed", "7", "--out", str(tmp_path / "r"), cwd=tmp_path)
    assert second.returncode == 2
    assert "rendezvous-v0.csv" in second.stderr and "--overwrite" in second.stderr
    assert (tmp_path / "r" / "rendezvous-v0.csv").read_text() == table  # untouched
    third = run_cli(*args[:-2], "--seed", "7", "--out", str(tmp_path / "r"), "--overwrite",
                    cwd=tmp_path)  # fmt: skip
    assert third.returncode == 0, third.stderr
    rows = list(csv.DictReader((tmp_path / "r" / "rendezvous-v0.csv").open()))
    assert [r["seed"] for r in rows] == ["7", "8"]  # integers written as integers
    assert [r["steps"] for r in rows] == [rows[0]["steps"]] * 2 and rows[0]["steps"].isdigit()


def _summary(policy: str, median: float) -> dict:
    cols = ["miss_distance", "terminal_cost", "control_cost", "cost"]
    return {"policy": policy, **{c: {"median": median, "ci95": [median, median]} for c in cols}}


def test_report_rows_over_seeds_keep_folders_apart_and_refuse_a_seed_twice(
    tmp_path: Path,
) -> None:
    a, b = "ppo:agents/Rendezvous-v0/ppo-plain_seed", "ppo:elsewhere/Rendezvous-v0/ppo-plain_seed"
    summary = [_summary("eo", 300.0)] + [
        _summary(f"{a}{s}", m) for s, m in ((0, 1.0), (1, 3.0), (2, 9.0))
    ]
    summary.append(_summary(f"{b}0", 50.0))
    meta = {"env_id": RDV, "episodes": 10, "env_kwargs": {}, "summary": summary}
    (tmp_path / "x.json").write_text(json.dumps(meta))
    proc = run_cli("report", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "| PPO plain (agents/Rendezvous-v0), 3 seeds | " in proc.stdout
    assert "| 3.00 (1.00-9.00) |" in proc.stdout  # median over seeds (min-max)
    assert "| PPO plain (elsewhere/Rendezvous-v0) | 50.00 [50.00, 50.00]" in proc.stdout
    meta["summary"].append(_summary(f"{a}1", 4.0))
    (tmp_path / "x.json").write_text(json.dumps(meta))
    proc = run_cli("report", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 2 and "seed listed twice" in proc.stderr
    assert "| policy |" not in proc.stdout  # nothing printed before the refusal


@needs_train
def test_evaluate_checks_everything_before_any_episode(tmp_path: Path) -> None:
    """A bad second env id, an agent of another env, an --out at a file, a bare --env-kwargs
    entry: exit 2 naming the fault, and nothing written."""
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    agent = "ppo:" + str(
        Path(__file__).resolve().parents[1] / "agents/Rendezvous-v0/ppo-plain_seed0"
    )
    cases = [
        (["--env", RDV, "Nope-v0", "--out", str(tmp_path / "o1")], "unknown env id 'Nope-v0'"),
        (
            ["--env", "VisionGuidance/ObstacleAvoidance-v0", "--policy", "eo", agent,
             "--out", str(tmp_path / "o2")],
            "was trained on VisionGuidance/Rendezvous-v0, not VisionGuidance/ObstacleAvoidance-v0",
        ),
        (["--out", str(a_file)], "is not a writable folder"),
        (["--out", str(a_file / "under")], "is not a writable folder"),
        (["--env-kwargs", "dt", "--out", str(tmp_path / "o3")], "'dt' is not key=value"),
    ]  # fmt: skip
    for extra, message in cases:
        proc = run_cli("evaluate", "--episodes", "2", *extra, cwd=tmp_path)
        assert proc.returncode == 2, (extra, proc.stderr)
        assert message in proc.stderr, (extra, proc.stderr)
        assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]  # no output anywhere
    proc = run_cli("figures", "--out", str(a_file), cwd=tmp_path)
    assert proc.returncode == 2 and "is not a writable folder" in proc.stderr


def test_report_on_a_corrupt_json_names_the_file_and_prints_no_table(tmp_path: Path) -> None:
    (tmp_path / "a.json").write_text('{"env_id": "VisionGuidance/Rendezvous-v0", "summ')
    proc = run_cli("report", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 2
    assert "a.json is not a summary written by evaluate" in proc.stderr
    assert "Traceback" not in proc.stderr and "| policy |" not in proc.stdout


def test_wilson_interval_of_a_violation_rate() -> None:
    """3 violations in 1000 runs: [0.10 %, 0.88 %] (the normal interval would go below 0)."""
    from train.evaluate import wilson_interval

    lo, hi = wilson_interval(3, 1000)
    assert (round(100 * lo, 2), round(100 * hi, 2)) == (0.10, 0.88)
    assert wilson_interval(0, 100) == (0.0, pytest.approx(0.0370, abs=1e-4))
    assert wilson_interval(100, 100) == (pytest.approx(0.9630, abs=1e-4), 1.0)
    with pytest.raises(ValueError, match="n must be >= 1"):
        wilson_interval(0, 0)


def test_obstacle_summary_has_the_violation_interval_and_each_obstacles_rate(
    tmp_path: Path,
) -> None:
    proc = run_cli(
        "evaluate", "--env", "VisionGuidance/ObstacleAvoidance-v0", "--policy", "osa-margin",
        "--episodes", "20", "--out", str(tmp_path), cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "obstacleavoidance-v0.json").read_text())["summary"][0]
    rows = list(csv.DictReader((tmp_path / "obstacleavoidance-v0.csv").open()))
    any_obstacle = [float(r["violation"]) for r in rows]
    per_obstacle = [[float(r[f"violation_point{i}"]) for r in rows] for i in range(2)]
    assert summary["violation_rate"] == pytest.approx(np.mean(any_obstacle))
    assert summary["violation_rate_per_point"] == pytest.approx([np.mean(v) for v in per_obstacle])
    lo, hi = summary["violation_ci95"]
    assert lo <= summary["violation_rate"] <= hi
    assert "violation rate [Wilson 95 %] (per obstacle)" in proc.stdout


@pytest.mark.skipif(HAVE_PLOT, reason="checks the message of an install without the plot extra")
@pytest.mark.parametrize("command", ["figures", "demo", "pareto", "horizon"])
def test_a_figure_command_without_matplotlib_names_the_extra_before_any_work(
    tmp_path: Path, command: str
) -> None:
    out = tmp_path / "out"
    proc = run_cli(command, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        'error: the figures need matplotlib: pip install "vision-guidance[plot]"'
    ]
    assert not out.exists()


def test_compact_tables_give_a_constant_without_a_ci_and_short_agent_names(
    tmp_path: Path,
) -> None:
    """A batch's decision time is one number per policy: evaluate's table and ``report
    --decision`` give it alone, not as ``x [x, x] (x-x)``; a ``ppo:PATH`` row is named by its
    folder (evaluate.short_name)."""
    from train.evaluate import short_name

    out = tmp_path / "res"
    proc = run_cli("evaluate", "--policy", "eo", "osa", "--episodes", "4", "--out", str(out),
                   cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    eo_row = next(line for line in proc.stdout.splitlines() if line.startswith("| eo |"))
    decision = eo_row.strip("|").split("|")[-1].strip()
    assert float(decision) > 0  # a plain number
    rep = run_cli("report", str(out), "--decision", cwd=tmp_path)
    assert rep.returncode == 0, rep.stderr
    assert "decision [us/step]" in rep.stdout
    row = next(line for line in rep.stdout.splitlines() if line.startswith("| osa |"))
    assert float(row.strip("|").split("|")[-1]) > 0
    plain = run_cli("report", str(out), cwd=tmp_path)
    assert "decision" not in plain.stdout
    assert short_name("ppo:agents/Rendezvous-v0/ppo-residual_seed2") == "ppo:ppo-residual_seed2"
    assert short_name("oracle").startswith("oracle (bound")
