"""Validation against high-fidelity data (§2.4, eq 2.15) and the sub-sampling
protocol of fig 9.

force_error / power_error: eq 2.15a, mean over the predicted cases of the
absolute relative error of the cycle-mean vertical force / aerodynamic power
(fractions; per-case signed values are reported beside); force_pcc /
power_pcc: eq 2.15b on the instantaneous series, averaged over cases.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mjflap.cases.fitting import PreparedCase, fit
from mjflap.core.coefficients import CoefficientSet, bem
from mjflap.errors import InputError

__all__ = [
    "CaseScore",
    "SubsamplingResult",
    "bem_nondimensional",
    "pcc",
    "plot_subsampling",
    "score_case",
    "subsample",
    "summary",
    "validate",
]


def pcc(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation coefficient of two series (eq 2.15b).

    Parameters
    ----------
    a : ndarray, shape (n,)
        Predicted series.
    b : ndarray, shape (n,)
        Reference series.

    Returns
    -------
    float
        The correlation in [-1, 1]; NaN when either series is constant.
    """
    a = a - a.mean()
    b = b - b.mean()
    den = np.sqrt(np.sum(a * a) * np.sum(b * b))
    return float(np.sum(a * b) / den) if den > 0 else float("nan")


@dataclass(frozen=True)
class CaseScore:
    """How one model predicts one case (eq 2.15).

    Parameters
    ----------
    name : str
        The case.
    mean_vertical_force : float
        Predicted cycle-mean vertical force [N].
    mean_vertical_force_truth : float
        High-fidelity cycle-mean vertical force [N].
    mean_power : float
        Predicted cycle-mean aerodynamic power [W].
    mean_power_truth : float
        High-fidelity cycle-mean aerodynamic power [W].
    force_pcc : float
        eq 2.15b PCC of the instantaneous vertical force.
    power_pcc : float
        eq 2.15b PCC of the instantaneous power.
    """

    name: str
    mean_vertical_force: float
    mean_vertical_force_truth: float
    mean_power: float
    mean_power_truth: float
    force_pcc: float
    power_pcc: float

    @property
    def force_error(self) -> float:
        """Signed eq 2.15a relative error of the mean vertical force (fraction)."""
        return (self.mean_vertical_force - self.mean_vertical_force_truth) / abs(
            self.mean_vertical_force_truth)

    @property
    def power_error(self) -> float:
        """Signed eq 2.15a relative error of the mean power (fraction)."""
        return (self.mean_power - self.mean_power_truth) / abs(self.mean_power_truth)


def score_case(p: PreparedCase, nondimensional: np.ndarray) -> CaseScore:
    """Predict one prepared case with dimensionless coefficients.

    Parameters
    ----------
    p : PreparedCase
        The case.
    nondimensional : ndarray, shape (27,)
        Dimensionless l_f (9) and l_t (18).

    Returns
    -------
    CaseScore
        Cycle means and eq 2.15b PCCs of vertical force [N] and power [W].
    """
    vert = p.vertical @ nondimensional[:9]
    power = p.power @ nondimensional[9:]
    return CaseScore(p.name, float(vert.mean()), float(p.vertical_truth.mean()),
                     float(power.mean()), float(p.power_truth.mean()),
                     pcc(vert, p.vertical_truth), pcc(power, p.power_truth))


