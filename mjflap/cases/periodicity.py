"""Is a sampled record whole wingbeats of a periodic motion, or a transient?

A periodic record (the plain format's ``"periodic": true``, or detected,
``mjflap/data/format/plain-format.md`` §4) is read as k whole wingbeats,
half-open (``t0 ... t0 + k / f - dt``): the reader closes it with a copy of
its first row at ``t0 + k / f`` so that cycle means cover exactly k
wingbeats, takes the rates of the eq 2.1 angles (eq 2.2) from periodic
splines (:func:`angle_rates`), and fitting skips no wingbeat of it. A
transient record keeps not-a-knot cubic splines and the cycle skipping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, make_interp_spline

from mjflap.errors import InputError

__all__ = ["MIN_PERIODIC_ROWS", "PERIODIC_SPLINE_DEGREE", "Periodicity", "angle_rates",
           "periodicity"]

#: degree of the periodic interpolating splines of a periodic record's angles
#: (quintic: on 80 samples of a sinusoid per wingbeat, omega to 5e-11 and its
#: rate to 5e-8 of their peaks; a periodic cubic gives 2e-7 and 5e-4, a
#: not-a-knot cubic on the half-open rows 1.3e-5 and more)
PERIODIC_SPLINE_DEGREE = 5
#: fewest rows a periodic record may have
MIN_PERIODIC_ROWS = 8


@dataclass(frozen=True)
class Periodicity:
    """How a record is read.

    Parameters
    ----------
    periodic : bool
        Whole wingbeats of a periodic motion.
    note : str
        How that was decided (declared, detected, or why not), for reports.
    closing : bool, optional
        The last row closes the period (repeats the first) and is dropped.
    period : float or None, optional
        k / frequency, the span the record closes over [s] (None: transient).
    """

    periodic: bool
    note: str
    closing: bool = False
    period: float | None = None


def _wrap_roughness(a: np.ndarray) -> float:
    """How much rougher the periodic continuation of ``a`` is across the wrap
    than inside: max |4th difference| over the 4 windows that straddle the wrap
    over the max inside (circular sequence, uniform sampling; 0 for a
    constant)."""
    n = a.size
    d = np.abs(sum(c * np.roll(a, -k) for k, c in enumerate((1, -4, 6, -4, 1))))
    inside = float(d[:n - 4].max()) + 1e-12 * float(np.abs(a).max())
    return float(d[n - 4:].max()) / inside if inside > 0 else 0.0


def _cycles_repeat(time: np.ndarray, period: float, k: int, a: np.ndarray) -> bool:
    """Do the first and the last wingbeat of ``a`` agree to 2 % of its RMS?"""
    rms = np.sqrt(np.mean(a * a))
    if rms == 0.0:
        return True
    first = time < time[0] + period / k
    closed_t, closed_a = np.append(time, time[0] + period), np.append(a, a[0])
    last = np.interp(time[first] + (k - 1) * period / k, closed_t, closed_a)
    return bool(np.sqrt(np.mean((last - a[first]) ** 2)) <= 0.02 * rms)


def _whole_beats(time: np.ndarray, frequency: float) -> tuple[int, float, float]:
    """(k, wrap, step): wingbeats the rows span with one more step, the gap from
    the last row to ``t0 + k / f`` [s], the median step [s]."""
    step = float(np.median(np.diff(time)))
    k = int(round((time[-1] - time[0] + step) * frequency))
    return k, float(time[0] + k / frequency - time[-1]), step


def _declared(frequency: float, time: np.ndarray, angles: dict[str, np.ndarray],
              origin: str, field: str) -> Periodicity:
    """A record declared periodic: half-open k wingbeats, or closed by a last row
    that repeats the first (dropped); anything else is refused."""
    n = time.size
    steps = np.diff(time)
    k, wrap, step = _whole_beats(time, frequency)
    beats = f"{k} wingbeat{'s' if k != 1 else ''}"
    if n < MIN_PERIODIC_ROWS:
        raise InputError(f"{field} is true, but {origin} has {n} rows (a periodic spline "
                         f"needs >= {MIN_PERIODIC_ROWS})")
    closing = k >= 1 and abs(wrap) <= 0.01 * step
    if closing:
        for name, a in angles.items():
            if abs(a[-1] - a[0]) > 1e-6:
                raise InputError(
                    f"{origin}: the last row (time_s = {float(time[-1])!r}) closes the period but "
                    f"does not repeat the first: column {name!r} = {float(a[-1])!r} vs "
                    f"{float(a[0])!r} rad")
        note = (f"declared: {beats}, {n - 1} rows (the closing row at time_s = "
                f"{float(time[-1])!r} repeats the first and was dropped)")
    elif k >= 1 and 0.5 * steps.min() <= wrap <= 1.5 * steps.max():
        note = f"declared: {beats}, {n} rows, half-open"
    else:
        raise InputError(
            f"{field} is true, but {origin}: column 'time_s' spans "
            f"{float(time[-1] - time[0]):.9g} s + one step {step:.9g} s = "
            f"{float(time[-1] - time[0] + step) * frequency:.6g} "
            f"wingbeats at frequency_hz = {frequency!r}, not a whole number (periodic rows "
            "are t0 ... t0 + k / frequency_hz - step)")
    rows = slice(0, n - 1 if closing else n)
    uniform = np.abs(steps[rows][:-1] - step).max(initial=0.0) <= 1e-3 * step
    for name, series in angles.items():
        a = series[rows]
        if abs(a[0] - a[-1]) > np.pi or (uniform and _wrap_roughness(a) > 10.0):
            raise InputError(
                f"{origin}: column {name!r} jumps from {float(a[-1])!r} (last row) to "
                f"{float(a[0])!r} "
                f"(first row) across the period although {field} is true")
    return Periodicity(True, note, closing, k / frequency)


def periodicity(declared: bool | None, frequency: float, time: np.ndarray,
                angles: dict[str, np.ndarray], loads: dict[str, np.ndarray], *,
                origin: str = "record", field: str = "'periodic'") -> Periodicity:
    """How a record is read (plain-format spec §4).

    Parameters
    ----------
    declared : bool or None
        The case's ``periodic`` field; None: detect.
    frequency : float
        Wingbeat frequency [Hz].
    time : ndarray, shape (N,)
        Sample times [s], increasing.
    angles : dict of str to ndarray
        Column name -> eq 2.1 angle series [rad] (unwrapped).
    loads : dict of str to ndarray
        Column name -> load series (forces, moments, power), for detection.
    origin : str, optional
        The data file, for messages.
    field : str, optional
        Where ``declared`` comes from (e.g. ``"case.json: field 'periodic'"``).

    Returns
    -------
    Periodicity
        Declared true: periodic (refused if the rows are not whole wingbeats
        or an angle jumps across the wrap). Declared false: transient.
        Absent: periodic when the steps are uniform (1e-3), the rows end one
        step (to 1 %) before a whole wingbeat, every series is as smooth
        across the wrap as inside (fourth differences, within 2x) and, with
        k >= 2 wingbeats, the first and last wingbeats agree to 2 % of each
        series' RMS; else transient, the note saying why.

    Raises
    ------
    InputError
        For a declared periodic record that is not one, naming the file, the
        field and the two values.
    """
    if declared is False:
        return Periodicity(False, "declared not periodic")
    if declared:
        return _declared(frequency, time, angles, origin, field)
    n, steps = time.size, np.diff(time)
    k, wrap, step = _whole_beats(time, frequency)
    if n < MIN_PERIODIC_ROWS or np.abs(steps - step).max() > 1e-3 * step:
        return Periodicity(False, "not declared; not detected (fewer than "
                           f"{MIN_PERIODIC_ROWS} rows or uneven steps)")
    if k < 1 or abs(wrap - step) > 0.01 * step:
        return Periodicity(False, f"not declared; not detected (the rows end {wrap / step:.4g}"
                           " steps, not one step, before a whole wingbeat)")
    for name, a in {**angles, **loads}.items():
        if _wrap_roughness(a) > 2.0:
            return Periodicity(False, f"not declared; not detected ({name} jumps across the "
                               "wrap)")
        if k >= 2 and not _cycles_repeat(time, k / frequency, k, a):
            return Periodicity(False, f"not declared; not detected ({name} differs between "
                               "the first and the last wingbeat by more than 2 % of its RMS)")
    beats = f"{k} wingbeat{'s' if k != 1 else ''}"
    return Periodicity(True, f"detected: {beats}, {n} rows, half-open, continuous across the "
                       "wrap (say \"periodic\": false to read them as a transient)",
                       period=k / frequency)


def angle_rates(time: np.ndarray, angles: list[np.ndarray], periodic: bool
                ) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """First and second time derivatives of sampled angles.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times [s]; for a periodic record closed (the last sample
        repeats the first one period later).
    angles : list of ndarray, shape (N,)
        Angle series [rad].
    periodic : bool
        Periodic quintic interpolating splines (degree
        :data:`PERIODIC_SPLINE_DEGREE`) instead of not-a-knot cubic ones.

    Returns
    -------
    rates, accelerations : tuple of ndarray, shape (N,)
        [rad/s] and [rad/s^2] at ``time``.
    """
    if periodic:
        splines = [make_interp_spline(time, a, k=PERIODIC_SPLINE_DEGREE, bc_type="periodic")
                   for a in angles]
    else:
        splines = [CubicSpline(time, a) for a in angles]
    return tuple(s(time, 1) for s in splines), tuple(s(time, 2) for s in splines)
