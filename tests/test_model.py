"""dpefe.model: GenerativeModel construction, defaults, Dirichlet means, and refusal of every bad input."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe.errors import InputError, ModelError
from dpefe.model import GenerativeModel, check_counts, check_distribution, check_model_shapes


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
    np.testing.assert_array_equal(m.C, C)
    np.testing.assert_array_equal(m.D, D)
    np.testing.assert_array_equal(m.E, E)
    assert (m.num_obs, m.num_states, m.num_actions) == (3, 4, 2)
    assert m.a is None and m.b is None


def test_create_defaults_are_uniform():
    A, B, *_ = random_model(O=3, S=5, U=4)
    m = GenerativeModel.create(A, B)
    np.testing.assert_allclose(m.C, np.full(3, 1 / 3))
    np.testing.assert_allclose(m.D, np.full(5, 1 / 5))
    np.testing.assert_allclose(m.E, np.full(4, 1 / 4))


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


def test_from_counts_means():
    rng = np.random.default_rng(5)
    a = rng.random((3, 4)) + 0.1
    b = rng.random((4, 4, 2)) + 0.1
    m = GenerativeModel.from_counts(a, b)
    for s in range(4):
        np.testing.assert_allclose(m.A[:, s], a[:, s] / a[:, s].sum(), rtol=1e-14)
        for u in range(2):
            np.testing.assert_allclose(m.B[:, s, u], b[:, s, u] / b[:, s, u].sum(), rtol=1e-14)
    np.testing.assert_array_equal(m.a, a)
    np.testing.assert_array_equal(m.b, b)
    np.testing.assert_allclose(m.C, np.full(3, 1 / 3))


def test_from_counts_batched_means():
    rng = np.random.default_rng(6)
    a = rng.random((2, 3, 4)) + 0.1
    b = rng.random((2, 4, 4, 3)) + 0.1
    m = GenerativeModel.from_counts(a, b)
    np.testing.assert_allclose(m.A[1], a[1] / a[1].sum(axis=0), rtol=1e-14)
    np.testing.assert_allclose(m.B[0, :, 2, 1], b[0, :, 2, 1] / b[0, :, 2, 1].sum(), rtol=1e-14)


def test_create_with_counts_of_the_right_shape():
    A, B, *_ = random_model()
    m = GenerativeModel.create(A, B, a=np.ones((3, 4)), b=np.ones((4, 4, 2)))
    assert m.a.shape == (3, 4) and m.b.shape == (4, 4, 2)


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


def test_create_refuses_counts_of_the_wrong_shape():
    A, B, *_ = random_model(O=3, S=4, U=2)
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(A, B, a=np.ones((4, 4)))
    assert info.value.field == "a"
    _check_message(info.value, "a")
    with pytest.raises(ModelError) as info:
        GenerativeModel.create(A, B, b=np.ones((4, 4, 3)))
    assert info.value.field == "b"
    _check_message(info.value, "b")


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
    good = {"a": np.ones((2, 2)), "b": np.ones((2, 2, 1))}
    good[which] = counts
    with pytest.raises(ModelError) as info:
        GenerativeModel.from_counts(**good)
    assert info.value.field == which
    assert needle in str(info.value)
    _check_message(info.value, which)


def test_model_is_frozen():
    A, B, *_ = random_model()
    m = GenerativeModel.create(A, B)
    with pytest.raises(AttributeError):
        m.A = A  # type: ignore[misc]


# --------------------------------------------------------------------------------------------- helpers


def test_check_distribution_axis_counts_among_trailing_axes():
    x = np.array([[[0.5, 0.5], [0.5, 0.5]]])  # [1, 2, 2], batch of one; columns and rows both sum to 1
    check_distribution("X", x, axis=0, ndim=2)
    y = np.array([[[0.2, 0.9], [0.8, 0.1]]])  # columns sum to 1, rows do not
    check_distribution("Y", y, axis=0, ndim=2)
    with pytest.raises(ModelError) as info:
        check_distribution("Y", y, axis=1, ndim=2)
    assert info.value.field == "Y"


def test_check_counts_and_shapes():
    with pytest.raises(ModelError):
        check_counts("b", np.ones(3), ndim=3)
    O, S, U = check_model_shapes(np.ones((3, 4)), np.ones((4, 4, 5)), np.ones(3))
    assert (O, S, U) == (3, 4, 5)
