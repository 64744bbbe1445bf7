"""The grid worlds as Gymnasium environments. Importing this module imports gymnasium and registers the ids.

- :class:`GridWorldEnv`: one copy of a task as a ``gymnasium.Env`` (``check_env`` passes for every id);
- :class:`GridWorldVectorEnv`: N copies stepped at once (autoreset disabled, ``reset_mask``);
- :func:`make_vector_env`: ``GridWorldVectorEnv(paper_task(maze, ...), num_envs)``;
- :data:`ENV_IDS`: the registered ids ``dpefe/Maze{11x11,21x21,31x31}{variant}-v0`` (variants ``""``,
  ``"-Stochastic"``, ``"-Reference"``, ``"-Stochastic-GoalChange"``, ``"-Reference-GoalChange"``);
  ``gymnasium.make_vec(id, n)`` gives the vector env.

The mazes and the rules (:class:`~dpefe.Maze`, :class:`~dpefe.GridTask`, :func:`~dpefe.paper_task`) need no
gymnasium and live in :mod:`dpefe` itself.
"""

from ._src.envs.gym_env import GridWorldEnv
from ._src.envs.registration import make_vector_env, register_envs
from ._src.envs.vector import GridWorldVectorEnv

#: The registered Gymnasium ids.
ENV_IDS: tuple[str, ...] = register_envs()

__all__ = ["ENV_IDS", "GridWorldEnv", "GridWorldVectorEnv", "make_vector_env"]
