"""mjflap wings on any MuJoCo model: plugins, load sensors and servos on a :class:`mujoco.MjSpec`.

:func:`attach` puts, on a user's model, everything that makes two wings flap
and feel CIQSM aerodynamics under plain ``mj_step``: an ``mjflap.wing``
instance on each wing body (loads added to ``qfrc_passive``, 42 sensor values
each, :func:`mjflap.sim.plugin.wing_sensors`), three servos per wing hinge
(position ``J``, velocity ``J_vel``, torque ``J_ff``) and the
``mjflap.kinematics`` instance driving them from a packed Fourier series
(:func:`kinematics_series`; changeable at run time with
:func:`mjflap.sim.plugin.set_kinematics`).

What the user's model must provide, per wing (:class:`WingMount`):

* a wing body whose frame is the eq 2.1 wing frame of Nakata, Liu & Bomphrey
  (2015): origin at the pivot, x chordwise toward the leading edge, y normal to
  the wing, z along the span; for the left wing of a mirror-symmetric insect,
  the mirror image of the right one (``mirror=True``: x and z as on the right,
  y flipped so the frame stays right-handed);
* a site at the pivot (on the wing body or its parent);
* three hinges moving the wing: stroke (phi), deviation (theta), feathering
  (alpha), the feathering one about the wing's span axis z (-z on a mirrored
  left wing, so that equal angles give a mirror motion).

The same in plain MJCF (load :func:`mjflap.sim.plugin.plugin_library` first;
config keys and layouts: ``mjflap/plugin/README.md``)::

    <extension>
      <plugin plugin="mjflap.wing">
        <instance name="aero_right">
          <config key="coefficients" value="bem"/>
          <config key="force" value="... 9 numbers ..."/>
          <config key="torque" value="... 18 numbers ..."/>
          <config key="r" value="... strip radii [m] ..."/>
          <config key="chord" value="... strip chords [m] ..."/>
          <config key="dr" value="... strip widths [m] ..."/>
          <config key="mirror" value="0"/>
          <config key="pivot" value="pivot_right"/>
          <config key="feathering" value="pitch_right"/>
        </instance>
      </plugin>
      <plugin plugin="mjflap.kinematics">
        <instance name="kinematics">
          <config key="numeric" value="mjflap_kinematics"/>
          <config key="actuators" value="... 18 actuator names ..."/>
        </instance>
      </plugin>
    </extension>
    <worldbody> ... <body name="wing_right" ...>
                      <plugin instance="aero_right"/> ... </body> ... </worldbody>
    <sensor><plugin name="aero_right" instance="aero_right"/></sensor>
    <custom><numeric name="mjflap_kinematics" size="..." data="H same series..."/></custom>

(:func:`mjflap.sim.plugin.wing_config` prints the config values of a
coefficient set; ``models/hawkmoth.xml`` is a complete example.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from mjflap.core.coefficients import CoefficientSet
from mjflap.core.kinematics import FourierSeries, WingKinematics
from mjflap.errors import InputError
from mjflap.sim import plugin
from mjflap.sim.actuation import SERIES_C0, SERIES_COEF, SERIES_FREQ, Actuation, series_size
from mjflap.sim.model import build_xml
from mjflap.sim.morphology import Morphology

__all__ = ["SERVO_DAMPING_RATIO", "WingMount", "attach", "kinematics_series", "packaged_xml"]

#: damping ratio of the attached servos (critically damped would be 1)
SERVO_DAMPING_RATIO = 0.7


@dataclass(frozen=True)
class WingMount:
    """Where a wing sits on a user's model (names of its elements).

    Parameters
    ----------
    body : str
        The wing body (eq 2.1 wing frame, see the module doc).
    pivot : str
        Site at the pivot.
    joints : tuple of 3 str
        Stroke (phi), deviation (theta) and feathering (alpha) hinges.
    mirror : bool
        The wing is the mirror image of a right wing (a left wing).
    name : str
        Name of its ``mjflap.wing`` instance and load sensor.
    """

    body: str
    pivot: str
    joints: tuple[str, str, str]
    mirror: bool
    name: str


def kinematics_series(right: WingKinematics, left: WingKinematics | None = None
                      ) -> tuple[np.ndarray, bool]:
    """Pack Fourier wing kinematics (eq 4.1 form) into a kinematics-plugin series.

    Without feedforward torques (their entries are zero; servos alone track).
    :attr:`mjflap.sim.actuation.Actuation.series` adds them for mjflap's own
    models.

    Parameters
    ----------
    right : WingKinematics
        Kinematics of the right wing (all three angles :class:`FourierSeries`).
    left : WingKinematics, optional
        Of the left wing; default the same angles (mirror motion).

    Returns
    -------
    series : ndarray
        Layout :data:`mjflap.sim.actuation.SERIES_FREQ` (angles [rad]).
    same_sides : bool
        Both sides are equal.
    """
    sides = (right, left or right)
    for k in sides:
        if not isinstance(k, WingKinematics):
            raise InputError(f"kinematics_series: need WingKinematics, got {type(k)}")
        for s in (k.positional, k.elevation, k.feathering):
            if not isinstance(s, FourierSeries):
                raise InputError(f"kinematics_series: kinematics {k.name!r} has a non-Fourier "
                                 "angle; only Fourier series run inside MuJoCo")
    nh = max(max(len(s.a) for s in (k.positional, k.elevation, k.feathering)) for k in sides)
    nh = max(nh, 1)
    series = np.zeros(series_size(nh))
    c0 = series[SERIES_C0:SERIES_COEF].reshape(2, 3, 2)
    coef = series[SERIES_COEF:].reshape(2, nh, 3, 4)
    for s, k in enumerate(sides):
        series[SERIES_FREQ + s] = k.frequency
        for j, a in enumerate((k.positional, k.elevation, k.feathering)):
            c0[s, j, 0] = a.a0
            coef[s, :len(a.a), j, 0] = a.a
            coef[s, :len(a.b), j, 1] = a.b
    same = left is None or bool(np.array_equal(series[[0]], series[[1]])
                                and np.array_equal(c0[0], c0[1])
                                and np.array_equal(coef[0], coef[1]))
    return series, same


def _servo(spec: mujoco.MjSpec, joint: str, kind: str, gain: float) -> str:
    name = {"pos": joint, "vel": f"{joint}_vel", "ff": f"{joint}_ff"}[kind]
    act = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    if kind == "pos":
        act.set_to_position(kp=gain)
    elif kind == "vel":
        act.set_to_velocity(kv=gain)
    else:
        act.set_to_motor()
    return name


def attach(spec: mujoco.MjSpec, coeffs: CoefficientSet, right: WingMount, left: WingMount, *,
           kinematics: WingKinematics | None = None, servo_frequency: float | None = None,
           damping_ratio: float = SERVO_DAMPING_RATIO, strips: int = plugin.WING_STRIPS,
           wind: Sequence[float] = (0.0, 0.0, 0.0), still: bool = False) -> None:
    """Put mjflap wings (plugins, load sensors, servos, kinematics) on a user's model.

    Servo gains per hinge: ``kp = I w^2``, ``kv = 2 zeta I w`` with I the
    hinge's diagonal mass-matrix entry at qpos0 (``dof_M0``: inertia of what it
    moves about its axis, armature included) and ``w = 2 pi servo_frequency``.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The user's model (edited in place; compiled once here for the gains).
    coeffs : CoefficientSet
        Dimensional coefficients of the wing (its planform and air density).
    right, left : WingMount
        The two wings (``left.mirror`` normally True).
    kinematics : WingKinematics, optional
        Fourier kinematics the servos track (:func:`kinematics_series`, both
        wings the same angles); default none: controls zero until
        :func:`mjflap.sim.plugin.set_kinematics` or the numeric is written.
    servo_frequency : float, optional
        Servo natural frequency [Hz]; default 5x the wingbeat frequency (or
        500 Hz without kinematics).
    damping_ratio : float
        Servo damping ratio zeta.
    strips : int
        Planform strips of the wing plugins.
    wind : sequence of 3 float
        Initial wind, world frame [m/s].
    still : bool
        Still-air lumped forms while the wind is zero (a held body only).
    """
    mounts = (right, left)
    for w in mounts:
        if not isinstance(w, WingMount):
            raise InputError(f"attach: wings must be WingMount, got {type(w)}")
    freq = servo_frequency or (5.0 * kinematics.frequency if kinematics else 500.0)
    if not (math.isfinite(freq) and freq > 0):
        raise InputError(f"attach: servo_frequency must be > 0 Hz, got {servo_frequency!r}")
    plugin.load_plugins()
    model = spec.compile()  # for the hinges' inertia (dof_M0)
    joints = [j for w in mounts for j in w.joints]
    gains = []
    for j in joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if jid < 0 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
            raise InputError(f"attach: {j!r} is not a hinge of the model")
        inertia = float(model.dof_M0[model.jnt_dofadr[jid]])
        om = 2.0 * math.pi * freq
        gains.append((inertia * om * om, 2.0 * damping_ratio * inertia * om))
    names = [_servo(spec, j, "pos", g[0]) for j, g in zip(joints, gains, strict=True)]
    names += [_servo(spec, j, "vel", g[1]) for j, g in zip(joints, gains, strict=True)]
    names += [_servo(spec, j, "ff", 0.0) for j in joints]
    series, same = kinematics_series(kinematics) if kinematics else (None, True)
    harmonics = max(plugin.KINEMATICS_HARMONICS, (series.size - 14) // 24 if series is not None
                    else 0)
    plugin.add_flapping(spec, coeffs, [(w.body, w.name, w.pivot, w.joints[2], w.mirror)
                                       for w in mounts], names, still=still, strips=strips,
                        wind=wind, series=series, same_sides=same, harmonics=harmonics)


def packaged_xml(morph: Morphology, *, free: bool = True,
                 coeffs: CoefficientSet | None = None) -> str:
    """MJCF of an mjflap insect that flaps under plain ``mj_step`` (``models/hawkmoth.xml``).

    :func:`mjflap.sim.model.build_xml` with the kinematics plugin's series set
    to the morphology's hover kinematics and their inverse-dynamics
    feedforward (:class:`mjflap.sim.actuation.Actuation`, fitted on the same
    model without the plugins, so without aerodynamics).

    Parameters
    ----------
    morph : Morphology
        The insect.
    free : bool, default True
        False: the thorax welded to the world.
    coeffs : CoefficientSet, optional
        Coefficients of the wing plugins (default BEM, :func:`mjflap.sim.model.build_spec`).

    Returns
    -------
    str
        The MJCF document.
    """
    bare = mujoco.MjModel.from_xml_string(build_xml(morph, free=free, plugins=False))
    act = Actuation(bare, morph.hover_kinematics)
    return build_xml(morph, free=free, coeffs=coeffs, series=np.array(act.series),
                     same_sides=act.same_sides)
