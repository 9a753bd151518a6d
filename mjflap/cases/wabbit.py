"""Importer for WABBIT (and FLUSI) tethered insect runs -> :class:`~mjflap.cases.Case`.

WABBIT conventions, read from the WABBIT insect module sources
(``LIB/EQUATION/insects/module_insects.f90``: ``body_rotation_matrix``,
``wing_right_rotation_matrix``, ``wing_left_rotation_matrix``,
``wing_angular_velocities``, ``wing_angular_accel``, ``aero_power``;
``body_motion.f90``, ``stroke_plane.f90``; the elementary matrices ``Rx``,
``Ry``, ``Rz`` of the FLUSI/WABBIT insect code) and verified against the
logged data in ``tests/test_wabbit.py``:

* ``Rx``, ``Ry``, ``Rz`` are *passive* (coordinate-transform) matrices,
  ``Rx(a) = [[1, 0, 0], [0, c, s], [0, -s, c]]`` (likewise ``Ry``, ``Rz``):
  ``x_b = M_body x_g`` maps lab (global) to body coordinates and
  ``x_w = M_wing x_b`` body to wing coordinates.
* Body: ``M_body = Rx(psi) Ry(beta) Rz(gamma)`` with psi = roll, beta = pitch,
  gamma = yaw (``yawpitchroll_0`` in PARAMS.ini is yaw, pitch, roll in degrees).
* Stroke plane: left ``M_stroke = Ry(eta)``, right ``M_stroke = Rx(pi) Ry(eta)``
  (``eta0`` in degrees in PARAMS.ini).
* Wings: left ``M_wing = Ry(alpha) Rz(theta) Rx(phi) M_stroke``; right
  ``M_wing = Ry(-alpha) Rz(theta) Rx(-phi) M_stroke``.
* WABBIT wing frame: **y_w is the span axis** (pivot to tip; alpha rotates
  about it), x_w is chordwise and points to the leading edge, z_w = x_w × y_w
  is the normal. (Not "x_w along the span": the wing outline is drawn in the
  x_w-y_w plane around (x0w, y0w) = (-0.1, 0.5), and the logged data show the
  span-axis velocity has a positive x_w component 97 % of the time in both
  half strokes.) Hence our eq 2.1 wing frame is
  ``(x, y, z) = (x_w, -z_w, y_w)``, i.e. ``v_wabbit = C v_ours`` with
  :data:`OURS_TO_WABBIT_WING` ``C``. The same C holds for both wings (WABBIT's
  right-wing frame is a proper rotation of the left one through ``Rx(pi)``).
* ``rot_rel_*_w`` in ``kinematics.t`` are the wing angular velocities
  relative to the body in WABBIT wing coordinates; ``rot_dt_*_w`` the wing-frame
  components of their lab-frame time derivative (one-sided difference, dt =
  1e-8). For a tethered body both are the absolute quantities.
* Aerodynamic power per wing is ``-M . omega_lab`` (WABBIT ``aero_power``),
  with M the aerodynamic moment about the hinge in the lab frame; the sum over
  wings is logged in column 2 of ``aero_power.t``.
* Gravity and ``Case.vertical`` (:func:`vertical_from_params`). WABBIT's
  free-flight solver integrates dv/dt = F/m + (gravity_x, gravity_y, gravity)
  (``[Insects]`` fields; PARAMS comment "negative: falling in negative
  z-direction"), so the gravity vector is g = (gravity_x, gravity_y, gravity).
  Tethered runs (the only kind imported) never apply g, and the bundled ones
  carry ``gravity=1.0``, the old WABBIT default, whose literal reading
  ("falling in +z") contradicts the runs themselves: their lab z axis points
  dorsally (the body's z_b is dorsal, roll 0) and the wings' mean F_z > 0
  (lift). Rule used here: the gravity vector gives the vertical AXIS; it must
  lie along the lab z axis (a tilted g raises :class:`InputError` naming the
  ``[Insects] gravity_x/gravity_y`` fields, a non-numeric field likewise);
  the vertical (against gravity) is +z, the axis of lift of a tethered run,
  whatever the sign of ``gravity`` (inert there). A zero or absent gravity
  also gives +z. ``Case.source`` says which case applied.

Our stroke-plane base frame (eq 2.1 ``R_base`` = body attitude x stroke
plane) for the right wing is ``B = M_body^T M_stroke^T P`` (columns: X =
WABBIT stroke y_s, the span at zero angles; Y = z_s; Z = x_s, the stroke-plane
normal WABBIT's phi rotates about), so ``R = B R_Z(phi) R_Y(theta) P
R_z(alpha)`` and our phi equals WABBIT's phi; our theta and alpha are
extracted from the matrix (alpha differs from WABBIT's by a quarter turn since
WABBIT's alpha = 0 puts the chord along the stroke-plane normal).

Left wings are stored as their mirror image (``Case.mirror`` = S, the
reflection through the body's sagittal plane, diag(1, -1, 1) for these runs):
rotation ``S R_left D`` with D = diag(1, -1, 1) (keeps it proper), angular
velocity/acceleration ``-D omega_left``, force ``S F``, moment ``-S M``
(pseudovector). The mirrored left wing's base frame is the right wing's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from mjflap.cases.case import Case, WingRecord, eq21_angles
from mjflap.cases.checks import (
    check_logged_power,
    check_outliers,
    check_period,
    check_same_stamps,
)
from mjflap.core.kinematics import PERMUTATION
from mjflap.core.planforms import planform_for_wabbit
from mjflap.core.wing import Planform, from_edges
from mjflap.errors import InputError

__all__ = [
    "BUILTIN_CASES",
    "DATA_DIR",
    "KINEMATICS_COLUMNS",
    "NORMAL_FLIP",
    "OURS_TO_WABBIT_WING",
    "Ini",
    "base_frame",
    "body_matrix",
    "builtin_case",
    "eq21_rates",
    "is_wabbit_folder",
    "load_wabbit",
    "read_ini",
    "remove_restart_overlaps",
    "rx",
    "ry",
    "rz",
    "stroke_matrix",
    "vertical_from_params",
    "wabbit_angular_velocity",
    "wing_matrix",
]

#: our wing (x, y, z) -> WABBIT wing (x_w, y_w, z_w) components: v_w = C v_ours.
OURS_TO_WABBIT_WING = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
#: flips our wing normal: a mirrored left wing's frame is S R D.
NORMAL_FLIP = np.diag([1.0, -1.0, 1.0])

DATA_DIR = Path(__file__).resolve().parents[1] / "data" / "wabbit"
BUILTIN_CASES: tuple[str, ...] = (
    "bumblebee_forward",
    "musca_phi129.76_phim10.34_dTau0.00",
    "musca_phi120.00_phim20.00_dTau0.05",
)

#: kinematics.t columns (26), in the order WABBIT writes them.
KINEMATICS_COLUMNS: tuple[str, ...] = (
    "time", "xc_body_g_x", "xc_body_g_y", "xc_body_g_z", "psi", "beta", "gamma", "eta",
    "alpha_l", "phi_l", "theta_l", "alpha_r", "phi_r", "theta_r",
    "rot_rel_l_w_x", "rot_rel_l_w_y", "rot_rel_l_w_z",
    "rot_rel_r_w_x", "rot_rel_r_w_y", "rot_rel_r_w_z",
    "rot_dt_l_w_x", "rot_dt_l_w_y", "rot_dt_l_w_z",
    "rot_dt_r_w_x", "rot_dt_r_w_y", "rot_dt_r_w_z",
)
FORCE_COLUMNS = ("time", "Fx", "Fy", "Fz")
MOMENT_COLUMNS = ("time", "Mx", "My", "Mz")
POWER_COLUMNS = ("time", "aero_power")
_COL = {name: i for i, name in enumerate(KINEMATICS_COLUMNS)}


# --------------------------------------------------------------------------
# WABBIT's rotation matrices (passive), vectorised over time
# --------------------------------------------------------------------------


def _passive(axis: int, angle) -> np.ndarray:
    a = np.atleast_1d(np.asarray(angle, float))
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[..., axis, axis] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = s
    m[..., j, i] = -s
    return m


def rx(angle) -> np.ndarray:
    """WABBIT ``Rx`` (passive), shape (N, 3, 3)."""
    return _passive(0, angle)


def ry(angle) -> np.ndarray:
    """WABBIT ``Ry`` (passive): [[c, 0, -s], [0, 1, 0], [s, 0, c]]."""
    return _passive(1, angle)


def rz(angle) -> np.ndarray:
    """WABBIT ``Rz`` (passive)."""
    return _passive(2, angle)


def body_matrix(psi, beta, gamma) -> np.ndarray:
    """WABBIT ``M_body`` (lab -> body coordinates) = Rx(psi) Ry(beta) Rz(gamma)."""
    return rx(psi) @ ry(beta) @ rz(gamma)


def stroke_matrix(eta, side: str) -> np.ndarray:
    """WABBIT ``M_stroke`` (body -> stroke coordinates) of the ``side`` wing."""
    m = ry(eta)
    return rx(np.pi) @ m if side == "right" else m


def wing_matrix(alpha, phi, theta, eta, side: str) -> np.ndarray:
    """WABBIT ``M_wing`` (body -> wing coordinates) of the ``side`` wing."""
    if side == "right":
        return ry(-np.asarray(alpha)) @ rz(theta) @ rx(-np.asarray(phi)) @ stroke_matrix(eta, side)
    return ry(alpha) @ rz(theta) @ rx(phi) @ stroke_matrix(eta, side)


def wabbit_angular_velocity(angles, rates, eta, side: str) -> np.ndarray:
    """WABBIT's ``rot_rel_wing_w`` from (alpha, phi, theta) and their rates,
    as in ``wing_angular_velocities`` (WABBIT wing coordinates), shape (N, 3)."""
    alpha, phi, theta = (np.atleast_1d(np.asarray(a, float)) for a in angles)
    da, dp, dt = (np.atleast_1d(np.asarray(a, float)) for a in rates)
    sgn = -1.0 if side == "right" else 1.0
    m1, m2 = ry(sgn * alpha), rz(theta)
    zero = np.zeros_like(da)
    w_alpha = np.stack([zero, sgn * da, zero], -1)
    w_theta = np.stack([zero, zero, dt], -1)
    w_phi = np.stack([sgn * dp, zero, zero], -1)
    t = np.swapaxes
    inner = w_theta + np.einsum("nij,nj->ni", t(m1, -1, -2), w_alpha)
    inner = w_phi + np.einsum("nij,nj->ni", t(m2, -1, -2), inner)
    # M_wing M_stroke^T M3^T (...) = M1 M2 (...)
    return np.einsum("nij,nj->ni", m1 @ m2, inner)


def base_frame(psi, beta, gamma, eta) -> np.ndarray:
    """Our eq 2.1 stroke-plane base frame of the right wing (stroke-plane axes ->
    lab), (N, 3, 3): columns X = span direction at zero angles, Y = Z x X, Z =
    stroke-plane normal about which WABBIT's phi turns."""
    return np.swapaxes(body_matrix(psi, beta, gamma), -1, -2) @ np.swapaxes(
        stroke_matrix(eta, "right"), -1, -2) @ PERMUTATION


