"""A toy law, filter, mission and metric, each added the way a new one is: its class, and one
registration line, with nothing else edited. Each test says which files a real one touches
and runs the new part through the public paths (``gym.make``, ``make_vec``, ``make_policy``,
``train.evaluate.evaluate``).

- a law: its file in ``policies/`` (the class and ``register_policy``), imported by
  ``policies/__init__.py``; nothing under ``vision_guidance_env/``.
- a filter: its file in ``vision_guidance_env/filters/`` and its line in ``FILTERS``.
- a mission: its file in ``vision_guidance_env/missions/``, its line in ``envs/__init__.py``
  (``mission_envs``); a problem file in ``policies/problems/`` only if the laws are to plan on
  a problem that is not its base class's.
- a metric: its function and its line in ``train/metrics.py``; nothing under
  ``vision_guidance_env/``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env.envs as envs_module
from policies import POLICY_NAMES, ScriptedPolicy, make_policy, register_policy
from policies import scripted as scripted_module
from train import metrics as metrics_module
from train.evaluate import evaluate
from vision_guidance_env.filters import FILTERS
from vision_guidance_env.filters.ekf import PositionFilter
from vision_guidance_env.missions import Rendezvous
from vision_guidance_env.ops import Ops

RDV = "VisionGuidance/Rendezvous-v0"


class HalfEO(ScriptedPolicy):
    """A toy law: half the estimated optimal acceleration."""

    def law(self, o: Any, ops: Ops) -> tuple:
        return tuple(0.5 * a for a in super().law(o, ops))


@pytest.fixture
def toy_law() -> Iterator[str]:
    saved = list(POLICY_NAMES)
    register_policy("halfeo", HalfEO)  # the one registration line
    yield "halfeo"
    scripted_module.POLICIES.pop("halfeo")
    POLICY_NAMES[:] = saved


def test_a_new_law_is_its_class_and_one_registration_line(toy_law: str) -> None:
    env = gym.make(RDV)
    obs, _ = env.reset(seed=3)
    half = make_policy(toy_law, env).predict(obs)[0]
    eo = make_policy("eo", env).predict(obs)[0]
    np.testing.assert_allclose(half, 0.5 * eo, rtol=1e-6)
    # the evaluation finds it by name, batched and single, on the same episodes
    batched = evaluate(RDV, [toy_law, "eo"], episodes=4, seed=10)
    single = evaluate(RDV, [toy_law], episodes=4, seed=10, vectorized=False)
    costs = [e["cost"] for e in batched[0].episodes]
    np.testing.assert_allclose(costs, [e["cost"] for e in single[0].episodes], rtol=1e-9)
    assert costs != [e["cost"] for e in batched[1].episodes]  # not EO
    assert f"{toy_law}-margin" in POLICY_NAMES


class InflatedNoiseFilter(PositionFilter):
    """A toy filter: the paper's EKF told the image noise is twice what it is."""

    name = "inflated"

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        return super().update(x, p, z, att, 2.0 * sigma)


def _covariance_trace_after(env: gym.Env, steps: int, seed: int) -> float:
    """tr P [ft^2] of the observation after ``steps`` EO steps from ``reset(seed)``."""
    policy = make_policy("eo", env)
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs = env.step(policy.predict(obs)[0])[0]
    return float(np.sum(obs[policy.layout["covariance"]][:3]))


def test_a_new_filter_is_its_class_and_one_registry_line(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(FILTERS[3], "inflated", InflatedNoiseFilter)  # the registry line
    inflated = _covariance_trace_after(gym.make(RDV, filter="inflated"), 20, seed=4)
    paper = _covariance_trace_after(gym.make(RDV), 20, seed=4)
    assert inflated > 1.5 * paper  # it trusts the image points less
    # the batched env runs it too, episode for episode as the single env
    kwargs = {"filter": "inflated"}
    batch = evaluate(RDV, ["eo"], episodes=3, seed=0, env_kwargs=kwargs)
    single = evaluate(RDV, ["eo"], episodes=3, seed=0, env_kwargs=kwargs, vectorized=False)
    costs = [e["cost"] for e in batch[0].episodes]
    np.testing.assert_allclose(costs, [e["cost"] for e in single[0].episodes], rtol=1e-9)
    with pytest.raises(ValueError, match="inflated"):  # the error lists it among the choices
        gym.make(RDV, filter="none")


class NearRendezvous(Rendezvous):
    """A toy mission: the paper's rendezvous with the target at half the distance."""

    name = "near_rendezvous"

    def draw_scenario(self, rng: np.random.Generator) -> Any:
        scenario = super().draw_scenario(rng)
        return dataclasses.replace(scenario, points=0.5 * np.asarray(scenario.points))


NEAR = "Toy/NearRendezvous-v0"


@pytest.fixture
def toy_mission(monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    monkeypatch.setattr(envs_module, "ENVS", dict(envs_module.ENVS))  # (undone after the test)
    single, vector = envs_module.mission_envs(NEAR, NearRendezvous)  # the registration line
    gym.register(id=NEAR, entry_point=single, vector_entry_point=vector)
    yield NEAR
    del gym.registry[NEAR]


def test_a_new_mission_is_its_class_and_one_registration_line(toy_mission: str) -> None:
    env = gym.make(toy_mission)
    env.reset(seed=1)
    near = np.asarray(env.unwrapped.truth().points)
    rdv = gym.make(RDV)
    rdv.reset(seed=1)
    np.testing.assert_allclose(near, 0.5 * np.asarray(rdv.unwrapped.truth().points))
    # the laws plan on it with the rendezvous' problem (its base class's), batched and single
    osa = evaluate(toy_mission, ["osa"], episodes=3, seed=5)
    single = evaluate(toy_mission, ["osa"], episodes=3, seed=5, vectorized=False)
    costs = [e["cost"] for e in osa[0].episodes]
    np.testing.assert_allclose(costs, [e["cost"] for e in single[0].episodes], rtol=1e-9)
    assert all(np.isfinite(costs))
    assert envs_module.ENVS[toy_mission][0].__doc__ == NearRendezvous.__doc__


def test_a_new_metric_is_its_function_and_one_line(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def position_cost(mission: Any, final: dict[str, Any]) -> dict[str, float]:
        """The position part of J_t, sx |X(t_f)|^2 / 2 (eq. 7)."""
        return {"position_cost": 0.5 * mission.sx * float(final["miss_distance"]) ** 2}

    monkeypatch.setitem(metrics_module.MISSION_METRICS, "rendezvous", position_cost)
    monkeypatch.setitem(metrics_module.METRICS, "position_cost", "sx |X|^2 / 2")
    result = evaluate(RDV, ["eo"], episodes=3, seed=0)[0]
    for e in result.episodes:  # below J_t, which adds the velocity's part
        assert 0.0 < e["position_cost"] < e["terminal_cost"]
