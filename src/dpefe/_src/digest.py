"""Content digests: a SHA-256 of what determines a task's numbers, so that a store can tell two tasks apart by what
they hold rather than by their names (a model file edited in place keeps its name)."""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["content_digest"]


def content_digest(*parts: Any) -> str:
    """The hex SHA-256 of ``parts``: numpy arrays (dtype, shape and bytes), scipy sparse matrices (as canonical
    CSR), dataclasses and objects with ``__slots__`` (class name and fields), mappings (sorted by key), sequences
    and scalars. Equal contents give equal digests, whatever the arrays' memory layout.

    Raises:
        TypeError: for a part of another kind (nothing is hashed by identity).
    """
    h = hashlib.sha256()
    _feed(h, parts)
    return h.hexdigest()


def _feed(h: Any, obj: Any) -> None:
    import scipy.sparse as sp

    if obj is None or isinstance(obj, (bool, int, float, str, np.generic)):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
    elif isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise TypeError("no content digest for an array of Python objects")
        h.update(f"ndarray:{obj.dtype.str}:{obj.shape};".encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif sp.issparse(obj):
        m = sp.csr_matrix(obj, copy=True)
        m.sum_duplicates()
        m.sort_indices()
        h.update(f"sparse:{m.shape};".encode())
        for array in (m.data, m.indices.astype(np.int64), m.indptr.astype(np.int64)):
            _feed(h, array)
    elif isinstance(obj, Mapping):
        h.update(f"mapping:{len(obj)};".encode())
        for key in sorted(obj, key=str):
            _feed(h, str(key))
            _feed(h, obj[key])
    elif isinstance(obj, (list, tuple)):
        h.update(f"sequence:{len(obj)};".encode())
        for item in obj:
            _feed(h, item)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        h.update(f"{type(obj).__name__};".encode())
        for f in dataclasses.fields(obj):
            _feed(h, f.name)
            _feed(h, getattr(obj, f.name))
    elif hasattr(type(obj), "__slots__"):
        h.update(f"{type(obj).__name__};".encode())
        for cls in type(obj).__mro__:
            for name in getattr(cls, "__slots__", ()):
                _feed(h, name)
                _feed(h, getattr(obj, name, None))
    else:
        raise TypeError(f"no content digest for a {type(obj).__name__}")
