"""The Training page's tables from the shipped agents' run folders (``train/agent_tables.py``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from train import agent_tables
from train.agent_tables import AGENTS_DIR, RUN_FILES, blocks, read_run, shipped_runs


def _folders() -> list[Path]:
    return sorted(
        p
        for p in AGENTS_DIR.glob("*/ppo-*_seed*")
        if p.is_dir() and p.parent.name not in ("ablation", "zoo")
    )


def test_every_block_renders_from_the_shipped_agents() -> None:
    rendered = {name: block.render() for name, block in blocks().items()}
    assert set(rendered) == {"agents/hyperparameters", "agents/training", "agents/final-eval"}
    assert all(text.endswith("\n") for text in rendered.values())
    assert all(block.cells() == [] for block in blocks().values())
    for run in shipped_runs():  # every run folder has its row
        row = f"| {run.mission} | {agent_tables._label(run)} | {run.seed} |"
        assert row in rendered["agents/training"]
        assert row in rendered["agents/final-eval"]
        assert f"{run.selected[0]:,}" in rendered["agents/training"]
    assert len(shipped_runs()) == len(_folders())


def test_every_shipped_folder_reads_and_its_kept_checkpoint_is_the_recorded_best() -> None:
    for folder in _folders():
        run = read_run(folder)
        step, cost = run.selected
        assert any(row[0] == step for row in run.curve)
        assert cost == pytest.approx(run.meta["best_eval_median_cost"], rel=1e-12)
        assert run.meta["timesteps"] >= step


def _copy(folder: Path, root: Path) -> Path:
    out = root / folder.parent.name / folder.name
    out.mkdir(parents=True)
    for name in RUN_FILES:
        shutil.copy(folder / name, out / name)
    return out


@pytest.mark.parametrize("missing", RUN_FILES)
def test_a_folder_missing_a_file_is_named(tmp_path: Path, missing: str) -> None:
    folder = _copy(_folders()[0], tmp_path)
    assert shipped_runs(tmp_path)[0].path == folder
    (folder / missing).unlink()
    for block in blocks(tmp_path).values():
        with pytest.raises(ValueError, match=rf"{folder}.*lacks {missing}"):
            block.render()


def test_a_record_lacking_a_field_is_named(tmp_path: Path) -> None:
    folder = _copy(_folders()[0], tmp_path)
    (folder / "meta.json").write_text('{"version": "0"}')
    with pytest.raises(ValueError, match=r"meta\.json: lacks \['timesteps'\]"):
        read_run(folder)


def test_an_empty_agents_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no run folder"):
        shipped_runs(tmp_path)
