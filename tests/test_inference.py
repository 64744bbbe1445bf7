"""dpefe.inference: Bayes posteriors by hand, predictions against plain loops, beliefs are distributions."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe._src.inference import infer_states, likelihood_of, predict_all_actions, predict_states


def random_B(rng, S, U, batch=()):
    B = rng.random((*batch, S, S, U)) ** 2
    return B / B.sum(axis=-3, keepdims=True)


def random_A(rng, O, S, batch=()):
    A = rng.random((*batch, O, S)) ** 2
    return A / A.sum(axis=-2, keepdims=True)


def loop_predict(B, qs, u):
    """``sum_s B[s', s, u] qs[s]`` with explicit loops."""
    S = qs.shape[0]
    out = np.zeros(B.shape[0])
    for sn in range(B.shape[0]):
        for s in range(S):
            out[sn] += B[sn, s, u] * qs[s]
    return out


# --------------------------------------------------------------------------------------------- infer_states


def test_infer_states_hand_computed_posterior():
    prior = np.array([0.5, 0.3, 0.2])
    A = np.array([[0.7, 0.2, 0.1], [0.3, 0.8, 0.9]])
    # o = 1: prior * A[1] = [.15, .24, .18], total .57
    got = infer_states(prior, A, 1)
    np.testing.assert_allclose(got, [0.15 / 0.57, 0.24 / 0.57, 0.18 / 0.57], rtol=1e-13)
    # o = 0: [.35, .06, .02], total .43
    np.testing.assert_allclose(infer_states(prior, A, 0), [0.35 / 0.43, 0.06 / 0.43, 0.02 / 0.43], rtol=1e-13)


def test_first_step_uses_D_then_the_predicted_prior():
    D = np.array([0.6, 0.4, 0.0])
    A = np.array([[0.9, 0.5, 0.2], [0.1, 0.5, 0.8]])
    B = np.zeros((3, 3, 2))
    B[:, :, 0] = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]  # shift s -> s + 1 (mod 3)
    B[:, :, 1] = np.eye(3)
    # t = 0, o = 0, prior D: [.54, .20, 0] / .74
    q0 = infer_states(D, A, 0)
    np.testing.assert_allclose(q0, [0.54 / 0.74, 0.20 / 0.74, 0.0], rtol=1e-13, atol=1e-15)
    # t = 1 after u = 0: prior = shift of q0 = [0, .54, .20] / .74; o = 1: [0, .27, .16] / .43
    prior1 = predict_states(B, q0, 0)
    np.testing.assert_allclose(prior1, [0.0, 0.54 / 0.74, 0.20 / 0.74], rtol=1e-13, atol=1e-15)
    q1 = infer_states(prior1, A, 1)
    np.testing.assert_allclose(q1, [0.0, 0.27 / 0.43, 0.16 / 0.43], rtol=1e-12, atol=1e-15)


def test_infer_states_batched_rows_equal_single_calls():
    rng = np.random.default_rng(0)
    N, O, S = 5, 4, 6
    prior = rng.dirichlet(np.ones(S), size=N)
    obs = rng.integers(O, size=N)
    A_shared = random_A(rng, O, S)
    A_rows = random_A(rng, O, S, batch=(N,))
    got_shared = infer_states(prior, A_shared, obs)
    got_rows = infer_states(prior, A_rows, obs)
    for n in range(N):
        np.testing.assert_allclose(got_shared[n], infer_states(prior[n], A_shared, obs[n]), rtol=1e-13)
        np.testing.assert_allclose(got_rows[n], infer_states(prior[n], A_rows[n], obs[n]), rtol=1e-13)
        bayes = prior[n] * A_rows[n, obs[n]]
        np.testing.assert_allclose(got_rows[n], bayes / bayes.sum(), rtol=1e-12)


def test_likelihood_of_rows():
    rng = np.random.default_rng(1)
    A = random_A(rng, 3, 4, batch=(2,))
    obs = np.array([2, 0])
    got = likelihood_of(A, obs)
    np.testing.assert_array_equal(got, np.stack([A[0, 2], A[1, 0]]))
    np.testing.assert_array_equal(likelihood_of(A[0], 1), A[0, 1])


