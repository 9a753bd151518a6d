"""MuJoCo model of a flapping insect, generated from a :class:`Morphology`.

The model is built with :class:`mujoco.MjSpec` (:func:`build_spec`) and written
to MJCF by :func:`build_xml`; ``models/hawkmoth.xml`` is that output for
:func:`hawkmoth_morphology` (``scripts/build_models.py`` regenerates it).

Kinematic tree (names are module constants)::

    thorax (free joint "root"; sites "imu", "body_axis")
      stroke_plane_right  (fixed; site "pivot_right")
        wing_right        (hinges stroke_right, deviation_right, pitch_right)
      stroke_plane_left   (fixed; site "pivot_left")
        wing_left         (hinges stroke_left, deviation_left, pitch_left)

Frames and the eq 2.1 relation (Nakata, Liu & Bomphrey 2015):

* MuJoCo world: x forward, y left, z up; gravity -9.81 m/s^2 along z.
* Thorax frame: origin at the body's centre of mass; it is LEVEL (x forward and
  horizontal, z up) when the insect holds its hover attitude, so the ``hover``
  keyframe has the identity root quaternion. The body's long axis is pitched
  nose-up by ``body_angle`` in this frame (site ``body_axis`` carries the
  long-axis frame: x toward the head, z dorsal).
* Paper global frame of the right wing (X lateral right, Y forward, Z up)
  maps onto MuJoCo by ``M_MAP``: X -> -y, Y -> +x, Z -> +z.
* ``stroke_plane_right`` has thorax-relative rotation ``M_MAP R_X(theta_sp)``
  (paper global frame tilted by the stroke-plane angle, its origin the pivot);
  ``wing_right`` has rest rotation ``P`` (eq 2.1 permutation) relative to it and
  three hinges, in this order, about the wing-frame axes
  stroke +y (phi), deviation +x (theta), pitch +z (alpha). MuJoCo composes the
  hinges of one body intrinsically, so with the thorax at hover attitude::

      R_wing_right = M_MAP R_X(theta_sp) P R_y(phi) R_x(theta) R_z(alpha)
                   = M_MAP T_w-g(theta_sp, phi, theta, alpha)      (eq 2.1)

  using ``R_Z(phi) P = P R_y(phi)`` and ``R_Y(theta) P = P R_x(theta)``. The
  joint angles ARE phi, theta, alpha; the wing body frame IS the eq 2.1 wing
  frame (x chordwise toward the leading edge, y normal, z span, origin at the
  pivot), so aerodynamics can read ``data.xmat`` of the wing body directly.
* Left wing: the mirror image. With ``S = diag(1, -1, 1)`` (world reflection
  y -> -y) and ``D = diag(1, -1, 1)`` (wing-frame normal flip)::

      R_wing_left = S R_wing_right D

  when the left joints hold the same angles as the right ones. This needs
  stroke axis +y, deviation axis -x and pitch axis -z in the left wing frame
  (``D R_y(a) D = R_y(a)``, ``D R_x(a) D = R_x(-a)``, ``D R_z(a) D = R_z(-a)``),
  ``stroke_plane_left = S stroke_plane_right D`` and wing rest ``D P D``. The
  left wing frame has x chordwise to the leading edge and z along the span as
  on the right, and its normal y flipped so the frame stays right-handed.

Aerodynamic loads are NOT produced by MuJoCo: ``<option density="0"
viscosity="0">`` turns MuJoCo's own fluid model off so that it cannot act on the
wings (its inertia-box model would act on every body otherwise); the air
properties used by mjflap are stored as ``<custom><numeric>`` ``air_density``
and ``air_viscosity`` (read them with :func:`air_properties`) and mjflap adds the
wing loads through ``data.xfrc_applied`` (applied at the body's centre of mass,
``data.xipos``, not at the pivot).

Units: SI throughout, angles in radians.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from mjflap.constants import AIR_DENSITY, AIR_VISCOSITY, GRAVITY, PAPER_MOTH_MASS
from mjflap.core.kinematics import WingKinematics, hover_kinematics, rot_x, rot_y
from mjflap.core.wing import Planform, beta_chord, hawkmoth_planform
from mjflap.errors import InputError

# --------------------------------------------------------------------------
# Names
# --------------------------------------------------------------------------

SIDES = ("right", "left")
THORAX = "thorax"
ROOT_JOINT = "root"
WING_BODIES = {side: f"wing_{side}" for side in SIDES}
STROKE_PLANE_BODIES = {side: f"stroke_plane_{side}" for side in SIDES}
JOINT_KINDS = ("stroke", "deviation", "pitch")  # phi, theta, alpha of eq 2.1
#: The six wing hinges in the order used by :mod:`mjflap.sim.actuation`:
#: right (phi, theta, alpha), then left (phi, theta, alpha).
WING_JOINTS = tuple(f"{kind}_{side}" for side in SIDES for kind in JOINT_KINDS)
POSITION_ACTUATORS = WING_JOINTS
VELOCITY_ACTUATORS = tuple(f"{j}_vel" for j in WING_JOINTS)
FEEDFORWARD_ACTUATORS = tuple(f"{j}_ff" for j in WING_JOINTS)
PIVOT_SITES = {side: f"pivot_{side}" for side in SIDES}
IMU_SITE = "imu"
BODY_AXIS_SITE = "body_axis"
SENSORS = ("body_gyro", "body_accelerometer", "body_quat", "body_pos")
HOVER_KEY = "hover"

#: Paper global (X right, Y forward, Z up) -> MuJoCo world (x forward, y left, z up).
M_MAP = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
#: World reflection y -> -y and wing-frame normal flip (both diag(1, -1, 1)).
MIRROR = np.diag([1.0, -1.0, 1.0])
#: Eq 2.1 permutation, wing (x, y, z) -> global (Y, Z, X).
P_WING = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: Hinge axes in the wing frame, per side, in JOINT_KINDS order.
JOINT_AXES = {
    "right": ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "left": ((0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
}

AIR_DENSITY_NUMERIC = "air_density"
AIR_VISCOSITY_NUMERIC = "air_viscosity"

#: The packaged MJCF (``mjflap/models``, shipped in the wheel). The repository's
#: top-level ``models/`` folder (Menagerie style) is the source of truth;
#: ``scripts/build_models.py`` writes both and a test holds them byte-equal.
PACKAGED_MODELS = Path(__file__).resolve().parents[1] / "models"
DEFAULT_MODEL_PATH = PACKAGED_MODELS / "hawkmoth.xml"


# --------------------------------------------------------------------------
# Morphology
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Morphology:
    """Everything the generator needs to build one insect. SI units, radians.

    body_mass: mass of the body without wings [kg] (the thorax body).
    wing_mass: mass of ONE wing (fore- and hindwing moving together) [kg].
    planform: strip description of one wing (wing frame, see :mod:`mjflap.core.wing`).
    wing_thickness: plate thickness used for the inertia's out-of-plane term
        and the visual mesh [m].
    body_length, body_diameter: prolate-ellipsoid body (inertia, geoms) [m].
    pivot: right wing pivot in the body-axis frame (x toward the head, y left,
        z dorsal) relative to the centre of mass [m]; the left pivot mirrors it.
    stroke_plane_angle: theta_sp of eq 2.1 at the hover attitude [rad].
    body_angle: hover body pitch, long axis above the horizontal, nose-up [rad].
    hover_kinematics: kinematics whose t = 0 state fills the ``hover`` keyframe.
    hover_height: keyframe height of the centre of mass above the floor [m].
    timestep: simulation step [s].
    servo_frequency: natural frequency of the joint servos [Hz]; the gains are
        kp = I w^2 and kv = 2 zeta I w with I the wing's moment of inertia about
        each hinge axis at rest (see :func:`servo_gains`).
    servo_damping_ratio: zeta of the servos.
    joint_armature: armature of each hinge [kg m^2] (0 keeps the reaction
        on the body exact).
    joint_damping: viscous damping of each hinge [N m s/rad].
    """

    name: str
    body_mass: float
    wing_mass: float
    planform: Planform = field(repr=False)
    wing_thickness: float
    body_length: float
    body_diameter: float
    pivot: tuple[float, float, float]
    stroke_plane_angle: float
    body_angle: float
    hover_kinematics: WingKinematics = field(repr=False)
    hover_height: float = 0.1
    timestep: float = 1e-4
    servo_frequency: float = 1000.0
    servo_damping_ratio: float = 1.0
    joint_armature: float = 0.0
    joint_damping: float = 0.0

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", self.name):
            raise InputError(f"Morphology.name must be an identifier, got {self.name!r}")
        positive = ("body_mass", "wing_mass", "wing_thickness", "body_length", "body_diameter",
                    "timestep", "servo_frequency", "servo_damping_ratio")
        for key in positive:
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InputError(f"Morphology.{key} must be a finite number > 0, got {value!r}")
        for key in ("joint_armature", "joint_damping", "hover_height"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"Morphology.{key} must be finite and >= 0, got {value!r}")
        for key in ("stroke_plane_angle", "body_angle"):
            value = getattr(self, key)
            if not (math.isfinite(value) and abs(value) < math.pi / 2):
                raise InputError(f"Morphology.{key} must be an angle in (-pi/2, pi/2) rad, "
                                 f"got {value!r} (degrees? use math.radians)")
        pivot = tuple(float(v) for v in self.pivot)
        if len(pivot) != 3 or not all(math.isfinite(v) for v in pivot):
            raise InputError(f"Morphology.pivot must be 3 finite numbers, got {self.pivot!r}")
        if pivot[1] >= 0:
            raise InputError(f"Morphology.pivot is the RIGHT pivot and needs y < 0 "
                             f"(MuJoCo y points left), got {self.pivot!r}")
        object.__setattr__(self, "pivot", pivot)
        if not isinstance(self.planform, Planform):
            raise InputError(f"Morphology.planform must be a Planform, got {type(self.planform)}")
        if not isinstance(self.hover_kinematics, WingKinematics):
            raise InputError("Morphology.hover_kinematics must be a WingKinematics, "
                             f"got {type(self.hover_kinematics)}")
        if self.timestep * self.hover_kinematics.frequency > 0.02:
            raise InputError(f"Morphology.timestep {self.timestep!r} s gives fewer than 50 steps "
                             "per wingbeat")

    @property
    def total_mass(self) -> float:
        """Body plus two wings [kg]."""
        return self.body_mass + 2.0 * self.wing_mass

    def with_(self, **changes) -> Morphology:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


# --------------------------------------------------------------------------
# Presets
# --------------------------------------------------------------------------

#: Manduca sexta body mass 1.579 g (Willmott & Ellington 1997a; the mass used
#: by Nakata et al. 2015, section 4) [kg].
HAWKMOTH_BODY_MASS = PAPER_MOTH_MASS
#: Mass of one wing pair (fore + hindwing of one side) as a fraction of body
#: mass. APPROXIMATE: the wings of Manduca make up a few per cent of body mass
#: (Willmott & Ellington 1997b, morphology); the exact table value could not be
#: checked here, so 2.5 % per side (5 % for all four wings) is used.
HAWKMOTH_WING_MASS_FRACTION = 0.025
#: Body length of an adult Manduca sexta, ~45 mm (approximate, adult moths
#: measure 40-50 mm); body diameter ~11 mm (approximate, thorax width) [m].
HAWKMOTH_BODY_LENGTH = 45e-3
HAWKMOTH_BODY_DIAMETER = 11e-3
#: Wing pivot relative to the centre of mass in the body-axis frame: 6 mm toward
#: the head, 4.5 mm lateral (about half the thorax width) and 3 mm dorsal.
#: Modelling estimate (pivots slightly above and forward of the centre of mass).
HAWKMOTH_PIVOT = (6e-3, -4.5e-3, 3e-3)
#: Hover body angle 39 deg nose-up (Willmott & Ellington 1997a report body
#: angles near 40 deg at hover; value as stated in the brief, approximate).
HAWKMOTH_BODY_ANGLE = math.radians(39.0)
#: Wing membrane thickness for the inertia's out-of-plane term and visuals
#: (~0.1 mm, order of magnitude of a lepidopteran wing membrane; it changes the
#: wing inertia by < 1e-5 relative).
HAWKMOTH_WING_THICKNESS = 0.1e-3


def hawkmoth_morphology() -> Morphology:
    """The hovering hawkmoth (Manduca sexta) of Nakata et al. (2015)."""
    kin = hover_kinematics()
    return Morphology(
        name="hawkmoth",
        body_mass=HAWKMOTH_BODY_MASS,
        wing_mass=HAWKMOTH_WING_MASS_FRACTION * HAWKMOTH_BODY_MASS,
        planform=hawkmoth_planform(),
        wing_thickness=HAWKMOTH_WING_THICKNESS,
        body_length=HAWKMOTH_BODY_LENGTH,
        body_diameter=HAWKMOTH_BODY_DIAMETER,
        pivot=HAWKMOTH_PIVOT,
        stroke_plane_angle=kin.stroke_plane_angle,  # -15 deg, kinematics.HAWKMOTH_HOVER
        body_angle=HAWKMOTH_BODY_ANGLE,
        hover_kinematics=kin,
    )


#: Bumblebee (Bombus terrestris) numbers, ILLUSTRATIVE: wing length 13.2 mm and
#: body mass 175 mg are commonly used Bombus values (Dudley & Ellington 1990);
#: mean chord 4.0 mm follows from an aspect ratio 4R^2/S ~ 6.6; r1 = 0.50,
#: r2 = 0.55 are typical Ellington (1984) moments for bees; one wing 0.3 % of
#: body mass; hover body angle 57 deg and a horizontal stroke plane as in
#: Dudley & Ellington (1990). Flapping frequency 150 Hz.
BUMBLEBEE = {
    "wing_length": 13.2e-3, "mean_chord": 4.0e-3, "r1": 0.50, "r2": 0.55,
    "body_mass": 175e-6, "wing_mass_fraction": 0.003, "body_length": 20e-3,
    "body_diameter": 8e-3, "pivot": (2e-3, -2.5e-3, 1.5e-3),
    "body_angle": math.radians(57.0), "frequency": 150.0,
}


def bumblebee_morphology() -> Morphology:
    """An illustrative bumblebee scaled from the WABBIT bumblebee (R = 1) to
    R = 13.2 mm; see :data:`BUMBLEBEE` for the (illustrative) sources."""
    b = BUMBLEBEE
    strips = 100
    edges = np.linspace(0.0, 1.0, strips + 1)
    r_hat = 0.5 * (edges[1:] + edges[:-1])
    c = b["mean_chord"] * beta_chord(r_hat, b["r1"], b["r2"])
    c *= b["mean_chord"] / (np.sum(c) / strips)
    planform = Planform(r=r_hat * b["wing_length"], dr=np.diff(edges) * b["wing_length"],
                        x_le=0.25 * c, x_te=-0.75 * c, name="bumblebee",
                        source="illustrative, see mjflap.sim.model.BUMBLEBEE")
    from mjflap.core.kinematics import HAWKMOTH_HOVER  # same waveform, bee frequency and plane
    kin = hover_kinematics(replace(HAWKMOTH_HOVER, frequency=b["frequency"],
                                   stroke_plane_angle=0.0), name="bumblebee-hover")
    return Morphology(
        name="bumblebee",
        body_mass=b["body_mass"],
        wing_mass=b["wing_mass_fraction"] * b["body_mass"],
        planform=planform,
        wing_thickness=20e-6,
        body_length=b["body_length"],
        body_diameter=b["body_diameter"],
        pivot=b["pivot"],
        stroke_plane_angle=0.0,
        body_angle=b["body_angle"],
        hover_kinematics=kin,
        hover_height=0.05,
        timestep=2e-5,
        servo_frequency=5000.0,
    )


# --------------------------------------------------------------------------
# Mass properties
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class WingInertia:
    """Thin uniform plate of the planform, wing frame. mass [kg], com (3,) [m],
    inertia_com (3, 3) about the centre of mass [kg m^2], inertia_pivot (3, 3)
    about the pivot [kg m^2]."""

    mass: float
    com: np.ndarray
    inertia_com: np.ndarray
    inertia_pivot: np.ndarray


def wing_inertia(planform: Planform, mass: float, thickness: float) -> WingInertia:
    """Mass properties of a flat wing of uniform areal density ``mass / area``.

    Exact per strip (a strip is a rectangle x in [x_te, x_le], z in
    [r - dr/2, r + dr/2]); the plate thickness adds ``m t^2 / 12`` to the two
    in-plane axes so that the inertia is strictly physical.
    """
    sigma = mass / planform.area
    r, dr, le, te = planform.r, planform.dr, planform.x_le, planform.x_te
    c = le - te
    sxx = sigma * np.sum(dr * (le**3 - te**3) / 3.0)  # int x^2 dm
    szz = sigma * np.sum(c * (r**2 * dr + dr**3 / 12.0))  # int z^2 dm
    sxz = sigma * np.sum(r * dr * (le**2 - te**2) / 2.0)  # int x z dm
    com = np.array([sigma * np.sum(dr * (le**2 - te**2) / 2.0), 0.0,
                    sigma * np.sum(c * dr * r)]) / mass
    syy = mass * thickness**2 / 12.0
    second = np.array([[sxx, 0.0, sxz], [0.0, syy, 0.0], [sxz, 0.0, szz]])
    pivot = np.trace(second) * np.eye(3) - second
    shift = mass * (com @ com * np.eye(3) - np.outer(com, com))
    return WingInertia(mass=mass, com=com, inertia_com=pivot - shift, inertia_pivot=pivot)


def body_inertia(morph: Morphology) -> np.ndarray:
    """Principal inertia (long axis, lateral, dorsal) of a uniform prolate
    ellipsoid of the body's mass, length and diameter [kg m^2], shape (3,)."""
    a, b = morph.body_length / 2, morph.body_diameter / 2
    m = morph.body_mass
    return np.array([2 * b * b, a * a + b * b, a * a + b * b]) * m / 5.0


