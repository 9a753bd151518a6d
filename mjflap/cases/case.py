"""High-fidelity cases (CFD, robot or experiment) that CIQSM coefficients are
fitted to and judged against.

A :class:`Case` holds time series for one or more wings, already mapped onto
the eq 2.1 wing frame (x chordwise toward the leading edge, y normal, z span
from the pivot). Left wings are stored as their mirror image (a right wing in
the lab frame reflected by ``Case.mirror``), so every wing is evaluated by the
same right-wing code; :meth:`WingRecord.unmirror_force` maps results back.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from mjflap.core.wing import Planform
from mjflap.errors import InputError


@dataclass(frozen=True, kw_only=True)
class WingRecord:
    """One wing's motion and loads, N samples, SI units.

    rotation: (N, 3, 3) wing frame -> lab frame (for a left wing: of its mirror
        image, in the mirrored lab frame), a proper rotation.
    angular_velocity, angular_acceleration: (N, 3) in the wing frame [rad/s, rad/s^2].
    feathering_rate, feathering_acceleration: (N,) d alpha/dt, d2 alpha/dt2 of eq 2.1.
    pivot_velocity, pivot_acceleration: (N, 3) pivot velocity relative to the air
        and pivot acceleration, wing frame [m/s, m/s^2] (zero when tethered in
        still air).
    force: (N, 3) aerodynamic force on the wing, lab frame (mirrored for left) [N].
    moment: (N, 3) aerodynamic moment about the pivot, same frame [N m].
    power: (N,) aerodynamic power of this wing, -moment . omega [W].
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
        """The record at sample indices ``index``."""
        return replace(self, **{k: getattr(self, k)[index] for k in _SERIES})


_SERIES = ("rotation", "angular_velocity", "angular_acceleration", "feathering_rate",
           "feathering_acceleration", "pivot_velocity", "pivot_acceleration", "force",
           "moment", "power")


