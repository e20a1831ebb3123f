"""The results cache (train/results.py): chunked cells give evaluate's numbers, an interrupted
run resumes to the same record, the Pareto tables read the study's rows from cells, and pages
naming an unknown block are refused."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.extras import needs_plot, needs_ray
from train import results
from train.evaluate import evaluate

OBSTACLES = "VisionGuidance/ObstacleAvoidance-v0"


@pytest.fixture
def store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty cell store in ``tmp_path`` with chunks of 4 episodes."""
    monkeypatch.setattr(results, "DATA", tmp_path / "data")
    monkeypatch.setattr(results, "CACHE", tmp_path / "cache")
    monkeypatch.setattr(results, "CHUNK", 4)
    return tmp_path


def _deterministic(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k not in ("decision_us", "policy", "options")}


def _quiet(line: str) -> None:
    pass


def test_a_chunked_cell_equals_evaluate(store: Path) -> None:
    """10 episodes in chunks of 4, 4, 2: evaluate's summary (one batch of 10), field for field."""
    config = {"scenario": "random"}
    cell = results.Cell.of(OBSTACLES, config, "eo-cc", episodes=10, seed=3)
    assert cell.chunks() == [(0, 4), (4, 4), (8, 2)]
    assert results.compute([cell], log=_quiet) == 1
    (expected,) = evaluate(OBSTACLES, ["eo-cc"], 10, 3, config)
    assert _deterministic(results.summary_of(cell)) == _deterministic(expected.summary())
    assert results.compute([cell], log=_quiet) == 0  # current: nothing recomputed
    assert not (store / "cache" / cell.name).exists()  # its chunks removed once it is whole


def test_options_reach_the_law(store: Path) -> None:
    """The cone's confidence k is an option of the cell: k = 0 is the paper's EO, k = 3 not."""
    paper = results.Cell.of(OBSTACLES, {}, "eo", episodes=4)
    zero = results.Cell.of(OBSTACLES, {}, "eo", {"confidence": 0.0}, episodes=4)
    wide = results.Cell.of(OBSTACLES, {}, "eo", {"confidence": 3.0}, episodes=4)
    assert len({paper.name, zero.name, wide.name}) == 3
    results.compute([paper, zero, wide], log=_quiet)
    costs = [results.summary_of(c)["cost"]["median"] for c in (paper, zero, wide)]
    assert costs[0] == costs[1] != costs[2]


