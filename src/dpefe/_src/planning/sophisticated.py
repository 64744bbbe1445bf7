"""Sophisticated inference (SI): expected free energy by forward tree search over actions and observations
(eqs. 25-26).

At a node with belief ``q`` and ``d`` decisions left, for every action ``u``::

    q'[u]          = B[:, :, u] @ q                   Q(o | u) = A @ q'[u]
    immediate[u]   = KL(Q(o | u) || C) + q'[u] @ H(A)                     (risk + ambiguity)
                     - eta (novelty_A + novelty_B)                        (a learned A or B, :mod:`dpefe._src.efe`)
    G[u]           = immediate[u]                                         (d = 1)
    G[u]           = immediate[u] + sum_o Q(o | u) V(posterior(q'[u], o)) (d > 1)
    posterior(q', o) = softmax(log q' + log A[o, :])                      (perception rule, floored logs)
    V(node)        = sum_u' Q(u' | o) G_node[u'],   Q(u' | o) = softmax(-gamma G_node)

Pruning (Friston et al. 2021, the paper's section on sophisticated inference): at every node below the root,
actions whose one-step probability ``softmax(-gamma * immediate)`` is below ``action_threshold`` are neither
expanded nor counted in ``V`` (``Q(u' | o)`` is renormalised over the kept actions; the best one is always
kept); for every expanded action, observations with ``Q(o | u) < observation_threshold`` are not expanded and
the expectation over the kept ones is renormalised by their total probability (the most probable observation
is always kept). Root actions are never pruned. Observations with ``Q(o | u) <= LOG_FLOOR`` (1e-16) count as
impossible, pruning or not: the floored logs of the perception rule leave residues of that size in the
beliefs, and without this rule a fully observed deterministic maze would grow ``(U S)^T`` branches of weight
~1e-32 instead of ``U^T``.

The search runs level by level: the nodes of one depth are the rows of a ``[M, S]`` array, expanded for all
actions at once; a backward pass then computes each level's ``G`` from the values of the next. Without pruning
the tree has up to ``(U O)^(T-1)`` leaves, the paper's ``O((S U)^T)``; before a level is built its memory is
estimated and a tree too large for ``memory_limit`` raises :class:`IntractableError` unless ``force=True``.
"""

from __future__ import annotations

import inspect
from typing import NamedTuple

import numpy as np

from .. import checks
from ..efe import PredictionNovelty, risk
from ..errors import IntractableError
from ..maths import LOG_FLOOR, entropy, log_stable, softmax
from .classical import check_belief, planning_model
from .inputs import model_and_args, preferences
from .memory import format_bytes, resolve_memory_limit
from .transitions import TransitionStep

__all__ = ["si_efe", "si_search", "SearchTree", "SearchSettings", "search"]


class SearchTree(NamedTuple):
    """Result of :func:`si_search`.

    Attributes:
        G_root: ``[U]`` expected free energy of each first action.
        nodes_per_depth: number of belief nodes at each depth ``0 .. T-1`` (depth 0 is the root).
        expanded_per_depth: number of (node, action) pairs expanded into children at each depth ``0 .. T-2``.
    """

    G_root: np.ndarray
    nodes_per_depth: tuple[int, ...]
    expanded_per_depth: tuple[int, ...]

    @property
    def num_nodes(self) -> int:
        """Total number of belief nodes evaluated."""
        return int(sum(self.nodes_per_depth))


class SearchSettings(NamedTuple):
    """How the tree is searched: ``gamma`` of ``Q(u | o)``, pruning and its thresholds, the memory bound."""

    gamma: float = 1.0
    ambiguity: bool = True
    prune: bool = True
    action_threshold: float = 1 / 16
    observation_threshold: float = 1 / 16
    memory_limit: float | None = None
    force: bool = False

    def checked(self) -> SearchSettings:
        return SearchSettings(
            checks.precision("gamma", self.gamma),
            checks.flag("ambiguity", self.ambiguity),
            checks.flag("prune", self.prune),
            checks.probability("action_threshold", self.action_threshold, below_one=True),
            checks.probability("observation_threshold", self.observation_threshold, below_one=True),
            resolve_memory_limit(self.memory_limit),
            checks.flag("force", self.force),
        )


