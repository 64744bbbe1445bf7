"""The planners checked against each other : equivalences that must hold between the schemes.

* Sophisticated inference without pruning equals DPEFE in fully observed MDPs (A = I): the belief after each
  observation is the state, so the tree collapses onto the backward recursion.
* At T = 1 classical active inference, sophisticated inference and DPEFE give the same EFE per action (the
  paper's "algorithmically equivalent at T = 1"). For a belief spread over several states, DPEFE's
  belief-averaged ``qs @ G[0]`` averages the risk of each state, while CAIF and SI take the risk of the
  averaged prediction; by the convexity of KL the two differ by exactly the mutual information between the
  state and the outcome, ``sum_s qs[s] KL(A B[:, s, u] || A B[:, :, u] qs)``. The test checks that identity,
  and exact equality for point beliefs (the MDP case, and the setting of the paper's claim).
"""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import dp_efe, efe_at_belief
from dpefe._src.maths import kl_divergence
from dpefe._src.planning.classical import caif_efe
from dpefe._src.planning.sophisticated import si_efe


def random_mdp(rng, S, U, *, zero_in_c=False):
    B = rng.random((S, S, U))
    B /= B.sum(axis=0, keepdims=True)
    C = rng.random(S)
    if zero_in_c:
        C[rng.choice(S, size=2, replace=False)] = 0.0
    C /= C.sum()
    return np.eye(S), B, C


@pytest.mark.parametrize(("seed", "S", "U", "zero_in_c"), [(0, 3, 2, False), (1, 4, 3, True), (2, 5, 2, False)])
@pytest.mark.parametrize("gamma", [1.0, 4.0])
def test_si_without_pruning_equals_dpefe_in_mdps(seed, S, U, zero_in_c, gamma):
    A, B, C = random_mdp(np.random.default_rng(seed), S, U, zero_in_c=zero_in_c)
    for T in (1, 2, 3, 4):
        G = dp_efe(A, B, C, T, gamma=gamma)
        for s in range(S):
            got = si_efe(A, B, C, np.eye(S)[s], T, gamma=gamma, prune=False)
            np.testing.assert_allclose(got, G[0, :, s], rtol=0, atol=1e-9)


def random_pomdp(rng, n_obs, S, U):
    A = rng.random((n_obs, S)) ** 2 + 0.01
    A /= A.sum(axis=0, keepdims=True)
    B = rng.random((S, S, U)) ** 2
    B /= B.sum(axis=0, keepdims=True)
    C = rng.random(n_obs)
    C /= C.sum()
    return A, B, C


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("ambiguity", [True, False])
def test_all_three_agree_at_horizon_one(seed, ambiguity):
    rng = np.random.default_rng(100 + seed)
    n_obs, S, U = 4, 5, 3
    A, B, C = random_pomdp(rng, n_obs, S, U)
    G_dp = dp_efe(A, B, C, 1, ambiguity=ambiguity)

    # Point beliefs: the three are equal.
    for s in range(S):
        qs = np.eye(S)[s]
        policies, G_caif = caif_efe(A, B, C, qs, 1, ambiguity=ambiguity)
        assert policies[:, 0].tolist() == list(range(U))
        G_si = si_efe(A, B, C, qs, 1, ambiguity=ambiguity)
        np.testing.assert_allclose(G_caif, G_si, rtol=1e-12)
        np.testing.assert_allclose(G_caif, efe_at_belief(G_dp, qs, 0), rtol=1e-12)

    # A random belief: CAIF and SI are equal; DPEFE exceeds them by the state-outcome mutual information.
    qs = rng.dirichlet(np.ones(S))
    _, G_caif = caif_efe(A, B, C, qs, 1, ambiguity=ambiguity)
    G_si = si_efe(A, B, C, qs, 1, ambiguity=ambiguity)
    np.testing.assert_allclose(G_caif, G_si, rtol=1e-12)
    pred = np.einsum("os,sju->ujo", A, B)  # [U, S, O]: Q(o | s, u)
    mixed = np.einsum("ujo,j->uo", pred, qs)  # [U, O]: Q(o | u) under qs
    gap = np.einsum("j,uj->u", qs, kl_divergence(pred, mixed[:, None, :]))
    assert np.all(gap > 0)
    np.testing.assert_allclose(efe_at_belief(G_dp, qs, 0) - G_caif, gap, rtol=1e-9, atol=1e-12)


def test_caif_equals_si_in_deterministic_mdps():
    # With deterministic B, A = I and a point belief no observation is informative: every policy is an
    # open-loop path, and SI without pruning at gamma -> large picks the best path, as does min over CAIF's
    # policies.
    S, U, T = 5, 3, 3
    rng = np.random.default_rng(9)
    B = np.zeros((S, S, U))
    for u in range(U):
        B[rng.integers(S, size=S), np.arange(S), u] = 1.0
    C = rng.dirichlet(np.ones(S))
    qs = np.eye(S)[2]
    policies, G = caif_efe(np.eye(S), B, C, qs, T)
    g_si = si_efe(np.eye(S), B, C, qs, T, gamma=1e6, prune=False)
    best_per_first = np.array([G[policies[:, 0] == u].min() for u in range(U)])
    np.testing.assert_allclose(g_si, best_per_first, rtol=1e-9)
