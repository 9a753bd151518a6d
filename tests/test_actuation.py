"""Prescribed-kinematics tracking through actuator forces (no qpos writes).

The controls of :class:`Actuation` alone, on the model without mjflap's
plugins (no aerodynamics, and no kinematics plugin overwriting the controls
inside mj_step): ``_bare`` models."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjflap.core.kinematics import PeriodicSpline, WingKinematics, preset
from mjflap.errors import InputError
from mjflap.sim import model as M
from mjflap.sim.actuation import (
    FEEDFORWARD_HARMONICS,
    FEEDFORWARD_TOLERANCE,
    Actuation,
    feedforward_harmonics,
    fourier_controls,
)
from mjflap.sim.morphology import hawkmoth_morphology


def _bare(free: bool = True) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(M.build_xml(hawkmoth_morphology(), free=free,
                                                      plugins=False))


def track(kin: WingKinematics, *, free: bool, disturb: bool, wingbeats: int = 4):
    """RMS tracking error per joint [deg] over wingbeats 2..wingbeats."""
    model = _bare(free)
    act = Actuation(model, kin)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    act.reset(data, 0.0)
    wings = [model.body("wing_right").id, model.body("wing_left").id]
    steps = int(round(wingbeats * kin.period / model.opt.timestep))
    err = np.zeros((steps, 6))
    time = np.zeros(steps)
    for i in range(steps):
        act.apply(data)
        if disturb:
            # representative aerodynamic torque: ~8 mN at ~25 mm -> 2e-4 N m about
            # the stroke axis, 2e-5 N m about the pitch axis, at the wingbeat frequency
            w = 2 * math.pi * kin.frequency * data.time
            for b in wings:
                rot = data.xmat[b].reshape(3, 3)
                data.xfrc_applied[b, 3:] = (2e-4 * math.sin(w) * rot[:, 1]
                                            + 2e-5 * math.cos(w) * rot[:, 2])
        mujoco.mj_step(model, data)
        q, _ = act.targets(data.time)
        err[i] = data.qpos[act.qpos_adr] - q
        time[i] = data.time
    assert all(w.number == 0 for w in data.warning)
    sel = time > kin.period
    return np.degrees(np.sqrt(np.mean(err[sel] ** 2, axis=0))), data


@pytest.mark.parametrize("name", ["hawkmoth-hover", "table2"])
@pytest.mark.parametrize("free", [False, True])
@pytest.mark.parametrize("disturb", [False, True])
def test_tracking_within_0p1_deg(name, free, disturb):
    rms, data = track(preset(name), free=free, disturb=disturb)
    assert np.all(rms <= 0.1), rms
    if free:  # the body really is free: it falls and is shaken by the wings
        assert data.qpos[2] < 0.1 - 0.05
        assert np.any(np.abs(data.qvel[3:6]) > 0.0)


def test_wing_reaction_moves_free_body():
    """Asymmetric flapping (left wing still) must rotate the free body."""
    model = _bare()
    kin = preset("hawkmoth-hover")
    still = WingKinematics(frequency=kin.frequency, stroke_plane_angle=kin.stroke_plane_angle,
                           positional=type(kin.positional)(a0=0.0),
                           elevation=type(kin.elevation)(a0=0.0),
                           feathering=type(kin.feathering)(a0=kin.feathering.a0))
    act = Actuation(model, kin, still)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    act.reset(data)
    for _ in range(200):
        act.apply(data)
        mujoco.mj_step(model, data)
    assert np.linalg.norm(data.qvel[3:6]) > 1e-2


def test_left_defaults_to_mirror_and_targets_match_kinematics():
    model = _bare()
    kin = preset("hawkmoth-hover")
    act = Actuation(model, kin)
    t = np.linspace(0, 2 * kin.period, 37)
    state = kin.evaluate(t)
    for i, ti in enumerate(t):
        q, qd = act.targets(ti)
        ref_q = [a[i] for a in state.angles]
        ref_qd = [a[i] for a in state.rates]
        np.testing.assert_allclose(q, ref_q * 2, atol=1e-11)
        np.testing.assert_allclose(qd, ref_qd * 2, atol=1e-8)


def test_apply_writes_ctrl_layout():
    model = _bare()
    act = Actuation(model, preset("table2"))
    data = mujoco.MjData(model)
    act.apply(data, 0.013)
    out = act.evaluate(0.013)
    for row, names in enumerate((M.POSITION_ACTUATORS, M.VELOCITY_ACTUATORS,
                                 M.FEEDFORWARD_ACTUATORS)):
        ids = [model.actuator(n).id for n in names]
        np.testing.assert_array_equal(data.ctrl[ids], out[row])


def test_feedforward_equals_inverse_dynamics():
    """On the reference with the body held, ff torque == mj_inverse."""
    model = _bare(False)
    kin = preset("hawkmoth-hover")
    act = Actuation(model, kin)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    for t in (0.003, 0.011, 0.029):
        st = kin.evaluate(np.array([t]))
        data.qpos[:] = np.r_[[a[0] for a in st.angles] * 2]
        data.qvel[:] = np.r_[[a[0] for a in st.rates] * 2]
        data.qacc[:] = np.r_[[a[0] for a in st.accelerations] * 2]
        mujoco.mj_inverse(model, data)
        ff = act.evaluate(t)[2]
        scale = np.max(np.abs(data.qfrc_inverse))
        np.testing.assert_allclose(ff, data.qfrc_inverse, atol=1e-4 * scale)


def test_spline_kinematics_slow_path():
    model = _bare()
    kin = preset("hawkmoth-hover")
    tau = np.arange(64) / 64
    st = kin.evaluate(tau / kin.frequency)
    spline = WingKinematics(
        frequency=kin.frequency, stroke_plane_angle=kin.stroke_plane_angle,
        positional=PeriodicSpline(tau=tuple(tau), values=tuple(st.angles[0])),
        elevation=PeriodicSpline(tau=tuple(tau), values=tuple(st.angles[1])),
        feathering=PeriodicSpline(tau=tuple(tau), values=tuple(st.angles[2])))
    act = Actuation(model, spline)
    assert not act.fast
    q, _ = act.targets(0.01)
    ref = spline.evaluate(np.array([0.01]))
    np.testing.assert_allclose(q[:3], [a[0] for a in ref.angles], atol=1e-12)


def test_bad_arguments():
    model = _bare()
    with pytest.raises(InputError, match="kinematics_right"):
        Actuation(model, "table2")


@pytest.mark.parametrize("name,harmonics", [("hawkmoth-hover", 24), ("table2", 14)])
def test_truncated_feedforward_still_equals_inverse_dynamics(name, harmonics):
    """The feedforward keeps the fewest harmonics within FEEDFORWARD_TOLERANCE of
    its samples (fewer than the 32 of the full series: less work per step); judged
    against mj_inverse off the fit samples, densely over a wingbeat."""
    model = _bare(False)
    kin = preset(name)
    act = Actuation(model, kin)
    assert act.feedforward_harmonics == harmonics < FEEDFORWARD_HARMONICS
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    worst = 0.0
    for t in (np.arange(97) + 0.37) * kin.period / 97:
        st = kin.evaluate(np.array([t]))
        data.qpos[:] = np.r_[[a[0] for a in st.angles] * 2]
        data.qvel[:] = np.r_[[a[0] for a in st.rates] * 2]
        data.qacc[:] = np.r_[[a[0] for a in st.accelerations] * 2]
        mujoco.mj_inverse(model, data)
        err = np.abs(act.evaluate(t)[2] - data.qfrc_inverse).max()
        worst = max(worst, err / np.abs(data.qfrc_inverse).max())
    # measured 1.2e-5 (hawkmoth-hover), 7e-6 (table2); 32 harmonics: 4e-8
    assert worst <= 3 * FEEDFORWARD_TOLERANCE


def test_feedforward_harmonics_selection():
    n = 256
    th = 2 * np.pi * np.arange(n) / n
    tau = np.stack([1.0 + np.cos(th) + 1e-3 * np.sin(3 * th), 0.5 * np.sin(2 * th),
                    np.zeros(n)], -1)
    spec = np.fft.rfft(tau, axis=0) / n
    ab = np.stack([2 * spec[1:9].real, -2 * spec[1:9].imag], -1)
    assert feedforward_harmonics(tau, spec[0].real, ab, 1e-2) == 2
    assert feedforward_harmonics(tau, spec[0].real, ab, 1e-5) == 3
    assert feedforward_harmonics(tau, spec[0].real, ab, 0.0) == 8  # capped


def test_mirror_sides_evaluated_once_equal_both_sides_evaluated():
    model = _bare()
    kin = preset("hawkmoth-hover")
    act = Actuation(model, kin)
    assert act.same_sides
    for t in (0.0, 0.0123, 0.0371):
        out = np.zeros((3, 6))
        fourier_controls(t, act.series, act.harmonics, False, out)
        np.testing.assert_array_equal(act.evaluate(t), out)
    other = Actuation(model, kin, preset("table2"))
    assert not other.same_sides
    q, _ = other.targets(0.01)
    ref = preset("table2").evaluate(np.array([0.01]))
    np.testing.assert_allclose(q[3:], [a[0] for a in ref.angles], atol=1e-11)