def eq21_rates(angles, omega, omega_dot):
    """Exact eq 2.1 angle rates and accelerations from the wing-frame angular
    velocity and acceleration (inverse of eq 2.2; needs cos(theta) != 0).

    Returns ((dphi, dtheta, dalpha), (ddphi, ddtheta, ddalpha)).
    """
    _, theta, alpha = angles
    st, ct = np.sin(theta), np.cos(theta)
    sa, ca = np.sin(alpha), np.cos(alpha)
    wx, wy, wz = omega.T
    ax, ay, az = omega_dot.T
    dphi = (wx * sa + wy * ca) / ct
    dtheta = wx * ca - wy * sa
    dalpha = wz + dphi * st
    ddphi = (ax * sa + ay * ca + dalpha * dtheta + dphi * st * dtheta) / ct
    ddtheta = ax * ca - ay * sa - dalpha * dphi * ct
    ddalpha = az + ddphi * st + dphi * dtheta * ct
    return (dphi, dtheta, dalpha), (ddphi, ddtheta, ddalpha)


# --------------------------------------------------------------------------
# File reading
# --------------------------------------------------------------------------


def _parse_table(path: Path, columns: tuple[str, ...]) -> np.ndarray:
    """Numeric whitespace table with at least len(columns) columns; '%' lines
    are comments. Every error names the file and the column."""
    if not path.is_file():
        raise InputError(f"{path}: file not found (a WABBIT run folder needs it)")
    try:
        data = np.loadtxt(path, comments="%", ndmin=2)
    except ValueError:
        data = None
    if data is None:  # locate the bad cell for the message
        rows = []
        width = None
        for lineno, line in enumerate(path.read_text().splitlines(), start=1):
            if not line.strip() or line.lstrip().startswith("%"):
                continue
            cells = line.split()
            if width is None:
                width = len(cells)
            if len(cells) != width:
                raise InputError(f"{path}: line {lineno} has {len(cells)} columns, "
                                 f"expected {width} like the first data line")
            row = []
            for j, cell in enumerate(cells):
                try:
                    row.append(float(cell))
                except ValueError:
                    col = columns[j] if j < len(columns) else f"column {j + 1}"
                    raise InputError(f"{path}: line {lineno}, column {col!r}: "
                                     f"non-numeric value {cell!r}") from None
            rows.append(row)
        data = np.array(rows, float).reshape(len(rows), -1)
    if data.shape[0] < 2:
        raise InputError(f"{path}: needs at least 2 data rows, found {data.shape[0]}")
    if data.shape[1] < len(columns):
        missing = columns[data.shape[1]:]
        raise InputError(f"{path}: has {data.shape[1]} columns, missing column(s) "
                         f"{', '.join(map(repr, missing))}")
    bad = ~np.isfinite(data)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        col = columns[j] if j < len(columns) else f"column {j + 1}"
        raise InputError(f"{path}: column {col!r} has a non-finite value "
                         f"({float(data[i, j])!r}) at data row {i + 1} (NaN/inf are not "
                         "dropped)")
    return data


