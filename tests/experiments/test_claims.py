"""The report's answer to the paper: each claim's rule on hand-made stores whose outcome is known, the published
scores as shipped, the table of ours against them, the published curves in the figures, and the reference preset's
settings against the published scripts'."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dpefe import paper_task
from dpefe._src.experiments.agents import build_agent, reference_learns_timeout
from dpefe._src.experiments.catalogue import paper_experiments
from dpefe._src.experiments.figures import _draw_performance
from dpefe._src.experiments.published import (
    NOT_REPRODUCIBLE,
    PUBLISHED_FILE,
    PUBLISHED_SETTINGS,
    published_scores,
)
from dpefe._src.experiments.report import (
    CLAIMS,
    claims_section,
    judge_claims,
    published_table,
    unfinished_section,
    write_report,
)
from dpefe._src.experiments.results import EpisodeRow
from dpefe._src.experiments.store import ResultsStore

SHARED = Path(__file__).resolve().parents[3] / "shared" / "published" / "scores.json"
SEEDS, EPISODES = 8, 50


def scores(level, *, first=None, spread=0.05, seed=0):
    """``[SEEDS, EPISODES]`` scores around ``level`` (episodes 1-10 around ``first`` when given)."""
    rng = np.random.default_rng(seed)
    out = level + spread * rng.standard_normal((SEEDS, EPISODES))
    if first is not None:
        out[:, :10] = first + spread * rng.standard_normal((SEEDS, 10))
    return out


def make_store(path, experiments, *, config=None):
    """A store holding ``{experiment: {agent: scores [seeds, episodes]}}`` as finished runs."""
    store = ResultsStore(path)
    for name, agents in experiments.items():
        store.register_experiment(name, {"env": "maze-11x11", "max_steps": 10_000, "step_penalty": -1e-3,
                                         "episodes": EPISODES, **(config or {})})  # fmt: skip
        for agent, table in agents.items():
            store.register_agent(name, agent, {"preset": "paper"})
            for seed, row in enumerate(table):
                episodes = [EpisodeRow(e, 20, float(x), True) for e, x in enumerate(row)]
                store.write_run(name, agent, seed, episodes, seconds=0.01)
    return store


def verdicts(store, extension=False):
    return [c.held for c in judge_claims(store, extension=extension)]


FIXED = ("paper/det-11x11", "paper/stoch-11x11", "paper/stoch-21x21")
MOVING = "paper/stoch-21x21-goal-change"


def paper_like(tmp_path, **changes):
    """Scores in which every claim holds as the paper states it; ``changes`` replace agents' scores."""
    fixed = {"dpefe": scores(9.95, first=7.0), "dyna-q": scores(9.98, first=9.5), "aif-t1": scores(9.4, first=8.0)}
    moving = {
        "dpefe": scores(9.4, first=7.0), "dyna-q": scores(9.0, first=9.5), "aif-t1": scores(4.0, first=8.5),
        "q-learning": scores(-2.0, first=9.2), "random": scores(5.9),
    }  # fmt: skip
    exps = {name: dict(fixed) for name in FIXED} | {MOVING: moving}
    for key, table in changes.items():
        name, agent = key.split(":")
        exps[name][agent] = table
    return make_store(tmp_path, exps)


def test_every_claim_holds_on_scores_shaped_as_the_paper_states(tmp_path):
    assert verdicts(paper_like(tmp_path)) == [True, True, True, True]
    assert verdicts(paper_like(tmp_path), extension=True) == [None] * 4  # no 31x31 experiment


def test_at_par_allows_a_tenth_of_a_point_and_no_more(tmp_path):
    near = paper_like(tmp_path / "near", **{"paper/stoch-11x11:dpefe": scores(9.90, first=7.0)})  # 0.08 below
    far = paper_like(tmp_path / "far", **{"paper/stoch-11x11:dpefe": scores(9.70, first=7.0)})  # 0.28 below
    assert verdicts(near)[0] is True and verdicts(far)[0] is False
    assert "paper/stoch-11x11: episodes 41-50: DPEFE 9.7" in judge_claims(far)[0].evidence


def test_even_better_is_judged_after_the_first_goal_change_only(tmp_path):
    # DPEFE far behind Dyna-Q before the first change, ahead after it: "even better when goals move"
    ahead_late = scores(9.4, first=2.0)
    assert verdicts(paper_like(tmp_path / "a", **{f"{MOVING}:dpefe": ahead_late}))[1] is True
    level = paper_like(tmp_path / "b", **{f"{MOVING}:dpefe": scores(9.0, first=7.0)})  # level with Dyna-Q
    assert verdicts(level)[1] is False


def test_aif_must_improve_where_the_goal_is_fixed_and_trail_dpefe_everywhere(tmp_path):
    flat = paper_like(tmp_path / "flat", **{"paper/det-11x11:aif-t1": scores(9.4, first=9.6)})  # worse at the end
    level = paper_like(tmp_path / "level", **{"paper/stoch-21x21:aif-t1": scores(9.95, first=8.0)})  # = DPEFE
    assert verdicts(flat)[2] is False and "does not improve" in judge_claims(flat)[2].evidence
    assert verdicts(level)[2] is False and "not behind DPEFE" in judge_claims(level)[2].evidence
    # where the goal moves, AIF's falling scores are not held against it (the paper's figure shows them fall)
    assert "(goal moves: not judged), behind DPEFE" in judge_claims(paper_like(tmp_path / "ok"))[2].evidence


