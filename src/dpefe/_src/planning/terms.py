"""The first step's terms of an agent's expected free energy, action by action: what an agent's decision is made of.

Every planner's expected free energy of an action ``u`` splits into the terms of its first step and the rest::

    G(u) = risk(u) + ambiguity(u) - novelty(u) + future(u)

with ``novelty`` already weighted by the agent's ``eta`` (:mod:`dpefe._src.efe`). The forward planners (AIF at
``T = 1``, CAIF, SI, SI-DPEFE's tree) take the first step's terms of the predicted belief ``p = B[:, :, u] @ qs``
(:func:`belief_terms`, eq. 16, eqs. 25-26); DPEFE acts on ``sum_s qs[s] G[k, u, s]`` (eq. 34), so its first step's
terms are the terms of the columns ``B[:, s, u]`` (:func:`column_terms`) averaged under the belief
(:func:`state_terms`). ``future`` is what the plan adds
beyond the first step: 0 at a horizon of one decision.

Dense arrays, one run: these explain one decision (``dpefe.trace``), they are not on any hot path.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..efe import PredictionNovelty, column_efe, column_novelty, novelty_weights, risk
from ..maths import entropy
from .transitions import TransitionStep

__all__ = ["FirstStep", "belief_terms", "column_terms", "state_terms"]


class FirstStep(NamedTuple):
    """The first step's terms of each action's expected free energy, ``[U]`` each (``novelty`` weighted by
    ``eta``, the term the expected free energy subtracts)."""

    risk: np.ndarray
    ambiguity: np.ndarray
    novelty: np.ndarray


def belief_terms(
    A: np.ndarray | None,
    B: np.ndarray | TransitionStep,
    log_C: np.ndarray,
    qs: np.ndarray,
    *,
    ambiguity: bool = True,
    novelty: PredictionNovelty | None = None,
) -> FirstStep:
    """The terms of the prediction ``p_u = B[:, :, u] @ qs`` under each action: ``risk = KL(A p_u || C)``,
    ``ambiguity = p_u . H(A)`` (0 without ``ambiguity`` or for ``A = I``) and the weighted novelty of the step.

    Args:
        A: ``[O, S]``, or None for ``A = I``.
        B: ``[S, S, U]``, or the run's :class:`~dpefe._src.planning.transitions.TransitionStep` (sparse models).
        log_C: ``[O]`` log-preferences (up to a constant).
        qs: ``[S]`` the belief the decision is made on.
        novelty: the planner's :class:`~dpefe._src.efe.PredictionNovelty` (None: no novelty term).
    """
    p = np.einsum("tsu,s->ut", B, qs) if isinstance(B, np.ndarray) else B.advance(qs[None])  # [U, S]
    qo = p if A is None else p @ A.T
    r = risk(qo, log_C)
    amb = p @ entropy(A, axis=0) if ambiguity and A is not None else np.zeros_like(r)
    nov = np.zeros_like(r) if novelty is None else novelty(qs[None], p)
    return FirstStep(r, amb, nov)


def column_terms(
    A: np.ndarray | None,
    B: np.ndarray,
    log_C: np.ndarray,
    *,
    ambiguity: bool = True,
    novelty: float = 0.0,
    a_total: np.ndarray | None = None,
    b_total: np.ndarray | None = None,
) -> FirstStep:
    """The terms of every column ``B[:, s, u]``, DPEFE's immediate term, ``[U, S]`` each; DPEFE's first step
    under a belief ``qs`` (eq. 34) is ``sum_s qs[s] term[u, s]``, :func:`state_terms`.

    Args:
        A: ``[O, S]``, or None for ``A = I``.
        B: ``[S, S, U]``.
        log_C: ``[O]``.
        novelty: the weight ``eta`` (0: none); ``a_total [S]`` and ``b_total [S, U]`` the column totals of the
            learned ``A`` and ``B`` (None for a known part), as DPEFE's planner takes them.
    """
    with_risk = column_efe(A, B, log_C, ambiguity=False)  # [U, S]
    amb = np.zeros_like(with_risk)
    if ambiguity and A is not None:
        amb = np.einsum("tsu,t->us", B, entropy(A, axis=0))
    nov = np.zeros_like(with_risk)
    if novelty > 0 and (a_total is not None or b_total is not None):
        W_a = None if a_total is None else novelty_weights(A, a_total[None])
        W_b = None if b_total is None else novelty_weights(B, b_total[None])
        nov = novelty * column_novelty(A, W_a, B, W_b)
    return FirstStep(with_risk, amb, nov)


def state_terms(columns: FirstStep, qs: np.ndarray) -> FirstStep:
    """DPEFE's first step (eq. 34): the :func:`column_terms` ``[U, S]`` averaged under the belief ``qs [S]``."""
    return FirstStep(*(term @ qs for term in columns))
