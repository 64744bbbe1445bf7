"""Planning: one DPEFE re-plan with a learned model (one run, and 100 runs in one call), DPEFE against a loop
transcription of its recursion (what the published code does) and against a bare numpy loop of the same dense
products, DPEFE against classical and sophisticated inference at equal horizons, and DPEFE against the horizon
(1 to 80) and the number of states (50 to 90,601).
"""

from __future__ import annotations

import tracemalloc

import numpy as np

from dpefe import FullyObserved, GridTask, IntractableError, Maze, caif_efe, dp_efe, paper_task, si_efe
from dpefe._src.maths import entropy, log_stable
from dpefe._src.planning.dp import TablePlanner
from dpefe._src.planning.inputs import shared_likelihood

from .common import ratio, scaled, seconds, table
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
    planner = stepper.timer.inner
    G = np.empty((100, T, task.num_actions, task.num_states))
    repeats = 3 if quick else 7

    def plan(rows):
        return lambda: planner.plan(rows, agent.log_C[rows], T, 1.0, True, G)

    one = scaled(seconds(plan(np.array([0])), repeats), 1e3)
    batch = scaled(seconds(plan(np.arange(100)), max(2, repeats // 2)), 1e3 / 100)
    S = task.num_states
    B0 = agent.B[0]
    A = task.likelihood()
    C = agent.C[0]
    dense = scaled(seconds(lambda: dp_efe(A, B0, C, T, exploit_structure=False), max(2, repeats // 2)), 1e3)
    naive_T = 2
    naive = scaled(seconds(lambda: loop_transcription(A, B0, C, naive_T), 1, warmup=0), 1e3 * T / naive_T)
    late, log_c = [], agent.log_C[:1]
    for slots in (13, 25):
        late_planner = TablePlanner(late_learning_table(task, slots, np.random.default_rng(0)), shared_likelihood(A, S))
        late_plan = late_planner.plan
        late.append(scaled(seconds(lambda p=late_plan: p(np.array([0]), log_c, T, 1.0, True, G), repeats), 1e3))
    rows = [
        ["table, 1 run", one.text("{:.2f}"), "1.00x"],
        *[
            [f"table, 1 run, {k} counts per column (late in learning)", m.text("{:.2f}"), ratio(m.median, one.median)]
            for k, m in zip((13, 25), late, strict=True)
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
        f"after {agent.total_steps[0]:,} steps of learning; ms per run"
    )
    return [table(title, ["plan", "ms", "vs table, 1 run"], rows)]


def _ms(m) -> str:
    """A measure of seconds as milliseconds, ``median [min-max]``."""
    return scaled(m, 1e3).text("{:,.2f}")


def dense_against_bare_loop(quick: bool) -> list[str]:
    task = paper_task("maze-31x31")
    B, S, T = learned_shape(task), task.num_states, 80
    C = goal_preference(S, task.goal)
    repeats = 3 if quick else 7
    ours = seconds(lambda: dp_efe(np.eye(S), B, C, T, exploit_structure=False), repeats)
    bare = seconds(lambda: bare_dense_loop(B, log_stable(C), T), repeats)
    structured = seconds(lambda: dp_efe(np.eye(S), B, C, T), repeats)
    rows = [
        ["bare numpy loop of the same products", _ms(bare), "1.00x"],
        ["dp_efe, dense (exploit_structure=False)", _ms(ours), ratio(ours.median, bare.median)],
        ["dp_efe, default (structure found)", _ms(structured), ratio(structured.median, bare.median)],
    ]
    title = f"dp_efe on dense arrays ({S} states, learned-shape B, A = I, T = {T}) against a bare numpy loop; ms"
    return [table(title, ["plan", "ms", "vs bare loop"], rows)]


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
