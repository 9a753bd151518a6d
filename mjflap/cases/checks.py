"""Inputs that contradict themselves are refused: checks shared by the case
readers (:mod:`mjflap.cases.plain`, :mod:`mjflap.cases.wabbit`).

Each check raises :class:`~mjflap.errors.InputError` naming the file, the
field or column and the two values that disagree:

* **declared frequency vs the motion** (:func:`check_period`): the wing's
  orientation (the eq 2.1 rotation ``T_w-g``, all nine entries) must repeat
  after the declared wingbeat period ``1 / f`` and not after a shorter lag
  (within :data:`PERIOD_TOLERANCE`). The data's own period is the first lag
  at which the normalised mismatch

      D(tau) = mean_t |R(t + tau) - R(t)|^2 / (2 var R)

  (0: identical, 1: uncorrelated) falls below :data:`REPEAT_LEVEL` after
  having risen above :data:`DECORRELATED_LEVEL` (:func:`dominant_period`).
* **time units** (:func:`check_sampling`): a wingbeat needs at least
  :data:`MIN_SAMPLES_PER_CYCLE` samples; time written in milliseconds with a
  frequency in hertz gives thousands of "wingbeats" of a fraction of a sample.
* **isolated outliers** (:func:`check_outliers`): a sample larger than
  :data:`OUTLIER_FACTOR` times the RMS of the samples smaller than it (up to
  1 % of the samples are tried as the "large" ones, so a few bad rows cannot
  hide each other).
* **files of one case covering different time spans**
  (:func:`check_same_stamps`);
* **a logged total power that the logged moments and angular velocities
  contradict** (:func:`check_logged_power`, eq 2.14).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjflap.errors import InputError

__all__ = [
    "DECORRELATED_LEVEL",
    "MIN_SAMPLES_PER_CYCLE",
    "OUTLIER_FACTOR",
    "PERIOD_TOLERANCE",
    "POWER_TOLERANCE",
    "REPEAT_LEVEL",
    "PeriodCheck",
    "check_logged_power",
    "check_outliers",
    "check_period",
    "check_same_stamps",
    "check_sampling",
    "dominant_period",
    "motion_mismatch",
]

#: largest relative difference between the declared and the data's period
PERIOD_TOLERANCE = 0.02
#: D(tau) below this: the motion repeats after tau
REPEAT_LEVEL = 0.1
#: D(tau) must first exceed this (the motion has moved away from itself)
DECORRELATED_LEVEL = 0.25
#: fewest samples per declared wingbeat
MIN_SAMPLES_PER_CYCLE = 8
#: a sample above this many RMS of the smaller samples is an isolated outlier
OUTLIER_FACTOR = 50.0
#: the longest lag searched for a repetition, as a fraction of the time span
_MAX_LAG_FRACTION = 0.8
#: points of the uniform grid the mismatch is evaluated on
_GRID = 2048
#: largest max |P_logged - P_computed| / max |P_logged| (bundled WABBIT runs: 7e-9)
POWER_TOLERANCE = 1e-4


def motion_mismatch(time: np.ndarray, signal: np.ndarray, grid: int = _GRID
                    ) -> tuple[float, np.ndarray]:
    """Normalised mismatch D of a sampled motion with itself shifted by a lag.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times [s], increasing.
    signal : ndarray, shape (N, k)
        The motion (e.g. the nine entries of the eq 2.1 rotation).
    grid : int, optional
        The signal is linearly interpolated onto ``min(grid, N)`` uniform
        points first.

    Returns
    -------
    step : float
        Lag step of the result [s] (the uniform grid's spacing).
    mismatch : ndarray, shape (n,)
        ``D(k step) = mean_i |s[i + k] - s[i]|^2 / (2 var s)`` over the
        overlap, for k = 0 .. n - 1 (0: the shifted motion is identical, 1:
        uncorrelated; computed by FFT).
    """
    n = int(min(grid, len(time)))
    t = np.linspace(time[0], time[-1], n)
    s = np.stack([np.interp(t, time, signal[:, j]) for j in range(signal.shape[1])], 1)
    s = s - s.mean(0)
    var = float(np.mean(np.sum(s * s, 1)))
    if n < 3 or var <= 0.0:
        return float(t[1] - t[0]) if n > 1 else 0.0, np.zeros(n)
    size = 1 << int(math.ceil(math.log2(2 * n)))
    spec = np.fft.rfft(s, size, axis=0)
    cross = np.fft.irfft(np.sum(spec * np.conj(spec), 1), size)[:n]  # sum_i s[i+k] . s[i]
    energy = np.concatenate([[0.0], np.cumsum(np.sum(s * s, 1))])
    k = np.arange(n)
    ahead = energy[n] - energy[k]  # sum over i >= k of |s[i]|^2
    behind = energy[n - k]  # sum over i < n - k
    return float(t[1] - t[0]), (ahead + behind - 2.0 * cross) / (n - k) / (2.0 * var)


def dominant_period(time: np.ndarray, signal: np.ndarray) -> float | None:
    """The shortest lag after which a sampled motion repeats.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times [s], increasing.
    signal : ndarray, shape (N, k)
        The motion.

    Returns
    -------
    float or None
        The first local minimum of :func:`motion_mismatch` below
        :data:`REPEAT_LEVEL` that follows a rise above
        :data:`DECORRELATED_LEVEL`, refined by a parabola [s]; None when the
        motion does not repeat within 80 % of its time span.
    """
    step, d = motion_mismatch(time, signal)
    last = int(_MAX_LAG_FRACTION * (len(d) - 1))
    away = np.flatnonzero(d[:last] > DECORRELATED_LEVEL)
    if away.size == 0:
        return None
    k = np.arange(int(away[0]) + 1, min(last + 1, len(d) - 1))
    hit = k[(d[k] <= d[k - 1]) & (d[k] <= d[k + 1]) & (d[k] < REPEAT_LEVEL)]
    if hit.size == 0:
        return None
    i = int(hit[0])
    curve = d[i - 1] - 2.0 * d[i] + d[i + 1]
    offset = 0.5 * (d[i - 1] - d[i + 1]) / curve if curve > 0 else 0.0
    return (i + offset) * step


def _mismatch_at(time: np.ndarray, signal: np.ndarray, lag: float) -> float:
    """D(lag) from the original samples (the shifted series interpolated,
    linearly extrapolated by up to 1.5 sample steps past the end)."""
    step = float(np.median(np.diff(time)))
    end = time[-1] + 1.5 * step
    keep = time + lag <= end
    if not np.any(keep):
        return math.nan
    tq = time[keep] + lag
    shifted = np.empty((tq.size, signal.shape[1]))
    slope = (signal[-1] - signal[-2]) / (time[-1] - time[-2])
    for j in range(signal.shape[1]):
        shifted[:, j] = np.interp(tq, time, signal[:, j])
    past = tq > time[-1]
    shifted[past] = signal[-1] + np.outer(tq[past] - time[-1], slope)
    centred = signal - signal.mean(0)
    var = float(np.mean(np.sum(centred * centred, 1)))
    diff = shifted - signal[keep]
    return float(np.mean(np.sum(diff * diff, 1)) / (2.0 * var)) if var > 0 else 0.0


@dataclass(frozen=True)
class PeriodCheck:
    """What :func:`check_period` found.

    Parameters
    ----------
    declared_period : float
        ``1 / frequency`` [s].
    data_period : float or None
        The motion's own period (:func:`dominant_period`) [s]; None when the
        data are too short to repeat within 80 % of their span.
    method : str
        ``"repetition"`` (data_period found and compared), ``"declared lag"``
        (D at the declared period below :data:`REPEAT_LEVEL`), or ``"not
        checked"`` (the data cover less than one declared wingbeat).
    cycles : float
        Wingbeats covered by the samples (span x frequency).
    samples : int
        Number of samples.
    """

    declared_period: float
    data_period: float | None
    method: str
    cycles: float
    samples: int


def _units_hint(ratio: float) -> str:
    """A guess at the unit slip behind a period ratio (data's / declared)."""
    for factor, hint in ((1000.0, "time in milliseconds?"), (1e6, "time in microseconds?"),
                         (2 * math.pi, "frequency in rad/s instead of Hz?"),
                         (2.0, "the declared frequency is twice the motion's"),
                         (0.5, "the declared frequency is half the motion's")):
        if abs(ratio / factor - 1.0) < 0.05:
            return f" ({hint})"
    return ""


def check_sampling(time: np.ndarray, frequency: float, *, declared: str, data: str
                   ) -> None:
    """Refuse time units that make a wingbeat shorter than a few samples.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times as read [s].
    frequency : float
        Declared wingbeat frequency [Hz].
    declared : str
        Where the frequency comes from, e.g. ``"run.json: field 'frequency_hz'"``.
    data : str
        Where the times come from, e.g. ``"run.csv: column 'time_s'"``.

    Raises
    ------
    InputError
        If the declared wingbeat holds fewer than
        :data:`MIN_SAMPLES_PER_CYCLE` samples (naming both values).
    """
    span = float(time[-1] - time[0])
    cycles = span * frequency
    per_cycle = (len(time) - 1) / cycles if cycles > 0 else math.inf
    if per_cycle < MIN_SAMPLES_PER_CYCLE:
        raise InputError(
            f"{declared} = {frequency:.6g} Hz and {data} spanning {span:.6g} s imply "
            f"{cycles:.6g} wingbeats at {per_cycle:.3g} samples per wingbeat (at least "
            f"{MIN_SAMPLES_PER_CYCLE} needed): implausible time units (time in "
            "milliseconds? SI seconds expected)")


def check_period(time: np.ndarray, signal: np.ndarray, frequency: float, *,
                 declared: str, data: str, time_source: str | None = None) -> PeriodCheck:
    """Refuse a declared wingbeat frequency that the motion contradicts.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times [s], strictly increasing.
    signal : ndarray, shape (N, k)
        The wing motion, e.g. the eq 2.1 rotation ``T_w-g`` flattened to
        (N, 9).
    frequency : float
        Declared wingbeat frequency [Hz].
    declared : str
        Where the frequency comes from (file and field), for the message.
    data : str
        Where the motion comes from (file and columns), for the message.
    time_source : str or None, optional
        Where the times come from (file and column), for the messages about
        time units; default ``data``.

    Returns
    -------
    PeriodCheck
        What was compared.

    Raises
    ------
    InputError
        If a wingbeat holds too few samples (:func:`check_sampling`), the
        motion repeats after a lag more than :data:`PERIOD_TOLERANCE` off
        ``1 / frequency``, or it does not repeat after ``1 / frequency``
        although the data cover that lag. The message names both sources and
        both periods. (Data shorter than one declared wingbeat that do not
        repeat within it cannot contradict the frequency: ``"not checked"``;
        :func:`mjflap.cases.fitting.prepare` refuses less than half a
        wingbeat.)
    """
    time_source = time_source or data
    check_sampling(time, frequency, declared=declared, data=time_source)
    declared_period = 1.0 / frequency
    span = float(time[-1] - time[0])
    cycles = span * frequency
    found = dominant_period(time, signal)
    if found is not None:
        if abs(found / declared_period - 1.0) > PERIOD_TOLERANCE:
            ratio = found / declared_period
            raise InputError(
                f"{declared} = {frequency:.6g} Hz (period {declared_period:.6g} s) "
                f"disagrees with {data}: the wing motion repeats every {found:.6g} s "
                f"({1.0 / found:.6g} Hz, {ratio:.4g} declared periods, tolerance "
                f"{PERIOD_TOLERANCE:.0%}){_units_hint(ratio)}")
        return PeriodCheck(declared_period, found, "repetition", cycles, len(time))
    step = float(np.median(np.diff(time)))
    if declared_period > span + 1.5 * step:
        return PeriodCheck(declared_period, None, "not checked", cycles, len(time))
    at = _mismatch_at(time, signal, declared_period)
    if not at < REPEAT_LEVEL:
        raise InputError(
            f"{declared} = {frequency:.6g} Hz (period {declared_period:.6g} s) disagrees "
            f"with {data}: the wing motion does not repeat after {declared_period:.6g} s "
            f"(normalised mismatch {at:.3g}, at most {REPEAT_LEVEL} expected) and repeats "
            f"after no lag within {_MAX_LAG_FRACTION:.0%} of the {span:.6g} s covered")
    return PeriodCheck(declared_period, None, "declared lag", cycles, len(time))


def check_outliers(values: np.ndarray, *, where: str, column: str,
                   time: np.ndarray | None = None, first_row: int | None = None) -> None:
    """Refuse an isolated outlier in one series.

    Parameters
    ----------
    values : ndarray, shape (N,)
        The series as read.
    where : str
        The file, for the message.
    column : str
        The column name, for the message.
    time : ndarray, shape (N,), optional
        Sample times [s], named in the message.
    first_row : int or None, optional
        Row number (as the file's other messages count them) of
        ``values[0]``; None: rows are not named.

    Raises
    ------
    InputError
        If some sample exceeds :data:`OUTLIER_FACTOR` times the RMS of the
        samples smaller than it in magnitude; up to 1 % of the samples (at
        least one) are tried as the large ones.
    """
    x = np.abs(np.asarray(values, float))
    n = x.size
    if n < 3:
        return
    order = np.argsort(x, kind="stable")[::-1]
    sq = x[order] ** 2
    rest = np.cumsum(sq[::-1])[::-1]  # rest[i]: sum of the squares from rank i on
    for i in range(max(1, n // 100)):
        rms = math.sqrt(rest[i + 1] / (n - i - 1))
        if x[order[i]] > OUTLIER_FACTOR * rms:
            k = int(order[i])
            at = [] if first_row is None else [f"row {k + first_row}"]
            at += [] if time is None else [f"time {time[k]:.8g} s"]
            ratio = f"{x[k] / rms:.3g} times" if rms > 0 else "infinitely many times"
            raise InputError(
                f"{where}: column {column!r}, {', '.join(at) or f'sample {k}'}: value "
                f"{float(values[k])!r} is {ratio} the RMS {rms:.6g} of the column's "
                f"smaller values (an isolated outlier; at most {OUTLIER_FACTOR:g} allowed)")


def check_same_stamps(reference: np.ndarray, reference_name: str, time: np.ndarray,
                      name: str, tolerance: float) -> None:
    """Refuse a file of a case that covers a different time span or other samples.

    Parameters
    ----------
    reference : ndarray, shape (N,)
        The reference file's time stamps [s], increasing.
    reference_name : str
        That file, for the message.
    time : ndarray, shape (M,)
        Another file's time stamps [s], increasing.
    name : str
        That file, for the message.
    tolerance : float
        Largest difference of two stamps that count as the same [s].

    Raises
    ------
    InputError
        If the first or last stamps differ, or the files do not hold the same
        stamps (naming both spans and the first stamp missing).
    """
    if (abs(time[0] - reference[0]) > tolerance or abs(time[-1] - reference[-1]) > tolerance):
        raise InputError(
            f"{name}: column 'time' covers {time[0]:.8g} .. {time[-1]:.8g} ({time.size} "
            f"rows) but {reference_name} covers {reference[0]:.8g} .. {reference[-1]:.8g} "
            f"({reference.size} rows): the files of one case must cover the same time span")
    j = np.clip(np.searchsorted(time, reference), 0, time.size - 1)
    near = np.minimum(np.abs(time[j] - reference),
                      np.abs(time[np.maximum(j - 1, 0)] - reference))
    missing = np.flatnonzero(near > tolerance)
    if missing.size:
        raise InputError(
            f"{name}: column 'time' lacks {missing.size} of the {reference.size} time "
            f"stamps of {reference_name} (first missing {reference[missing[0]]:.8g}; "
            f"{time.size} rows against {reference.size}): the files of one case must hold "
            "the same samples")
    if time.size != reference.size:
        i = np.clip(np.searchsorted(reference, time), 0, reference.size - 1)
        off = np.minimum(np.abs(reference[i] - time),
                         np.abs(reference[np.maximum(i - 1, 0)] - time))
        k = int(np.argmax(off))
        raise InputError(
            f"{name}: column 'time' holds {time.size - reference.size} time stamp(s) that "
            f"{reference_name} lacks (e.g. {time[k]:.8g}; {time.size} rows against "
            f"{reference.size}): the files of one case must hold the same samples")


def check_logged_power(time: np.ndarray, power: np.ndarray, computed: np.ndarray, *,
                       logged: str, source: str) -> None:
    """Refuse a logged total power that the logged moments and rates contradict.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times [s].
    power : ndarray, shape (N,)
        Total aerodynamic power as logged [W].
    computed : ndarray, shape (N,)
        ``sum over wings of -M . omega`` from the logged moments and angular
        velocities (eq 2.14) [W].
    logged : str
        File and column of ``power``, for the message.
    source : str
        The files ``computed`` comes from, for the message.

    Raises
    ------
    InputError
        If ``max |power - computed|`` exceeds :data:`POWER_TOLERANCE` of
        ``max |power|`` (naming both values at the worst sample).
    """
    scale = float(np.abs(power).max())
    k = int(np.argmax(np.abs(power - computed)))
    err = abs(power[k] - computed[k]) / scale if scale > 0 else abs(computed[k])
    if not err <= POWER_TOLERANCE:
        raise InputError(
            f"{logged} = {float(power[k])!r} at time {time[k]:.8g} disagrees with -M . omega "
            f"= {float(computed[k])!r} from {source} (difference {err:.3g} of max |P|, at most "
            f"{POWER_TOLERANCE:g}): the files do not belong together or a column is shifted")


def check_plain(case, columns: dict[str, np.ndarray], csv_path, json_path) -> None:
    """The contradiction checks of a plain-format case (:mod:`mjflap.cases.plain`).

    Parameters
    ----------
    case : Case
        The case as read.
    columns : dict of str to ndarray
        The CSV columns as read (name -> (N,) values).
    csv_path : Path
        The CSV file, for messages.
    json_path : Path
        The JSON file, for messages.

    Raises
    ------
    InputError
        For an isolated outlier in a load, power or angle column (names
        ending ``_N``, ``_Nm``, ``_W``, ``_rad``; orientation vectors,
        quaternions and matrices are unit-bounded and checked by the reader)
        (:func:`check_outliers`), implausible time units
        (:func:`check_sampling`) or a ``frequency_hz`` that the wing motion
        contradicts (:func:`check_period`, every wing).
    """
    for name, values in columns.items():
        if name != "time_s" and name.endswith(("_N", "_Nm", "_W", "_rad")):
            check_outliers(values, where=str(csv_path), column=name, time=case.time,
                           first_row=2)
    for w in case.wings:
        check_period(case.time, w.rotation.reshape(len(case.time), 9), case.frequency,
                     declared=f"{json_path}: field 'frequency_hz'",
                     data=f"{csv_path}: the {w.side} wing's orientation columns",
                     time_source=f"{csv_path}: column 'time_s'")
