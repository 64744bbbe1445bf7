"""The generative model of a discrete POMDP: one type, :class:`GenerativeModel`, carried everywhere.

Array convention, with optional leading batch axes ``[N, ...]`` (one model per run):

=====  ============  ==============================================================================
``A``  ``[O, S]``    likelihood ``P(o | s)``; every column sums to 1
``B``  ``[S, S, U]`` transitions ``P(s' | s, u)`` as ``B[s', s, u]``; every column ``B[:, s, u]`` sums to 1
``C``  ``[O]``       prior preference over observations (a distribution), or its logarithm ``log_C``
``D``  ``[S]``       prior over the initial state
``E``  ``[U]``       prior over actions
=====  ============  ==============================================================================

Each of ``A`` and ``B`` may be given as

- a dense array (with batch axes or not);
- scipy sparse matrices, shared by all runs: ``A`` one ``[O, S]`` matrix, ``B`` a list of ``U`` slices
  ``B[:, :, u]`` (sparse matrices or 2-D arrays; stored as a :class:`~dpefe._src.tables.ColumnTable`, ``O(nnz)``);
- ``A`` only: :class:`FullyObserved` (``A = I``, never formed);
- a :class:`Dirichlet` state: concentration parameters whose mean is ``A`` or ``B``, dense or as a flat prior
  plus sparse counts (a column table).

:meth:`GenerativeModel.create` validates every part once and names the array at fault.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import checks
from .errors import ModelError
from .maths import log_stable
from .tables import ColumnTable

__all__ = ["GenerativeModel", "FullyObserved", "Dirichlet", "Likelihood", "Transitions"]


@dataclass(frozen=True)
class FullyObserved:
    """``A = I`` for ``num_states`` states (``O = S``): every state is observed as itself. No matrix is formed."""

    num_states: int

    def __post_init__(self) -> None:
        checks.whole_number("num_states", self.num_states, low=1)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.num_states, self.num_states)


class Dirichlet:
    """Dirichlet concentration parameters over the columns of ``A [O, S]`` or ``B [S, S, U]`` (or ``D [S]``).

    Its mean, ``counts / sum(counts)`` over each column, is the model's ``A`` or ``B``. Storage is either dense
    (``counts``, any batch axes) or a column table (``table``: a flat background per column plus sparse slots,
    one matrix per run), which is what an agent learning ``B`` from a flat prior holds.

    Construct with :meth:`flat` or :meth:`from_counts`.
    """

    __slots__ = ("shape", "counts", "table")

    def __init__(self, shape: tuple[int, ...], *, counts: np.ndarray | None = None, table: ColumnTable | None = None):
        if (counts is None) == (table is None):
            raise ModelError("Dirichlet", "give exactly one of dense counts or a column table")
        self.shape = tuple(int(n) for n in shape)
        self.counts = counts
        self.table = table

    @classmethod
    def flat(
        cls, shape: Sequence[int], epsilon: float = 1e-8, *, runs: int | None = None, sparse: bool = True
    ) -> Dirichlet:
        """A flat prior: ``epsilon`` on every entry of a ``shape`` array (``(O, S)``, ``(S, S, U)`` or ``(S,)``),
        for ``runs`` runs (None: one, without a batch axis; a sparse state always has a run axis)."""
        shape = tuple(checks.whole_number("shape", n, low=1) for n in shape)
        eps = checks.dirichlet_count("epsilon", epsilon)
        runs = None if runs is None else checks.whole_number("runs", runs, low=1)
        if sparse and len(shape) >= 2:
            return cls(shape, table=ColumnTable.flat(shape[0], shape[1:], runs or 1, eps))
        batch = () if runs is None else (runs,)
        return cls(shape, counts=np.full(batch + shape, eps))

    @classmethod
    def from_counts(cls, counts: object, *, ndim: int, field: str = "counts", sparse: bool = False) -> Dirichlet:
        """Concentration parameters given as an array ``[..., *shape]`` with ``ndim`` trailing model axes.
        ``sparse=True`` stores each column's minimum as its background and the rest in slots (one run axis)."""
        arr = checks.counts(field, counts, ndim=ndim)
        shape = arr.shape[arr.ndim - ndim :]
        if not sparse or ndim < 2:
            return cls(shape, counts=arr)
        runs = arr.reshape((-1, *shape))
        table = ColumnTable.from_dense(runs, background=True)
        table.total = table.base * shape[0] + table.val.sum(axis=-1)
        return cls(shape, table=table)

    @property
    def sparse(self) -> bool:
        return self.table is not None

    @property
    def batch_shape(self) -> tuple[int, ...]:
        if self.table is not None:
            return () if self.table.runs == 1 else (self.table.runs,)
        return self.counts.shape[: self.counts.ndim - len(self.shape)]

    def mean(self) -> np.ndarray:
        """The mean as a dense array ``[*batch, *shape]`` (column-normalised counts)."""
        if self.table is not None:
            return self._unbatched(self.table.mean())
        return self.counts / self.counts.sum(axis=-len(self.shape), keepdims=True)

    def dense_counts(self) -> np.ndarray:
        """The concentration parameters as a dense array ``[*batch, *shape]``."""
        return self._unbatched(self.table.counts()) if self.table is not None else self.counts

    def _unbatched(self, x: np.ndarray) -> np.ndarray:
        return x[0] if not self.batch_shape else x

    def __repr__(self) -> str:
        kind = f"sparse, width {self.table.width}" if self.table is not None else "dense"
        return f"Dirichlet(shape={self.shape}, batch={self.batch_shape}, {kind})"