@dataclass(frozen=True, kw_only=True)
class Case:
    """A high-fidelity case: time (N,) [s] and one record per wing.

    density [kg/m^3], wing_length [m], mean_chord [m], frequency [Hz] (one
    wingbeat = 1/frequency); vertical: (3,) unit vector opposite to gravity in
    the lab frame; mirror: (3, 3) reflection that maps a left wing's stored
    (mirrored) frame back to the lab frame; power: (N,) total aerodynamic power
    of all wings as logged by the source [W]; planform: the wing's strips.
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

    @property
    def cycles(self) -> float:
        """Number of wingbeats covered."""
        return float((self.time[-1] - self.time[0]) * self.frequency)

    def vertical_force(self) -> np.ndarray:
        """Total aerodynamic force along ``vertical`` (N,) [N]."""
        return sum(w.force @ self.vertical for w in self.wings)

    def take(self, index: np.ndarray) -> Case:
        return replace(self, time=self.time[index], power=self.power[index],
                       wings=tuple(w.take(index) for w in self.wings))

    def cycles_between(self, first: int, last: int | None = None) -> Case:
        """Samples of wingbeats ``first`` .. ``last`` (1-based, inclusive; None: to the end)."""
        tau = (self.time - self.time[0]) * self.frequency
        stop = np.inf if last is None else last
        keep = (tau >= first - 1 - 1e-9) & (tau < stop - 1e-9)
        if not np.any(keep):
            raise InputError(f"case {self.name!r}: no samples in cycles {first}..{last} "
                             f"(it covers {self.cycles:.3g} cycles)")
        return self.take(np.flatnonzero(keep))


# --------------------------------------------------------------------------
# Plain format (users' own CFD / robot / experiment data)
# --------------------------------------------------------------------------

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

PLAIN_MIRROR = np.diag([-1.0, 1.0, 1.0])
_SIDES = ("right", "left")
_ANGLE_COLS = ("phi", "theta", "alpha")


def _plain_paths(path) -> tuple:
    from pathlib import Path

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


def _json_number(meta: dict, key: str, path, *, positive: bool = True,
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


def _json_vector(meta: dict, key: str, path, default) -> np.ndarray:
    value = meta.get(key, default)
    try:
        v = np.asarray(value, float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: field {key!r} must be 3 numbers, got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{path}: field {key!r} must be 3 finite numbers, got {value!r}")
    return v


def _read_csv(path) -> dict[str, np.ndarray]:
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


def _plain_planform(meta: dict, path, wing_length: float, mean_chord: float) -> Planform:
    name = meta.get("planform")
    if name is None:
        from mjflap.core.wing import from_edges

        return from_edges(lambda r: np.full_like(r, 0.25 * mean_chord),
                          lambda r: np.full_like(r, -0.75 * mean_chord), root=0.0,
                          tip=wing_length, strips=50, name="rectangle",
                          source=f"rectangle from {path} mean_chord_m/wing_length_m")
    if not isinstance(name, str):
        raise InputError(f"{path}: field 'planform' must be a name, got {name!r}")
    try:
        from mjflap.core.planforms import planform
    except ImportError:
        if name == "hawkmoth":
            from mjflap.core.wing import hawkmoth_planform

            return hawkmoth_planform()
        raise InputError(f"{path}: field 'planform' = {name!r}: no planform module") from None
    try:
        return planform(name)
    except InputError as exc:
        raise InputError(f"{path}: field 'planform': {exc}") from None


def load_plain(path) -> Case:
    """Read a plain-format case: ``path`` is a folder with one .csv + one .json,
    or either file of the pair. The format is :data:`PLAIN_FORMAT_DOC`."""
    import json

    from scipy.interpolate import CubicSpline

    from mjflap.core.kinematics import (
        angular_acceleration_wing,
        angular_velocity_wing,
        rotation_wing_to_global,
    )

    csv_path, json_path = _plain_paths(path)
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

    cols = _read_csv(csv_path)

    def column(name: str) -> np.ndarray:
        if name not in cols:
            raise InputError(f"{csv_path}: column {name!r} is missing")
        return cols[name]

    time = column("time_s")
    if np.any(np.diff(time) <= 0):
        i = int(np.flatnonzero(np.diff(time) <= 0)[0])
        raise InputError(f"{csv_path}: column 'time_s' is not strictly increasing "
                         f"(row {i + 3}: {time[i + 1]!r} after {time[i]!r})")
    n = time.size
    wings = []
    for side in sides:
        angles = []
        for a in _ANGLE_COLS:
            name = f"{side}_{a}_rad"
            values = column(name)
            if np.abs(values).max() > 2 * np.pi:
                raise InputError(f"{csv_path}: column {name!r} has |angle| up to "
                                 f"{np.abs(values).max():.4g} > 2 pi: looks like degrees, "
                                 "radians expected")
            angles.append(values)
        force = np.stack([column(f"{side}_force_{x}_N") for x in "xyz"], -1)
        moment = np.stack([column(f"{side}_moment_{x}_Nm") for x in "xyz"], -1)
        splines = [CubicSpline(time, a) for a in angles]
        rates = tuple(s(time, 1) for s in splines)
        accels = tuple(s(time, 2) for s in splines)
        phi, theta, alpha = angles
        rot = rotation_wing_to_global(theta_sp, phi, theta, alpha)
        omega = angular_velocity_wing((phi, theta, alpha), rates)
        omega_dot = angular_acceleration_wing((phi, theta, alpha), rates, accels)
        wind = -air
        if side == "left":
            force, moment = force @ PLAIN_MIRROR.T, -(moment @ PLAIN_MIRROR.T)
            wind = PLAIN_MIRROR @ wind
        power = -np.einsum("ni,ni->n", moment, np.einsum("nij,nj->ni", rot, omega))
        wings.append(WingRecord(
            side=side, rotation=rot, angular_velocity=omega, angular_acceleration=omega_dot,
            feathering_rate=rates[2], feathering_acceleration=accels[2],
            pivot_velocity=np.einsum("nji,j->ni", rot, wind), pivot_acceleration=np.zeros((n, 3)),
            force=force, moment=moment, power=power))
    power = cols["power_W"] if "power_W" in cols else sum(w.power for w in wings)
    name = meta.get("name", csv_path.stem)
    return Case(name=str(name), time=time, wings=tuple(wings), density=density,
                wing_length=length, mean_chord=chord, frequency=freq, vertical=vertical,
                planform=_plain_planform(meta, json_path, length, chord), power=power,
                mirror=PLAIN_MIRROR.copy(), source=f"plain format {csv_path} + {json_path.name}")


def save_plain(case: Case, path, *, stroke_plane_angle: float = 0.0,
               freestream=None) -> tuple:
    """Write ``case`` in the plain format (``<path>.csv`` + ``<path>.json``; a
    folder path gets ``case.csv``/``case.json`` inside). The eq 2.1 angles are
    extracted from each wing's rotation relative to ``R_X(stroke_plane_angle)``
    (so the case must be in the paper's lab frame, left wings mirrored by
    ``diag(-1, 1, 1)``); ``freestream`` defaults to ``-R v_pivot`` of the first
    sample of the first wing. Returns (csv_path, json_path)."""
    import json
    from pathlib import Path

    from mjflap.core.kinematics import stroke_plane_rotation

    if not np.allclose(case.mirror, PLAIN_MIRROR):
        raise InputError(f"case {case.name!r}: plain format needs mirror diag(-1, 1, 1), "
                         f"got {np.asarray(case.mirror).tolist()}")
    p = Path(path)
    if p.is_dir():
        p = p / "case"
    csv_path, json_path = p.with_suffix(".csv"), p.with_suffix(".json")
    base = stroke_plane_rotation(float(stroke_plane_angle))
    header, columns = ["time_s"], [case.time]
    for w in case.wings:
        local = base.T @ w.rotation
        theta = np.arcsin(np.clip(-local[:, 2, 2], -1.0, 1.0))
        phi = np.unwrap(np.arctan2(local[:, 1, 2], local[:, 0, 2]))
        alpha = np.unwrap(np.arctan2(local[:, 2, 0], local[:, 2, 1]))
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
    table = np.column_stack(columns)
    rows = [",".join(header)] + [",".join(repr(float(v)) for v in row) for row in table]
    csv_path.write_text("\n".join(rows) + "\n")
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
    json_path.write_text(json.dumps(meta, indent=2) + "\n")
    return csv_path, json_path


def load_case(spec) -> Case:
    """A case from a built-in name, a WABBIT run folder (kinematics.t +
    PARAMS.ini) or a plain-format case (folder, .csv or .json)."""
    from pathlib import Path

    from mjflap.cases import wabbit

    spec_s = str(spec)
    if spec_s in wabbit.BUILTIN_CASES:
        return wabbit.builtin_case(spec_s)
    p = Path(spec_s)
    if wabbit.is_wabbit_folder(p):
        return wabbit.load_wabbit(p)
    if p.exists() and (p.is_dir() or p.suffix.lower() in (".csv", ".json")):
        return load_plain(p)
    raise InputError(f"unknown case {spec_s!r}: not a built-in case ("
                     f"{', '.join(wabbit.BUILTIN_CASES)}), a WABBIT run folder or a "
                     "plain-format .csv/.json/folder")


# --------------------------------------------------------------------------
# Synthetic stand-ins
# --------------------------------------------------------------------------


def synthetic_case(kinematics, coeffs, *, cycles: int = 2, samples_per_cycle: int = 1000,
                   noise: float = 0.0, seed: int | None = None, name: str | None = None
                   ) -> Case:
    """A tethered single-wing case whose "high-fidelity" loads come from a quasi-steady
    model (``coeffs``), optionally with seeded Gaussian noise of relative size
    ``noise`` (fraction of each series' RMS). For benchmarks and tests of the
    fitting machinery only — it is not CFD. Paper frame (mirror X -> -X)."""
    from mjflap.core.aero import evaluate_state

    state = kinematics.sample(samples_per_cycle, cycles)
    res = evaluate_state(coeffs, state)
    rng = np.random.default_rng(seed)

    def noisy(x: np.ndarray) -> np.ndarray:
        if noise == 0.0:
            return x
        return x + noise * np.sqrt(np.mean(x**2)) * rng.standard_normal(x.shape)

    n = len(state.time)
    zeros = np.zeros((n, 3))
    wing = WingRecord(side="right", rotation=state.rotation,
                      angular_velocity=state.angular_velocity,
                      angular_acceleration=state.angular_acceleration,
                      feathering_rate=state.rates[2],
                      feathering_acceleration=state.accelerations[2],
                      pivot_velocity=zeros, pivot_acceleration=zeros, force=noisy(res.force),
                      moment=noisy(res.torque), power=res.power)
    p = coeffs.planform
    return Case(name=name or kinematics.name, time=state.time, wings=(wing,),
                density=coeffs.density, wing_length=p.length, mean_chord=p.mean_chord,
                frequency=kinematics.frequency, vertical=np.array([0.0, 0.0, 1.0]),
                planform=p, power=noisy(res.power), mirror=np.diag([-1.0, 1.0, 1.0]),
                source=f"synthetic: {coeffs.name} coefficients, noise {noise:g}")
