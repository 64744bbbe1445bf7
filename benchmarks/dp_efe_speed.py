"""Wall time of one DPEFE plan (``dp_efe``) on the paper's 31x31 maze: dense, sparse, naive loop, batched.

The model is the deterministic 31x31 maze's (470 free cells, 4 actions; ``dpefe.envs.paper_task("maze-31x31")``),
planned with the paper's horizon ``T = 80``, ``A = I`` and ``C`` one-hot at the goal (free cell 369):

1. a dense ``B`` shaped like a learned one: the Dirichlet mean of the true ``B`` counts plus a flat prior of ``1/S``
   (every entry nonzero), once with the default ``exploit_structure=True`` and once with dense multiplication only;
2. the true ``B`` as a list of 4 scipy sparse slices (with a sparse and with a dense ``A = I``);
3. a naive transcription of the recursion (Python loops over ``k``, ``u``, ``s``; NumPy vectors over ``s'`` and
   ``o``, the one-step term recomputed at every ``k`` as Algorithm 2 reads), timed at a small horizon and
   extrapolated linearly in ``T`` to 80 (labelled "extrapolated");
4. a batch of ``N = 8`` runs with different learned-shape ``B`` in one call against 8 separate calls.

Every figure is the median of repeats measured in this run on this machine; nothing is asserted. The published
code's ~160 s per plan (case 1's setting) is a reported figure, not measured here.

    python benchmarks/dp_efe_speed.py [--repeats 5] [--horizon 80] [--naive-horizon 2] [--batch 8]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np
import scipy
import scipy.sparse as sp
from dpefe.maths import dirichlet_mean, entropy, log_stable, softmax
from dpefe.planning.dp import dp_efe

from dpefe.envs import paper_task

#: Seconds per plan of the published code for the 31x31 maze at T = 80, as reported (not measured here).
REPORTED_SECONDS = 160.0


def machine() -> list[str]:
    """Lines describing the machine, Python and NumPy's BLAS."""
    lines = [
        f"platform : {platform.platform()}",
        f"processor: {platform.processor() or platform.machine()}",
        f"cpus     : {os.cpu_count()}",
        f"python   : {platform.python_version()}",
        f"numpy    : {np.__version__}   scipy: {scipy.__version__}",
    ]
    try:
        config = np.show_config(mode="dicts")
        blas = config["Build Dependencies"]["blas"]
        lines.append(f"blas     : {blas.get('name', '?')} {blas.get('version', '')}".rstrip())
    except Exception:  # older numpy: no mode="dicts"
        lines.append("blas     : (not reported by numpy.show_config)")
    threads = {k: v for k, v in os.environ.items() if k.endswith("_NUM_THREADS")}
    if threads:
        lines.append(f"threads  : {threads}")
    return lines


