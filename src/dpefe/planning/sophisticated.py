"""Sophisticated inference (SI): expected free energy by forward tree search over actions and observations
(eq:SIAF_equation_3).

At a node with belief ``q`` and ``d`` decisions left, for every action ``u``::

    q'[u]          = B[:, :, u] @ q                   Q(o | u) = A @ q'[u]
    immediate[u]   = KL(Q(o | u) || C) + q'[u] @ H(A)                     (risk + ambiguity)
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

from dataclasses import dataclass

import numpy as np
from scipy.special import xlogy

from ..errors import ConfigError, IntractableError
from ..maths import LOG_FLOOR, entropy, log_stable, softmax
from .classical import _check_model, format_bytes, resolve_memory_limit
from .dp import _check_gamma, _check_horizon

__all__ = ["si_efe", "si_search", "SearchTree"]


@dataclass(frozen=True)
class SearchTree:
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


def _check_threshold(name: str, value: float) -> float:
    if isinstance(value, bool):
        raise ConfigError(name, f"expected a probability in [0, 1), got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(name, f"expected a probability in [0, 1), got {value!r}") from None
    if not 0.0 <= v < 1.0:  # also catches NaN
        raise ConfigError(name, f"expected a probability in [0, 1), got {value!r}")
    return v


def _level_bytes(num_children: int, num_states: int, num_obs: int, num_actions: int) -> int:
    """Bytes to build one level of ``num_children`` nodes and expand it: the posteriors and their two
    temporaries ``[N, S]``, the predicted beliefs ``[N, U, S]``, outcomes ``[N, U, O]`` and a temporary."""
    return 8 * num_children * (3 * num_states + num_actions * (num_states + 2 * num_obs) + 4 * num_actions)


def _action_values(G: np.ndarray, keep: np.ndarray, gamma: float) -> np.ndarray:
    """``V[n] = sum_u Q(u) G[n, u]`` with ``Q = softmax(-gamma G)`` over the kept actions of each row."""
    g = np.where(keep, G, 0.0)
    q = softmax(np.where(keep, -gamma * g, -np.inf), axis=1)
    return np.sum(np.where(keep, q * g, 0.0), axis=1)


def si_search(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    qs: np.ndarray,
    horizon: int,
    *,
    gamma: float = 1.0,
    ambiguity: bool = True,
    prune: bool = True,
    action_threshold: float = 1 / 16,
    observation_threshold: float = 1 / 16,
    memory_limit: float | None = None,
    force: bool = False,
) -> SearchTree:
    """Sophisticated-inference tree search; like :func:`si_efe`, also reporting the size of the tree.

    See :func:`si_efe` for the arguments. ``memory_limit`` (bytes, default half the memory available) bounds
    the memory of the tree: a level that would exceed it raises :class:`IntractableError` (field ``horizon``)
    before it is allocated, unless ``force=True``.
    """
    T = _check_horizon(horizon)
    gamma = _check_gamma(gamma)
    a_thr = _check_threshold("action_threshold", action_threshold)
    o_thr = _check_threshold("observation_threshold", observation_threshold)
    A_, B_, C_, qs_ = _check_model(A, B, C, qs)
    limit = resolve_memory_limit(memory_limit)
    n_obs, S = A_.shape
    U = B_.shape[2]

    step = np.ascontiguousarray(B_.transpose(1, 2, 0).reshape(S, U * S))  # step[s, u*S + s'] = B[s', s, u]
    At = np.ascontiguousarray(A_.T)
    log_a = log_stable(A_)
    log_c = log_stable(C_)
    h_a = entropy(A_, axis=0) if ambiguity else None

    beliefs = qs_[None, :]  # nodes of the current depth, [M, S]
    immediates: list[np.ndarray] = []  # per depth, [M, U]
    keeps: list[np.ndarray] = []  # per depth, [M, U]: actions expanded (below the leaves) and counted in V
    parents: list[np.ndarray] = []  # per depth >= 1, [M]: the parent (node, action) as node * U + u
    weights: list[np.ndarray] = []  # per depth >= 1, [M]: Q(o | u), renormalised over the kept observations
    nodes: list[int] = []
    expanded: list[int] = []
    held = 0  # bytes kept for the backward pass

    for depth in range(T):
        M = beliefs.shape[0]
        nodes.append(M)
        q_next = (beliefs @ step).reshape(M * U, S)  # row node * U + u
        qo = q_next @ At  # [M * U, O]
        imm = np.sum(xlogy(qo, qo), axis=1) - qo @ log_c
        if h_a is not None:
            imm += q_next @ h_a
        imm = imm.reshape(M, U)

        if depth == 0 or not prune:
            keep = np.ones((M, U), dtype=bool)
        else:
            keep = softmax(-gamma * imm, axis=1) >= a_thr
            keep[np.arange(M), np.argmin(imm, axis=1)] = True
        immediates.append(imm)
        keeps.append(keep)
        held += imm.nbytes + keep.nbytes
        if depth == T - 1:
            break

        # Observations to expand under every kept (node, action) pair.
        # Q(o | u) at or below LOG_FLOOR counts as zero: the floored logs of the posterior leave beliefs with
        # residues of that size, which would otherwise grow the tree by branches of no weight.
        obs_keep = (qo > LOG_FLOOR) & keep.reshape(M * U, 1)
        if prune:
            obs_keep &= qo >= o_thr
            best = np.argmax(qo, axis=1)
            rows = np.flatnonzero(keep.reshape(-1))
            obs_keep[rows, best[rows]] = True
        expanded.append(int(np.count_nonzero(keep)))
        mu, o = np.nonzero(obs_keep)
        n_children = mu.size
        need = held + 2 * 8 * n_children + _level_bytes(n_children, S, n_obs, U)
        if need > limit and not force:
            raise IntractableError(
                "horizon",
                f"sophisticated inference at horizon {T} grows a tree of {n_children:,} nodes at depth "
                f"{depth + 1} needing about {format_bytes(need)}, more than the limit of "
                f"{format_bytes(limit)}; use a shorter horizon, pruning, DPEFE (dp_efe), a larger "
                "memory_limit, or force=True",
            )
        w = qo[mu, o]
        if prune:
            total = np.bincount(mu, weights=w, minlength=M * U)
            w = w / total[mu]
        del qo
        beliefs = softmax(log_stable(q_next[mu]) + log_a[o], axis=1)  # posterior(q', o), [n_children, S]
        del q_next
        parents.append(mu)
        weights.append(w)
        held += mu.nbytes + w.nbytes

    # Backward pass: the leaves' G is their immediate EFE; each level adds the expected value of its children.
    G = np.where(keeps[-1], immediates[-1], np.inf)
    for depth in range(T - 2, -1, -1):
        value = _action_values(G, keeps[depth + 1], gamma)  # V of each child node
        M = immediates[depth].shape[0]
        future = np.bincount(parents[depth], weights=weights[depth] * value, minlength=M * U).reshape(M, U)
        G = np.where(keeps[depth], immediates[depth] + future, np.inf)
    return SearchTree(G_root=G[0], nodes_per_depth=tuple(nodes), expanded_per_depth=tuple(expanded))


def si_efe(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    qs: np.ndarray,
    horizon: int,
    *,
    gamma: float = 1.0,
    ambiguity: bool = True,
    prune: bool = True,
    action_threshold: float = 1 / 16,
    observation_threshold: float = 1 / 16,
    memory_limit: float | None = None,
    force: bool = False,
) -> np.ndarray:
    """Expected free energy of each first action by sophisticated inference (eq:SIAF_equation_3).

    Args:
        A: ``[O, S]`` likelihood ``P(o | s)``.
        B: ``[S, S, U]`` transitions ``B[s', s, u]``.
        C: ``[O]`` preference over observations; zeros are allowed (logs are floored).
        qs: ``[S]`` current belief over states (the root of the tree).
        horizon: ``T >= 1``, the number of decisions searched (``T = 1``: the one-step EFE).
        gamma: precision of ``Q(u | o) = softmax(-gamma G)`` at the nodes below the root.
        ambiguity: include the expected-ambiguity term.
        prune: drop unlikely actions (below the root) and observations, as described in the module docstring.
        action_threshold: ``Q(u | o)`` (one-step) below which an action is pruned, in ``[0, 1)``.
        observation_threshold: ``Q(o | u)`` below which an observation is pruned, in ``[0, 1)``.
        memory_limit: bytes the tree may use; default half of the memory available now.
        force: build the tree even when a level exceeds ``memory_limit``.

    Returns:
        ``G_root`` ``[U]``, finite for every action (root actions are never pruned).

    Raises:
        ModelError: for arrays of the wrong shape, with NaN/inf or negative entries, or not normalised.
        ConfigError: for a horizon below 1, a negative ``gamma``, a threshold outside ``[0, 1)``.
        IntractableError: (field ``horizon``) when the tree would need more than ``memory_limit``.
    """
    return si_search(
        A,
        B,
        C,
        qs,
        horizon,
        gamma=gamma,
        ambiguity=ambiguity,
        prune=prune,
        action_threshold=action_threshold,
        observation_threshold=observation_threshold,
        memory_limit=memory_limit,
        force=force,
    ).G_root
