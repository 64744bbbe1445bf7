"""The published code's saved scores, to set beside ours: per paper experiment and agent, the number of runs and
the mean and standard deviation over runs of each episode's total score.

Provenance: ``published_scores.json`` (package data) summarises the score arrays ``main/*/data_*.npy`` that the
paper's published code (MIT licence) saved, one total score per run and episode; its ``source`` field says so.
The ``aif-t1`` rows are the published ``data_si`` files. DPEFE and AIF (T = 1) on the 21x21 and 31x31 mazes have
25 runs, every other row 100.

Only per-episode means and deviations are kept, not each run's scores, so the standard error of a mean over
``W`` episodes is not known exactly: it lies between ``sqrt(sum std_e^2) / (W sqrt(n))`` (the runs' episodes
uncorrelated) and ``mean(std_e) / sqrt(n)`` (perfectly correlated). :meth:`PublishedScores.window` takes the
first. Where the runs' own scores were examined (31x31 DPEFE, episodes 41-50: 0.223 over the 25 runs' means) it
gives 0.221, where the second would give 0.614.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError

__all__ = [
    "PublishedScores", "published_scores", "PUBLISHED_FILE", "PUBLISHED_SETTINGS", "CAVEATS", "NOT_REPRODUCIBLE",
]  # fmt: skip

#: The package's copy of the published scores.
PUBLISHED_FILE = Path(__file__).with_name("published_scores.json")

#: The published scripts' step penalty and time-out per experiment (docs/agents.md gives the files). The 21x21
#: goal-change environment is made anew at each goal change without its settings, so it falls back to the
#: environment's defaults. A loop that runs past the limit truncates on step ``limit + 1`` (DPEFE and the
#: baselines on the 11x11 mazes, every agent on the 21x21 goal change): one step more, 0.001 points less.
PUBLISHED_SETTINGS: dict[str, tuple[float, int]] = {
    "paper/det-11x11": (-1e-3, 10_000),
    "paper/stoch-11x11": (-1e-3, 10_000),
    "paper/stoch-21x21": (-0.5e-3, 20_000),
    "paper/stoch-21x21-goal-change": (-1e-3, 10_000),
    "paper/stoch-31x31": (-0.25e-3, 40_000),
    "paper/stoch-31x31-goal-change": (-0.25e-3, 40_000),
}

#: Published rows that the published code, as it stands, does not produce (docs/agents.md, "The saved 31x31 DPEFE
#: scores"): the report marks them and counts no departure from them against this package.
NOT_REPRODUCIBLE: dict[tuple[str, str], str] = {
    ("paper/stoch-31x31", "dpefe"): (
        "not reproducible by the published code: a transcription of it that reproduces the saved 21x21 episodes "
        "exactly (episodes 0-3: 173, 2406, 3659, 1598 steps) parts from the saved 31x31 files after 1-3 episodes; "
        "episodes 41-50 of seeds 15, 19 and 22 score 6.70, 5.64 and 5.79 from the code against 8.92, 9.98 and 9.96 "
        "saved; and the saved episodes show no drop in length at step 80, where the code turns to random actions "
        "(over 20 of seed 2's saved episodes end in 93-136 steps)"
    ),
}

#: Published rows whose saved data may come from another script than the published one (the report notes them).
CAVEATS: dict[tuple[str, str], str] = {
    ("paper/det-11x11", "dpefe"): (
        "the one saved version of this file dates from the script's earlier form (T = 30, 10 runs, action "
        "precision 1), not the published T = 80 script"
    ),
    ("paper/stoch-21x21", "aif-t1"): (
        "no published script saves these 26 runs: the folder's trial_si.py reads e from its command line and "
        "saves nothing; the e they used is not published"
    ),
}


@dataclass(frozen=True)
class PublishedScores:
    """The published scores of one agent in one experiment: ``mean [E]`` and ``std [E]`` over ``runs`` runs."""

    experiment: str
    agent: str
    runs: int
    mean: np.ndarray
    std: np.ndarray

    @property
    def episodes(self) -> int:
        return int(self.mean.size)

    def window(self, first: int, last: int) -> tuple[float, float]:
        """Mean score over episodes ``first..last`` (1-based, inclusive) and its standard error over runs, taken
        as for uncorrelated episodes, ``sqrt(sum std^2) / (W sqrt(runs))`` (the module docstring says why)."""
        if not 1 <= first <= last <= self.episodes:
            raise ConfigError("episodes", f"expected 1 <= first <= last <= {self.episodes}, got {first}..{last}")
        part = slice(first - 1, last)
        se = np.sqrt(np.sum(self.std[part] ** 2)) / ((last - first + 1) * np.sqrt(self.runs))
        return float(np.mean(self.mean[part])), float(se)


@functools.cache
def published_scores(path: str | Path = PUBLISHED_FILE) -> dict[str, dict[str, PublishedScores]]:
    """The published scores by experiment and agent, read from ``path`` (default the package's copy).

    Raises:
        ConfigError: for a file that is missing, not JSON, or not of the published form.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        out: dict[str, dict[str, PublishedScores]] = {}
        for experiment, agents in data["experiments"].items():
            out[experiment] = {}
            for agent, row in agents.items():
                mean, std = np.asarray(row["mean"], dtype=float), np.asarray(row["std"], dtype=float)
                runs = int(row["runs"])
                if mean.ndim != 1 or mean.shape != std.shape or runs < 1 or not np.isfinite(mean).all():
                    raise ValueError(f"{experiment} {agent}: malformed row")
                out[experiment][agent] = PublishedScores(experiment, agent, runs, mean, std)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError("published", f"cannot read the published scores in {path}: {exc}") from None
    return out
