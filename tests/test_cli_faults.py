"""Corrupt agent folders, unwritable outputs and failed runs: one-line errors naming the file,
exit 2, before any episode runs, and nothing half-written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.cli_runner import run_cli
from tests.extras import needs_plot, needs_train

ROOT = Path(__file__).resolve().parents[1]
AGENT = ROOT / "agents" / "Rendezvous-v0" / "ppo-residual_seed0"
RDV = "VisionGuidance/Rendezvous-v0"


def _corrupt(tmp: Path, name: str) -> tuple[Path, str]:
    """A copy of a shipped agent folder with one fault, and the file the error must name."""
    run = tmp / name
    shutil.copytree(AGENT, run)
    if name == "truncated-model":
        data = (run / "best_model.zip").read_bytes()
        (run / "best_model.zip").write_bytes(data[: len(data) // 3])
        return run, "best_model.zip: not a loadable SB3 PPO model"
    if name == "garbage-vecnormalize":
        (run / "best_vecnormalize.pkl").write_text("garbage")
        return run, "best_vecnormalize.pkl: not a VecNormalize file of this agent"
    if name == "empty-vecnormalize":
        (run / "best_vecnormalize.pkl").write_bytes(b"")
        return run, "best_vecnormalize.pkl: not a VecNormalize file of this agent"
    if name == "wrong-vecnormalize":  # another mission's statistics (other spaces)
        other = ROOT / "agents" / "ObstacleAvoidance-v0" / "ppo-residual_seed0"
        shutil.copy(other / "best_vecnormalize.pkl", run / "best_vecnormalize.pkl")
        return run, "best_vecnormalize.pkl: not a VecNormalize file of this agent"
    if name == "config-without-keys":
        (run / "config.json").write_text("{}")
        return run, "config.json: not a run's config (missing ['env_id', 'agent', 'hyperparams']"
    if name == "config-bad-json":
        (run / "config.json").write_text("{bad")
        return run, "config.json: not a readable JSON file"
    if name == "failed-run":
        (run / "failed.txt").write_text("RuntimeError: out of memory\n")
        return run, "its training did not finish"
    if name == "no-model":
        (run / "best_model.zip").unlink()
        return run, "best_model.zip missing"
    if name == "no-vecnormalize":
        (run / "best_vecnormalize.pkl").unlink()
        return run, "best_vecnormalize.pkl missing: the agent was trained with normalize=True"
    if name == "unfinished":  # killed: no failed.txt, no meta.json
        (run / "meta.json").unlink()
        return run, "its training did not finish (no meta.json"
    if name == "env-id-not-a-string":
        config = json.loads((run / "config.json").read_text())
        config["env_id"] = 123
        (run / "config.json").write_text(json.dumps(config))
        return run, "config.json: env_id and agent must be strings"
    if name == "bad-residual-scale":
        config = json.loads((run / "config.json").read_text())
        config["hyperparams"]["residual_scale"] = "abc"
        (run / "config.json").write_text(json.dumps(config))
        return run, "config.json: residual_scale must be a number > 0, got 'abc'"
    raise AssertionError(name)


FAULTS = [
    "truncated-model",
    "garbage-vecnormalize",
    "empty-vecnormalize",
    "wrong-vecnormalize",
    "config-without-keys",
    "config-bad-json",
    "failed-run",
    "no-model",
    "no-vecnormalize",
    "unfinished",
    "env-id-not-a-string",
    "bad-residual-scale",
]


def _one_line_error(proc, *names: str) -> None:  # type: ignore[no-untyped-def]
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])


@needs_train
@pytest.mark.parametrize("fault", FAULTS)
def test_evaluate_on_a_corrupt_agent_folder(tmp_path: Path, fault: str) -> None:
    run, message = _corrupt(tmp_path, fault)
    out = tmp_path / "out"
    proc = run_cli(
        "evaluate", "--env", RDV, "--policy", "eo", f"ppo:{run}", "--episodes", "2",
        "--out", str(out), cwd=tmp_path,
    )  # fmt: skip
    _one_line_error(proc, message, str(run))
    assert not out.exists()  # checked before the output folder is made


@needs_train
@pytest.mark.parametrize(
    "fault", ["truncated-model", "empty-vecnormalize", "config-bad-json", "env-id-not-a-string"]
)
def test_final_eval_on_a_corrupt_agent_folder(tmp_path: Path, fault: str) -> None:
    run, message = _corrupt(tmp_path, fault)
    before = (run / "final_eval.json").read_text()
    proc = run_cli("final-eval", str(run), cwd=tmp_path)
    _one_line_error(proc, message)
    assert (run / "final_eval.json").read_text() == before


@needs_train
def test_train_refuses_an_unwritable_out_before_building_anything(tmp_path: Path) -> None:
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    for out in (a_file, a_file / "under"):
        proc = run_cli("train", "--smoke", "--no-progress", "--out", str(out), cwd=tmp_path)
        _one_line_error(proc, "is not a writable folder")
    proc = run_cli(
        "train", "--smoke", "--no-progress", "--hyperparams", "n_envs=0",
        "--out", str(tmp_path / "runs"), cwd=tmp_path,
    )  # fmt: skip
    _one_line_error(proc, "hyperparameter n_envs must be an integer >= 1, got 0")
    for setting, message in (
        ("learning_rate=abc", "hyperparameter learning_rate must be a number in (0.0, inf]"),
        ("batch_size=1", "hyperparameter batch_size must be an integer >= 2, got 1"),
        ("n_steps=0", "hyperparameter n_steps must be an integer >= 1, got 0"),
        ("ent_coef=abc", "hyperparameter ent_coef must be a number in [0.0, inf]"),
        ("scenario=bogus", "hyperparameter scenario must be one of ['paper', 'random']"),
    ):
        proc = run_cli(
            "train", "--smoke", "--no-progress", "--hyperparams", setting,
            "--out", str(tmp_path / "runs"), cwd=tmp_path,
        )  # fmt: skip
        _one_line_error(proc, message)
    assert not (tmp_path / "runs").exists()


@needs_plot
def test_figures_and_report_refuse_bad_input_before_writing(tmp_path: Path) -> None:
    out = tmp_path / "figs"
    for setting in ("sigma=1e-9", "foo=1"):
        proc = run_cli("figures", "--env-kwargs", setting, "--out", str(out), cwd=tmp_path)
        _one_line_error(proc, "error: VisionGuidance/")
    assert not out.exists()
    results = tmp_path / "results"
    results.mkdir()
    (results / "a.json").write_text(json.dumps({"env_id": RDV, "summary": [{"policy": "eo"}]}))
    proc = run_cli("report", str(results), cwd=tmp_path)
    _one_line_error(proc, "a.json is not a summary written by evaluate")
    assert proc.stdout == ""


@needs_train
def test_a_retrain_into_the_folder_of_a_failed_run_clears_its_mark(tmp_path: Path) -> None:
    from policies.trained import TrainedAgent
    from train.ppo import load_hyperparams, train

    hp = load_hyperparams(RDV, "residual", smoke=True)
    run = tmp_path / "Rendezvous-v0" / "ppo-residual_seed0"
    run.mkdir(parents=True)
    (run / "failed.txt").write_text("RuntimeError: an earlier crash\n")
    assert train(RDV, "residual", 0, hp, tmp_path, progress_bar=False) == run
    assert not (run / "failed.txt").exists()
    TrainedAgent(run)  # a finished agent


@needs_train
def test_a_training_that_fails_marks_its_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An exception during learning leaves the run folder marked (failed.txt, the error's
    line), and the folder is then refused as an agent."""
    from stable_baselines3 import PPO

    from policies.trained import AgentFolderError, TrainedAgent
    from train.ppo import load_hyperparams, train

    def boom(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(PPO, "learn", boom)
    hp = load_hyperparams(RDV, "residual", smoke=True)
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(RDV, "residual", 0, hp, tmp_path, progress_bar=False)
    (run,) = [p for p in tmp_path.rglob("failed.txt")]
    assert run.read_text().startswith("RuntimeError: simulated crash")
    with pytest.raises(AgentFolderError, match="its training did not finish"):
        TrainedAgent(run.parent)


def test_outputs_are_written_whole_or_not_at_all(tmp_path: Path) -> None:
    from train.files import atomic_open, atomic_save, atomic_write_text

    target = tmp_path / "table.json"
    atomic_write_text(target, json.dumps({"a": 1}))
    with pytest.raises(RuntimeError), atomic_open(target) as fh:
        fh.write('{"a": 2, "half')
        raise RuntimeError("interrupted")
    assert json.loads(target.read_text()) == {"a": 1}  # the old content, whole

    def failing_save(path: Path) -> None:
        path.write_bytes(b"half a model")
        raise OSError("disk full")

    with pytest.raises(OSError):
        atomic_save(tmp_path / "model.zip", failing_save)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.json"]  # no temporary left


@pytest.mark.parametrize("seed", [2**64 - 1, 2**70, 2**63 - 1, -1])
def test_evaluate_refuses_a_seed_out_of_range_before_any_work(tmp_path: Path, seed: int) -> None:
    """Seeds past 2**63 (an OverflowError traceback before) or wrapping to a negative seed in
    the CSV (2**63 - 1 with 2 episodes), or negative: one line naming the value and the range,
    exit 2, nothing written; ``train.evaluate.evaluate`` and the sweep's grid refuse them too."""
    from train.evaluate import evaluate
    from train.sweep import Grid

    out = tmp_path / "out"
    proc = run_cli(
        "evaluate", "--env", RDV, "--policy", "eo", "--episodes", "2", "--seed", str(seed),
        "--out", str(out), cwd=tmp_path,
    )  # fmt: skip
    expected = (
        "--seed must be in [0, 9223372036854775806] (with 2 episodes the seeds seed .. seed + 1 "
        f"must be below 2**63), got {seed}"
    )
    _one_line_error(proc, expected)
    assert not out.exists()
    with pytest.raises(ValueError, match=r"seed must be in \[0, 9223372036854775806\]"):
        evaluate(RDV, ["eo"], 2, seed)
    with pytest.raises(ValueError, match=r"seed"):
        Grid(RDV, ("eo",), 2, seed)


def test_evaluate_writes_the_largest_seeds_exactly(tmp_path: Path) -> None:
    """The last valid first seed, 2**63 - 2 with 2 episodes: the CSV holds the seeds 2**63 - 2
    and 2**63 - 1 exactly (the batched path adds the env index as a Python int: a numpy int64
    index wrapped 2**63 - 1 + 1 to a negative seed), and the episodes are the single env's of
    those seeds."""
    import csv

    import gymnasium as gym

    from policies import make_policy
    from train.evaluate import evaluate, run_episode, write_results

    first = 2**63 - 2
    results = evaluate(RDV, ["eo"], 2, first)
    paths = write_results(results, tmp_path, "rdv", {})
    rows = list(csv.DictReader(next(p for p in paths if p.suffix == ".csv").open()))
    assert [int(r["seed"]) for r in rows] == [first, first + 1]
    env = gym.make(RDV)
    single = [run_episode(env, make_policy("eo", env), s)["cost"] for s in (first, first + 1)]
    assert [float(r["cost"]) for r in rows] == pytest.approx(single, rel=1e-9)
