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

dalpha, ddalpha are the feathering rate and acceleration of eq 2.1 by default
(the paper's choice). Beyond the paper, ``exact_rotation`` (the batch
functions here; :attr:`mjflap.core.coefficients.CoefficientSet.exact_rotation`)
uses instead the wing's angular velocity and acceleration about the feathering
(span, z) axis, omega_z = dalpha - dphi sin(theta) and its derivative
domega_z = ddalpha - ddphi sin(theta) - dphi dtheta cos(theta) (eq 2.2): the
two agree when the wing does not deviate from the stroke plane (theta = 0).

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

_ONES3 = np.ones(3)

HALF_PI = 0.5 * math.pi

__all__ = ["FORCE_TERMS", "GROUPS", "GROUP_NAMES", "HALF_PI", "StripWeights", "TORQUE_TERMS",
           "UNIT_SCALE", "accumulate_loads", "force_matrix", "loads", "regressors",
           "sample_regressors", "still_air_loads_from_angles", "torque_matrix"]


@dataclass(frozen=True)
class StripWeights:
    """Normalised strip weights of a planform for the regressor sums.

    With these weights the strip sums equal the lumped eq 2.6 forms exactly
    when the pivot is at rest (module docstring).

    Parameters
    ----------
    r : ndarray, shape (S,)
        Strip radii from the pivot [m].
    a_force : ndarray, shape (S,)
        ``c dr / sum(c r^2 dr)`` (tc, td force) [1/m^2].
    a_torque : ndarray, shape (S,)
        ``c dr r / sum(c r^3 dr)`` (tc, td translational torque) [1/m^2].
    b_force : ndarray, shape (S,)
        ``c^2 dr / sum(c^2 r dr)`` (rc, am1, am2 force) [1/m].
    b_torque : ndarray, shape (S,)
        ``c^2 dr r / sum(c^2 r^2 dr)`` (rc, am1, am2 translational torque) [1/m].
    """

    r: np.ndarray
    a_force: np.ndarray
    a_torque: np.ndarray
    b_force: np.ndarray
    b_torque: np.ndarray

    @classmethod
    def from_planform(cls, planform: Planform) -> StripWeights:
        """Weights of a planform's strips.

        Parameters
        ----------
        planform : Planform
            Strip radii ``r``, chords ``chord`` and widths ``dr`` [m].

        Returns
        -------
        StripWeights
            The normalised weights.
        """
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
def sample_regressors(omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, kf, kt,
                      still):  # pragma: no cover - compiled
    """Regressors of one sample (compiled; inlined by its callers).

    The one source of the eq 2.6/2.8 regressors: the batch functions of this
    module and MuJoCo's per-step kernel (:mod:`mjflap.sim.kernel`) call it.

    Parameters
    ----------
    omega, domega : ndarray, shape (3,)
        Wing angular velocity [rad/s] and acceleration [rad/s^2], wing frame.
    dalpha, ddalpha : float
        Feathering rate [rad/s] and acceleration [rad/s^2].
    vel, acc : ndarray, shape (3,)
        Pivot velocity relative to the air [m/s] and pivot acceleration
        [m/s^2], wing frame (read only when ``still`` is false).
    r, aw, at, bw, bt : ndarray, shape (S,)
        Strip radii [m] and normalised weights of :class:`StripWeights`
        (``r``, ``a_force``, ``a_torque``, ``b_force``, ``b_torque``).
    kf, kt : ndarray, shape (2, 9)
        Receive the force and translational-torque regressors (rows chordwise
        x, normal y; columns :data:`FORCE_TERMS`); their x rows of rc, am and
        rd (columns 4-8) are zero.
    still : bool
        Pivot at rest in still air: the exact lumped forms of eq 2.6 (strips unused).
    """
    if still:
        _sample_still(omega, domega, dalpha, ddalpha, kf, kt)
    else:
        _sample_strips(omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, kf, kt)


@njit()
def _batch(omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, still, kf, kt):
    for n in range(omega.shape[0]):
        sample_regressors(omega[n], domega[n], dalpha[n], ddalpha[n], vel[n], acc[n], r, aw, at,
                          bw, bt, kf[n], kt[n], still)


