"""dpefe's implementation. Everything under ``_src`` is private and may change; the public API is :mod:`dpefe`."""