def si_search(
    A: object,
    B: object = None,
    C: object = None,
    qs: object = None,
    horizon: int | None = None,
    *,
    gamma: float = 1.0,
    ambiguity: bool = True,
    prune: bool = True,
    action_threshold: float = 1 / 16,
    observation_threshold: float = 1 / 16,
    memory_limit: float | None = None,
    force: bool = False,
    log_C: object = None,
    novelty: float = 0.0,
) -> SearchTree:
    """Sophisticated inference: the tree search of eqs. 25-26 and the size of the tree it grew.

    Called as ``si_search(A, B, C, qs, T)`` on arrays or ``si_search(model, qs, T)`` on a
    :class:`~dpefe.GenerativeModel`.

    Args:
        A: ``[O, S]`` likelihood ``P(o | s)`` (or :class:`~dpefe.FullyObserved`, a sparse matrix); or the model.
        B: ``[S, S, U]`` transitions ``B[s', s, u]`` (or sparse slices, a :class:`~dpefe.Dirichlet` state).
        C: ``[O]`` preference over observations; zeros are allowed (logs are floored).
        qs: ``[S]`` current belief over states (the root of the tree).
        horizon: ``1 <= T <= 10**5``, the number of decisions searched (``T = 1``: the one-step EFE).
        gamma: precision of ``Q(u | o) = softmax(-gamma G)`` at the nodes below the root.
        ambiguity: include the expected-ambiguity term.
        prune: drop unlikely actions (below the root) and observations, as described in the module docstring.
        action_threshold: ``Q(u | o)`` (one-step) below which an action is pruned, in ``[0, 1)``.
        observation_threshold: ``Q(o | u)`` below which an observation is pruned, in ``[0, 1)``.
        memory_limit: bytes the tree may use; default half of the memory available now.
        force: build the tree even when a level exceeds ``memory_limit``.
        log_C: instead of ``C``, its logarithm ``[O]``.
        novelty: the weight ``eta >= 0`` of the novelty of a learned ``A`` or ``B`` (a :class:`~dpefe.Dirichlet`)
            in every node's immediate term (module docstring); 0 (default) leaves it out.

    Returns:
        A :class:`SearchTree`; its ``G_root`` ``[U]`` is finite for every action (root actions are never pruned).

    Raises:
        ModelError: for arrays of the wrong shape, with NaN/inf or negative entries, or not normalised.
        ConfigError: for a horizon below 1, a negative ``gamma``, a threshold outside ``[0, 1)``, or a bad
            ``novelty`` (negative, or positive for a model that learns neither ``A`` nor ``B``).
        IntractableError: (field ``horizon``) when the tree would need more than ``memory_limit``.
    """
    model, args = model_and_args(A, (B, C), {"qs": qs, "horizon": horizon}, planner="si_efe", log_C=log_C)
    T = checks.horizon(args["horizon"])
    A_, B_, nov = planning_model(model, novelty, "si_efe")
    settings = SearchSettings(
        gamma, ambiguity, prune, action_threshold, observation_threshold, memory_limit, force
    ).checked()
    qs_ = check_belief(args["qs"], model.num_states)
    return search(A_, B_, preferences(model, "si_efe"), qs_, T, settings, novelty=nov)


def si_efe(*args, **kwargs) -> np.ndarray:
    """Expected free energy of each first action by sophisticated inference (eqs. 25-26):
    ``si_search(...).G_root``, ``[U]``; the arguments are those of :func:`si_search`."""
    return si_search(*args, **kwargs).G_root


si_efe.__signature__ = inspect.signature(si_search).replace(return_annotation=np.ndarray)  # type: ignore[attr-defined]


class _Forward(NamedTuple):
    """One model as the search reads it: the transitions (:class:`~dpefe._src.planning.transitions.TransitionStep`),
    ``A`` (None for ``A = I``) with its logarithm (None for ``A = I``) and column entropies (None without
    ambiguity), and the novelty (None without)."""

    step: TransitionStep
    A: np.ndarray | None
    log_A: np.ndarray | None
    h_A: np.ndarray | None
    novelty: PredictionNovelty | None

    @classmethod
    def of(
        cls, A: np.ndarray | None, B: np.ndarray | TransitionStep, ambiguity: bool, novelty: PredictionNovelty | None
    ) -> _Forward:
        step = B if isinstance(B, TransitionStep) else TransitionStep.dense(B, find_sparsity=False)
        if A is None:
            return cls(step, None, None, None, novelty)
        return cls(step, A, log_stable(A), entropy(A, axis=0) if ambiguity else None, novelty)

    def posterior(self, q_next: np.ndarray, o: np.ndarray) -> np.ndarray:
        """``softmax(log q' + log A[o, :])`` of each row of ``q_next [N, S]`` and its observation ``o [N]``."""
        x = log_stable(q_next)
        if self.log_A is not None:
            return softmax(x + self.log_A[o], axis=1)
        rows = np.arange(o.size)
        at_o = x[rows, o]
        x += _LOG_ZERO  # log A[o, s] of A = I: floored 0 off the observed state, log 1 = 0 on it
        x[rows, o] = at_o
        return softmax(x, axis=1)


