"""pymdp models <-> the joint GenerativeModel: the joint arrays against a naive loop, the round trip (numpy, legacy
and jax forms), dependencies, batches, sparse joints, refusal of malformed input and of models too large; belief
updates and one-step EFEs against pymdp's own functions; the T-maze from pymdp arrays; log_C across the API."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.special import log_softmax, logsumexp

import dpefe
from dpefe import ConfigError, GenerativeModel, IntractableError, ModelError
from dpefe._src.pymdp_models import FACTOR_TOLERANCE, from_pymdp, to_pymdp
from dpefe._src.tables import ColumnTable

NS, NU, NO = (3, 2), (2, 3), (4, 2)


def random_pymdp(seed=0, ns=NS, nu=NU, no=NO):
    """A random pymdp model: A[m] [O_m, *ns], B[f] [S_f, S_f, U_f], C[m] [O_m], D[f] [S_f] (numpy lists)."""
    rng = np.random.default_rng(seed)
    A = [np.moveaxis(rng.dirichlet(np.ones(o), size=ns), -1, 0) for o in no]
    B = [np.moveaxis(rng.dirichlet(np.ones(s), size=(s, u)), -1, 0) for s, u in zip(ns, nu, strict=True)]
    C = [rng.normal(size=o) for o in no]
    D = [rng.dirichlet(np.ones(s)) for s in ns]
    return A, B, C, D


def naive_joint(A, B, C, D, ns, nu, no):
    """The joint arrays by loops over every index, the joint-space rule written out."""
    O, S, U = np.prod(no), np.prod(ns), np.prod(nu)
    A_ = np.zeros((O, S))
    B_ = np.zeros((S, S, U))
    log_C = np.zeros(O)
    D_ = np.zeros(S)
    for s in range(S):
        ss = np.unravel_index(s, ns)
        D_[s] = np.prod([D[f][ss[f]] for f in range(len(ns))])
        for o in range(O):
            oo = np.unravel_index(o, no)
            A_[o, s] = np.prod([A[m][(oo[m], *ss)] for m in range(len(no))])
        for s2 in range(S):
            tt = np.unravel_index(s2, ns)
            for u in range(U):
                uu = np.unravel_index(u, nu)
                B_[s2, s, u] = np.prod([B[f][tt[f], ss[f], uu[f]] for f in range(len(ns))])
    for o in range(O):
        oo = np.unravel_index(o, no)
        log_C[o] = sum(log_softmax(C[m])[oo[m]] for m in range(len(no)))
    return A_, B_, log_C, D_


def assert_lists_close(got, want, atol=1e-15):
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert np.shape(g) == np.shape(w)
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=0, atol=atol)


@pytest.fixture
def x64():
    jax = pytest.importorskip("jax")
    pytest.importorskip("pymdp")
    previous = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield jax
    jax.config.update("jax_enable_x64", previous)


# --------------------------------------------------------------------------------------------- the joint rule


@pytest.mark.parametrize("sparse", [False, True])
def test_joint_arrays_equal_a_naive_loop(sparse):
    A, B, C, D = random_pymdp(1)
    model = from_pymdp(A, B, C, D, sparse=sparse)
    A_, B_, log_C, D_ = naive_joint(A, B, C, D, NS, NU, NO)
    assert (model.num_obs, model.num_states, model.num_actions) == (8, 6, 6)
    assert sp.issparse(model.A) == sparse and isinstance(model.B, ColumnTable) == sparse
    np.testing.assert_allclose(model.dense_A(), A_, rtol=1e-14, atol=0)
    np.testing.assert_allclose(model.dense_B(), B_, rtol=1e-14, atol=0)
    np.testing.assert_allclose(model.log_C, log_C, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(model.D, D_, rtol=1e-14, atol=0)
    np.testing.assert_allclose(model.E, np.full(6, 1 / 6))


def test_single_factor_and_modality_are_the_arrays_themselves():
    A, B, C, D = random_pymdp(2, ns=(4,), nu=(3,), no=(5,))
    model = from_pymdp(A[0], B[0], C[0], D[0])
    np.testing.assert_array_equal(model.A, A[0])
    np.testing.assert_array_equal(model.B, B[0])
    np.testing.assert_allclose(model.log_C, log_softmax(C[0]), atol=1e-15)
    np.testing.assert_array_equal(model.D, D[0])
    assert from_pymdp(A, B).log_C is None


def test_preferences_are_log_softmax_floored():
    A, B, _, _ = random_pymdp(3, ns=(2,), nu=(2,), no=(3,))
    model = from_pymdp(A, B, [np.array([0.0, -np.inf, 100.0])])
    np.testing.assert_allclose(model.log_C, [np.log(1e-16), np.log(1e-16), 0.0], atol=1e-12)
    model = from_pymdp(A, B, [np.array([0.0, -np.inf, 10.0])])
    np.testing.assert_allclose(model.log_C, [-10 - np.log1p(np.exp(-10)), np.log(1e-16), -np.log1p(np.exp(-10))])


def test_dependencies_equal_the_arrays_spread_over_every_factor():
    rng = np.random.default_rng(4)
    A0 = np.moveaxis(rng.dirichlet(np.ones(4), size=3), -1, 0)  # [4, S_0]: modality 0 sees factor 0 only
    A1 = np.moveaxis(rng.dirichlet(np.ones(2), size=(2, 3)), -1, 0)  # [2, S_1, S_0]: both, in reverse order
    B0 = np.moveaxis(rng.dirichlet(np.ones(3), size=(3, 2, 2)), -1, 0)  # [S_0, S_0, S_1, U_0]
    B1 = np.moveaxis(rng.dirichlet(np.ones(2), size=(2, 3)), -1, 0)  # [S_1, S_1, U_1]
    model = from_pymdp([A0, A1], [B0, B1], A_dependencies=[[0], [1, 0]], B_dependencies=[[0, 1], [1]])
    full_A = [np.broadcast_to(A0[:, :, None], (4, 3, 2)), np.swapaxes(A1, 1, 2)]
    full = from_pymdp(full_A, [B0[:, :, 0, :], B1])
    np.testing.assert_allclose(model.dense_A(), full.dense_A(), rtol=1e-14)
    for s1 in range(2):  # factor 0 moves as B0[:, :, s1, :] wherever factor 1 is s1
        cols = np.ravel_multi_index((np.arange(3), np.full(3, s1)), (3, 2))
        ref = from_pymdp([A0[:, :, None] * np.ones(2)], [B0[:, :, s1, :], B1]).dense_B()
        np.testing.assert_allclose(model.dense_B()[:, cols], ref[:, cols], rtol=1e-14)
    back = to_pymdp(model, num_states=(3, 2), num_controls=(2, 3), num_obs=(4, 2), dependencies=True)
    assert back["A_dependencies"] == [[0], [0, 1]] and back["B_dependencies"] == [[0, 1], [1]]
    assert_lists_close(back["A"], [A0, np.swapaxes(A1, 1, 2)])
    assert_lists_close(back["B"], [B0, B1])
    with pytest.raises(ModelError, match="dependencies=True") as err:
        to_pymdp(model, num_states=(3, 2), num_controls=(2, 3), num_obs=(4, 2))
    assert err.value.field == "B"


# --------------------------------------------------------------------------------------------- round trips


def test_round_trip_numpy_and_legacy_forms():
    A, B, C, D = random_pymdp(5)
    E = np.random.default_rng(5).dirichlet(np.ones(6))
    model = from_pymdp(A, B, C, D, E=E)
    back = to_pymdp(model, num_states=NS, num_controls=NU, num_obs=NO)
    assert set(back) == {"A", "B", "C", "D", "E"}
    assert_lists_close(back["A"], A)
    assert_lists_close(back["B"], B)
    assert_lists_close(back["C"], [log_softmax(c) for c in C])
    assert_lists_close(back["D"], D)
    np.testing.assert_array_equal(back["E"], E)
    legacy = to_pymdp(model, num_states=NS, num_controls=NU, num_obs=NO, form="legacy")
    assert all(legacy[k].dtype == object and len(legacy[k]) == 2 for k in ("A", "B", "C", "D"))
    again = from_pymdp(legacy["A"], legacy["B"], legacy["C"], legacy["D"], E=legacy["E"])
    np.testing.assert_allclose(again.dense_B(), model.dense_B(), rtol=1e-14)
    np.testing.assert_allclose(again.log_C, model.log_C, atol=1e-14)


def test_round_trip_of_a_sparse_joint():
    A, B, C, D = random_pymdp(6)
    model = from_pymdp(A, B, C, D, sparse=True)
    back = to_pymdp(model, num_states=NS, num_controls=NU, num_obs=NO)
    assert_lists_close(back["A"], A)
    assert_lists_close(back["B"], B)


def test_round_trip_jax_form(x64):
    jnp = x64.numpy
    A, B, C, D = random_pymdp(7)
    batch = [[jnp.asarray(x)[None] for x in part] for part in (A, B, C, D)]  # pymdp 1.x: a leading batch axis
    model = from_pymdp(*batch)
    assert model.batch_shape == ()  # a batch of 1 is dropped
    back = to_pymdp(model, num_states=NS, num_controls=NU, num_obs=NO, form="jax")
    assert all(isinstance(x, x64.Array) for x in back["A"] + back["B"] + back["C"] + back["D"])
    assert back["E"].shape == (1, 6)
    assert_lists_close(back["A"], [a[None] for a in A])
    assert_lists_close(back["B"], [b[None] for b in B])
    assert_lists_close(back["C"], [log_softmax(c)[None] for c in C])
    assert_lists_close(back["D"], [d[None] for d in D])


def test_batched_models_keep_their_batch():
    parts = [random_pymdp(seed) for seed in range(3)]
    A, B, C, D = ([np.stack([p[i][k] for p in parts]) for k in range(2)] for i in range(4))
    model = from_pymdp(A, [B[0][:1], B[1]], C, D)  # B[0] shared (batch 1), the rest one per run
    assert model.batch_shape == (3,)
    for n in range(3):
        single = from_pymdp([a[n] for a in A], [B[0][0], B[1][n]], [c[n] for c in C], [d[n] for d in D])
        np.testing.assert_allclose(model.dense_B()[n], single.dense_B(), rtol=1e-14)
        np.testing.assert_allclose(model.dense_A()[n], single.dense_A(), rtol=1e-14)
    back = to_pymdp(model, num_states=NS, num_controls=NU, num_obs=NO)
    assert_lists_close(back["A"], A)
    assert_lists_close(back["B"], [np.broadcast_to(B[0][:1], B[0].shape), B[1]])
    assert back["E"].shape == (3, 6)


def test_sparse_joint_of_large_factors_plans_like_the_dense_one():
    def line(n):
        B = np.zeros((n, n, 3))
        for s in range(n):
            B[s, s, 0] = B[max(s - 1, 0), s, 1] = B[min(s + 1, n - 1), s, 2] = 1.0
        return B

    n = 12
    A = [np.eye(n)[:, :, None] * np.ones((1, 1, n)), np.full((2, n, n), 0.5)]
    C = [np.arange(n, dtype=float), np.zeros(2)]
    model = from_pymdp(A, [line(n), line(n)], C)
    assert sp.issparse(model.A) and isinstance(model.B, ColumnTable)
    dense = from_pymdp(A, [line(n), line(n)], C, sparse=False)
    assert isinstance(dense.B, np.ndarray)
    np.testing.assert_allclose(dpefe.dp_efe(model, 4), dpefe.dp_efe(dense, 4), rtol=1e-10, atol=1e-10)
    back = to_pymdp(model, num_states=(n, n), num_controls=(3, 3), num_obs=(n, 2))
    assert_lists_close(back["B"], [line(n), line(n)])


# --------------------------------------------------------------------------------------------- refusals


def _malformed():
    A, B, C, D = random_pymdp(8)
    wrong_A = [A[0], A[1][:, :, :1]]
    unnormalised = [A[0] * 2, A[1]]
    cases = {
        "B given as [U, S, S]": (
            dict(A=[A[0][:, :, 0]], B=[np.moveaxis(random_pymdp(8, (4,), (3,), (4,))[1][0], -1, 0)]),
            "B[0]",
            "U, S, S",
        ),
        "a modality that does not match the factors": (dict(A=wrong_A, B=B), "A[1]", "match the factors"),
        "columns that do not sum to 1": (dict(A=unnormalised, B=B), "A[0]", "sum to 1"),
        "a negative entry": (dict(A=A, B=[B[0], -B[1]]), "B[1]", "negative"),
        "too few axes": (dict(A=A, B=[B[0][:, :, 0], B[1]]), "B[0]", "axes"),
        "NaN in C": (dict(A=A, B=B, C=[C[0], np.full(2, np.nan)]), "C[1]", "NaN"),
        "one C for two modalities": (dict(A=A, B=B, C=[C[0]]), "C", "one vector per modality"),
        "D of the wrong size": (dict(A=A, B=B, D=[D[0], np.ones(3) / 3]), "D[1]", "2 states"),
        "E over the wrong actions": (dict(A=A, B=B, E=np.ones(5) / 5), "E", "6 joint actions"),
        "a dependency out of range": (dict(A=A, B=B, A_dependencies=[[0, 2], [0, 1]]), "A_dependencies[0]", "0..1"),
        "batches that disagree": (
            dict(A=[np.stack([A[0]] * 2), A[1]], B=[np.stack([B[0]] * 3), B[1]]),
            "batch",
            "differ",
        ),
        "no factor": (dict(A=A, B=[]), "B", "at least one"),
    }
    return cases


@pytest.mark.parametrize("case", list(_malformed()))
def test_malformed_input_names_the_field_in_one_line(case):
    kwargs, field, text = _malformed()[case]
    with pytest.raises(ModelError) as err:
        from_pymdp(**kwargs)
    assert err.value.field == field, str(err.value)
    assert text in str(err.value) and "\n" not in str(err.value)


def test_memory_guard_names_the_joint_sizes():
    A, B, C, D = random_pymdp(9, ns=(10, 10), nu=(4, 4), no=(10, 10))
    with pytest.raises(IntractableError) as err:
        from_pymdp(A, B, memory_limit=1e4)
    assert err.value.field == "num_states" and "100 states (10 x 10)" in str(err.value)
    with pytest.raises(IntractableError) as err:
        from_pymdp(A, B, memory_limit=5e5)  # above the floor, below the dense S x S x U
    assert err.value.field == "B" and "U = 16 actions = 4 x 4" in str(err.value) and "\n" not in str(err.value)
    assert from_pymdp(A, B, memory_limit=1e8).num_states == 100
    with pytest.raises(ConfigError, match="shared by every run"):
        from_pymdp([np.stack([a] * 2) for a in A], B, sparse=True)


def test_to_pymdp_refuses_models_that_do_not_factorise():
    rng = np.random.default_rng(10)
    A = np.moveaxis(rng.dirichlet(np.ones(4), size=6), -1, 0)
    B = np.moveaxis(rng.dirichlet(np.ones(6), size=(6, 2)), -1, 0)
    model = GenerativeModel.create(A, B, log_C=rng.normal(size=4), D=rng.dirichlet(np.ones(6)))
    checks = [
        (dict(num_obs=(2, 2), num_states=(3, 2), num_controls=(2, 1)), "A"),
        (dict(num_states=(3, 2), num_controls=(2, 1)), "B"),
    ]
    for sizes, field in checks:
        with pytest.raises(ModelError, match="does not factorise") as err:
            to_pymdp(model, **sizes)
        assert err.value.field == field and str(FACTOR_TOLERANCE)[:5] in str(err.value)
    separable = GenerativeModel.create(A, B, log_C=rng.normal(size=4))
    assert len(to_pymdp(separable, num_obs=(4,))["C"]) == 1
    with pytest.raises(ModelError) as err:
        to_pymdp(separable, num_obs=(2, 2))
    assert err.value.field in ("A", "log_C")
    with pytest.raises(ConfigError, match="multiply to 4"):
        to_pymdp(model, num_states=(2, 2))
    with pytest.raises(ConfigError, match="one number of controls per factor"):
        to_pymdp(model, num_states=(3, 2), num_controls=(2,))
    with pytest.raises(ConfigError, match="form"):
        to_pymdp(model, form="torch")


def test_product_priors_and_preferences_factorise_and_others_do_not():
    A, B, C, D = random_pymdp(11)
    model = from_pymdp(A, B, C, D)
    joint_D = model.D.copy()
    joint_D[:2] = joint_D[1::-1]
    twisted = GenerativeModel.create(model.A, model.B, log_C=model.log_C, D=joint_D)
    with pytest.raises(ModelError) as err:
        to_pymdp(twisted, num_states=NS, num_controls=NU, num_obs=NO)
    assert err.value.field == "D"
    log_C = model.log_C.copy()
    log_C[0] += 1.0
    with pytest.raises(ModelError) as err:
        to_pymdp(GenerativeModel.create(model.A, model.B, log_C=log_C), num_states=NS, num_controls=NU, num_obs=NO)
    assert err.value.field == "log_C"


def test_importing_the_converter_loads_neither_jax_nor_pymdp():
    code = "import sys, dpefe, dpefe._src.pymdp_models; print('jax' in sys.modules, 'pymdp' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


# --------------------------------------------------------------------------------------------- against pymdp


def _single(seed, O=4, S=5, U=3):
    A, B, C, D = random_pymdp(seed, ns=(S,), nu=(U,), no=(O,))
    return A[0], B[0], C[0], D[0]


@pytest.mark.parametrize("seed", range(5))
def test_belief_update_agrees_with_pymdp(seed, x64):
    from pymdp import inference

    jnp = x64.numpy
    A, B, C, D = _single(seed)
    model = from_pymdp(A, B, C, D)
    rng = np.random.default_rng(seed)
    prior = rng.dirichlet(np.ones(5))
    for o in range(4):
        ours = dpefe.infer_states(prior, model.A, o)
        obs = [x64.nn.one_hot(o, 4, dtype=jnp.float64)]
        theirs = inference.update_posterior_states([jnp.asarray(A)], [jnp.asarray(B)], obs, None, prior=[prior])
        np.testing.assert_allclose(ours, np.asarray(theirs[0][-1]), rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_belief_update_agrees_with_pymdp_legacy(seed):
    pytest.importorskip("pymdp")
    from pymdp.legacy import inference, utils

    A, B, C, D = _single(seed)
    for o in range(4):
        theirs = inference.update_posterior_states(utils.to_obj_array(A), [o], prior=utils.to_obj_array(D))
        np.testing.assert_allclose(dpefe.infer_states(D, A, o), theirs[0], rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_one_step_efe_is_minus_utility_minus_state_info_gain(seed, x64):
    """pymdp 1.x's ``neg_efe = utility + info gain`` scores ``qo @ C`` with the raw C; dpefe's ``log_C`` is
    ``log softmax(C)``, so ``G = -neg_efe + logsumexp(C)``."""
    from pymdp import control

    jnp = x64.numpy
    A, B, C, D = _single(seed)
    model = from_pymdp(A, B, C, D)
    qs = np.random.default_rng(seed).dirichlet(np.ones(5))
    G = dpefe.one_step_efe(model, qs)
    arrays = [[jnp.asarray(A)], [jnp.asarray(B)], [jnp.asarray(C)]]
    neg = [
        control.compute_neg_efe_policy([jnp.asarray(qs)], *arrays, None, None, [[0]], [[0]], jnp.array([[u]]))
        for u in range(3)
    ]
    np.testing.assert_allclose(G, -np.asarray(neg) + logsumexp(C), rtol=0, atol=1e-9)
    np.testing.assert_allclose(dpefe.one_step_efe(A, B, None, qs, log_C=C), -np.asarray(neg), rtol=0, atol=1e-9)


def test_joint_one_step_efe_of_two_factors_agrees_with_pymdp(x64):
    """Two factors and one modality: pymdp's factorised EFE at a product belief is the joint one."""
    from pymdp import control

    jnp = x64.numpy
    A, B, C, _ = random_pymdp(12, no=(5,))
    model = from_pymdp(A, B, C)
    rng = np.random.default_rng(12)
    qs = [rng.dirichlet(np.ones(s)) for s in NS]
    G = dpefe.one_step_efe(model, np.outer(*qs).ravel())
    deps = dict(A_dependencies=[[0, 1]], B_dependencies=[[0], [1]])
    arrays = [[jnp.asarray(x) for x in part] for part in (qs, A, B, C)]
    for u in range(6):
        policy = jnp.array([np.unravel_index(u, NU)])
        neg = control.compute_neg_efe_policy(*arrays, None, None, policy_i=policy, **deps)
        assert abs(G[u] - (-float(neg) + logsumexp(C[0]))) < 1e-9


