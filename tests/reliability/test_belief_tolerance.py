"""The bound that ``belief_tolerance`` keeps (``ActiveInferenceConfig``, docs/agents.md), checked step by step
against an agent with ``belief_tolerance = 0`` on the same actions and observations.

With ``m = S tol`` (the most mass one truncation can set to 0), ``f = LOG_FLOOR``, the floored likelihood row
``l = max(A[o, :], f)`` and the exact agent's evidence ``Z* = sum_s max(p*_s, f) l_s`` of the observation under
its prediction ``p*``, the L1 distance of the beliefs obeys::

    eps_0 <= 2 m                                        (reset)
    eps_t <= min(2, 2 max(l) (delta_t + m) / Z* + 2 m)  (step)

where ``delta_t = |B~ q~_{t-1} - B* q*_{t-1}|_1`` is the distance of the two predictions; it is at most
``eps_{t-1}`` when ``B`` is known (a stochastic matrix does not expand L1). An observation the prediction explains
(``Z*`` near 1) keeps the distance at the order of ``S tol``; a surprising one (``Z*`` small) can amplify what was
set to 0 up to the whole belief, as the last test shows.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import LOG_FLOOR, Dirichlet, DPEFEAgent, GenerativeModel

TOL = 1e-12
SLACK = 1e-12  # rounding of the two agents' own arithmetic


def _random_pomdp(rng, S, U, spread):
    A = np.eye(S) * (1 - spread)
    for s in range(S):
        A[rng.choice(np.delete(np.arange(S), s), size=2, replace=False), s] += spread / 2
    B = np.zeros((S, S, U))
    for s in range(S):
        for u in range(U):
            nxt = rng.choice(S, size=3, replace=False)
            B[nxt, s, u] = rng.dirichlet(np.full(3, 0.3))  # peaked columns: entries far below the tolerance
    return A, B


def _bound(A, o, p_exact, delta, m):
    lik = np.maximum(A[o], LOG_FLOOR)
    evidence = float(np.maximum(p_exact, LOG_FLOOR) @ lik)
    return min(2.0, 2.0 * lik.max() * (delta + m) / evidence + 2.0 * m)


def _means(agent, u):
    B = agent.B
    return (B[0] if B.ndim == 4 else B)[:, :, u]


def _pair(model, engine, horizon=3):
    return [
        DPEFEAgent(model, seeds=[3], horizon=horizon, replan="receding", engine=engine, belief_tolerance=tol)
        for tol in (0.0, TOL)
    ]


@pytest.mark.parametrize("engine", ["sparse", "dense"])
@pytest.mark.parametrize("learned", [False, True], ids=["known-B", "learned-B"])
@pytest.mark.parametrize("seed", range(4))
def test_the_stated_bound_holds_at_every_step(engine, learned, seed):
    rng = np.random.default_rng(seed)
    S, U = 30, 3
    A, B_true = _random_pomdp(rng, S, U, spread=0.3)
    B_model = Dirichlet.flat((S, S, U), 0.05) if learned else [sp.csr_array(B_true[:, :, u]) for u in range(U)]
    model = GenerativeModel.create(sp.csr_array(A), B_model, np.eye(S)[0] * 0.5 + 0.5 / S)
    exact, approx = _pair(model, engine)
    m = S * TOL
    s = int(rng.integers(S))
    o = int(rng.choice(S, p=A[:, s]))
    for agent in (exact, approx):
        agent.reset(np.array([o]))
    eps = np.abs(exact.qs[0] - approx.qs[0]).sum()
    assert eps <= 2 * m + SLACK
    amplified = 0
    for t in range(300):
        u = int(exact.act()[0])
        approx.act()
        q_exact, q_approx = exact.qs[0].copy(), approx.qs[0].copy()
        p_exact = _means(exact, u) @ q_exact
        delta = np.abs(_means(approx, u) @ q_approx - p_exact).sum()
        if not learned:
            assert delta <= eps + SLACK
        s = int(rng.choice(S, p=B_true[:, s, u]))
        # One step in five shows an outcome drawn uniformly: surprising observations, where the bound is loose.
        o = int(rng.integers(S)) if t % 5 == 4 else int(rng.choice(S, p=A[:, s]))
        for agent in (exact, approx):
            agent.observe([u], [o], [0.0], [False], [False])
        bound = _bound(A, o, p_exact, delta, m)
        eps = np.abs(exact.qs[0] - approx.qs[0]).sum()
        assert eps <= bound + SLACK, f"step {t}: {eps} > {bound}"
        amplified += bound > 1e-6
    if not learned:  # a learned B from a flat prior keeps beliefs spread: every observation is explained
        assert amplified > 0  # the trajectory did reach observations where the amplification matters


@pytest.mark.parametrize("engine", ["sparse", "dense"])
def test_a_surprising_observation_can_amplify_what_the_tolerance_set_to_zero(engine):
    """After outcome 0 the exact belief keeps 1e-13 on state 1, which explains the next outcome 1; the tolerant
    belief sets it to 0, so the two posteriors differ by almost the whole belief, far more than ``S tol``, and
    within the stated bound."""
    S = 3
    A = np.eye(S)
    A[:, 1] = [1e-13, 1 - 1e-13, 0.0]  # state 1 shows outcome 0 with probability 1e-13
    B = [sp.csr_array(np.eye(S))]
    model = GenerativeModel.create(sp.csr_array(A), B, np.full(S, 1.0 / S))
    exact, approx = _pair(model, engine, horizon=1)
    for agent in (exact, approx):
        agent.reset(np.array([0]))
    eps0 = np.abs(exact.qs[0] - approx.qs[0]).sum()
    p_exact = exact.qs[0].copy()
    for agent in (exact, approx):
        agent.act()
        agent.observe([0], [1], [0.0], [False], [False])
    eps = np.abs(exact.qs[0] - approx.qs[0]).sum()
    assert eps > 0.99
    assert eps <= _bound(A, 1, p_exact, eps0, S * TOL) + SLACK