def summary(scores: list[CaseScore]) -> dict:
    """The JSON block of one model: eq 2.15 aggregates and per-case numbers.

    Parameters
    ----------
    scores : list of CaseScore
        One per judged case.

    Returns
    -------
    dict
        ``force_error``, ``power_error`` (eq 2.15a, mean of the absolute
        values), ``force_pcc``, ``power_pcc`` (eq 2.15b, means) and
        ``cases`` (signed per-case numbers).
    """
    return {
        "force_error": float(np.mean([abs(s.force_error) for s in scores])),
        "power_error": float(np.mean([abs(s.power_error) for s in scores])),
        "force_pcc": float(np.mean([s.force_pcc for s in scores])),
        "power_pcc": float(np.mean([s.power_pcc for s in scores])),
        "cases": {s.name: {"force_error": s.force_error, "power_error": s.power_error,
                           "force_pcc": s.force_pcc, "power_pcc": s.power_pcc,
                           "mean_vertical_force": s.mean_vertical_force,
                           "mean_vertical_force_truth": s.mean_vertical_force_truth,
                           "mean_power": s.mean_power, "mean_power_truth": s.mean_power_truth}
                  for s in scores},
    }


def bem_nondimensional(p: PreparedCase) -> np.ndarray:
    """Dimensionless BEM coefficients for a prepared case's own wing.

    Parameters
    ----------
    p : PreparedCase
        The case (its planform and density).

    Returns
    -------
    ndarray, shape (27,)
        :func:`mjflap.core.coefficients.bem` made dimensionless.
    """
    cs: CoefficientSet = bem(p.case.planform, p.case.density)
    return cs.nondimensional


def validate(fit_cases: list[PreparedCase], predict_cases: list[PreparedCase] | None = None
             ) -> dict:
    """Fit the CIQSM on some cases and judge it and the BEM on others (§2.4).

    Parameters
    ----------
    fit_cases : list of PreparedCase
        The cases fitted (eq 2.9-2.13).
    predict_cases : list of PreparedCase or None, optional
        The cases judged (eq 2.15); default the fit cases.

    Returns
    -------
    dict
        ``{"ciqsm": summary, "bem": summary}`` (:func:`summary`); the CIQSM
        block adds ``fit_cases`` and the 27 dimensionless ``coefficients``.
    """
    judge = predict_cases or fit_cases
    res = fit(fit_cases)
    ciqsm = [score_case(p, res.nondimensional) for p in judge]
    base = [score_case(p, bem_nondimensional(p)) for p in judge]
    out = {"ciqsm": summary(ciqsm), "bem": summary(base)}
    out["ciqsm"]["fit_cases"] = [p.name for p in fit_cases]
    out["ciqsm"]["coefficients"] = res.nondimensional.tolist()
    return out


# --------------------------------------------------------------------------
# fig 9 sub-sampling
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class SubsamplingResult:
    """The fig 9 sub-sampling metrics per subset size K.

    Parameters
    ----------
    sizes : tuple of int
        The subset sizes K.
    force_error : dict of int to ndarray
        Per K, (trials,) eq 2.15a mean absolute error of the mean vertical
        force over the held-out cases (NaN: rank-deficient trial).
    power_error : dict of int to ndarray
        Per K, the same for the mean power.
    force_pcc : dict of int to ndarray
        Per K, (trials,) eq 2.15b PCC of the held-out cases' mean vertical
        forces.
    power_pcc : dict of int to ndarray
        Per K, the same for the mean power.
    bem : dict
        The BEM's eq 2.15 aggregates over all cases (the reference lines).
    rank_deficient : dict of int to int, optional
        Per K, trials whose subset could not identify the coefficients (a
        singular 9x9 force or 18x18 torque normal system: NaN metrics, left
        out of the quartiles).
    """

    sizes: tuple[int, ...]
    force_error: dict[int, np.ndarray]
    power_error: dict[int, np.ndarray]
    force_pcc: dict[int, np.ndarray]
    power_pcc: dict[int, np.ndarray]
    bem: dict[str, float]
    rank_deficient: dict[int, int] = field(default_factory=dict)

    def quartiles(self) -> dict:
        """Quartiles of each metric per subset size.

        Returns
        -------
        dict
            Per K (as str): each metric's ``{"q25", "median", "q75"}`` over
            the trials that could be fitted, plus ``"trials"`` and
            ``"rank_deficient_trials"`` (NaN rows).
        """
        out = {}
        for k in self.sizes:
            row: dict = {}
            for m in ("force_error", "power_error", "force_pcc", "power_pcc"):
                vals = getattr(self, m)[k]
                q = (np.nanpercentile(vals, [25, 50, 75]).tolist()
                     if np.any(np.isfinite(vals)) else [math.nan] * 3)
                row[m] = dict(zip(("q25", "median", "q75"), q, strict=True))
            row["trials"] = int(len(self.force_error[k]))
            row["rank_deficient_trials"] = int(self.rank_deficient.get(k, 0))
            out[str(k)] = row
        return out


