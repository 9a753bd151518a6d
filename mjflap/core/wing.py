"""Wing planform and the shape integrals of eq 2.4.

A planform is a set of chordwise strips (blade elements) along the span. In
the wing frame of eq 2.1 (x chordwise, positive toward the leading edge; z
along the feathering axis from the pivot), strip ``i`` lies at radius
``r[i]`` [m] with width ``dr[i]`` [m] and spans x from ``x_te[i]`` (trailing
edge) to ``x_le[i]`` (leading edge) [m]; the feathering axis is x = 0.
Midpoint quadrature over the strips gives every integral of eq 2.4.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mjflap.errors import InputError

__all__ = [
    "HAWKMOTH_AXIS_CHORD_FRACTION",
    "HAWKMOTH_MEAN_CHORD",
    "HAWKMOTH_R1",
    "HAWKMOTH_R2",
    "HAWKMOTH_WING_LENGTH",
    "Planform",
    "beta_chord",
    "from_edges",
    "hawkmoth_planform",
]


@dataclass(frozen=True, kw_only=True)
class Planform:
    """Strip (blade-element) description of a flat wing, eq 2.1 wing frame.

    Validated on construction; the arrays are stored read-only.

    Parameters
    ----------
    r : ndarray, shape (S,)
        Strip centre radius along the feathering axis from the pivot [m], >= 0.
    dr : ndarray, shape (S,)
        Strip width [m], > 0.
    x_le : ndarray, shape (S,)
        Leading-edge chordwise position, x toward the leading edge [m].
    x_te : ndarray, shape (S,)
        Trailing-edge chordwise position [m], <= ``x_le``; the feathering axis
        is x = 0.
    name : str, optional
        Planform name (e.g. ``"hawkmoth"``).
    source : str, optional
        Where the outline comes from.

    Raises
    ------
    InputError
        If the arrays differ in shape, are not finite, or a strip has
        ``dr <= 0``, ``r < 0`` or ``x_le < x_te``.
    """

    r: np.ndarray
    dr: np.ndarray
    x_le: np.ndarray
    x_te: np.ndarray
    name: str = "wing"
    source: str = ""

    def __post_init__(self) -> None:
        arrays = {k: np.asarray(getattr(self, k), float) for k in ("r", "dr", "x_le", "x_te")}
        shapes = {a.shape for a in arrays.values()}
        if len(shapes) != 1 or arrays["r"].ndim != 1 or arrays["r"].size == 0:
            raise InputError(f"planform {self.name!r}: r, dr, x_le, x_te must be equal-length "
                             f"1-D arrays, got shapes {[a.shape for a in arrays.values()]}")
        for key, a in arrays.items():
            if not np.all(np.isfinite(a)):
                raise InputError(f"planform {self.name!r}: field {key!r} has non-finite values")
            a.setflags(write=False)
            object.__setattr__(self, key, a)
        if np.any(arrays["dr"] <= 0) or np.any(arrays["r"] < 0):
            raise InputError(f"planform {self.name!r}: strips need r >= 0 and dr > 0")
        if np.any(arrays["x_le"] < arrays["x_te"]):
            raise InputError(f"planform {self.name!r}: x_le < x_te at some strip "
                             "(leading edge behind trailing edge)")

    # ---- geometry ------------------------------------------------------
    @property
    def chord(self) -> np.ndarray:
        """Local chord c(r) [m]."""
        return self.x_le - self.x_te

    @property
    def x_mid(self) -> np.ndarray:
        """Mid-chord offset from the feathering axis [m] (negative: behind it)."""
        return 0.5 * (self.x_le + self.x_te)

    @property
    def length(self) -> float:
        """Wing length R [m]: outer edge of the last strip."""
        return float(self.r[-1] + 0.5 * self.dr[-1])

    @property
    def area(self) -> float:
        """Planform area of one wing [m^2]."""
        return float(np.sum(self.chord * self.dr))

    @property
    def mean_chord(self) -> float:
        """Mean chord c_m = area / R [m]."""
        return self.area / self.length

    def integral(self, r_power: int, c_power: int) -> float:
        """A shape integral of eq 2.4 by midpoint quadrature over the strips.

        Parameters
        ----------
        r_power : int
            Power p of the radius.
        c_power : int
            Power q of the local chord.

        Returns
        -------
        float
            ``int_0^R r^p c(r)^q dr`` [m^(p+q+1)].
        """
        return float(np.sum(self.r**r_power * self.chord**c_power * self.dr))

    def scaled(self, factor: float, name: str | None = None) -> Planform:
        """A geometrically similar planform.

        Parameters
        ----------
        factor : float
            Length scale factor (dimensionless).
        name : str or None, optional
            New name; default this planform's.

        Returns
        -------
        Planform
            All lengths (r, dr, x_le, x_te) times ``factor``.
        """
        return Planform(r=self.r * factor, dr=self.dr * factor, x_le=self.x_le * factor,
                        x_te=self.x_te * factor, name=name or self.name, source=self.source)

    def resampled(self, strips: int) -> Planform:
        """The same outline on another number of equal strips.

        Parameters
        ----------
        strips : int
            Number of equal-width strips from the first strip's inner edge to
            the tip.

        Returns
        -------
        Planform
            Edges linearly interpolated at the new strip centres.
        """
        edges = np.linspace(self.r[0] - 0.5 * self.dr[0], self.length, strips + 1)
        r_fine = self.r
        le = np.interp(0.5 * (edges[1:] + edges[:-1]), r_fine, self.x_le)
        te = np.interp(0.5 * (edges[1:] + edges[:-1]), r_fine, self.x_te)
        return Planform(r=0.5 * (edges[1:] + edges[:-1]), dr=np.diff(edges), x_le=le, x_te=te,
                        name=self.name, source=self.source)


def from_edges(
    leading_edge: Callable[[np.ndarray], np.ndarray],
    trailing_edge: Callable[[np.ndarray], np.ndarray],
    *,
    root: float,
    tip: float,
    strips: int = 100,
    name: str = "wing",
    source: str = "",
) -> Planform:
    """A planform from its edge functions, on equal strips.

    Parameters
    ----------
    leading_edge : callable
        ``x_le(r)`` [m] of an array of radii [m] (wing frame, x toward the
        leading edge).
    trailing_edge : callable
        ``x_te(r)`` [m].
    root : float
        Inner edge of the first strip [m], >= 0.
    tip : float
        Outer edge of the last strip, the wing length R [m], > ``root``.
    strips : int, optional
        Number of equal strips.
    name : str, optional
        Planform name.
    source : str, optional
        Provenance.

    Returns
    -------
    Planform
        Strips with the edges evaluated at their centres.

    Raises
    ------
    InputError
        If not ``0 <= root < tip``.
    """
    if not (0 <= root < tip):
        raise InputError(f"planform {name!r}: need 0 <= root < tip, got {root!r}, {tip!r}")
    edges = np.linspace(root, tip, strips + 1)
    r = 0.5 * (edges[1:] + edges[:-1])
    return Planform(r=r, dr=np.diff(edges), x_le=leading_edge(r), x_te=trailing_edge(r),
                    name=name, source=source)


# --------------------------------------------------------------------------
# Hawkmoth wing: documented approximation
# --------------------------------------------------------------------------

#: Wing length and mean chord of the CFD hawkmoth (Nakata et al. 2015, Table 1) [m].
HAWKMOTH_WING_LENGTH = 48.3e-3
HAWKMOTH_MEAN_CHORD = 18.3e-3
#: Non-dimensional radii of the first and second moments of wing area of Manduca
#: sexta, r1 = 0.44, r2 = 0.51 (Willmott & Ellington 1997a, morphology; used with
#: Ellington's 1984 beta-distribution chord model).
HAWKMOTH_R1, HAWKMOTH_R2 = 0.44, 0.51
#: Feathering axis at 25 % chord from the leading edge: the paper (§3.3) finds the
#: centre of pressure crossing the axis near AoA = 40 deg, where Dickson et al.
#: (2008) put it at 0.05 + 0.82 * 40/180 = 0.23 chord from the leading edge.
HAWKMOTH_AXIS_CHORD_FRACTION = 0.25


def beta_chord(r_hat: np.ndarray, r1: float, r2: float) -> np.ndarray:
    """Ellington's (1984) beta-distribution chord shape.

    Parameters
    ----------
    r_hat : ndarray
        Radius over wing length, in (0, 1).
    r1 : float
        Non-dimensional radius of the first moment of wing area.
    r2 : float
        Non-dimensional radius of the second moment of wing area.

    Returns
    -------
    ndarray
        ``c(r) / c_m``, same shape as ``r_hat`` (dimensionless).
    """
    k = r1 * (1 - r1) / (r2**2 - r1**2) - 1.0
    p, q = r1 * k, (1 - r1) * k
    beta = math.gamma(p) * math.gamma(q) / math.gamma(p + q)
    return r_hat ** (p - 1) * (1 - r_hat) ** (q - 1) / beta


def hawkmoth_planform(strips: int = 100) -> Planform:
    """The Manduca sexta (hawkmoth) wing, a documented approximation.

    R = 48.3 mm, mean chord 18.3 mm (Nakata et al. 2015, Table 1),
    beta-distributed chord with r1 = 0.44, r2 = 0.51 (Willmott & Ellington
    1997a; Ellington 1984), feathering axis at quarter chord; see the constants
    of this module and models/README.md.

    Parameters
    ----------
    strips : int, optional
        Number of equal strips.

    Returns
    -------
    Planform
        SI units [m]; the mean chord is exact after quadrature.
    """
    length, cm = HAWKMOTH_WING_LENGTH, HAWKMOTH_MEAN_CHORD
    edges = np.linspace(0.0, 1.0, strips + 1)
    r_hat = 0.5 * (edges[1:] + edges[:-1])
    c = cm * beta_chord(r_hat, HAWKMOTH_R1, HAWKMOTH_R2)
    c *= cm / (np.sum(c) / strips)  # exact mean chord after quadrature
    h = HAWKMOTH_AXIS_CHORD_FRACTION
    return Planform(r=r_hat * length, dr=np.diff(edges) * length, x_le=h * c,
                    x_te=-(1 - h) * c, name="hawkmoth",
                    source="Nakata et al. 2015 Table 1; Willmott & Ellington 1997a; "
                    "Ellington 1984 beta model")