def servo_gains(morph: Morphology) -> dict[str, tuple[float, float]]:
    """(kp [N m/rad], kv [N m s/rad]) per joint kind, from the wing's moment of
    inertia about each hinge axis at rest (stroke: y, deviation: x, pitch: z)."""
    inertia = wing_inertia(morph.planform, morph.wing_mass, morph.wing_thickness)
    w = 2.0 * math.pi * morph.servo_frequency
    axes = {"stroke": 1, "deviation": 0, "pitch": 2}
    gains = {}
    for kind, k in axes.items():
        i_axis = inertia.inertia_pivot[k, k] + morph.joint_armature
        gains[kind] = (i_axis * w * w, 2.0 * morph.servo_damping_ratio * i_axis * w)
    return gains


# --------------------------------------------------------------------------
# Rotations
# --------------------------------------------------------------------------


def _quat(mat: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, float).ravel())
    if q[0] < 0:
        q = -q
    return q


def stroke_plane_rotation(morph: Morphology, side: str) -> np.ndarray:
    """Rotation of ``stroke_plane_<side>`` relative to the thorax, (3, 3)."""
    right = M_MAP @ rot_x(morph.stroke_plane_angle)
    return right if side == "right" else MIRROR @ right @ MIRROR


def wing_rest_rotation(side: str) -> np.ndarray:
    """Rest rotation of ``wing_<side>`` relative to its stroke-plane body."""
    return P_WING if side == "right" else MIRROR @ P_WING @ MIRROR


