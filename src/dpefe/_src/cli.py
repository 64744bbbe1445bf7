"""The ``dpefe`` command: it parses the command line, hands what it asks for to :mod:`dpefe._src.experiments`
(``request.requested_experiments`` resolves it), and prints.

Bad input ends the command with one line on standard error and exit status 2; nothing already in the results
store is lost (each finished run was written in its own transaction).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from .errors import (
    ExperimentFailed,
    InputError,
    forget_dropped_stops,
    keep_dropped_stop,
    raise_pending_stop,
    raise_terminated,
    stop_reason,
)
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


def _directory(text: str) -> str:
    """An argparse type: a directory's name, not empty (the empty name would be the current directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a directory, got an empty name")
    return text


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the command, the error and where to find the usage), where
    argparse prints the whole usage first; exit status 2 as argparse's."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="dpefe",
        description="Active-inference agents in discrete (PO)MDPs with fast planning (DPEFE), "
        "their RL baselines and the grid worlds of 'On efficient computation in active inference'.",
        epilog=EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"dpefe {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    commands.required = True
    _add_run(commands)
    _add_reproduce(commands)
    _add_trace(commands)
    lister = commands.add_parser(
        "list",
        help="list the agents, environments and named experiments",
        description="List the agents, the environments and the paper's named experiments.",
    )
    lister.set_defaults(handler=_list)
    export = commands.add_parser(
        "export",
        help="write a store's episodes and their summary as CSV",
        description="Write every episode of DIR/results.sqlite to FILE and a per-episode summary (mean score, "
        "its standard error, mean steps, goal rate over seeds) to FILE's stem + '-summary.csv'.",
    )
    export.add_argument("store", type=_directory, metavar="DIR", help="the directory holding results.sqlite")
    export.add_argument("--csv", required=True, metavar="FILE", help="the episodes' CSV file")
    export.add_argument("--experiment", default=None, metavar="NAME", help="only this experiment")
    export.add_argument("--force", action="store_true", help="replace a SQLite file at --csv (never the store)")
    export.set_defaults(handler=_export)
    report = commands.add_parser(
        "report",
        help="draw the figures and write report.md from a store",
        description="Draw every figure the store DIR/results.sqlite supports into DIR/figures (PNG and SVG) and "
        "write DIR/report.md: the paper's claims on its scores (beside the published code's and those of any "
        "--beside store), our scores against the published, the costs and the settings.",
    )
    report.add_argument("store", type=_directory, metavar="DIR", help="the directory holding results.sqlite")
    _add_beside(report)
    report.set_defaults(handler=_report)
    bench = commands.add_parser(
        "bench",
        help="measure speed and memory (medians, spreads and ratios against baselines run alongside)",
        description="Measure stepping rates, memory and planning times, printed as medians with their spread and "
        "as ratios against baselines measured in the same run (the code is dpefe's benchmarks/).",
    )
    bench.add_argument("--quick", action="store_true", help="fewer steps and repeats (about a minute)")
    bench.add_argument("sections", nargs="*", metavar="SECTION", help="stepping, rollouts, memory, episodes, replan, "
                       "dense, horizon, states, peers, si-dpefe, threads (default: all)")  # fmt: skip
    bench.set_defaults(handler=_bench)
    return parser


def _add_backend(command) -> None:
    command.add_argument(
        "--backend",
        default="process",
        choices=("serial", "process", "ray"),
        help="where batches run: this process, a local process pool on all cores (default), or Ray",
    )
    command.add_argument("--workers", type=_positive, default=None, metavar="N", help="processes (default: all cores)")
    command.add_argument("--address", default=None, help="the Ray cluster to join (--backend ray; default: local)")
    command.add_argument("--quiet", action="store_true", help="no progress bar")


