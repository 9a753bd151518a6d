"""mjflap.attach on a model that is not mjflap's: a RoboBee-like two-wing robot.

About 80 mg, 15 mm wings flapping at 120 Hz (Ma, Chirarattananon, Fuller &
Wood 2013, Science 340, 603: 80 mg, 120 Hz; wing length ~15 mm), built here
with MjSpec under its own names; :func:`mjflap.sim.attach.attach` adds the
plugins, sensors and servos. Truths: it flaps on the prescribed stroke under
plain ``mj_step``, its held-body mean lift is that of the standalone
quasi-steady core on the same kinematics, and free it climbs against gravity.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from mjflap.constants import AIR_DENSITY, GRAVITY
from mjflap.core import aero
from mjflap.core.coefficients import bem
from mjflap.core.kinematics import preset
from mjflap.core.wing import hawkmoth_planform
from mjflap.sim import plugin
from mjflap.sim.attach import WingMount, attach
from mjflap.sim.model import MIRROR, P_WING
from mjflap.sim.morphology import M_MAP

BODY_MASS = 78e-6  # kg (two 1 mg wings: 80 mg in all)
WING_MASS = 1e-6  # kg
WING_LENGTH = 15e-3  # m
FREQUENCY = 120.0  # Hz
PIVOT_Y = 1.5e-3  # m, each side of the body axis
#: mean chord of the hawkmoth planform scaled to 15 mm [m]. The wing's pitch
#: inertia about the feathering axis (4.7e-12 kg m^2 + armature) is ~4x the
#: pitch added inertia of its BEM set (1.3e-12): the explicit (lagged) added
#: mass of the plugin is unstable when they are comparable (a 4 mm plate
#: centred on the axis, 1.4e-12, diverges in 1 ms)
CHORD = 5.7e-3


def _quat(mat: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat).ravel())
    return q.tolist()


def robobee_spec(free: bool) -> mujoco.MjSpec:
    """Body (box), two wing bodies in the eq 2.1 wing frame (horizontal stroke plane)."""
    spec = mujoco.MjSpec()
    spec.modelname = "robobee"
    spec.compiler.degree = False
    spec.option.timestep = 2e-5
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    body = spec.worldbody.add_body(name="bee", pos=[0, 0, 0.05])
    if free:
        body.add_freejoint(name="bee_root")
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[1e-3, 1e-3, 6e-3], mass=BODY_MASS,
                  contype=0, conaffinity=0)
    rest = M_MAP @ P_WING  # wing frame at zero angles -> world (span along -y)
    sides = {"r": (rest, -PIVOT_Y, (0, 1, 0), (1, 0, 0), (0, 0, 1)),
             "l": (MIRROR @ rest @ MIRROR, PIVOT_Y, (0, 1, 0), (-1, 0, 0), (0, 0, -1))}
    for s, (rot, y, a_stroke, a_dev, a_pitch) in sides.items():
        body.add_site(name=f"hinge_{s}", pos=[0, y, 0])
        wing = body.add_body(name=f"blade_{s}", pos=[0, y, 0], quat=_quat(rot))
        for j, axis in (("flap", a_stroke), ("dev", a_dev), ("rot", a_pitch)):
            wing.add_joint(name=f"{j}_{s}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(axis),
                           armature=5e-13)
        # a uniform plate of the planform's mean chord behind the feathering axis,
        # as the planform lies (its mid-chord line is ~1.4 mm behind the axis)
        wing.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[CHORD / 2, 2e-5, WING_LENGTH / 2],
                      pos=[-1.4e-3, 0, WING_LENGTH / 2], mass=WING_MASS, contype=0,
                      conaffinity=0)
    return spec


@pytest.fixture(scope="module")
def setup():
    planform = hawkmoth_planform().scaled(WING_LENGTH / hawkmoth_planform().length, "robobee")
    coeffs = bem(planform, AIR_DENSITY)
    # the hawkmoth's hover kinematics at 120 Hz, in the robot's horizontal stroke plane
    kin = dataclasses.replace(preset("hawkmoth-hover"), frequency=FREQUENCY,
                              stroke_plane_angle=0.0, name="robobee")
    return coeffs, kin


def _attached(setup, free: bool) -> tuple[mujoco.MjModel, mujoco.MjData]:
    coeffs, kin = setup
    spec = robobee_spec(free)
    mounts = [WingMount(body=f"blade_{s}", pivot=f"hinge_{s}",
                        joints=(f"flap_{s}", f"dev_{s}", f"rot_{s}"), mirror=s == "l",
                        name=f"aero_{s}") for s in ("r", "l")]
    attach(spec, coeffs, *mounts, kinematics=kin, still=not free, servo_frequency=20 * FREQUENCY)
    model = spec.compile()
    data = mujoco.MjData(model)
    # start the wings on the reference (angles and rates at t = 0)
    state = kin.evaluate(np.array([0.0]))
    for s in ("r", "l"):
        for j, a, r in zip(("flap", "dev", "rot"), state.angles, state.rates, strict=True):
            jnt = model.joint(f"{j}_{s}")
            data.qpos[jnt.qposadr[0]] = a[0]
            data.qvel[jnt.dofadr[0]] = r[0]
    mujoco.mj_forward(model, data)
    plugin.prime_wings(model, data)
    return model, data


def test_attach_adds_plugins_sensors_servos(setup):
    model, _ = _attached(setup, free=True)
    assert list(plugin.wing_instances(model)) == ["aero_r", "aero_l"]
    assert list(plugin.wing_sensors(model)) == ["aero_r", "aero_l"]
    assert model.nu == 18
    assert model.body_subtreemass[1] == pytest.approx(80e-6, rel=1e-9)


def test_robobee_flaps_and_lifts_when_held(setup):
    """Held body, 4 wingbeats of plain mj_step: the stroke follows the reference
    and the mean lift of the last 3 equals the standalone tethered core's (the
    body is held, the pivots are at rest: the same eq 2.6 loads; measured
    3.246 vs 3.210 mN, 1.1 %, the servos tracking within 0.28 deg without
    feedforward), four times the robot's weight."""
    coeffs, kin = setup
    model, data = _attached(setup, free=False)
    n = int(round(1.0 / (FREQUENCY * model.opt.timestep)))
    sl = plugin.wing_sensors(model)
    lift, track = [], 0.0
    flap = model.joint("flap_r")
    for k in range(4 * n):
        mujoco.mj_step(model, data)
        if k >= n:
            lift.append(sum(data.sensordata[sl[w]][2] for w in sl))
        ref = kin.evaluate(np.array([data.time])).angles[0][0]
        track = max(track, abs(data.qpos[flap.qposadr[0]] - ref))
    assert all(w.number == 0 for w in data.warning)
    assert track < np.radians(3.0)
    _, res = aero.tethered(coeffs, kin, samples=2000)
    expected = (M_MAP @ res.force.mean(0))[2]  # both wings
    assert np.mean(lift) == pytest.approx(expected, rel=0.02)
    assert np.mean(lift) > 80e-6 * GRAVITY  # more than its weight


def test_robobee_climbs_when_free(setup):
    """Free from rest: 4 wingbeats of plain mj_step lift it (measured: 14.7 mm
    up in 33 ms, 0.91 m/s, as (3.2 mN - weight) / 80 mg predicts)."""
    model, data = _attached(setup, free=True)
    z0 = data.qpos[2]
    n = int(round(4.0 / (FREQUENCY * model.opt.timestep)))
    mujoco.mj_step(model, data, nstep=n)
    assert all(w.number == 0 for w in data.warning)
    assert data.qpos[2] > z0
