"""The package version."""

__version__ = "0.2.0"

#: What the package computes, as a number stored with every unit's configuration: raised by every change that alters
#: the rows a run stores (an agent's rule, an environment's, a preset's setting), so that a store refuses to count
#: runs made by code that computed otherwise as done. 2: the reference preset's AIF goal desirability exp(1) and its
#: time-out learning as the published loops.
BEHAVIOUR = 2