def hover_wing_rotation(morph: Morphology, side: str, phi, theta, alpha) -> np.ndarray:
    """World rotation of a wing in the hover keyframe (the eq 2.1 target)."""
    from mjflap.core.kinematics import rotation_wing_to_global

    right = M_MAP @ rotation_wing_to_global(morph.stroke_plane_angle, phi, theta, alpha)
    return right if side == "right" else MIRROR @ right @ MIRROR


# --------------------------------------------------------------------------
# Generator
# --------------------------------------------------------------------------


def _wing_mesh(planform: Planform, thickness: float, stations: int = 16):
    """Vertices and faces of a thin closed slab with the planform's outline."""
    r = np.linspace(planform.r[0], planform.r[-1], stations)
    le = np.interp(r, planform.r, planform.x_le)
    te = np.interp(r, planform.r, planform.x_te)
    h = thickness / 2
    verts = []
    for k in range(stations):  # per station: top LE, top TE, bottom LE, bottom TE
        verts += [(le[k], h, r[k]), (te[k], h, r[k]), (le[k], -h, r[k]), (te[k], -h, r[k])]
    faces = []
    for k in range(stations - 1):
        a, b = 4 * k, 4 * (k + 1)
        tle, tte, ble, bte = a, a + 1, a + 2, a + 3
        tle2, tte2, ble2, bte2 = b, b + 1, b + 2, b + 3
        faces += [(tle, tle2, tte2), (tle, tte2, tte)]  # top, normal +y
        faces += [(ble, bte2, ble2), (ble, bte, bte2)]  # bottom, normal -y
        faces += [(tle, ble2, tle2), (tle, ble, ble2)]  # leading edge, +x
        faces += [(tte, tte2, bte2), (tte, bte2, bte)]  # trailing edge, -x
    n = 4 * (stations - 1)
    faces += [(0, 1, 3), (0, 3, 2)]  # root cap, -z
    faces += [(n, n + 3, n + 1), (n, n + 2, n + 3)]  # tip cap, +z
    return np.array(verts).ravel(), np.array(faces, dtype=int).ravel()


