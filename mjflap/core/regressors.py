"""Kinematic regressors of the quasi-steady model: k_f of eq 2.7 and k_t of
eq 2.13, shared by BEM and CIQSM (they differ only in the coefficients l_f, l_t).

For each sample the wing-frame force is ``F = k_fl @ l_f`` (eq 2.7, k_fl is
3 x 9) and the wing-frame torque about the pivot is ``T = k_tl @ l_t``
(eq 2.12-2.13, 3 x 18; columns 0-8 translational torque, 9-17 rotational
torque about the span axis). The nine columns follow eq 2.6/2.8:

=====  ===========================================  ==========
name   regressor (still air, pivot at rest)          direction
=====  ===========================================  ==========
tc1    (AoA^3 - pi/2 AoA^2) |v|^2                    lift e_L
tc2    (AoA^2 - pi/2 AoA) |v|^2                      lift e_L
td1    cos^2(AoA) |v|^2                              drag e_D
td2    sin^2(AoA) |v|^2                              drag e_D
rc     dalpha |v|                                    normal y
am1    a_y                                           normal y
am2    dalpha v_x                                    normal y
am3    ddalpha                                       normal y
rd     dalpha |dalpha|                               normal y
=====  ===========================================  ==========

v = (v_x, v_y) is the eq 2.2 velocity of the feathering axis per unit radius,
(omega_y, -omega_x); a_y = -domega_x + omega_y omega_z its normal acceleration
per unit radius; AoA = atan2(|v_y|, |v_x|) in [0, pi/2]; e_D = -v/|v|; e_L is
perpendicular to v in the chord-normal plane with the sign of the normal force,
sgn(v_x v_y) (v_y, -v_x)/|v|.

Air velocity seen by the strips. When the pivot moves relative to the air
(body motion, wind, freestream) strip i at radius r_i sees u_i = V + r_i v and
each regressor becomes a shape-weighted strip average, normalised so that with
V = 0 it equals the lumped form above *exactly*::

    k_j = sum_i w_ij g_j(u_i) / sum_i w_ij r_i^p_j

(w = c dr and p = 2 for tc/td; w = c^2 dr and p = 1 for rc, am1, am2; am3 and
rd do not depend on the strip velocity). The translational-torque regressors
use the same sums with one more power of r, so the spanwise centre of
pressure follows the actual loading. The lumped coefficients keep the meaning
of eq 2.6 (I_tc1 = 1/2 rho C_L1 int r^2 c dr, ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjflap.core.kinematics import eq21_sample_sincos
from mjflap.core.wing import Planform
from mjflap.jit import njit

FORCE_TERMS = ("tc1", "tc2", "td1", "td2", "rc", "am1", "am2", "am3", "rd")
TORQUE_TERMS = tuple(f"tt_{n}" for n in FORCE_TERMS) + tuple(f"rt_{n}" for n in FORCE_TERMS)
#: The five quasi-steady forces of eq 2.3 and the columns of each.
GROUPS = {"tc": (0, 1), "td": (2, 3), "rc": (4,), "am": (5, 6, 7), "rd": (8,)}
GROUP_NAMES = tuple(GROUPS)
#: first column of each eq 2.3 group (tc, td, rc, am, rd), then the end
_GROUP_BOUNDS = np.array([0, 2, 4, 5, 8, 9])
_ONES3 = np.ones(3)

HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class StripWeights:
    """Normalised strip weights of a planform for the regressor sums, each (S,).

    ``a_force = c dr / sum(c r^2 dr)``, ``a_torque = c dr r / sum(c r^3 dr)``
    (tc, td); ``b_force = c^2 dr / sum(c^2 r dr)``, ``b_torque = c^2 dr r /
    sum(c^2 r^2 dr)`` (rc, am1, am2).
    """

    r: np.ndarray
    a_force: np.ndarray
    a_torque: np.ndarray
    b_force: np.ndarray
    b_torque: np.ndarray

    @classmethod
    def from_planform(cls, planform: Planform) -> StripWeights:
        r, c, dr = planform.r, planform.chord, planform.dr
        wa, wb = c * dr, c * c * dr
        return cls(
            r=np.ascontiguousarray(r),
            a_force=wa / np.sum(wa * r**2),
            a_torque=wa * r / np.sum(wa * r**3),
            b_force=wb / np.sum(wb * r),
            b_torque=wb * r / np.sum(wb * r**2),
        )


@njit(inline="always")
def _translational(ux: float, uy: float, out: np.ndarray, scale: float) -> None:
    """Add scale * (tc1, tc2, td1, td2) vectors of velocity (ux, uy) to out[2, 4]."""
    speed2 = ux * ux + uy * uy
    if speed2 == 0.0:
        return
    speed = math.sqrt(speed2)
    aoa = math.atan2(abs(uy), abs(ux))
    g1 = aoa * aoa * (aoa - HALF_PI)
    g2 = aoa * (aoa - HALF_PI)
    sgn = 1.0 if ux * uy >= 0.0 else -1.0
    # |u|^2 e_L = sgn |u| (uy, -ux);  |u|^2 e_D = -|u| u
    lx, ly = sgn * speed * uy, -sgn * speed * ux
    out[0, 0] += scale * g1 * lx
    out[1, 0] += scale * g1 * ly
    out[0, 1] += scale * g2 * lx
    out[1, 1] += scale * g2 * ly
    cx = ux * ux / speed  # cos^2 |u|
    sx = uy * uy / speed  # sin^2 |u|
    out[0, 2] -= scale * cx * ux
    out[1, 2] -= scale * cx * uy
    out[0, 3] -= scale * sx * ux
    out[1, 3] -= scale * sx * uy


@njit(inline="always")
def _sample_still(omega, domega, dalpha, ddalpha, kf, kt):
    """Lumped eq 2.6 regressors (pivot at rest in still air) into kf, kt (2, 9)."""
    vx, vy = omega[1], -omega[0]
    for a in range(2):
        for j in range(4):
            kf[a, j] = 0.0
    _translational(vx, vy, kf, 1.0)
    kf[0, 4:] = 0.0
    kf[1, 4] = dalpha * math.sqrt(vx * vx + vy * vy)
    kf[1, 5] = -domega[0] + omega[1] * omega[2]  # test_jit: scaled term
    kf[1, 6] = dalpha * vx
    kf[1, 7] = ddalpha
    kf[1, 8] = dalpha * abs(dalpha)
    for a in range(2):  # kt = kf (element-wise: no temporary, usable without NRT)
        for j in range(9):
            kt[a, j] = kf[a, j]


@njit(inline="always")
def _sample_strips(omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, kf, kt):
    """Strip-averaged regressors (pivot velocity ``vel`` relative to the air and
    acceleration ``acc``, wing frame) into kf (force) and kt (translational torque).

    The same sums as :func:`_translational` applied per strip with the weights
    ``aw`` (into kf) and ``at`` (into kt), in the same operation order, with the
    strip's speed and AoA (one sqrt and one atan2) shared by both and the sums
    kept in registers (not re-stored into kf/kt every strip)."""
    vx, vy = omega[1], -omega[0]
    ay = -domega[0] + omega[1] * omega[2]
    v0, v1, a1 = vel[0], vel[1], acc[1]
    f0 = f1 = f2 = f3 = f4 = f5 = f6 = f7 = 0.0  # kf[0, 0:4], kf[1, 0:4]
    t0 = t1 = t2 = t3 = t4 = t5 = t6 = t7 = 0.0  # kt[0, 0:4], kt[1, 0:4]
    f_rc = f_am1 = f_am2 = t_rc = t_am1 = t_am2 = 0.0
    for i in range(r.shape[0]):
        ux = v0 + r[i] * vx
        uy = v1 + r[i] * vy
        speed2 = ux * ux + uy * uy
        speed = math.sqrt(speed2)
        if speed2 != 0.0:  # _translational adds nothing at zero speed
            aoa = math.atan2(abs(uy), abs(ux))
            g1 = aoa * aoa * (aoa - HALF_PI)
            g2 = aoa * (aoa - HALF_PI)
            sgn = 1.0 if ux * uy >= 0.0 else -1.0
            lx, ly = sgn * speed * uy, -sgn * speed * ux
            cx = ux * ux / speed
            sx = uy * uy / speed
            w = aw[i]
            f0 += w * g1 * lx
            f4 += w * g1 * ly
            f1 += w * g2 * lx
            f5 += w * g2 * ly
            f2 -= w * cx * ux
            f6 -= w * cx * uy
            f3 -= w * sx * ux
            f7 -= w * sx * uy
            w = at[i]
            t0 += w * g1 * lx
            t4 += w * g1 * ly
            t1 += w * g2 * lx
            t5 += w * g2 * ly
            t2 -= w * cx * ux
            t6 -= w * cx * uy
            t3 -= w * sx * ux
            t7 -= w * sx * uy
        an = a1 + r[i] * ay
        f_rc += bw[i] * dalpha * speed
        f_am1 += bw[i] * an
        f_am2 += bw[i] * dalpha * ux
        t_rc += bt[i] * dalpha * speed
        t_am1 += bt[i] * an
        t_am2 += bt[i] * dalpha * ux
    kf[0, 0], kf[0, 1], kf[0, 2], kf[0, 3] = f0, f1, f2, f3
    kf[1, 0], kf[1, 1], kf[1, 2], kf[1, 3] = f4, f5, f6, f7
    kt[0, 0], kt[0, 1], kt[0, 2], kt[0, 3] = t0, t1, t2, t3
    kt[1, 0], kt[1, 1], kt[1, 2], kt[1, 3] = t4, t5, t6, t7
    for j in range(4, 9):
        kf[0, j] = 0.0
        kt[0, j] = 0.0
    kf[1, 4], kf[1, 5], kf[1, 6] = f_rc, f_am1, f_am2
    kt[1, 4], kt[1, 5], kt[1, 6] = t_rc, t_am1, t_am2
    kf[1, 7] = ddalpha
    kf[1, 8] = dalpha * abs(dalpha)
    kt[1, 7] = kf[1, 7]
    kt[1, 8] = kf[1, 8]


@njit(inline="always")
def _sample(omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, kf, kt, still):
    """Regressors of one sample: kf (2, 9) force and kt (2, 9) translational-torque
    kernels in the wing frame (x, y rows; z is zero)."""
    if still:
        _sample_still(omega, domega, dalpha, ddalpha, kf, kt)
    else:
        _sample_strips(omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, kf, kt)


@njit()
def _batch(omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, still, kf, kt):
    if still:
        for n in range(omega.shape[0]):
            _sample_still(omega[n], domega[n], dalpha[n], ddalpha[n], kf[n], kt[n])
    else:
        for n in range(omega.shape[0]):
            _sample_strips(omega[n], domega[n], dalpha[n], ddalpha[n], vel[n], acc[n], r, aw,
                           at, bw, bt, kf[n], kt[n])


def regressors(
    angular_velocity: np.ndarray,
    angular_acceleration: np.ndarray,
    feathering_rate: np.ndarray,
    feathering_acceleration: np.ndarray,
    weights: StripWeights,
    pivot_velocity: np.ndarray | None = None,
    pivot_acceleration: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Force and translational-torque regressor kernels, each (N, 2, 9), wing frame.

    angular_velocity, angular_acceleration: (N, 3) wing frame [rad/s, rad/s^2];
    feathering_rate / _acceleration: (N,) [rad/s, rad/s^2]; pivot_velocity
    relative to the air and pivot_acceleration: (N, 3) wing frame [m/s, m/s^2],
    None for a pivot at rest in still air (the exact lumped forms of eq 2.6).
    Row 0 is the chordwise x component, row 1 the normal y component.
    """
    omega = np.ascontiguousarray(angular_velocity, float)
    n = omega.shape[0]
    still = pivot_velocity is None and pivot_acceleration is None
    vel = np.zeros((n, 3)) if pivot_velocity is None else np.ascontiguousarray(pivot_velocity,
                                                                              float)
    acc = np.zeros((n, 3)) if pivot_acceleration is None else np.ascontiguousarray(
        pivot_acceleration, float)
    kf = np.empty((n, 2, 9))
    kt = np.empty((n, 2, 9))
    _batch(omega, np.ascontiguousarray(angular_acceleration, float),
           np.ascontiguousarray(feathering_rate, float),
           np.ascontiguousarray(feathering_acceleration, float), vel, acc, weights.r,
           weights.a_force, weights.a_torque, weights.b_force, weights.b_torque, still, kf, kt)
    return kf, kt


