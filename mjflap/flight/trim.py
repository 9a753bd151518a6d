"""Wingbeat-averaged hover trim of a flapping insect (tethered quasi-steady loads).

Problem. Find kinematic parameters (:class:`~mjflap.core.kinematics.HoverParameters`
fields, left/right differences of them) and the body attitude such that the
wingbeat-averaged aerodynamic force on the whole insect balances its weight
and the averaged aerodynamic moment about its centre of mass vanishes.

Frames and conventions (all SI, angles in radians):

* body frame B: the paper's global frame of the right wing (Nakata et al.
  2015, fig 1) attached to the thorax at its reference hover attitude
  (:class:`~mjflap.sim.model.Morphology`: thorax level, long axis ``body_angle``
  nose-up): X lateral to the right, Y forward, Z up. The stroke-plane angle
  ``HoverParameters.stroke_plane_angle`` is the eq 2.1 theta_sp in B
  (relative to the body); the pivots are the morphology pivots mapped into B
  (``M_MAP^T R_y(-body_angle) pivot``), the left one mirrored X -> -X.
* world frame W: X, Y horizontal, Z up, gravity (0, 0, -g).
* body attitude ``R_WB = R_X(body_pitch) R_Y(body_roll)``: ``body_pitch`` > 0
  is nose-up (R_X turns +Y toward +Z) relative to the reference attitude, so
  the stroke-plane angle in the world is ``stroke_plane_angle + body_pitch``
  (for zero roll) and the long axis stands at ``body_angle + body_pitch``;
  ``body_roll`` > 0 lowers the right wing (R_Y turns +Z toward +X).
* In still air with the body at rest the aerodynamic loads in B do not depend
  on the attitude: the attitude only turns the resultant relative to gravity.
  The trim therefore evaluates the loads once per parameter set in B (fast
  tethered evaluation, :func:`mjflap.core.aero.evaluate_state`, left wing the mirror
  image of a right wing following its own parameters) and rotates them.
* Moments are taken about the wingbeat-mean centre of mass of the whole insect
  ``c = (sum_w m_w (p_w + <R_w r_cg>)) / M`` (body centre of mass at the origin
  of B; wing centre of mass r_cg from :func:`mjflap.sim.model.wing_inertia`):
  ``M_c = sum_w (<T_w> + (p_w - c) x <F_w>)`` with T_w the eq 2.13 torque about
  the pivot. About c the weight has no moment, and the mean wing inertial
  wrench vanishes over a periodic wingbeat, so M_c = 0 is the averaged
  moment balance.
* Weight ``W = mass_scale * Morphology.total_mass * g`` with g = 9.81 m/s^2
  (standard gravity rounded as in the MuJoCo model, ``build_spec``; the total
  mass of the hawkmoth is the 1.579 g body of Willmott & Ellington 1997a, the
  mass of Nakata et al. 2015 §4, plus two wings).

Unknowns. Any field of :class:`~mjflap.core.kinematics.HoverParameters` (applied to
both wings), ``<field>_diff`` (left minus right: left = value + diff/2, right =
value - diff/2; not for ``frequency``, which both wings share), ``body_pitch``
and ``body_roll``. Balances: ``longitudinal`` = (world F_Y = 0, F_Z = W, M_X = 0),
``full`` = all six components.

Convergence: every balanced force component within ``1e-6 W`` and every
balanced moment component within ``1e-9 N m`` (of the sampled wingbeat mean;
``samples`` per wingbeat, default 1000). Solved with bounded
``scipy.optimize.least_squares`` (trf), residuals scaled by W and W R (R: wing
length), with a bounded number of evaluations.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import least_squares

from mjflap.constants import GRAVITY
from mjflap.core.aero import PAPER_MIRROR, evaluate_state
from mjflap.core.coefficients import CoefficientSet
from mjflap.core.kinematics import (
    HAWKMOTH_HOVER,
    HoverParameters,
    WingKinematics,
    hover_kinematics,
    rot_x,
    rot_y,
)
from mjflap.errors import InputError

if TYPE_CHECKING:
    from mjflap.sim.model import Morphology

#: convergence tolerances: force components relative to the weight, moments [N m]
FORCE_TOLERANCE_REL = 1e-6
MOMENT_TOLERANCE = 1e-9

BODY_PITCH = "body_pitch"
BODY_ROLL = "body_roll"
DIFF_SUFFIX = "_diff"
PARAMETER_FIELDS = tuple(f.name for f in fields(HoverParameters))
#: default unknowns of the longitudinal trim: frequency sets the vertical force,
#: body pitch (stroke-plane tilt in the world) the horizontal force, mean stroke
#: angle (fore-aft position of the centre of lift) the pitching moment.
DEFAULT_UNKNOWNS = ("frequency", BODY_PITCH, "mean_stroke")
BALANCES = {"longitudinal": (1, 2, 3), "full": (0, 1, 2, 3, 4, 5)}
COMPONENT_NAMES = ("force_X", "force_Y", "force_Z", "moment_X", "moment_Y", "moment_Z")

_DEG = math.pi / 180.0
#: Search bounds of each unknown (modelling choices: a physiologically plausible
#: box around the hawkmoth hover of Table 1 / Willmott & Ellington 1997).
BOUNDS: dict[str, tuple[float, float]] = {
    "frequency": (10.0, 50.0),
    "stroke_amplitude": (10 * _DEG, 160 * _DEG),
    "mean_stroke": (-45 * _DEG, 45 * _DEG),
    "midstroke_aoa": (5 * _DEG, 85 * _DEG),
    "rotation_sharpness": (0.5, 10.0),
    "rotation_phase": (-0.2, 0.2),
    "elevation_amplitude": (-30 * _DEG, 30 * _DEG),
    "stroke_plane_angle": (-60 * _DEG, 60 * _DEG),
    BODY_PITCH: (-60 * _DEG, 60 * _DEG),
    BODY_ROLL: (-45 * _DEG, 45 * _DEG),
}
#: bounds of the left-minus-right differences
DIFF_BOUNDS: dict[str, tuple[float, float]] = {
    "stroke_amplitude": (-40 * _DEG, 40 * _DEG),
    "mean_stroke": (-30 * _DEG, 30 * _DEG),
    "midstroke_aoa": (-30 * _DEG, 30 * _DEG),
    "rotation_sharpness": (-3.0, 3.0),
    "rotation_phase": (-0.1, 0.1),
    "elevation_amplitude": (-20 * _DEG, 20 * _DEG),
    "stroke_plane_angle": (-30 * _DEG, 30 * _DEG),
}
UNITS = {"frequency": "Hz", "rotation_sharpness": "1", "rotation_phase": "cycle"}


def valid_unknowns() -> tuple[str, ...]:
    """Every name accepted as an unknown (or in ``values``)."""
    diffs = tuple(f"{k}{DIFF_SUFFIX}" for k in DIFF_BOUNDS)
    return (*PARAMETER_FIELDS, *diffs, BODY_PITCH, BODY_ROLL)


def unit_of(name: str) -> str:
    """Unit of a trim variable (``rad`` unless listed in :data:`UNITS`)."""
    return UNITS.get(name.removesuffix(DIFF_SUFFIX), "rad")


def bounds_of(name: str) -> tuple[float, float]:
    """Search bounds of one unknown (raises InputError for an unknown name)."""
    check_names([name])
    if name.endswith(DIFF_SUFFIX):
        return DIFF_BOUNDS[name.removesuffix(DIFF_SUFFIX)]
    return BOUNDS[name]


def check_names(names: Sequence[str], what: str = "unknown") -> None:
    """Raise :class:`InputError` naming any invalid variable and listing valid ones."""
    valid = valid_unknowns()
    bad = [n for n in names if n not in valid]
    if bad:
        raise InputError(f"trim: {what} {', '.join(repr(b) for b in bad)} not recognised; "
                         f"valid: {', '.join(valid)}")
    dup = sorted({n for n in names if list(names).count(n) > 1})
    if dup:
        raise InputError(f"trim: {what} listed twice: {', '.join(dup)}")


# --------------------------------------------------------------------------
# Configuration: parameters of both wings and attitude
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Configuration:
    """Right- and left-wing parameters and body attitude [rad] (see module doc)."""

    right: HoverParameters
    left: HoverParameters
    body_pitch: float = 0.0
    body_roll: float = 0.0

    @classmethod
    def from_values(cls, base: HoverParameters, values: Mapping[str, float]) -> Configuration:
        """Apply named values (see :func:`valid_unknowns`) to ``base``."""
        check_names(list(values), "value")
        sym = {k: float(v) for k, v in values.items() if k in PARAMETER_FIELDS}
        common = replace(base, **sym)
        right, left = {}, {}
        for k, v in values.items():
            if k.endswith(DIFF_SUFFIX):
                name = k.removesuffix(DIFF_SUFFIX)
                mid = getattr(common, name)
                right[name], left[name] = mid - 0.5 * float(v), mid + 0.5 * float(v)
        return cls(right=replace(common, **right), left=replace(common, **left),
                   body_pitch=float(values.get(BODY_PITCH, 0.0)),
                   body_roll=float(values.get(BODY_ROLL, 0.0)))

    @property
    def attitude(self) -> np.ndarray:
        """R_WB = R_X(body_pitch) R_Y(body_roll), body -> world, (3, 3)."""
        return rot_x(self.body_pitch) @ rot_y(self.body_roll)


# --------------------------------------------------------------------------
# Geometry of the insect in the body frame B
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class BodyGeometry:
    """Mass and pivot geometry in the body frame B (paper axes, see module doc).

    pivot_right: right pivot relative to the body centre of mass [m] (3,);
    the left pivot is ``PAPER_MIRROR @ pivot_right``. body_mass, wing_mass
    (one wing), total_mass [kg]; wing_com: wing centre of mass in the wing
    frame [m] (3,); wing_inertia_com: wing inertia about its centre of mass in
    the wing frame [kg m^2] (3, 3); body_inertia: body inertia about its centre
    of mass in B [kg m^2] (3, 3); wing_length [m].
    """

    pivot_right: np.ndarray
    body_mass: float
    wing_mass: float
    wing_com: np.ndarray
    wing_inertia_com: np.ndarray
    body_inertia: np.ndarray
    wing_length: float
    #: gravitational acceleration [m/s^2] (the model's ``|opt.gravity|``)
    gravity: float = GRAVITY
    #: the model's stroke-plane angle theta_sp [rad] (None: keep the base
    #: parameters'); the trim uses it unless ``stroke_plane_angle`` is an
    #: unknown or a given value
    stroke_plane_angle: float | None = None
    #: where the numbers come from (a morphology name or a model file)
    source: str = ""

    @property
    def total_mass(self) -> float:
        return self.body_mass + 2.0 * self.wing_mass

    @property
    def pivot_left(self) -> np.ndarray:
        return PAPER_MIRROR @ self.pivot_right


def body_geometry(morph: Morphology) -> BodyGeometry:
    """Pivot, masses and inertias of ``morph`` expressed in the body frame B."""
    from mjflap.sim.model import M_MAP, body_inertia, wing_inertia

    axis_rot = rot_y(-morph.body_angle)  # body-axis frame -> level thorax (MuJoCo axes)
    to_b = M_MAP.T  # MuJoCo thorax axes -> paper axes
    pivot = to_b @ axis_rot @ np.asarray(morph.pivot, float)
    wi = wing_inertia(morph.planform, morph.wing_mass, morph.wing_thickness)
    principal = np.diag(body_inertia(morph))  # long axis, lateral, dorsal
    rot = to_b @ axis_rot
    return BodyGeometry(pivot_right=pivot, body_mass=morph.body_mass,
                        wing_mass=morph.wing_mass, wing_com=wi.com,
                        wing_inertia_com=wi.inertia_com,
                        body_inertia=rot @ principal @ rot.T,
                        wing_length=float(morph.planform.r[-1] + 0.5 * morph.planform.dr[-1]),
                        stroke_plane_angle=float(morph.stroke_plane_angle),
                        source=f"morphology {morph.name!r}")


#: tolerance of the model checks of :func:`geometry_from_model` (rotations,
#: left/right symmetry relative to the pivot distance and the wing mass)
MODEL_TOLERANCE = 1e-4


def geometry_from_model(model, planform=None, *, source: str = "") -> BodyGeometry:
    """:class:`BodyGeometry` read off a MuJoCo insect model (body masses and
    inertias, pivot sites, stroke-plane frames), at ``qpos0``.

    Body: every body of the thorax subtree except the two wings, lumped at its
    combined centre of mass (origin of B); B = the thorax frame in paper axes
    (``M_MAP^T``; the thorax frame is level at the hover attitude, see
    :mod:`mjflap.sim.model`). Wing: mass, centre of mass and inertia of
    ``wing_right`` in its body frame (the eq 2.1 wing frame). Pivot: site
    ``pivot_right``. Stroke plane: ``stroke_plane_right`` relative to the thorax
    must be ``M_MAP R_X(theta_sp)`` and ``wing_right`` relative to it the eq 2.1
    permutation; the left side must mirror the right (mass, pivot). Gravity:
    ``opt.gravity`` must point along -z. ``planform``: the wing's strips, for
    the wing length (default the hawkmoth's). Raises :class:`InputError`
    naming what does not fit (a model without a free joint is fine here).
    """
    import mujoco

    from mjflap.sim.model import (
        M_MAP,
        MIRROR,
        P_WING,
        PIVOT_SITES,
        STROKE_PLANE_BODIES,
        THORAX,
        WING_BODIES,
        check_model,
    )

    what = f"trim: model {source}" if source else "trim: model"
    check_model(model)
    if planform is None:
        from mjflap.core.wing import hawkmoth_planform

        planform = hawkmoth_planform()
    g = np.asarray(model.opt.gravity, float)
    if not (g[2] < 0 and np.all(np.abs(g[:2]) <= MODEL_TOLERANCE * abs(g[2]))):
        raise InputError(f"{what}: option gravity {g.tolist()} must point along -z (the trim "
                         "balances the weight against the world z axis)")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    obj = mujoco.mjtObj
    bid = {n: mujoco.mj_name2id(model, obj.mjOBJ_BODY, n) for n in
           (THORAX, *WING_BODIES.values(), *STROKE_PLANE_BODIES.values())}
    thorax = bid[THORAX]
    r_t = data.xmat[thorax].reshape(3, 3)

    def in_thorax(v: np.ndarray) -> np.ndarray:
        return r_t.T @ (np.asarray(v, float) - data.xpos[thorax])

    def inertia_world(b: int) -> np.ndarray:
        r = data.ximat[b].reshape(3, 3)
        return r @ np.diag(model.body_inertia[b]) @ r.T

    wings = {bid[WING_BODIES[s]] for s in WING_BODIES}
    body = [b for b in range(model.nbody) if b not in wings and _in_subtree(model, b, thorax)
            and not any(_in_subtree(model, b, w) for w in wings)]
    masses = np.array([model.body_mass[b] for b in body])
    m_body = float(masses.sum())
    if not m_body > 0:
        raise InputError(f"{what}: the thorax subtree has no mass outside the wings")
    com_w = sum(model.body_mass[b] * data.xipos[b] for b in body) / m_body
    i_w = sum(inertia_world(b) + _parallel(float(model.body_mass[b]), data.xipos[b] - com_w)
              for b in body)
    to_b = M_MAP.T @ r_t.T  # world -> B
    com_t = in_thorax(com_w)
    site = {s: mujoco.mj_name2id(model, obj.mjOBJ_SITE, n) for s, n in PIVOT_SITES.items()}
    pivot = {s: M_MAP.T @ (in_thorax(data.site_xpos[site[s]]) - com_t) for s in site}
    wr, wl = bid[WING_BODIES["right"]], bid[WING_BODIES["left"]]
    m_w = float(model.body_mass[wr])
    scale = float(np.linalg.norm(pivot["right"])) or 1.0
    if abs(model.body_mass[wl] - m_w) > MODEL_TOLERANCE * max(m_w, 1e-300) or np.max(np.abs(
            pivot["left"] - PAPER_MIRROR @ pivot["right"])) > MODEL_TOLERANCE * scale:
        raise InputError(f"{what}: the left wing does not mirror the right one (mass "
                         f"{model.body_mass[wl]!r} vs {m_w!r} kg; pivots in paper axes "
                         f"{pivot['left'].tolist()} vs {pivot['right'].tolist()} m); the "
                         "averaged trim assumes a left/right symmetric insect")
    plane = r_t.T @ data.xmat[bid[STROKE_PLANE_BODIES["right"]]].reshape(3, 3)
    rx = M_MAP.T @ plane
    theta_sp = math.atan2(rx[2, 1], rx[1, 1])
    if np.max(np.abs(rx - rot_x(theta_sp))) > MODEL_TOLERANCE:
        raise InputError(f"{what}: body {STROKE_PLANE_BODIES['right']!r} is not turned "
                         "about the lateral axis only (expected M_MAP R_X(theta_sp) relative "
                         "to the thorax, mjflap.sim.model)")
    rest = plane.T @ r_t.T @ data.xmat[wr].reshape(3, 3)
    if np.max(np.abs(rest - P_WING)) > MODEL_TOLERANCE:
        raise InputError(f"{what}: body {WING_BODIES['right']!r} at zero joint angles is not "
                         "the eq 2.1 wing frame of its stroke plane (rest rotation P)")
    left_plane = r_t.T @ data.xmat[bid[STROKE_PLANE_BODIES["left"]]].reshape(3, 3)
    if np.max(np.abs(left_plane - MIRROR @ plane @ MIRROR)) > MODEL_TOLERANCE:
        raise InputError(f"{what}: the left stroke plane does not mirror the right one")
    r_wing = data.ximat[wr].reshape(3, 3)  # inertial frame of the wing, world
    wing_frame = data.xmat[wr].reshape(3, 3)
    i_wing = wing_frame.T @ r_wing @ np.diag(model.body_inertia[wr]) @ r_wing.T @ wing_frame
    return BodyGeometry(pivot_right=pivot["right"], body_mass=m_body, wing_mass=m_w,
                        wing_com=np.array(model.body_ipos[wr], float),
                        wing_inertia_com=0.5 * (i_wing + i_wing.T),
                        body_inertia=to_b @ i_w @ to_b.T,
                        wing_length=float(planform.r[-1] + 0.5 * planform.dr[-1]),
                        gravity=float(-g[2]), stroke_plane_angle=theta_sp,
                        source=source or "MuJoCo model")


def _in_subtree(model, body: int, root: int) -> bool:
    """True if ``body`` is ``root`` or one of its descendants."""
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return body == root


# --------------------------------------------------------------------------
# Averaged wrench
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class AveragedLoads:
    """Wingbeat-mean loads of both wings.

    force_body, moment_body: in B [N, N m], moment about ``com``; force_world,
    moment_world: the same in the world frame; com: wingbeat-mean centre of
    mass of the whole insect in B [m]; power: mean aerodynamic power [W];
    inertia_com: wingbeat-mean inertia of the whole insect about ``com`` in B
    (wings lumped in) [kg m^2].
    """

    force_body: np.ndarray
    moment_body: np.ndarray
    force_world: np.ndarray
    moment_world: np.ndarray
    com: np.ndarray
    power: float
    inertia_com: np.ndarray

    @property
    def wrench_world(self) -> np.ndarray:
        """(F_X, F_Y, F_Z, M_X, M_Y, M_Z) in the world frame, (6,)."""
        return np.concatenate([self.force_world, self.moment_world])


def averaged_loads(coeffs: CoefficientSet, geometry: BodyGeometry, config: Configuration,
                   samples: int = 1000) -> AveragedLoads:
    """Mean loads of the tethered insect in still air (see module doc for frames)."""
    kin_r = cached_hover_kinematics(config.right)
    state_r = kin_r.sample(samples)
    res_r = evaluate_state(coeffs, state_r)
    if config.left == config.right:
        state_l, res_l = state_r, res_r
    else:
        state_l = cached_hover_kinematics(config.left).evaluate(state_r.time)
        res_l = evaluate_state(coeffs, state_l)
    mirror = PAPER_MIRROR
    f_r, t_r = res_r.force.mean(0), res_r.torque.mean(0)
    f_l, t_l = mirror @ res_l.force.mean(0), -mirror @ res_l.torque.mean(0)
    rot_r, rot_l = state_r.rotation, state_l.rotation
    p_r, p_l = geometry.pivot_right, geometry.pivot_left
    cg_r = p_r + (rot_r @ geometry.wing_com).mean(0)
    cg_l = p_l + mirror @ (rot_l @ geometry.wing_com).mean(0)
    m_w = geometry.wing_mass
    com = m_w * (cg_r + cg_l) / geometry.total_mass
    moment = t_r + t_l + np.cross(p_r - com, f_r) + np.cross(p_l - com, f_l)
    force = f_r + f_l
    inertia = _lumped_inertia(geometry, rot_r, rot_l, com)
    attitude = config.attitude
    return AveragedLoads(force_body=force, moment_body=moment, force_world=attitude @ force,
                         moment_world=attitude @ moment, com=com,
                         power=float(res_r.power.mean() + res_l.power.mean()),
                         inertia_com=inertia)


@functools.lru_cache(maxsize=64)
def cached_hover_kinematics(p: HoverParameters) -> WingKinematics:
    """:func:`~mjflap.core.kinematics.hover_kinematics` memoised on the (frozen,
    hashable) parameters: the single source of the hover waveform."""
    return hover_kinematics(p)


def _parallel(mass: float, d: np.ndarray) -> np.ndarray:
    """Parallel-axis term m (|d|^2 I - d d^T), d (..., 3) -> (..., 3, 3)."""
    d = np.asarray(d)
    dd = np.einsum("...i,...i->...", d, d)
    return mass * (dd[..., None, None] * np.eye(3) - d[..., :, None] * d[..., None, :])


def _lumped_inertia(geometry: BodyGeometry, rot_r: np.ndarray, rot_l: np.ndarray,
                    com: np.ndarray) -> np.ndarray:
    """Wingbeat-mean inertia of body plus wings about ``com`` in B [kg m^2]."""
    mirror = PAPER_MIRROR
    total = geometry.body_inertia + _parallel(geometry.body_mass, -com)
    for rot, pivot, s in ((rot_r, geometry.pivot_right, np.eye(3)),
                          (rot_l, geometry.pivot_left, mirror)):
        r = s @ rot  # (N, 3, 3) wing -> B (left: mirror image)
        i_wing = r @ geometry.wing_inertia_com @ np.swapaxes(r, -1, -2)
        d = pivot + r @ geometry.wing_com - com
        total = total + (i_wing + _parallel(geometry.wing_mass, d)).mean(0)
    return 0.5 * (total + total.T)


# --------------------------------------------------------------------------
# Trim
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class TrimResult:
    """Outcome of :func:`trim`.

    converged: every balanced component within tolerance; reason: why not
    (empty when converged); unknowns: solved values (SI, radians); values: all
    variables that were set (unknowns and fixed); residual_N: largest balanced
    force-component residual [N]; residual_Nm: largest balanced moment residual
    [N m]; loads: the :class:`AveragedLoads` at the solution; weight_N [N];
    balance: ``longitudinal`` | ``full``; config: both wings' parameters and the
    attitude; nfev: function evaluations; elapsed_s: wall time [s].
    """

    converged: bool
    reason: str
    unknowns: dict[str, float]
    values: dict[str, float]
    residual_N: float
    residual_Nm: float
    loads: AveragedLoads
    weight_N: float
    balance: str
    config: Configuration
    nfev: int
    elapsed_s: float
    samples: int
    coefficients: str = ""
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    geometry: BodyGeometry | None = field(default=None, repr=False, compare=False)

    @property
    def residual_components(self) -> dict[str, float]:
        """Each balanced component's residual (force [N], moment [N m])."""
        target = np.array([0.0, 0.0, self.weight_N, 0.0, 0.0, 0.0])
        r = self.loads.wrench_world - target
        return {COMPONENT_NAMES[i]: float(r[i]) for i in BALANCES[self.balance]}

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``mjflap trim --json`` output)."""
        ld = self.loads
        return {
            "converged": self.converged,
            "reason": self.reason,
            "balance": self.balance,
            "coefficients": self.coefficients,
            "unknowns": self.unknowns,
            "units": {k: unit_of(k) for k in self.unknowns},
            "bounds": {k: list(v) for k, v in self.bounds.items()},
            "fixed": {k: v for k, v in self.values.items() if k not in self.unknowns},
            "residual_N": self.residual_N,
            "residual_Nm": self.residual_Nm,
            "tolerance_N": FORCE_TOLERANCE_REL * self.weight_N,
            "tolerance_Nm": MOMENT_TOLERANCE,
            "residual_components": self.residual_components,
            "mean_vertical_force_N": float(ld.force_world[2]),
            "weight_N": self.weight_N,
            "gravity_m_s2": GRAVITY if self.geometry is None else self.geometry.gravity,
            "geometry_source": "" if self.geometry is None else self.geometry.source,
            "mean_force_world_N": ld.force_world.tolist(),
            "mean_moment_world_Nm": ld.moment_world.tolist(),
            "mean_power_W": ld.power,
            "com_body_m": ld.com.tolist(),
            "world_stroke_plane_angle_rad": self.config.right.stroke_plane_angle
            + self.config.body_pitch,
            "frames": "paper axes: X right, Y forward, Z up; body_pitch > 0 nose-up; "
                      "moments about the wingbeat-mean centre of mass",
            "samples": self.samples,
            "nfev": self.nfev,
            "elapsed_s": self.elapsed_s,
        }


def weight(morph: Morphology, mass_scale: float = 1.0) -> float:
    """W = mass_scale * total mass * g [N]."""
    return mass_scale * morph.total_mass * GRAVITY


def trim(coeffs: CoefficientSet, morph: Morphology | None = None, *,
         unknowns: Sequence[str] = DEFAULT_UNKNOWNS, balance: str = "longitudinal",
         base: HoverParameters = HAWKMOTH_HOVER, values: Mapping[str, float] | None = None,
         mass_scale: float = 1.0, samples: int = 1000, max_nfev: int | None = None,
         geometry: BodyGeometry | None = None) -> TrimResult:
    """Averaged hover trim (see module doc).

    coeffs: aerodynamic coefficients for the morphology's wing; morph: the
    insect (default :func:`~mjflap.sim.model.hawkmoth_morphology`); unknowns: names
    from :func:`valid_unknowns`; balance: ``longitudinal`` or ``full``; base:
    starting parameters; values: fixed (or starting) values of any variable
    [SI]; mass_scale: multiplies the weight; samples per wingbeat; max_nfev:
    evaluation budget (default 100 per unknown); geometry: mass and pivot
    geometry to use instead of ``morph`` (e.g. :func:`geometry_from_model`).
    The geometry's stroke-plane angle replaces the base one unless
    ``stroke_plane_angle`` is an unknown or a given value.
    """
    t0 = time.perf_counter()
    if morph is None and geometry is None:
        from mjflap.sim.model import hawkmoth_morphology

        morph = hawkmoth_morphology()
    unknowns = tuple(unknowns)
    if not unknowns:
        raise InputError(f"trim: need at least one unknown; valid: {', '.join(valid_unknowns())}")
    check_names(unknowns)
    if balance not in BALANCES:
        raise InputError(f"trim: balance must be one of {', '.join(BALANCES)}, got {balance!r}")
    if not (math.isfinite(mass_scale) and mass_scale > 0):
        raise InputError(f"trim: mass_scale must be > 0, got {mass_scale!r}")
    if samples < 16:
        raise InputError(f"trim: samples must be >= 16, got {samples!r}")
    values = dict(values or {})
    check_names(list(values), "value")
    if geometry is None:
        geometry = body_geometry(morph)
    if (geometry.stroke_plane_angle is not None and "stroke_plane_angle" not in unknowns
            and "stroke_plane_angle" not in values):
        base = replace(base, stroke_plane_angle=geometry.stroke_plane_angle)
    w = mass_scale * geometry.total_mass * geometry.gravity
    scale = np.array([w, w, w, w * geometry.wing_length, w * geometry.wing_length,
                      w * geometry.wing_length])
    comps = list(BALANCES[balance])
    target = np.array([0.0, 0.0, w, 0.0, 0.0, 0.0])
    lo = np.array([bounds_of(n)[0] for n in unknowns])
    hi = np.array([bounds_of(n)[1] for n in unknowns])

    def config_of(x: np.ndarray) -> Configuration:
        return Configuration.from_values(base, {**values, **dict(zip(unknowns, x, strict=True))})

    def loads_of(x: np.ndarray) -> AveragedLoads:
        return averaged_loads(coeffs, geometry, config_of(x), samples)

    def residual(x: np.ndarray) -> np.ndarray:
        return ((loads_of(x).wrench_world - target) / scale)[comps]

    x0 = _start(unknowns, base, values, loads_of, w)
    x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    budget = max_nfev or 100 * len(unknowns)
    sol = least_squares(residual, x0, bounds=(lo, hi), method="trf", x_scale="jac",
                        ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=budget)
    x = sol.x
    ld = loads_of(x)
    err = ld.wrench_world - target
    f_idx = [i for i in comps if i < 3]
    m_idx = [i for i in comps if i >= 3]
    res_n = float(np.max(np.abs(err[f_idx]))) if f_idx else 0.0
    res_nm = float(np.max(np.abs(err[m_idx]))) if m_idx else 0.0
    converged = res_n <= FORCE_TOLERANCE_REL * w and res_nm <= MOMENT_TOLERANCE
    reason = "" if converged else _reason(err, comps, unknowns, x, lo, hi, w, ld, sol, budget)
    solved = {n: float(v) for n, v in zip(unknowns, x, strict=True)}
    return TrimResult(converged=converged, reason=reason, unknowns=solved,
                      values={**values, **solved}, residual_N=res_n, residual_Nm=res_nm,
                      loads=ld, weight_N=w, balance=balance, config=config_of(x),
                      nfev=int(sol.nfev), elapsed_s=time.perf_counter() - t0, samples=samples,
                      coefficients=coeffs.name, geometry=geometry,
                      bounds={n: (float(a), float(b)) for n, a, b in zip(unknowns, lo, hi,
                                                                         strict=True)})


def _start(unknowns: tuple[str, ...], base: HoverParameters, values: Mapping[str, float],
           loads_of, w: float) -> np.ndarray:
    """Starting point: given values, the base parameters, then one correction:
    frequency (or amplitude) scaled so that |F| = W (F ~ f^2, ~ amplitude^2) and
    body pitch turning the mean force vertical."""
    cfg = Configuration.from_values(base, values)
    x = []
    for n in unknowns:
        if n in values:
            x.append(float(values[n]))
        elif n in PARAMETER_FIELDS:
            x.append(float(getattr(base, n)))
        elif n == BODY_PITCH:
            x.append(cfg.body_pitch)
        elif n == BODY_ROLL:
            x.append(cfg.body_roll)
        else:
            x.append(0.0)
    x = np.array(x)
    ld = loads_of(x)
    f_b = ld.force_body
    norm = float(np.linalg.norm(f_b))
    if norm > 0:
        if "frequency" in unknowns:
            x[unknowns.index("frequency")] *= math.sqrt(w / norm)
        elif "stroke_amplitude" in unknowns:
            x[unknowns.index("stroke_amplitude")] *= math.sqrt(w / norm)
        if BODY_PITCH in unknowns:  # R_X(p) F_B vertical: tan p = F_Y / F_Z
            x[unknowns.index(BODY_PITCH)] = math.atan2(f_b[1], f_b[2])
    return x


def _reason(err: np.ndarray, comps: list[int], unknowns: tuple[str, ...], x: np.ndarray,
            lo: np.ndarray, hi: np.ndarray, w: float, ld: AveragedLoads, sol, budget: int
            ) -> str:
    """Human-readable cause of a failed trim."""
    tol = np.array([FORCE_TOLERANCE_REL * w] * 3 + [MOMENT_TOLERANCE] * 3)
    worst = max(comps, key=lambda i: abs(err[i]) / tol[i])
    span = hi - lo
    at_bound = [f"{n} at its {'upper' if v >= b - 1e-6 * s else 'lower'} bound "
                f"{(b if v >= b - 1e-6 * s else a):.6g} {unit_of(n)}"
                for n, v, a, b, s in zip(unknowns, x, lo, hi, span, strict=True)
                if v <= a + 1e-6 * s or v >= b - 1e-6 * s]
    parts = [f"residual {COMPONENT_NAMES[worst]} = {err[worst]:.3g} "
             f"{'N' if worst < 3 else 'N m'} exceeds tolerance {tol[worst]:.3g}"]
    if 2 in comps and abs(err[2]) > tol[2]:
        verb = "saturates at" if err[2] < 0 else "cannot be brought below"
        parts.append(f"weight support {verb} {ld.force_world[2] * 1e3:.4g} mN "
                     f"(weight {w * 1e3:.4g} mN, ratio {ld.force_world[2] / w:.3f})")
    if at_bound:
        parts.append("with " + ", ".join(at_bound))
    elif sol.nfev >= budget:
        parts.append(f"evaluation budget {budget} spent")
    else:
        parts.append(f"solver stopped: {sol.message}")
    return "; ".join(parts)
