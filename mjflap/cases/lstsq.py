"""Least-squares solvers of the CIQSM fit (eq 2.10, 2.13): column-equilibrated
SVD solves with a rank check that names the unidentifiable coefficients, and
(beyond the paper) the same with linear constraints, equality (null-space
method) or weighted (:mod:`mjflap.cases.fitting`).
"""

from __future__ import annotations

import math

import numpy as np

from mjflap.errors import InputError, RankDeficiencyError

__all__ = ["RANK_TOLERANCE", "solve", "solve_constrained"]

#: singular values below this fraction of the largest count as zero
RANK_TOLERANCE = 1e-9


def _equilibrated(design: np.ndarray, target: np.ndarray, names: tuple[str, ...]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-equilibrated design, its column norms and singular values;
    raises RankDeficiencyError naming the coefficients the design cannot identify."""
    if not np.all(np.isfinite(design)) or not np.all(np.isfinite(target)):
        raise InputError("fit: non-finite regressors or targets (NaN/inf in the input data)")
    norms = np.linalg.norm(design, axis=0)
    zero = norms <= RANK_TOLERANCE * max(float(norms.max()), 1e-300)
    scaled = design / np.where(zero, 1.0, norms)
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    small = sv <= RANK_TOLERANCE * sv[0]
    if np.any(zero) or np.any(small):
        null = vt[small]
        weak = set(np.flatnonzero(zero))
        for v in null:
            weak |= set(np.flatnonzero(np.abs(v) > 0.1))
        bad = tuple(names[i] for i in sorted(weak))
        raise RankDeficiencyError(
            f"fit is rank-deficient (rank {int(np.sum(~small))} of "
            f"{len(names)}): the data cannot identify {', '.join(bad)} "
            "(e.g. kinematics without wing rotation cannot identify the rotational terms)",
            bad)
    return scaled, norms, sv


def solve(design: np.ndarray, target: np.ndarray, names: tuple[str, ...]
          ) -> tuple[np.ndarray, float, float]:
    """Stable least squares with column equilibration and rank check (eq 2.10, 2.13).

    Parameters
    ----------
    design : ndarray, shape (M, n)
        Design rows.
    target : ndarray, shape (M,)
        Targets.
    names : tuple of str
        The n coefficient names (for the rank-deficiency message).

    Returns
    -------
    coef : ndarray, shape (n,)
        Least-squares coefficients.
    residual : float
        RMS residual.
    condition : float
        Condition number of the equilibrated design.

    Raises
    ------
    InputError
        If the design or target is not finite.
    RankDeficiencyError
        Naming the coefficients the design cannot identify.
    """
    scaled, norms, sv = _equilibrated(design, target, names)
    coef, *_ = np.linalg.lstsq(scaled, target, rcond=None)
    coef = coef / norms
    resid = float(np.sqrt(np.mean((design @ coef - target) ** 2)))
    return coef, resid, float(sv[0] / sv[-1])


def solve_constrained(design: np.ndarray, target: np.ndarray, names: tuple[str, ...],
                      constraints: np.ndarray, values: np.ndarray,
                      constraint_names: tuple[str, ...], weights: np.ndarray | None = None
                      ) -> tuple[np.ndarray, float, float, dict]:
    """Least squares that also matches linear constraints (beyond the paper).

    Equality form (``weights`` None): minimise ``|design x - target|`` subject
    to ``constraints x = values`` by the null-space method: with the SVD of
    the row-normalised, column-equilibrated constraint matrix ``C = U S V^T``
    of full row rank m, ``x = x_p + V_2 z`` with ``x_p`` the minimum-norm
    solution of the constraints and ``V_2`` a basis of their null space, and
    ``z`` the least-squares solution of the reduced problem (the same
    solution as the KKT system, without forming it). Weighted form: the
    constraint rows, multiplied by ``weights``, are appended to the design.

    Parameters
    ----------
    design : ndarray, shape (M, n)
        Design rows (eq 2.9 form).
    target : ndarray, shape (M,)
        Their targets.
    names : tuple of str
        The n coefficient names.
    constraints : ndarray, shape (m, n)
        One row per constraint.
    values : ndarray, shape (m,)
        Their required values.
    constraint_names : tuple of str
        The m constraint names (messages and diagnostics).
    weights : ndarray, shape (m,), optional
        Row weights of the weighted form; None: equality constraints.

    Returns
    -------
    coef : ndarray, shape (n,)
        The coefficients.
    residual : float
        RMS residual of the design rows.
    condition : float
        Condition number of the equilibrated design actually solved (the
        reduced one in the equality form).
    diagnostics : dict
        ``count``, ``rank`` and ``condition`` of the normalised constraint
        matrix, ``max_relative_mismatch`` (largest ``|C x - v| / |v|``
        after the fit) and ``form`` (``"equality"`` or ``"weighted"``).

    Raises
    ------
    InputError
        If the inputs are not finite.
    RankDeficiencyError
        If the design cannot identify the coefficients, or (equality form)
        the constraint rows are linearly dependent (their SVD rank below their
        count: the constraints named), fix every coefficient, or leave a
        reduced problem the design cannot identify.
    """
    scaled, norms, _ = _equilibrated(design, target, names)
    c = np.asarray(constraints, float) / norms
    v = np.asarray(values, float)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(v))):
        raise InputError("fit: non-finite mean constraints (NaN/inf in the input data)")
    rows = np.linalg.norm(c, axis=1)
    rows = np.where(rows > 0, rows, 1.0)
    u, sc, vt = np.linalg.svd(c / rows[:, None], full_matrices=True)
    rank = int(np.sum(sc > RANK_TOLERANCE * sc[0])) if sc.size and sc[0] > 0 else 0
    diag = {"form": "equality" if weights is None else "weighted", "count": len(v),
            "rank": rank, "condition": float(sc[0] / sc[-1]) if rank == len(v) else math.inf}
    if weights is not None:
        w = np.asarray(weights, float)
        stacked = np.concatenate([scaled, c * w[:, None]])
        y, *_ = np.linalg.lstsq(stacked, np.concatenate([target, v * w]), rcond=None)
        cond = float(np.linalg.cond(stacked))
    else:
        y, cond = _null_space_solve(scaled, target, names, c / rows[:, None], v / rows,
                                    constraint_names, u, sc, vt, rank)
    coef = y / norms
    mismatch = np.abs(constraints @ coef - v) / np.maximum(np.abs(v), 1e-300)
    diag["max_relative_mismatch"] = float(mismatch.max()) if mismatch.size else 0.0
    resid = float(np.sqrt(np.mean((design @ coef - target) ** 2)))
    return coef, resid, cond, diag


def _null_space_solve(scaled, target, names, c, v, constraint_names, u, sc, vt, rank):
    """The equality form of :func:`solve_constrained` on equilibrated columns
    (c, v row-normalised; u, sc, vt the full SVD of c, rank its rank)."""
    m, n = c.shape
    if rank < m:
        dependent = set()
        for k in range(rank, m):
            dependent |= set(np.flatnonzero(np.abs(u[:, k]) > 0.1))
        bad = tuple(constraint_names[i] for i in sorted(dependent))
        raise RankDeficiencyError(
            f"fit: the mean constraints are rank-deficient (rank {rank} of {m}, "
            f"{n} coefficients): {', '.join(bad)} are linearly dependent and cannot all be "
            "matched exactly; use weighted means (--match-means-weight W) or fewer cases",
            bad)
    if rank >= n:
        raise RankDeficiencyError(
            f"fit: {m} mean constraints fix all {n} coefficients; the instantaneous loads "
            "would not enter the fit; use weighted means (--match-means-weight W)",
            tuple(constraint_names))
    y_p = vt[:rank].T @ ((u[:, :rank].T @ v) / sc[:rank])
    basis = vt[rank:].T  # (n, n - rank), orthonormal null space of c
    reduced = scaled @ basis
    _, sr, _ = np.linalg.svd(reduced, full_matrices=False)
    if sr[-1] <= RANK_TOLERANCE * sr[0]:
        raise RankDeficiencyError(
            f"fit: with the mean constraints ({', '.join(constraint_names)}) the data "
            f"cannot identify the remaining {n - rank} combination(s) of "
            f"{', '.join(names)}", tuple(names))
    z, *_ = np.linalg.lstsq(reduced, target - scaled @ y_p, rcond=None)
    return y_p + basis @ z, float(sr[0] / sr[-1])
