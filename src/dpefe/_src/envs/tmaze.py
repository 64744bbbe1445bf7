"""The T-maze: the classic task where information is worth seeking (a hidden context, revealed by a cue).

Locations ``centre = 0``, ``cue = 1``, ``left = 2``, ``right = 3``; the hidden context says which arm pays
(``0``: the left arm, ``1``: the right arm). States ``s = 2 * location + context`` (8 states); the episode starts at
the centre with the context uniform (``D``).

Actions name the location to go to (``u = 0..3``). From the centre or the cue the agent moves there; the two
reward arms are absorbing (every action stays).

Observations (7): ``0`` centre; ``1`` the cue says "left", ``2`` it says "right" (it tells the truth with
probability ``validity``); ``3`` left arm, won; ``4`` left arm, lost; ``5`` right arm, won; ``6`` right arm,
lost. The likelihood ``A`` and the transitions ``B`` are known.

Preference: ``log C = +precision`` for the two "won" observations, ``-precision`` for the two "lost" ones and 0
for the rest (default precision 3, as pymdp's T-maze demo). Entering the paying arm pays reward 1 and counts as
reaching the goal; entering the other arm pays -1; both end the episode, and the time-out (default 4 steps)
truncates an episode that never enters an arm.

The picture (:func:`tmaze_picture`, ``render_mode="rgb_array"`` of ``dpefe/TMaze-v0``) is the T: the left arm,
the centre and the right arm in a row, the cue below the centre; the arm that pays in the true context green, the
other red, the cue yellow.

DPEFE values each state by itself, so under a belief it weighs "go to the cue" and "stay at the centre" alike and
guesses an arm; sophisticated inference (and ``si-dpefe``) sees that the cue resolves the context and visits it
first.
"""

from __future__ import annotations

import numpy as np

from .. import checks
from ..errors import ConfigError
from ..model import GenerativeModel
from .picture import CUE, FAILURE, FREE, GOAL, WALL, TaskPicture
from .tabular import TabularTask

__all__ = ["tmaze_model", "tmaze_task", "tmaze_picture", "TMAZE_LOCATIONS", "TMAZE_OBSERVATIONS"]

TMAZE_LOCATIONS = ("centre", "cue", "left", "right")
TMAZE_OBSERVATIONS = ("centre", "cue-left", "cue-right", "left-won", "left-lost", "right-won", "right-lost")
_CENTRE, _CUE, _LEFT, _RIGHT = range(4)
#: Each location's cell in the picture: the arms and the centre in row 0, the cue under the centre.
_CELLS = {_LEFT: (0, 0), _CENTRE: (0, 1), _RIGHT: (0, 2), _CUE: (1, 1)}


def tmaze_model(validity: float = 1.0, *, precision: float = 3.0) -> GenerativeModel:
    """The T-maze's true model: ``A [7, 8]``, ``B [8, 8, 4]``, ``log C [7]``, ``D [8]`` (see the module docstring).

    Args:
        validity: probability that the cue tells the paying arm (in ``[0.5, 1]``; 0.5 is an uninformative cue).
        precision: ``log C`` of a won outcome (``-precision`` for a lost one).
    """
    v = checks.probability("validity", validity)
    if v < 0.5:
        raise ConfigError("validity", f"expected a cue validity in [0.5, 1], got {validity!r}")
    c = checks.positive("precision", precision)
    A = np.zeros((7, 8))
    B = np.zeros((8, 8, 4))
    for context in (0, 1):
        A[0, 2 * _CENTRE + context] = 1.0
        A[1 + context, 2 * _CUE + context] = v
        A[2 - context, 2 * _CUE + context] += 1.0 - v
        A[3 + context, 2 * _LEFT + context] = 1.0  # won at the left arm when it pays (context 0)
        A[6 - context, 2 * _RIGHT + context] = 1.0  # won at the right arm when it pays (context 1)
        for location in range(4):
            s = 2 * location + context
            for u in range(4):
                target = location if location in (_LEFT, _RIGHT) else u
                B[2 * target + context, s, u] = 1.0
    log_C = np.array([0.0, 0.0, 0.0, c, -c, c, -c])
    D = np.zeros(8)
    D[[2 * _CENTRE, 2 * _CENTRE + 1]] = 0.5
    return GenerativeModel.create(A, B, D=D, log_C=log_C)


def tmaze_picture() -> TaskPicture:
    """The T-maze drawn as a ``2 x 3`` grid (see the module docstring): a scene per context, state
    ``2 * location + context`` in its location's cell; states named ``"cue, left pays"`` etc."""
    scenes = np.empty((2, 2, 3, 3), dtype=np.uint8)
    scenes[:] = WALL
    labels = np.full((2, 3), "", dtype=object)
    for location, cell in _CELLS.items():
        scenes[(slice(None), *cell)] = CUE if location == _CUE else FREE
        labels[cell] = TMAZE_LOCATIONS[location]
    scenes[0, 0, 0], scenes[0, 0, 2] = GOAL, FAILURE  # context 0: the left arm pays
    scenes[1, 0, 0], scenes[1, 0, 2] = FAILURE, GOAL
    states = [(location, context) for location in range(4) for context in (0, 1)]
    return TaskPicture(
        scenes,
        scene=np.array([context for _, context in states]),
        cells=np.array([_CELLS[location] for location, _ in states]),
        labels=labels,
        state_names=tuple(f"{TMAZE_LOCATIONS[loc]}, {('left', 'right')[ctx]} pays" for loc, ctx in states),
        observation_names=TMAZE_OBSERVATIONS,
        action_names=tuple(f"to {name}" for name in TMAZE_LOCATIONS),
    )


def tmaze_task(validity: float = 1.0, *, precision: float = 3.0, max_steps: int = 4) -> TabularTask:
    """The T-maze as a task: the paying arm (states 4 and 7) is the goal, reward 1; the other arm -1."""
    rewards = np.zeros(8)
    paying, other = [2 * _LEFT + 0, 2 * _RIGHT + 1], [2 * _LEFT + 1, 2 * _RIGHT + 0]
    rewards[paying], rewards[other] = 1.0, -1.0
    return TabularTask.create(
        tmaze_model(validity, precision=precision),
        goals=paying,
        terminal=paying + other,
        rewards=rewards,
        max_steps=max_steps,
        name="tmaze",
        picture=tmaze_picture(),
    )
