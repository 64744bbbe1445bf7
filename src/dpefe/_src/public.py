"""The public helpers of ``dpefe``, checked: shapes, finiteness, ranges, integer indices in range, distributions
that are distributions. Each refuses bad input with one :class:`~dpefe.InputError` naming the argument and
then calls the unchecked function of :mod:`~dpefe._src.maths`, :mod:`~dpefe._src.inference`,
:mod:`~dpefe._src.learning` or :mod:`~dpefe._src.planning.classical`, which is what the package itself calls in its
hot loops (validate once, then trust).
"""

from __future__ import annotations

import numpy as np

from . import checks, inference, learning, maths
from .errors import InputError, ModelError

__all__ = [
    "softmax",
    "entropy",
    "kl_divergence",
    "log_stable",
    "dirichlet_mean",
    "z_learning_rate",
    "update_desirability",
    "infer_states",
    "predict_states",
    "first_action_marginal",
]


def _axis(field: str, axis: object, ndim: int) -> int:
    if not checks.is_whole(axis) or not -ndim <= axis < ndim:  # type: ignore[operator]
        raise InputError(field, f"expected an axis in {-ndim}..{ndim - 1} of a {ndim}-axis array, got {axis!r}")
    return int(axis) % ndim  # type: ignore[call-overload]


def _reals_or_minus_inf(field: str, value: object) -> np.ndarray:
    """A float array of at least one axis of real numbers, each finite or ``-inf``."""
    if not _numeric(value):  # strings, complex, booleans, ragged lists: refused in real_array's words
        return checks.real_array(field, value, ndim=1)
    raw = np.asarray(value, dtype=float)
    checks.real_array(field, np.where(raw == -np.inf, 0.0, raw), ndim=1)
    return raw


def _numeric(value: object) -> bool:
    try:
        return np.asarray(value).dtype.kind in "iuf"
    except (TypeError, ValueError):
        return False


def _distributions(field: str, value: object, axis: int = -1) -> tuple[np.ndarray, int]:
    """A float array whose slices along ``axis`` are distributions (non-negative, summing to 1)."""
    arr = checks.number_array(field, value, ndim=1)
    axis = _axis("axis", axis, arr.ndim)
    worst = float(np.max(np.abs(arr.sum(axis=axis) - 1.0)))
    if worst > checks.SUM_TOLERANCE:
        raise ModelError(field, f"expected distributions along axis {axis} (largest deviation of a sum {worst:.3g})")
    return arr, axis


def _indices(field: str, value: object, size: int) -> np.ndarray:
    """Integer indices in ``0..size - 1`` (no wrap-around of negatives)."""
    arr = np.asarray(value)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise InputError(field, f"expected integer indices, got {arr.dtype}")
    if arr.size and (arr.min() < 0 or arr.max() >= size):
        raise InputError(field, f"expected indices in 0..{size - 1}, got values in {arr.min()}..{arr.max()}")
    return arr.astype(np.intp)


def softmax(x: object, axis: int = -1) -> np.ndarray:
    """``exp(x) / sum(exp(x))`` along ``axis`` (:func:`dpefe._src.maths.softmax`): ``x`` real, ``-inf`` allowed
    (probability 0), ``+inf`` and NaN refused, and every slice needs a finite entry."""
    arr = _reals_or_minus_inf("x", x)
    axis = _axis("axis", axis, arr.ndim)
    if np.any(np.all(arr == -np.inf, axis=axis)):
        raise InputError("x", f"every slice along axis {axis} needs a finite entry (one is all -inf)")
    return maths.softmax(arr, axis=axis)


def entropy(p: object, axis: int = -1) -> np.ndarray:
    """Shannon entropy of the distributions ``p`` along ``axis``, in nats (:func:`dpefe._src.maths.entropy`)."""
    arr, axis = _distributions("p", p, axis)
    return maths.entropy(arr, axis=axis)


def kl_divergence(p: object, q: object, axis: int = -1) -> np.ndarray:
    """``KL(p || q)`` along ``axis`` for distributions ``p`` and ``q`` of broadcastable shapes (``q`` may hold
    zeros, floored at ``LOG_FLOOR``; :func:`dpefe._src.maths.kl_divergence`)."""
    p_arr, axis_p = _distributions("p", p, axis)
    q_arr, axis_q = _distributions("q", q, axis)
    if axis_p - p_arr.ndim != axis_q - q_arr.ndim:  # the same axis counted from the end, as broadcasting aligns
        raise InputError("axis", f"axis {axis} is not the same axis of p {p_arr.shape} and q {q_arr.shape}")
    try:
        shape = np.broadcast_shapes(p_arr.shape, q_arr.shape)
    except ValueError:
        raise InputError("q", f"shape {q_arr.shape} does not broadcast with p's {p_arr.shape}") from None
    if p_arr.shape[axis_p] != q_arr.shape[axis_q]:
        raise InputError("q", f"expected {p_arr.shape[axis_p]} outcomes along axis {axis}, got {q_arr.shape[axis_q]}")
    last = axis_p - p_arr.ndim
    return maths.kl_divergence(np.broadcast_to(p_arr, shape), np.broadcast_to(q_arr, shape), axis=last)


