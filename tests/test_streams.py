"""dpefe.streams: a row's uniforms do not depend on its batch; categorical sampling by inverse CDF."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import ConfigError
from dpefe._src.seeds import RunSeeds, UniformStreams, as_rows, sample_categorical


def reference_sequence(seed, n):
    """The numbers a row seeded with ``seed`` must hand out: its own generator's stream, in order."""
    return np.random.default_rng(seed).random(n)


# --------------------------------------------------------------------------------------------- UniformStreams


def test_a_row_alone_hands_out_its_generators_stream_across_refills():
    block = 8
    st = UniformStreams([123], block=block)
    sizes = [None, 5, 8, 3, None, 7, 8, 1]
    got = np.concatenate([st.draw(size=k).reshape(-1) for k in sizes])
    assert got.size > 3 * block
    np.testing.assert_array_equal(got, reference_sequence(123, got.size))


def test_a_rows_sequence_is_the_same_whatever_the_batch():
    block = 16
    seeds = [11, 22, 33, 44]
    alone = UniformStreams([33], block=block)
    batch = UniformStreams(seeds, block=block)
    rng = np.random.default_rng(0)
    from_alone, from_batch = [], []
    for _ in range(40):
        k = int(rng.integers(1, block + 1))
        size = None if rng.random() < 0.3 else k
        # the batch draws for a random subset of rows that always includes row 2 (seed 33) ...
        others = rng.choice([0, 1, 3], size=int(rng.integers(0, 4)), replace=False)
        rows = rng.permutation(np.concatenate([others, [2]]).astype(int))
        out = batch.draw(rows, size=size)
        assert out.shape == ((rows.size,) if size is None else (rows.size, size))
        from_batch.append(np.atleast_1d(out[list(rows).index(2)]))
        from_alone.append(np.atleast_1d(alone.draw(size=size)[0]))
        # ... and in between, other rows draw on their own, with other sizes
        if rng.random() < 0.5:
            batch.draw(others, size=int(rng.integers(1, block + 1)))
    a, b = np.concatenate(from_alone), np.concatenate(from_batch)
    assert a.size > 5 * block  # many refills happened
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, reference_sequence(33, a.size))


def test_every_row_of_a_batch_follows_its_own_seed():
    block = 5
    seeds = np.random.SeedSequence(7).spawn(4)
    st = UniformStreams(seeds, block=block)
    draws = [st.draw() for _ in range(3)] + [st.draw(size=4) for _ in range(4)] + [st.draw(np.array([3, 1]))]
    per_row = [[] for _ in range(4)]
    for d in draws[:-1]:
        for r in range(4):
            per_row[r].extend(np.atleast_1d(d[r]))
    per_row[3].append(draws[-1][0])
    per_row[1].append(draws[-1][1])
    for r in range(4):
        want = np.random.default_rng(np.random.SeedSequence(7).spawn(4)[r]).random(len(per_row[r]))
        np.testing.assert_array_equal(per_row[r], want)


def test_draw_with_a_boolean_mask():
    st = UniformStreams([1, 2, 3], block=4)
    out = st.draw(np.array([True, False, True]))
    np.testing.assert_array_equal(out, [reference_sequence(1, 1)[0], reference_sequence(3, 1)[0]])
    nxt = st.draw()
    np.testing.assert_array_equal(
        nxt, [reference_sequence(1, 2)[1], reference_sequence(2, 1)[0], reference_sequence(3, 2)[1]]
    )


def test_draws_are_uniforms_in_unit_interval():
    st = UniformStreams(list(range(3)), block=64)
    x = np.concatenate([st.draw(size=64).ravel() for _ in range(20)])
    assert np.all((x >= 0) & (x < 1))
    assert abs(x.mean() - 0.5) < 5 * np.sqrt(1 / 12 / x.size)