def _check_kinematics_header(path: Path) -> None:
    with path.open() as fh:
        for line in fh:
            if line.strip():
                first = line
                break
        else:
            raise InputError(f"{path}: empty file")
    if not first.lstrip().startswith("%"):
        raise InputError(f"{path}: first line must be the '%' header naming the columns")
    tokens = first.lstrip("% \t").split()
    for name in ("time", *KINEMATICS_COLUMNS[14:]):
        if name not in tokens:
            raise InputError(f"{path}: header line lacks column {name!r} "
                             f"(expected the WABBIT kinematics.t layout {KINEMATICS_COLUMNS})")
    order = [tokens.index(n) for n in KINEMATICS_COLUMNS[14:]]
    if order != sorted(order):
        raise InputError(f"{path}: header columns rot_rel_*/rot_dt_* are out of order")


def remove_restart_overlaps(time: np.ndarray, path: Path | str = "<time>") -> np.ndarray:
    """Indices that keep the LAST occurrence of each logged time.

    A restarted run logs again from an earlier checkpoint: time jumps back to
    a stamp it already logged (to 1e-3 of the time step) and continues. Every
    earlier row at or after that stamp is dropped. Any other backward step is
    an :class:`InputError`. The result is strictly increasing in time.
    """
    time = np.asarray(time, float)
    steps = np.diff(time)
    forward = steps[steps > 0]
    tol = 1e-3 * (np.median(forward) if forward.size else 1.0)
    for i in np.flatnonzero(steps <= 0) + 1:
        earlier = time[:i]
        if not np.any(np.abs(earlier - time[i]) <= tol):
            raise InputError(
                f"{path}: column 'time' goes back from {float(time[i - 1])!r} to "
                f"{float(time[i])!r} at data row {i + 1}, and {float(time[i])!r} is not a time "
                "logged before (not a restart overlap)")
    keep = np.zeros(time.size, bool)
    current = np.inf
    for i in range(time.size - 1, -1, -1):
        if time[i] < current - tol:
            keep[i] = True
            current = time[i]
    return np.flatnonzero(keep)


