"""The reproduction report, ``report.md``, written from a results store: does the paper hold, and how do our scores
stand against the published code's?

- **The paper's claims** (:data:`CLAIMS`): each sentence of the paper's "Summary of results", judged on the
  experiments of the figure it cites by a rule stated beside the verdict, for this store, for a store beside it
  (the other preset's, ``beside=``) and for the published code's saved scores
  (:mod:`dpefe._src.experiments.published`). Claims are judged on the paper's experiments only (named as in the
  catalogue); the 31x31 maze, which the paper names but shows no figure of, is judged as an extension under its
  own heading.
- **Ours against the published**: every paper experiment and agent, episodes 1-10 and 41-50, with the rule of
  :func:`published_table`.
- The scores table, what the runs cost, the runs not finished, the figures and the settings.
"""

from __future__ import annotations

import os
import platform
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Protocol

import numpy as np

from ..version import __version__
from .files import refuse_to_replace, replacing
from .published import CAVEATS, NOT_REPRODUCIBLE, PUBLISHED_SETTINGS, published_scores
from .store import ResultsStore
from .summary import AgentSummary, summarise

__all__ = [
    "write_report",
    "score_table",
    "cost_table",
    "published_table",
    "judge_claims",
    "judge",
    "Claim",
    "ClaimSpec",
    "CLAIMS",
    "PAR_TOLERANCE",
    "CLAIM_SE",
    "CONSISTENT_FLOOR",
    "CONSISTENT_SE",
]

#: Two means are apart when they differ by more than this many combined standard errors (the claims' rules).
CLAIM_SE = 2.0
#: "At par": DPEFE no lower than Dyna-Q by more than this many points or :data:`CLAIM_SE` combined standard
#: errors, whichever is larger (0.1 points is 1% of the figures' 0-10 scale: no reader of a figure tells it apart).
PAR_TOLERANCE = 0.1
#: Ours and the published agree when they differ by at most this many points or :data:`CONSISTENT_SE` combined
#: standard errors, whichever is larger.
CONSISTENT_FLOOR, CONSISTENT_SE = 0.3, 3.0


class Scores(Protocol):
    """What a claim reads of one agent's scores: :class:`AgentSummary` (a store) or ``PublishedScores``."""

    @property
    def episodes(self) -> int: ...

    def window(self, first: int, last: int) -> tuple[float, float]: ...


#: Scores by experiment and agent.
Source = Mapping[str, Mapping[str, Scores]]


@dataclass(frozen=True)
class Claim:
    """One claim judged on one set of scores: ``held`` is True, False or None (not measured)."""

    text: str
    rule: str
    held: bool | None
    evidence: str


@dataclass(frozen=True)
class ClaimSpec:
    """One claim of the paper: its words, the figure and experiments it rests on, the rule and its judge.

    ``judge(agents, moving)`` takes one experiment's scores by agent and whether its goal moves, and returns
    ``(held, evidence)``, or None where the agents it compares are not all there.
    """

    text: str
    figure: str
    experiments: tuple[str, ...]
    extension: tuple[str, ...]
    rule: str
    judge: Callable[[Mapping[str, Scores], bool], tuple[bool, str] | None]
    #: What differs between the presets and the published code that bears on this claim.
    setting: str


def _cell(mean: float, se: float) -> str:
    return f"{mean:.3f} ± {se:.3f}"


def _span(agents: Mapping[str, Scores], names: Sequence[str]) -> int:
    return min(agents[a].episodes for a in names)


def _last10(E: int) -> tuple[int, int]:
    return max(1, E - 9), E


def _apart(a: tuple[float, float], b: tuple[float, float]) -> float:
    """How far ``a`` is above ``b``, in combined standard errors of the two (inf where both are exact)."""
    se = float(np.hypot(a[1], b[1]))
    return (a[0] - b[0]) / se if se > 0 else float(np.sign(a[0] - b[0])) * np.inf


