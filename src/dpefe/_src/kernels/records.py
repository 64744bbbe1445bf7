"""Named records at the boundary of the compiled rollouts: the state an agent hands its compiled loop, as
``typing.NamedTuple``s (numba compiles them as tuples whose fields it reads by position, so the loop unpacks
them in field order). Each array is the agent's own: the loop updates it in place."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["AIFRuns", "DPEFERuns", "DPEFEPlans"]


class AIFRuns(NamedTuple):
    """AIF (T = 1)'s per-run state ``[N]``."""

    t: np.ndarray  # steps taken in the episode
    total_steps: np.ndarray  # steps taken in all (the schedule of the initial alpha)
    drift: np.ndarray  # how far the model's means moved since model_version last changed
    model_version: np.ndarray  # changes when the learned model moved past the replan tolerance
    c: np.ndarray  # [N, O] the goal desirability learned by Z-learning (eq. 36)
    last_obs: np.ndarray  # the outcome of the last step
    last_reward: np.ndarray  # its reward


class DPEFERuns(NamedTuple):
    """DPEFE's per-run state ``[N]``."""

    t: np.ndarray
    total_steps: np.ndarray
    drift: np.ndarray
    model_version: np.ndarray
    log_C: np.ndarray  # [N, O] the log-preference (Algorithm 1's learned goal)
    learned_goal: np.ndarray  # the outcome a run learned as its goal (-1: none)
    doubt: np.ndarray  # visits this episode to the learned goal that did not end it


class DPEFEPlans(NamedTuple):
    """DPEFE's plans and where each run is in its plan."""

    G: np.ndarray  # [N, T, U, S] the plans (eq. 34)
    version: np.ndarray  # [N] the model_version each plan was computed on
    clock: np.ndarray  # [N] decisions taken since the plan followed started
    episode_start: np.ndarray  # [N] bool: the next decision is an episode's first
    deciding: np.ndarray  # [N] bool: the loop stopped the run at a decision whose plan is stale
