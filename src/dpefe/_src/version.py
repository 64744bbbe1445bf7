"""The package version."""

__version__ = "0.2.0"

#: What the package computes, as a number stored with every unit's configuration: raised by every change that alters
#: the rows a run stores (an agent's rule, an environment's, a preset's setting), so that a store refuses to count
#: runs made by code that computed otherwise as done. 2: the reference preset's AIF goal desirability exp(1) and its
#: time-out learning as the published loops.
BEHAVIOUR = 2

#: Agents whose rows changed since :data:`BEHAVIOUR` while every other agent's stayed: their units store
#: ``"BEHAVIOUR.revision"``, so only their runs are refused as made by other code. 1 (si, caif, si-dpefe): the
#: forward planners read the engine's own transitions (sparse, a flat background for a learned ``B``) and run on
#: the sparse engine when the likelihood is known, so their sums round otherwise.
REVISIONS: dict[str, int] = {"si": 1, "caif": 1, "si-dpefe": 1}


def behaviour(agent: str) -> int | str:
    """What ``agent``'s stored runs were computed by: :data:`BEHAVIOUR`, with the agent's revision if it has one."""
    return f"{BEHAVIOUR}.{REVISIONS[agent]}" if agent in REVISIONS else BEHAVIOUR
