"""The results store: one SQLite file, ``results.sqlite``, written run by run in transactions.

Tables:

- ``experiments(name, config, created)``: each experiment's resolved configuration (JSON): the task, episodes;
- ``agents(experiment, agent, config)``: each agent's resolved configuration in that experiment (preset, options);
- ``episodes(experiment, agent, seed, episode, steps, score, reached_goal, goal, start, preset)``: one row per
  episode; ``agent`` is the agent's command-line name, ``score`` the episode's total reward, ``goal`` and
  ``start`` the goal's and the start's state;
- ``runs(experiment, agent, seed, episodes, seconds, finished)``: a run (one agent, one seed) is complete once its
  row is here. A run's episodes and its ``runs`` row are written in one transaction, so a store never holds part
  of a run, and an interrupted experiment resumes from the runs it finished.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from ..errors import ConfigError

__all__ = ["ResultsStore", "EpisodeRow", "STORE_NAME"]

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
"""


@dataclass(frozen=True)
class EpisodeRow:
    """One episode of one run."""

    episode: int
    steps: int
    score: float
    reached_goal: bool
    goal: int | None = None
    start: int | None = None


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
            with self._connect() as db:
                db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise ConfigError("out", f"{path} is not a dpefe results database ({exc})") from None

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        db = sqlite3.connect(self.path, timeout=60.0)
        try:
            with db:  # one transaction: committed on success, rolled back on error
                yield db
        finally:
            db.close()

    def register_experiment(self, name: str, config: dict) -> None:
        """Record ``config`` for experiment ``name``; refuse a different config under a name already used."""
        text = json.dumps(config, sort_keys=True)
        with self._connect() as db:
            row = db.execute("SELECT config FROM experiments WHERE name = ?", (name,)).fetchone()
            if row is None:
                db.execute(
                    "INSERT INTO experiments (name, config, created) VALUES (?, ?, ?)",
                    (name, text, datetime.now(timezone.utc).isoformat(timespec="seconds")),
                )
            elif json.loads(row[0]) != json.loads(text):
                raise ConfigError(
                    "experiment",
                    f"{name!r} in {self.path} was run with another configuration "
                    f"(stored: {row[0]}); choose another --name or --out to keep both",
                )

    def register_agent(self, experiment: str, agent: str, config: dict) -> None:
        """Record ``agent``'s configuration in ``experiment``; refuse a different one for the same agent."""
        text = json.dumps(config, sort_keys=True)
        with self._connect() as db:
            row = db.execute(
                "SELECT config FROM agents WHERE experiment = ? AND agent = ?", (experiment, agent)
            ).fetchone()
            if row is None:
                db.execute(
                    "INSERT INTO agents (experiment, agent, config) VALUES (?, ?, ?)",
                    (experiment, agent, text),
                )
            elif json.loads(row[0]) != json.loads(text):
                raise ConfigError(
                    "agent",
                    f"{agent!r} in experiment {experiment!r} of {self.path} was run with another configuration "
                    f"(stored: {row[0]}); choose another --name or --out to keep both",
                )

    def experiment_config(self, name: str) -> dict | None:
        with self._connect() as db:
            row = db.execute("SELECT config FROM experiments WHERE name = ?", (name,)).fetchone()
        return None if row is None else json.loads(row[0])

    def finished_seeds(self, experiment: str, agent: str) -> set[int]:
        """Seeds whose run of ``agent`` in ``experiment`` is complete."""
        with self._connect() as db:
            rows = db.execute("SELECT seed FROM runs WHERE experiment = ? AND agent = ?", (experiment, agent))
            return {r[0] for r in rows}

    def write_run(
        self,
        experiment: str,
        agent: str,
        seed: int,
        episodes: Iterable[EpisodeRow],
        *,
        seconds: float,
        preset: str = "paper",
    ) -> None:
        """Write one finished run (its episodes and its ``runs`` row) in a single transaction."""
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
            )
            for e in episodes
        ]
        with self._connect() as db:
            db.executemany(
                "INSERT OR REPLACE INTO episodes "
                "(experiment, agent, seed, episode, steps, score, reached_goal, goal, start, preset) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                rows,
            )
            db.execute(
                "INSERT OR REPLACE INTO runs (experiment, agent, seed, episodes, seconds, finished) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (
                    experiment,
                    agent,
                    int(seed),
                    len(rows),
                    float(seconds),
                    datetime.now(timezone.utc).isoformat(timespec="seconds"),
                ),
            )

    def episodes(self, experiment: str | None = None, agent: str | None = None) -> list[tuple]:
        """Rows ``(experiment, agent, seed, episode, steps, score, reached_goal, goal, start)`` in key order."""
        query = "SELECT experiment, agent, seed, episode, steps, score, reached_goal, goal, start FROM episodes"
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