#: Options of ``dpefe run`` that describe the task and agents; a named experiment or TOML file fixes them.
def _add_run(commands) -> None:
    """The ``run`` command and its options."""
    from .envs.kinds import env_names

    run = commands.add_parser(
        "run",
        help="run a named experiment, a TOML file, or agents on a maze, and print a per-episode summary",
        description="Run a named experiment of the paper (see 'dpefe list'), an experiment TOML file, or agents "
        f"on a task (--env: {env_names()}) for N seeds; print a per-episode "
        "summary (mean score, mean steps, "
        "share of runs reaching the goal) and store every episode in DIR/results.sqlite. Runs already in the "
        "store are not run again, so an interrupted command resumes where it stopped.",
    )
    _add_task(run)
    run.add_argument("--agent", default=None, type=_parse_agents, metavar="NAMES",
                     help="agent, or comma-separated agents, or 'all' (see 'dpefe list'; default: dpefe)")  # fmt: skip
    run.add_argument("--batch-size", type=_positive, default=None, metavar="K", help="runs stepped together")
    run.add_argument(
        "--out", default="runs", type=_directory, metavar="DIR", help="where results.sqlite is kept (default: runs)"
    )
    run.add_argument("--name", default=None, help="experiment name in the store (default: from the task)")
    _add_backend(run)
    run.set_defaults(handler=_run)


def _add_task(command) -> None:
    """The options that name an experiment or describe a task (``run`` and ``trace``), besides ``--agent``."""
    from .envs.kinds import env_names
    from .envs.maze import MAZE_NAMES

    command.add_argument("experiment", nargs="?", default=None, metavar="EXPERIMENT", help="paper/NAME or FILE.toml")
    command.add_argument("--env", default=None, metavar="ENV",
                         help=f"{env_names()} (default {MAZE_NAMES[0]}; see 'dpefe list')")  # fmt: skip
    command.add_argument("--env-option", action="append", default=None, metavar="KEY=VALUE", dest="env_option",
                         help="an option of the task (e.g. --env-option map_name=8x8); repeatable")  # fmt: skip
    command.add_argument("--model", default=None, choices=("true", "learned"),
                         help="agents with a generative model get the task's true model or learn B (default: the "
                         "task's: learned on the mazes, true where the task publishes one)")  # fmt: skip
    command.add_argument("--stochastic", action="store_true", default=None, help="25%% / 25%% noise (a POMDP)")
    command.add_argument("--noise", default=None, choices=("paper", "reference"),
                         help="noise model of --stochastic: the paper's POMDP or the published code's")  # fmt: skip
    command.add_argument("--goal-change", type=_positive, default=None, metavar="K",
                         help="move the goal to a random cell every K episodes (the paper uses 10)")  # fmt: skip
    command.add_argument("--preset", default=None, choices=("paper", "reference"),
                         help="agent settings: this package's paper-faithful defaults or the published "
                         "code's")  # fmt: skip
    command.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="settings",
                         help="set a field (episodes=10) or an agent option (dpefe.alpha=16); repeatable")  # fmt: skip
    command.add_argument("--seeds", type=_positive, default=None, metavar="N", help="runs per agent (default: 5)")
    command.add_argument("--seed-start", type=_non_negative, default=None, metavar="S", help="first seed (default: 0)")
    command.add_argument("--episodes", type=_positive, default=None, metavar="M", help="episodes per run (default: 20)")
    command.add_argument("--horizon", type=_positive, default=None, metavar="T",
                         help="planning horizon of dpefe, caif, si and si-dpefe")  # fmt: skip
    command.add_argument("--depth", type=_non_negative, default=None, metavar="K",
                         help="si-dpefe: depth of the tree search before the DPEFE leaves (default 2)")  # fmt: skip


def _add_trace(commands) -> None:
    trace = commands.add_parser(
        "trace",
        help="follow one run of an agent step by step: beliefs, expected free energy and its terms, actions",
        description="Run one seed of one agent of an experiment (a named one, a TOML file, or a task given as "
        "for 'dpefe run') with the runner's seeds, through episode K, and write the decisions of episode K to "
        "DIR/trace-AGENT-seedS-episodeK.npz: observation, state, action, reward, belief, preference, the action "
        "distribution and each action's expected free energy with its risk, ambiguity, novelty and the rest of "
        "the plan (dpefe.load_trace reads it). Its episode is the one 'dpefe run' stores for that seed.",
    )
    _add_task(trace)
    trace.add_argument("--agent", required=True, metavar="AGENT",
                       help="the agent (with a named experiment or TOML file: one of its agents' labels)")  # fmt: skip
    trace.add_argument("--seed", type=_non_negative, default=None, metavar="S",
                       help="the run's seed (default: the experiment's first)")  # fmt: skip
    trace.add_argument("--episode", type=_positive, default=1, metavar="K", help="the episode recorded (default 1)")
    trace.add_argument("--out", default="traces", type=_directory, metavar="DIR",
                       help="where the trace is written (default: traces)")  # fmt: skip
    trace.add_argument("--animate", action="store_true",
                       help="also write an animation (GIF) of the episode and a strip of its frames (PNG)")  # fmt: skip
    trace.add_argument("--force", action="store_true", help="replace files of an earlier trace")
    trace.set_defaults(handler=_trace)


