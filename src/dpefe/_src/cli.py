"""The ``dpefe`` command: thin — it parses, calls :mod:`dpefe._src.experiments`, prints.

Bad input ends the command with one line on standard error and exit status 2; nothing already in the results
store is lost (each finished run was written in its own transaction).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import InputError
from .version import __version__

EPILOG = "Run 'dpefe COMMAND --help' for the options of a command."


def _parse_agents(text: str) -> tuple[str, ...]:
    from .agents import AGENTS

    names = tuple(AGENTS) if text == "all" else tuple(a.strip() for a in text.split(",") if a.strip())
    unknown = [a for a in names if a not in AGENTS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown agent {unknown[0] if unknown else text!r}; known: {', '.join(AGENTS)} (or 'all')"
        )
    return names


def _whole_number(low: int):
    """An argparse type: a whole number ``>= low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {low}, got {value}")
        return value

    return parse


_positive, _non_negative = _whole_number(1), _whole_number(0)


def build_parser() -> argparse.ArgumentParser:
    from .envs.maze import MAZE_NAMES

    parser = argparse.ArgumentParser(
        prog="dpefe",
        description="Active-inference agents in discrete (PO)MDPs with fast planning (DPEFE), "
        "their RL baselines and the grid worlds of 'On efficient computation in active inference'.",
        epilog=EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"dpefe {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    commands.required = True

    _add_run(commands, MAZE_NAMES)

    lister = commands.add_parser(
        "list", help="list the agents and environments", description="List the agents and environments."
    )
    lister.set_defaults(handler=_list)

    bench = commands.add_parser(
        "bench",
        help="measure speed and memory (medians, spreads and ratios against baselines run alongside)",
        description="Measure stepping rates, memory and planning times, printed as medians with their spread and "
        "as ratios against baselines measured in the same run (the code is dpefe's benchmarks/).",
    )
    bench.add_argument("--quick", action="store_true", help="fewer steps and repeats (about a minute)")
    bench.add_argument("sections", nargs="*", metavar="SECTION", help="stepping, memory, episodes, replan, dense, "
                       "horizon, states, peers (default: all)")  # fmt: skip
    bench.set_defaults(handler=_bench)
    return parser


def _add_run(commands, maze_names) -> None:
    """The ``run`` command and its options."""
    run = commands.add_parser(
        "run",
        help="run agents on a grid world for N seeds and print a per-episode summary",
        description="Run agents on one of the paper's grid worlds for N seeds (stepped together as a batch), "
        "print a per-episode summary (mean score, mean steps, share of runs reaching the goal) and store every "
        "episode in DIR/results.sqlite. Runs already in the store are not run again, so an interrupted "
        "command resumes where it stopped.",
    )
    run.add_argument("--env", default="maze-11x11", choices=maze_names, help="the maze (default: %(default)s)")
    run.add_argument(
        "--agent",
        default=("dpefe",),
        type=_parse_agents,
        metavar="NAMES",
        help="agent, or comma-separated agents, or 'all' (see 'dpefe list'; default: dpefe)",
    )
    run.add_argument("--stochastic", action="store_true", help="25%% transition and 25%% observation noise (POMDP)")
    run.add_argument(
        "--noise",
        default="paper",
        choices=("paper", "reference"),
        help="noise model of --stochastic: the paper's POMDP or the published code's (default: %(default)s)",
    )
    run.add_argument(
        "--goal-change",
        type=_positive,
        default=None,
        metavar="K",
        help="move the goal to a random cell every K episodes (the paper uses 10)",
    )
    run.add_argument(
        "--preset",
        default="paper",
        choices=("paper", "reference"),
        help="agent settings: this package's paper-faithful defaults or the published code's (default: paper)",
    )
    run.add_argument("--seeds", type=_positive, default=5, metavar="N", help="runs per agent (default: 5)")
    run.add_argument("--seed-start", type=_non_negative, default=0, metavar="S", help="first seed (default: 0)")
    run.add_argument("--episodes", type=_positive, default=20, metavar="M", help="episodes per run (default: 20)")
    run.add_argument("--horizon", type=_positive, default=None, metavar="T", help="planning horizon of dpefe/caif/si")
    run.add_argument(
        "--batch-size", type=_positive, default=None, metavar="K", help="runs stepped together (default: all)"
    )
    run.add_argument("--out", default="runs", metavar="DIR", help="where results.sqlite is kept (default: runs)")
    run.add_argument("--name", default=None, help="experiment name in the store (default: from the task)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(handler=_run)


def _list(args: argparse.Namespace) -> int:
    from .agents import AGENTS
    from .envs.maze import MAZE_NAMES
    from .envs.rules import paper_task

    print("agents:")
    width = max(len(n) for n in AGENTS)
    for name, cls in AGENTS.items():
        print(f"  {name:<{width}}  {cls.summary}")
    print("environments (--env; add --stochastic [--noise paper|reference], --goal-change K):")
    for name in MAZE_NAMES:
        task = paper_task(name)
        print(
            f"  {name}  {task.num_states} free cells, goal {task.goal}, "
            f"step penalty {task.step_penalty:g}, time-out {task.max_steps}"
        )
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .._bench import main as bench_main

    return bench_main(args=args)


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .experiments.config import RunConfig
    from .experiments.orchestration import run_experiment
    from .experiments.store import ResultsStore
    from .experiments.summary import summarise

    config = RunConfig(
        env=args.env,
        stochastic=args.stochastic,
        noise=args.noise,
        goal_change_every=args.goal_change,
        agents=args.agent,
        preset=args.preset,
        seeds=args.seeds,
        seed_start=args.seed_start,
        episodes=args.episodes,
        horizon=args.horizon,
        batch_size=args.batch_size,
        name=args.name,
    )
    store = ResultsStore(Path(args.out))
    task = config.task()
    print(
        f"experiment {config.experiment}: {config.env} ({task.variant}, {task.num_states} states), "
        f"agents {', '.join(config.agents)} ({config.preset} preset), {config.seeds} seeds x "
        f"{config.episodes} episodes -> {store.path}"
    )
    bar = tqdm(total=0, unit="episode", disable=args.quiet, file=sys.stderr, leave=False)

    def on_agent(agent: str, todo: int) -> None:
        bar.set_description(agent)
        bar.total = (bar.total or 0) + todo * config.episodes
        bar.refresh()
        if todo < config.seeds:
            print(f"{agent}: {config.seeds - todo} of {config.seeds} runs already in the store")

    start = time.perf_counter()
    try:
        run_experiment(config, store, on_episodes=bar.update, on_agent=on_agent)
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    _print_summary(summarise(store, config))
    print(f"done in {seconds:.1f} s; results in {store.path}")
    return 0


def _print_summary(summaries) -> None:
    if not summaries:
        return
    head = "episode" + "".join(f" | {s.agent + ' score':>16} {'steps':>9} {'goal':>5}" for s in summaries)
    print(head)
    print("-" * len(head))
    for e in range(len(summaries[0].mean_score)):
        cells = "".join(
            f" | {s.mean_score[e]:>16.3f} {s.mean_steps[e]:>9.1f} {s.goal_rate[e]:>5.0%}" for s in summaries
        )
        print(f"{e:>7}{cells}")
    last = min(10, len(summaries[0].mean_score))
    print(f"\nlast {last} episodes, mean over seeds and episodes:")
    for s in summaries:
        print(
            f"  {s.agent:<10} score {np.mean(s.mean_score[-last:]):8.3f}   steps {np.mean(s.mean_steps[-last:]):9.1f}"
            f"   reached the goal {np.mean(s.goal_rate[-last:]):.0%}   ({s.seeds} seeds)"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dpefe`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except InputError as exc:
        print(f"dpefe: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "dpefe: interrupted; finished runs are in the store and the next run resumes from them",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
