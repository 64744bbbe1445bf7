"""Compiled kernels (numba) of the hot loops: agent steps on sparse models, DPEFE's backward recursion on column
tables, the grid world's step, the random streams and the tabular baselines.

Each kernel is a transcription of an equation implemented in numpy elsewhere in the package (the dense path); the
tests check that both give the same numbers. Kernels are compiled on first use and cached on disk.
"""
