"""Exporting a results store for other tools: every episode, and a per-episode summary, as CSV files.

Both files number episodes from 1, as the report and the figures do (the store counts from 0). Each swept option
(the ``option`` of a ``[sweep]`` key ``agent.option``) gets a column of its own after :data:`EPISODE_COLUMNS` or
:data:`SUMMARY_COLUMNS`, named by the option (``e``, ``alpha``; ``sweep.<option>`` for an option named like one of
those columns) and empty for a unit that does not sweep it.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .files import refuse_to_replace, replacing
from .store import ResultsStore
from .summary import summarise, swept_values

__all__ = ["export_csv", "EPISODE_COLUMNS", "SUMMARY_COLUMNS"]

EPISODE_COLUMNS = (
    "experiment", "agent", "seed", "episode", "steps", "score", "reached_goal", "goal", "start", "terminated",
    "truncated",
)  # fmt: skip
SUMMARY_COLUMNS = ("experiment", "agent", "episode", "seeds", "mean_score", "se_score", "mean_steps", "goal_rate")


def _write_csv(path: Path, header: tuple[str, ...], rows: Iterable[Iterable[Any]]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)


def export_csv(
    store: ResultsStore, path: str | Path, *, experiment: str | None = None, force: bool = False
) -> tuple[Path, Path]:
    """Write the episodes of ``store`` (of one ``experiment``, or all) to ``path`` and their summary (one row per
    experiment, agent and episode) beside it as ``<stem>-summary.csv``; in both, episodes are counted from 1 and
    each swept option has a column (see the module docstring).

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
    swept = {name: swept_values(store, name) for name in names}
    options = list(dict.fromkeys(k for units in swept.values() for values in units.values() for k in values))
    columns = tuple(f"sweep.{k}" if k in EPISODE_COLUMNS + SUMMARY_COLUMNS else k for k in options)

    def values(name: str, label: str) -> list[Any]:
        point = swept[name].get(label, {})
        return [point.get(k, "") for k in options]

    episodes = [(*row[:3], row[3] + 1, *row[4:], *values(row[0], row[1])) for row in store.episodes(experiment)]
    summary = [
        (name, s.agent, e + 1, s.seeds, s.mean_score[e], s.se_score[e], s.mean_steps[e], s.goal_rate[e],
         *values(name, s.agent))
        for name in names
        for s in summarise(store, name)
        for e in range(s.score.shape[1])
    ]  # fmt: skip
    with replacing(path, field="csv", force=force) as tmp:
        _write_csv(tmp, EPISODE_COLUMNS + columns, episodes)
        # inside: an error names the file that failed
        with replacing(summary_path, field="csv", force=force) as summary_tmp:
            _write_csv(summary_tmp, SUMMARY_COLUMNS + columns, summary)
    return path, summary_path