@njit(inline="always")
def _accumulate(n, rot, omega, kf, kt, fw, tw, lf, ltt, lrt, force_terms, torque_terms,
                power_terms, force, torque, power, fscale, tscale, pscale):
    """Regressors (kf, kt) x coefficients of sample n: per-term wing-frame force and
    torque, rotated to the global frame by ``rot`` (3, 3); power -T.omega. Global
    components are multiplied by fscale / tscale (3,) and power by pscale (ones for
    one wing; 1 + d, 1 - d, 2 for a wing plus its mirror image by diag(d))."""
    # wing-frame per-term loads; the eq 2.3 groups are contiguous column ranges
    for g in range(5):
        j0, j1 = _GROUP_BOUNDS[g], _GROUP_BOUNDS[g + 1]
        f0 = f1 = t0 = t1 = t2 = 0.0
        for j in range(j0, j1):
            f0 += kf[0, j] * lf[j]
            f1 += kf[1, j] * lf[j]
            t0 -= kt[1, j] * ltt[j]
            t1 += kt[0, j] * ltt[j]
            t2 += kf[1, j] * lrt[j]
        fw[g, 0], fw[g, 1] = f0, f1
        tw[g, 0], tw[g, 1], tw[g, 2] = t0, t1, t2
    p = 0.0
    fx = fy = fz = tx = ty = tz = 0.0
    for g in range(5):
        pg = -pscale * (tw[g, 0] * omega[0] + tw[g, 1] * omega[1] + tw[g, 2] * omega[2])
        power_terms[n, g] = pg
        p += pg
        f_0 = fscale[0] * (rot[0, 0] * fw[g, 0] + rot[0, 1] * fw[g, 1])
        f_1 = fscale[1] * (rot[1, 0] * fw[g, 0] + rot[1, 1] * fw[g, 1])
        f_2 = fscale[2] * (rot[2, 0] * fw[g, 0] + rot[2, 1] * fw[g, 1])
        t_0 = tscale[0] * (rot[0, 0] * tw[g, 0] + rot[0, 1] * tw[g, 1] + rot[0, 2] * tw[g, 2])
        t_1 = tscale[1] * (rot[1, 0] * tw[g, 0] + rot[1, 1] * tw[g, 1] + rot[1, 2] * tw[g, 2])
        t_2 = tscale[2] * (rot[2, 0] * tw[g, 0] + rot[2, 1] * tw[g, 1] + rot[2, 2] * tw[g, 2])
        force_terms[n, g, 0], force_terms[n, g, 1], force_terms[n, g, 2] = f_0, f_1, f_2
        torque_terms[n, g, 0], torque_terms[n, g, 1], torque_terms[n, g, 2] = t_0, t_1, t_2
        fx += f_0
        fy += f_1
        fz += f_2
        tx += t_0
        ty += t_1
        tz += t_2
    power[n] = p
    force[n, 0], force[n, 1], force[n, 2] = fx, fy, fz
    torque[n, 0], torque[n, 1], torque[n, 2] = tx, ty, tz


