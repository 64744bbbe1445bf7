"""Wall time of one planning decision against the horizon: CAIF, SI (pruned and not) and DPEFE.

The model is the paper's deterministic 11x11 maze (fig:c_complexity, Table tab:egcompcomplex): ``A = I``, ``C``
one-hot at the goal (free cell 37), and either the true ``B`` (``--model true``: every action has one outcome, so
the SI tree branches only over actions) or a learned-shape ``B`` (``--model learned``: every outcome possible, as
for an agent that learns ``B`` from a flat prior; SI then branches over observations too). Each
planner makes one decision from a fixed start belief (a point belief on ``--start``), repeated a few times;
the table reports the median seconds per decision and the ratio to DPEFE at the same horizon. A planner that
took more than ``--max-seconds`` at one horizon is skipped at the larger ones; one that refuses
(``IntractableError``: the enumeration or tree would not fit in memory) is marked refused from then on. Times
are measurements on this machine only; nothing is asserted.

    python benchmarks/planning_vs_horizon.py [--model true|learned] [--max-seconds 60] [--horizons 1-8]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial

import numpy as np
from dpefe.errors import IntractableError
from dpefe.maths import dirichlet_mean
from dpefe.planning.classical import caif_efe
from dpefe.planning.dp import dp_efe, efe_at_belief
from dpefe.planning.sophisticated import si_efe

from dpefe.envs import paper_task


def maze_model(learned: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(A, B, C, goal)`` of the deterministic 11x11 maze: ``A = I``, ``C`` one-hot at the goal, and ``B`` the true
    (0/1) transitions or, with ``learned``, a learned-shape ``B``: the Dirichlet mean of 3 counts per true move plus
    a flat prior of ``1/S`` per entry, so every next state is possible and every observation is a branch."""
    task = paper_task("maze-11x11")
    S = task.num_states
    B = task.transition_matrix()
    if learned:
        B = dirichlet_mean(3 * B + 1 / S, axis=0)
    C = np.zeros(S)
    C[task.goal] = 1.0
    return np.eye(S), B, C, task.goal


def parse_horizons(text: str) -> list[int]:
    """``"1-8"`` or ``"1,2,4"`` (or a mix, ``"1-4,6"``) as a sorted list of horizons >= 1."""
    out: set[int] = set()
    try:
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            out.update(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected horizons like 1-8 or 1,2,4, got {text!r}") from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"horizons must be >= 1, got {text!r}")
    return sorted(out)


def time_it(fn: Callable[[], object], repeats: int, budget: float) -> float:
    """Median seconds of up to ``repeats`` calls of ``fn``; stops repeating once ``budget`` s are spent."""
    times: list[float] = []
    spent = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        times.append(dt)
        spent += dt
        if spent > budget:
            break
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--max-seconds",
        type=float,
        default=60.0,
        help="skip a planner at larger horizons once one decision took longer than this (default 60)",
    )
    parser.add_argument(
        "--horizons",
        type=parse_horizons,
        default=parse_horizons("1-8"),
        help="horizons to time, e.g. 1-8 or 1,2,4 (default 1-8)",
    )
    parser.add_argument("--repeats", type=int, default=5, help="decisions timed per cell (median; default 5)")
    parser.add_argument("--start", type=int, default=0, help="free cell of the start belief (default 0)")
    parser.add_argument(
        "--model",
        choices=("true", "learned"),
        default="true",
        help="the maze's true B (one outcome per move) or a learned-shape B (every outcome possible)",
    )
    args = parser.parse_args(argv)

    A, B, C, GOAL = maze_model(args.model == "learned")
    S, U = B.shape[0], B.shape[2]
    if not 0 <= args.start < S or args.start == GOAL:
        parser.error(f"--start must be a free cell in 0..{S - 1} other than the goal {GOAL}")
    qs = np.eye(S)[args.start]

    planners: dict[str, Callable[[int], object]] = {
        "CAIF": lambda T: caif_efe(A, B, C, qs, T),
        "SI (pruned)": lambda T: si_efe(A, B, C, qs, T, prune=True),
        "SI (no pruning)": lambda T: si_efe(A, B, C, qs, T, prune=False),
        "DPEFE": lambda T: efe_at_belief(dp_efe(A, B, C, T), qs, 0),
    }

    print(
        f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}"
    )
    print(
        f"model: deterministic 11x11 maze, {args.model} B, S = {S} states, U = {U} actions, A = I, "
        f"C one-hot at cell {GOAL}, "
        f"start cell {args.start}"
    )
    print(
        f"median of up to {args.repeats} decisions; planners slower than {args.max_seconds:g} s are skipped "
        "at larger horizons\n"
    )

    names = list(planners)
    header = f"{'T':>3} " + "".join(f"| {n + ' s':>17} {'x DPEFE':>9} " for n in names if n != "DPEFE")
    header += f"| {'DPEFE s':>11}"
    print(header)
    print("-" * len(header))
    sys.stdout.flush()

    stopped: dict[str, str] = {}
    for T in args.horizons:
        seconds: dict[str, float] = {}
        notes: dict[str, str] = {}
        for name in names:
            if name in stopped:
                notes[name] = stopped[name]
                continue
            try:
                seconds[name] = time_it(partial(planners[name], T), args.repeats, args.max_seconds)
            except (IntractableError, MemoryError):
                notes[name] = stopped[name] = "refused"
                continue
            if seconds[name] > args.max_seconds:
                stopped[name] = f"skipped (> {args.max_seconds:g} s)"
        dp = seconds.get("DPEFE")
        row = f"{T:>3} "
        for name in names:
            if name == "DPEFE":
                continue
            if name in seconds:
                ratio = f"{seconds[name] / dp:,.1f}" if dp else "-"
                row += f"| {seconds[name]:>17.3e} {ratio:>9} "
            else:
                row += f"| {notes[name]:>27} "
        row += f"| {dp:>11.3e}" if dp is not None else f"| {notes['DPEFE']:>11}"
        print(row)
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
