"""``dpefe reproduce``: every simulation of the paper, its figures and the report, in one resumable command."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

from .agents import Preset
from .backends import Backend, Progress
from .catalogue import CATALOGUE, COMPLEXITY
from .config import Experiment
from .orchestration import Outcome, run_experiments
from .store import ResultsStore

__all__ = ["reproduction_plan", "reproduce", "QUICK_SEEDS", "QUICK_EPISODES", "draw_figures"]

#: ``--quick``: seeds and episodes of each experiment (12 episodes: one goal change, and episodes 10 and 11), and
#: the time-out, so that a quick run takes minutes: agents that have not found the goal are cut short sooner.
QUICK_SEEDS, QUICK_EPISODES, QUICK_MAX_STEPS = 3, 12, 2000


def reproduction_plan(preset: Preset | str = Preset.PAPER, *, quick: bool = False) -> list[Experiment]:
    """Every experiment of the catalogue for ``preset`` (``quick``: :data:`QUICK_SEEDS` seeds,
    :data:`QUICK_EPISODES` episodes and a time-out of :data:`QUICK_MAX_STEPS` steps each)."""
    from .. import checks

    preset = checks.choice("preset", preset, Preset)
    plan = [exp for entry in CATALOGUE.values() for exp in entry.build(preset)]
    if quick:
        quick_fields = dict(seeds=QUICK_SEEDS, episodes=QUICK_EPISODES, max_steps=QUICK_MAX_STEPS)
        plan = [dataclasses.replace(e, **quick_fields) for e in plan]
    return plan


def draw_figures(store: ResultsStore, out: Path) -> dict[str, list[Path]]:
    """Every figure the store supports, in ``out``, with a picture of each maze the store's experiments use."""
    from ..envs.maze import MAZE_NAMES, load_maze
    from .figures import draw_all

    mazes = {}
    for name in store.experiments():
        config = store.experiment_config(name) or {}
        if config.get("env") in MAZE_NAMES and config["env"] not in mazes:
            mazes[config["env"]] = (load_maze(config["env"]), config.get("goal"))
    return draw_all(store, out, mazes=mazes)


def reproduce(
    out: str | Path,
    *,
    preset: Preset | str = Preset.PAPER,
    quick: bool = False,
    backend: Backend | str = Backend.PROCESS,
    workers: int | None = None,
    address: str | None = None,
    progress: bool | Progress | None = None,
    on_experiment: Callable[[Experiment, Outcome, int], None] | None = None,
    beside: Sequence[ResultsStore] = (),
) -> Path:
    """Run every experiment not yet finished in ``out/results.sqlite``, measure the planners' complexity, draw
    the figures into ``out/figures`` and write ``out/report.md``; return the report's path.

    Args:
        on_experiment: called before each experiment runs with it, the runs already stored and the runs to make.
        progress: True: the progress bar with the time left; a ``Progress``: its callbacks (see ``run_experiments``).
        beside: other stores (the other preset's reproduction) whose claims the report sets beside this one's.
    """
    from .complexity import measure_complexity
    from .report import write_report

    out = Path(out)
    store = ResultsStore(out)
    run_experiments(
        reproduction_plan(preset, quick=quick),
        store,
        backend=backend,
        workers=workers,
        address=address,
        progress=progress,
        on_plan=on_experiment,
    )
    if not store.timings(COMPLEXITY):
        measure_complexity(store, COMPLEXITY, quick=quick)
    figures = draw_figures(store, out / "figures")
    kind = "quick reproduction" if quick else "reproduction"
    title = f"On efficient computation in active inference: {kind}, {Preset(preset).value} preset"
    return write_report(store, out / "report.md", figures, title=title, beside=beside)
