"""How much memory a planner may use: the machine's available memory, and byte counts for messages."""

from __future__ import annotations

import os

from .. import checks

__all__ = ["available_memory", "format_bytes", "resolve_memory_limit"]

#: Used when neither /proc/meminfo nor os.sysconf tells the machine's memory.
_FALLBACK_MEMORY = 4 * 2**30


def available_memory() -> int:
    """Bytes of memory available to a new allocation: ``MemAvailable`` of /proc/meminfo when it exists, else
    the physical memory from ``os.sysconf``, else 4 GiB."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return _FALLBACK_MEMORY


def format_bytes(n: float) -> str:
    """``n`` bytes as MiB below 1 GiB, else GiB (thousands separated)."""
    if n < 2**30:
        return f"{n / 2**20:,.1f} MiB"
    return f"{n / 2**30:,.1f} GiB"


def resolve_memory_limit(value: object) -> float:
    """The one memory rule of the planners: ``value`` checked (a number of bytes > 0, see
    :func:`~dpefe._src.checks.memory_limit`), or half of the memory :func:`available_memory` finds now if None."""
    limit = checks.memory_limit(value)
    return available_memory() / 2 if limit is None else limit
