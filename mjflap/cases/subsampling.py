"""The compiled trials of the fig 9 sub-sampling protocol (validation.subsample).

One trial fits the CIQSM on a random K-subset of the n cases and predicts all
of them: it sums the subset's cached normal matrices (eq 2.9: the 9x9 force
and 18x18 torque systems, lower triangles packed, and their right-hand
sides), solves them by a
Jacobi-equilibrated Cholesky factorisation, and scores the held-out cases
(eq 2.15a mean errors of the cycle means, eq 2.15b PCC across them). The
subsets are drawn exactly as before the kernel existed: ``rng.random((t, n))``
per block of ``t`` trials, ranked per row, the K lowest ranks fitted, one
``numpy.random.Generator`` stream over the sizes in order. A block starting
``offset`` draws into that stream has its own generator
(:func:`block_generator`: ``PCG64.advance``), so blocks can run anywhere (a
Dask worker) and give the serial stream's numbers.

The sums, the factorisation, the solves and the scores are compiled loops in
a fixed order (no BLAS, whose summation order depends on the block shape and
thread count): a block gives the same bits in any process. They are not
LAPACK's batched Cholesky and solves, which they replace: results equal the
previous version's to rounding (relative 1e-11 and below), not bit for bit.
"""

from __future__ import annotations

import numpy as np

from mjflap.jit import njit

__all__ = ["SubsampleData", "block_generator", "packed_lower", "run_block"]

#: Cholesky pivots of the equilibrated (unit-diagonal) normal matrix at or below
#: this are a subset that cannot identify the coefficients (NaN metrics)
PIVOT_TOLERANCE = 1e-12


def packed_lower(a: np.ndarray) -> np.ndarray:
    """Lower triangles of a stack of square matrices, row by row.

    Parameters
    ----------
    a : ndarray, shape (n, m, m)
        Symmetric matrices.

    Returns
    -------
    ndarray, shape (n, m (m + 1) / 2)
        ``a[:, i, j]`` for ``j <= i``, rows in order.
    """
    i, j = np.tril_indices(a.shape[1])
    return np.ascontiguousarray(a[:, i, j])


class SubsampleData:
    """What every trial needs: the cases' packed normal matrices, right-hand
    sides, mean regressors and high-fidelity cycle means (picklable: a Dask
    task's argument).

    Parameters
    ----------
    gf, bf : ndarray
        (n, 9, 9) force normal matrices D^T D and (n, 9) D^T y (eq 2.9).
    gt, bt : ndarray
        (n, 18, 18) and (n, 18), the same for the torques (eq 2.11-2.13).
    mv, mp : ndarray
        (n, 9) mean vertical-force and (n, 18) mean power regressors, so that
        the predicted cycle means are ``mv @ l_f`` [N] and ``mp @ l_t`` [W].
    tv, tp : ndarray
        (n,) high-fidelity cycle-mean vertical force and power.
    """

    def __init__(self, gf, bf, gt, bt, mv, mp, tv, tp) -> None:
        self.gf, self.gt = packed_lower(gf), packed_lower(gt)
        self.bf, self.bt = np.ascontiguousarray(bf), np.ascontiguousarray(bt)
        self.mv, self.mp = np.ascontiguousarray(mv), np.ascontiguousarray(mp)
        self.tv, self.tp = np.ascontiguousarray(tv), np.ascontiguousarray(tp)
        #: per case, [packed force matrix, force rhs, packed torque matrix, torque rhs]
        self.systems = np.concatenate([self.gf, self.bf, self.gt, self.bt], axis=1)

    @property
    def n(self) -> int:
        """Number of cases."""
        return len(self.tv)


def block_generator(seed: int, offset: int) -> np.random.Generator:
    """The generator of ``numpy.random.default_rng(seed)`` after ``offset`` doubles.

    Parameters
    ----------
    seed : int
        The protocol's seed.
    offset : int
        Doubles drawn before the block (each ``random()`` double is one 64-bit
        PCG64 output).

    Returns
    -------
    numpy.random.Generator
        Positioned at the block's first draw.
    """
    bits = np.random.PCG64(seed)
    bits.advance(offset)
    return np.random.Generator(bits)


def run_block(data: SubsampleData, block: tuple[int, int, int, int], min_pcc_cases: int = 3
              ) -> tuple[int, int, np.ndarray]:
    """One block of trials of one subset size.

    Parameters
    ----------
    data : SubsampleData
        The cases.
    block : tuple of int
        (K, trials, seed, offset): subset size, trials in the block, the
        stream's seed and the block's place in it (:func:`block_generator`).
    min_pcc_cases : int, optional
        Fewest held-out cases a PCC across cases is computed for (NaN below).

    Returns
    -------
    k : int
        K again (for the reduction).
    offset : int
        The block's offset (orders the blocks of one K).
    metrics : ndarray, shape (4, trials)
        Per trial: eq 2.15a mean error of the cycle-mean vertical force and
        power over the held-out cases, eq 2.15b PCC across them of the
        vertical force and power (NaN rows: rank-deficient subsets).
    """
    k, trials, seed, offset = block
    n = data.n
    order = np.argsort(block_generator(seed, offset).random((trials, n)), axis=1)
    sel = np.zeros((trials, n), np.bool_)
    np.put_along_axis(sel, order[:, :k], True, axis=1)
    out = np.empty((4, trials))
    _trials(sel, data.systems, data.bf.shape[1], data.bt.shape[1], data.mv, data.mp, data.tv,
            data.tp, n - k >= min_pcc_cases, out)
    return k, offset, out


