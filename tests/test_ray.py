"""Ray: the sweep's Ray backend gives the serial backend's numbers, and RLlib trains on the
envs registered by train.rllib. Needs the ray/rllib extras (``make test-ray`` installs them in
their own venv; elsewhere these tests are skipped with the reason)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest

from tests.extras import needs_ray, needs_rllib
from train.sweep import Grid, run_sweep

pytestmark = needs_ray


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _episodes(results: list) -> list:
    return [
        [{k: v for k, v in ep.items() if k != "decision_us"} for ep in r.episodes]
        for cell in results
        for r in cell
    ]


def test_ray_backend_equals_serial(local_ray: None) -> None:
    """Two cells x two policies in chunks of 3 of 7 episodes, as Ray tasks: the serial sweep's
    episodes, metric for metric (the decision time apart), in seed order."""
    axes = {"camera": ["inertial", "gimbal"]}
    grid = Grid(
        "VisionGuidance/Rendezvous-v0", ("eo", "osa"), 7, 5, {"scenario": "random"}, axes, 3
    )
    done: list[int] = []
    on_ray = run_sweep(grid, backend="ray", progress=done.append)
    assert sum(done) == 2 * 2 * 7
    assert _episodes(on_ray) == _episodes(run_sweep(grid))


def test_ray_backend_obstacle_mission(local_ray: None) -> None:
    grid = Grid("VisionGuidance/ObstacleAvoidance-v0", ("eo-cc",), 4, chunk=2)
    assert _episodes(run_sweep(grid, backend="ray")) == _episodes(run_sweep(grid))


@needs_rllib
def test_register_envs_validates() -> None:
    from train.rllib import make_env, register_envs

    assert register_envs() == ["VisionGuidance/Rendezvous-v0",
                               "VisionGuidance/ObstacleAvoidance-v0",
                               "VisionGuidance/MovingTarget-v0"]  # fmt: skip
    with pytest.raises(ValueError, match="unknown env id"):
        register_envs(["CartPole-v1"])
    with pytest.raises(ValueError, match="sigma"):
        make_env("VisionGuidance/Rendezvous-v0", {"sigma": -1.0})


@needs_rllib
def test_rllib_ppo_one_iteration(local_ray: None) -> None:
    """RLlib's PPO builds its env runner in a worker process from the registered plain id and
    trains one iteration on the rendezvous."""
    from train.rllib import train

    records = train(
        "VisionGuidance/Rendezvous-v0", 1, {"scenario": "random", "dt": 0.5}, seed=0,
        num_env_runners=1, train_batch_size=200, log=lambda line: None,
    )  # fmt: skip
    assert len(records) == 1
    assert records[0]["env_steps"] >= 200
    assert math.isfinite(records[0]["episode_return_mean"])
    assert records[0]["episode_return_mean"] < 0  # the return is -J
