"""One-step expected free energy at a belief: the planning of AIF (T = 1).

For a belief ``qs`` and each action ``u``: ``qs_u = B[:, :, u] @ qs``, ``qo_u = A @ qs_u`` and
``G(u) = KL(qo_u || C) + qs_u @ H(A)`` (eq:EFE_CAI_eqn and eq:SIAF_equation_3 with ``T = 1``). Classical and
sophisticated inference give exactly this at ``T = 1``; DPEFE's ``sum_s qs[s] G[0, u, s]`` agrees with it when
the belief is a point mass (a fully observed state) and bounds its risk from above otherwise (KL is convex).
"""

from __future__ import annotations

import numpy as np
from scipy.special import xlogy

from ..maths import entropy

__all__ = ["one_step_efe_at_belief"]


def one_step_efe_at_belief(
    A: np.ndarray, qs_next: np.ndarray, log_C: np.ndarray, *, ambiguity: bool = True
) -> np.ndarray:
    """``G(u) = KL(A @ qs_next[u] || C) + qs_next[u] @ H(A)`` for predicted beliefs ``qs_next``.

    Args:
        A: ``[O, S]`` or ``[N, O, S]``.
        qs_next: ``[N, U, S]`` predicted next-state beliefs (:func:`dpefe.inference.predict_all_actions`).
        log_C: ``[N, O]`` (or ``[O]``) logarithm of the preference (constants shift every action alike).
    Returns:
        ``[N, U]``.
    """
    qo = qs_next @ np.swapaxes(A, -1, -2)  # [N, U, O]
    g = np.sum(xlogy(qo, qo) - qo * np.asarray(log_C)[..., None, :], axis=-1)
    if ambiguity:
        h = entropy(A, axis=-2)  # [S] or [N, S]
        g = g + (qs_next @ h if h.ndim == 1 else np.einsum("nus,ns->nu", qs_next, h))
    return g