class Ini(dict):
    """Sections -> {lower-case key: raw value text} of a WABBIT ini file."""

    def get(self, section: str, key: str, fallback: str | None = None) -> str:  # type: ignore[override]
        value = super().get(section, {}).get(key.lower())
        if value is None:
            if fallback is None:
                raise KeyError((section, key))
            return fallback
        return value

    def has_section(self, section: str) -> bool:
        return section in self


def _drop_unset_final_rows(kin: np.ndarray, sides: list[str], path: Path) -> np.ndarray:
    """Drop trailing kinematics rows in which every flapping wing's alpha, phi,
    theta and angular velocity are exactly 0: WABBIT writes such an
    uninitialised state at its final save (the housefly runs end with t = 2
    rows of zeros, whose forces and power are spurious too). Such a row
    anywhere else is an error."""
    cols = []
    for side in sides:
        s = side[0]
        cols += [_COL[f"{a}_{s}"] for a in ("alpha", "phi", "theta")]
        cols += [_COL[f"rot_rel_{s}_w_{x}"] for x in "xyz"]
    unset = np.all(kin[:, cols] == 0.0, axis=1)
    if not unset.any():
        return kin
    first = int(np.flatnonzero(unset)[0])
    if not unset[first:].all():
        raise InputError(f"{path}: data row {first + 1} (time {kin[first, 0]!r}): columns "
                         f"alpha/phi/theta/rot_rel of the {'/'.join(sides)} wing(s) are all "
                         "exactly 0 in the middle of the run (unset wing state)")
    return kin[:first]


def read_ini(path: Path) -> Ini:
    """WABBIT ini (PARAMS.ini, wing shape, kinematics): ``[Section]`` headers and
    ``key=value;`` lines; everything after ';' and lines starting with ';', '#'
    or '%' are comments. Later duplicates override earlier ones."""
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    ini = Ini()
    section = ""
    for raw in path.read_text(errors="replace").splitlines():
        line = raw.strip()
        if not line or line[0] in ";#%":
            continue
        if line.startswith("[") and "]" in line:
            section = line[1:line.index("]")].strip()
            ini.setdefault(section, {})
            continue
        if "=" not in line:
            continue
        key, value = line.split("=", 1)
        ini.setdefault(section, {})[key.strip().lower()] = value.split(";", 1)[0].strip()
    return ini


