"""Wing planform and the shape integrals of eq 2.4.

A planform is a set of chordwise strips (blade elements) along the span. In
the wing frame of eq 2.1 (x chordwise, positive toward the leading edge; z
along the feathering axis from the pivot), strip ``i`` lies at radius
``r[i]`` [m] with width ``dr[i]`` [m] and spans x from ``x_te[i]`` (trailing
edge) to ``x_le[i]`` (leading edge) [m]; the feathering axis is x = 0.
Midpoint quadrature over the strips gives every integral of eq 2.4.

A user's own wing is a :class:`PlanformTable` (radial stations, local chord,
leading edge ahead of the feathering axis, piecewise linear between stations;
the plain case format's ``"planform"`` table) turned into strips by
:func:`from_table`; the table travels with the strips
(:attr:`Planform.table`) into coefficient files (:meth:`Planform.description`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from mjflap.errors import InputError

__all__ = [
    "HAWKMOTH_AXIS_CHORD_FRACTION",
    "HAWKMOTH_MEAN_CHORD",
    "HAWKMOTH_R1",
    "HAWKMOTH_R2",
    "HAWKMOTH_WING_LENGTH",
    "Planform",
    "PlanformTable",
    "TABLE_STRIPS",
    "beta_chord",
    "from_edges",
    "from_table",
    "hawkmoth_planform",
]

#: default number of strips a :class:`PlanformTable` is cut into (:func:`from_table`)
TABLE_STRIPS = 100


def _table_array(value: object, key: str, origin: str) -> np.ndarray:
    """A 1-D float array of finite numbers, or an InputError naming ``key``."""
    if (isinstance(value, (str, bytes, dict)) or value is None
            or (isinstance(value, list) and any(isinstance(v, bool) for v in value))):
        raise InputError(f"{origin}: field {key!r} must be a list of numbers, got {value!r}")
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{origin}: field {key!r} must be a list of numbers, "
                         f"got {value!r}") from None
    if a.ndim != 1:
        raise InputError(f"{origin}: field {key!r} must be a flat list of numbers, "
                         f"got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InputError(f"{origin}: field {key!r}[{int(bad[0])}] is not finite "
                         f"({a[bad[0]]!r})")
    return a


@dataclass(frozen=True, kw_only=True)
class PlanformTable:
    """A wing outline as a table of radial stations, eq 2.1 wing frame.

    Between stations chord and leading edge are linear in r. Validated on
    construction; the arrays are stored read-only.

    Parameters
    ----------
    r : ndarray, shape (K,)
        Radial stations along the feathering axis from the pivot [m], K >= 2,
        ``r[0] >= 0``, strictly increasing; ``r[-1]`` is the tip, the wing
        length R.
    chord : ndarray, shape (K,)
        Local chord c(r) [m], >= 0, positive somewhere.
    leading_edge : ndarray, shape (K,)
        Chordwise distance of the leading edge ahead of the feathering axis
        [m] (x of eq 2.1's wing frame, toward the leading edge; 0: leading
        edge on the axis, ``chord / 4``: axis at quarter chord).
    strips : int, optional
        Number of strips :func:`from_table` cuts the wing into (at least one
        per segment between stations), default :data:`TABLE_STRIPS`.
    origin : str, optional
        Where the table comes from, for error messages.

    Raises
    ------
    InputError
        Naming the field (``r_m``, ``chord_m``, ``leading_edge_m``,
        ``strips``) and the offending entry.
    """

    r: np.ndarray
    chord: np.ndarray
    leading_edge: np.ndarray
    strips: int = TABLE_STRIPS
    origin: str = "planform table"

    def __post_init__(self) -> None:
        o = self.origin
        arrays = {}
        for attr, key in (("r", "r_m"), ("chord", "chord_m"),
                          ("leading_edge", "leading_edge_m")):
            a = _table_array(getattr(self, attr), key, o)
            a.setflags(write=False)
            arrays[key] = a
            object.__setattr__(self, attr, a)
        r, c = arrays["r_m"], arrays["chord_m"]
        if r.size < 2:
            raise InputError(f"{o}: field 'r_m' needs at least 2 stations, got {r.size}")
        for key, a in arrays.items():
            if a.size != r.size:
                raise InputError(f"{o}: field {key!r} has {a.size} entries, 'r_m' has "
                                 f"{r.size}")
        if r[0] < 0:
            raise InputError(f"{o}: field 'r_m'[0] = {r[0]!r} < 0 (radius from the pivot)")
        step = np.flatnonzero(np.diff(r) <= 0)
        if step.size:
            i = int(step[0])
            raise InputError(f"{o}: field 'r_m' must increase strictly, got r_m[{i + 1}] = "
                             f"{r[i + 1]!r} after r_m[{i}] = {r[i]!r}")
        neg = np.flatnonzero(c < 0)
        if neg.size:
            raise InputError(f"{o}: field 'chord_m'[{int(neg[0])}] = {c[neg[0]]!r} < 0")
        if not np.any(c > 0):
            raise InputError(f"{o}: field 'chord_m' is zero everywhere (no wing area)")
        if (isinstance(self.strips, bool) or not isinstance(self.strips, (int, np.integer))
                or self.strips < 1):
            raise InputError(f"{o}: field 'strips' must be an integer >= 1, "
                             f"got {self.strips!r}")
        object.__setattr__(self, "strips", int(self.strips))

    @property
    def length(self) -> float:
        """Wing length R = ``r[-1]``, the tip station [m]."""
        return float(self.r[-1])

    @property
    def area(self) -> float:
        """Exact area of the piecewise-linear outline (trapezoids) [m^2]."""
        return float(np.sum(0.5 * (self.chord[1:] + self.chord[:-1]) * np.diff(self.r)))

    def scaled(self, span: float, chord: float) -> PlanformTable:
        """The table stretched along the span and along the chord.

        Parameters
        ----------
        span : float
            Factor on ``r`` (dimensionless).
        chord : float
            Factor on ``chord`` and ``leading_edge`` (dimensionless).

        Returns
        -------
        PlanformTable
            The stretched table, same number of strips.
        """
        return PlanformTable(r=self.r * span, chord=self.chord * chord,
                             leading_edge=self.leading_edge * chord, strips=self.strips,
                             origin=self.origin)

    def description(self) -> dict:
        """The table as the JSON object of the plain case format.

        Returns
        -------
        dict
            ``{"r_m", "chord_m", "leading_edge_m"}`` (lists [m]) and ``strips``
            when it is not :data:`TABLE_STRIPS`.
        """
        out = {"r_m": self.r.tolist(), "chord_m": self.chord.tolist(),
               "leading_edge_m": self.leading_edge.tolist()}
        if self.strips != TABLE_STRIPS:
            out["strips"] = self.strips
        return out

    @classmethod
    def from_description(cls, d: object, origin: str) -> PlanformTable:
        """A table from its JSON object (:meth:`description`).

        Parameters
        ----------
        d : dict
            ``r_m``, ``chord_m``, ``leading_edge_m`` [m], optional ``strips``
            (and ``name``, ``source``, which the caller uses).
        origin : str
            File and field, for error messages.

        Returns
        -------
        PlanformTable
            Validated.

        Raises
        ------
        InputError
            Naming the missing, unknown or bad field.
        """
        if not isinstance(d, dict):
            raise InputError(f"{origin}: must be a planform name or an object with r_m, "
                             f"chord_m, leading_edge_m, got {d!r}")
        known = {"r_m", "chord_m", "leading_edge_m", "strips", "name", "source"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError(f"{origin}: unknown field(s) {', '.join(map(repr, unknown))} "
                             f"(known: {', '.join(sorted(known))})")
        for key in ("r_m", "chord_m", "leading_edge_m"):
            if key not in d:
                raise InputError(f"{origin}: field {key!r} is missing")
        return cls(r=d["r_m"], chord=d["chord_m"], leading_edge=d["leading_edge_m"],
                   strips=d.get("strips", TABLE_STRIPS), origin=origin)


def _segment_strips(lengths: np.ndarray, strips: int) -> np.ndarray:
    """Strips per segment: proportional to its length (largest remainder), >= 1."""
    total = max(strips, lengths.size)
    share = lengths / lengths.sum() * (total - lengths.size)
    n = np.floor(share).astype(int)
    rest = total - lengths.size - int(n.sum())
    if rest > 0:
        n[np.argsort(-(share - n), kind="stable")[:rest]] += 1
    return n + 1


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
    table : PlanformTable or None, optional
        The station table the strips were cut from (:func:`from_table`), kept
        so that the wing is described the same way wherever it goes (plain
        cases, coefficient files); None for outlines given as strips.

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
    table: PlanformTable | None = None

    def __post_init__(self) -> None:
        if self.table is not None and not isinstance(self.table, PlanformTable):
            raise InputError(f"planform {self.name!r}: table must be a PlanformTable, "
                             f"got {type(self.table).__name__}")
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
            All lengths (r, dr, x_le, x_te and the table's) times ``factor``.
        """
        return self.stretched(factor, factor, name=name)

    def stretched(self, span: float, chord: float, name: str | None = None) -> Planform:
        """The planform stretched along the span and along the chord.

        Parameters
        ----------
        span : float
            Factor on r and dr (dimensionless, > 0).
        chord : float
            Factor on x_le and x_te (dimensionless, > 0).
        name : str or None, optional
            New name; default this planform's.

        Returns
        -------
        Planform
            Area times ``span * chord``, wing length times ``span``, mean
            chord times ``chord``; the table (if any) stretched alike.

        Raises
        ------
        InputError
            If a factor is not a finite positive number.
        """
        for key, f in (("span", span), ("chord", chord)):
            if not (math.isfinite(f) and f > 0):
                raise InputError(f"planform {self.name!r}: {key} factor must be > 0, "
                                 f"got {f!r}")
        table = None if self.table is None else self.table.scaled(span, chord)
        return Planform(r=self.r * span, dr=self.dr * span, x_le=self.x_le * chord,
                        x_te=self.x_te * chord, name=name or self.name, source=self.source,
                        table=table)

    def description(self) -> dict:
        """The planform block of a coefficient file (README, 'Coefficient files').

        Returns
        -------
        dict
            ``name``, ``source``, the strips (``r_m``, ``dr_m``, ``x_le_m``,
            ``x_te_m`` [m]) and, for a planform cut from a table, ``table``:
            the plain case format's ``{"r_m", "chord_m", "leading_edge_m"}``.
        """
        out = {"name": self.name, "source": self.source, "r_m": self.r.tolist(),
               "dr_m": self.dr.tolist(), "x_le_m": self.x_le.tolist(),
               "x_te_m": self.x_te.tolist()}
        if self.table is not None:
            out["table"] = self.table.description()
        return out

    @classmethod
    def from_description(cls, d: object, origin: str) -> Planform:
        """A planform from its coefficient-file block (:meth:`description`).

        The strips are authoritative; a ``table`` beside them must cut into the
        same strips (1e-12 relative), and a block with only a ``table`` is cut
        by :func:`from_table`.

        Parameters
        ----------
        d : dict
            The block.
        origin : str
            File and field (e.g. ``"set.json: field 'planform'"``), for errors.

        Returns
        -------
        Planform
            Validated, with its table when the block has one.

        Raises
        ------
        InputError
            Naming the missing or bad field, or the strips and the table
            disagreeing.
        """
        if not isinstance(d, dict):
            raise InputError(f"{origin}: must be an object, got {d!r}")
        name, source = str(d.get("name", "wing")), str(d.get("source", ""))
        table = None
        if "table" in d:
            table = PlanformTable.from_description(d["table"], f"{origin}.table")
        strip_keys = ("r_m", "dr_m", "x_le_m", "x_te_m")
        if table is not None and not any(k in d for k in strip_keys):
            return from_table(table, name=name, source=source)
        arrays = {}
        for key in strip_keys:
            if key not in d:
                raise InputError(f"{origin}: missing field {key!r}")
            arrays[key] = _table_array(d[key], key, origin)
        planform = cls(r=arrays["r_m"], dr=arrays["dr_m"], x_le=arrays["x_le_m"],
                       x_te=arrays["x_te_m"], name=name, source=source)
        if table is None:
            return planform
        cut = from_table(table, name=name, source=source)
        for key in ("r", "dr", "x_le", "x_te"):
            a, b = getattr(cut, key), getattr(planform, key)
            scale = max(float(np.abs(b).max()) if b.size else 0.0, 1e-300)
            if a.shape != b.shape or np.abs(a - b).max() > 1e-12 * scale:
                raise InputError(f"{origin}: the strips ({key}_m) and the table do not "
                                 f"describe the same wing ({b.size} strips given, the table "
                                 f"cuts into {a.size}; max difference "
                                 f"{np.abs(a - b).max() if a.shape == b.shape else 'n/a'})")
        return replace(planform, table=table)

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
            Edges linearly interpolated at the new strip centres; a planform
            cut from a table is cut again from it (:func:`from_table`).
        """
        if self.table is not None:
            return from_table(replace(self.table, strips=strips), name=self.name,
                              source=self.source)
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


def from_table(table: PlanformTable, *, name: str = "table", source: str = "") -> Planform:
    """Strips of a piecewise-linear station table (eq 2.4 by midpoint quadrature).

    Every station is a strip edge; each segment between stations gets strips
    in proportion to its length (at least one, ``table.strips`` in all), so
    chord and leading edge are linear across every strip and the midpoint rule
    integrates the area exactly (higher moments to O(strip width^2)).

    Parameters
    ----------
    table : PlanformTable
        Stations r [m], chord c(r) [m] and leading edge ahead of the
        feathering axis [m].
    name : str, optional
        Planform name.
    source : str, optional
        Provenance.

    Returns
    -------
    Planform
        ``x_le = leading_edge(r)``, ``x_te = leading_edge(r) - chord(r)`` at
        the strip centres, wing frame of eq 2.1 [m]; :attr:`Planform.table` is
        ``table``.
    """
    counts = _segment_strips(np.diff(table.r), table.strips)
    edges = np.concatenate([np.linspace(a, b, n + 1)[:-1] for a, b, n in
                            zip(table.r[:-1], table.r[1:], counts, strict=True)]
                           + [table.r[-1:]])
    r = 0.5 * (edges[1:] + edges[:-1])
    le = np.interp(r, table.r, table.leading_edge)
    chord = np.interp(r, table.r, table.chord)
    return Planform(r=r, dr=np.diff(edges), x_le=le, x_te=le - chord, name=name,
                    source=source, table=table)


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
