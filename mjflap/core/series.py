"""Periodic angle series of the wingbeat phase: the waveforms of eq 2.1 kinematics.

A wing angle (phi, theta or alpha of eq 2.1, Nakata, Liu & Bomphrey 2015) is a
periodic function of the phase tau = f t (period 1): a Fourier series (the
eq 4.1 form, :class:`FourierSeries`) or a periodic cubic spline through
samples (:class:`PeriodicSpline`). Both follow :class:`AngleSeries`: the angle
and its first two phase derivatives. Angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING, Protocol

import numpy as np

from mjflap.errors import InputError

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline

__all__ = ["AngleSeries", "FourierSeries", "PeriodicSpline", "check_radians", "uniform_phase"]

class AngleSeries(Protocol):
    """A periodic angle of the wingbeat phase ``tau = f t`` (period 1).

    The protocol :class:`FourierSeries` and :class:`PeriodicSpline` follow
    (structural typing: nothing to construct).

    Parameters
    ----------
    *args, **kwargs
        Not used (a protocol is not instantiated).
    """

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Angle and its derivatives with respect to the phase.

        Parameters
        ----------
        tau : ndarray, shape (N,)
            Wingbeat phase f t (period 1).

        Returns
        -------
        tuple of ndarray, each shape (N,)
            Angle [rad], d angle / d tau and d^2 angle / d tau^2 [rad].
        """
        ...

    def max_abs(self) -> float:
        """An upper bound of |angle|, for plausibility checks.

        Returns
        -------
        float
            max |angle| over the period, or a bound of it [rad].
        """
        ...


@dataclass(frozen=True, kw_only=True)
class FourierSeries:
    """angle(tau) = a0 + sum_i a_i cos(2 pi i tau) + b_i sin(2 pi i tau)  (eq 4.1 form).

    Parameters
    ----------
    a0 : float
        Mean angle [rad].
    a, b : tuple of float
        Cosine and sine coefficients of harmonics 1, 2, ... [rad]; any number,
        the same for both.
    name : str
        Label used in error messages.
    """

    a0: float
    a: tuple[float, ...] = ()
    b: tuple[float, ...] = ()
    name: str = "angle"

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", tuple(float(x) for x in self.a))
        object.__setattr__(self, "b", tuple(float(x) for x in self.b))
        if len(self.a) != len(self.b):
            raise InputError(
                f"FourierSeries {self.name!r}: a and b need the same number of harmonics, "
                f"got {len(self.a)} and {len(self.b)}"
            )
        values = (self.a0, *self.a, *self.b)
        if not all(math.isfinite(v) for v in values):
            raise InputError(f"FourierSeries {self.name!r}: non-finite coefficient in {values!r}")
        check_radians(self.max_abs(), self.name)

    def max_abs(self) -> float:
        """Bound of |angle|: the sum of the coefficients' magnitudes.

        Returns
        -------
        float
            |a0| + sum |a_i| + sum |b_i| [rad].
        """
        return abs(self.a0) + sum(abs(x) for x in self.a) + sum(abs(x) for x in self.b)

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The series and its phase derivatives at ``tau``.

        Parameters
        ----------
        tau : ndarray, shape (N,)
            Wingbeat phase f t.

        Returns
        -------
        tuple of ndarray, each shape (N,)
            Angle [rad], d/dtau and d^2/dtau^2 [rad].
        """
        tau = np.asarray(tau, float)
        value = np.full_like(tau, self.a0)
        d1 = np.zeros_like(tau)
        d2 = np.zeros_like(tau)
        if not self.a:
            return value, d1, d2
        z = np.exp(2j * math.pi * tau)  # harmonics by powers of z: one exp for all
        zk = np.ones_like(z)
        for i, (ai, bi) in enumerate(zip(self.a, self.b, strict=True), start=1):
            zk = zk * z
            c, s = zk.real, zk.imag
            w = 2.0 * math.pi * i
            value += ai * c + bi * s
            d1 += w * (bi * c - ai * s)
            d2 -= w * w * (ai * c + bi * s)
        return value, d1, d2

    def evaluate_uniform(self, n: int, cycles: int = 1
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`evaluate` on the uniform grid tau = k / n, k < n cycles.

        One product of a cached basis [1, cos, sin] with the (value, d1, d2)
        coefficient matrix.

        Parameters
        ----------
        n : int
            Samples per period.
        cycles : int
            Periods covered.

        Returns
        -------
        tuple of ndarray, each shape (n * cycles,)
            Angle [rad], d/dtau and d^2/dtau^2 [rad].
        """
        out = _fourier_basis(n, cycles, len(self.a)) @ self._derivative_matrix
        return out[:, 0], out[:, 1], out[:, 2]

    @cached_property
    def _derivative_matrix(self) -> np.ndarray:
        """(1 + 2H, 3): columns map [1, cos_i, sin_i] to value, d/dtau, d2/dtau2."""
        w = 2.0 * math.pi * np.arange(1, len(self.a) + 1)
        a, b = np.array(self.a), np.array(self.b)
        return np.stack([np.concatenate([[self.a0], a, b]),
                         np.concatenate([[0.0], w * b, -w * a]),
                         np.concatenate([[0.0], -w * w * a, -w * w * b])], 1)

    @classmethod
    def fit(cls, tau: np.ndarray, values: np.ndarray, harmonics: int, name: str = "angle"):
        """Least-squares Fourier series through samples of one period.

        Parameters
        ----------
        tau : ndarray, shape (N,)
            Phases of the samples, in [0, 1).
        values : ndarray, shape (N,)
            Angles [rad].
        harmonics : int
            Harmonics of the fitted series.
        name : str
            Label of the series.

        Returns
        -------
        FourierSeries
            The least-squares fit.
        """
        tau = np.asarray(tau, float)
        cols = [np.ones_like(tau)]
        for i in range(1, harmonics + 1):
            cols += [np.cos(2 * np.pi * i * tau), np.sin(2 * np.pi * i * tau)]
        coef, *_ = np.linalg.lstsq(np.stack(cols, 1), np.asarray(values, float), rcond=None)
        return cls(a0=coef[0], a=tuple(coef[1::2]), b=tuple(coef[2::2]), name=name)


