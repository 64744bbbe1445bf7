"""One-step expected free energy at a belief: the planning of AIF (T = 1).

For a belief ``qs`` and each action ``u``: ``qs_u = B[:, :, u] @ qs``, ``qo_u = A @ qs_u`` and
``G(u) = KL(qo_u || C) + qs_u @ H(A)`` (eq. 16 and eqs. 25-26 with ``T = 1``), minus ``eta`` times the novelty of a
learned ``A`` or ``B`` (:mod:`dpefe._src.efe`). Classical and
sophisticated inference give exactly this at ``T = 1``; DPEFE's ``sum_s qs[s] G[0, u, s]`` agrees with it when
the belief is a point mass (a fully observed state) and bounds its risk from above otherwise (KL is convex).
"""

from __future__ import annotations

import numpy as np

from .. import checks
from ..efe import state_efe
from ..maths import entropy
from .classical import check_belief, dense_model, prediction_novelty
from .inputs import model_and_args, preferences

__all__ = ["one_step_efe"]


def one_step_efe(
    A: object,
    B: object = None,
    C: object = None,
    qs: object = None,
    *,
    ambiguity: bool = True,
    log_C: object = None,
    novelty: float = 0.0,
) -> np.ndarray:
    """``G(u) = KL(A @ B[:, :, u] @ qs || C) + (B[:, :, u] @ qs) @ H(A) - novelty * (novelty_A + novelty_B)`` for
    every action: ``[U]``.

    Called as ``one_step_efe(A, B, C, qs)`` on arrays or ``one_step_efe(model, qs)`` on a
    :class:`~dpefe.GenerativeModel`; the arrays and ``novelty`` are those of :func:`~dpefe.caif_efe`.
    """
    model, args = model_and_args(A, (B, C), {"qs": qs}, planner="one_step_efe", log_C=log_C)
    A_, B_ = dense_model(model, "one_step_efe")
    qs_ = check_belief(args["qs"], model.num_states)
    nov = prediction_novelty(model, A_, B_, novelty, "one_step_efe")
    qs_next = np.einsum("tsu,s->ut", B_, qs_)  # [U, S]
    h = entropy(A_, axis=0) if checks.flag("ambiguity", ambiguity) and A_ is not None else None
    G = state_efe(qs_next, A_, preferences(model, "one_step_efe"), h_A=h)
    if nov is not None:
        G = G - nov(qs_[None], qs_next)
    return G
