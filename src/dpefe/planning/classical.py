"""Classical active inference (CAIF): expected free energy of every policy by enumeration (eq:EFE_CAI_eqn).

A policy is a sequence of ``T`` actions ``pi = (pi_1, ..., pi_T)``. With ``Q(s_1 | pi) = B[:, :, pi_1] @ qs``,
``Q(s_{t+1} | pi) = B[:, :, pi_{t+1}] @ Q(s_t | pi)`` and ``Q(o_t | pi) = A @ Q(s_t | pi)``::

    G(pi) = sum_{t=1..T} KL[Q(o_t | pi) || C]  +  E_{Q(s_t | pi)} H[A[:, s_t]]
    Q(pi) = softmax(-gamma * G(pi) + log prior(pi))

All ``U**T`` policies are evaluated together, level by level over the policy tree: the beliefs of every prefix
of length ``t`` form one ``[U**t, S]`` array, so the cost is ``O(S^2 U^T)`` arithmetic in ``T`` vectorised
steps (the paper's ``O(S U^T)`` for sparse dynamics). The memory needed grows as ``U**T`` too, so
:func:`caif_efe` estimates it first and refuses (``IntractableError``) a problem that would not fit, unless
``force=True``.
"""

from __future__ import annotations

import os

import numpy as np
from scipy.special import xlogy

from ..errors import ConfigError, IntractableError, ModelError
from ..maths import entropy, log_stable, softmax
from ..model import check_distribution, check_model_shapes
from .dp import _check_gamma, _check_horizon

__all__ = [
    "caif_efe",
    "policy_posterior",
    "first_action_marginal",
    "enumeration_bytes",
    "check_enumeration_fits",
    "available_memory",
]

#: Used when neither /proc/meminfo nor os.sysconf tells the machine's memory.
_FALLBACK_MEMORY = 4 * 2**30


def available_memory() -> int:
    """Bytes of memory available to a new allocation: ``MemAvailable`` of /proc/meminfo when it exists, else
    the physical memory from ``os.sysconf``, else 4 GiB."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return _FALLBACK_MEMORY


def format_bytes(n: float) -> str:
    """``n`` bytes as MiB below 1 GiB, else GiB (thousands separated)."""
    if n < 2**30:
        return f"{n / 2**20:,.1f} MiB"
    return f"{n / 2**30:,.1f} GiB"


def resolve_memory_limit(memory_limit: float | None) -> float:
    """``memory_limit`` checked (a number of bytes > 0), or half of :func:`available_memory` if None."""
    if memory_limit is None:
        return available_memory() / 2
    if isinstance(memory_limit, bool):
        raise ConfigError("memory_limit", f"expected a number of bytes > 0 or None, got {memory_limit!r}")
    try:
        limit = float(memory_limit)
    except (TypeError, ValueError):
        raise ConfigError("memory_limit", f"expected a number of bytes > 0 or None, got {memory_limit!r}") from None
    if not limit > 0:  # also catches NaN
        raise ConfigError("memory_limit", f"expected a number of bytes > 0 or None, got {memory_limit!r}")
    return limit


def enumeration_bytes(num_states: int, num_obs: int, num_actions: int, horizon: int) -> int:
    """Bytes the enumeration of ``U**T`` policies holds at its peak (an estimate, exact integer arithmetic).

    Counted: the last level's beliefs ``[U**T, S]`` and the level before ``[U**(T-1), S]``, the predicted
    outcomes ``[U**T, O]`` with one temporary of the same size (the entropy term), the policies ``[U**T, T]``
    and ``G`` (old and new), all 8-byte numbers.
    """
    n = num_actions**horizon
    prev = num_actions ** (horizon - 1)
    return 8 * (n * num_states + prev * num_states + 2 * n * num_obs + n * horizon + 2 * n)


def _check_model(A: object, B: object, C: object, qs: object) -> tuple[np.ndarray, ...]:
    """Validate one unbatched POMDP and belief: float arrays ``A [O, S], B [S, S, U], C [O], qs [S]``."""
    A_ = check_distribution("A", A, axis=0, ndim=2)
    B_ = check_distribution("B", B, axis=0, ndim=3)
    C_ = check_distribution("C", C, axis=0, ndim=1)
    qs_ = check_distribution("qs", qs, axis=0, ndim=1)
    for name, arr, nd in (("A", A_, 2), ("B", B_, 3), ("C", C_, 1), ("qs", qs_, 1)):
        if arr.ndim != nd:
            raise ModelError(name, f"expected {nd} axes without batch axes, got shape {arr.shape}")
    _, S, _ = check_model_shapes(A_, B_, C_)
    if qs_.shape[0] != S:
        raise ModelError("qs", f"has {qs_.shape[0]} states but A has {S} (qs is [S], A is [O, S])")
    return A_, B_, C_, qs_


def check_enumeration_fits(
    num_states: int, num_obs: int, num_actions: int, horizon: int, *, memory_limit: float | None, force: bool
) -> None:
    """Raise :class:`IntractableError` (field ``horizon``), naming the policy count and the memory estimate, when
    enumerating ``num_actions**horizon`` policies would need more than ``memory_limit`` (unless ``force``)."""
    limit = resolve_memory_limit(memory_limit)
    need = enumeration_bytes(num_states, num_obs, num_actions, horizon)
    if need > limit and not force:
        U, T = num_actions, horizon
        raise IntractableError(
            "horizon",
            f"classical active inference at horizon {T} enumerates {U}**{T} = {U**T:,} policies and needs "
            f"about {format_bytes(need)}, more than the limit of {format_bytes(limit)}; use a shorter "
            "horizon, DPEFE (dp_efe), a larger memory_limit, or force=True to enumerate anyway",
        )


def caif_efe(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    qs: np.ndarray,
    horizon: int,
    *,
    ambiguity: bool = True,
    memory_limit: float | None = None,
    force: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Expected free energy of every policy of ``horizon`` actions (eq:EFE_CAI_eqn).

    Args:
        A: ``[O, S]`` likelihood ``P(o | s)``.
        B: ``[S, S, U]`` transitions ``B[s', s, u]``.
        C: ``[O]`` preference over observations; zeros are allowed (logs are floored).
        qs: ``[S]`` current belief over states.
        horizon: ``T >= 1``, the policy length.
        ambiguity: include the expected-ambiguity term ``E_Q(s_t) H[A[:, s_t]]``.
        memory_limit: bytes the enumeration may use; default half of the memory available now.
        force: enumerate even when the estimate exceeds ``memory_limit``.

    Returns:
        ``(policies, G)``: ``policies`` ``[U**T, T]`` ints in lexicographic order (policy ``p`` has
        ``p = sum_t policies[p, t] * U**(T-1-t)``, the first action most significant) and ``G`` ``[U**T]``.

    Raises:
        ModelError: for arrays of the wrong shape, with NaN/inf or negative entries, or not normalised.
        ConfigError: for a horizon below 1 or a bad ``memory_limit``.
        IntractableError: (field ``horizon``) when the enumeration would need more than ``memory_limit``.
    """
    T = _check_horizon(horizon)
    A_, B_, C_, qs_ = _check_model(A, B, C, qs)
    n_obs, S = A_.shape
    U = B_.shape[2]
    check_enumeration_fits(S, n_obs, U, T, memory_limit=memory_limit, force=force)

    # step[s, u * S + s'] = B[s', s, u]: one matmul moves every prefix belief through every action, and the
    # row of the result for prefix p and action u is p * U + u (lexicographic order, first action most
    # significant).
    step = np.ascontiguousarray(B_.transpose(1, 2, 0).reshape(S, U * S))
    log_c = log_stable(C_)
    h_a = entropy(A_, axis=0) if ambiguity else None
    At = np.ascontiguousarray(A_.T)

    beliefs = qs_[None, :]  # [U**t, S]
    G = np.zeros(1)
    for _ in range(T):
        beliefs = (beliefs @ step).reshape(-1, S)
        qo = beliefs @ At  # [U**t, O]
        cost = np.sum(xlogy(qo, qo), axis=1) - qo @ log_c  # risk: KL(Q(o_t | pi) || C)
        if h_a is not None:
            cost += beliefs @ h_a  # expected ambiguity
        del qo
        G = np.repeat(G, U) + cost
    del beliefs

    policies = np.ascontiguousarray(np.indices((U,) * T, dtype=np.intp).reshape(T, -1).T)
    return policies, G