#: ``log_stable(0)``, as numpy computes it.
_LOG_ZERO = float(log_stable(np.zeros(1))[0])


class _Level(NamedTuple):
    """One depth of the tree: ``immediate [M, U]``, the one-step EFE of each (node, action), and ``keep [M, U]``,
    the actions expanded and counted in ``V``."""

    immediate: np.ndarray
    keep: np.ndarray


def search(
    A,
    B,
    log_c,
    qs,
    T: int,
    settings: SearchSettings,
    *,
    novelty: PredictionNovelty | None = None,
    tail: np.ndarray | None = None,
) -> SearchTree:
    """:func:`si_search` on checked arrays (``B [S, S, U]`` or its
    :class:`~dpefe._src.planning.transitions.TransitionStep`): expand each depth, prune its actions and
    observations, then the backward pass. ``novelty`` from :func:`~dpefe._src.planning.classical.prediction_novelty`.

    With ``tail [U, S]``, the ``T`` searched decisions are followed by leaves: a node at depth ``T`` has
    ``G[u] = sum_s q[s] tail[u, s]`` (no action pruned), e.g. the DPEFE value of the decisions left
    (:func:`~dpefe._src.planning.si_dpefe.si_dpefe_search`); ``T = 0`` then evaluates the root alone.
    """
    model = _Forward.of(A, B, settings.ambiguity, novelty)
    S, U = model.step.num_states, model.step.num_actions
    beliefs = qs[None, :]  # the nodes of the current depth, [M, S]
    levels: list[_Level] = []
    links: list[tuple[np.ndarray, np.ndarray]] = []  # per depth >= 1: (parents, weights)
    nodes, expanded = [], []
    held = 0  # bytes kept for the backward pass
    for depth in range(T):
        nodes.append(beliefs.shape[0])
        q_next, qo, immediate = _expand(beliefs, model, log_c)
        keep = _prune_actions(immediate, depth, settings)
        levels.append(_Level(immediate, keep))
        held += immediate.nbytes + keep.nbytes
        if depth == T - 1 and tail is None:
            break
        parent, o, weight = _prune_observations(qo, keep, settings)
        expanded.append(int(np.count_nonzero(keep)))
        _check_level(parent.size, held, S, qo.shape[1], U, T, depth, settings, "horizon" if tail is None else "depth")
        beliefs = model.posterior(q_next[parent], o)
        links.append((parent, weight))
        held += parent.nbytes + weight.nbytes
    if tail is not None:
        nodes.append(beliefs.shape[0])
        levels.append(_Level(beliefs @ tail.T, np.ones((beliefs.shape[0], U), dtype=bool)))
    G_root = _backward(levels, links, U, settings.gamma)
    return SearchTree(G_root, tuple(nodes), tuple(expanded))


def _expand(beliefs: np.ndarray, model: _Forward, log_c: np.ndarray):
    """Every action from every node: predicted beliefs ``[M * U, S]`` (row ``node * U + u``), outcomes
    ``[M * U, O]`` and the one-step EFE ``[M, U]`` (risk plus ambiguity, minus the novelty)."""
    M = beliefs.shape[0]
    q_next = model.step.advance(beliefs)
    qo = q_next if model.A is None else q_next @ model.A.T
    immediate = risk(qo, log_c)
    if model.h_A is not None:
        immediate = immediate + q_next @ model.h_A
    if model.novelty is not None:
        immediate = immediate - model.novelty(beliefs, q_next)
    return q_next, qo, immediate.reshape(M, -1)


def _prune_actions(immediate: np.ndarray, depth: int, settings: SearchSettings) -> np.ndarray:
    """``keep [M, U]``: below the root, actions whose one-step ``softmax(-gamma G)`` is below the action
    threshold are dropped (the best one always kept); root actions are never pruned."""
    if depth == 0 or not settings.prune:
        return np.ones(immediate.shape, dtype=bool)
    keep = softmax(-settings.gamma * immediate, axis=1) >= settings.action_threshold
    keep[np.arange(immediate.shape[0]), np.argmin(immediate, axis=1)] = True
    return keep