def _judge_par(agents: Mapping[str, Scores], moving: bool) -> tuple[bool, str] | None:
    if not {"dpefe", "dyna-q"} <= agents.keys():
        return None
    w = _last10(_span(agents, ("dpefe", "dyna-q")))
    d, q = agents["dpefe"].window(*w), agents["dyna-q"].window(*w)
    ok = d[0] >= q[0] - max(PAR_TOLERANCE, CLAIM_SE * float(np.hypot(d[1], q[1])))
    return ok, f"episodes {w[0]}-{w[1]}: DPEFE {_cell(*d)}, Dyna-Q {_cell(*q)}, {'at par' if ok else 'behind'}"


def _judge_better(agents: Mapping[str, Scores], moving: bool) -> tuple[bool, str] | None:
    if not {"dpefe", "dyna-q"} <= agents.keys() or _span(agents, ("dpefe", "dyna-q")) <= GOAL_CHANGE_EVERY:
        return None
    E = _span(agents, ("dpefe", "dyna-q"))
    d, q = agents["dpefe"].window(GOAL_CHANGE_EVERY + 1, E), agents["dyna-q"].window(GOAL_CHANGE_EVERY + 1, E)
    ok = _apart(d, q) > CLAIM_SE
    words = "better" if ok else "not better"
    return ok, f"episodes {GOAL_CHANGE_EVERY + 1}-{E}: DPEFE {_cell(*d)}, Dyna-Q {_cell(*q)}, {words}"


def _judge_aif(agents: Mapping[str, Scores], moving: bool) -> tuple[bool, str] | None:
    if not {"dpefe", "aif-t1"} <= agents.keys():
        return None
    E = _span(agents, ("dpefe", "aif-t1"))
    first, last = agents["aif-t1"].window(1, min(10, E)), agents["aif-t1"].window(*_last10(E))
    dpefe = agents["dpefe"].window(*_last10(E))
    improves, behind = moving or last[0] > first[0], _apart(dpefe, last) > CLAIM_SE
    trend = "(goal moves: not judged)" if moving else ("improves" if improves else "does not improve")
    words = f"{trend}, {'behind DPEFE' if behind else 'not behind DPEFE'}"
    return improves and behind, (
        f"AIF episodes 1-{min(10, E)} {_cell(*first)}, {_last10(E)[0]}-{E} {_cell(*last)}; DPEFE {_last10(E)[0]}-{E} "
        f"{_cell(*dpefe)}: {words}"
    )


def _judge_q(agents: Mapping[str, Scores], moving: bool) -> tuple[bool, str] | None:
    names = ("q-learning", "random", "aif-t1")
    if not set(names) <= agents.keys() or _span(agents, names) <= GOAL_CHANGE_EVERY:
        return None
    E = _span(agents, names)
    q, r, a = (agents[n].window(GOAL_CHANGE_EVERY + 1, E) for n in names)
    below_random, slower = _apart(r, q) > CLAIM_SE, _apart(a, q) > CLAIM_SE
    words = f"{'below' if below_random else 'not below'} random, {'below' if slower else 'not below'} AIF"
    return below_random and slower, (
        f"episodes {GOAL_CHANGE_EVERY + 1}-{E}: Q-learning {_cell(*q)}, random {_cell(*r)}, AIF (T = 1) "
        f"{_cell(*a)}: {words}"
    )


#: The paper's goal-change period (episodes), after which the claims of a goal change are judged.
GOAL_CHANGE_EVERY = 10