def test_joint_one_step_efe_of_two_modalities_agrees_with_pymdp_legacy():
    """pymdp.legacy scores the joint information gain over modalities, as dpefe does, but adds ``exp(-16)``
    (about 1e-7) inside its logarithms: agreement to 1e-5."""
    pytest.importorskip("pymdp")
    from pymdp.legacy import control, utils

    A, B, C, _ = random_pymdp(13)
    model = from_pymdp(A, B, C)
    rng = np.random.default_rng(13)
    qs = [rng.dirichlet(np.ones(s)) for s in NS]
    G = dpefe.one_step_efe(model, np.outer(*qs).ravel())
    A_, B_, C_, qs_ = (utils.obj_array_from_list(x) for x in (A, B, C, qs))
    for u in range(6):
        qs_pi = control.get_expected_states(qs_, B_, np.array([np.unravel_index(u, NU)]))
        qo_pi = control.get_expected_obs(qs_pi, A_)
        neg = control.calc_expected_utility(qo_pi, C_) + control.calc_states_info_gain(A_, qs_pi)
        assert abs(G[u] + neg) < 1e-5


def test_a_pymdp_agent_built_from_to_pymdp_scores_policies_as_dpefe(x64):
    from pymdp.agent import Agent

    A, B, C, D = random_pymdp(14, no=(5,))
    model = from_pymdp(A, B, C, D)
    agent = Agent(**to_pymdp(model, num_states=NS, num_controls=NU, num_obs=(5,), form="jax"))
    assert agent.num_states == list(NS) and agent.num_controls == list(NU) and agent.policies.num_policies == 6
    qs = [x64.numpy.asarray(d)[None, None] for d in D]  # [batch, time, S_f]
    _, neg_efe = agent.infer_policies(qs)
    G = dpefe.one_step_efe(model, model.D)
    np.testing.assert_allclose(G, -np.asarray(neg_efe[0]), rtol=0, atol=1e-9)  # to_pymdp's C is log softmax(C)