def median_seconds(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    """Median wall time of ``repeats`` calls of ``fn`` (after one warm-up call) and the last result."""
    result = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def naive_dp_efe(A: np.ndarray, B: np.ndarray, C: np.ndarray, horizon: int, gamma: float = 1.0) -> np.ndarray:
    """SPEC §2's recursion with Python loops over k, u and s (NumPy only along s' and o)."""
    O, S = A.shape
    U = B.shape[-1]
    log_c = log_stable(C)
    h = entropy(A, axis=0)
    G = np.zeros((horizon, U, S))
    value = None
    for k in range(horizon - 1, -1, -1):
        if k < horizon - 1:
            value = np.zeros(S)
            for sn in range(S):
                q = softmax(-gamma * G[k + 1, :, sn])
                value[sn] = q @ G[k + 1, :, sn]
        for u in range(U):
            for s in range(S):
                b = B[:, s, u]
                qo = A @ b
                pos = qo > 0
                risk = np.sum(qo[pos] * (np.log(qo[pos]) - log_c[pos]))
                G[k, u, s] = risk + b @ h + (0.0 if value is None else b @ value)
    return G


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per case (median reported)")
    parser.add_argument("--naive-repeats", type=int, default=3, help="timed calls of the naive loop")
    parser.add_argument("--horizon", type=int, default=80, help="planning horizon T")
    parser.add_argument("--naive-horizon", type=int, default=2, help="horizon at which the naive loop is timed")
    parser.add_argument("--batch", type=int, default=8, help="N runs for the batched case")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if min(args.repeats, args.naive_repeats, args.horizon, args.naive_horizon, args.batch) < 1:
        parser.error("--repeats, --naive-repeats, --horizon, --naive-horizon and --batch must be >= 1")

    task = paper_task("maze-31x31")
    B_true = task.transition_matrix()
    S, U = B_true.shape[0], B_true.shape[-1]
    T = args.horizon
    A = np.eye(S)
    C = np.zeros(S)
    C[task.goal] = 1.0
    B_learned = dirichlet_mean(B_true + 1.0 / S, axis=0)
    slices = [sp.csr_array(B_true[:, :, u]) for u in range(U)]
    A_sparse = sp.identity(S, format="csr")

    rng = np.random.default_rng(args.seed)
    # N learned-shape models that differ: each (s, u) column seen a random number of times (0..5)
    visits = rng.integers(0, 6, size=(args.batch, 1, S, U))
    B_rows = dirichlet_mean(B_true[None] * visits + 1.0 / S, axis=1)

    print("dpefe: dp_efe wall time on the 31x31 maze")
    for line in machine():
        print("  " + line)
    print(f"  model    : S = {S} states, U = {U} actions, horizon T = {T}, A = I, C one-hot at goal {task.goal}")
    print(f"  repeats  : median of {args.repeats} (naive loop: {args.naive_repeats}) after one warm-up call")
    print()

    r = args.repeats
    rows: list[tuple[str, float, str]] = []
    t1, G1 = median_seconds(lambda: dp_efe(A, B_learned, C, T), r)
    rows.append(("(1) dense learned-shape B, exploit_structure=True (default)", t1, "measured"))
    t1d, G1d = median_seconds(lambda: dp_efe(A, B_learned, C, T, exploit_structure=False), r)
    rows.append(("(1') dense learned-shape B, exploit_structure=False", t1d, "measured"))
    t2, G2 = median_seconds(lambda: dp_efe(A_sparse, slices, C, T), r)
    rows.append(("(2) true B as 4 scipy.sparse slices, sparse A = I", t2, "measured"))
    t2d, G2d = median_seconds(lambda: dp_efe(A, slices, C, T), r)
    rows.append(("(2') true B as 4 scipy.sparse slices, dense A = I", t2d, "measured"))

    Tn = min(args.naive_horizon, T)
    tn, Gn = median_seconds(lambda: naive_dp_efe(A, B_learned, C, Tn), args.naive_repeats)
    rows.append((f"(3) naive loop, dense learned-shape B, T = {Tn}", tn, "measured"))
    t3 = tn * T / Tn
    rows.append((f"(3) naive loop, dense learned-shape B, T = {T}", t3, f"extrapolated x{T / Tn:g} from T = {Tn}"))

    N = args.batch
    t4b, G4 = median_seconds(lambda: dp_efe(A, B_rows, C, T), r)
    rows.append((f"(4) batch of N = {N} learned-shape B in one call", t4b, "measured"))
    t4s, G4s = median_seconds(lambda: [dp_efe(A, B_rows[n], C, T) for n in range(N)], r)
    rows.append((f"(4) the same N = {N} as separate calls", t4s, "measured"))
    t4bd, _ = median_seconds(lambda: dp_efe(A, B_rows, C, T, exploit_structure=False), r)
    rows.append((f"(4') batch of N = {N}, exploit_structure=False", t4bd, "measured"))
    t4sd, _ = median_seconds(lambda: [dp_efe(A, B_rows[n], C, T, exploit_structure=False) for n in range(N)], r)
    rows.append((f"(4') the same N = {N} as separate calls, exploit_structure=False", t4sd, "measured"))
    rows.append(("published code, case (1) setting", REPORTED_SECONDS, "reported, not measured here"))

    width = max(len(name) for name, _, _ in rows)
    print(f"{'case':<{width}}  {'seconds':>10}  {'vs (1)':>10}  note")
    for name, seconds, note in rows:
        print(f"{name:<{width}}  {seconds:>10.4g}  {seconds / t1:>9.3g}x  {note}")
    print()
    print("ratios")
    print(f"  dense multiply / structured (1') / (1)        : {t1d / t1:10.3g}")
    print(f"  dense learned B / sparse true B (1) / (2)     : {t1 / t2:10.3g}")
    print(f"  naive loop (extrapolated) / (1)   (3) / (1)   : {t3 / t1:10.3g}")
    print(f"  {N} separate calls / one batched call (4)      : {t4s / t4b:10.3g}")
    print(f"  {N} separate / batched, exploit_structure=False: {t4sd / t4bd:10.3g}")
    ratio = REPORTED_SECONDS / t1
    print(f"  reported published code / (1)                 : {ratio:10.3g}   (160 s reported, not measured here)")
    print()
    # the cases compute the same thing: say how closely they agree
    print("agreement (max |G difference|)")
    print(f"  (1) vs (1')                 : {np.max(np.abs(G1 - G1d)):.3g}")
    print(f"  (2) vs (2')                 : {np.max(np.abs(G2 - G2d)):.3g}")
    print(f"  (3) T = {Tn} vs dp_efe T = {Tn}    : {np.max(np.abs(Gn - dp_efe(A, B_learned, C, Tn))):.3g}")
    print(f"  (4) batched vs separate     : {max(np.max(np.abs(G4[n] - G4s[n])) for n in range(N)):.3g}")


if __name__ == "__main__":
    main()
