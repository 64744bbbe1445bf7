"""dpefe: active-inference agents in discrete (PO)MDPs with fast planning.

The system of *On efficient computation in active inference* (Paul, Sajid, Da Costa, Razi, 2023): generative
models, belief updating and Dirichlet learning; planning by DPEFE (expected free energy by backward induction),
sophisticated inference and classical active inference; the AIF (T = 1) agent with learned preferences; Q-learning,
Dyna-Q and random baselines; the paper's grid worlds.

Array convention: ``A[o, s]``, ``B[s', s, u]``, ``C[o]``, ``D[s]``, ``E[u]``, ``G[k, u, s]``, with optional leading
batch axes for independent runs.
"""

from .agents import (
    AGENTS,
    Agent,
    AIFT1Agent,
    CAIFAgent,
    DPEFEAgent,
    DynaQAgent,
    QLearningAgent,
    RandomAgent,
    SIAgent,
)
from .envs import GridTask, GridWorldEnv, GridWorldVectorEnv, Maze, load_maze, paper_task
from .errors import ConfigError, InputError, IntractableError, ModelError
from .inference import infer_states, predict_states
from .learning import (
    likelihood_count_update,
    transition_count_update,
    update_desirability,
    z_learning_rate,
)
from .maths import dirichlet_mean, entropy, kl_divergence, log_stable, softmax
from .model import GenerativeModel
from .planning.classical import caif_efe
from .planning.dp import dp_efe, efe_at_belief
from .planning.one_step import one_step_efe_at_belief
from .planning.sophisticated import si_efe

__version__ = "0.1.0"

__all__ = [
    "AGENTS",
    "AIFT1Agent",
    "Agent",
    "CAIFAgent",
    "ConfigError",
    "DPEFEAgent",
    "DynaQAgent",
    "GenerativeModel",
    "GridTask",
    "GridWorldEnv",
    "GridWorldVectorEnv",
    "InputError",
    "IntractableError",
    "Maze",
    "ModelError",
    "QLearningAgent",
    "RandomAgent",
    "SIAgent",
    "caif_efe",
    "dirichlet_mean",
    "dp_efe",
    "efe_at_belief",
    "entropy",
    "infer_states",
    "kl_divergence",
    "likelihood_count_update",
    "load_maze",
    "log_stable",
    "one_step_efe_at_belief",
    "paper_task",
    "predict_states",
    "si_efe",
    "softmax",
    "transition_count_update",
    "update_desirability",
    "z_learning_rate",
    "__version__",
]
