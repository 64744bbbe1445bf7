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
    "test_trust_cases.py": "bad inputs refused in one line",
    "test_trust_commands.py": "store and command-line faults",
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


#: The categories of trust cases (issue 23): what must never happen silently. A case is marked
#: ``@pytest.mark.case(CATEGORY, via)`` with ``via`` "python" (the library) or "cli" (the command line).
TRUST = {
    "stale": "stale results returned as new",
    "overwrite": "outputs that destroy what they overwrite",
    "one line": "tracebacks where one line is promised",
    "helpers": "public helpers with no checks",
    "flags": "flags that accept anything",
    "sparse": "sparse input checked less than dense",
    "valid": "valid options refused",
    "bounds": "work without bound or answer",
    "signals": "signals on every backend",
}
_TRUST_KEY = pytest.StashKey[dict]()


def trust(category: str, via: str = "python"):
    """The marker of a trust case: ``category`` a key of :data:`TRUST`, ``via`` "python" or "cli"."""
    assert category in TRUST and via in ("python", "cli"), (category, via)
    return pytest.mark.case(category, via)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    report = (yield).get_result()
    if not (report.when == "call" or (report.when == "setup" and not report.passed)):
        return
    marker = item.get_closest_marker("case")
    if marker is not None:
        category, via = marker.args
        counts = item.config.stash.setdefault(_TRUST_KEY, {}).setdefault(TRUST[category], {})
        counts[(via, report.outcome)] = counts.get((via, report.outcome), 0) + 1
    category = CATEGORIES.get(item.path.name)
    if category is None:
        return
    counts = _totals(item.config).setdefault(category, {})
    key = f"cases {report.outcome}"
    counts[key] = counts.get(key, 0) + 1


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    trust = config.stash.get(_TRUST_KEY, {})
    if trust:
        terminalreporter.section("trust cases (issue 23): per category, from Python and from the command line")
        grand: dict = {}
        for category in TRUST.values():
            counts = trust.get(category, {})
            if counts:
                cells = ", ".join(f"{via} {outcome} {n}" for (via, outcome), n in sorted(counts.items()))
                terminalreporter.write_line(f"{category}: {cells}")
            for key, n in counts.items():
                grand[key] = grand.get(key, 0) + n
        cells = ", ".join(f"{via} {outcome} {n}" for (via, outcome), n in sorted(grand.items()))
        terminalreporter.write_line(f"all trust cases: {cells}")
    totals = _totals(config)
    if not totals:
        return
    terminalreporter.section("reliability: totals per category")
    for category, counts in totals.items():
        terminalreporter.write_line(f"{category}:")
        for name, n in sorted(counts.items()):
            terminalreporter.write_line(f"    {name}: {n}")
