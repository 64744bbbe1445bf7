"""pymdp (``pip install 'dpefe[bench]'``) against dpefe on the same models, in two tables.

pymdp's numpy API (``pymdp.legacy``, float64): its policy enumeration and sophisticated inference against ours on
the 11x11 stochastic maze (paper A, learned-shape B, C at the goal), one decision from a point belief. Its ``G``
is the negative expected free energy, and at ``T = 1`` the line "agree" checks that ``-G`` equals our one-step
EFE up to the constant pymdp's log-softmax of ``C`` adds.

pymdp 1.x's JAX agents (``pymdp.agent.Agent``, in jax's default precision, float32, as pymdp is used): the
31x31 stochastic maze as a POMDP (S = O = 470, U = 4) with its true ``A`` and ``B``, ``C`` one-hot at the goal,
``D`` and ``E`` uniform, ``gamma = alpha = 1`` (both libraries' defaults), given to pymdp by ``dpefe.to_pymdp``.

- Agent-steps per second of 100 runs stepped together, each on its own copy of the maze (the environment's
  time left out). pymdp: one jitted call per step of the batch agent (``batch_size=100``, which vmaps every
  method over the runs): ``infer_states``, ``infer_policies``, ``sample_action`` (stochastic, from the
  first-action marginal) and ``update_empirical_prior``, timed to ``block_until_ready`` after a warm-up that
  compiles it. dpefe: :class:`~dpefe.CAIFAgent` at the same ``T`` on the same known model, ``act`` and
  ``observe``. That is the like-for-like: the same model, known and not learned, the same expected free energy
  of the same ``U**T`` policies, the same ``softmax(alpha log marginal)`` action rule, and exact perception
  (pymdp's fixed-point iteration is exact for one factor). ``aif-t1`` (the paper's one-step agent, batched in
  compiled kernels) is not: it learns ``B`` and ``C`` (and refuses a given ``C``); its rate, paper preset,
  follows the CAIFAgent rows, for context (its speed-up against pymdp at ``T = 1``).
- One planning decision at ``T = 1..4`` from a belief spread over a few cells: pymdp's ``infer_policies``
  (jitted, batch 1) over ``U**T`` policies against ``dpefe.caif_efe`` (the same enumeration) and, for
  reference, ``dpefe.dp_efe`` with ``efe_at_belief`` (DPEFE's backward pass, another objective), each called on
  the model as dpefe holds it (sparse ``A`` and ``B``; ``caif_efe`` costs about the same on dense arrays).
- numpy's BLAS runs on one thread for the whole table (threadpoolctl; jax does not use it): on a 2-core
  machine OpenBLAS was measured taking 16 ms on two threads for a ``[4, 470] @ [470, 470]`` product that one
  thread does in 0.15 ms, the product of every forward step of ``CAIFAgent`` and ``caif_efe``.
- pymdp's batch step gathers ``B[..., u]`` for every run and policy (about 6 GB at ``T = 3``), so the agents are
  stepped up to the first ``T`` whose estimate (:func:`pymdp_step_bytes`) exceeds half the available memory, or
  after one whose pymdp step took over 5 s; the title says where they stopped.
- At ``T = 1`` the line "agree" compares the two action distributions, pymdp's (``softmax(alpha log q(u))`` of
  its ``q_pi = softmax(gamma neg_efe + log E)``, in float64 for this check) and ours (the same of
  ``softmax(-gamma G)`` with ``G = dpefe.one_step_efe``): their largest absolute difference.
"""

from __future__ import annotations

import importlib.metadata as md
import time

import numpy as np

from dpefe import (
    CAIFAgent,
    GenerativeModel,
    GridWorldVectorEnv,
    build_agent,
    caif_efe,
    dp_efe,
    efe_at_belief,
    one_step_efe,
    paper_task,
    si_efe,
    to_pymdp,
)
from dpefe._src.maths import log_stable, softmax
from dpefe._src.planning.memory import format_bytes, resolve_memory_limit

from .common import Measure, ratio, seconds, table
from .planning import goal_preference, learned_shape


