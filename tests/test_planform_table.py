"""A user's wing as a station table (issue 9, item 1): eq 2.4's shape integrals
against closed forms, named planforms drawn to a case's R and c_m, the 1 %
checks, and the table travelling through plain cases and coefficient files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.polynomial import Polynomial as P

from mjflap.cases.fitting import fit_cases
from mjflap.cases.plain import load_plain, save_plain
from mjflap.core.coefficients import CoefficientSet, shape_scales
from mjflap.core.planforms import NOMINAL_WING_LENGTH, planform, scaled_planform
from mjflap.core.wing import Planform, PlanformTable, from_table
from mjflap.errors import InputError

R, C0 = 0.05, 0.02


def _rectangle(strips=100, le=0.25 * C0):
    return from_table(PlanformTable(r=[0.0, R], chord=[C0, C0], leading_edge=[le, le],
                                    strips=strips))


def _triangle(strips=100):
    """Chord falling linearly from C0 at the pivot to 0 at the tip, LE on the axis."""
    return from_table(PlanformTable(r=[0.0, 0.3 * R, R], chord=[C0, 0.7 * C0, 0.0],
                                    leading_edge=[0.0, 0.0, 0.0], strips=strips))


# closed forms, integral_0^R r^p c(r)^q dr
RECTANGLE = {(0, 1): C0 * R, (2, 1): C0 * R**3 / 3, (1, 2): C0**2 * R**2 / 2,
             (0, 3): C0**3 * R, (3, 1): C0 * R**4 / 4, (2, 2): C0**2 * R**3 / 3}
TRIANGLE = {(0, 1): C0 * R / 2, (2, 1): C0 * R**3 / 12, (1, 2): C0**2 * R**2 / 12,
            (0, 3): C0**3 * R / 4, (3, 1): C0 * R**4 / 20, (2, 2): C0**2 * R**3 / 30}


def _midpoint_correction(planform, p, q):
    """Sum over strips of h^3/24 f2(m) + h^5/1920 f4(m) (f2, f4: 2nd and 4th
    derivatives of f = r^p c(r)^q at the strip centre m): the exact error of the
    midpoint rule for integrands of degree <= 5 per strip (c is linear across
    every strip of a table)."""
    t = planform.table
    total = 0.0
    for m, h in zip(planform.r, planform.dr, strict=True):
        j = min(np.searchsorted(t.r, m) - 1, t.r.size - 2)
        b = (t.chord[j + 1] - t.chord[j]) / (t.r[j + 1] - t.r[j])
        a = t.chord[j] - b * t.r[j]
        f = P([0.0] * p + [1.0]) * P([a, b]) ** q
        total += h**3 / 24 * f.deriv(2)(m) + h**5 / 1920 * f.deriv(4)(m)
    return total


@pytest.mark.parametrize("make,exact", [(_rectangle, RECTANGLE), (_triangle, TRIANGLE)])
def test_shape_integrals_of_tables_against_closed_forms(make, exact):
    """eq 2.4's integrals int r^p c^q dr of a rectangle and a triangle: the area
    is exact (chord linear across every strip); every moment equals its closed
    form once the midpoint rule's own (analytic) error is added back, to 1e-13,
    and is within 1 / N^2 of it without."""
    wing = make(100)
    assert wing.r.size == 100 and wing.length == pytest.approx(R, rel=1e-15)
    for (p, q), value in exact.items():
        got = wing.integral(p, q)
        assert abs(got / value - 1) < 1.0 / 100**2, (p, q)
        assert got + _midpoint_correction(wing, p, q) == pytest.approx(value, rel=1e-13), (p, q)
    assert wing.integral(0, 1) == pytest.approx(exact[(0, 1)], rel=1e-14)
    assert wing.mean_chord == pytest.approx(exact[(0, 1)] / R, rel=1e-14)


def test_rotational_drag_and_axis_offset_closed_forms():
    """eq 2.4e's chordwise integral int x|x| dx per strip: a rectangle with the
    axis at quarter chord gives (c/4)^3/3 + (3c/4)^3/3 = 7 c^3 / 48; with the
    leading edge on the axis (c)^3 / 3 = c^3 / 3 (shape_scales' rd entry)."""
    for le, per_strip in ((0.25 * C0, 7 * C0**3 / 48), (0.0, C0**3 / 3)):
        p = _rectangle(le=le)
        np.testing.assert_allclose(p.x_le, le, rtol=1e-15)
        np.testing.assert_allclose(p.x_te, le - C0, rtol=1e-15)
        rd = shape_scales(p)[8]  # force rd term: 0.5 int (|x_le|^3 + |x_te|^3) / 3 dr
        assert rd == pytest.approx(0.5 * per_strip * R, rel=1e-13)


def test_table_stations_are_strip_edges_and_refused_tables():
    t = PlanformTable(r=[0.005, 0.01, 0.03, 0.05], chord=[0.0, 0.01, 0.02, 0.005],
                      leading_edge=[0.0, 0.003, 0.005, 0.001], strips=10)
    p = from_table(t)
    edges = np.concatenate([p.r - 0.5 * p.dr, [p.length]])
    for station in t.r:
        assert np.min(np.abs(edges - station)) < 1e-15
    assert p.r.size == 10 and p.table is t
    assert p.area == pytest.approx(t.area, rel=1e-14)
    for kwargs, match in (({"r": [0.0, 0.02, 0.01]}, "r_m.*increase"),
                          ({"chord": [0.01, -0.01, 0.0]}, "chord_m.*< 0"),
                          ({"leading_edge": [0.0, 0.0]}, "leading_edge_m.*2 entries"),
                          ({"r": [0.0]}, "r_m"),
                          ({"chord": [0.0, 0.0, 0.0]}, "chord_m.*zero everywhere"),
                          ({"r": [0.0, float("nan"), 0.05]}, r"r_m.*\[1\].*not finite"),
                          ({"strips": 0}, "strips")):
        args = {"r": [0.0, 0.01, 0.05], "chord": [0.01, 0.02, 0.01],
                "leading_edge": [0.0, 0.0, 0.0], **kwargs}
        with pytest.raises(InputError, match=match):
            PlanformTable(**args)


@pytest.mark.parametrize("name", ["hawkmoth", "bumblebee", "housefly"])
def test_named_planform_drawn_to_the_case(name):
    """Stretched to R and c_m: every shape integral scales as span^(p+1) chord^q,
    area / R = c_m exactly; at its own size the outline comes back bit for bit."""
    base = planform(name)
    r_nom = NOMINAL_WING_LENGTH[name]
    c_nom = base.area / r_nom
    same = scaled_planform(name, r_nom, c_nom)
    np.testing.assert_array_equal(same.x_le, base.x_le)
    np.testing.assert_array_equal(same.r, base.r)
    length, chord = 0.012, 0.012 * c_nom / r_nom * 1.005  # 0.5 % wider: accepted
    p = scaled_planform(name, length, chord)
    s, q = length / r_nom, chord / c_nom
    assert p.area / length == pytest.approx(chord, rel=1e-13)
    for (pp, qq) in ((2, 1), (1, 2), (0, 3), (3, 1)):
        assert p.integral(pp, qq) == pytest.approx(s ** (pp + 1) * q**qq * base.integral(pp, qq),
                                                   rel=1e-12)
    with pytest.raises(InputError, match=r"scaled to wing_length_m = 0\.012 m has mean chord "
                       r".* m, but mean_chord_m = .* m \(20\.00% apart, more than 1%\)"):
        scaled_planform(name, length, 1.2 * length * c_nom / r_nom)


def _plain_case(tmp_path, planform_field, *, length=R, chord=0.75 * C0, name="w"):
    folder = tmp_path / name
    folder.mkdir()
    n = 40
    t = np.arange(n) / (n * 25.0)
    w = 2 * math.pi * 25.0
    cols = {"time_s": t, "right_phi_rad": np.cos(w * t), "right_theta_rad": 0.1 * np.sin(w * t),
            "right_alpha_rad": 1.2 + 0.6 * np.sin(w * t)}
    rng = np.random.default_rng(1)
    for x in "xyz":
        cols[f"right_force_{x}_N"] = rng.normal(size=n) * 1e-3
        cols[f"right_moment_{x}_Nm"] = rng.normal(size=n) * 1e-5
    rows = [",".join(cols)] + [",".join(repr(float(v[i])) for v in cols.values())
                               for i in range(n)]
    (folder / "w.csv").write_text("\n".join(rows) + "\n")
    meta = {"density_kg_m3": 1.2, "wing_length_m": length, "mean_chord_m": chord,
            "frequency_hz": 25.0, "stroke_plane_angle_rad": 0.0, "sides": ["right"],
            "periodic": True}
    if planform_field is not None:
        meta["planform"] = planform_field
    (folder / "w.json").write_text(json.dumps(meta))
    return folder


TAPER = {"r_m": [0.0, 0.01, R], "chord_m": [0.01, 0.02, 0.01], "leading_edge_m": [0, 0, 0]}


def test_plain_case_takes_a_table_and_checks_it(tmp_path):
    case = load_plain(_plain_case(tmp_path, TAPER, chord=0.015))
    p = case.planform
    assert p.table is not None and p.name == "table"
    assert p.area == pytest.approx(0.00075, rel=1e-14) and p.length == pytest.approx(R)
    np.testing.assert_array_equal(p.x_le, 0.0)
    with pytest.raises(InputError, match=r"w\.json.*planform.*tip r_m\[-1\] = 0\.05 m but "
                       r"wing_length_m = 0\.06 m"):
        load_plain(_plain_case(tmp_path, TAPER, length=0.06, chord=0.015, name="a"))
    with pytest.raises(InputError, match=r"w\.json.*planform.*mean chord.*0\.015 m but "
                       r"mean_chord_m = 0\.0153"):
        load_plain(_plain_case(tmp_path, TAPER, chord=0.0153, name="b"))
    load_plain(_plain_case(tmp_path, TAPER, chord=0.01505, name="c"))  # within 1 %


def test_plain_case_scales_a_named_planform(tmp_path):
    """The issue's example: "housefly" in an SI case was used at R = 1 m."""
    c_fly = planform("housefly").area  # per unit R
    case = load_plain(_plain_case(tmp_path, "housefly", length=0.007, chord=0.007 * c_fly))
    assert case.planform.length == pytest.approx(0.007, rel=1e-12)
    assert case.planform.area == pytest.approx(0.007**2 * c_fly, rel=1e-12)
    with pytest.raises(InputError, match=r"w\.json.*planform.*'housefly'.*mean chord "
                       r"0\.00223861 m, but mean_chord_m = 0\.003 m"):
        load_plain(_plain_case(tmp_path, "housefly", length=0.007, chord=0.003, name="x"))


def test_table_round_trips_through_save_plain_and_coefficient_files(tmp_path):
    """A set fitted on a user's table wing keeps the table: save_plain writes the
    table, the coefficient file carries it beside the strips, loading both gives
    the same wing and the same dimensionless coefficients."""
    case = load_plain(_plain_case(tmp_path, {**TAPER, "name": "mine"}, chord=0.015))
    _, json_path = save_plain(case, tmp_path / "copy")
    again = load_plain(json_path)
    assert again.planform.name == "mine"
    np.testing.assert_array_equal(again.planform.x_te, case.planform.x_te)
    cs = fit_cases([case, again], skip_cycles=0, name="mine")
    path = tmp_path / "mine.json"
    cs.save(path)
    block = json.loads(path.read_text())["planform"]
    assert block["table"] == {k: TAPER[k] for k in TAPER}
    back = CoefficientSet.load(path)
    assert back.planform.table is not None
    np.testing.assert_array_equal(back.planform.table.chord, case.planform.table.chord)
    for key in ("r", "dr", "x_le", "x_te"):
        np.testing.assert_array_equal(getattr(back.planform, key), getattr(case.planform, key))
    np.testing.assert_array_equal(back.nondimensional, cs.nondimensional)
    # a block with the table only is cut into the same strips
    only = {"name": "mine", "table": block["table"]}
    p = Planform.from_description(only, "x")
    np.testing.assert_allclose(p.x_te, case.planform.x_te, rtol=1e-15, atol=0)
    # strips and table that disagree are refused
    doc = json.loads(path.read_text())
    doc["planform"]["table"]["chord_m"][1] = 0.021
    with pytest.raises(InputError, match=r"planform.*strips.*table do not describe the same"):
        CoefficientSet.from_dict(doc, "mine.json")


def test_coefficient_files_without_a_table_load_as_before():
    from mjflap.core.coefficients import builtin_names, load

    for name in set(builtin_names()) - {"ciqsm-hawkmoth-uvlm"}:
        cs = load(name)
        assert cs.planform.table is None
        assert "table" not in cs.to_dict()["planform"]
    # the set fitted on the generated family carries the wing the solver meshed
    uvlm = load("ciqsm-hawkmoth-uvlm").to_dict()["planform"]["table"]
    case = json.loads((Path(__file__).resolve().parents[1] / "mjflap" / "data" / "uvlm"
                       / "paper29" / "base.json").read_text())["planform"]
    np.testing.assert_allclose(uvlm["chord_m"], case["chord_m"], rtol=1e-12)