def test_an_interrupted_run_resumes_to_the_same_record(
    store: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run killed after its second chunk keeps the finished chunks; the rerun runs only the
    rest and stores the record an uninterrupted run stores (the timings and provenance
    apart)."""
    cell = results.Cell.of("VisionGuidance/Rendezvous-v0", {"scenario": "random"}, "osa",
                           episodes=11, seed=7)  # fmt: skip
    results.compute([cell], log=_quiet)
    whole = results.load(cell)
    assert whole is not None
    (store / "data" / f"{cell.name}.json").unlink()

    real = results.run_chunk
    ran: list[int] = []

    def dies_after_two(c: results.Cell, start: int, n: int, progress: Any = None) -> Any:
        if len(ran) == 2:
            raise KeyboardInterrupt
        ran.append(start)
        return real(c, start, n, progress)

    monkeypatch.setattr(results, "run_chunk", dies_after_two)
    with pytest.raises(KeyboardInterrupt):
        results.compute([cell], log=_quiet)
    assert results.load(cell) is None
    assert len(list((store / "cache" / cell.name).glob("*.json"))) == 2
    ran.clear()

    def counted(c: results.Cell, start: int, n: int, progress: Any = None) -> Any:
        ran.append(start)
        return real(c, start, n, progress)

    monkeypatch.setattr(results, "run_chunk", counted)
    results.compute([cell], log=_quiet)
    assert ran == [8]  # the third chunk only
    resumed = results.load(cell)
    assert resumed is not None
    assert resumed["key"] == whole["key"] and resumed["cell"] == whole["cell"]
    assert _deterministic(resumed["summary"]) == _deterministic(whole["summary"])
    assert set(resumed["summary"]) == set(whole["summary"])  # the timing carried too


def test_a_record_of_no_cell_is_removed(store: Path) -> None:
    cell = results.Cell.of("VisionGuidance/Rendezvous-v0", {}, "eo", episodes=2)
    (store / "data").mkdir()
    (store / "data" / "gone.json").write_text("{}")
    assert [p.name for p in results.orphans([cell])] == ["gone.json"]
    results.compute([cell], log=_quiet)
    assert sorted(p.name for p in (store / "data").iterdir()) == [f"{cell.name}.json"]


@needs_plot  # the study draws its figure
def test_the_pareto_rows_from_cells_equal_the_study(
    store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The docs' Pareto rows (each setting a cell, run in chunks) are the study's rows, for one
    setting of each of EO's families (the paper law, a margin, a confidence), both scenarios."""
    from train import pareto, tables

    eo = [s for s in pareto.settings() if s[1] == "eo"]
    chosen = [eo[0], *(next(s for s in eo if key in s[2]) for key in ("margin", "confidence"))]
    monkeypatch.setattr(pareto, "settings", lambda: chosen)
    study = pareto.pareto_study(tmp_path / "p", episodes=6, seed=2, log=_quiet)
    for scenario in pareto.SCENARIOS:
        config = {} if scenario == "paper" else {"scenario": scenario}
        mine = [r for r in study if r["scenario"] == scenario and r["law"] == "eo"]
        families = [s for s in pareto.settings() if s[1] == "eo"]
        for row, (family, law, options) in zip(mine, families, strict=True):
            cell = results.Cell.of(pareto.ENV_ID, config, law, options, episodes=6, seed=2)
            results.compute([cell], log=_quiet)
            got = pareto.row_of(results.summary_of(cell), scenario, "ekf", family, law, options)
            assert got == row, (scenario, family, options)
    assert [c.policy for c in tables.pareto_cells("ekf", "paper")] == ["eo"] * len(families)


def test_a_page_naming_an_unknown_block_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    page = tmp_path / "page.md"
    page.write_text(results.MARK.format(name="no-such-block") + "\n" + results.END.format(
        name="no-such-block") + "\n")  # fmt: skip
    monkeypatch.setattr(results, "pages", lambda: [page])
    monkeypatch.setattr(results, "ROOT", tmp_path)
    with pytest.raises(ValueError, match="unknown generated block.*no-such-block"):
        results.render(check=True)


def test_every_block_reads_only_docs_cells_and_names_are_unique() -> None:
    from train.tables import BLOCKS

    cells = results.docs_cells()
    assert len({c.name for c in cells}) == len(cells)
    known = set(cells)
    for name, block in BLOCKS.items():
        assert set(block.cells()) <= known, name
    assert all(c.episodes == results.EPISODES for c in cells)


@needs_ray
def test_the_ray_backend_stores_the_serial_records(store: Path, tmp_path: Path) -> None:
    import ray

    cells = [results.Cell.of(OBSTACLES, {}, p, episodes=6) for p in ("eo", "eo-cc")]
    results.compute(cells, log=_quiet)
    serial = {c.name: results.load(c) for c in cells}
    for c in cells:
        (store / "data" / f"{c.name}.json").unlink()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        results.compute(cells, log=_quiet, backend="ray")
    finally:
        ray.shutdown()
    for c in cells:
        got, want = results.load(c), serial[c.name]
        assert got is not None and want is not None
        assert _deterministic(got["summary"]) == _deterministic(want["summary"])
        assert got["key"] == want["key"]


def test_a_law_s_own_sources_enter_only_its_cells(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A change to the multi-step planner's file changes msa's and the agents' keys, not EO's."""
    sources = results.Sources()
    eo = results.Cell.of("VisionGuidance/Rendezvous-v0", {}, "eo")
    msa = results.Cell.of("VisionGuidance/Rendezvous-v0", {}, "msa")
    agent = results.Cell.of("VisionGuidance/Rendezvous-v0", {}, "ppo:agents/Rendezvous-v0/x")
    before = [eo.key(sources), msa.key(sources), agent.key(sources)]
    real = results._code

    def edited(path: Path) -> bytes:
        code = real(path)
        return code + b"\nX = 1" if path.name == "multistep.py" else code

    monkeypatch.setattr(results, "_code", edited)
    after = results.Sources()
    assert eo.key(after) == before[0]
    assert msa.key(after) != before[1]
    assert agent.key(after) != before[2]


def _files_run(env_id: str, law: str) -> set[str]:
    """The source files whose code runs while ``law`` is built and decides on ``env_id``."""
    import sys

    import gymnasium as gym

    from train.evaluate import load_policy

    seen: set[str] = set()

    def profile(frame: Any, event: str, arg: Any) -> None:
        if event == "call":
            seen.add(frame.f_code.co_filename)

    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    sys.setprofile(profile)
    try:
        policy = load_policy(law, env)
        for _ in range(3):
            action, _ = policy.predict(obs, deterministic=True)
            obs, *_ = env.step(action)
    finally:
        sys.setprofile(None)
    return seen


def test_no_other_law_runs_a_law_s_own_sources() -> None:
    """No law runs code of another law's ``OWN_SOURCES`` file (so leaving the file out of its
    cells' keys cannot keep a stale cell current)."""
    from policies import POLICY_NAMES
    from policies.oracle import ORACLE_NAME
    from train.demo import DEMO_ENVS

    owned = {name: laws for name, laws in results.OWN_SOURCES.items() if name.endswith(".py")}
    checked = 0
    for env_id in DEMO_ENVS:
        for law in (*POLICY_NAMES, ORACLE_NAME):
            others = [name for name, laws in owned.items() if law not in laws]
            if not others:
                continue
            try:
                files = _files_run(env_id, law)
            except ValueError:  # a law that does not plan on this mission
                continue
            checked += 1
            for name in others:
                assert not any(f.endswith(name) for f in files), (env_id, law, name)
    assert checked >= 2 * len(POLICY_NAMES)


def test_the_consistency_rows_from_cells_equal_the_study(store: Path) -> None:
    """A diagnostics cell run in chunks of 4 (10 runs) keeps the per-step NEES sums; its row
    of the consistency test is the study's row from one batch of the same runs."""
    from train import consistency

    config = {"scenario": "random", "filter": "iekf"}
    cell = results.Cell.of("VisionGuidance/Rendezvous-v0", {**config, "diagnostics": True},
                           "osa", episodes=10, seed=4)  # fmt: skip
    results.compute([cell], log=_quiet)
    summary = results.summary_of(cell)
    got = consistency.row_of(summary, summary["nees_steps"], cell.env_id, "random", "iekf", "osa")
    result, steps = consistency.nees_run(cell.env_id, "osa", config, 10, 4)
    want = consistency.row_of(result.summary(), steps, cell.env_id, "random", "iekf", "osa")
    assert got.keys() == want.keys()
    for key, value in want.items():
        if isinstance(value, float):
            assert got[key] == pytest.approx(value, rel=1e-12, abs=0.0, nan_ok=True), key
        else:
            assert got[key] == value, key
    assert want["steps"] > 100  # a whole episode's steps, not an empty trace


def test_no_shared_source_imports_a_law_s_own_sources() -> None:
    """No file of ``SOURCES`` outside ``OWN_SOURCES`` and ``OWN_FILTER_SOURCES`` imports one of
    them (the registries, ``policies/__init__.py`` and ``filters/__init__.py``, apart): their
    code and constants reach no other law or filter."""
    import ast

    own = [*results.OWN_SOURCES, *results.OWN_FILTER_SOURCES]
    owned = {name[:-3].replace("/", ".") for name in own if name.endswith(".py")}
    registries = ("policies/__init__.py", "vision_guidance_env/filters/__init__.py")
    for source in results.SOURCES:
        root = results.ROOT / source
        for path in sorted(root.rglob("*.py")) if root.is_dir() else [root]:
            rel = path.relative_to(results.ROOT).as_posix()
            if results._own(path) is not None or results._own_filter(path) or rel in registries:
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.module:
                    names = {node.module} | {f"{node.module}.{a.name}" for a in node.names}
                elif isinstance(node, ast.Import):
                    names = {a.name for a in node.names}
                else:
                    continue
                assert not names & owned, (rel, sorted(names & owned))


def test_the_process_backend_stores_the_serial_records(store: Path) -> None:
    """Chunks run in a pool of two local processes: the records of the serial run."""
    cells = [results.Cell.of(OBSTACLES, {}, p, episodes=6) for p in ("eo", "eo-cc")]
    results.compute(cells, log=_quiet)
    serial = {c.name: results.load(c) for c in cells}
    for c in cells:
        (store / "data" / f"{c.name}.json").unlink()
    results.compute(cells, log=_quiet, backend="processes", num_cpus=2)
    for c in cells:
        got, want = results.load(c), serial[c.name]
        assert got is not None and want is not None
        assert _deterministic(got["summary"]) == _deterministic(want["summary"])
        assert got["key"] == want["key"]


def test_a_filter_s_own_sources_enter_only_its_cells(monkeypatch: pytest.MonkeyPatch) -> None:
    """A change to the range bank's files changes the keys of the bank's cells and the agents',
    not the EKF's cells'."""
    ekf = results.Cell.of(OBSTACLES, {}, "eo")
    bank = results.Cell.of(OBSTACLES, {"filter": "bank"}, "eo")
    agent = results.Cell.of(OBSTACLES, {}, "ppo:agents/ObstacleAvoidance-v0/x")
    sources = results.Sources()
    before = [ekf.key(sources), bank.key(sources), agent.key(sources)]
    real = results._code
    for name in ("bank.py", "_bank_jit.py"):

        def edited(path: Path, name: str = name) -> bytes:
            code = real(path)
            return code + b"\nX = 1" if path.name == name else code

        monkeypatch.setattr(results, "_code", edited)
        after = results.Sources()
        assert ekf.key(after) == before[0], name
        assert bank.key(after) != before[1], name
        assert agent.key(after) != before[2], name


def test_no_other_filter_runs_a_filter_s_own_sources() -> None:
    """No cell of another filter runs code of a filter's ``OWN_FILTER_SOURCES`` file: each
    3-state filter's env steps under EO (two laws' decisions among them) call none of it."""
    import sys

    import gymnasium as gym

    from policies import make_policy
    from vision_guidance_env.filters import filter_names

    for env_id in ("VisionGuidance/Rendezvous-v0", OBSTACLES):
        for name in filter_names(3):
            others = [f for f, own in results.OWN_FILTER_SOURCES.items() if own != name]
            seen: set[str] = set()

            def profile(frame: Any, event: str, arg: Any, seen: set[str] = seen) -> None:
                if event == "call":
                    seen.add(frame.f_code.co_filename)

            env = gym.make(env_id, filter=name, scenario="random")
            obs, _ = env.reset(seed=0)
            sys.setprofile(profile)
            try:
                for law in ("eo", "osa"):
                    policy = make_policy(law, env)
                    for _ in range(30):
                        obs, *_ = env.step(policy.predict(obs)[0])
            finally:
                sys.setprofile(None)
            for f in others:
                assert not any(s.endswith(f) for s in seen), (env_id, name, f)
