"""Planning schemes: DPEFE (backward induction), sophisticated inference, classical active inference."""
