"""The results store: one SQLite file, ``results.sqlite``, written run by run in transactions.

Tables:

- ``experiments(name, config, created)``: each experiment's resolved configuration (JSON): the task, episodes;
- ``agents(experiment, agent, config)``: each agent's resolved configuration in that experiment (preset, options);
- ``episodes(experiment, agent, seed, episode, steps, score, reached_goal, goal, start, preset, terminated,
  truncated)``: one row per episode; ``agent`` is the agent's command-line name, ``score`` the episode's total
  reward, ``reached_goal`` its success (the goal reached: the task's rule, else a terminal step with a positive
  reward), ``goal`` and ``start`` the goal's and the start's state, ``terminated`` and ``truncated`` how it ended
  (the task ended it, the time-out cut it; both may hold; NULL in stores written before they were kept);
- ``runs(experiment, agent, seed, status, version, config, episodes, steps, seconds, started, finished, error)``:
  one row per run (one unit, one seed): ``status`` is ``running`` from when the run is handed to a worker,
  ``finished`` once its episodes are in (the episodes and this change are one transaction, so a store never holds
  part of a run), ``failed`` (with ``error``), or ``stopped`` (the command was interrupted or terminated first;
  ``error`` says which; a run killed outright stays ``running``); ``config`` is the unit's resolved configuration
  (JSON) and ``version`` the package's. An interrupted experiment resumes from the runs it finished;
- ``preferences(experiment, agent, seed, C)``: a run's final preference ``C`` (float64 bytes), for the
  experiments that keep it;
- ``timings(experiment, planner, axis, x, seconds)``: planner timings of the complexity measurement.
"""

from __future__ import annotations

import functools
import json
import sqlite3
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..version import __version__
from .results import EpisodeRow, RunResult

__all__ = ["ResultsStore", "STORE_NAME"]

