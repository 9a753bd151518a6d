"""CIQSM fitting (eq 2.9-2.13): least squares of the regressors onto
high-fidelity forces and torques.

Each case is resampled to 1000 points per wingbeat, its forces normalised by
rho U^2 c_m^2 and torques by rho U^2 c_m^3 (U: mean wing-tip speed, c_m: mean
chord) and the cases concatenated (§2.2). The unknowns are the dimensionless
coefficients (:attr:`CoefficientSet.nondimensional`), so cases of different
wings and scales can be fitted together; the result is dimensional for the
first case's planform and density. The solve is ``numpy.linalg.lstsq`` (SVD)
on the stacked, column-equilibrated design matrix — never an inverse of the
normal matrix — and a rank-deficient design raises
:class:`~mjflap.errors.RankDeficiencyError` naming the coefficients that the
data cannot identify.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mjflap.cases.case import Case
from mjflap.core.coefficients import CoefficientSet, shape_scales
from mjflap.core.regressors import (
    FORCE_TERMS,
    TORQUE_TERMS,
    StripWeights,
    regressors,
    torque_matrix,
)
from mjflap.errors import InputError, RankDeficiencyError

__all__ = [
    "RANK_TOLERANCE",
    "SAMPLES_PER_CYCLE",
    "FitResult",
    "PreparedCase",
    "check_finite",
    "fit",
    "fit_cases",
    "prepare",
    "solve",
]

SAMPLES_PER_CYCLE = 1000
#: singular values below this fraction of the largest count as zero
RANK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class PreparedCase:
    """A case on a uniform grid with its regressors (eq 2.9-2.13).

    The unknowns are the dimensionless coefficients
    (:attr:`~mjflap.core.coefficients.CoefficientSet.nondimensional`).

    Parameters
    ----------
    name : str
        The case's name.
    time : ndarray, shape (n,)
        Uniform sample times [s].
    force_design : ndarray, shape (M, 9)
        Normalised wing-frame force rows (x, y, z per sample and wing),
        divided by rho U^2 c_m^2 (eq 2.9-2.10).
    force_target : ndarray, shape (M,)
        The high-fidelity wing-frame force components, same normalisation.
    torque_design : ndarray, shape (M, 18)
        Torque rows divided by rho U^2 c_m^3 (eq 2.11-2.13).
    torque_target : ndarray, shape (M,)
        The high-fidelity wing-frame moment components, same normalisation.
    vertical : ndarray, shape (n, 9)
        Rows giving the total vertical force [N] per sample (all wings).
    power : ndarray, shape (n, 18)
        Rows giving the total aerodynamic power [W] per sample (eq 2.14).
    vertical_truth : ndarray, shape (n,)
        The case's total vertical force [N].
    power_truth : ndarray, shape (n,)
        The case's total aerodynamic power [W].
    case : Case
        The case after the skipped cycles (the high-fidelity samples the
        uniform grid covers).
    samples_per_cycle : int, optional
        Uniform samples per wingbeat of :attr:`time`.
    first_cycle : int, optional
        The wingbeat of the original case (1-based) that :attr:`time` starts
        in (``skip_cycles + 1``).
    """

    name: str
    time: np.ndarray
    force_design: np.ndarray
    force_target: np.ndarray
    torque_design: np.ndarray
    torque_target: np.ndarray
    vertical: np.ndarray
    power: np.ndarray
    vertical_truth: np.ndarray
    power_truth: np.ndarray
    case: Case
    samples_per_cycle: int = SAMPLES_PER_CYCLE
    first_cycle: int = 1

    @property
    def cycles(self) -> float:
        """Wingbeats the uniform grid covers (``len(time) / samples_per_cycle``)."""
        return len(self.time) / self.samples_per_cycle

    @property
    def samples(self) -> int:
        """High-fidelity samples in the window the uniform grid covers,
        ``[time[0], time[0] + cycles / f)`` (before resampling)."""
        n = len(self.time)
        dt = 1.0 / (self.samples_per_cycle * self.case.frequency)
        ct = self.case.time
        return int(np.count_nonzero((ct >= self.time[0] - 1e-9 * dt)
                                    & (ct < self.time[0] + (n - 1e-9) * dt)))

    def window(self, start: int, stop: int, name: str | None = None) -> PreparedCase:
        """The rows of some uniform samples.

        Parameters
        ----------
        start : int
            First uniform sample kept.
        stop : int
            One past the last one.
        name : str or None, optional
            Name of the result; default this case's.

        Returns
        -------
        PreparedCase
            Design and target rows, cycle-mean rows and truths of samples
            ``start .. stop - 1`` (every wing); ``case`` holds the
            high-fidelity samples in ``[time[start], time[start] + (stop -
            start) dt)``.
        """
        n = len(self.time)
        wings = self.force_design.shape[0] // (3 * n)
        rows = np.concatenate([np.arange(3 * (w * n + start), 3 * (w * n + stop))
                               for w in range(wings)])
        dt = 1.0 / (self.samples_per_cycle * self.case.frequency)
        t0 = self.time[start]
        ct = self.case.time
        keep = np.flatnonzero((ct >= t0 - 1e-9 * dt) & (ct < t0 + (stop - start - 1e-9) * dt))
        cut = slice(start, stop)
        return replace(
            self, name=name or self.name, time=self.time[cut],
            force_design=self.force_design[rows], force_target=self.force_target[rows],
            torque_design=self.torque_design[rows], torque_target=self.torque_target[rows],
            vertical=self.vertical[cut], power=self.power[cut],
            vertical_truth=self.vertical_truth[cut], power_truth=self.power_truth[cut],
            case=self.case.take(keep))

    def split_cycles(self, min_fraction: float = 0.9) -> list[PreparedCase]:
        """The case cut into its wingbeats.

        Whole blocks of :attr:`samples_per_cycle` uniform samples from the
        first kept sample on; a trailing part of at least ``min_fraction`` of
        a wingbeat is kept as the last one (its ``cycles`` says how much),
        a shorter one is dropped.

        Parameters
        ----------
        min_fraction : float, optional
            Shortest trailing part kept [wingbeats].

        Returns
        -------
        list of PreparedCase
            Named ``"<name>#<wingbeat>"``, the wingbeat numbered as in the
            original case (1-based, skipped ones counted).
        """
        n, spc = len(self.time), self.samples_per_cycle
        starts = list(range(0, n, spc))
        if starts and n - starts[-1] < min_fraction * spc:
            starts.pop()
        return [self.window(a, min(a + spc, n), f"{self.name}#{self.first_cycle + k}")
                for k, a in enumerate(starts)]

    @property
    def mean_vertical(self) -> np.ndarray:
        """(9,) rows of the cycle-mean vertical force."""
        return self.vertical.mean(0)

    @property
    def mean_power(self) -> np.ndarray:
        """(18,) rows of the cycle-mean aerodynamic power."""
        return self.power.mean(0)


def _uniform(case: Case, samples_per_cycle: int) -> np.ndarray:
    t0, t1 = case.time[0], case.time[-1]
    n = int(np.floor((t1 - t0) * case.frequency * samples_per_cycle + 1e-6))
    return t0 + np.arange(n) / (samples_per_cycle * case.frequency)


def _interp(t_new: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    flat = values.reshape(len(t), -1)
    out = np.empty((len(t_new), flat.shape[1]))
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(t_new, t, flat[:, j])
    return out.reshape((len(t_new),) + values.shape[1:])


#: per-wing series checked by :func:`check_finite`, with their column names
_FINITE_CHECKS = (("force", "xyz"), ("moment", "xyz"), ("angular_velocity", "xyz"),
                  ("angular_acceleration", "xyz"), ("feathering_rate", ""),
                  ("feathering_acceleration", ""), ("pivot_velocity", "xyz"),
                  ("pivot_acceleration", "xyz"), ("rotation", ""), ("power", ""))


def check_finite(case: Case) -> None:
    """Raise :class:`InputError` naming the case, wing side, quantity, column and
    first sample of any NaN/inf in the data a fit uses."""
    def where(a: np.ndarray) -> tuple[int, int | None] | None:
        bad = ~np.isfinite(a)
        if not bad.any():
            return None
        flat = bad.reshape(len(a), -1)
        row = int(np.flatnonzero(flat.any(1))[0])
        return row, (int(np.flatnonzero(flat[row])[0]) if a.ndim == 2 else None)

    def fail(what: str, a: np.ndarray, hit: tuple[int, int | None]) -> None:
        row, col = hit
        n = int(np.count_nonzero(~np.isfinite(a)))
        t = case.time[row] if row < len(case.time) and np.isfinite(case.time[row]) else None
        at = f"sample {row}" + ("" if t is None else f" (time {t:.6g} s)")
        raise InputError(f"fit: case {case.name!r}: {what} is not finite (NaN/inf) at {at}; "
                         f"{n} non-finite value(s) in all")

    hit = where(case.time)
    if hit:
        fail("time", case.time, hit)
    for w in case.wings:
        for key, cols in _FINITE_CHECKS:
            a = np.asarray(getattr(w, key))
            hit = where(a)
            if hit:
                col = f" {cols[hit[1]]} component" if cols and hit[1] is not None else ""
                fail(f"{w.side} wing {key.replace('_', ' ')}{col}", a, hit)
    hit = where(case.power)
    if hit:
        fail("total power (all wings)", case.power, hit)


def prepare(case: Case, *, skip_cycles: int = 0,
            samples_per_cycle: int = SAMPLES_PER_CYCLE) -> PreparedCase:
    """Regressors and targets of a case (eq 2.9-2.13, §2.2).

    The case is resampled to ``samples_per_cycle`` points per wingbeat (linear
    interpolation), forces normalised by rho U^2 c_m^2 and torques by
    rho U^2 c_m^3 (U: mean wing-tip speed, c_m: mean chord).

    Parameters
    ----------
    case : Case
        The high-fidelity case.
    skip_cycles : int, optional
        Wingbeats dropped at the start (the impulsive start); none of a
        periodic case (:attr:`mjflap.cases.case.Case.periodic`), which has none.
    samples_per_cycle : int, optional
        Uniform samples per wingbeat.

    Returns
    -------
    PreparedCase
        From wingbeat ``skip_cycles + 1`` on (a periodic case whole).

    Raises
    ------
    InputError
        If the data hold NaN/inf (:func:`check_finite`) or less than half a
        wingbeat is left.
    """
    check_finite(case)
    if case.periodic:
        skip_cycles = 0
    elif skip_cycles and case.cycles - skip_cycles < 0.5:
        raise InputError(f"case {case.name!r}: covers {case.cycles:.4g} wingbeat(s); skipping "
                         f"{skip_cycles} leaves less than half a wingbeat (for one periodic "
                         "wingbeat say \"periodic\": true in the case JSON; else skip fewer "
                         "cycles)")
    if skip_cycles:
        case = case.cycles_between(skip_cycles + 1)
    t = _uniform(case, samples_per_cycle)
    if len(t) < samples_per_cycle // 2:
        raise InputError(f"case {case.name!r}: less than half a wingbeat left after "
                         f"skipping {skip_cycles} cycle(s): the samples cover "
                         f"{case.cycles:.3g} wingbeat(s) at {case.frequency:.6g} Hz "
                         f"({case.source})")
    weights = StripWeights.from_planform(case.planform)
    scales = case.density * shape_scales(case.planform)
    fs, ts, vs, ps, vert, tip = [], [], [], [], [], []
    for w in case.wings:
        moving = np.any(w.pivot_velocity != 0) or np.any(w.pivot_acceleration != 0)
        kf, kt = regressors(w.angular_velocity, w.angular_acceleration, w.feathering_rate,
                            w.feathering_acceleration, weights,
                            w.pivot_velocity if moving else None,
                            w.pivot_acceleration if moving else None)
        k_t = torque_matrix(kf, kt)  # (N, 3, 18)
        k_f = np.zeros((len(case.time), 3, 9))
        k_f[:, :2] = kf
        rot_t = np.swapaxes(w.rotation, 1, 2)
        f_wing = np.einsum("nij,nj->ni", rot_t, w.force)
        m_wing = np.einsum("nij,nj->ni", rot_t, w.moment)
        vertical_rows = np.einsum("j,nji->ni", case.vertical, w.rotation @ k_f)
        power_rows = -np.einsum("nk,nki->ni", w.angular_velocity, k_t)
        tip.append(case.wing_length * np.hypot(w.angular_velocity[:, 0],
                                               w.angular_velocity[:, 1]))
        fs.append(_interp(t, case.time, np.concatenate([k_f, f_wing[:, :, None]], 2)))
        ts.append(_interp(t, case.time, np.concatenate([k_t, m_wing[:, :, None]], 2)))
        vs.append(_interp(t, case.time, vertical_rows))
        ps.append(_interp(t, case.time, power_rows))
        vert.append(_interp(t, case.time, w.force @ case.vertical))
    u_ref = float(np.mean(np.concatenate(tip)))
    norm_f = case.density * u_ref**2 * case.mean_chord**2
    norm_t = norm_f * case.mean_chord
    f_all = np.concatenate([f.reshape(-1, 10) for f in fs])
    t_all = np.concatenate([x.reshape(-1, 19) for x in ts])
    return PreparedCase(
        name=case.name, time=t,
        force_design=f_all[:, :9] * scales[:9] / norm_f, force_target=f_all[:, 9] / norm_f,
        torque_design=t_all[:, :18] * scales[9:] / norm_t, torque_target=t_all[:, 18] / norm_t,
        vertical=sum(vs) * scales[:9], power=sum(ps) * scales[9:],
        vertical_truth=sum(vert), power_truth=_interp(t, case.time, case.power),
        case=case, samples_per_cycle=samples_per_cycle, first_cycle=skip_cycles + 1)


@dataclass(frozen=True)
class FitResult:
    """The result of a CIQSM fit.

    Parameters
    ----------
    nondimensional : ndarray, shape (27,)
        Dimensionless coefficients, l_f (9) then l_t (18).
    force_residual_rms : float
        RMS residual of the normalised force rows.
    torque_residual_rms : float
        RMS residual of the normalised torque rows.
    force_condition : float
        Condition number of the column-equilibrated force design.
    torque_condition : float
        Condition number of the column-equilibrated torque design.
    """

    nondimensional: np.ndarray
    force_residual_rms: float
    torque_residual_rms: float
    force_condition: float
    torque_condition: float


def solve(design: np.ndarray, target: np.ndarray, names: tuple[str, ...]
          ) -> tuple[np.ndarray, float, float]:
    """Stable least squares with column equilibration and rank check.

    Returns (coefficients, RMS residual, condition number of the equilibrated
    design); raises RankDeficiencyError naming unidentifiable coefficients.
    """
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
    coef, *_ = np.linalg.lstsq(scaled, target, rcond=None)
    coef = coef / norms
    resid = float(np.sqrt(np.mean((design @ coef - target) ** 2)))
    return coef, resid, float(sv[0] / sv[-1])


def fit(prepared: list[PreparedCase]) -> FitResult:
    """Least-squares dimensionless coefficients from prepared cases (eq 2.10, 2.13).

    Parameters
    ----------
    prepared : list of PreparedCase
        The cases, stacked.

    Returns
    -------
    FitResult
        Coefficients and residual diagnostics.

    Raises
    ------
    InputError
        If no case is given or the data are not finite.
    RankDeficiencyError
        If the data cannot identify some coefficients (named).
    """
    if not prepared:
        raise InputError("fit: no cases given")
    cf, rf, kf = solve(np.concatenate([p.force_design for p in prepared]),
                       np.concatenate([p.force_target for p in prepared]), FORCE_TERMS)
    ct, rt, kt = solve(np.concatenate([p.torque_design for p in prepared]),
                       np.concatenate([p.torque_target for p in prepared]), TORQUE_TERMS)
    return FitResult(np.concatenate([cf, ct]), rf, rt, kf, kt)


def fit_cases(cases: list[Case], *, skip_cycles: int = 1, name: str = "ciqsm"
              ) -> CoefficientSet:
    """Fit a CIQSM coefficient set to cases (eq 2.9-2.13).

    Parameters
    ----------
    cases : list of Case
        The high-fidelity cases.
    skip_cycles : int, optional
        Wingbeats dropped at the start of every case.
    name : str, optional
        Name of the set.

    Returns
    -------
    CoefficientSet
        ``kind="ciqsm"``, dimensional for the first case's planform and
        density; ``meta`` records the cases, residuals and condition numbers.

    Raises
    ------
    InputError
        If a case is bad.
    RankDeficiencyError
        If the cases cannot identify some coefficients.
    """
    prepared = [prepare(c, skip_cycles=skip_cycles) for c in cases]
    res = fit(prepared)
    ref = cases[0]
    values = res.nondimensional * ref.density * shape_scales(ref.planform)
    return CoefficientSet(
        name=name, kind="ciqsm", force=values[:9], torque=values[9:], density=ref.density,
        planform=ref.planform,
        meta={"source_cases": [c.name for c in cases], "skip_cycles": skip_cycles,
              "samples_per_cycle": SAMPLES_PER_CYCLE,
              "normalisation": "force / (rho U^2 c_m^2), torque / (rho U^2 c_m^3)",
              "force_residual_rms_normalised": res.force_residual_rms,
              "torque_residual_rms_normalised": res.torque_residual_rms,
              "force_condition": res.force_condition,
              "torque_condition": res.torque_condition,
              "reference_wing_length": ref.wing_length, "reference_mean_chord": ref.mean_chord})
