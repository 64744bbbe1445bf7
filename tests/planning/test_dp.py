"""DPEFE (dp_efe) against a loop transcription of the recursion (eqs. 27-32), hand values, sparse and batched forms,
errors.

The reference :func:`loop_dp_efe` is written from the equations alone (docs/equations.md), with scalar Python
loops::

    risk[u, s]   = KL(A @ B[:, s, u] || C)                    (log C floored at 1e-16)
    amb[u, s]    = sum_s' B[s', s, u] H(A[:, s'])
    G[T-1, u, s] = risk[u, s] + amb[u, s]
    Q_k(u | s)   = softmax_u(-gamma G[k, :, s])
    G[k, u, s]   = risk[u, s] + amb[u, s] + sum_s' B[s', s, u] sum_u' Q_{k+1}(u' | s') G[k+1, u', s']
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import shortest_path

from dpefe import ConfigError, InputError, ModelError, dp_efe, efe_at_belief, one_step_efe, paper_task
from dpefe._src.efe import column_efe
from dpefe._src.maths import LOG_FLOOR, log_stable
from dpefe._src.planning import dp

FLOOR = 1e-16  # logs are floored at this value, never log(0)
LF = -math.log(FLOOR)  # the risk of an outcome that C gives probability 0


@pytest.fixture(autouse=True)
def structure_on_small_models(monkeypatch):
    """The background-plus-sparse operator is only chosen from SPARSE_MIN_STATES states up; these tests use small
    models, so lower the bar to exercise it (exploit_structure=False still multiplies densely)."""
    monkeypatch.setattr(dp, "SPARSE_MIN_STATES", 1)


def test_the_default_bar_picks_the_structured_operator_on_a_learned_31x31_model(monkeypatch):
    monkeypatch.undo()
    task = paper_task("maze-31x31")
    S = task.num_states
    assert S >= dp.SPARSE_MIN_STATES
    B = (3 * task.transition_matrix() + 1 / S) / 4
    B = B / B.sum(axis=0)
    C = np.full(S, 1e-3)
    C[task.goal] = 1.0
    C /= C.sum()
    assert dp._residual_share(B[None])[0] <= dp.SPARSE_SHARE
    np.testing.assert_allclose(
        dp_efe(np.eye(S), B, C, 20), dp_efe(np.eye(S), B, C, 20, exploit_structure=False), rtol=1e-12, atol=1e-9
    )


def test_floor_is_the_documented_one():
    assert LOG_FLOOR == FLOOR


# --------------------------------------------------------------------------------------------- reference


def loop_dp_efe(A, B, C, T, gamma, ambiguity=True, extra=None):
    """The recursion of eq. 32 with scalar loops over k, u, s, s', u' (and o): no vectorisation, no shortcuts.
    ``extra[u][s]``, if given, is added to the immediate term of each column (the novelty tests' term)."""
    O, S = len(A), len(A[0])
    U = len(B[0][0])
    log_c = [math.log(max(float(C[o]), FLOOR)) for o in range(O)]
    H = []
    for sn in range(S):
        h = 0.0
        for o in range(O):
            p = float(A[o][sn])
            if p > 0:
                h -= p * math.log(p)
        H.append(h)
    immediate = [[0.0] * S for _ in range(U)]
    for u in range(U):
        for s in range(S):
            risk = 0.0
            for o in range(O):
                qo = 0.0
                for sn in range(S):
                    qo += float(A[o][sn]) * float(B[sn][s][u])
                if qo > 0:
                    risk += qo * (math.log(qo) - log_c[o])
            amb = 0.0
            if ambiguity:
                for sn in range(S):
                    amb += float(B[sn][s][u]) * H[sn]
            immediate[u][s] = risk + amb + (0.0 if extra is None else extra[u][s])
    G = [[[0.0] * S for _ in range(U)] for _ in range(T)]
    for u in range(U):
        for s in range(S):
            G[T - 1][u][s] = immediate[u][s]
    for k in range(T - 2, -1, -1):
        value = []
        for sn in range(S):
            best = max(-gamma * G[k + 1][v][sn] for v in range(U))
            w = [math.exp(-gamma * G[k + 1][v][sn] - best) for v in range(U)]
            z = sum(w)
            value.append(sum(w[v] / z * G[k + 1][v][sn] for v in range(U)))
        for u in range(U):
            for s in range(S):
                future = 0.0
                for sn in range(S):
                    future += float(B[sn][s][u]) * value[sn]
                G[k][u][s] = immediate[u][s] + future
    return np.array(G)


def random_pomdp(seed, O, S, U, *, zeros_in_c=0, sparse_b=False):
    rng = np.random.default_rng(seed)
    A = rng.random((O, S)) ** 2
    A[rng.random((O, S)) < 0.25] = 0.0
    A[rng.integers(O, size=S), np.arange(S)] += 0.3  # no empty column
    A /= A.sum(axis=0, keepdims=True)
    B = rng.random((S, S, U)) ** 2
    if sparse_b:
        B[rng.random((S, S, U)) < 0.6] = 0.0
    B[rng.integers(S, size=(S, U)), np.arange(S)[:, None], np.arange(U)[None, :]] += 0.2
    B /= B.sum(axis=0, keepdims=True)
    C = rng.random(O) + 0.05
    if zeros_in_c:
        C[rng.choice(O, size=zeros_in_c, replace=False)] = 0.0
    C /= C.sum()
    return A, B, C


MODELS = {
    "O3-S4-U2": dict(seed=0, O=3, S=4, U=2),
    "O5-S3-U3-zeroC": dict(seed=1, O=5, S=3, U=3, zeros_in_c=2),
    "O4-S4-U3-sparseB": dict(seed=2, O=4, S=4, U=3, sparse_b=True),
    "O2-S5-U2-zeroC": dict(seed=3, O=2, S=5, U=2, zeros_in_c=1),
}


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("gamma", [0.0, 1.0, 5.0, 1e4])
@pytest.mark.parametrize("ambiguity", [True, False])
def test_dp_efe_equals_loop_transcription(model, gamma, ambiguity):
    A, B, C = random_pomdp(**MODELS[model])
    assert not (A.shape[0] == A.shape[1] and np.allclose(A, np.eye(A.shape[0])))
    for T in range(1, 7):
        got = dp_efe(A, B, C, T, gamma=gamma, ambiguity=ambiguity)
        assert got.shape == (T, B.shape[-1], A.shape[1])
        want = loop_dp_efe(A, B, C, T, gamma, ambiguity)
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-10)
        assert np.all(np.isfinite(got))


