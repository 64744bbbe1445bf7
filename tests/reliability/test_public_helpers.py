"""The public helpers of ``dpefe`` refuse bad input in one line naming the argument (shapes, finiteness, ranges,
integer indices in range, distributions that are distributions), and on good input return exactly what the
unchecked functions the package calls in its hot loops return."""

from __future__ import annotations

import numpy as np
import pytest

import dpefe
from dpefe._src import inference, learning, maths

from .conftest import assert_refused, trust

P3 = np.array([0.2, 0.3, 0.5])
A = np.array([[0.9, 0.2], [0.1, 0.8]])
B = np.stack([np.eye(2), np.eye(2)[::-1]], axis=-1)  # [2, 2, 2]: stay, swap
QS = np.array([[0.6, 0.4], [1.0, 0.0]])


def writable(*shape, value=1.0):
    return np.full(shape, value)


BAD = {
    # softmax
    "softmax +inf": (lambda: dpefe.softmax([np.inf, 0.0]), "x"),
    "softmax nan": (lambda: dpefe.softmax([np.nan, 0.0]), "x"),
    "softmax all -inf": (lambda: dpefe.softmax([-np.inf, -np.inf]), "x"),
    "softmax a row all -inf": (lambda: dpefe.softmax([[0.0, 1.0], [-np.inf, -np.inf]]), "x"),
    "softmax strings": (lambda: dpefe.softmax(["a", "b"]), "x"),
    "softmax complex": (lambda: dpefe.softmax([1j, 0.0]), "x"),
    "softmax booleans": (lambda: dpefe.softmax([True, False]), "x"),
    "softmax a scalar": (lambda: dpefe.softmax(3.0), "x"),
    "softmax empty": (lambda: dpefe.softmax([]), "x"),
    "softmax axis out of range": (lambda: dpefe.softmax([0.0, 1.0], axis=1), "axis"),
    "softmax axis a float": (lambda: dpefe.softmax([0.0, 1.0], axis=0.0), "axis"),
    "softmax axis a string": (lambda: dpefe.softmax([0.0, 1.0], axis="0"), "axis"),
    "softmax ragged": (lambda: dpefe.softmax([[0.0], [1.0, 2.0]]), "x"),
    # entropy
    "entropy negative entry": (lambda: dpefe.entropy([1.5, -0.5]), "p"),
    "entropy sum above 1": (lambda: dpefe.entropy([0.5, 0.6]), "p"),
    "entropy sum below 1": (lambda: dpefe.entropy([0.2, 0.2]), "p"),
    "entropy nan": (lambda: dpefe.entropy([np.nan, 1.0]), "p"),
    "entropy inf": (lambda: dpefe.entropy([np.inf, 0.0]), "p"),
    "entropy strings": (lambda: dpefe.entropy("ab"), "p"),
    "entropy a scalar": (lambda: dpefe.entropy(1.0), "p"),
    "entropy axis out of range": (lambda: dpefe.entropy(P3, axis=3), "axis"),
    "entropy columns not distributions": (lambda: dpefe.entropy(np.array([[0.5, 0.5], [0.6, 0.4]]), axis=0), "p"),
    # kl_divergence
    "kl p not a distribution": (lambda: dpefe.kl_divergence([0.5, 0.6], [0.5, 0.5]), "p"),
    "kl q not a distribution": (lambda: dpefe.kl_divergence([0.5, 0.5], [0.5, 0.6]), "q"),
    "kl q negative": (lambda: dpefe.kl_divergence([0.5, 0.5], [1.5, -0.5]), "q"),
    "kl shapes differ": (lambda: dpefe.kl_divergence(P3, [0.5, 0.5]), "q"),
    "kl shapes do not broadcast": (lambda: dpefe.kl_divergence(np.full((2, 3), 1 / 3), np.full((4, 3), 1 / 3)), "q"),
    "kl p nan": (lambda: dpefe.kl_divergence([np.nan, 1.0], [0.5, 0.5]), "p"),
    "kl axis out of range": (lambda: dpefe.kl_divergence(P3, P3, axis=2), "axis"),
    # log_stable
    "log_stable negative": (lambda: dpefe.log_stable([-1.0, 0.5]), "x"),
    "log_stable nan": (lambda: dpefe.log_stable([np.nan]), "x"),
    "log_stable inf": (lambda: dpefe.log_stable([np.inf]), "x"),
    "log_stable complex": (lambda: dpefe.log_stable([1 + 1j]), "x"),
    "log_stable strings": (lambda: dpefe.log_stable(["x"]), "x"),
    "log_stable booleans": (lambda: dpefe.log_stable([True]), "x"),
    # dirichlet_mean
    "dirichlet_mean negative count": (lambda: dpefe.dirichlet_mean([1.0, -1.0]), "counts"),
    "dirichlet_mean zero column": (lambda: dpefe.dirichlet_mean(np.zeros((2, 2))), "counts"),
    "dirichlet_mean nan": (lambda: dpefe.dirichlet_mean([np.nan, 1.0]), "counts"),
    "dirichlet_mean inf": (lambda: dpefe.dirichlet_mean([np.inf, 1.0]), "counts"),
    "dirichlet_mean axis out of range": (lambda: dpefe.dirichlet_mean([1.0, 2.0], axis=1), "axis"),
    "dirichlet_mean strings": (lambda: dpefe.dirichlet_mean(["a"]), "counts"),
    "dirichlet_mean a scalar": (lambda: dpefe.dirichlet_mean(2.0), "counts"),
    # z_learning_rate
    "z e negative": (lambda: dpefe.z_learning_rate(-1.0, 3), "e"),
    "z e nan": (lambda: dpefe.z_learning_rate(np.nan, 3), "e"),
    "z e inf": (lambda: dpefe.z_learning_rate(np.inf, 3), "e"),
    "z e a string": (lambda: dpefe.z_learning_rate("12000", 3), "e"),
    "z t negative": (lambda: dpefe.z_learning_rate(100.0, -1), "t"),
    "z t a float": (lambda: dpefe.z_learning_rate(100.0, 1.5), "t"),
    "z t booleans": (lambda: dpefe.z_learning_rate(100.0, True), "t"),
    "z t an array with a negative": (lambda: dpefe.z_learning_rate(100.0, np.array([1, -2])), "t"),
    "z e = 0 at t = 0": (lambda: dpefe.z_learning_rate(0.0, 0), "t"),
    # update_desirability
    "ud c a list": (lambda: dpefe.update_desirability([1.0, 1.0], 0, 1, 0.0, 0.5), "c"),
    "ud c ints": (lambda: dpefe.update_desirability(np.ones(3, dtype=int), 0, 1, 0.0, 0.5), "c"),
    "ud c read-only": (lambda: dpefe.update_desirability(_read_only(), 0, 1, 0.0, 0.5), "c"),
    "ud c zero": (lambda: dpefe.update_desirability(np.zeros(3), 0, 1, 0.0, 0.5), "c"),
    "ud c nan": (lambda: dpefe.update_desirability(np.array([np.nan, 1.0]), 0, 1, 0.0, 0.5), "c"),
    "ud c 3 axes": (lambda: dpefe.update_desirability(np.ones((1, 1, 3)), 0, 1, 0.0, 0.5), "c"),
    "ud obs negative": (lambda: dpefe.update_desirability(writable(3), -1, 1, 0.0, 0.5), "obs"),
    "ud obs too large": (lambda: dpefe.update_desirability(writable(3), 3, 1, 0.0, 0.5), "obs"),
    "ud obs a float": (lambda: dpefe.update_desirability(writable(3), 0.0, 1, 0.0, 0.5), "obs"),
    "ud next_obs too large": (lambda: dpefe.update_desirability(writable(3), 0, 7, 0.0, 0.5), "next_obs"),
    "ud reward nan": (lambda: dpefe.update_desirability(writable(3), 0, 1, np.nan, 0.5), "reward"),
    "ud reward inf": (lambda: dpefe.update_desirability(writable(3), 0, 1, np.inf, 0.5), "reward"),
    "ud eta above 1": (lambda: dpefe.update_desirability(writable(3), 0, 1, 0.0, 1.5), "eta"),
    "ud eta negative": (lambda: dpefe.update_desirability(writable(3), 0, 1, 0.0, -0.1), "eta"),
    "ud rows for c [O]": (lambda: dpefe.update_desirability(writable(3), 0, 1, 0.0, 0.5, rows=[0]), "rows"),
    "ud arrays for c [O]": (lambda: dpefe.update_desirability(writable(3), [0, 1], [1, 2], 0.0, 0.5), "obs"),
    "ud shapes differ": (lambda: dpefe.update_desirability(writable(2, 3), [0, 1], [1], [0.0, 0.0], [0.5, 0.5]), "obs"),
    "ud rows out of range": (
        lambda: dpefe.update_desirability(writable(2, 3), [0], [1], [0.0], [0.5], rows=[2]),
        "rows",
    ),
    "ud rows repeated": (
        lambda: dpefe.update_desirability(writable(2, 3), [0, 1], [1, 2], [0.0, 0.0], [0.5, 0.5], rows=[1, 1]),
        "rows",
    ),
    # infer_states
    "infer prior not a distribution": (lambda: dpefe.infer_states([0.5, 0.6], A, 0), "prior"),
    "infer prior negative": (lambda: dpefe.infer_states(-np.array([0.5, 0.5]), A, 0), "prior"),
    "infer A columns not distributions": (lambda: dpefe.infer_states([0.5, 0.5], A * 2, 0), "A"),
    "infer A nan": (lambda: dpefe.infer_states([0.5, 0.5], np.full((2, 2), np.nan), 0), "A"),
    "infer A a vector": (lambda: dpefe.infer_states([0.5, 0.5], [1.0], 0), "A"),
    "infer states differ": (lambda: dpefe.infer_states(P3, A, 0), "prior"),
    "infer obs negative": (lambda: dpefe.infer_states([0.5, 0.5], A, -1), "obs"),
    "infer obs too large": (lambda: dpefe.infer_states([0.5, 0.5], A, 2), "obs"),
    "infer obs a float": (lambda: dpefe.infer_states([0.5, 0.5], A, 0.0), "obs"),
    "infer obs shape": (lambda: dpefe.infer_states(QS, A, [0]), "obs"),
    "infer models without a batch": (lambda: dpefe.infer_states(QS, A, [0, 1], models=[0, 0]), "models"),
    "infer models out of range": (lambda: dpefe.infer_states(QS, np.stack([A, A]), [0, 1], models=[0, 2]), "models"),
    # predict_states
    "predict B not distributions": (lambda: dpefe.predict_states(B * 2, [0.5, 0.5], 0), "B"),
    "predict B not square": (lambda: dpefe.predict_states(np.full((3, 2, 2), 1 / 3), [0.5, 0.5], 0), "B"),
    "predict B nan": (lambda: dpefe.predict_states(np.full((2, 2, 2), np.nan), [0.5, 0.5], 0), "B"),
    "predict qs not a distribution": (lambda: dpefe.predict_states(B, [0.5, 0.6], 0), "qs"),
    "predict qs states differ": (lambda: dpefe.predict_states(B, P3, 0), "qs"),
    "predict action negative": (lambda: dpefe.predict_states(B, [0.5, 0.5], -1), "action"),
    "predict action too large": (lambda: dpefe.predict_states(B, [0.5, 0.5], 2), "action"),
    "predict action a float": (lambda: dpefe.predict_states(B, [0.5, 0.5], 1.0), "action"),
    "predict actions for one belief": (lambda: dpefe.predict_states(B, [0.5, 0.5], [0, 1]), "action"),
    "predict one action for two beliefs": (lambda: dpefe.predict_states(B, QS, 0), "action"),
    "predict tol 1": (lambda: dpefe.predict_states(B, QS, [0, 1], tol=1.0), "tol"),
    "predict tol negative": (lambda: dpefe.predict_states(B, QS, [0, 1], tol=-0.1), "tol"),
    "predict models without a batch": (lambda: dpefe.predict_states(B, QS, [0, 1], models=[0, 0]), "models"),
    "predict too few models": (lambda: dpefe.predict_states(B[None], QS, [0, 1]), "models"),
    # first_action_marginal
    "marginal q_pi not a distribution": (lambda: dpefe.first_action_marginal([[0], [1]], [0.5, 0.6], 2), "q_pi"),
    "marginal q_pi negative": (lambda: dpefe.first_action_marginal([[0], [1]], [1.5, -0.5], 2), "q_pi"),
    "marginal q_pi shape": (lambda: dpefe.first_action_marginal([[0], [1]], [1.0], 2), "q_pi"),
    "marginal action out of range": (lambda: dpefe.first_action_marginal([[0], [2]], [0.5, 0.5], 2), "policies"),
    "marginal policies floats": (lambda: dpefe.first_action_marginal([[0.0], [1.0]], [0.5, 0.5], 2), "policies"),
    "marginal num_actions 0": (lambda: dpefe.first_action_marginal([[0], [1]], [0.5, 0.5], 0), "num_actions"),
}


