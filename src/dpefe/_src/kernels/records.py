"""Named records at the boundary of the compiled kernels, as ``typing.NamedTuple``s.

numba compiles a NamedTuple as a tuple whose fields it reads by name, so a kernel takes one record where it took a
run of positional arrays, and a reader sees what each field is. The arrays are their owner's: a kernel updates
them in place. Scalars are Python ``bool``, ``int`` and ``float`` (numba compiles a kernel once per field types).

- Models and beliefs: :class:`TableArrays` (a column table), :class:`SharedLikelihood`, :class:`SparseBelief`,
  :class:`Perception` (what perception and learning read), :class:`EFETerms`.
- An agent's per-run state and its rules: :class:`Counters`, :class:`Desirability` (AIF's Z-learning),
  :class:`GoalState` (a goal learned by reaching it), :class:`DPEFEPlans`, :class:`DriftRule`, :class:`ZRule`,
  :class:`GoalRule`, :class:`ReplanRule`; gathered per agent as :class:`AIFState`, :class:`DPEFEState` and
  :class:`TabularState`.
- The world of a compiled rollout: :class:`CopyState`, :class:`GridRules`, :class:`Stream`, :class:`GridWorld`,
  and what it counts: :class:`Tally`, :class:`Stops`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "TableArrays",
    "SharedLikelihood",
    "SparseBelief",
    "Perception",
    "EFETerms",
    "Counters",
    "Desirability",
    "GoalState",
    "DPEFEPlans",
    "DriftRule",
    "ZRule",
    "GoalRule",
    "ReplanRule",
    "PrecisionRule",
    "RECEDING",
    "MODEL_CHANGE",
    "EPISODE",
    "AIFRule",
    "DPEFERule",
    "QRule",
    "Stream",
    "AIFState",
    "DPEFEState",
    "TabularState",
    "RANDOM",
    "Q_LEARNING",
    "CopyState",
    "GridRules",
    "GridWorld",
    "Tally",
    "Stops",
]

# ---------------------------------------------------------------- models and beliefs


class TableArrays(NamedTuple):
    """The arrays of a column table (:class:`~dpefe._src.tables.ColumnTable`) with ``R`` matrices of columns
    ``(S, U)`` and ``W`` slots: entry ``[s', s, u]`` of matrix ``r`` is ``base[r, s, u]`` plus ``values[r, s, u, w]``
    where ``indices[r, s, u, w] == s'`` (``w < fill[r, s, u]``), over ``totals[r, s, u]``."""

    base: np.ndarray  # [R, S, U]
    totals: np.ndarray  # [R, S, U]
    fill: np.ndarray  # [R, S, U] slots in use
    indices: np.ndarray  # [R, S, U, W]
    values: np.ndarray  # [R, S, U, W]


class SharedLikelihood(NamedTuple):
    """A likelihood shared by every run, as the kernels read it (:func:`dpefe._src.planning.inputs.shared_likelihood`).

    ``kind`` 0 for ``A = I`` (the sparse arrays then unused), 1 for a known ``A`` given by its rows (CSR) for the
    observation update and its columns (CSC, with the row sums ``r = A @ 1``) for the risk. Flat, as a parallel
    loop takes it (numba passes no records of records to its threads).
    """

    kind: int
    row_indptr: np.ndarray  # CSR of A [O, S]
    row_indices: np.ndarray
    row_data: np.ndarray
    col_indptr: np.ndarray  # CSC of A
    col_indices: np.ndarray
    col_data: np.ndarray
    row_sums: np.ndarray  # [O] r = A @ 1
    log_row_sums: np.ndarray  # [O] log r (0 where r = 0)
    sums: np.ndarray  # [sum r, sum r log r]
    entropy: np.ndarray  # [S] H(A[:, s])
    entropy_sum: float  # sum(entropy)


class SparseBelief(NamedTuple):
    """The beliefs of ``N`` runs: run ``n`` lists its states in ``support[n, :count[n]]``; every state not listed
    has ``values[n, s] == background[n]`` (0 unless an observation update left mass on every state)."""

    values: np.ndarray  # [N, S]
    support: np.ndarray  # [N, S]
    count: np.ndarray  # [N]
    background: np.ndarray  # [N]


class Perception(NamedTuple):
    """What perception and learning read (:func:`dpefe._src.kernels.beliefs.observe_one`)."""

    model: TableArrays  # the transitions the runs perceive with (R = 1: shared)
    counts: TableArrays  # the Dirichlet counts they learn into (the arrays of model when B is known)
    rate: float  # the learning rate
    tol: float  # the belief tolerance
    likelihood: SharedLikelihood


class EFETerms(NamedTuple):
    """Which terms an expected free energy takes."""

    ambiguity: bool
    novelty: float  # the weight of the novelty of a learned B (0: none)
    log_of_c: bool  # the preferences given are positive values whose logarithms are log C


# ---------------------------------------------------------------- an agent's state and rules


class Counters(NamedTuple):
    """Every active-inference agent's step counters and model version ``[N]``."""

    t: np.ndarray  # steps taken in the episode
    total_steps: np.ndarray  # steps taken in all
    drift: np.ndarray  # how far the means moved since model_version last changed
    model_version: np.ndarray  # changes when the model moved past the replan tolerance, or C changed


class Desirability(NamedTuple):
    """AIF (T = 1)'s Z-learning state (eq. 35-37)."""

    c: np.ndarray  # [N, O] the desirabilities
    last_obs: np.ndarray  # [N] the outcome of the last step
    last_exp_reward: np.ndarray  # [N] the exponential of its reward (1 at an episode's start)


class GoalState(NamedTuple):
    """A preference learned by reaching the goal (Algorithm 1)."""

    log_C: np.ndarray  # [N, O]
    learned_goal: np.ndarray  # [N] the outcome a run learned as its goal (-1: none)
    doubt: np.ndarray  # [N] visits this episode to the learned goal that did not end it


class DPEFEPlans(NamedTuple):
    """DPEFE's plans and where each run is in its plan."""

    G: np.ndarray  # [N, T, U, S] the plans (eq. 34)
    version: np.ndarray  # [N] the model_version each plan was computed on
    clock: np.ndarray  # [N] decisions taken since the plan followed started
    episode_start: np.ndarray  # [N] bool: the next decision is an episode's first


class DriftRule(NamedTuple):
    """When a learned model counts as changed (:func:`dpefe._src.kernels.rules.note_drift_one`)."""

    note_change: bool  # the means follow the counts after every step (else the drift is noted per episode)
    tolerance: float  # the replan tolerance


class ZRule(NamedTuple):
    """AIF (T = 1)'s Z-learning (:func:`dpefe._src.kernels.rules.learn_desirability_one`)."""

    e: float  # eta_t = e / (e + t)
    reference: bool  # the published code's form of the update
    exp_one: float  # exp(1) as numpy computes it


class GoalRule(NamedTuple):
    """Learning the goal by reaching it (:func:`dpefe._src.kernels.rules.learn_goal_one`)."""

    learns: bool  # the agent learns its goal (it was not given C or told the goal)
    doubt: int  # visits to a learned goal without it ending the episode that make it forgotten (0: never)
    uniform_log_c: float  # -log O as numpy computes it
    log_floor: float  # log(1e-16) as numpy computes it


#: The modes of :class:`ReplanRule` (:class:`~dpefe._src.agents.dpefe.Replan`).
RECEDING, MODEL_CHANGE, EPISODE = 0, 1, 2


class ReplanRule(NamedTuple):
    """When DPEFE's followed plan restarts and is recomputed (:func:`dpefe._src.kernels.rules.restart_plan_one`)."""

    horizon: int  # T
    mode: int  # RECEDING, MODEL_CHANGE or EPISODE
    random_beyond: bool  # uniformly random actions once a followed plan is spent


class PrecisionRule(NamedTuple):
    """AIF (T = 1)'s action precision (:func:`dpefe._src.kernels.rules.action_precision_one`)."""

    alpha: float
    initial_alpha: float  # the precision of an episode's first steps (< 0: none)
    initial_steps: int  # how many steps of each episode take it


class AIFRule(NamedTuple):
    """AIF (T = 1)'s settings in its compiled step."""

    learn: bool  # B is learned
    precision: PrecisionRule
    terms: EFETerms
    learn_timeout: bool  # False: a step that times out is not learned (the published loop)
    drift: DriftRule
    z: ZRule


class DPEFERule(NamedTuple):
    """DPEFE's settings in its compiled step."""

    learn: bool  # B is learned
    alpha: float
    learn_timeout: bool
    drift: DriftRule
    goal: GoalRule
    replan: ReplanRule


class QRule(NamedTuple):
    """Q-learning's and Dyna-Q's settings (:mod:`dpefe._src.kernels.tabular`)."""

    epsilon: float
    random_ties: bool
    bootstrap: bool  # terminal steps bootstrap too
    step_size: float
    discount: float
    replays: int  # Dyna-Q's replays per step (0: Q-learning)


class Stream(NamedTuple):
    """Drawn-ahead uniforms of ``N`` runs (:class:`~dpefe._src.seeds.UniformStreams`)."""

    buffer: np.ndarray  # [N, block]
    next: np.ndarray  # [N] the next unused column of each row


class AIFState(NamedTuple):
    """What AIF (T = 1)'s compiled step reads and updates (:meth:`~dpefe.AIFT1Agent.compiled_state`)."""

    belief: SparseBelief
    perception: Perception
    counters: Counters
    desirability: Desirability
    log_E: np.ndarray  # [U]
    rule: AIFRule
    stream: Stream


class DPEFEState(NamedTuple):
    """What DPEFE's compiled step reads and updates between its plans (:meth:`~dpefe.DPEFEAgent.compiled_state`)."""

    belief: SparseBelief
    perception: Perception
    counters: Counters
    goal: GoalState
    plans: DPEFEPlans
    log_E: np.ndarray  # [U]
    rule: DPEFERule
    stream: Stream


#: The kinds of :class:`TabularState`: the random agent, and Q-learning or Dyna-Q.
RANDOM, Q_LEARNING = 0, 1


class TabularState(NamedTuple):
    """What the tabular agents' compiled step reads and updates (``kind`` :data:`RANDOM` or :data:`Q_LEARNING`)."""

    kind: int
    Q: np.ndarray  # [N, O, U] (no rows for the random agent)
    obs: np.ndarray  # [N] the last observation
    rule: QRule
    model: tuple[np.ndarray, ...]  # Dyna-Q's (next, reward, terminal, tried, num_tried); no rows for Q-learning
    stream: Stream


# ---------------------------------------------------------------- the world of a rollout


class CopyState(NamedTuple):
    """The state of ``N`` copies of a grid world ``[N]``."""

    position: np.ndarray
    observation: np.ndarray
    goal: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    elapsed: np.ndarray  # steps into the episode


class GridRules(NamedTuple):
    """A grid world's rules (:func:`dpefe._src.envs.rules.outcome_tables`) and rewards."""

    tables: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # (move_p, move_s, obs_p, obs_s) [S, U, K]
    on_observation: bool  # the goal is tested on the observation (reference noise), not the next state
    max_steps: int  # the time-out (0: none)
    goal_reward: float
    step_penalty: float
    exp_goal: float  # exp(goal_reward) as numpy computes it
    exp_penalty: float  # exp(step_penalty) as numpy computes it


class GridWorld(NamedTuple):
    """The copies an agent steps in a compiled rollout."""

    copies: CopyState
    rules: GridRules
    stream: Stream


class Tally(NamedTuple):
    """The episodes' tally ``[N]``."""

    steps: np.ndarray
    score: np.ndarray
    actions: np.ndarray  # each run's last action
    rewards: np.ndarray  # each run's last reward


class Stops(NamedTuple):
    """Why each run of a rollout call stopped ``[k]`` (:mod:`dpefe._src.kernels.rollout`)."""

    status: np.ndarray
    taken: np.ndarray  # steps taken
    need: np.ndarray  # the slots its count update needs (GROW)