Likelihood = np.ndarray | sp.csr_array | FullyObserved | Dirichlet
Transitions = np.ndarray | ColumnTable | Dirichlet


@dataclass(frozen=True, eq=False)
class GenerativeModel:
    """A validated POMDP generative model; build it with :meth:`create`.

    Attributes:
        A: likelihood: a dense ``[..., O, S]`` array, a scipy CSR ``[O, S]`` matrix, :class:`FullyObserved`, or a
            :class:`Dirichlet`.
        B: transitions: a dense ``[..., S, S, U]`` array, a :class:`~dpefe._src.tables.ColumnTable` (known sparse
            dynamics), or a :class:`Dirichlet`.
        log_C: ``[..., O]`` log-preferences (``log C``; an additive constant per run changes no plan), or None
            when no preference is given (an agent then learns it).
        D: ``[..., S]`` initial-state prior, or a :class:`Dirichlet` over it.
        E: ``[U]`` prior over actions.
        num_obs, num_states, num_actions: ``O``, ``S``, ``U``.
        batch_shape: the batch axes the parts share (``()`` for one model).
    """

    A: Likelihood
    B: Transitions
    log_C: np.ndarray | None
    D: np.ndarray | Dirichlet
    E: np.ndarray
    num_obs: int
    num_states: int
    num_actions: int
    batch_shape: tuple[int, ...]

    @classmethod
    def create(
        cls,
        A: object,
        B: object,
        C: object | None = None,
        D: object | None = None,
        E: object | None = None,
        *,
        log_C: object | None = None,
    ) -> GenerativeModel:
        """Validate and build a model. ``D`` and ``E`` default to uniform; ``C`` (a distribution, zeros allowed)
        or ``log_C`` (log-preferences, e.g. pymdp's ``C``) may be omitted.

        Raises:
            ModelError: naming the array, for a wrong shape or type, NaN/inf, a negative entry, a sum other than 1,
                or batch axes that do not agree.
        """
        A_, O, S = _likelihood(A)
        if O < 1 or S < 1:
            raise ModelError("A", f"expected at least one outcome and one state, got shape [{O}, {S}]")
        B_, U = _transitions(B, S)
        if U < 1:
            raise ModelError("B", "expected at least one action, got none")
        log_C_ = _preferences(C, log_C, O)
        D_ = _initial(D, S)
        E_ = np.full(U, 1.0 / U) if E is None else checks.distribution("E", E, ndim=1)
        if E_.shape != (U,):
            raise ModelError("E", f"expected shape [{U}] (one entry per action), got {E_.shape}")
        batch = _batch_shape({"A": A_, "B": B_, "C": log_C_, "D": D_})
        return cls(A_, B_, log_C_, D_, E_, O, S, U, batch)

    @property
    def C(self) -> np.ndarray | None:
        """The preference distribution ``softmax(log_C)`` (None when no preference is given)."""
        if self.log_C is None:
            return None
        z = self.log_C - self.log_C.max(axis=-1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=-1, keepdims=True)

    @property
    def batch_size(self) -> int | None:
        """``N`` for a model with one batch axis, None for a single model."""
        if not self.batch_shape:
            return None
        if len(self.batch_shape) != 1:
            raise ModelError("model", f"expected at most one batch axis, got {self.batch_shape}")
        return self.batch_shape[0]

    def dense_A(self) -> np.ndarray:
        """``A`` as a dense array ``[..., O, S]``."""
        A = self.A
        if isinstance(A, FullyObserved):
            return np.eye(A.num_states)
        if isinstance(A, Dirichlet):
            return A.mean()
        return A.toarray() if sp.issparse(A) else A

    def dense_B(self) -> np.ndarray:
        """``B`` as a dense array ``[..., S, S, U]`` (``S * S * U`` numbers per run)."""
        B = self.B
        if isinstance(B, Dirichlet):
            return B.mean()
        if isinstance(B, ColumnTable):
            M = B.mean()
            return M[0] if B.runs == 1 else M
        return B


