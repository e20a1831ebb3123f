"""train.ablation: the table of the recorded ablation runs, and its refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from train.ablation import main, summarise

RECORDS = Path(__file__).resolve().parents[1] / "agents" / "ablation"


def test_report_rows_are_the_median_and_range_of_the_recorded_seeds(capsys) -> None:
    rows = {(r["variant"], r["agent"]): r for r in summarise(RECORDS)}
    runs = sorted((RECORDS / "dummy8" / "Rendezvous-v0").glob("ppo-residual_seed*"))
    assert len(runs) == 3
    paper = [json.loads((r / "final_eval.json").read_text())["paper"]["median_cost"] for r in runs]
    row = rows[("dummy8", "ppo-residual")]
    assert row["seeds"] == [0, 1, 2] and row["paper"] == paper
    assert main(["report", str(RECORDS)]) == 0
    out = capsys.readouterr().out
    lo, mid, hi = min(paper), float(np.median(paper)), max(paper)
    assert f"| {mid:.3g} ({lo:.3g}-{hi:.3g}) |" in out
    assert "- dummy8: the earlier residual default" in out


def test_unknown_variants_and_empty_folders_are_refused(tmp_path: Path, capsys) -> None:
    env = "VisionGuidance/Rendezvous-v0"
    assert main(["run", "--env", env, "--variants", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown variant(s) ['nope']" in capsys.readouterr().err
    assert main(["report", str(tmp_path)]) == 2
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert not any(tmp_path.iterdir())  # nothing written
