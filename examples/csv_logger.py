"""Follow a run from Python: every episode, as it finishes, appended to a CSV file (nothing beyond dpefe needed).

    python examples/csv_logger.py [DIR]

runs DPEFE and Q-learning on the stochastic 11x11 maze (4 seeds, 6 episodes) with the progress bar, into
``DIR/results.sqlite`` (default: a new temporary directory), logs each episode to ``DIR/episodes-live.csv`` as it
arrives and prints the file's first lines.
"""

from __future__ import annotations

import csv
import os
import sys
import tempfile
from pathlib import Path

import dpefe

COLUMNS = ["experiment", "unit", "agent", "seed", "episode", "steps", "score", "reached_goal"]


class CSVLog:
    """A callback that appends each finished episode to a CSV file, flushed row by row (``tail -f`` follows it).

    The rows go to a temporary file beside ``path``, renamed to ``path`` when the log is closed (also when the run
    stops), so ``path`` is never a half-written file; an existing ``path`` is refused, never replaced.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists; choose another name")
        handle, self.partial = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".part")
        self.file = os.fdopen(handle, "w", newline="")
        self.writer = csv.writer(self.file)
        self.writer.writerow(COLUMNS)

    def __call__(self, episode: dpefe.FinishedEpisode) -> None:
        row = episode.row
        self.writer.writerow([episode.experiment, episode.unit, episode.agent, episode.seed, episode.episode, row.steps,
                              row.score, int(row.reached_goal)])  # fmt: skip
        self.file.flush()

    def close(self) -> None:
        self.file.close()
        os.replace(self.partial, self.path)

    def __enter__(self) -> CSVLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def log_to_csv(experiment: dpefe.Experiment, out: str | Path, *, backend: str = "process", **options) -> Path:
    """Run ``experiment`` into the store in ``out`` with the progress bar, logging each episode to
    ``out/episodes-live.csv``; the CSV file's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with CSVLog(out / "episodes-live.csv") as log:
        dpefe.run_experiment(experiment, dpefe.ResultsStore(out), backend=backend, progress=True, callbacks=[log],
                             **options)  # fmt: skip
    return log.path


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="dpefe-csv-"))
    experiment = dpefe.Experiment(name="csv-example", env="maze-11x11", stochastic=True,
                                  agents=("dpefe", "q-learning"), seeds=4, episodes=6)  # fmt: skip
    path = log_to_csv(experiment, out)
    lines = path.read_text().splitlines()
    print(f"{len(lines) - 1} episodes logged to {path}; the first:")
    print("\n".join(lines[:6]))