def test_reseed_restarts_only_the_given_rows():
    block = 6
    st = UniformStreams([1, 2, 3], block=block)
    st.draw(size=4)
    st.draw(size=5)  # row buffers refilled
    st.reseed(np.array([0, 2]), [99, 100])
    got = st.draw(size=6)
    np.testing.assert_array_equal(got[0], reference_sequence(99, 6))
    np.testing.assert_array_equal(got[2], reference_sequence(100, 6))
    np.testing.assert_array_equal(got[1], reference_sequence(2, 15)[9:15])
    # and the reseeded rows keep going across refills
    more = np.concatenate([st.draw(np.array([0]), size=5)[0], st.draw(np.array([0]), size=6)[0]])
    np.testing.assert_array_equal(more, reference_sequence(99, 17)[6:])


def test_draw_refuses_more_than_a_block():
    st = UniformStreams([0], block=4)
    with pytest.raises(ValueError, match="size"):
        st.draw(size=5)


def test_streams_need_a_row():
    with pytest.raises(ValueError, match="seeds"):
        UniformStreams([])


def test_as_rows():
    np.testing.assert_array_equal(as_rows(None, 3), [0, 1, 2])
    np.testing.assert_array_equal(as_rows(np.array([False, True, True]), 3), [1, 2])
    np.testing.assert_array_equal(as_rows(np.array([[2], [0]]), 3), [2, 0])
    with pytest.raises(ValueError):
        as_rows(np.array([True, False]), 3)


def test_run_seed_children_are_the_spawned_children_and_independent():
    run = RunSeeds(5)
    env, agent = np.random.SeedSequence(5).spawn(2)
    assert run.env.spawn_key == env.spawn_key == (0,) and run.agent.spawn_key == agent.spawn_key == (1,)
    assert run.prior.spawn_key == (2,)
    draws = [np.random.default_rng(s).random() for s in (run.env, run.agent, run.prior)]
    assert draws[:2] == [np.random.default_rng(env).random(), np.random.default_rng(agent).random()]
    assert len(set(draws)) == 3
    assert RunSeeds(5).env_int == int(env.generate_state(1, dtype=np.uint32)[0])
    nested = RunSeeds(run.agent)
    assert nested.prior.spawn_key == (1, 2)


def test_run_seeds_refuse_an_unknown_child():
    with pytest.raises(ConfigError, match="seed child"):
        RunSeeds(1).child("noise")


# --------------------------------------------------------------------------------------------- sample_categorical


def test_sample_categorical_never_returns_zero_weight_and_matches_frequencies():
    p = np.array([0.0, 0.1, 0.0, 0.35, 0.05, 0.5, 0.0])
    n = 200_000
    u = np.random.default_rng(0).random(n)
    idx = sample_categorical(np.broadcast_to(p, (n, p.size)), u)
    assert idx.shape == (n,)
    assert not np.any(p[idx] == 0)
    freq = np.bincount(idx, minlength=p.size) / n
    se = np.sqrt(p * (1 - p) / n)
    assert np.all(np.abs(freq - p) <= 5 * se)


def test_sample_categorical_unnormalised_weights():
    w = np.array([2.0, 0.0, 6.0])  # p = [.25, 0, .75]
    u = np.array([0.0, 0.2499, 0.25, 0.9999999999])
    np.testing.assert_array_equal(sample_categorical(np.broadcast_to(w, (4, 3)), u), [0, 0, 2, 2])


def test_sample_categorical_edges_at_zero_and_near_one():
    p = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.5, 0.5, 0.0], [0.3, 0.0, 0.0, 0.7]])
    np.testing.assert_array_equal(sample_categorical(p, np.zeros(3)), [2, 1, 0])
    below_one = np.nextafter(1.0, 0.0)
    np.testing.assert_array_equal(sample_categorical(p, np.full(3, below_one)), [2, 2, 3])
    # a zero weight in the middle at the exact boundary of the cumulative sum is skipped
    q = np.array([0.25, 0.0, 0.75])
    assert sample_categorical(q, np.array(0.25)) == 2


def test_sample_categorical_inverse_cdf_boundaries():
    p = np.array([0.25, 0.25, 0.5])
    u = np.array([0.0, 0.24, 0.25, 0.49, 0.5, 0.99])
    np.testing.assert_array_equal(sample_categorical(np.broadcast_to(p, (6, 3)), u), [0, 0, 1, 1, 2, 2])