@pytest.mark.parametrize("seed", range(5))
def test_beliefs_are_distributions_on_random_inputs(seed):
    rng = np.random.default_rng(seed)
    N, O, S = 20, 5, 7
    A = random_A(rng, O, S)
    A[rng.random(A.shape) < 0.3] = 0.0  # some impossible observations
    A[0, :] = 0.0  # ...and one observation impossible in every state
    A /= np.maximum(A.sum(axis=0, keepdims=True), 1e-300)
    prior = rng.dirichlet(np.full(S, 0.3), size=N)
    prior[rng.random(prior.shape) < 0.3] = 0.0
    prior[prior.sum(axis=1) == 0, 0] = 1.0
    prior /= prior.sum(axis=1, keepdims=True)
    obs = rng.integers(O, size=N)
    q = infer_states(prior, A, obs)
    assert q.shape == (N, S)
    assert np.all(np.isfinite(q)) and np.all(q >= 0)
    np.testing.assert_allclose(q.sum(axis=1), 1.0, rtol=0, atol=1e-12)


def test_impossible_observation_still_gives_a_distribution():
    prior = np.array([0.7, 0.3, 0.0])
    A = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # o = 1 only in state 2, which the prior rules out
    q = infer_states(prior, A, 1)
    assert np.all(np.isfinite(q)) and np.all(q >= 0)
    assert q.sum() == pytest.approx(1.0, abs=1e-12)
    # the floor makes states 0, 1 and 2 each "impossible once": weights .7 * floor, .3 * floor, floor * 1
    np.testing.assert_allclose(q, [0.7 / 2.0, 0.3 / 2.0, 1.0 / 2.0], rtol=1e-9)


def test_observation_impossible_in_every_state_leaves_the_prior():
    prior = np.array([0.2, 0.5, 0.3])
    A = np.array([[0.0, 0.0, 0.0], [0.4, 0.1, 0.5], [0.6, 0.9, 0.5]])
    q = infer_states(prior, A, 0)
    np.testing.assert_allclose(q, prior, rtol=1e-12)


# --------------------------------------------------------------------------------------------- predict_states


def test_predict_states_single_against_loop():
    rng = np.random.default_rng(2)
    S, U = 5, 3
    B = random_B(rng, S, U)
    qs = rng.dirichlet(np.ones(S))
    for u in range(U):
        np.testing.assert_allclose(predict_states(B, qs, u), loop_predict(B, qs, u), rtol=1e-13)
        np.testing.assert_allclose(predict_states(B, qs, np.int64(u)), loop_predict(B, qs, u), rtol=1e-13)


def test_predict_states_batched_per_row_B_against_loop():
    rng = np.random.default_rng(3)
    N, S, U = 6, 5, 3
    B = random_B(rng, S, U, batch=(N,))
    qs = rng.dirichlet(np.ones(S), size=N)
    actions = rng.integers(U, size=N)
    got = predict_states(B, qs, actions)
    assert got.shape == (N, S)
    for n in range(N):
        np.testing.assert_allclose(got[n], loop_predict(B[n], qs[n], actions[n]), rtol=1e-13)


def test_predict_states_batched_shared_B_against_loop():
    rng = np.random.default_rng(4)
    N, S, U = 7, 4, 3
    B = random_B(rng, S, U)
    qs = rng.dirichlet(np.ones(S), size=N)
    actions = rng.integers(U, size=N)
    got = predict_states(B, qs, actions)
    assert got.shape == (N, S)
    for n in range(N):
        np.testing.assert_allclose(got[n], loop_predict(B, qs[n], actions[n]), rtol=1e-13)
    np.testing.assert_allclose(got.sum(axis=1), 1.0, rtol=1e-13)


# --------------------------------------------------------------------------------------------- predict_all_actions


@pytest.mark.parametrize("shared", [True, False])
def test_predict_all_actions_against_loop(shared):
    rng = np.random.default_rng(5)
    N, S, U = 4, 6, 3
    B = random_B(rng, S, U) if shared else random_B(rng, S, U, batch=(N,))
    qs = rng.dirichlet(np.ones(S), size=N)
    got = predict_all_actions(B, qs)
    assert got.shape == (N, U, S)
    for n in range(N):
        Bn = B if shared else B[n]
        for u in range(U):
            np.testing.assert_allclose(got[n, u], loop_predict(Bn, qs[n], u), rtol=1e-13)


