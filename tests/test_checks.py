"""Inputs that contradict themselves are refused (issue 9, item 4).

Truths: analytic wing motions of known period (the period estimator must find
it); plain cases written here with a known frequency, then given a wrong one,
wrong time units or a bad row; copies of the packaged WABBIT run with one
file cut or edited; coefficient files whose ``nondimensional`` block is edited
against their SI values. Every refusal must name the file, the field or
column, and both values.
"""

from __future__ import annotations

import json
import math
import re
import shutil

import numpy as np
import pytest

from mjflap.cases import checks
from mjflap.cases.plain import load_plain
from mjflap.cases.wabbit import BUILTIN_CASES, DATA_DIR, builtin_case, load_wabbit
from mjflap.core import coefficients
from mjflap.core.coefficients import CoefficientSet, bem
from mjflap.core.kinematics import rotation_wing_to_global
from mjflap.core.wing import hawkmoth_planform
from mjflap.errors import InputError

F = 25.0  # Hz
HOUSEFLY = "musca_phi129.76_phim10.34_dTau0.00"


def _motion(t, f=F):
    """eq 2.1 angles of a flapping wing with harmonics (period 1/f)."""
    w = 2 * math.pi * f
    phi = 1.0 * np.cos(w * t) + 0.15 * np.cos(3 * w * t)
    theta = 0.1 * np.sin(2 * w * t)
    alpha = 0.8 * np.sin(w * t) + 0.2 * np.sin(3 * w * t)
    return phi, theta, alpha


def _rotation(t, f=F):
    phi, theta, alpha = _motion(t, f)
    return rotation_wing_to_global(0.2, phi, theta, alpha).reshape(len(t), 9)


# --------------------------------------------------------------------------
# the period estimator against analytic motions
# --------------------------------------------------------------------------


@pytest.mark.parametrize("cycles", [1.3, 2.0, 3.0, 7.5])
@pytest.mark.parametrize("per_cycle", [12, 80, 1000])
def test_dominant_period_of_analytic_motion(cycles, per_cycle):
    t = np.arange(int(cycles * per_cycle) + 1) / (per_cycle * F)
    found = checks.dominant_period(t, _rotation(t))
    assert found == pytest.approx(1 / F, rel=2e-3)


def test_dominant_period_with_noise_and_uneven_samples():
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 3 / F, 900))
    r = _rotation(t) + 0.05 * rng.standard_normal((t.size, 9))
    assert checks.dominant_period(t, r) == pytest.approx(1 / F, rel=5e-3)


def test_dominant_period_none_when_too_short_or_aperiodic():
    t = np.linspace(0, 1.1 / F, 300)  # repeats only after 91 % of the span
    assert checks.dominant_period(t, _rotation(t)) is None
    chirp = np.linspace(0, 3 / F, 900)
    r = _rotation(chirp * (1 + 3 * chirp * F))  # frequency rising 10-fold
    assert checks.dominant_period(chirp, r) is None


@pytest.mark.parametrize("name", BUILTIN_CASES)
def test_builtin_wabbit_motion_repeats_after_one_time_unit(name):
    """WABBIT time is in wingbeats: every bundled wing's motion repeats after 1."""
    case = builtin_case(name)
    for w in case.wings:
        found = checks.dominant_period(case.time, w.rotation.reshape(len(case.time), 9))
        assert found == pytest.approx(1.0, abs=1e-3)


def test_check_period_tolerance_and_lag_test():
    t = np.arange(161) / (80 * F)  # 2 wingbeats, closing row
    r = _rotation(t)
    ok = checks.check_period(t, r, F * 1.015, declared="a.json: field 'f'", data="a.csv")
    assert ok.method == "repetition" and ok.samples == 161
    with pytest.raises(InputError, match=r"a\.json: field 'f' = 25\.75 Hz .*a\.csv.*repeats "
                                         r"every 0\.04"):
        checks.check_period(t, r, F * 1.03, declared="a.json: field 'f'", data="a.csv")
    one = np.arange(80) / (80 * F)  # one wingbeat, half open (t = 0 .. T - dt)
    res = checks.check_period(one, _rotation(one), F, declared="d", data="c")
    assert res.method == "declared lag" and res.data_period is None
    with pytest.raises(InputError, match="does not repeat after 0.02 s"):
        checks.check_period(one, _rotation(one), 2 * F, declared="d", data="c")


