"""Shared pieces of the reliability tests: a tiny model, and the check that a refusal is clean."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import InputError, softmax

S, U = 4, 2


def tiny_model() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``A [S, S]`` (identity), ``B [S, S, U]`` (step right / stay), ``C [S]``, ``D [S]`` (uniform)."""
    A = np.eye(S)
    B = np.stack([np.roll(np.eye(S), 1, axis=0), np.eye(S)], axis=-1)
    return A, B, softmax(np.arange(S, dtype=float)), np.full(S, 1.0 / S)


def assert_refused(call, field: str) -> InputError:
    """``call()`` raises an :class:`InputError` (a ``ValueError``) naming ``field``, in one line."""
    with pytest.raises(InputError) as err:
        call()
    assert err.value.field == field, f"named {err.value.field!r}, expected {field!r}: {err.value}"
    assert "\n" not in str(err.value) and str(err.value).startswith(f"{field}: ")
    return err.value
