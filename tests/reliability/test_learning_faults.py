"""The learning faults of the reliability issue: a learned A's means follow its counts from the first belief of an
episode on."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import Dirichlet, DPEFEAgent, GenerativeModel, dirichlet_mean


@pytest.mark.parametrize("refresh", ["step", "episode"])
def test_the_mean_of_a_learned_A_follows_its_counts_after_reset(refresh):
    rng = np.random.default_rng(0)
    S, U = 60, 4
    B = np.zeros((S, S, U))
    for u in range(U):  # deterministic moves: the belief leaves the start state's columns after one step
        B[(np.arange(S) + u + 1) % S, np.arange(S), u] = 1.0
    a = Dirichlet.from_counts(np.eye(S) * 5.0 + 0.01 * rng.uniform(size=(S, S)), ndim=2)
    model = GenerativeModel.create(a, B, log_C=np.zeros(S))
    agent = DPEFEAgent(model, seeds=[0, 1], horizon=3, refresh=refresh, engine="dense")
    agent.reset(np.array([3, 7]))
    after_reset = np.abs(agent.A - dirichlet_mean(agent.a, axis=-2)).max()
    agent.observe(agent.act(), np.array([5, 9]), [0.0, 0.0], [False, False], [False, False])
    stale = np.abs(agent.A - dirichlet_mean(agent.a, axis=-2)).max()
    if refresh == "step":
        assert after_reset < 1e-12 and stale < 1e-12
    else:  # refreshed at the end of each episode (Algorithm 1)
        agent.end_episode()
        assert np.abs(agent.A - dirichlet_mean(agent.a, axis=-2)).max() < 1e-12