def regressors(
    angular_velocity: np.ndarray,
    angular_acceleration: np.ndarray,
    feathering_rate: np.ndarray,
    feathering_acceleration: np.ndarray,
    weights: StripWeights,
    pivot_velocity: np.ndarray | None = None,
    pivot_acceleration: np.ndarray | None = None,
    exact_rotation: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Force and translational-torque regressor kernels k_f (eq 2.7) and k_t (eq 2.13).

    Parameters
    ----------
    angular_velocity, angular_acceleration : ndarray, shape (N, 3)
        Wing angular velocity [rad/s] and acceleration [rad/s^2], wing frame.
    feathering_rate, feathering_acceleration : ndarray, shape (N,)
        dalpha/dt [rad/s] and d^2alpha/dt^2 [rad/s^2].
    weights : StripWeights
        Strip weights of the planform (used when the pivot moves).
    pivot_velocity : ndarray, shape (N, 3), optional
        Pivot velocity relative to the air, wing frame [m/s].
    pivot_acceleration : ndarray, shape (N, 3), optional
        Pivot acceleration, wing frame [m/s^2]. Both None: the pivot is at rest
        in still air (the exact lumped forms of eq 2.6).
    exact_rotation : bool, optional
        Beyond the paper: use omega_z and domega_z (the z columns of the
        angular velocity and acceleration) instead of the feathering rate and
        acceleration, which are then ignored (module docstring).

    Returns
    -------
    kf, kt : ndarray, shape (N, 2, 9)
        Force and translational-torque regressors, wing frame; row 0 the
        chordwise x component, row 1 the normal y component, columns
        :data:`FORCE_TERMS`.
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
    domega = np.ascontiguousarray(angular_acceleration, float)
    dalpha, ddalpha = _rotation_rates(omega, domega, feathering_rate, feathering_acceleration,
                                      exact_rotation)
    _batch(omega, domega, dalpha, ddalpha, vel, acc, weights.r,
           weights.a_force, weights.a_torque, weights.b_force, weights.b_torque, still, kf, kt)
    return kf, kt


#: global-frame scales of one wing alone (see :func:`accumulate_loads`)
UNIT_SCALE = (1.0, 1.0, 1.0)


@njit(inline="always")
def accumulate_loads(kf, kt, lf, ltt, lrt, rot, omega, flip, fscale, tscale, pscale,
                     force_terms, torque_terms, power_terms):  # pragma: no cover - compiled
    """Regressors x coefficients of one sample, per eq 2.3 term (compiled; inlined).

    The one source of the term accumulation: the batch functions of this module
    and MuJoCo's per-step kernel (:mod:`mjflap.sim.kernel`) call it. Wing-frame
    force of term g ``F_g = sum_{j in g} k_f[:, j] l_f[j]`` (eq 2.7), torque
    about the pivot ``T_g = (-sum k_t[y, j] l_tt[j], sum k_t[x, j] l_tt[j],
    sum k_f[y, j] l_rt[j])`` (eq 2.12-2.13), power ``P_g = -T_g . omega``
    (eq 2.14); then ``F_g, T_g`` rotated to the global frame. Every input is
    read into registers first (the stores into the outputs would otherwise
    force reloads: the compiler cannot tell the arrays apart). Terms in
    :data:`GROUPS` order (tc 0-1, td 2-3, rc 4, am 5-7, rd 8); the x rows of
    rc, am and rd are zero (:func:`sample_regressors`), so their x force and
    y torque are exactly 0 and not summed.

    Parameters
    ----------
    kf, kt : ndarray, shape (2, 9)
        Force and translational-torque regressors of the sample.
    lf, ltt, lrt : tuple of 9 float
        Force, translational-torque and rotational-torque coefficients
        (``CoefficientSet.force``, ``torque[:9]``, ``torque[9:]``).
    rot : tuple of 9 float
        Rotation wing frame -> global frame, row-major (T_w-g of eq 2.1).
    omega : tuple of 3 float
        Wing-frame angular velocity [rad/s] (power of eq 2.14).
    flip : float
        1.0, or -1.0 to map the loads of a mirror image back to the wing
        before rotating (F_y, T_x, T_z negated: F = D F', T = -D T' with
        D = diag(1, -1, 1)); the power is computed before (it is invariant).
    fscale, tscale : tuple of 3 float
        Global-frame scales of the force and torque components
        (:data:`UNIT_SCALE` for one wing; 1 + d and 1 - d for a wing plus its
        mirror image by diag(d)).
    pscale : float
        Scale of the power (1 or 2).
    force_terms, torque_terms : ndarray, shape (15,)
        Receive the global force [N] and torque [N m] of each term, flat (term, xyz).
    power_terms : ndarray, shape (5,)
        Receives the power of each term [W].

    Returns
    -------
    tuple of 7 float
        Sums over the terms: force (x, y, z) [N], torque (x, y, z) [N m], power [W].
    """
    a0, a1, a2, a3 = kf[0, 0], kf[0, 1], kf[0, 2], kf[0, 3]
    n0, n1, n2, n3, n4 = kf[1, 0], kf[1, 1], kf[1, 2], kf[1, 3], kf[1, 4]
    n5, n6, n7, n8 = kf[1, 5], kf[1, 6], kf[1, 7], kf[1, 8]
    ta0, ta1, ta2, ta3 = kt[0, 0], kt[0, 1], kt[0, 2], kt[0, 3]
    tn0, tn1, tn2, tn3, tn4 = kt[1, 0], kt[1, 1], kt[1, 2], kt[1, 3], kt[1, 4]
    tn5, tn6, tn7, tn8 = kt[1, 5], kt[1, 6], kt[1, 7], kt[1, 8]
    lf0, lf1, lf2, lf3, lf4, lf5, lf6, lf7, lf8 = lf
    lt0, lt1, lt2, lt3, lt4, lt5, lt6, lt7, lt8 = ltt
    lr0, lr1, lr2, lr3, lr4, lr5, lr6, lr7, lr8 = lrt
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    om0, om1, om2 = omega
    fs0, fs1, fs2 = fscale
    ts0, ts1, ts2 = tscale
    p_tot = 0.0
    f0 = f1 = f2 = q0 = q1 = q2 = 0.0
    for gi in range(5):
        if gi == 0:
            fx = 0.0 + a0 * lf0 + a1 * lf1
            fy = 0.0 + n0 * lf0 + n1 * lf1
            tx = 0.0 - tn0 * lt0 - tn1 * lt1
            ty = 0.0 + ta0 * lt0 + ta1 * lt1
            tz = 0.0 + n0 * lr0 + n1 * lr1
        elif gi == 1:
            fx = 0.0 + a2 * lf2 + a3 * lf3
            fy = 0.0 + n2 * lf2 + n3 * lf3
            tx = 0.0 - tn2 * lt2 - tn3 * lt3
            ty = 0.0 + ta2 * lt2 + ta3 * lt3
            tz = 0.0 + n2 * lr2 + n3 * lr3
        elif gi == 2:
            fx = 0.0
            fy = 0.0 + n4 * lf4
            tx = 0.0 - tn4 * lt4
            ty = 0.0
            tz = 0.0 + n4 * lr4
        elif gi == 3:
            fx = 0.0
            fy = 0.0 + n5 * lf5 + n6 * lf6 + n7 * lf7
            tx = 0.0 - tn5 * lt5 - tn6 * lt6 - tn7 * lt7
            ty = 0.0
            tz = 0.0 + n5 * lr5 + n6 * lr6 + n7 * lr7
        else:
            fx = 0.0
            fy = 0.0 + n8 * lf8
            tx = 0.0 - tn8 * lt8
            ty = 0.0
            tz = 0.0 + n8 * lr8
        pw = -pscale * (tx * om0 + ty * om1 + tz * om2)
        power_terms[gi] = pw
        p_tot += pw
        fy *= flip
        tx *= flip
        tz *= flip
        g0 = fs0 * (r00 * fx + r01 * fy)
        g1 = fs1 * (r10 * fx + r11 * fy)
        g2 = fs2 * (r20 * fx + r21 * fy)
        h0 = ts0 * (r00 * tx + r01 * ty + r02 * tz)
        h1 = ts1 * (r10 * tx + r11 * ty + r12 * tz)
        h2 = ts2 * (r20 * tx + r21 * ty + r22 * tz)
        j = 3 * gi
        force_terms[j], force_terms[j + 1], force_terms[j + 2] = g0, g1, g2
        torque_terms[j], torque_terms[j + 1], torque_terms[j + 2] = h0, h1, h2
        f0 += g0
        f1 += g1
        f2 += g2
        q0 += h0
        q1 += h1
        q2 += h2
    return f0, f1, f2, q0, q1, q2, p_tot


@njit(inline="always")
def _nine(a):  # pragma: no cover - compiled
    return a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8]


