"""Periodic-orbit hover trim in MuJoCo and Floquet analysis of that orbit.

The averaged trim (:mod:`mjflap.flight.trim`) balances wingbeat-mean loads on a
tethered insect. In the full multibody simulation (:class:`mjflap.sim.Simulation`,
wings driven by servos, their inertial reactions shaking the body) hover is a
PERIODIC ORBIT: a body state at phase 0 of the wingbeat that the one-wingbeat
map returns to itself, with no net displacement. This module finds that orbit
by shooting and linearises the map about it (Floquet theory).

Body state (stability axes = world axes at trim, paper axes of
:mod:`mjflap.flight.stability`: X right, Y forward, Z up; SI, radians) of the thorax
(the free joint ``root``, origin at the body's centre of mass)::

    longitudinal  u = V_Y forward, w = V_Z up, q = Omega_X nose-up, theta pitch
    lateral       v = V_X right,   p = Omega_Y right wing down, r = Omega_Z, phi roll

V and Omega are in the HEADING frame (world axes turned by the yaw psi, so that
the 8-state map respects yaw invariance; MuJoCo's free-joint angular velocity
is body-frame and rotated accordingly); the attitude is R_WB = R_Z(psi) R_X(theta) R_Y(phi) in
paper axes relative to the model's hover attitude (identity root quaternion),
so ``theta`` is :mod:`mjflap.flight.trim`'s ``body_pitch``. Position and yaw psi are
left out of the state: the dynamics are invariant under horizontal/vertical
translation and yaw (gravity along Z, uniform still air), their Floquet
multipliers are exactly 1. So the monodromy matrix is 8 x 8 (lon, lat).

One-wingbeat map P. A run starts at t = 0 (phase 0) with the body state set
on the hover keyframe, the wings at their prescribed kinematic state PLUS the
orbit's own servo tracking error at phase 0 (joint angle and rate offsets),
and the one-step-lagged acceleration the aerodynamics uses for added mass set
to the orbit's (:meth:`mjflap.sim.AeroInjector.prime`). Those wing quantities
are found by fixed-point iteration around the shooting solve (values at t = T
of the previous solve); the 1 kHz, critically damped servos forget their
initial error within ~1 ms (e^-240 over a wingbeat), so one or two passes
make the start state a true periodic state of the full system (body AND wings)
and the wing-servo multipliers (~0) drop out of the 8 x 8 monodromy matrix.
This matters: the orbit's tracking error at phase 0 is only ~0.9 mrad, but an
orbit solved with the wings started exactly on the kinematics (one pass) is
off by ~1e-3 rad of pitch per wingbeat in continued flight (3 mm, 0.04 rad of
drift after 20 wingbeats, against < 1e-10 m, 1e-9 rad with the fixed point).
The model timestep is set to T/N (N = ceil(T / model timestep), fixed during
the solve, so dt changes by < 0.3 %) so that one wingbeat is exactly N steps
and the discrete map is exactly T-periodic.

Shooting (6 x 6): unknowns frequency, mean stroke angle (both wings, the
averaged trim's unknowns) and the phase-0 state theta0, u0, w0, q0; residuals
the change over one wingbeat of u, w, q, theta and the net forward and
vertical displacement of the thorax (MuJoCo world x and z). Lateral states are
zero by symmetry and stay so (reported). Newton's method with central
finite-difference Jacobians over the full simulation, backtracking, bounded
iterations; tolerances :data:`TOLERANCES`.

Floquet analysis: monodromy M = dP/dx by central differences of the full
simulation in each of the 8 states (step ``relative_step`` x U_ref, U_ref / R,
1 rad; repeated at half the step, Richardson-extrapolated and the difference
reported), multipliers mu = eig(M) and exponents lambda = ln(mu) / T (principal
logarithm; a negative real multiplier gives Im lambda = pi / T, a period-doubling
"flip", not a slow oscillation). Compared with the averaged eigenvalues of
:func:`mjflap.flight.stability.averaged_stability`: Wu & Sun (2012, J R Soc Interface
9:2033) show that cycle averaging fails when the wing/body mass ratio and
frequency ratio are hawkmoth-like, so differences are expected and reported,
not forced to agree.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from mjflap.core.coefficients import CoefficientSet
from mjflap.core.kinematics import HoverParameters, hover_kinematics, rot_x, rot_y, rot_z
from mjflap.errors import InputError, SimulationError
from mjflap.sim.model import ROOT_JOINT, load_model
from mjflap.sim.morphology import M_MAP
from mjflap.sim.simulation import Simulation

if TYPE_CHECKING:
    from mjflap.flight.trim import TrimResult
    from mjflap.sim.morphology import Morphology

__all__ = ["LATERAL", "LONGITUDINAL", "STATES", "TOLERANCES", "Flight", "FloquetResult",
           "OrbitStart", "PeriodicTrim", "floquet", "fly", "parse_perturbation",
           "periodic_trim", "plot_perturbation", "state_of"]

LONGITUDINAL = ("u", "w", "q", "theta")
LATERAL = ("v", "p", "r", "phi")
STATES = LONGITUDINAL + LATERAL
STATE_UNITS = {"u": "m/s", "w": "m/s", "v": "m/s", "q": "rad/s", "p": "rad/s", "r": "rad/s",
               "theta": "rad", "phi": "rad"}
UNKNOWNS = ("frequency", "mean_stroke", "theta0", "u0", "w0", "q0")
UNKNOWN_UNITS = ("Hz", "rad", "rad", "m/s", "m/s", "rad/s")
RESIDUALS = ("du", "dw", "dq", "dtheta", "dx", "dz")
#: Convergence tolerances of the one-wingbeat residuals [m/s, m/s, rad/s, rad, m, m].
#: Chosen so that 20 wingbeats of the unstable hover (growth ~10x, averaged model)
#: stay below 1e-5 m/s, 1e-5 m and 1e-5 rad of drift from the residual alone.
TOLERANCES = {"du": 1e-8, "dw": 1e-8, "dq": 1e-6, "dtheta": 1e-9, "dx": 1e-10, "dz": 1e-10}
#: central-difference steps of the shooting Jacobian [Hz, rad, rad, m/s, m/s, rad/s]
JACOBIAN_STEPS = np.array([1e-4, 1e-5, 1e-6, 1e-5, 1e-5, 1e-4])


# --------------------------------------------------------------------------
# Body state <-> MuJoCo state
# --------------------------------------------------------------------------


def attitude_paper(psi: float, theta: float, phi: float) -> np.ndarray:
    """R_WB = R_Z(psi) R_X(theta) R_Y(phi), paper axes, (3, 3)."""
    return rot_z(psi) @ rot_x(theta) @ rot_y(phi)


def euler_paper(rot: np.ndarray) -> tuple[float, float, float]:
    """(psi, theta, phi) of a paper-axes attitude (inverse of :func:`attitude_paper`)."""
    theta = math.asin(max(-1.0, min(1.0, rot[2, 1])))
    phi = math.atan2(-rot[2, 0], rot[2, 2])
    psi = math.atan2(-rot[0, 1], rot[1, 1])
    return psi, theta, phi


def state_of(qpos: np.ndarray, qvel: np.ndarray, qpos_adr: int = 0, dof_adr: int = 0
             ) -> tuple[np.ndarray, np.ndarray, float]:
    """(body state (8,) in :data:`STATES` order, thorax position (3,) MuJoCo world
    [m], yaw psi [rad]) from a free-joint qpos/qvel."""
    quat = qpos[qpos_adr + 3:qpos_adr + 7]
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, float))
    r_mj = rot.reshape(3, 3)
    r_p = M_MAP.T @ r_mj @ M_MAP
    psi, theta, phi = euler_paper(r_p)
    heading = rot_z(-psi)  # world -> heading frame (yaw removed: yaw invariance)
    vel = heading @ (M_MAP.T @ qvel[dof_adr:dof_adr + 3])  # paper (X right, Y fwd, Z up)
    rate = heading @ (M_MAP.T @ (r_mj @ qvel[dof_adr + 3:dof_adr + 6]))
    x = np.array([vel[1], vel[2], rate[0], theta, vel[0], rate[1], rate[2], phi])
    return x, np.array(qpos[qpos_adr:qpos_adr + 3], float), psi


def _set_state(data: mujoco.MjData, x: np.ndarray, position: np.ndarray, psi: float,
               qpos_adr: int, dof_adr: int) -> None:
    u, w, q, theta, v, p, r, phi = (float(c) for c in x)
    r_mj = M_MAP @ attitude_paper(psi, theta, phi) @ M_MAP.T
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, r_mj.ravel())
    data.qpos[qpos_adr:qpos_adr + 3] = position
    data.qpos[qpos_adr + 3:qpos_adr + 7] = quat
    heading = rot_z(psi)
    data.qvel[dof_adr:dof_adr + 3] = M_MAP @ (heading @ np.array([v, u, w]))
    data.qvel[dof_adr + 3:dof_adr + 6] = r_mj.T @ (M_MAP @ (heading @ np.array([q, p, r])))


def _root(model: mujoco.MjModel, what: str) -> tuple[int, int]:
    """(qpos address, dof address) of the free root joint, or a clear InputError."""
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ROOT_JOINT)
    if jid < 0 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
        got = "no joint named" if jid < 0 else "a non-free joint"
        raise InputError(f"{what}: the model has {got} {ROOT_JOINT!r} (a held body, e.g. "
                         "mjflap.sim.held_model()); a periodic orbit of free flight needs the "
                         "free-flying model (mjflap.sim.model.load_model())")
    return int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])


def state_scale(frequency: float, stroke_amplitude: float, wing_length: float) -> np.ndarray:
    """(8,) factors making the state dimensionless: 1/U_ref for velocities,
    R/U_ref for rates, 1 for angles; U_ref = 2 Phi f R (as :mod:`mjflap.flight.stability`)."""
    u_ref = 2.0 * stroke_amplitude * frequency * wing_length
    t_ref = wing_length / u_ref
    return np.array([1 / u_ref, 1 / u_ref, t_ref, 1.0, 1 / u_ref, t_ref, t_ref, 1.0])


def _wing_length(coeffs: CoefficientSet) -> float:
    pf = coeffs.planform
    return float(pf.r[-1] + 0.5 * pf.dr[-1])


# --------------------------------------------------------------------------
# The one-wingbeat map
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class OrbitStart:
    """Start of a run at phase 0 (see module doc).

    body (8,): body state (:data:`STATES`); position (3,): thorax position,
    MuJoCo world [m]; wing_qpos_offset, wing_qvel_offset (6,): wing joint angle
    [rad] and rate [rad/s] minus the prescribed kinematics (the servos'
    tracking error on the orbit); qacc (nv,) or None: previous-step
    acceleration for the added-mass loads (None: that of ``mj_forward``).
    """

    body: np.ndarray
    position: np.ndarray
    wing_qpos_offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    wing_qvel_offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    qacc: np.ndarray | None = None

    def with_body(self, body: np.ndarray) -> OrbitStart:
        return replace(self, body=np.asarray(body, float))


@dataclass(frozen=True)
class _Beats:
    states: np.ndarray  # (K+1, 8)
    positions: np.ndarray  # (K+1, 3)
    yaw: np.ndarray  # (K+1,)
    end: OrbitStart  # the wing quantities at the end, for the fixed point


class _Shooter:
    """Builds and caches simulations per (frequency, mean stroke) and runs beats."""

    def __init__(self, model: mujoco.MjModel, coeffs: CoefficientSet, base: HoverParameters,
                 steps: int) -> None:
        self.model, self.coeffs, self.base, self.steps = model, coeffs, base, steps
        self.qadr, self.vadr = _root(model, "periodic trim")
        self._cache: dict[tuple[float, float], Simulation] = {}
        self.beats_run = 0

    def parameters(self, frequency: float, mean_stroke: float) -> HoverParameters:
        return replace(self.base, frequency=float(frequency), mean_stroke=float(mean_stroke))

    def simulation(self, frequency: float, mean_stroke: float, record_every: int | None = None,
                   cache: bool = True) -> Simulation:
        key = (float(frequency), float(mean_stroke))
        if cache and record_every is None and key in self._cache:
            return self._cache[key]
        model = copy.copy(self.model)
        model.opt.timestep = 1.0 / (frequency * self.steps)
        kin = hover_kinematics(self.parameters(frequency, mean_stroke))
        sim = Simulation(model, kin, self.coeffs, record_every=record_every or self.steps)
        if cache and record_every is None:
            if len(self._cache) >= 8:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = sim
        return sim

    def start(self, sim: Simulation, st: OrbitStart, psi: float = 0.0) -> None:
        """Reset ``sim`` and put it on ``st`` (accelerations primed, see module doc)."""
        m, d = sim.model, sim.data
        sim.reset()
        _set_state(d, st.body, st.position, psi, self.qadr, self.vadr)
        act = sim.actuation
        d.qpos[act.qpos_adr] += st.wing_qpos_offset
        d.qvel[act.dof_adr] += st.wing_qvel_offset
        d.xfrc_applied[:] = 0.0
        mujoco.mj_forward(m, d)
        for _ in range(2):  # loads consistent with the accelerations (as Simulation.reset)
            sim.injector.prime()
            sim.injector.compute(0.0)
            mujoco.mj_forward(m, d)
        if st.qacc is not None:
            d.qacc[:] = st.qacc
        sim.injector.prime()

    def run(self, sim: Simulation, st: OrbitStart, beats: int = 1) -> _Beats:
        self.start(sim, st)
        d = sim.data
        n = self.steps
        states = np.empty((beats + 1, 8))
        pos = np.empty((beats + 1, 3))
        yaw = np.empty(beats + 1)
        states[0], pos[0], yaw[0] = state_of(d.qpos, d.qvel, self.qadr, self.vadr)
        step = sim.step
        qv = d.qvel.copy()
        for k in range(beats):
            for _ in range(n - 1):
                step()
            qv[:] = d.qvel
            step()
            states[k + 1], pos[k + 1], yaw[k + 1] = state_of(d.qpos, d.qvel, self.qadr,
                                                             self.vadr)
        sim.check()
        self.beats_run += beats
        act = sim.actuation
        q_ref, qd_ref = act.targets(0.0)  # phase 0 = phase 1
        end = OrbitStart(body=states[-1], position=pos[-1],
                         wing_qpos_offset=d.qpos[act.qpos_adr] - q_ref,
                         wing_qvel_offset=d.qvel[act.dof_adr] - qd_ref,
                         qacc=(d.qvel - qv) / sim.model.opt.timestep)
        return _Beats(states=states, positions=pos, yaw=yaw, end=end)


# --------------------------------------------------------------------------
# Periodic trim
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class PeriodicTrim:
    """Periodic hover orbit of the full MuJoCo simulation (module doc).

    converged: all residuals within :data:`TOLERANCES`; reason: why not;
    parameters: the wing kinematics (both wings); frequency [Hz], mean_stroke
    [rad]; start: the phase-0 state (body, wing tracking offsets, lagged
    acceleration); residuals: one-wingbeat changes (:data:`RESIDUALS`, SI);
    lateral_residual: largest |v|, |p| R/U_ref, |r| R/U_ref, |phi| after one
    wingbeat (zero by symmetry); timestep [s] = period / steps_per_wingbeat;
    mean_pitch: wingbeat-mean theta [rad]; pitch_range: max - min of theta
    over the wingbeat [rad]; wing_tracking_offset: largest |wing joint angle
    - reference| at phase 0 [rad]; averaged: the averaged trim it started
    from; iterations (Newton, all passes), passes (fixed-point passes on the
    wing quantities), beats_simulated, elapsed_s.
    """

    converged: bool
    reason: str
    parameters: HoverParameters
    start: OrbitStart
    residuals: dict[str, float]
    lateral_residual: float
    timestep: float
    steps_per_wingbeat: int
    mean_pitch: float
    pitch_range: float
    wing_tracking_offset: float
    averaged: TrimResult
    iterations: int
    passes: int
    beats_simulated: int
    elapsed_s: float
    model: mujoco.MjModel = field(repr=False, compare=False)
    coeffs: CoefficientSet = field(repr=False, compare=False)

    @property
    def frequency(self) -> float:
        return self.parameters.frequency

    @property
    def mean_stroke(self) -> float:
        return self.parameters.mean_stroke

    @property
    def period(self) -> float:
        return 1.0 / self.parameters.frequency

    @property
    def scale(self) -> np.ndarray:
        """(8,) dimensionless state scale (:func:`state_scale`)."""
        p = self.parameters
        return state_scale(p.frequency, p.stroke_amplitude, _wing_length(self.coeffs))

    def shooter(self) -> _Shooter:
        base = self.parameters
        return _Shooter(self.model, self.coeffs, base, self.steps_per_wingbeat)

    def simulation(self, perturbation: Mapping[str, float] | np.ndarray | None = None, *,
                   record_every: int = 1, observers: Sequence = ()) -> Simulation:
        """A :class:`Simulation` placed on the orbit's phase-0 state, plus
        ``perturbation`` of the body state (names of :data:`STATES`, SI, or an
        (8,) array); run it with :meth:`Simulation.run`. Do not call its
        ``reset()`` (that returns to the keyframe)."""
        sh = self.shooter()
        sim = sh.simulation(self.frequency, self.mean_stroke, record_every=record_every,
                            cache=False)
        sim.observers = tuple(observers)
        delta = _perturbation_vector(perturbation)
        sh.start(sim, self.start.with_body(self.start.body + delta))
        return sim

    def to_dict(self) -> dict:
        x = self.start.body
        return {
            "converged": self.converged,
            "reason": self.reason,
            "unknowns": dict(zip(UNKNOWNS, [self.frequency, self.mean_stroke, float(x[3]),
                                            float(x[0]), float(x[1]), float(x[2])],
                                 strict=True)),
            "units": dict(zip(UNKNOWNS, UNKNOWN_UNITS, strict=True)),
            "averaged_trim": {"frequency": self.averaged.config.right.frequency,
                              "mean_stroke": self.averaged.config.right.mean_stroke,
                              "body_pitch": self.averaged.config.body_pitch},
            "start_state": dict(zip(STATES, x.tolist(), strict=True)),
            "start_position_m": self.start.position.tolist(),
            "residuals": self.residuals,
            "tolerances": TOLERANCES,
            "residual_units": {"du": "m/s", "dw": "m/s", "dq": "rad/s", "dtheta": "rad",
                               "dx": "m", "dz": "m"},
            "lateral_residual_scaled": self.lateral_residual,
            "mean_pitch_rad": self.mean_pitch,
            "pitch_range_rad": self.pitch_range,
            "wing_tracking_offset_rad": self.wing_tracking_offset,
            "timestep_s": self.timestep,
            "steps_per_wingbeat": self.steps_per_wingbeat,
            "period_s": self.period,
            "iterations": self.iterations,
            "passes": self.passes,
            "beats_simulated": self.beats_simulated,
            "elapsed_s": self.elapsed_s,
            "frames": "u=V_Y forward, w=V_Z up, q=Om_X nose-up, theta pitch (rel. hover "
                      "keyframe); v=V_X right, p=Om_Y, r=Om_Z, phi roll; world axes, thorax "
                      "(free joint) origin; dx, dz: net displacement over one wingbeat "
                      "(MuJoCo world x forward, z up)",
        }


def _residual(b: _Beats) -> np.ndarray:
    s0, s1 = b.states[0], b.states[1]
    dp = b.positions[1] - b.positions[0]
    return np.array([s1[0] - s0[0], s1[1] - s0[1], s1[2] - s0[2], s1[3] - s0[3], dp[0], dp[2]])


def periodic_trim(coeffs: CoefficientSet, model: mujoco.MjModel | None = None, *,
                  averaged: TrimResult | None = None, morph: Morphology | None = None,
                  max_iterations: int = 12, max_passes: int = 3,
                  wing_tolerance: float = 1e-10) -> PeriodicTrim:
    """Shooting solve for the periodic hover orbit (module doc).

    coeffs: aerodynamic coefficients (as for the averaged trim); model: the
    free-flying insect (default: the packaged hawkmoth; a model without the
    free joint ``root`` raises :class:`InputError`); averaged: the averaged
    trim to start from (default :func:`mjflap.flight.trim.trim` of ``coeffs`` and
    ``morph``, which must be the model's morphology); max_iterations: Newton
    iterations per pass; max_passes: fixed-point passes on the wing
    quantities, stopped when the phase-0 wing offsets change by less than
    ``wing_tolerance`` [rad, rad/s scaled by T]. Never raises for
    non-convergence: the result says why (``converged``, ``reason``).
    """
    from mjflap.flight.trim import trim

    t0 = time.perf_counter()
    model = load_model() if model is None else model
    if not isinstance(model, mujoco.MjModel):
        raise InputError(f"periodic_trim: model must be a mujoco.MjModel, got {type(model)}")
    qadr, vadr = _root(model, "periodic_trim")
    for name, v in (("max_iterations", max_iterations), ("max_passes", max_passes)):
        if not (isinstance(v, int) and v >= 1):
            raise InputError(f"periodic_trim: {name} must be an int >= 1, got {v!r}")
    if averaged is None:
        averaged = trim(coeffs, morph)
    if not averaged.converged:
        raise InputError(f"periodic_trim: the averaged trim did not converge ({averaged.reason})")
    cfg = averaged.config
    if cfg.left != cfg.right or cfg.body_roll != 0.0:
        raise InputError("periodic_trim: needs a left/right symmetric averaged trim "
                         "(no *_diff unknowns, body_roll = 0)")
    base = cfg.right
    steps = math.ceil(1.0 / (base.frequency * model.opt.timestep) - 1e-9)
    sh = _Shooter(model, coeffs, base, steps)
    d0 = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "hover")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, d0, key)
    position = d0.qpos[qadr:qadr + 3].copy()
    tol = np.array([TOLERANCES[k] for k in RESIDUALS])
    z = np.array([base.frequency, base.mean_stroke, cfg.body_pitch, 0.0, 0.0, 0.0])
    f_lo, f_hi = 0.8 * base.frequency, 1.2 * base.frequency
    extra = OrbitStart(body=np.zeros(8), position=position)
    iterations, reason, passes = 0, "", 0
    r = np.full(6, np.inf)
    last = None

    def start_of(zz: np.ndarray) -> OrbitStart:
        body = np.array([zz[3], zz[4], zz[5], zz[2], 0.0, 0.0, 0.0, 0.0])
        return replace(extra, body=body)

    def evaluate(zz: np.ndarray) -> tuple[np.ndarray, _Beats]:
        b = sh.run(sh.simulation(zz[0], zz[1]), start_of(zz))
        return _residual(b), b

    try:
        r, last = evaluate(z)
        for passes in range(1, max_passes + 1):  # noqa: B007 - reported
            for _ in range(max_iterations):
                if np.all(np.abs(r) <= tol):
                    break
                iterations += 1
                jac = np.empty((6, 6))
                for j in range(6):
                    e = np.zeros(6)
                    e[j] = JACOBIAN_STEPS[j]
                    jac[:, j] = (evaluate(z + e)[0] - evaluate(z - e)[0]) / (2 * e[j])
                dz = -np.linalg.solve(jac / tol[:, None], r / tol)
                merit = np.linalg.norm(r / tol)
                step = 1.0
                for _ in range(8):  # backtracking on the scaled residual norm
                    zn = z + step * dz
                    if f_lo <= zn[0] <= f_hi:
                        rn, bn = evaluate(zn)
                        if np.linalg.norm(rn / tol) < merit:
                            break
                    step *= 0.5
                else:
                    reason = (f"Newton step failed to reduce the residual at iteration "
                              f"{iterations} (scaled norm {merit:.3g})")
                    break
                z, r, last = zn, rn, bn
            if reason:
                break
            end = last.end
            change = max(float(np.max(np.abs(end.wing_qpos_offset - extra.wing_qpos_offset))),
                         float(np.max(np.abs(end.wing_qvel_offset - extra.wing_qvel_offset)))
                         / base.frequency)
            extra = replace(extra, wing_qpos_offset=end.wing_qpos_offset,
                            wing_qvel_offset=end.wing_qvel_offset, qacc=end.qacc)
            r, last = evaluate(z)  # residual with the updated wing quantities
            if change < wing_tolerance and np.all(np.abs(r) <= tol):
                break
    except (SimulationError, np.linalg.LinAlgError) as exc:
        reason = f"simulation failed during the shooting solve: {exc}"
    if not reason and not np.all(np.abs(r) <= tol):
        worst = int(np.argmax(np.abs(r) / tol))
        reason = (f"residual {RESIDUALS[worst]} = {r[worst]:.3g} exceeds tolerance "
                  f"{tol[worst]:.3g} after {iterations} Newton iterations in {passes} passes "
                  f"(max_iterations={max_iterations}, max_passes={max_passes})")
    converged = not reason
    st = start_of(z)
    params = sh.parameters(z[0], z[1])
    lateral, mean_pitch, pitch_range = math.nan, math.nan, math.nan
    if last is not None:
        scale = state_scale(params.frequency, params.stroke_amplitude, _wing_length(coeffs))
        lateral = float(np.max(np.abs(last.states[1, 4:] * scale[4:])))
        try:
            mean_pitch, pitch_range = _pitch_over_beat(sh, params, st)
        except SimulationError:
            pass
    return PeriodicTrim(
        converged=converged, reason=reason, parameters=params, start=st,
        residuals=dict(zip(RESIDUALS, (float(v) for v in r), strict=True)),
        lateral_residual=lateral, timestep=1.0 / (params.frequency * steps),
        steps_per_wingbeat=steps, mean_pitch=mean_pitch, pitch_range=pitch_range,
        wing_tracking_offset=float(np.max(np.abs(st.wing_qpos_offset))), averaged=averaged,
        iterations=iterations, passes=passes, beats_simulated=sh.beats_run,
        elapsed_s=time.perf_counter() - t0, model=model, coeffs=coeffs)


def _pitch_over_beat(sh: _Shooter, params: HoverParameters, st: OrbitStart
                     ) -> tuple[float, float]:
    sim = sh.simulation(params.frequency, params.mean_stroke, record_every=1, cache=False)
    sh.start(sim, st)
    traj = sim.run(1)
    th = np.array([state_of(q, v, sh.qadr, sh.vadr)[0][3]
                   for q, v in zip(traj.qpos, traj.qvel, strict=True)])
    return float(th.mean()), float(th.max() - th.min())


# --------------------------------------------------------------------------
# Floquet analysis
# --------------------------------------------------------------------------


def _classify(mu: complex, tiny: float = 1e-6) -> str:
    a = abs(mu)
    osc = abs(mu.imag) > tiny * max(a, 1.0)
    if abs(a - 1.0) <= tiny:
        return "neutral"
    if osc:
        return "unstable oscillatory" if a > 1 else "stable oscillatory"
    if mu.real < 0:
        return "unstable flip (period doubling)" if a > 1 else "stable flip (alternating)"
    return "divergence" if a > 1 else "subsidence"


@dataclass(frozen=True, kw_only=True)
class FloquetResult:
    """Floquet analysis of a :class:`PeriodicTrim` (module doc).

    monodromy (8, 8): dP/dx in :data:`STATES` order (SI); multipliers (8,)
    sorted by |mu|, largest first; exponents (8,) = ln(mu) / T [1/s];
    vectors (8, 8): eigenvectors (columns, SI state); longitudinal /
    lateral: multipliers of the diagonal blocks; coupling: largest
    off-diagonal-block entry of the scaled monodromy relative to its largest
    entry (0 by left/right symmetry); richardson_error: max |M(h) - M(h/2)|
    relative to max |M| (scaled); period [s]; scale (8,) the state scale;
    elapsed_s; beats_simulated.
    """

    monodromy: np.ndarray
    multipliers: np.ndarray
    exponents: np.ndarray
    vectors: np.ndarray
    longitudinal: np.ndarray
    lateral: np.ndarray
    coupling: float
    richardson_error: float
    period: float
    scale: np.ndarray
    step: np.ndarray
    elapsed_s: float
    beats_simulated: int

    def predict(self, delta0: np.ndarray, wingbeats: int) -> np.ndarray:
        """(K+1, 8) linear prediction of a body-state deviation at each wingbeat
        start: delta0 projected on the eigenvectors, each grown by mu^k."""
        c = np.linalg.solve(self.vectors, np.asarray(delta0, complex))
        k = np.arange(wingbeats + 1)[:, None]
        return np.real((self.multipliers[None, :] ** k * c[None, :]) @ self.vectors.T)

    def modes(self) -> list[dict]:
        """Multiplier, exponent, kind, block and dominant state of each mode
        (complex pairs listed once, Im >= 0)."""
        out = []
        tiny = 1e-9
        sv = self.vectors * self.scale[:, None]
        for i, mu in enumerate(self.multipliers):
            if mu.imag < -tiny * max(abs(mu), 1.0):
                continue
            lam = self.exponents[i]
            shape = sv[:, i]
            dom = int(np.argmax(np.abs(shape)))
            shape = shape / shape[dom]
            lon = float(np.linalg.norm(shape[:4]) ** 2 / np.linalg.norm(shape) ** 2)
            kind = _classify(complex(mu))
            grow = abs(lam.real)
            entry = {
                "multiplier": [float(mu.real), float(mu.imag)],
                "modulus": float(abs(mu)),
                "exponent": [float(lam.real), float(lam.imag)],
                "kind": kind,
                "block": "longitudinal" if lon > 0.5 else "lateral",
                "longitudinal_fraction": lon,
                "dominant": STATES[dom],
                "time_to_double_s" if lam.real > 0 else "time_to_half_s":
                    math.log(2) / grow if grow > 0 else None,
                "period_s": 2 * math.pi / abs(lam.imag) if abs(lam.imag) > tiny
                and "flip" not in kind else None,
                "shape_magnitude": dict(zip(STATES, np.abs(shape).tolist(), strict=True)),
                "shape_phase_deg": dict(zip(STATES, np.degrees(np.angle(shape)).tolist(),
                                            strict=True)),
            }
            out.append(entry)
        return out

    def to_dict(self, averaged=None) -> dict:
        """JSON-ready summary; ``averaged``: a :class:`mjflap.flight.stability.StabilityResult`
        to compare with (nearest-exponent matching per block, not forced)."""
        def pairs(a: np.ndarray) -> list[list[float]]:
            return [[float(x.real), float(x.imag)] for x in a]

        out = {
            "states": list(STATES),
            "state_units": STATE_UNITS,
            "monodromy": self.monodromy.tolist(),
            "multipliers": pairs(self.multipliers),
            "exponents": pairs(self.exponents),
            "multipliers_longitudinal_block": pairs(self.longitudinal),
            "multipliers_lateral_block": pairs(self.lateral),
            "exponents_longitudinal_block": pairs(np.log(self.longitudinal.astype(complex))
                                                  / self.period),
            "exponents_lateral_block": pairs(np.log(self.lateral.astype(complex))
                                             / self.period),
            "modes": self.modes(),
            "lon_lat_coupling": self.coupling,
            "richardson_relative_error": self.richardson_error,
            "period_s": self.period,
            "finite_difference_step": dict(zip(STATES, self.step.tolist(), strict=True)),
            "elapsed_s": self.elapsed_s,
            "beats_simulated": self.beats_simulated,
            "note": "exponents = ln(multiplier)/T (principal log; a negative real multiplier "
                    "gives Im = pi/T: period doubling, not an oscillation of that period)",
        }
        if averaged is not None:
            out["comparison"] = compare(self, averaged)
        return out


def monodromy_matrix(orbit: PeriodicTrim, step: np.ndarray) -> tuple[np.ndarray, int]:
    """Central-difference monodromy (8, 8) with per-state ``step`` [SI]."""
    sh = orbit.shooter()
    sim = sh.simulation(orbit.frequency, orbit.mean_stroke)
    m = np.empty((8, 8))
    for j in range(8):
        e = np.zeros(8)
        e[j] = step[j]
        plus = sh.run(sim, orbit.start.with_body(orbit.start.body + e)).states[1]
        minus = sh.run(sim, orbit.start.with_body(orbit.start.body - e)).states[1]
        m[:, j] = (plus - minus) / (2 * step[j])
    return m, sh.beats_run


def floquet(orbit: PeriodicTrim, *, relative_step: float = 1e-4,
            allow_unconverged: bool = False) -> FloquetResult:
    """Floquet multipliers and exponents of the periodic orbit (module doc).

    relative_step: finite-difference step in scaled state units (U_ref, U_ref/R,
    1 rad); Richardson extrapolation with half the step. Raises InputError for
    an unconverged orbit (unless ``allow_unconverged``) or a model without the
    free joint.
    """
    t0 = time.perf_counter()
    if not isinstance(orbit, PeriodicTrim):
        raise InputError(f"floquet: need a PeriodicTrim (periodic_trim(...)), got {type(orbit)}")
    _root(orbit.model, "floquet")
    if not orbit.converged and not allow_unconverged:
        raise InputError(f"floquet: the periodic trim did not converge ({orbit.reason})")
    if not (math.isfinite(relative_step) and 0 < relative_step < 0.1):
        raise InputError(f"floquet: relative_step must be in (0, 0.1), got {relative_step!r}")
    scale = orbit.scale
    h = relative_step / scale
    m1, n1 = monodromy_matrix(orbit, h)
    m2, n2 = monodromy_matrix(orbit, h / 2)
    mono = (4 * m2 - m1) / 3
    sc = scale[:, None] * mono / scale[None, :]  # dimensionless monodromy
    err = float(np.max(np.abs(scale[:, None] * (m1 - m2) / scale[None, :]))
                / np.max(np.abs(sc)))
    mu, vec = np.linalg.eig(mono)
    order = np.argsort(-np.abs(mu) - 1e-9 * np.sign(mu.imag))
    mu, vec = mu[order], vec[:, order]
    lam = np.log(mu.astype(complex)) / orbit.period
    lon = np.linalg.eigvals(mono[:4, :4])
    lat = np.linalg.eigvals(mono[4:, 4:])
    lon, lat = lon[np.argsort(-np.abs(lon))], lat[np.argsort(-np.abs(lat))]
    coupling = float(max(np.max(np.abs(sc[:4, 4:])), np.max(np.abs(sc[4:, :4])))
                     / np.max(np.abs(sc)))
    return FloquetResult(monodromy=mono, multipliers=mu, exponents=lam, vectors=vec,
                         longitudinal=lon, lateral=lat, coupling=coupling,
                         richardson_error=err, period=orbit.period, scale=scale, step=h,
                         elapsed_s=time.perf_counter() - t0, beats_simulated=n1 + n2)


def compare(fl: FloquetResult, averaged) -> dict:
    """Averaged eigenvalues vs Floquet exponents, each averaged eigenvalue matched
    to the nearest unused Floquet exponent of the same block; also the averaged
    model's predicted multipliers exp(lambda T). Nothing is forced to agree."""
    out = {}
    for block, a, ex in (("longitudinal", averaged.longitudinal, fl.longitudinal),
                         ("lateral", averaged.lateral, fl.lateral)):
        lam_avg = np.linalg.eigvals(a)
        lam_avg = lam_avg[np.argsort(-lam_avg.real)]
        lam_fl = np.log(ex.astype(complex)) / fl.period
        free = list(range(len(lam_fl)))
        rows = []
        for la in lam_avg:
            j = min(free, key=lambda i, la=la: abs(lam_fl[i] - la))
            free.remove(j)
            lf = lam_fl[j]
            rows.append({"averaged_eigenvalue": [float(la.real), float(la.imag)],
                         "averaged_multiplier": [float(np.exp(la * fl.period).real),
                                                 float(np.exp(la * fl.period).imag)],
                         "floquet_exponent": [float(lf.real), float(lf.imag)],
                         "floquet_multiplier": [float(ex[j].real), float(ex[j].imag)],
                         "difference": float(abs(lf - la)),
                         "stable_averaged": bool(la.real < 0),
                         "stable_floquet": bool(abs(ex[j]) < 1)})
        out[block] = rows
    out["note"] = ("Wu & Sun 2012 (J R Soc Interface 9:2033): cycle averaging is unreliable "
                   "for hawkmoth-like wing/body mass and frequency ratios; differences here "
                   "are reported, not fitted away")
    return out


# --------------------------------------------------------------------------
# Free flight from the orbit
# --------------------------------------------------------------------------


def _perturbation_vector(perturbation: Mapping[str, float] | np.ndarray | None) -> np.ndarray:
    if perturbation is None:
        return np.zeros(8)
    if isinstance(perturbation, Mapping):
        bad = [k for k in perturbation if k not in STATES]
        if bad:
            raise InputError(f"perturbation: unknown state(s) {', '.join(map(repr, bad))}; "
                             f"valid: {', '.join(STATES)} (SI: m/s, rad/s, rad)")
        out = np.zeros(8)
        for k, v in perturbation.items():
            if not math.isfinite(float(v)):
                raise InputError(f"perturbation: {k} must be finite, got {v!r}")
            out[STATES.index(k)] = float(v)
        return out
    arr = np.asarray(perturbation, float)
    if arr.shape != (8,) or not np.all(np.isfinite(arr)):
        raise InputError(f"perturbation: need 8 finite numbers ({', '.join(STATES)}), got "
                         f"{perturbation!r}")
    return arr


def parse_perturbation(text: str) -> dict[str, float]:
    """``STATE=VALUE,...`` (e.g. ``u=0.01,q=0.5``; SI) -> mapping, validated."""
    out: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        name, sep, value = part.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise InputError(f"--perturb expects STATE=VALUE,... with STATE in "
                             f"{', '.join(STATES)} (SI), got {text!r}")
    _perturbation_vector(out)
    return out


@dataclass(frozen=True, kw_only=True)
class Flight:
    """Body state at each wingbeat start of a flight from the orbit.

    states (K+1, 8); positions (K+1, 3) thorax, MuJoCo world [m]; yaw (K+1,)
    [rad]; deviation (K+1, 8) = states - orbit state; deviation_norm (K+1,) of
    the scaled deviation; position_drift (K+1,) |position - start| [m];
    perturbation (8,) applied at t = 0.
    """

    states: np.ndarray
    positions: np.ndarray
    yaw: np.ndarray
    deviation: np.ndarray
    deviation_norm: np.ndarray
    position_drift: np.ndarray
    perturbation: np.ndarray
    scale: np.ndarray

    def to_dict(self) -> dict:
        dev = self.deviation
        return {
            "wingbeats": int(len(self.states) - 1),
            "perturbation": dict(zip(STATES, self.perturbation.tolist(), strict=True)),
            "deviation_norm_scaled_per_wingbeat": self.deviation_norm.tolist(),
            "max_position_drift_m": float(np.max(self.position_drift)),
            "final_position_drift_m": float(self.position_drift[-1]),
            "max_abs_deviation": dict(zip(STATES, np.max(np.abs(dev), 0).tolist(),
                                          strict=True)),
            "max_abs_yaw_rad": float(np.max(np.abs(self.yaw))),
        }


def flight_of(orbit: PeriodicTrim, qpos: np.ndarray, qvel: np.ndarray,
              perturbation: np.ndarray | None = None) -> Flight:
    """:class:`Flight` from the free-joint states at successive wingbeat starts."""
    qadr, vadr = _root(orbit.model, "flight")
    rows = [state_of(q, v, qadr, vadr) for q, v in zip(qpos, qvel, strict=True)]
    states = np.array([r[0] for r in rows])
    pos = np.array([r[1] for r in rows])
    dev = states - orbit.start.body
    return Flight(states=states, positions=pos, yaw=np.array([r[2] for r in rows]),
                  deviation=dev, deviation_norm=np.linalg.norm(dev * orbit.scale, axis=1),
                  position_drift=np.linalg.norm(pos - orbit.start.position, axis=1),
                  perturbation=np.zeros(8) if perturbation is None else perturbation,
                  scale=orbit.scale)


def flight_from_trajectory(orbit: PeriodicTrim, sim: Simulation, traj,
                           perturbation: Mapping[str, float] | np.ndarray | None = None
                           ) -> Flight:
    """Wingbeat-start samples of a trajectory run from :meth:`PeriodicTrim.simulation`
    (``record_every`` must divide the steps per wingbeat) plus the final state
    when the run ended on a wingbeat boundary."""
    n = orbit.steps_per_wingbeat
    every = sim.record_every
    if n % every:
        raise InputError(f"flight: record_every {every} does not divide the "
                         f"{n} steps per wingbeat")
    rows = np.arange(0, len(traj), n // every)
    qpos, qvel = list(traj.qpos[rows]), list(traj.qvel[rows])
    if sim.step_count % n == 0 and sim.step_count // n == len(rows):
        qpos.append(sim.data.qpos.copy())
        qvel.append(sim.data.qvel.copy())
    return flight_of(orbit, np.array(qpos), np.array(qvel),
                     _perturbation_vector(perturbation))


def fly(orbit: PeriodicTrim, wingbeats: int = 20,
        perturbation: Mapping[str, float] | np.ndarray | None = None) -> Flight:
    """Fly ``wingbeats`` wingbeats from the orbit (plus ``perturbation``)."""
    if not (isinstance(wingbeats, int) and wingbeats >= 1):
        raise InputError(f"fly: wingbeats must be an int >= 1, got {wingbeats!r}")
    delta = _perturbation_vector(perturbation)
    sim = orbit.simulation(delta, record_every=orbit.steps_per_wingbeat)
    traj = sim.run(wingbeats)
    return flight_from_trajectory(orbit, sim, traj, delta)


def plot_perturbation(flight: Flight, fl: FloquetResult | None, path: str,
                      title: str = "") -> None:
    """Norm of the scaled body-state deviation from the orbit per wingbeat,
    against the Floquet prediction (initial deviation projected on the
    monodromy eigenvectors, grown by mu^k)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.arange(len(flight.deviation_norm))
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    a.semilogy(k, np.maximum(flight.deviation_norm, 1e-300), "ko-", ms=3,
               label="simulation (MuJoCo)")
    if fl is not None:
        pred = fl.predict(flight.deviation[0], len(k) - 1)
        a.semilogy(k, np.linalg.norm(pred * flight.scale, axis=1), "r--",
                   label="Floquet prediction $M^k\\delta_0$")
        c = np.abs(np.linalg.solve(fl.vectors, flight.deviation[0].astype(complex)))
        excited = c > 1e-6 * max(float(c.max()), 1e-300)
        mu = max(fl.multipliers[excited], key=abs) if np.any(excited) else 1.0
        a.semilogy(k, flight.deviation_norm[0] * abs(mu) ** k, ":", color="gray",
                   label=f"$|\\mu|^k$ of the fastest excited mode, $|\\mu|$ = {abs(mu):.3f}")
    a.set_ylabel("|scaled deviation from orbit|")
    a.legend(fontsize=8)
    a.set_title(title or "perturbation growth about the periodic hover orbit")
    for i, name in enumerate(STATES):
        b.plot(k, flight.deviation[:, i] * flight.scale[i], lw=1, label=name)
    b.set_xlabel("wingbeat")
    b.set_ylabel("scaled deviation")
    b.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
