"""A full output location: when the disk fills while ``dpefe run``, ``reproduce``, ``report`` or ``export`` writes,
the command exits with status 2 and one line ``dpefe: error: ...`` (no traceback), and what the location held
before is intact: the store's rows (a store never holds part of a run, and a later run with room resumes from it),
a previous report, figures and CSV files byte for byte, and no temporary file is left behind.

The disk fills for real: each command runs in a subprocess whose file-size limit (``RLIMIT_FSIZE``) is set so
that a write past it fails with ``EFBIG`` (Python ignores ``SIGXFSZ``), which SQLite reports as an I/O error, as
it does a full disk. The limits hit different moments: a store that cannot grow at all, one that fills while runs
are written, a fresh location with no room for a store, figures that do not fit next to a complete store, a
report, a CSV file.
"""

from __future__ import annotations

import resource
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from dpefe._src.experiments.catalogue import COMPLEXITY
from dpefe._src.experiments.reproduction import reproduction_plan
from dpefe._src.experiments.results import EpisodeRow
from dpefe._src.experiments.store import STORE_NAME, ResultsStore

RUN = ["run", "--agent", "random", "--episodes", "1", "--backend", "serial", "--quiet"]
REPRODUCE = ["reproduce", "--quick", "--backend", "serial", "--quiet"]
PAGE = 4096  # SQLite's default page size


def _dpefe(*argv: str, limit: int | None = None) -> subprocess.CompletedProcess:
    """``dpefe argv`` in a subprocess; with ``limit``, no file it writes may grow past ``limit`` bytes."""

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(
        [sys.executable, "-m", "dpefe", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=None if limit is None else limited,
    )


def _ok(*argv: str) -> None:
    done = _dpefe(*argv)
    assert done.returncode == 0, done.stderr


def _assert_one_line(done: subprocess.CompletedProcess) -> None:
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("dpefe: error: "), done.stderr


def _files(directory: Path) -> dict[str, bytes]:
    """Every file under ``directory`` but the store, by relative path, with its bytes."""
    return {
        str(p.relative_to(directory)): p.read_bytes()
        for p in directory.rglob("*")
        if p.is_file() and p.name != STORE_NAME
    }


def _names(directory: Path) -> list[str]:
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*"))


def _query(directory: Path, sql: str) -> list[tuple]:
    db = sqlite3.connect(directory / STORE_NAME)
    try:
        return db.execute(sql).fetchall()
    finally:
        db.close()


def _episodes(directory: Path) -> list[tuple]:
    return _query(directory, "SELECT * FROM episodes ORDER BY experiment, agent, seed, episode")


def _assert_whole_runs(directory: Path) -> None:
    """The store is sound and holds each finished run whole, and episodes of finished runs only."""
    assert _query(directory, "PRAGMA integrity_check") == [("ok",)]
    counts = _query(
        directory,
        "SELECT r.episodes, r.status, (SELECT COUNT(*) FROM episodes e WHERE e.experiment = r.experiment "
        "AND e.agent = r.agent AND e.seed = r.seed) FROM runs r",
    )
    assert all(n == kept if status == "finished" else kept == 0 for n, status, kept in counts), counts


@pytest.fixture(scope="module")
def small_store(tmp_path_factory) -> Path:
    """A directory whose store holds one experiment of two seeds (copy it before writing into it)."""
    out = tmp_path_factory.mktemp("small") / "out"
    _ok(*RUN, "--seeds", "2", "--out", str(out))
    return out


@pytest.mark.parametrize(
    "argv, room, total",
    [
        (["--seeds", "60"], 0, 60),  # more seeds: the store cannot grow at all
        (["--seeds", "60", "--name", "second"], 0, 62),  # a second experiment, same
        (["--seeds", "60"], 3 * PAGE, 60),  # room to mark the runs started and write a few, not all
        (["--seeds", "60", "--backend", "process", "--batch-size", "6"], 3 * PAGE, 60),  # same, from a pool
    ],
    ids=["more-seeds", "second-experiment", "fills-while-writing", "fills-while-a-pool-writes"],
)
def test_a_store_that_cannot_grow_keeps_its_rows(small_store, tmp_path, argv, room, total):
    out = tmp_path / "out"
    shutil.copytree(small_store, out)
    before, names = _episodes(out), _names(out)
    done = _dpefe(*RUN, *argv, "--out", str(out), limit=(out / STORE_NAME).stat().st_size + room)
    _assert_one_line(done)
    assert "out: cannot use the results store" in done.stderr
    after = _episodes(out)
    assert [r for r in after if r in before] == before  # every earlier row kept, unchanged
    _assert_whole_runs(out)
    assert _names(out) == names  # no journal or temporary file left
    if room:  # with room, the next run resumes from what the store holds (the runs left marked running too)
        _ok(*RUN, *argv, "--out", str(out))
        resumed = _episodes(out)
        assert set(before) <= set(resumed) and len(resumed) == total


@pytest.mark.parametrize("limit", [0, 10 * PAGE], ids=["no-room", "most-of-the-schema"])
def test_a_fresh_location_without_room_for_a_store(tmp_path, limit):
    out = tmp_path / "out"
    done = _dpefe(*RUN, "--seeds", "2", "--out", str(out), limit=limit)
    _assert_one_line(done)
    assert _names(out) == [STORE_NAME]  # no journal or temporary file left
    _ok(*RUN, "--seeds", "2", "--out", str(out))  # a store half made is completed once there is room
    assert len(_episodes(out)) == 2


def test_reproduce_into_a_fresh_location_without_room(tmp_path):
    out = tmp_path / "out"
    _assert_one_line(_dpefe(*REPRODUCE, "--out", str(out), limit=PAGE))
    assert _names(out) == [STORE_NAME]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory) -> Path:
    """A quick reproduction's directory: a complete store (every run of the plan, made-up scores, and timings,
    so that ``reproduce --quick`` has nothing left to run), its figures and its report."""
    out = tmp_path_factory.mktemp("reproduced") / "out"
    store = ResultsStore(out)
    for experiment in reproduction_plan(quick=True):
        store.register_experiment(experiment.label, experiment.task_config())
        for unit in experiment.units():
            config = experiment.unit_config(unit)
            store.register_agent(experiment.label, unit.label, config)
            for seed in experiment.seed_list():
                episodes = [
                    EpisodeRow(e, 50 + seed + e, 1.0 - 0.05 * e + 0.1 * seed, True, 3, 0, True, False)
                    for e in range(experiment.episodes)
                ]
                store.write_run(experiment.label, unit.label, seed, episodes, seconds=0.1, config=config)
    store.register_experiment(COMPLEXITY, {"kind": "complexity"})
    store.write_timings(COMPLEXITY, [("DPEFE", axis, x, 1e-4 * x) for axis in ("horizon", "states") for x in (1, 2, 4)])
    _ok(*REPRODUCE, "--out", str(out))
    return out