STORE_NAME = "results.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS experiments (
    name TEXT PRIMARY KEY,
    config TEXT NOT NULL,
    created TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS episodes (
    experiment TEXT NOT NULL,
    agent TEXT NOT NULL,
    seed INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    steps INTEGER NOT NULL,
    score REAL NOT NULL,
    reached_goal INTEGER NOT NULL,
    goal INTEGER,
    start INTEGER,
    preset TEXT NOT NULL DEFAULT 'paper',
    terminated INTEGER,
    truncated INTEGER,
    PRIMARY KEY (experiment, agent, seed, episode)
);
CREATE TABLE IF NOT EXISTS agents (
    experiment TEXT NOT NULL,
    agent TEXT NOT NULL,
    config TEXT NOT NULL,
    PRIMARY KEY (experiment, agent)
);
CREATE TABLE IF NOT EXISTS runs (
    experiment TEXT NOT NULL,
    agent TEXT NOT NULL,
    seed INTEGER NOT NULL,
    episodes INTEGER NOT NULL,
    seconds REAL NOT NULL,
    finished TEXT NOT NULL,
    PRIMARY KEY (experiment, agent, seed)
);
CREATE TABLE IF NOT EXISTS preferences (
    experiment TEXT NOT NULL,
    agent TEXT NOT NULL,
    seed INTEGER NOT NULL,
    C BLOB NOT NULL,
    PRIMARY KEY (experiment, agent, seed)
);
CREATE TABLE IF NOT EXISTS timings (
    experiment TEXT NOT NULL,
    planner TEXT NOT NULL,
    axis TEXT NOT NULL,
    x INTEGER NOT NULL,
    seconds REAL,
    PRIMARY KEY (experiment, planner, axis, x)
);
"""

#: Columns added to ``runs`` since its first form (old stores get them on opening, as finished runs).
_RUN_COLUMNS = {
    "status": "TEXT NOT NULL DEFAULT 'finished'",
    "version": "TEXT NOT NULL DEFAULT ''",
    "config": "TEXT NOT NULL DEFAULT '{}'",
    "steps": "INTEGER NOT NULL DEFAULT 0",
    "started": "TEXT NOT NULL DEFAULT ''",
    "error": "TEXT",
}
#: Columns added to ``episodes`` since its first form (NULL in old rows: not recorded).
_EPISODE_COLUMNS = {"terminated": "INTEGER", "truncated": "INTEGER"}


class ResultsStore:
    """A results database at ``path`` (a file, or a directory that gets ``results.sqlite``)."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        if path.suffix != ".sqlite":
            path = path / STORE_NAME
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError("out", f"cannot create the results directory {path.parent}: {exc.strerror}") from None
        self.path = path
        try:
            db = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
            try:
                _refuse_foreign(db, path)  # before anything is written to someone else's file
                if _schema_incomplete(db):  # checked again under the write lock: another process may complete it
                    db.execute("BEGIN IMMEDIATE")  # one transaction: a store killed here has all its schema or none
                    try:
                        for statement in _SCHEMA.split(";"):
                            if statement.strip():
                                db.execute(statement)
                        for table, column, kind in _missing_columns(db):
                            db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
                    except BaseException:
                        if db.in_transaction:
                            db.execute("ROLLBACK")
                        raise
                    db.execute("COMMIT")
            finally:
                db.close()
        except sqlite3.OperationalError as exc:
            raise _unusable(path, exc) from None
        except sqlite3.DatabaseError as exc:
            raise ConfigError("out", f"{path} is not a dpefe results database ({exc})") from None

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        """One transaction; a store that cannot be written (read-only, full disk) raises one ``ConfigError``
        and keeps what it held (the transaction is rolled back)."""
        try:
            db = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
            try:
                db.execute("BEGIN IMMEDIATE")  # one transaction, holding the write lock from its start
                try:
                    yield db
                except BaseException:
                    if db.in_transaction:
                        db.execute("ROLLBACK")
                    raise
                db.execute("COMMIT")
            finally:
                db.close()
        except sqlite3.OperationalError as exc:
            raise _unusable(self.path, exc) from None
        except sqlite3.DatabaseError as exc:  # a malformed page, a file that is no longer a database
            raise ConfigError(
                "store", f"the results store {self.path} is damaged ({exc}); nothing was changed"
            ) from None

    def register_experiment(self, name: str, config: dict) -> None:
        """Record ``config`` for experiment ``name``; refuse a different config under a name already used by a run
        (one registered but never run, e.g. killed before its first run, takes the new config)."""
        text = json.dumps(config, sort_keys=True)
        with self._connect() as db:
            row = db.execute("SELECT config FROM experiments WHERE name = ?", (name,)).fetchone()
            ran = db.execute(
                "SELECT 1 FROM runs WHERE experiment = ? AND status = 'finished' LIMIT 1", (name,)
            ).fetchone()
            stored, new = None if row is None else _json(row[0], self.path, "experiments"), json.loads(text)
            if stored is None or (ran is None and stored != new):  # nothing run under it yet
                db.execute(
                    "INSERT OR REPLACE INTO experiments (name, config, created) VALUES (?, ?, ?)",
                    (name, text, _now()),
                )
            elif stored != new:
                raise ConfigError(
                    "experiment",
                    f"{name!r} in {self.path} was run with another configuration ({_differences(stored, new)}); "
                    "choose another --name or --out to keep both",
                )

    def register_agent(self, experiment: str, agent: str, config: dict) -> None:
        """Record ``agent``'s configuration in ``experiment``; refuse a different one for the same agent."""
        text = json.dumps(config, sort_keys=True)
        with self._connect() as db:
            row = db.execute(
                "SELECT config FROM agents WHERE experiment = ? AND agent = ?", (experiment, agent)
            ).fetchone()
            ran = db.execute(
                "SELECT 1 FROM runs WHERE experiment = ? AND agent = ? AND status = 'finished' LIMIT 1",
                (experiment, agent),
            ).fetchone()
            stored, new = None if row is None else _json(row[0], self.path, "agents"), json.loads(text)
            if stored is None or (ran is None and stored != new):  # nothing run by it yet
                db.execute(
                    "INSERT OR REPLACE INTO agents (experiment, agent, config) VALUES (?, ?, ?)",
                    (experiment, agent, text),
                )
            elif stored != new:
                raise ConfigError(
                    "agent",
                    f"{agent!r} in experiment {experiment!r} of {self.path} was run with another configuration "
                    f"({_differences(stored, new)}); choose another --name or --out to keep both",
                )

    def experiment_config(self, name: str) -> dict | None:
        with self._connect() as db:
            row = db.execute("SELECT config FROM experiments WHERE name = ?", (name,)).fetchone()
        return None if row is None else _json(row[0], self.path, "experiments")

    def finished_seeds(self, experiment: str, agent: str) -> set[int]:
        """Seeds whose run of ``agent`` in ``experiment`` is complete: finished, with every episode it recorded
        still in the ``episodes`` table (a run whose rows were deleted is run again)."""
        with self._connect() as db:
            rows = db.execute(
                "SELECT seed FROM runs r WHERE experiment = ? AND agent = ? AND status = 'finished' AND episodes = "
                "(SELECT COUNT(*) FROM episodes e WHERE e.experiment = r.experiment AND e.agent = r.agent "
                "AND e.seed = r.seed)",
                (experiment, agent),
            )
            return {r[0] for r in rows}

    def mark_running(self, experiment: str, agent: str, seeds: Iterable[int], config: dict) -> None:
        """Record that the runs ``seeds`` of ``agent`` were handed to a worker (status ``running``)."""
        now, text = _now(), json.dumps(config, sort_keys=True)
        rows = [(experiment, agent, int(s), __version__, text, now) for s in seeds]
        with self._connect() as db:
            db.executemany(
                "INSERT INTO runs (experiment, agent, seed, status, version, config, episodes, seconds, started, "
                "finished) VALUES (?, ?, ?, 'running', ?, ?, 0, 0, ?, '') ON CONFLICT (experiment, agent, seed) "
                "DO UPDATE SET status = 'running', version = excluded.version, config = excluded.config, "
                "started = excluded.started, error = NULL WHERE status != 'finished'",
                rows,
            )

    def mark_failed(self, experiment: str, agent: str, seeds: Iterable[int], error: str) -> None:
        """Record that the runs ``seeds`` failed with ``error`` (they are run again on resuming)."""
        with self._connect() as db:
            db.executemany(
                "UPDATE runs SET status = 'failed', error = ? WHERE experiment = ? AND agent = ? AND seed = ? "
                "AND status != 'finished'",
                [(error, experiment, agent, int(s)) for s in seeds],
            )

    def mark_stopped(self, runs: Iterable[tuple[str, str, int]], how: str) -> None:
        """Record that the runs ``(experiment, agent, seed)``, still ``running``, were stopped, ``how`` saying why
        ("interrupted", "terminated", or the first line of the error that stopped the command): status
        ``stopped``, run again on resuming."""
        with self._connect() as db:
            db.executemany(
                "UPDATE runs SET status = 'stopped', error = ? WHERE experiment = ? AND agent = ? AND seed = ? "
                "AND status = 'running'",
                [(how, e, a, int(s)) for e, a, s in runs],
            )

    def runs(self, experiment: str | None = None) -> list[dict]:
        """The ``runs`` rows (as dicts, ``config`` parsed), in key order."""
        query = (
            "SELECT experiment, agent, seed, status, version, config, episodes, steps, seconds, started, finished, "
            "error FROM runs"
        )
        args: tuple = ()
        if experiment is not None:
            query, args = query + " WHERE experiment = ?", (experiment,)
        with self._connect() as db:
            cursor = db.execute(query + " ORDER BY experiment, agent, seed", args)
            names = [d[0] for d in cursor.description]
            rows = [dict(zip(names, r, strict=True)) for r in cursor.fetchall()]
        for r in rows:
            r["config"] = _json(r["config"] or "{}", self.path, "runs")
        return rows

    def write_run(
        self,
        experiment: str,
        agent: str,
        seed: int,
        episodes: Iterable[EpisodeRow],
        *,
        seconds: float,
        preset: str = "paper",
        config: dict | None = None,
        steps: int | None = None,
        preferences: np.ndarray | None = None,
    ) -> None:
        """Write one finished run (its episodes, its ``runs`` row and its final preference ``C`` if given) in a
        single transaction."""
        with self._connect() as db:
            _insert_run(db, experiment, agent, seed, episodes, seconds, preset, config, steps, preferences)

    def write_runs(
        self,
        experiment: str,
        agent: str,
        runs: Iterable[RunResult],
        *,
        preset: str = "paper",
        config: dict | None = None,
    ) -> None:
        """Write finished runs of one unit in one transaction over one connection."""
        with self._connect() as db:
            for r in runs:
                _insert_run(
                    db, experiment, agent, r.seed, r.episodes, r.seconds, preset, config, r.steps, r.preferences
                )

    def preferences(self, experiment: str, agent: str) -> dict[int, np.ndarray]:
        """The final preference ``C`` of each stored run of ``agent``, by seed."""
        with self._connect() as db:
            rows = db.execute(
                "SELECT seed, C FROM preferences WHERE experiment = ? AND agent = ? ORDER BY seed", (experiment, agent)
            ).fetchall()
        return {seed: np.frombuffer(blob, dtype=np.float64) for seed, blob in rows}

    def write_timings(self, experiment: str, rows: Iterable[tuple[str, str, int, float | None]]) -> None:
        """Store planner timings ``(planner, axis, x, seconds)`` (``None``: not measurable, e.g. intractable)."""
        with self._connect() as db:
            db.executemany(
                "INSERT OR REPLACE INTO timings (experiment, planner, axis, x, seconds) VALUES (?, ?, ?, ?, ?)",
                [(experiment, p, a, int(x), None if s is None else float(s)) for p, a, x, s in rows],
            )

    def timings(self, experiment: str) -> list[tuple[str, str, int, float | None]]:
        """The stored timings ``(planner, axis, x, seconds)`` of ``experiment``."""
        with self._connect() as db:
            return db.execute(
                "SELECT planner, axis, x, seconds FROM timings WHERE experiment = ? ORDER BY planner, axis, x",
                (experiment,),
            ).fetchall()

    def experiments(self) -> list[str]:
        """The names of the stored experiments, in order of creation."""
        with self._connect() as db:
            return [r[0] for r in db.execute("SELECT name FROM experiments ORDER BY rowid")]

    def agents(self, experiment: str) -> list[tuple[str, dict]]:
        """The agents (labels) of ``experiment`` with their stored configurations, in order of registration."""
        with self._connect() as db:
            rows = db.execute("SELECT agent, config FROM agents WHERE experiment = ? ORDER BY rowid", (experiment,))
            return [(a, _json(c, self.path, "agents")) for a, c in rows]

    def episodes(self, experiment: str | None = None, agent: str | None = None) -> list[tuple]:
        """Rows ``(experiment, agent, seed, episode, steps, score, reached_goal, goal, start, terminated,
        truncated)`` in key order."""
        query = (
            "SELECT experiment, agent, seed, episode, steps, score, reached_goal, goal, start, terminated, truncated "
            "FROM episodes"
        )
        clauses, args = [], []
        if experiment is not None:
            clauses.append("experiment = ?")
            args.append(experiment)
        if agent is not None:
            clauses.append("agent = ?")
            args.append(agent)
        if clauses:
            query += " WHERE " + " AND ".join(clauses)
        query += " ORDER BY experiment, agent, seed, episode"
        with self._connect() as db:
            return db.execute(query, args).fetchall()