@njit(inline="always")
def _store(n, sums, force, torque, power):  # pragma: no cover - compiled
    force[n, 0], force[n, 1], force[n, 2] = sums[0], sums[1], sums[2]
    torque[n, 0], torque[n, 1], torque[n, 2] = sums[3], sums[4], sums[5]
    power[n] = sums[6]


# The batch kernels never allocate (scratch arrays come in), so they are compiled
# without numba's reference counting, which otherwise costs an atomic incref/decref
# per array view per sample (as in mjflap.sim).
@njit(_nrt=False)
def _loads(rot, omega, domega, dalpha, ddalpha, vel, acc, r, aw, at, bw, bt, still, lf, ltt,
           lrt, kf, kt, force_terms, torque_terms, power_terms, force, torque, power):
    """Fused regressors x coefficients for N samples: per-term loads (N, 15)
    force and torque in the global frame (via rot), (N, 5) power, and their
    sums over the terms (N, 3), (N, 3), (N,). kf, kt (2, 9): scratch."""
    lf9, lt9, lr9 = _nine(lf), _nine(ltt), _nine(lrt)
    for n in range(omega.shape[0]):
        sample_regressors(omega[n], domega[n], dalpha[n], ddalpha[n], vel[n], acc[n], r, aw, at,
                          bw, bt, kf, kt, still)
        m = rot[n]
        sums = accumulate_loads(kf, kt, lf9, lt9, lr9,
                                (m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2], m[2, 0],
                                 m[2, 1], m[2, 2]), (omega[n, 0], omega[n, 1], omega[n, 2]),
                                1.0, UNIT_SCALE, UNIT_SCALE, 1.0, force_terms[n],
                                torque_terms[n], power_terms[n])
        _store(n, sums, force, torque, power)