# The batch kernels never allocate (scratch arrays come in), so they are compiled
# without numba's reference counting, which otherwise costs an atomic incref/decref
# per array view per sample (as in mjflap.sim).
@njit(_nrt=False)
def _loads(rot, omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, still, lf, ltt,
           lrt, kf, kt, fw, tw, force_terms, torque_terms, power_terms, force, torque, power):
    """Fused regressors x coefficients for N samples: per-term loads (N, 5, 3)
    force and torque in the global frame (via rot), (N, 5) power, and their
    sums over the terms (N, 3), (N, 3), (N,). kf, kt (2, 9), fw, tw (5, 3): scratch."""
    for n in range(omega.shape[0]):
        if still:
            _sample_still(omega[n], domega[n], dalpha[n], ddalpha[n], kf, kt)
        else:
            _sample_strips(omega[n], domega[n], dalpha[n], ddalpha[n], vel[n], acc[n], r, aw,
                           at, bw, bt, kf, kt)
        _accumulate(n, rot[n], omega[n], kf, kt, fw, tw, lf, ltt, lrt, force_terms,
                    torque_terms, power_terms, force, torque, power, _ONES3, _ONES3, 1.0)


@njit(_nrt=False)
def _loads_eq21(theta_sp, sin, cos, rates, accs, lf, ltt, lrt, kf, kt, fw, tw, rot, omega,
                domega, fscale, tscale, pscale, force_terms, torque_terms, power_terms, force,
                torque, power):
    """:func:`_loads` in still air straight from the sines and cosines (3, N) of the
    eq 2.1 angles (vectorised by numpy outside), their rates and accelerations:
    T_w-g, omega and domega per sample in scratch (rot (3, 3), omega, domega (3,))."""
    csp, ssp = math.cos(theta_sp), math.sin(theta_sp)
    for n in range(sin.shape[1]):
        eq21_sample_sincos(csp, ssp, sin[0, n], cos[0, n], sin[1, n], cos[1, n], sin[2, n],
                        cos[2, n], rates, accs, n, rot, omega, domega)
        _sample_still(omega, domega, rates[2, n], accs[2, n], kf, kt)
        _accumulate(n, rot, omega, kf, kt, fw, tw, lf, ltt, lrt, force_terms, torque_terms,
                    power_terms, force, torque, power, fscale, tscale, pscale)