_DPEFE_SETTINGS = (
    "the paper preset's DPEFE discovers the goal (C one-hot once it first reaches it), acts with alpha = 1, "
    "learns B from a flat prior and plans again when a plan runs out; the published agent (reference preset) is "
    "told the goal from the start, acts with alpha = 1024 on a random prior B and takes random actions after its "
    "79 planned steps"
)
_AIF_SETTINGS = (
    "the paper preset's AIF (T = 1) follows the paper's text: eq. 36 with the environment's reward (10 at the "
    "goal) and C = softmax(c), so c at a goal is about exp(10) and, after the goal moves, the old goal outweighs "
    "every other outcome by thousands of nats; the published agent (reference preset) uses r = 1 at the goal, sets "
    "c(goal) = exp(1) and takes C = c / sum(c) (docs/agents.md gives what each part changes, measured)"
)

#: The paper's claims, in the order of its "Summary of results".
CLAIMS: tuple[ClaimSpec, ...] = (
    ClaimSpec(
        "the DPEFE algorithm performs at par with the Dyna-Q algorithm",
        "figs. perf_agents_100 A, B and perf_agents A",
        ("paper/det-11x11", "paper/stoch-11x11", "paper/stoch-21x21"),
        ("paper/stoch-31x31",),
        f"mean of the last 10 episodes of DPEFE no lower than Dyna-Q's by more than max({PAR_TOLERANCE:g} points, "
        f"{CLAIM_SE:g} combined standard errors), in every experiment of the figures",
        _judge_par,
        _DPEFE_SETTINGS,
    ),
    ClaimSpec(
        "the DPEFE agent performs even better [than Dyna-Q] when we randomised goal-states every 10 episode[s]",
        "fig. perf_agents B",
        ("paper/stoch-21x21-goal-change",),
        ("paper/stoch-31x31-goal-change",),
        f"mean over the episodes after the first goal change ({GOAL_CHANGE_EVERY + 1} on; before it the run is a "
        f"fixed-goal one) of DPEFE above Dyna-Q's by more than {CLAIM_SE:g} combined standard errors",
        _judge_better,
        _DPEFE_SETTINGS,
    ),
    ClaimSpec(
        "for the AIF(T = 1) agent, the performance improves over time but is not as good as the DPEFE agent",
        "figs. perf_agents_100 A, B and perf_agents A, B",
        ("paper/det-11x11", "paper/stoch-11x11", "paper/stoch-21x21", "paper/stoch-21x21-goal-change"),
        ("paper/stoch-31x31", "paper/stoch-31x31-goal-change"),
        f"AIF (T = 1): mean of its last 10 episodes below DPEFE's last 10 by more than {CLAIM_SE:g} combined "
        f"standard errors, in every experiment of the figures; and, where the goal is fixed (improvement over time "
        f"presumes one task), its last 10 above its first 10",
        _judge_aif,
        f"{_AIF_SETTINGS}; and {_DPEFE_SETTINGS}",
    ),
    ClaimSpec(
        "the Q-Learning agent performs worse than the random agent and recovers slower than the AIF(T = 1) agent "
        "when faced with uncertainty in the goal state",
        "fig. perf_agents B",
        ("paper/stoch-21x21-goal-change",),
        ("paper/stoch-31x31-goal-change",),
        f"mean over the episodes after the first goal change ({GOAL_CHANGE_EVERY + 1} on) of Q-learning below "
        f"random's and below AIF (T = 1)'s, each by more than {CLAIM_SE:g} combined standard errors",
        _judge_q,
        _AIF_SETTINGS,
    ),
)


def judge(spec: ClaimSpec, source: Source, *, extension: bool = False) -> Claim:
    """``spec`` judged on ``source``: on the paper's experiments of its figure, or (``extension``) the 31x31 ones.
    Held where it holds on every experiment measured; not measured where none is."""
    parts, verdicts = [], []
    for name in spec.extension if extension else spec.experiments:
        found = spec.judge(source.get(name, {}), "goal-change" in name)
        if found is not None:
            verdicts.append(found[0])
            parts.append(f"{name}: {found[1]}")
    held = all(verdicts) if verdicts else None
    return Claim(spec.text, spec.rule, held, "; ".join(parts) or "none of its experiments measured")