@njit(_nrt=False)
def _loads_eq21(theta_sp, sin, cos, rates, accs, lf, ltt, lrt, kf, kt, rot, omega, domega,
                fscale, tscale, pscale, force_terms, torque_terms, power_terms, force, torque,
                power, exact):
    """:func:`_loads` in still air straight from the sines and cosines (3, N) of the
    eq 2.1 angles (vectorised by numpy outside), their rates and accelerations:
    T_w-g, omega and domega per sample in scratch (rot (3, 3), omega, domega (3,));
    exact: omega_z, domega_z as the feathering rate and acceleration."""
    csp, ssp = math.cos(theta_sp), math.sin(theta_sp)
    lf9, lt9, lr9 = _nine(lf), _nine(ltt), _nine(lrt)
    fs = (fscale[0], fscale[1], fscale[2])
    ts = (tscale[0], tscale[1], tscale[2])
    for n in range(sin.shape[1]):
        eq21_sample_sincos(csp, ssp, sin[0, n], cos[0, n], sin[1, n], cos[1, n], sin[2, n],
                           cos[2, n], rates, accs, n, rot, omega, domega)
        if exact:
            _sample_still(omega, domega, omega[2], domega[2], kf, kt)
        else:
            _sample_still(omega, domega, rates[2, n], accs[2, n], kf, kt)
        sums = accumulate_loads(kf, kt, lf9, lt9, lr9,
                                (rot[0, 0], rot[0, 1], rot[0, 2], rot[1, 0], rot[1, 1],
                                 rot[1, 2], rot[2, 0], rot[2, 1], rot[2, 2]),
                                (omega[0], omega[1], omega[2]), 1.0, fs, ts, pscale,
                                force_terms[n], torque_terms[n], power_terms[n])
        _store(n, sums, force, torque, power)


