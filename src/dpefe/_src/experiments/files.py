"""Writing an output file (a figure, the report, a CSV export) atomically, with one error line when it fails."""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path

from ..errors import ConfigError

__all__ = ["replacing", "refuse_to_replace", "SQLITE_HEADER"]


#: The first bytes of every SQLite database file.
SQLITE_HEADER = b"SQLite format 3\x00"


def refuse_to_replace(
    path: str | Path, *, field: str, force: bool = False, protect: str | Path | None = None, new_only: bool = False
) -> Path:
    """``path`` as a target the package may replace, or one :class:`ConfigError` naming ``field``: an empty name,
    ``protect`` (the results store being read), a directory, a symlink, a device, a FIFO or a socket is never
    replaced, and a SQLite database (a results store), or with ``new_only`` any existing file, only with
    ``force``. A regular file is replaced whole (:func:`replacing`)."""
    if str(path) == "":
        raise ConfigError(field, "expected a file name, got an empty one")
    path = Path(path)
    if protect is not None and path.resolve() == Path(protect).resolve():
        raise ConfigError(field, f"{path} is the results store being read; it is not replaced")
    try:
        mode = path.lstat().st_mode
    except FileNotFoundError:
        return path
    except OSError as exc:
        raise ConfigError(field, f"cannot check {path} ({exc.strerror or exc})") from None
    kind = next((name for test, name in _KINDS if test(mode)), None)
    if kind is not None:
        raise ConfigError(field, f"{path} is {kind}; it is not replaced (give a regular file's name)")
    if stat.S_ISREG(mode) and not force and _is_sqlite(path):
        raise ConfigError(field, f"{path} is a SQLite database (a results store?); it is not replaced without force")
    if new_only and not force:
        raise ConfigError(field, f"{path} exists; give force=True to replace it")
    return path


def _is_sqlite(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(len(SQLITE_HEADER)) == SQLITE_HEADER
    except OSError:
        return False


#: The kinds of file never replaced, each with its test of a mode.
_KINDS = (
    (stat.S_ISLNK, "a symbolic link"),
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
)


@contextlib.contextmanager
def replacing(path: str | Path, *, field: str, force: bool = False) -> Iterator[Path]:
    """A temporary name beside ``path`` (in the same directory, its own) for the block to write; renamed onto
    ``path`` when the block ends, so that a reader sees the file there before or the whole new one, never part.

    ``path`` must be one the package may replace (:func:`refuse_to_replace`: not a directory, link, device or FIFO,
    nor a SQLite database unless ``force``). If the block raises, the temporary file is removed and ``path`` stays
    as it was; an ``OSError`` (a full disk, a read-only directory) is raised as one :class:`ConfigError` naming
    ``field``.
    """
    path = refuse_to_replace(path, field=field, force=force)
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
