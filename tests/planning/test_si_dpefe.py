"""Sophisticated inference with DPEFE leaves (si_dpefe_search): depth 0 is DPEFE at the belief, depth T is
sophisticated inference, any depth in between is a plain recursive search with DPEFE leaves; and on a T-maze the
tree's belief updates make the cue worth visiting where DPEFE's table is indifferent."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpefe import ConfigError, Dirichlet, GenerativeModel, IntractableError, ModelError, dp_efe, efe_at_belief
from dpefe._src.maths import entropy
from dpefe._src.planning.si_dpefe import si_dpefe_efe, si_dpefe_search
from dpefe._src.planning.sophisticated import si_efe

TOL = 1e-9


def random_pomdp(seed, O, S, U, *, learned=False):
    """A POMDP with a dense ``A``, a ``B`` with zeros, log-preferences and a spread belief; ``learned``: ``A`` and
    ``B`` as Dirichlet counts (for the novelty)."""
    rng = np.random.default_rng(seed)
    a = rng.random((O, S)) ** 2 + 0.02
    b = rng.random((S, S, U)) ** 3 * (rng.random((S, S, U)) < 0.7)
    b[rng.integers(S, size=(S, U)), np.arange(S)[:, None], np.arange(U)] += 0.3
    if learned:
        A, B = Dirichlet.from_counts(a * 4, ndim=2), Dirichlet.from_counts(b * 4 + 0.01, ndim=3)
    else:
        A, B = a / a.sum(axis=0), b / b.sum(axis=0)
    model = GenerativeModel.create(A, B, log_C=rng.normal(size=O) * 2)
    return model, rng.dirichlet(np.ones(S))


SIZES = st.tuples(st.integers(2, 4), st.integers(2, 4), st.integers(2, 3), st.integers(1, 4))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), sizes=SIZES, gamma=st.sampled_from([0.0, 1.0, 4.0]), learned=st.booleans())
def test_depth_zero_is_dpefe_at_the_belief(seed, sizes, gamma, learned):
    O, S, U, T = sizes
    model, qs = random_pomdp(seed, O, S, U, learned=learned)
    novelty = 1.0 if learned else 0.0
    G = dp_efe(model, T, gamma=gamma, novelty=novelty)
    got = si_dpefe_efe(model, qs, T, depth=0, gamma=gamma, novelty=novelty)
    np.testing.assert_allclose(got, efe_at_belief(G, qs, 0), rtol=TOL, atol=TOL)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), sizes=SIZES, gamma=st.sampled_from([0.0, 1.0, 4.0]), prune=st.booleans())
def test_depth_T_is_sophisticated_inference(seed, sizes, gamma, prune):
    O, S, U, T = sizes
    model, qs = random_pomdp(seed, O, S, U, learned=seed % 2 == 0)
    novelty = 0.5 if seed % 2 == 0 else 0.0
    options = dict(gamma=gamma, prune=prune, novelty=novelty)
    got = si_dpefe_search(model, qs, T, depth=T, **options)
    np.testing.assert_allclose(got.G_root, si_efe(model, qs, T, **options), rtol=TOL, atol=TOL)


def recursive_reference(A, B, log_c, q, levels, tail, gamma):
    """``G [U]`` of a node with belief ``q`` and ``levels`` tree levels left, the leaves below valued by
    ``tail [U, S]`` (None: the last level is a leaf of SI), without pruning, one node at a time."""
    if levels == 0:
        return tail @ q
    U = B.shape[2]
    h = entropy(A, axis=0)
    G = np.empty(U)
    for u in range(U):
        qn = B[:, :, u] @ q
        qo = A @ qn
        G[u] = sum(p * (math.log(p) - log_c[o]) for o, p in enumerate(qo) if p > 0) + qn @ h
        if levels == 1 and tail is None:
            continue
        for o in np.flatnonzero(qo > 1e-16):
            post = np.maximum(qn, 1e-16) * np.maximum(A[o], 1e-16)
            g = recursive_reference(A, B, log_c, post / post.sum(), levels - 1, tail, gamma)
            w = np.exp(-gamma * (g - g.min()))
            G[u] += qo[o] * (w @ g) / w.sum()
    return G


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("gamma", [1.0, 3.0])
def test_every_depth_is_the_recursive_search_with_dpefe_leaves(seed, gamma):
    model, qs = random_pomdp(seed, 3, 3, 2)
    A, B, log_c = model.dense_A(), model.dense_B(), model.log_C
    T = 4
    G = dp_efe(model, T, gamma=gamma)
    for K in range(T + 1):
        tail = G[K] if K < T else None
        want = recursive_reference(A, B, log_c, qs, K, tail, gamma)
        got = si_dpefe_search(model, qs, T, depth=K, gamma=gamma, prune=False)
        np.testing.assert_allclose(got.G_root, want, rtol=TOL, atol=TOL)
        assert len(got.nodes_per_depth) == K + (K < T)  # the leaves are counted too


def test_a_given_dp_plan_is_used_as_it_is():
    model, qs = random_pomdp(0, 3, 4, 2)
    G = dp_efe(model, 5)
    np.testing.assert_allclose(
        si_dpefe_efe(model, qs, 5, depth=2, dp_plan=G), si_dpefe_efe(model, qs, 5, depth=2), rtol=0, atol=0
    )
    np.testing.assert_allclose(si_dpefe_efe(model, qs, 5, depth=0, dp_plan=G + 1.0), efe_at_belief(G, qs, 0) + 1.0)


def test_arrays_are_accepted_like_the_other_planners():
    model, qs = random_pomdp(1, 3, 4, 2)
    A, B = model.dense_A(), model.dense_B()
    got = si_dpefe_efe(A, B, None, qs, 3, depth=1, log_C=model.log_C)
    np.testing.assert_allclose(got, si_dpefe_efe(model, qs, 3, depth=1), rtol=0, atol=1e-12)


@pytest.mark.parametrize("depth", [-1, 4, 1.5, True, None])
def test_a_depth_outside_0_to_T_is_refused(depth):
    model, qs = random_pomdp(0, 3, 4, 2)
    with pytest.raises(ConfigError) as info:
        si_dpefe_search(model, qs, 3, depth=depth)
    assert info.value.field == "depth"


@pytest.mark.parametrize("shape", [(4, 2, 4), (3, 3, 4), (3, 2, 5)])
def test_a_dp_plan_of_the_wrong_shape_is_refused(shape):
    model, qs = random_pomdp(0, 3, 4, 2)
    with pytest.raises(ModelError) as info:
        si_dpefe_search(model, qs, 3, depth=1, dp_plan=np.zeros(shape))
    assert info.value.field == "dp_plan"


def test_a_tree_beyond_the_memory_limit_names_the_depth():
    model, qs = random_pomdp(2, 4, 4, 3)
    with pytest.raises(IntractableError) as info:
        si_dpefe_search(model, qs, 6, depth=4, prune=False, memory_limit=1e3)
    assert info.value.field == "depth"


# ---------------------------------------------------------------------------------------------- T-maze

#: Locations (centre, cue, left arm, right arm) times contexts (left pays, right pays): state = 2 * loc + ctx.
CENTRE, CUE, LEFT, RIGHT = range(4)


def t_maze(validity=0.95, payoff=0.9, reward=3.0):
    """The T-maze from arrays: action ``u`` moves to location ``u``, the arms are absorbing; outcomes centre,
    cue-says-left, cue-says-right, left-win, left-loss, right-win, right-loss. The cue tells the context with
    probability ``validity``; the paying arm wins with probability ``payoff`` (the other with ``1 - payoff``);
    ``log C`` is ``+reward`` for a win, ``-reward`` for a loss, 0 otherwise. The start belief is the centre with
    either context."""
    S, U, O = 8, 4, 7
    B = np.zeros((S, S, U))
    A = np.zeros((O, S))
    for loc in range(4):
        for ctx in range(2):
            s = 2 * loc + ctx
            for u in range(U):
                B[2 * (loc if loc in (LEFT, RIGHT) else u) + ctx, s, u] = 1.0
            says_left = validity if ctx == 0 else 1 - validity
            pays_left = payoff if ctx == 0 else 1 - payoff
            column = {
                CENTRE: [1, 0, 0, 0, 0, 0, 0],
                CUE: [0, says_left, 1 - says_left, 0, 0, 0, 0],
                LEFT: [0, 0, 0, pays_left, 1 - pays_left, 0, 0],
                RIGHT: [0, 0, 0, 0, 0, 1 - pays_left, pays_left],
            }[loc]
            A[:, s] = column
    log_C = np.array([0.0, 0.0, 0.0, reward, -reward, reward, -reward])
    qs = np.zeros(S)
    qs[[2 * CENTRE, 2 * CENTRE + 1]] = 0.5
    return GenerativeModel.create(A, B, log_C=log_C), qs


@pytest.mark.parametrize("T", [2, 3, 4])
def test_on_the_t_maze_the_tree_seeks_the_cue_where_dpefe_is_indifferent(T):
    """DPEFE's table values each state as if its context were known, so from the centre the cue and staying are
    worth the same (moves do not depend on where they start, and both outcomes cost nothing): the cue's
    information is worth nothing to it. Sophisticated inference, and SI-DPEFE with a tree of depth 2 (DPEFE
    leaves for the rest), see the belief updated by the cue and prefer it, by more than 1.5 nats at every
    horizon. At T = 4: DPEFE gives cue and stay -6.881, SI cue -6.771 and stay -4.330, SI-DPEFE (depth 2) cue
    -6.690 and stay -4.138; either arm is worth -0.64 to -0.51 (a coin toss)."""
    model, qs = t_maze()
    G_dp = efe_at_belief(dp_efe(model, T), qs, 0)
    np.testing.assert_allclose(G_dp[CUE], G_dp[CENTRE], rtol=0, atol=1e-12)
    for G in (si_efe(model, qs, T), si_dpefe_efe(model, qs, T, depth=min(2, T))):
        assert np.argmin(G) == CUE
        assert G[CENTRE] - G[CUE] > 1.5
    if T == 4:
        np.testing.assert_allclose(G_dp[[CENTRE, CUE]], [-6.8808, -6.8808], atol=1e-4)
        np.testing.assert_allclose(si_efe(model, qs, T, prune=False)[[CENTRE, CUE]], [-4.3298, -6.7708], atol=1e-4)
        got = si_dpefe_efe(model, qs, T, depth=2, prune=False)
        np.testing.assert_allclose(got[[CENTRE, CUE]], [-4.1381, -6.6904], atol=1e-4)