def numpy_api(quick: bool) -> list[str]:
    """The first table: pymdp.legacy's planners against ours, one decision on the 11x11 maze (module docstring)."""
    try:
        from pymdp.legacy import control, utils
    except ImportError:
        return ["\n== pymdp: not installed (pip install 'dpefe[bench]' to compare with its planners)"]
    task = paper_task("maze-11x11", stochastic=True)
    S, U = task.num_states, task.num_actions
    A, B, C = task.likelihood(), learned_shape(task), goal_preference(S, task.goal)
    qs = np.eye(S)[0]
    objs = []
    for x in (A, B, log_stable(C), qs):
        o = utils.obj_array(1)
        o[0] = x
        objs.append(o)
    A_, B_, C_, qs_ = objs
    limit = 2.0 if quick else 20.0
    rows = []
    for T in range(1, 6 if quick else 8):
        policies = control.construct_policies([S], [U], T)

        def theirs(policies=policies):
            return control.update_posterior_policies_factorized(qs_, A_, B_, C_, [[0]], [[0]], policies, gamma=1.0)

        m_theirs = seconds(theirs, 1 if T > 4 else 3)
        m_ours = seconds(lambda T=T: caif_efe(A, B, C, qs, T), 1 if T > 4 else 3)
        note = ""
        if T == 1:
            _, G = theirs()
            ours = caif_efe(A, B, C, qs, 1).G
            shift = -G - ours
            note = f"agree to {np.ptp(shift):.1e}"
        rows.append(
            [
                "enumeration",
                T,
                f"{m_theirs.median * 1e3:,.2f}",
                f"{m_ours.median * 1e3:,.2f}",
                ratio(m_theirs.median, m_ours.median),
                note,
            ]
        )
        if m_theirs.median > limit:
            break
    one = control.construct_policies([S], [U], 1)
    for T in range(1, 4 if quick else 6):

        def theirs_si(T=T):
            return control.sophisticated_inference_search(
                qs_, one, A_, B_, C_, [[0]], [[0]], I=None, horizon=T,
                policy_prune_threshold=1 / 16, state_prune_threshold=1 / 16, prune_penalty=512, gamma=1.0,
            )  # fmt: skip

        m_theirs = seconds(theirs_si, 1 if T > 3 else 3)
        m_ours = seconds(lambda T=T: si_efe(A, B, C, qs, T), 1 if T > 3 else 3)
        rows.append(
            [
                "sophisticated",
                T,
                f"{m_theirs.median * 1e3:,.2f}",
                f"{m_ours.median * 1e3:,.2f}",
                ratio(m_theirs.median, m_ours.median),
                "",
            ]
        )
        if m_theirs.median > limit:
            break
    title = f"pymdp {md.version('inferactively-pymdp')} (numpy API) against dpefe, 11x11 maze, one decision, ms"
    return [table(title, ["planner", "T", "pymdp", "dpefe", "pymdp / dpefe", ""], rows)]


#: Runs stepped together, and the precisions of both libraries' agents (their defaults).
RUNS = 100
GAMMA = ALPHA = 1.0
#: Largest difference of the two ``T = 1`` action distributions (float64) called agreement.
AGREE = 1e-9


def peers(quick: bool) -> list[str]:
    """Both tables (module docstring): pymdp's numpy API, then its JAX agents, against dpefe."""
    return numpy_api(quick) + jax_agents(quick)


# -- pymdp 1.x's JAX agents ----------------------------------------------------------------------------------


def maze_model(task) -> GenerativeModel:
    """The task's true model as dpefe holds it, a sparse ``A [O, S]`` and ``U`` sparse slices ``B[:, :, u]
    [S, S]``, with ``C`` one-hot at the goal and ``D``, ``E`` uniform (pymdp gets it as dense arrays)."""
    C = goal_preference(task.num_states, task.goal)
    return GenerativeModel.create(task.sparse_likelihood(), task.transition_slices(), C=C)


def spread_belief(model: GenerativeModel) -> np.ndarray:
    """``qs [S]``: the posterior from a flat prior after observing cell 0, spread over the cells that show it."""
    a = model.dense_A()[0]
    return a / a.sum()