# --------------------------------------------------------------------------------------------- the T-maze

CENTRE, LEFT, RIGHT, CUE = range(4)
NULL, WIN, LOSS = range(3)
TMAZE_OBS = (4, 3, 2)


def tmaze_arrays(reward_probability=0.98):
    """pymdp's classic T-maze: location [centre, left arm, right arm, cue] x context [left-better, right-better];
    modalities location, reward (null, win, loss), cue (left, right); B moves to the location named by the action."""
    A = [np.zeros((4, 4, 2)), np.zeros((3, 4, 2)), np.zeros((2, 4, 2))]
    for context in (0, 1):
        for loc in range(4):
            A[0][loc, loc, context] = 1.0
            if loc in (LEFT, RIGHT):
                paid = loc == LEFT + context
                A[1][WIN, loc, context] = reward_probability if paid else 1 - reward_probability
                A[1][LOSS, loc, context] = 1 - reward_probability if paid else reward_probability
            else:
                A[1][NULL, loc, context] = 1.0
            A[2][:, loc, context] = [1.0 - context, float(context)] if loc == CUE else 0.5
    B_location = np.zeros((4, 4, 4))
    for u in range(4):
        B_location[u, :, u] = 1.0
    B = [B_location, np.eye(2)[:, :, None]]
    C = [np.zeros(4), np.array([0.0, 3.0, -3.0]), np.zeros(2)]
    D = [np.eye(4)[CENTRE], np.full(2, 0.5)]
    return A, B, C, D