def policy_posterior(G: np.ndarray, *, gamma: float = 1.0, log_prior: np.ndarray | None = None) -> np.ndarray:
    """Posterior over policies ``Q(pi) = softmax(-gamma * G + log_prior)`` along the last axis.

    Args:
        G: ``[..., P]`` expected free energy of each policy (from :func:`caif_efe`).
        gamma: policy precision, ``>= 0``.
        log_prior: ``[..., P]`` log prior over policies (e.g. ``log E``); None for a flat prior.
    Returns:
        ``[..., P]``, summing to 1 along the last axis.
    """
    gamma = _check_gamma(gamma)
    G_ = np.asarray(G, dtype=float)
    if G_.ndim < 1 or not np.all(np.isfinite(G_)):
        raise ModelError("G", f"expected a finite array [..., P], got shape {G_.shape}")
    logits = -gamma * G_
    if log_prior is not None:
        lp = np.asarray(log_prior, dtype=float)
        if lp.shape[-1:] != G_.shape[-1:] or np.any(np.isnan(lp)) or np.any(lp == np.inf):
            raise ModelError("log_prior", f"expected [..., {G_.shape[-1]}] values < +inf, got shape {lp.shape}")
        logits = logits + lp
    return softmax(logits, axis=-1)


def first_action_marginal(policies: np.ndarray, q_pi: np.ndarray, num_actions: int) -> np.ndarray:
    """Probability of each first action: ``P(u) = sum_{pi : pi_1 = u} Q(pi)``.

    Args:
        policies: ``[P, T]`` ints (from :func:`caif_efe`).
        q_pi: ``[P]`` posterior over policies.
        num_actions: ``U``.
    Returns:
        ``[U]``.
    """
    policies = np.asarray(policies)
    q_pi = np.asarray(q_pi, dtype=float)
    if isinstance(num_actions, bool) or not isinstance(num_actions, int | np.integer) or num_actions < 1:
        raise ConfigError("num_actions", f"expected a whole number >= 1, got {num_actions!r}")
    if policies.ndim != 2 or policies.shape[1] < 1 or not np.issubdtype(policies.dtype, np.integer):
        raise ModelError("policies", f"expected an int array [P, T] with T >= 1, got {policies.dtype} {policies.shape}")
    if policies.size and (policies.min() < 0 or policies.max() >= num_actions):
        raise ModelError("policies", f"actions must lie in 0..{num_actions - 1}")
    if q_pi.shape != (policies.shape[0],):
        raise ModelError("q_pi", f"expected shape [{policies.shape[0]}] (one per policy), got {q_pi.shape}")
    return np.bincount(policies[:, 0], weights=q_pi, minlength=int(num_actions))
