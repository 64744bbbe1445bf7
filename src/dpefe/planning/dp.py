"""DPEFE: expected free energy by backward induction (the paper's section 5, Algorithm 2).

With ``risk[u, s] = KL(A @ B[:, s, u] || C)`` (eq:efeeqnpomdp, eq:Eq.obs) and
``amb[u, s] = sum_s' B[s', s, u] H(A[:, s'])`` (the expected ambiguity of eq:SIAF_equation_3)::

    G[T-1, u, s] = risk[u, s] + amb[u, s]
    Q_k(u | s)   = softmax_u(-gamma * G[k, :, s])                                     (eq:actdist)
    G[k, u, s]   = risk[u, s] + amb[u, s]
                   + sum_s' B[s', s, u] * sum_u' Q_{k+1}(u' | s') * G[k+1, u', s']    (eq:eq.rec.pl)

``G[0]`` is the first decision of a horizon-``T`` plan and ``G[T-1]`` the last. The cost is ``O(T U S^2)`` for a
dense ``B`` and ``O(T U nnz(B))`` for sparse slices, against ``O(S U^T)`` for policy enumeration.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.special import xlogy

from ..errors import ConfigError, ModelError
from ..maths import entropy, log_stable, softmax
from ..model import SUM_TOLERANCE, check_distribution, check_model_shapes

__all__ = ["dp_efe", "efe_at_belief", "one_step_efe"]


def _check_horizon(horizon: int) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ConfigError("horizon", f"expected a whole number >= 1, got {horizon!r}")
    return int(horizon)


def _check_gamma(gamma: float) -> float:
    gamma = float(gamma)
    if not np.isfinite(gamma) or gamma < 0:
        raise ConfigError("gamma", f"expected a finite precision >= 0, got {gamma!r}")
    return gamma


def _check_slice(name: str, m: object) -> sp.csr_array:
    m = sp.csr_array(m, dtype=float)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise ModelError(name, f"expected a square [S, S] slice, got shape {m.shape}")
    if not np.all(np.isfinite(m.data)):
        raise ModelError(name, "contains NaN or inf; every entry must be a finite number")
    if np.any(m.data < 0):
        raise ModelError(name, "contains negative entries; expected values >= 0")
    worst = np.max(np.abs(np.asarray(m.sum(axis=0)).ravel() - 1.0))
    if worst > SUM_TOLERANCE:
        raise ModelError(name, f"columns must sum to 1 (largest deviation {worst:.3g})")
    return m


def _is_identity(A: np.ndarray) -> bool:
    return A.shape[-1] == A.shape[-2] and bool(np.all(A == np.eye(A.shape[-1])))


def one_step_efe(A: np.ndarray, B: np.ndarray, log_C: np.ndarray, *, ambiguity: bool = True) -> np.ndarray:
    """Risk plus expected ambiguity of one action from one state, ``[..., U, S]`` (dense arrays).

    ``risk[u, s] = KL(A @ B[:, s, u] || C)``; ``amb[u, s] = sum_s' B[s', s, u] H(A[:, s'])``.

    Args:
        A: ``[..., O, S]``; B: ``[..., S, S, U]``.
        log_C: ``[..., O]``, the logarithm of the preference (``log_stable(C)``); an additive constant only
            shifts every entry of the result by the same amount.
    """
    Bt = np.moveaxis(B, -1, -3)  # [..., U, S', S]
    # qo[..., u, o, s]: predicted outcome of action u from state s.
    qo = Bt if _is_identity(A) else A[..., None, :, :] @ Bt
    g = np.sum(xlogy(qo, qo) - qo * log_C[..., None, :, None], axis=-2)
    if ambiguity:
        g = g + np.einsum("...jsu,...j->...us", B, entropy(A, axis=-2))
    return g


def _sparse_one_step(A, slices: list[sp.csr_array], log_c: np.ndarray, ambiguity: bool) -> np.ndarray:
    h_a = entropy(A.toarray() if sp.issparse(A) else A, axis=0) if ambiguity else None
    out = []
    for bu in slices:
        qo = (A @ bu).tocoo() if sp.issparse(A) else A @ bu.toarray()
        if sp.issparse(qo):
            terms = xlogy(qo.data, qo.data) - qo.data * log_c[qo.row]
            g = np.bincount(qo.col, weights=terms, minlength=bu.shape[1])
        else:
            g = np.sum(xlogy(qo, qo) - qo * log_c[:, None], axis=0)
        if ambiguity:
            g = g + bu.T @ h_a
        out.append(g)
    return np.stack(out)


def dp_efe(
    A: np.ndarray | sp.sparray,
    B: np.ndarray | Sequence[sp.sparray],
    C: np.ndarray | None,
    horizon: int,
    *,
    gamma: float = 1.0,
    ambiguity: bool = True,
    log_C: np.ndarray | None = None,
) -> np.ndarray:
    """Expected free energy of every action in every state, for every decision of a horizon-``T`` plan.

    Args:
        A: ``[..., O, S]`` likelihood, or one scipy sparse ``[O, S]`` matrix.
        B: ``[..., S, S, U]`` transitions ``B[s', s, u]``, or a list of ``U`` scipy sparse ``[S, S]`` slices
            ``B[:, :, u]`` (then ``A`` and ``C`` carry no batch axes and the cost is ``O(T U nnz(B))``).
        C: ``[..., O]`` preference over observations; zeros are allowed (logs are floored).
        horizon: ``T >= 1``, the number of decisions planned.
        gamma: precision of the action distribution inside the plan, ``Q_k(u | s) = softmax(-gamma G[k, :, s])``.
        ambiguity: include the expected-ambiguity term (the paper's derivation drops it; with ``A = I`` it is 0).
        log_C: instead of ``C`` (pass ``C=None``), its logarithm ``[..., O]``, e.g. unnormalised
            log-preferences as in pymdp, or ``log_softmax(c)`` of preferences too peaked for the log floor.

    Returns:
        ``G`` of shape ``[..., T, U, S]``; ``G[..., 0, :, :]`` is the first decision.

    Raises:
        ModelError: for arrays of the wrong shape, with NaN/inf or negative entries, or not normalised.
        ConfigError: for a horizon below 1 or a negative ``gamma``.
    """
    T = _check_horizon(horizon)
    gamma = _check_gamma(gamma)
    log_c = _log_preferences(C, log_C)

    if not isinstance(B, list | tuple):
        A_ = check_distribution("A", A.toarray() if sp.issparse(A) else A, axis=0, ndim=2)
        B_ = check_distribution("B", B, axis=0, ndim=3)
        check_model_shapes(A_, B_, log_c)
        immediate = one_step_efe(A_, B_, log_c, ambiguity=ambiguity)  # [..., U, S]
        step = np.ascontiguousarray(np.moveaxis(B_, -1, -3).swapaxes(-1, -2))  # [..., U, S, S']

        def expected_next(v: np.ndarray) -> np.ndarray:
            return (step @ v[..., None, :, None])[..., 0]

    else:
        slices = [_check_slice(f"B[:, :, {u}]", b) for u, b in enumerate(B)]
        A_ = _check_sparse_likelihood(A)
        S = slices[0].shape[0]
        if any(b.shape != (S, S) for b in slices) or A_.shape[-1] != S:
            raise ModelError("B", f"every slice must be [S, S] with S = {A_.shape[-1]} states of A")
        if log_c.shape != (A_.shape[0],):
            raise ModelError("C", f"expected shape [{A_.shape[0]}] with sparse B slices, got {log_c.shape}")
        immediate = _sparse_one_step(A_, slices, log_c, ambiguity)
        transposed = [sp.csr_array(b.T) for b in slices]

        def expected_next(v: np.ndarray) -> np.ndarray:
            return np.stack([bt @ v for bt in transposed])

    G = np.empty(immediate.shape[:-2] + (T,) + immediate.shape[-2:])
    G[..., T - 1, :, :] = immediate
    for k in range(T - 2, -1, -1):
        g_next = G[..., k + 1, :, :]
        value = np.sum(softmax(-gamma * g_next, axis=-2) * g_next, axis=-2)  # [..., S']
        G[..., k, :, :] = immediate + expected_next(value)
    return G


def _log_preferences(C: np.ndarray | None, log_C: np.ndarray | None) -> np.ndarray:
    """``log C`` from exactly one of a preference distribution ``C`` or its logarithm ``log_C``."""
    if (C is None) == (log_C is None):
        raise ModelError("C", "give either a preference distribution C or its logarithm log_C, not both")
    if C is not None:
        return log_stable(check_distribution("C", C, axis=0, ndim=1))
    log_c = np.asarray(log_C, dtype=float)
    if log_c.ndim < 1 or not np.all(np.isfinite(log_c)):
        raise ModelError("log_C", "expected an array [..., O] of finite log-preferences (no NaN or inf)")
    return log_c


def _check_sparse_likelihood(A) -> np.ndarray | sp.csr_array:
    if sp.issparse(A):
        A_ = sp.csr_array(A, dtype=float)
        if not np.all(np.isfinite(A_.data)) or np.any(A_.data < 0):
            raise ModelError("A", "entries must be finite and >= 0")
        worst = np.max(np.abs(np.asarray(A_.sum(axis=0)).ravel() - 1.0))
        if worst > SUM_TOLERANCE:
            raise ModelError("A", f"columns must sum to 1 (largest deviation {worst:.3g})")
        return A_
    A_ = check_distribution("A", A, axis=0, ndim=2)
    if A_.ndim != 2:
        raise ModelError("A", f"expected [O, S] without batch axes when B is sparse, got {A_.shape}")
    return A_


def efe_at_belief(G: np.ndarray, qs: np.ndarray, step: int | np.ndarray) -> np.ndarray:
    """Expected free energy of each action under a belief: ``sum_s qs[s] G[k, u, s]`` (eq:action_sampling).

    Args:
        G: ``[..., T, U, S]`` from :func:`dp_efe`.
        qs: ``[..., S]`` belief over states.
        step: decision index ``k`` (an int, or ``[...]`` ints, one per batch row).
    Returns:
        ``[..., U]``.
    """
    step = np.asarray(step)
    if step.ndim == 0:
        g_k = G[..., int(step), :, :]
    else:
        g_k = np.take_along_axis(G, step[..., None, None, None], axis=-3)[..., 0, :, :]
    return np.einsum("...us,...s->...u", g_k, qs)