def test_predict_all_actions_of_a_point_belief_are_columns_of_B():
    rng = np.random.default_rng(8)
    S, U = 5, 4
    B = random_B(rng, S, U)
    qs = np.eye(S)
    got = predict_all_actions(B, qs, tol=1e-12)
    for s in range(S):
        np.testing.assert_array_equal(got[s], B[:, s, :].T)


# --------------------------------------------------------------------------------------------- tol (belief support)


def mixed_beliefs(rng, N, S, tol):
    """Concentrated beliefs (3 large entries, 30 entries below ``tol``, zeros elsewhere) and, in the last row,
    a wide belief with most entries above ``tol``: every kind of row the ``tol`` option has to handle."""
    qs = np.zeros((N, S))
    for n in range(N - 1):
        big, tiny = np.split(rng.choice(S, size=3 + 30, replace=False), [3])
        qs[n, tiny] = rng.random(tiny.size) * tol
        qs[n, big] = rng.dirichlet(np.ones(3)) * (1.0 - qs[n, tiny].sum())
    qs[N - 1] = rng.dirichlet(np.ones(S))
    qs[N - 1, :3] = 0.3 * tol
    qs[N - 1] /= qs[N - 1].sum()
    return qs


def skipped_mass(qs, tol):
    return np.where(qs <= tol, qs, 0.0).sum(axis=-1)


@pytest.mark.parametrize("shared", [True, False])
def test_predict_all_actions_with_tol_is_within_the_skipped_mass(shared):
    """Entries <= tol may be skipped: each predicted probability moves by at most the mass of those entries."""
    rng = np.random.default_rng(6)
    N, S, U, tol = 6, 60, 3, 1e-6
    B = random_B(rng, S, U) if shared else random_B(rng, S, U, batch=(N,))
    qs = mixed_beliefs(rng, N, S, tol)
    exact = predict_all_actions(B, qs)
    approx = predict_all_actions(B, qs, tol=tol)
    assert approx.shape == exact.shape == (N, U, S)
    err = np.max(np.abs(approx - exact), axis=(1, 2))
    assert np.all(err <= skipped_mass(qs, tol) + 1e-15)
    for n in range(N):
        for u in range(U):
            np.testing.assert_allclose(exact[n, u], loop_predict(B if shared else B[n], qs[n], u), rtol=1e-12)


@pytest.mark.parametrize("shared", [True, False])
def test_predict_states_with_tol_is_within_the_skipped_mass(shared):
    rng = np.random.default_rng(10)
    N, S, U, tol = 6, 60, 3, 1e-6
    B = random_B(rng, S, U) if shared else random_B(rng, S, U, batch=(N,))
    qs = mixed_beliefs(rng, N, S, tol)
    actions = rng.integers(U, size=N)
    exact = predict_states(B, qs, actions)
    approx = predict_states(B, qs, actions, tol=tol)
    assert np.all(np.max(np.abs(approx - exact), axis=1) <= skipped_mass(qs, tol) + 1e-15)
    for n in range(N):
        np.testing.assert_allclose(exact[n], loop_predict(B if shared else B[n], qs[n], actions[n]), rtol=1e-12)


def test_predictions_with_tol_do_not_depend_on_the_batch():
    """Which entries a row skips depends on that row alone, so a run's numbers are the same in any batch."""
    rng = np.random.default_rng(11)
    N, S, U, tol = 6, 60, 3, 1e-6
    B = random_B(rng, S, U)
    qs = mixed_beliefs(rng, N, S, tol)
    actions = rng.integers(U, size=N)
    batch_all = predict_all_actions(B, qs, tol=tol)
    batch_one = predict_states(B, qs, actions, tol=tol)
    for n in range(N):
        for rows in ([n], [n, N - 1], [0, n]):
            alone = predict_all_actions(B, qs[rows], tol=tol)[rows.index(n)]
            np.testing.assert_allclose(alone, batch_all[n], rtol=1e-14, atol=1e-17)
            one = predict_states(B, qs[rows], actions[rows], tol=tol)[rows.index(n)]
            np.testing.assert_allclose(one, batch_one[n], rtol=1e-14, atol=1e-17)
