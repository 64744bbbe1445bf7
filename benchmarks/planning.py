"""Planning: one DPEFE re-plan with a learned model (one run, and 100 runs in one call), DPEFE against a loop
transcription of its recursion (what the published code does) and against a bare numpy loop of the same dense
products, DPEFE against classical and sophisticated inference at equal horizons, and DPEFE against the horizon
(1 to 80) and the number of states (50 to 90,601).
"""

from __future__ import annotations

import time
import tracemalloc
from collections.abc import Callable

import numba
import numpy as np

from dpefe import FullyObserved, GridTask, IntractableError, Maze, caif_efe, dp_efe, paper_task, si_efe
from dpefe._src.maths import entropy, log_stable
from dpefe._src.planning.dp import TablePlanner
from dpefe._src.planning.inputs import shared_likelihood
from dpefe._src.timing import wall_seconds

from .common import Measure, ratio, scaled, seconds, table
from .stepping import Stepper


def goal_preference(S: int, goal: int) -> np.ndarray:
    C = np.zeros(S)
    C[goal] = 1.0
    return C


def learned_shape(task, counts: float = 3.0) -> np.ndarray:
    """A dense ``B`` shaped like a learned one: the mean of ``counts`` per true move plus a flat ``1/S``."""
    S = task.num_states
    b = counts * task.transition_matrix() + 1.0 / S
    return b / b.sum(axis=0)


def loop_transcription(A, B, C, T, gamma=1.0) -> np.ndarray:
    """DPEFE as the published code computes it: Python loops over decisions, actions and states."""
    S, U = B.shape[1], B.shape[2]
    lc, h = log_stable(C), entropy(A, axis=0)
    G = np.zeros((T, U, S))
    for k in range(T - 1, -1, -1):
        V = None
        if k < T - 1:
            w = np.exp(-gamma * (G[k + 1] - G[k + 1].min(axis=0)))
            V = np.sum(w * G[k + 1], axis=0) / w.sum(axis=0)
        for u in range(U):
            for s in range(S):
                col = B[:, s, u]
                qo = A @ col
                g = np.sum(qo[qo > 0] * np.log(qo[qo > 0])) - qo @ lc + col @ h
                G[k, u, s] = g if V is None else g + col @ V
    return G


def bare_dense_loop(B, log_c, T, gamma=1.0) -> np.ndarray:
    """The dense products of DPEFE with ``A = I`` written as a bare numpy loop (no checks, no dispatch)."""
    step = np.ascontiguousarray(np.moveaxis(B, -1, 0).swapaxes(-1, -2))  # [U, S, S']
    Bt = np.moveaxis(B, -1, 0)  # [U, S', S]
    with np.errstate(divide="ignore", invalid="ignore"):
        imm = np.sum(np.where(Bt > 0, Bt * np.log(Bt), 0.0) - Bt * log_c[None, :, None], axis=1)
    G = np.empty((T,) + imm.shape)
    G[T - 1] = imm
    for k in range(T - 2, -1, -1):
        g = G[k + 1]
        w = np.exp(-gamma * (g - g.min(axis=0)))
        G[k] = imm + step @ (np.sum(w * g, axis=0) / w.sum(axis=0))
    return G


def late_learning_table(task, slots: int, rng: np.random.Generator):
    """A learned table as DPEFE holds one late in learning: a flat background plus ``slots`` counts per column, on
    the ``slots`` states a three-step random walk from ``s`` is likeliest to reach (in a POMDP the counts spread
    over the states the beliefs cover)."""
    from dpefe._src.tables import ColumnTable

    S, U = task.num_states, task.num_actions
    B = task.transition_matrix()
    walk = B.mean(axis=2)
    reach = walk @ walk @ walk  # [S', S]
    counts = np.full((1, S, S, U), 1e-3)
    for u in range(U):
        near = np.argsort(-(reach + B[:, :, u]), axis=0, kind="stable")[:slots]  # [slots, S]
        counts[0, near, np.arange(S), u] += rng.random(near.shape) * 20.0
    table = ColumnTable.from_dense(counts / counts.sum(axis=1, keepdims=True), background=True)
    return table