def pymdp_agent(model: GenerativeModel, runs: int, T: int):
    """pymdp 1.x's ``Agent`` for ``runs`` runs of ``model`` with policies of ``T`` actions: ``A [runs, O, S]``,
    ``B [runs, S, S, U]``, ``C [runs, O]``, ``D [runs, S]`` (``to_pymdp``'s batch of 1, broadcast by the agent to
    ``batch_size``), ``E`` uniform over the ``U**T`` policies; actions sampled from the first-action marginal."""
    from pymdp.agent import Agent

    arrays = to_pymdp(model, form="jax")
    return Agent(
        A=arrays["A"], B=arrays["B"], C=arrays["C"], D=arrays["D"], batch_size=runs, policy_len=T,
        gamma=GAMMA, alpha=ALPHA, action_selection="stochastic", sampling_mode="marginal",
    )  # fmt: skip


def pymdp_step_bytes(runs: int, S: int, U: int, T: int, itemsize: int) -> float:
    """An estimate of the bytes a pymdp batch step holds: its broadcast ``A [runs, S, S]`` and ``B [runs, S, S, U]``
    and the slice ``B[..., u] [S, S]`` it gathers for every run and each of the ``U**T`` policies (a ``vmap``
    over both)."""
    return float(itemsize * runs * S * S * (1 + U + U**T))


def _pymdp_step(agent, prior: list, obs, fresh, key):
    """One step of every run of a pymdp batch agent (jitted by the caller): ``prior [N, S]`` (one per factor,
    replaced by ``D`` where ``fresh [N]``, a run's first step), ``obs [N]`` ints; ``(actions [N, 1], the next
    prior [N, S], the next key)``."""
    import jax
    import jax.numpy as jnp

    prior = [jnp.where(fresh[:, None], d, p) for d, p in zip(agent.D, prior, strict=True)]
    qs = agent.infer_states([obs], prior)
    q_pi, _ = agent.infer_policies(qs)
    keys = jax.random.split(key, agent.batch_size + 1)
    action = agent.sample_action(q_pi, rng_key=keys[1:])
    return action, agent.update_empirical_prior(action, qs), keys[0]