def _schema_incomplete(db: sqlite3.Connection) -> bool:
    """Whether ``db`` lacks one of the schema's tables or one of the columns added since their first form."""
    return not _columns().keys() <= _table_names(db) or bool(_missing_columns(db))


def _table_names(db: sqlite3.Connection) -> set[str]:
    """The names of ``db``'s tables."""
    return {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}


def _missing_columns(db: sqlite3.Connection) -> list[tuple[str, str, str]]:
    """``(table, column, type)`` of the columns added since the tables' first form that ``db`` lacks."""
    missing = []
    for table, columns in (("runs", _RUN_COLUMNS), ("episodes", _EPISODE_COLUMNS)):
        have = {r[1] for r in db.execute(f"PRAGMA table_info({table})")}
        missing += [(table, column, kind) for column, kind in columns.items() if column not in have]
    return missing


def _write_preferences(db: sqlite3.Connection, experiment: str, agent: str, seed: int, C: np.ndarray) -> None:
    db.execute(
        "INSERT OR REPLACE INTO preferences (experiment, agent, seed, C) VALUES (?, ?, ?, ?)",
        (experiment, agent, int(seed), np.asarray(C, dtype=np.float64).tobytes()),
    )


def _json(text: str, path: Path, table: str) -> dict:
    """A stored configuration, or one ``ConfigError`` naming the store and table where it is damaged."""
    try:
        value = json.loads(text)
    except (TypeError, ValueError):
        value = None
    if not isinstance(value, dict):
        raise ConfigError("store", f"the results store {path} holds a damaged configuration in its {table} table")
    return value