def _gram(p: PreparedCase) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return (p.force_design.T @ p.force_design, p.force_design.T @ p.force_target,
            p.torque_design.T @ p.torque_design, p.torque_design.T @ p.torque_target)


def _solve_batched(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve a batch of symmetric positive-definite normal systems (T, n, n) by
    Jacobi-equilibrated Cholesky; rank-deficient subsets give NaN rows."""
    d = np.sqrt(np.einsum("tii->ti", gram))
    d = np.where(d > 0, d, 1.0)
    g = gram / d[:, :, None] / d[:, None, :]
    b = rhs / d
    out = np.full(rhs.shape, np.nan)
    try:
        chol = np.linalg.cholesky(g)
        ok = np.ones(len(g), bool)
    except np.linalg.LinAlgError:
        ok = np.linalg.eigvalsh(g)[:, 0] > 1e-12
        chol = np.linalg.cholesky(g[ok])
    y = np.linalg.solve(chol, b[ok][:, :, None])
    x = np.linalg.solve(np.swapaxes(chol, 1, 2), y)[:, :, 0]
    out[ok] = x / d[ok]
    return out


def subsample(cases: list[PreparedCase], sizes: list[int], trials: int, seed: int = 0,
              chunk: int = 20000) -> SubsamplingResult:
    """The fig 9 sub-sampling protocol.

    For each K in ``sizes``, ``trials`` random K-subsets fit the CIQSM and
    predict the remaining cases; per trial the eq 2.15a mean errors and the
    eq 2.15b PCC of the cycle means across the held-out cases. Per-case normal
    matrices are cached; a trial only sums K of them and solves a 9x9 and an
    18x18 system (Jacobi-equilibrated Cholesky), batched.

    Parameters
    ----------
    cases : list of PreparedCase
        All cases (n).
    sizes : list of int
        Subset sizes K, each in 1 .. n - 2.
    trials : int
        Random subsets per K.
    seed : int, optional
        Seed of :func:`numpy.random.default_rng`.
    chunk : int, optional
        Trials solved per batch (memory bound).

    Returns
    -------
    SubsamplingResult
        The metrics per K and the BEM reference.

    Raises
    ------
    InputError
        If a subset size is out of range.
    """
    n = len(cases)
    if any(k < 1 or k >= n - 1 for k in sizes):
        raise InputError(f"subset sizes must lie in 1..{n - 2} for {n} cases, got {sizes}")
    rng = np.random.default_rng(seed)
    grams = [_gram(p) for p in cases]
    gf = np.stack([g[0] for g in grams])
    bf = np.stack([g[1] for g in grams])
    gt = np.stack([g[2] for g in grams])
    bt = np.stack([g[3] for g in grams])
    mv = np.stack([p.mean_vertical for p in cases])  # (n, 9)
    mp = np.stack([p.mean_power for p in cases])  # (n, 18)
    tv = np.array([p.vertical_truth.mean() for p in cases])
    tp = np.array([p.power_truth.mean() for p in cases])
    out = {m: {} for m in ("force_error", "power_error", "force_pcc", "power_pcc")}
    deficient: dict[int, int] = {}
    for k in sizes:
        res = {m: [] for m in out}
        for start in range(0, trials, chunk):
            t = min(chunk, trials - start)
            order = np.argsort(rng.random((t, n)), axis=1)
            sel = np.zeros((t, n), bool)
            np.put_along_axis(sel, order[:, :k], True, axis=1)
            w = sel.astype(float)
            lf = _solve_batched(np.einsum("tc,cij->tij", w, gf), w @ bf)
            lt = _solve_batched(np.einsum("tc,cij->tij", w, gt), w @ bt)
            deficient[k] = deficient.get(k, 0) + int(np.count_nonzero(
                np.isnan(lf).any(1) | np.isnan(lt).any(1)))
            pv, pp = lf @ mv.T, lt @ mp.T  # (t, n) predictions of every case
            held = ~sel
            ev = np.abs(pv - tv) / np.abs(tv)
            ep = np.abs(pp - tp) / np.abs(tp)
            m = held.sum(1)
            res["force_error"].append(np.where(held, ev, 0).sum(1) / m)
            res["power_error"].append(np.where(held, ep, 0).sum(1) / m)
            res["force_pcc"].append(_masked_pcc(pv, tv, held))
            res["power_pcc"].append(_masked_pcc(pp, tp, held))
        for metric, parts in res.items():
            out[metric][k] = np.concatenate(parts)
    bem_scores = [score_case(p, bem_nondimensional(p)) for p in cases]
    bem_summary = summary(bem_scores)
    bem_summary["mean_force_pcc_across_cases"] = pcc(
        np.array([s.mean_vertical_force for s in bem_scores]), tv)
    bem_summary["mean_power_pcc_across_cases"] = pcc(
        np.array([s.mean_power for s in bem_scores]), tp)
    bem_summary.pop("cases")
    return SubsamplingResult(tuple(sizes), out["force_error"], out["power_error"],
                             out["force_pcc"], out["power_pcc"], bem_summary,
                             rank_deficient=deficient)


def _masked_pcc(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Row-wise PCC between pred[t, mask[t]] and truth[mask[t]]."""
    m = mask.sum(1, keepdims=True)
    tt = np.broadcast_to(truth, pred.shape)
    pm = np.where(mask, pred, 0).sum(1, keepdims=True) / m
    tm = np.where(mask, tt, 0).sum(1, keepdims=True) / m
    a = np.where(mask, pred - pm, 0)
    b = np.where(mask, tt - tm, 0)
    with np.errstate(invalid="ignore", divide="ignore"):  # NaN rows: rank-deficient trials
        return (a * b).sum(1) / np.sqrt((a * a).sum(1) * (b * b).sum(1))


def plot_subsampling(result: SubsamplingResult, path: str) -> None:
    """Histograms of the four fig 9 metrics per subset size, BEM as vertical lines.

    Parameters
    ----------
    result : SubsamplingResult
        From :func:`subsample`.
    path : str
        PNG file to write (matplotlib, Agg backend).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    panels = [("force_error", "mean vertical force error", "force_error"),
              ("force_pcc", "PCC of mean vertical force", "mean_force_pcc_across_cases"),
              ("power_error", "mean power error", "power_error"),
              ("power_pcc", "PCC of mean power", "mean_power_pcc_across_cases")]
    cmap = plt.get_cmap("viridis")
    for ax, (metric, label, bem_key) in zip(axes.ravel(), panels, strict=True):
        for i, k in enumerate(result.sizes):
            vals = getattr(result, metric)[k]
            vals = vals[np.isfinite(vals)]
            ax.hist(vals, bins=60, histtype="step", density=True,
                    color=cmap(i / max(1, len(result.sizes) - 1)), label=f"K={k}")
        ax.axvline(result.bem[bem_key], color="k", lw=1.5, label="BEM")
        ax.set_xlabel(label)
        ax.set_ylabel("probability density")
    axes[0, 0].legend(fontsize=6, ncol=2)
    fig.suptitle("CIQSM sub-sampling validation (cf. Nakata et al. 2015, fig 9)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
