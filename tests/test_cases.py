"""Plain case format: round trip, analytic truth, load_case dispatch, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mjflap.cases.loading import load_case
from mjflap.cases.plain import PLAIN_MIRROR, load_plain, save_plain
from mjflap.cases.wabbit import DATA_DIR, builtin_case
from mjflap.core.kinematics import angular_acceleration_wing, angular_velocity_wing
from mjflap.errors import InputError

F = 25.0  # Hz
THETA_SP = 0.3


def _angles(t):
    """Analytic eq 2.1 angles and their exact first/second derivatives."""
    w = 2 * math.pi * F
    phi = (1.0 * np.cos(w * t), -w * np.sin(w * t), -w * w * np.cos(w * t))
    theta = (0.1 * np.sin(2 * w * t), 0.2 * w * np.cos(2 * w * t),
             -0.4 * w * w * np.sin(2 * w * t))
    alpha = (0.8 * np.sin(w * t), 0.8 * w * np.cos(w * t), -0.8 * w * w * np.sin(w * t))
    return phi, theta, alpha


def _write(tmp_path, *, sides=("right", "left"), edit=None, meta_edit=None, n=801):
    t = np.linspace(0.0, 2.0 / F, n)
    phi, theta, alpha = _angles(t)
    cols = {"time_s": t}
    rng = np.random.default_rng(0)
    for side in sides:
        cols[f"{side}_phi_rad"], cols[f"{side}_theta_rad"] = phi[0], theta[0]
        cols[f"{side}_alpha_rad"] = alpha[0]
        for x in "xyz":
            cols[f"{side}_force_{x}_N"] = rng.normal(size=n) * 1e-3
            cols[f"{side}_moment_{x}_Nm"] = rng.normal(size=n) * 1e-5
    if edit:
        edit(cols)
    header = list(cols)
    rows = [",".join(header)] + [",".join(repr(float(cols[h][i])) for h in header)
                                 for i in range(n)]
    (tmp_path / "run.csv").write_text("\n".join(rows) + "\n")
    meta = {"density_kg_m3": 1.225, "wing_length_m": 0.05, "mean_chord_m": 0.018,
            "frequency_hz": F, "stroke_plane_angle_rad": THETA_SP,
            "freestream_m_s": [0.0, -1.5, 0.0], "sides": list(sides)}
    if meta_edit:
        meta_edit(meta)
    (tmp_path / "run.json").write_text(json.dumps(meta))
    return tmp_path, cols


def test_plain_matches_analytic_kinematics(tmp_path):
    folder, cols = _write(tmp_path)
    case = load_plain(folder)
    assert [w.side for w in case.wings] == ["right", "left"]
    np.testing.assert_array_equal(case.mirror, PLAIN_MIRROR)
    phi, theta, alpha = _angles(case.time)
    omega = angular_velocity_wing((phi[0], theta[0], alpha[0]), (phi[1], theta[1], alpha[1]))
    omega_dot = angular_acceleration_wing((phi[0], theta[0], alpha[0]),
                                          (phi[1], theta[1], alpha[1]),
                                          (phi[2], theta[2], alpha[2]))
    inner = slice(5, -5)
    for w in case.wings:
        scale = np.abs(omega).max()
        assert np.abs(w.angular_velocity - omega)[inner].max() < 1e-5 * scale
        assert np.abs(w.angular_acceleration - omega_dot)[inner].max() < 1e-3 * np.abs(
            omega_dot).max()
        np.testing.assert_allclose(w.feathering_rate[inner], alpha[1][inner],
                                   atol=1e-5 * np.abs(alpha[1]).max())
        # tethered in a -1.5 m/s Y freestream: pivot moves at +1.5 Y relative to the air
        lab = np.einsum("nij,nj->ni", w.rotation, w.pivot_velocity)
        np.testing.assert_allclose(lab, np.tile([0, 1.5, 0], (lab.shape[0], 1)), atol=1e-12)
    # left stored forces/moments are mirrored (S F, -S M)
    left = case.wings[1]
    np.testing.assert_allclose(left.force[:, 0], -cols["left_force_x_N"])
    np.testing.assert_allclose(left.moment[:, 0], cols["left_moment_x_Nm"])
    np.testing.assert_allclose(left.moment[:, 1], -cols["left_moment_y_Nm"])
    np.testing.assert_allclose(case.power, sum(w.power for w in case.wings))
    assert case.planform.name == "rectangle"
    assert case.planform.mean_chord == pytest.approx(0.018)


def test_plain_round_trip(tmp_path):
    (tmp_path / "a").mkdir()
    folder, _ = _write(tmp_path / "a")
    case = load_plain(folder / "run.csv")
    out = tmp_path / "b"
    out.mkdir()
    csv_path, json_path = save_plain(case, out / "copy", stroke_plane_angle=THETA_SP)
    again = load_plain(json_path)
    assert again.name == case.name
    np.testing.assert_allclose(again.time, case.time)
    np.testing.assert_allclose(again.power, case.power)
    for a, b in zip(case.wings, again.wings, strict=True):
        for key in ("rotation", "angular_velocity", "angular_acceleration", "force",
                    "moment", "pivot_velocity", "power"):
            ref = getattr(a, key)
            np.testing.assert_allclose(getattr(b, key), ref, rtol=1e-9,
                                       atol=1e-9 * max(1.0, np.abs(ref).max()),
                                       err_msg=key)
    header = csv_path.read_text().splitlines()[0].split(",")
    assert header[:4] == ["time_s", "right_phi_rad", "right_theta_rad", "right_alpha_rad"]
    assert "power_W" in header
    assert json.loads(json_path.read_text())["stroke_plane_angle_rad"] == THETA_SP


def test_load_case_dispatch(tmp_path):
    assert load_case("bumblebee_forward") is builtin_case("bumblebee_forward")
    wab = load_case(DATA_DIR / "musca_phi129.76_phim10.34_dTau0.00")
    assert wab.wings[0].side == "right"
    folder, _ = _write(tmp_path)
    assert load_case(str(folder)).name == "run"
    with pytest.raises(InputError) as info:
        load_case("no_such_case")
    for name in ("bumblebee_forward", "musca_phi129.76_phim10.34_dTau0.00",
                 "musca_phi120.00_phim20.00_dTau0.05"):
        assert name in str(info.value)


def test_bad_degrees(tmp_path):
    def edit(c):
        c["right_phi_rad"] = np.degrees(c["right_phi_rad"])

    folder, _ = _write(tmp_path, edit=edit)
    with pytest.raises(InputError, match=r"run\.csv.*right_phi_rad.*degrees"):
        load_plain(folder)


def test_bad_nan(tmp_path):
    def edit(c):
        c["left_force_y_N"][7] = np.nan

    folder, _ = _write(tmp_path, edit=edit)
    with pytest.raises(InputError, match=r"run\.csv.*left_force_y_N"):
        load_plain(folder)


def test_bad_missing_column(tmp_path):
    folder, _ = _write(tmp_path, edit=lambda c: c.pop("right_moment_z_Nm"))
    with pytest.raises(InputError, match=r"run\.csv.*right_moment_z_Nm"):
        load_plain(folder)


def test_bad_non_monotonic_time(tmp_path):
    def edit(c):
        c["time_s"][10], c["time_s"][11] = c["time_s"][11], c["time_s"][10]

    folder, _ = _write(tmp_path, edit=edit)
    with pytest.raises(InputError, match=r"run\.csv.*time_s"):
        load_plain(folder)


def test_bad_non_numeric(tmp_path):
    folder, _ = _write(tmp_path)
    p = folder / "run.csv"
    lines = p.read_text().splitlines()
    cells = lines[5].split(",")
    cells[2] = "oops"
    lines[5] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"run\.csv.*right_theta_rad"):
        load_plain(folder)


@pytest.mark.parametrize("field,value", [("density_kg_m3", "heavy"), ("frequency_hz", -1.0),
                                         ("stroke_plane_angle_rad", 30.0),
                                         ("freestream_m_s", [1, 2]), ("sides", ["middle"])])
def test_bad_json_fields(tmp_path, field, value):
    folder, _ = _write(tmp_path, meta_edit=lambda m: m.__setitem__(field, value))
    with pytest.raises(InputError, match=rf"run\.json.*{field}"):
        load_plain(folder)


def test_bad_json_missing_field(tmp_path):
    folder, _ = _write(tmp_path, meta_edit=lambda m: m.pop("mean_chord_m"))
    with pytest.raises(InputError, match=r"run\.json.*mean_chord_m"):
        load_plain(folder)
