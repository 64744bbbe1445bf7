"""The generative model of a discrete POMDP: ``A, B, C, D, E`` and Dirichlet counts ``a, b``.

Array convention (SPEC §1), with optional leading batch axes ``[N, ...]`` shared by all arrays:

=====  ============  ==========================================================
``A``  ``[O, S]``    likelihood ``P(o | s)``; every column sums to 1
``B``  ``[S, S, U]`` transitions ``P(s' | s, u)`` as ``B[s', s, u]``; every column ``B[:, s, u]`` sums to 1
``C``  ``[O]``       prior preference over observations (a categorical distribution)
``D``  ``[S]``       prior over the initial state
``E``  ``[U]``       prior over actions
``a``  as ``A``      Dirichlet concentration of ``A`` (``A`` is its column-normalised mean)
``b``  as ``B``      Dirichlet concentration of ``B``
=====  ============  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .maths import dirichlet_mean

__all__ = ["GenerativeModel", "check_distribution", "check_counts", "check_model_shapes"]

#: Tolerance on ``sum == 1`` for a probability vector.
SUM_TOLERANCE = 1e-6


def _as_array(name: str, x: object) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(name, f"expected an array of numbers ({exc})") from None
    if not np.all(np.isfinite(arr)):
        bad = "NaN" if np.any(np.isnan(arr)) else "inf"
        raise ModelError(name, f"contains {bad}; every entry must be a finite number")
    if np.any(arr < 0):
        raise ModelError(name, f"contains negative entries (smallest {arr.min():.3g}); expected values >= 0")
    return arr


def check_distribution(name: str, x: object, *, axis: int, ndim: int) -> np.ndarray:
    """Return ``x`` as a float array of at least ``ndim`` axes whose slices along ``axis`` are distributions.

    Raises :class:`ModelError` naming ``name`` for NaN/inf, negative entries, too few axes or sums other than 1.
    ``axis`` counts among the ``ndim`` trailing (non-batch) axes.
    """
    arr = _as_array(name, x)
    if arr.ndim < ndim:
        raise ModelError(name, f"expected {ndim} axes (plus optional batch axes), got shape {arr.shape}")
    sums = arr.sum(axis=arr.ndim - ndim + axis)
    worst = np.max(np.abs(sums - 1.0)) if sums.size else 0.0
    if worst > SUM_TOLERANCE:
        what = {1: "entries", 2: "columns"}.get(ndim, f"slices along axis {axis}")
        raise ModelError(name, f"{what} must sum to 1 (largest deviation {worst:.3g})")
    return arr


def check_counts(name: str, x: object, *, ndim: int) -> np.ndarray:
    """Return Dirichlet counts as a float array: finite, non-negative, every column with a positive sum."""
    arr = _as_array(name, x)
    if arr.ndim < ndim:
        raise ModelError(name, f"expected {ndim} axes (plus optional batch axes), got shape {arr.shape}")
    if np.any(arr.sum(axis=arr.ndim - ndim) <= 0):
        raise ModelError(name, "every column needs a positive total count (add a small prior)")
    return arr


def check_model_shapes(A: np.ndarray, B: np.ndarray, C: np.ndarray | None = None) -> tuple[int, int, int]:
    """Check that ``A [.., O, S]``, ``B [.., S, S, U]`` and ``C [.., O]`` agree; return ``(O, S, U)``."""
    O, S = A.shape[-2:]
    if B.ndim < 3 or B.shape[-3] != B.shape[-2]:
        raise ModelError("B", f"expected shape [S, S, U], got {B.shape}")
    if B.shape[-2] != S:
        raise ModelError("B", f"has {B.shape[-2]} states but A has {S} (A is [O, S], B is [S, S, U])")
    if C is not None and C.shape[-1] != O:
        raise ModelError("C", f"has {C.shape[-1]} observations but A has {O} (C is [O], A is [O, S])")
    return O, S, B.shape[-1]


@dataclass(frozen=True)
class GenerativeModel:
    """A validated POMDP generative model. Construct with :meth:`create` or :meth:`from_counts`.

    Attributes:
        A: ``[..., O, S]`` likelihood.
        B: ``[..., S, S, U]`` transitions ``B[s', s, u]``.
        C: ``[..., O]`` preference over observations.
        D: ``[..., S]`` initial-state prior.
        E: ``[..., U]`` action prior.
        a: ``[..., O, S]`` Dirichlet counts of ``A``, or None when ``A`` is fixed.
        b: ``[..., S, S, U]`` Dirichlet counts of ``B``, or None when ``B`` is fixed.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    a: np.ndarray | None = None
    b: np.ndarray | None = None

    @property
    def num_obs(self) -> int:
        return self.A.shape[-2]

    @property
    def num_states(self) -> int:
        return self.A.shape[-1]

    @property
    def num_actions(self) -> int:
        return self.B.shape[-1]

    @classmethod
    def create(
        cls,
        A: object,
        B: object,
        C: object | None = None,
        D: object | None = None,
        E: object | None = None,
        *,
        a: object | None = None,
        b: object | None = None,
    ) -> GenerativeModel:
        """Validate and build a model. ``C``, ``D``, ``E`` default to uniform distributions.

        Raises:
            ModelError: naming the array, for a wrong shape, NaN/inf, a negative entry or a sum other than 1.
        """
        A_ = check_distribution("A", A, axis=0, ndim=2)
        B_ = check_distribution("B", B, axis=0, ndim=3)
        O, S = A_.shape[-2:]
        U = B_.shape[-1]
        C_ = np.full(O, 1.0 / O) if C is None else check_distribution("C", C, axis=0, ndim=1)
        D_ = np.full(S, 1.0 / S) if D is None else check_distribution("D", D, axis=0, ndim=1)
        E_ = np.full(U, 1.0 / U) if E is None else check_distribution("E", E, axis=0, ndim=1)
        check_model_shapes(A_, B_, C_)
        if D_.shape[-1] != S:
            raise ModelError("D", f"has {D_.shape[-1]} states but A has {S}")
        if E_.shape[-1] != U:
            raise ModelError("E", f"has {E_.shape[-1]} actions but B has {U}")
        a_ = None if a is None else check_counts("a", a, ndim=2)
        b_ = None if b is None else check_counts("b", b, ndim=3)
        if a_ is not None and a_.shape[-2:] != A_.shape[-2:]:
            raise ModelError("a", f"has shape {a_.shape}, expected the shape of A {A_.shape}")
        if b_ is not None and b_.shape[-3:] != B_.shape[-3:]:
            raise ModelError("b", f"has shape {b_.shape}, expected the shape of B {B_.shape}")
        return cls(A_, B_, C_, D_, E_, a_, b_)

    @classmethod
    def from_counts(
        cls,
        a: object,
        b: object,
        C: object | None = None,
        D: object | None = None,
        E: object | None = None,
    ) -> GenerativeModel:
        """A model whose ``A`` and ``B`` are the Dirichlet means of the counts ``a`` and ``b``."""
        a_ = check_counts("a", a, ndim=2)
        b_ = check_counts("b", b, ndim=3)
        return cls.create(dirichlet_mean(a_, axis=-2), dirichlet_mean(b_, axis=-3), C, D, E, a=a_, b=b_)
