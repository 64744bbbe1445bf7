"""The complexity measurement (``paper/complexity``, the paper's fig. c_complexity): wall time of one planning
decision of each planner against the horizon ``T``, and of DPEFE against ``card(S)``, stored in the results store's
``timings`` table.

Against ``T``: DPEFE, CAIF and SI (pruned) on the stochastic 11x11 maze (50 states, the paper's ``A`` and a
learned-shape ``B``), from a point belief; a planner is no longer timed once one decision takes longer than a
limit, or when it refuses the problem as too large (stored as ``None``). Against ``card(S)``: DPEFE with ``T = 80``
on the three mazes and open grids up to 301x301 (90,601 states), true sparse ``B``, ``A`` fully observed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import IntractableError
from ..timing import wall_seconds
from .store import ResultsStore

__all__ = ["measure_complexity", "HORIZONS", "STATE_HORIZON"]

#: Horizons timed for every planner (DPEFE also at the longer ones).
HORIZONS = (1, 2, 3, 4, 5, 6, 7, 8)
_DPEFE_HORIZONS = (10, 20, 40, 80)
#: The horizon of the measurement against ``card(S)``.
STATE_HORIZON = 80


def _time(fn: Callable[[], object], repeats: int) -> float:
    return float(np.median(wall_seconds(fn, repeats)))


def _against_horizon(limit: float) -> list[tuple[str, str, int, float | None]]:
    from ..envs.grid import paper_task
    from ..planning.classical import caif_efe
    from ..planning.dp import dp_efe
    from ..planning.sophisticated import si_efe

    task = paper_task("maze-11x11", stochastic=True)
    S = task.num_states
    A = task.likelihood()
    B = 3.0 * task.transition_matrix() + 1.0 / S
    B /= B.sum(axis=0)
    C = np.zeros(S)
    C[task.goal] = 1.0
    qs = np.eye(S)[0]
    planners = {
        "DPEFE": lambda T: dp_efe(A, B, C, T),
        "CAIF": lambda T: caif_efe(A, B, C, qs, T),
        "SI": lambda T: si_efe(A, B, C, qs, T, prune=True),
    }
    rows: list[tuple[str, str, int, float | None]] = []
    for name, plan in planners.items():
        horizons = HORIZONS + (_DPEFE_HORIZONS if name == "DPEFE" else ())
        slow = False
        for T in horizons:
            seconds = None
            if not slow:
                try:
                    seconds = _time(lambda plan=plan, T=T: plan(T), 3 if T < 5 else 1)
                except IntractableError:
                    slow = True
                slow = slow or (seconds is not None and seconds > limit)
            rows.append((name, "horizon", T, seconds))
    return rows


def _against_states(largest_side: int) -> list[tuple[str, str, int, float | None]]:
    from ..envs.grid import GridTask, paper_task
    from ..envs.maze import MAZE_NAMES, Maze
    from ..model import FullyObserved
    from ..planning.dp import dp_efe

    tasks = [paper_task(name, stochastic=True) for name in MAZE_NAMES]
    for side in (7, 15, 31, 63, 127, 201, 301):
        if side <= largest_side:
            grid = Maze(np.zeros((side, side), dtype=bool), name=f"open-{side}x{side}")
            tasks.append(GridTask(grid, 0, stochastic=True, step_penalty=-1e-3, max_steps=10**6))
    rows: list[tuple[str, str, int, float | None]] = []
    for task in sorted(tasks, key=lambda t: t.num_states):
        S = task.num_states
        slices = task.transition_slices()
        C = np.zeros(S)
        C[task.goal] = 1.0
        repeats = 1 if S > 20000 else 3 if S > 1000 else 9  # a plan of the small ones takes a millisecond or two
        seconds = _time(lambda S=S, sl=slices, C=C: dp_efe(FullyObserved(S), sl, C, STATE_HORIZON), repeats)
        rows.append(("DPEFE", "states", S, seconds))
    return rows


def measure_complexity(store: ResultsStore, name: str, *, quick: bool = False) -> list[tuple]:
    """Measure the planners (see the module docstring) and store the timings under experiment ``name``.

    Args:
        quick: a 0.5 s limit per decision against ``T`` (else 5 s) and open grids up to 127x127 (else 301x301).
    Returns:
        The rows stored, ``(planner, axis, x, seconds or None)``.
    """
    rows = _against_horizon(0.5 if quick else 5.0) + _against_states(127 if quick else 301)
    store.register_experiment(name, {"kind": "complexity"})
    store.write_timings(name, rows)
    return rows