def replan(quick: bool) -> list[str]:
    task = paper_task("maze-31x31", stochastic=True)
    stepper = Stepper(task, "dpefe", 100)
    stepper.advance(300 if quick else 1500)
    agent, T = stepper.agent, 80
    lik = stepper.timer.inner.likelihood
    planner = TablePlanner(agent.engine.model, lik, dirichlet=True)  # no memo: every column computed
    G = np.empty((100, T, task.num_actions, task.num_states))
    repeats = 3 if quick else 7

    def plan(rows):
        return lambda: planner.plan(rows, agent.log_C[rows], T, 1.0, True, G)

    learned = int(agent.total_steps[0])  # the later rows of 80 steps each learn on from here
    batch = scaled(seconds(plan(np.arange(100)), max(2, repeats // 2)), 1e3 / 100)
    S = task.num_states
    B0 = agent.B[0]
    A = task.likelihood()
    C = agent.C[0]
    dense = scaled(seconds(lambda: dp_efe(A, B0, C, T, exploit_structure=False), max(2, repeats // 2)), 1e3)
    naive_T = 2
    naive = scaled(seconds(lambda: loop_transcription(A, B0, C, naive_T), 1, warmup=0), 1e3 * T / naive_T)
    late, log_c = [], agent.log_C[:1]
    threads = numba.get_num_threads()
    numba.set_num_threads(1)  # one run's plan on one thread, as the runner's workers make it
    try:
        one = scaled(seconds(plan(np.array([0])), repeats), 1e3)
        cold, recalled = _after_learning(stepper, lik, T, G, repeats)
        for slots in (13, 25):
            late_table = late_learning_table(task, slots, np.random.default_rng(0))
            late_plan = TablePlanner(late_table, shared_likelihood(A, S)).plan
            late.append(scaled(seconds(lambda p=late_plan: p(np.array([0]), log_c, T, 1.0, True, G), repeats), 1e3))
        late_memo = _late_with_memo(task, shared_likelihood(A, S), log_c, T, G, repeats)
    finally:
        numba.set_num_threads(threads)
    rows = [
        ["table, 1 run", one.text("{:.2f}"), "1.00x"],
        ["table, 1 run, 80 steps after its last plan", cold.text("{:.2f}"), ratio(cold.median, one.median)],
        [
            "table, 1 run, 80 steps after its last plan, memo",
            recalled.text("{:.2f}"),
            ratio(recalled.median, one.median),
        ],
        *[
            [f"table, 1 run, {k} counts per column (late in learning)", m.text("{:.2f}"), ratio(m.median, one.median)]
            for k, m in zip((13, 25), late, strict=True)
        ],
        [
            f"table, 1 run, 13 counts per column, {LATE_CHANGED:.1%} of its columns changed since its last plan, memo",
            late_memo.text("{:.2f}"),
            ratio(late_memo.median, one.median),
        ],
        ["table, 100 runs in one call (per run)", batch.text("{:.2f}"), ratio(batch.median, one.median)],
        ["dense products (exploit_structure=False)", dense.text("{:.1f}"), ratio(dense.median, one.median)],
        [
            f"loop transcription (extrapolated from T = {naive_T})",
            naive.text("{:,.0f}"),
            ratio(naive.median, one.median),
        ],
    ]
    title = (
        f"one DPEFE re-plan with a learned model, 31x31 stochastic maze ({S} states, paper A), T = {T}, "
        f"after {learned:,} steps of learning; ms per run; one run's plans on one thread (as the "
        "runner's workers make them), 100 runs' on all"
    )
    return [table(title, ["plan", "ms", "vs table, 1 run"], rows)]


#: The share of a run's columns that changed between two of its plans, measured on the 31x31 POMDP (2 runs of
#: DPEFE, 2,257 plans over 4 episodes: median 3.6%, 99th percentile 5.8%).
LATE_CHANGED = 0.036


def _late_with_memo(task, likelihood, log_c: np.ndarray, T: int, G: np.ndarray, repeats: int) -> Measure:
    """ms of a plan with a memo on a late-in-learning table (13 counts per column) of which :data:`LATE_CHANGED`
    of the columns, drawn at random, gained a count since the last plan."""
    rng = np.random.default_rng(1)
    table = late_learning_table(task, 13, np.random.default_rng(0))
    planner = TablePlanner(table, likelihood, dirichlet=True, memo=True)
    row = np.array([0])
    planner.plan(row, log_c, T, 1.0, True, G)
    columns = table.fill[0].size
    times = []
    for _ in range(repeats):
        for c in rng.choice(columns, size=round(LATE_CHANGED * columns), replace=False):
            s, u = np.unravel_index(c, table.fill[0].shape)
            table.val[0, s, u, 0] += 0.5
            table.total[0, s, u] += 0.5
        times.append(wall_seconds(lambda: planner.plan(row, log_c, T, 1.0, True, G), 1, warmup=0)[0])
    return scaled(Measure(tuple(times)), 1e3)


def _after_learning(stepper: Stepper, likelihood, T: int, G: np.ndarray, repeats: int) -> tuple[Measure, Measure]:
    """ms of a plan of run 0 made 80 steps of learning after the last, as agents plan: ``(without a memo, with
    one)``. With the memo only the columns the run's beliefs visited since are computed. Each plan follows 80
    steps of the 100 runs, so both start with the table out of the cache."""
    agent = stepper.agent
    planners = [TablePlanner(agent.engine.model, likelihood, dirichlet=True, memo=memo) for memo in (False, True)]
    row = np.array([0])
    times: tuple[list[float], list[float]] = ([], [])
    for planner, out in zip(planners, times, strict=True):
        planner.plan(row, agent.log_C[row], T, 1.0, True, G)
        for _ in range(repeats):
            stepper.advance(80)
            out.append(wall_seconds(lambda p=planner: p.plan(row, agent.log_C[row], T, 1.0, True, G), 1, warmup=0)[0])
    return scaled(Measure(tuple(times[0])), 1e3), scaled(Measure(tuple(times[1])), 1e3)


def _ms(m) -> str:
    """A measure of seconds as milliseconds, ``median [min-max]``."""
    return scaled(m, 1e3).text("{:,.2f}")


def dense_against_bare_loop(quick: bool) -> list[str]:
    """dp_efe on dense arrays against :func:`bare_dense_loop`, numba and BLAS on one thread each (threadpoolctl),
    the two taken in turn: a dense random ``B`` and the learned-shape one (whose structure dp_efe can find)."""
    from threadpoolctl import threadpool_limits

    import dpefe

    task = paper_task("maze-31x31")
    S, T = task.num_states, 80
    C = goal_preference(S, task.goal)
    rng = np.random.default_rng(0)
    random_B = rng.random((S, S, task.num_actions))
    random_B /= random_B.sum(axis=0, keepdims=True)
    repeats = 5 if quick else 15
    rows = []
    dpefe.set_threads(1)
    try:
        with threadpool_limits(1, user_api="blas"):
            for name, B in (("dense random B", random_B), ("learned-shape B", learned_shape(task))):
                plans = {
                    "bare numpy loop of the same products": lambda B=B: bare_dense_loop(B, log_stable(C), T),
                    "dp_efe, dense (exploit_structure=False)": lambda B=B: dp_efe(
                        np.eye(S), B, C, T, exploit_structure=False
                    ),
                    "dp_efe, default (structure found)": lambda B=B: dp_efe(np.eye(S), B, C, T),
                }
                times = alternated(plans, repeats)
                bare = times["bare numpy loop of the same products"]
                rows += [[name, plan, _ms(m), ratio(m.median, bare.median)] for plan, m in times.items()]
    finally:
        dpefe.set_threads(None)
    title = f"dp_efe on dense arrays ({S} states, A = I, T = {T}), one thread for numba and BLAS; ms"
    return [table(title, ["B", "plan", "ms", "vs bare loop"], rows)]


def alternated(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, Measure]:
    """Wall seconds of each of ``fns``, the calls taken in turn ``repeats`` times after one untimed round."""
    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: Measure(tuple(t)) for name, t in times.items()}


def against_horizon(quick: bool) -> list[str]:
    """One decision of CAIF, SI (pruned, unpruned) and DPEFE on the 11x11 maze, T = 1..8; DPEFE up to T = 80."""
    task = paper_task("maze-11x11", stochastic=True)
    S = task.num_states
    A, B, C = task.likelihood(), learned_shape(task), goal_preference(S, task.goal)
    qs = np.eye(S)[0]
    limit = 1.0 if quick else 10.0
    horizons = list(range(1, 9))
    planners = {
        "DPEFE": lambda T: dp_efe(A, B, C, T),
        "CAIF": lambda T: caif_efe(A, B, C, qs, T),
        "SI pruned": lambda T: si_efe(A, B, C, qs, T, prune=True),
        "SI unpruned": lambda T: si_efe(A, B, C, qs, T, prune=False),
    }
    results: dict[str, dict[int, str]] = {name: {} for name in planners}
    medians: dict[str, dict[int, float]] = {name: {} for name in planners}
    for name, fn in planners.items():
        stopped = None
        for T in horizons:
            if stopped:
                results[name][T] = stopped
                continue
            try:
                m = seconds(lambda fn=fn, T=T: fn(T), 3 if T < 6 else 1)
            except IntractableError:
                stopped = results[name][T] = "refused"
                continue
            medians[name][T] = m.median
            results[name][T] = f"{m.median * 1e3:,.2f} ({ratio(m.median, medians['DPEFE'].get(T, np.nan))})"
            if m.median > limit:
                stopped = f"> {limit:g} s"
    rows = [[T] + [results[name][T] for name in planners] for T in horizons]
    title = (
        "one planning decision against the horizon, 11x11 stochastic maze (paper A, learned-shape B), "
        "ms (ratio to DPEFE at the same horizon)"
    )
    out = [table(title, ["T", *planners], rows)]
    big = paper_task("maze-31x31", stochastic=True)
    slices = big.transition_slices()
    Cb = goal_preference(big.num_states, big.goal)
    rows = []
    for T in (1, 2, 5, 10, 20, 40, 80):
        m = seconds(lambda T=T: dp_efe(FullyObserved(big.num_states), slices, Cb, T), 3)
        rows.append([T, _ms(m), f"{m.median / T * 1e6:,.1f}"])
    out.append(
        table(
            "DPEFE against the horizon, 31x31 stochastic maze (true sparse B, A = I)",
            ["T", "ms", "us per decision"],
            rows,
        )
    )
    return out


def against_states(quick: bool) -> list[str]:
    """DPEFE at T = 80 on open grids and the mazes, true sparse B (paper noise), A fully observed."""
    T = 80
    sides = (7, 31, 127, 301) if quick else (7, 15, 31, 63, 127, 201, 301)
    tasks = [("maze-11x11", paper_task("maze-11x11", stochastic=True))]
    tasks += [
        ("maze-21x21", paper_task("maze-21x21", stochastic=True)),
        ("maze-31x31", paper_task("maze-31x31", stochastic=True)),
    ]
    for side in sides:
        grid = Maze(np.zeros((side, side), dtype=bool), name=f"open-{side}x{side}")
        tasks.append((grid.name, GridTask(grid, 0, stochastic=True, step_penalty=-1e-3, max_steps=10**6)))
    tasks.sort(key=lambda nt: nt[1].num_states)
    rows = []
    for name, task in tasks:
        S = task.num_states
        slices = task.transition_slices()
        C = goal_preference(S, task.goal)
        repeats = 1 if S > 20000 else 3
        tracemalloc.start()
        m = seconds(lambda S=S, sl=slices, C=C: dp_efe(FullyObserved(S), sl, C, T), repeats, warmup=int(S <= 20000))
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        dense = "-"
        if S <= 500:
            B = task.transition_matrix()
            d = seconds(lambda B=B, C=C, S=S: dp_efe(np.eye(S), B, C, T, exploit_structure=False), 2)
            dense = f"{d.median * 1e3:,.1f} ({ratio(d.median, m.median)})"
        G_bytes = T * task.num_actions * S * 8
        rows.append([name, f"{S:,}", _ms(m), f"{peak / 2**20:,.0f}", f"{G_bytes / 2**20:,.0f}", dense])
    header = ["model", "states", "ms", "peak MiB (numpy)", "of which G", "dense products, ms (ratio)"]
    title = f"DPEFE against the number of states, T = {T}, true sparse B (paper noise), A fully observed"
    return [table(title, header, rows)]
