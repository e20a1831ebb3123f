"""PPO training (smoke run as a subprocess), the trained-agent interface, the residual wrapper."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import vision_guidance_env  # noqa: F401
from policies import EstimatedOptimalPolicy
from policies.residual import ResidualEOWrapper
from policies.trained import TrainedAgent
from tests.cli_runner import run_cli
from train.ppo import load_hyperparams

RDV = "VisionGuidance/Rendezvous-v0"
OBS = "VisionGuidance/ObstacleAvoidance-v0"


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("runs")
    proc = run_cli(
        "train",
        "--env",
        RDV,
        "--agent",
        "residual",
        "--seed",
        "3",
        "--smoke",
        "--steps",
        "1100",  # rounded up to whole rollouts of 2 envs x 128 steps: 1280
        "--no-progress",
        "--out",
        str(out),
        cwd=out,
    )
    assert proc.returncode == 0, proc.stderr
    assert "1,280 env-steps (1,100 rounded up), whole rollouts of 2 envs x 128 steps" in (
        proc.stderr
    )
    assert "final evaluation, paper scenario (seeds 20000-20002): median J " in proc.stdout
    assert "{" not in proc.stdout  # a summary, not the raw JSON
    return out / "Rendezvous-v0" / "ppo-residual_seed3"


@pytest.mark.slow
def test_smoke_training_saves_model_config_and_evaluation(smoke_run: Path) -> None:
    for name in (
        "best_model.zip",
        "best_vecnormalize.pkl",
        "config.yml",
        "config.json",
        "command.txt",
        "meta.json",
        "final_eval.json",
        "evaluations.csv",
    ):
        assert (smoke_run / name).exists(), name
    config = json.loads((smoke_run / "config.json").read_text())
    assert config["hyperparams"]["n_timesteps"] == 1100 and config["seed"] == 3
    meta = json.loads((smoke_run / "meta.json").read_text())
    assert meta["timesteps"] == 1280  # whole rollouts, as the command said
    final = json.loads((smoke_run / "final_eval.json").read_text())
    assert {"paper", "random", "version", "git_commit"} == set(final)
    assert np.isfinite(final["paper"]["median_cost"])
    assert "train" in (smoke_run / "command.txt").read_text()


@pytest.mark.slow
def test_save_load_round_trip_gives_identical_deterministic_actions(
    smoke_run: Path, tmp_path: Path
) -> None:
    import shutil

    original = TrainedAgent(smoke_run)
    copy = tmp_path / "copy"
    copy.mkdir()
    original.model.save(copy / "best_model.zip")  # save the loaded model again
    for name in ("best_vecnormalize.pkl", "config.json", "meta.json"):
        shutil.copy(smoke_run / name, copy / name)
    reloaded = TrainedAgent(copy)
    env = gym.make(RDV, scenario="random")
    obs, _ = env.reset(seed=0)
    batch = []
    for _ in range(20):
        act_a, _ = original.predict(obs, deterministic=True)
        act_b, _ = reloaded.predict(obs, deterministic=True)
        assert np.array_equal(act_a, act_b)
        batch.append(obs)
        obs, *_ = env.step(act_a)
    # a batch of observations gives the same actions as one at a time
    together, _ = reloaded.predict(np.array(batch))
    one_by_one = np.array([reloaded.predict(o)[0] for o in batch])
    np.testing.assert_allclose(together, one_by_one, atol=1e-6)


@pytest.mark.slow
def test_trained_agent_is_evaluated_beside_the_laws(smoke_run: Path, tmp_path: Path) -> None:
    proc = run_cli(
        "evaluate",
        "--env",
        RDV,
        "--policy",
        "eo",
        f"ppo:{smoke_run}",
        "--episodes",
        "2",
        "--out",
        str(tmp_path),
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"| ppo:{smoke_run.name} |" in proc.stdout  # named by its folder (short_name)


@pytest.mark.parametrize("env_id", [RDV, OBS])
def test_residual_wrapper_passes_checkers_and_zero_residual_is_eo(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # gymnasium always notes that a wrapper is not the raw env; nothing else may warn
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(ResidualEOWrapper(gym.make(env_id)), skip_render_check=True)
        sb3_check_env(ResidualEOWrapper(gym.make(env_id)))
    wrapped = ResidualEOWrapper(gym.make(env_id, diagnostics=True), scale=0.25)
    plain = gym.make(env_id)
    eo = EstimatedOptimalPolicy(plain)
    obs_w, _ = wrapped.reset(seed=4)
    obs_p, _ = plain.reset(seed=4)
    zero = np.zeros(wrapped.action_space.shape, dtype=np.float32)
    for _ in range(30):
        obs_w, r_w, *_ = wrapped.step(zero)
        obs_p, r_p, *_ = plain.step(eo.predict(obs_p)[0])
        assert np.array_equal(obs_w, obs_p) and r_w == r_p
    _, _, _, _, info = wrapped.step(np.ones_like(zero))
    assert np.allclose(
        info["accel"][list(plain.unwrapped.controlled_axes)] / 10.0
        if env_id == RDV
        else info["accel"][1:] / 30.0,
        np.clip(info["eo_action"] + 0.25, -1.0, 1.0),
        atol=1e-6,
    )


def test_hyperparams_resolve_and_reject_unknown_keys() -> None:
    hp = load_hyperparams(RDV, "residual", smoke=True, overrides=["learning_rate=0.001"])
    assert hp["n_timesteps"] == 1024 and hp["learning_rate"] == 0.001
    assert hp["policy_kwargs"]["log_std_init"] == -2.0  # the residual block
    with pytest.raises(ValueError, match="unknown hyperparameter 'lr'"):
        load_hyperparams(RDV, overrides=["lr=0.1"])
    # values are parsed with literal_eval: code is kept as a plain string, never run
    assert load_hyperparams(RDV, overrides=["policy=__import__('os')"])["policy"] == (
        "__import__('os')"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["train", "--env", "VisionGuidance/Nope-v0", "--smoke"], "unknown env id"),
        (["train", "--smoke", "--hyperparams", "nope=1"], "unknown hyperparameter 'nope'"),
        (["train", "--algo", "sac", "--smoke"], "unknown algo 'sac'"),
        (["train", "--smoke", "--steps", "0"], "--steps must be at least 1, got 0"),
        (["evaluate", "--policy", "ppo:/no/such/run", "--episodes", "1"], "/no/such/run"),
    ],
)
def test_bad_train_cli_input_exits_nonzero(tmp_path: Path, args: list[str], message: str) -> None:
    proc = run_cli(*args, "--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode != 0
    assert message in proc.stderr


@pytest.mark.parametrize("env_id", [RDV, OBS])
def test_cost_to_go_shaping_changes_the_return_by_a_policy_free_constant(env_id: str) -> None:
    from train.wrappers import CostToGoShaping

    shaped_env = CostToGoShaping(gym.make(env_id))
    eo = EstimatedOptimalPolicy(shaped_env)
    for policy in ("eo", "zero"):
        obs, _ = shaped_env.reset(seed=1)
        phi0 = shaped_env.potential(obs)
        shaped = unshaped = 0.0
        done = False
        while not done:
            act = eo.predict(obs)[0] if policy == "eo" else np.zeros(eo.action_space.shape)
            obs, r, terminated, truncated, info = shaped_env.step(act)
            shaped += r
            unshaped += info["unshaped_reward"]
            done = terminated or truncated
        assert shaped == pytest.approx(unshaped - phi0, rel=1e-9, abs=1e-6)
        assert unshaped == pytest.approx(-info["cost"], rel=1e-12)


@pytest.mark.slow
def test_trained_residual_agent_takes_eo_from_the_env_it_acts_in(smoke_run: Path) -> None:
    env = gym.make(RDV, a_max=5.0)
    agent = TrainedAgent(smoke_run, env=env)
    assert agent.eo is not None and agent.eo.mission.a_max == 5.0
    default = TrainedAgent(smoke_run).eo
    assert default is not None and default.mission.a_max == 10.0  # the default config


def test_shaping_requires_no_discount(tmp_path: Path) -> None:
    from train.ppo import train

    hp = load_hyperparams(RDV, "plain", smoke=True, overrides=["gamma=0.99"])
    assert hp["shaping"] is True
    with pytest.raises(ValueError, match="shaping=True needs gamma=1"):
        train(RDV, "plain", 0, hp, tmp_path, progress_bar=False)


@pytest.mark.slow
def test_subprocess_workers_train_too(tmp_path: Path) -> None:
    proc = run_cli(
        "train", "--env", OBS, "--agent", "residual", "--smoke", "--no-progress",
        "--hyperparams", "vec_env=subproc", "n_timesteps=256", "--out", str(tmp_path),
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "ObstacleAvoidance-v0" / "ppo-residual_seed0" / "best_model.zip").exists()


@pytest.mark.slow
def test_an_agent_trained_on_features_reloads_and_acts_on_raw_observations(
    tmp_path: Path,
) -> None:
    proc = run_cli(
        "train", "--env", RDV, "--agent", "plain", "--smoke", "--no-progress",
        "--hyperparams", "features=True", "--out", str(tmp_path), cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    run = tmp_path / "Rendezvous-v0" / "ppo-plain_seed0"
    agent = TrainedAgent(run)
    assert agent.features
    env = gym.make(RDV)
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)
    assert action.shape == env.action_space.shape and np.all(np.abs(action) <= 1.0)
    batch, _ = agent.predict(np.stack([obs, obs]))
    np.testing.assert_allclose(batch[0], action, atol=1e-6)


def test_train_without_the_train_extra_names_it_and_writes_nothing(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    import importlib.util

    from train.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "yaml" else real(name, *a)
    )
    rc = main(["train", "--env", RDV, "--smoke", "--no-progress", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "training needs pyyaml, not installed" in err and "vision-guidance[train]" in err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("override", ["n_envs=0", "learning_rate='abc'", "eval_episodes=0"])
def test_a_bad_hyperparameter_fails_before_the_run_folder_exists(
    tmp_path: Path, override: str
) -> None:
    from train.ppo import train

    hp = load_hyperparams(RDV, "residual", smoke=True, overrides=[override])
    with pytest.raises((ValueError, TypeError)):
        train(RDV, "residual", 0, hp, tmp_path, progress_bar=False)
    assert not any(tmp_path.iterdir())


def test_an_agent_without_the_train_extra_names_it(monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    """``evaluate --policy ppo:RUN`` on an install without stable-baselines3: one line naming
    the extra, exit 2."""
    import sys

    from train.cli import main

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import fails
    agent = Path(__file__).resolve().parents[1] / "agents/Rendezvous-v0/ppo-residual_seed0"
    rc = main(
        ["evaluate", "--policy", f"ppo:{agent}", "--episodes", "1", "--out", "/nonexistent/x"]
    )
    err = capsys.readouterr().err
    assert rc == 2
    assert "a trained agent needs the train extra" in err and "vision-guidance[train]" in err


def test_the_residual_cc_wrappers_add_to_the_chance_constrained_law() -> None:
    """A zero residual on the residual-cc kind is eo-cc exactly, in the single-env wrapper and
    the VecEnv wrapper alike; the base law is not EO."""
    from policies import make_policy
    from policies.residual import RESIDUAL_LAWS, base_law
    from train.vec_env import BatchedVecEnv
    from train.wrappers import VecResidualEO

    assert RESIDUAL_LAWS["residual-cc"] == "eo-cc"
    wrapped = ResidualEOWrapper(gym.make(OBS), scale=0.25, law="eo-cc")
    plain = gym.make(OBS)
    cc, eo = make_policy("eo-cc", plain), EstimatedOptimalPolicy(plain)
    obs_w, _ = wrapped.reset(seed=2)
    obs_p, _ = plain.reset(seed=2)
    zero = np.zeros(wrapped.action_space.shape, dtype=np.float32)
    differs = False
    for _ in range(60):
        action = cc.predict(obs_p)[0]
        differs |= bool(np.any(action != eo.predict(obs_p)[0]))
        obs_w, r_w, *_ = wrapped.step(zero)
        obs_p, r_p, *_ = plain.step(action)
        assert np.array_equal(obs_w, obs_p) and r_w == r_p
    assert differs
    venv = VecResidualEO(BatchedVecEnv(OBS, 3), 0.25, law="eo-cc")
    ref = BatchedVecEnv(OBS, 3)
    venv.seed(2)
    ref.seed(2)
    obs_v, obs_r = venv.reset(), ref.reset()
    reference = base_law("residual-cc", plain)
    for _ in range(40):
        obs_v, r_v, *_ = venv.step(np.zeros((3, 2), dtype=np.float32))
        obs_r, r_r, *_ = ref.step(reference.predict(obs_r)[0])
        assert np.array_equal(obs_v, obs_r) and np.array_equal(r_v, r_r)
    with pytest.raises(ValueError, match="not a residual agent kind"):
        base_law("plain", plain)
