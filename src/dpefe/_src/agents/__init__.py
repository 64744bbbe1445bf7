"""Agents: one batched protocol (:class:`~dpefe._src.agents.protocol.Agent`) for active-inference agents and RL
baselines, and the registry of their command-line names."""

from .aif import AIFT1Agent
from .baselines import DynaQAgent, QLearningAgent, RandomAgent
from .dpefe import DPEFEAgent
from .forward import CAIFAgent, SIAgent
from .protocol import Agent
from .si_dpefe import SIDPEFEAgent

#: Every agent by its command-line name, in the order ``dpefe list`` shows them.
AGENTS: dict[str, type[Agent]] = {
    cls.name: cls
    for cls in (DPEFEAgent, AIFT1Agent, CAIFAgent, SIAgent, SIDPEFEAgent, QLearningAgent, DynaQAgent, RandomAgent)
}

__all__ = ["AGENTS"]
