"""Kinematics (eq 2.1, 2.2, 4.1): rotations against elementary factors, angular
velocity and acceleration against finite differences, periodic series, the Table 2
preset and its feathering-angle convention, and bad input."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mjflap.core.kinematics import (
    TABLE2,
    FourierSeries,
    HoverParameters,
    PeriodicSpline,
    WingKinematics,
    angular_acceleration_wing,
    angular_velocity_wing,
    hover_kinematics,
    preset,
    rotation_wing_to_global,
    variant_family,
)
from mjflap.errors import InputError

# --------------------------------------------------------------------------
# Independent elementary rotations (right-handed, active)
# --------------------------------------------------------------------------


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


#: wing x -> global Y, wing y -> global Z, wing z (span) -> global X
P = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def test_rotation_orthonormal_and_factorises():
    rng = np.random.default_rng(1)
    for _ in range(200):
        sp, phi, th, al = rng.uniform(-math.pi, math.pi, 4)
        t = rotation_wing_to_global(sp, np.array(phi), np.array(th), np.array(al))
        np.testing.assert_allclose(t @ t.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(t) == pytest.approx(1.0, abs=1e-13)
        ref = rx(sp) @ rz(phi) @ ry(th) @ P @ rz(al)
        np.testing.assert_allclose(t, ref, atol=1e-14)
    # vectorised call equals per-sample calls
    ang = rng.uniform(-3, 3, (3, 7))
    t = rotation_wing_to_global(0.4, *ang)
    for k in range(7):
        np.testing.assert_allclose(t[k], rx(0.4) @ rz(ang[0, k]) @ ry(ang[1, k]) @ P
                                   @ rz(ang[2, k]), atol=1e-14)


def test_span_axis_is_x_at_rest_and_phi_moves_tip_forward():
    t = rotation_wing_to_global(0.0, np.array(0.0), np.array(0.0), np.array(0.0))
    np.testing.assert_allclose(t @ [0, 0, 1], [1, 0, 0], atol=1e-15)  # span along X
    tip = rotation_wing_to_global(0.0, np.array(0.1), np.array(0.0), np.array(0.0)) @ [0, 0, 1]
    assert tip[1] > 0  # positive phi: tip moves to +Y


# --------------------------------------------------------------------------
# eq 2.2 against finite differences
# --------------------------------------------------------------------------


def _d4(fun, t, h):
    """Fourth-order central difference of fun at t (arrays)."""
    return (-fun(t + 2 * h) + 8 * fun(t + h) - 8 * fun(t - h) + fun(t - 2 * h)) / (12 * h)


def _custom_kinematics() -> WingKinematics:
    return WingKinematics(
        frequency=30.0, stroke_plane_angle=0.5,
        positional=FourierSeries(a0=0.2, a=(1.1, 0.1), b=(0.3, -0.05), name="phi"),
        elevation=FourierSeries(a0=0.05, a=(0.2, 0.0), b=(0.1, 0.25), name="theta"),
        feathering=FourierSeries(a0=1.5, a=(-0.3, 0.1, 0.05), b=(0.9, 0.0, 0.1), name="alpha"),
        name="custom")


KINEMATICS = [preset("table2"), preset("hawkmoth-hover"), _custom_kinematics()]


@pytest.mark.parametrize("kin", KINEMATICS, ids=lambda k: k.name)
def test_angular_velocity_equals_finite_difference_of_rotation(kin):
    t = np.linspace(0.0, kin.period, 37, endpoint=False) + 0.1234 * kin.period
    h = 1e-4 * kin.period
    rot = lambda s: kin.evaluate(s).rotation  # noqa: E731
    t_dot = _d4(rot, t, h)
    skew = np.einsum("nji,njk->nik", rot(t), t_dot)  # T^T dT/dt = [omega]x (wing frame)
    np.testing.assert_allclose(skew, -np.swapaxes(skew, 1, 2), atol=1e-6 * np.abs(skew).max())
    omega_fd = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], -1)
    omega = kin.evaluate(t).angular_velocity
    scale = np.abs(omega).max()
    np.testing.assert_allclose(omega, omega_fd, rtol=0, atol=1e-6 * scale)
    # eq 2.2b literally: r v = T^-1 dX/dt for the axis point (0, 0, r); v_z = 0
    xdot = t_dot[:, :, 2]
    v = np.einsum("nji,nj->ni", rot(t), xdot)
    np.testing.assert_allclose(v[:, :2], np.stack([omega[:, 1], -omega[:, 0]], -1),
                               atol=1e-6 * scale)
    np.testing.assert_allclose(v[:, 2], 0, atol=1e-6 * scale)


@pytest.mark.parametrize("kin", KINEMATICS, ids=lambda k: k.name)
def test_angular_acceleration_equals_finite_difference(kin):
    t = np.linspace(0.0, kin.period, 37, endpoint=False) + 0.0567 * kin.period
    h = 1e-4 * kin.period
    fd = _d4(lambda s: kin.evaluate(s).angular_velocity, t, h)
    acc = kin.evaluate(t).angular_acceleration
    np.testing.assert_allclose(acc, fd, rtol=0, atol=1e-6 * np.abs(acc).max())


def test_angular_functions_direct_random():
    """The module functions on random angle trajectories (not via a preset)."""
    rng = np.random.default_rng(3)
    c = rng.normal(size=(3, 3))

    def angles(t):
        return tuple(c[i, 0] + c[i, 1] * np.sin(3 * t + c[i, 2]) for i in range(3))

    def rates(t):
        return tuple(3 * c[i, 1] * np.cos(3 * t + c[i, 2]) for i in range(3))

    def accs(t):
        return tuple(-9 * c[i, 1] * np.sin(3 * t + c[i, 2]) for i in range(3))

    t = np.linspace(0, 2, 25)
    h = 1e-3
    rot = lambda s: rotation_wing_to_global(-0.7, *angles(s))  # noqa: E731
    skew = np.einsum("nji,njk->nik", rot(t), _d4(rot, t, h))
    omega_fd = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], -1)
    omega = angular_velocity_wing(angles(t), rates(t))
    np.testing.assert_allclose(omega, omega_fd, atol=1e-8)
    fd = _d4(lambda s: angular_velocity_wing(angles(s), rates(s)), t, h)
    np.testing.assert_allclose(angular_acceleration_wing(angles(t), rates(t), accs(t)), fd,
                               atol=1e-8)


# --------------------------------------------------------------------------
# Periodic series
# --------------------------------------------------------------------------


def test_fourier_derivatives_match_finite_differences():
    s = FourierSeries(a0=0.3, a=(0.5, -0.2, 0.07), b=(0.1, 0.3, -0.04))
    tau = np.linspace(0, 1, 53)
    h = 1e-4
    v, d1, d2 = s.evaluate(tau)
    exact = 0.3 + sum(a * np.cos(2 * np.pi * i * tau) + b * np.sin(2 * np.pi * i * tau)
                      for i, (a, b) in enumerate(zip(s.a, s.b, strict=True), start=1))
    np.testing.assert_allclose(v, exact, atol=1e-14)
    np.testing.assert_allclose(d1, _d4(lambda x: s.evaluate(x)[0], tau, h), atol=1e-7)
    np.testing.assert_allclose(d2, _d4(lambda x: s.evaluate(x)[1], tau, h), atol=1e-6)
    const = FourierSeries(a0=0.4).evaluate(tau)
    np.testing.assert_array_equal(const[0], 0.4)
    np.testing.assert_array_equal(const[1], 0.0)
    np.testing.assert_array_equal(const[2], 0.0)


def test_fourier_fit_recovers_coefficients():
    truth = FourierSeries(a0=-0.2, a=(0.8, 0.0, 0.05), b=(-0.3, 0.12, 0.0))
    tau = np.arange(64) / 64
    got = FourierSeries.fit(tau, truth.evaluate(tau)[0], 3)
    assert got.a0 == pytest.approx(truth.a0, abs=1e-13)
    np.testing.assert_allclose(got.a, truth.a, atol=1e-13)
    np.testing.assert_allclose(got.b, truth.b, atol=1e-13)


@pytest.mark.parametrize("start", [0.0, 0.03])
def test_periodic_spline_interpolates_and_is_periodic(start):
    rng = np.random.default_rng(5)
    tau = start + np.sort(rng.uniform(0, 0.96, 20))
    tau[0] = start
    values = 0.8 * np.sin(2 * np.pi * tau) + 0.1 * rng.normal(size=20)
    sp = PeriodicSpline(tau=tuple(tau), values=tuple(values))
    np.testing.assert_allclose(sp.evaluate(tau)[0], values, atol=1e-13)
    np.testing.assert_allclose(sp.evaluate(tau + 1.0)[0], values, atol=1e-12)
    np.testing.assert_allclose(sp.evaluate(tau - 2.0)[0], values, atol=1e-12)
    eps = 1e-7
    for wrap in (start, 1.0, 1.0 + start):  # the wrap point and tau = 1
        lo, hi = sp.evaluate(np.array([wrap - eps])), sp.evaluate(np.array([wrap + eps]))
        for k, tol in ((0, 1e-5), (1, 1e-4), (2, 1e-2)):
            assert lo[k][0] == pytest.approx(hi[k][0], abs=tol)
    # derivatives consistent with finite differences of the value
    x = np.linspace(0.01, 0.99, 31)
    np.testing.assert_allclose(sp.evaluate(x)[1], _d4(lambda y: sp.evaluate(y)[0], x, 1e-6),
                               atol=1e-5)


def test_periodic_spline_approximates_smooth_function():
    tau = np.arange(64) / 64
    sp = PeriodicSpline(tau=tuple(tau), values=tuple(np.sin(2 * np.pi * tau)))
    x = np.linspace(0, 1, 301)
    v, d1, d2 = sp.evaluate(x)
    w = 2 * np.pi
    np.testing.assert_allclose(v, np.sin(w * x), atol=1e-5)
    np.testing.assert_allclose(d1, w * np.cos(w * x), atol=1e-3)
    np.testing.assert_allclose(d2, -w * w * np.sin(w * x), atol=0.5)


# --------------------------------------------------------------------------
# Presets and the feathering convention
# --------------------------------------------------------------------------

#: Table 2 of Nakata, Liu & Bomphrey (2015), typed here independently of the module
PAPER_TABLE2 = {"a_p": 1.0472, "a_f0": 0.0074, "a_f1": -0.243, "a_f2": 0.0009,
                "a_f3": -0.0898, "b_f1": -1.163, "b_f2": 0.0061, "b_f3": 0.0141, "f": 24.24}


def _alpha_table2(t: np.ndarray) -> np.ndarray:
    p, w = PAPER_TABLE2, 2 * np.pi * PAPER_TABLE2["f"]
    return p["a_f0"] + sum(p[f"a_f{i}"] * np.cos(i * w * t) + p[f"b_f{i}"] * np.sin(i * w * t)
                           for i in (1, 2, 3))


def test_table2_numbers_and_convention():
    assert TABLE2 == PAPER_TABLE2
    k = preset("table2")
    assert k.frequency == 24.24
    assert k.stroke_plane_angle == 0.0  # horizontal stroke plane
    t = np.linspace(0, k.period, 101)
    s = k.evaluate(t)
    np.testing.assert_allclose(s.angles[0], 1.0472 * np.cos(2 * np.pi * 24.24 * t), atol=1e-14)
    np.testing.assert_array_equal(s.angles[1], 0.0)
    np.testing.assert_allclose(s.angles[2], np.pi / 2 - _alpha_table2(t), atol=1e-14)
    # peak-to-peak stroke amplitude 120 deg (paper §4)
    assert 2 * 1.0472 == pytest.approx(math.radians(120), abs=1e-4)


def _mid_half_strokes(n: int = 61) -> tuple[np.ndarray, np.ndarray]:
    """tau in the middle 60 % of each half-stroke for phi = A cos(2 pi tau)."""
    return np.linspace(0.1, 0.4, n), np.linspace(0.6, 0.9, n)


@pytest.mark.parametrize("name", ["table2", "hawkmoth-hover"])
def test_same_leading_edge_in_both_half_strokes(name):
    k = preset(name)
    for tau in _mid_half_strokes():
        vx = k.evaluate(tau / k.frequency).angular_velocity[:, 1]  # v_x = omega_y
        assert np.all(vx > 0), f"{name}: +x edge must lead, min v_x = {vx.min()}"


def test_literal_table2_reading_alternates_leading_edge():
    """Evidence for alpha_eq21 = pi/2 - alpha_table2: read literally (alpha =
    alpha_table2 in eq 2.1) the chordwise velocity changes sign between
    half-strokes, i.e. the leading edge alternates, which the paper excludes."""
    p = PAPER_TABLE2
    literal = WingKinematics(
        frequency=p["f"], stroke_plane_angle=0.0,
        positional=FourierSeries(a0=0.0, a=(p["a_p"],), b=(0.0,)),
        elevation=FourierSeries(a0=0.0),
        feathering=FourierSeries(a0=p["a_f0"], a=(p["a_f1"], p["a_f2"], p["a_f3"]),
                                 b=(p["b_f1"], p["b_f2"], p["b_f3"])))
    down, up = _mid_half_strokes()
    vx_down = literal.evaluate(down / p["f"]).angular_velocity[:, 1]
    vx_up = literal.evaluate(up / p["f"]).angular_velocity[:, 1]
    assert np.all(vx_down < 0) and np.all(vx_up > 0)


def test_hawkmoth_hover_table1():
    k = preset("hawkmoth-hover")
    assert k.frequency == 26.1  # Table 1
    phi = k.evaluate(np.linspace(0, k.period, 2001)).angles[0]
    assert phi.max() - phi.min() == pytest.approx(2.0, abs=1e-9)  # Table 1: 2 rad


def _midstroke_aoa_deg(k: WingKinematics) -> np.ndarray:
    w = k.evaluate(np.array([0.25, 0.75]) / k.frequency).angular_velocity
    vx, vy = w[:, 1], -w[:, 0]
    return np.degrees(np.arctan2(np.abs(vy), np.abs(vx)))


def test_hover_midstroke_aoa_without_elevation():
    """With a planar stroke, the geometric AoA at mid half-stroke is the 35 deg
    parameter (the 9-harmonic projection of the waveform costs < 1 deg)."""
    k = hover_kinematics(HoverParameters(elevation_amplitude=0.0))
    np.testing.assert_allclose(_midstroke_aoa_deg(k), 35.0, atol=1.0)


def test_hawkmoth_hover_midstroke_geometric_aoa():
    np.testing.assert_allclose(_midstroke_aoa_deg(preset("hawkmoth-hover")), 35.0, atol=1.0)


def test_variant_family_has_29_distinct_cases():
    fam = list(variant_family())
    assert len(fam) == 29
    assert len({k.name for k in fam}) == 29
    tau = np.linspace(0, 1, 50, endpoint=False)
    sigs = set()
    for k in fam:
        s = k.evaluate(tau / k.frequency)
        sig = np.concatenate([np.concatenate(s.angles), np.concatenate(s.rates)])
        sigs.add(tuple(np.round(sig, 9)))
    assert len(sigs) == 29


# --------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------


def test_unknown_preset_names_it():
    with pytest.raises(InputError, match="no-such-insect"):
        preset("no-such-insect")


@pytest.mark.parametrize("make", [
    lambda: FourierSeries(a0=30.0),
    lambda: FourierSeries(a0=0.0, a=(60.0,), b=(0.0,)),
    lambda: PeriodicSpline(tau=(0.0, 0.25, 0.5, 0.75), values=(0.0, 45.0, 0.0, -45.0)),
    lambda: WingKinematics(frequency=25.0, stroke_plane_angle=15.0,
                           positional=FourierSeries(a0=0.0), elevation=FourierSeries(a0=0.0),
                           feathering=FourierSeries(a0=0.0)),
])
def test_degrees_rejected(make):
    with pytest.raises(InputError, match="degrees"):
        make()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_coefficients_rejected(bad):
    with pytest.raises(InputError, match="non-finite"):
        FourierSeries(a0=bad)
    with pytest.raises(InputError, match="non-finite"):
        FourierSeries(a0=0.0, a=(0.1,), b=(bad,))
    with pytest.raises(InputError, match="non-finite"):
        PeriodicSpline(tau=(0.0, 0.25, 0.5, 0.75), values=(0.0, bad, 0.0, 0.1))


@pytest.mark.parametrize("f", [0.0, -24.0, math.nan, math.inf])
def test_bad_frequency_rejected(f):
    z = FourierSeries(a0=0.0)
    with pytest.raises(InputError, match="frequency"):
        WingKinematics(frequency=f, stroke_plane_angle=0.0, positional=z, elevation=z,
                       feathering=z)


def test_mismatched_harmonics_rejected():
    with pytest.raises(InputError, match="same number"):
        FourierSeries(a0=0.0, a=(0.1, 0.2), b=(0.1,))


def test_compiled_state_equals_numpy_eq21_functions():
    """KinematicState uses a compiled kernel; it must equal the readable eq 2.1/2.2
    functions (themselves tested against elementary rotations and finite differences)."""
    from mjflap.core.kinematics import (
        angular_acceleration_wing,
        angular_velocity_wing,
        rotation_wing_to_global,
    )

    rng = np.random.default_rng(7)
    kin = replace(preset("hawkmoth-hover"), stroke_plane_angle=0.3)
    state = kin.evaluate(rng.uniform(0, 0.1, 200))
    np.testing.assert_allclose(
        state.rotation, rotation_wing_to_global(0.3, *state.angles), atol=1e-14)
    np.testing.assert_allclose(
        state.angular_velocity, angular_velocity_wing(state.angles, state.rates), atol=1e-9)
    np.testing.assert_allclose(
        state.angular_acceleration,
        angular_acceleration_wing(state.angles, state.rates, state.accelerations), rtol=1e-12,
        atol=1e-6)
    uniform = kin.sample(64, 2)
    direct = kin.evaluate(uniform.time)
    for a, b in zip(uniform.angles + uniform.rates + uniform.accelerations,
                    direct.angles + direct.rates + direct.accelerations, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)
