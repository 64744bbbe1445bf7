"""dpefe.maths: softmax, entropy, KL divergence, Dirichlet mean, one-hot (hand values and invariances)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpefe._src.maths import LOG_FLOOR, dirichlet_mean, entropy, kl_divergence, log_stable, onehot, softmax

# --------------------------------------------------------------------------------------------- softmax


def test_softmax_hand_value():
    got = softmax(np.array([0.0, math.log(3.0)]))
    np.testing.assert_allclose(got, [0.25, 0.75], rtol=0, atol=1e-15)


@pytest.mark.parametrize("shift", [-1e6, -3.5, 0.0, 2.0, 1e6])
def test_softmax_is_shift_invariant(shift):
    rng = np.random.default_rng(0)
    # on a grid of 2**-20 so that x + shift is exact: the test is about softmax, not about rounding of the input
    x = np.round(rng.normal(size=(4, 7)) * 2**20) / 2**20
    assert np.all((x + shift) - shift == x)
    np.testing.assert_allclose(softmax(x + shift), softmax(x), rtol=0, atol=1e-14)


def test_softmax_rows_sum_to_one_along_axis():
    rng = np.random.default_rng(1)
    x = rng.normal(scale=10.0, size=(3, 5, 6))
    for axis in (0, 1, 2, -1):
        p = softmax(x, axis=axis)
        assert p.shape == x.shape
        assert np.all(p >= 0)
        np.testing.assert_allclose(p.sum(axis=axis), 1.0, rtol=0, atol=1e-12)
    # axis=0 normalises columns, not rows: it differs from the default
    assert not np.allclose(softmax(x, axis=0), softmax(x))


def test_softmax_minus_inf_entries_get_zero():
    x = np.array([[-np.inf, 0.0, math.log(2.0)], [1.0, -np.inf, -np.inf]])
    p = softmax(x)
    assert p[0, 0] == 0.0
    np.testing.assert_allclose(p[0], [0.0, 1 / 3, 2 / 3], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(p[1], [1.0, 0.0, 0.0])


def test_softmax_huge_inputs_are_stable():
    p = softmax(np.array([1000.0, 1000.0, 999.0, -1000.0]))
    assert np.all(np.isfinite(p))
    e = math.exp(-1.0)
    np.testing.assert_allclose(p, [1 / (2 + e), 1 / (2 + e), e / (2 + e), 0.0], rtol=1e-12, atol=1e-300)
    q = softmax(np.array([1e308, 0.0]))
    np.testing.assert_array_equal(q, [1.0, 0.0])
    r = softmax(np.array([-1e308, -1e308 + 1e292]))  # huge negative values too
    assert np.all(np.isfinite(r)) and math.isclose(r.sum(), 1.0)


# --------------------------------------------------------------------------------------------- log_stable


def test_log_stable_floors_zero():
    got = log_stable(np.array([0.0, 1.0, math.e, 1e-300]))
    np.testing.assert_allclose(got, [math.log(LOG_FLOOR), 0.0, 1.0, math.log(LOG_FLOOR)], rtol=1e-15)
    assert np.all(np.isfinite(got))


# --------------------------------------------------------------------------------------------- entropy


def test_entropy_hand_values():
    assert entropy(np.array([0.5, 0.5])) == pytest.approx(math.log(2.0), abs=1e-15)
    assert entropy(np.array([0.25, 0.25, 0.25, 0.25])) == pytest.approx(math.log(4.0), abs=1e-15)
    # H([.25, .75]) = -.25 log .25 - .75 log .75
    assert entropy(np.array([0.25, 0.75])) == pytest.approx(-0.25 * math.log(0.25) - 0.75 * math.log(0.75), abs=1e-15)


def test_entropy_zero_log_zero_is_zero():
    assert entropy(np.array([1.0, 0.0, 0.0])) == 0.0
    assert entropy(np.array([0.5, 0.0, 0.5])) == pytest.approx(math.log(2.0), abs=1e-15)


def test_entropy_along_axis():
    A = np.array([[1.0, 0.5], [0.0, 0.5]])  # columns are distributions
    np.testing.assert_allclose(entropy(A, axis=0), [0.0, math.log(2.0)], atol=1e-15)
    np.testing.assert_allclose(entropy(A.T), [0.0, math.log(2.0)], atol=1e-15)


# --------------------------------------------------------------------------------------------- KL


def test_kl_hand_value():
    # KL([.5, .5] || [.25, .75]) = .5 log(.5/.25) + .5 log(.5/.75) = .5 log 2 + .5 log(2/3) = .5 log(4/3)
    got = kl_divergence(np.array([0.5, 0.5]), np.array([0.25, 0.75]))
    assert got == pytest.approx(0.5 * math.log(4.0 / 3.0), abs=1e-15)
    # and the other way round: .25 log(.25/.5) + .75 log(.75/.5) = .25 log .5 + .75 log 1.5
    back = kl_divergence(np.array([0.25, 0.75]), np.array([0.5, 0.5]))
    assert back == pytest.approx(0.25 * math.log(0.5) + 0.75 * math.log(1.5), abs=1e-15)


def test_kl_of_equal_distributions_is_zero_and_nonnegative_otherwise():
    rng = np.random.default_rng(2)
    p = rng.dirichlet(np.ones(6), size=20)
    q = rng.dirichlet(np.ones(6), size=20)
    np.testing.assert_allclose(kl_divergence(p, p), 0.0, atol=1e-14)
    assert np.all(kl_divergence(p, q) > 0)


def test_kl_zero_in_p_contributes_nothing():
    # 0 log 0 = 0 and 0 log q = 0: KL([1, 0] || [.5, .5]) = log 2
    assert kl_divergence(np.array([1.0, 0.0]), np.array([0.5, 0.5])) == pytest.approx(math.log(2.0), abs=1e-15)
    # a zero in p where q is also zero: no NaN
    got = kl_divergence(np.array([1.0, 0.0]), np.array([1.0, 0.0]))
    assert got == 0.0


def test_kl_with_zeros_in_q_is_finite_with_the_log_floor():
    p = np.array([0.5, 0.5])
    q = np.array([1.0, 0.0])
    got = kl_divergence(p, q)
    assert np.isfinite(got)
    # .5 log(.5/1) + .5 log(.5/floor)
    assert got == pytest.approx(0.5 * math.log(0.5) + 0.5 * (math.log(0.5) - math.log(LOG_FLOOR)), rel=1e-14)


def test_kl_broadcasts_over_batch_and_axis():
    rng = np.random.default_rng(3)
    p = rng.dirichlet(np.ones(4), size=5)  # [5, 4]
    q = rng.dirichlet(np.ones(4))  # [4]
    got = kl_divergence(p, q)
    want = [sum(pi[j] * math.log(pi[j] / q[j]) for j in range(4)) for pi in p]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_allclose(kl_divergence(p.T, q[:, None], axis=0), want, rtol=1e-12)


# --------------------------------------------------------------------------------------------- Dirichlet mean


def test_dirichlet_mean_normalises_columns():
    counts = np.array([[1.0, 0.0, 2.0], [3.0, 5.0, 2.0]])
    got = dirichlet_mean(counts)
    np.testing.assert_allclose(got, [[0.25, 0.0, 0.5], [0.75, 1.0, 0.5]], atol=1e-15)
    np.testing.assert_allclose(got.sum(axis=0), 1.0)


def test_dirichlet_mean_other_axis_and_3d():
    rng = np.random.default_rng(4)
    b = rng.random((3, 3, 2)) + 0.1
    got = dirichlet_mean(b)  # axis 0: B[:, s, u] sums to 1
    for s in range(3):
        for u in range(2):
            np.testing.assert_allclose(got[:, s, u], b[:, s, u] / b[:, s, u].sum(), rtol=1e-14)
    rows = dirichlet_mean(b[:, :, 0], axis=1)
    np.testing.assert_allclose(rows.sum(axis=1), 1.0)
    np.testing.assert_allclose(rows[1], b[1, :, 0] / b[1, :, 0].sum(), rtol=1e-14)


def test_dirichlet_mean_accepts_integer_counts():
    got = dirichlet_mean(np.array([[1, 1], [3, 0]]))
    assert got.dtype == float
    np.testing.assert_allclose(got, [[0.25, 1.0], [0.75, 0.0]])


# --------------------------------------------------------------------------------------------- onehot


def test_onehot_scalar_and_array():
    np.testing.assert_array_equal(onehot(2, 4), [0.0, 0.0, 1.0, 0.0])
    got = onehot(np.array([[0, 3], [1, 1]]), 4)
    assert got.shape == (2, 2, 4)
    assert got.dtype == float
    np.testing.assert_array_equal(got[0, 1], [0, 0, 0, 1])
    np.testing.assert_array_equal(got[1, 0], [0, 1, 0, 0])
    np.testing.assert_array_equal(got.sum(axis=-1), 1.0)