@njit(inline="always", error_model="numpy")
def _cholesky_solve(gs, bs, m, x, d, up, y):  # pragma: no cover - compiled
    """Solve the packed symmetric system by Jacobi-equilibrated Cholesky into x;
    False when a pivot is not above PIVOT_TOLERANCE (rank deficient).

    Right-looking (outer-product) factorisation U^T U of the equilibrated
    matrix held as its upper triangle ``up`` (row j = column j of L), so every
    inner loop runs along a contiguous row; d, up, y are work arrays of m,
    m x m, m."""
    for i in range(m):
        v = gs[i * (i + 1) // 2 + i]
        d[i] = 1.0 / np.sqrt(v) if v > 0 else 1.0
    for i in range(m):
        for j in range(i + 1):
            up[j, i] = gs[i * (i + 1) // 2 + j] * (d[i] * d[j])
    for j in range(m):
        pivot = up[j, j]
        if not pivot > PIVOT_TOLERANCE:
            return False
        r = np.sqrt(pivot)
        inv = 1.0 / r
        up[j, j] = r
        for i in range(j + 1, m):
            up[j, i] *= inv
        for i in range(j + 1, m):
            u = up[j, i]
            for k in range(i, m):
                up[i, k] -= u * up[j, k]
    for i in range(m):
        y[i] = bs[i] * d[i]
    for i in range(m):  # U^T z = y, column by column
        y[i] /= up[i, i]
        for k in range(i + 1, m):
            y[k] -= up[i, k] * y[i]
    for i in range(m - 1, -1, -1):  # U w = z
        s = y[i]
        for p in range(i + 1, m):
            s -= up[i, p] * x[p]
        x[i] = s / up[i, i]
    for i in range(m):
        x[i] *= d[i]
    return True


@njit(inline="always", error_model="numpy")
def _scores(sel, t, pred, truth, with_pcc, out, row):  # pragma: no cover - compiled
    """Mean relative error over held-out cases into out[row, t], PCC into out[row + 2, t]
    (NaN where the held-out values do not vary: 0 / 0, numpy's error model)."""
    n = sel.shape[1]
    m = 0
    err = 0.0
    pm = 0.0
    tm = 0.0
    for c in range(n):
        if not sel[t, c]:
            m += 1
            err += abs(pred[c] - truth[c]) / abs(truth[c])
            pm += pred[c]
            tm += truth[c]
    out[row, t] = err / m
    if not with_pcc:
        out[row + 2, t] = np.nan
        return
    pm /= m
    tm /= m
    sab = 0.0
    saa = 0.0
    sbb = 0.0
    for c in range(n):
        if not sel[t, c]:
            a = pred[c] - pm
            b = truth[c] - tm
            sab += a * b
            saa += a * a
            sbb += b * b
    out[row + 2, t] = sab / np.sqrt(saa * sbb)


@njit(nogil=True, error_model="numpy")
def _trials(sel, systems, mf, mt, mv, mp, tv, tp, with_pcc, out):  # pragma: no cover
    """All trials of a block (see :func:`run_block`); systems[c] holds case c's
    packed force matrix, force rhs, packed torque matrix and torque rhs, summed
    over each trial's subset in case order (fixed order: the same bits anywhere)."""
    trials, n = sel.shape
    a = mf * (mf + 1) // 2
    b = a + mf
    c = b + mt * (mt + 1) // 2
    width = systems.shape[1]
    lf = np.empty(mf)
    lt = np.empty(mt)
    pv = np.zeros(n)
    pp = np.zeros(n)
    row = np.empty(width)
    d = np.empty(max(mf, mt))
    up = np.empty((max(mf, mt), max(mf, mt)))
    y = np.empty(max(mf, mt))
    for t in range(trials):
        row[:] = 0.0
        for j in range(n):
            if sel[t, j]:
                for e in range(width):
                    row[e] += systems[j, e]
        if not (_cholesky_solve(row[:a], row[a:b], mf, lf, d, up, y)
                and _cholesky_solve(row[b:c], row[c:], mt, lt, d, up, y)):
            out[:, t] = np.nan
            continue
        for j in range(n):
            if sel[t, j]:
                continue  # only the held-out cases are scored
            s = 0.0
            for i in range(mf):
                s += mv[j, i] * lf[i]
            pv[j] = s
            s = 0.0
            for i in range(mt):
                s += mp[j, i] * lt[i]
            pp[j] = s
        _scores(sel, t, pv, tv, with_pcc, out, 0)
        _scores(sel, t, pp, tp, with_pcc, out, 1)
