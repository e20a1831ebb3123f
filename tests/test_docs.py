"""The docs are current: the generated mission pages, the cached cells and the tables rendered
from them (``make results``, ``docs/_scripts/gen_envs.py``), and the README is a front page."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from train import results

ROOT = Path(__file__).resolve().parents[1]


def test_the_mission_pages_are_what_their_docstrings_generate() -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "_scripts" / "gen_envs.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr


def test_every_docs_cell_is_committed_under_its_current_key() -> None:
    cells = results.docs_cells()
    stale = [c.name for c in results.stale(cells)]
    assert not stale, f"stale cells (run `make results`): {stale}"
    assert not results.orphans(cells), "records of no cell (run `make results`)"


def test_the_rendered_tables_equal_the_committed_text() -> None:
    assert results.render(check=True) == [], "stale tables: run `make results`"


def test_a_changed_number_or_source_is_caught(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A cell whose deterministic field was edited renders another table; a cell stored under
    another key is stale."""
    cell = results.docs_cells()[1]
    record = results.load(cell)
    assert record is not None
    data = tmp_path / "cells"
    data.mkdir()
    for path in results.DATA.glob("*.json"):
        (data / path.name).write_text(path.read_text())
    monkeypatch.setattr(results, "DATA", data)
    edited = json.loads(json.dumps(record))
    edited["summary"]["cost"]["median"] *= 1.1  # 305 -> 336 in the table
    (data / f"{cell.name}.json").write_text(json.dumps(edited))
    assert results.render(check=True) != []
    edited = dict(record, key="0" * 16)
    (data / f"{cell.name}.json").write_text(json.dumps(edited))
    assert [c.name for c in results.stale(results.docs_cells())] == [cell.name]


def test_timings_and_provenance_do_not_enter_the_tables(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    data = tmp_path / "cells"
    data.mkdir()
    for path in results.DATA.glob("*.json"):
        record = json.loads(path.read_text())
        record["provenance"] = {"wall_s": 1e9, "machine": "another"}
        record["summary"]["decision_us"] = {"median": 1e9, "ci95": [1e9, 1e9]}
        (data / path.name).write_text(json.dumps(record))
    monkeypatch.setattr(results, "DATA", data)
    assert results.render(check=True) == []


def test_the_readme_is_a_front_page() -> None:
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 300
    assert any(ln.startswith("make demo") for ln in lines[:40])
    assert any(ln.startswith("make test") for ln in lines[:40])


def test_the_source_key_ignores_docstrings_comments_and_blank_lines_not_code(
    tmp_path: Path,
) -> None:
    base = 'def f(x):\n    """Doc."""\n    return x + 1  # [ft]\n\nLIMIT = 3\n"""The limit."""\n'
    variants = {
        "docstring": base.replace("Doc.", "Another doc,\n    on two lines."),
        "comment": base.replace("# [ft]", "# [m]"),
        "blank lines": base.replace("\n\n", "\n\n\n\n"),
        "attribute doc": base.replace("The limit.", "The largest."),
    }
    code = {
        "code": base.replace("x + 1", "x + 2"),
        "string value": base.replace("LIMIT = 3", 'LIMIT = "3"'),
    }
    path = tmp_path / "m.py"
    path.write_text(base)
    key = results._code(path)
    for what, text in variants.items():
        path.write_text(text)
        assert results._code(path) == key, what
    for what, text in code.items():
        path.write_text(text)
        assert results._code(path) != key, what
    # a string's contents count, blank lines and trailing spaces in it too
    for a, b in [
        ('X = """a\n\nb"""\n', 'X = """a\nb"""\n'),
        ('X = """a  \nb"""\n', 'X = """a\nb"""\n'),
    ]:
        path.write_text(a)
        first = results._code(path)
        path.write_text(b)
        assert results._code(path) != first, a