def test_ambiguity_term_is_the_expected_entropy_of_A():
    A, B, C = random_pomdp(**MODELS["O3-S4-U2"])
    with_amb = dp_efe(A, B, C, 1)
    without = dp_efe(A, B, C, 1, ambiguity=False)
    H = -np.sum(np.where(A > 0, A * np.log(np.where(A > 0, A, 1.0)), 0.0), axis=0)
    for u in range(B.shape[-1]):
        for s in range(B.shape[1]):
            assert with_amb[0, u, s] - without[0, u, s] == pytest.approx(B[:, s, u] @ H, abs=1e-12)


def test_ambiguity_is_zero_with_identity_A():
    _, B, _ = random_pomdp(seed=4, O=4, S=4, U=3)
    C = np.random.default_rng(4).dirichlet(np.ones(4))
    np.testing.assert_allclose(dp_efe(np.eye(4), B, C, 5), dp_efe(np.eye(4), B, C, 5, ambiguity=False), atol=1e-12)


def test_shorter_horizon_is_the_tail_of_a_longer_one():
    """The last T decisions of a long plan are a horizon-T plan: G_Tmax[Tmax - T:] == G_T."""
    A, B, C = random_pomdp(**MODELS["O5-S3-U3-zeroC"])
    long = dp_efe(A, B, C, 9, gamma=2.0)
    for T in (1, 2, 5):
        np.testing.assert_allclose(long[9 - T :], dp_efe(A, B, C, T, gamma=2.0), rtol=1e-13, atol=1e-12)


# --------------------------------------------------------------------------------------------- learned-shape B


def learned_shape_pomdp(seed, O, S, U, *, batch=()):
    """A non-identity ``A [O, S]`` and a ``B`` shaped like one learned from a flat Dirichlet prior: the mean of
    ``1/S + counts`` with a few counted entries per column (every entry nonzero, the rest at the column minimum)."""
    rng = np.random.default_rng(seed)
    A = rng.random((O, S)) ** 2 + 0.02
    A /= A.sum(axis=0, keepdims=True)
    b = np.full((*batch, S, S, U), 1.0 / S)
    flat = b.reshape(-1, S, S, U)
    for n in range(flat.shape[0]):
        for s in range(S):
            for u in range(U):
                hits = rng.choice(S, size=1 + int(rng.random() < 0.3), replace=False)
                flat[n, hits, s, u] += rng.integers(1, 20, size=hits.size)
    B = b / b.sum(axis=-3, keepdims=True)
    C = rng.random((*batch, O)) + 0.05
    C /= C.sum(axis=-1, keepdims=True)
    return A, B, C


def residual_share(B):
    """Share of entries of ``B`` above their column's minimum: dp_efe's background-plus-sparse operator is meant
    for ``B`` where this is small (under 20% when these tests were written), like a flat prior plus a few counts."""
    return np.count_nonzero(B - B.min(axis=-3, keepdims=True)) / B.size


def test_learned_shape_model_is_dense_with_a_sparse_residual():
    _, B, _ = learned_shape_pomdp(80, O=5, S=12, U=3)
    assert np.all(B > 0)
    assert residual_share(B) < 0.15
    _, B_dense, _ = random_pomdp(**MODELS["O3-S4-U2"])
    assert residual_share(B_dense) > 0.5


