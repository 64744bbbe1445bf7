"""Novelty, the expected information gain about the Dirichlet parameters of a learned ``A`` or ``B``, in every
planner: hand-derived values, pymdp's ``calc_negative_pA_info_gain`` / ``calc_negative_pB_info_gain`` and its
policy EFE, a loop transcription of DPEFE's immediate term, the dense and table paths of ``dp_efe``, and the
schemes against each other.

For a Dirichlet column with counts ``a`` and total ``a0`` (mean ``m = a / a0``), per entry::

    W = log a0 - log a + psi(a + 1) - psi(a0 + 1)          (0 where a = 0)

pymdp's ``spm_wnorm(a) * (a > 0)`` is ``-W``. The novelty of a step from a belief ``q`` under ``u`` is
``novelty_B = p . (W(b)[:, :, u] q)`` and ``novelty_A = (A p) . (W(a) p)`` with ``p = B[:, :, u] q``, and the
expected free energy becomes ``risk + ambiguity - eta (novelty_A + novelty_B)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.special import digamma

from dpefe import (
    ConfigError,
    Dirichlet,
    FullyObserved,
    GenerativeModel,
    caif_efe,
    dp_efe,
    one_step_efe,
    si_efe,
)
from dpefe._src.efe import novelty_weights
from dpefe._src.planning import dp

from .test_dp import loop_dp_efe

LOG2 = math.log(2.0)


@pytest.fixture
def jax_x64():
    """pymdp (jax) in double precision for the comparisons, restored afterwards."""
    pytest.importorskip("pymdp")
    jax = pytest.importorskip("jax")
    before = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", before)


def random_counts(rng, shape, *, zeros=0.0, scale=3.0):
    """Dirichlet counts of ``shape`` (columns along the first axis), a share ``zeros`` of them 0, none empty."""
    counts = rng.random(shape) * scale + 0.05
    counts[rng.random(shape) < zeros] = 0.0
    first = np.zeros(shape, dtype=bool)
    first[0] = True
    counts[first & (counts == 0)] = 0.5
    return counts


def learned_model(rng, O, S, U, learned, *, log_C=None, zeros=0.0):
    """A model whose ``A`` (``"A"`` in ``learned``) and ``B`` (``"B"``) are Dirichlet counts, else their means."""
    a = random_counts(rng, (O, S), zeros=zeros)
    b = random_counts(rng, (S, S, U), zeros=zeros)
    A = Dirichlet.from_counts(a, ndim=2) if "A" in learned else a / a.sum(axis=0)
    B = Dirichlet.from_counts(b, ndim=3) if "B" in learned else b / b.sum(axis=0)
    log_C = rng.normal(size=O) if log_C is None else log_C
    return GenerativeModel.create(A, B, log_C=log_C), a, b


# --------------------------------------------------------------------------------------------- by hand


def hand_chain(learned, *, table=False):
    """Two states, one action. The learned part's columns have counts [1, 1] (state 0) and [3, 1] (state 1),
    ``B``'s as a column table with ``table``; the known part is the identity (``A = I`` when ``B`` is learned,
    ``B`` = stay when ``A`` is)."""
    counts = np.array([[1.0, 3.0], [1.0, 1.0]])
    if learned == "B":
        B = Dirichlet.from_counts(counts[:, :, None], ndim=3, sparse=table)
        return GenerativeModel.create(FullyObserved(2), B, [0.5, 0.5])
    return GenerativeModel.create(Dirichlet.from_counts(counts, ndim=2), np.eye(2)[:, :, None], [0.5, 0.5])


@pytest.mark.parametrize(("learned", "table"), [("B", False), ("B", True), ("A", False)], ids=["B", "B-table", "A"])
def test_hand_worked_novelty_of_a_two_state_chain(learned, table):
    """psi(n + 1) - psi(1) is the n-th harmonic number, so for a column [1, 1] (a0 = 2, m = [1/2, 1/2])
    ``W = log 2 - log 1 + psi(2) - psi(3) = log 2 - 1/2`` for both entries and the novelty is ``log 2 - 1/2``
    (0.193147). For [3, 1] (a0 = 4, m = [3/4, 1/4]): ``W_0 = log(4/3) + psi(4) - psi(5) = log(4/3) - 1/4``,
    ``W_1 = log 4 + psi(2) - psi(5) = log 4 - (1/2 + 1/3 + 1/4)``, so the novelty is
    ``3/4 (log(4/3) - 1/4) + 1/4 (log 4 - 13/12) = log 4 - 3/4 log 3 - 22/48`` (0.104002).

    With ``C`` uniform and one action, the immediate term of state ``s`` is the risk ``log 2 - H(m_s)``
    (0 and 0.130812) minus ``eta`` times its novelty when ``B`` is learned (``A = I``: no ambiguity); a learned
    ``A`` with ``B`` = stay has the same columns and novelty, and its ambiguity ``H(m_s)`` makes the risk plus
    ambiguity ``log 2``. At ``T = 2``, ``G[0, 0, s] = g[s] + B[:, s] . g`` (one action: ``V = G[1, 0]``)."""
    model = hand_chain(learned, table=table)
    novelty = np.array([LOG2 - 0.5, math.log(4) - 0.75 * math.log(3) - 22 / 48])
    np.testing.assert_allclose(novelty, [0.193147180559945, 0.104001811285475], rtol=0, atol=1e-12)
    if learned == "B":
        efe = np.array([0.0, LOG2 + 0.75 * math.log(0.75) + 0.25 * math.log(0.25)])
        step = np.array([[0.5, 0.5], [0.75, 0.25]])  # step[s] = B[:, s]
    else:
        efe, step = np.array([LOG2, LOG2]), np.eye(2)
    eta = 2.0
    g = efe - eta * novelty
    G = dp_efe(model, 2, novelty=eta)
    np.testing.assert_allclose(G[1, 0], g, rtol=0, atol=1e-12)
    np.testing.assert_allclose(G[0, 0], g + step @ g, rtol=0, atol=1e-12)


def test_a_flat_prior_gives_an_unvisited_column_about_log_S_and_a_visited_one_about_0():
    """Algorithm 1's flat prior (1e-8 per entry): an unvisited column (m = 1/S) has novelty
    ``log S + psi(1 + 1e-8) - psi(1 + S 1e-8) ~ log S``; after one visit it is below 1e-5."""
    S = 6
    b = np.full((S, S, 1), 1e-8)
    b[2, 0, 0] += 1.0  # column (0, 0) was visited once, to state 2
    model = GenerativeModel.create(FullyObserved(S), Dirichlet.from_counts(b, ndim=3, sparse=True), np.full(S, 1 / S))
    novelty = -dp_efe(model, 1, novelty=1.0)[0, 0] + dp_efe(model, 1)[0, 0]
    np.testing.assert_allclose(novelty[1:], math.log(S), rtol=0, atol=1e-6)
    assert 0 < novelty[0] < 1e-5


# ----------------------------------------------------------------------------------------------- pymdp


@pytest.mark.parametrize("seed", range(4))
def test_novelty_is_pymdps_negative_info_gains(seed, jax_x64):
    import jax.numpy as jnp
    from pymdp.control import calc_negative_pA_info_gain, calc_negative_pB_info_gain
    from pymdp.maths import spm_wnorm

    rng = np.random.default_rng(seed)
    O, S, U = 4, 5, 3
    model, a, b = learned_model(rng, O, S, U, "AB", zeros=0.15)
    A, B = a / a.sum(axis=0), b / b.sum(axis=0)
    W_a = novelty_weights(A, a.sum(axis=0, keepdims=True))
    np.testing.assert_allclose(-W_a, np.asarray(spm_wnorm(jnp.array(a)) * (jnp.array(a) > 0)), rtol=1e-10, atol=1e-12)
    qs = rng.dirichlet(np.ones(S))
    novelty = one_step_efe(model, qs) - one_step_efe(model, qs, novelty=1.0)  # novelty_A + novelty_B per action
    for u in range(U):
        p = B[:, :, u] @ qs
        neg_a = calc_negative_pA_info_gain([jnp.array(a)], [jnp.array(A @ p)], [jnp.array(p)], [[0]])
        neg_b = calc_negative_pB_info_gain([jnp.array(b)], [jnp.array(p)], [jnp.array(qs)], [[0]], jnp.array([u]))
        np.testing.assert_allclose(novelty[u], -float(neg_a) - float(neg_b), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_caif_with_novelty_is_minus_pymdps_policy_efe(seed, jax_x64):
    """pymdp's ``compute_neg_efe_policy`` with utility, state and parameter information gain is ``-G`` of
    classical active inference with ambiguity and novelty (``log C`` given as pymdp's ``C``)."""
    import jax.numpy as jnp
    from pymdp.control import compute_neg_efe_policy

    rng = np.random.default_rng(10 + seed)
    O, S, U, T = 3, 4, 2, 3
    model, a, b = learned_model(rng, O, S, U, "AB")
    qs = rng.dirichlet(np.ones(S))
    result = caif_efe(model, qs, T, novelty=1.0)
    arrays = [[jnp.array(x)] for x in (qs, a / a.sum(axis=0), b / b.sum(axis=0), model.log_C, a, b)]
    for policy, G in zip(result.policies, result.G, strict=True):
        neg = compute_neg_efe_policy(*arrays, [[0]], [[0]], jnp.array(policy)[:, None], use_param_info_gain=True)
        np.testing.assert_allclose(G, -float(neg), rtol=1e-10, atol=1e-10)


# ---------------------------------------------------------------------------------------- DPEFE


def loop_novelty(a, b, A, B):
    """``extra[u][s] = -(novelty_A + novelty_B)`` of every column ``p = B[:, s, u]``, with scalar loops; ``a`` or
    ``b`` None for a known part."""

    def weight(count, total):
        return 0.0 if count == 0 else math.log(total) - math.log(count) + digamma(count + 1) - digamma(total + 1)

    O, S, U = A.shape[0], B.shape[0], B.shape[2]
    extra = [[0.0] * S for _ in range(U)]
    for u in range(U):
        for s in range(S):
            nov = 0.0
            if b is not None:
                total = sum(b[j, s, u] for j in range(S))
                nov += sum(B[j, s, u] * weight(b[j, s, u], total) for j in range(S))
            if a is not None:
                for o in range(O):
                    qo = sum(A[o, j] * B[j, s, u] for j in range(S))
                    wo = sum(weight(a[o, j], sum(a[:, j])) * B[j, s, u] for j in range(S))
                    nov += qo * wo
            extra[u][s] = -nov
    return extra


@pytest.mark.parametrize("learned", ["A", "B", "AB"])
@pytest.mark.parametrize("gamma", [1.0, 4.0])
@pytest.mark.parametrize("exploit_structure", [True, False])
def test_dp_efe_with_novelty_equals_the_loop_transcription(learned, gamma, exploit_structure, monkeypatch):
    monkeypatch.setattr(dp, "SPARSE_MIN_STATES", 1)
    rng = np.random.default_rng(3)
    O, S, U, T, eta = 3, 4, 3, 4, 0.7
    model, a, b = learned_model(rng, O, S, U, learned, zeros=0.2, log_C=np.log(rng.dirichlet(np.ones(O))))
    A, B, C = model.dense_A(), model.dense_B(), model.C
    extra = loop_novelty(a if "A" in learned else None, b if "B" in learned else None, A, B)
    extra = [[eta * x for x in row] for row in extra]
    want = loop_dp_efe(A, B, C, T, gamma, extra=extra)
    got = dp_efe(model, T, gamma=gamma, novelty=eta, exploit_structure=exploit_structure)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def flat_prior_with_counts(rng, S, U, runs=None, visits=60):
    """A learned ``B`` as an agent holds it: 1e-3 per entry plus counts of ``visits`` random transitions per run
    (as a column table), and the same counts dense."""
    shape = (S, S, U) if runs is None else (runs, S, S, U)
    counts = np.full(shape, 1e-3)
    for idx in np.ndindex(shape[:-3] or (1,)):
        run = counts[idx] if runs is not None else counts
        for _ in range(visits):
            s, u = rng.integers(S), rng.integers(U)
            run[rng.choice(S, size=2), s, u] += rng.random(2)
    return Dirichlet.from_counts(counts, ndim=3, sparse=True), Dirichlet.from_counts(counts, ndim=3)


@pytest.mark.parametrize("likelihood", ["identity", "noisy"])
@pytest.mark.parametrize("runs", [None, 3])
def test_the_table_and_dense_paths_give_the_same_novelty(likelihood, runs, monkeypatch):
    """A learned ``B`` planned from its column table (compiled), from its dense counts as a structured table and by
    dense products: the same ``G`` with novelty."""
    monkeypatch.setattr(dp, "SPARSE_MIN_STATES", 1)
    rng = np.random.default_rng(7)
    S, U, T = 8, 3, 5
    table, dense = flat_prior_with_counts(rng, S, U, runs)
    A = FullyObserved(S) if likelihood == "identity" else sp.csr_array(0.8 * np.eye(S) + 0.2 * np.eye(S)[::-1])
    C = rng.dirichlet(np.ones(S))
    G_table = dp_efe(GenerativeModel.create(A, table, C), T, novelty=1.5)
    for exploit_structure in (True, False):
        G_dense = dp_efe(GenerativeModel.create(A, dense, C), T, novelty=1.5, exploit_structure=exploit_structure)
        np.testing.assert_allclose(G_table, G_dense, rtol=1e-10, atol=1e-10)
    assert np.abs(G_table - dp_efe(GenerativeModel.create(A, table, C), T)).max() > 0.1  # novelty mattered


def test_a_batch_of_learned_B_with_and_without_structure_equals_per_run_plans(monkeypatch):
    """Runs whose counts have a sparse residual are planned as tables of counts, the others densely."""
    monkeypatch.setattr(dp, "SPARSE_MIN_STATES", 1)
    rng = np.random.default_rng(8)
    S, U, T = 6, 2, 4
    counts = np.stack([flat_prior_with_counts(rng, S, U, visits=20)[1].counts for _ in range(3)])
    counts[1] += rng.random((S, S, U))  # dense: planned by products
    C = rng.dirichlet(np.ones(S))
    G = dp_efe(GenerativeModel.create(FullyObserved(S), Dirichlet.from_counts(counts, ndim=3), C), T, novelty=1.0)
    for n in range(3):
        one = GenerativeModel.create(FullyObserved(S), Dirichlet.from_counts(counts[n], ndim=3), C)
        np.testing.assert_allclose(G[n], dp_efe(one, T, novelty=1.0, exploit_structure=False), rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------------------------- the schemes together


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("learned", ["A", "B", "AB"])
def test_the_schemes_agree_at_horizon_one_with_novelty(seed, learned):
    """CAIF, SI and the one-step EFE at any belief; DPEFE's ``G[0]`` at point beliefs."""
    rng = np.random.default_rng(20 + seed)
    O, S, U = 3, 4, 3
    model, _, _ = learned_model(rng, O, S, U, learned)
    G_dp = dp_efe(model, 1, novelty=2.0)
    for qs in [rng.dirichlet(np.ones(S)), *np.eye(S)]:
        one = one_step_efe(model, qs, novelty=2.0)
        policies, G_caif = caif_efe(model, qs, 1, novelty=2.0)
        np.testing.assert_allclose(G_caif[np.argsort(policies[:, 0])], one, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(si_efe(model, qs, 1, novelty=2.0), one, rtol=1e-12, atol=1e-12)
        if qs.max() == 1:
            np.testing.assert_allclose(G_dp[0, :, int(np.argmax(qs))], one, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("gamma", [1.0, 3.0])
def test_si_at_horizon_two_is_caif_averaged_over_the_second_action_when_outcomes_say_nothing(seed, gamma):
    """With a learned ``A`` whose columns are all the same, no outcome changes the belief, so sophisticated
    inference (no pruning) is ``G(u1) = sum_u2 softmax(-gamma G(u1, .))[u2] G(u1, u2)`` of CAIF's policies; the
    novelty of ``A`` and ``B`` included."""
    rng = np.random.default_rng(30 + seed)
    O, S, U = 3, 4, 3
    a = np.repeat(rng.random((O, 1)) * 3 + 0.2, S, axis=1)
    b = random_counts(rng, (S, S, U))
    A, B = Dirichlet.from_counts(a, ndim=2), Dirichlet.from_counts(b, ndim=3)
    model = GenerativeModel.create(A, B, log_C=rng.normal(size=O))
    qs = rng.dirichlet(np.ones(S))
    policies, G = caif_efe(model, qs, 2, novelty=1.0)
    G = G.reshape(U, U)  # lexicographic: G[u1, u2]
    w = np.exp(-gamma * (G - G.min(axis=1, keepdims=True)))
    want = np.sum(w * G, axis=1) / w.sum(axis=1)
    got = si_efe(model, qs, 2, gamma=gamma, prune=False, novelty=1.0)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("seed", range(3))
def test_si_without_pruning_equals_dpefe_in_mdps_with_novelty(seed):
    rng = np.random.default_rng(40 + seed)
    S, U = 4, 3
    b = random_counts(rng, (S, S, U))
    model = GenerativeModel.create(FullyObserved(S), Dirichlet.from_counts(b, ndim=3), rng.dirichlet(np.ones(S)))
    for T in (1, 2, 3):
        G = dp_efe(model, T, gamma=2.0, novelty=0.5)
        for s in range(S):
            got = si_efe(model, np.eye(S)[s], T, gamma=2.0, prune=False, novelty=0.5)
            np.testing.assert_allclose(got, G[0, :, s], rtol=0, atol=1e-9)


# ------------------------------------------------------------------------------------------------ errors


PLANNERS = {
    "dp_efe": lambda model, qs, **kw: dp_efe(model, 2, **kw),
    "caif_efe": lambda model, qs, **kw: caif_efe(model, qs, 2, **kw).G,
    "si_efe": lambda model, qs, **kw: si_efe(model, qs, 2, **kw),
    "one_step_efe": lambda model, qs, **kw: one_step_efe(model, qs, **kw),
}


@pytest.mark.parametrize("planner", list(PLANNERS))
@pytest.mark.parametrize("bad", [-0.5, np.inf, np.nan, True, "1"])
def test_a_bad_novelty_weight_is_refused(planner, bad):
    model, _, _ = learned_model(np.random.default_rng(0), 2, 3, 2, "B")
    with pytest.raises(ConfigError) as info:
        PLANNERS[planner](model, np.full(3, 1 / 3), novelty=bad)
    assert info.value.field == "novelty"


@pytest.mark.parametrize("planner", list(PLANNERS))
def test_novelty_needs_a_learned_part(planner):
    known, _, _ = learned_model(np.random.default_rng(1), 2, 3, 2, "")
    qs = np.full(3, 1 / 3)
    with pytest.raises(ConfigError, match="learned A or B") as info:
        PLANNERS[planner](known, qs, novelty=1.0)
    assert info.value.field == "novelty"
    np.testing.assert_array_equal(PLANNERS[planner](known, qs, novelty=0.0), PLANNERS[planner](known, qs))
