"""What the planners share about their inputs: the model, given as a :class:`GenerativeModel` or as arrays, and
the likelihood in the forms the compiled kernels read."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .. import checks
from ..errors import ConfigError, ModelError
from ..kernels.records import SharedLikelihood
from ..maths import entropy
from ..model import Dirichlet, FullyObserved, GenerativeModel

__all__ = [
    "model_and_args",
    "SharedLikelihood",
    "shared_likelihood",
    "preferences",
    "novelty_scale",
    "learns",
    "column_totals",
]


def model_and_args(
    first: object, shifted: tuple, named: dict[str, object], *, planner: str, log_C: object | None = None
) -> tuple[GenerativeModel, dict[str, object]]:
    """The model and the remaining arguments of a planner called either way:

    - on arrays, ``planner(A, B, C, *named)``: ``first`` is ``A`` and ``shifted`` holds ``(B, C)``;
    - on a model, ``planner(model, *named)``: ``shifted`` then holds the first of the named arguments, given
      positionally; those given by keyword stay in ``named``.
    """
    if isinstance(first, GenerativeModel):
        if log_C is not None:
            raise ConfigError("log_C", f"{planner}: the model carries its preferences; give log_C to the model")
        positional = [x for x in shifted if x is not None]
        out = {}
        for name, value in named.items():
            if value is None and positional:
                value = positional.pop(0)
            out[name] = value
        if positional:
            raise ConfigError("arguments", f"{planner}(model, ...) takes {', '.join(named)} after the model")
        return first, out
    B, C = shifted
    if B is None:
        raise ModelError("B", f"{planner} needs the transitions B (or a GenerativeModel as its first argument)")
    return GenerativeModel.create(first, B, C, log_C=log_C), dict(named)


def shared_likelihood(A: object, num_states: int) -> SharedLikelihood | None:
    """``A`` as a :class:`~dpefe._src.kernels.records.SharedLikelihood`, or None when it differs between runs
    (batched or learned). An identity matrix, dense or sparse, is :class:`FullyObserved`."""
    if isinstance(A, FullyObserved) or _is_identity(A):
        empty, none = np.zeros(1, dtype=np.int64), np.zeros(1)
        unused = (empty, empty, none, empty, empty, none, none, none, np.zeros(2))
        return SharedLikelihood(0, *unused, np.zeros(num_states), 0.0)
    if isinstance(A, Dirichlet) or (isinstance(A, np.ndarray) and A.ndim != 2):
        return None
    csc = sp.csc_array(A)
    csc.sum_duplicates()
    csr = sp.csr_array(csc)
    csr.sum_duplicates()  # sorted: the observation update visits a row's states in order
    rsum = np.asarray(csc.sum(axis=1), dtype=float).ravel()
    log_r = np.log(np.where(rsum > 0, rsum, 1.0))
    stats = np.array([rsum.sum(), float(np.sum(rsum * log_r))])
    h = entropy(A, axis=0) if isinstance(A, np.ndarray) else _sparse_entropy(csc)
    rows = (csr.indptr.astype(np.int64), csr.indices.astype(np.int64), csr.data.astype(float))
    columns = (csc.indptr.astype(np.int64), csc.indices.astype(np.int64), csc.data.astype(float))
    return SharedLikelihood(1, *rows, *columns, rsum, log_r, stats, h, float(h.sum()))


def _is_identity(A: object) -> bool:
    if isinstance(A, np.ndarray):
        return (
            A.ndim == 2
            and A.shape[0] == A.shape[1]
            and np.count_nonzero(A) == A.shape[0]
            and bool(np.all(np.diag(A) == 1))
        )
    if sp.issparse(A):
        d = sp.csr_array(A)
        return d.shape[0] == d.shape[1] and d.nnz == d.shape[0] and bool(np.all(d.diagonal() == 1))
    return False


def _sparse_entropy(csc: sp.csc_array) -> np.ndarray:
    """``H(A[:, s])`` of a sparse CSC matrix, in ``O(nnz)``."""
    d = csc.data
    terms = -np.where(d > 0, d * np.log(np.where(d > 0, d, 1.0)), 0.0)
    col = np.repeat(np.arange(csc.shape[1]), np.diff(csc.indptr))
    return np.bincount(col, weights=terms, minlength=csc.shape[1])


def preferences(model: GenerativeModel, planner: str) -> np.ndarray:
    """``log C`` of ``model``, which a planner needs."""
    if model.log_C is None:
        raise ModelError("C", f"{planner} needs a preference: give C (a distribution) or log_C")
    return model.log_C


def learns(model: GenerativeModel) -> bool:
    """Whether ``A`` or ``B`` of ``model`` is learned (a :class:`~dpefe.Dirichlet`), so that it has a novelty."""
    return isinstance(model.A, Dirichlet) or isinstance(model.B, Dirichlet)


def novelty_scale(value: object, *, learned: bool, owner: str) -> float:
    """The weight ``eta >= 0`` of the novelty (the information gain about the Dirichlet parameters of ``A`` and
    ``B``); a positive one needs a model whose ``A`` or ``B`` is ``learned``."""
    eta = checks.positive("novelty", value, allow_zero=True)
    if eta > 0 and not learned:
        raise ConfigError(
            "novelty",
            f"{owner}: novelty is the information gain about a learned A or B (a Dirichlet), and this model knows "
            "both; give a Dirichlet A or B, or novelty=0",
        )
    return eta


def column_totals(part: object) -> np.ndarray | None:
    """The column totals ``a0`` of a learned part, ``[..., S]`` for ``A`` and ``[..., S, U]`` for ``B``; None for a
    known part."""
    if not isinstance(part, Dirichlet):
        return None
    if part.table is not None:
        return part.table.total if part.batch_shape else part.table.total[0]
    return part.counts.sum(axis=-len(part.shape))
