"""Tests of train.figures: the paper's figures, the moving target's, and the recording."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("matplotlib")

from policies import make_policy  # noqa: E402
from train import figures  # noqa: E402
from train.figures import FIGURES, SAMPLE_KEYS, make_figures, run_episode  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EXPECTED = sorted(f"{mission}_{name}.png" for mission, names in FIGURES.items() for name in names)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    out = tmp_path_factory.mktemp("figures") / "nested"  # created by make_figures
    return out, make_figures(out, seed=0)


def test_make_figures_writes_every_listed_png_and_nothing_else(
    written: tuple[Path, list[Path]],
) -> None:
    """Each mission ``make_figures`` runs has its figure list, whose paper figures keep the
    paper's numbers (each once, in its order); the PNGs written are that list, drawn."""
    out, paths = written
    assert set(FIGURES) == set(figures.MISSIONS) and all(FIGURES.values())
    numbers = [int(n[3:5]) for names in FIGURES.values() for n in names if n.startswith("fig")]
    assert numbers and numbers == sorted(set(numbers))
    assert sorted(p.name for p in paths) == EXPECTED
    assert sorted(p.name for p in out.glob("*.png")) == EXPECTED
    for path in paths:
        assert path.parent == out
        data = path.read_bytes()
        assert data.startswith(PNG_MAGIC), path
        assert len(data) > 10_000, path  # a drawn figure, not an empty canvas


class _SpyPolicy:
    """Records what the policy is given; delegates the action to a scripted law."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.seen: list[Any] = []

    def predict(self, observation: Any, *args: Any, **kwargs: Any) -> Any:
        self.seen.append((observation, args, kwargs))
        return self.inner.predict(observation)


@pytest.mark.parametrize(
    ("env_id", "n_points", "t_end"),
    [
        ("VisionGuidance/Rendezvous-v0", 1, 20.0),
        ("VisionGuidance/ObstacleAvoidance-v0", 2, 10.0),
    ],
)
@pytest.mark.parametrize("law", ["eo", "osa"])
def test_run_episode_arrays_are_consistent(
    env_id: str, n_points: int, t_end: float, law: str
) -> None:
    env = gym.make(env_id, diagnostics=True)
    spy = _SpyPolicy(make_policy(law, env))
    run = run_episode(env, spy, seed=0)
    env.close()

    n = len(run["time"])
    steps = n - 1
    assert steps > 0
    keys = list(SAMPLE_KEYS) + (["obstacle_distance"] if n_points == 2 else [])
    for key in keys:
        assert run[key].shape[0] == n, key
    assert run["position"].shape == (n, 3)
    assert run["velocity"].shape == (n, 3)
    assert run["accel"].shape == (n, 3)
    for key in ("estimation_error", "sigma", "estimate"):
        assert run[key].shape == (n, n_points, 3), key
    assert run["detected"].shape == run["measured"].shape == (n, n_points)
    if n_points == 2:
        assert run["obstacle_distance"].shape == (n, 2)
        assert run["min_obstacle_distance"].shape == (2,)
        # the env takes the closest approach along the path: at most the sampled minimum
        sampled = run["obstacle_distance"].min(axis=0)
        assert np.all(run["min_obstacle_distance"] <= sampled)
        assert np.all(run["min_obstacle_distance"] >= sampled - 0.1)
    # time runs from 0 to t_f, one row per step
    assert run["time"][0] == 0.0
    assert run["time"][-1] == pytest.approx(t_end)
    assert np.all(np.diff(run["time"]) > 0.0)
    np.testing.assert_array_equal(run["position"][0], np.zeros(3))
    np.testing.assert_array_equal(run["accel"][0], np.zeros(3))
    # costs: J = J_t + J_c + J_s and the return is -J
    jc = float(run["control_cost"][-1])
    assert run["control_cost"][0] == 0.0
    assert np.all(np.diff(run["control_cost"]) >= 0.0)
    assert float(run["cost"]) == pytest.approx(
        float(run["terminal_cost"]) + jc + float(run["safety_cost"])
    )
    assert float(run["return"]) == pytest.approx(-float(run["cost"]))
    # the policy saw only observations, one per step
    assert len(spy.seen) == steps
    space = env.observation_space
    for observation, _, _ in spy.seen:
        assert isinstance(observation, np.ndarray)
        assert observation.shape == space.shape
    # sigma and errors are NaN exactly while a point is undetected
    undetected = ~run["detected"]
    assert np.all(np.isnan(run["sigma"][undetected]))
    assert np.all(np.isfinite(run["sigma"][~undetected]))
    assert np.all(np.isnan(run["estimation_error"][undetected]))


def test_run_episode_needs_per_step_diagnostics() -> None:
    env = gym.make("VisionGuidance/Rendezvous-v0")
    with pytest.raises(ValueError, match="diagnostics=True"):
        run_episode(env, make_policy("eo", env), seed=0)


def test_run_episode_is_reproducible() -> None:
    env = gym.make("VisionGuidance/Rendezvous-v0", t_f=2.0, diagnostics=True)
    policy = make_policy("osa", env)
    a, b = run_episode(env, policy, seed=3), run_episode(env, policy, seed=3)
    env.close()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_env_kwargs_go_to_the_missions_that_have_them(tmp_path: Path) -> None:
    split = figures._split_kwargs({"dt": 0.2, "t_f": 10.0, "d_min": 5.0})
    assert split["rendezvous"] == {"dt": 0.2, "t_f": 10.0}
    assert split["obstacle"] == {"dt": 0.2, "d_min": 5.0}
    with pytest.raises(ValueError, match="unknown env config"):
        make_figures(tmp_path / "out", no_such_key=1)
    assert not (tmp_path / "out").exists()