def test_outlier_rule():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(400)
    checks.check_outliers(x, where="f.csv", column="c")
    x[7] = 60 * np.sqrt(np.mean(x**2))
    with pytest.raises(InputError, match=r"f\.csv: column 'c', row 9, time 7 s: value .* "
                                         r"isolated outlier"):
        checks.check_outliers(x, where="f.csv", column="c", time=np.arange(400.0),
                              first_row=2)
    x[7] = 30.0  # 30 x RMS: a large sample, not an outlier
    checks.check_outliers(x, where="f.csv", column="c")
    x[7], x[300] = 1e30, -1e30  # two bad rows cannot hide each other
    with pytest.raises(InputError, match="row 301|row 8"):
        checks.check_outliers(x, where="f.csv", column="c", first_row=1)


# --------------------------------------------------------------------------
# plain format
# --------------------------------------------------------------------------


def _write_plain(folder, *, f=F, cycles=2.0, per_cycle=100, time_scale=1.0, meta_f=None,
                 edit=None, closing=True):
    n = int(round(cycles * per_cycle)) + (1 if closing else 0)
    t = np.arange(n) / (per_cycle * f)
    phi, theta, alpha = _motion(t, f)
    cols = {"time_s": t * time_scale, "right_phi_rad": phi, "right_theta_rad": theta,
            "right_alpha_rad": alpha}
    w = 2 * math.pi * f
    for k, x in enumerate("xyz"):
        cols[f"right_force_{x}_N"] = 1e-3 * np.sin(2 * w * t + k)
        cols[f"right_moment_{x}_Nm"] = 1e-5 * np.cos(w * t + k)
    if edit:
        edit(cols)
    header = list(cols)
    rows = [",".join(header)] + [",".join(repr(float(cols[h][i])) for h in header)
                                 for i in range(n)]
    (folder / "run.csv").write_text("\n".join(rows) + "\n")
    meta = {"density_kg_m3": 1.225, "wing_length_m": 0.05, "mean_chord_m": 0.018,
            "frequency_hz": f if meta_f is None else meta_f, "stroke_plane_angle_rad": 0.2,
            "sides": ["right"]}
    (folder / "run.json").write_text(json.dumps(meta))
    return folder


def test_plain_consistent_cases_load(tmp_path):
    for i, kw in enumerate([{}, {"cycles": 1.0}, {"cycles": 1.0, "closing": False},
                            {"per_cycle": 10}, {"cycles": 6.0}]):
        folder = tmp_path / str(i)
        folder.mkdir()
        case = load_plain(_write_plain(folder, **kw))
        assert case.frequency == F


@pytest.mark.parametrize("factor, hint", [(2.0, "twice"), (0.5, "half"),
                                          (2 * math.pi, "rad/s"), (1.03, "")])
def test_plain_declared_frequency_contradicts_the_motion(tmp_path, factor, hint):
    folder = _write_plain(tmp_path, cycles=3.0, meta_f=F * factor)
    with pytest.raises(InputError) as err:
        load_plain(folder)
    msg = str(err.value)
    assert "run.json: field 'frequency_hz'" in msg and "run.csv" in msg
    assert f"{F * factor:.6g} Hz" in msg  # the declared value ...
    assert "repeats every 0.04" in msg or "does not repeat after" in msg  # ... the data's
    assert hint in msg


def test_plain_time_in_milliseconds(tmp_path):
    """The issue's example: power error 99.9 % with exit 0 before; now refused."""
    folder = _write_plain(tmp_path, time_scale=1000.0)
    with pytest.raises(InputError, match=r"run\.json: field 'frequency_hz' = 25 Hz and .*"
                                         r"run\.csv: column 'time_s' spanning 80 s imply "
                                         r"2000 wingbeats at 0\.1 samples per wingbeat.*"
                                         r"milliseconds"):
        load_plain(folder)
    # densely sampled: enough samples per "wingbeat", the period gives it away
    folder = tmp_path / "dense"
    folder.mkdir()
    _write_plain(folder, time_scale=1000.0, per_cycle=20000, cycles=1.3)
    with pytest.raises(InputError, match=r"repeats every 40 s .*1000 declared periods.*"
                                         r"time in milliseconds"):
        load_plain(folder)


