"""Sparse HMM decoders in log space (thesis §8.3.1).

The route-network HMM has N states but only a handful of allowed moves per state, so every
algorithm here works on the stored entries of a sparse transition matrix: one step costs
O(nnz), never O(N^2), and there is no Python loop over states (loops run over time only).

Conventions, shared by every function:

- ``log_prior`` (N,): log p(x_1), the distribution of the state at the *first* observation
  (as in hmmlearn's ``startprob_``); a caller with a prior over an earlier state x_0 pushes it
  through its first transition itself.
- ``log_trans`` (N, N) ``scipy.sparse`` CSR: ``data`` = log p(x_t = j | x_{t-1} = i) in row i,
  column j; the *stored* entries are the allowed moves (an explicit 0.0 is a move of
  probability one). Rows may sum to less than one: the missing mass is the thesis's dead-end
  state (Eqs. 8.4-8.5), which emits nothing and is never decoded. Any function also accepts a
  prepared :class:`Transitions` (build it once with :func:`prepare` and reuse it), or a
  sequence of T-1 of either, one per step, for motion-dependent transitions (Eq. 8.2: the
  transition into step t is ``log_trans[t-1]``).
- ``log_emis`` (T, N): log p(z_t | x_t); ``-inf`` marks an impossible state.

Max-plus step (Viterbi): for every stored entry (i -> j) the candidate ``delta[i] + log p``;
entries are kept in column (destination) order, so ``np.maximum.reduceat`` gives each
destination's best and the first entry equal to it is the back-pointer.
Sum-product step (forward): ``P^T alpha`` with P = exp(log_trans) as a CSR of the transpose
(the CSC arrays read as CSR), in scaled probability space.

Reset (``reset=rho``, ``log_reset``; :func:`viterbi`, :func:`forward`,
:func:`forward_backward`): each step, with probability rho the state jumps to a broad
distribution r_t (uniform, or ``log_reset`` normalised) whatever it was, so the transition
is ``(1 - rho) P_t + rho 1 r_t^T``: a rank-1 term the recursions add in O(N) a step,
``(1 - rho) P^T alpha + rho (sum alpha) r_t`` forward, ``(1 - rho) P b + rho (r_t . b) 1``
backward; max-plus, the stored moves' log((1 - rho) p_ij + rho r_t(j)) (O(nnz)) against the
jump from the best source, log(rho r_t(j)) + max_i delta_i. The transitions stay sparse.
It lets a decode leave a wrong basin the sparse moves alone cannot (the dead-end mass of
Eqs. 8.4-8.5 is still lost first). ``reset=0`` runs the plain code.
"""

from __future__ import annotations

import importlib
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, TypeAlias

import numpy as np
from scipy import sparse

__all__ = [
    "DecodeResult",
    "OnlineDecoder",
    "Transitions",
    "forward",
    "forward_backward",
    "fixed_lag",
    "k_best",
    "prepare",
    "viterbi",
]

NEG_INF = -np.inf

try:  # optional accelerator: the same loops compiled; numpy is the reference and fallback
    _numba: Any = importlib.import_module("numba")
except ImportError:  # pragma: no cover - exercised where numba is absent
    _numba = None

try:  # scipy's CSR product loop itself: ``A @ x`` without its checks (70 us a step at 10k)
    _csr_matvec: Callable[..., None] | None = importlib.import_module(
        "scipy.sparse._sparsetools"
    ).csr_matvec
except (ImportError, AttributeError):  # pragma: no cover - another scipy layout
    _csr_matvec = None


@dataclass(frozen=True)
class DecodeResult:
    """A decoded state path and its joint log-probability log p(x_{1:T}, z_{1:T}).

    ``gap`` is the log-score margin: for the best of :func:`k_best` its margin over the
    runner-up (the thesis's confidence measure, §8.3.1), for the others how far they are
    behind the best; ``nan`` when not computed. A path with ``log_score == -inf`` means no
    state sequence is compatible with the observations ("no match", not an exception).

    Parameters
    ----------
    states : array (T,) of int
        The state at each step (``-1`` everywhere when no path exists).
    log_score : float
        log p(x_{1:T}, z_{1:T}) of the path.
    gap : float
        The log-score margin described above (default ``nan``).

    Examples
    --------
    >>> res = DecodeResult(np.array([0, 1, 1]), -3.771)
    >>> res.states.tolist(), res.log_score, bool(np.isnan(res.gap))
    ([0, 1, 1], -3.771, True)
    """

    states: np.ndarray  # (T,) int
    log_score: float
    gap: float = float("nan")