def _ini_vector(ini, path: Path, section: str, key: str, n: int) -> np.ndarray:
    try:
        text = ini.get(section, key)
    except KeyError:
        raise InputError(f"{path}: field [{section}] {key} is missing") from None
    try:
        values = np.array([float(v) for v in text.replace(",", " ").split()], float)
    except ValueError:
        raise InputError(f"{path}: field [{section}] {key} is not numeric: {text!r}") from None
    if values.size != n or not np.all(np.isfinite(values)):
        raise InputError(f"{path}: field [{section}] {key} needs {n} finite number(s), "
                         f"got {text!r}")
    return values


def _ini_flag(ini, path: Path, section: str, key: str, default: str) -> bool:
    value = ini.get(section, key, fallback=default).strip().lower()
    if value not in ("yes", "no"):
        raise InputError(f"{path}: field [{section}] {key} must be yes or no, got {value!r}")
    return value == "yes"


# --------------------------------------------------------------------------
# Planform
# --------------------------------------------------------------------------


def _fourier_outline_area(path: Path) -> float | None:
    """Area of a WABBIT Fourier wing outline R(theta) = a0/2 + sum ai cos + bi sin."""
    try:
        ini = read_ini(path)
        a0 = float(ini.get("Wing", "a0_wings"))
        ai = [float(v) for v in ini.get("Wing", "ai_wings").strip("(/) ").split()]
        bi = [float(v) for v in ini.get("Wing", "bi_wings").strip("(/) ").split()]
    except (InputError, KeyError, ValueError):
        return None
    harmonics = float(np.sum(np.square(ai)) + np.sum(np.square(bi)))
    return math.pi * (a0 / 2) ** 2 + 0.5 * math.pi * harmonics


def _run_planform(folder: Path, ini: Ini) -> tuple[Planform, str]:
    """The run's planform and how it was found: the named outline of a bundled
    case (:func:`mjflap.core.planforms.planform_for_wabbit`), else a
    placeholder rectangle of the Fourier outline's area."""
    try:
        p = planform_for_wabbit(folder.name)
    except InputError:
        p = None  # not a folder name the planform module knows
    if p is not None:
        return p, (f"planform {p.name!r} from mjflap.core.planforms.planform_for_wabbit"
                   f"({folder.name!r})")
    shape = ini.get("Insects", "WingShape", fallback="").strip()
    area = None
    if shape.startswith("from_file::"):
        area = _fourier_outline_area(folder / shape.removeprefix("from_file::"))
    chord = area if area is not None else 0.25  # R = 1
    how = (f"Fourier outline area {area:.4f}" if area is not None
           else "chord 0.25 R (outline not read)")
    p = from_edges(lambda r: np.full_like(r, 0.25 * chord),
                   lambda r: np.full_like(r, -0.75 * chord),
                   root=0.0, tip=1.0, strips=50, name="placeholder_rectangle",
                   source=f"PLACEHOLDER rectangle ({how}); no mjflap.core.planforms outline "
                   "for this folder")
    return p, f"PLACEHOLDER rectangular planform ({how})"


# --------------------------------------------------------------------------
# The importer
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class _RunParams:
    """What PARAMS.ini of a tethered run fixes: stroke-plane angle eta0 [rad],
    body yaw/pitch/roll [rad], mean flow u_mean_set, the flapping wings."""

    ini: Ini
    path: Path
    eta0: float
    yaw_pitch_roll: np.ndarray
    u_mean: np.ndarray
    sides: list[str]


def _read_params(folder: Path) -> _RunParams:
    params = folder / "PARAMS.ini"
    ini = read_ini(params)
    if not ini.has_section("Insects"):
        raise InputError(f"{params}: section [Insects] is missing")
    motion = ini.get("Insects", "BodyMotion", fallback="tethered").strip()
    if motion != "tethered":
        raise InputError(f"{params}: field [Insects] BodyMotion is {motion!r}; only tethered runs "
                         "are supported")
    eta0 = math.radians(_ini_vector(ini, params, "Insects", "eta0", 1)[0])
    ypr0 = np.radians(_ini_vector(ini, params, "Insects", "yawpitchroll_0", 3))
    u_mean = _ini_vector(ini, params, "ACM-new", "u_mean_set", 3)
    sides = [s for s, key in (("right", "RightWing"), ("left", "LeftWing"))
             if _ini_flag(ini, params, "Insects", key, "no")]
    if not sides:
        raise InputError(f"{params}: fields [Insects] RightWing/LeftWing: no wing is 'yes'")
    return _RunParams(ini=ini, path=params, eta0=eta0, yaw_pitch_roll=ypr0, u_mean=u_mean,
                      sides=sides)


#: a run's logged tables by key ("kin", "power", "F<side>", "M<side>"): (file, rows)
_Tables = dict[str, tuple[Path, np.ndarray]]


