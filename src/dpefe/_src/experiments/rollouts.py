"""Compiled rollouts for the runner: agent and environment pairs whose steps run, run by run, in one compiled loop.

The paper's agents on a grid world's vector env (:class:`~dpefe.GridWorldVectorEnv`) have one: AIF (T = 1) and
DPEFE (the classes themselves, on the sparse engine), Q-learning, Dyna-Q and the random agent. The loops are
:mod:`dpefe._src.kernels.rollout`; they give the rows the runner's batch steps give. DPEFE's runs stop at each
decision whose plan is stale, and the runs waiting are planned together in one call. The forward planners (CAIF,
SI) are stepped by the runner: their time goes to planning, not to per-step calls.
"""

from __future__ import annotations

import numpy as np

__all__ = ["compiled_rollout", "GridRollout", "AIFGridRollout", "DPEFEGridRollout", "TabularGridRollout"]

#: Agent-steps per call of the compiled loop, shared by the runs advanced (a call then takes about 0.1 s, so the
#: heartbeat and a Ctrl-C are never far off).
STEPS_PER_CALL = 100_000


def compiled_rollout(env, agent, *, tally, heartbeat, actions: np.ndarray):
    """The compiled rollout of ``agent`` on ``env``, or None when the pair has none (the runner then steps the
    batch through ``act``, ``step`` and ``observe``)."""
    from ..agents.aif import AIFT1Agent
    from ..agents.baselines import DynaQAgent, QLearningAgent, RandomAgent
    from ..agents.dpefe import DPEFEAgent
    from ..agents.engines import SparseEngine
    from ..envs.vector import GridWorldVectorEnv

    if type(env) is not GridWorldVectorEnv:
        return None
    kind = type(agent)  # a subclass may change any step, so it is stepped by the runner
    sparse = isinstance(getattr(agent, "engine", None), SparseEngine) and not agent.config.learn_terminal
    if kind is AIFT1Agent and sparse:
        return AIFGridRollout(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)
    if kind is DPEFEAgent and sparse:
        return DPEFEGridRollout(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)
    if kind in (QLearningAgent, DynaQAgent, RandomAgent):
        return TabularGridRollout(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)
    return None


