"""Exporting a results store for other tools: every episode, and a per-episode summary, as CSV files."""

from __future__ import annotations

import csv
from pathlib import Path

from .files import refuse_to_replace, replacing
from .store import ResultsStore
from .summary import summarise

__all__ = ["export_csv", "EPISODE_COLUMNS", "SUMMARY_COLUMNS"]

EPISODE_COLUMNS = (
    "experiment", "agent", "seed", "episode", "steps", "score", "reached_goal", "goal", "start", "terminated",
    "truncated",
)  # fmt: skip
SUMMARY_COLUMNS = ("experiment", "agent", "episode", "seeds", "mean_score", "se_score", "mean_steps", "goal_rate")


def _write_csv(path: Path, header: tuple[str, ...], rows) -> None:  # rows: iterable of rows
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)


def export_csv(
    store: ResultsStore, path: str | Path, *, experiment: str | None = None, force: bool = False
) -> tuple[Path, Path]:
    """Write the episodes of ``store`` (of one ``experiment``, or all) to ``path`` and their summary (one row per
    experiment, agent and episode, episodes counted from 1) beside it as ``<stem>-summary.csv``.

    Both are written under temporary names and renamed into place once both are complete: a full disk raises one
    ``ConfigError`` and leaves the files there before as they were. Neither replaces the store itself, a
    directory, a link, a device or a FIFO, nor (without ``force``) another SQLite database: each is refused with
    one ``ConfigError`` before anything is written.

    Returns:
        The two paths written.
    """
    from .. import checks

    force = checks.flag("force", force)
    # Both checked before anything is computed, and the name before it is taken apart ("" or "." is one line).
    path = refuse_to_replace(path, field="csv", force=force, protect=store.path)
    summary_path = path.with_name(f"{path.stem}-summary{path.suffix or '.csv'}")
    refuse_to_replace(summary_path, field="csv", force=force, protect=store.path)
    names = [experiment] if experiment is not None else store.experiments()
    rows = []
    for name in names:
        for s in summarise(store, name):
            for e in range(s.score.shape[1]):
                rows.append(
                    (name, s.agent, e + 1, s.seeds, s.mean_score[e], s.se_score[e], s.mean_steps[e], s.goal_rate[e])
                )
    with replacing(path, field="csv", force=force) as tmp:
        _write_csv(tmp, EPISODE_COLUMNS, store.episodes(experiment))
        # inside: an error names the file that failed
        with replacing(summary_path, field="csv", force=force) as summary_tmp:
            _write_csv(summary_tmp, SUMMARY_COLUMNS, rows)
    return path, summary_path