@pytest.mark.parametrize("column", ["right_force_z_N", "right_moment_x_Nm", "right_theta_rad"])
def test_plain_isolated_outlier(tmp_path, column):
    def edit(c):
        c[column][57] = 1e30 if column != "right_theta_rad" else 6.0

    folder = _write_plain(tmp_path, edit=edit)
    with pytest.raises(InputError, match=rf"run\.csv: column '{column}', row 59, time "
                                         r"0\.0228 s: value .* isolated outlier"):
        load_plain(folder)


# --------------------------------------------------------------------------
# WABBIT
# --------------------------------------------------------------------------


@pytest.fixture()
def run_copy(tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(DATA_DIR / HOUSEFLY, dst)
    return dst


def _keep_rows(path, fraction, from_end=True):
    lines = path.read_text().splitlines()
    head = [x for x in lines if x.lstrip().startswith("%")]
    data = [x for x in lines if x.strip() and not x.lstrip().startswith("%")]
    k = int(len(data) * fraction)
    data = data[:k] if from_end else data[len(data) - k:]
    path.write_text("\n".join(head + data) + "\n")


def test_wabbit_forces_cut_to_80_percent(run_copy):
    """The issue's example: the judged window shrank silently; now refused."""
    _keep_rows(run_copy / "forces_rightwing.t", 0.8)
    with pytest.raises(InputError, match=r"forces_rightwing\.t: column 'time' covers "
                                         r"0\.00051183 \.\. 1\.6.*but .*kinematics\.t covers "
                                         r"0\.00051183 \.\. 2 .*same time span"):
        load_wabbit(run_copy)


def test_wabbit_kinematics_cut_or_late_start(run_copy):
    _keep_rows(run_copy / "kinematics.t", 0.8)
    with pytest.raises(InputError, match=r"aero_power\.t: column 'time' covers .* but "
                                         r".*kinematics\.t covers"):
        load_wabbit(run_copy)


def test_wabbit_moments_start_late(run_copy):
    _keep_rows(run_copy / "moments_rightwing.t", 0.9, from_end=False)
    with pytest.raises(InputError, match=r"moments_rightwing\.t: column 'time' covers"):
        load_wabbit(run_copy)


def test_wabbit_missing_middle_row(run_copy):
    p = run_copy / "aero_power.t"
    lines = p.read_text().splitlines()
    stamp = float(lines[1500].split()[0])
    del lines[1500]
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=rf"aero_power\.t: column 'time' lacks 1 of the "
                                         rf".*first missing {stamp:.8g}"):
        load_wabbit(run_copy)


@pytest.mark.parametrize("file, col, name", [("forces_rightwing.t", 3, "Fz"),
                                             ("moments_rightwing.t", 1, "Mx"),
                                             ("aero_power.t", 1, "aero_power"),
                                             ("kinematics.t", 17, "rot_rel_r_w_x")])
def test_wabbit_isolated_outlier(run_copy, file, col, name):
    p = run_copy / file
    lines = p.read_text().splitlines()
    i = next(k for k, x in enumerate(lines) if not x.startswith("%")) + 900
    cells = lines[i].split()
    cells[col] = "1e30"
    lines[i] = " ".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=rf"{re.escape(file)}: column '{name}', time "
                                         rf"{float(cells[0]):.8g} s: value 1e\+30"):
        load_wabbit(run_copy)


def test_wabbit_logged_power_must_match_moments(run_copy):
    """aero_power.t is sum(-M . omega) of the moments and rot_rel files (to 7e-9
    in the bundled runs): a shifted column or a foreign file contradicts it."""
    p = run_copy / "moments_rightwing.t"
    rows = [x.split() for x in p.read_text().splitlines()]
    for x in rows:  # Mz replaced by the next column: still 7 >= 4 numeric columns
        x[3], x[4] = x[4], x[3]
    p.write_text("\n".join(" ".join(x) for x in rows) + "\n")
    with pytest.raises(InputError, match=r"aero_power\.t: column 'aero_power' = .* disagrees "
                                         r"with -M \. omega = .* moments_rightwing\.t and "
                                         r"kinematics\.t"):
        load_wabbit(run_copy)


