"""Classical active inference (CAIF): expected free energy of every policy by enumeration (eq. 16).

A policy is a sequence of ``T`` actions ``pi = (pi_1, ..., pi_T)``. With ``Q(s_1 | pi) = B[:, :, pi_1] @ qs``,
``Q(s_{t+1} | pi) = B[:, :, pi_{t+1}] @ Q(s_t | pi)`` and ``Q(o_t | pi) = A @ Q(s_t | pi)``::

    G(pi) = sum_{t=1..T} KL[Q(o_t | pi) || C]  +  E_{Q(s_t | pi)} H[A[:, s_t]]  (- eta novelty_t, when learning)
    Q(pi) = softmax(-gamma * G(pi) + log prior(pi))

With a learned ``A`` or ``B`` and a novelty weight ``eta > 0``, each step also loses ``eta`` times the information
gain about their parameters, ``novelty_A + novelty_B`` of the step's prediction (:mod:`dpefe._src.efe`).

All ``U**T`` policies are evaluated together, level by level over the policy tree: the beliefs of every prefix
of length ``t`` form one ``[U**t, S]`` array, so the cost is ``O(S^2 U^T)`` arithmetic in ``T`` vectorised
steps (the paper's ``O(S U^T)`` for sparse dynamics). The memory needed grows as ``U**T`` too, so
:func:`caif_efe` estimates it first and refuses (``IntractableError``) a problem that would not fit, unless
``force=True``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import checks
from ..efe import PredictionNovelty, state_efe
from ..errors import IntractableError, ModelError
from ..maths import entropy, softmax
from ..model import FullyObserved, GenerativeModel
from ..tables import ColumnTable
from .inputs import column_totals, learns, model_and_args, novelty_scale, preferences
from .memory import format_bytes, resolve_memory_limit
from .transitions import TransitionStep

__all__ = [
    "PolicyEFE",
    "caif_efe",
    "policy_posterior",
    "first_action_marginal",
    "first_action_efe",
    "enumeration_bytes",
    "check_enumeration_fits",
    "dense_model",
    "prediction_novelty",
    "check_belief",
]


class PolicyEFE(NamedTuple):
    """Result of :func:`caif_efe`.

    Attributes:
        policies: ``[U**T, T]`` ints in lexicographic order (policy ``p`` has
            ``p = sum_t policies[p, t] * U**(T-1-t)``, the first action most significant).
        G: ``[U**T]`` expected free energy of each policy.
    """

    policies: np.ndarray
    G: np.ndarray


def enumeration_bytes(num_states: int, num_obs: int, num_actions: int, horizon: int) -> float:
    """Bytes the enumeration of ``U**T`` policies holds at its peak (an estimate; ``inf`` past 2**1000).

    Counted: the last level's beliefs ``[U**T, S]`` and the level before ``[U**(T-1), S]``, the predicted
    outcomes ``[U**T, O]`` with one temporary of the same size (the entropy term), the policies ``[U**T, T]``
    and ``G`` (old and new), all 8-byte numbers.
    """
    if horizon * math.log2(max(num_actions, 2)) > 1000:
        return math.inf
    n = num_actions**horizon
    prev = num_actions ** (horizon - 1)
    return float(8 * (n * num_states + prev * num_states + 2 * n * num_obs + n * horizon + 2 * n))


def _policy_count(U: int, T: int) -> str:
    """``U**T`` written out when short, else as a power of ten."""
    if T * math.log10(max(U, 2)) < 30:
        return f"{U}**{T} = {U**T:,}"
    return f"{U}**{T} (about 10^{T * math.log10(U):.0f})"


def check_enumeration_fits(
    num_states: int, num_obs: int, num_actions: int, horizon: int, *, memory_limit: float | None, force: bool
) -> None:
    """Raise :class:`IntractableError` (field ``horizon``), naming the policy count and the memory estimate, when
    enumerating ``num_actions**horizon`` policies would need more than ``memory_limit`` (unless ``force``)."""
    limit = resolve_memory_limit(memory_limit)
    need = enumeration_bytes(num_states, num_obs, num_actions, horizon)
    if need > limit and not force:
        size = "more memory than any machine has" if math.isinf(need) else f"about {format_bytes(need)}"
        raise IntractableError(
            "horizon",
            f"classical active inference at horizon {horizon} enumerates {_policy_count(num_actions, horizon)} "
            f"policies and needs {size}, more than the limit of {format_bytes(limit)}; use a shorter "
            "horizon, DPEFE (dp_efe), a larger memory_limit, or force=True to enumerate anyway",
        )


def dense_model(model: GenerativeModel, planner: str) -> tuple[np.ndarray | None, np.ndarray]:
    """``(A, B)`` of one unbatched model as dense arrays (``A`` None for ``A = I``), for the forward planners."""
    return _dense_likelihood(model, planner), model.dense_B()


def _dense_likelihood(model: GenerativeModel, planner: str) -> np.ndarray | None:
    """``A`` of one unbatched model as a dense array (None for ``A = I``)."""
    if model.batch_shape:
        raise ModelError("model", f"{planner} plans for one model; got batch axes {model.batch_shape}")
    return None if isinstance(model.A, FullyObserved) else model.dense_A()


def planning_model(
    model: GenerativeModel, novelty: object, planner: str
) -> tuple[np.ndarray | None, np.ndarray | TransitionStep, PredictionNovelty | None]:
    """``(A, B, novelty)`` of one unbatched model for the forward planners: ``A`` dense (None for ``A = I``); ``B``
    as the model holds it when it is a table (sparse slices, a sparse Dirichlet state) and no novelty is asked
    (:class:`~dpefe._src.planning.transitions.TransitionStep`, no dense copy), else dense; the novelty checked
    (:func:`prediction_novelty`)."""
    A, table = _dense_likelihood(model, planner), _table_of(model.B)
    eta = novelty_scale(novelty, learned=learns(model), owner=planner)
    if eta == 0 and table is not None and table.runs == 1:
        return A, TransitionStep.table(table, 0), None
    B = model.dense_B()
    return A, B, PredictionNovelty.of(eta, A, column_totals(model.A), B, column_totals(model.B))


def _table_of(B: object) -> ColumnTable | None:
    """The column table ``B`` is held as (None for a dense ``B``)."""
    return B if isinstance(B, ColumnTable) else getattr(B, "table", None)


def prediction_novelty(
    model: GenerativeModel, A: np.ndarray | None, B: np.ndarray, novelty: object, planner: str
) -> PredictionNovelty | None:
    """The novelty of the forward planners for ``model`` with dense means ``A``, ``B`` (from :func:`dense_model`)
    and the weight ``novelty`` (checked); None when it is 0."""
    eta = novelty_scale(novelty, learned=learns(model), owner=planner)
    return PredictionNovelty.of(eta, A, column_totals(model.A), B, column_totals(model.B))


def check_belief(qs: object, num_states: int) -> np.ndarray:
    """A belief ``qs [S]``: a distribution over the model's states."""
    qs_ = checks.distribution("qs", qs, ndim=1)
    if qs_.shape != (num_states,):
        raise ModelError("qs", f"expected a belief [S] over the {num_states} states, got shape {qs_.shape}")
    return qs_