def _prune_observations(qo: np.ndarray, keep: np.ndarray, settings: SearchSettings):
    """The children of the kept (node, action) pairs: ``(parent, o, weight)``, ``weight = Q(o | u)``.

    ``Q(o | u) <= LOG_FLOOR`` counts as impossible (the floored logs leave residues of that size); with pruning,
    observations below the threshold are dropped (the most probable kept) and the weights renormalised."""
    expandable = (qo > LOG_FLOOR) & keep.reshape(-1, 1)
    if settings.prune:
        expandable &= qo >= settings.observation_threshold
        best = np.argmax(qo, axis=1)
        pairs = np.flatnonzero(keep.reshape(-1))
        expandable[pairs, best[pairs]] = True
    parent, o = np.nonzero(expandable)
    weight = qo[parent, o]
    if settings.prune:
        weight = weight / np.bincount(parent, weights=weight, minlength=qo.shape[0])[parent]
    return parent, o, weight


def _level_bytes(num_children: int, num_states: int, num_obs: int, num_actions: int) -> int:
    """Bytes to build one level of ``num_children`` nodes and expand it: the posteriors and their two
    temporaries ``[N, S]``, the predicted beliefs ``[N, U, S]``, outcomes ``[N, U, O]`` and a temporary."""
    return 8 * num_children * (3 * num_states + num_actions * (num_states + 2 * num_obs) + 4 * num_actions)


#: The most nodes one level of the tree may hold without ``force``: building a level takes about 4 us a node (4.6 s
#: for the 2**20 leaves of an unpruned depth-6 tree of 4 states, 4 outcomes and 4 actions), so a tree refused
#: here would take minutes to build before its memory ran out.
MAX_LEVEL_NODES = 2**22


def _check_level(n_children, held, S, O, U, T, depth, settings: SearchSettings, field: str) -> None:
    """Raise :class:`IntractableError` naming ``field`` (the ``horizon`` of SI, the ``depth`` of SI with DPEFE
    leaves, ``T``) when building the next level would exceed the memory limit or :data:`MAX_LEVEL_NODES`."""
    if n_children > MAX_LEVEL_NODES and not settings.force:
        raise IntractableError(
            field,
            f"sophisticated inference at {field} {T} grows a tree of {n_children:,} nodes at depth {depth + 1}, "
            f"more than {MAX_LEVEL_NODES:,} (about {4e-6 * n_children:,.0f} s to build that level alone); use a "
            f"shorter {field}, pruning, DPEFE (dp_efe), or force=True",
        )
    need = held + 2 * 8 * n_children + _level_bytes(n_children, S, O, U)
    if need > settings.memory_limit and not settings.force:
        raise IntractableError(
            field,
            f"sophisticated inference at {field} {T} grows a tree of {n_children:,} nodes at depth "
            f"{depth + 1} needing about {format_bytes(need)}, more than the limit of "
            f"{format_bytes(settings.memory_limit)}; use a shorter {field}, pruning, DPEFE (dp_efe), a larger "
            "memory_limit, or force=True",
        )


def _backward(levels: list[_Level], links: list[tuple[np.ndarray, np.ndarray]], U: int, gamma: float) -> np.ndarray:
    """The leaves' ``G`` is their immediate EFE; each level adds the expected value of its children:
    ``G[u] = immediate[u] + sum_o Q(o | u) V(child)``, ``V = sum_u' Q(u' | o) G_child[u']``."""
    G = np.where(levels[-1].keep, levels[-1].immediate, np.inf)
    for depth in range(len(levels) - 2, -1, -1):
        value = _action_values(G, levels[depth + 1].keep, gamma)  # V of each child node
        parent, weight = links[depth]
        M = levels[depth].immediate.shape[0]
        future = np.bincount(parent, weights=weight * value, minlength=M * U).reshape(M, U)
        G = np.where(levels[depth].keep, levels[depth].immediate + future, np.inf)
    return G[0]


def _action_values(G: np.ndarray, keep: np.ndarray, gamma: float) -> np.ndarray:
    """``V[n] = sum_u Q(u) G[n, u]`` with ``Q = softmax(-gamma G)`` over the kept actions of each row."""
    g = np.where(keep, G, 0.0)
    q = softmax(np.where(keep, -gamma * g, -np.inf), axis=1)
    return np.sum(np.where(keep, q * g, 0.0), axis=1)