def _read_tables(folder: Path, sides: list[str]) -> _Tables:
    """The run's .t files, restart overlaps removed (last occurrence of each
    time kept), the unset final kinematics rows dropped, and aligned on their
    common time stamps (identically printed by the solver)."""
    kin_path = folder / "kinematics.t"
    _check_kinematics_header(kin_path)
    tables = {"kin": (kin_path, _parse_table(kin_path, KINEMATICS_COLUMNS))}
    tables["power"] = (folder / "aero_power.t",
                       _parse_table(folder / "aero_power.t", POWER_COLUMNS))
    for side in sides:
        fp, mp = folder / f"forces_{side}wing.t", folder / f"moments_{side}wing.t"
        tables[f"F{side}"] = (fp, _parse_table(fp, FORCE_COLUMNS))
        tables[f"M{side}"] = (mp, _parse_table(mp, MOMENT_COLUMNS))
    for key, (path, data) in tables.items():
        tables[key] = (path, data[remove_restart_overlaps(data[:, 0], path)])
    kin_time = tables["kin"][1][:, 0]
    tol = 1e-3 * float(np.median(np.diff(kin_time)))  # remove_restart_overlaps' "same stamp"
    for key, (path, data) in tables.items():
        if key != "kin":
            check_same_stamps(kin_time, str(kin_path), data[:, 0], str(path), tol)
    tables["kin"] = (kin_path, _drop_unset_final_rows(tables["kin"][1], sides, kin_path))

    common = tables["kin"][1][:, 0]
    for _, data in tables.values():
        common = np.intersect1d(common, data[:, 0])
    shortest = min(d.shape[0] for _, d in tables.values())
    if common.size < max(2, shortest // 2):
        raise InputError(f"{folder}: the .t files share only {common.size} time stamps "
                         f"(shortest file has {shortest}); they do not belong together")
    for key, (path, data) in tables.items():
        tables[key] = (path, data[np.searchsorted(data[:, 0], common)])
    _check_table_outliers(tables, sides)
    return tables


def _check_table_outliers(tables: _Tables, sides: list[str]) -> None:
    """Isolated outliers (:func:`mjflap.cases.checks.check_outliers`) in the
    columns a case uses: the flapping wings' angles, rot_rel and rot_dt, their
    forces and moments, the total power (aligned rows)."""
    letters = {s[0] for s in sides}
    time = tables["kin"][1][:, 0]
    layout = [("kin", KINEMATICS_COLUMNS), ("power", POWER_COLUMNS)]
    layout += [(f"{kind}{s}", cols) for s in sides
               for kind, cols in (("F", FORCE_COLUMNS), ("M", MOMENT_COLUMNS))]
    for key, columns in layout:
        path, data = tables[key]
        for j, name in enumerate(columns):
            parts = name.split("_")
            if key == "kin" and (j < 8 or parts[2 if parts[0] == "rot" else 1] not in letters):
                continue  # time, the body at rest (checked apart), a wing that is not flapping
            if j > 0:
                check_outliers(data[:, j], where=str(path), column=name, time=time)


def _body_angles(kin: np.ndarray, kin_path: Path, run: _RunParams
                 ) -> tuple[float, float, float, float]:
    """(psi, beta, gamma, eta) of a body at rest, checked against PARAMS.ini."""
    body = kin[:, _COL["xc_body_g_x"]:_COL["eta"] + 1]
    if np.ptp(body, axis=0).max() > 1e-9:
        j = int(np.argmax(np.ptp(body, axis=0)))
        raise InputError(f"{kin_path}: column {KINEMATICS_COLUMNS[1 + j]!r} varies in time; "
                         "only a tethered body at rest is supported")
    psi, beta, gamma, eta = body[0, 3:]
    ypr0 = run.yaw_pitch_roll
    for label, logged, param in (("psi", psi, ypr0[2]), ("beta", beta, ypr0[1]),
                                 ("gamma", gamma, ypr0[0]), ("eta", eta, run.eta0)):
        if abs(math.remainder(logged - param, 2 * math.pi)) > 1e-6:
            raise InputError(f"{kin_path}: column {label!r} = {logged!r} rad disagrees with "
                             f"{run.path} ({param!r} rad from yawpitchroll_0/eta0)")
    return psi, beta, gamma, eta


def _sagittal_mirror(m_body: np.ndarray) -> np.ndarray:
    """The reflection through the body's sagittal plane, in lab coordinates.

    The print-rounding of the logged angles (gamma = 3.14159265) is snapped to
    the exact reflection when it is within 1e-6 of a signed permutation-like
    matrix.
    """
    mirror = m_body.T @ np.diag([1.0, -1.0, 1.0]) @ m_body
    snapped = np.round(mirror)
    if np.abs(mirror - snapped).max() < 1e-6:
        mirror = snapped
    return mirror


@dataclass(frozen=True)
class _RunFrames:
    """Body attitude M_body (lab -> body), stroke-plane angle eta [rad], our eq
    2.1 base frame of the right wing, the sagittal mirror S, the air velocity
    relative to the tethered body (-u_mean, lab frame)."""

    m_body: np.ndarray
    eta: float
    base: np.ndarray
    mirror: np.ndarray
    air: np.ndarray


def _wing_record(side: str, tables: _Tables, frames: _RunFrames) -> WingRecord:
    """One wing in our eq 2.1 frame (module docstring): ``R = M_body^T
    M_wing^T C``, ``omega = C^T w``; a left wing mirrored to ``S R D``,
    ``-D omega``, ``S F``, ``-S M``; feathering rates by the inverse of eq 2.2."""
    kin = tables["kin"][1]
    s = "r" if side == "right" else "l"
    c = OURS_TO_WABBIT_WING
    alpha, phi, theta = (kin[:, _COL[f"{a}_{s}"]] for a in ("alpha", "phi", "theta"))
    m_wing = wing_matrix(alpha, phi, theta, frames.eta, side)
    rot = frames.m_body.T @ np.swapaxes(m_wing, -1, -2) @ c  # our wing -> lab
    omega = kin[:, _COL[f"rot_rel_{s}_w_x"]:_COL[f"rot_rel_{s}_w_z"] + 1] @ c  # C^T w
    omega_dot = kin[:, _COL[f"rot_dt_{s}_w_x"]:_COL[f"rot_dt_{s}_w_z"] + 1] @ c
    force = tables[f"F{side}"][1][:, 1:4]
    moment = tables[f"M{side}"][1][:, 1:4]
    omega_lab = np.einsum("nij,nj->ni", rot, omega)
    power = -np.einsum("ni,ni->n", moment, omega_lab)
    air = frames.air
    if side == "left":
        d, mirror = NORMAL_FLIP, frames.mirror
        rot = mirror @ rot @ d
        omega, omega_dot = -omega @ d, -omega_dot @ d
        force, moment = force @ mirror.T, -(moment @ mirror.T)
        air = mirror @ air
    angles = eq21_angles(frames.base.T @ rot)
    rates, accels = eq21_rates(angles, omega, omega_dot)
    return WingRecord(
        side=side, rotation=rot, angular_velocity=omega, angular_acceleration=omega_dot,
        feathering_rate=rates[2], feathering_acceleration=accels[2],
        pivot_velocity=np.einsum("nji,j->ni", rot, air),
        pivot_acceleration=np.zeros((kin.shape[0], 3)), force=force, moment=moment, power=power)


def load_wabbit(folder: str | Path, *, name: str | None = None,
                planform: Planform | None = None) -> Case:
    """Read a tethered WABBIT run folder into a :class:`~mjflap.cases.case.Case`.

    Restart overlaps are removed (last occurrence of each time kept) and the
    files are aligned on their common time stamps. See the module docstring
    for the frame mapping onto the eq 2.1 wing frame.

    Parameters
    ----------
    folder : str or Path
        Holds ``kinematics.t``, ``forces_<side>wing.t``,
        ``moments_<side>wing.t``, ``aero_power.t`` and ``PARAMS.ini``.
    name : str or None, optional
        Case name; default the folder name.
    planform : Planform or None, optional
        The wing's strips [R]; default the bundled outline of a known case
        folder, else a placeholder rectangle (said in ``Case.source``).

    Returns
    -------
    Case
        WABBIT units: density 1, R = 1, f = 1; left wings mirrored through the
        body's sagittal plane.

    Raises
    ------
    InputError
        Naming the file, column or field, for missing, non-numeric,
        non-finite or inconsistent input, a moving body or a tilted gravity;
        and for inputs that contradict themselves (:mod:`mjflap.cases.checks`):
        files covering different time spans or samples, an isolated outlier,
        a wing motion that does not repeat after one time unit (WABBIT time
        is in wingbeats), an ``aero_power`` that the moments contradict.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder (expected a WABBIT run folder)")
    run = _read_params(folder)
    tables = _read_tables(folder, run.sides)
    kin_path, kin = tables["kin"]
    psi, beta, gamma, eta = _body_angles(kin, kin_path, run)
    m_body = body_matrix(psi, beta, gamma)[0]
    frames = _RunFrames(m_body=m_body, eta=eta, base=base_frame(psi, beta, gamma, eta)[0],
                        mirror=_sagittal_mirror(m_body), air=-run.u_mean)
    wings = tuple(_wing_record(side, tables, frames) for side in run.sides)
    for w in wings:  # WABBIT time is in wingbeats: the motion must repeat after 1
        s = w.side[0]
        check_period(kin[:, 0], w.rotation.reshape(len(kin), 9), 1.0,
                     declared=f"{kin_path}: WABBIT's time unit (one wingbeat), i.e. frequency",
                     data=f"{kin_path}: columns 'alpha_{s}', 'phi_{s}', 'theta_{s}'",
                     time_source=f"{kin_path}: column 'time'")
    _check_logged_power(tables, wings, run.sides)
    vertical, why = vertical_from_params(run.ini, run.path)
    if planform is None:
        planform, how = _run_planform(folder, run.ini)
    else:
        how = f"planform {planform.name!r} given by the caller"
    return Case(
        name=name or folder.name, time=kin[:, 0], wings=wings, density=1.0, wing_length=1.0,
        mean_chord=planform.area / 1.0, frequency=1.0, vertical=vertical,
        planform=planform, power=tables["power"][1][:, 1], mirror=frames.mirror,
        source=f"WABBIT run {folder} (GPL-3.0, adaptive-cfd/QSM-insects); {how}; {why}")


def _check_logged_power(tables: _Tables, wings: tuple[WingRecord, ...], sides: list[str]
                        ) -> None:
    """aero_power.t against sum(-M . omega) (WABBIT ``aero_power``)."""
    path, data = tables["power"]
    moments = ", ".join(tables[f"M{s}"][0].name for s in sides)
    check_logged_power(data[:, 0], data[:, 1], sum(w.power for w in wings),
                       logged=f"{path}: column 'aero_power'",
                       source=f"{moments} and {tables['kin'][0].name} rot_rel")


def vertical_from_params(ini: Ini, params: Path) -> tuple[np.ndarray, str]:
    """The vertical of a tethered run from its gravity fields.

    Parameters
    ----------
    ini : Ini
        The run's PARAMS.ini (:func:`read_ini`).
    params : Path
        Its path, for messages.

    Returns
    -------
    vertical : ndarray, shape (3,)
        Unit vector against gravity, lab frame: always +z (rule: module
        docstring).
    explanation : str
        Which case of the rule applied (goes into ``Case.source``).

    Raises
    ------
    InputError
        If ``[Insects] gravity_x``, ``gravity_y`` or ``gravity`` is not a
        finite number, or the gravity vector is off the lab z axis.
    """
    g = np.zeros(3)
    for i, key in enumerate(("gravity_x", "gravity_y", "gravity")):
        text = ini.get("Insects", key, fallback="0")
        try:
            g[i] = float(text)
        except ValueError:
            raise InputError(f"{params}: field [Insects] {key} is not numeric: {text!r}"
                             ) from None
        if not math.isfinite(g[i]):
            raise InputError(f"{params}: field [Insects] {key} is not finite: {text!r}")
    if g[2] == 0.0 and not np.any(g[:2]):
        return np.array([0.0, 0.0, 1.0]), ("vertical +z (lab z, the lift axis of a tethered "
                                            "run; [Insects] gravity is zero or absent)")
    if np.any(np.abs(g[:2]) > 1e-12 * np.linalg.norm(g)):
        raise InputError(f"{params}: fields [Insects] gravity_x/gravity_y/gravity give a "
                         f"gravity vector {g.tolist()} off the lab z axis; mjflap takes the "
                         "vertical along lab z (set gravity_x = gravity_y = 0)")
    sign = "agrees" if g[2] < 0 else "would say +z is down, but tethered runs never apply it"
    return np.array([0.0, 0.0, 1.0]), (f"vertical +z (lab z, the lift axis of a tethered "
                                        f"run; [Insects] gravity={g[2]:g}: WABBIT's sign "
                                        f"{sign})")


@cache
def builtin_case(name: str) -> Case:
    """One of the bundled WABBIT cases.

    Parameters
    ----------
    name : str
        One of :data:`BUILTIN_CASES`.

    Returns
    -------
    Case
        Read from ``mjflap/data/wabbit/<name>`` (cached; arrays read-only).

    Raises
    ------
    InputError
        If ``name`` is not a built-in case.
    """
    if name not in BUILTIN_CASES:
        raise InputError(f"unknown built-in case {name!r}; built-in cases: "
                         f"{', '.join(BUILTIN_CASES)}")
    return load_wabbit(DATA_DIR / name, name=name).read_only()


def is_wabbit_folder(path: str | Path) -> bool:
    """Whether a path is a WABBIT run folder.

    Parameters
    ----------
    path : str or Path
        Candidate folder.

    Returns
    -------
    bool
        True if ``path`` is a folder with ``kinematics.t`` and ``PARAMS.ini``.
    """
    p = Path(path)
    return p.is_dir() and (p / "kinematics.t").is_file() and (p / "PARAMS.ini").is_file()
