"""Compiled rollouts for the runner: agent and environment pairs whose steps run, run by run, in one compiled loop.

The paper's agents on a grid world's vector env (:class:`~dpefe.GridWorldVectorEnv`) have one: AIF (T = 1) and
DPEFE (the classes themselves, on the sparse engine), Q-learning, Dyna-Q and the random agent. The loops are
:mod:`dpefe._src.kernels.rollout`; each takes the agent's compiled state (its public ``compiled_state()``, a
record of :mod:`dpefe._src.kernels.records`) and calls the rules the agent's own batch methods call, so they give
the rows the runner's batch steps give. DPEFE's runs stop at each decision whose plan is stale, and the runs
waiting are planned together in one call. The forward planners (CAIF, SI) are stepped by the runner: their time
goes to planning, not to per-step calls.
"""

from __future__ import annotations

import numpy as np

from ..kernels.records import GridRules, GridWorld, Stops, Stream, Tally
from ..threads import in_parallel
from .aif import AIFT1Agent
from .baselines import DynaQAgent, QLearningAgent, RandomAgent
from .dpefe import DPEFEAgent
from .engines import SparseEngine

__all__ = ["compiled_rollout", "GridRollout", "AIFGridRollout", "DPEFEGridRollout", "TabularGridRollout"]

#: Agent-steps per call of the compiled loop, shared by the runs advanced (a call then takes about 0.1 s, so the
#: heartbeat and a Ctrl-C are never far off).
STEPS_PER_CALL = 100_000


def compiled_rollout(env, agent, *, tally, heartbeat, actions: np.ndarray):
    """The compiled rollout of ``agent`` on ``env``, a grid world's vector env (:class:`~dpefe.GridWorldVectorEnv`,
    which the runner checks: agents know no environment class), or None when the agent has none (the runner then
    steps the batch through ``act``, ``step`` and ``observe``)."""
    if getattr(env, "copies", None) is None:
        return None
    rollout = _ROLLOUTS.get(type(agent))  # a subclass may change any step, so it is stepped by the runner
    if rollout is None or (rollout is not TabularGridRollout and not _sparse(agent)):
        return None
    return rollout(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)


def _sparse(agent) -> bool:
    """An active-inference agent on the sparse engine, learning no absorbing terminal states."""
    return isinstance(agent.engine, SparseEngine) and not agent.config.learn_terminal