def _summaries(store: ResultsStore) -> dict[str, dict[str, AgentSummary]]:
    out = {}
    for name in store.experiments():
        found = {s.agent: s for s in summarise(store, name)}
        if found:
            out[name] = found
    return out


def judge_claims(store: ResultsStore, *, extension: bool = False) -> list[Claim]:
    """Each claim of :data:`CLAIMS` judged on the scores in ``store`` (``extension``: on the 31x31 maze)."""
    source = _summaries(store)
    return [judge(spec, source, extension=extension) for spec in CLAIMS]


def _paper_names(source: Source) -> list[str]:
    papers = {n for spec in CLAIMS for n in (*spec.experiments, *spec.extension)}
    return [n for n in source if n in papers]


def store_preset(store: ResultsStore) -> str:
    """The preset of the store's paper experiments' agents: ``"paper"``, ``"reference"``, ``"mixed"`` or ``"none"``."""
    presets = {cfg.get("preset") for name in store.experiments() if name.startswith("paper/")
               for _, cfg in store.agents(name)}  # fmt: skip
    presets.discard(None)
    return presets.pop() if len(presets) == 1 else ("mixed" if presets else "none")


_VERDICT = {True: "**held**", False: "**not held**", None: "not measured"}


def claims_section(store: ResultsStore, beside: Sequence[ResultsStore] = ()) -> list[str]:
    """The report's claims, each judged on ``store``, on each store of ``beside`` and on the published scores; for
    the paper's experiments, then for the 31x31 extension. Empty where ``store`` holds no paper experiment."""
    ours = _summaries(store)
    if not _paper_names(ours):
        return []
    sources: list[tuple[str, Source]] = [(f"this store ({store_preset(store)} preset)", ours)]
    sources += [(f"`{other.path.parent}` ({store_preset(other)} preset)", _summaries(other)) for other in beside]
    sources.append(("published code (saved scores)", published_scores()))
    intro = (
        "Each claim is the paper's sentence (section *Summary of results*), judged on the experiments of the figure "
        "it cites by the rule beside it, on every set of scores at hand. A claim holds where it holds on every one "
        "of its experiments that was measured."
    )
    lines = ["## The paper's claims", "", intro, ""]
    for heading, extension in (("", False), ("## The 31x31 maze: the same claims, an extension", True)):
        if extension:
            lines += [heading, "", "The paper names the 31x31 maze but shows no figure of it; the rules are the "
                      "same, on its fixed-goal and goal-change experiments.", ""]  # fmt: skip
        for k, spec in enumerate(CLAIMS, 1):
            where = ", ".join(spec.extension if extension else spec.experiments)
            lines += [f'### {k}. "{spec.text}" ({spec.figure})', "", f"Rule: {spec.rule}. On: {where}.", ""]
            lines += ["| scores | outcome | evidence |", "|---|---|---|"]
            outcomes = []
            for label, source in sources:
                claim = judge(spec, source, extension=extension)
                outcomes.append(claim.held)
                lines.append(f"| {label} | {_VERDICT[claim.held]} | {claim.evidence} |")
            measured = {o for o in outcomes if o is not None}
            if len(measured) > 1:
                lines += ["", f"The outcomes differ. What differs between the scores that bears on it: {spec.setting}."]
            lines.append("")
    return lines


def _consistency(ours: tuple[float, float], theirs: tuple[float, float]) -> tuple[bool, str]:
    d = ours[0] - theirs[0]
    se = float(np.hypot(ours[1], theirs[1]))
    ok = abs(d) <= max(CONSISTENT_FLOOR, CONSISTENT_SE * se)
    return ok, f"{d:+.3f} ({abs(d) / se:.1f} SE)" if se > 0 else f"{d:+.3f}"


