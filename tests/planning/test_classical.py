"""Classical active inference (policy enumeration, eq. 16)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from dpefe import ConfigError, IntractableError, ModelError
from dpefe._src.planning.classical import (
    caif_efe,
    enumeration_bytes,
    first_action_marginal,
    policy_posterior,
)


def random_pomdp(rng: np.random.Generator, n_obs: int, S: int, U: int):
    A = rng.random((n_obs, S)) + 0.05
    A /= A.sum(axis=0, keepdims=True)
    B = rng.random((S, S, U)) ** 2
    B /= B.sum(axis=0, keepdims=True)
    C = rng.random(n_obs)
    C /= C.sum()
    qs = rng.dirichlet(np.ones(S))
    return A, B, C, qs


def brute_force_efe(A, B, C, qs, T, ambiguity=True):
    """Every policy on its own, with plain Python loops: no vectorisation shared with the code under test."""
    n_obs, S = A.shape
    U = B.shape[2]
    out = {}
    for pi in itertools.product(range(U), repeat=T):
        belief = list(qs)
        total = 0.0
        for u in pi:
            belief = [sum(B[j, s, u] * belief[s] for s in range(S)) for j in range(S)]
            q_o = [sum(A[o, s] * belief[s] for s in range(S)) for o in range(n_obs)]
            total += sum(p * (math.log(p) - math.log(max(C[o], 1e-16))) for o, p in enumerate(q_o) if p > 0)
            if ambiguity:
                for s in range(S):
                    h = -sum(a * math.log(a) for a in A[:, s] if a > 0)
                    total += belief[s] * h
        out[pi] = total
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("ambiguity", [True, False])
def test_matches_brute_force(seed, ambiguity):
    rng = np.random.default_rng(seed)
    A, B, C, qs = random_pomdp(rng, n_obs=3, S=4, U=2)
    if seed == 2:
        C = np.array([0.0, 0.3, 0.7])  # a preference with a zero
    policies, G = caif_efe(A, B, C, qs, 3, ambiguity=ambiguity)
    expected = brute_force_efe(A, B, C, qs, 3, ambiguity=ambiguity)
    assert policies.shape == (8, 3) and G.shape == (8,)
    for p, pi in enumerate(policies):
        assert G[p] == pytest.approx(expected[tuple(int(u) for u in pi)], rel=1e-12, abs=1e-12)


def test_matches_brute_force_three_actions():
    rng = np.random.default_rng(7)
    A, B, C, qs = random_pomdp(rng, n_obs=2, S=3, U=3)
    policies, G = caif_efe(A, B, C, qs, 2)
    expected = brute_force_efe(A, B, C, qs, 2)
    np.testing.assert_allclose(G, [expected[tuple(pi)] for pi in policies.tolist()], rtol=1e-12)


def test_policy_order_is_lexicographic():
    rng = np.random.default_rng(3)
    A, B, C, qs = random_pomdp(rng, n_obs=2, S=2, U=3)
    policies, _ = caif_efe(A, B, C, qs, 3)
    assert policies.shape == (27, 3)
    assert np.issubdtype(policies.dtype, np.integer)
    assert policies.tolist() == [list(pi) for pi in itertools.product(range(3), repeat=3)]
    index = policies @ (3 ** np.arange(2, -1, -1))
    np.testing.assert_array_equal(index, np.arange(27))


def test_hand_derived_two_state_switch():
    # Two states, A = I, action 0 stays and action 1 switches; start in state 1; C = [0.8, 0.2].
    # KL(onehot(0) || C) = -log 0.8 =: a, KL(onehot(1) || C) = -log 0.2 =: b; no ambiguity (A = I).
    #   (0, 0): states 1, 1 -> b + b       (0, 1): states 1, 0 -> b + a
    #   (1, 0): states 0, 0 -> a + a       (1, 1): states 0, 1 -> a + b
    A = np.eye(2)
    B = np.zeros((2, 2, 2))
    B[:, :, 0] = np.eye(2)
    B[:, :, 1] = [[0, 1], [1, 0]]
    C = np.array([0.8, 0.2])
    a, b = -math.log(0.8), -math.log(0.2)
    policies, G = caif_efe(A, B, C, np.array([0.0, 1.0]), 2)
    assert policies.tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]
    np.testing.assert_allclose(G, [2 * b, b + a, 2 * a, a + b], rtol=1e-12)

    # Policy posterior with gamma = 1: proportional to exp(-G); first-action marginal sums the two halves.
    q = policy_posterior(G)
    w = np.exp(-np.array([2 * b, b + a, 2 * a, a + b]))
    np.testing.assert_allclose(q, w / w.sum(), rtol=1e-12)
    np.testing.assert_allclose(first_action_marginal(policies, q, 2), [q[0] + q[1], q[2] + q[3]])


def test_hand_derived_ambiguity():
    # State 1 emits either outcome with probability 1/2, so H[A[:, 1]] = log 2; state 0 is unambiguous.
    # From state 0: stay -> Q(o) = [1, 0]: G = -log C0;  switch -> Q(o) = [.5, .5]: G = .5 log(.5/C0) +
    # .5 log(.5/C1) + log 2.
    A = np.array([[1.0, 0.5], [0.0, 0.5]])
    B = np.zeros((2, 2, 2))
    B[:, :, 0] = np.eye(2)
    B[:, :, 1] = [[0, 1], [1, 0]]
    C = np.array([0.6, 0.4])
    _, G = caif_efe(A, B, C, np.array([1.0, 0.0]), 1)
    switch = 0.5 * math.log(0.5 / 0.6) + 0.5 * math.log(0.5 / 0.4)
    np.testing.assert_allclose(G, [-math.log(0.6), switch + math.log(2)], rtol=1e-12)
    _, G0 = caif_efe(A, B, C, np.array([1.0, 0.0]), 1, ambiguity=False)
    np.testing.assert_allclose(G0, [-math.log(0.6), switch], rtol=1e-12)


def test_policy_posterior_gamma_and_prior():
    G = np.array([1.0, 2.0, 4.0])
    np.testing.assert_allclose(policy_posterior(G, gamma=0.0), np.full(3, 1 / 3))
    log_prior = np.log([0.5, 0.25, 0.25])
    expected = np.exp(-2 * G + log_prior)
    np.testing.assert_allclose(policy_posterior(G, gamma=2.0, log_prior=log_prior), expected / expected.sum())
    # A policy with prior probability zero gets posterior zero.
    q = policy_posterior(G, log_prior=np.array([-np.inf, 0.0, 0.0]))
    assert q[0] == 0.0 and q.sum() == pytest.approx(1.0)
    with pytest.raises(ConfigError, match="gamma"):
        policy_posterior(G, gamma=-1.0)
    with pytest.raises(ModelError, match="log_prior"):
        policy_posterior(G, log_prior=np.zeros(2))


def test_first_action_marginal():
    policies = np.array([[0, 0], [0, 1], [1, 0], [1, 1], [2, 0], [2, 1]])
    q = np.array([0.1, 0.2, 0.3, 0.1, 0.25, 0.05])
    np.testing.assert_allclose(first_action_marginal(policies, q, 3), [0.3, 0.4, 0.3])
    np.testing.assert_allclose(first_action_marginal(policies, q, 4), [0.3, 0.4, 0.3, 0.0])
    with pytest.raises(ModelError, match="q_pi"):
        first_action_marginal(policies, q[:3], 3)
    with pytest.raises(ModelError, match="policies"):
        first_action_marginal(policies, q, 2)


def test_intractable_refused_with_count_and_estimate():
    rng = np.random.default_rng(0)
    A, B, C, qs = random_pomdp(rng, n_obs=3, S=5, U=4)
    with pytest.raises(IntractableError) as info:
        caif_efe(A, B, C, qs, 12, memory_limit=2**30)
    err = info.value
    assert err.field == "horizon"
    msg = str(err)
    assert "4**12 = 16,777,216 policies" in msg
    need_gib = enumeration_bytes(5, 3, 4, 12) / 2**30
    assert f"{need_gib:,.1f} GiB" in msg
    assert "force=True" in msg


def test_default_memory_limit_refuses_astronomical_horizon():
    rng = np.random.default_rng(0)
    A, B, C, qs = random_pomdp(rng, n_obs=2, S=2, U=8)
    with pytest.raises(IntractableError, match=r"8\*\*15 = 35,184,372,088,832 policies"):
        caif_efe(A, B, C, qs, 15)


def test_force_or_larger_limit_lets_modest_problem_through():
    rng = np.random.default_rng(1)
    A, B, C, qs = random_pomdp(rng, n_obs=3, S=4, U=2)
    need = enumeration_bytes(4, 3, 2, 4)
    with pytest.raises(IntractableError, match=r"2\*\*4 = 16 policies.*MiB"):
        caif_efe(A, B, C, qs, 4, memory_limit=need - 1)
    _, G_force = caif_efe(A, B, C, qs, 4, memory_limit=need - 1, force=True)
    _, G_limit = caif_efe(A, B, C, qs, 4, memory_limit=need)
    _, G_default = caif_efe(A, B, C, qs, 4)
    np.testing.assert_array_equal(G_force, G_default)
    np.testing.assert_array_equal(G_limit, G_default)


def test_memory_estimate_counts_the_largest_arrays():
    S, n_obs, U, T = 50, 50, 4, 8
    n = U**T
    assert enumeration_bytes(S, n_obs, U, T) >= 8 * n * (S + n_obs + T + 1)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"A": np.ones((2, 3))}, "A"),
        ({"A": np.array([[0.5, np.nan], [0.5, 1.0]])}, "A"),
        ({"B": np.ones((2, 2, 2))}, "B"),
        ({"B": np.ones((3, 3, 2)) / 3}, "B"),
        ({"C": np.array([0.2, 0.2, 0.6])}, "C"),
        ({"C": np.array([0.7, 0.7])}, "C"),
        ({"qs": np.array([0.2, 0.2, 0.6])}, "qs"),
        ({"qs": np.array([0.2, 0.2])}, "qs"),
        ({"qs": np.array([[0.5, 0.5]])}, "qs"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2.0}, "horizon"),
        ({"memory_limit": -1}, "memory_limit"),
    ],
)
def test_bad_input_names_the_field(kwargs, field):
    args = {
        "A": np.eye(2),
        "B": np.stack([np.eye(2), np.eye(2)[::-1]], axis=2),
        "C": np.array([0.5, 0.5]),
        "qs": np.array([1.0, 0.0]),
        "horizon": 2,
    }
    args.update(kwargs)
    memory_limit = args.pop("memory_limit", None)
    with pytest.raises((ModelError, ConfigError)) as info:
        caif_efe(args["A"], args["B"], args["C"], args["qs"], args["horizon"], memory_limit=memory_limit)
    assert info.value.field == field
    assert str(info.value).startswith(field)
