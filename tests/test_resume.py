"""A training killed (SIGKILL) at a moment during learning, then resumed with ``--resume``,
ends as the same run not interrupted: the same parameters, optimizer state, normalisation
statistics and learning curve, bit for bit (train/ppo.py checkpoints)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.cli_runner import run_cli
from tests.extras import needs_train
from train.ppo import checkpoint_every

pytestmark = needs_train
RUN = ("Rendezvous-v0", "ppo-residual_seed4")
SETTINGS = (
    "train", "--agent", "residual", "--seed", "4", "--smoke", "--steps", "2048",
    "--hyperparams", "checkpoint_freq=256", "--no-progress",
)  # fmt: skip
"""8 rollouts of 2 envs x 128 steps, a checkpoint after each, evaluations every 512 steps."""


def _checkpoint_step(run: Path) -> int:
    from train.ppo import read_checkpoint

    try:
        return int(read_checkpoint(run / "checkpoint.pkl", state=False)["timesteps"])
    except ValueError:  # not there yet
        return 0


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("whole")
    proc = run_cli(*SETTINGS, "--out", str(out), cwd=out)
    assert proc.returncode == 0, proc.stderr
    assert "a checkpoint every 256 env-steps" in proc.stderr
    return out.joinpath(*RUN)


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """The run killed 0.4 s after its checkpoint at env-step 768 (in the middle of a later
    rollout or evaluation); the checkpoint's step when it died."""
    out = tmp_path_factory.mktemp("killed")
    run = out.joinpath(*RUN)
    proc = subprocess.Popen(
        [sys.executable, "-m", "train", *SETTINGS, "--out", str(out)],
        cwd=out, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while _checkpoint_step(run) < 768:
        assert proc.poll() is None, "the run ended before the moment to kill it"
        assert time.monotonic() < deadline
        time.sleep(0.01)
    time.sleep(0.4)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    assert not (run / "meta.json").exists(), "the run finished before it was killed"
    return run, _checkpoint_step(run)


def _params(path: Path) -> dict[str, np.ndarray]:
    """A saved model's policy parameters and optimizer state, as arrays."""
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    out = {f"policy.{k}": v.numpy() for k, v in model.policy.state_dict().items()}
    for i, state in model.policy.optimizer.state_dict()["state"].items():
        out |= {f"adam.{i}.{k}": np.asarray(v) for k, v in state.items()}
    return out


def _normalisation(path: Path) -> list[np.ndarray]:
    import pickle

    with open(path, "rb") as fh:
        norm = pickle.load(fh)
    rms = (norm.obs_rms, norm.ret_rms)
    return [np.asarray(x) for r in rms for x in (r.mean, r.var, r.count)]


@pytest.mark.slow
def test_an_unfinished_run_is_refused_without_resume(killed: tuple[Path, int]) -> None:
    run, step = killed
    proc = run_cli(*SETTINGS, "--out", str(run.parents[1]), cwd=run.parents[1])
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert f"holds an unfinished run (its checkpoint is at env-step {step:,} of 2,048)" in line
    assert "pass --resume" in line


@pytest.mark.slow
def test_a_resume_with_other_settings_is_refused(killed: tuple[Path, int]) -> None:
    run, _ = killed
    other = [a if a != "2048" else "4096" for a in SETTINGS]
    proc = run_cli(*other, "--resume", "--out", str(run.parents[1]), cwd=run.parents[1])
    assert proc.returncode == 2
    assert "hyperparameter n_timesteps is 2048 in" in proc.stderr and "4096 here" in proc.stderr


@pytest.mark.slow
def test_the_resumed_run_equals_the_uninterrupted_run_bit_for_bit(
    uninterrupted: Path, killed: tuple[Path, int]
) -> None:
    run, step = killed
    assert 768 <= step < 2048
    proc = run_cli(*SETTINGS, "--resume", "--out", str(run.parents[1]), cwd=run.parents[1])
    assert proc.returncode == 0, proc.stderr
    assert f"resuming {run} from env-step {step:,}" in proc.stderr
    meta = json.loads((run / "meta.json").read_text())
    assert meta["timesteps"] == 2048 and meta["resumed_from"] == [step]
    assert not (run / "checkpoint.pkl").exists()
    # the learning curve, continuous and equal (every evaluation once, at the same steps)
    assert (run / "evaluations.csv").read_text() == (uninterrupted / "evaluations.csv").read_text()
    for name in ("best_model.zip", "final_model.zip"):
        mine, theirs = _params(run / name), _params(uninterrupted / name)
        assert mine.keys() == theirs.keys() and len(mine) > 10
        for key in mine:
            assert np.array_equal(mine[key], theirs[key]), (name, key)
    for name in ("best_vecnormalize.pkl", "final_vecnormalize.pkl"):
        for a, b in zip(
            _normalisation(run / name), _normalisation(uninterrupted / name), strict=True
        ):
            assert np.array_equal(a, b), name
    final = json.loads((run / "final_eval.json").read_text())
    reference = json.loads((uninterrupted / "final_eval.json").read_text())
    for scenario in ("paper", "random"):
        assert final[scenario] == reference[scenario]
    # a finished run is not resumed again
    again = run_cli(*SETTINGS, "--resume", "--out", str(run.parents[1]), cwd=run.parents[1])
    assert again.returncode == 2
    assert "holds a finished run (2,048 env-steps): nothing to resume" in again.stderr


def test_resume_needs_a_checkpoint(tmp_path: Path) -> None:
    proc = run_cli(*SETTINGS, "--resume", "--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 2
    assert "has no checkpoint (checkpoint.pkl) to resume" in proc.stderr
    assert not tmp_path.joinpath(*RUN).exists()


def test_checkpoints_redo_at_most_a_twentieth_of_the_budget_or_one_rollout() -> None:
    big = {"n_timesteps": 3_000_000, "n_envs": 64, "n_steps": 256}
    every = checkpoint_every(big)
    assert every % (64 * 256) == 0 and 0.04 * 3_000_000 < every <= 0.05 * 3_000_000
    assert checkpoint_every({"n_timesteps": 1024, "n_envs": 2, "n_steps": 128}) == 256
    assert checkpoint_every({**big, "checkpoint_freq": 40_000}) == 2 * 64 * 256


@pytest.mark.slow
def test_a_run_that_died_in_its_final_evaluation_resumes_to_the_same_end(
    uninterrupted: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A crash after learning ended (in the final evaluation) leaves the checkpoint of the
    last step: the resume trains nothing more and ends as the uninterrupted run."""
    import train.ppo as ppo

    hp = ppo.load_hyperparams(
        "VisionGuidance/Rendezvous-v0", "residual", smoke=True, overrides=["checkpoint_freq=256"]
    )
    hp["n_timesteps"] = 2048

    def crash(*args: object, **kwargs: object) -> None:
        raise RuntimeError("died in the final evaluation")

    with monkeypatch.context() as patch:
        patch.setattr(ppo, "final_evaluation", crash)
        with pytest.raises(RuntimeError, match="died in the final evaluation"):
            ppo.train("VisionGuidance/Rendezvous-v0", "residual", 4, hp, tmp_path, False)
    run = tmp_path.joinpath(*RUN)
    assert _checkpoint_step(run) == 2048 and (run / "failed.txt").exists()
    ppo.train("VisionGuidance/Rendezvous-v0", "residual", 4, hp, tmp_path, False, resume=True)
    assert not (run / "failed.txt").exists()
    assert json.loads((run / "meta.json").read_text())["resumed_from"] == [2048]
    assert (run / "evaluations.csv").read_text() == (uninterrupted / "evaluations.csv").read_text()
    mine, theirs = _params(run / "final_model.zip"), _params(uninterrupted / "final_model.zip")
    assert all(np.array_equal(mine[k], theirs[k]) for k in theirs)
    final = json.loads((run / "final_eval.json").read_text())
    assert final["random"] == json.loads((uninterrupted / "final_eval.json").read_text())["random"]