def test_wabbit_non_finite_in_an_unread_column(run_copy):
    p = run_copy / "moments_rightwing.t"
    lines = p.read_text().splitlines()
    cells = lines[100].split()
    cells[6] = "NaN"
    lines[100] = " ".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"moments_rightwing\.t: column 'column 7' has a "
                                         r"non-finite value \(nan\) at data row 101"):
        load_wabbit(run_copy)


def test_wabbit_time_in_milliseconds(run_copy):
    for f in run_copy.glob("*.t"):
        lines = f.read_text().splitlines()
        out = []
        for x in lines:
            cells = x.split()
            if cells and not x.startswith("%"):
                cells[0] = repr(1000 * float(cells[0]))
                x = " ".join(cells)
            out.append(x)
        f.write_text("\n".join(out) + "\n")
    with pytest.raises(InputError, match=r"kinematics\.t: WABBIT's time unit \(one wingbeat\), "
                                         r"i\.e\. frequency = 1 Hz and .*kinematics\.t: "
                                         r"column 'time' spanning 1999\.19 s .*implausible "
                                         r"time units"):
        load_wabbit(run_copy)


# --------------------------------------------------------------------------
# coefficient files: the nondimensional block against the SI values
# --------------------------------------------------------------------------


@pytest.fixture()
def coefficient_doc():
    return bem(hawkmoth_planform(strips=10), 1.225).to_dict()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 0.0, "abc", None])
def test_nondimensional_bad_value(tmp_path, coefficient_doc, value):
    coefficient_doc["nondimensional"]["am1"] = value
    path = tmp_path / "c.json"
    path.write_text(json.dumps(coefficient_doc))  # NaN/Infinity as Python's json writes them
    with pytest.raises(InputError, match=r"c\.json: field nondimensional\.'am1'"):
        CoefficientSet.load(path)


def test_nondimensional_disagrees_with_si(coefficient_doc):
    nd = coefficient_doc["nondimensional"]["tc2"]
    coefficient_doc["nondimensional"]["tc2"] = nd * 1.001
    with pytest.raises(InputError) as err:
        CoefficientSet.from_dict(coefficient_doc, "c.json")
    msg = str(err.value)
    assert "nondimensional.'tc2'" in msg and "force_coefficients.'tc2'" in msg
    assert repr(nd * 1.001) in msg and repr(nd) in msg
    # the SI value edited instead: the same contradiction, seen from the other side
    doc = bem(hawkmoth_planform(strips=10), 1.225).to_dict()
    doc["torque_coefficients"]["rt_rd"] *= 2
    with pytest.raises(InputError, match=r"nondimensional\.'rt_rd'.*torque_coefficients"):
        CoefficientSet.from_dict(doc, "c.json")
    doc = bem(hawkmoth_planform(strips=10), 1.225).to_dict()
    doc["density_kg_m3"] = 1.0  # every coefficient disagrees now
    with pytest.raises(InputError, match=r"nondimensional\.'tc1'"):
        CoefficientSet.from_dict(doc, "c.json")


@pytest.mark.parametrize("drop", ["block", "entry"])
def test_nondimensional_missing(coefficient_doc, drop):
    if drop == "block":
        del coefficient_doc["nondimensional"]
        named = "field 'nondimensional' is missing"
    else:
        del coefficient_doc["nondimensional"]["rt_am2"]
        named = "missing field nondimensional.'rt_am2'"
    with pytest.raises(InputError, match=re.escape(named)):
        CoefficientSet.from_dict(coefficient_doc, "c.json")


@pytest.mark.parametrize("name", coefficients.builtin_names())
def test_builtin_sets_are_consistent(name):
    cs = coefficients.load(name)
    back = CoefficientSet.from_dict(json.loads(cs.to_json()), "again")
    np.testing.assert_array_equal(back.nondimensional, cs.nondimensional)