def caif_efe(
    A: object,
    B: object = None,
    C: object = None,
    qs: object = None,
    horizon: int | None = None,
    *,
    ambiguity: bool = True,
    memory_limit: float | None = None,
    force: bool = False,
    log_C: object = None,
    novelty: float = 0.0,
) -> PolicyEFE:
    """Expected free energy of every policy of ``horizon`` actions (eq. 16).

    Called as ``caif_efe(A, B, C, qs, T)`` on arrays or ``caif_efe(model, qs, T)`` on a
    :class:`~dpefe.GenerativeModel`.

    Args:
        A: ``[O, S]`` likelihood ``P(o | s)`` (or :class:`~dpefe.FullyObserved`, a sparse matrix); or the model.
        B: ``[S, S, U]`` transitions ``B[s', s, u]`` (or sparse slices, a :class:`~dpefe.Dirichlet` state).
        C: ``[O]`` preference over observations; zeros are allowed (logs are floored).
        qs: ``[S]`` current belief over states.
        horizon: ``1 <= T <= 10**5``, the policy length.
        ambiguity: include the expected-ambiguity term ``E_Q(s_t) H[A[:, s_t]]``.
        memory_limit: bytes the enumeration may use; default half of the memory available now.
        force: enumerate even when the estimate exceeds ``memory_limit``.
        log_C: instead of ``C``, its logarithm ``[O]``.
        novelty: the weight ``eta >= 0`` of the novelty of a learned ``A`` or ``B`` (a :class:`~dpefe.Dirichlet`),
            subtracted at every step (module docstring); 0 (default) leaves it out.

    Returns:
        A :class:`PolicyEFE` ``(policies [U**T, T], G [U**T])``.

    Raises:
        ModelError: for arrays of the wrong shape, with NaN/inf or negative entries, or not normalised.
        ConfigError: for a horizon below 1, a bad ``memory_limit``, or a bad ``novelty`` (negative, or positive for
            a model that learns neither ``A`` nor ``B``).
        IntractableError: (field ``horizon``) when the enumeration would need more than ``memory_limit``.
    """
    model, args = model_and_args(A, (B, C), {"qs": qs, "horizon": horizon}, planner="caif_efe", log_C=log_C)
    T = checks.horizon(args["horizon"])
    A_, B_, nov = planning_model(model, novelty, "caif_efe")
    qs_ = check_belief(args["qs"], model.num_states)
    log_c = preferences(model, "caif_efe")
    check_enumeration_fits(
        model.num_states,
        model.num_obs,
        model.num_actions,
        T,
        memory_limit=memory_limit,
        force=checks.flag("force", force),
    )
    return enumerate_policies(A_, B_, log_c, qs_, T, ambiguity=checks.flag("ambiguity", ambiguity), novelty=nov)


