"""Saved agents: an agent whole in one file (:meth:`Agent.save <dpefe.Agent.save>`), read back by
:func:`load_agent` (``docs/agents.md``, "Saving and loading agents").

A file is a magic line, a header of one line of JSON, and the payload::

    dpefe-agent
    {"format": 1, "dpefe": "0.2.0", "behaviour": 2, "agent": "dpefe", "class": "...DPEFEAgent", "runs": 3,
     "payload_bytes": 123456, "payload_sha256": "..."}
    <the agent, pickled>

The payload is ``pickle.dumps(agent)``: everything the agent holds (learned counts, preferences, beliefs, plans,
step counters, each run's random stream), so that a loaded agent takes the actions the original would have. The
header is checked before the payload is unpickled: a file of another format or behaviour version, a truncated or
damaged one, or one that is not an agent file is refused. Unpickling runs code the file names: load only files
you trust.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

from ..errors import ConfigError
from ..experiments.files import refuse_to_replace, replacing
from ..version import __version__, behaviour

if TYPE_CHECKING:
    from .protocol import Agent

__all__ = ["save_agent", "load_agent", "MAGIC", "FORMAT"]

#: The first line of every agent file.
MAGIC = b"dpefe-agent\n"
#: The version of the file's layout (header and payload) that this code writes and reads.
FORMAT = 1
#: The pickle protocol of the payload (Python 3.8 and later read it).
PICKLE_PROTOCOL = 5
#: The longest header line read (a file with a longer one is not an agent file).
MAX_HEADER_BYTES = 64 * 1024
#: The header's fields and their JSON types.
_FIELDS = {
    "format": int, "dpefe": str, "behaviour": (int, str), "agent": str, "class": str, "runs": int,
    "payload_bytes": int, "payload_sha256": str,
}  # fmt: skip


def save_agent(agent: Agent, path: str | os.PathLike, *, force: bool = False) -> Path:
    """Write ``agent`` to ``path``: a temporary file beside it, renamed onto ``path`` once whole. An existing
    ``path`` is replaced only with ``force`` (a directory, link or device never). Returns the path.

    Raises:
        ConfigError: (field ``path``) the file exists and ``force`` is not given, or cannot be written; (field
            ``agent``) the agent holds something pickle cannot write.
    """
    path = refuse_to_replace(path, field="path", force=force, new_only=True)  # before the agent is pickled
    try:
        payload = pickle.dumps(agent, protocol=PICKLE_PROTOCOL)
    except (pickle.PicklingError, TypeError, AttributeError) as exc:
        raise ConfigError("agent", f"{type(agent).__name__} cannot be pickled ({_one_line(exc)})") from None
    cls = type(agent)
    header = {
        "format": FORMAT, "dpefe": __version__, "behaviour": behaviour(cls.name), "agent": cls.name,
        "class": _class_name(cls), "runs": int(agent.num_runs), "payload_bytes": len(payload),
        "payload_sha256": hashlib.sha256(payload).hexdigest(),
    }  # fmt: skip
    with replacing(path, field="path", force=force) as tmp, open(tmp, "wb") as f:
        f.write(MAGIC)
        f.write(json.dumps(header).encode() + b"\n")
        f.write(payload)
    return path


def load_agent(path: str | os.PathLike) -> Agent:
    """The agent saved in ``path`` (:meth:`Agent.save <dpefe.Agent.save>`), as it was when saved.

    Loading unpickles the file, which runs code it names: load only files you trust.

    Raises:
        ConfigError: (field ``path``) the file cannot be read, is not an agent file, is truncated or damaged, or
            was written in another format version or by code whose agent behaves otherwise (another behaviour
            version, :func:`dpefe._src.version.behaviour`).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            header = _read_header(f, path)
            size, left = header["payload_bytes"], os.fstat(f.fileno()).st_size - f.tell()
            if left < size:
                raise ConfigError("path", f"{path} is truncated: {left} of the {size} payload bytes its header gives")
            payload = f.read(size)
            longer = left > size
    except OSError as exc:
        raise ConfigError("path", f"cannot read {path} ({exc.strerror or exc})") from None
    if longer or hashlib.sha256(payload).hexdigest() != header["payload_sha256"]:
        raise ConfigError("path", f"{path} is damaged: its payload is not the one its header describes")
    try:
        agent = pickle.loads(payload)
    except Exception as exc:  # the class it names is gone or changed: anything unpickling raises
        raise ConfigError(
            "path", f"cannot rebuild the agent of {path}, written by dpefe {header['dpefe']} ({_one_line(exc)})"
        ) from None
    if _class_name(type(agent)) != header["class"]:
        raise ConfigError("path", f"{path} holds a {_class_name(type(agent))}, not the {header['class']} it names")
    return agent


def _read_header(f: BinaryIO, path: Path) -> dict:
    """The header of the agent file open as ``f`` (which is left at its payload), or one ConfigError saying why the
    file is not one this code reads."""
    magic = f.read(len(MAGIC))
    if magic != MAGIC:
        if magic and MAGIC.startswith(magic):
            raise ConfigError("path", f"{path} is truncated: it ends inside its first line")
        raise ConfigError("path", f"{path} is not a dpefe agent file (its first line is not {MAGIC[:-1].decode()})")
    line = f.readline(MAX_HEADER_BYTES)
    if not line.endswith(b"\n"):
        if len(line) < MAX_HEADER_BYTES:
            raise ConfigError("path", f"{path} is truncated: it ends inside its header")
        raise ConfigError("path", f"{path} is not a dpefe agent file (no header line in its first 64 KB)")
    try:
        header = json.loads(line)
    except ValueError:
        header = None
    if not isinstance(header, dict):
        raise ConfigError("path", f"{path} is damaged: its header is not a JSON object")
    version = header.get("format")
    if isinstance(version, int) and version != FORMAT:
        raise ConfigError("path", f"{path} is in agent file format {version}; this dpefe reads format {FORMAT}")
    wrong = [name for name, kind in _FIELDS.items() if not isinstance(header.get(name), kind)]
    if wrong or header["payload_bytes"] < 0:
        raise ConfigError("path", f"{path} is damaged: its header lacks {', '.join(wrong) or 'a payload size'}")
    name, saved, now = header["agent"], header["behaviour"], behaviour(header["agent"])
    if str(saved) != str(now):
        raise ConfigError(
            "path",
            f"{path} holds a {name!r} agent of behaviour version {saved} (dpefe {header['dpefe']}); this dpefe's "
            f"is version {now}, whose agent acts otherwise, so it is not loaded",
        )
    return header


def _class_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _one_line(exc: BaseException) -> str:
    """``exc`` as one line: its type and its message, whitespace collapsed."""
    return " ".join(f"{type(exc).__name__}: {exc}".split())
