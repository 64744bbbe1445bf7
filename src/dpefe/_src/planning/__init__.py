"""Planners: DPEFE (backward induction), classical active inference (policy enumeration), sophisticated inference
(tree search) and the one-step expected free energy."""
