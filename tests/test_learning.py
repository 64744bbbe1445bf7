"""The dense learning rules: Dirichlet count updates against loops, in-place batch updates, Z-learning of
preferences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpefe._src.learning import (
    add_likelihood_counts,
    add_transition_counts,
    update_desirability,
    z_learning_rate,
)


def loop_transition_update(qs_prev, qs, q_u):
    """``out[s', s, u] = q_u[u] * qs[s'] * qs_prev[s]`` with explicit loops."""
    S, U = qs.shape[0], q_u.shape[0]
    out = np.zeros((S, S, U))
    for sn in range(S):
        for s in range(S):
            for u in range(U):
                out[sn, s, u] = q_u[u] * qs[sn] * qs_prev[s]
    return out


def transition_count_update(qs_prev, qs, actions, num_actions):
    """The increment of ``b [k, S, S, U]`` for a batch of transitions, by loops (eq. 11)."""
    return np.stack(
        [loop_transition_update(p, q, np.eye(num_actions)[u]) for p, q, u in zip(qs_prev, qs, actions, strict=True)]
    )


def likelihood_count_update(obs, qs, num_obs):
    """The increment of ``a [k, O, S]``: ``outer(onehot(o), qs)`` (eq. 13), by loops."""
    out = np.zeros((len(obs), num_obs, qs.shape[-1]))
    for n, (o, q) in enumerate(zip(obs, qs, strict=True)):
        for s in range(q.size):
            out[n, o, s] = q[s]
    return out


# --------------------------------------------------------------------------------------------- in-place batches


@pytest.mark.parametrize("lr", [1.0, 0.3, 50.0])
def test_add_transition_counts_in_place_equals_loops(lr):
    rng = np.random.default_rng(4)
    N, S, U = 6, 5, 3
    b = rng.random((N, S, S, U)) + 0.1
    rows = np.array([4, 1, 2])
    k = rows.size
    qs_prev = rng.dirichlet(np.ones(S), size=k)
    qs = rng.dirichlet(np.ones(S), size=k)
    actions = rng.integers(U, size=k)
    want = b.copy()
    want[rows] += lr * transition_count_update(qs_prev, qs, actions, U)
    before = b.copy()
    out = add_transition_counts(b, rows, qs_prev, qs, actions, lr=lr)
    assert out is None
    np.testing.assert_allclose(b, want, rtol=1e-14)
    untouched = np.setdiff1d(np.arange(N), rows)
    np.testing.assert_array_equal(b[untouched], before[untouched])


@pytest.mark.parametrize("lr", [1.0, 0.3])
def test_add_likelihood_counts_in_place_equals_loops(lr):
    rng = np.random.default_rng(5)
    N, O, S = 6, 4, 5
    a = rng.random((N, O, S)) + 0.1
    rows = np.array([5, 0, 3])
    qs = rng.dirichlet(np.ones(S), size=rows.size)
    obs = rng.integers(O, size=rows.size)
    want = a.copy()
    want[rows] += lr * likelihood_count_update(obs, qs, O)
    before = a.copy()
    add_likelihood_counts(a, rows, obs, qs, lr=lr)
    np.testing.assert_allclose(a, want, rtol=1e-14)
    untouched = np.setdiff1d(np.arange(N), rows)
    np.testing.assert_array_equal(a[untouched], before[untouched])


def concentrated_beliefs(rng, N, S, tol):
    """3 large entries, 30 entries below ``tol``, zeros elsewhere; the last row wide (most entries above ``tol``)."""
    qs = np.zeros((N, S))
    for n in range(N - 1):
        big, tiny = np.split(rng.choice(S, size=3 + 30, replace=False), [3])
        qs[n, tiny] = rng.random(tiny.size) * tol
        qs[n, big] = rng.dirichlet(np.ones(3)) * (1.0 - qs[n, tiny].sum())
    qs[N - 1] = rng.dirichlet(np.ones(S))
    qs[N - 1, :3] = 0.3 * tol
    qs[N - 1] /= qs[N - 1].sum()
    return qs


@pytest.mark.parametrize("lr", [1.0, 4.0])
def test_add_transition_counts_with_tol_changes_counts_by_at_most_tol(lr):
    rng = np.random.default_rng(6)
    N, S, U, tol = 5, 40, 2, 1e-6
    b0 = rng.random((N, S, S, U)) + 0.1
    rows = np.array([3, 0, 4, 1, 2])
    qs_prev = concentrated_beliefs(rng, N, S, tol)
    qs = np.roll(concentrated_beliefs(rng, N, S, tol), 1, axis=0)  # wide rows: last before, first after
    actions = rng.integers(U, size=N)
    exact, approx = b0.copy(), b0.copy()
    add_transition_counts(exact, rows, qs_prev, qs, actions, lr=lr)
    add_transition_counts(approx, rows, qs_prev, qs, actions, lr=lr, tol=tol)
    want = b0.copy()
    want[rows] += lr * transition_count_update(qs_prev, qs, actions, U)
    np.testing.assert_allclose(exact, want, rtol=1e-14)
    diff = np.abs(approx - exact)
    # each skipped entry qs[s'] qs_prev[s] has a factor <= tol and the other <= 1, so lr * tol bounds the change
    assert diff.max() <= lr * tol
    # and only entries where one of the factors is <= tol may differ
    small = (qs[:, :, None] <= tol) | (qs_prev[:, None, :] <= tol)  # [k, S', S]
    for i, n in enumerate(rows):
        assert np.all(diff[n, :, :, actions[i]][~small[i]] <= 1e-13)
        assert np.all(np.delete(diff[n], actions[i], axis=-1) == 0)


def test_add_transition_counts_with_tol_does_not_depend_on_the_batch():
    rng = np.random.default_rng(7)
    N, S, U, tol = 4, 40, 2, 1e-6
    b0 = rng.random((N, S, S, U)) + 0.1
    qs_prev = concentrated_beliefs(rng, N, S, tol)
    qs = np.roll(concentrated_beliefs(rng, N, S, tol), 1, axis=0)  # wide rows: last before, first after
    actions = rng.integers(U, size=N)
    together = b0.copy()
    add_transition_counts(together, np.arange(N), qs_prev, qs, actions, tol=tol)
    apart = b0.copy()
    for n in range(N):
        add_transition_counts(apart, np.array([n]), qs_prev[[n]], qs[[n]], actions[[n]], tol=tol)
    np.testing.assert_allclose(apart, together, rtol=1e-15, atol=0)


def test_add_transition_counts_with_tol_equals_exact_for_point_beliefs():
    S, U = 6, 2
    b = np.ones((2, S, S, U))
    exact = b.copy()
    qs_prev = np.eye(S)[[1, 4]]
    qs = np.eye(S)[[2, 0]]
    add_transition_counts(b, np.array([0, 1]), qs_prev, qs, np.array([1, 0]), tol=1e-12)
    add_transition_counts(exact, np.array([0, 1]), qs_prev, qs, np.array([1, 0]))
    np.testing.assert_array_equal(b, exact)
    assert b[0, 2, 1, 1] == 2.0 and b[1, 0, 4, 0] == 2.0
    assert b.sum() == 2 * S * S * U + 2


# --------------------------------------------------------------------------------------------- preferences


def test_z_learning_rate():
    assert z_learning_rate(10.0, 0) == 1.0
    assert z_learning_rate(10.0, 10) == pytest.approx(0.5)
    np.testing.assert_allclose(z_learning_rate(3.0, np.array([0, 1, 3, 9])), [1.0, 0.75, 0.5, 0.25])


def test_update_desirability_hand_worked_sequence():
    # c = [1, 1, 1]; e = 2 so eta_t = 2 / (2 + t)
    # t = 1: o 0 -> 1, r = 0, eta = 2/3: c[0] = (1/3) * 1 + (2/3) * 1 * c[1] = 1           -> [1, 1, 1]
    # t = 2: o 1 -> 2, r = 1, eta = 1/2: c[1] = (1/2) * 1 + (1/2) * e * 1 = (1 + e) / 2    -> [1, (1+e)/2, 1]
    # t = 3: o 2 -> 2, r = 2, eta = 2/5: c[2] = (3/5) * 1 + (2/5) * e^2 * 1 (o_t == o_{t+1}, the old value)
    c = np.ones(3)
    steps = [(0, 1, 0.0), (1, 2, 1.0), (2, 2, 2.0)]
    for t, (o, o_next, r) in enumerate(steps, start=1):
        assert update_desirability(c, o, o_next, r, z_learning_rate(2.0, t)) is None
    np.testing.assert_allclose(c, [1.0, (1 + math.e) / 2, 0.6 + 0.4 * math.e**2], rtol=1e-14)


def test_update_desirability_changes_only_the_named_rows_and_entries():
    c = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])
    before = c.copy()
    update_desirability(c, np.array([2]), np.array([0]), np.array([0.0]), np.array([0.5]), rows=np.array([1]))
    want = before.copy()
    want[1, 2] = 0.5 * 6.0 + 0.5 * 4.0
    np.testing.assert_array_equal(c, want)


def test_update_desirability_batched_equals_single_rows():
    # three rows, each taking its own hand-worked steps (row 2 with o_t == o_{t+1} throughout)
    c0 = np.array([[1.0, 2.0, 3.0], [0.5, 0.5, 0.5], [2.0, 1.0, 4.0]])
    seq = [
        (np.array([0, 2, 1]), np.array([1, 0, 1]), np.array([0.0, 1.0, -1.0])),
        (np.array([1, 0, 1]), np.array([1, 2, 1]), np.array([0.5, 0.0, 2.0])),
        (np.array([2, 1, 1]), np.array([0, 1, 1]), np.array([1.0, 1.0, 0.0])),
    ]
    c = c0.copy()
    singles = [c0[n].copy() for n in range(3)]
    for t, (o, o_next, r) in enumerate(seq, start=1):
        eta = z_learning_rate(4.0, np.full(3, t))
        update_desirability(c, o, o_next, r, eta)
        for n in range(3):
            update_desirability(singles[n], o[n], o_next[n], r[n], eta[n])
    np.testing.assert_allclose(c, np.stack(singles), rtol=1e-14)
    # row 2 by hand: only c[1] changes, c1 <- (1 - eta) c1 + eta e^r c1 = c1 (1 - eta + eta e^r)
    c1 = 1.0
    for t, r in enumerate([-1.0, 2.0, 0.0], start=1):
        eta = 4.0 / (4.0 + t)
        c1 *= 1 - eta + eta * math.exp(r)
    np.testing.assert_allclose(c[2], [2.0, c1, 4.0], rtol=1e-14)
    # row 0 by hand: t=1: c0 = (1-.8)*1 + .8*1*2 = 1.8; t=2: o 1->1, r=.5, eta=2/3: c1 = 2/3 + (2/3) e^.5 * 2 ...
    eta1, eta2, eta3 = 0.8, 4 / 6, 4 / 7
    r0 = [1.0 - eta1 + eta1 * 2.0, 2.0, 3.0]
    r0[1] = (1 - eta2) * r0[1] + eta2 * math.exp(0.5) * r0[1]
    r0[2] = (1 - eta3) * r0[2] + eta3 * math.e * r0[0]
    np.testing.assert_allclose(c[0], r0, rtol=1e-14)


def test_the_agents_compiled_z_learning_rule_is_the_dense_equation():
    """AIF (T = 1)'s one rule (kernels/rules.learn_desirability) against eq. 36-37 in numpy: each step updates
    ``c(o_t)`` with ``exp(r_t)`` of the reward that came with ``o_t`` and ``eta = e / (e + t)``; a terminal outcome's
    desirability is ``exp(r)``, set first."""
    from dpefe._src.kernels.records import Desirability, ZRule
    from dpefe._src.kernels.rules import learn_desirability

    rng = np.random.default_rng(4)
    N, O, e = 3, 5, 7.0
    c, want = np.ones((N, O)), np.ones((N, O))
    last, last_r = np.zeros(N, dtype=np.intp), np.zeros(N)
    state = Desirability(c, last.copy(), np.ones(N))
    steps = np.zeros(N, dtype=np.int64)
    rule = ZRule(e, False, float(np.exp(np.ones(1))[0]))
    rows = np.arange(N)
    for t in range(1, 40):
        obs = rng.integers(0, O, N)
        rewards = rng.choice([-0.5, 0.0, 2.0], N)
        ended = rng.random(N) < 0.2
        steps[:] = t
        learn_desirability(rows, obs, rewards, ended, np.exp(rewards), state, steps, rule)
        want[rows[ended], obs[ended]] = np.exp(rewards[ended])
        update_desirability(want, last, obs, last_r, z_learning_rate(e, np.full(N, t)), rows)
        last, last_r = obs, rewards
        np.testing.assert_allclose(c, want, rtol=1e-14)
    np.testing.assert_array_equal(state.last_obs, last)
