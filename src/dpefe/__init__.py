"""dpefe: active-inference agents in discrete (PO)MDPs with fast planning.

The system of *On efficient computation in active inference* (Paul, Sajid, Da Costa, Razi, 2023): generative
models, belief updating and Dirichlet learning; planning by DPEFE (expected free energy by backward induction),
sophisticated inference and classical active inference; the AIF (T = 1) agent with learned preferences; Q-learning,
Dyna-Q and random baselines; the paper's grid worlds, and a runner that reproduces its simulations.

Array convention: ``A[o, s]``, ``B[s', s, u]``, ``C[o]``, ``D[s]``, ``E[u]``, ``G[k, u, s]``, with optional leading
batch axes for independent runs (``docs/conventions.md``).

Every public name is here and in the table of ``docs/api.md``; everything under ``dpefe._src`` is private. The
Gymnasium environments live in :mod:`dpefe.envs` (importing it imports gymnasium and registers their ids); they,
and the experiment runner that steps them, load on first use, so ``import dpefe`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

from ._src.agents import AGENTS
from ._src.agents.active_inference import ActiveInferenceAgent, ActiveInferenceConfig, Refresh
from ._src.agents.aif import AIFConfig, AIFT1Agent, PreferenceMap
from ._src.agents.baselines import DynaQAgent, DynaQConfig, QLearningAgent, QLearningConfig, RandomAgent, TieBreak
from ._src.agents.dpefe import BeyondHorizon, DPEFEAgent, DPEFEConfig, Replan
from ._src.agents.engines import Engine
from ._src.agents.forward import CAIFAgent, CAIFConfig, SIAgent, SIConfig
from ._src.agents.protocol import Agent, AgentConfig, Decision
from ._src.agents.saving import load_agent
from ._src.agents.si_dpefe import SIDPEFEAgent, SIDPEFEConfig
from ._src.envs.grid import GridTask, paper_task
from ._src.envs.maze import MAZE_NAMES, Maze, load_maze
from ._src.envs.rules import ACTION_NAMES, EAST, NORTH, SOUTH, WEST, Noise, Variant
from ._src.errors import ConfigError, ExperimentFailed, InputError, IntractableError, ModelError
from ._src.maths import LOG_FLOOR
from ._src.model import Dirichlet, FullyObserved, GenerativeModel
from ._src.planning.classical import PolicyEFE, caif_efe, policy_posterior
from ._src.planning.dp import dp_efe, efe_at_belief
from ._src.planning.one_step import one_step_efe
from ._src.planning.si_dpefe import si_dpefe_efe, si_dpefe_search
from ._src.planning.sophisticated import SearchTree, si_efe, si_search
from ._src.public import (
    dirichlet_mean,
    entropy,
    first_action_marginal,
    infer_states,
    kl_divergence,
    log_stable,
    predict_states,
    softmax,
    update_desirability,
    z_learning_rate,
)
from ._src.pymdp_models import from_pymdp, to_pymdp
from ._src.seeds import RunSeeds
from ._src.threads import get_threads, set_threads
from ._src.version import __version__

#: Public names that load a heavier module on first use: ``name -> (module, attribute)``.
_LAZY: dict[str, tuple[str, str]] = {
    "GridWorldEnv": ("dpefe.envs", "GridWorldEnv"),
    "GridWorldVectorEnv": ("dpefe.envs", "GridWorldVectorEnv"),
    "make_vector_env": ("dpefe.envs", "make_vector_env"),
    "ENV_IDS": ("dpefe.envs", "ENV_IDS"),
    "TabularTask": ("dpefe._src.envs.tabular", "TabularTask"),
    "tmaze_model": ("dpefe._src.envs.tmaze", "tmaze_model"),
    "tmaze_task": ("dpefe._src.envs.tmaze", "tmaze_task"),
    "GymTask": ("dpefe._src.envs.gym_tasks", "GymTask"),
    "MiniGridDiscrete": ("dpefe._src.envs.minigrid", "MiniGridDiscrete"),
    "task_optimum": ("dpefe._src.envs.optimum", "task_optimum"),
    "Optimum": ("dpefe._src.envs.optimum", "Optimum"),
    "ModelKind": ("dpefe._src.experiments.agents", "ModelKind"),
    "Preset": ("dpefe._src.experiments.agents", "Preset"),
    "build_agent": ("dpefe._src.experiments.agents", "build_agent"),
    "Experiment": ("dpefe._src.experiments.config", "Experiment"),
    "GoalChange": ("dpefe._src.experiments.config", "GoalChange"),
    "CATALOGUE": ("dpefe._src.experiments.catalogue", "CATALOGUE"),
    "paper_experiments": ("dpefe._src.experiments.catalogue", "paper_experiments"),
    "Backend": ("dpefe._src.experiments.backends", "Backend"),
    "reproduce": ("dpefe._src.experiments.reproduction", "reproduce"),
    "write_report": ("dpefe._src.experiments.report", "write_report"),
    "export_csv": ("dpefe._src.experiments.export", "export_csv"),
    "run_experiment": ("dpefe._src.experiments.orchestration", "run_experiment"),
    "run_seeds": ("dpefe._src.experiments.runner", "run_seeds"),
    "run_batch": ("dpefe._src.experiments.runner", "run_batch"),
    "RunResult": ("dpefe._src.experiments.results", "RunResult"),
    "ResultsStore": ("dpefe._src.experiments.store", "ResultsStore"),
    "EpisodeRow": ("dpefe._src.experiments.results", "EpisodeRow"),
    "FinishedEpisode": ("dpefe._src.experiments.progress", "FinishedEpisode"),
    "AgentSummary": ("dpefe._src.experiments.summary", "AgentSummary"),
    "summarise": ("dpefe._src.experiments.summary", "summarise"),
    "Trace": ("dpefe._src.experiments.trace", "Trace"),
    "trace": ("dpefe._src.experiments.trace", "trace"),
    "trace_unit": ("dpefe._src.experiments.trace", "trace_unit"),
    "load_trace": ("dpefe._src.experiments.trace", "load_trace"),
    "write_animation": ("dpefe._src.experiments.animation", "write_animation"),
    "frame_strip": ("dpefe._src.experiments.animation", "frame_strip"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attribute = _LAZY[name]
        value = getattr(importlib.import_module(module), attribute)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dpefe' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "ACTION_NAMES",
    "get_threads",
    "set_threads",
    "from_pymdp",
    "to_pymdp",
    "si_dpefe_efe",
    "si_dpefe_search",
    "SIDPEFEAgent",
    "SIDPEFEConfig",
    "TabularTask",
    "tmaze_model",
    "tmaze_task",
    "GymTask",
    "MiniGridDiscrete",
    "task_optimum",
    "Optimum",
    "ModelKind",
    "AGENTS",
    "AIFConfig",
    "AIFT1Agent",
    "ActiveInferenceAgent",
    "ActiveInferenceConfig",
    "Agent",
    "Decision",
    "AgentConfig",
    "AgentSummary",
    "BeyondHorizon",
    "CAIFAgent",
    "CAIFConfig",
    "ConfigError",
    "DPEFEAgent",
    "DPEFEConfig",
    "Dirichlet",
    "DynaQAgent",
    "DynaQConfig",
    "EAST",
    "ENV_IDS",
    "Engine",
    "EpisodeRow",
    "FinishedEpisode",
    "FullyObserved",
    "GenerativeModel",
    "GridTask",
    "GridWorldEnv",
    "GridWorldVectorEnv",
    "InputError",
    "IntractableError",
    "ExperimentFailed",
    "LOG_FLOOR",
    "MAZE_NAMES",
    "Maze",
    "ModelError",
    "NORTH",
    "Noise",
    "PolicyEFE",
    "PreferenceMap",
    "Preset",
    "QLearningAgent",
    "QLearningConfig",
    "RandomAgent",
    "Refresh",
    "Replan",
    "ResultsStore",
    "Experiment",
    "GoalChange",
    "CATALOGUE",
    "paper_experiments",
    "Backend",
    "reproduce",
    "write_report",
    "export_csv",
    "RunResult",
    "RunSeeds",
    "SIAgent",
    "SIConfig",
    "SOUTH",
    "SearchTree",
    "TieBreak",
    "Variant",
    "WEST",
    "__version__",
    "build_agent",
    "caif_efe",
    "dirichlet_mean",
    "dp_efe",
    "efe_at_belief",
    "entropy",
    "first_action_marginal",
    "infer_states",
    "kl_divergence",
    "load_agent",
    "load_maze",
    "log_stable",
    "make_vector_env",
    "one_step_efe",
    "paper_task",
    "policy_posterior",
    "predict_states",
    "run_batch",
    "run_experiment",
    "run_seeds",
    "si_efe",
    "si_search",
    "softmax",
    "summarise",
    "Trace",
    "trace",
    "trace_unit",
    "load_trace",
    "write_animation",
    "frame_strip",
    "update_desirability",
    "z_learning_rate",
]
