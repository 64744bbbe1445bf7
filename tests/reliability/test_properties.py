"""Invariants on generated good input, and numerical edges that must stay finite (issue 9)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpefe import (
    DPEFEAgent,
    GenerativeModel,
    caif_efe,
    dp_efe,
    efe_at_belief,
    infer_states,
    one_step_efe,
    si_efe,
    softmax,
)

from .conftest import S, U, tiny_model

FEW = settings(max_examples=25, deadline=None)


@st.composite
def models(draw):
    """A random POMDP ``A [O, S]``, ``B [S, S, U]``, ``C [O]``, ``qs [S]`` with 2..4 states (entries may be 0)."""
    n, o, u = draw(st.integers(2, 4)), draw(st.integers(2, 4)), draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))

    def columns(*shape):
        x = rng.random(shape) * (rng.random(shape) > 0.3)
        x = x + (x.sum(axis=0, keepdims=True) == 0)  # an all-zero column becomes uniform
        return x / x.sum(axis=0, keepdims=True)

    return columns(o, n), columns(n, n, u), columns(o), columns(n)


@FEW
@given(models(), st.integers(1, 4), st.sampled_from([0.0, 1.0, 1e6]))
def test_dp_efe_is_finite_and_efe_at_belief_agrees(model, T, gamma):
    A, B, C, qs = model
    G = dp_efe(A, B, C, horizon=T, gamma=gamma)
    assert G.shape == (T, B.shape[-1], B.shape[0]) and np.all(np.isfinite(G))
    assert np.allclose(efe_at_belief(G, qs, 0), np.einsum("us,s->u", G[0], qs))


@FEW
@given(models())
def test_the_forward_planners_are_finite(model):
    A, B, C, qs = model
    assert np.all(np.isfinite(one_step_efe(A, B, C, qs)))
    assert np.all(np.isfinite(si_efe(A, B, C, qs, horizon=2)))
    assert np.all(np.isfinite(caif_efe(A, B, C, qs, horizon=2).G))


@FEW
@given(models(), st.integers(0, 3))
def test_beliefs_stay_distributions(model, o):
    A, B, C, qs = model
    o = o % A.shape[0]
    if A[o] @ qs <= 0:
        return  # an impossible observation under this belief
    post = infer_states(qs, A, o)
    assert np.all(post >= 0) and np.isclose(post.sum(), 1.0)


def _rollout(seed: int) -> list[int]:
    A, B, C, D = tiny_model()
    agent = DPEFEAgent(GenerativeModel.create(A, B, C, D), seeds=[seed], horizon=3)
    agent.reset(np.array([0]))
    actions, s = [], 0
    for _ in range(5):
        u = int(agent.act()[0])
        s = int(np.argmax(B[:, s, u]))
        agent.observe(np.array([u]), np.array([s]), np.zeros(1), np.zeros(1, bool), np.zeros(1, bool))
        actions.append(u)
    return actions


@FEW
@given(st.integers(0, 2**31))
def test_the_same_seed_gives_the_same_actions(seed):
    assert _rollout(seed) == _rollout(seed)


@pytest.mark.parametrize("T", [1, 1000])
@pytest.mark.parametrize(
    "C",
    [np.eye(S)[S - 1], np.array([0.5, 0.0, 0.0, 0.5]), softmax(np.array([0.0, 0.0, 0.0, 700.0])), np.full(S, 1 / S)],
    ids=["one-hot", "zeros", "peaked", "flat"],
)
@pytest.mark.parametrize("gamma", [0.0, 1.0, 1e6])
def test_numerical_edges_give_finite_plans(T, C, gamma):
    A, B, _, D = tiny_model()
    G = dp_efe(A, B, C, horizon=T, gamma=gamma)
    assert np.all(np.isfinite(G)) and np.all(np.isfinite(efe_at_belief(G, D, T - 1)))


@pytest.mark.parametrize("alpha", [0.0, 1e6])
@pytest.mark.parametrize("epsilon", [1e-300, 1e-16, 1.0])
def test_extreme_precisions_and_tiny_priors_give_valid_actions(alpha, epsilon):
    from dpefe import Dirichlet, FullyObserved

    A, B, C, D = tiny_model()
    model = GenerativeModel.create(FullyObserved(S), Dirichlet.flat((S, S, U), epsilon), C, D)
    agent = DPEFEAgent(model, seeds=[0, 1], horizon=3, alpha=alpha)
    agent.reset(np.array([0, 1]))
    for _ in range(3):
        u = agent.act()
        assert np.all((0 <= u) & (u < U))
        agent.observe(u, np.array([1, 2]), np.zeros(2), np.zeros(2, bool), np.zeros(2, bool))
