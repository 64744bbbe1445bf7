"""The reproduction report, ``report.md``, written from a results store alone: the settings, the figures, a
table of scores and how each of the paper's claims came out on the stored numbers.

The table gives, per experiment and agent, the mean total score of episodes 1, 10, 11 and the last (50 in the
paper's runs) and the mean of the last ten episodes (41-50), each with its standard error over seeds. The claims
(:data:`CLAIMS`) are tested with explicit rules, given in the report beside each outcome.
"""

from __future__ import annotations

import os
import platform
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..version import __version__
from .files import replacing
from .store import ResultsStore
from .summary import AgentSummary, summarise

__all__ = ["write_report", "score_table", "cost_table", "judge_claims", "Claim"]

#: How many standard errors two means may differ by and still be "at par".
PAR_SE = 2.0


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and how it came out: ``held`` is True, False or None (not measured)."""

    text: str
    rule: str
    held: bool | None
    evidence: str


def _summaries(store: ResultsStore) -> dict[str, dict[str, AgentSummary]]:
    out = {}
    for name in store.experiments():
        found = {s.agent: s for s in summarise(store, name)}
        if found:
            out[name] = found
    return out


def _cell(mean: float, se: float) -> str:
    return f"{mean:.3f} ± {se:.3f}"


def score_table(store: ResultsStore) -> str:
    """The markdown table of mean scores (± standard error over seeds) per experiment and agent."""
    lines = [
        "| experiment | agent | seeds | episode 1 | episode 10 | episode 11 | last episode | last 10 episodes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, agents in _summaries(store).items():
        for label, s in agents.items():
            E = s.score.shape[1]
            cells = [_cell(*s.window(e, e)) if e <= E else "-" for e in (1, 10, 11)]
            last = f"{_cell(*s.window(E, E))} (ep. {E})"
            tail = f"{_cell(*s.window(max(1, E - 9), E))} (eps. {max(1, E - 9)}-{E})"
            lines.append(f"| {name} | {label} | {s.seeds} | " + " | ".join(cells) + f" | {last} | {tail} |")
    return "\n".join(lines)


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
        lines.append(f"| {experiment} | {agent} | {runs} | {steps:,} | {seconds:,.0f} | {_rate(steps, seconds)} |")
        total = [total[0] + runs, total[1] + steps, total[2] + seconds]
    runs, steps, seconds = total
    lines.append(f"| all | | {runs} | {steps:,} | {seconds:,.0f} | {_rate(steps, seconds)} |")
    return "\n".join(lines)


def _rate(steps: int, seconds: float) -> str:
    return f"{steps / seconds:,.0f}" if seconds > 0 else "-"


def _mean_se(s: AgentSummary, episodes: Sequence[int]) -> tuple[float, float]:
    """Mean over ``episodes`` (0-based) of each seed's scores, then mean and standard error over seeds."""
    per_seed = np.nanmean(s.score[:, list(episodes)], axis=1)
    se = float(np.std(per_seed, ddof=1) / np.sqrt(per_seed.size)) if per_seed.size > 1 else 0.0
    return float(np.mean(per_seed)), se


def _last10(s: AgentSummary) -> tuple[float, float]:
    E = s.score.shape[1]
    return _mean_se(s, range(max(0, E - 10), E))


def _fixed_goal_par(found: Mapping[str, dict[str, AgentSummary]], configs: Mapping[str, dict]) -> Claim:
    rule = f"mean of the last 10 episodes of DPEFE >= Dyna-Q's - {PAR_SE:g} combined standard errors, every maze"
    text = "DPEFE performs at par with Dyna-Q on the fixed-goal mazes"
    parts, verdicts = [], []
    for name, agents in found.items():
        if configs[name].get("goal_change_every") or not {"dpefe", "dyna-q"} <= set(agents):
            continue
        (d, dse), (q, qse) = _last10(agents["dpefe"]), _last10(agents["dyna-q"])
        ok = d >= q - PAR_SE * np.hypot(dse, qse)
        verdicts.append(ok)
        parts.append(f"{name}: DPEFE {_cell(d, dse)}, Dyna-Q {_cell(q, qse)} ({'at par or ahead' if ok else 'behind'})")
    return Claim(text, rule, all(verdicts) if verdicts else None, "; ".join(parts) or "no fixed-goal experiment")


