"""The one model type: GenerativeModel construction from every representation (dense, sparse, fully observed,
Dirichlet states dense and sparse), defaults, means, and refusal of every bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import Dirichlet, FullyObserved, GenerativeModel, InputError, ModelError
from dpefe._src import checks
from dpefe._src.tables import ColumnTable


def random_model(seed=0, O=3, S=4, U=2):
    rng = np.random.default_rng(seed)
    A = rng.dirichlet(np.ones(O), size=S).T  # [O, S], columns sum to 1
    B = np.moveaxis(rng.dirichlet(np.ones(S), size=(S, U)), -1, 0)  # [S', S, U]
    C = rng.dirichlet(np.ones(O))
    D = rng.dirichlet(np.ones(S))
    E = rng.dirichlet(np.ones(U))
    return A, B, C, D, E


# --------------------------------------------------------------------------------------------- valid input


def test_create_keeps_arrays_and_sizes():
    A, B, C, D, E = random_model()
    m = GenerativeModel.create(A, B, C, D, E)
    np.testing.assert_array_equal(m.A, A)
    np.testing.assert_array_equal(m.B, B)
    np.testing.assert_allclose(m.C, C, rtol=1e-12)
    np.testing.assert_allclose(m.log_C, np.log(C), rtol=1e-12)
    np.testing.assert_array_equal(m.D, D)
    np.testing.assert_array_equal(m.E, E)
    assert (m.num_obs, m.num_states, m.num_actions) == (3, 4, 2)
    assert m.batch_shape == () and m.batch_size is None


def test_create_defaults_are_uniform_and_no_preference():
    A, B, *_ = random_model(O=3, S=5, U=4)
    m = GenerativeModel.create(A, B)
    assert m.log_C is None and m.C is None
    np.testing.assert_allclose(m.D, np.full(5, 1 / 5))
    np.testing.assert_allclose(m.E, np.full(4, 1 / 4))


def test_log_preferences_may_be_unnormalised():
    A, B, *_ = random_model()
    m = GenerativeModel.create(A, B, log_C=[1.0, 0.0, -2.0])
    np.testing.assert_array_equal(m.log_C, [1.0, 0.0, -2.0])
    np.testing.assert_allclose(m.C, np.exp([1.0, 0.0, -2.0]) / np.exp([1.0, 0.0, -2.0]).sum())


def test_create_accepts_lists_and_converts_to_float():
    m = GenerativeModel.create([[1, 0], [0, 1]], np.stack([np.eye(2, dtype=int)] * 3, axis=-1))
    assert m.A.dtype == float and m.B.dtype == float
    assert m.B.shape == (2, 2, 3)


def test_create_accepts_batch_axes():
    A, B, *_ = random_model()
    m = GenerativeModel.create(np.stack([A, A]), np.stack([B, B]))
    assert m.A.shape == (2, 3, 4) and m.B.shape == (2, 4, 4, 2)
    assert (m.num_obs, m.num_states, m.num_actions) == (3, 4, 2)


def test_create_tolerates_rounding_in_sums():
    A, B, *_ = random_model()
    A = A.copy()
    A[0, 0] += 1e-9
    GenerativeModel.create(A, B)  # within SUM_TOLERANCE


def test_dirichlet_means_dense_and_sparse():
    rng = np.random.default_rng(5)
    a = rng.random((3, 4)) + 0.1
    b = rng.random((4, 4, 2)) * (rng.random((4, 4, 2)) < 0.4) + 0.1
    dense_a, dense_b = Dirichlet.from_counts(a, ndim=2), Dirichlet.from_counts(b, ndim=3)
    sparse_b = Dirichlet.from_counts(b, ndim=3, sparse=True)
    m = GenerativeModel.create(dense_a, sparse_b)
    assert m.A is dense_a and m.B is sparse_b and sparse_b.sparse and not dense_b.sparse
    for s in range(4):
        np.testing.assert_allclose(dense_a.mean()[:, s], a[:, s] / a[:, s].sum(), rtol=1e-14)
        for u in range(2):
            want = b[:, s, u] / b[:, s, u].sum()
            np.testing.assert_allclose(dense_b.mean()[:, s, u], want, rtol=1e-14)
            np.testing.assert_allclose(sparse_b.mean()[:, s, u], want, rtol=1e-13)
    np.testing.assert_allclose(sparse_b.dense_counts(), b, rtol=1e-14)
    np.testing.assert_allclose(m.dense_B(), b / b.sum(axis=0), rtol=1e-13)


def test_dirichlet_flat_prior_is_a_table_without_slots():
    d = Dirichlet.flat((5, 5, 3), 1e-8, runs=4)
    assert d.sparse and d.table.runs == 4 and d.table.nnz == 0 and d.batch_shape == (4,)
    np.testing.assert_allclose(d.mean(), np.full((4, 5, 5, 3), 0.2))
    dense = Dirichlet.flat((5, 5, 3), 1e-8, sparse=False)
    assert dense.batch_shape == () and np.all(dense.counts == 1e-8)


def test_dirichlet_batched_dense_means():
    rng = np.random.default_rng(6)
    b = rng.random((2, 4, 4, 3)) + 0.1
    d = Dirichlet.from_counts(b, ndim=3)
    assert d.batch_shape == (2,)
    np.testing.assert_allclose(d.mean()[0, :, 2, 1], b[0, :, 2, 1] / b[0, :, 2, 1].sum(), rtol=1e-14)
    assert GenerativeModel.create(FullyObserved(4), d).batch_size == 2


def test_sparse_slices_become_a_table_with_the_same_matrix():
    A, B, *_ = random_model(S=6, U=3)
    B = np.where(B > 0.2, B, 0.0)
    B[0] += 1 - B.sum(axis=0)
    m = GenerativeModel.create(sp.csr_array(A), [sp.csr_array(B[:, :, u]) for u in range(3)])
    assert isinstance(m.B, ColumnTable) and m.B.nnz == np.count_nonzero(B)
    np.testing.assert_allclose(m.dense_B(), B, rtol=1e-15)


def test_fully_observed_needs_the_states_of_B():
    _, B, *_ = random_model(S=4)
    m = GenerativeModel.create(FullyObserved(4), B)
    assert m.num_obs == 4 and isinstance(m.A, FullyObserved)
    np.testing.assert_array_equal(m.dense_A(), np.eye(4))
    with pytest.raises(ModelError, match="^B: has 4 states but A has 3"):
        GenerativeModel.create(FullyObserved(3), B)


# --------------------------------------------------------------------------------------------- bad input


def _nan(x):
    x = np.array(x, dtype=float)
    x.flat[0] = np.nan
    return x


def _inf(x):
    x = np.array(x, dtype=float)
    x.flat[0] = np.inf
    return x


def _unnormalised(x):
    return np.array(x, dtype=float) * 1.1


BAD_CASES = []
for _name in "ABCDE":
    for _how, _fn in (("nan", _nan), ("inf", _inf), ("unnormalised", _unnormalised)):
        BAD_CASES.append(pytest.param(_name, _name, _fn, id=f"{_name}-{_how}"))


@pytest.mark.parametrize(("field", "which", "corrupt"), BAD_CASES)
def test_create_refuses_non_distributions(field, which, corrupt):
    arrays = dict(zip("ABCDE", random_model(), strict=True))
    arrays[which] = corrupt(arrays[which])
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(**arrays)
    assert info.value.field == field
    _check_message(info.value, field)


def _check_message(err, field):
    assert isinstance(err, ValueError) and isinstance(err, InputError)
    text = str(err)
    assert "\n" not in text
    assert text.startswith(f"{field}:")
    assert err.problem and err.problem in text


@pytest.mark.parametrize("which", list("ABCDE"))
def test_create_refuses_negative_entries_even_when_sums_are_one(which):
    arrays = dict(zip("ABCDE", random_model(), strict=True))
    x = np.array(arrays[which], dtype=float)
    # move mass so that the first slice along axis 0 still sums to 1 but has a negative entry
    idx0 = (0,) + (0,) * (x.ndim - 1)
    idx1 = (1,) + (0,) * (x.ndim - 1)
    delta = x[idx0] + 0.25
    x[idx0] -= delta
    x[idx1] += delta
    assert x[idx0] < 0
    np.testing.assert_allclose(x.sum(axis=0), np.array(arrays[which]).sum(axis=0))
    arrays[which] = x
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(**arrays)
    assert info.value.field == which
    assert "negative" in str(info.value)
    _check_message(info.value, which)


@pytest.mark.parametrize(
    ("which", "shape"),
    [
        ("A", (3,)),  # too few axes
        ("B", (4, 4)),  # missing action axis
        ("C", ()),  # scalar
        ("D", ()),
        ("E", ()),
    ],
)
def test_create_refuses_too_few_axes(which, shape):
    arrays = dict(zip("ABCDE", random_model(), strict=True))
    arrays[which] = np.ones(shape) / (shape[0] if shape else 1)
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(**arrays)
    assert info.value.field == which
    _check_message(info.value, which)


def test_create_refuses_non_square_B():
    A, B, C, D, E = random_model(S=4)
    B_bad = np.full((4, 3, 2), 0.25)  # [S', S, U] with S' != S
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(A, B_bad, C, D, E)
    assert info.value.field == "B"
    _check_message(info.value, "B")


@pytest.mark.parametrize(
    ("which", "size"),
    [
        ("B", 5),  # S of B differs from S of A
        ("C", 4),  # O of C differs from O of A
        ("D", 3),  # S of D differs from S of A
        ("E", 3),  # U of E differs from U of B
    ],
)
def test_create_refuses_mismatched_sizes(which, size):
    A, B, C, D, E = random_model(O=3, S=4, U=2)
    arrays = {"A": A, "B": B, "C": C, "D": D, "E": E}
    if which == "B":
        arrays["B"] = np.full((size, size, 2), 1.0 / size)
    else:
        arrays[which] = np.full(size, 1.0 / size)
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(**arrays)
    assert info.value.field == which
    _check_message(info.value, which)


def test_create_refuses_dirichlet_states_of_the_wrong_shape():
    A, B, *_ = random_model(O=3, S=4, U=2)
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(Dirichlet.from_counts(np.ones((3, 5)), ndim=2), B)
    assert info.value.field == "B"  # B's states differ from A's
    _check_message(info.value, "B")
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(A, Dirichlet.from_counts(np.ones((4, 3, 2)), ndim=3))
    assert info.value.field == "B"
    _check_message(info.value, "B")


def test_create_refuses_mismatched_batch_sizes():
    A, B, *_ = random_model()
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(np.stack([A, A]), np.stack([B, B, B]))
    assert info.value.field == "batch"
    _check_message(info.value, "batch")


def test_create_names_B_given_as_pymdp_stores_it():
    A, B, *_ = random_model(O=3, S=4, U=2)
    with pytest.raises(ModelError, match=r"^B: .*\[U, S, S\]"):
        GenerativeModel.create(A, np.moveaxis(B, -1, 0))


@pytest.mark.parametrize(
    "bad",
    [np.ones((2, 2)) * (1 + 0j), [[0.5, 0.5], [0.5, 0.5j]]],
    ids=["complex-array", "complex-list"],
)
def test_create_refuses_complex_arrays(bad):
    with pytest.raises(ModelError, match="complex"):
        GenerativeModel.create(bad, np.ones((2, 2, 1)) / 2)


def test_create_refuses_a_list_of_one_likelihood():
    with pytest.raises(ModelError, match="pymdp"):
        GenerativeModel.create([np.eye(2)], np.ones((2, 2, 1)) / 2)


def test_create_refuses_non_numbers():
    with pytest.raises(ModelError) as info:
        GenerativeModel.create([["x", "y"], ["z", "w"]], np.ones((2, 2, 1)) / 2)
    assert info.value.field == "A"
    _check_message(info.value, "A")
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(np.eye(2), [[[1.0], [0.0]], [[0.0]]])  # ragged
    assert info.value.field == "B"
    _check_message(info.value, "B")


@pytest.mark.parametrize(
    ("which", "counts", "needle"),
    [
        ("a", np.array([[1.0, 0.0], [1.0, 0.0]]), "positive"),  # a column with total 0
        ("a", np.array([[1.0, -1.0], [1.0, 2.0]]), "negative"),
        ("a", np.array([[1.0, np.nan], [1.0, 2.0]]), "NaN"),
        ("b", np.zeros((2, 2, 1)), "positive"),
        ("b", np.full((2, 2, 1), np.inf), "inf"),
    ],
)
def test_from_counts_refuses_bad_counts(which, counts, needle):
    with pytest.raises(ModelError) as info:
        Dirichlet.from_counts(counts, ndim=counts.ndim, field=which)
    assert info.value.field == which
    assert needle in str(info.value)
    _check_message(info.value, which)


def test_model_is_frozen():
    A, B, *_ = random_model()
    m = GenerativeModel.create(A, B)
    with pytest.raises(AttributeError):
        m.A = A  # type: ignore[misc]


# --------------------------------------------------------------------------------------------- checks


def test_distribution_check_uses_the_first_of_the_trailing_axes():
    x = np.full((5, 2, 3), 0.5)  # batch 5, columns of 2 entries
    checks.distribution("X", x, ndim=2)
    y = np.full((2, 3), 1 / 3)
    with pytest.raises(ModelError, match="columns must sum to 1"):
        checks.distribution("Y", y, ndim=2)


def test_counts_check_needs_enough_axes():
    with pytest.raises(ModelError, match="3 axes"):
        checks.counts("b", np.ones(3), ndim=3)