def _outputs(n: int) -> tuple[np.ndarray, ...]:
    """Per-term force, torque, power and their totals for n samples (uninitialised)."""
    return (np.empty((n, 5, 3)), np.empty((n, 5, 3)), np.empty((n, 5)), np.empty((n, 3)),
            np.empty((n, 3)), np.empty(n))


def _scratch() -> tuple[np.ndarray, ...]:
    return np.empty((2, 9)), np.empty((2, 9)), np.empty((5, 3)), np.empty((5, 3))


def loads(rot, omega, domega, dalpha, ddalpha, weights: StripWeights, lf, ltt, lrt,
          pivot_velocity=None, pivot_acceleration=None):
    """Per-term global force/torque (N, 5, 3) and power (N, 5) of one wing, then
    their totals (N, 3), (N, 3), (N,); see :func:`regressors` for the inputs and
    :mod:`mjflap.core.aero` for the meaning."""
    omega = np.ascontiguousarray(omega, float)
    n = omega.shape[0]
    still = pivot_velocity is None and pivot_acceleration is None
    vel = _zeros3(n) if pivot_velocity is None else np.ascontiguousarray(pivot_velocity, float)
    acc = _zeros3(n) if pivot_acceleration is None else np.ascontiguousarray(
        pivot_acceleration, float)
    out = _outputs(n)
    _loads(np.ascontiguousarray(rot, float), omega, np.ascontiguousarray(domega, float),
           np.ascontiguousarray(dalpha, float), np.ascontiguousarray(ddalpha, float), vel, acc,
           weights.r, weights.a_force, weights.a_torque, weights.b_force, weights.b_torque,
           still, np.ascontiguousarray(lf, float), np.ascontiguousarray(ltt, float),
           np.ascontiguousarray(lrt, float), *_scratch(), *out)
    return out


