"""Learning: Dirichlet updates of ``A`` and ``B`` (eq. 11, eq. 13) and of preferences ``C``.

Counts:

- ``b[:, :, u] += lr * Q(u_{t-1}) * outer(qs_t, qs_{t-1})``  (eq. 11)
- ``a += lr * outer(onehot(o_t), qs_t)``                     (eq. 13)

``Q(u_{t-1})`` is the action taken (a one-hot vector) or, optionally, the distribution it was sampled from.
The means ``A``, ``B`` are recovered with :func:`dpefe.dirichlet_mean`.

Preferences, after Z-learning (eq. 35, eq. 36, eq. 37)::

    c(o_t) <- (1 - eta_t) c(o_t) + eta_t exp(r_t) c(o_{t+1}),    eta_t = e / (e + t),    C = softmax(c)
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError
from .inference import support_groups

__all__ = [
    "add_transition_counts",
    "add_likelihood_counts",
    "z_learning_rate",
    "update_desirability",
]


def add_transition_counts(
    b: np.ndarray,
    rows: np.ndarray,
    qs_prev: np.ndarray,
    qs: np.ndarray,
    actions: np.ndarray,
    *,
    lr: float = 1.0,
    tol: float = 0.0,
) -> None:
    """In place, for a batch of runs: ``b[n, :, :, u_n] += lr * outer(qs[i], qs_prev[i])`` for ``n = rows[i]``.

    Args:
        b: ``[N, S, S, U]`` counts, modified in place.
        rows: ``[k]`` run indices.
        qs_prev, qs: ``[k, S]`` beliefs before and after the transition.
        actions: ``[k]`` actions taken.
        lr: learning rate scaling the counts.
        tol: belief entries ``<= tol`` may be left out of the outer product
            (:func:`~dpefe._src.inference.belief_support`; 0 keeps every entry); a tiny value such as 1e-12 makes the
            update ``O(support^2)`` instead of ``O(S^2)`` and changes each count by at most ``lr * tol``.
    """
    _check_distinct(rows)
    actions = np.asarray(actions)
    for part, (after, before) in support_groups([qs, qs_prev], tol):
        w = np.take_along_axis(qs[part], after, axis=1)[:, :, None]
        w = w * np.take_along_axis(qs_prev[part], before, axis=1)[:, None, :]
        # Index tuples are distinct (distinct rows, distinct support entries), so the fancy += adds every term.
        b[rows[part, None, None], after[:, :, None], before[:, None, :], actions[part, None, None]] += lr * w


def _check_distinct(rows: np.ndarray) -> None:
    if np.unique(rows).size != np.size(rows):
        raise ConfigError("rows", "each run may appear once in a count update (a repeated row would lose updates)")


def add_likelihood_counts(a: np.ndarray, rows: np.ndarray, obs: np.ndarray, qs: np.ndarray, *, lr: float = 1.0) -> None:
    """In place, for a batch of runs: ``a[n, o_n, :] += lr * qs[i]`` for ``n = rows[i]`` (eq. 13)."""
    _check_distinct(rows)
    a[rows, obs, :] += lr * qs


def z_learning_rate(e: float, t: np.ndarray | int) -> np.ndarray:
    """``eta_t = e / (e + t)`` (eq. 37)."""
    return e / (e + np.asarray(t, dtype=float))


def update_desirability(
    c: np.ndarray,
    obs: np.ndarray,
    next_obs: np.ndarray,
    reward: np.ndarray,
    eta: np.ndarray,
    rows: np.ndarray | None = None,
) -> None:
    """One Z-learning step on the desirabilities ``c``, in place (eq. 36)::

        c[o_t] <- (1 - eta_t) c[o_t] + eta_t exp(r_t) c[o_{t+1}]

    Args:
        c: ``[O]`` or ``[N, O]`` desirabilities (positive), changed in place.
        obs: ``o_t``, an int or ``[k]``; next_obs: ``o_{t+1}``; reward: ``r_t``; eta: ``eta_t`` (same shapes).
        rows: ``[k]``, the rows of ``c`` (default: every row, in order).
    """
    if c.ndim == 1:
        c[obs] = (1 - eta) * c[obs] + eta * np.exp(reward) * c[next_obs]
        return
    rows = np.arange(c.shape[0]) if rows is None else rows
    c[rows, obs] = (1 - eta) * c[rows, obs] + eta * np.exp(reward) * c[rows, next_obs]
