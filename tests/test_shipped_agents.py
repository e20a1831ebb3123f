"""The trained agents shipped in ``agents/``: present, loadable, reproducing their records."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env  # noqa: F401
from policies.trained import TrainedAgent

AGENTS = Path(__file__).resolve().parents[1] / "agents"
SHIPPED = sorted(p for p in AGENTS.glob("*/ppo-*") if (p / "best_model.zip").exists())


def test_every_mission_ships_a_plain_and_a_residual_agent() -> None:
    names = {(p.parent.name, p.name.split("_")[0]) for p in SHIPPED}
    for env in ("Rendezvous-v0", "ObstacleAvoidance-v0"):
        assert {(env, "ppo-plain"), (env, "ppo-residual")} <= names


@pytest.mark.parametrize("run_dir", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_agent_reproduces_its_recorded_evaluation(run_dir: Path) -> None:
    """Median J on the recorded seeds within 1 % of the number written beside the agent."""
    from train.evaluate import run_episode

    recorded = json.loads((run_dir / "final_eval.json").read_text())
    config = json.loads((run_dir / "config.json").read_text())
    agent = TrainedAgent(run_dir)
    for scenario in ("paper", "random"):
        first, last = recorded[scenario]["seeds"]
        env = gym.make(config["env_id"], scenario=scenario)
        costs = [run_episode(env, agent, s)["cost"] for s in range(first, last + 1)]
        assert np.median(costs) == pytest.approx(recorded[scenario]["median_cost"], rel=0.01)
