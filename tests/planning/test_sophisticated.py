"""Sophisticated inference (forward tree search, eqs. 25-26)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpefe import ConfigError, IntractableError, ModelError, dp_efe
from dpefe._src.planning.sophisticated import si_efe, si_search


def recursive_reference(A, B, C, q, d, *, gamma, prune, a_thr, o_thr, root=True):
    """A plain recursive tree search, one node at a time, written independently of the vectorised code."""
    n_obs, S = A.shape
    U = B.shape[2]
    imm = np.empty(U)
    preds = []
    for u in range(U):
        qn = B[:, :, u] @ q
        qo = A @ qn
        risk = sum(p * (math.log(p) - math.log(max(C[o], 1e-16))) for o, p in enumerate(qo) if p > 0)
        amb = sum(qn[s] * -sum(a * math.log(a) for a in A[:, s] if a > 0) for s in range(S))
        imm[u] = risk + amb
        preds.append((qn, qo))
    if root or not prune:
        keep = [True] * U
    else:
        p = np.exp(-gamma * (imm - imm.min()))
        p /= p.sum()
        keep = [bool(p[u] >= a_thr) or u == int(np.argmin(imm)) for u in range(U)]
    G = np.full(U, np.inf)
    for u in range(U):
        if not keep[u]:
            continue
        if d == 1:
            G[u] = imm[u]
            continue
        qn, qo = preds[u]
        obs = [o for o in range(n_obs) if qo[o] > 1e-16 and (not prune or qo[o] >= o_thr)]
        if prune and int(np.argmax(qo)) not in obs:
            obs.append(int(np.argmax(qo)))
        total = sum(qo[o] for o in obs) if prune else 1.0
        future = 0.0
        for o in obs:
            logits = np.log(np.maximum(qn, 1e-16)) + np.log(np.maximum(A[o], 1e-16))
            post = np.exp(logits - logits.max())
            post /= post.sum()
            g_child, keep_child = recursive_reference(
                A, B, C, post, d - 1, gamma=gamma, prune=prune, a_thr=a_thr, o_thr=o_thr, root=False
            )
            kept = [v for v in range(U) if keep_child[v]]
            w = np.exp(-gamma * (g_child[kept] - g_child[kept].min()))
            w /= w.sum()
            future += qo[o] / total * float(w @ g_child[kept])
        G[u] = imm[u] + future
    return G, keep


def random_pomdp(rng, n_obs, S, U, *, sharp=1.0):
    A = rng.random((n_obs, S)) ** sharp + 0.02
    A /= A.sum(axis=0, keepdims=True)
    B = rng.random((S, S, U)) ** (2 * sharp)
    B /= B.sum(axis=0, keepdims=True)
    C = rng.random(n_obs)
    C /= C.sum()
    return A, B, C, rng.dirichlet(np.ones(S))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize(
    ("prune", "a_thr", "o_thr"), [(False, 1 / 16, 1 / 16), (True, 1 / 16, 1 / 16), (True, 0.3, 0.25)]
)
def test_matches_recursive_reference(seed, prune, a_thr, o_thr):
    rng = np.random.default_rng(seed)
    A, B, C, qs = random_pomdp(rng, n_obs=3, S=3, U=3, sharp=3.0)
    for T in (1, 2, 3):
        got = si_efe(A, B, C, qs, T, gamma=2.0, prune=prune, action_threshold=a_thr, observation_threshold=o_thr)
        want, _ = recursive_reference(A, B, C, qs, T, gamma=2.0, prune=prune, a_thr=a_thr, o_thr=o_thr)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
        assert np.all(np.isfinite(got))


def test_reference_cases_actually_prune():
    # The thresholds of the last parametrisation above do cut branches on these models.
    cut = 0
    for seed in range(4):
        A, B, C, qs = random_pomdp(np.random.default_rng(seed), n_obs=3, S=3, U=3, sharp=3.0)
        full = si_search(A, B, C, qs, 3, gamma=2.0, prune=False)
        pruned = si_search(A, B, C, qs, 3, gamma=2.0, action_threshold=0.3, observation_threshold=0.25)
        cut += full.num_nodes - pruned.num_nodes
    assert cut > 0


def test_horizon_one_is_one_step_efe():
    # Hand-derived (as in the CAIF test): state 1 is ambiguous (H = log 2); from state 0, stay gives Q(o) =
    # [1, 0], switch gives Q(o) = [.5, .5].
    A = np.array([[1.0, 0.5], [0.0, 0.5]])
    B = np.stack([np.eye(2), np.eye(2)[::-1]], axis=2)
    C = np.array([0.6, 0.4])
    G = si_efe(A, B, C, np.array([1.0, 0.0]), 1)
    switch = 0.5 * math.log(0.5 / 0.6) + 0.5 * math.log(0.5 / 0.4) + math.log(2)
    np.testing.assert_allclose(G, [-math.log(0.6), switch], rtol=1e-12)


def _branching_model():
    # One action; state 0 moves to states 0, 1, 2 with probabilities .6, .3, .1; states 1 and 2 are absorbing.
    A = np.eye(3)
    B = np.zeros((3, 3, 1))
    B[:, 0, 0] = [0.6, 0.3, 0.1]
    B[1, 1, 0] = B[2, 2, 0] = 1.0
    C = np.array([0.5, 0.25, 0.25])
    return A, B, C, np.array([1.0, 0.0, 0.0])


def test_observation_pruning_renormalises_hand_case():
    A, B, C, qs = _branching_model()
    # k = KL([.6, .3, .1] || C): the one-step EFE from state 0 (A = I, so no ambiguity). After o = 0 the
    # belief is state 0 again (one more step costs k); after o = 1 or o = 2 the state is absorbing with cost
    # log 4.
    k = 0.6 * math.log(0.6 / 0.5) + 0.3 * math.log(0.3 / 0.25) + 0.1 * math.log(0.1 / 0.25)
    full = k + 0.6 * k + 0.3 * math.log(4) + 0.1 * math.log(4)
    # No pruning, and pruning at 1/16 (every observation kept, total 1): the full expectation.
    assert si_efe(A, B, C, qs, 2, prune=False)[0] == pytest.approx(full, rel=1e-12)
    assert si_efe(A, B, C, qs, 2)[0] == pytest.approx(full, rel=1e-12)
    # Threshold 0.2: o = 2 (p = .1) dropped; o = 0 and o = 1 renormalised by .9 to weights 2/3 and 1/3.
    got = si_efe(A, B, C, qs, 2, observation_threshold=0.2)[0]
    assert got == pytest.approx(k + (2 / 3) * k + (1 / 3) * math.log(4), rel=1e-12)
    # Threshold 0.65: no observation reaches it; the most probable one (o = 0) is kept with weight 1.
    assert si_efe(A, B, C, qs, 2, observation_threshold=0.65)[0] == pytest.approx(2 * k, rel=1e-12)
    tree = si_search(A, B, C, qs, 2, observation_threshold=0.2)
    assert tree.nodes_per_depth == (1, 2)


def test_action_pruning_excludes_unlikely_actions_from_the_average():
    # States: 0 start, 1 good, 2 bad; A = I; action 0 goes to state 1 and action 1 to state 2 from anywhere.
    # C = [.05, .9, .05]: g = -log .9 (good), b = -log .05 (bad). Below the root the one-step probability of
    # the bad action is .05 / (.9 + .05) = 1/19 < 1/16, so it is pruned and V = g; without pruning
    # V = (18 g + b) / 19 (weights softmax(-G) = [.9, .05] / .95).
    A = np.eye(3)
    B = np.zeros((3, 3, 2))
    B[1, :, 0] = 1.0
    B[2, :, 1] = 1.0
    C = np.array([0.05, 0.9, 0.05])
    qs = np.array([1.0, 0.0, 0.0])
    g, b = -math.log(0.9), -math.log(0.05)
    np.testing.assert_allclose(si_efe(A, B, C, qs, 2), [g + g, b + g], rtol=1e-12)
    v = (18 * g + b) / 19
    np.testing.assert_allclose(si_efe(A, B, C, qs, 2, prune=False), [g + v, b + v], rtol=1e-12)
    # Root actions are never pruned, even the bad one: both stay finite.
    assert np.all(np.isfinite(si_efe(A, B, C, qs, 4)))


def corridor(n: int, *, graded: bool):
    """A 1-D chain of ``n`` cells, actions 0 = left, 1 = right (moves off the ends stay put), A = I."""
    B = np.zeros((n, n, 2))
    for s in range(n):
        B[max(s - 1, 0), s, 0] = 1.0
        B[min(s + 1, n - 1), s, 1] = 1.0
    if graded:
        C = np.exp(3.0 * np.arange(n))
        C /= C.sum()
    else:
        C = np.zeros(n)
        C[-1] = 1.0
    return np.eye(n), B, C


@pytest.mark.parametrize(("graded", "start"), [(True, 0), (False, 2)])
def test_corridor_pruning_keeps_the_best_action(graded, start):
    # Graded C (informed preference, log C rising by 3 nats a cell): left is pruned everywhere below the root.
    # Sparse C (one-hot at the goal, cell 6): nothing can be pruned until the goal is within reach, so the
    # walk starts 4 cells away and the horizon lets the tree see the goal 2 levels above its leaves.
    n, T = 7, 6
    A, B, C = corridor(n, graded=graded)
    qs = np.eye(n)[start]
    pruned = si_search(A, B, C, qs, T)
    full = si_search(A, B, C, qs, T, prune=False)
    assert full.nodes_per_depth == tuple(2**k for k in range(T))
    assert pruned.num_nodes < full.num_nodes
    assert np.argmin(pruned.G_root) == 1  # right, toward the goal
    assert np.argmin(full.G_root) == 1
    assert np.argmin(dp_efe(A, B, C, T)[0, :, start]) == 1
    if graded:
        # Left is pruned at every node below the root: two chains of one node per depth.
        assert pruned.nodes_per_depth == (1,) + (2,) * (T - 1)


def test_zero_thresholds_equal_no_pruning():
    A, B, C, qs = random_pomdp(np.random.default_rng(5), n_obs=3, S=4, U=2)
    full = si_efe(A, B, C, qs, 3, prune=False)
    zero = si_efe(A, B, C, qs, 3, action_threshold=0.0, observation_threshold=0.0)
    np.testing.assert_allclose(zero, full, rtol=1e-12)


def test_gamma_zero_averages_uniformly():
    A, B, C = corridor(4, graded=False)
    qs = np.eye(4)[1]
    got = si_efe(A, B, C, qs, 2, gamma=0.0, prune=False)
    G = dp_efe(A, B, C, 2, gamma=0.0)[0, :, 1]
    np.testing.assert_allclose(got, G, rtol=1e-12)


def test_memory_limit_refuses_a_big_tree():
    A, B, C, qs = random_pomdp(np.random.default_rng(0), n_obs=4, S=4, U=3)
    with pytest.raises(IntractableError) as info:
        si_efe(A, B, C, qs, 4, prune=False, memory_limit=10_000)
    assert info.value.field == "horizon"
    assert "nodes" in str(info.value) and "force=True" in str(info.value)
    forced = si_efe(A, B, C, qs, 3, prune=False, memory_limit=10_000, force=True)
    np.testing.assert_allclose(forced, si_efe(A, B, C, qs, 3, prune=False))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"A": np.ones((2, 3))}, "A"),
        ({"B": np.ones((2, 2, 2))}, "B"),
        ({"B": np.ones((2, 2))}, "B"),
        ({"C": np.array([0.2, 0.8, 0.0])}, "C"),
        ({"C": np.array([-0.2, 1.2])}, "C"),
        ({"qs": np.array([0.2, 0.2, 0.6])}, "qs"),
        ({"qs": np.array([0.6, 0.6])}, "qs"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": True}, "horizon"),
        ({"gamma": -1.0}, "gamma"),
        ({"gamma": np.inf}, "gamma"),
        ({"action_threshold": 1.0}, "action_threshold"),
        ({"action_threshold": -0.1}, "action_threshold"),
        ({"observation_threshold": 1.5}, "observation_threshold"),
        ({"observation_threshold": float("nan")}, "observation_threshold"),
        ({"memory_limit": 0}, "memory_limit"),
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
    positional = [args.pop(k) for k in ("A", "B", "C", "qs", "horizon")]
    with pytest.raises((ModelError, ConfigError)) as info:
        si_efe(*positional, **args)
    assert info.value.field == field
