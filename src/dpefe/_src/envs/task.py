"""What an experiment needs of a task (:class:`Task`), whichever its kind: the grid worlds (:class:`~dpefe.GridTask`),
your own model and the T-maze (:class:`~dpefe.TabularTask`) and Gymnasium ids (:class:`~dpefe.GymTask`).

A task gives its sizes and time-out, ``N`` copies as a vector env with autoreset disabled, the agents' true model
and their learned-model prior, and its settings as stored. It also declares what the runner and the experiment
would otherwise have to guess from its type: its name in the store, whether agents learning ``B`` learn its
terminal states as absorbing, whether its description names every setting, and, for the grid worlds, what the
published code's agents (the reference preset) are set up with.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

from ..model import GenerativeModel

__all__ = ["Task", "ReferenceMaze", "TaskBeyondThePaper"]


class ReferenceMaze(NamedTuple):
    """A grid task as the published code's scripts see it, which is what the reference preset's agents need.

    Attributes:
        name: the maze's name (``"maze-11x11"``, ...): which published script's settings apply.
        goal: the goal's state, which the published DPEFE is told.
        goal_change_every: ``K``, the goal moves every ``K`` episodes (None: never).
    """

    name: str
    goal: int
    goal_change_every: int | None


class Task(Protocol):
    """What an experiment needs of a task.

    Attributes:
        name: the task's name (``"maze-11x11"``, ``"tmaze"``, ``"gym:FrozenLake-v1"``, a model file's stem).
        label: the experiment's default name in the store: ``name`` and the settings that tell the task's variants
            apart (a maze's noise and goal change, ``"maze-11x11-deterministic"``).
        num_states, num_observations, num_actions: ``S``, ``O``, ``U``.
        max_steps: the time-out.
        default_model: ``"true"`` or ``"learned"``, what the agents with a generative model get unless told.
        learn_terminal: what agents learning ``B`` take for their ``learn_terminal``: whether they learn each
            terminal state they reach as absorbing (the mazes: no, as the paper's agents).
        fully_described: whether :meth:`describe` names every setting of the task (the mazes), so that the stored
            configuration adds no options and names the model kind only when it is not ``default_model``, as the
            stores written before the other tasks; elsewhere :meth:`describe` holds a digest of the task's numbers
            and the options and the model kind are stored beside it.
        reference_maze: what the published code's agents are set up with on this task (None: the published code
            has no agents for it, so the reference preset does not apply).
    """

    name: str
    label: str
    num_states: int
    num_observations: int
    num_actions: int
    max_steps: int
    default_model: str
    learn_terminal: bool
    fully_described: bool
    reference_maze: ReferenceMaze | None

    def make_vector_env(self, num_envs: int) -> Any:
        """``num_envs`` copies stepped together, autoreset disabled."""
        ...

    def true_model(self) -> GenerativeModel:
        """The task's true model, as the agents get it with ``model="true"`` (with the task's preference, if any)."""
        ...

    def learned_model(self, epsilon: float) -> GenerativeModel:
        """The agents' prior with ``model="learned"``: ``B`` a flat Dirichlet prior of ``epsilon`` per entry."""
        ...

    def describe(self) -> dict[str, Any]:
        """The task's settings, as stored with an experiment."""
        ...


class TaskBeyondThePaper:
    """What every task other than the paper's grid worlds declares (:class:`Task`): it is stored under its name,
    agents learning ``B`` learn its terminal states as absorbing (an episode ends on entering one, so a learned
    ``B`` would never see what follows it), :meth:`Task.describe` holds a digest of its numbers, and the published
    code has no agents for it."""

    learn_terminal = True
    fully_described = False
    reference_maze = None

    @property
    def label(self) -> str:
        return self.name