class Copies:
    """``runs`` copies of ``task`` stepped together, counting the seconds their steps and resets take."""

    def __init__(self, task, runs: int) -> None:
        self.env = GridWorldVectorEnv(task, runs)
        self.runs = runs
        self.seconds = 0.0

    def reset(self) -> np.ndarray:
        """Every copy's first observation ``[N]``."""
        obs, _ = self.env.reset(seed=list(range(self.runs)))
        return obs

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(obs, rewards, terminated, truncated)``, each ``[N]``, of one step with ``actions [N]``."""
        start = time.perf_counter()
        obs, rewards, terminated, truncated, _ = self.env.step(actions)
        self.seconds += time.perf_counter() - start
        return obs, rewards, terminated, truncated

    def restart(self, ended: np.ndarray) -> np.ndarray:
        """Reset the copies where ``ended [N]``: the observations ``[N]`` (a new episode's first where ended)."""
        start = time.perf_counter()
        obs, _ = self.env.reset(options={"reset_mask": ended})
        self.seconds += time.perf_counter() - start
        return obs


class PymdpRuns:
    """``runs`` runs of a pymdp batch agent with policies of ``T`` actions, one jitted call a step."""

    def __init__(self, task, model: GenerativeModel, runs: int, T: int) -> None:
        import jax

        self.jax = jax
        self.agent = pymdp_agent(model, runs, T)
        self.step = jax.jit(_pymdp_step)
        self.copies = Copies(task, runs)
        self.obs = self.copies.reset()
        self.fresh = np.ones(runs, dtype=bool)
        self.prior = list(self.agent.D)
        self.key = jax.random.PRNGKey(0)

    def advance(self, steps: int) -> float:
        """Step every run ``steps`` times; the seconds spent in the agent (the environment's left out)."""
        jnp = self.jax.numpy
        before, start = self.copies.seconds, time.perf_counter()
        for _ in range(steps):
            action, self.prior, self.key = self.step(
                self.agent, self.prior, jnp.asarray(self.obs), jnp.asarray(self.fresh), self.key
            )
            self.jax.block_until_ready(self.prior)
            obs, _, terminated, truncated = self.copies.step(np.asarray(action)[:, 0])
            self.fresh = terminated | truncated
            self.obs = self.copies.restart(self.fresh) if self.fresh.any() else obs
        return time.perf_counter() - start - (self.copies.seconds - before)


class DpefeRuns:
    """``runs`` runs of a dpefe agent stepped through its batched protocol (``act``, ``observe``)."""

    def __init__(self, task, agent, runs: int) -> None:
        self.agent = agent
        self.copies = Copies(task, runs)
        agent.reset(self.copies.reset())

    def advance(self, steps: int) -> float:
        """Step every run ``steps`` times; the seconds spent in the agent (the environment's left out)."""
        agent = self.agent
        before, start = self.copies.seconds, time.perf_counter()
        for _ in range(steps):
            actions = agent.act()
            obs, rewards, terminated, truncated = self.copies.step(actions)
            agent.observe(actions, obs, rewards, terminated, truncated)
            ended = terminated | truncated
            if ended.any():
                rows = np.flatnonzero(ended)
                agent.end_episode(rows)
                agent.reset(self.copies.restart(ended)[rows], rows)
        return time.perf_counter() - start - (self.copies.seconds - before)


def steps_per_second(runs: PymdpRuns | DpefeRuns, steps: int, repeats: int, *, warmup: int = 2) -> Measure:
    """Agent-steps per second of ``runs`` over ``repeats`` stretches of ``steps`` steps, after ``warmup`` untimed
    steps (which compile pymdp's step and numba's kernels)."""
    runs.advance(warmup)
    n = runs.copies.runs
    return Measure(tuple(n * steps / runs.advance(steps) for _ in range(repeats)))


def pymdp_decision(model: GenerativeModel, qs: np.ndarray, T: int, repeats: int) -> Measure:
    """Seconds of one jitted ``infer_policies`` of a batch-1 agent (the ``U**T`` policies) from ``qs [S]``, after
    an untimed call that compiles it."""
    import jax

    agent = pymdp_agent(model, 1, T)
    plan = jax.jit(lambda agent, qs: agent.infer_policies(qs))
    beliefs = [jax.numpy.asarray(qs)[None, None]]  # [batch, time, S]
    return seconds(lambda: jax.block_until_ready(plan(agent, beliefs)), repeats)


def action_distributions(model: GenerativeModel, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The action distributions ``P(u) [U]`` at ``T = 1`` from ``qs [S]``: pymdp's, ``softmax(alpha log q(u))`` of
    its ``q_pi`` (in float64, jax's setting restored after), and dpefe's, the same of ``softmax(-gamma G)``."""
    import jax
    from pymdp import control
    from pymdp.maths import log_stable as pymdp_log_stable

    previous = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    try:
        agent = pymdp_agent(model, 1, 1)
        q_pi, _ = agent.infer_policies([jax.numpy.asarray(qs)[None, None]])
        (marginal,) = control.get_marginals(q_pi[0], agent.policies.policy_arr, agent.num_controls)
        theirs = np.asarray(jax.nn.softmax(ALPHA * pymdp_log_stable(marginal)), dtype=float)
    finally:
        jax.config.update("jax_enable_x64", previous)
    ours = softmax(ALPHA * log_stable(softmax(-GAMMA * one_step_efe(model, qs))))
    return theirs, ours


def _ms(m: Measure) -> str:
    return f"{m.median * 1e3:,.2f}"


def agent_rows(task, model: GenerativeModel, horizons, steps: int, repeats: int, limit: float) -> tuple[list, str]:
    """Rows of agent-steps per second of ``RUNS`` runs: pymdp's batch agent against :class:`~dpefe.CAIFAgent` at
    each ``T`` of ``horizons``, up to the first where pymdp would not fit in memory or after one whose batch step
    took over ``limit`` seconds; then aif-t1 (for context). Also the title's note on where the horizons stopped."""
    import jax

    S, U = model.num_states, model.num_actions
    itemsize = jax.numpy.zeros(0).dtype.itemsize
    rows, first, stopped = [], None, ""
    for T in horizons:
        need = pymdp_step_bytes(RUNS, S, U, T, itemsize)
        if need > resolve_memory_limit(None):
            stopped = f"; agents not stepped at T = {T}, where pymdp would need about {format_bytes(need)}"
            break
        theirs = steps_per_second(PymdpRuns(task, model, RUNS, T), steps, repeats)
        caif = CAIFAgent(model, seeds=range(RUNS), horizon=T, gamma=GAMMA, alpha=ALPHA)
        ours = steps_per_second(DpefeRuns(task, caif, RUNS), steps, repeats)
        first = first or theirs
        speed_up = ratio(ours.median, theirs.median)
        rows.append([f"steps/s, {RUNS} runs", T, theirs.text(), ours.text(), speed_up, "", "CAIFAgent"])
        if RUNS / theirs.median > limit and T != horizons[-1]:
            after = format_bytes(pymdp_step_bytes(RUNS, S, U, T + 1, itemsize))
            stopped = (
                f"; agents stepped to T = {T}: a pymdp batch step took {RUNS / theirs.median:.1f} s, and at "
                f"T = {T + 1} it would hold about {after}"
            )
            break
    if first is not None:
        aif = build_agent("aif-t1", task, list(range(RUNS)))
        rate = steps_per_second(DpefeRuns(task, aif, RUNS), 30 * steps, repeats, warmup=30 * steps)
        rows.append([f"steps/s, {RUNS} runs", 1, "", rate.text(), ratio(rate.median, first.median), "", "aif-t1"])
    return rows, stopped


def decision_rows(model: GenerativeModel, qs: np.ndarray, quick: bool) -> list:
    """Rows of one decision from ``qs [S]`` at ``T = 1..4``: pymdp's ``infer_policies`` against ``caif_efe`` (and
    ``dp_efe``), in ms; at ``T = 1`` the note whether the two action distributions agree."""
    rows = []
    for T in range(1, 5):
        repeats = 3 if quick or T == 4 else 7
        theirs = pymdp_decision(model, qs, T, repeats)
        ours = seconds(lambda T=T: caif_efe(model, qs, T), repeats)
        dp = seconds(lambda T=T: efe_at_belief(dp_efe(model, T), qs, 0), repeats)
        note = ""
        if T == 1:
            gap = float(np.max(np.abs(np.subtract(*action_distributions(model, qs)))))
            note = f"P(u) agree to {gap:.1e}" if gap <= AGREE else f"P(u) differ by {gap:.1e}"
        rows.append(["decision, ms", T, _ms(theirs), _ms(ours), ratio(theirs.median, ours.median), _ms(dp), note])
    return rows


def jax_agents(quick: bool) -> list[str]:
    """The second table: pymdp 1.x's JAX agents against dpefe on the 31x31 maze (module docstring)."""
    try:
        import jax
        from pymdp.agent import Agent  # noqa: F401
    except ImportError:
        return ["\n== pymdp 1.x JAX agents: jax or pymdp not installed (pip install 'dpefe[bench]' to compare)"]
    from threadpoolctl import threadpool_limits

    task = paper_task("maze-31x31", stochastic=True)
    model = maze_model(task)
    steps, repeats = 3, 3  # a pymdp batch step takes seconds at T = 3
    horizons = (1,) if quick else (1, 2, 3, 4)
    with threadpool_limits(1, user_api="blas"):  # numpy's small products (jax does not use this BLAS)
        rows, stopped = agent_rows(task, model, horizons, steps, repeats, limit=5.0)
        rows += decision_rows(model, spread_belief(model), quick)
    title = (
        f"pymdp {md.version('inferactively-pymdp')} JAX agents ({jax.numpy.zeros(0).dtype}) against dpefe, 31x31 "
        f"stochastic maze (S = {task.num_states}), true A and B: agent-steps per second of {RUNS} runs (median "
        f"[min-max] of {repeats} stretches of {steps} steps, aif-t1 {30 * steps}; environment excluded){stopped}; "
        "one decision, ms; numpy's BLAS on one thread"
    )
    header = ["figure", "T", "pymdp", "dpefe", "dpefe speed-up", "dp_efe", ""]
    return [table(title, header, rows)]