def log_stable(x: object) -> np.ndarray:
    """``log(max(x, LOG_FLOOR))`` elementwise, for ``x`` finite and non-negative (probabilities, counts)."""
    arr = checks.real_array("x", x, ndim=0)
    if np.any(arr < 0):
        raise InputError("x", f"expected values >= 0, got {arr.min():.3g}")
    return maths.log_stable(arr)


def dirichlet_mean(counts: object, axis: int = 0) -> np.ndarray:
    """The mean ``counts / sum(counts)`` along ``axis`` (:func:`dpefe._src.maths.dirichlet_mean`): counts finite,
    non-negative, every sum along ``axis`` positive."""
    arr = checks.number_array("counts", counts, ndim=1)
    axis = _axis("axis", axis, arr.ndim)
    if np.any(arr.sum(axis=axis) <= 0):
        raise ModelError("counts", f"every sum along axis {axis} must be positive (add a small prior)")
    return maths.dirichlet_mean(arr, axis=axis)


def z_learning_rate(e: object, t: object) -> np.ndarray:
    """``eta_t = e / (e + t)`` (eq. 37) for ``e >= 0`` and step counts ``t`` (whole numbers ``>= 0``)."""
    e = checks.positive("e", e, allow_zero=True)
    steps = np.asarray(t)
    if steps.dtype == bool or not np.issubdtype(steps.dtype, np.integer) or (steps.size and steps.min() < 0):
        raise InputError("t", f"expected step counts (whole numbers >= 0), got {t!r}")
    if e == 0 and steps.size and steps.min() == 0:
        raise InputError("t", "with e = 0, eta_0 = 0 / 0; steps count from 1")
    return learning.z_learning_rate(e, steps)


def update_desirability(
    c: np.ndarray, obs: object, next_obs: object, reward: object, eta: object, rows: object = None
) -> None:
    """One Z-learning step on ``c`` in place (eq. 36; :func:`dpefe._src.learning.update_desirability`).

    ``c``: a writable float array ``[O]`` or ``[N, O]`` of positive finite desirabilities; ``obs``, ``next_obs``:
    observation indices in ``0..O-1``; ``reward`` finite; ``eta`` in ``[0, 1]``; ``rows``: row indices of ``c``
    (``[N, O]`` only), one per update; all of one shape.
    """
    if not isinstance(c, np.ndarray) or c.dtype != float or c.ndim not in (1, 2) or not c.flags.writeable:
        raise InputError("c", "expected a writable float64 array [O] or [N, O] (it is updated in place)")
    if not np.all(np.isfinite(c)) or np.any(c <= 0):
        raise InputError("c", "desirabilities must be finite and positive")
    O = c.shape[-1]
    o, o_next = _indices("obs", obs, O), _indices("next_obs", next_obs, O)
    r = checks.real_array("reward", reward, ndim=0)
    rate = checks.real_array("eta", eta, ndim=0)
    if np.any((rate < 0) | (rate > 1)):
        raise InputError("eta", "expected learning rates in [0, 1]")
    shapes = {o.shape, o_next.shape, r.shape, rate.shape}
    if c.ndim == 1:
        if rows is not None:
            raise InputError("rows", "rows index the runs of c [N, O]; c here is [O]")
        if len(shapes) != 1 or o.ndim != 0:
            raise InputError("obs", "with c [O], obs, next_obs, reward and eta are single values")
        learning.update_desirability(c, int(o), int(o_next), float(r), float(rate))
        return
    row = np.arange(c.shape[0]) if rows is None else _indices("rows", rows, c.shape[0])
    shapes.add(row.shape)
    if len(shapes) != 1 or o.ndim != 1:
        raise InputError("obs", f"expected obs, next_obs, reward, eta and rows of one shape [k], got {sorted(shapes)}")
    if np.unique(row).size != row.size:
        raise InputError("rows", "each row may be updated once per call")
    learning.update_desirability(c, o, o_next, r, rate, row)


