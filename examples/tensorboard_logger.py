"""Follow a run in TensorBoard: every episode's score, steps and goal, as it finishes, one TensorBoard run per
experiment, unit and seed (``pip install 'dpefe[tensorboard]'``, which installs tensorboardX; PyTorch's
``torch.utils.tensorboard`` is used where tensorboardX is missing).

    python examples/tensorboard_logger.py [LOGDIR]
    tensorboard --logdir LOGDIR

runs DPEFE and Q-learning on the stochastic 11x11 maze (4 seeds, 6 episodes) with the progress bar; the store
is kept in ``LOGDIR/results.sqlite`` (default LOGDIR: a new temporary directory).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import dpefe


def summary_writer(logdir: Path):
    """A TensorBoard ``SummaryWriter`` for ``logdir``: tensorboardX's, else PyTorch's."""
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise SystemExit("this example needs tensorboardX: pip install 'dpefe[tensorboard]'") from None
    return SummaryWriter(str(logdir))


class TensorBoardLog:
    """A callback writing each finished episode's ``episode/score``, ``episode/steps`` and ``episode/reached_goal``
    (the episode's number, from 1, as the step) to ``logdir/EXPERIMENT/UNIT/seed-N``, one writer per run."""

    def __init__(self, logdir: str | Path) -> None:
        self.logdir = Path(logdir)
        self.writers: dict[tuple[str, str, int], object] = {}

    def __call__(self, episode: dpefe.FinishedEpisode) -> None:
        key = (episode.experiment, episode.unit, episode.seed)
        if key not in self.writers:
            self.writers[key] = summary_writer(self.logdir / episode.experiment / episode.unit / f"seed-{episode.seed}")
        writer, row = self.writers[key], episode.row
        writer.add_scalar("episode/score", row.score, episode.episode)  # type: ignore[attr-defined]
        writer.add_scalar("episode/steps", row.steps, episode.episode)  # type: ignore[attr-defined]
        writer.add_scalar("episode/reached_goal", float(row.reached_goal), episode.episode)  # type: ignore[attr-defined]

    def close(self) -> None:
        for writer in self.writers.values():
            writer.close()  # type: ignore[attr-defined]


def log_to_tensorboard(experiment: dpefe.Experiment, logdir: str | Path, *, backend: str = "process", **options):
    """Run ``experiment`` into the store in ``logdir`` with the progress bar, logging each episode to TensorBoard
    under ``logdir``; the log (its ``writers`` by experiment, unit and seed)."""
    logdir = Path(logdir)
    logdir.mkdir(parents=True, exist_ok=True)
    log = TensorBoardLog(logdir)
    try:
        dpefe.run_experiment(experiment, dpefe.ResultsStore(logdir), backend=backend, progress=True, callbacks=[log],
                             **options)  # fmt: skip
    finally:
        log.close()
    return log


if __name__ == "__main__":
    logdir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="dpefe-tensorboard-"))
    experiment = dpefe.Experiment(name="tensorboard-example", env="maze-11x11", stochastic=True,
                                  agents=("dpefe", "q-learning"), seeds=4, episodes=6)  # fmt: skip
    log = log_to_tensorboard(experiment, logdir)
    print(f"{len(log.writers)} runs logged; see them with: tensorboard --logdir {logdir}")