# -- validation of the parts ---------------------------------------------------------------------------------


def _transitions(B: object, S: int) -> tuple[Transitions, int]:
    if isinstance(B, Dirichlet):
        if len(B.shape) != 3 or B.shape[0] != B.shape[1]:
            raise ModelError("B", f"a Dirichlet over B must have shape [S, S, U], got {B.shape}")
        B_, S_b, U = B, B.shape[0], B.shape[2]
    elif isinstance(B, ColumnTable):
        B_, S_b, U = B, B.num_rows, B.cols[1]
    elif isinstance(B, list | tuple) and (not B or all(_is_matrix(b) for b in B)):
        B_, S_b, U = _slices(B)
    elif sp.issparse(B):
        raise ModelError("B", "a sparse B is a list of U sparse [S, S] slices B[:, :, u]")
    else:
        arr = checks.number_array("B", B, ndim=3)
        _check_square("B", arr.shape)
        B_ = checks.distribution("B", arr, ndim=3)
        S_b, U = B_.shape[-2], B_.shape[-1]
    if S_b != S:
        raise ModelError("B", f"has {S_b} states but A has {S} (A is [O, S], B is [S, S, U])")
    return B_, U


def _is_matrix(x: object) -> bool:
    """A slice ``B[:, :, u]`` given as a sparse matrix or a 2-D numpy array (nested lists are one dense ``B``)."""
    return sp.issparse(x) or (isinstance(x, np.ndarray) and x.ndim == 2)


def _check_square(field: str, shape: tuple[int, ...]) -> None:
    if shape[-3] != shape[-2]:
        hint = ""
        if shape[-1] == shape[-2]:
            hint = " (it looks like [U, S, S], as pymdp stores B: use numpy.moveaxis(B, 0, -1))"
        raise ModelError(field, f"expected shape [S, S, U] with B[s', s, u], got {shape}{hint}")


def _slices(slices: Sequence[sp.sparray]) -> tuple[ColumnTable, int, int]:
    if not slices:
        raise ModelError("B", "expected U >= 1 sparse [S, S] slices, got an empty list")
    out = []
    for u, b in enumerate(slices):
        name = f"B[:, :, {u}]"
        m = _sparse_reals(name, b) if sp.issparse(b) else sp.csr_array(checks.real_array(name, b, ndim=2))
        if m.ndim != 2 or m.shape[0] != m.shape[1] or (out and m.shape != out[0].shape):
            raise ModelError(name, f"expected a square [S, S] slice like the first, got shape {m.shape}")
        _check_sparse_columns(name, m)
        out.append(m)
    return ColumnTable.from_slices(out), out[0].shape[0], len(out)


def _sparse_reals(name: str, m: object) -> sp.csr_array:
    """A scipy sparse matrix as a float CSR array, refusing complex and boolean entries as the dense checks do
    (a conversion to float would drop an imaginary part without a word)."""
    kind = np.dtype(m.dtype).kind  # type: ignore[attr-defined]
    if kind == "c":
        raise ModelError(name, "expected real numbers, got complex values")
    if kind == "b":
        raise ModelError(name, "expected numbers, got booleans (use a float matrix)")
    if kind not in "iuf":
        raise ModelError(name, f"expected a numeric sparse matrix, got dtype {m.dtype}")  # type: ignore[attr-defined]
    return sp.csr_array(m, dtype=float)