def _unusable(path: Path, exc: sqlite3.OperationalError) -> ConfigError:
    """The one-line error for a store SQLite cannot open or write (read-only, full disk, locked too long)."""
    return ConfigError("out", f"cannot use the results store {path} ({exc}); results already in it are unchanged")


@functools.cache
def _columns() -> dict[str, frozenset[str]]:
    """Each table of the schema and the columns every dpefe store has had (without those added since)."""
    db = sqlite3.connect(":memory:")
    try:
        db.executescript(_SCHEMA)
        return {t: frozenset(r[1] for r in db.execute(f"PRAGMA table_info({t})")) for t in _table_names(db)}
    finally:
        db.close()


def _refuse_foreign(db: sqlite3.Connection, path: Path) -> None:
    """Raise ``ConfigError`` if ``db`` holds tables but is not a dpefe store (none of its tables, or one of them
    without its columns)."""
    tables = _table_names(db)
    if not tables:
        return
    expected = _columns()
    added = {"runs": _RUN_COLUMNS.keys(), "episodes": _EPISODE_COLUMNS.keys()}
    if not tables & expected.keys():
        shown = ", ".join(sorted(tables)[:5])
        raise ConfigError("out", f"{path} is another program's SQLite database (tables {shown}); choose another --out")
    for table in sorted(tables & expected.keys()):
        have = {r[1] for r in db.execute(f"PRAGMA table_info({table})")}
        missing = expected[table] - have - set(added.get(table, ()))
        if missing:
            raise ConfigError(
                "out", f"{path} is not a dpefe results database (its table {table} has no {', '.join(sorted(missing))})"
            )


