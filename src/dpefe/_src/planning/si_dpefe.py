"""Sophisticated inference with DPEFE leaves: a tree search over actions and observations to a depth ``K`` whose
leaves take the DPEFE value of the ``T - K`` decisions left.

With ``G_dp = dp_efe(model, T)`` ``[T, U, S]`` and ``0 <= K <= T``, a node at depth ``d < K`` is a node of
sophisticated inference (:mod:`dpefe._src.planning.sophisticated`, eqs. 25-26), and a node at depth ``K < T``
with belief ``q`` is a leaf::

    G[u]    = immediate[u] + sum_o Q(o | u) V(child)       (d < K; the immediate term as in SI)
    G[u]    = sum_s q[s] G_dp[K, u, s]                     (d = K: DPEFE at the leaf's belief, eq. 34)
    V(node) = sum_u softmax(-gamma G)[u] G[u]

``K = 0`` is DPEFE at the belief, ``efe_at_belief(G_dp, qs, 0)``; ``K = T`` is sophisticated inference,
``si_efe``. DPEFE's table is made state by state, so at a spread belief it averages the value of each state
as if the state were then known, and takes no observation as telling it anything; the tree updates the belief on
each observation of its first ``K`` decisions, which is where the value of seeking information lies, at the
cost of a tree of depth ``K`` (not ``T``) plus one table per model. Leaves are never pruned; above them the
search prunes as SI does.
"""

from __future__ import annotations

import inspect

import numpy as np

from .. import checks
from ..errors import ModelError
from .classical import check_belief, dense_model, prediction_novelty
from .dp import dp_efe
from .inputs import model_and_args, preferences
from .sophisticated import SearchSettings, SearchTree, search

__all__ = ["si_dpefe_search", "si_dpefe_efe"]


def si_dpefe_search(
    A: object,
    B: object = None,
    C: object = None,
    qs: object = None,
    horizon: int | None = None,
    *,
    depth: int = 2,
    gamma: float = 1.0,
    ambiguity: bool = True,
    prune: bool = True,
    action_threshold: float = 1 / 16,
    observation_threshold: float = 1 / 16,
    memory_limit: float | None = None,
    force: bool = False,
    log_C: object = None,
    novelty: float = 0.0,
    dp_plan: np.ndarray | None = None,
) -> SearchTree:
    """Sophisticated inference to ``depth`` decisions with DPEFE leaves for the rest of the ``horizon`` (module
    docstring), and the size of the tree it grew.

    Called as ``si_dpefe_search(A, B, C, qs, T, depth=K)`` on arrays or ``si_dpefe_search(model, qs, T, depth=K)``
    on a :class:`~dpefe.GenerativeModel`; the arguments are those of :func:`~dpefe.si_search`, and

    Args:
        depth: ``K`` in ``0..T``, the decisions searched as a tree (default 2).
        dp_plan: ``G_dp [T, U, S]``, ``dp_efe(model, T)`` with the same ``gamma``, ``ambiguity`` and ``novelty``,
            when it is at hand (one table serves every belief of a model); None computes it.

    Returns:
        A :class:`SearchTree`: ``G_root [U]``; ``nodes_per_depth`` counts the leaves at depth ``K`` too.

    Raises:
        ModelError: for bad arrays, or a ``dp_plan`` that is not ``[T, U, S]``.
        ConfigError: as :func:`~dpefe.si_search`, and for a depth outside ``0..T``.
        IntractableError: (field ``depth``) when the tree would need more than ``memory_limit``.
    """
    planner = "si_dpefe_efe"
    model, args = model_and_args(A, (B, C), {"qs": qs, "horizon": horizon}, planner=planner, log_C=log_C)
    T = checks.horizon(args["horizon"])
    K = checks.whole_number("depth", depth, high=T)
    A_, B_ = dense_model(model, planner)
    settings = SearchSettings(
        gamma, ambiguity, prune, action_threshold, observation_threshold, memory_limit, force
    ).checked()
    qs_ = check_belief(args["qs"], model.num_states)
    nov = prediction_novelty(model, A_, B_, novelty, planner)
    tail = None
    if K < T:
        if dp_plan is None:
            eta = 0.0 if nov is None else nov.scale
            dp_plan = dp_efe(model, T, gamma=settings.gamma, ambiguity=settings.ambiguity, novelty=eta)
        tail = _checked_plan(dp_plan, T, model.num_actions, model.num_states)[K]
    return search(A_, B_, preferences(model, planner), qs_, K, settings, novelty=nov, tail=tail)


def si_dpefe_efe(*args, **kwargs) -> np.ndarray:
    """Expected free energy of each first action by sophisticated inference with DPEFE leaves:
    ``si_dpefe_search(...).G_root``, ``[U]``; the arguments are those of :func:`si_dpefe_search`."""
    return si_dpefe_search(*args, **kwargs).G_root


si_dpefe_efe.__signature__ = inspect.signature(si_dpefe_search).replace(return_annotation=np.ndarray)  # type: ignore[attr-defined]


def _checked_plan(G: object, T: int, U: int, S: int) -> np.ndarray:
    G_ = np.asarray(G, dtype=float)
    if G_.shape != (T, U, S) or not np.all(np.isfinite(G_)):
        raise ModelError("dp_plan", f"expected dp_efe's finite G [T, U, S] = [{T}, {U}, {S}], got shape {G_.shape}")
    return G_
