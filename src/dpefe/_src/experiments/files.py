"""Writing an output file (a figure, the report, a CSV export) atomically, with one error line when it fails."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from ..errors import ConfigError

__all__ = ["replacing"]


@contextlib.contextmanager
def replacing(path: str | Path, *, field: str) -> Iterator[Path]:
    """A temporary name beside ``path`` (in the same directory, its own) for the block to write; renamed onto
    ``path`` when the block ends, so that a reader sees the file there before or the whole new one, never part.

    If the block raises, the temporary file is removed and ``path`` stays as it was; an ``OSError`` (a full disk,
    a read-only directory) is raised as one :class:`ConfigError` naming ``field``.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.part")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            reason = exc.strerror or str(exc)
            raise ConfigError(field, f"cannot write {path} ({reason}); a file there before is unchanged") from None
        raise
