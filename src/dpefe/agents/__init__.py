"""Agents: one batched protocol (:class:`Agent`) for active-inference agents and RL baselines."""

from .active_inference import ActiveInferenceAgent, Refresh
from .aif import AIFT1Agent, PreferenceMap
from .base import Agent
from .baselines import DynaQAgent, QLearningAgent, RandomAgent
from .dpefe import BeyondHorizon, DPEFEAgent, Replan
from .forward import CAIFAgent, SIAgent

#: Every agent by its command-line name, in the order ``dpefe list`` shows them.
AGENTS: dict[str, type[Agent]] = {
    cls.name: cls for cls in (DPEFEAgent, AIFT1Agent, CAIFAgent, SIAgent, QLearningAgent, DynaQAgent, RandomAgent)
}

__all__ = [
    "AGENTS",
    "Agent",
    "ActiveInferenceAgent",
    "AIFT1Agent",
    "BeyondHorizon",
    "CAIFAgent",
    "DPEFEAgent",
    "DynaQAgent",
    "PreferenceMap",
    "QLearningAgent",
    "RandomAgent",
    "Refresh",
    "Replan",
    "SIAgent",
]
