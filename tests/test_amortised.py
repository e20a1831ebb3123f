"""The amortised planner ``msa_net``: its numpy network against torch, the shipped weights,
refused weight files, the imitate command, and the cost it reaches beside msa."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env  # noqa: F401
from policies import POLICY_NAMES, make_policy
from policies.amortised import (
    DEFAULT_WEIGHTS,
    SHIPPED_WEIGHTS,
    AmortisedPlanner,
    load_weights,
    network_maneuver,
)
from policies.features import feature_size, observation_features
from tests.cli_runner import run_cli
from tests.extras import needs_train
from train.evaluate import run_batch
from train.imitate import collect, fit, save_weights

RDV = "VisionGuidance/Rendezvous-v0"
MT = "VisionGuidance/MovingTarget-v0"


def test_the_numpy_network_equals_torch_on_the_fitted_weights() -> None:
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 7))
    y = np.stack([np.sin(x[:, 0]), x[:, 1] * x[:, 2], 0.01 * x[:, 3]], axis=1)
    w = fit(x, y, hidden=16, epochs=300, seed=0, lr=1e-2)
    net = torch.nn.Sequential(
        torch.nn.Linear(7, 16), torch.nn.Tanh(), torch.nn.Linear(16, 16), torch.nn.Tanh(),
        torch.nn.Linear(16, 3),
    ).double()  # fmt: skip
    with torch.no_grad():
        for i, layer in enumerate(m for m in net if isinstance(m, torch.nn.Linear)):
            layer.weight.copy_(torch.as_tensor(w[f"w{i}"].T))
            layer.bias.copy_(torch.as_tensor(w[f"b{i}"]))
        ref = net(torch.as_tensor((x - w["feature_mean"]) / w["feature_std"])).numpy()
    np.testing.assert_allclose(network_maneuver(w, x), ref, rtol=1e-12, atol=1e-12)
    # the fit learned something: its error is below the targets' spread
    assert np.mean((network_maneuver(w, x) - y) ** 2) < 0.5 * np.mean((y - y.mean(0)) ** 2)


def test_the_labels_are_msas_maneuver_over_a_max() -> None:
    env = gym.make(RDV, scenario="random")
    msa, eo = make_policy("msa", env), make_policy("eo", env)
    obs, labels = collect(RDV, lambda o: eo.predict(o)[0], msa, 2, 11, scenario="random")
    assert obs.shape == (400, 17) and labels.shape == (400, 3)
    i = 37
    expected = (msa.acceleration(obs[i : i + 1]) - eo.acceleration(obs[i : i + 1]))[0] / 10.0
    np.testing.assert_allclose(labels[i], expected, rtol=1e-6, atol=1e-9)
    assert np.abs(labels).max() > 1e-3


@pytest.mark.parametrize("env_id", [RDV, MT])
def test_each_missions_shipped_network_loads_and_batched_equals_single(env_id: str) -> None:
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    assert "msa_net" in POLICY_NAMES
    policy = make_policy("msa_net", vec)
    assert policy.weights_path == SHIPPED_WEIGHTS[policy.mission.name]
    assert policy.weights_path.is_file()
    obs, _ = vec.reset(seed=4)
    for _ in range(10):
        obs, *_ = vec.step(policy.predict(obs)[0])
    batched = policy.predict(obs)[0]
    single = np.stack([policy.predict(o)[0] for o in obs])
    np.testing.assert_allclose(batched, single, rtol=1e-6, atol=1e-7)
    eo = make_policy("eo", vec)
    assert np.abs(policy.acceleration(obs) - eo.acceleration(obs)).max() > 1e-4  # not EO


def test_the_moving_targets_network_is_far_below_osa() -> None:
    """Median J over 24 random seeds of the moving target: under a fifth of OSA's (msa's is
    about a seventeenth of it in the README's 1000 seeds; msa itself is too slow for here)."""
    vec = gym.make_vec(MT, num_envs=24, vectorization_mode="vector_entry_point", scenario="random")
    median = {
        name: float(np.median([ep["cost"] for ep in run_batch(vec, make_policy(name, vec), 7000)]))
        for name in ("osa", "msa_net")
    }
    assert median["msa_net"] < 0.2 * median["osa"], median