def still_air_loads_from_angles(theta_sp: float, angles: np.ndarray, rates: np.ndarray,
                                accelerations: np.ndarray, lf, ltt, lrt,
                                mirror_diagonal: np.ndarray | None = None):
    """:func:`loads` of a right wing whose pivot is at rest in still air, straight
    from eq 2.1 angles, rates and accelerations, each (3, N) rows phi, theta, alpha.
    With ``mirror_diagonal`` d, the loads of the wing plus its mirror image by
    diag(d) (forces scaled by 1 + d, pseudovector torques by 1 - d, power by 2)."""
    out = _outputs(angles.shape[1])
    if mirror_diagonal is None:
        fscale, tscale, pscale = _ONES3, _ONES3, 1.0
    else:
        d = np.asarray(mirror_diagonal, float)
        fscale, tscale, pscale = 1.0 + d, 1.0 - d, 2.0
    _loads_eq21(float(theta_sp), np.sin(angles), np.cos(angles), rates, accelerations,
                np.ascontiguousarray(lf, float), np.ascontiguousarray(ltt, float),
                np.ascontiguousarray(lrt, float), *_scratch(), np.empty((3, 3)), np.empty(3),
                np.empty(3), fscale, tscale, pscale, *out)
    return out


def _zeros3(n: int) -> np.ndarray:
    return np.zeros((n, 3))


def force_matrix(kf: np.ndarray) -> np.ndarray:
    """k_fl of eq 2.7 in the wing frame, (N, 3, 9) (z row zero)."""
    out = np.zeros(kf.shape[:-2] + (3, 9))
    out[..., :2, :] = kf
    return out


def torque_matrix(kf: np.ndarray, kt: np.ndarray) -> np.ndarray:
    """k_t of eq 2.12-2.13 in the wing frame, (N, 3, 18).

    Translational torque (columns 0-8) is e_z x (force at radius r_p):
    (-F_y, F_x, 0) r_p; rotational torque (columns 9-17) is c_p F_y about z.
    """
    out = np.zeros(kf.shape[:-2] + (3, 18))
    out[..., 0, :9] = -kt[..., 1, :]
    out[..., 1, :9] = kt[..., 0, :]
    out[..., 2, 9:] = kf[..., 1, :]
    return out