def _outputs(n: int) -> tuple[np.ndarray, ...]:
    """Per-term force, torque, power and their totals for n samples (uninitialised)."""
    return (np.empty((n, 5, 3)), np.empty((n, 5, 3)), np.empty((n, 5)), np.empty((n, 3)),
            np.empty((n, 3)), np.empty(n))


def _flat_terms(out: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """The outputs with the (n, 5, 3) term arrays seen as (n, 15) (views)."""
    n = out[0].shape[0]
    return (out[0].reshape(n, 15), out[1].reshape(n, 15)) + out[2:]


def loads(rot, omega, domega, dalpha, ddalpha, weights: StripWeights, lf, ltt, lrt,
          pivot_velocity=None, pivot_acceleration=None, exact_rotation: bool = False):
    """Per-term global loads of one wing and their totals (eq 2.3-2.14).

    Regressors (:func:`regressors`) times coefficients, rotated to the global
    frame; see :mod:`mjflap.core.aero` for the meaning.

    Parameters
    ----------
    rot : ndarray, shape (N, 3, 3)
        T_w-g of eq 2.1 (wing frame -> global frame).
    omega, domega : ndarray, shape (N, 3)
        Wing angular velocity [rad/s] and acceleration [rad/s^2], wing frame.
    dalpha, ddalpha : ndarray, shape (N,)
        Feathering rate [rad/s] and acceleration [rad/s^2].
    weights : StripWeights
        Strip weights of the planform (used when the pivot moves).
    lf, ltt, lrt : ndarray, shape (9,)
        Force, translational-torque and rotational-torque coefficients.
    pivot_velocity, pivot_acceleration : ndarray, shape (N, 3), optional
        Pivot velocity relative to the air [m/s] and acceleration [m/s^2],
        wing frame; both None for a pivot at rest in still air.
    exact_rotation : bool, optional
        Beyond the paper: omega_z, domega_z instead of dalpha, ddalpha (which
        are then ignored; module docstring).

    Returns
    -------
    force_terms, torque_terms : ndarray, shape (N, 5, 3)
        Global force [N] and torque about the pivot [N m] of each eq 2.3 term
        (:data:`GROUP_NAMES` order).
    power_terms : ndarray, shape (N, 5)
        Power of each term, eq 2.14 [W].
    force, torque : ndarray, shape (N, 3)
        Their sums over the terms [N, N m].
    power : ndarray, shape (N,)
        Total power [W].
    """
    omega = np.ascontiguousarray(omega, float)
    n = omega.shape[0]
    still = pivot_velocity is None and pivot_acceleration is None
    vel = _zeros3(n) if pivot_velocity is None else np.ascontiguousarray(pivot_velocity, float)
    acc = _zeros3(n) if pivot_acceleration is None else np.ascontiguousarray(
        pivot_acceleration, float)
    out = _outputs(n)
    domega = np.ascontiguousarray(domega, float)
    dalpha, ddalpha = _rotation_rates(omega, domega, dalpha, ddalpha, exact_rotation)
    _loads(np.ascontiguousarray(rot, float), omega, domega, dalpha, ddalpha, vel, acc,
           weights.r, weights.a_force, weights.a_torque, weights.b_force, weights.b_torque,
           still, np.ascontiguousarray(lf, float), np.ascontiguousarray(ltt, float),
           np.ascontiguousarray(lrt, float), np.empty((2, 9)), np.empty((2, 9)),
           *_flat_terms(out))
    return out


def still_air_loads_from_angles(theta_sp: float, angles: np.ndarray, rates: np.ndarray,
                                accelerations: np.ndarray, lf, ltt, lrt,
                                mirror_diagonal: np.ndarray | None = None,
                                exact_rotation: bool = False):
    """:func:`loads` of a right wing whose pivot is at rest in still air, from eq 2.1 angles.

    T_w-g (eq 2.1) and the wing-frame angular velocity and acceleration (eq 2.2)
    are computed per sample in the same compiled pass.

    Parameters
    ----------
    theta_sp : float
        Stroke-plane angle [rad].
    angles, rates, accelerations : ndarray, shape (3, N)
        Rows phi, theta, alpha [rad], their rates [rad/s] and accelerations [rad/s^2].
    lf, ltt, lrt : ndarray, shape (9,)
        Force, translational-torque and rotational-torque coefficients.
    mirror_diagonal : ndarray, shape (3,), optional
        With d given, the loads of the wing plus its mirror image by diag(d),
        global frame (forces scaled by 1 + d, pseudovector torques by 1 - d,
        power by 2).
    exact_rotation : bool, optional
        Beyond the paper: omega_z, domega_z of eq 2.2 instead of the feathering
        rate and acceleration (module docstring).

    Returns
    -------
    tuple of ndarray
        As :func:`loads`: force_terms, torque_terms (N, 5, 3), power_terms
        (N, 5), force, torque (N, 3), power (N,), global frame [N, N m, W].
    """
    out = _outputs(angles.shape[1])
    if mirror_diagonal is None:
        fscale, tscale, pscale = _ONES3, _ONES3, 1.0
    else:
        d = np.asarray(mirror_diagonal, float)
        fscale, tscale, pscale = 1.0 + d, 1.0 - d, 2.0
    _loads_eq21(float(theta_sp), np.sin(angles), np.cos(angles), rates, accelerations,
                np.ascontiguousarray(lf, float), np.ascontiguousarray(ltt, float),
                np.ascontiguousarray(lrt, float), np.empty((2, 9)), np.empty((2, 9)),
                np.empty((3, 3)), np.empty(3), np.empty(3), fscale, tscale, pscale,
                *_flat_terms(out), bool(exact_rotation))
    return out


def _rotation_rates(omega: np.ndarray, domega: np.ndarray, dalpha, ddalpha,
                    exact: bool) -> tuple[np.ndarray, np.ndarray]:
    """The rates the rc, am2, am3, rd regressors use: (dalpha, ddalpha), or with
    ``exact`` omega_z, domega_z (z: the feathering axis of the wing frame)."""
    if exact:
        return np.ascontiguousarray(omega[:, 2]), np.ascontiguousarray(domega[:, 2])
    return np.ascontiguousarray(dalpha, float), np.ascontiguousarray(ddalpha, float)


def _zeros3(n: int) -> np.ndarray:
    return np.zeros((n, 3))


def force_matrix(kf: np.ndarray) -> np.ndarray:
    """k_fl of eq 2.7 in the wing frame (z row zero).

    Parameters
    ----------
    kf : ndarray, shape (..., 2, 9)
        Force regressors of :func:`regressors`.

    Returns
    -------
    ndarray, shape (..., 3, 9)
        ``F = k_fl @ l_f`` gives the wing-frame force [N].
    """
    out = np.zeros(kf.shape[:-2] + (3, 9))
    out[..., :2, :] = kf
    return out


def torque_matrix(kf: np.ndarray, kt: np.ndarray) -> np.ndarray:
    """k_t of eq 2.12-2.13 in the wing frame.

    Translational torque (columns 0-8) is e_z x (force at radius r_p):
    (-F_y, F_x, 0) r_p; rotational torque (columns 9-17) is c_p F_y about z.

    Parameters
    ----------
    kf, kt : ndarray, shape (..., 2, 9)
        Force and translational-torque regressors of :func:`regressors`.

    Returns
    -------
    ndarray, shape (..., 3, 18)
        ``T = k_t @ l_t`` gives the wing-frame torque about the pivot [N m].
    """
    out = np.zeros(kf.shape[:-2] + (3, 18))
    out[..., 0, :9] = -kt[..., 1, :]
    out[..., 1, :9] = kt[..., 0, :]
    out[..., 2, 9:] = kf[..., 1, :]
    return out
