"""The first step's terms of the expected free energy (planning/terms.py) against hand-worked values and a loop
transcription, and CAIF's first-action expected free energy against the first-action marginal."""

import math

import numpy as np
import pytest
from scipy.special import digamma

from dpefe._src.efe import PredictionNovelty
from dpefe._src.planning.classical import first_action_efe, first_action_marginal, policy_posterior
from dpefe._src.planning.terms import belief_terms, column_terms, state_terms

A = np.array([[0.9, 0.2], [0.1, 0.8]])  # A[o, s]
B = np.stack([np.eye(2), np.array([[0.0, 1.0], [1.0, 0.0]])], axis=-1)  # u = 0 stays, u = 1 swaps
C = np.array([0.8, 0.2])
QS = np.array([0.7, 0.3])


def kl(p, q):
    return sum(pi * math.log(pi / qi) for pi, qi in zip(p, q, strict=True) if pi > 0)


def h(p):
    return -sum(pi * math.log(pi) for pi in p if pi > 0)


def test_belief_terms_are_those_of_the_predicted_belief_worked_by_hand():
    terms = belief_terms(A, B, np.log(C), QS)
    # u = 0: the belief stays [0.7, 0.3], its outcomes are [0.69, 0.31]; u = 1: [0.3, 0.7] and [0.41, 0.59]
    assert terms.risk == pytest.approx([kl([0.69, 0.31], C), kl([0.41, 0.59], C)], abs=1e-14)
    amb0 = 0.7 * h([0.9, 0.1]) + 0.3 * h([0.2, 0.8])
    amb1 = 0.3 * h([0.9, 0.1]) + 0.7 * h([0.2, 0.8])
    assert terms.ambiguity == pytest.approx([amb0, amb1], abs=1e-14)
    assert np.all(terms.novelty == 0)
    assert np.all(belief_terms(A, B, np.log(C), QS, ambiguity=False).ambiguity == 0)


def test_state_terms_average_the_columns_terms_under_the_belief_worked_by_hand():
    terms = state_terms(column_terms(A, B, np.log(C)), QS)
    left, right = [0.9, 0.1], [0.2, 0.8]  # the outcomes of a point belief on state 0, on state 1
    assert terms.risk == pytest.approx([0.7 * kl(left, C) + 0.3 * kl(right, C), 0.7 * kl(right, C) + 0.3 * kl(left, C)])
    assert terms.ambiguity == pytest.approx([0.7 * h(left) + 0.3 * h(right), 0.7 * h(right) + 0.3 * h(left)])
    # A = I: the risk of each column is its KL to C, and there is no ambiguity
    identity = state_terms(column_terms(None, B, np.log(C)), QS)
    assert identity.risk == pytest.approx([0.7 * kl([1, 0], C) + 0.3 * kl([0, 1], C),
                                           0.7 * kl([0, 1], C) + 0.3 * kl([1, 0], C)])  # fmt: skip
    assert np.all(identity.ambiguity == 0)


def _w(count, total):
    """The novelty weight of one Dirichlet entry, written out."""
    return 0.0 if count == 0 else math.log(total) - math.log(count) + digamma(count + 1) - digamma(total + 1)


def test_the_columns_novelty_is_the_loop_transcription():
    rng = np.random.default_rng(3)
    S, U, O = 3, 2, 2
    b = rng.random((S, S, U)) * 3 + 0.1
    b[0, 1, 1] = 0.0  # an entry with no count
    b_total = b.sum(axis=0)
    Bm = b / b_total
    a = rng.random((O, S)) * 2 + 0.2
    a_total = a.sum(axis=0)
    Am = a / a_total
    nov = column_terms(Am, Bm, np.log([0.5, 0.5]), novelty=2.0, a_total=a_total, b_total=b_total).novelty
    for u in range(U):
        for s in range(S):
            p = Bm[:, s, u]
            novelty_b = sum(p[t] * _w(b[t, s, u], b_total[s, u]) for t in range(S))
            qo = Am @ p
            novelty_a = sum(qo[o] * sum(_w(a[o, t], a_total[t]) * p[t] for t in range(S)) for o in range(O))
            assert nov[u, s] == pytest.approx(2.0 * (novelty_a + novelty_b), rel=1e-12)


def test_belief_terms_novelty_is_the_planners_prediction_novelty():
    rng = np.random.default_rng(4)
    b = rng.random((3, 3, 2)) + 0.1
    Bm, b_total = b / b.sum(axis=0), b.sum(axis=0)
    novelty = PredictionNovelty.of(0.5, None, None, Bm, b_total)
    qs = np.array([0.2, 0.5, 0.3])
    terms = belief_terms(None, Bm, np.log(np.full(3, 1 / 3)), qs, novelty=novelty)
    for u in range(2):
        p = Bm[:, :, u] @ qs
        # novelty_B = p . (W(b)[:, :, u] @ qs), the predicted belief against the weights of the belief before
        expected = sum(p[t] * sum(_w(b[t, s, u], b_total[s, u]) * qs[s] for s in range(3)) for t in range(3))
        assert p.sum() == pytest.approx(1.0)
        assert terms.novelty[u] == pytest.approx(0.5 * expected, rel=1e-12)


@pytest.mark.parametrize("gamma", [0.5, 1.0, 16.0])
def test_a_first_actions_efe_gives_the_first_action_marginal(gamma):
    rng = np.random.default_rng(5)
    policies = np.array([[u, v] for u in range(3) for v in range(3)])
    G = rng.random(9) * 5
    efe = first_action_efe(policies, G, 3, gamma=gamma)
    marginal = first_action_marginal(policies, policy_posterior(G, gamma=gamma), 3)
    w = np.exp(-gamma * (efe - efe.min()))
    assert w / w.sum() == pytest.approx(marginal, rel=1e-12)
    # the soft minimum of one action's three policies, written out
    first = [-math.log(sum(math.exp(-gamma * g) for g in G[u * 3 : u * 3 + 3])) / gamma for u in range(3)]
    assert efe == pytest.approx(first, rel=1e-12)


def test_a_first_actions_efe_at_zero_precision_is_its_policies_mean_and_inf_without_policies():
    policies = np.array([[0, 0], [0, 1], [2, 0]])
    G = np.array([1.0, 3.0, 5.0])
    assert list(first_action_efe(policies, G, 3, gamma=0.0)) == [2.0, math.inf, 5.0]
    efe = first_action_efe(policies, G, 3, gamma=1.0)
    assert math.isinf(efe[1]) and math.isfinite(efe[0])
    # a large precision: no underflow, the soft minimum is the best policy's
    assert first_action_efe(policies, G * 1e3, 3, gamma=1e3)[0] == pytest.approx(1e3, rel=1e-9)
