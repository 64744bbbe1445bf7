"""Conversion between pymdp's factorised models and the one joint :class:`~dpefe.GenerativeModel`.

pymdp describes a POMDP by hidden-state factors ``f = 1..F`` and observation modalities ``m = 1..M``:
``A[m] [O_m, S_a, S_b, ...]`` over the factors ``A_dependencies[m] = (a, b, ...)`` (default: all),
``B[f] [S_f, S_a, ..., U_f]`` over ``B_dependencies[f]`` (default: ``(f,)``), log-preferences ``C[m] [O_m]``,
priors ``D[f] [S_f]``; pymdp 1.x adds a leading batch axis to each. dpefe plans over the joint space, numbered
in C order (the first factor most significant, as ``numpy.ravel_multi_index``)::

    s = ravel_multi_index((s_1, ..., s_F), num_states)      u = ravel_multi_index((u_1, ..., u_F), num_controls)
    o = ravel_multi_index((o_1, ..., o_M), num_obs)

    A[o, s]     = prod_m A_m[o_m, s_(A_dependencies[m])]
    B[s', s, u] = prod_f B_f[s'_f, s_(B_dependencies[f]), u_f]
    log_C[o]    = sum_m log softmax(C_m)[o_m]              (floored at log LOG_FLOOR)
    D[s]        = prod_f D_f[s_f]

pymdp's ``C`` is an unnormalised log-preference: pymdp.legacy scores ``qo @ log softmax(C_m)``, pymdp 1.x
``qo @ C_m``; the two differ by ``logsumexp(C_m)`` per modality, a constant that changes no plan. The joint ``A``
and ``B`` are dense arrays, or scipy sparse (``A`` one ``[O, S]`` matrix, ``B`` a list of ``U`` slices) when that
is clearly cheaper; a joint model too large for the memory raises :class:`~dpefe.IntractableError` before
anything large is allocated. :func:`to_pymdp` is the inverse: it factorises a joint model back, exactly for a
model built by :func:`from_pymdp`, and refuses one that does not factorise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import reduce
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.special import log_softmax

from . import checks
from .errors import ConfigError, IntractableError, ModelError
from .maths import LOG_FLOOR
from .model import Dirichlet, FullyObserved, GenerativeModel
from .planning.dp import SPARSE_MIN_STATES
from .planning.memory import format_bytes, resolve_memory_limit
from .tables import ColumnTable

__all__ = ["from_pymdp", "to_pymdp", "FACTOR_TOLERANCE"]

#: Largest deviation :func:`to_pymdp` accepts between a joint model and the product of its factors.
FACTOR_TOLERANCE = 1e-12

_FORMS = ("numpy", "legacy", "jax")
_LOG_FLOOR = math.log(LOG_FLOOR)


class _Parts(NamedTuple):
    """Factors or modalities: ``arrays`` each with one leading batch axis (1 or ``N``), ``deps`` the factors each
    depends on, ``sizes`` the ``S_f`` or ``O_m``, ``controls`` the ``U_f`` (factors only)."""

    arrays: list[np.ndarray]
    deps: list[tuple[int, ...]]
    sizes: tuple[int, ...]
    controls: tuple[int, ...] = ()


# -- pymdp -> dpefe ------------------------------------------------------------------------------------------


def from_pymdp(
    A: object,
    B: object,
    C: object | None = None,
    D: object | None = None,
    *,
    E: object | None = None,
    A_dependencies: Sequence[Sequence[int]] | None = None,
    B_dependencies: Sequence[Sequence[int]] | None = None,
    memory_limit: float | None = None,
    sparse: bool | None = None,
) -> GenerativeModel:
    """The joint :class:`~dpefe.GenerativeModel` of a pymdp model (the joint-space rule of the module docstring).

    Args:
        A: the modalities: a list, tuple or object array of ``A[m] [O_m, S_a, ...]`` (numpy or jax arrays), or
            one array for one modality; each with an optional leading batch axis ``[N, ...]`` (pymdp 1.x).
        B: the factors ``B[f] [S_f, S_a, ..., U_f]`` (next state first, action last), likewise.
        C: log-preferences ``C[m] [O_m]`` or ``[N, O_m]``, unnormalised (pymdp's); None for no preference.
        D: priors ``D[f] [S_f]`` or ``[N, S_f]``; None for uniform.
        E: prior over the joint actions ``[U]`` (pymdp's ``E`` over policies of length 1), or ``[N, U]`` with
            equal rows; None for uniform.
        A_dependencies, B_dependencies: pymdp 1.x's factor lists; default all factors for every modality and
            ``(f,)`` for factor ``f``.
        memory_limit: bytes the joint model may take; default half of the memory available now.
        sparse: True builds ``A`` and ``B`` as scipy sparse, False dense, None (default) sparse where it takes
            under half the memory of dense (and ``S >= 64``).

    Returns:
        The joint model: ``A [O, S]``, ``B [S, S, U]``, ``log_C [O]``, ``D [S]``, ``E [U]``; with a leading
        batch axis ``[N, ...]`` when some array has a batch of ``N > 1`` (a batch of 1 is dropped).

    Raises:
        ModelError: naming the array (``A[1]``, ``B[0]``, ``C[0]``, ``D[1]``, ``E``, ``A_dependencies``, ...):
            a wrong shape (``B[f]`` as ``[U, S, S]``, a modality that does not match the factors), NaN/inf,
            negative entries, columns not summing to 1, batch axes that disagree.
        IntractableError: (field ``num_states``, ``A`` or ``B``) when the joint model exceeds ``memory_limit``.
    """
    factors = _factors(B, B_dependencies)
    modalities = _modalities(A, A_dependencies, factors.sizes)
    prefs = None if C is None else _preferences(C, modalities.sizes)
    priors = _priors(D, factors.sizes)
    _check_batches({"A": modalities.arrays, "B": factors.arrays, "C": prefs or [], "D": priors or []})
    E_ = _action_prior(E, factors.controls)
    limit = resolve_memory_limit(memory_limit)
    sparse_A, sparse_B = _layout(modalities, factors, limit, sparse)
    A_ = _sparse_likelihood(modalities, factors.sizes) if sparse_A else _dense_likelihood(modalities, factors.sizes)
    B_ = _sparse_transitions(factors) if sparse_B else _dense_transitions(factors)
    log_C = None if prefs is None else _sum_over(prefs)
    D_ = None if priors is None else _product_over(priors)
    A_, B_, log_C, D_ = (_unbatched(x) for x in (A_, B_, log_C, D_))
    return GenerativeModel.create(A_, B_, D=D_, E=E_, log_C=log_C)


def _unbatched(x: object) -> object:
    """A built part ``[n, ...]`` without its batch axis when ``n = 1`` (sparse parts have none)."""
    if isinstance(x, np.ndarray) and x.shape[0] == 1:
        return x[0]
    return x


def _as_list(field: str, x: object) -> list:
    """pymdp's list of arrays (a list, tuple or object array), or one array as a list of one."""
    if isinstance(x, np.ndarray) and x.dtype == object:
        items = list(x.ravel())
    elif isinstance(x, list | tuple):
        items = list(x)
    else:
        items = [x]
    if not items:
        raise ModelError(field, "expected at least one array (one per factor or modality), got none")
    return items


def _batched(field: str, x: object, core: int, layout: str) -> np.ndarray:
    """``x`` as a float array ``[n, *core axes]`` (``n = 1`` when it has no batch axis); ``layout`` names the
    core axes for the message."""
    arr = checks.number_array(field, x, ndim=0)
    if arr.ndim not in (core, core + 1):
        raise ModelError(
            field, f"expected {layout} ({core} axes, or {core + 1} with a leading batch axis), got shape {arr.shape}"
        )
    return arr if arr.ndim == core + 1 else arr[None]


def _dependencies(field: str, deps: object, count: int, F: int, default) -> list[tuple[int, ...]]:
    if deps is None:
        return [default(i) for i in range(count)]
    if isinstance(deps, str) or not isinstance(deps, Sequence | np.ndarray) or len(deps) != count:
        raise ModelError(field, f"expected {count} lists of factor indices (one per array), got {deps!r}")
    out = []
    for i, d in enumerate(deps):
        ok = isinstance(d, Sequence | np.ndarray) and not isinstance(d, str) and len(d) > 0
        ok = ok and all(checks.is_whole(g) and 0 <= g < F for g in d) and len(set(int(g) for g in d)) == len(d)
        if not ok:
            raise ModelError(f"{field}[{i}]", f"expected distinct factor indices in 0..{F - 1}, got {d!r}")
        out.append(tuple(int(g) for g in d))
    return out


def _state_axes(deps: Sequence[int]) -> str:
    return ", ".join(f"S_{g}" for g in deps)


def _factors(B: object, B_dependencies: object) -> _Parts:
    items = _as_list("B", B)
    F = len(items)
    deps = _dependencies("B_dependencies", B_dependencies, F, F, lambda f: (f,))
    arrays = [
        _batched(f"B[{f}]", b, len(d) + 2, f"[S_{f}, {_state_axes(d)}, U_{f}] (next state first, action last)")
        for f, (b, d) in enumerate(zip(items, deps, strict=True))
    ]
    sizes = tuple(b.shape[1] for b in arrays)
    controls = tuple(b.shape[-1] for b in arrays)
    for f, (b, d) in enumerate(zip(arrays, deps, strict=True)):
        expected = (sizes[f], *(sizes[g] for g in d), controls[f])
        if b.shape[1:] != expected:
            got = b.shape[1:]
            hint = ""
            if d == (f,) and got[1] == got[2] != got[0]:
                hint = " (it looks like [U, S, S]; pymdp's B[f] is [S_next, S, U]: use numpy.moveaxis(B[f], 0, -1))"
            raise ModelError(
                f"B[{f}]",
                f"expected shape [S_{f}, {_state_axes(d)}, U_{f}] = {list(expected)} (the "
                f"factors have {list(sizes)} states), got {list(got)}{hint}",
            )
        checks.distribution(f"B[{f}]", b, ndim=len(d) + 2)
    return _Parts(arrays, deps, sizes, controls)


def _modalities(A: object, A_dependencies: object, num_states: tuple[int, ...]) -> _Parts:
    items = _as_list("A", A)
    F = len(num_states)
    deps = _dependencies("A_dependencies", A_dependencies, len(items), F, lambda m: tuple(range(F)))
    arrays = []
    for m, (a, d) in enumerate(zip(items, deps, strict=True)):
        layout = f"[O_{m}, {_state_axes(d)}] (observations, then the states of factors {list(d)})"
        arr = _batched(f"A[{m}]", a, len(d) + 1, layout)
        expected = tuple(num_states[g] for g in d)
        if arr.shape[2:] != expected:
            raise ModelError(
                f"A[{m}]",
                f"expected shape {layout} = [O_{m}, {', '.join(map(str, expected))}] to "
                f"match the factors' {list(num_states)} states, got {list(arr.shape[1:])}",
            )
        arrays.append(checks.distribution(f"A[{m}]", arr, ndim=len(d) + 1))
    return _Parts(arrays, deps, tuple(a.shape[1] for a in arrays))


def _preferences(C: object, num_obs: tuple[int, ...]) -> list[np.ndarray]:
    """``log softmax(C_m)`` ``[n, O_m]`` for every modality, floored at ``log LOG_FLOOR``."""
    items = _as_list("C", C)
    if len(items) != len(num_obs):
        raise ModelError("C", f"expected one vector per modality ({len(num_obs)}), got {len(items)}")
    out = []
    for m, c in enumerate(items):
        field = f"C[{m}]"
        try:
            arr = np.asarray(c, dtype=float)
        except (TypeError, ValueError):
            raise ModelError(field, "expected an array of numbers") from None
        if arr.ndim not in (1, 2) or arr.shape[-1] != num_obs[m]:
            raise ModelError(
                field,
                f"expected [{num_obs[m]}] log-preferences (or [N, {num_obs[m]}]; a "
                f"time-indexed C is not supported), got shape {arr.shape}",
            )
        arr = arr.reshape(-1, num_obs[m])
        if np.any(np.isnan(arr) | (arr == np.inf)) or np.any(np.all(arr == -np.inf, axis=-1)):
            raise ModelError(field, "expected finite log-preferences (-inf allowed, not everywhere; no NaN or +inf)")
        out.append(np.maximum(log_softmax(arr, axis=-1), _LOG_FLOOR))
    return out


def _priors(D: object | None, num_states: tuple[int, ...]) -> list[np.ndarray] | None:
    if D is None:
        return None
    items = _as_list("D", D)
    if len(items) != len(num_states):
        raise ModelError("D", f"expected one prior per factor ({len(num_states)}), got {len(items)}")
    out = []
    for f, d in enumerate(items):
        arr = _batched(f"D[{f}]", d, 1, f"[S_{f}]")
        if arr.shape[1] != num_states[f]:
            raise ModelError(f"D[{f}]", f"expected {num_states[f]} states (as B[{f}]), got {arr.shape[1]}")
        out.append(checks.distribution(f"D[{f}]", arr, ndim=1))
    return out


def _check_batches(parts: dict[str, list[np.ndarray]]) -> None:
    """Every array ``[n, ...]`` of ``parts`` has a batch ``n`` of 1 or the same ``N``."""
    sizes = {f"{k}[{i}]": x.shape[0] for k, xs in parts.items() for i, x in enumerate(xs) if x.shape[0] != 1}
    if len(set(sizes.values())) > 1:
        given = ", ".join(f"{name} {n}" for name, n in sizes.items())
        raise ModelError("batch", f"leading batch axes differ ({given}); each must be absent, 1 or the same N")


def _action_prior(E: object | None, controls: tuple[int, ...]) -> np.ndarray | None:
    if E is None:
        return None
    U = math.prod(controls)
    arr = checks.distribution("E", E, ndim=1)
    arr = arr.reshape(-1, arr.shape[-1])
    if arr.shape[-1] != U:
        raise ModelError(
            "E",
            f"expected a prior over the {U} joint actions ({_times(controls)}; pymdp's E over "
            f"policies of length 1), got {arr.shape[-1]} entries",
        )
    if np.any(arr != arr[:1]):
        raise ModelError("E", "differs between runs; a model's E is shared by every run")
    return arr[0]


def _times(sizes: Sequence[int]) -> str:
    return " x ".join(str(n) for n in sizes)


# -- memory --------------------------------------------------------------------------------------------------


def _layout(modalities: _Parts, factors: _Parts, limit: float, sparse: bool | None) -> tuple[bool, bool]:
    """Whether ``A`` and ``B`` are built sparse, after checking the joint model fits in ``limit`` bytes. A part
    whose factors have a batch of ``N > 1`` is dense (sparse parts are shared by every run)."""
    runs = [max(x.shape[0] for x in p.arrays) for p in (modalities, factors)]
    if sparse is not None:
        sparse = checks.flag("sparse", sparse)
        if sparse and max(runs) > 1:
            raise ConfigError(
                "sparse",
                f"sparse joint arrays are shared by every run; A or B with a batch of "
                f"{max(runs)} models needs sparse=False or None",
            )
    ns, nu, no = factors.sizes, factors.controls, modalities.sizes
    S, U, O = math.prod(ns), math.prod(nu), math.prod(no)
    floor = 8 * S * (len(ns) + 3) + 32 * S * U + 8 * max(runs) * O
    if floor > limit:
        raise IntractableError(
            "num_states",
            f"the joint model has {S:,} states ({_times(ns)}) and {U:,} actions "
            f"({_times(nu)}), which need at least {format_bytes(floor)}, more than the memory "
            f"limit of {format_bytes(limit)}; use fewer or smaller factors or raise memory_limit",
        )
    dense = (16 * runs[0] * O * S, 16 * runs[1] * S * S * U)
    thin = _sparse_bytes(modalities, factors) if sparse is not False else (0, 0)
    chosen = [bool(sparse) and runs[i] == 1 for i in (0, 1)]
    if sparse is None:
        chosen = [runs[i] == 1 and thin[i] * 2 < dense[i] and S >= SPARSE_MIN_STATES for i in (0, 1)]
    need = [thin[i] if chosen[i] else dense[i] for i in (0, 1)]
    if sum(need) > limit:
        field = "B" if need[1] >= need[0] else "A"
        kinds = ["sparse" if c else "dense" for c in chosen]
        raise IntractableError(
            field,
            f"the joint model (S = {S:,} states = {_times(ns)}, O = {O:,} observations = "
            f"{_times(no)}, U = {U:,} actions = {_times(nu)}) needs about {format_bytes(need[0])} "
            f"for A ({kinds[0]}) and {format_bytes(need[1])} for B ({kinds[1]}), more than the "
            f"memory limit of {format_bytes(limit)}; use fewer or smaller factors, sparser "
            "arrays or a larger memory_limit",
        )
    return chosen[0], chosen[1]


def _sparse_bytes(modalities: _Parts, factors: _Parts) -> tuple[int, int]:
    """Bytes of the sparse joint ``A`` (a CSR matrix) and ``B`` (slices and the column table built from them),
    counted from the nonzeros of the factors: ``nnz(A[:, s]) = prod_m nnz(A_m[:, s])``, and likewise for ``B``."""
    ns = factors.sizes
    S, U = math.prod(ns), math.prod(factors.controls)
    nnz_A = _joint_counts([np.count_nonzero(a[0], axis=0) for a in modalities.arrays], modalities.deps, ns).sum()
    per_column = [np.count_nonzero(b[0], axis=0) for b in factors.arrays]  # [S_deps..., U_f]
    nnz_B = _joint_counts([n.sum(axis=-1) for n in per_column], factors.deps, ns).sum()
    width = max(1.0, float(_joint_counts([n.max(axis=-1) for n in per_column], factors.deps, ns).max()))
    A_bytes = 24 * int(nnz_A) + 8 * S
    B_bytes = 36 * int(nnz_B) + S * U * (28 + 12 * int(width))
    return A_bytes, B_bytes


def _joint_counts(counts: list[np.ndarray], deps: list[tuple[int, ...]], sizes: tuple[int, ...]) -> np.ndarray:
    """``prod_i counts_i[s_(deps_i)]`` for every joint state, ``[S_1, ..., S_F]`` (a broadcast view)."""
    F = len(sizes)
    total = np.ones((1,) * F)
    for c, d in zip(counts, deps, strict=True):
        total = total * _spread(c.astype(float), d, F, lead=0)
    return np.broadcast_to(total, sizes)


# -- the joint arrays ----------------------------------------------------------------------------------------


def _spread(x: np.ndarray, deps: Sequence[int], F: int, lead: int) -> np.ndarray:
    """``x [*lead axes, S_(deps[0]), S_(deps[1]), ..., *rest]`` as ``[*lead axes, (S_1 | 1), ..., (S_F | 1),
    *rest]``: the factor axes in order, size 1 for a factor ``x`` does not depend on (a view)."""
    k = len(deps)
    order = np.argsort(deps)
    x = np.moveaxis(x, [lead + int(i) for i in order], list(range(lead, lead + k)))
    shape = [*x.shape[:lead], *([1] * F), *x.shape[lead + k :]]
    for j, g in enumerate(sorted(deps)):
        shape[lead + g] = x.shape[lead + j]
    return x.reshape(shape)


def _only(i: int, n: int, k: int) -> tuple[int, ...]:
    """``k`` axes of size 1 but the ``i``-th, of size ``n``."""
    return tuple(n if j == i else 1 for j in range(k))


def _dense_likelihood(modalities: _Parts, num_states: tuple[int, ...]) -> np.ndarray:
    """``A[n, o, s] = prod_m A_m[n, o_m, s_(deps_m)]``: ``[n, O, S]``."""
    M, F = len(modalities.sizes), len(num_states)
    out = np.ones((1,) * (1 + M + F))
    for m, (a, d) in enumerate(zip(modalities.arrays, modalities.deps, strict=True)):
        x = _spread(a, d, F, lead=2)
        out = out * x.reshape(x.shape[:1] + _only(m, x.shape[1], M) + x.shape[2:])
    full = np.broadcast_to(out, (out.shape[0], *modalities.sizes, *num_states))
    return full.reshape(out.shape[0], math.prod(modalities.sizes), math.prod(num_states))


def _dense_transitions(factors: _Parts) -> np.ndarray:
    """``B[n, s', s, u] = prod_f B_f[n, s'_f, s_(deps_f), u_f]``: ``[n, S, S, U]``."""
    ns, nu = factors.sizes, factors.controls
    F = len(ns)
    out = np.ones((1,) * (1 + 3 * F))
    for f, (b, d) in enumerate(zip(factors.arrays, factors.deps, strict=True)):
        x = _spread(b, d, F, lead=2)
        out = out * x.reshape(x.shape[:1] + _only(f, x.shape[1], F) + x.shape[2 : 2 + F] + _only(f, x.shape[-1], F))
    full = np.broadcast_to(out, (out.shape[0], *ns, *ns, *nu))
    S = math.prod(ns)
    return full.reshape(out.shape[0], S, S, math.prod(nu))


def _state_columns(local: np.ndarray, deps: Sequence[int], num_states: tuple[int, ...]) -> sp.csc_array:
    """``local [K, S_(deps)...]`` as a sparse ``[K, S]`` matrix over the joint states (column ``s`` reads
    ``local[:, s_(deps)]``)."""
    ids = _spread(np.arange(math.prod(local.shape[1:])).reshape(local.shape[1:]), deps, len(num_states), lead=0)
    ids = np.broadcast_to(ids, num_states).ravel()
    return sp.csc_array(local.reshape(local.shape[0], -1))[:, ids]


def _face_split(X: sp.csc_array, Y: sp.csc_array) -> sp.csc_array:
    """The column-wise Kronecker product of ``X [p, S]`` and ``Y [q, S]``: ``Z[i * q + k, s] = X[i, s] Y[k, s]``,
    ``[p * q, S]``, in ``O(nnz(Z))``."""
    X, Y = sp.csc_array(X), sp.csc_array(Y)
    q, S = Y.shape
    cx, cy = np.diff(X.indptr).astype(np.int64), np.diff(Y.indptr).astype(np.int64)
    counts = cx * cy
    indptr = np.concatenate(([0], np.cumsum(counts)))
    col = np.repeat(np.arange(S), counts)
    j = np.arange(indptr[-1]) - indptr[col]
    ix = X.indptr[col] + j // cy[col]
    iy = Y.indptr[col] + j % cy[col]
    rows = X.indices[ix].astype(np.int64) * q + Y.indices[iy]
    return sp.csc_array((X.data[ix] * Y.data[iy], rows, indptr), shape=(X.shape[0] * q, S))


def _sparse_likelihood(modalities: _Parts, num_states: tuple[int, ...]) -> sp.csr_array:
    """The joint ``A [O, S]`` of one model (batch 1) as a CSR matrix."""
    parts = [_state_columns(a[0], d, num_states) for a, d in zip(modalities.arrays, modalities.deps, strict=True)]
    return sp.csr_array(reduce(_face_split, parts))


def _sparse_transitions(factors: _Parts) -> list[sp.csc_array]:
    """The joint ``B`` of one model (batch 1) as ``U`` sparse slices ``B[:, :, u]`` ``[S, S]``."""
    columns = [
        [_state_columns(b[0][..., u], d, factors.sizes) for u in range(b.shape[-1])]
        for b, d in zip(factors.arrays, factors.deps, strict=True)
    ]
    return [reduce(_face_split, [columns[f][u_f] for f, u_f in enumerate(us)]) for us in np.ndindex(*factors.controls)]


def _product_over(vectors: list[np.ndarray]) -> np.ndarray:
    """``D[n, s] = prod_f D_f[n, s_f]`` for ``D_f [n, S_f]``: ``[n, S]``."""
    F = len(vectors)
    out = reduce(np.multiply, [v.reshape(v.shape[:1] + _only(f, v.shape[1], F)) for f, v in enumerate(vectors)])
    return out.reshape(out.shape[0], -1)


def _sum_over(vectors: list[np.ndarray]) -> np.ndarray:
    """``L[n, o] = sum_m L_m[n, o_m]`` for ``L_m [n, O_m]``: ``[n, O]``."""
    M = len(vectors)
    out = reduce(np.add, [v.reshape(v.shape[:1] + _only(m, v.shape[1], M)) for m, v in enumerate(vectors)])
    return np.broadcast_to(out, (out.shape[0], *(v.shape[1] for v in vectors))).reshape(out.shape[0], -1)


# -- dpefe -> pymdp ------------------------------------------------------------------------------------------


def to_pymdp(
    model: GenerativeModel,
    *,
    num_states: Sequence[int] | None = None,
    num_controls: Sequence[int] | None = None,
    num_obs: Sequence[int] | None = None,
    form: str = "numpy",
    dependencies: bool = False,
) -> dict:
    """A joint model factorised back into pymdp's lists: the inverse of :func:`from_pymdp`.

    Args:
        model: a :class:`~dpefe.GenerativeModel` (one, or a batch ``[N, ...]``).
        num_states, num_controls, num_obs: the factors' ``S_f``, their ``U_f`` (one per factor) and the
            modalities' ``O_m``, whose products are the model's ``S``, ``U`` and ``O``; default one factor and
            one modality.
        form: ``"numpy"`` lists of numpy arrays; ``"legacy"`` numpy object arrays (``pymdp.legacy``); ``"jax"``
            lists of jax arrays with the leading batch axis of pymdp 1.x (``[1, ...]`` for one model).
        dependencies: False (default): every ``A[m]`` is ``[O_m, S_1, ..., S_F]`` and every ``B[f]``
            ``[S_f, S_f, U_f]``; True: the smallest ``A_dependencies`` and ``B_dependencies`` that hold, returned
            under those keys, and ``B[f]`` may then depend on other factors' states.

    Returns:
        ``{"A": [A_m], "B": [B_f], "C": [C_m] or None, "D": [D_f], "E": E}`` (plus ``"A_dependencies"`` and
        ``"B_dependencies"`` with ``dependencies``): ``C_m = log softmax`` of the modality's log-preferences,
        ``E [U]`` the prior over joint actions (pymdp's ``E`` for policies of length 1). A batched model, or
        ``form="jax"``, gives every array (and ``E``) a leading batch axis.

    Raises:
        ConfigError: for sizes whose product is not the model's, or an unknown ``form``.
        ModelError: (field ``A``, ``B``, ``log_C`` or ``D``) when the joint array is not the product (for
            ``log_C`` the sum) of its factors to within :data:`FACTOR_TOLERANCE`.
        ImportError: for ``form="jax"`` without jax installed.
    """
    if not isinstance(model, GenerativeModel):
        raise ConfigError("model", f"expected a GenerativeModel, got {type(model).__name__}")
    if form not in _FORMS:
        raise ConfigError("form", f"expected one of {', '.join(map(repr, _FORMS))}, got {form!r}")
    dependencies = checks.flag("dependencies", dependencies)
    N = model.batch_size
    ns = _sizes("num_states", num_states, model.num_states, "states")
    nu = _sizes("num_controls", num_controls, model.num_actions, "actions")
    no = _sizes("num_obs", num_obs, model.num_obs, "observations")
    if len(nu) != len(ns):
        raise ConfigError("num_controls", f"expected one number of controls per factor ({len(ns)}), got {list(nu)}")
    A_parts = _split_likelihood(model, no, ns, dependencies)
    B_parts = _split_transitions(model, ns, nu, dependencies)
    out = {
        "A": A_parts.arrays,
        "B": B_parts.arrays,
        "C": None if model.log_C is None else _split_preferences(_with_batch(model.log_C, 1), no),
        "D": _split_initial(model, ns),
    }
    converted = _in_form(out, model.E, form, N)
    if dependencies:
        converted["A_dependencies"] = [list(d) for d in A_parts.deps]
        converted["B_dependencies"] = [list(d) for d in B_parts.deps]
    return converted


def _sizes(field: str, value: object, total: int, what: str) -> tuple[int, ...]:
    if value is None:
        return (total,)
    if isinstance(value, str) or not isinstance(value, Sequence | np.ndarray) or len(value) == 0:
        raise ConfigError(field, f"expected a sequence of sizes, got {value!r}")
    sizes = tuple(checks.whole_number(field, n, low=1) for n in value)
    if math.prod(sizes) != total:
        raise ConfigError(
            field, f"the sizes {list(sizes)} multiply to {math.prod(sizes)}, but the model has {total} {what}"
        )
    return sizes


def _with_batch(x: np.ndarray, ndim: int) -> np.ndarray:
    """``x [..., *model axes]`` with exactly one leading batch axis."""
    x = np.asarray(x, dtype=float)
    return x.reshape((-1, *x.shape[x.ndim - ndim :]))


def _normalised(x: np.ndarray) -> np.ndarray:
    """``x [n, K, ...]`` with every column ``x[n, :, ...]`` summing to 1."""
    return x / x.sum(axis=1, keepdims=True)


def _unravel_rows(sizes: tuple[int, ...], i: int) -> sp.csr_array:
    """The 0/1 matrix ``[sizes[i], prod(sizes)]`` that sums a joint index over all but its ``i``-th part."""
    total = math.prod(sizes)
    codes = np.unravel_index(np.arange(total), sizes)[i]
    return sp.csr_array((np.ones(total), (codes, np.arange(total))), shape=(sizes[i], total))


def _varying(x: np.ndarray, lead: int, F: int) -> list[int]:
    """The factors along whose axis (``lead + g``) ``x`` changes by more than :data:`FACTOR_TOLERANCE`."""
    return [g for g in range(F) if np.max(np.abs(x - np.take(x, [0], axis=lead + g)), initial=0.0) > FACTOR_TOLERANCE]


def _reduce(x: np.ndarray, lead: int, F: int, keep: tuple[int, ...]) -> np.ndarray:
    """``x [*lead axes, S_1, ..., S_F, ...]`` with every factor axis not in ``keep`` taken at index 0."""
    index = tuple(0 if lead <= i < lead + F and i - lead not in keep else slice(None) for i in range(x.ndim))
    return x[index]


def _deviation_error(field: str, what: str, deviation: float) -> ModelError:
    return ModelError(
        field,
        f"does not factorise into {what}: the largest deviation from the product of its "
        f"factors is {deviation:.3g} > {FACTOR_TOLERANCE:g}",
    )


def _split_likelihood(model: GenerativeModel, no: tuple[int, ...], ns: tuple[int, ...], deps: bool) -> _Parts:
    """The modalities ``A_m [n, O_m, S_(deps)...]`` of the joint ``A``, checked by rebuilding it."""
    A = model.A
    if isinstance(A, FullyObserved):
        A = sp.eye_array(model.num_states, format="csr")
    elif isinstance(A, Dirichlet):
        A = A.mean()
    F = len(ns)
    if sp.issparse(A):
        full = [(_unravel_rows(no, m) @ A).toarray()[None] for m in range(len(no))]
    else:
        R = _with_batch(A, 2)
        R = R.reshape(R.shape[0], *no, R.shape[-1])
        full = [R.sum(axis=tuple(1 + j for j in range(len(no)) if j != m)) for m in range(len(no))]
    full = [_normalised(x.reshape(x.shape[0], x.shape[1], *ns)) for x in full]
    kept = [(tuple(_varying(x, 2, F)) or (0,)) if deps else tuple(range(F)) for x in full]
    parts = _Parts([_reduce(x, 2, F, k) for x, k in zip(full, kept, strict=True)], kept, no)
    if sp.issparse(A):
        rebuilt = _sparse_likelihood(parts, ns)
        diff = sp.csr_array(A - rebuilt.multiply(np.asarray(A.sum(axis=0)).reshape(1, -1)))
        deviation = float(np.max(np.abs(diff.data), initial=0.0))
    else:
        A3 = _with_batch(A, 2)
        deviation = float(np.max(np.abs(A3 - _dense_likelihood(parts, ns) * A3.sum(axis=1, keepdims=True))))
    if deviation > FACTOR_TOLERANCE:
        raise _deviation_error("A", f"modalities {list(no)} over factors {list(ns)}", deviation)
    return parts


def _known_slices(B: object) -> list[sp.csc_array] | None:
    """The slices ``B[:, :, u]`` of a known sparse ``B`` (a column table without background), else None."""
    if not isinstance(B, ColumnTable) or B.runs != 1 or np.any(B.base != 0) or np.any(B.total != 1):
        return None
    S, U = B.num_rows, B.cols[1]
    out = []
    for u in range(U):
        fill = B.fill[0, :, u].astype(np.int64)
        used = np.arange(B.width)[None, :] < fill[:, None]
        indptr = np.concatenate(([0], np.cumsum(fill)))
        out.append(sp.csc_array((B.val[0, :, u][used], B.idx[0, :, u][used], indptr), shape=(S, S)))
    return out


def _transition_marginals(model: GenerativeModel, ns: tuple[int, ...], nu: tuple[int, ...], every: bool):
    """For every factor ``f``, the sum over the other factors' next states of ``B[:, s, u]`` for the actions ``u``
    with the other factors' controls at 0 and the states ``s`` (``every``: all, ``[n, S_f, S_1, ..., S_F, U_f]``;
    else those with the other factors at 0, ``[n, S_f, S_f, U_f]``); and the slices of a sparse ``B`` (or None)."""
    F, S = len(ns), math.prod(ns)
    slices = _known_slices(model.B)
    Bd = _with_batch(model.dense_B(), 3) if slices is None else None
    out = []
    for f in range(F):
        picks = [int(np.ravel_multi_index(tuple(u_f if g == f else 0 for g in range(F)), nu)) for u_f in range(nu[f])]
        line = tuple(np.arange(ns[f]) if g == f else np.zeros(ns[f], dtype=np.intp) for g in range(F))
        states = np.arange(S) if every else np.ravel_multi_index(line, ns)
        if slices is not None:
            rows = _unravel_rows(ns, f)
            x = np.stack([(rows @ slices[u][:, states]).toarray() for u in picks], axis=-1)[None]
        else:
            y = Bd[..., picks][:, :, states]
            y = y.reshape(y.shape[0], *ns, *y.shape[2:])
            x = y.sum(axis=tuple(1 + g for g in range(F) if g != f))
        out.append(x.reshape(x.shape[0], ns[f], *(ns if every else (ns[f],)), nu[f]))
    return out, slices


def _split_transitions(model: GenerativeModel, ns: tuple[int, ...], nu: tuple[int, ...], deps: bool) -> _Parts:
    """The factors ``B_f [n, S_f, S_(deps)..., U_f]`` of the joint ``B``, checked by rebuilding it."""
    F = len(ns)
    full, slices = _transition_marginals(model, ns, nu, every=deps and F > 1)
    full = [_normalised(x) for x in full]
    if deps and F > 1:
        kept = [tuple(sorted(set(_varying(x, 2, F)) | {f})) for f, x in enumerate(full)]
        full = [_reduce(x, 2, F, k) for x, k in zip(full, kept, strict=True)]
    else:
        kept = [(f,) for f in range(F)]
    parts = _Parts(full, kept, ns, nu)
    if slices is not None:
        deviation = 0.0
        for joint, rebuilt in zip(slices, _sparse_transitions(parts), strict=True):
            diff = sp.csr_array(joint - rebuilt.multiply(np.asarray(joint.sum(axis=0)).reshape(1, -1)))
            deviation = max(deviation, float(np.max(np.abs(diff.data), initial=0.0)))
    else:
        Bd = _with_batch(model.dense_B(), 3)
        deviation = float(np.max(np.abs(Bd - _dense_transitions(parts) * Bd.sum(axis=1, keepdims=True))))
    if deviation > FACTOR_TOLERANCE:
        hint = "" if deps else "; dependencies=True lets B[f] depend on other factors' states"
        raise _deviation_error("B", f"factors {list(ns)} with controls {list(nu)}{hint}", deviation)
    return parts


def _split_preferences(L: np.ndarray, no: tuple[int, ...]) -> list[np.ndarray]:
    """``log softmax(C_m)`` ``[n, O_m]`` of a joint ``log_C [n, O]`` that is a sum over modalities."""
    M = len(no)
    R = L.reshape(L.shape[0], *no)
    corner = R[(slice(None),) + (0,) * M]
    parts = []
    for m in range(M):
        c = R[(slice(None),) + tuple(slice(None) if j == m else 0 for j in range(M))]
        parts.append(c if m == 0 else c - corner[:, None])
    deviation = float(np.max(np.abs(L - _sum_over(parts))))
    if deviation > FACTOR_TOLERANCE:
        raise ModelError(
            "log_C",
            f"is not a sum of log-preferences of the modalities {list(no)}: the largest "
            f"deviation is {deviation:.3g} > {FACTOR_TOLERANCE:g}",
        )
    return [log_softmax(c, axis=-1) for c in parts]


def _split_initial(model: GenerativeModel, ns: tuple[int, ...]) -> list[np.ndarray]:
    """The factors' priors ``D_f [n, S_f]`` of a joint ``D`` that is their outer product."""
    D = model.D.mean() if isinstance(model.D, Dirichlet) else model.D
    D2 = _with_batch(D, 1)
    R = D2.reshape(D2.shape[0], *ns)
    F = len(ns)
    parts = [_normalised(R.sum(axis=tuple(1 + g for g in range(F) if g != f))) for f in range(F)]
    deviation = float(np.max(np.abs(D2 - _product_over(parts) * D2.sum(axis=1, keepdims=True))))
    if deviation > FACTOR_TOLERANCE:
        raise _deviation_error("D", f"factors {list(ns)}", deviation)
    return parts


def _in_form(parts: dict[str, list[np.ndarray] | None], E: np.ndarray, form: str, N: int | None) -> dict:
    """The lists of ``parts`` (arrays ``[1 or N, ...]``) and ``E [U]`` in ``form``: the batch axis dropped for an
    unbatched model in numpy forms, else broadcast to ``N`` (1 for one model)."""
    batch = 1 if N is None else N
    keep_axis = form == "jax" or N is not None

    def one(x: np.ndarray) -> np.ndarray:
        x = np.broadcast_to(x, (batch, *x.shape[1:]))
        return np.array(x if keep_axis else x[0])

    out: dict = {k: None if v is None else [one(x) for x in v] for k, v in parts.items()}
    if form == "jax":
        jnp = _jax_numpy()
        out = {k: None if v is None else [jnp.asarray(x) for x in v] for k, v in out.items()}
        out["E"] = jnp.asarray(one(np.asarray(E)[None]))
    elif form == "legacy":
        out = {k: None if v is None else _object_array(v) for k, v in out.items()}
    out["E"] = out.get("E", one(np.asarray(E)[None]))
    return out


def _object_array(items: list[np.ndarray]) -> np.ndarray:
    """pymdp.legacy's object array of ``items`` (never stacked, even when their shapes agree)."""
    out = np.empty(len(items), dtype=object)
    for i, x in enumerate(items):
        out[i] = x
    return out


def _jax_numpy():
    try:
        import jax.numpy as jnp
    except ImportError:
        raise ImportError(
            "to_pymdp(..., form='jax') needs jax: pip install jax (or inferactively-pymdp>=1.0)"
        ) from None
    return jnp