def _read_only():
    c = np.ones(3)
    c.flags.writeable = False
    return c


@trust("helpers", "python")
@pytest.mark.parametrize("case", list(BAD))
def test_a_public_helper_refuses_bad_input_in_one_line_naming_it(case):
    call, field = BAD[case]
    assert_refused(call, field)


@trust("helpers", "python")
def test_on_good_input_each_helper_returns_what_the_unchecked_one_returns():
    x = np.array([[0.0, -np.inf, 2.0], [1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(dpefe.softmax(x), maths.softmax(x))
    np.testing.assert_array_equal(dpefe.softmax(x.T, axis=0), maths.softmax(x.T, axis=0))
    np.testing.assert_array_equal(dpefe.entropy(P3), maths.entropy(P3))
    np.testing.assert_array_equal(dpefe.kl_divergence(P3, [0.0, 0.5, 0.5]), maths.kl_divergence(P3, [0.0, 0.5, 0.5]))
    np.testing.assert_array_equal(dpefe.log_stable([0.0, 0.5]), maths.log_stable(np.array([0.0, 0.5])))
    counts = np.array([[1.0, 0.0], [3.0, 2.0]])
    np.testing.assert_array_equal(dpefe.dirichlet_mean(counts), maths.dirichlet_mean(counts))
    np.testing.assert_array_equal(
        dpefe.z_learning_rate(100.0, np.arange(5)), learning.z_learning_rate(100.0, np.arange(5))
    )
    c, d = np.ones((2, 3)), np.ones((2, 3))
    dpefe.update_desirability(c, [0, 2], [1, 1], [0.0, -1.0], [0.5, 0.25], rows=[1, 0])
    learning.update_desirability(d, np.array([0, 2]), np.array([1, 1]), np.array([0.0, -1.0]), np.array([0.5, 0.25]),
                                 np.array([1, 0]))  # fmt: skip
    np.testing.assert_array_equal(c, d)
    np.testing.assert_array_equal(dpefe.infer_states(QS, A, [0, 1]), inference.infer_states(QS, A, np.array([0, 1])))
    np.testing.assert_array_equal(
        dpefe.predict_states(B, QS, [0, 1]), inference.predict_states(B, QS, np.array([0, 1]))
    )
    np.testing.assert_array_equal(dpefe.predict_states(B, QS[0], 1), inference.predict_states(B, QS[0], 1))
    np.testing.assert_array_equal(dpefe.first_action_marginal([[0, 1], [1, 1]], [0.25, 0.75], 2), [0.25, 0.75])


FLAGS = {
    "one_step_efe ambiguity": (lambda v: dpefe.one_step_efe(A, B, [0.5, 0.5], [0.5, 0.5], ambiguity=v), "ambiguity"),
    "dp_efe ambiguity": (lambda v: dpefe.dp_efe(A, B, [0.5, 0.5], 3, ambiguity=v), "ambiguity"),
    "dp_efe exploit_structure": (lambda v: dpefe.dp_efe(A, B, [0.5, 0.5], 3, exploit_structure=v), "exploit_structure"),
    "caif_efe force": (lambda v: dpefe.caif_efe(A, B, [0.5, 0.5], [0.5, 0.5], 2, force=v), "force"),
    "caif_efe ambiguity": (lambda v: dpefe.caif_efe(A, B, [0.5, 0.5], [0.5, 0.5], 2, ambiguity=v), "ambiguity"),
    "si_efe prune": (lambda v: dpefe.si_efe(A, B, [0.5, 0.5], [0.5, 0.5], 2, prune=v), "prune"),
    "si_efe force": (lambda v: dpefe.si_efe(A, B, [0.5, 0.5], [0.5, 0.5], 2, force=v), "force"),
    "si_dpefe_efe prune": (lambda v: dpefe.si_dpefe_efe(A, B, [0.5, 0.5], [0.5, 0.5], 4, prune=v), "prune"),
}


@trust("flags", "python")
@pytest.mark.parametrize("value", ["no", "yes", None, 0, 1, "True"])
@pytest.mark.parametrize("flag", list(FLAGS))
def test_one_flag_rule_everywhere_booleans_are_bool(flag, value):
    call, field = FLAGS[flag]
    assert_refused(lambda: call(value), field)
    for taken in (True, False):  # both booleans are taken
        call(taken)


@trust("bounds", "python")
@pytest.mark.parametrize("episodes", [0, -1, 1.5, "2", None, True])
def test_run_seeds_refuses_a_number_of_episodes_that_is_not_a_whole_number_above_0(episodes):
    from dpefe._src.experiments.agents import build_agent
    from dpefe._src.experiments.runner import run_seeds
    from dpefe.envs import GridWorldVectorEnv

    task = dpefe.paper_task("maze-11x11", max_steps=20)
    assert_refused(
        lambda: run_seeds(
            lambda n: GridWorldVectorEnv(task, n), lambda s: build_agent("random", task, s), [0], episodes=episodes
        ),  # fmt: skip
        "episodes",
    )


@trust("bounds", "python")
def test_unpruned_si_refuses_a_tree_too_large_to_build_in_time_unless_forced(monkeypatch):
    from dpefe._src.planning import sophisticated

    rng = np.random.default_rng(0)
    A4 = dpefe.dirichlet_mean(rng.random((4, 4)) + 0.1)
    B4 = dpefe.dirichlet_mean(rng.random((4, 4, 4)) + 0.1)
    C4, q4 = dpefe.softmax(np.arange(4.0)), np.full(4, 0.25)
    err = assert_refused(lambda: dpefe.si_efe(A4, B4, C4, q4, 12, prune=False), "horizon")
    assert "16,777,216 nodes" in str(err) and "force=True" in str(err)
    monkeypatch.setattr(sophisticated, "MAX_LEVEL_NODES", 64)  # a small limit, to see force pass it
    assert_refused(lambda: dpefe.si_efe(A4, B4, C4, q4, 3, prune=False), "horizon")
    tree = dpefe.si_search(A4, B4, C4, q4, 3, prune=False, force=True)
    assert tree.nodes_per_depth[-1] == 256


SPARSE = {
    "complex A": (lambda sp: (sp.csr_array(np.eye(3) * (1 + 1j)), [sp.csr_array(np.eye(3))] * 2), "A"),
    "boolean A": (lambda sp: (sp.csr_array(np.eye(3, dtype=bool)), [sp.csr_array(np.eye(3))] * 2), "A"),
    "complex B slice": (
        lambda sp: (np.eye(3), [sp.csr_array(np.eye(3) * (1 + 0j)), sp.csr_array(np.eye(3))]),
        "B[:, :, 0]",
    ),  # fmt: skip
    "boolean B slice": (
        lambda sp: (np.eye(3), [sp.csr_array(np.eye(3)), sp.csr_array(np.eye(3, dtype=bool))]),
        "B[:, :, 1]",
    ),  # fmt: skip
    "complex dense B slice": (lambda sp: (np.eye(3), [np.eye(3) * (1 + 0j), np.eye(3)]), "B[:, :, 0]"),
}


@trust("sparse", "python")
@pytest.mark.parametrize("case", list(SPARSE))
def test_sparse_input_is_checked_as_dense_input_is(case):
    import scipy.sparse as sp

    make, field = SPARSE[case]
    A_, B_ = make(sp)
    assert_refused(lambda: dpefe.GenerativeModel.create(A_, B_), field)


@trust("helpers", "python")
def test_kl_divergence_sums_over_the_same_axis_of_p_and_q():
    q = np.stack([np.full(3, 1 / 3), [0.2, 0.3, 0.5], [0.5, 0.25, 0.25]])
    np.testing.assert_allclose(dpefe.kl_divergence(P3, q), [maths.kl_divergence(P3, row) for row in q])
    uniform = np.full((3, 3), 1 / 3)  # distributions along both axes
    assert_refused(lambda: dpefe.kl_divergence(P3, uniform, axis=0), "axis")  # axis 0 of p is axis 1 of q
    assert_refused(lambda: dpefe.first_action_marginal([[0], [1, 1]], [0.5, 0.5], 2), "policies")