class GridRollout:
    """What every rollout on a grid world's copies shares: the copies' arrays, the tally, the calls' exits."""

    #: One thread's seconds for a step of one run (``dpefe bench threads``), from which the runs are split into
    #: chunks (:func:`dpefe._src.threads.in_parallel`).
    step_seconds = 1e-6

    def __init__(self, env, agent, *, tally, heartbeat, actions: np.ndarray) -> None:
        self.env, self.agent, self.copies = env, agent, env.copies
        self.tally, self.heartbeat, self.actions = tally, heartbeat, actions
        self.rewards = np.zeros(agent.num_runs)
        self.steps_per_call = float(STEPS_PER_CALL)  # steps a run took in the last call (runs stop at plans, ends)
        copies = self.copies
        task = copies.task
        exp_goal, exp_penalty = np.exp(np.array([task.goal_reward, task.step_penalty], dtype=float))
        self.rules = GridRules(
            copies.tables, copies.on_observation, int(env.max_steps or 0), float(task.goal_reward),
            float(task.step_penalty), float(exp_goal), float(exp_penalty),
        )  # fmt: skip

    def advance(self, active: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """Advance the runs ``active`` until each has ended an episode, run short of uniforms or of slots, or taken
        its share of :data:`STEPS_PER_CALL`: ``(runs whose episode ended, (success, terminated, truncated) [N])``,
        as the runner's batch step returns them."""
        from ..kernels import rollout

        copies = self.copies
        world = GridWorld(copies.state, self.rules, Stream(*copies.streams.arrays))
        tally = Tally(self.tally.steps, self.tally.score, self.actions, self.rewards)
        out = Stops(*(np.zeros(active.size, dtype=np.int64) for _ in range(3)))
        budget, state = max(16, STEPS_PER_CALL // active.size), self.agent.compiled_state()
        work = active.size * min(budget, self.steps_per_call) * self.step_seconds
        in_parallel(lambda rows, stops: self._call(rows, budget, state, world, tally, stops), active, out, work)
        status, taken = out.status, out.taken
        self.steps_per_call = max(1.0, float(taken.mean()))  # the next call's work, as this one's
        self._replan(active[status == rollout.PLAN])
        self.agent.random.refill(active[status == rollout.AGENT_STREAM])
        copies.streams.refill(active[status == rollout.ENV_STREAM])
        ended = active[status == rollout.ENDED]
        grow = active[status == rollout.GROW]
        if grow.size:  # acted and moved; the agent's own observe grows the table and perceives
            term, trunc = copies.terminated[grow], copies.truncated[grow]
            self.agent.observe(self.actions[grow], copies.observation[grow], self.rewards[grow], term, trunc, grow)
            self.tally.step(grow, self.rewards[grow])
            ended = np.union1d(ended, grow[term | trunc])
        self.heartbeat.add(int(taken.sum()) + grow.size)
        return ended, (copies.terminated, copies.terminated, copies.truncated)

    def _call(self, rows: np.ndarray, budget: int, state: tuple, world: GridWorld, tally: Tally, out: Stops) -> None:
        """Advance the runs ``rows`` from the agent's compiled ``state`` (the compiled loop, without the GIL)."""
        raise NotImplementedError

    def _replan(self, rows: np.ndarray) -> None:
        """Plan the runs stopped at a decision with a stale plan (DPEFE only)."""


class AIFGridRollout(GridRollout):
    """AIF (T = 1) on a grid world's copies (:func:`dpefe._src.kernels.rollout.advance_aif_grid`)."""

    step_seconds = 3e-6

    def _call(self, rows, budget, state, world, tally, out) -> None:
        from ..kernels.rollout import advance_aif_grid

        advance_aif_grid(rows, budget, state, world, tally, out)


class TabularGridRollout(GridRollout):
    """Q-learning, Dyna-Q or the random agent on a grid world's copies
    (:func:`dpefe._src.kernels.rollout.advance_tabular_grid`)."""

    def __init__(self, env, agent, *, tally, heartbeat, actions: np.ndarray) -> None:
        super().__init__(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)
        self.step_seconds = 1e-7 + 3e-8 * agent.compiled_state().rule.replays  # Dyna-Q's replays

    def _call(self, rows, budget, state, world, tally, out) -> None:
        from ..kernels.rollout import advance_tabular_grid

        advance_tabular_grid(rows, budget, state, world, tally, out)


class DPEFEGridRollout(GridRollout):
    """DPEFE on a grid world's copies between its plans (:func:`dpefe._src.kernels.rollout.advance_dpefe_grid`)."""

    def __init__(self, env, agent, *, tally, heartbeat, actions: np.ndarray) -> None:
        super().__init__(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)
        self.deciding = np.zeros(agent.num_runs, dtype=bool)  # runs stopped at a decision to be planned

    def _call(self, rows, budget, state, world, tally, out) -> None:
        from ..kernels.rollout import advance_dpefe_grid

        advance_dpefe_grid(rows, budget, state, self.deciding, world, tally, out)

    def _replan(self, rows: np.ndarray) -> None:
        if rows.size:
            self.agent.refresh_plans(rows)


_ROLLOUTS = {
    AIFT1Agent: AIFGridRollout,
    DPEFEAgent: DPEFEGridRollout,
    QLearningAgent: TabularGridRollout,
    DynaQAgent: TabularGridRollout,
    RandomAgent: TabularGridRollout,
}
