"""The trained agents shipped in ``agents/``: present, loadable, reproducing their records."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import vision_guidance_env

AGENTS = Path(__file__).resolve().parents[1] / "agents"
SHIPPED = sorted(p for p in AGENTS.glob("*/ppo-*") if (p / "best_model.zip").exists())


def test_every_agent_ships_with_three_training_seeds() -> None:
    names = {(p.parent.name, p.name) for p in SHIPPED}
    envs = [i.split("/")[-1] for i in vision_guidance_env.ENV_IDS]
    expected = [(env, agent) for env in envs for agent in ("plain", "residual")]
    expected += [("ObstacleAvoidance-v0", "residual-cc")]  # residual on the chance cone
    for env, agent in expected:
        assert {(env, f"ppo-{agent}_seed{s}") for s in (0, 1, 2)} <= names


@pytest.mark.parametrize("run_dir", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_agent_reproduces_its_recorded_evaluation(run_dir: Path) -> None:
    """Median J on the recorded seeds within 1 % of the number written beside the agent (the
    evaluation harness's batched env: the single env's episodes of those seeds)."""
    from train.evaluate import evaluate

    recorded = json.loads((run_dir / "final_eval.json").read_text())
    config = json.loads((run_dir / "config.json").read_text())
    for scenario in ("paper", "random"):
        first, last = recorded[scenario]["seeds"]
        (result,) = evaluate(
            config["env_id"], [f"ppo:{run_dir}"], last - first + 1, first, {"scenario": scenario}
        )
        costs = [ep["cost"] for ep in result.episodes]
        assert [ep["seed"] for ep in result.episodes] == list(range(first, last + 1))
        assert np.median(costs) == pytest.approx(recorded[scenario]["median_cost"], rel=0.01)