def _check_sparse_columns(name: str, m: sp.csr_array) -> None:
    if not np.all(np.isfinite(m.data)):
        raise ModelError(name, "contains NaN or inf; every entry must be a finite number")
    if np.any(m.data < 0):
        raise ModelError(name, "contains negative entries; expected values >= 0")
    worst = np.max(np.abs(np.asarray(m.sum(axis=0)).ravel() - 1.0), initial=0.0)
    if worst > checks.SUM_TOLERANCE:
        raise ModelError(name, f"columns must sum to 1 (largest deviation {worst:.3g})")


def _likelihood(A: object) -> tuple[Likelihood, int, int]:
    if isinstance(A, FullyObserved):
        return A, A.num_states, A.num_states
    if isinstance(A, Dirichlet):
        if len(A.shape) != 2:
            raise ModelError("A", f"a Dirichlet over A must have shape [O, S], got {A.shape}")
        return A, A.shape[0], A.shape[1]
    if sp.issparse(A):
        A = _sparse_reals("A", A)
        if A.ndim != 2:
            raise ModelError("A", f"expected a sparse [O, S] matrix, got shape {A.shape}")
        _check_sparse_columns("A", A)
        return A, A.shape[0], A.shape[1]
    if isinstance(A, list | tuple) and len(A) == 1 and np.ndim(A[0]) == 2:
        raise ModelError("A", "expected one [O, S] array; a list [A] (pymdp's modalities) holds one modality")
    A = checks.distribution("A", A, ndim=2)
    return A, A.shape[-2], A.shape[-1]


def _preferences(C: object | None, log_C: object | None, O: int) -> np.ndarray | None:
    if C is not None and log_C is not None:
        raise ModelError("C", "give either a preference distribution C or its logarithm log_C, not both")
    if C is not None:
        arr = checks.distribution("C", C, ndim=1)
        field = "C"
        arr = log_stable(arr)
    elif log_C is not None:
        field = "log_C"
        if np.iscomplexobj(log_C):
            raise ModelError("log_C", "expected real numbers, got complex values")
        try:
            arr = np.asarray(log_C, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError("log_C", f"expected an array of numbers ({exc})") from None
        # Finite, and small enough that differences of log-preferences stay finite.
        if arr.ndim < 1 or not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > 1e300):
            raise ModelError("log_C", "expected an array [..., O] of finite log-preferences (|log_C| <= 1e300)")
    else:
        return None
    if arr.shape[-1] != O:
        raise ModelError(field, f"has {arr.shape[-1]} observations but A has {O} (C is [O], A is [O, S])")
    return arr


def _initial(D: object | None, S: int) -> np.ndarray | Dirichlet:
    if D is None:
        return np.full(S, 1.0 / S)
    if isinstance(D, Dirichlet):
        if D.shape != (S,):
            raise ModelError("D", f"a Dirichlet over D must have shape [{S}], got {D.shape}")
        return D
    arr = checks.distribution("D", D, ndim=1)
    if arr.shape[-1] != S:
        raise ModelError("D", f"has {arr.shape[-1]} states but B has {S}")
    return arr


def _part_batch(part: object, ndim: int) -> tuple[int, ...]:
    if isinstance(part, Dirichlet):
        return part.batch_shape
    if isinstance(part, ColumnTable):
        return () if part.runs == 1 else (part.runs,)
    if isinstance(part, np.ndarray):
        return part.shape[: part.ndim - ndim]
    return ()


def _batch_shape(parts: dict[str, object]) -> tuple[int, ...]:
    ndims = {"A": 2, "B": 3, "C": 1, "D": 1}
    shapes = {name: _part_batch(p, ndims[name]) for name, p in parts.items() if p is not None}
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError:
        given = ", ".join(f"{k} {v}" for k, v in shapes.items())
        raise ModelError("batch", f"batch axes do not match: {given} (each must be absent or equal)") from None