class GridRollout:
    """What every rollout on a grid world's copies shares: the copies' arrays, the tally, the calls' exits."""

    def __init__(self, env, agent, *, tally, heartbeat, actions: np.ndarray) -> None:
        from numba import get_num_threads

        self.env, self.agent, self.copies = env, agent, env.copies
        self.tally, self.heartbeat, self.actions = tally, heartbeat, actions
        self.rewards = np.zeros(agent.num_runs)
        self._threads = get_num_threads
        task = self.copies.task
        exp_goal, exp_penalty = np.exp(np.array([task.goal_reward, task.step_penalty], dtype=float))
        self._world = (
            self.copies.on_observation, int(env.max_steps or 0), float(task.goal_reward), float(task.step_penalty),
            float(exp_goal), float(exp_penalty),
        )  # fmt: skip

    def advance(self, active: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """Advance the runs ``active`` until each has ended an episode, run short of uniforms or of slots, or taken
        its share of :data:`STEPS_PER_CALL`: ``(runs whose episode ended, (success, terminated, truncated) [N])``,
        as the runner's batch step returns them."""
        from ..kernels import rollout

        copies = self.copies
        env = (copies.position, copies.observation, copies.goal, copies.terminated, copies.truncated, copies.elapsed)
        tally = (self.tally.steps, self.tally.score, self.actions, self.rewards)
        out = tuple(np.zeros(active.size, dtype=np.int64) for _ in range(3))
        budget = max(16, STEPS_PER_CALL // active.size)
        self._call(active, budget, env, tally, out)
        status, taken, _ = out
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

    def _call(self, active: np.ndarray, budget: int, env: tuple, tally: tuple, out: tuple) -> None:
        raise NotImplementedError

    def _replan(self, rows: np.ndarray) -> None:
        """Plan the runs stopped at a decision with a stale plan (DPEFE only)."""


class AIFGridRollout(GridRollout):
    """AIF (T = 1) on a grid world's copies (:func:`dpefe._src.kernels.rollout.advance_aif_grid`)."""

    def __init__(self, env, agent, *, tally, heartbeat, actions: np.ndarray) -> None:
        from ..agents.aif import PreferenceMap

        super().__init__(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)
        cfg, engine = agent.config, agent.engine
        lik = engine.likelihood
        learn = engine.counts is not None
        self._settings = (
            learn, engine.lr, engine.a_kind, engine.tol, lik.kind, bool(cfg.ambiguity),
            float(cfg.novelty) if learn else 0.0, float(cfg.alpha),
            -1.0 if cfg.initial_alpha is None else float(cfg.initial_alpha), int(cfg.initial_alpha_steps),
            learn and engine.refresh_each_step, float(cfg.replan_tolerance),
            cfg.preference_map is PreferenceMap.NORMALISE, bool(cfg.reference_rule), float(cfg.e),
            float(np.exp(np.array([1.0]))[0]), float(lik.h.sum()), bool(cfg.learn_timeout),
        )  # fmt: skip
        self._likelihood = (engine.a_rows, lik.csc, lik.h)
        self._log_E = np.ascontiguousarray(agent.log_E, dtype=float)

    def _call(self, active: np.ndarray, budget: int, env: tuple, tally: tuple, out: tuple) -> None:
        from ..kernels import rollout

        agent, engine, copies = self.agent, self.agent.engine, self.copies
        counts = engine.counts if engine.counts is not None else engine.model
        rollout.advance_aif_grid(
            active, budget, self._threads(), engine.belief, engine.arrays(engine.model), engine.arrays(counts),
            agent.compiled_runs(), self._settings, self._log_E, *self._likelihood, agent.random.arrays, env,
            copies.tables, self._world, copies.streams.arrays, tally, out,
        )  # fmt: skip


class TabularGridRollout(GridRollout):
    """Q-learning, Dyna-Q or the random agent on a grid world's copies
    (:func:`dpefe._src.kernels.rollout.advance_tabular_grid`)."""

    def __init__(self, env, agent, *, tally, heartbeat, actions: np.ndarray) -> None:
        from ..agents.baselines import RandomAgent, TieBreak, no_model
        from ..kernels import rollout

        super().__init__(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)
        if isinstance(agent, RandomAgent):
            self._kind, self._settings = rollout.RANDOM, (0.0, False, False, 0.0, 0.0, 0)
            self._Q, self._obs = np.zeros((0, 1, 1)), np.zeros(0, dtype=np.intp)
            self._model = no_model()
            return
        cfg = agent.config
        self._kind = rollout.Q_LEARNING
        self._settings = (
            float(cfg.epsilon), cfg.tie_break is TieBreak.RANDOM, bool(cfg.terminal_bootstrap), float(cfg.step_size),
            float(cfg.discount), int(getattr(cfg, "planning_steps", 0)),
        )  # fmt: skip
        self._Q, self._obs, self._model = agent.Q, agent.obs, agent.replay_model()

    def _call(self, active: np.ndarray, budget: int, env: tuple, tally: tuple, out: tuple) -> None:
        from ..kernels import rollout

        copies = self.copies
        rollout.advance_tabular_grid(
            active, budget, self._threads(), self._kind, self._Q, self._obs, self._settings, self._model,
            self.agent.random.arrays, env, copies.tables, self._world, copies.streams.arrays, tally, out,
        )  # fmt: skip


class DPEFEGridRollout(GridRollout):
    """DPEFE on a grid world's copies between its plans (:func:`dpefe._src.kernels.rollout.advance_dpefe_grid`)."""

    def __init__(self, env, agent, *, tally, heartbeat, actions: np.ndarray) -> None:
        from ..agents.dpefe import BeyondHorizon, Replan
        from ..kernels import rollout
        from ..maths import LOG_FLOOR

        super().__init__(env, agent, tally=tally, heartbeat=heartbeat, actions=actions)
        cfg, engine = agent.config, agent.engine
        learn = engine.counts is not None
        replan = {Replan.RECEDING: rollout.RECEDING, Replan.MODEL_CHANGE: rollout.MODEL_CHANGE,
                  Replan.EPISODE: rollout.EPISODE}[cfg.replan]  # fmt: skip
        # The constants of ActiveInferenceAgent._learn_preferences, as numpy computes them there.
        self._constants = (float(-np.log(agent.num_obs)), float(np.log(np.maximum(np.array([0.0]), LOG_FLOOR))[0]))
        self._settings = (
            learn, engine.lr, engine.a_kind, engine.tol, float(cfg.alpha), learn and engine.refresh_each_step,
            float(cfg.replan_tolerance), replan, cfg.beyond_horizon is BeyondHorizon.RANDOM, bool(cfg.learn_timeout),
        )  # fmt: skip
        self._log_E = np.ascontiguousarray(agent.log_E, dtype=float)
        self._deciding = np.zeros(agent.num_runs, dtype=bool)

    def _call(self, active: np.ndarray, budget: int, env: tuple, tally: tuple, out: tuple) -> None:
        from ..kernels import rollout

        agent, engine, copies = self.agent, self.agent.engine, self.copies
        counts = engine.counts if engine.counts is not None else engine.model
        settings = (*self._settings, bool(agent.learns_goal), int(agent.config.goal_doubt), *self._constants)
        plans = agent.compiled_plans(self._deciding)
        rollout.advance_dpefe_grid(
            active, budget, self._threads(), engine.belief, engine.arrays(engine.model), engine.arrays(counts),
            agent.compiled_runs(), plans, settings, self._log_E, engine.a_rows, agent.random.arrays, env,
            copies.tables, self._world, copies.streams.arrays, tally, out,
        )  # fmt: skip

    def _replan(self, rows: np.ndarray) -> None:
        if rows.size:
            self.agent.refresh_plans(rows)