def _differences(stored: dict, new: dict, prefix: str = "") -> str:
    """The fields in which ``new`` differs from ``stored``, each with both values, as one phrase; a field the
    stored configuration lacks was not recorded by the dpefe that made it, which so cannot prove the runs equal.
    Both are as JSON reads them."""
    parts = []
    for key in sorted(set(stored) | set(new)):
        name = f"{prefix}{key}"
        if key not in stored:
            parts.append(f"{name} not stored (made by an older dpefe, so the runs cannot be proven equal)")
        elif key not in new:
            parts.append(f"{name}: stored {stored[key]!r}, now absent")
        elif isinstance(stored[key], dict) and isinstance(new[key], dict):
            inner = _differences(stored[key], new[key], f"{name}.")
            parts += [inner] if inner else []
        elif stored[key] != new[key]:
            parts.append(f"{name}: stored {stored[key]!r}, now {new[key]!r}")
    return "; ".join(parts)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _insert_run(
    db: sqlite3.Connection,
    experiment: str,
    agent: str,
    seed: int,
    episodes: Iterable[EpisodeRow],
    seconds: float,
    preset: str,
    config: dict | None,
    steps: int | None,
    preferences: np.ndarray | None,
) -> None:
    """Insert one finished run's episodes, its ``runs`` row and its final ``C`` within the transaction ``db``."""
    rows = [
        (
            experiment,
            agent,
            int(seed),
            e.episode,
            e.steps,
            e.score,
            int(e.reached_goal),
            e.goal,
            e.start,
            preset,
            None if e.terminated is None else int(e.terminated),
            None if e.truncated is None else int(e.truncated),
        )
        for e in episodes
    ]
    db.executemany(
        "INSERT OR REPLACE INTO episodes "
        "(experiment, agent, seed, episode, steps, score, reached_goal, goal, start, preset, terminated, "
        "truncated) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        rows,
    )
    started = db.execute(
        "SELECT started FROM runs WHERE experiment = ? AND agent = ? AND seed = ?", (experiment, agent, seed)
    ).fetchone()
    db.execute(
        "INSERT OR REPLACE INTO runs (experiment, agent, seed, status, version, config, episodes, steps, "
        "seconds, started, finished, error) VALUES (?, ?, ?, 'finished', ?, ?, ?, ?, ?, ?, ?, NULL)",
        (
            experiment,
            agent,
            int(seed),
            __version__,
            json.dumps(config or {}, sort_keys=True),
            len(rows),
            int(sum(r[4] for r in rows) if steps is None else steps),
            float(seconds),
            started[0] if started and started[0] else _now(),
            _now(),
        ),
    )
    if preferences is not None:
        _write_preferences(db, experiment, agent, seed, preferences)