def _goal_change_ahead(found: Mapping[str, dict[str, AgentSummary]], configs: Mapping[str, dict]) -> Claim:
    rule = "mean score over all episodes of DPEFE above every other agent's by more than 2 combined standard errors"
    text = "DPEFE does better than the others when the goal moves every 10 episodes"
    parts, verdicts = [], []
    for name, agents in found.items():
        if not configs[name].get("goal_change_every") or "dpefe" not in agents:
            continue
        E = agents["dpefe"].score.shape[1]
        d, dse = _mean_se(agents["dpefe"], range(E))
        others = {a: _mean_se(s, range(E)) for a, s in agents.items() if a != "dpefe"}
        ok = all(d - m > PAR_SE * np.hypot(dse, se) for m, se in others.values())
        verdicts.append(ok)
        rest = ", ".join(f"{a} {_cell(m, se)}" for a, (m, se) in others.items())
        parts.append(f"{name}: DPEFE {_cell(d, dse)}; {rest} ({'ahead' if ok else 'not ahead of all'})")
    return Claim(text, rule, all(verdicts) if verdicts else None, "; ".join(parts) or "no goal-change experiment")


def _aif_behind(found: Mapping[str, dict[str, AgentSummary]], configs: Mapping[str, dict]) -> Claim:
    rule = "AIF (T = 1): last 10 episodes above its first 10 (improving) and below DPEFE's last 10, every maze"
    text = "AIF (T = 1) improves over the episodes but stays behind DPEFE"
    parts, verdicts = [], []
    for name, agents in found.items():
        if not {"dpefe", "aif-t1"} <= set(agents):
            continue
        s = agents["aif-t1"]
        first, _ = _mean_se(s, range(min(10, s.score.shape[1])))
        last, lse = _last10(s)
        d, dse = _last10(agents["dpefe"])
        ok = last > first and last < d
        verdicts.append(ok)
        parts.append(f"{name}: AIF first 10 {first:.3f}, last 10 {_cell(last, lse)}, DPEFE last 10 {_cell(d, dse)}")
    return Claim(text, rule, all(verdicts) if verdicts else None, "; ".join(parts) or "no experiment with both")


def _q_slowest(found: Mapping[str, dict[str, AgentSummary]], configs: Mapping[str, dict]) -> Claim:
    rule = (
        "mean score of the episodes after each goal change (all episodes from the first change on): Q-learning "
        "lowest of the learning agents (DPEFE, Dyna-Q, AIF (T = 1), Q-learning)"
    )
    text = "Q-learning recovers slowest after a goal change"
    parts, verdicts = [], []
    for name, agents in found.items():
        K = configs[name].get("goal_change_every")
        learners = {a: s for a, s in agents.items() if a in ("dpefe", "dyna-q", "aif-t1", "q-learning")}
        E = next(iter(agents.values())).score.shape[1]
        if not K or "q-learning" not in learners or len(learners) < 2 or E <= K:
            continue
        after = {a: _mean_se(s, range(K, E)) for a, s in learners.items()}
        ok = min(after, key=lambda a: after[a][0]) == "q-learning"
        verdicts.append(ok)
        parts.append(f"{name} (episodes {K + 1}-{E}): " + ", ".join(f"{a} {_cell(*v)}" for a, v in after.items()))
    return Claim(text, rule, all(verdicts) if verdicts else None, "; ".join(parts) or "no goal change measured")


CLAIMS = (_fixed_goal_par, _goal_change_ahead, _aif_behind, _q_slowest)


def judge_claims(store: ResultsStore) -> list[Claim]:
    """Each claim of the paper (:data:`CLAIMS`) tested on the stored scores."""
    found = _summaries(store)
    configs = {name: store.experiment_config(name) or {} for name in found}
    return [claim(found, configs) for claim in CLAIMS]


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
    "with several workers the wall time is about their sum over the number of workers."
)


def write_report(store: ResultsStore, path: str | Path, figures: Mapping[str, Sequence[Path]], *, title: str) -> Path:
    """Write the report to ``path`` (atomically: a full disk raises one ``ConfigError`` and leaves the report there
    before as it was) and return it; ``figures`` are the PNG/SVG paths by figure."""
    path = Path(path)
    pngs = [p for paths in figures.values() for p in paths if Path(p).suffix == ".png"]
    verdict = {True: "**held**", False: "**not held**", None: "not measured"}
    parts = [
        f"# {title}",
        "",
        f"dpefe {__version__}, {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, on {platform.platform()} with "
        f"{os.cpu_count()} cpus. Every number and figure below is read from `{store.path.name}` beside this file.",
        "",
        "## The paper's claims on these numbers",
        "",
    ]
    for claim in judge_claims(store):
        parts += [f"- {claim.text}: {verdict[claim.held]}. Rule: {claim.rule}. {claim.evidence}.", ""]
    parts += ["## Scores", "", "Mean total score per episode over seeds, ± its standard error.", "", score_table(store)]
    parts += ["", "## Computation", "", _COST_NOTE, "", cost_table(store)]
    parts += ["", "## Figures", ""]
    for png in pngs:
        rel = os.path.relpath(png, path.parent)
        parts += [f"![{Path(png).stem}]({rel})", ""]
    parts += ["## Settings", "", *_settings(store), ""]
    with replacing(path, field="out") as tmp:
        tmp.write_text("\n".join(parts))
    return path