def test_tmaze_arrays_are_pymdps():
    pytest.importorskip("pymdp")
    from pymdp.legacy.envs import TMazeEnv

    env = TMazeEnv(reward_probs=[0.98, 0.02])
    A, B, _, _ = tmaze_arrays()
    assert_lists_close(list(env.get_likelihood_dist()), A, atol=1e-15)
    assert_lists_close(list(env.get_transition_dist()), B, atol=0)


def test_tmaze_sophisticated_inference_visits_the_cue_first():
    model = from_pymdp(*tmaze_arrays())
    assert (model.num_states, model.num_obs, model.num_actions) == (8, 24, 4)
    G = dpefe.si_efe(model, model.D, 2)
    assert np.argmin(G) == CUE
    assert G[LEFT] == pytest.approx(G[RIGHT], abs=1e-12)
    assert G[CUE] < G[LEFT] < G[CENTRE]
    assert np.argmin(dpefe.si_efe(model, model.D, 2, prune=False)) == CUE
    at_cue = np.zeros(8)
    at_cue[np.ravel_multi_index((CUE, 0), (4, 2))] = 1.0  # the cue said "left"
    assert np.argmin(dpefe.si_efe(model, at_cue, 2)) == LEFT
    G_dp = dpefe.efe_at_belief(dpefe.dp_efe(model, 2), model.D, 0)
    np.testing.assert_allclose(G_dp, G_dp[0])  # DPEFE values each state by itself: no worth in the cue