@dataclass(frozen=True, eq=False)
class Transitions:
    """A sparse log-transition matrix prepared for O(nnz) max-plus and sum-product steps.

    Entries are stored in column order (CSC): ``src[e]`` is the source of entry e,
    ``log_p[e]`` its log-probability; the non-empty columns are ``dest`` with their entries
    starting at ``starts``; ``seg[e]`` is the index in ``dest`` of entry e's column.
    ``grouped``: the leading states in groups of eight (see :func:`prepare`). The derived
    forms (probabilities, the forward matrix, the online steps' arrays) are computed once,
    when first needed, or all at once by :meth:`warm`.

    Parameters
    ----------
    n : int
        The number of states N.
    src, log_p : array (nnz,)
        Each entry's source state and log-probability, in column order.
    indptr : array (N + 1,)
        The CSC column pointer.
    starts, dest : array (S,)
        The non-empty columns and where their entries start.
    seg : array (nnz,)
        The position in ``dest`` of each entry's column.
    grouped : int
        How many leading states come in groups of eight (0: none).

    Examples
    --------
    >>> from scipy import sparse
    >>> moves = (np.log([0.5, 0.5, 1.0]), ([0, 0, 1], [0, 1, 1]))  # 0 -> 0, 0 -> 1, 1 -> 1
    >>> tr = prepare(sparse.csr_matrix(moves, shape=(2, 2)))
    >>> tr.nnz, tr.src.tolist(), tr.dest.tolist(), tr.p.tolist()
    (3, [0, 0, 1], [0, 1], [0.5, 0.5, 1.0])
    """

    n: int
    src: np.ndarray  # (nnz,) int32
    log_p: np.ndarray  # (nnz,) float64
    indptr: np.ndarray  # (N+1,) CSC column pointer
    starts: np.ndarray  # (S,) start of each non-empty column's entries
    dest: np.ndarray  # (S,) the non-empty columns
    seg: np.ndarray  # (nnz,) int32, position in ``dest`` of each entry's column
    _csr: sparse.csr_matrix | None = field(default=None, repr=False)
    grouped: int = 0  # leading states in groups of eight (node-states), for numpy's step

    @property
    def nnz(self) -> int:
        return len(self.src)

    @cached_property
    def p(self) -> np.ndarray:
        """exp(log_p): the stored transition probabilities, in column order."""
        return np.exp(self.log_p)

    @cached_property
    def prob_t(self) -> sparse.csr_matrix:
        """exp(log_trans)^T as CSR: ``prob_t @ alpha`` is the forward prediction."""
        return sparse.csr_matrix((self.p, self.src, self.indptr), shape=(self.n, self.n))

    @cached_property
    def compact(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Column order in 32-bit form for the online fused step: (indptr, src, log p, p).
        Half the memory traffic of the float64 arrays; scores are accumulated in float64."""
        return (
            self.indptr.astype(np.int32 if self.nnz < 2**31 else np.int64),
            self.src,
            self.log_p.astype(np.float32),
            self.p.astype(np.float32),
        )

    @cached_property
    def prob_t32(self) -> sparse.csr_matrix:
        """``prob_t`` in float32 over the compact arrays (no copy): numpy's online
        sum-product step, one sparse product in column order."""
        indptr, src, _, p = self.compact
        return sparse.csr_matrix((p, src, indptr), shape=(self.n, self.n), copy=False)

    @cached_property
    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Row (source) order for numpy's beam step: (indptr, position of each entry in
        column order), 32-bit (int64 past 2**31 entries); within a row, destinations
        ascend. 4 bytes per entry: destinations and probabilities are read from the
        column-order arrays (``dest[seg[pos]]``, ``compact``) through the positions."""
        order = np.argsort(self.src, kind="stable")  # column order within each row
        counts = np.bincount(self.src, minlength=self.n)
        itype = np.int32 if self.nnz < 2**31 else np.int64
        return np.r_[0, np.cumsum(counts)].astype(itype), order.astype(itype)

    @cached_property
    def by_source(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Row (source) order for the compiled beam step: (indptr, destination, log p, p)."""
        indptr, pos = self.rows
        dst = self.dest[self.seg[pos]].astype(np.int32)
        return indptr, dst, self.log_p[pos].astype(np.float32), self.p[pos].astype(np.float32)

    @cached_property
    def blocks(self) -> _Blocks:
        """The block form for numpy's online step (:func:`_blocks`)."""
        return _blocks(self)

    @cached_property
    def prob(self) -> sparse.csr_matrix:
        """exp(log_trans) as CSR: ``prob @ b`` is the backward recursion."""
        return self.prob_t.T.tocsr()

    def warm(self) -> Transitions:
        """Compute the derived forms now (the online step's compact and by-source arrays,
        the forward matrix) so that no later step pays for them."""
        _ = self.compact, self.prob_t
        _ = self.by_source if _kernel is not None else self.rows
        if _kernel is None:
            _ = self.prob_t32
            if self.grouped:
                _ = self.blocks
        return self

    @property
    def nbytes(self) -> int:
        """Bytes held by the prepared arrays and the derived forms computed so far
        (proportional to nnz + N)."""
        arrays = [self.src, self.log_p, self.indptr, self.starts, self.dest, self.seg]
        extra = 0
        for name in ("p", "compact", "rows", "by_source", "prob_t", "prob", "blocks"):
            v = self.__dict__.get(name)  # prob_t32 shares the compact arrays
            if isinstance(v, _Blocks):
                extra += v.nbytes
            elif isinstance(v, np.ndarray):
                arrays.append(v)
            elif isinstance(v, tuple):
                arrays += list(v)
            elif v is not None:
                arrays += [v.data, v.indices, v.indptr]
        return _unique_bytes(arrays) + extra


def _unique_bytes(arrays: Sequence[np.ndarray]) -> int:
    """The bytes of ``arrays``, a buffer shared by several (a view, a matrix over another
    form's arrays) counted once."""
    seen: dict[int, int] = {}
    for a in arrays:
        base = a
        while isinstance(base.base, np.ndarray):
            base = base.base
        seen[id(base)] = max(seen.get(id(base), 0), base.nbytes)
    return sum(seen.values())


#: A log-transition matrix: scipy.sparse, or prepared once by :func:`prepare`.
LogTrans: TypeAlias = "sparse.spmatrix | sparse.sparray | Transitions"
#: One matrix for every step, or one per step (T-1 of them).
LogTransSteps: TypeAlias = "LogTrans | Sequence[LogTrans]"


def _shape(m: sparse.spmatrix | sparse.sparray) -> tuple[int, int]:
    """A sparse matrix's shape (scipy-stubs declare ``shape`` on spmatrix only)."""
    shape = m.shape  # type: ignore[union-attr]
    return int(shape[0]), int(shape[1])


def prepare(
    log_trans: sparse.spmatrix | sparse.sparray | Transitions, *, grouped: int | None = None
) -> Transitions:
    """Prepare a sparse log-transition matrix once (column order, segment tables).

    Parameters
    ----------
    log_trans : sparse (N, N) or Transitions
        log p(x_t = j | x_{t-1} = i) at row i, column j (module docstring).
    grouped : int, optional
        The leading states form groups of eight (a route node's heading states): numpy's
        online step then works on dense blocks between groups (a speed-up only, the same
        results). Default 0, or the given Transitions' own.

    Returns
    -------
    Transitions
        The matrix in column order with its segment tables (``log_trans`` itself when
        it already is one with the same grouping).

    Examples
    --------
    >>> from scipy import sparse
    >>> tr = prepare(sparse.csr_matrix(np.log([[0.9, 0.1], [0.2, 0.8]])))
    >>> tr.n, tr.nnz, tr.src.tolist(), tr.log_p.round(3).tolist()
    (2, 4, [0, 1, 0, 1], [-0.105, -1.609, -2.303, -0.223])
    """
    if isinstance(log_trans, Transitions):
        if grouped is None or grouped == log_trans.grouped:
            return log_trans
        return replace(log_trans, grouped=grouped)
    if not sparse.issparse(log_trans):
        raise TypeError("log_trans must be a scipy.sparse matrix or a prepared Transitions")
    n_rows, n_cols = _shape(log_trans)
    if n_rows != n_cols:
        raise ValueError(f"log_trans must be square, got {(n_rows, n_cols)}")
    csc = sparse.csc_matrix(log_trans)  # keeps explicit zeros (log p = 0 is a sure move)
    csc.sum_duplicates()
    csc.sort_indices()
    indptr = csc.indptr.astype(np.int64)
    counts = np.diff(indptr)
    dest = np.flatnonzero(counts)
    seg = np.repeat(np.arange(len(dest), dtype=np.int32), counts[dest])
    return Transitions(
        n=n_rows,
        src=csc.indices.astype(np.int32),
        log_p=np.asarray(csc.data, dtype=np.float64),
        indptr=indptr,
        starts=indptr[dest],
        dest=dest,
        seg=seg,
        grouped=grouped or 0,
    )


def _per_step(log_trans: LogTransSteps, n_steps: int) -> list[Transitions]:
    """One prepared matrix per transition (t = 1..T-1), sharing a single one if fixed."""
    if isinstance(log_trans, Sequence) and not isinstance(log_trans, Transitions):
        if len(log_trans) != n_steps:
            raise ValueError(f"need {n_steps} transition matrices, got {len(log_trans)}")
        return [prepare(m) for m in log_trans]
    one = prepare(log_trans)
    return [one] * n_steps


def _check(log_prior: np.ndarray, log_emis: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    log_prior = np.asarray(log_prior, dtype=np.float64)
    log_emis = np.asarray(log_emis, dtype=np.float64)
    if log_emis.ndim != 2 or log_emis.shape[1] != n or log_prior.shape != (n,):
        raise ValueError(
            f"shapes: log_prior {log_prior.shape}, log_emis {log_emis.shape}, {n} states"
        )
    if len(log_emis) == 0:
        raise ValueError("log_emis has no time steps")
    return log_prior, log_emis


def _n_states(log_trans: LogTransSteps) -> int:
    first = log_trans[0] if isinstance(log_trans, Sequence) else log_trans
    return first.n if isinstance(first, Transitions) else _shape(first)[0]


# --- max-plus (Viterbi) ------------------------------------------------------------------


def _segment_argmax(
    vals: np.ndarray, starts: np.ndarray, seg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per segment (contiguous, non-empty) the maximum and the first entry attaining it."""
    best = np.maximum.reduceat(vals, starts)
    hit = np.flatnonzero(vals == best[seg])
    hs = seg[hit]
    first = hit[np.r_[True, hs[1:] != hs[:-1]]]
    return best, first


def _maxplus_loops(
    indptr: np.ndarray,
    src: np.ndarray,
    log_p: np.ndarray,
    delta: np.ndarray,
    alpha: np.ndarray,
    prob: np.ndarray,
    out: np.ndarray,
    back: np.ndarray,
    pred: np.ndarray,
) -> None:
    """Per destination column: best source (max-plus) and, if ``alpha`` is given, the
    forward prediction sum_i alpha[i] p(j | i), in one pass over the stored entries."""
    n = len(indptr) - 1
    fused = len(alpha) > 0
    for j in range(n):
        best = -np.inf
        arg = -1
        acc = 0.0
        for e in range(indptr[j], indptr[j + 1]):
            i = src[e]
            v = delta[i] + log_p[e]
            if v > best:
                best = v
                arg = i
            if fused:
                acc += alpha[i] * prob[e]
        out[j] = best
        back[j] = arg
        if fused:
            pred[j] = acc


def _active_loops(
    indptr: np.ndarray,
    dst: np.ndarray,
    log_p: np.ndarray,
    prob: np.ndarray,
    active: np.ndarray,
    delta: np.ndarray,
    alpha: np.ndarray,
    out: np.ndarray,
    back: np.ndarray,
    pred: np.ndarray,
) -> None:
    """The fused step over the out-moves of the ``active`` sources only (scatter form)."""
    for k in range(len(active)):
        i = active[k]
        di = delta[i]
        ai = alpha[i]
        for e in range(indptr[i], indptr[i + 1]):
            j = dst[e]
            v = di + log_p[e]
            if v > out[j]:
                out[j] = v
                back[j] = i
            pred[j] += ai * prob[e]


_EMPTY = np.empty(0)
_active_kernel: Callable[..., None] | None = (
    _numba.njit(cache=True, nogil=True)(_active_loops) if _numba is not None else None
)
_kernel: Callable[..., None] | None = (
    _numba.njit(cache=True, nogil=True)(_maxplus_loops) if _numba is not None else None
)


def maxplus_step(
    tr: Transitions, delta: np.ndarray, *, accelerated: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """max_i (delta[i] + log p(j | i)) for every j, and the arg-max source (-1: none).

    The Viterbi recursion's step (and the online decoder's), O(nnz).

    Parameters
    ----------
    tr : Transitions
        The prepared log-transition matrix (:func:`prepare`).
    delta : ndarray, shape (n,)
        Log-scores of the states at the previous step.
    accelerated : bool, default=True
        Use the compiled kernel when it is available (the same result as numpy's).

    Returns
    -------
    best : ndarray, shape (n,)
        Best log-score of reaching each state (-inf: unreachable).
    back : ndarray of int32, shape (n,)
        The source state of that best (-1: unreachable).

    Examples
    --------
    >>> from scipy import sparse
    >>> moves = (np.log([0.5, 0.5, 1.0]), ([0, 0, 1], [0, 1, 1]))  # 0 -> 0, 0 -> 1, 1 -> 1
    >>> tr = prepare(sparse.csr_matrix(moves, shape=(2, 2)))
    >>> best, back = maxplus_step(tr, np.log([0.2, 0.8]))
    >>> np.exp(best).round(6).tolist(), back.tolist()  # 1 stays 1: 0.8 beats 0.2 * 0.5
    ([0.1, 0.8], [0, 1])
    """
    if accelerated and _kernel is not None:
        out = np.empty(tr.n)
        back = np.empty(tr.n, dtype=np.int32)
        _kernel(tr.indptr, tr.src, tr.log_p, delta, _EMPTY, _EMPTY, out, back, _EMPTY)
        return out, back
    out = np.full(tr.n, NEG_INF)
    back = np.full(tr.n, -1, dtype=np.int32)
    if tr.nnz == 0:
        return out, back
    best, first = _segment_argmax(delta[tr.src] + tr.log_p, tr.starts, tr.seg)
    out[tr.dest] = best
    back[tr.dest] = tr.src[first]
    return out, back


def _backtrack(back: np.ndarray | Sequence[np.ndarray | _LazyBack], last: int) -> np.ndarray:
    states = np.empty(len(back) + 1, dtype=np.int64)
    states[-1] = last
    for t in range(len(back) - 1, -1, -1):
        states[t] = back[t][states[t + 1]]
    return states


def _reset_rows(
    reset: float, log_reset: np.ndarray | None, n: int, n_t: int
) -> Callable[[int], np.ndarray] | None:
    """The reset's landing distribution of the transition into step t, r_t (N,) summing
    to 1 (zeros: no landing at that step), as a function of t; None when ``reset`` is 0.
    ``log_reset`` (N,) or (T, N) unnormalised log weights (row t for the step into t; row 0
    unused), None: uniform."""
    if not 0.0 <= reset < 1.0:
        raise ValueError(f"reset must be in [0, 1), got {reset}")
    if reset == 0.0:
        return None
    if log_reset is None:
        uniform = np.full(n, 1.0 / n)
        return lambda t: uniform
    lr = np.asarray(log_reset, dtype=np.float64)
    if lr.shape not in ((n,), (n_t, n)):
        raise ValueError(f"log_reset must have shape ({n},) or ({n_t}, {n}), got {lr.shape}")
    rows = np.atleast_2d(lr)
    top = rows.max(axis=1, keepdims=True)
    w = np.exp(rows - np.where(np.isfinite(top), top, 0.0))
    s = w.sum(axis=1, keepdims=True)
    w = np.divide(w, s, out=np.zeros_like(w), where=s > 0)
    return (lambda t: w[0]) if lr.ndim == 1 else (lambda t: w[t])


def _reset_maxplus(
    tr: Transitions, delta: np.ndarray, reset: float, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The exact max-plus step of ``(1 - rho) P + rho 1 r^T``: a stored move i -> j scores
    log((1 - rho) p_ij + rho r_j) (O(nnz), the step's own cost), any other source the jump
    log(rho r_j), whose best is the best source overall (if that source has a stored move
    into j, its stored score is the larger: the maximum is the same)."""
    with np.errstate(divide="ignore"):
        log_r = math.log(reset) + np.log(r)
        lp = np.logaddexp(tr.log_p + math.log1p(-reset), log_r[tr.dest[tr.seg]])
    best, back = maxplus_step(replace(tr, log_p=lp), delta)
    i = int(np.argmax(delta))
    jump = delta[i] + log_r
    win = jump > best
    best[win] = jump[win]
    back[win] = i
    return best, back


def viterbi(
    log_prior: np.ndarray,
    log_trans: LogTransSteps,
    log_emis: np.ndarray,
    *,
    reset: float = 0.0,
    log_reset: np.ndarray | None = None,
) -> DecodeResult:
    """The most likely state path (max-plus Viterbi, O(nnz) per step, O(N·T) back-pointers).

    Parameters
    ----------
    log_prior : array (N,)
        log p(x_1).
    log_trans : sparse (N, N), Transitions, or a sequence of T-1 of them
        log p(x_t = j | x_{t-1} = i) at row i, column j (module docstring).
    log_emis : array (T, N)
        log p(z_t | x_t).
    reset : float, default 0.0
        rho, the probability a step of jumping to ``log_reset``'s distribution (module
        docstring: a rank-1 term, O(N) a step); 0: the plain recursion, bit for bit.
    log_reset : array (N,) or (T, N), optional
        Unnormalised log weights of where a reset lands (row t: the step into t); None:
        uniform over the states.

    Returns
    -------
    DecodeResult
        The path and its joint log-probability (``-inf`` and states ``-1``: no path).

    Examples
    --------
    Two sticky states; the second and third observations favour state 1:

    >>> from scipy import sparse
    >>> log_trans = sparse.csr_matrix(np.log([[0.9, 0.1], [0.2, 0.8]]))
    >>> log_emis = np.log([[0.9, 0.1], [0.2, 0.8], [0.2, 0.8]])
    >>> best = viterbi(np.log([0.5, 0.5]), log_trans, log_emis)
    >>> best.states.tolist(), round(best.log_score, 3)
    ([0, 1, 1], -3.771)
    """
    n = _n_states(log_trans)
    log_prior, log_emis = _check(log_prior, log_emis, n)
    steps = _per_step(log_trans, len(log_emis) - 1)
    jump = _reset_rows(reset, log_reset, n, len(log_emis))
    delta = log_prior + log_emis[0]
    back = np.empty((len(log_emis) - 1, n), dtype=np.int32)
    for t, tr in enumerate(steps, start=1):
        if jump is None:
            delta, back[t - 1] = maxplus_step(tr, delta)
        else:
            delta, back[t - 1] = _reset_maxplus(tr, delta, reset, jump(t))
        delta += log_emis[t]
    last = int(np.argmax(delta))
    score = float(delta[last])
    if score == NEG_INF:
        return DecodeResult(np.full(len(log_emis), -1, dtype=np.int64), NEG_INF)
    return DecodeResult(_backtrack(back, last), score)


# --- sum-product (forward, backward) -------------------------------------------------------


def _scaled_emission(log_emis_t: np.ndarray) -> tuple[np.ndarray, float]:
    """exp(log_emis_t - max) and the max (emission likelihoods up to a known factor)."""
    top = float(np.max(log_emis_t))
    if top == NEG_INF:
        return np.zeros_like(log_emis_t), NEG_INF
    out = np.zeros_like(log_emis_t)
    ok = log_emis_t > NEG_INF
    out[ok] = np.exp(log_emis_t[ok] - top)
    return out, top


def _floor_to(dtype: np.dtype[Any], x: float) -> np.floating[Any]:
    """The largest number of ``dtype`` at most ``x``: ``a > _floor_to(a.dtype, x)`` is
    ``a > x`` without converting ``a``."""
    y = dtype.type(x)
    return np.nextafter(y, dtype.type(NEG_INF)) if float(y) > x else y


def _normalise(a: np.ndarray, *, inplace: bool = False) -> tuple[np.ndarray, float]:
    s = float(a.sum())
    if s <= 0.0 or not np.isfinite(s):
        return np.zeros_like(a), NEG_INF
    if inplace:  # the caller's own array: no new N-array
        return np.divide(a, a.dtype.type(s), out=a), float(np.log(s))
    return a / s, float(np.log(s))


def _prior_prob(log_prior: np.ndarray) -> np.ndarray:
    top = float(np.max(log_prior))
    if top == NEG_INF:
        raise ValueError("log_prior gives no state a positive probability")
    return np.exp(log_prior - top)


def forward(
    log_prior: np.ndarray,
    log_trans: LogTransSteps,
    log_emis: np.ndarray,
    *,
    reset: float = 0.0,
    log_reset: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Filtered posteriors p(x_t | z_{1:t}) (T, N) and the log-likelihood log p(z_{1:T}).

    Parameters
    ----------
    log_prior : array (N,)
        log p(x_1).
    log_trans : sparse (N, N), Transitions, or a sequence of T-1 of them
        log p(x_t = j | x_{t-1} = i) at row i, column j (module docstring).
    log_emis : array (T, N)
        log p(z_t | x_t).
    reset : float, default 0.0
        rho, the probability a step of jumping to ``log_reset``'s distribution (module
        docstring: a rank-1 term, O(N) a step); 0: the plain recursion, bit for bit.
    log_reset : array (N,) or (T, N), optional
        Unnormalised log weights of where a reset lands (row t: the step into t); None:
        uniform over the states.

    Returns
    -------
    alphas : array (T, N)
        p(x_t | z_{1:t}), each row summing to 1.
    loglik : float
        log p(z_{1:T}) (``-inf`` when no state sequence fits the observations).

    Examples
    --------
    >>> from scipy import sparse
    >>> log_trans = sparse.csr_matrix(np.log([[0.9, 0.1], [0.2, 0.8]]))
    >>> log_emis = np.log([[0.9, 0.1], [0.2, 0.8], [0.2, 0.8]])
    >>> alphas, loglik = forward(np.log([0.5, 0.5]), log_trans, log_emis)
    >>> alphas.round(2).tolist(), round(loglik, 3)
    ([[0.9, 0.1], [0.55, 0.45], [0.26, 0.74]], -2.691)
    """
    n = _n_states(log_trans)
    log_prior, log_emis = _check(log_prior, log_emis, n)
    jump = _reset_rows(reset, log_reset, n, len(log_emis))
    steps = _per_step(log_trans, len(log_emis) - 1)
    alphas, _, loglik = _forward_pass(log_prior, steps, log_emis, reset, jump)
    return alphas, loglik


def _forward_pass(
    log_prior: np.ndarray,
    steps: Sequence[Transitions],
    log_emis: np.ndarray,
    reset: float = 0.0,
    jump: Callable[[int], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Scaled forward pass: alphas (T, N) normalised, emissions exp-scaled, log-likelihood;
    ``jump`` (:func:`_reset_rows`) adds the reset's rank-1 term."""
    n_t, n = log_emis.shape
    alphas = np.empty((n_t, n))
    emis = np.empty((n_t, n))
    top_prior = float(np.max(log_prior))
    loglik = top_prior
    pred = _prior_prob(log_prior)
    for t in range(n_t):
        if t > 0:
            pred = steps[t - 1].prob_t @ alphas[t - 1]
            if jump is not None:  # (1 - rho) P^T alpha + rho (sum alpha) r_t
                pred = (1.0 - reset) * pred + (reset * float(alphas[t - 1].sum())) * jump(t)
        emis[t], top = _scaled_emission(log_emis[t])
        alphas[t], log_s = _normalise(pred * emis[t])
        loglik += top + log_s
    return alphas, emis, loglik


def forward_backward(
    log_prior: np.ndarray,
    log_trans: LogTransSteps,
    log_emis: np.ndarray,
    *,
    reset: float = 0.0,
    log_reset: np.ndarray | None = None,
) -> np.ndarray:
    """Smoothed posteriors p(x_t | z_{1:T}) (T, N), scaled forward-backward.

    Parameters
    ----------
    log_prior : array (N,)
        log p(x_1).
    log_trans : sparse (N, N), Transitions, or a sequence of T-1 of them
        log p(x_t = j | x_{t-1} = i) at row i, column j (module docstring).
    log_emis : array (T, N)
        log p(z_t | x_t).
    reset : float, default 0.0
        rho, the probability a step of jumping to ``log_reset``'s distribution (module
        docstring: a rank-1 term, O(N) a step); 0: the plain recursion, bit for bit.
    log_reset : array (N,) or (T, N), optional
        Unnormalised log weights of where a reset lands (row t: the step into t); None:
        uniform over the states.

    Returns
    -------
    array (T, N)
        p(x_t | z_{1:T}), each row summing to 1.

    Examples
    --------
    >>> from scipy import sparse
    >>> log_trans = sparse.csr_matrix(np.log([[0.9, 0.1], [0.2, 0.8]]))
    >>> log_emis = np.log([[0.9, 0.1], [0.2, 0.8], [0.2, 0.8]])
    >>> forward_backward(np.log([0.5, 0.5]), log_trans, log_emis).round(2).tolist()
    [[0.67, 0.33], [0.32, 0.68], [0.26, 0.74]]
    """
    n = _n_states(log_trans)
    log_prior, log_emis = _check(log_prior, log_emis, n)
    steps = _per_step(log_trans, len(log_emis) - 1)
    jump = _reset_rows(reset, log_reset, n, len(log_emis))
    alphas, emis, _ = _forward_pass(log_prior, steps, log_emis, reset, jump)
    post = np.empty_like(alphas)
    beta = np.ones(n)
    post[-1] = alphas[-1]
    for t in range(len(log_emis) - 2, -1, -1):
        if jump is None:
            beta = steps[t].prob @ (beta * emis[t + 1])
        else:  # (1 - rho) P b + rho (r_{t+1} . b) 1
            b = beta * emis[t + 1]
            beta = (1.0 - reset) * (steps[t].prob @ b) + reset * float(jump(t + 1) @ b)
        m = beta.max()
        beta = beta / m if m > 0 else beta
        post[t], _ = _normalise(alphas[t] * beta)
    return post


def fixed_lag(
    log_prior: np.ndarray, log_trans: LogTransSteps, log_emis: np.ndarray, lag: int = 3
) -> np.ndarray:
    """Fixed-lag smoothed posteriors p(x_t | z_{1:min(t+lag, T)}) (T, N).

    ``lag=0`` is the filter, ``lag >= T-1`` the full forward-backward smoother; cost
    O(T·lag·nnz).

    Parameters
    ----------
    log_prior : array (N,)
        log p(x_1).
    log_trans : sparse (N, N), Transitions, or a sequence of T-1 of them
        log p(x_t = j | x_{t-1} = i) at row i, column j (module docstring).
    log_emis : array (T, N)
        log p(z_t | x_t).
    lag : int
        How many later observations each posterior uses (default 3).

    Returns
    -------
    array (T, N)
        p(x_t | z_{1:min(t+lag, T)}), each row summing to 1.

    Examples
    --------
    >>> from scipy import sparse
    >>> log_trans = sparse.csr_matrix(np.log([[0.9, 0.1], [0.2, 0.8]]))
    >>> log_emis = np.log([[0.9, 0.1], [0.2, 0.8], [0.2, 0.8]])
    >>> fixed_lag(np.log([0.5, 0.5]), log_trans, log_emis, lag=1).round(2).tolist()
    [[0.77, 0.23], [0.32, 0.68], [0.26, 0.74]]
    """
    if lag < 0:
        raise ValueError("lag must be >= 0")
    n = _n_states(log_trans)
    log_prior, log_emis = _check(log_prior, log_emis, n)
    steps = _per_step(log_trans, len(log_emis) - 1)
    alphas, emis, _ = _forward_pass(log_prior, steps, log_emis)
    n_t = len(log_emis)
    post = alphas.copy()
    for t in range(n_t - 1):
        beta = np.ones(n)
        for s in range(min(t + lag, n_t - 1), t, -1):
            beta = steps[s - 1].prob @ (beta * emis[s])
            m = beta.max()
            beta = beta / m if m > 0 else beta
        post[t], _ = _normalise(alphas[t] * beta)
    return post


# --- k best paths (parallel list Viterbi) ---------------------------------------------------


def _kbest_step(
    tr: Transitions, delta: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Top-k of max-plus per destination over (entry, rank) candidates, sorted descending."""
    n = tr.n
    out = np.full((n, k), NEG_INF)
    back_state = np.full((n, k), -1, dtype=np.int32)
    back_rank = np.zeros((n, k), dtype=np.int16)
    if tr.nnz == 0:
        return out, back_state, back_rank
    vals = (delta[tr.src] + tr.log_p[:, None]).ravel()  # entry-major, rank-minor
    starts = tr.starts * k
    seg = np.repeat(tr.seg, k)
    for r in range(k):
        best, first = _segment_argmax(vals, starts, seg)
        out[tr.dest, r] = best
        back_state[tr.dest, r] = tr.src[first // k]
        back_rank[tr.dest, r] = first % k
        vals[first] = NEG_INF
    return out, back_state, back_rank


def k_best(
    log_prior: np.ndarray, log_trans: LogTransSteps, log_emis: np.ndarray, k: int = 2
) -> list[DecodeResult]:
    """The k most likely distinct state paths, best first (parallel list Viterbi).

    The best result's ``gap`` is its log-score margin over the runner-up: a confidence
    measure (§8.3.1). Fewer than k results when fewer compatible paths exist.

    Parameters
    ----------
    log_prior : array (N,)
        log p(x_1).
    log_trans : sparse (N, N), Transitions, or a sequence of T-1 of them
        log p(x_t = j | x_{t-1} = i) at row i, column j (module docstring).
    log_emis : array (T, N)
        log p(z_t | x_t).
    k : int
        How many paths to keep (default 2).

    Returns
    -------
    list of DecodeResult
        At most k distinct paths, highest joint log-probability first.

    Examples
    --------
    >>> from scipy import sparse
    >>> log_trans = sparse.csr_matrix(np.log([[0.9, 0.1], [0.2, 0.8]]))
    >>> log_emis = np.log([[0.9, 0.1], [0.2, 0.8], [0.2, 0.8]])
    >>> best, second = k_best(np.log([0.5, 0.5]), log_trans, log_emis, k=2)
    >>> best.states.tolist(), second.states.tolist(), round(best.gap, 3)
    ([0, 1, 1], [1, 1, 1], 0.118)
    """
    if k < 1:
        raise ValueError("k must be >= 1")
    n = _n_states(log_trans)
    log_prior, log_emis = _check(log_prior, log_emis, n)
    steps = _per_step(log_trans, len(log_emis) - 1)
    delta = np.full((n, k), NEG_INF)
    delta[:, 0] = log_prior + log_emis[0]
    backs = []
    for t, tr in enumerate(steps, start=1):
        delta, bs, br = _kbest_step(tr, delta, k)
        delta += log_emis[t][:, None]
        backs.append((bs, br))
    flat = delta.ravel()
    order = np.argsort(-flat, kind="stable")[:k]
    order = order[np.isfinite(flat[order])]
    results = []
    for idx in order:
        state, rank = divmod(int(idx), k)
        states = np.empty(len(log_emis), dtype=np.int64)
        states[-1] = state
        for t in range(len(backs) - 1, -1, -1):
            bs, br = backs[t]
            state, rank = int(bs[state, rank]), int(br[state, rank])
            states[t] = state
        results.append((states, float(flat[idx])))
    if not results:
        return []
    best = results[0][1]
    runner_up = results[1][1] if len(results) > 1 else NEG_INF
    out = [DecodeResult(results[0][0], best, best - runner_up)]
    out += [DecodeResult(s, sc, best - sc) for s, sc in results[1:]]
    return out


# --- the numpy online step: dense small blocks ---------------------------------------------

#: Numpy's online step works in float32 (half the memory traffic of float64).
F32 = np.float32


N_GROUP = 8  # states per group: a node's heading states
_BUCKET_COST = 8192  # one bucket's fixed cost (numpy calls), in padded table entries


@dataclass(frozen=True, eq=False)
class _Bucket:
    """Destinations with at most ``K`` source rows each, padded to exactly ``K`` (padding:
    source 0 with ``-inf`` in the table, which never wins a max).

    ``src`` (K, d): the sources (groups or states; None: destination r's one source is
    r); ``log_p``: a float32 table (*source cell, K, *destination cell, d), the axes
    reduced first, destinations last: every numpy operation runs along long contiguous
    rows; a destination axis of one is a table shared by every destination. ``lo``: the
    first destination's position in the part; ``d`` how many.
    """

    src: np.ndarray | None
    log_p: np.ndarray
    lo: int
    d: int


@dataclass(frozen=True, eq=False)
class _Part:
    """One class of stored entries (group/single -> group/single) in buckets. The buckets'
    results, bucket after bucket, are read back in destination order through ``gather``:
    destination r's column, or one past the last (a column of -inf) when r has no entry
    here (None: every destination, in order)."""

    src_grouped: bool
    dst_grouped: bool
    buckets: tuple[_Bucket, ...]
    gather: np.ndarray | None

    @property
    def nbytes(self) -> int:
        arrays = [self.gather] + [a for b in self.buckets for a in (b.src, b.log_p)]
        unique = {id(a): a for a in arrays if a is not None}  # shared tables once
        return int(sum(a.nbytes for a in unique.values()))


def _bucket_bounds(degree: np.ndarray, width: int) -> list[int]:
    """Split destinations sorted by decreasing degree into buckets minimising the padded
    entries plus a fixed cost per bucket (dynamic programme over the distinct degrees)."""
    vals, first = np.unique(-degree, return_index=True)  # decreasing degrees
    k_of, pos = -vals, np.r_[first, len(degree)]
    n_v = len(k_of)
    best = np.full(n_v + 1, np.inf)
    best[0], cut = 0.0, np.zeros(n_v + 1, int)
    for j in range(1, n_v + 1):  # bucket = distinct degrees i..j-1, padded to k_of[i]
        i = np.arange(j)
        cost = best[i] + _BUCKET_COST + k_of[i] * (pos[j] - pos[i]) * width
        cut[j] = int(np.argmin(cost))
        best[j] = cost[cut[j]]
    bounds, j = [], n_v
    while j > 0:
        bounds.append(int(pos[j]))
        j = cut[j]
    return [0] + bounds[::-1]


_CHUNK = 32768  # a bucket's destinations split into pieces of at most this many entries


def _chunks(src: np.ndarray | None, table: np.ndarray, lo: int, d: int) -> list[_Bucket]:
    """One bucket as pieces of consecutive destinations, each of at most ``_CHUNK`` padded
    entries (contiguous copies), so that a step's operands stay in the core's cache."""
    w_src, k, w_dst, _ = table.shape
    step = max(1, _CHUNK // (w_src * k * w_dst))
    out = []
    for a in range(0, d, step):
        b = min(d, a + step)
        tab = table if table.shape[-1] == 1 else np.ascontiguousarray(table[..., a:b])
        piece = None if src is None else np.ascontiguousarray(src[:, a:b], dtype=np.intp)
        out.append(_Bucket(piece, tab, lo + a, b - a))
    return out


def _part(
    keys: tuple[np.ndarray, np.ndarray],
    cell: tuple[np.ndarray, np.ndarray],
    log_p: np.ndarray,
    grouped: tuple[bool, bool],
    n_dst: int,
) -> _Part | None:
    """Entries (source key, destination key, heading cells) as padded bucket tables."""
    src_key, dst_key = keys
    if len(src_key) == 0:
        return None
    sg, dg = grouped
    w_src, w_dst = (N_GROUP if sg else 1), (N_GROUP if dg else 1)
    key = dst_key.astype(np.int64) * (int(src_key.max()) + 1) + src_key
    uniq, row = np.unique(key, return_inverse=True)  # rows: (destination, source) pairs
    first_entry = np.unique(row, return_index=True)[1]
    rdst, rsrc = dst_key[first_entry], src_key[first_entry]
    dests, d_first, d_count = np.unique(rdst, return_index=True, return_counts=True)
    order = np.argsort(-d_count, kind="stable")  # by decreasing number of sources
    bounds = _bucket_bounds(d_count[order], w_src * w_dst)
    buckets = []
    slot_of_row = np.arange(len(uniq)) - np.repeat(d_first, d_count)
    col_of_dest = np.empty(len(dests), np.int64)
    first_src = rsrc[d_first]
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        sel = order[lo:hi]
        sel = sel[np.argsort(first_src[sel], kind="stable")]  # gathers in source order
        order[lo:hi] = sel
        k = int(d_count[sel].max())
        col_of_dest[sel] = np.arange(hi - lo)
        src = np.zeros((k, hi - lo), np.int32)
        table = np.full((w_src, k, w_dst, hi - lo), NEG_INF, F32)
        in_b = np.isin(rdst, dests[sel])
        r_d = np.searchsorted(dests, rdst[in_b])
        src[slot_of_row[in_b], col_of_dest[r_d]] = rsrc[in_b]
        e = np.isin(row, np.flatnonzero(in_b))
        er = row[e]
        ec = col_of_dest[np.searchsorted(dests, dst_key[e])]
        table[cell[0][e], slot_of_row[er], cell[1][e], ec] = log_p[e]
        buckets.append((src, table))
    dst_all = dests[order]
    diagonal = (
        sg == dg and len(buckets) == 1 and buckets[0][0].shape[0] == 1
        and len(dst_all) == n_dst and bool((buckets[0][0][0] == dst_all).all())
    )  # fmt: skip
    out: list[_Bucket] = []
    lo = 0
    for src, table in buckets:
        if w_src * w_dst > 1 and bool((table == table[..., :1]).all()):
            table = table[..., :1].copy()  # one table for every destination
        out += _chunks(None if diagonal else src, table, lo, src.shape[1])
        lo += src.shape[1]
    in_order = len(dst_all) == n_dst and bool((dst_all == np.arange(n_dst)).all())
    gather = np.full(n_dst, len(dst_all), np.intp)
    gather[dst_all] = np.arange(len(dst_all), dtype=np.intp)
    return _Part(sg, dg, tuple(out), None if in_order else gather)


@dataclass(frozen=True, eq=False)
class _Blocks:
    """A transition matrix for numpy's online step: the leading ``8 g`` states form groups
    of eight (a node's heading states), the rest are single. For the max-plus step, entries
    between groups are 8 x 8 blocks, from a single state into a group or from a group into
    a single state rows of eight, between single states scalars: each a few contiguous
    numpy operations, with index arrays per block rather than per entry. The sum-product
    step is a float32 sparse product, ``prob_t`` (the transpose, CSR), plus, when every
    group turns on the spot by one 8 x 8 block ``shared`` (p(h -> c) at [h, c]), a small
    matrix product for those entries, which ``prob_t`` then leaves out. ``prob_src``:
    whether ``prob_t`` has entries from single states, from groups (a product over sources
    all at 0 is skipped)."""

    g: int
    parts: tuple[_Part, ...]
    prob_t: sparse.csr_matrix
    shared: np.ndarray | None = None
    prob_src: tuple[bool, bool] = (True, True)

    @property
    def nbytes(self) -> int:
        """The block tables' bytes, and ``prob_t``'s when it does not share the matrix's
        compact arrays."""
        own = 0
        if self.shared is not None:
            own = self.shared.nbytes + sum(
                a.nbytes for a in (self.prob_t.data, self.prob_t.indices, self.prob_t.indptr)
            )
        return sum(p.nbytes for p in self.parts) + own


def _blocks(tr: Transitions) -> _Blocks:
    """The block form of ``tr`` with ``tr.grouped`` leading states in groups of eight."""
    b, n_grp = N_GROUP, tr.grouped
    if n_grp % b or n_grp > tr.n:
        raise ValueError(f"grouped={n_grp} must be a multiple of {b} and at most {tr.n}")
    g, ns = n_grp // b, tr.n - n_grp
    src = tr.src.astype(np.int64)
    dst = np.repeat(np.arange(tr.n), np.diff(tr.indptr))
    si, dj = src < n_grp, dst < n_grp
    zero = np.zeros(len(src), np.int64)
    parts = []
    for s_in, d_in in ((True, True), (False, True), (True, False), (False, False)):
        k = (si == s_in) & (dj == d_in)
        s, d = src[k], dst[k]
        keys = (s // b if s_in else s - n_grp, d // b if d_in else d - n_grp)
        cell = (s % b if s_in else zero[k], d % b if d_in else zero[k])
        part = _part(keys, cell, tr.log_p[k], (s_in, d_in), g if d_in else ns)
        if part is not None:
            parts.append(part)
    first = parts[0].buckets if parts and parts[0].src_grouped and parts[0].dst_grouped else ()
    table = first[0].log_p if first else None
    if (
        table is None
        or table.shape != (b, 1, b, 1)
        or any(bk.src is not None or bk.log_p is not table for bk in first)
    ):
        return _Blocks(g, tuple(parts), tr.prob_t32, None, (bool((~si).any()), bool(si.any())))
    # every group's own block is one shared table: a matrix product; the rest sparse
    rest = ~(si & dj)
    indptr = np.r_[0, np.cumsum(np.bincount(dst[rest], minlength=tr.n))].astype(np.int32)
    _, _, _, p32 = tr.compact
    csr = sparse.csr_matrix((p32[rest], tr.src[rest], indptr), shape=(tr.n, tr.n), copy=False)
    classes = (bool((rest & ~si).any()), bool((rest & si).any()))
    return _Blocks(g, tuple(parts), csr, np.exp(table[:, 0, :, 0]), classes)


_MATMUL_ROWS = 2048  # m n k = 2048 x 8 x 8 stays under OpenBLAS's threading threshold
_POOL = threading.local()  # per-thread scratch buffers of numpy's step, grown as needed


def _scratch(role: str, shape: tuple[int, ...]) -> np.ndarray:
    """A float32 scratch array (valid until the next request for ``role``): no allocation
    (and no page faults on fresh memory) per step."""
    need = math.prod(shape)
    flat = getattr(_POOL, role, None)
    if flat is None or flat.size < need:
        flat = np.empty(need, F32)
        setattr(_POOL, role, flat)
    return flat[:need].reshape(shape)


def _bucket_max(bk: _Bucket, x: np.ndarray, best: np.ndarray) -> None:
    """One bucket's max-plus step into ``best`` (destination cell, d)."""
    w_src, k, w_dst, _ = bk.log_p.shape
    d = bk.d
    if bk.src is None:
        x = x[..., bk.lo : bk.lo + d]
    else:  # the padded sources, gathered (indices are in range: no checks)
        shape = (*x.shape[:-1], k, d)
        x = np.take(x, bk.src, axis=-1, out=_scratch("x", shape), mode="clip")
    # x: (source cell, K, d) -> (source cell, K, 1, d) against (source cell, K, cell, d)
    x = x.reshape(w_src, k, 1, d)
    v = x if w_dst == 1 and bk.src is not None else _scratch("v", (w_src, k, w_dst, d))
    np.add(x, bk.log_p, out=v)
    np.maximum.reduce(v, axis=(0, 1), out=best)


def _matvec(m: sparse.csr_matrix, x: np.ndarray) -> np.ndarray:
    """``m @ x`` in float32 for a float32 CSR ``m`` (the sum-product step)."""
    x = np.ascontiguousarray(x, dtype=F32)
    if _csr_matvec is None:  # pragma: no cover - another scipy layout
        return np.asarray(m @ x, dtype=F32)
    out = np.zeros(m.shape[0], F32)
    _csr_matvec(m.shape[0], m.shape[1], m.indptr, m.indices, m.data, x, out)
    return out


def _blocks_step(
    bl: _Blocks, delta: np.ndarray, alpha: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """max_i (delta[i] + log p(j | i)) and sum_i alpha[i] p(j | i) for every j (float32)."""
    n, g = len(delta), bl.g
    n_grp = g * N_GROUP
    out = np.full(n, NEG_INF, F32)
    # a class of sources all at -inf or 0 (e.g. the node-states after a walk) adds nothing
    live = (
        n > n_grp and np.max(delta[n_grp:]) > NEG_INF,
        g > 0 and np.max(delta[:n_grp]) > NEG_INF,
    )
    mass = (n > n_grp and bool(alpha[n_grp:].any()), g > 0 and bool(alpha[:n_grp].any()))
    if (bl.prob_src[0] and mass[0]) or (bl.prob_src[1] and mass[1]):
        pred = _matvec(bl.prob_t, alpha)
    else:
        pred = np.zeros(n, F32)
    if bl.shared is not None and mass[1]:  # turning on the spot: (node, heading)
        pg, ag = pred[:n_grp].reshape(g, N_GROUP), alpha[:n_grp].reshape(g, N_GROUP)
        for lo in range(0, g, _MATMUL_ROWS):  # @ 8 x 8 per 2048 nodes: one BLAS thread
            pg[lo : lo + _MATMUL_ROWS] += ag[lo : lo + _MATMUL_ROWS] @ bl.shared
    # groups as (heading, node): every operation below runs along the nodes
    dg = _scratch("dg", (N_GROUP, g))
    if live[1]:
        dg[...] = delta[:n_grp].reshape(g, N_GROUP).T
    xs = (delta[n_grp:], dg)
    outs = (out[n_grp:], _scratch("og", (N_GROUP, g)))
    written = [False, False]
    for part in bl.parts:
        if not live[part.src_grouped]:
            continue
        x, dst_g = xs[part.src_grouped], int(part.dst_grouped)
        last = part.buckets[-1]
        best = _scratch("best", (N_GROUP if dst_g else 1, last.lo + last.d + 1))
        for bk in part.buckets:
            _bucket_max(bk, x, best[:, bk.lo : bk.lo + bk.d])
        target = outs[dst_g]
        if part.gather is not None:  # into destination order; -inf where no entry
            best[:, -1] = NEG_INF
            shape = (N_GROUP, len(part.gather)) if dst_g else (1, len(part.gather))
            best = np.take(best, part.gather, axis=1, out=_scratch("ordered", shape), mode="clip")
        else:
            best = best[:, :-1]
        if not dst_g:
            best = best[0]
        if written[dst_g]:
            np.maximum(target, best, out=target)
        else:  # the first part into these destinations: no max to take
            target[...] = best
        written[dst_g] = True
    if written[1]:
        out[:n_grp].reshape(g, N_GROUP)[...] = outs[1].T
    return out, pred


# --- online ------------------------------------------------------------------------------


def _active_step(
    tr: Transitions, active: np.ndarray, prev: np.ndarray, alpha: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The compiled online step over the out-moves of the ``active`` sources only: (Viterbi
    scores, back-pointers, forward prediction) from the previous scores ``prev`` and filter
    ``alpha``."""
    assert _active_kernel is not None
    indptr, dst, log_p, prob = tr.by_source
    delta = np.full(tr.n, NEG_INF)
    back = np.full(tr.n, -1, dtype=np.int32)
    pred = np.zeros(tr.n)
    _active_kernel(indptr, dst, log_p, prob, active, prev, alpha, delta, back, pred)
    return delta, back, pred


def _flat_step(
    tr: Transitions, delta: np.ndarray, alpha: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The numpy step of a matrix without groups: a segment max over the entries in column
    order and a sparse product (nothing to build first, e.g. for a matrix made anew at
    every step)."""
    out, pred = np.full(tr.n, NEG_INF, F32), np.zeros(tr.n, F32)
    if tr.nnz:
        _, src, log_p, _ = tr.compact
        out[tr.dest] = np.maximum.reduceat(delta[src] + log_p, tr.starts)
        pred = _matvec(tr.prob_t32, alpha)
    return out, pred


#: numpy's beam step scatters the active sources' moves when they are under this share of
#: the stored moves (measured break-even against the full block step: about 0.1 at 10k and
#: 100k states); above it, it masks the others and runs the full step: the same results.
_SCATTER_SHARE = 0.08


def _scatter_step(
    tr: Transitions, active: np.ndarray, prev: np.ndarray, alpha: np.ndarray
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """numpy's step over the out-moves of the ``active`` sources only (row order, float32):
    the max-plus step by ``np.maximum.at`` (exactly the full step's maxima with the other
    sources at -inf), the forward prediction by ``np.add.at`` (the same float32 terms, in
    source order); returns (scores, prediction, lo, hi), nothing outside [lo, hi)."""
    indptr, pos = tr.rows
    _, _, log_p, prob = tr.compact
    out, pred = np.full(tr.n, NEG_INF, F32), np.zeros(tr.n, F32)
    first = indptr[active]
    lens = indptr[active + 1] - first
    ends = np.cumsum(lens, dtype=indptr.dtype)
    total = int(ends[-1]) if len(ends) else 0
    if total == 0:
        return out, pred, 0, 0
    entry = np.arange(total, dtype=indptr.dtype)  # the entries' positions in row order
    entry += np.repeat(first - (ends - lens), lens)
    col = pos[entry]  # and in column order
    j = tr.dest[tr.seg[col]]
    v = np.repeat(prev[active], lens)
    v += log_p[col]
    np.maximum.at(out, j, v)
    w = np.repeat(alpha[active], lens)
    w *= prob[col]
    np.add.at(pred, j, w)
    return out, pred, int(j.min()), int(j.max()) + 1


class _LazyBack:
    """The back-pointers of one numpy step, computed when read: the arg-max source of
    destination j is recomputed from the scores the step started from (the first in column
    order among equals, as the compiled step), so a step stores N scores instead of
    computing N back-pointers of which backtracking reads one. ``active``: the sorted
    sources a beam step visited (the others count as -inf), or None (all)."""

    __slots__ = ("active", "prev", "tr")

    def __init__(self, prev: np.ndarray, tr: Transitions, active: np.ndarray | None = None) -> None:
        self.prev, self.tr, self.active = prev, tr, active

    def __getitem__(self, j: int) -> int:
        indptr, src, log_p, _ = self.tr.compact
        a, b = indptr[j], indptr[j + 1]
        if a == b:
            return -1
        s = src[a:b]
        v = self.prev[s] + log_p[a:b]
        act = self.active
        if act is not None:  # the sources outside the beam were not visited
            pos = np.minimum(np.searchsorted(act, s), max(len(act) - 1, 0))
            v[act[pos] != s if len(act) else slice(None)] = NEG_INF
        k = int(np.argmax(v))
        return int(src[a + k]) if v[k] > NEG_INF else -1


class OnlineDecoder:
    """Incremental forward filter and Viterbi decode: each :meth:`step` costs O(nnz).

    The first step combines the prior with the first emission; each later step applies the
    transition (the constructor's, or ``log_trans`` given to that step, e.g. a
    motion-dependent one). ``posterior`` is the filtered p(x_t | z_{1:t}); ``best_path()``
    the Viterbi path so far. A step keeps N 4-byte values for backtracking (and, numpy's
    beam step over few sources, their indices).

    Parameters
    ----------
    log_trans : sparse (N, N) or Transitions
        The default transition (module docstring).
    log_prior : array (N,)
        log p(x_1).
    beam : float, optional
        Visit only the sources within ``beam`` nats of the best Viterbi score or with
        filtered probability above exp(-beam), when they are under 30 % of the states
        (numpy: over those sources' moves only when they are few, else with the others
        masked; the same results). It can lose a Viterbi path that was more than ``beam``
        nats behind the best at some step and filtered mass below N exp(-beam); None
        (default): exact.
    accelerated : bool, default True
        Use the compiled steps when numba is installed (float64 scores); False, or without
        numba: numpy's block step in float32.

    Examples
    --------
    >>> from scipy import sparse
    >>> dec = OnlineDecoder(sparse.csr_matrix(np.log([[0.9, 0.1], [0.2, 0.8]])), np.log([0.5, 0.5]))
    >>> for e in np.log([[0.9, 0.1], [0.2, 0.8], [0.2, 0.8]]):
    ...     post = dec.step(e)
    >>> post.round(2).tolist(), dec.best_path().states.tolist()
    ([0.26, 0.74], [0, 1, 1])
    """

    def __init__(
        self,
        log_trans: LogTrans,
        log_prior: np.ndarray,
        *,
        beam: float | None = None,
        accelerated: bool = True,
    ) -> None:
        self.log_trans = log_trans
        self.log_prior = log_prior
        self.beam = beam
        self._trans = prepare(log_trans)
        n = self._trans.n
        prior = np.asarray(log_prior, dtype=np.float64)
        if prior.shape != (n,):
            raise ValueError(f"log_prior must have shape ({n},), got {prior.shape}")
        self._log_prior = prior
        self._compiled = accelerated and _kernel is not None
        self._dtype: type[np.floating[Any]] = np.float64 if self._compiled else F32
        self._alpha: np.ndarray | None = None
        self._delta: np.ndarray | None = None
        self._delta_offset = 0.0
        self._backs: list[np.ndarray | _LazyBack] = []
        self.log_likelihood = 0.0
        self.n_steps = 0

    @property
    def n_states(self) -> int:
        return self._trans.n

    @property
    def dtype(self) -> type[np.floating[Any]]:
        """The float type of the scores and the filter: float64 compiled, float32 numpy
        (an emission in it is used as it is)."""
        return self._dtype

    def step(self, log_emis_t: np.ndarray, log_trans: LogTrans | None = None) -> np.ndarray:
        """Add one observation; return the filtered posterior (N,)."""
        e = np.asarray(log_emis_t, dtype=self._dtype)
        if e.shape != (self.n_states,):
            raise ValueError(f"log_emis_t must have shape ({self.n_states},), got {e.shape}")
        top = float(np.max(e))
        lo, hi = 0, self.n_states  # the prediction is 0 outside [lo, hi)
        if self._alpha is None or self._delta is None:  # set together, by the first step
            pred = _prior_prob(self._log_prior).astype(self._dtype)
            self.log_likelihood = float(np.max(self._log_prior))
            delta = (self._log_prior + e).astype(self._dtype)
        else:
            tr = self._trans if log_trans is None else prepare(log_trans)
            delta, back, pred, (lo, hi) = self._advance(tr, self._delta, self._alpha)
            delta += e
            self._backs.append(back)
        if top == NEG_INF:
            pred[:] = 0.0
        else:  # exp only where the prediction can be positive (0 * exp(.) = 0 elsewhere)
            pred[lo:hi] *= np.exp(e[lo:hi] - e.dtype.type(top))
        self._alpha, log_s = _normalise(pred, inplace=True)
        self.log_likelihood += top + log_s
        top_delta = float(np.max(delta))
        if np.isfinite(top_delta):  # keep delta near 0; the offset restores the score
            delta -= delta.dtype.type(top_delta)
            self._delta_offset += top_delta
        self._delta = delta
        self.n_steps += 1
        return self._alpha

    def _advance(
        self, tr: Transitions, prev: np.ndarray, alpha: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | _LazyBack, np.ndarray, tuple[int, int]]:
        """One transition: (Viterbi scores, back-pointers, forward prediction, the range
        of states outside which the prediction is 0)."""
        keep = self._active(prev, alpha, self.beam) if self.beam is not None else None
        span = (int(tr.dest[0]), int(tr.dest[-1]) + 1) if tr.nnz else (0, 0)
        if not self._compiled:
            if keep is not None:  # numpy's beam: a scatter over few sources, else a mask
                active = np.flatnonzero(keep).astype(np.int32)
                ip = tr.rows[0]
                if int((ip[active + 1] - ip[active]).sum()) < _SCATTER_SHARE * tr.nnz:
                    out, pred, lo, hi = _scatter_step(tr, active, prev, alpha)
                    return out, _LazyBack(prev, tr, active), pred, (lo, hi)
                prev, alpha = np.where(keep, prev, F32(NEG_INF)), np.where(keep, alpha, F32(0))
            step = (
                _blocks_step(tr.blocks, prev, alpha) if tr.grouped else _flat_step(tr, prev, alpha)
            )
            return step[0], _LazyBack(prev, tr), step[1], span
        if keep is not None:
            return (*_active_step(tr, np.flatnonzero(keep).astype(np.int32), prev, alpha), span)
        assert _kernel is not None
        delta = np.empty(tr.n)
        back = np.empty(tr.n, dtype=np.int32)
        pred = np.empty(tr.n)
        ip, src, lp, p = tr.compact
        _kernel(ip, src, lp, prev, alpha, p, delta, back, pred)  # filter and Viterbi at once
        return delta, back, pred, span

    def _active(self, delta: np.ndarray, alpha: np.ndarray, beam: float) -> np.ndarray | None:
        """A mask of the sources within ``beam`` nats of the best Viterbi score or with
        filtered probability above exp(-beam); None when that is most states (a full step
        is cheaper)."""
        keep = delta >= -beam
        keep |= alpha > _floor_to(alpha.dtype, math.exp(-beam))  # no cast of alpha
        return keep if np.count_nonzero(keep) < 0.3 * self.n_states else None

    @property
    def posterior(self) -> np.ndarray:
        """Filtered p(x_t | z_{1:t}), normalised (all zeros if nothing is compatible)."""
        if self._alpha is None:
            return np.exp(self._log_prior - np.logaddexp.reduce(self._log_prior))
        return self._alpha

    def best_path(self) -> DecodeResult:
        """The Viterbi path over all steps so far."""
        if self._delta is None:
            raise RuntimeError("no step yet")
        last = int(np.argmax(self._delta))
        score = float(self._delta[last])
        if score == NEG_INF:
            return DecodeResult(np.full(self.n_steps, -1, dtype=np.int64), NEG_INF)
        return DecodeResult(_backtrack(self._backs, last), score + self._delta_offset)
