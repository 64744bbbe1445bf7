"""Compiled kernels (numba) of the hot loops: agent steps on sparse models, DPEFE's backward recursion on column
tables, the grid world's step, the random streams, the tabular baselines, the agents' bookkeeping rules and the
rollouts that chain them.

The maths kernels (``beliefs``, ``efe``, ``plan``, ``novelty``) transcribe equations that the dense path implements
in numpy; the tests check that both give the same numbers. The agents' rules (``rules``: drift, goal learning,
Z-learning, plan restarts) have no second version: the agents' batch methods and the compiled rollouts
(``rollout``) both call them. Arrays cross into the kernels as the named records of ``records``. Kernels are
compiled on first use and cached on disk.
"""

import os

#: numba's OpenMP threads sleep between parallel calls rather than spin (unless the user chose): spinning, they took
#: the cores a busy machine's other work and the calling thread needed, and made two threads 100 times slower than
#: one on small calls (``dpefe bench threads``; docs/performance.md). Read when numba first starts its threads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
