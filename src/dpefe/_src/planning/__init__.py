"""Planners: DPEFE (backward induction), classical active inference (policy enumeration), sophisticated inference
(tree search), sophisticated inference with DPEFE leaves and the one-step expected free energy; each takes the
novelty of a learned ``A`` or ``B`` as an option."""
