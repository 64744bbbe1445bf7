"""SI-DPEFE: sophisticated inference to a small depth, with DPEFE leaves (:mod:`dpefe._src.planning.si_dpefe`).

The agent is a DPEFE agent whose action values are refined by a tree search. Its plans ``G_dp [T, U, S]`` are
made as :class:`~dpefe._src.agents.dpefe.DPEFEAgent` makes them (once per episode by default, or whenever the
model changed: ``replan``), and at decision ``k`` of a plan it searches the tree of actions and observations
from its belief to the depth ``K = min(depth, T - k)``, whose leaves read the plan at decision ``k + K``::

    P(u) = softmax(log E - alpha * G(u)),   G = si_dpefe_search(model, qs, T - k, depth=K, dp_plan=G_dp[k:]).G_root

so a plan costs one DPEFE table and a decision one tree of depth ``K`` (``depth=0`` is the DPEFE agent, a
``depth`` of ``T`` sophisticated inference). The tree reads the run's current model as dense arrays.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from .. import checks
from ..errors import ConfigError
from ..model import GenerativeModel
from ..planning.sophisticated import search
from ..planning.terms import FirstStep
from ..seeds import SeedLike
from ..threads import small_products
from .dpefe import DPEFEAgent, DPEFEConfig
from .forward import SearchOptions

__all__ = ["SIDPEFEAgent", "SIDPEFEConfig"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class SIDPEFEConfig(SearchOptions, DPEFEConfig):
    """Settings of :class:`SIDPEFEAgent`: those of :class:`~dpefe._src.agents.dpefe.DPEFEConfig` (``horizon``
    ``T`` = 80, ``gamma``, ``ambiguity``, ``replan``, ``beyond_horizon``, ``novelty``, ...), the search's
    (:class:`~dpefe._src.agents.forward.SearchOptions`: ``prune`` and its thresholds, ``memory_limit``, ``force``)
    and

    Attributes:
        depth: ``K`` in ``0..T``, the decisions searched as a tree before the DPEFE leaves (default 2).
    """

    depth: int = 2

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.settle(self, "depth", checks.whole_number("depth", self.depth, high=self.horizon))
        self.settings()


class SIDPEFEAgent(DPEFEAgent):
    """Sophisticated inference to depth ``K`` with DPEFE leaves (module docstring).

    Args:
        model: the generative model; its learned parts are priors (see :class:`ActiveInferenceAgent`).
        seeds: one seed per run.
        config: an :class:`SIDPEFEConfig`; ``**options`` replace its fields (``depth=3``, ...).
    """

    name = "si-dpefe"
    summary = "SI-DPEFE: sophisticated inference to depth K (default 2) with DPEFE leaves for the rest of T = 80"
    Config = SIDPEFEConfig
    config: SIDPEFEConfig

    def __init__(
        self, model: GenerativeModel, *, seeds: Sequence[SeedLike], config: SIDPEFEConfig | None = None, **options
    ) -> None:
        super().__init__(model, seeds=seeds, config=config, **options)
        self._settings = self.config.settings()

    @classmethod
    def reference(cls, *args, **kwargs) -> DPEFEAgent:
        """Refused: the published code has no such agent."""
        raise ConfigError("preset", f"the published code has no {cls.name!r} agent; use --preset paper")

    def _first_step(self, n: int, log_C: np.ndarray) -> FirstStep:
        """The tree's first step, from the belief (DPEFE's, at ``depth=0``)."""
        if self.config.depth == 0:
            return self._plan_first_step(n, log_C)
        return self._belief_first_step(n, log_C)

    def _plan_values(self, rows: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """``[k, U]``: at decision ``steps[i]`` of its plan, the tree search of depth ``K`` from each row's belief
        with the plan's decision ``steps[i] + K`` at the leaves (none when the search reaches the plan's end)."""
        T, depth = self.horizon, self.config.depth
        out = np.empty((rows.size, self.num_actions))
        with small_products():
            for i, n, A, B, novelty in self.run_models(rows):
                k = int(steps[i])
                K = min(depth, T - k)
                tail = self._G[n, k + K] if k + K < T else None
                out[i] = search(A, B, self.log_C[n], self.qs[n], K, self._settings, novelty=novelty, tail=tail).G_root
        return out
