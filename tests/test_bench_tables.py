"""The benchmarks' committed records render as the docs' blocks (``train/bench_tables.py``);
a record without a field is refused naming the file. No timing is compared."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from train import bench_tables
from train.bench_tables import REQUIRED, Recorder, Table, load_record, provenance_line, render

RECORDS = bench_tables.records()


def test_records_are_committed() -> None:
    assert RECORDS, f"no benchmark record in {bench_tables.BENCH}"


@pytest.mark.parametrize("path", RECORDS, ids=[p.stem for p in RECORDS])
def test_every_record_renders_with_its_provenance_line(path: Path) -> None:
    record = load_record(path)
    line = provenance_line(record, path)
    assert record["command"] in line and record["provenance"]["machine"] in line
    text = render(path)
    assert text.startswith(line + "\n") and text.endswith("\n")
    for table in record["tables"]:
        one = render(path, table["key"])
        assert one.startswith(line + "\n")
        assert "| " + " | ".join(table["columns"]) + " |" in one
        assert all("| " + " | ".join(row) + " |" in one for row in table["rows"])


def test_every_block_of_the_records_renders_and_is_a_docs_block() -> None:
    from train.tables import BLOCKS

    blocks = bench_tables.blocks()
    assert {f"bench/{p.stem}" for p in RECORDS} <= set(blocks)
    for name, block in blocks.items():
        assert block.cells() == []
        assert block.render().startswith("*`python benchmarks/"), name
        assert name in BLOCKS


def _copy(tmp_path: Path) -> tuple[Path, dict]:
    record = json.loads(RECORDS[0].read_text())
    return tmp_path / RECORDS[0].name, record


@pytest.mark.parametrize("field", REQUIRED)
def test_a_record_missing_a_field_is_refused_naming_the_file_and_field(
    tmp_path: Path, field: str
) -> None:
    path, record = _copy(tmp_path)
    *parents, last = field.split(".")
    inner = record
    for part in parents:
        inner = inner[part]
    del inner[last]
    path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=rf"{path}: .*field '{field}'"):
        render(path)
    folder_blocks = bench_tables.blocks(tmp_path)  # listed; refused when rendered
    with pytest.raises(ValueError, match=str(path)):
        folder_blocks[f"bench/{path.stem}"].render()


def test_a_table_without_rows_or_a_file_not_json_is_refused_naming_the_file(
    tmp_path: Path,
) -> None:
    path, record = _copy(tmp_path)
    del record["tables"][0]["rows"]
    path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=rf"{path}: .*table 0 without field 'rows'"):
        render(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match=rf"{path}: not a benchmark record"):
        render(path)


def test_a_recorded_run_round_trips(tmp_path: Path) -> None:
    recorder = Recorder("bench_x.py", ["--steps", "3"])
    table = Table.from_markdown("t", "| a | b |\n|---|---|\n| 1 | x y |\n| 2 |  |", "a title")
    assert table.rows == [["1", "x y"], ["2", ""]]
    table.notes.append("a note")
    path = tmp_path / "x.json"
    recorder.write(path, "the settings", [table])
    record = load_record(path)
    assert record["command"] == "python benchmarks/bench_x.py --steps 3"
    assert len(record["provenance"]["load_average"]["start"]) == 3
    assert not list(tmp_path.glob(".*partial*"))  # written atomically, nothing left over
    text = render(path)
    assert "the settings\n" in text and "a title\n" in text and "- a note\n" in text
    assert table.markdown() + "\n" in text
    with pytest.raises(ValueError, match="table keys must be unique"):
        recorder.write(path, "", [table, table])
    with pytest.raises(ValueError, match="no table 'u'"):
        render(path, "u")


def test_another_tools_json_beside_the_records_is_no_record(tmp_path: Path) -> None:
    path, record = _copy(tmp_path)
    path.write_text(json.dumps(record))
    (tmp_path / "study.json").write_text(json.dumps({"runs": [], "aims": {}}))
    assert bench_tables.records(tmp_path) == [path]
    assert not [n for n in bench_tables.blocks(tmp_path) if n.startswith("bench/study")]
    del record["format"]  # one marker missing: still a record, refused naming the field
    path.write_text(json.dumps(record))
    assert bench_tables.records(tmp_path) == [path]
    with pytest.raises(ValueError, match="field 'format'"):
        render(path)
