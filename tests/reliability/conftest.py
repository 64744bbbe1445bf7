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


# ------------------------------------------------------------------ per-category totals, printed after the run

CATEGORIES = {
    "test_bad_inputs.py": "bad inputs refused in one line",
    "test_properties.py": "properties and numerical edges",
    "test_faults.py": "store and command-line faults",
    "test_full_disk.py": "full output location",
    "test_kill_sweeps.py": "kills, signals and backends",
    "test_learning_faults.py": "learning faults",
    "test_public_helpers.py": "bad inputs refused in one line",
    "test_stale_and_overwrite.py": "stale results and outputs that must not be replaced",
    "test_belief_tolerance.py": "learning faults",
}
_TALLY_KEY = pytest.StashKey[dict]()


def _totals(config) -> dict:
    return config.stash.setdefault(_TALLY_KEY, {})


@pytest.fixture
def tally(request):
    """``tally(name, n)`` adds ``n`` to a named count of this category (kills injected, rows compared...)."""
    category = CATEGORIES.get(request.node.path.name, request.node.path.name)

    def add(name: str, n: int = 1) -> None:
        counts = _totals(request.config).setdefault(category, {})
        counts[name] = counts.get(name, 0) + n

    return add


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    report = (yield).get_result()
    category = CATEGORIES.get(item.path.name)
    if category is None or not (report.when == "call" or (report.when == "setup" and not report.passed)):
        return
    counts = _totals(item.config).setdefault(category, {})
    key = f"cases {report.outcome}"
    counts[key] = counts.get(key, 0) + 1


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    totals = _totals(config)
    if not totals:
        return
    terminalreporter.section("reliability: totals per category")
    for category, counts in totals.items():
        terminalreporter.write_line(f"{category}:")
        for name, n in sorted(counts.items()):
            terminalreporter.write_line(f"    {name}: {n}")
