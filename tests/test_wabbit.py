"""WABBIT importer: the frame mapping is proven against what WABBIT itself logged.

Truths used (all read straight from the bundled files with numpy here, not
through the importer): kinematics.t rot_rel_*_w / rot_dt_*_w (wing angular
velocity / acceleration in WABBIT's wing frame), aero_power.t (total
aerodynamic power), forces_*wing.t.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from mjflap.cases import wabbit
from mjflap.cases.case import eq21_angles
from mjflap.cases.wabbit import (
    BUILTIN_CASES,
    DATA_DIR,
    NORMAL_FLIP,
    OURS_TO_WABBIT_WING,
    base_frame,
    builtin_case,
    load_wabbit,
)
from mjflap.core.kinematics import angular_acceleration_wing, angular_velocity_wing
from mjflap.errors import InputError

#: rot_rel reproduction from the angles alone: relative to max |omega|.
OMEGA_TOL_INTERIOR = 5e-5  # achieved ~2e-5 (bumblebee 1.7e-5, housefly 2.7e-5 / 1.9e-5)
OMEGA_TOL_ALL = 2e-4  # incl. the spline end samples (achieved 7e-5)
#: rot_dt reproduction (second derivative of 8-digit samples, Hermite kinks in
#: the housefly kinematics, uneven steps): relative to max |rot_dt|.
ACCEL_TOL_MEDIAN = 1e-3
ACCEL_TOL_MAX = 3e-2  # achieved 1.9e-2 (bumblebee), 1.2e-2 / 8e-3 (housefly)
#: sum over wings of -M . omega vs aero_power.t, relative to max |P| (achieved 7e-9).
POWER_TOL = 1e-6


def _raw(name: str, file: str) -> np.ndarray:
    """A .t file, restart overlaps removed by keeping the last row per time (a dict)."""
    data = np.loadtxt(DATA_DIR / name / file, comments="%", ndmin=2)
    last = {t: i for i, t in enumerate(data[:, 0])}
    return data[sorted(last.values(), key=lambda i: data[i, 0])]


def _at(data: np.ndarray, time: np.ndarray) -> np.ndarray:
    rows = {t: i for i, t in enumerate(data[:, 0])}
    return data[[rows[t] for t in time]]


@pytest.mark.parametrize("name", BUILTIN_CASES)
def test_angular_velocity_reproduced_from_angles(name):
    """THE convention test: our eq 2.1 angles, extracted from the imported
    rotation, splined and pushed through eq 2.2, give back WABBIT's own logged
    wing angular velocity (and acceleration) once mapped into its wing frame."""
    case = builtin_case(name)
    raw = _at(_raw(name, "kinematics.t"), case.time)
    psi, beta, gamma, eta = raw[0, 4:8]
    base = base_frame(psi, beta, gamma, eta)[0]
    for w in case.wings:
        angles = eq21_angles(base.T @ w.rotation)
        splines = [CubicSpline(case.time, a) for a in angles]
        rates = tuple(s(case.time, 1) for s in splines)
        accels = tuple(s(case.time, 2) for s in splines)
        omega = angular_velocity_wing(angles, rates)
        omega_dot = angular_acceleration_wing(angles, rates, accels)
        if w.side == "left":  # undo the mirror: omega_left = -D omega_stored
            omega, omega_dot = -omega @ NORMAL_FLIP, -omega_dot @ NORMAL_FLIP
            cols = (14, 20)
        else:
            cols = (17, 23)
        omega_w = omega @ OURS_TO_WABBIT_WING.T
        omega_dot_w = omega_dot @ OURS_TO_WABBIT_WING.T
        logged = raw[:, cols[0]:cols[0] + 3]
        logged_dot = raw[:, cols[1]:cols[1] + 3]
        scale = np.abs(logged).max()
        err = np.abs(omega_w - logged).max(axis=1) / scale
        assert err[5:-5].max() < OMEGA_TOL_INTERIOR, (w.side, err[5:-5].max())
        assert err.max() < OMEGA_TOL_ALL
        err_dot = np.abs(omega_dot_w - logged_dot).max(axis=1)[5:-5] / np.abs(logged_dot).max()
        assert np.median(err_dot) < ACCEL_TOL_MEDIAN, np.median(err_dot)
        assert err_dot.max() < ACCEL_TOL_MAX
        # the stored record carries exactly the logged values (mapped)
        stored = w.angular_velocity
        if w.side == "left":
            stored = -stored @ NORMAL_FLIP
        np.testing.assert_allclose(stored @ OURS_TO_WABBIT_WING.T, logged, atol=1e-12)


@pytest.mark.parametrize("name", BUILTIN_CASES)
def test_wabbit_formula_reads_as_logged(name):
    """Our reading of WABBIT's wing_angular_velocities (passive Rx/Ry/Rz, left/right
    sign flips) reproduces its log from its own angles (spline rates)."""
    case = builtin_case(name)
    raw = _at(_raw(name, "kinematics.t"), case.time)
    eta = raw[0, 7]
    for w in case.wings:
        first, cols = (11, 17) if w.side == "right" else (8, 14)
        angles = tuple(raw[:, first + k] for k in range(3))  # alpha, phi, theta
        rates = tuple(CubicSpline(case.time, a)(case.time, 1) for a in angles)
        omega = wabbit.wabbit_angular_velocity(angles, rates, eta, w.side)
        logged = raw[:, cols:cols + 3]
        assert np.abs(omega - logged)[5:-5].max() < OMEGA_TOL_INTERIOR * np.abs(logged).max()


@pytest.mark.parametrize("name", BUILTIN_CASES)
def test_rotation_derivative_matches_logged_omega(name):
    """Independent of any angle decomposition: dR/dt = R [omega]x with the
    logged omega (finite differences of the imported rotation)."""
    case = builtin_case(name)
    for w in case.wings:
        r_dot = np.gradient(w.rotation, case.time, axis=0)
        skew = np.einsum("nji,njk->nik", w.rotation, r_dot)
        omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], -1)
        err = np.abs(omega - w.angular_velocity)[5:-5].max()
        assert err < 1e-4 * np.abs(w.angular_velocity).max()


@pytest.mark.parametrize("name", BUILTIN_CASES)
def test_feathering_rate_and_frame_conventions(name):
    case = builtin_case(name)
    raw = _at(_raw(name, "kinematics.t"), case.time)
    base = base_frame(*raw[0, 4:8])[0]
    for w in case.wings:
        r = w.rotation
        np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
        phi, theta, alpha = eq21_angles(base.T @ r)
        # feathering rate = omega_z + dphi sin(theta); spline check of d alpha/dt
        d_alpha = CubicSpline(case.time, alpha)(case.time, 1)
        scale = np.abs(d_alpha).max()
        assert np.abs(w.feathering_rate - d_alpha)[5:-5].max() < 1e-3 * scale
        dphi = CubicSpline(case.time, phi)(case.time, 1)
        np.testing.assert_allclose(w.feathering_rate,
                                   w.angular_velocity[:, 2] + dphi * np.sin(theta),
                                   atol=1e-3 * scale)
        # +x leads: chordwise velocity of the span axis (omega_y) > 0 most of the time
        assert np.mean(w.angular_velocity[:, 1] > 0) > 0.9
        # our phi is WABBIT's phi with the opposite sign (WABBIT phi > 0: tip backward)
        s = "r" if w.side == "right" else "l"
        col = {"r": 12, "l": 9}[s]
        np.testing.assert_allclose(phi, -raw[:, col], atol=1e-7)
    # the stroke-plane normal points up (vertical = +z) and Y points forward
    assert base[2, 2] > 0.8
    head = np.array([-1.0, 0, 0]) if name == "bumblebee_forward" else np.array([1.0, 0, 0])
    assert base[:, 1] @ head > 0.8


@pytest.mark.parametrize("name", BUILTIN_CASES)
def test_power_sign_reproduces_aero_power(name):
    case = builtin_case(name)
    logged = _at(_raw(name, "aero_power.t"), case.time)[:, 1]
    total = sum(w.power for w in case.wings)
    assert np.abs(total - logged).max() < POWER_TOL * np.abs(logged).max()
    np.testing.assert_array_equal(case.power, logged)
    assert total.mean() > 0  # aerodynamic power is positive on average


def test_mirror_consistency_bumblebee():
    """Bumblebee kinematics are symmetric: the mirrored left record equals the
    right one (rotation, omega, ... to 1e-7 of their peak: the logged left and
    right angles differ in the 8th digit); CFD loads agree to 6 % of their peak
    (wing-wing/body interaction and solver asymmetry; achieved 4.4 % F, 5.7 % M)."""
    case = builtin_case("bumblebee_forward")
    right, left = case.wings
    assert (right.side, left.side) == ("right", "left")
    np.testing.assert_array_equal(case.mirror, np.diag([1.0, -1.0, 1.0]))
    for key in ("rotation", "angular_velocity", "angular_acceleration", "feathering_rate",
                "pivot_velocity"):
        a, b = getattr(right, key), getattr(left, key)
        np.testing.assert_allclose(b, a, atol=1e-7 * max(1.0, np.abs(a).max()), err_msg=key)
    late = case.time >= 1.0
    for key in ("force", "moment"):
        a, b = getattr(right, key)[late], getattr(left, key)[late]
        assert np.abs(a - b).max() < 0.06 * np.abs(a).max(), key
    # unmirrored left force is the raw left file; raw left Fy is opposite to right
    raw_l = _at(_raw("bumblebee_forward", "forces_leftwing.t"), case.time)[:, 1:]
    np.testing.assert_allclose(left.force @ case.mirror.T, raw_l, atol=1e-12)


def test_case_fields():
    case = builtin_case("bumblebee_forward")
    assert case.density == 1.0 and case.wing_length == 1.0 and case.frequency == 1.0
    np.testing.assert_array_equal(case.vertical, [0.0, 0.0, 1.0])
    assert case.mean_chord == pytest.approx(case.planform.area)
    assert 0.2 < case.mean_chord < 0.45
    assert "bumblebee" in case.source and "planform" in case.source
    assert case.cycles == pytest.approx(3.0, abs=1e-3)
    # tethered in an inflow u_mean = (1.246, 0, 0): pivot velocity = -u in the wing frame
    w = case.wings[0]
    lab = np.einsum("nij,nj->ni", w.rotation, w.pivot_velocity)
    np.testing.assert_allclose(lab, np.tile([-1.246, 0, 0], (lab.shape[0], 1)), atol=1e-12)
    assert not np.any(w.pivot_acceleration)
    musca = builtin_case("musca_phi129.76_phim10.34_dTau0.00")
    assert [w.side for w in musca.wings] == ["right"]
    lab = np.einsum("nij,nj->ni", musca.wings[0].rotation, musca.wings[0].pivot_velocity)
    np.testing.assert_allclose(lab[0], [0.248, 0.0, 0.6], atol=1e-12)
    assert musca.vertical_force().mean() > 0


def test_restart_overlap_and_final_unset_rows():
    name = "musca_phi120.00_phim20.00_dTau0.05"
    case = builtin_case(name)
    assert np.all(np.diff(case.time) > 0)
    raw = np.loadtxt(DATA_DIR / name / "kinematics.t", comments="%")
    jump = int(np.flatnonzero(np.diff(raw[:, 0]) < 0)[0]) + 1
    assert raw[jump - 1, 0] == pytest.approx(0.96284373)
    assert raw[jump, 0] == pytest.approx(0.50046065)
    # the LAST occurrence is kept: rows after the restart, not the first segment
    t_dup = raw[jump + 10, 0]
    k = int(np.flatnonzero(case.time == t_dup)[0])
    first = int(np.flatnonzero(raw[:, 0] == t_dup)[0])
    assert first < jump
    expected = raw[jump + 10, 17:20] @ OURS_TO_WABBIT_WING
    np.testing.assert_allclose(case.wings[0].angular_velocity[k], expected, atol=1e-12)
    # the t = 2 rows of zeros (unset final state) are gone
    assert case.time[-1] < 2.0
    assert case.time[-1] == pytest.approx(1.99950831)
    # forces are aligned on the same stamps
    forces = _at(_raw(name, "forces_rightwing.t"), case.time)
    np.testing.assert_array_equal(case.wings[0].force, forces[:, 1:4])


def test_remove_restart_overlaps_unit():
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.1, 0.2, 0.3, 0.4, 0.4])
    keep = wabbit.remove_restart_overlaps(t)
    np.testing.assert_array_equal(keep, [0, 4, 5, 6, 8])
    with pytest.raises(InputError, match="time"):
        wabbit.remove_restart_overlaps(np.array([0.0, 0.1, 0.2, 0.15, 0.3]), "x.t")
    with pytest.raises(InputError, match="x.t"):
        wabbit.remove_restart_overlaps(np.array([0.1, 0.2, 0.3, 0.0, 0.1]), "x.t")


def test_builtin_names():
    assert set(BUILTIN_CASES) == {"bumblebee_forward", "musca_phi129.76_phim10.34_dTau0.00",
                                  "musca_phi120.00_phim20.00_dTau0.05"}
    assert builtin_case("bumblebee_forward") is builtin_case("bumblebee_forward")
    with pytest.raises(InputError, match="bumblebee_forward"):
        builtin_case("nope")


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


@pytest.fixture()
def run_copy(tmp_path):
    """A writable copy of the smaller housefly run."""
    src = DATA_DIR / "musca_phi129.76_phim10.34_dTau0.00"
    dst = tmp_path / "run"
    dst.mkdir()
    for f in ("PARAMS.ini", "kinematics.t", "forces_rightwing.t", "moments_rightwing.t",
              "aero_power.t"):
        (dst / f).write_text((src / f).read_text())
    return dst


def _edit_line(path, lineno, column, value):
    lines = path.read_text().splitlines()
    cells = lines[lineno].split()
    cells[column] = value
    lines[lineno] = " ".join(cells)
    path.write_text("\n".join(lines) + "\n")


def test_copy_loads(run_copy):
    case = load_wabbit(run_copy)
    assert case.name == "run" and case.time.size > 3000
    assert "PLACEHOLDER" in case.source  # folder name unknown to mjflap.core.planforms


def test_bad_nan(run_copy):
    _edit_line(run_copy / "forces_rightwing.t", 100, 2, "NaN")
    with pytest.raises(InputError, match=r"forces_rightwing\.t.*'Fy'"):
        load_wabbit(run_copy)


def test_bad_non_numeric(run_copy):
    _edit_line(run_copy / "kinematics.t", 50, 12, "abc")
    with pytest.raises(InputError, match=r"kinematics\.t.*'phi_r'"):
        load_wabbit(run_copy)


def test_bad_missing_column(run_copy):
    p = run_copy / "moments_rightwing.t"
    p.write_text("\n".join(" ".join(line.split()[:3]) for line in p.read_text().splitlines()))
    with pytest.raises(InputError, match=r"moments_rightwing\.t.*'Mz'"):
        load_wabbit(run_copy)


def test_bad_header(run_copy):
    p = run_copy / "kinematics.t"
    p.write_text(p.read_text().replace("rot_dt_r_w_y", "something"))
    with pytest.raises(InputError, match=r"kinematics\.t.*rot_dt_r_w_y"):
        load_wabbit(run_copy)


def test_bad_time_going_back(run_copy):
    _edit_line(run_copy / "aero_power.t", 200, 0, "0.0512345")
    with pytest.raises(InputError, match=r"aero_power\.t.*'time'"):
        load_wabbit(run_copy)


def test_bad_missing_file_and_field(run_copy):
    (run_copy / "aero_power.t").unlink()
    with pytest.raises(InputError, match=r"aero_power\.t"):
        load_wabbit(run_copy)


def test_bad_params_field(run_copy):
    p = run_copy / "PARAMS.ini"
    p.write_text(p.read_text().replace("u_mean_set=", "u_mean_sat="))
    with pytest.raises(InputError, match=r"PARAMS\.ini.*u_mean_set"):
        load_wabbit(run_copy)


def test_bad_not_tethered(run_copy):
    p = run_copy / "PARAMS.ini"
    p.write_text(p.read_text().replace("BodyMotion=tethered", "BodyMotion=free_flight"))
    with pytest.raises(InputError, match=r"PARAMS\.ini.*BodyMotion"):
        load_wabbit(run_copy)


def _set_gravity(run_copy, text):
    p = run_copy / "PARAMS.ini"
    src = p.read_text()
    line = next(x for x in src.splitlines() if x.strip().lower().startswith("gravity="))
    p.write_text(src.replace(line, text))


def test_vertical_from_params_gravity(run_copy):
    """Case.vertical is derived from [Insects] gravity/gravity_x/gravity_y: the axis
    from the gravity vector, +z (lift axis of a tethered run) as the vertical."""
    case = load_wabbit(run_copy)  # bundled: gravity=1.0 (inert in tethered runs)
    np.testing.assert_array_equal(case.vertical, [0.0, 0.0, 1.0])
    assert "[Insects] gravity=1" in case.source and "never apply" in case.source
    assert case.vertical_force().mean() > 0  # the runs' lift is along +z
    _set_gravity(run_copy, "gravity=-9.81;")
    case = load_wabbit(run_copy)
    np.testing.assert_array_equal(case.vertical, [0.0, 0.0, 1.0])
    assert "agrees" in case.source
    _set_gravity(run_copy, "gravity=0.0;")
    assert "zero or absent" in load_wabbit(run_copy).source
    _set_gravity(run_copy, "gravity=-1.0;\ngravity_x=0.5;")
    with pytest.raises(InputError, match=r"PARAMS\.ini.*gravity_x/gravity_y.*off the lab z"):
        load_wabbit(run_copy)
    _set_gravity(run_copy, "gravity=down;")
    with pytest.raises(InputError, match=r"PARAMS\.ini: field \[Insects\] gravity is not numeric"):
        load_wabbit(run_copy)