def test_tmaze_si_agent_goes_to_the_cue_then_the_arm_it_names():
    model = from_pymdp(*tmaze_arrays())
    agent = dpefe.SIAgent(model, seeds=[0], horizon=2, alpha=100.0)
    obs = lambda loc, reward, cue: [np.ravel_multi_index((loc, reward, cue), TMAZE_OBS)]  # noqa: E731
    agent.reset(obs(CENTRE, NULL, 1))
    assert agent.act()[0] == CUE
    agent.observe([CUE], obs(CUE, NULL, 1), [0.0], [False], [False])  # the cue says "right"
    assert agent.act()[0] == RIGHT


# --------------------------------------------------------------------------------------------- log_C in the API


def _log_c_model(seed=15):
    A, B, C, D = random_pymdp(seed, ns=(4,), nu=(3,), no=(3,))
    return A[0], B[0], softmax_(C[0]), D[0]


def softmax_(x):
    e = np.exp(x - x.max())
    return e / e.sum()


def test_log_C_is_accepted_wherever_C_is():
    A, B, C, D = _log_c_model()
    log_C = np.log(C)
    with_C = GenerativeModel.create(A, B, C, D)
    with_log_C = GenerativeModel.create(A, B, D=D, log_C=log_C)
    np.testing.assert_allclose(with_log_C.log_C, with_C.log_C, rtol=1e-15)
    pairs = [
        (dpefe.dp_efe(A, B, C, 3), dpefe.dp_efe(A, B, None, 3, log_C=log_C), dpefe.dp_efe(with_log_C, 3)),
        (
            dpefe.caif_efe(A, B, C, D, 2).G,
            dpefe.caif_efe(A, B, None, D, 2, log_C=log_C).G,
            dpefe.caif_efe(with_log_C, D, 2).G,
        ),
        (dpefe.si_efe(A, B, C, D, 2), dpefe.si_efe(A, B, None, D, 2, log_C=log_C), dpefe.si_efe(with_log_C, D, 2)),
        (
            dpefe.si_search(A, B, C, D, 2).G_root,
            dpefe.si_search(A, B, None, D, 2, log_C=log_C).G_root,
            dpefe.si_search(with_log_C, D, 2).G_root,
        ),
        (
            dpefe.one_step_efe(A, B, C, D),
            dpefe.one_step_efe(A, B, None, D, log_C=log_C),
            dpefe.one_step_efe(with_log_C, D),
        ),
    ]
    for reference, *others in pairs:
        for other in others:
            np.testing.assert_allclose(other, reference, rtol=1e-12, atol=1e-12)
    shifted = dpefe.one_step_efe(A, B, None, D, log_C=log_C + 5.0)
    np.testing.assert_allclose(shifted, dpefe.one_step_efe(A, B, C, D) - 5.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("agent", ["DPEFEAgent", "SIAgent", "CAIFAgent"])
def test_agents_take_a_model_with_log_C(agent):
    A, B, C, D = _log_c_model()
    model = GenerativeModel.create(A, B, D=D, log_C=np.log(C) + 2.0)
    options = {"horizon": 2}
    runner = getattr(dpefe, agent)(model, seeds=[0, 1], **options)
    assert not runner.learns_goal
    np.testing.assert_allclose(runner.log_C, np.broadcast_to(np.log(C) + 2.0, (2, 3)))
    runner.reset(np.array([0, 1]))
    actions = runner.act()
    assert actions.shape == (2,) and np.all((0 <= actions) & (actions < 3))
    runner.observe(actions, np.array([2, 0]), np.zeros(2), np.zeros(2, bool), np.zeros(2, bool))
    assert runner.act().shape == (2,)


def test_agents_take_a_converted_pymdp_model():
    model = from_pymdp(*tmaze_arrays())
    agent = dpefe.DPEFEAgent(model, seeds=[0], horizon=2)
    agent.reset(np.array([np.ravel_multi_index((CENTRE, NULL, 0), TMAZE_OBS)]))
    assert 0 <= agent.act()[0] < 4
