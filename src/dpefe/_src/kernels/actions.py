"""Action probabilities from expected free energies (compiled): ``P(u) = softmax(log E - alpha G(u))`` (eq. 31).

One implementation for every active-inference agent and the compiled rollouts
(:mod:`dpefe._src.kernels.rollout`), so that an action drawn from the same uniform is the same on either path.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["action_softmax", "action_softmax_row"]


@njit(cache=True, inline="always")
def action_softmax_row(log_E, scale, g, out):  # pragma: no cover - compiled
    """``out = softmax(log_E - scale * g)`` over the ``U`` actions, after subtracting the maximum."""
    U = g.shape[0]
    top = -math.inf
    for u in range(U):
        out[u] = log_E[u] - scale * g[u]
        top = max(top, out[u])
    total = 0.0
    for u in range(U):
        out[u] = math.exp(out[u] - top)
        total += out[u]
    for u in range(U):
        out[u] /= total


@njit(cache=True)
def action_softmax(log_E, scale, G, out):  # pragma: no cover - compiled
    """:func:`action_softmax_row` for each row of ``G [k, U]`` with its precision ``scale [k]``."""
    for i in range(G.shape[0]):
        action_softmax_row(log_E, scale[i], G[i], out[i])