@pytest.mark.parametrize(
    "limit",
    [16 * 1024, 40 * 1024],
    ids=["no-figure-fits", "maze-pictures-fit"],  # figures are 19-75 kB, the store more, the report 14 kB
)
def test_reproduce_that_cannot_write_its_figures_keeps_the_previous_ones(reproduced, tmp_path, limit):
    out = tmp_path / "out"
    shutil.copytree(reproduced, out)
    before, rows = _files(out), _episodes(out)
    assert len([n for n in before if n.endswith(".png")]) >= 5 and "report.md" in before
    done = _dpefe(*REPRODUCE, "--out", str(out), limit=limit)
    _assert_one_line(done)
    assert _files(out) == before  # figures redrawn from the same store come out the same, byte for byte
    assert _episodes(out) == rows


def test_a_report_that_does_not_fit_keeps_the_previous_one(tmp_path):
    out = tmp_path / "out"
    ResultsStore(out)  # an empty store: no figures, the report only
    _ok("report", str(out))
    before = _files(out)
    _assert_one_line(_dpefe("report", str(out), limit=len(before["report.md"]) // 2))
    assert _files(out) == before


@pytest.fixture(scope="module")
def exported(small_store, tmp_path_factory) -> Path:
    """A directory with a store and its CSV export ``episodes.csv``, the store changed since (a new export would
    differ)."""
    out = tmp_path_factory.mktemp("exported") / "out"
    shutil.copytree(small_store, out)
    _ok("export", str(out), "--csv", str(out / "episodes.csv"))
    _ok(*RUN, "--seeds", "3", "--out", str(out))
    return out


@pytest.mark.parametrize("limit", [0, 100], ids=["no-room", "part-of-the-csv"])
def test_an_export_that_does_not_fit_keeps_the_previous_csv(exported, tmp_path, limit):
    out = tmp_path / "out"
    shutil.copytree(exported, out)
    before = _files(out)
    assert {"episodes.csv", "episodes-summary.csv"} <= before.keys()
    done = _dpefe("export", str(out), "--csv", str(out / "episodes.csv"), limit=limit)
    _assert_one_line(done)
    assert done.stderr.startswith(f"dpefe: error: csv: cannot write {out / 'episodes.csv'} (")  # the first file
    assert _files(out) == before
