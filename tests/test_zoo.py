"""rl-baselines3-zoo: the zoo-format hyperparameter files are ppo.yml's blocks in zoo keys, a
run exported in zoo's layout acts exactly as the run, zoo run folders are read as agents, and
(with the zoo extra, ``make test-ray``) a tiny ``rl_zoo3.train`` run trains with our wrappers,
its checkpoint selection reproduces, and ``rl_zoo3.enjoy`` runs an exported shipped agent."""

from __future__ import annotations

import csv
from collections import OrderedDict
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from tests.cli_runner import run_cli
from tests.extras import HAVE_TRAIN, needs_zoo

pytestmark = pytest.mark.skipif(not HAVE_TRAIN, reason='needs the train extra: ".[train]"')

ROOT = Path(__file__).resolve().parents[1]
ENV = "VisionGuidance/Rendezvous-v0"
SHIPPED = ROOT / "agents" / "Rendezvous-v0" / "ppo-residual_seed2"


def _costs(policy_spec: str, seed: int, n: int, **kwargs: object) -> list[dict[str, float]]:
    from train.evaluate import load_policy, run_batch

    env = gym.make(ENV, **kwargs)
    policy = load_policy(policy_spec, env)
    vec = gym.make_vec(ENV, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    return [
        {k: v for k, v in m.items() if k != "decision_us"} for m in run_batch(vec, policy, seed)
    ]


def test_zoo_files_are_ppo_yml_in_zoo_keys() -> None:
    """train/hyperparams/zoo/*.yml are what ``python -m train.zoo hyperparams`` writes."""
    import yaml

    from train.zoo import ZOO_DIR, ZOO_FILES, zoo_file_text, zoo_hyperparams

    for filename, agent in ZOO_FILES.items():
        assert (ZOO_DIR / filename).read_text() == zoo_file_text(agent), filename
    residual = yaml.safe_load((ZOO_DIR / "ppo.yml").read_text())[ENV]
    assert residual["env_wrapper"] == [
        {"policies.residual.ResidualEOWrapper": {"scale": 0.25, "law": "eo"}}
    ]
    assert residual["normalize"]["clip_reward"] == 1e5  # not VecNormalize's default of 10
    assert residual["env_kwargs"] == {"scenario": "random"}
    plain = zoo_hyperparams("VisionGuidance/ObstacleAvoidance-v0", "plain")
    assert plain["env_wrapper"] == [
        "train.wrappers.CostToGoShaping", "policies.features.ObservationFeatures"
    ]  # fmt: skip
    assert plain["gamma"] == 1.0  # the shaping's condition


def test_exported_run_acts_as_the_run(tmp_path: Path) -> None:
    """A shipped agent written in zoo's layout is read back (policies.zoo) as the same agent:
    the same episodes, metric for metric, on 20 seeds of the paper scenario."""
    from policies.zoo import is_zoo_run, read_zoo_run
    from train.zoo import export_run

    folder = export_run(SHIPPED, tmp_path / "logs")
    assert folder == tmp_path / "logs" / "ppo" / "VisionGuidance-Rendezvous-v0_1"
    assert is_zoo_run(folder) and not is_zoo_run(SHIPPED)
    run = read_zoo_run(folder)
    assert run.config["agent"] == "residual" and run.config["hyperparams"]["features"] is False
    assert _costs(f"ppo:{folder}", 0, 20) == _costs(f"ppo:{SHIPPED}", 0, 20)
    with pytest.raises(ValueError, match="exists already"):
        export_run(SHIPPED, tmp_path / "logs")
    # a plain agent with the observation features (and shaping in training): the export has
    # the features and no shaping, and acts as the run (the obstacle mission, 10 episodes)
    plain = ROOT / "agents" / "ObstacleAvoidance-v0" / "ppo-plain_seed0"
    folder = export_run(plain, tmp_path / "logs")
    config = read_zoo_run(folder).config
    assert config["agent"] == "plain" and config["hyperparams"]["features"] is True
    import yaml

    wrappers = yaml.safe_load((folder / folder.name.rsplit("_", 1)[0] / "config.yml").read_text())
    assert wrappers["env_wrapper"] == ["policies.features.ObservationFeatures"]
    from train.evaluate import evaluate

    obs_id = "VisionGuidance/ObstacleAvoidance-v0"
    a = evaluate(obs_id, [f"ppo:{folder}", f"ppo:{plain}"], 10, 0)
    assert [e["cost"] for e in a[0].episodes] == [e["cost"] for e in a[1].episodes]


def _zoo_folder(tmp_path: Path, wrappers: object, env: str = ENV) -> Path:
    """A zoo-like run folder with zoo's OrderedDict YAML tags and a real model."""
    import shutil

    import yaml

    name = env.replace("/", "-")
    run = tmp_path / "ppo" / f"{name}_1"
    (run / name).mkdir(parents=True)
    hyper = OrderedDict([("env_wrapper", wrappers), ("normalize", "{'norm_obs': True}")])
    (run / name / "config.yml").write_text(yaml.dump(hyper))
    (run / name / "args.yml").write_text(yaml.dump(OrderedDict([("algo", "ppo"), ("env", env)])))
    shutil.copyfile(SHIPPED / "best_model.zip", run / f"{name}.zip")
    shutil.copyfile(SHIPPED / "best_vecnormalize.pkl", run / name / "vecnormalize.pkl")
    return run


def test_zoo_folder_reading_and_its_errors(tmp_path: Path) -> None:
    from policies.zoo import ZooFolderError, read_zoo_run

    wrappers = [{"policies.residual.ResidualEOWrapper": OrderedDict([("scale", 0.25)])}]
    run = read_zoo_run(_zoo_folder(tmp_path / "a", wrappers))  # zoo's OrderedDict tags
    assert run.config["agent"] == "residual" and run.model.name == f"{ENV.replace('/', '-')}.zip"
    cc = read_zoo_run(_zoo_folder(tmp_path / "b", [
        {"policies.residual.ResidualEOWrapper": {"scale": 0.1, "law": "eo-cc"}}
    ]))  # fmt: skip
    assert cc.config["agent"] == "residual-cc" and cc.config["hyperparams"]["residual_scale"] == 0.1
    with pytest.raises(ZooFolderError, match="env_wrapper 'gymnasium.wrappers.Foo'"):
        read_zoo_run(_zoo_folder(tmp_path / "c", ["gymnasium.wrappers.Foo"]))
    with pytest.raises(ZooFolderError, match="env 'CartPole-v1' is not one of"):
        read_zoo_run(_zoo_folder(tmp_path / "d", None, env="CartPole-v1"))
    with pytest.raises(ZooFolderError, match="residual law 'osa'"):
        read_zoo_run(_zoo_folder(tmp_path / "e", [
            {"policies.residual.ResidualEOWrapper": {"law": "osa"}}
        ]))  # fmt: skip
    gone = _zoo_folder(tmp_path / "f", None)
    (gone / f"{ENV.replace('/', '-')}.zip").unlink()
    with pytest.raises(ZooFolderError, match="no model"):
        read_zoo_run(gone)
    bad = _zoo_folder(tmp_path / "g", None)
    (bad / ENV.replace("/", "-") / "config.yml").write_text("!!python/object/apply:os.system [ls]")
    with pytest.raises(ZooFolderError, match="not a readable zoo YAML file"):  # never executed
        read_zoo_run(bad)


def test_export_refuses_an_unfinished_run(tmp_path: Path) -> None:
    from train.zoo import main

    assert main(["export", str(tmp_path), "--out", str(tmp_path / "logs")]) == 2
    assert not (tmp_path / "logs").exists()


@needs_zoo
def test_tiny_zoo_training_selects_and_reproduces(tmp_path: Path) -> None:
    """``rl_zoo3.train`` with train/hyperparams/zoo/ppo.yml (4 envs, 2048 steps, sigma = 2 by
    zoo's --env-kwargs): our residual wrapper, normalisation and callback; the kept
    checkpoint's median J on the callback's 5 seeds in the training config is the lowest of
    its curve, reproduced by ``--policy ppo:<zoo run>``; evaluate scores the run beside EO."""
    import subprocess
    import sys

    logs = tmp_path / "logs"
    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV,
        "--gym-packages", "vision_guidance_env", "-conf", "train/hyperparams/zoo/ppo.yml",
        "-n", "2048", "--eval-freq", "-1", "--num-threads", "1", "-f", str(logs), "--seed", "0",
        "--hyperparams", "n_envs:4", "n_steps:256", "batch_size:256",
        "callback:[{'train.zoo.MedianCostCallback':{'eval_freq':1024,'episodes':5}}]",
        "--env-kwargs", "scenario:'random'", "sigma:2.0",
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = logs / "ppo" / "VisionGuidance-Rendezvous-v0_1"
    with open(run / "median_evaluations.csv") as fh:
        curve = [float(row["median_cost"]) for row in csv.DictReader(fh)]
    assert len(curve) == 3  # 1024, 2048 and the end of training
    costs = _costs(f"ppo:{run}", 10_000, 5, scenario="random", sigma=2.0)  # the training config
    assert float(np.median([m["cost"] for m in costs])) == pytest.approx(min(curve), rel=1e-9)
    out = tmp_path / "eval"
    ev = run_cli("evaluate", "--policy", "eo", f"ppo:{run}", "--episodes", "5", "--out",
                 str(out), cwd=ROOT, timeout=300)  # fmt: skip
    assert ev.returncode == 0, ev.stderr
    assert f"| ppo:{run.name} |" in ev.stdout


@needs_zoo
def test_zoo_enjoy_runs_an_exported_shipped_agent(tmp_path: Path) -> None:
    """``rl_zoo3.enjoy`` on the export of a shipped agent: its 5 paper-scenario episodes (one
    env seeded 0, then reset unseeded, as zoo runs it) have minus the J of the same agent in a
    single env run the same way, episode by episode (enjoy prints 2 decimals)."""
    import subprocess
    import sys

    from policies.trained import TrainedAgent
    from train.zoo import export_run

    export_run(SHIPPED, tmp_path / "logs")
    cmd = [
        sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "ppo", "--env", ENV,
        "--gym-packages", "vision_guidance_env", "-f", str(tmp_path / "logs"), "--exp-id", "1",
        "-n", "1000", "--no-render", "--seed", "0", "--env-kwargs", "scenario:'paper'",
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rewards = [float(line.split(":")[1]) for line in proc.stdout.splitlines()
               if line.startswith("Episode Reward:")]  # fmt: skip
    assert len(rewards) == 5
    env = gym.make(ENV, scenario="paper")
    agent = TrainedAgent(SHIPPED, env=env)
    ours = []
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.predict(obs)[0])
            total += float(reward)
            done = terminated or truncated
        ours.append(total)
        obs, _ = env.reset()
    assert rewards == pytest.approx(ours, abs=0.006)