def published_table(store: ResultsStore) -> tuple[str, list[str]]:
    """Our scores against the published code's, per paper experiment and agent: the mean of episodes 1-10 and of
    the last 10 (41-50 in the paper's runs), ours ± its standard error over seeds and the published ± its
    bound (``PublishedScores.window``), their difference in combined standard errors and the verdict.

    Rule: a window is consistent when ``|ours - published| <= max(CONSISTENT_FLOOR, CONSISTENT_SE * combined
    SE)``; a row is consistent when both windows are. Rows the published code does not produce
    (``NOT_REPRODUCIBLE``) and experiments run with a shorter time-out than the published one (a quick run) are
    marked and not judged; a different step penalty is noted. Returns the table and the rows that depart.
    """
    published = published_scores()
    configs = {name: store.experiment_config(name) or {} for name in store.experiments()}
    lines = [
        "| experiment | agent | seeds (ours / published) | 1-10 ours | 1-10 published | 1-10 difference | last 10 ours "
        "| last 10 published | last 10 difference | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    departs = []
    for name, agents in _summaries(store).items():
        for agent, s in agents.items():
            theirs = published.get(name, {}).get(agent)
            if theirs is None:
                continue
            E = min(s.episodes, theirs.episodes)
            cells, ok = [], True
            for w in ((1, min(10, E)), _last10(E)):
                mine, pub = s.window(*w), theirs.window(*w)
                fits, text = _consistency(mine, pub)
                ok &= fits
                cells += [_cell(*mine), _cell(*pub), text]
            key = (name, agent)
            penalty, limit = PUBLISHED_SETTINGS.get(name, (None, None))
            ours_limit, ours_penalty = configs[name].get("max_steps"), configs[name].get("step_penalty")
            if key in NOT_REPRODUCIBLE:
                verdict = "not judged: the published row is not reproducible by the published code"
            elif limit and ours_limit and ours_limit < limit:
                verdict = f"not judged: time-out {ours_limit:,} steps against the published {limit:,}"
            else:
                verdict = "consistent" if ok else "**departs**"
                if not ok:
                    departs.append(f"{name} {agent}")
            if penalty is not None and ours_penalty is not None and ours_penalty != penalty:
                verdict += f" (step penalty {ours_penalty:g} against the published {penalty:g})"
            if key in CAVEATS:
                verdict += f" (published file: {CAVEATS[key]})"
            lines.append(f"| {name} | {agent} | {s.seeds} / {theirs.runs} | " + " | ".join(cells) + f" | {verdict} |")
    return "\n".join(lines), departs


def published_section(store: ResultsStore) -> list[str]:
    """The report's table of ours against the published, with its rule, what departs and the 31x31 finding."""
    table, departs = published_table(store)
    if table.count("\n") < 2:
        return []
    rule = (
        f"Mean total score of episodes 1-10 and of the last 10 (41-50 in the paper's runs), ± its standard error "
        f"over seeds; the published one is sqrt(sum std^2) / (episodes sqrt(runs)), its episodes taken as "
        f"uncorrelated, as the published data keeps each episode's mean and deviation, not each run's scores "
        f"(where the runs' scores were examined, it matched: 0.221 against 0.223). Rule: a window is consistent when "
        f"|ours - published| <= max({CONSISTENT_FLOOR:g} points, {CONSISTENT_SE:g} combined standard errors); a row "
        f"when both are."
    )
    lines = ["## Ours against the published scores", "", rule, ""]
    if store_preset(store) != "reference":
        lines += [
            "These runs are not the published code's: the paper preset's agents and the paper's noise model (the "
            "intended move or a perpendicular one, the true cell observed or a neighbour) follow the paper's text. A "
            "departure here measures how far the text, as implemented, lies from the published code; "
            "`--preset reference` is the one to compare row by row.",
            "",
        ]
    lines += [table, ""]
    lines.append(f"Rows that depart: {', '.join(departs)}." if departs else "No judged row departs.")
    for (name, agent), why in NOT_REPRODUCIBLE.items():
        lines += ["", f"The published {name} {agent} scores are {why}. docs/agents.md gives the evidence."]
    return [*lines, ""]


def score_table(store: ResultsStore) -> str:
    """The markdown table of mean scores (± standard error over seeds) per experiment and agent."""
    lines = [
        "| experiment | agent | seeds | episode 1 | episode 10 | episode 11 | last episode | last 10 episodes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, agents in _summaries(store).items():
        for label, s in agents.items():
            E = s.episodes
            cells = [_cell(*s.window(e, e)) if e <= E else "-" for e in (1, 10, 11)]
            last = f"{_cell(*s.window(E, E))} (ep. {E})"
            tail = f"{_cell(*s.window(max(1, E - 9), E))} (eps. {max(1, E - 9)}-{E})"
            lines.append(f"| {name} | {label} | {s.seeds} | " + " | ".join(cells) + f" | {last} | {tail} |")
    return "\n".join(lines)


def _seconds(seconds: float) -> str:
    """Seconds to three significant figures at least, never printed as 0 when they are not."""
    return f"{seconds:,.0f}" if seconds >= 100 else f"{seconds:.3g}"


def cost_table(store: ResultsStore) -> str:
    """The markdown table of what the finished runs cost, per experiment and agent: agent-steps, worker seconds
    (the runs' shares of their batches' wall time) and agent-steps per worker second; a last row for all."""
    rows: dict[tuple[str, str], list[float]] = {}
    for r in store.runs():
        if r["status"] == "finished":
            cost = rows.setdefault((r["experiment"], r["agent"]), [0, 0, 0.0])
            cost[0], cost[1], cost[2] = cost[0] + 1, cost[1] + r["steps"], cost[2] + r["seconds"]
    lines = [
        "| experiment | agent | runs | agent-steps | worker seconds | agent-steps per worker second |",
        "|---|---|---|---|---|---|",
    ]
    total = [0, 0, 0.0]
    for (experiment, agent), (runs, steps, seconds) in rows.items():
        lines.append(f"| {experiment} | {agent} | {runs} | {steps:,} | {_seconds(seconds)} | {_rate(steps, seconds)} |")
        total = [total[0] + runs, total[1] + steps, total[2] + seconds]
    runs, steps, seconds = total
    lines.append(f"| all | | {runs} | {steps:,} | {_seconds(seconds)} | {_rate(steps, seconds)} |")
    return "\n".join(lines)


def _rate(steps: int, seconds: float) -> str:
    return f"{steps / seconds:,.0f}" if seconds > 0 else "-"


def unfinished_section(store: ResultsStore) -> list[str]:
    """The units with runs not finished: started and never finished (in flight, or killed), stopped, or failed,
    and registered units with no run at all; their scores are left out of every table and claim."""
    counts: dict[tuple[str, str], dict[str, int]] = {}
    errors: dict[tuple[str, str], str] = {}
    for r in store.runs():
        key = (r["experiment"], r["agent"])
        status = f"stopped ({r['error']})" if r["status"] == "stopped" and r.get("error") else r["status"]
        counts.setdefault(key, {}).setdefault(status, 0)
        counts[key][status] += 1
        if r["status"] == "failed" and r.get("error"):
            errors.setdefault(key, str(r["error"]).splitlines()[0][:200])
    for name in store.experiments():
        for agent, _ in store.agents(name):
            counts.setdefault((name, agent), {})
    lines = []
    for key, by in counts.items():
        if set(by) != {"finished"}:
            what = ", ".join(f"{n} {status}" for status, n in sorted(by.items())) or "no run started"
            why = f"; first error: {errors[key]}" if key in errors else ""
            lines.append(f"- {key[0]} {key[1]}: {what}{why}")
    if not lines:
        return []
    note = (
        "These units have runs that did not finish: `running` ones were started and never finished (in flight, or "
        "killed outright), `stopped` ones were interrupted (Ctrl-C) or terminated (SIGTERM), `failed` ones raised. "
        "Their scores are not in any table or claim; running the same "
        "command again resumes them."
    )
    return ["## Unfinished runs", "", note, "", *lines, ""]


def _settings(store: ResultsStore) -> list[str]:
    lines = []
    for name in store.experiments():
        c = store.experiment_config(name) or {}
        if c.get("kind") == "complexity":
            lines.append(f"- **{name}**: planner timings (see the complexity figure)")
            continue
        if "variant" not in c:  # a task other than the mazes
            options = ", ".join(f"{k}={v}" for k, v in (c.get("options") or {}).items())
            lines.append(
                f"- **{name}**: {c.get('env')}{f' ({options})' if options else ''}, {c.get('states')} states, "
                f"{c.get('model')} model, time-out {c.get('max_steps')} steps, {c.get('episodes')} episodes"
            )
        else:
            lines.append(_maze_settings(name, c))
        for agent, cfg in store.agents(name):
            options = ", ".join(f"{k}={v}" for k, v in cfg.get("options", {}).items()) or "preset defaults"
            lines.append(f"  - {agent}: {cfg.get('preset')} preset, {options}; moved goal {cfg.get('goal')}")
    return lines


def _maze_settings(name: str, c: dict) -> str:
    move = (
        f"goal moves every {c['goal_change_every']} episodes ({c.get('goal_change', 'discovered')})"
        if c.get("goal_change_every")
        else "fixed goal"
    )
    return (
        f"- **{name}**: {c.get('env')} {c.get('variant')}, goal cell {c.get('goal')}, {move}, step penalty "
        f"{c.get('step_penalty'):g}, time-out {c.get('max_steps')} steps, {c.get('episodes')} episodes"
    )


_COST_NOTE = (
    "What the runs cost: a batch's wall time is shared among its runs (each stretch split evenly among the runs "
    "still running), so the worker seconds of an experiment add up to the time its batches kept a worker busy; "
    "with several workers the wall time is about their sum over the number of workers. A batch is timed from its "
    "first step: building its agents is left out, and a worker's first batch includes loading the compiled kernels "
    "from their disk cache (or compiling them, on a machine whose cache is cold, as on a first run)."
)


def write_report(
    store: ResultsStore,
    path: str | Path,
    figures: Mapping[str, Sequence[Path]],
    *,
    title: str,
    beside: Sequence[ResultsStore] = (),
    force: bool = False,
) -> Path:
    """Write the report to ``path`` (atomically: a full disk raises one ``ConfigError`` and leaves the report there
    before as it was) and return it; ``figures`` are the PNG/SVG paths by figure, ``beside`` other stores whose
    claims to set beside this one's (the other preset's). ``path`` may not be the store, a directory, a link, a
    device or a FIFO, nor (without ``force``) a SQLite database: one ``ConfigError``, before anything is written."""
    path = refuse_to_replace(path, field="out", force=force, protect=store.path)
    pngs = [p for paths in figures.values() for p in paths if Path(p).suffix == ".png"]
    parts = [
        f"# {title}",
        "",
        f"dpefe {__version__}, {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, on {platform.platform()} with "
        f"{os.cpu_count()} cpus. Every number and figure below is read from `{store.path.name}` beside this file"
        + (", the stores named beside it" if beside else "")
        + " and the published code's saved scores.",
        "",
    ]
    parts += claims_section(store, beside)
    parts += published_section(store)
    parts += ["## Scores", "", "Mean total score per episode over seeds, ± its standard error.", "", score_table(store)]
    parts += ["", "## Computation", "", _COST_NOTE, "", cost_table(store), ""]
    parts += unfinished_section(store)
    parts += ["## Figures", ""]
    for png in pngs:
        rel = os.path.relpath(png, path.parent)
        parts += [f"![{Path(png).stem}]({rel})", ""]
    parts += ["## Settings", "", *_settings(store), ""]
    with replacing(path, field="out", force=force) as tmp:
        tmp.write_text("\n".join(parts))
    return path