def enumerate_policies(
    A: np.ndarray | None,
    B: np.ndarray,
    log_c: np.ndarray,
    qs: np.ndarray,
    T: int,
    *,
    ambiguity: bool,
    novelty: PredictionNovelty | None = None,
) -> PolicyEFE:
    """:func:`caif_efe` on checked arrays: ``A [O, S]`` (None for ``A = I``), ``B [S, S, U]`` or its
    :class:`~dpefe._src.planning.transitions.TransitionStep`, ``log_c [O]``; ``novelty`` from
    :func:`prediction_novelty` (None: none)."""
    # One product moves every prefix belief through every action; the row of the result for prefix p and action u
    # is p * U + u (lexicographic order, first action most significant).
    step = B if isinstance(B, TransitionStep) else TransitionStep.dense(B, find_sparsity=False)
    U = step.num_actions
    h_a = None if not ambiguity or A is None else entropy(A, axis=0)
    beliefs = qs[None, :]  # [U**t, S]
    G = np.zeros(1)
    for _ in range(T):
        prefixes, beliefs = beliefs, step.advance(beliefs)
        g = state_efe(beliefs, A, log_c, h_A=h_a)  # risk + ambiguity of Q(s_t | pi)
        if novelty is not None:
            g = g - novelty(prefixes, beliefs)
        G = np.repeat(G, U) + g
    policies = np.ascontiguousarray(np.indices((U,) * T, dtype=np.intp).reshape(T, -1).T)
    return PolicyEFE(policies, G)


def policy_posterior(G: np.ndarray, *, gamma: float = 1.0, log_prior: np.ndarray | None = None) -> np.ndarray:
    """Posterior over policies ``Q(pi) = softmax(-gamma * G + log_prior)`` along the last axis.

    Args:
        G: ``[..., P]`` expected free energy of each policy (from :func:`caif_efe`).
        gamma: policy precision, ``>= 0``.
        log_prior: ``[..., P]`` log prior over policies (e.g. ``log E``); None for a flat prior.
    Returns:
        ``[..., P]``, summing to 1 along the last axis.
    """
    gamma = checks.precision("gamma", gamma)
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
    U = checks.whole_number("num_actions", num_actions, low=1)
    if policies.ndim != 2 or policies.shape[1] < 1 or not np.issubdtype(policies.dtype, np.integer):
        raise ModelError("policies", f"expected an int array [P, T] with T >= 1, got {policies.dtype} {policies.shape}")
    if policies.size and (policies.min() < 0 or policies.max() >= U):
        raise ModelError("policies", f"actions must lie in 0..{U - 1}")
    if q_pi.shape != (policies.shape[0],):
        raise ModelError("q_pi", f"expected shape [{policies.shape[0]}] (one per policy), got {q_pi.shape}")
    return np.bincount(policies[:, 0], weights=q_pi, minlength=U)


def first_action_efe(policies: np.ndarray, G: np.ndarray, num_actions: int, *, gamma: float = 1.0) -> np.ndarray:
    """The expected free energy of each first action: the soft minimum of its policies'
    ``G_u = -log(sum_{pi : pi_1 = u} exp(-gamma G(pi))) / gamma`` (their mean at ``gamma = 0``), so that
    ``softmax(-gamma G_u)`` is the first-action marginal of ``Q(pi) = softmax(-gamma G(pi))``.

    Args:
        policies: ``[P, T]`` ints (from :func:`caif_efe`).
        G: ``[P]`` the policies' expected free energies.
        num_actions: ``U``.
    Returns:
        ``[U]``; ``inf`` for an action no policy starts with.
    """
    G_ = np.asarray(G, dtype=float)
    gamma = checks.precision("gamma", gamma)
    first = np.asarray(policies)[:, 0]
    U = checks.whole_number("num_actions", num_actions, low=1)
    if gamma == 0:
        count = np.bincount(first, minlength=U)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(count > 0, np.bincount(first, weights=G_, minlength=U) / count, np.inf)
    low = np.full(U, np.inf)
    np.minimum.at(low, first, G_)  # each action's best policy: the sum below is >= 1 where it has one
    weight = np.bincount(first, weights=np.exp(-gamma * (G_ - low[first])), minlength=U)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(weight > 0, low - np.log(weight) / gamma, np.inf)
