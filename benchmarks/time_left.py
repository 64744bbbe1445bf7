"""How well the progress bar's time left holds: one run's estimates, ours (each unit weighed by its expected
agent-steps and measured rate) and the former one (tqdm's, by episodes), against the true time left at 10 %, 50 %
and 90 % of the run.

    python benchmarks/time_left.py --quick                      # the experiments of dpefe reproduce --quick
    python benchmarks/time_left.py paper/stoch-31x31 --seeds 10
    python benchmarks/time_left.py --reproduce                  # the whole paper preset (~20 min on two cores)

Each run is made afresh in a temporary store (nothing resumed), on the process backend unless ``--backend``.
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Sample:
    """One moment of a run: seconds since it began, our estimate of the seconds left (None: estimating) and
    whether it was rough, the estimate by episodes, and the episodes done."""

    elapsed: float
    ours: float | None
    rough: bool
    by_episodes: float | None
    episodes: int


def follow(experiments, *, backend: str = "process", workers: int | None = None, every: float = 2.0, echo=print):
    """Run ``experiments`` into a new temporary store, taking a :class:`Sample` about every ``every`` seconds
    (each told to ``echo`` as a line); ``(samples, the run's seconds)``, on the estimate's clock (from the plan
    made to the last batch's end)."""
    from tqdm import tqdm

    from dpefe._src.experiments.backends import Progress
    from dpefe._src.experiments.orchestration import run_experiments
    from dpefe._src.experiments.store import ResultsStore

    samples: list[Sample] = []
    end = [0.0]
    old = tqdm(total=0, unit="ep", file=io.StringIO())  # the former bar: tqdm's own estimate, by episodes

    def sample(estimate) -> None:
        old.total, end[0] = estimate.total_episodes, estimate.elapsed
        if samples and estimate.elapsed - samples[-1].elapsed < every:
            return
        rate = old.format_dict["rate"] or (old.n / old.format_dict["elapsed"] if old.n else None)
        by_episodes = (old.total - old.n) / rate if rate else None
        samples.append(Sample(estimate.elapsed, estimate.seconds_left, estimate.rough, by_episodes, estimate.episodes))
        echo(f"{estimate.elapsed:8.1f} s  ours {_seconds(estimate.seconds_left)}{' (rough)' if estimate.rough else ''}"
             f"  by episodes {_seconds(by_episodes)}  {estimate.episodes}/{estimate.total_episodes} ep")  # fmt: skip

    with tempfile.TemporaryDirectory(prefix="dpefe-time-left-") as out:
        run_experiments(experiments, ResultsStore(out), backend=backend, workers=workers,
                        progress=Progress(episodes=old.update, estimate=sample))  # fmt: skip
    old.close()
    return samples, end[0]


def compare(samples: Sequence[Sample], total: float, points: Sequence[float] = (0.1, 0.5, 0.9)) -> list[str]:
    """A table: at each share of the run's ``total`` seconds, the last sample taken by then, the true time left,
    ours and the estimate by episodes (each with its error)."""
    lines = [f"run of {total:.1f} s", f"{'at':>4} {'elapsed':>9} {'true left':>10} {'ours':>18} {'by episodes':>18}"]
    for share in points:
        taken = [s for s in samples if s.elapsed <= share * total]
        if not taken:
            lines.append(f"{share:>4.0%} no sample yet")
            continue
        s = taken[-1]
        true = total - s.elapsed
        ours = f"{_seconds(s.ours)} {_error(s.ours, true)}" + ("*" if s.rough else " ")
        lines.append(f"{share:>4.0%} {s.elapsed:>8.1f}s {true:>9.1f}s {ours:>18} "
                     f"{_seconds(s.by_episodes) + ' ' + _error(s.by_episodes, true):>18}")  # fmt: skip
    lines.append("(* rough: some unit still to run had no episodes or rate of its own)")
    return lines


def _seconds(value: float | None) -> str:
    return "estimating" if value is None else f"{value:.1f}s"


def _error(value: float | None, true: float) -> str:
    return "" if value is None or true <= 0 else f"({(value - true) / true:+.0%})"


def main(argv: Sequence[str] | None = None) -> int:
    from dpefe._src.experiments.reproduction import reproduction_plan
    from dpefe._src.experiments.request import requested_experiments

    p = argparse.ArgumentParser(prog="time_left", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("experiment", nargs="?", help="paper/NAME or FILE.toml")
    p.add_argument("--quick", action="store_true", help="the experiments of dpefe reproduce --quick")
    p.add_argument("--reproduce", action="store_true", help="the experiments of dpefe reproduce (paper preset)")
    p.add_argument("--seeds", type=int, default=None, help="runs per agent of EXPERIMENT")
    p.add_argument("--backend", default="process", choices=("serial", "process", "ray"))
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--every", type=float, default=2.0, help="seconds between samples (default 2)")
    args = p.parse_args(argv)
    if args.quick or args.reproduce:
        experiments = reproduction_plan("paper", quick=args.quick)
    elif args.experiment:
        fields = {} if args.seeds is None else {"seeds": args.seeds}
        experiments = requested_experiments(args.experiment, task={}, fields=fields)
    else:
        p.error("name an experiment, or give --quick or --reproduce")
    samples, total = follow(experiments, backend=args.backend, workers=args.workers, every=args.every)
    print("\n".join(compare(samples, total)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