def test_q_learning_must_trail_both_random_and_aif_after_the_goal_moves(tmp_path):
    above_random = paper_like(tmp_path / "r", **{f"{MOVING}:q-learning": scores(6.5, first=9.2)})
    above_aif_only = paper_like(tmp_path / "a", **{f"{MOVING}:q-learning": scores(4.8, first=9.2),
                                                   f"{MOVING}:random": scores(5.9)})  # fmt: skip
    assert verdicts(above_random)[3] is False and "not below random" in judge_claims(above_random)[3].evidence
    assert verdicts(above_aif_only)[3] is False and "not below AIF" in judge_claims(above_aif_only)[3].evidence


def test_the_31x31_maze_is_judged_as_an_extension_by_the_same_rules(tmp_path):
    store = make_store(tmp_path, {"paper/stoch-31x31": {"dpefe": scores(9.0), "dyna-q": scores(9.95)}})
    assert verdicts(store) == [None] * 4  # the paper's figures hold no 31x31 experiment
    assert verdicts(store, extension=True)[0] is False


def test_the_claims_section_sets_the_published_outcome_and_other_stores_beside(tmp_path):
    ours = paper_like(tmp_path / "ours", **{f"{MOVING}:aif-t1": scores(-6.0, first=8.5)})  # AIF below Q-learning
    other = paper_like(tmp_path / "other")
    text = "\n".join(claims_section(ours, [other]))
    assert "| this store (paper preset) |" in text and "| published code (saved scores) |" in text
    assert f"| `{other.path.parent}` (paper preset) |" in text
    assert text.count("Rule: ") == 2 * len(CLAIMS)  # the paper's claims and the 31x31 extension
    # the Q-learning claim fails here and holds on the others: the report says which setting bears on it
    block = text[text.index("### 4.") : text.index("## The 31x31 maze")]
    assert "**not held**" in block and "The outcomes differ" in block and "C = softmax(c)" in block


def test_the_published_scores_load_as_shipped_with_hand_checked_first_episodes():
    published = published_scores()
    assert set(published) == set(PUBLISHED_SETTINGS)
    assert all(set(agents) == {"dpefe", "aif-t1", "dyna-q", "q-learning", "random"} for agents in published.values())
    # the mean first-episode score of a few rows, read off the saved summary by hand
    for (name, agent), (runs, first) in {
        ("paper/det-11x11", "dpefe"): (100, 7.2287),
        ("paper/stoch-21x21", "aif-t1"): (25, 8.5602),
        ("paper/stoch-21x21-goal-change", "q-learning"): (100, 8.6681),
        ("paper/stoch-31x31", "dpefe"): (25, 3.1872),
        ("paper/stoch-31x31-goal-change", "random"): (100, 2.3672),
    }.items():
        row = published[name][agent]
        assert row.runs == runs and row.episodes == 50 and row.mean[0] == pytest.approx(first, abs=5e-5)
    # a window's mean, and its standard error with the episodes taken as uncorrelated
    row = published["paper/stoch-31x31"]["dpefe"]
    mean, se = row.window(41, 50)
    assert mean == pytest.approx(np.mean(row.mean[40:])) and mean == pytest.approx(9.046, abs=5e-4)
    assert se == pytest.approx(np.sqrt(np.sum(row.std[40:] ** 2)) / (10 * 5)) and se == pytest.approx(0.221, abs=1e-3)


@pytest.mark.skipif(not SHARED.is_file(), reason="the published summary is not beside the project")
def test_the_package_ships_the_published_summary_unchanged():
    assert json.loads(PUBLISHED_FILE.read_text()) == json.loads(SHARED.read_text())


def test_the_table_of_ours_against_the_published(tmp_path):
    published = published_scores()

    def like(name, agent, shift=0.0):
        row = published[name][agent]
        return np.broadcast_to(row.mean + shift, (SEEDS, EPISODES)) + 0.01 * np.random.default_rng(1).standard_normal(
            (SEEDS, EPISODES)
        )

    store = make_store(tmp_path, {
        "paper/stoch-11x11": {"dyna-q": like("paper/stoch-11x11", "dyna-q"),
                              "dpefe": like("paper/stoch-11x11", "dpefe", -1.0)},
        "paper/stoch-31x31": {"dpefe": like("paper/stoch-31x31", "dpefe", -2.0)},
        "own": {"dpefe": scores(9.0)},  # not a paper experiment: no row
    })  # fmt: skip
    table, departs = published_table(store)
    rows = {tuple(c.strip() for c in line.strip("|").split("|")[:2]): line for line in table.splitlines()[2:]}
    expected = {("paper/stoch-11x11", "dyna-q"), ("paper/stoch-11x11", "dpefe"), ("paper/stoch-31x31", "dpefe")}
    assert set(rows) == expected
    assert rows["paper/stoch-11x11", "dyna-q"].endswith("| consistent |")
    assert "**departs**" in rows["paper/stoch-11x11", "dpefe"] and departs == ["paper/stoch-11x11 dpefe"]
    assert "not reproducible by the published code" in rows["paper/stoch-31x31", "dpefe"]
    assert ("paper/stoch-31x31", "dpefe") in NOT_REPRODUCIBLE