def _add_reproduce(commands) -> None:
    reproduce = commands.add_parser(
        "reproduce",
        help="run every simulation of the paper, draw its figures and write a report",
        description="Run every named experiment of the paper (100 seeds x 50 episodes; --quick: a few seeds and "
        "12 episodes, about two minutes), measure the planners' complexity, draw every figure into DIR/figures and "
        "write DIR/report.md. Resumable: finished runs in DIR/results.sqlite are not run again.",
    )
    reproduce.add_argument("--quick", action="store_true", help="a few seeds and episodes per experiment")
    reproduce.add_argument("--preset", default="paper", choices=("paper", "reference"),
                           help="the paper's agents with this package's defaults, or the published code's")  # fmt: skip
    reproduce.add_argument("--out", default=None, type=_directory, metavar="DIR",
                           help="output directory (default: reproduction, or reproduction-quick)")  # fmt: skip
    _add_beside(reproduce)
    _add_backend(reproduce)
    reproduce.set_defaults(handler=_reproduce)


def _add_beside(parser) -> None:
    parser.add_argument("--beside", action="append", default=[], type=_directory, metavar="DIR",
                        help="another store (e.g. the other preset's reproduction) whose claims the report sets "
                        "beside this one's; may be given more than once")  # fmt: skip


def _list(args: argparse.Namespace) -> int:
    from .agents import AGENTS
    from .envs.kinds import ENV_KINDS
    from .experiments.catalogue import CATALOGUE

    print("agents (--agent):")
    width = max(len(n) for n in AGENTS)
    for name, cls in AGENTS.items():
        print(f"  {name:<{width}}  {cls.summary}")
    print("environments (--env; mazes take --stochastic [--noise paper|reference], --goal-change K):")
    width = max(len(name) for kind in ENV_KINDS for name in kind.names)
    for kind in ENV_KINDS:
        for name in kind.names:
            print(f"  {name:<{width}}  {kind.line(name)}")
    print("experiments (dpefe run NAME; every one: dpefe reproduce):")
    width = max(len(n) for n in CATALOGUE)
    for name, entry in CATALOGUE.items():
        print(f"  {name:<{width}}  {entry.description}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .._bench import main as bench_main

    return bench_main(args=args)


def _experiments_of(args: argparse.Namespace) -> list:
    """The experiments ``dpefe run`` was asked for (:func:`~dpefe._src.experiments.request.requested_experiments`)."""
    from .errors import ConfigError
    from .experiments.config import parse_setting
    from .experiments.request import requested_experiments

    task = {
        option: value
        for option, value in (
            ("env", args.env), ("stochastic", args.stochastic), ("noise", args.noise),
            ("goal_change_every", args.goal_change), ("agents", args.agent), ("model", args.model),
            ("env_options", None if args.env_option is None else dict(map(parse_setting, args.env_option))),
        )
        if value is not None
    }  # fmt: skip
    fields = {
        field: value
        for field, value in (
            ("preset", args.preset), ("seeds", args.seeds), ("seed_start", args.seed_start),
            ("episodes", args.episodes), ("horizon", args.horizon),
            ("batch_size", getattr(args, "batch_size", None)), ("name", getattr(args, "name", None)),
        )
        if value is not None
    }  # fmt: skip
    if args.experiment is not None and task:  # named by the flag the user typed
        flag = {"goal_change_every": "goal-change", "agents": "agent", "env_options": "env-option"}
        first = next(iter(task))
        raise ConfigError(flag.get(first, first), f"is fixed by {args.experiment}; use --set to change a field")
    settings = [*([f"si-dpefe.depth={args.depth}"] if args.depth is not None else []), *args.settings]
    return requested_experiments(args.experiment, task=task, fields=fields, settings=settings)


def _run(args: argparse.Namespace) -> int:
    from .experiments.backends import check_backend
    from .experiments.orchestration import check_units, run_experiment
    from .experiments.store import ResultsStore
    from .experiments.summary import summarise

    experiments = _experiments_of(args)
    for experiment in experiments:
        check_units(experiment)  # every option checked before the store is created or written
    check_backend(args.backend, args.workers, args.address)
    store = ResultsStore(Path(args.out))
    start = time.perf_counter()
    for experiment in experiments:
        task = experiment.task()
        kind = getattr(task, "variant", f"{experiment.model_kind} model")
        print(
            f"experiment {experiment.label}: {task.name} ({kind}, {task.num_states} states), "
            f"agents {', '.join(experiment.agents)} ({experiment.preset} preset), {experiment.seeds} seeds x "
            f"{experiment.episodes} episodes -> {store.path}"
        )

        def planned(experiment, outcome, todo) -> None:
            for label, already in outcome.already.items():
                if already:
                    print(f"{label}: {already} of {experiment.seeds} runs already in the store")

        run_experiment(
            experiment,
            store,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            progress=not args.quiet,
            on_plan=planned,
        )
        _print_summary(summarise(store, experiment.label, seeds=experiment.seed_list()))
    print(f"done in {time.perf_counter() - start:.1f} s; results in {store.path}")
    return 0


def _trace(args: argparse.Namespace) -> int:
    from .errors import ConfigError
    from .experiments.trace import trace_unit

    label = args.agent
    if args.experiment is None:  # a task: the agent is the experiment's one agent
        args.agent = _parse_agents(label)
        if len(args.agent) != 1:
            raise ConfigError("agent", f"a trace follows one agent; got {label!r}")
    else:
        args.agent = None
    experiments = _experiments_of(args)
    if len(experiments) != 1:
        raise ConfigError("experiment", f"{args.experiment} holds {len(experiments)} experiments; a trace needs one")
    experiment = experiments[0]
    seed = experiment.seed_list()[0] if args.seed is None else args.seed
    if args.episode > experiment.episodes:
        raise ConfigError("episode", f"{args.episode} is past the experiment's {experiment.episodes} episodes")
    out_dir = Path(args.out)
    stem = f"trace-{label.replace(' ', '_')}-seed{seed}-episode{args.episode}"
    targets = [out_dir / f"{stem}.npz"] + ([out_dir / f"{stem}.gif", out_dir / f"{stem}-strip.png"] if args.animate
                                           else [])  # fmt: skip
    for path in targets:
        if path.exists() and not args.force:
            raise ConfigError("out", f"{path} exists; give --force to replace it")
    start = time.perf_counter()
    traced = trace_unit(experiment, label, seed, episodes=args.episode, record=[args.episode])
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("out", f"cannot create {out_dir}: {exc.strerror or exc}") from None
    written = [traced.save(targets[0], force=args.force)]
    if args.animate:
        from .experiments.animation import frame_strip, write_animation

        task = experiment.task()
        written += [write_animation(traced, task, targets[1]), frame_strip(traced, task, targets[2])]
    (row,) = traced.episodes
    print(f"{experiment.label} {label} seed {seed} episode {args.episode}: {row.steps} steps, score {row.score:g}, "
          f"goal {'reached' if row.reached_goal else 'not reached'} ({time.perf_counter() - start:.1f} s)")  # fmt: skip
    for path in written:
        print(f"wrote {path}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from .experiments.backends import check_backend
    from .experiments.reproduction import reproduce

    out = Path(args.out or ("reproduction-quick" if args.quick else "reproduction"))
    beside = [_existing_store(d) for d in args.beside]
    check_backend(args.backend, args.workers, args.address)
    start = time.perf_counter()
    report = reproduce(
        out,
        preset=args.preset,
        quick=args.quick,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.quiet,
        beside=beside,
    )
    _print_claims(report)
    print(f"done in {time.perf_counter() - start:.1f} s; report in {report}, figures in {out / 'figures'}")
    return 0


def _print_claims(report: Path) -> None:
    from .experiments.report import judge_claims
    from .experiments.store import ResultsStore

    verdict = {True: "held", False: "not held", None: "not measured"}
    store = ResultsStore(report.parent)
    for extension, heading in ((False, "the paper's claims"), (True, "the same claims on the 31x31 maze")):
        claims = judge_claims(store, extension=extension)
        if any(c.held is not None for c in claims):
            print(f"{heading}:")
            for claim in claims:
                print(f"  {verdict[claim.held]:>12}: {claim.text}")


def _export(args: argparse.Namespace) -> int:
    from .experiments.export import export_csv

    episodes, summary = export_csv(_existing_store(args.store), args.csv, experiment=args.experiment, force=args.force)
    print(f"wrote {episodes} and {summary}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from .experiments.report import write_report
    from .experiments.reproduction import draw_figures

    store = _existing_store(args.store)
    beside = [_existing_store(d) for d in args.beside]
    figures = draw_figures(store, Path(args.store) / "figures")
    path = write_report(store, Path(args.store) / "report.md", figures, title=f"Results in {args.store}", beside=beside)
    _print_claims(path)
    print(f"report in {path}")
    return 0


def _existing_store(directory: str):
    from .errors import ConfigError
    from .experiments.store import STORE_NAME, ResultsStore

    if not (Path(directory) / STORE_NAME).is_file():
        raise ConfigError("store", f"{directory} holds no {STORE_NAME}")
    return ResultsStore(directory)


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
        print(f"{e + 1:>7}{cells}")
    last = min(10, len(summaries[0].mean_score))
    print(f"\nlast {last} episodes, mean over seeds and episodes:")
    for s in summaries:
        print(
            f"  {s.agent:<10} score {np.mean(s.mean_score[-last:]):8.3f}   steps {np.mean(s.mean_steps[-last:]):9.1f}"
            f"   reached the goal {np.mean(s.goal_rate[-last:]):.0%}   ({s.seeds} seeds)"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dpefe`` console script; returns the exit status."""
    try:  # a Ctrl-C or SIGTERM while the parser is built is a stop like any other
        with _sigterm_unwinds():
            args = build_parser().parse_args(argv)
            return args.handler(args)
    except InputError as exc:
        print(f"dpefe: error: {exc}", file=sys.stderr)
        return 2
    except ExperimentFailed as exc:
        print(f"dpefe: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        return stopped(exc)


def stopped(how: BaseException | int, *, before: bool = False) -> int:
    """Print the one line of a command stopped by ``how`` (a ``KeyboardInterrupt`` or the signal's number) and
    return its exit status: 130 for a Ctrl-C, 143 for SIGTERM (128 + the signal's number)."""
    what = ("terminated" if how == signal.SIGTERM else "interrupted") if isinstance(how, int) else stop_reason(how)
    after = " before anything ran" if before else "; finished runs are in the store and the next run resumes from them"
    print(f"dpefe: {what}{after}", file=sys.stderr)
    return 128 + (signal.SIGTERM if what == "terminated" else signal.SIGINT)


@contextlib.contextmanager
def _sigterm_unwinds():
    """Within the block, SIGTERM raises :class:`Terminated` instead of ending the process at once, and a Ctrl-C or
    SIGTERM whose exception Python drops (raised in a callback from C) is kept and raised where the runner next
    looks; outside the main thread, or where SIGTERM is ignored, it changes nothing."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) is signal.SIG_IGN:
        yield
        return
    previous, hook = signal.signal(signal.SIGTERM, raise_terminated), sys.unraisablehook
    sys.unraisablehook = lambda unraisable: keep_dropped_stop(unraisable) or hook(unraisable)
    try:
        yield
        raise_pending_stop()  # a stop dropped after the last point the runner looked
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = hook
        forget_dropped_stops()  # a stop kept after the one being handled would be a second one


if __name__ == "__main__":
    sys.exit(main())