@pytest.mark.parametrize("gamma", [0.0, 1.0, 5.0])
@pytest.mark.parametrize("ambiguity", [True, False])
def test_learned_shape_B_equals_loop_and_dense_multiplication(gamma, ambiguity):
    A, B, C = learned_shape_pomdp(81, O=5, S=12, U=3)
    for T in (1, 2, 4, 6):
        fast = dp_efe(A, B, C, T, gamma=gamma, ambiguity=ambiguity)
        dense = dp_efe(A, B, C, T, gamma=gamma, ambiguity=ambiguity, exploit_structure=False)
        np.testing.assert_allclose(fast, dense, rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(fast, loop_dp_efe(A, B, C, T, gamma, ambiguity), rtol=1e-11, atol=1e-10)


def test_learned_shape_batched_B_and_C_equal_per_row_calls():
    N, T = 3, 5
    A, B, C = learned_shape_pomdp(82, O=4, S=10, U=2, batch=(N,))
    assert residual_share(B) < 0.15
    G = dp_efe(A, B, C, T, gamma=2.0)
    assert G.shape == (N, T, 2, 10)
    for n in range(N):
        np.testing.assert_allclose(G[n], loop_dp_efe(A, B[n], C[n], T, 2.0), rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(G[n], dp_efe(A, B[n], C[n], T, gamma=2.0, exploit_structure=False), rtol=1e-12)


LIKELIHOODS = ("dense", "sparse", "identity")


def likelihood(kind, S, rng):
    if kind == "dense":
        A = rng.random((S, S)) + 0.05
        return A / A.sum(axis=0, keepdims=True)
    if kind == "sparse":  # two nonzeros per column: a noisy observation of the state or of its neighbour
        return 0.8 * np.eye(S) + 0.2 * np.roll(np.eye(S), 1, axis=0)
    return np.eye(S)


@pytest.mark.parametrize("kind", LIKELIHOODS)
@pytest.mark.parametrize(
    ("batch_A", "batch_B", "batch_C"),
    [
        (False, False, False),
        (False, False, True),
        (False, True, False),
        (False, True, True),
        (True, False, False),
        (True, True, True),
        (True, False, True),
        (True, True, False),
    ],
)
@pytest.mark.parametrize("ambiguity", [True, False])
def test_learned_shape_every_batch_combination_equals_per_row_loops(kind, batch_A, batch_B, batch_C, ambiguity):
    N, S, U, T, gamma = 3, 12, 3, 4, 2.0
    rng = np.random.default_rng(90)
    _, B_rows, C_rows = learned_shape_pomdp(91, O=S, S=S, U=U, batch=(N,))
    A_rows = np.stack([likelihood(kind, S, rng) for _ in range(N)])
    A = A_rows if batch_A else A_rows[0]
    B = B_rows if batch_B else B_rows[0]
    C = C_rows if batch_C else C_rows[0]
    G = dp_efe(A, B, C, T, gamma=gamma, ambiguity=ambiguity)
    batched = batch_A or batch_B or batch_C
    assert G.shape == ((N,) if batched else ()) + (T, U, S)
    for n in range(N if batched else 1):
        row = tuple(x[n] if b else x[0] for x, b in ((A_rows, batch_A), (B_rows, batch_B), (C_rows, batch_C)))
        want = loop_dp_efe(*row, T, gamma, ambiguity)
        np.testing.assert_allclose(G[n] if batched else G, want, rtol=1e-11, atol=1e-10)
    dense = dp_efe(A, B, C, T, gamma=gamma, ambiguity=ambiguity, exploit_structure=False)
    np.testing.assert_allclose(G, dense, rtol=1e-12, atol=1e-11)


@pytest.mark.parametrize("exploit_structure", [True, False])
def test_batched_identity_A_alone_keeps_the_batch_axis(exploit_structure):
    N, S = 2, 4
    _, B, C = random_pomdp(seed=95, O=S, S=S, U=2)
    A = np.stack([np.eye(S)] * N)
    G = dp_efe(A, B, C, 3, ambiguity=False, exploit_structure=exploit_structure)
    assert G.shape == (N, 3, 2, S)  # G[n] must be row n, not decision n


# --------------------------------------------------------------------------------------------- batches


def test_batched_A_B_C_equal_per_row_calls():
    N = 3
    models = [random_pomdp(seed=10 + n, O=3, S=4, U=2, zeros_in_c=n % 2) for n in range(N)]
    A, B, C = (np.stack(x) for x in zip(*models, strict=True))
    G = dp_efe(A, B, C, 5, gamma=3.0)
    assert G.shape == (N, 5, 2, 4)
    for n in range(N):
        np.testing.assert_allclose(G[n], dp_efe(A[n], B[n], C[n], 5, gamma=3.0), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(G[n], loop_dp_efe(A[n], B[n], C[n], 5, 3.0), rtol=1e-11, atol=1e-10)


def test_shared_A_with_batched_B_equals_per_row_calls():
    N = 4
    A, _, C = random_pomdp(seed=20, O=3, S=4, U=3)
    B = np.stack([random_pomdp(seed=21 + n, O=3, S=4, U=3)[1] for n in range(N)])
    G = dp_efe(A, B, C, 4)
    assert G.shape == (N, 4, 3, 4)
    for n in range(N):
        np.testing.assert_allclose(G[n], dp_efe(A, B[n], C, 4), rtol=1e-13, atol=1e-12)


def test_batched_C_with_shared_A_and_B_equals_per_row_calls():
    N = 3
    A, B, _ = random_pomdp(seed=30, O=4, S=3, U=2)
    rng = np.random.default_rng(31)
    C = rng.dirichlet(np.ones(4), size=N)
    C[0, 1] = 0.0
    C[0] /= C[0].sum()
    for ambiguity in (True, False):
        G = dp_efe(A, B, C, 6, gamma=5.0, ambiguity=ambiguity)
        assert G.shape == (N, 6, 2, 3)
        for n in range(N):
            want = dp_efe(A, B, C[n], 6, gamma=5.0, ambiguity=ambiguity)
            np.testing.assert_allclose(G[n], want, rtol=1e-13, atol=1e-12)


def test_batched_identity_A_with_batched_B_and_C():
    N, S = 3, 5
    B = np.stack([random_pomdp(seed=40 + n, O=2, S=S, U=2)[1] for n in range(N)])
    C = np.random.default_rng(44).dirichlet(np.ones(S), size=N)
    A = np.broadcast_to(np.eye(S), (N, S, S))
    G = dp_efe(A, B, C, 3)
    for n in range(N):
        np.testing.assert_allclose(G[n], loop_dp_efe(np.eye(S), B[n], C[n], 3, 1.0), rtol=1e-11, atol=1e-10)


# --------------------------------------------------------------------------------------------- sparse


@pytest.mark.parametrize("fmt", ["csr_array", "csc_array", "csr_matrix", "dense_list", "tuple_csc"])
@pytest.mark.parametrize("ambiguity", [True, False])
def test_sparse_B_slices_equal_dense(fmt, ambiguity):
    A, B, C = random_pomdp(**MODELS["O4-S4-U3-sparseB"])
    U = B.shape[-1]
    make = {
        "csr_array": sp.csr_array,
        "csc_array": sp.csc_array,
        "csr_matrix": sp.csr_matrix,
        "dense_list": np.array,
        "tuple_csc": sp.csc_array,
    }[fmt]
    slices = [make(B[:, :, u]) for u in range(U)]
    if fmt == "tuple_csc":
        slices = tuple(slices)
    dense = dp_efe(A, B, C, 5, gamma=2.0, ambiguity=ambiguity)
    np.testing.assert_allclose(dp_efe(A, slices, C, 5, gamma=2.0, ambiguity=ambiguity), dense, rtol=1e-12, atol=1e-12)
    # and with a sparse A as well
    for A_sp in (sp.csr_array(A), sp.csc_matrix(A)):
        got = dp_efe(A_sp, slices, C, 5, gamma=2.0, ambiguity=ambiguity)
        np.testing.assert_allclose(got, dense, rtol=1e-12, atol=1e-12)


def test_sparse_A_with_dense_B_equals_dense():
    A, B, C = random_pomdp(**MODELS["O3-S4-U2"])
    np.testing.assert_allclose(dp_efe(sp.csr_array(A), B, C, 4), dp_efe(A, B, C, 4), rtol=1e-13, atol=1e-13)


def test_sparse_maze_model_equals_dense():
    task = paper_task("maze-11x11", stochastic=True)
    B = task.transition_matrix()
    A = task.likelihood()
    S = B.shape[0]
    C = np.zeros(S)
    C[task.goal] = 1.0
    dense = dp_efe(A, B, C, 6)
    slices = [sp.csr_array(B[:, :, u]) for u in range(B.shape[-1])]
    np.testing.assert_allclose(dp_efe(sp.csr_array(A), slices, C, 6), dense, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(dp_efe(A, slices, C, 6), dense, rtol=1e-12, atol=1e-9)


def test_learned_shape_maze_model_with_its_noisy_likelihood_equals_dense_multiplication():
    """The stochastic 11x11 maze: sparse true A, B the mean of 1/S + true B (dense, every entry nonzero)."""
    task = paper_task("maze-11x11", stochastic=True)
    A = task.likelihood()
    B = task.transition_matrix() + 1.0 / task.num_states
    B /= B.sum(axis=0, keepdims=True)
    C = np.zeros(task.num_states)
    C[task.goal] = 1.0
    fast = dp_efe(A, B, C, 10)
    dense = dp_efe(A, B, C, 10, exploit_structure=False)
    np.testing.assert_allclose(fast, dense, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(dp_efe(sp.csr_array(A), B, C, 10), dense, rtol=1e-11, atol=1e-9)


# --------------------------------------------------------------------------------------------- log_C


def test_log_C_equals_C():
    A, B, C = random_pomdp(**MODELS["O3-S4-U2"])
    assert np.all(C > 0)
    np.testing.assert_allclose(dp_efe(A, B, None, 4, log_C=np.log(C)), dp_efe(A, B, C, 4), rtol=1e-13, atol=1e-13)
    slices = [sp.csr_array(B[:, :, u]) for u in range(B.shape[-1])]
    np.testing.assert_allclose(dp_efe(A, slices, None, 4, log_C=np.log(C)), dp_efe(A, B, C, 4), rtol=1e-12)


def test_log_C_with_zeros_in_C_equals_the_floored_log():
    A, B, C = random_pomdp(**MODELS["O5-S3-U3-zeroC"])
    got = dp_efe(A, B, None, 3, log_C=np.log(np.maximum(C, FLOOR)))
    np.testing.assert_allclose(got, dp_efe(A, B, C, 3), rtol=1e-13)


def test_constant_added_to_log_C_shifts_each_decision_by_its_remaining_steps():
    """risk uses -sum_o qo log C and sum_o qo = 1: log C + c lowers each outcome's risk by c, so G[k] by (T - k) c."""
    A, B, C = random_pomdp(**MODELS["O3-S4-U2"])
    T, c = 5, 2.5
    base = dp_efe(A, B, None, T, log_C=np.log(C))
    shifted = dp_efe(A, B, None, T, log_C=np.log(C) + c)
    for k in range(T):
        np.testing.assert_allclose(shifted[k] - base[k], -(T - k) * c, atol=1e-11)


def test_unnormalised_log_preferences_like_pymdp():
    A, B, _ = random_pomdp(**MODELS["O2-S5-U2-zeroC"])
    log_c = np.array([0.0, 3.0])  # not a log-distribution
    want = loop_dp_efe(A, B, np.exp(log_c), 3, 1.0)  # log(max(exp(c), floor)) = c here
    np.testing.assert_allclose(dp_efe(A, B, None, 3, log_C=log_c), want, rtol=1e-11, atol=1e-10)


# --------------------------------------------------------------------------------------------- hand values


def two_state_chain():
    """States {0, 1}, A = I, u = 0 stays, u = 1 switches (deterministic)."""
    B = np.zeros((2, 2, 2))
    B[:, :, 0] = np.eye(2)
    B[:, :, 1] = [[0.0, 1.0], [1.0, 0.0]]
    return np.eye(2), B


@pytest.mark.parametrize("gamma", [0.0, 1.0, 5.0])
def test_two_state_chain_one_hot_C_by_hand(gamma):
    # C = [0, 1]: log C = [log 1e-16, 0] = [-LF, 0]; A = I, so ambiguity = 0 and risk = LF if the next state is 0,
    # else 0.
    # T = 1: G[0] = [[LF, 0], [0, LF]]  (rows u = stay, switch; columns s = 0, 1):
    #        from 0 stay -> 0 (LF), switch -> 1 (0); from 1 stay -> 1 (0), switch -> 0 (LF).
    # T = 2: G[1] is the T = 1 table. At s' = 0, Q_1 = softmax(-gamma [LF, 0]); at s' = 1, softmax(-gamma [0, LF]).
    #        Either way V(s') = LF e^{-gamma LF} / (1 + e^{-gamma LF}) = LF / (1 + e^{gamma LF}) =: eps
    #        (eps = LF / 2 at gamma = 0). Each action leads to one state, so G[0] = G[1] + eps.
    # T = 3, ...: Q is unchanged by the constant, V grows by eps per step: G[k] = G[T-1] + (T-1-k) eps.
    A, B = two_state_chain()
    C = np.array([0.0, 1.0])
    table = np.array([[LF, 0.0], [0.0, LF]])
    eps = LF / (1.0 + math.exp(gamma * LF))
    np.testing.assert_allclose(dp_efe(A, B, C, 1, gamma=gamma)[0], table, rtol=1e-14, atol=1e-14)
    G2 = dp_efe(A, B, C, 2, gamma=gamma)
    np.testing.assert_allclose(G2[1], table, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(G2[0], table + eps, rtol=1e-13, atol=1e-13)
    G6 = dp_efe(A, B, C, 6, gamma=gamma)
    for k in range(6):
        np.testing.assert_allclose(G6[k], table + (5 - k) * eps, rtol=1e-12, atol=1e-12)
    for k in range(5):
        np.testing.assert_allclose(G6[k] - G6[k + 1], eps, rtol=1e-9, atol=1e-12)


def test_two_state_chain_soft_C_by_hand():
    # C = [1/4, 3/4]: risk of ending in 0 is -log(1/4) = log 4, of ending in 1 is log(4/3).
    # T = 1: G[0] = [[log 4, log 4/3], [log 4/3, log 4]].
    # T = 2, gamma = 1: at either s', Q_1 = softmax(-[log 4, log 4/3]) = [1/4, 3/4] (the weights already sum
    #        to 1), so V = 1/4 log 4 + 3/4 log 4/3 = H(C). G[0] = G[1] + H(C).
    A, B = two_state_chain()
    C = np.array([0.25, 0.75])
    table = np.array([[math.log(4), math.log(4 / 3)], [math.log(4 / 3), math.log(4)]])
    h_c = 0.25 * math.log(4) + 0.75 * math.log(4 / 3)
    G = dp_efe(A, B, C, 2, gamma=1.0)
    np.testing.assert_allclose(G[1], table, rtol=1e-14)
    np.testing.assert_allclose(G[0], table + h_c, rtol=1e-14)


def corridor(L):
    """States 0..L-1 in a row, A = I, actions left, stay, right; a move off the end stays put."""
    B = np.zeros((L, L, 3))
    for s in range(L):
        B[max(s - 1, 0), s, 0] = 1.0
        B[s, s, 1] = 1.0
        B[min(s + 1, L - 1), s, 2] = 1.0
    return np.eye(L), B


@pytest.mark.parametrize("exploit_structure", [True, False])
@pytest.mark.parametrize("gamma", [1.0, 5.0])
def test_time_indexing_in_a_corridor(gamma, exploit_structure):
    """G[0] is the first decision: it looks T outcomes ahead; G[k] looks T - k ahead, G[T-1] one.

    Goal at the right end, C one-hot there. From a state at distance d with r outcomes still to come, the best
    cost is 0 at the goal, (d - 1) LF if d <= r (non-goal outcomes until the goal is reached, then stay) and
    r LF if the goal is out of reach. Action u from s leads to n(u, s), so G[k, u, s] = LF [n != goal] +
    best(dist(n), T - k - 1), up to the soft-min weights e^{-gamma LF} ~ 1e-16.
    """
    L, T = 9, 5
    A, B = corridor(L)
    goal = L - 1
    C = np.zeros(L)
    C[goal] = 1.0
    G = dp_efe(A, B, C, T, gamma=gamma, exploit_structure=exploit_structure)

    def best(d, r):
        if d == 0:
            return 0.0
        return (d - 1) * LF if d <= r else r * LF

    for k in range(T):
        remaining = T - k
        for s in range(L):
            d = goal - s
            for u in range(3):
                n = int(np.argmax(B[:, s, u]))
                want = LF * (n != goal) + best(goal - n, remaining - 1)
                assert G[k, u, s] == pytest.approx(want, abs=1e-9), (k, u, s)
            if 0 < d <= remaining:  # goal within reach: moving right is strictly best
                assert G[k, 2, s] < min(G[k, 0, s], G[k, 1, s]) - LF / 2
            elif d > remaining:  # out of reach: indifferent
                np.testing.assert_allclose(G[k, :, s], G[k, 0, s], atol=1e-9)
    # the number of states that see the goal shrinks from T at G[0] to 1 at G[T-1]
    decisive = [sum(G[k, 2, s] < G[k, 1, s] - 1.0 for s in range(goal)) for k in range(T)]
    assert decisive == [T - k for k in range(T)]


def test_last_decision_is_one_step_efe():
    for model in MODELS:
        A, B, C = random_pomdp(**MODELS[model])
        for ambiguity in (True, False):
            G = dp_efe(A, B, C, 4, gamma=1.0, ambiguity=ambiguity)
            one = column_efe(A, B, log_stable(C), ambiguity=ambiguity)
            np.testing.assert_allclose(G[3], one, rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(dp_efe(A, B, C, 1, ambiguity=ambiguity)[0], one, rtol=1e-13, atol=1e-13)
            assert not np.allclose(G[0], one)


# --------------------------------------------------------------------------------------------- stability


def maze_11x11():
    task = paper_task("maze-11x11")
    B = task.transition_matrix()
    S = B.shape[0]
    adjacency = np.zeros((S, S))
    for u in range(B.shape[-1]):
        nxt, cur = np.nonzero(B[:, :, u])
        adjacency[cur, nxt] = 1.0
    np.fill_diagonal(adjacency, 0.0)
    dist = shortest_path(sp.csr_array(adjacency), unweighted=True, directed=True)[:, task.goal]
    return B, task.goal, dist


@pytest.mark.parametrize("exploit_structure", [True, False])
@pytest.mark.parametrize("gamma", [1.0, 5.0])
def test_horizon_1000_on_the_maze_is_finite_and_greedy_actions_approach_the_goal(gamma, exploit_structure):
    B, goal, dist = maze_11x11()
    S = B.shape[0]
    assert S == 50 and np.all(np.isfinite(dist))
    C = np.zeros(S)
    C[goal] = 1.0
    T = 1000
    G = dp_efe(np.eye(S), B, C, T, gamma=gamma, exploit_structure=exploit_structure)
    assert G.shape == (T, 4, S)
    assert np.all(np.isfinite(G))
    # at each decision k the plan looks T - k outcomes ahead: every non-goal state within that reach moves closer
    for k in (0, 1, T - 40, T - 10, T - 3, T - 2, T - 1):
        remaining = T - k
        greedy = np.argmin(G[k], axis=0)
        nxt = np.argmax(B[:, np.arange(S), greedy], axis=0)
        within = (np.arange(S) != goal) & (dist <= remaining)
        assert within.any()
        np.testing.assert_array_equal(dist[nxt[within]], dist[within] - 1, err_msg=f"k={k}")
    assert np.max(dist) < T  # at G[0] every state was checked


@pytest.mark.parametrize("exploit_structure", [True, False])
def test_huge_gamma_is_stable_and_is_the_hard_minimum(exploit_structure):
    """gamma -> inf: Q_k puts all its mass on the best action, so the backup is min_u' G[k+1, u', s']."""
    B, goal, dist = maze_11x11()
    S = B.shape[0]
    C = np.zeros(S)
    C[goal] = 1.0
    G = dp_efe(np.eye(S), B, C, 30, gamma=1e6, exploit_structure=exploit_structure)
    assert np.all(np.isfinite(G))
    # with hard minima the costs are exact multiples of LF: (d - 1) LF from distance d <= remaining steps
    best = G.min(axis=1)  # [T, S]
    for k in (0, 10, 25):
        remaining = 30 - k
        d = dist.astype(int)
        want = np.where(d == 0, 0.0, np.where(d <= remaining, (d - 1) * LF, remaining * LF))
        np.testing.assert_allclose(best[k], want, rtol=1e-12, atol=1e-9)


def test_zeros_in_C_give_finite_G():
    A, B, C = random_pomdp(seed=5, O=4, S=4, U=2, zeros_in_c=3)
    assert np.sum(C == 0) == 3
    G = dp_efe(A, B, C, 50, gamma=1.0)
    assert np.all(np.isfinite(G))
    G0 = dp_efe(A, B, C, 50, gamma=0.0)
    assert np.all(np.isfinite(G0))


# --------------------------------------------------------------------------------------------- bad input


def _model():
    return random_pomdp(**MODELS["O3-S4-U2"])


def _check(err, cls, field):
    assert isinstance(err, cls) and isinstance(err, InputError) and isinstance(err, ValueError)
    assert err.field == field
    assert str(err).startswith(f"{field}:") and "\n" not in str(err)


@pytest.mark.parametrize("horizon", [0, -1, 1.5, True, "3", None])
def test_bad_horizon(horizon):
    A, B, C = _model()
    with pytest.raises(ConfigError) as info:
        dp_efe(A, B, C, horizon)
    _check(info.value, ConfigError, "horizon")


def test_numpy_int_horizon_is_accepted():
    A, B, C = _model()
    np.testing.assert_array_equal(dp_efe(A, B, C, np.int64(3)), dp_efe(A, B, C, 3))


@pytest.mark.parametrize("gamma", [-0.1, -np.inf, np.inf, np.nan])
def test_bad_gamma(gamma):
    A, B, C = _model()
    with pytest.raises(ConfigError) as info:
        dp_efe(A, B, C, 2, gamma=gamma)
    _check(info.value, ConfigError, "gamma")


def test_C_not_summing_to_one():
    A, B, C = _model()
    with pytest.raises(ModelError) as info:
        dp_efe(A, B, C * 2, 2)
    _check(info.value, ModelError, "C")
    with pytest.raises(ModelError) as info:
        dp_efe(A, [sp.csr_array(B[:, :, u]) for u in range(2)], C * 2, 2)
    _check(info.value, ModelError, "C")


def test_C_of_the_wrong_length():
    A, B, _ = _model()
    with pytest.raises(ModelError) as info:
        dp_efe(A, B, np.full(4, 0.25), 2)
    _check(info.value, ModelError, "C")


@pytest.mark.parametrize(
    "B_bad",
    [
        np.full((4, 4), 0.25),  # no action axis
        np.full((4, 3, 2), 1 / 4),  # not square
        np.full((5, 5, 2), 0.2),  # S differs from A's
    ],
    ids=["2d", "not-square", "S-mismatch"],
)
def test_B_of_the_wrong_shape(B_bad):
    A, _, C = _model()
    with pytest.raises(ModelError) as info:
        dp_efe(A, B_bad, C, 2)
    _check(info.value, ModelError, "B")


def test_B_not_normalised_or_negative():
    A, B, C = _model()
    with pytest.raises(ModelError) as info:
        dp_efe(A, B * 0.9, C, 2)
    _check(info.value, ModelError, "B")
    bad = B.copy()
    bad[0, 0, 0] -= 1.0
    bad[1, 0, 0] += 1.0
    with pytest.raises(ModelError) as info:
        dp_efe(A, bad, C, 2)
    _check(info.value, ModelError, "B")


def test_sparse_B_slices_bad():
    A, B, C = _model()
    slices = [sp.csr_array(B[:, :, u]) for u in range(2)]
    with pytest.raises(ModelError) as info:
        dp_efe(A, [slices[0], slices[1] * 2], C, 2)
    assert info.value.field.startswith("B") and "1" in info.value.field
    with pytest.raises(ModelError) as info:
        dp_efe(A, [slices[0], sp.csr_array(np.full((4, 3), 1 / 4))], C, 2)
    assert info.value.field.startswith("B")
    with pytest.raises(ModelError) as info:
        dp_efe(A, [sp.csr_array(np.full((5, 5), 0.2))] * 2, C, 2)
    _check(info.value, ModelError, "B")


def test_A_not_normalised():
    A, B, C = _model()
    with pytest.raises(ModelError) as info:
        dp_efe(A * 1.5, B, C, 2)
    _check(info.value, ModelError, "A")
    with pytest.raises(ModelError) as info:
        dp_efe(sp.csr_array(A * 1.5), [sp.csr_array(B[:, :, u]) for u in range(2)], C, 2)
    _check(info.value, ModelError, "A")


def test_both_C_and_log_C_or_neither():
    A, B, C = _model()
    with pytest.raises(ModelError) as info:
        dp_efe(A, B, C, 2, log_C=np.log(C))
    _check(info.value, ModelError, "C")
    assert "log_C" in str(info.value)
    with pytest.raises(ModelError) as info:
        dp_efe(A, B, None, 2)
    _check(info.value, ModelError, "C")


@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan])
def test_non_finite_log_C(bad):
    A, B, C = _model()
    log_c = np.log(C)
    log_c[1] = bad
    with pytest.raises(ModelError) as info:
        dp_efe(A, B, None, 2, log_C=log_c)
    _check(info.value, ModelError, "log_C")


def test_log_C_of_the_wrong_length_names_log_C():
    A, B, _ = _model()
    with pytest.raises(ModelError) as info:
        dp_efe(A, B, None, 2, log_C=np.zeros(4))  # A has O = 3
    _check(info.value, ModelError, "log_C")


def test_empty_list_of_B_slices():
    A, _, C = _model()
    with pytest.raises(ModelError) as info:
        dp_efe(A, [], C, 2)
    _check(info.value, ModelError, "B")


def test_mismatched_batch_axes_are_refused_with_a_model_error():
    models = [random_pomdp(seed=50 + n, O=3, S=4, U=2) for n in range(3)]
    A, B, C = (np.stack(x) for x in zip(*models, strict=True))
    with pytest.raises(ModelError) as info:
        dp_efe(A[:2], B, C[0], 2)  # 2 likelihoods, 3 transition models
    assert info.value.field == "batch"
    with pytest.raises(ModelError) as info:
        dp_efe(A[0], B, C[:2], 2)  # 3 transition models, 2 preferences
    assert info.value.field == "batch"


# --------------------------------------------------------------------------------------------- efe_at_belief


def test_efe_at_belief_int_and_per_row_steps_against_loop():
    rng = np.random.default_rng(60)
    N, T = 4, 5
    models = [random_pomdp(seed=60 + n, O=3, S=4, U=3) for n in range(N)]
    A, B, C = (np.stack(x) for x in zip(*models, strict=True))
    G = dp_efe(A, B, C, T)
    qs = rng.dirichlet(np.ones(4), size=N)
    steps = np.array([0, 3, 4, 1])
    by_row = efe_at_belief(G, qs, steps)
    at_2 = efe_at_belief(G, qs, 2)
    assert by_row.shape == at_2.shape == (N, 3)
    for n in range(N):
        for u in range(3):
            want_row = sum(qs[n, s] * G[n, steps[n], u, s] for s in range(4))
            want_2 = sum(qs[n, s] * G[n, 2, u, s] for s in range(4))
            assert by_row[n, u] == pytest.approx(want_row, rel=1e-13)
            assert at_2[n, u] == pytest.approx(want_2, rel=1e-13)
    single = efe_at_belief(G[1], qs[1], 3)
    np.testing.assert_allclose(single, by_row[1], rtol=1e-13)
    np.testing.assert_allclose(efe_at_belief(G[0], np.eye(4)[2], 0), G[0, 0, :, 2], rtol=0)


# --------------------------------------------------------------------------------------------- one step at a belief


def one_step(A, B, C, beliefs, ambiguity):
    """``one_step_efe`` of every belief of ``beliefs [k, S]``: ``[k, U]``."""
    return np.stack([one_step_efe(A, B, C, q, ambiguity=ambiguity) for q in beliefs])


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("ambiguity", [True, False])
def test_one_step_efe_at_point_belief_equals_dp_first_decision(model, ambiguity):
    A, B, C = random_pomdp(**MODELS[model])
    S = B.shape[1]
    G = dp_efe(A, B, C, 1, ambiguity=ambiguity)
    point = np.eye(S)
    got = one_step(A, B, C, point, ambiguity)  # [S, U]
    np.testing.assert_allclose(got, efe_at_belief(G, point, 0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.T, G[0], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("ambiguity", [True, False])
def test_dp_minus_one_step_at_spread_belief_is_the_mutual_information(model, ambiguity):
    """qs @ G[0] averages the risk over states; the belief-level risk is the KL of the average.

    The difference is sum_s qs[s] KL(A B[:, s, u] || A B[:, :, u] qs) (the log C terms cancel), >= 0.
    """
    A, B, C = random_pomdp(**MODELS[model])
    O, S = A.shape
    U = B.shape[-1]
    rng = np.random.default_rng(70)
    qs = rng.dirichlet(np.ones(S), size=3)
    G = dp_efe(A, B, C, 1, ambiguity=ambiguity)
    dp_at_qs = efe_at_belief(G, qs, 0)  # [3, U]
    one = one_step(A, B, C, qs, ambiguity)
    for n in range(qs.shape[0]):
        for u in range(U):
            qo_bar = [sum(A[o, sn] * B[sn, s, u] * qs[n, s] for sn in range(S) for s in range(S)) for o in range(O)]
            mi = 0.0
            for s in range(S):
                qo_s = [sum(A[o, sn] * B[sn, s, u] for sn in range(S)) for o in range(O)]
                mi += qs[n, s] * sum(p * math.log(p / qb) for p, qb in zip(qo_s, qo_bar, strict=True) if p > 0)
            assert dp_at_qs[n, u] - one[n, u] == pytest.approx(mi, abs=1e-9)
            assert mi >= 0