def test_a_shorter_time_out_than_the_published_is_not_judged(tmp_path):
    row = published_scores()["paper/stoch-11x11"]["dyna-q"]
    store = make_store(tmp_path, {"paper/stoch-11x11": {"dyna-q": np.broadcast_to(row.mean - 3, (SEEDS, EPISODES))}},
                       config={"max_steps": 2000})  # fmt: skip
    table, departs = published_table(store)
    assert departs == [] and "not judged: time-out 2,000 steps against the published 10,000" in table


def test_unfinished_runs_are_listed_and_left_out(tmp_path):
    store = paper_like(tmp_path)
    store.mark_running(MOVING, "dpefe", [100, 101], {})
    store.mark_running(MOVING, "random", [50], {})
    store.mark_failed(MOVING, "random", [50], "RuntimeError: out of memory")
    store.register_agent(MOVING, "si", {"preset": "paper"})
    lines = "\n".join(unfinished_section(store))
    assert f"- {MOVING} dpefe: {SEEDS} finished, 2 running" in lines
    assert f"- {MOVING} random: 1 failed, {SEEDS} finished; first error: RuntimeError: out of memory" in lines
    assert f"{MOVING} aif-t1" not in lines  # all its runs finished
    assert f"- {MOVING} si: no run started" in lines
    text = write_report(store, tmp_path / "report.md", {}, title="t").read_text()
    assert "## Unfinished runs" in text


def test_a_paper_experiments_figure_overlays_the_published_curves(tmp_path):
    store = paper_like(tmp_path)
    fig = _draw_performance(store, MOVING)
    lines = {line.get_gid(): line for line in fig.axes[0].get_lines()}
    for agent in ("dpefe", "dyna-q", "aif-t1", "q-learning", "random"):
        published = lines[f"published:{agent}"]
        assert published.get_linestyle() == "--" and published.get_color() == lines[agent].get_color()
        np.testing.assert_allclose(published.get_ydata(), published_scores()[MOVING][agent].mean)
    own = make_store(tmp_path / "own", {"own": {"dpefe": scores(9.0)}})
    gids = [str(line.get_gid()) for line in _draw_performance(own, "own").axes[0].get_lines()]
    assert not [g for g in gids if g.startswith("published")]


# The published scripts' settings per experiment (main/<folder>/trial_*.py and the environment class), written
# out by hand from the scripts: (step penalty, time-out, AIF's e, learns a timed-out step: DPEFE, AIF).
PUBLISHED_SCRIPTS = {
    "paper/det-11x11": (-1e-3, 10_000, 12_000.0, True, False),  # 1_det_grid_100states: loops 15000 / 10000
    "paper/stoch-11x11": (-1e-3, 10_000, 12_000.0, True, False),  # 2_stoch_grid_100states
    "paper/stoch-21x21": (-0.5e-3, 20_000, 30_000.0, False, False),  # 3_stoch_grid_400states (e not published)
    "paper/stoch-21x21-goal-change": (-1e-3, 10_000, 40_000.0, True, True),  # 4_...: env re-made with defaults
    "paper/stoch-31x31": (-0.25e-3, 40_000, 80_000.0, False, False),  # 5_stoch_grid_900states
    "paper/stoch-31x31-goal-change": (-0.25e-3, 40_000, 40_000.0, False, False),  # 6_stoch_grid_gc10_900states
}


@pytest.mark.parametrize("name", list(PUBLISHED_SCRIPTS))
def test_the_reference_preset_takes_the_published_scripts_settings(name):
    penalty, limit, e, dpefe_learns, aif_learns = PUBLISHED_SCRIPTS[name]
    assert PUBLISHED_SETTINGS[name] == (penalty, limit)
    (exp,) = paper_experiments(name, "reference")
    task = exp.task()
    assert (task.step_penalty, task.max_steps) == (penalty, limit)
    assert exp.seeds == 100 and exp.episodes == 50
    if exp.stochastic:
        assert task.variant.value == "reference"
    aif = build_agent("aif-t1", task, [0], preset="reference")
    assert aif.config.e == e and aif.config.learn_timeout is aif_learns
    assert (aif.config.alpha, aif.config.initial_alpha, aif.config.initial_alpha_steps) == (1.0, 1024.0, 100)
    assert aif.config.learning_rate == 1e10 and aif.config.preference_map.value == "normalise"
    assert reference_learns_timeout("dpefe", task) is dpefe_learns
    dpefe = build_agent("dpefe", paper_task("maze-11x11", stochastic=True, noise="reference"), [0], preset="reference")
    cfg = dpefe.config
    assert (cfg.alpha, cfg.horizon, cfg.replan.value, cfg.beyond_horizon.value) == (1024.0, 79, "episode", "random")
