"""High-fidelity cases (CFD, robot or experiment) that CIQSM coefficients are
fitted to (eq 2.9-2.10) and judged against (eq 2.15).

A :class:`Case` holds time series for one or more wings, already mapped onto
the eq 2.1 wing frame (x chordwise toward the leading edge, y normal, z span
from the pivot). Left wings are stored as their mirror image (a right wing in
the lab frame reflected by ``Case.mirror``), so every wing is evaluated by the
same right-wing code. Readers of the file formats live beside this module
(:mod:`mjflap.cases.plain`, :mod:`mjflap.cases.wabbit`) and
:func:`mjflap.cases.loading.load_case` picks one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from mjflap.core.wing import Planform
from mjflap.errors import InputError

__all__ = ["SERIES", "Case", "WingRecord", "eq21_angles"]

#: the per-sample arrays of a :class:`WingRecord`, in field order
SERIES = ("rotation", "angular_velocity", "angular_acceleration", "feathering_rate",
          "feathering_acceleration", "pivot_velocity", "pivot_acceleration", "force",
          "moment", "power")


@dataclass(frozen=True, kw_only=True)
class WingRecord:
    """One wing's motion and loads over N samples, SI units.

    Parameters
    ----------
    side : str
        ``"right"`` or ``"left"``.
    rotation : ndarray, shape (N, 3, 3)
        Wing frame -> lab frame (eq 2.1 ``T_w-g``; for a left wing: of its
        mirror image, in the mirrored lab frame), a proper rotation.
    angular_velocity : ndarray, shape (N, 3)
        Wing angular velocity, wing frame [rad/s] (eq 2.2).
    angular_acceleration : ndarray, shape (N, 3)
        Its time derivative, wing frame [rad/s^2].
    feathering_rate : ndarray, shape (N,)
        d alpha / dt of eq 2.1 [rad/s].
    feathering_acceleration : ndarray, shape (N,)
        d^2 alpha / dt^2 of eq 2.1 [rad/s^2].
    pivot_velocity : ndarray, shape (N, 3)
        Pivot velocity relative to the air, wing frame [m/s] (zero when
        tethered in still air).
    pivot_acceleration : ndarray, shape (N, 3)
        Pivot acceleration, wing frame [m/s^2].
    force : ndarray, shape (N, 3)
        Aerodynamic force on the wing, lab frame (mirrored for a left wing) [N].
    moment : ndarray, shape (N, 3)
        Aerodynamic moment about the pivot, same frame [N m].
    power : ndarray, shape (N,)
        Aerodynamic power of this wing, ``-moment . omega`` (eq 2.14) [W].
    """

    side: str
    rotation: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray
    feathering_rate: np.ndarray
    feathering_acceleration: np.ndarray
    pivot_velocity: np.ndarray
    pivot_acceleration: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    power: np.ndarray

    def take(self, index: np.ndarray) -> WingRecord:
        """The record at some samples.

        Parameters
        ----------
        index : ndarray
            Sample indices (or a boolean mask) into the N samples.

        Returns
        -------
        WingRecord
            The same wing with every series of :data:`SERIES` indexed.
        """
        return replace(self, **{k: getattr(self, k)[index] for k in SERIES})


@dataclass(frozen=True, kw_only=True)
class Case:
    """A high-fidelity case: sample times and one record per wing.

    Parameters
    ----------
    name : str
        Case name (built-in name, folder name or the plain format's ``name``).
    time : ndarray, shape (N,)
        Sample times [s], strictly increasing.
    wings : tuple of WingRecord
        One record per wing, left wings mirrored.
    density : float
        Air (fluid) density [kg/m^3].
    wing_length : float
        Wing length R [m].
    mean_chord : float
        Mean chord c_m [m].
    frequency : float
        Wingbeat frequency [Hz]; one wingbeat lasts ``1 / frequency``.
    vertical : ndarray, shape (3,)
        Unit vector opposite to gravity, lab frame.
    planform : Planform
        The wing's strips (eq 2.4).
    power : ndarray, shape (N,)
        Total aerodynamic power of all wings as logged by the source [W].
    mirror : ndarray, shape (3, 3)
        Reflection that maps a left wing's stored (mirrored) frame back to the
        lab frame.
    source : str
        Provenance.
    periodic : bool, optional
        True when the samples are whole wingbeats of a periodic motion, stored
        closed: the last sample, at ``time[0] + k / frequency``, repeats the
        first (the plain loader appends it to a half-open record, §4 of
        ``mjflap/data/format/plain-format.md``). A periodic case has no
        impulsive start, so fitting skips no cycles of it.
    periodic_note : str, optional
        How :attr:`periodic` was decided (declared, detected, or why not), for
        reports.
    """

    name: str
    time: np.ndarray
    wings: tuple[WingRecord, ...]
    density: float
    wing_length: float
    mean_chord: float
    frequency: float
    vertical: np.ndarray
    planform: Planform
    power: np.ndarray
    mirror: np.ndarray = field(default_factory=lambda: np.diag([1.0, -1.0, 1.0]))
    source: str = ""
    periodic: bool = False
    periodic_note: str = ""

    @property
    def cycles(self) -> float:
        """Number of wingbeats covered (whole for a periodic case)."""
        return float((self.time[-1] - self.time[0]) * self.frequency)

    @property
    def samples(self) -> int:
        """Number of distinct samples (a periodic case's closing sample not counted)."""
        return len(self.time) - (1 if self.periodic else 0)

    def in_lab_frame(self, rotation: np.ndarray) -> Case:
        """The same case described in a rotated lab frame.

        Parameters
        ----------
        rotation : ndarray, shape (3, 3)
            Proper rotation Q from the current lab frame to the new one.

        Returns
        -------
        Case
            Wing rotations ``Q R``, forces ``Q F`` and moments ``Q M`` (lab
            frame), ``vertical`` ``Q v`` and ``mirror`` ``Q S Q^T``; the
            wing-frame series (angular velocity, pivot velocity, ...) and so
            every eq 2.15 number are unchanged.

        Raises
        ------
        InputError
            If ``rotation`` is not a proper rotation (to 1e-12).
        """
        q = np.asarray(rotation, float)
        if q.shape != (3, 3) or np.abs(q.T @ q - np.eye(3)).max() > 1e-12 \
                or np.linalg.det(q) < 0:
            raise InputError(f"case {self.name!r}: in_lab_frame needs a proper rotation, "
                             f"got {q.tolist()}")
        wings = tuple(replace(w, rotation=q @ w.rotation, force=w.force @ q.T,
                              moment=w.moment @ q.T) for w in self.wings)
        return replace(self, wings=wings, vertical=q @ self.vertical,
                       mirror=q @ self.mirror @ q.T)

    def vertical_force(self) -> np.ndarray:
        """Total aerodynamic force along :attr:`vertical`.

        Returns
        -------
        ndarray, shape (N,)
            Sum over the wings of ``force . vertical`` [N].
        """
        return sum(w.force @ self.vertical for w in self.wings)

    def take(self, index: np.ndarray) -> Case:
        """The case at some samples.

        Parameters
        ----------
        index : ndarray
            Sample indices (or a boolean mask) into the N samples.

        Returns
        -------
        Case
            Time, total power and every wing's series indexed.
        """
        return replace(self, time=self.time[index], power=self.power[index],
                       wings=tuple(w.take(index) for w in self.wings))

    def cycles_between(self, first: int, last: int | None = None) -> Case:
        """The samples of some wingbeats.

        Parameters
        ----------
        first : int
            First wingbeat kept (1-based).
        last : int or None, optional
            Last wingbeat kept (inclusive); None: to the end.

        Returns
        -------
        Case
            The samples with ``first - 1 <= (t - t0) f < last`` (``<= last``
            for a periodic case, which stays closed).

        Raises
        ------
        InputError
            If no sample lies in those wingbeats.
        """
        tau = (self.time - self.time[0]) * self.frequency
        stop = np.inf if last is None else last
        end = (tau <= stop + 1e-9) if self.periodic else (tau < stop - 1e-9)
        keep = (tau >= first - 1 - 1e-9) & end
        if not np.any(keep):
            raise InputError(f"case {self.name!r}: no samples in cycles {first}..{last} "
                             f"(it covers {self.cycles:.3g} cycles)")
        return self.take(np.flatnonzero(keep))

    def read_only(self) -> Case:
        """Mark every array of the case read-only, in place.

        Returns
        -------
        Case
            This case (for chaining); shared cached cases cannot be edited.
        """
        for w in self.wings:
            for key in SERIES:
                getattr(w, key).setflags(write=False)
        for a in (self.time, self.power, self.vertical, self.mirror):
            a.setflags(write=False)
        return self


def eq21_angles(local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The eq 2.1 angles of a sampled wing rotation.

    Parameters
    ----------
    local : ndarray, shape (N, 3, 3)
        ``R_Z(phi) R_Y(theta) P R_z(alpha)``, the right factor of eq 2.1: a
        wing's rotation relative to its stroke-plane base frame
        (``base.T @ WingRecord.rotation``).

    Returns
    -------
    phi, theta, alpha : ndarray, shape (N,)
        Stroke, deviation and feathering angles [rad], phi and alpha unwrapped
        along the samples, theta in [-pi/2, pi/2].
    """
    theta = np.arcsin(np.clip(-local[:, 2, 2], -1.0, 1.0))
    phi = np.unwrap(np.arctan2(local[:, 1, 2], local[:, 0, 2]))
    alpha = np.unwrap(np.arctan2(local[:, 2, 0], local[:, 2, 1]))
    return phi, theta, alpha
