"""The plain case format: users' own CFD, robot or experiment data as one CSV
of eq 2.1 angles and lab-frame loads plus one JSON of scalars
(:data:`PLAIN_FORMAT_DOC`), read by :func:`load_plain` and written by
:func:`save_plain`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from mjflap.cases.case import Case, WingRecord, eq21_angles
from mjflap.cases.checks import check_plain
from mjflap.core.kinematics import (
    angular_acceleration_wing,
    angular_velocity_wing,
    rotation_wing_to_global,
    stroke_plane_rotation,
)
from mjflap.core.planforms import planform
from mjflap.core.wing import Planform, from_edges
from mjflap.errors import InputError

__all__ = ["PLAIN_FORMAT_DOC", "PLAIN_MIRROR", "load_plain", "save_plain"]

PLAIN_FORMAT_DOC = """Plain case format: a folder holding one ``<name>.csv`` and one
``<name>.json``, or a ``.csv`` / ``.json`` path whose partner has the same stem.

CSV (comma separated, one header row, SI units; ``#`` lines are comments):

* ``time_s``: strictly increasing sample times [s];
* per wing side (``right`` and/or ``left``, as listed in the JSON ``sides``):
  ``<side>_phi_rad``, ``<side>_theta_rad``, ``<side>_alpha_rad`` -- the eq 2.1
  angles of that wing relative to its stroke-plane frame, in radians (|angle|
  > 2 pi is rejected as "looks like degrees"); ``<side>_force_x_N``,
  ``<side>_force_y_N``, ``<side>_force_z_N`` -- aerodynamic force on the wing
  in the lab frame; ``<side>_moment_x_Nm`` .. ``_z_Nm`` -- aerodynamic moment
  about the wing pivot, lab frame;
* optional ``power_W``: total aerodynamic power of all wings (default: the sum
  of the per-wing ``-moment . omega``).

JSON: ``density_kg_m3``, ``wing_length_m``, ``mean_chord_m``, ``frequency_hz``,
``stroke_plane_angle_rad`` (theta_sp of eq 2.1), optional ``freestream_m_s``
(3-vector, air velocity in the lab frame, default [0, 0, 0]), optional
``vertical`` (unit 3-vector against gravity, default [0, 0, 1]), optional
``planform`` (a name known to :func:`mjflap.core.planforms.planform`, e.g.
``hawkmoth``; default: a rectangle of ``mean_chord_m`` x ``wing_length_m`` with
the feathering axis at quarter chord), ``sides`` (list of ``"right"`` /
``"left"``), optional ``name``.

Lab frame = the paper's global frame for the right wing: X lateral to the
right, Y forward, Z up; a right wing's rotation is eq 2.1's
``R_X(theta_sp) R_Z(phi) R_Y(theta) P R_z(alpha)``. The left wing is described
by its mirror image through X -> -X (``Case.mirror = diag(-1, 1, 1)``): its
angles are those of the mirrored (right) wing, while its force and moment
columns are the physical lab-frame values (stored as ``S F`` and ``-S M``).
Angle rates and accelerations come from cubic splines (not-a-knot) of the
angles; the pivot is fixed (tethered): pivot velocity = -freestream in the
wing frame, pivot acceleration 0.
"""

#: the left wing's mirror of the plain format: X -> -X of the paper's lab frame
PLAIN_MIRROR = np.diag([-1.0, 1.0, 1.0])
_SIDES = ("right", "left")
_ANGLE_COLS = ("phi", "theta", "alpha")


# --------------------------------------------------------------------------
# Reading: JSON scalars
# --------------------------------------------------------------------------


def _plain_paths(path: str | Path) -> tuple[Path, Path]:
    """(csv, json) of a plain case given as a folder or either file of the pair."""
    p = Path(path)
    if p.is_dir():
        csvs, jsons = sorted(p.glob("*.csv")), sorted(p.glob("*.json"))
        if len(csvs) != 1 or len(jsons) != 1:
            raise InputError(f"{p}: a plain-format folder needs exactly one .csv and one .json, "
                             f"found {[c.name for c in csvs]} and {[j.name for j in jsons]}")
        return csvs[0], jsons[0]
    if p.suffix.lower() in (".csv", ".json"):
        csv, js = p.with_suffix(".csv"), p.with_suffix(".json")
        for q in (csv, js):
            if not q.is_file():
                raise InputError(f"{q}: file not found (plain format needs a .csv + .json pair)")
        return csv, js
    raise InputError(f"{p}: not a plain-format case (folder, .csv or .json expected)")


def _json_number(meta: dict, key: str, path: Path, *, positive: bool = True,
                 default: float | None = None) -> float:
    if key not in meta:
        if default is not None:
            return default
        raise InputError(f"{path}: field {key!r} is missing")
    value = meta[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise InputError(f"{path}: field {key!r} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise InputError(f"{path}: field {key!r} must be > 0, got {value!r}")
    return float(value)


def _json_vector(meta: dict, key: str, path: Path, default: list[float]) -> np.ndarray:
    value = meta.get(key, default)
    try:
        v = np.asarray(value, float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: field {key!r} must be 3 numbers, got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{path}: field {key!r} must be 3 finite numbers, got {value!r}")
    return v


@dataclass(frozen=True)
class _PlainMeta:
    """The validated JSON half of a plain case (SI units, lab frame)."""

    raw: dict
    density: float
    wing_length: float
    mean_chord: float
    frequency: float
    stroke_plane_angle: float
    freestream: np.ndarray
    vertical: np.ndarray
    sides: list[str]


def _read_meta(json_path: Path) -> _PlainMeta:
    try:
        meta = json.loads(json_path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{json_path}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{json_path}: top level must be an object")
    density = _json_number(meta, "density_kg_m3", json_path)
    length = _json_number(meta, "wing_length_m", json_path)
    chord = _json_number(meta, "mean_chord_m", json_path)
    freq = _json_number(meta, "frequency_hz", json_path)
    theta_sp = _json_number(meta, "stroke_plane_angle_rad", json_path, positive=False)
    if abs(theta_sp) > 2 * np.pi:
        raise InputError(f"{json_path}: field 'stroke_plane_angle_rad' = {theta_sp!r} looks "
                         "like degrees (|angle| > 2 pi)")
    air = _json_vector(meta, "freestream_m_s", json_path, [0.0, 0.0, 0.0])
    vertical = _json_vector(meta, "vertical", json_path, [0.0, 0.0, 1.0])
    if abs(np.linalg.norm(vertical) - 1.0) > 1e-6:
        raise InputError(f"{json_path}: field 'vertical' must be a unit vector, got "
                         f"{vertical.tolist()}")
    sides = meta.get("sides")
    if (not isinstance(sides, list) or not sides or any(s not in _SIDES for s in sides)
            or len(set(sides)) != len(sides)):
        raise InputError(f"{json_path}: field 'sides' must be a non-empty list of "
                         f"'right'/'left', got {sides!r}")
    return _PlainMeta(raw=meta, density=density, wing_length=length, mean_chord=chord,
                      frequency=freq, stroke_plane_angle=theta_sp, freestream=air,
                      vertical=vertical, sides=sides)


def _plain_planform(meta: dict, path: Path, wing_length: float, mean_chord: float
                    ) -> Planform:
    name = meta.get("planform")
    if name is None:
        return from_edges(lambda r: np.full_like(r, 0.25 * mean_chord),
                          lambda r: np.full_like(r, -0.75 * mean_chord), root=0.0,
                          tip=wing_length, strips=50, name="rectangle",
                          source=f"rectangle from {path} mean_chord_m/wing_length_m")
    if not isinstance(name, str):
        raise InputError(f"{path}: field 'planform' must be a name, got {name!r}")
    try:
        return planform(name)
    except InputError as exc:
        raise InputError(f"{path}: field 'planform': {exc}") from None


# --------------------------------------------------------------------------
# Reading: CSV series
# --------------------------------------------------------------------------


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    if len(lines) < 3:
        raise InputError(f"{path}: needs a header row and at least 2 data rows")
    header = [h.strip() for h in lines[0].split(",")]
    if len(set(header)) != len(header):
        raise InputError(f"{path}: duplicate column names in header {header}")
    cols: dict[str, list[float]] = {h: [] for h in header}
    for lineno, line in enumerate(lines[1:], start=2):
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != len(header):
            raise InputError(f"{path}: row {lineno} has {len(cells)} cells, header has "
                             f"{len(header)}")
        for h, cell in zip(header, cells, strict=True):
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"{path}: column {h!r}, row {lineno}: non-numeric value "
                                 f"{cell!r}") from None
            if not np.isfinite(value):
                raise InputError(f"{path}: column {h!r}, row {lineno}: non-finite value "
                                 f"{cell!r} (NaN/inf are not dropped)")
            cols[h].append(value)
    return {h: np.asarray(v, float) for h, v in cols.items()}


def _column_reader(cols: dict[str, np.ndarray], csv_path: Path
                   ) -> Callable[[str], np.ndarray]:
    def column(name: str) -> np.ndarray:
        if name not in cols:
            raise InputError(f"{csv_path}: column {name!r} is missing")
        return cols[name]

    return column


def _read_time(column: Callable[[str], np.ndarray], csv_path: Path) -> np.ndarray:
    time = column("time_s")
    if np.any(np.diff(time) <= 0):
        i = int(np.flatnonzero(np.diff(time) <= 0)[0])
        raise InputError(f"{csv_path}: column 'time_s' is not strictly increasing "
                         f"(row {i + 3}: {time[i + 1]!r} after {time[i]!r})")
    return time


def _read_angles(column: Callable[[str], np.ndarray], csv_path: Path, side: str
                 ) -> list[np.ndarray]:
    angles = []
    for a in _ANGLE_COLS:
        name = f"{side}_{a}_rad"
        values = column(name)
        if np.abs(values).max() > 2 * np.pi:
            raise InputError(f"{csv_path}: column {name!r} has |angle| up to "
                             f"{np.abs(values).max():.4g} > 2 pi: looks like degrees, "
                             "radians expected")
        angles.append(values)
    return angles


def _plain_wing(side: str, column: Callable[[str], np.ndarray], csv_path: Path,
                time: np.ndarray, meta: _PlainMeta) -> WingRecord:
    """One wing's record: spline rates of the eq 2.1 angles, eq 2.1-2.2 frames,
    the left wing mirrored (force S F, moment -S M), tethered pivot."""
    angles = _read_angles(column, csv_path, side)
    force = np.stack([column(f"{side}_force_{x}_N") for x in "xyz"], -1)
    moment = np.stack([column(f"{side}_moment_{x}_Nm") for x in "xyz"], -1)
    splines = [CubicSpline(time, a) for a in angles]
    rates = tuple(s(time, 1) for s in splines)
    accels = tuple(s(time, 2) for s in splines)
    phi, theta, alpha = angles
    rot = rotation_wing_to_global(meta.stroke_plane_angle, phi, theta, alpha)
    omega = angular_velocity_wing((phi, theta, alpha), rates)
    omega_dot = angular_acceleration_wing((phi, theta, alpha), rates, accels)
    wind = -meta.freestream
    if side == "left":
        force, moment = force @ PLAIN_MIRROR.T, -(moment @ PLAIN_MIRROR.T)
        wind = PLAIN_MIRROR @ wind
    power = -np.einsum("ni,ni->n", moment, np.einsum("nij,nj->ni", rot, omega))
    return WingRecord(
        side=side, rotation=rot, angular_velocity=omega, angular_acceleration=omega_dot,
        feathering_rate=rates[2], feathering_acceleration=accels[2],
        pivot_velocity=np.einsum("nji,j->ni", rot, wind),
        pivot_acceleration=np.zeros((time.size, 3)), force=force, moment=moment, power=power)


def load_plain(path: str | Path) -> Case:
    """Read a plain-format case (:data:`PLAIN_FORMAT_DOC`).

    Parameters
    ----------
    path : str or Path
        A folder holding one ``.csv`` and one ``.json``, or either file of the
        pair (the partner has the same stem).

    Returns
    -------
    Case
        Wings in the eq 2.1 wing frame (left wings mirrored through X -> -X,
        ``Case.mirror = diag(-1, 1, 1)``); rates and accelerations from cubic
        splines of the angles; pivot velocity ``-freestream`` in the wing frame.

    Raises
    ------
    InputError
        Naming the file, field or column and what was found, for any missing,
        non-numeric, non-finite or implausible (degrees for radians) input.
    """
    csv_path, json_path = _plain_paths(path)
    meta = _read_meta(json_path)
    cols = _read_csv(csv_path)
    column = _column_reader(cols, csv_path)
    time = _read_time(column, csv_path)
    wings = tuple(_plain_wing(side, column, csv_path, time, meta) for side in meta.sides)
    power = cols["power_W"] if "power_W" in cols else sum(w.power for w in wings)
    name = meta.raw.get("name", csv_path.stem)
    case = Case(name=str(name), time=time, wings=wings, density=meta.density,
                wing_length=meta.wing_length, mean_chord=meta.mean_chord,
                frequency=meta.frequency, vertical=meta.vertical,
                planform=_plain_planform(meta.raw, json_path, meta.wing_length,
                                         meta.mean_chord),
                power=power, mirror=PLAIN_MIRROR.copy(),
                source=f"plain format {csv_path} + {json_path.name}")
    check_plain(case, cols, csv_path, json_path)  # contradictions (mjflap.cases.checks)
    return case


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------


def _plain_columns(case: Case, stroke_plane_angle: float
                   ) -> tuple[list[str], list[np.ndarray]]:
    """CSV header and columns of ``case``: eq 2.1 angles relative to
    ``R_X(stroke_plane_angle)``, physical lab-frame loads, total power."""
    base = stroke_plane_rotation(float(stroke_plane_angle))
    header, columns = ["time_s"], [case.time]
    for w in case.wings:
        phi, theta, alpha = eq21_angles(base.T @ w.rotation)
        force, moment = w.force, w.moment
        if w.side == "left":
            force, moment = force @ PLAIN_MIRROR.T, -(moment @ PLAIN_MIRROR.T)
        for name, values in (("phi", phi), ("theta", theta), ("alpha", alpha)):
            header.append(f"{w.side}_{name}_rad")
            columns.append(values)
        for k, x in enumerate("xyz"):
            header.append(f"{w.side}_force_{x}_N")
            columns.append(force[:, k])
        for k, x in enumerate("xyz"):
            header.append(f"{w.side}_moment_{x}_Nm")
            columns.append(moment[:, k])
    header.append("power_W")
    columns.append(case.power)
    return header, columns


def _plain_meta(case: Case, stroke_plane_angle: float, freestream: np.ndarray | None
                ) -> dict:
    """The JSON half of ``case``; freestream defaults to ``-R v_pivot`` of the
    first sample of the first wing (un-mirrored for a left wing)."""
    if freestream is None:
        w0 = case.wings[0]
        freestream = -(w0.rotation[0] @ w0.pivot_velocity[0])
        if w0.side == "left":
            freestream = PLAIN_MIRROR @ freestream
    meta = {
        "name": case.name, "density_kg_m3": case.density, "wing_length_m": case.wing_length,
        "mean_chord_m": case.mean_chord, "frequency_hz": case.frequency,
        "stroke_plane_angle_rad": float(stroke_plane_angle),
        "freestream_m_s": [float(v) for v in freestream],
        "vertical": [float(v) for v in case.vertical], "sides": [w.side for w in case.wings],
    }
    if case.planform.name != "rectangle":  # the default needs no name
        meta["planform"] = case.planform.name
    return meta


def save_plain(case: Case, path: str | Path, *, stroke_plane_angle: float = 0.0,
               freestream: np.ndarray | None = None) -> tuple[Path, Path]:
    """Write a case in the plain format (:data:`PLAIN_FORMAT_DOC`).

    Parameters
    ----------
    case : Case
        In the paper's lab frame with left wings mirrored by ``diag(-1, 1, 1)``
        (:data:`PLAIN_MIRROR`).
    path : str or Path
        ``<path>.csv`` and ``<path>.json`` are written; a folder gets
        ``case.csv`` / ``case.json`` inside.
    stroke_plane_angle : float, optional
        theta_sp of eq 2.1 [rad]; the eq 2.1 angles are extracted from each
        wing's rotation relative to ``R_X(stroke_plane_angle)``.
    freestream : ndarray, shape (3,), optional
        Air velocity, lab frame [m/s]; default ``-R v_pivot`` of the first
        sample of the first wing.

    Returns
    -------
    csv_path, json_path : Path
        The two files written.

    Raises
    ------
    InputError
        If ``case.mirror`` is not ``diag(-1, 1, 1)``.
    """
    if not np.allclose(case.mirror, PLAIN_MIRROR):
        raise InputError(f"case {case.name!r}: plain format needs mirror diag(-1, 1, 1), "
                         f"got {np.asarray(case.mirror).tolist()}")
    p = Path(path)
    if p.is_dir():
        p = p / "case"
    csv_path, json_path = p.with_suffix(".csv"), p.with_suffix(".json")
    header, columns = _plain_columns(case, stroke_plane_angle)
    table = np.column_stack(columns)
    rows = [",".join(header)] + [",".join(repr(float(v)) for v in row) for row in table]
    csv_path.write_text("\n".join(rows) + "\n")
    meta = _plain_meta(case, stroke_plane_angle, freestream)
    json_path.write_text(json.dumps(meta, indent=2) + "\n")
    return csv_path, json_path