def build_spec(morph: Morphology, *, free: bool = True) -> mujoco.MjSpec:
    """The insect as an :class:`mujoco.MjSpec`.

    ``free=False`` welds the thorax to the world at its hover pose (no root
    joint), for tethered tests.
    """
    spec = mujoco.MjSpec()
    spec.modelname = morph.name
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = morph.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.option.density = 0.0  # MuJoCo fluid model off: mjflap supplies aerodynamics
    spec.option.viscosity = 0.0
    spec.add_numeric(name=AIR_DENSITY_NUMERIC, data=[AIR_DENSITY])
    spec.add_numeric(name=AIR_VISCOSITY_NUMERIC, data=[AIR_VISCOSITY])

    # ---- defaults --------------------------------------------------------
    main = spec.add_default(morph.name, spec.default)
    visual = spec.add_default("visual", main)
    visual.geom.contype = 0
    visual.geom.conaffinity = 0
    visual.geom.group = 2
    visual.geom.density = 0.0
    collision = spec.add_default("collision", main)
    collision.geom.group = 3
    collision.geom.density = 0.0
    wing_cls = spec.add_default("wing", main)
    wing_cls.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    wing_cls.joint.armature = morph.joint_armature
    wing_cls.joint.damping = [morph.joint_damping, 0.0, 0.0]
    wing_cls.geom.contype = 0
    wing_cls.geom.conaffinity = 0
    wing_cls.geom.group = 2
    wing_cls.geom.density = 0.0
    wing_cls.site.group = 4
    wing_cls.site.size = [0.5e-3, 0.0, 0.0]
    sensor_site = spec.add_default("sensor_site", main)
    sensor_site.site.group = 4
    sensor_site.site.size = [0.5e-3, 0.0, 0.0]

    spec.add_material(name="body", rgba=[0.45, 0.36, 0.28, 1.0])
    spec.add_material(name="wing", rgba=[0.55, 0.47, 0.38, 0.6])
    verts, faces = _wing_mesh(morph.planform, morph.wing_thickness)
    spec.add_mesh(name="wing", uservert=verts.tolist(), userface=faces.tolist())

    # ---- thorax ----------------------------------------------------------
    thorax = spec.worldbody.add_body(name=THORAX, childclass=morph.name)
    if free:
        thorax.pos = [0.0, 0.0, morph.hover_height]
        thorax.add_freejoint(name=ROOT_JOINT)
    else:
        thorax.pos = [0.0, 0.0, morph.hover_height]
    chi = morph.body_angle
    axis_rot = rot_y(-chi)  # body-axis frame in the (level) thorax frame
    thorax.explicitinertial = True
    thorax.mass = morph.body_mass
    thorax.ipos = [0.0, 0.0, 0.0]
    thorax.iquat = _quat(axis_rot).tolist()
    thorax.inertia = body_inertia(morph).tolist()
    half = [morph.body_length / 2, morph.body_diameter / 2, morph.body_diameter / 2]
    thorax.add_geom(name="body_visual", default=visual, type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                    size=half, quat=_quat(axis_rot).tolist(), material="body")
    thorax.add_geom(name="body_collision", default=collision,
                    type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=half,
                    quat=_quat(axis_rot).tolist())
    thorax.add_site(name=IMU_SITE, default=sensor_site)
    thorax.add_site(name=BODY_AXIS_SITE, default=sensor_site, quat=_quat(axis_rot).tolist())

    inertia = wing_inertia(morph.planform, morph.wing_mass, morph.wing_thickness)
    ic = inertia.inertia_com
    full = [ic[0, 0], ic[1, 1], ic[2, 2], ic[0, 1], ic[0, 2], ic[1, 2]]
    gains = servo_gains(morph)
    pivot_body = np.array(morph.pivot)
    for side in SIDES:
        p = pivot_body if side == "right" else MIRROR @ pivot_body
        plane = thorax.add_body(name=STROKE_PLANE_BODIES[side], pos=(axis_rot @ p).tolist(),
                                quat=_quat(stroke_plane_rotation(morph, side)).tolist())
        plane.add_site(name=PIVOT_SITES[side], default=wing_cls)
        wing = plane.add_body(name=WING_BODIES[side], childclass="wing",
                              quat=_quat(wing_rest_rotation(side)).tolist())
        wing.explicitinertial = True
        wing.mass = inertia.mass
        wing.ipos = inertia.com.tolist()
        wing.fullinertia = full
        for kind, axis in zip(JOINT_KINDS, JOINT_AXES[side], strict=True):
            wing.add_joint(name=f"{kind}_{side}", default=wing_cls, axis=list(axis))
        wing.add_geom(name=f"wing_{side}_visual", default=wing_cls,
                      type=mujoco.mjtGeom.mjGEOM_MESH, meshname="wing", material="wing")

    # ---- actuators: position servo, velocity servo, feedforward torque ---
    for joint in WING_JOINTS:
        kind = joint.split("_")[0]
        kp, kv = gains[kind]
        act = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp)
    for joint in WING_JOINTS:
        kind = joint.split("_")[0]
        kp, kv = gains[kind]
        act = spec.add_actuator(name=f"{joint}_vel", target=joint,
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_velocity(kv=kv)
    for joint in WING_JOINTS:
        act = spec.add_actuator(name=f"{joint}_ff", target=joint,
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()

    # ---- sensors -----------------------------------------------------------
    site = mujoco.mjtObj.mjOBJ_SITE
    spec.add_sensor(name="body_gyro", type=mujoco.mjtSensor.mjSENS_GYRO, objtype=site,
                    objname=IMU_SITE)
    spec.add_sensor(name="body_accelerometer", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                    objtype=site, objname=IMU_SITE)
    spec.add_sensor(name="body_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                    objtype=mujoco.mjtObj.mjOBJ_BODY, objname=THORAX)
    spec.add_sensor(name="body_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                    objtype=mujoco.mjtObj.mjOBJ_BODY, objname=THORAX)

    # ---- hover keyframe: kinematics at t = 0, both wings, body at rest ----
    state = morph.hover_kinematics.evaluate(np.array([0.0]))
    q = [float(a[0]) for a in state.angles] * 2
    qd = [float(a[0]) for a in state.rates] * 2
    root_q = [0.0, 0.0, morph.hover_height, 1.0, 0.0, 0.0, 0.0] if free else []
    root_v = [0.0] * 6 if free else []
    spec.add_key(name=HOVER_KEY, qpos=root_q + q, qvel=root_v + qd,
                 ctrl=q + qd + [0.0] * len(WING_JOINTS))
    return spec


#: Bodies whose quaternions the XML must carry at full precision so that the
#: eq 2.1 relation holds to rounding error (MuJoCo's writer keeps 6 digits).
_EXACT_QUAT_BODIES = tuple(STROKE_PLANE_BODIES.values()) + tuple(WING_BODIES.values())


def build_xml(morph: Morphology, *, free: bool = True) -> str:
    """MJCF text of :func:`build_spec`, with the frame quaternions of the
    stroke-plane and wing bodies written at full double precision."""
    spec = build_spec(morph, free=free)
    xml = spec.to_xml()
    for name in _EXACT_QUAT_BODIES:
        body = spec.body(name)
        exact = " ".join(_fmt(v) for v in body.quat)
        pattern = re.compile(rf'(<body name="{name}"[^>]*?) quat="[^"]*"')
        xml, count = pattern.subn(rf'\1 quat="{exact}"', xml)
        if count != 1:
            raise RuntimeError(f"build_xml: could not place the quaternion of body {name!r}")
    header = (f"<!-- {morph.name}: generated by mjflap.sim.model.build_xml "
              "(scripts/build_models.py); do not edit by hand. See README.md. -->\n")
    return header + xml


def _fmt(value: float) -> str:
    text = repr(float(value))
    return "0" if text in ("0.0", "-0.0") else text.removesuffix(".0")


# --------------------------------------------------------------------------
# Loading and checking
# --------------------------------------------------------------------------


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Load an insect model (default: the packaged hawkmoth) and check it.

    Without ``path`` the packaged ``hawkmoth.xml`` (:data:`DEFAULT_MODEL_PATH`,
    a byte-equal mirror of the repository's ``models/hawkmoth.xml``) is used.
    """
    path = DEFAULT_MODEL_PATH if path is None else Path(path)
    if not path.is_file():
        raise InputError(f"load_model: no model file at {str(path)!r}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise InputError(f"load_model: MuJoCo could not load {str(path)!r}: {exc}") from exc
    check_model(model)
    return model


def expected_names(*, free: bool = True) -> dict[str, tuple[str, ...]]:
    """Element names mjflap requires, by kind (body, joint, site, actuator, sensor)."""
    return {
        "body": (THORAX, *WING_BODIES.values()),
        "joint": ((ROOT_JOINT,) if free else ()) + WING_JOINTS,
        "site": (*PIVOT_SITES.values(), IMU_SITE),
        "actuator": POSITION_ACTUATORS + VELOCITY_ACTUATORS + FEEDFORWARD_ACTUATORS,
        "sensor": SENSORS,
    }


_OBJ = {"body": mujoco.mjtObj.mjOBJ_BODY, "joint": mujoco.mjtObj.mjOBJ_JOINT,
        "site": mujoco.mjtObj.mjOBJ_SITE, "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
        "sensor": mujoco.mjtObj.mjOBJ_SENSOR}


def missing_names(model: mujoco.MjModel, *, free: bool | None = None) -> dict[str, list[str]]:
    """Expected names absent from ``model``, by kind (empty lists when complete).

    ``free=None`` requires the root joint only if the model has a free joint.
    """
    if free is None:
        free = bool(np.any(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE))
    out: dict[str, list[str]] = {}
    for kind, names in expected_names(free=free).items():
        out[kind] = [n for n in names if mujoco.mj_name2id(model, _OBJ[kind], n) < 0]
    return out


def check_model(model: mujoco.MjModel, *, free: bool | None = None) -> None:
    """Raise :class:`InputError` listing every missing body, joint, site,
    actuator and sensor name, and wing joints that are not hinges."""
    missing = missing_names(model, free=free)
    problems = [f"missing {kind}s: {', '.join(names)}" for kind, names in missing.items()
                if names]
    for joint in WING_JOINTS:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        if jid >= 0 and model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
            problems.append(f"joint {joint!r} is not a hinge")
    if problems:
        raise InputError("model lacks elements mjflap needs: " + "; ".join(problems))


def air_properties(model: mujoco.MjModel) -> tuple[float, float]:
    """(density [kg/m^3], dynamic viscosity [Pa s]) stored in the model's custom
    numerics; falls back to :data:`mjflap.constants.AIR_DENSITY` and
    :data:`~mjflap.constants.AIR_VISCOSITY` when absent."""
    def numeric(name: str, default: float) -> float:
        nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        return float(model.numeric_data[model.numeric_adr[nid]]) if nid >= 0 else default

    return numeric(AIR_DENSITY_NUMERIC, AIR_DENSITY), numeric(AIR_VISCOSITY_NUMERIC, AIR_VISCOSITY)