@dataclass(frozen=True, kw_only=True)
class PeriodicSpline:
    """A periodic cubic spline through samples of one wingbeat.

    Parameters
    ----------
    tau : tuple of float
        Phases in [0, 1), strictly increasing (at least 4); the first value is
        repeated at tau = 1.
    values : tuple of float
        Angles at ``tau`` [rad].
    name : str
        Label used in error messages.
    """

    tau: tuple[float, ...]
    values: tuple[float, ...]
    name: str = "angle"
    _spline: CubicSpline = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        tau = np.asarray(self.tau, float)
        val = np.asarray(self.values, float)
        if tau.ndim != 1 or tau.shape != val.shape or tau.size < 4:
            raise InputError(
                f"PeriodicSpline {self.name!r}: need >= 4 matching samples, "
                f"got tau {tau.shape} and values {val.shape}"
            )
        if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(val))):
            raise InputError(f"PeriodicSpline {self.name!r}: non-finite sample")
        if np.any(np.diff(tau) <= 0) or tau[0] < 0 or tau[-1] >= 1:
            raise InputError(
                f"PeriodicSpline {self.name!r}: tau must increase strictly within [0, 1)"
            )
        check_radians(float(np.max(np.abs(val))), self.name)
        from scipy.interpolate import CubicSpline  # ~0.4 s of import: only splines need it

        spline = CubicSpline(
            np.append(tau, tau[0] + 1.0), np.append(val, val[0]), bc_type="periodic"
        )
        object.__setattr__(self, "_spline", spline)

    def max_abs(self) -> float:
        """Largest |sample|.

        Returns
        -------
        float
            max |values| [rad] (the spline may overshoot it slightly).
        """
        return float(np.max(np.abs(self.values)))

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The spline and its phase derivatives at ``tau`` (wrapped to one period).

        Parameters
        ----------
        tau : ndarray, shape (N,)
            Wingbeat phase f t.

        Returns
        -------
        tuple of ndarray, each shape (N,)
            Angle [rad], d/dtau and d^2/dtau^2 [rad].
        """
        tau = np.asarray(tau, float)
        x = self.tau[0] + np.mod(tau - self.tau[0], 1.0)
        return self._spline(x), self._spline(x, 1), self._spline(x, 2)


def uniform_phase(n: int, cycles: int) -> np.ndarray:
    """The uniform phase grid tau = k / n, k < n cycles (endpoint excluded).

    Parameters
    ----------
    n : int
        Samples per period.
    cycles : int
        Periods covered.

    Returns
    -------
    ndarray, shape (n * cycles,)
        The phases.
    """
    return np.arange(n * cycles) / n


@lru_cache(maxsize=32)
def _fourier_basis(n: int, cycles: int, harmonics: int) -> np.ndarray:
    """[1, cos(2 pi i tau), sin(2 pi i tau)], i = 1..harmonics, on the uniform
    grid, (N, 1 + 2 harmonics), read-only."""
    arg = 2.0 * math.pi * np.outer(uniform_phase(n, cycles), np.arange(1, harmonics + 1))
    basis = np.concatenate([np.ones((arg.shape[0], 1)), np.cos(arg), np.sin(arg)], 1)
    basis.setflags(write=False)
    return basis


def check_radians(max_abs: float, name: str) -> None:
    """Refuse an angle series whose magnitude can only mean degrees.

    Parameters
    ----------
    max_abs : float
        Largest |angle| of the series [rad].
    name : str
        Label for the error message.

    Raises
    ------
    InputError
        If ``max_abs`` exceeds 2 pi.
    """
    if max_abs > 2.0 * math.pi:
        raise InputError(
            f"angle {name!r} reaches {max_abs:.4g}, which looks like degrees; "
            "mjflap expects radians (convert with numpy.deg2rad)"
        )