def infer_states(prior: object, A: object, obs: object, *, models: object = None) -> np.ndarray:
    """The posterior ``softmax(log prior + log A[o, :])`` (eq. 8; :func:`dpefe._src.inference.infer_states`).

    ``prior [..., S]`` distributions; ``A [O, S]`` (or ``[M, O, S]``, one per row) with columns that are
    distributions; ``obs`` indices in ``0..O-1`` of shape ``prior.shape[:-1]``; ``models`` ``[k]`` in ``0..M-1``.
    """
    prior_arr, _ = _distributions("prior", prior, -1)
    A_arr = checks.distribution("A", A, ndim=2)
    if A_arr.ndim > 3:
        raise ModelError("A", f"expected [O, S] or [M, O, S], got shape {A_arr.shape}")
    O, S = A_arr.shape[-2:]
    if prior_arr.shape[-1] != S:
        raise ModelError("prior", f"expected {S} states (A has {S} columns), got {prior_arr.shape[-1]}")
    o = _indices("obs", obs, O)
    if o.shape != prior_arr.shape[:-1]:
        raise InputError("obs", f"expected one observation per belief, shape {prior_arr.shape[:-1]}, got {o.shape}")
    batch = None
    if A_arr.ndim == 3:
        if o.ndim != 1:
            raise InputError("obs", "with a batched A [M, O, S], obs is [k]")
        batch = np.arange(o.shape[0]) if models is None else _indices("models", models, A_arr.shape[0])
        if batch.shape != o.shape:
            raise InputError("models", f"expected one model per observation, shape {o.shape}, got {batch.shape}")
    elif models is not None:
        raise InputError("models", "models index a batched A [M, O, S]")
    return inference.infer_states(prior_arr, A_arr, o, models=batch)


def predict_states(B: object, qs: object, action: object, *, models: object = None, tol: float = 0.0) -> np.ndarray:
    """The prior over the next state ``B[:, :, u] @ qs`` (eq. 10; :func:`dpefe._src.inference.predict_states`).

    ``B [S, S, U]`` (or ``[M, S, S, U]``) with columns that are distributions; ``qs`` ``[S]`` or ``[k, S]``
    distributions; ``action`` an index in ``0..U-1`` (``[k]`` for ``[k, S]``); ``models`` ``[k]`` in ``0..M-1``;
    ``tol`` in ``[0, 1)``.
    """
    B_arr = checks.distribution("B", B, ndim=3)
    if B_arr.ndim > 4 or B_arr.shape[-3] != B_arr.shape[-2]:
        raise ModelError("B", f"expected [S, S, U] or [M, S, S, U], got shape {B_arr.shape}")
    S, U = B_arr.shape[-2], B_arr.shape[-1]
    q, _ = _distributions("qs", qs, -1)
    if q.ndim > 2 or q.shape[-1] != S:
        raise ModelError("qs", f"expected [S] or [k, S] with S = {S}, got shape {q.shape}")
    u = _indices("action", action, U)
    tol = checks.probability("tol", tol, below_one=True)
    if q.ndim == 1:
        if u.ndim != 0 or B_arr.ndim != 3 or models is not None:
            raise InputError("action", "with qs [S], action is one index and B is [S, S, U]")
        return inference.predict_states(B_arr, q, int(u), tol=tol)
    if u.shape != (q.shape[0],):
        raise InputError("action", f"expected one action per belief, shape [{q.shape[0]}], got {u.shape}")
    batch = None
    if B_arr.ndim == 4:
        batch = np.arange(q.shape[0]) if models is None else _indices("models", models, B_arr.shape[0])
        if batch.shape != u.shape:
            raise InputError("models", f"expected one model per belief, shape {u.shape}, got {batch.shape}")
        if models is None and B_arr.shape[0] < q.shape[0]:
            raise InputError("models", f"B holds {B_arr.shape[0]} models for {q.shape[0]} beliefs; give models")
    elif models is not None:
        raise InputError("models", "models index a batched B [M, S, S, U]")
    return inference.predict_states(B_arr, q, u, models=batch, tol=tol)


def first_action_marginal(policies: object, q_pi: object, num_actions: int) -> np.ndarray:
    """``P(u) = sum_{pi : pi_1 = u} Q(pi)`` (:func:`dpefe._src.planning.classical.first_action_marginal`), with
    ``q_pi`` a distribution over the policies."""
    from .planning.classical import first_action_marginal as marginal

    q, _ = _distributions("q_pi", q_pi, -1)
    if q.ndim != 1:
        raise ModelError("q_pi", f"expected one probability per policy, shape [P], got {q.shape}")
    try:
        policies = np.asarray(policies)
    except ValueError:
        raise ModelError("policies", "expected an int array [P, T] (one row per policy, all of one length)") from None
    return marginal(policies, q, num_actions)