def test_msa_net_is_near_msa_and_below_osa() -> None:
    """Median J over 24 random seeds: within 1.3x msa's, and below OSA's (1000 seeds in the
    README)."""
    vec = gym.make_vec(RDV, num_envs=24, vectorization_mode="vector_entry_point", scenario="random")
    median = {
        name: float(np.median([ep["cost"] for ep in run_batch(vec, make_policy(name, vec), 7000)]))
        for name in ("osa", "msa", "msa_net")
    }
    assert median["msa_net"] < 1.3 * median["msa"] and median["msa_net"] < median["osa"], median


def test_bad_weight_files_are_refused_naming_the_file(tmp_path: Path) -> None:
    size = 17
    with pytest.raises(ValueError, match="not found"):
        load_weights(tmp_path / "none.npz", size)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable"):
        load_weights(garbage, size)
    good, config = load_weights(DEFAULT_WEIGHTS, size)
    assert config == {k: gym.make(RDV).unwrapped.mission.config[k] for k in config}
    other = tmp_path / "other.npz"
    save_weights(other, good, RDV, 20, config)
    with pytest.raises(ValueError, match="size 20"):
        load_weights(other, size)
    bad = dict(good, w1=good["w1"][:-1])
    broken = tmp_path / "broken.npz"
    save_weights(broken, bad, RDV, size, config)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        load_weights(broken, size)
    nan = dict(good, b0=good["b0"] * np.nan)
    save_weights(broken, nan, RDV, size, config)
    with pytest.raises(ValueError, match="non-finite"):
        make_policy("msa_net", gym.make(RDV), weights=broken)
    with pytest.raises(ValueError, match="are for observations of size 17, this env's have 35"):
        make_policy("msa_net", gym.make(MT), weights=DEFAULT_WEIGHTS)  # the rendezvous' network
    for key, value in (("a_max", 100.0), ("sigma", 5.0), ("camera", "velocity"), ("dt", 0.05)):
        with pytest.raises(ValueError, match=f"trained with {key}="):
            make_policy("msa_net", gym.make(RDV, **{key: value}))
    make_policy("msa_net", gym.make(RDV, noise=False, scenario="paper"))  # not static: allowed
    layout = AmortisedPlanner(gym.make(RDV)).layout
    assert feature_size(layout) == good["feature_mean"].size == 18
    assert observation_features(np.ones((1, size)), layout).shape == (1, 18)


@pytest.mark.slow
@needs_train
def test_the_imitate_command_writes_a_network_the_policy_loads(tmp_path: Path) -> None:
    out = tmp_path / "net.npz"
    done = run_cli(
        "imitate", "--iterations", "1", "--envs", "4", "--epochs", "2", "--validation", "3",
        "--hidden", "8", "--out", str(out), cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    meta = json.loads(out.with_suffix(".json").read_text())
    assert [h["samples"] for h in meta["history"]] == [800, 1600]
    assert meta["selected_validation_median_J"] == min(
        h["validation_median_J"] for h in meta["history"]
    )
    policy = make_policy("msa_net", gym.make(RDV), weights=out)
    assert policy.weights["w0"].shape == (18, 8)
    weights = out.read_bytes()
    again = run_cli("imitate", "--envs", "4", "--out", str(out), cwd=tmp_path, timeout=120)
    assert again.returncode == 2 and "--overwrite" in again.stderr  # refused before any work
    assert out.read_bytes() == weights


@needs_train
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--out", "x.txt"], "must name a .npz"),
        (["--env", "VisionGuidance/ObstacleAvoidance-v0", "--out", "x.npz"], "moving target"),
        (["--envs", "0", "--out", "x.npz"], "--envs must be at least 1"),
    ],
)
def test_imitate_refuses_bad_settings_before_any_work(
    tmp_path: Path, args: list[str], message: str
) -> None:
    done = run_cli("imitate", *args, cwd=tmp_path, timeout=120)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_mission_without_a_shipped_network_is_refused_naming_the_shipped(monkeypatch) -> None:
    import policies.amortised as amortised

    monkeypatch.setattr(amortised, "SHIPPED_WEIGHTS", {"rendezvous": DEFAULT_WEIGHTS})
    with pytest.raises(ValueError, match="no shipped msa_net network for the moving_target"):
        make_policy("msa_net", gym.make(MT))
    make_policy("msa_net", gym.make(MT), weights=SHIPPED_WEIGHTS["moving_target"])  # a path: ok
