"""Periodic records (issue 9, item 3): one wingbeat of a periodic motion sampled
half-open, t = 0 ... T - dt, against analytic truth; detection; the counts every
report gives."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mjflap.cases.fitting import prepare
from mjflap.cases.periodicity import PERIODIC_SPLINE_DEGREE
from mjflap.cases.plain import load_plain
from mjflap.cases.validation import validate
from mjflap.cli import main
from mjflap.core.kinematics import angular_acceleration_wing, angular_velocity_wing
from mjflap.errors import InputError

F = 25.0  # Hz
W = 2 * math.pi * F
MEAN_LIFT = 1e-3  # N


def _angles(t):
    """Pure sinusoids and their exact derivatives."""
    return ((np.cos(W * t), -W * np.sin(W * t), -W * W * np.cos(W * t)),
            (0.1 * np.sin(W * t), 0.1 * W * np.cos(W * t), -0.1 * W * W * np.sin(W * t)),
            (1.2 + 0.6 * np.sin(W * t + 0.3), 0.6 * W * np.cos(W * t + 0.3),
             -0.6 * W * W * np.sin(W * t + 0.3)))


def _write(folder, t, *, periodic="absent", edit=None, name="run"):
    folder.mkdir(parents=True, exist_ok=True)
    (phi, _, _), (theta, _, _), (alpha, _, _) = _angles(t)
    cols = {"time_s": t, "right_phi_rad": phi, "right_theta_rad": theta,
            "right_alpha_rad": alpha}
    for x in "xyz":
        cols[f"right_force_{x}_N"] = 0.3 * MEAN_LIFT * np.cos(W * t + 0.1 * "xyz".index(x))
        cols[f"right_moment_{x}_Nm"] = 1e-5 * np.sin(2 * W * t + 0.2 * "xyz".index(x))
    cols["right_force_z_N"] = MEAN_LIFT * (1 + 0.8 * np.sin(W * t + 0.4))
    cols["power_W"] = 0.01 * (1.5 + np.cos(2 * W * t))
    if edit:
        edit(cols)
    rows = [",".join(cols)] + [",".join(repr(float(v[i])) for v in cols.values())
                               for i in range(t.size)]
    (folder / f"{name}.csv").write_text("\n".join(rows) + "\n")
    meta = {"density_kg_m3": 1.225, "wing_length_m": 0.05, "mean_chord_m": 0.018,
            "frequency_hz": F, "stroke_plane_angle_rad": 0.2, "sides": ["right"]}
    if periodic != "absent":
        meta["periodic"] = periodic
    (folder / f"{name}.json").write_text(json.dumps(meta))
    return folder


def _half_open(n=80, beats=1):
    return np.arange(n * beats) / (n * F)


def _omega_errors(case, t):
    a = _angles(t)
    angles, rates, accels = ([x[k] for x in a] for k in range(3))
    omega = angular_velocity_wing(angles, rates)
    omega_dot = angular_acceleration_wing(angles, rates, accels)
    w = case.wings[0]
    n = t.size
    return (np.abs(w.angular_velocity[:n] - omega).max() / np.abs(omega).max(),
            np.abs(w.angular_acceleration[:n] - omega_dot).max() / np.abs(omega_dot).max())


def test_periodic_splines_give_omega_to_1e10_where_not_a_knot_misses(tmp_path):
    """80 samples of a pure sinusoid per wingbeat: periodic quintic splines give
    the wing-frame omega (eq 2.2) to 1e-10 of its peak and d omega / dt to 1e-7
    (measured 4e-11, 4e-8); the same rows read as a transient (not-a-knot cubic,
    no closing row) miss by > 1e-6 (measured 1.3e-5, 5e-3)."""
    assert PERIODIC_SPLINE_DEGREE == 5
    t = _half_open()
    periodic = load_plain(_write(tmp_path / "p", t, periodic=True))
    transient = load_plain(_write(tmp_path / "t", t, periodic=False))
    e_w, e_dw = _omega_errors(periodic, t)
    assert e_w < 1e-10 and e_dw < 1e-7, (e_w, e_dw)
    t_w, t_dw = _omega_errors(transient, t)
    assert t_w > 1e-6 and t_dw > 1e-4, (t_w, t_dw)
    assert periodic.periodic and periodic.samples == 80 and periodic.time.size == 81
    assert periodic.time[-1] == pytest.approx(1 / F, rel=1e-15)
    assert periodic.cycles == pytest.approx(1.0, rel=1e-14)


def test_cycle_means_are_unbiased(tmp_path):
    """Mean vertical force and power over the judged window against the analytic
    means: unbiased to 1e-12 for the periodic record, biased for the same rows
    read as a transient (they cover 0.9875 of a wingbeat)."""
    t = _half_open()
    per = prepare(load_plain(_write(tmp_path / "p", t, periodic=True)), skip_cycles=1)
    tra = prepare(load_plain(_write(tmp_path / "t", t, periodic=False)), skip_cycles=0)
    assert per.vertical_truth.mean() == pytest.approx(MEAN_LIFT, rel=1e-12)
    assert per.power_truth.mean() == pytest.approx(0.015, rel=1e-12)
    assert abs(tra.vertical_truth.mean() / MEAN_LIFT - 1) > 1e-3
    assert per.time.size == 1000 and per.case.cycles == pytest.approx(1.0)


def test_single_wingbeat_is_a_valid_case(tmp_path):
    """One periodic wingbeat survives the CLI's default --skip-cycles 1 whole
    (nothing to skip), is fitted and judged; the same rows as a transient are
    refused with the fix named."""
    folder = _write(tmp_path / "one", _half_open(), periodic=True)
    p = prepare(load_plain(folder), skip_cycles=1)  # the CLI default skip
    assert len(p.time) == 1000 and p.case.samples == 80
    assert p.case.cycles == pytest.approx(1.0) and p.case.periodic
    assert p.case.periodic_note == "declared: 1 wingbeat, 80 rows, half-open"
    out = validate([p])
    assert out["bem"]["cases"]["run"]["mean_vertical_force_truth"] == pytest.approx(
        MEAN_LIFT, rel=1e-12)
    folder = _write(tmp_path / "tr", _half_open(), periodic=False)
    with pytest.raises(InputError, match=r"covers 0\.9875 wingbeat.*skipping 1.*\"periodic\": "
                       r"true"):
        prepare(load_plain(folder), skip_cycles=1)


def test_cli_validates_a_periodic_case_with_the_default_skip(tmp_path, capsys):
    folder = _write(tmp_path / "three", _half_open(n=80, beats=3), periodic=True)
    assert main(["validate", "--fit", str(folder), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    truth = out["ciqsm"]["cases"]["run"]["mean_vertical_force_truth"]
    assert truth == pytest.approx(MEAN_LIFT, rel=1e-12)  # all 3 wingbeats, unbiased


def test_multi_cycle_periodic_record_keeps_its_whole_wingbeats(tmp_path):
    case = load_plain(_write(tmp_path / "p", _half_open(n=50, beats=3), periodic=True))
    assert case.cycles == pytest.approx(3.0) and case.samples == 150
    second = case.cycles_between(2, 2)
    assert second.time.size == 51 and second.cycles == pytest.approx(1.0)


def test_detection(tmp_path):
    """Without a 'periodic' field: half-open whole wingbeats that wrap smoothly
    are detected (and the note says so); the legacy closed record (last row at
    t = T) is not, and loads exactly as before; a transient start is not."""
    detected = load_plain(_write(tmp_path / "d", _half_open(n=80, beats=2)))
    assert detected.periodic and detected.periodic_note.startswith("detected: 2 wingbeats")
    assert "detected" in detected.source
    declared = load_plain(_write(tmp_path / "e", _half_open(n=80, beats=2), periodic=True))
    np.testing.assert_array_equal(detected.wings[0].angular_velocity,
                                  declared.wings[0].angular_velocity)

    closed = np.linspace(0.0, 2 / F, 161)
    legacy = load_plain(_write(tmp_path / "c", closed))
    explicit = load_plain(_write(tmp_path / "x", closed, periodic=False))
    assert not legacy.periodic and "not detected" in legacy.periodic_note
    np.testing.assert_array_equal(legacy.wings[0].angular_velocity,
                                  explicit.wings[0].angular_velocity)

    def impulsive(c):  # loads build up over the first wingbeat
        ramp = np.minimum(1.0, c["time_s"] * F)
        for k in c:
            if "force" in k or "moment" in k:
                c[k] = c[k] * ramp

    start = load_plain(_write(tmp_path / "s", _half_open(n=80, beats=2), edit=impulsive))
    assert not start.periodic and "not detected" in start.periodic_note

    uneven = _half_open(n=80, beats=2).copy()
    uneven[5] += 1e-5
    assert not load_plain(_write(tmp_path / "u", uneven)).periodic


def test_declared_periodic_records_that_are_not(tmp_path):
    with pytest.raises(InputError, match=r"run\.json: field 'periodic' is true, but .*run\.csv: "
                       r"column 'time_s' spans 0\.039 s \+ one step 0\.0005 s = 0\.9875 "
                       r"wingbeats at frequency_hz = 25\.0"):
        load_plain(_write(tmp_path / "a", _half_open()[:-1], periodic=True))
    # a closing row that repeats the first is dropped
    closed = np.linspace(0.0, 1 / F, 81)
    case = load_plain(_write(tmp_path / "b", closed, periodic=True))
    assert case.samples == 80 and "closing row" in case.periodic_note

    def shift(c):
        c["right_alpha_rad"][-1] += 0.01

    with pytest.raises(InputError, match=r"run\.csv: the last row .* closes the period but does "
                       r"not repeat the first: column 'right_alpha_rad'"):
        load_plain(_write(tmp_path / "c", closed, periodic=True, edit=shift))

    def jump(c):
        c["right_phi_rad"] = c["right_phi_rad"] + 0.5 * c["time_s"] * F

    with pytest.raises(InputError, match=r"run\.csv: column 'right_phi_rad' jumps from .* \(last "
                       r"row\) to 1\.0 \(first row\)"):
        load_plain(_write(tmp_path / "d", _half_open(), periodic=True, edit=jump))
