"""DPEFE: expected free energy by backward induction (the paper's section 5, Algorithm 2).

With ``risk[u, s] = KL(A @ B[:, s, u] || C)`` (eq:efeeqnpomdp, eq:Eq.obs) and
``amb[u, s] = sum_s' B[s', s, u] H(A[:, s'])`` (the expected ambiguity of eq:SIAF_equation_3)::

    G[T-1, u, s] = risk[u, s] + amb[u, s]
    Q_k(u | s)   = softmax_u(-gamma * G[k, :, s])                                     (eq:actdist)
    G[k, u, s]   = risk[u, s] + amb[u, s]
                   + sum_s' B[s', s, u] * sum_u' Q_{k+1}(u' | s') * G[k+1, u', s']    (eq:eq.rec.pl)

``G[0]`` is the first decision of a horizon-``T`` plan and ``G[T-1]`` the last.

Everything the recursion needs from ``B`` is the product ``v -> sum_s' B[s', s, u] v[s']`` and the risk; three
transition operators provide them:

- dense: ``O(U S^2)`` per backward step;
- sparse slices (a list of scipy matrices): ``O(U S + nnz(B))``;
- background plus sparse residual, chosen automatically (from ``SPARSE_MIN_STATES`` states up, where it pays)
  for a dense ``B`` whose columns are their minimum plus a sparse residual, ``B[:, s, u] = x0[s, u] + R[:, s, u]``
  — a true sparse ``B``, or one learned from a flat Dirichlet prior (every entry no count has touched equals its
  column's minimum): ``O(U S + nnz(R))`` per step, and for the risk too when ``A`` is sparse. The split is exact
  for any ``B``.

So the cost of a plan is ``O(T U (S + nnz))`` with the paper's sparse dynamics, against ``O(S U^T)`` for policy
enumeration.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.sparse as sp
from scipy.special import xlogy

from ..errors import ConfigError, ModelError
from ..maths import entropy, log_stable
from ..model import SUM_TOLERANCE, check_distribution, check_model_shapes

__all__ = ["dp_efe", "efe_at_belief", "one_step_efe", "SPARSE_SHARE", "SPARSE_MIN_STATES"]

#: A dense ``B`` (or ``A``) is treated as sparse when at most this share of its residual entries are nonzero.
SPARSE_SHARE = 0.2
#: ... and when it has at least this many states: below, dense products are faster than sparse ones.
SPARSE_MIN_STATES = 64

Operator = Callable[[np.ndarray], np.ndarray]


def _check_horizon(horizon: int) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ConfigError("horizon", f"expected a whole number >= 1, got {horizon!r}")
    return int(horizon)


def _check_gamma(gamma: float) -> float:
    gamma = float(gamma)
    if not np.isfinite(gamma) or gamma < 0:
        raise ConfigError("gamma", f"expected a finite precision >= 0, got {gamma!r}")
    return gamma


def _check_sparse(name: str, m: object, *, square: bool) -> sp.csr_array:
    m = sp.csr_array(m, dtype=float)
    if m.ndim != 2 or (square and m.shape[0] != m.shape[1]):
        raise ModelError(name, f"expected a {'square [S, S]' if square else '[O, S]'} matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m.data)):
        raise ModelError(name, "contains NaN or inf; every entry must be a finite number")
    if np.any(m.data < 0):
        raise ModelError(name, "contains negative entries; expected values >= 0")
    worst = np.max(np.abs(np.asarray(m.sum(axis=0)).ravel() - 1.0))
    if worst > SUM_TOLERANCE:
        raise ModelError(name, f"columns must sum to 1 (largest deviation {worst:.3g})")
    return m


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


def _is_identity(A: np.ndarray) -> bool:
    return A.shape[-1] == A.shape[-2] and bool(np.all(A == np.eye(A.shape[-1])))


def one_step_efe(A: np.ndarray, B: np.ndarray, log_C: np.ndarray, *, ambiguity: bool = True) -> np.ndarray:
    """Risk plus expected ambiguity of one action from one state, ``[..., U, S]``, computed densely.

    ``risk[u, s] = KL(A @ B[:, s, u] || C)``; ``amb[u, s] = sum_s' B[s', s, u] H(A[:, s'])``. This is ``G[T-1]``.

    Args:
        A: ``[..., O, S]``; B: ``[..., S, S, U]``.
        log_C: ``[..., O]``, the logarithm of the preference (``log_stable(C)``); an additive constant only
            shifts every entry of the result by the same amount.
    """
    Bt = np.moveaxis(B, -1, -3)  # [..., U, S', S]
    qo = Bt if _is_identity(A) else A[..., None, :, :] @ Bt  # qo[..., u, o, s]: outcome of u from s
    g = np.sum(xlogy(qo, qo) - qo * log_C[..., None, :, None], axis=-2)
    if ambiguity:
        g = g + np.einsum("...jsu,...j->...us", B, entropy(A, axis=-2))
    return g


# ---------------------------------------------------------------------------------------------- operators


def _dense_operator(B: np.ndarray) -> Operator:
    step = np.ascontiguousarray(np.moveaxis(B, -1, -3).swapaxes(-1, -2))  # [..., U, S, S']
    return lambda v: (step @ v[..., None, :, None])[..., 0]


def _slices_operator(slices: list[sp.csr_array]) -> Operator:
    transposed = [sp.csr_array(b.T) for b in slices]
    return lambda v: np.stack([bt @ v for bt in transposed])


def _slices_risk(A, slices: list[sp.csr_array], log_c: np.ndarray) -> np.ndarray:
    out = []
    for bu in slices:
        qo = (A @ bu).tocoo() if sp.issparse(A) else A @ bu.toarray()
        if sp.issparse(qo):
            terms = xlogy(qo.data, qo.data) - qo.data * log_c[qo.row]
            out.append(np.bincount(qo.col, weights=terms, minlength=bu.shape[1]))
        else:
            out.append(np.sum(xlogy(qo, qo) - qo * log_c[:, None], axis=0))
    return np.stack(out)


class _BackgroundPlusSparse:
    """``B[:, s, u] = x0[s, u] + R[:, s, u]`` with ``x0`` the column minimum and ``R`` sparse, for ``k`` runs.

    ``M`` holds ``R`` transposed as one block-diagonal matrix: row ``(n, u, s)``, column ``(n, s')``.
    """

    def __init__(self, B: np.ndarray, batch: tuple[int, ...]) -> None:
        S, U = B.shape[-2], B.shape[-1]
        self.k = int(np.prod(B.shape[:-3], dtype=np.int64))
        self.S, self.U, self.batch = S, U, batch
        flat = B.reshape(self.k, S, S, U)
        x0 = flat.min(axis=1)  # [k, S, U]
        residual = flat - x0[:, None]
        n, s_next, s, u = np.nonzero(residual)
        #: Share of nonzero residual entries in each run's ``B``.
        self.row_share = np.bincount(n, minlength=self.k) / flat[0].size
        if not self.sparse:
            return
        self.M = sp.csr_array(
            (residual[n, s_next, s, u], ((n * U + u) * S + s, n * S + s_next)), shape=(self.k * U * S, self.k * S)
        )
        self.x0 = np.ascontiguousarray(x0.transpose(0, 2, 1))  # [k, U, S]

    @property
    def sparse(self) -> bool:
        """Every run's residual is sparse enough for the split to pay."""
        return bool(np.all(self.row_share <= SPARSE_SHARE))

    def __call__(self, v: np.ndarray) -> np.ndarray:
        """``sum_s' B[s', s, u] v[..., s']`` as ``[..., U, S]``."""
        S, U = self.S, self.U
        if self.k == 1:  # one B for every row of v: one sparse product with many columns
            rows = v.reshape(-1, S)
            out = (self.M @ rows.T).T.reshape(-1, U, S) + self.x0 * rows.sum(axis=-1)[:, None, None]
            return out.reshape(v.shape[:-1] + (U, S))
        flat = np.broadcast_to(v, self.batch + (S,)).reshape(self.k, S)
        out = (self.M @ flat.reshape(-1)).reshape(self.k, U, S) + self.x0 * flat.sum(axis=-1)[:, None, None]
        return out.reshape(self.batch + (U, S))

    def risk(self, A: sp.csr_array, log_c: np.ndarray) -> np.ndarray:
        """``KL(A @ B[:, s, u] || C)`` as ``[..., U, S]`` for a shared sparse ``A [O, S]``, in ``O(nnz)``.

        With ``qo = x0 r + Q`` (``r = A @ 1``, ``Q = A @ R`` sparse), ``sum_o qo_o log qo_o`` is the background's
        closed form ``x0 log(x0) sum(r) + x0 sum(r log r)`` plus, over the nonzeros of ``Q``,
        ``f(x0 r_o + Q_o) - f(x0 r_o)`` with ``f(x) = x log x``; and
        ``sum_o qo_o log C_o = x0 (r . log C) + Q . log C``.
        """
        k, U, S = self.k, self.U, self.S
        O = A.shape[0]
        r = np.asarray(A.sum(axis=1)).ravel()  # [O]
        At = sp.csr_array(A.T)
        Q = sp.csr_array(self.M @ (sp.block_diag([At] * k, format="csr") if k > 1 else At))
        x0 = self.x0.reshape(-1)  # rows (n, u, s), as M's
        rows = np.repeat(np.arange(Q.shape[0]), np.diff(Q.indptr))
        base = x0[rows] * r[Q.indices % O]
        sparse_part = xlogy(base + Q.data, base + Q.data) - xlogy(base, base)
        entropy_part = xlogy(x0, x0) * r.sum() + x0 * xlogy(r, r).sum()
        entropy_part += np.bincount(rows, weights=sparse_part, minlength=Q.shape[0])
        if k > 1:  # per-run C, flattened as Q's columns (n, o)
            lc = np.broadcast_to(log_c, self.batch + (O,)).reshape(k, O)
            cross = x0 * np.repeat(lc @ r, U * S) + Q @ lc.reshape(-1)
            return (entropy_part - cross).reshape(self.batch + (U, S))
        lc = log_c.reshape(-1, O)  # [m, O]: one B, one or several C
        cross = x0[None, :] * (lc @ r)[:, None] + (Q @ lc.T).T
        return (entropy_part[None, :] - cross).reshape(log_c.shape[:-1] + (U, S))


def _sparse_likelihood(A: np.ndarray) -> sp.csr_array | None:
    """``A [O, S]`` as a sparse matrix when it is shared and sparse enough, else None."""
    if A.ndim != 2 or np.count_nonzero(A) > SPARSE_SHARE * A.size:
        return None
    return sp.csr_array(A)


# ---------------------------------------------------------------------------------------------- planning


def dp_efe(
    A: np.ndarray | sp.sparray,
    B: np.ndarray | Sequence[sp.sparray],
    C: np.ndarray | None,
    horizon: int,
    *,
    gamma: float = 1.0,
    ambiguity: bool = True,
    log_C: np.ndarray | None = None,
    exploit_structure: bool = True,
) -> np.ndarray:
    """Expected free energy of every action in every state, for every decision of a horizon-``T`` plan.

    Args:
        A: ``[..., O, S]`` likelihood, or one scipy sparse ``[O, S]`` matrix.
        B: ``[..., S, S, U]`` transitions ``B[s', s, u]``, or a list of ``U`` scipy sparse ``[S, S]`` slices
            ``B[:, :, u]`` (then ``A`` and ``C`` carry no batch axes).
        C: ``[..., O]`` preference over observations; zeros are allowed (logs are floored).
        horizon: ``T >= 1``, the number of decisions planned.
        gamma: precision of the action distribution inside the plan, ``Q_k(u | s) = softmax(-gamma G[k, :, s])``.
        ambiguity: include the expected-ambiguity term (the paper's derivation drops it; with ``A = I`` it is 0).
        log_C: instead of ``C`` (pass ``C=None``), its logarithm ``[..., O]``, e.g. unnormalised
            log-preferences as in pymdp, or ``log_softmax(c)`` of preferences too peaked for the log floor.
        exploit_structure: use the background-plus-sparse operator for a dense ``B`` when its residual is sparse
            (default True); False always multiplies densely. Both give the same ``G`` up to rounding.

    Returns:
        ``G`` of shape ``[..., T, U, S]``; ``G[..., 0, :, :]`` is the first decision.

    Raises:
        ModelError: for arrays of the wrong shape, with NaN/inf or negative entries, or not normalised.
        ConfigError: for a horizon below 1 or a negative ``gamma``.
    """
    T = _check_horizon(horizon)
    gamma = _check_gamma(gamma)
    log_c = _log_preferences(C, log_C)

    if isinstance(B, list | tuple):
        if not B:
            raise ModelError("B", "expected U >= 1 sparse [S, S] slices, got an empty list")
        slices = [_check_sparse(f"B[:, :, {u}]", b, square=True) for u, b in enumerate(B)]
        A_ = _check_sparse("A", A, square=False) if sp.issparse(A) else check_distribution("A", A, axis=0, ndim=2)
        S = slices[0].shape[0]
        if A_.ndim != 2:
            raise ModelError("A", f"expected [O, S] without batch axes when B is sparse, got {A_.shape}")
        if any(b.shape != (S, S) for b in slices) or A_.shape[-1] != S:
            raise ModelError("B", f"every slice must be [S, S] with S = {A_.shape[-1]} states of A")
        if log_c.shape != (A_.shape[0],):
            field = "C" if log_C is None else "log_C"
            raise ModelError(field, f"expected shape [{A_.shape[0]}] with sparse B slices, got {log_c.shape}")
        if not sp.issparse(A_):
            A_ = _sparse_likelihood(A_) if _sparse_likelihood(A_) is not None else A_
        expected_next = _slices_operator(slices)
        immediate = _slices_risk(A_, slices, log_c)
        h_a = entropy(A_.toarray() if sp.issparse(A_) else A_, axis=0)
    else:
        A_ = check_distribution("A", A.toarray() if sp.issparse(A) else A, axis=0, ndim=2)
        B_ = check_distribution("B", B, axis=0, ndim=3)
        if log_c.shape[-1] != A_.shape[-2]:
            field = "C" if log_C is None else "log_C"
            raise ModelError(field, f"has {log_c.shape[-1]} observations but A has {A_.shape[-2]} (A is [O, S])")
        check_model_shapes(A_, B_, log_c)
        try:
            batch = np.broadcast_shapes(A_.shape[:-2], B_.shape[:-3], log_c.shape[:-1])
        except ValueError:
            raise ModelError(
                "B",
                f"batch axes do not match: A {A_.shape[:-2]}, B {B_.shape[:-3]}, C {log_c.shape[:-1]} "
                "(each must be absent or equal)",
            ) from None
        use = exploit_structure and B_.shape[-2] >= SPARSE_MIN_STATES and B_.shape[:-3] in ((), batch)
        structured = _BackgroundPlusSparse(B_, batch) if use else None
        if (
            structured is not None
            and not structured.sparse
            and B_.ndim == 4
            and np.any(structured.row_share <= SPARSE_SHARE)
        ):
            # Runs differ in structure: plan each group on its own path, so that a run gets the same numbers
            # whatever batch it is in.
            return _plan_groups(A_, B_, log_c, T, gamma, ambiguity, structured.row_share <= SPARSE_SHARE)
        if structured is not None and structured.sparse:
            expected_next = structured
            A_sparse = _sparse_likelihood(A_)
            if A_sparse is not None:
                immediate = structured.risk(A_sparse, log_c)
            else:
                immediate = one_step_efe(A_, B_, log_c, ambiguity=False)
        else:
            expected_next = _dense_operator(B_)
            immediate = one_step_efe(A_, B_, log_c, ambiguity=False)
        immediate = np.broadcast_to(immediate, batch + immediate.shape[-2:])
        h_a = entropy(A_, axis=-2)
    if ambiguity:
        immediate = immediate + expected_next(h_a)

    G = np.empty(immediate.shape[:-2] + (T,) + immediate.shape[-2:])
    G[..., T - 1, :, :] = immediate
    for k in range(T - 2, -1, -1):
        G[..., k, :, :] = immediate + expected_next(_expected_value(G[..., k + 1, :, :], gamma))
    return G


def _plan_groups(A, B, log_c, T, gamma, ambiguity, sparse_rows: np.ndarray) -> np.ndarray:
    """``dp_efe`` for a batch ``[N, S, S, U]``, the runs with a sparse residual and the others planned apart."""
    G = np.empty((B.shape[0], T, B.shape[-1], B.shape[-2]))
    for rows, structure in ((sparse_rows, True), (~sparse_rows, False)):
        G[rows] = dp_efe(
            A[rows] if A.ndim == 3 else A,
            B[rows],
            None,
            T,
            gamma=gamma,
            ambiguity=ambiguity,
            log_C=log_c[rows] if log_c.ndim == 2 else log_c,
            exploit_structure=structure,
        )
    return G


def _expected_value(g: np.ndarray, gamma: float) -> np.ndarray:
    """``sum_u softmax(-gamma g)[u] g[u]`` over the action axis of ``g [..., U, S]``: ``[..., S]``."""
    w = np.exp(-gamma * (g - g.min(axis=-2, keepdims=True)))
    return np.sum(w * g, axis=-2) / np.sum(w, axis=-2)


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
