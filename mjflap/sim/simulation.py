"""MuJoCo simulation layer: quasi-steady wing loads injected at every step.

Each step of :class:`Simulation` is ``mj_step1`` (kinematics and velocities of
the current state) -> actuation + aerodynamics (one compiled kernel) ->
``mj_step2`` (actuation, dynamics, integration), so the loads of step k are
computed from the state at t_k, as MuJoCo documents for forces that depend on
the current state. The aerodynamics is the shared evaluation path of
:mod:`mjflap.core.regressors` (regressors x coefficients, eq 2.6-2.14 of Nakata, Liu
& Bomphrey 2015), fed from the MuJoCo state:

* wing rotation R = ``data.xmat`` of the wing body (wing frame -> world; the
  wing body frame is the eq 2.1 wing frame, see :mod:`mjflap.sim.model`);
* angular velocity omega = ``data.cvel[wing, 0:3]`` (world), pivot velocity
  v_p = ``cvel[wing, 3:6] + omega x (p_pivot - subtree_com[root])``; the air
  velocity seen by the pivot is v_p - wind (uniform, steady wind);
* angular and pivot ACCELERATION: the true ones depend on the loads being
  computed (added mass), so they are assembled from the exact,
  state-dependent part and the joint accelerations of the previous step::

      (domega, a_ref) = sum_d cdof[d] qacc_eff[d] + cdof_dot[d] qvel[d]
      a_pivot = a_ref + domega x (p - c) + omega x v_p

  summed over the degrees of freedom d that move the wing (root joint and the
  wing's three hinges). ``cdof``/``cdof_dot``/``qvel`` are current (mj_step1);
  ``qacc_eff = (qvel_k - qvel_k-1) / dt`` is the acceleration the integrator
  really applied in the previous step -- NOT ``data.qacc``, which is the
  explicit acceleration that implicitfast does not integrate with (its servo
  damping is implicit; the two differ by ~2x here). One-step lag (2.6 % RMS
  against central differences, tests), explicit treatment of the added mass
  (stable: the wing's added mass is below its own mass). Gravity is not
  included (MuJoCo's ``cacc`` carries a -g offset; the air sees the true
  acceleration). The feathering rate and acceleration are ``qvel`` and
  ``qacc_eff`` of the pitch hinge. After editing the state by hand call
  :meth:`AeroInjector.prime` (takes ``data.qacc`` of an ``mj_forward``);
* the LEFT wing is evaluated as its mirror image, a right wing: with
  S = D = diag(1, -1, 1), R' = S R D, wing-frame omega' = -D omega_w (pseudo
  vector), domega' = -D domega_w, v' = D v_w, a' = D a_w; its wing-frame loads
  are mirrored back, F_w = D F', T_w = -D T'; power is invariant;
* the wrench is written to ``data.xfrc_applied`` of the wing body, world
  frame, at the wing's centre of mass ``data.xipos``: force F, torque
  T_pivot + (p_pivot - x_com) x F.

With the body held (no free joint) and no wind the pivot is at rest in still
air and the exact lumped forms of eq 2.6 are used; otherwise the strip path of
:mod:`mjflap.core.regressors` on the planform resampled to :data:`STRIPS` strips.

RK4 is refused: ``mj_step2`` integrates it as Euler with one force evaluation,
which would silently change the integrator. Divergence (MuJoCo warnings such
as mjWARN_BADQACC, non-finite state or loads) raises :class:`SimulationError`
carrying the trajectory up to the last good step.

Speed: the kernel reads one float64 view spanning the mjData arrays it needs
(all live in MuJoCo's single ``buffer`` allocation; offsets are checked at
construction) so that the Python -> numba call unboxes few arguments
(~65 ns per array argument, measured). The kernel and the chunked loop are
compiled without numba's reference counting (``_nrt=False``: they only take
views of arrays they are given, never allocate); with it, every argument and
view costs an atomic incref/decref pair per step, a third of the kernel's time
(measured). State is read into registers once per wing. The actuation is
evaluated once when both sides follow the same series (the default mirror
image), with the feedforward truncated to the harmonics it needs
(:data:`mjflap.sim.actuation.FEEDFORWARD_TOLERANCE`). Per step (hawkmoth, free
body, 12 strips; ``scripts/bench_step.py --components``): actuation ~0.15 us,
strips ~0.45 us (one atan2 per strip and wing, ~11 ns each, shared by the force
and torque sums), the rest ~0.3 us.

:meth:`Simulation.run` (and ``mjflap fly``) takes the compiled chunked path
:meth:`Simulation.advance` when it can (:meth:`Simulation.fast_path` says why
not): the stepping loop itself runs in numba, calling ``mj_step1``/``mj_step2``
of the libmujoco the bindings loaded (its addresses through ctypes, opened with
RTLD_NOLOAD so it is the same instance) on ``model._address``/``data._address``,
chunks of steps between observer/progress points, bit-identical to
:meth:`Simulation.step` (the same kernel and operations; tested). Observers
need ``on_chunk(sim, start, stop)`` for it (per-step ``on_step`` observers
keep the Python path). Caveats: a MuJoCo *error* (mju_error, not a warning)
inside the compiled loop cannot be turned into a Python exception; installed
``mjcb_*`` callbacks and non-Fourier kinematics select the per-step path.
"""

from __future__ import annotations

import ctypes
import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from mjflap.core import aero
from mjflap.core.coefficients import CoefficientSet
from mjflap.core.kinematics import WingKinematics
from mjflap.core.regressors import GROUP_NAMES, StripWeights, _sample
from mjflap.errors import InputError, SimulationError
from mjflap.jit import njit
from mjflap.sim.actuation import Actuation
from mjflap.sim.libmujoco import CALLBACKS, call_void_pp, step_functions
from mjflap.sim.model import (
    HOVER_KEY,
    JOINT_KINDS,
    MIRROR,
    PIVOT_SITES,
    ROOT_JOINT,
    SIDES,
    THORAX,
    WING_BODIES,
    WING_JOINTS,
    air_properties,
    check_model,
)

__all__ = ["AeroInjector", "STRIPS", "Simulation", "StepRecord", "Trajectory",
           "load_simulation", "load_trajectory", "reference_loads"]

#: Strips of the resampled planform used when the pivot moves relative to the
#: air (body motion or wind). 12 strips keep the per-step cost low; the strip
#: sums are normalised so that with the pivot at rest they equal the lumped
#: eq 2.6 forms exactly (mjflap.core.regressors). Quadrature error against 400
#: strips (cycle-mean force / power, both wings, bem and CIQSM sets,
#: hawkmoth-hover and table2): <= 0.06 % / 0.04 % in 0.5 m/s wind, up to
#: 0.31 % / 0.18 % at 3 m/s (8 strips: 0.51 % / 0.37 %; 100: 0.004 %).
STRIPS = 12
_TWO_PI = 2.0 * math.pi

# ---- layout of the kernel's per-wing output row (world frame) -------------
O_FORCE = 0  # (3) force [N]
O_TORQUE = 3  # (3) torque about the pivot [N m]
O_POWER = 6  # aerodynamic power eq 2.14 [W]
O_FORCE_TERMS = 7  # (5, 3) per eq 2.3 term
O_TORQUE_TERMS = 22  # (5, 3)
O_POWER_TERMS = 37  # (5)
N_OUT = 42

# ---- integer parameters ----------------------------------------------------
I_QPOS, I_QVEL, I_QACC, I_CTRL = 0, 1, 2, 3
I_XMAT, I_XIPOS, I_SITE, I_CVEL, I_CDOF, I_CDOFDOT, I_SUBCOM, I_XFRC = 4, 5, 6, 7, 8, 9, 10, 11
I_NQ, I_NV, I_NU, I_STILL, I_NSTRIP, I_ACTFAST, I_EVERY = 12, 13, 14, 15, 16, 17, 18
I_AFREQ, I_AC0, I_ACOEF, I_AH = 19, 20, 21, 22  # actuation series: fp offsets, harmonics
I_DT = 23  # fp offset of the timestep
I_AIDX = 24  # (3, 6) actuator ids of the position, velocity, feedforward controls
I_ASAME = 42  # both sides follow the same series (Actuation.same_sides): evaluated once
I_SIDE = 44  # per side: body, site, pitch dof, root body, ndof, dofs[...]
SIDE_STRIDE = 24
I_ACT, I_NA = I_SIDE + 2 * SIDE_STRIDE, I_SIDE + 2 * SIDE_STRIDE + 1  # act offset (-1: none), na
N_IPAR = I_NA + 1

# ---- float parameters --------------------------------------------------------
F_WIND, F_LF, F_LTT, F_LRT, F_STRIPS = 0, 3, 12, 21, 30  # then the actuation series

# ---- kernel status -----------------------------------------------------------
ST_OK, ST_STATE, ST_LOADS, ST_WARNING = 0, 1, 2, 100

#: rows of the kernel's work array ws (R, max(N_OUT, nv)): loads of the right
#: and left wing (0-1), actuation reference angle/rate/feedforward (2-4,
#: columns 0-5), scratch: kf (5-6), kt (7-8), omega, domega, V, A (9-12),
#: rows 13-22 unused (were per-term scratch; the terms now stay in registers,
#: the row numbers are kept); qvel at the start
#: of the previous step (23) and the effective acceleration of that step (24)
W_OUT, W_ACT, W_KF, W_KT, W_VEC, W_FW, W_TW, W_QV, W_QA, W_ROWS = (0, 2, 5, 7, 9, 13, 18, 23,
                                                                    24, 25)


@njit()
def _cross_into(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(inline="always")
def _actuate(t, buf, ip, fp, aout):  # pragma: no cover - compiled
    """:func:`mjflap.sim.actuation._apply` on the series packed in ``fp``, the
    controls scattered into ``buf`` (ctrl): the same operations in the same
    order (bit-identical results), accumulated in registers instead of
    through ``out`` (which the compiler must otherwise reload and store in
    every harmonic)."""
    nh = ip[I_AH]
    o0, o1, o2 = ip[I_AFREQ], ip[I_AC0], ip[I_ACOEF]
    same = ip[I_ASAME] != 0
    for s in range(1 if same else 2):
        f = fp[o0 + s]
        phase = f * t
        phase -= math.floor(phase)
        th = _TWO_PI * phase
        c1 = math.cos(th)
        s1 = math.sin(th)
        w = _TWO_PI * f
        c = o1 + 6 * s
        q0, q1, q2 = fp[c], fp[c + 2], fp[c + 4]
        r0 = r1 = r2 = 0.0
        u0, u1, u2 = fp[c + 1], fp[c + 3], fp[c + 5]
        ck = 1.0
        sk = 0.0
        for k in range(nh):
            ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
            wk = w * (k + 1)
            b = o2 + 12 * (s * nh + k)
            aq, bq = fp[b], fp[b + 1]
            q0 += aq * ck + bq * sk
            r0 += wk * (bq * ck - aq * sk)
            u0 += fp[b + 2] * ck + fp[b + 3] * sk
            aq, bq = fp[b + 4], fp[b + 5]
            q1 += aq * ck + bq * sk
            r1 += wk * (bq * ck - aq * sk)
            u1 += fp[b + 6] * ck + fp[b + 7] * sk
            aq, bq = fp[b + 8], fp[b + 9]
            q2 += aq * ck + bq * sk
            r2 += wk * (bq * ck - aq * sk)
            u2 += fp[b + 10] * ck + fp[b + 11] * sk
        j = 3 * s
        aout[0, j], aout[0, j + 1], aout[0, j + 2] = q0, q1, q2
        aout[1, j], aout[1, j + 1], aout[1, j + 2] = r0, r1, r2
        aout[2, j], aout[2, j + 1], aout[2, j + 2] = u0, u1, u2
    if same:
        for r in range(3):
            for j in range(3):
                aout[r, 3 + j] = aout[r, j]
    oc = ip[I_CTRL]
    for r in range(3):
        for i in range(6):
            buf[oc + ip[I_AIDX + 6 * r + i]] = aout[r, i]


@njit(_nrt=False)
def _step_kernel(t, k, buf, warn, ip, fp, ws, rec):  # pragma: no cover - compiled
    """One step's controls, aerodynamic loads and injection; returns a status.

    buf: float64 view over the mjData arrays (offsets in ``ip``); warn:
    ``data.warning.number``; ip/fp: integer/float parameters (layouts I_*,
    F_*; the actuation series of :mod:`mjflap.sim.actuation` packed into fp); ws
    (W_ROWS, N_OUT): loads of both wings (world), actuation reference and
    scratch (layout W_*); rec: trajectory rows, row k // every written when
    k % every == 0 and it fits. Few arguments: each costs ~65 ns to unbox.
    """
    for i in range(warn.shape[0]):
        if warn[i] > 0:
            return ST_WARNING + i
    oq, ov = ip[I_QPOS], ip[I_QVEL]
    nq, nv = ip[I_NQ], ip[I_NV]
    for i in range(nq):
        if not math.isfinite(buf[oq + i]):
            return ST_STATE
    for i in range(nv):
        if not math.isfinite(buf[ov + i]):
            return ST_STATE
    # effective acceleration of the previous step, (qvel_k - qvel_k-1) / dt: what
    # the integrator really applied (data.qacc is the explicit acceleration,
    # which implicitfast does not integrate with)
    qv_prev = ws[W_QV]
    qacc = ws[W_QA]
    inv_dt = 1.0 / fp[ip[I_DT]]
    for i in range(nv):
        qacc[i] = (buf[ov + i] - qv_prev[i]) * inv_dt
        if not math.isfinite(qacc[i]):
            return ST_STATE
    aout = ws[W_ACT:W_ACT + 3, 0:6]
    if ip[I_ACTFAST] != 0:
        _actuate(t, buf, ip, fp, aout)

    still = ip[I_STILL] != 0
    ns = ip[I_NSTRIP]
    r = fp[F_STRIPS:F_STRIPS + ns]
    aw = fp[F_STRIPS + ns:F_STRIPS + 2 * ns]
    at = fp[F_STRIPS + 2 * ns:F_STRIPS + 3 * ns]
    bw = fp[F_STRIPS + 3 * ns:F_STRIPS + 4 * ns]
    bt = fp[F_STRIPS + 4 * ns:F_STRIPS + 5 * ns]
    wx, wy, wz = fp[F_WIND], fp[F_WIND + 1], fp[F_WIND + 2]
    kf = ws[W_KF:W_KF + 2, 0:9]
    kt = ws[W_KT:W_KT + 2, 0:9]
    om = ws[W_VEC]
    dom = ws[W_VEC + 1]
    vel = ws[W_VEC + 2]
    acc = ws[W_VEC + 3]
    oxm, oxi, osi, ocv = ip[I_XMAT], ip[I_XIPOS], ip[I_SITE], ip[I_CVEL]
    ocd, ocdd, osc, oxf = ip[I_CDOF], ip[I_CDOFDOT], ip[I_SUBCOM], ip[I_XFRC]
    lf0, lf1, lf2, lf3, lf4, lf5, lf6, lf7, lf8 = (
        fp[F_LF], fp[F_LF + 1], fp[F_LF + 2], fp[F_LF + 3], fp[F_LF + 4], fp[F_LF + 5],
        fp[F_LF + 6], fp[F_LF + 7], fp[F_LF + 8])
    lt0, lt1, lt2, lt3, lt4, lt5, lt6, lt7, lt8 = (
        fp[F_LTT], fp[F_LTT + 1], fp[F_LTT + 2], fp[F_LTT + 3], fp[F_LTT + 4], fp[F_LTT + 5],
        fp[F_LTT + 6], fp[F_LTT + 7], fp[F_LTT + 8])
    lr0, lr1, lr2, lr3, lr4, lr5, lr6, lr7, lr8 = (
        fp[F_LRT], fp[F_LRT + 1], fp[F_LRT + 2], fp[F_LRT + 3], fp[F_LRT + 4], fp[F_LRT + 5],
        fp[F_LRT + 6], fp[F_LRT + 7], fp[F_LRT + 8])
    for s in range(2):
        base = I_SIDE + s * SIDE_STRIDE
        b = ip[base]
        site = ip[base + 1]
        pdof = ip[base + 2]
        root = ip[base + 3]
        nd = ip[base + 4]
        # everything read once into registers: the stores into ws/buf below would
        # otherwise force reloads (the compiler cannot tell the arrays apart)
        m = oxm + 9 * b
        r00, r01, r02 = buf[m], buf[m + 1], buf[m + 2]
        r10, r11, r12 = buf[m + 3], buf[m + 4], buf[m + 5]
        r20, r21, r22 = buf[m + 6], buf[m + 7], buf[m + 8]
        px, py, pz = buf[osi + 3 * site], buf[osi + 3 * site + 1], buf[osi + 3 * site + 2]
        dx = px - buf[osc + 3 * root]
        dy = py - buf[osc + 3 * root + 1]
        dz = pz - buf[osc + 3 * root + 2]
        c = ocv + 6 * b
        w0, w1, w2 = buf[c], buf[c + 1], buf[c + 2]
        cx, cy, cz = _cross_into(w0, w1, w2, dx, dy, dz)
        vx, vy, vz = buf[c + 3] + cx, buf[c + 4] + cy, buf[c + 5] + cz
        # spatial acceleration: current cdof, cdof_dot, qvel; previous step's qacc
        e0 = e1 = e2 = l0 = l1 = l2 = 0.0
        for j in range(nd):
            d = ip[base + 5 + j]
            qa = qacc[d]
            qv = buf[ov + d]
            g = ocd + 6 * d
            h = ocdd + 6 * d
            e0 += buf[g] * qa + buf[h] * qv
            e1 += buf[g + 1] * qa + buf[h + 1] * qv
            e2 += buf[g + 2] * qa + buf[h + 2] * qv
            l0 += buf[g + 3] * qa + buf[h + 3] * qv
            l1 += buf[g + 4] * qa + buf[h + 4] * qv
            l2 += buf[g + 5] * qa + buf[h + 5] * qv
        cx, cy, cz = _cross_into(e0, e1, e2, dx, dy, dz)
        c2x, c2y, c2z = _cross_into(w0, w1, w2, vx, vy, vz)
        ax, ay, az = l0 + cx + c2x, l1 + cy + c2y, l2 + cz + c2z
        vx -= wx
        vy -= wy
        vz -= wz
        # world -> wing frame (R^T v)
        om0 = r00 * w0 + r10 * w1 + r20 * w2
        om1 = r01 * w0 + r11 * w1 + r21 * w2
        om2 = r02 * w0 + r12 * w1 + r22 * w2
        dm0 = r00 * e0 + r10 * e1 + r20 * e2
        dm1 = r01 * e0 + r11 * e1 + r21 * e2
        dm2 = r02 * e0 + r12 * e1 + r22 * e2
        ve0 = r00 * vx + r10 * vy + r20 * vz
        ve1 = r01 * vx + r11 * vy + r21 * vz
        ve2 = r02 * vx + r12 * vy + r22 * vz
        ac0 = r00 * ax + r10 * ay + r20 * az
        ac1 = r01 * ax + r11 * ay + r21 * az
        ac2 = r02 * ax + r12 * ay + r22 * az
        if s == 1:  # evaluate the mirror image as a right wing
            om0, om2, dm0, dm2, ve1, ac1 = -om0, -om2, -dm0, -dm2, -ve1, -ac1
        om[0], om[1], om[2] = om0, om1, om2
        dom[0], dom[1], dom[2] = dm0, dm1, dm2
        vel[0], vel[1], vel[2] = ve0, ve1, ve2
        acc[0], acc[1], acc[2] = ac0, ac1, ac2
        _sample(om, dom, buf[ov + pdof], qacc[pdof], vel, acc, r, aw, at, bw, bt, kf, kt, still)
        # regressors x coefficients per eq 2.3 term (regressors.GROUPS: tc 0-1, td 2-3,
        # rc 4, am 5-7, rd 8), the same sums in the same order as
        # regressors._loads; x rows of rc, am, rd are zero (their x force and
        # y torque stay exactly 0)
        a0, a1, a2, a3 = kf[0, 0], kf[0, 1], kf[0, 2], kf[0, 3]
        n0, n1, n2, n3, n4 = kf[1, 0], kf[1, 1], kf[1, 2], kf[1, 3], kf[1, 4]
        n5, n6, n7, n8 = kf[1, 5], kf[1, 6], kf[1, 7], kf[1, 8]
        ta0, ta1, ta2, ta3 = kt[0, 0], kt[0, 1], kt[0, 2], kt[0, 3]
        tn0, tn1, tn2, tn3, tn4 = kt[1, 0], kt[1, 1], kt[1, 2], kt[1, 3], kt[1, 4]
        tn5, tn6, tn7, tn8 = kt[1, 5], kt[1, 6], kt[1, 7], kt[1, 8]
        o = ws[W_OUT + s]
        sgn = -1.0 if s == 1 else 1.0  # loads back: F = D F', T = -D T'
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
            pw = -(tx * om0 + ty * om1 + tz * om2)
            o[O_POWER_TERMS + gi] = pw
            p_tot += pw
            fy *= sgn
            tx *= sgn
            tz *= sgn
            g0 = r00 * fx + r01 * fy
            g1 = r10 * fx + r11 * fy
            g2 = r20 * fx + r21 * fy
            h0 = r00 * tx + r01 * ty + r02 * tz
            h1 = r10 * tx + r11 * ty + r12 * tz
            h2 = r20 * tx + r21 * ty + r22 * tz
            j = O_FORCE_TERMS + 3 * gi
            o[j], o[j + 1], o[j + 2] = g0, g1, g2
            j = O_TORQUE_TERMS + 3 * gi
            o[j], o[j + 1], o[j + 2] = h0, h1, h2
            f0 += g0
            f1 += g1
            f2 += g2
            q0 += h0
            q1 += h1
            q2 += h2
        o[O_FORCE], o[O_FORCE + 1], o[O_FORCE + 2] = f0, f1, f2
        o[O_TORQUE], o[O_TORQUE + 1], o[O_TORQUE + 2] = q0, q1, q2
        o[O_POWER] = p_tot
        if not (math.isfinite(f0) and math.isfinite(f1) and math.isfinite(f2)
                and math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2)
                and math.isfinite(p_tot)):
            return ST_LOADS
        x = oxi + 3 * b
        cx, cy, cz = _cross_into(px - buf[x], py - buf[x + 1], pz - buf[x + 2], f0, f1, f2)
        f = oxf + 6 * b
        buf[f] = f0
        buf[f + 1] = f1
        buf[f + 2] = f2
        buf[f + 3] = q0 + cx
        buf[f + 4] = q1 + cy
        buf[f + 5] = q2 + cz

    if k >= 0:  # a real step: remember its starting velocity
        for i in range(nv):
            qv_prev[i] = buf[ov + i]
    every = ip[I_EVERY]
    if k >= 0 and k % every == 0 and k // every < rec.shape[0]:
        row = rec[k // every]
        row[0] = t
        n = 1
        for i in range(nq):
            row[n + i] = buf[oq + i]
        n += nq
        for i in range(nv):
            row[n + i] = buf[ov + i]
        n += nv
        for i in range(6):
            row[n + i] = aout[0, i]
            row[n + 6 + i] = aout[1, i]
        n += 12
        for s in range(2):
            for i in range(N_OUT):
                row[n + i] = ws[W_OUT + s, i]
            n += N_OUT
        oc = ip[I_CTRL]
        for i in range(ip[I_NU]):  # the controls this step applies
            row[n + i] = buf[oc + i]
    return ST_OK


@njit(nogil=True, _nrt=False)
def _run_steps(fns, mptr, dptr, t, k, n, buf, warn, ip, fp, ws, rec):  # pragma: no cover
    """``n`` whole steps (mj_step1, :func:`_step_kernel`, mj_step2) in compiled
    code, MuJoCo called through its C API (``fns``: addresses of mj_step1,
    mj_step2). The same operations in the same order as the per-step Python
    path, so the trajectories are bit-identical. Returns (steps done, time,
    status): on a bad status the step that found it has run mj_step1 only, as
    in the per-step path. Releases the GIL (a flight log's writer thread runs
    meanwhile)."""
    step1, step2 = fns[0], fns[1]
    dt = fp[ip[I_DT]]
    every = ip[I_EVERY]
    oa, na = ip[I_ACT], ip[I_NA]
    c_act = rec.shape[1] - na
    for i in range(n):
        call_void_pp(step1, mptr, dptr)
        status = _step_kernel(t, k, buf, warn, ip, fp, ws, rec)
        if status != 0:
            return i, t, status
        call_void_pp(step2, mptr, dptr)
        if na > 0 and k % every == 0 and k // every < rec.shape[0]:
            row = rec[k // every]
            for j in range(na):  # act after the step
                row[c_act + j] = buf[oa + j]
        k += 1
        t += dt
    return n, t, 0


# --------------------------------------------------------------------------
# Trajectory
# --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Trajectory:
    """Recorded simulation, N samples (one per recorded step, state at the
    start of the step and the loads applied during it). SI units, radians.

    time (N,) [s]; qpos (N, nq); qvel (N, nv); force (N, 2, 3) aerodynamic
    force of the right and left wing, world frame [N]; torque (N, 2, 3) about
    each wing's pivot, world frame [N m]; power (N, 2) eq 2.14 [W];
    force_terms / torque_terms (N, 2, 5, 3) and power_terms (N, 2, 5): the
    same split into the eq 2.3 terms (:data:`GROUP_NAMES` order);
    joint_target / joint_target_rate (N, 6): reference angle [rad] and rate
    [rad/s] of the hinges in :data:`mjflap.sim.model.WING_JOINTS` order;
    joint_qpos_adr (6,): qpos addresses of those hinges; timestep [s];
    frequency: wingbeat frequency of the right wing [Hz]; meta: provenance.
    """

    time: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    power: np.ndarray
    force_terms: np.ndarray
    torque_terms: np.ndarray
    power_terms: np.ndarray
    joint_target: np.ndarray
    joint_target_rate: np.ndarray
    joint_qpos_adr: np.ndarray
    timestep: float
    frequency: float
    meta: dict = field(default_factory=dict)

    _ARRAYS = ("time", "qpos", "qvel", "force", "torque", "power", "force_terms",
               "torque_terms", "power_terms", "joint_target", "joint_target_rate",
               "joint_qpos_adr")

    def __len__(self) -> int:
        return int(self.time.shape[0])

    @property
    def total_force(self) -> np.ndarray:
        """Sum of both wings' aerodynamic force, world frame (N, 3) [N]."""
        return self.force.sum(1)

    @property
    def tracking_error(self) -> np.ndarray:
        """Joint angle minus reference (N, 6) [rad]."""
        return self.qpos[:, self.joint_qpos_adr] - self.joint_target

    def window(self, start: float, stop: float) -> np.ndarray:
        """Boolean mask of samples with start <= time < stop [s] (half-open,
        so whole wingbeats select whole periods)."""
        eps = 1e-3 * self.timestep
        return (self.time >= start - eps) & (self.time < stop - eps)

    def save(self, path: str | Path) -> None:
        """Write an ``.npz`` (read it back with :func:`load_trajectory`)."""
        import json

        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        np.savez_compressed(path, **arrays, timestep=self.timestep, frequency=self.frequency,
                            meta=np.array(json.dumps(self.meta)))

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        import json

        try:
            with np.load(path, allow_pickle=False) as z:
                kw = {k: z[k] for k in cls._ARRAYS}
                return cls(**kw, timestep=float(z["timestep"]), frequency=float(z["frequency"]),
                           meta=json.loads(str(z["meta"])))
        except FileNotFoundError:
            raise InputError(f"load_trajectory: no file at {str(path)!r}") from None
        except KeyError as e:
            raise InputError(f"load_trajectory: {str(path)!r} lacks field {e}") from None


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a trajectory written by :meth:`Trajectory.save`."""
    return Trajectory.load(path)


@dataclass(frozen=True)
class StepRecord:
    """What an observer receives after each step (copies, safe to keep).

    step: index of the step; time: t_k at its start [s]; qpos, qvel: state at
    t_k; force (2, 3) and torque (2, 3): aerodynamic loads of the right and
    left wing applied during the step (world frame, torque about each pivot)
    [N, N m]; power (2,) [W]; joint_target (6,) [rad]; data: the live
    ``mujoco.MjData`` after the step (state t_k + dt; do not modify).
    """

    step: int
    time: float
    qpos: np.ndarray
    qvel: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    power: np.ndarray
    joint_target: np.ndarray
    data: mujoco.MjData


# --------------------------------------------------------------------------
# Aerodynamic injector
# --------------------------------------------------------------------------


def _buffer_view(data: mujoco.MjData, names: Sequence[str]) -> tuple[np.ndarray, dict[str, int]]:
    """One float64 array spanning the named mjData arrays, and each one's offset
    (in doubles) into it. Raises if any is not an aligned, contiguous float64
    array inside that span (checked by writing through the view)."""
    arrays = {n: getattr(data, n) for n in names}
    addr = {n: a.__array_interface__["data"][0] for n, a in arrays.items()}
    for n, a in arrays.items():
        if a.dtype != np.float64 or not a.flags["C_CONTIGUOUS"]:
            raise SimulationError(f"mjData.{n} is not a contiguous float64 array")
    lo = min(addr.values())
    hi = max(addr[n] + arrays[n].nbytes for n in names)
    if (hi - lo) > 1 << 26 or any((addr[n] - lo) % 8 for n in names):
        raise SimulationError("mjData arrays are not in one aligned buffer; cannot map them")
    view = np.ctypeslib.as_array((ctypes.c_double * ((hi - lo) // 8)).from_address(lo))
    offsets = {n: (addr[n] - lo) // 8 for n in names}
    for n, a in arrays.items():
        flat = a.reshape(-1)
        if flat.size:
            o = offsets[n]
            keep = flat[0]
            view[o] = 12345.678
            ok = flat[0] == 12345.678
            flat[0] = keep
            if not ok:
                raise SimulationError(f"mjData.{n}: buffer mapping check failed")
    return view, offsets


_DATA_ARRAYS = ("qpos", "qvel", "qacc", "ctrl", "xmat", "xipos", "site_xpos", "cvel", "cdof",
                "cdof_dot", "subtree_com", "xfrc_applied")


class AeroInjector:
    """Per-step actuation + quasi-steady loads + injection into ``data.xfrc_applied``.

    model, data: an mjflap insect model and its data; coeffs: the coefficient
    set (dimensional, for the model's planform and air density); actuation:
    the :class:`Actuation` whose controls are composed into the same kernel
    (None: controls are left alone); wind: uniform air velocity, world frame
    [m/s]; strips: planform strips of the moving-pivot path; still: use the
    lumped still-air forms (pivot at rest, no wind) -- default: when the model
    has no free joint and the wind is zero.

    :meth:`compute` must run on up-to-date kinematics (after ``mj_step1`` or
    ``mj_forward``); it writes ``data.ctrl`` (with an actuation),
    ``data.xfrc_applied`` of both wings and :attr:`out` (2, 42): per wing
    force (0:3), torque about the pivot (3:6), power (6) and per-term force
    (7:22), torque (22:37), power (37:42), world frame.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, coeffs: CoefficientSet, *,
                 actuation: Actuation | None = None, wind: Sequence[float] = (0.0, 0.0, 0.0),
                 strips: int = STRIPS, still: bool | None = None) -> None:
        if not isinstance(coeffs, CoefficientSet):
            raise InputError(f"AeroInjector: coeffs must be a CoefficientSet, got {type(coeffs)}")
        wind_arr = np.asarray(wind, float).reshape(-1)
        if wind_arr.shape != (3,) or not np.all(np.isfinite(wind_arr)):
            raise InputError(f"AeroInjector: wind must be 3 finite numbers [m/s], got {wind!r}")
        if not (isinstance(strips, int) and strips >= 1):
            raise InputError(f"AeroInjector: strips must be a positive int, got {strips!r}")
        check_model(model)
        free = bool(np.any(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE))
        self.model, self.data, self.coeffs = model, data, coeffs
        self.wind = wind_arr
        self.still = (not free and not np.any(wind_arr)) if still is None else bool(still)
        self.actuation = actuation
        planform = coeffs.planform.resampled(strips) if strips != coeffs.planform.r.size \
            else coeffs.planform
        self.weights = StripWeights.from_planform(planform)
        w = self.weights
        if actuation is not None:
            freq, c0, coef, act_ids = (actuation._freq, actuation._c0, actuation._coef,
                                       actuation._act)
        else:
            freq, c0, coef = np.zeros(2), np.zeros((2, 3, 2)), np.zeros((2, 1, 3, 4))
            act_ids = np.zeros((3, 6), dtype=np.int64)
        parts = [wind_arr, coeffs.force, coeffs.torque[:9], coeffs.torque[9:], w.r, w.a_force,
                 w.a_torque, w.b_force, w.b_torque]
        n_aero = sum(p.size for p in parts)
        self._fp = np.concatenate(parts + [freq, c0.ravel(), coef.ravel(),
                                           [model.opt.timestep]])
        names = _DATA_ARRAYS + (("act",) if model.na else ())
        self._buf, off = _buffer_view(data, names)
        ip = np.zeros(N_IPAR, dtype=np.int64)
        for slot, name in ((I_QPOS, "qpos"), (I_QVEL, "qvel"), (I_QACC, "qacc"),
                           (I_CTRL, "ctrl"), (I_XMAT, "xmat"), (I_XIPOS, "xipos"),
                           (I_SITE, "site_xpos"), (I_CVEL, "cvel"), (I_CDOF, "cdof"),
                           (I_CDOFDOT, "cdof_dot"), (I_SUBCOM, "subtree_com"),
                           (I_XFRC, "xfrc_applied")):
            ip[slot] = off[name]
        ip[I_NQ], ip[I_NV], ip[I_NU] = model.nq, model.nv, model.nu
        ip[I_STILL] = int(self.still)
        ip[I_NSTRIP] = w.r.size
        ip[I_ACTFAST] = int(actuation is not None and actuation.fast)
        ip[I_EVERY] = 1
        ip[I_AFREQ], ip[I_AC0], ip[I_ACOEF] = n_aero, n_aero + 2, n_aero + 14
        ip[I_AH] = coef.shape[1]
        ip[I_ASAME] = int(actuation is not None and actuation.same_sides)
        ip[I_DT] = self._fp.size - 1
        ip[I_ACT], ip[I_NA] = (off["act"], model.na) if model.na else (-1, 0)
        ip[I_AIDX:I_AIDX + 18] = np.asarray(act_ids).ravel()
        self.wing_ids = [model.body(WING_BODIES[s]).id for s in SIDES]
        self.pivot_ids = [model.site(PIVOT_SITES[s]).id for s in SIDES]
        for i, side in enumerate(SIDES):
            base = I_SIDE + i * SIDE_STRIDE
            b = self.wing_ids[i]
            chain = self._dof_chain(b)
            if len(chain) > SIDE_STRIDE - 5:
                raise InputError(f"AeroInjector: wing {side!r} is moved by {len(chain)} dofs; "
                                 f"at most {SIDE_STRIDE - 5} supported")
            pitch = model.joint(f"{JOINT_KINDS[2]}_{side}")
            ip[base:base + 5] = (b, self.pivot_ids[i], model.jnt_dofadr[pitch.id],
                                 model.body_rootid[b], len(chain))
            ip[base + 5:base + 5 + len(chain)] = chain
        self._ip = ip
        self._ws = np.zeros((W_ROWS, max(N_OUT, model.nv)))
        self.prime()
        self._warn = data.warning.number
        self._no_rec = np.zeros((0, 1))

    def prime(self) -> None:
        """Take ``data.qacc`` (e.g. after ``mj_forward``) as the previous step's
        acceleration; call after resetting or editing the state."""
        nv = self.model.nv
        self._ws[W_QV, :nv] = self.data.qvel - self.model.opt.timestep * self.data.qacc

    @property
    def qacc(self) -> np.ndarray:
        """(nv,) joint accelerations the last :meth:`compute` used [rad/s^2, m/s^2]."""
        return self._ws[W_QA, :self.model.nv]

    @property
    def out(self) -> np.ndarray:
        """(2, N_OUT) loads of the last :meth:`compute` (a view, world frame)."""
        return self._ws[W_OUT:W_OUT + 2]

    @property
    def reference_targets(self) -> np.ndarray:
        """(3, 6) actuation reference angle, rate, feedforward of the last step."""
        return self._ws[W_ACT:W_ACT + 3, 0:6]

    def _dof_chain(self, body: int) -> list[int]:
        m = self.model
        dofs = [d for d in range(m.nv) if self._is_ancestor(m.dof_bodyid[d], body)]
        return sorted(dofs)

    def _is_ancestor(self, a: int, b: int) -> bool:
        m = self.model
        while b > 0:
            if a == b:
                return True
            b = m.body_parentid[b]
        return False

    def compute(self, t: float | None = None) -> int:
        """Controls (if an actuation is attached), loads and injection for the
        current state; returns the kernel status (0: fine)."""
        t = self.data.time if t is None else t
        if self.actuation is not None and not self.actuation.fast:
            self.actuation.apply(self.data, t)
            self._ws[W_ACT:W_ACT + 3, 0:6] = self.actuation._out
        return _step_kernel(t, -1, self._buf, self._warn, self._ip, self._fp, self._ws,
                            self._no_rec)

    def reference(self) -> np.ndarray:
        """Slow numpy reference of :attr:`out` and the injected ``xfrc_applied``
        rows, through :func:`reference_loads` (does not modify the data)."""
        return reference_loads(self.model, self.data, self.coeffs, self.weights, self.wind,
                               still=self.still, qacc=self.qacc)


def reference_loads(model: mujoco.MjModel, data: mujoco.MjData, coeffs: CoefficientSet,
                    weights: StripWeights, wind: np.ndarray | None = None, *,
                    still: bool = False, qacc: np.ndarray | None = None
                    ) -> dict[str, np.ndarray]:
    """Pure-numpy reference of the injected loads, from MuJoCo's own velocity
    and acceleration queries and :func:`mjflap.core.aero.evaluate`.

    Works on a copy of ``data`` (its qpos, qvel, and ``qacc`` or data.qacc). Velocity:
    ``mj_objectVelocity`` of the wing body at its frame origin, the pivot; acceleration:
    ``mj_rnePostConstraint`` + ``mj_objectAcceleration`` with the gravity offset
    removed. The left wing is evaluated as the mirror image (R' = S R D,
    omega' = -S omega, v' = S v, in world) and its loads mirrored back with
    :meth:`mjflap.core.aero.AeroResult.mirrored`. Returns ``out`` (2, N_OUT) in
    the layout of :attr:`AeroInjector.out` and ``xfrc`` (2, 6).
    """
    wind = np.zeros(3) if wind is None else np.asarray(wind, float)
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:], d.time = data.qpos, data.qvel, data.time
    d.qacc[:] = data.qacc if qacc is None else qacc
    d.ctrl[:] = data.ctrl
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)
    mujoco.mj_comVel(model, d)
    mujoco.mj_rnePostConstraint(model, d)
    out = np.zeros((2, N_OUT))
    xfrc = np.zeros((2, 6))
    s_mat = MIRROR
    for i, side in enumerate(SIDES):
        b = model.body(WING_BODIES[side]).id
        site = model.site(PIVOT_SITES[side]).id
        vel6 = np.zeros(6)
        acc6 = np.zeros(6)
        # the wing body's frame origin is the pivot (the pivot site itself sits on
        # the stroke-plane body, which does not turn with the wing)
        mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_XBODY, b, vel6, 0)
        mujoco.mj_objectAcceleration(model, d, mujoco.mjtObj.mjOBJ_XBODY, b, acc6, 0)
        omega, v_pivot = vel6[:3], vel6[3:]
        domega, a_pivot = acc6[:3], acc6[3:] + model.opt.gravity  # remove the -g offset
        v_air = v_pivot - wind
        rot = d.xmat[b].reshape(3, 3)
        pitch = model.joint(f"{JOINT_KINDS[2]}_{side}")
        da = np.array([d.qvel[model.jnt_dofadr[pitch.id]]])
        dda = np.array([d.qacc[model.jnt_dofadr[pitch.id]]])
        if side == "left":
            rot = s_mat @ rot @ MIRROR
            omega, domega = -s_mat @ omega, -s_mat @ domega
            v_air, a_pivot = s_mat @ v_air, s_mat @ a_pivot
        wing = rot.T
        res = aero.evaluate(coeffs, rot[None], (wing @ omega)[None], (wing @ domega)[None],
                            da, dda, None if still else (wing @ v_air)[None],
                            None if still else (wing @ a_pivot)[None], weights=weights)
        if side == "left":
            res = res.mirrored(s_mat)
        o = out[i]
        o[O_FORCE:O_FORCE + 3] = res.force[0]
        o[O_TORQUE:O_TORQUE + 3] = res.torque[0]
        o[O_POWER] = res.power[0]
        o[O_FORCE_TERMS:O_FORCE_TERMS + 15] = res.force_terms[0].reshape(-1)
        o[O_TORQUE_TERMS:O_TORQUE_TERMS + 15] = res.torque_terms[0].reshape(-1)
        o[O_POWER_TERMS:O_POWER_TERMS + 5] = res.power_terms[0]
        p = d.site_xpos[site]
        xfrc[i, :3] = res.force[0]
        xfrc[i, 3:] = res.torque[0] + np.cross(p - d.xipos[b], res.force[0])
    return {"out": out, "xfrc": xfrc}


# --------------------------------------------------------------------------
# Simulation
# --------------------------------------------------------------------------


class Simulation:
    """An mjflap insect in MuJoCo with prescribed wing kinematics and
    quasi-steady aerodynamics injected at every step.

    model: insect model (checked: missing joints, sites, actuators are listed);
    kinematics: eq 2.1 kinematics of the right wing; kinematics_left: of the
    left wing (default: mirror image of the right); coeffs: coefficient set
    (BEM or CIQSM, for the model's wing planform; rescaled to the model's air
    density if that differs); wind: uniform air velocity, world [m/s];
    fixed_body: the model holds the body still (no free joint); None infers it
    from the model, True with a free-joint model is an error (build the held
    model with ``build_spec(morph, free=False)`` or :func:`load_simulation`);
    observers: objects with ``on_step(sim, record: StepRecord)``, called after
    every step (nothing is built for them when there are none);
    record_every: keep every n-th step in the trajectory.
    """

    def __init__(self, model: mujoco.MjModel, kinematics: WingKinematics,
                 coeffs: CoefficientSet, *, kinematics_left: WingKinematics | None = None,
                 wind: Sequence[float] = (0.0, 0.0, 0.0), fixed_body: bool | None = None,
                 observers: Sequence = (), record_every: int = 1) -> None:
        if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            raise SimulationError(
                "Simulation: integrator RK4 is not supported: it evaluates forces four times per "
                "step, but the aerodynamic loads are injected once per step between mj_step1 and "
                "mj_step2 (MuJoCo would silently integrate with Euler). Use implicitfast, "
                "implicit or Euler.")
        free = bool(np.any(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE))
        if fixed_body and free:
            raise InputError("Simulation: fixed_body=True but the model has a free joint "
                             f"{ROOT_JOINT!r}; use a held model (build_spec(morph, free=False) "
                             "or load_simulation(..., fixed_body=True))")
        check_model(model, free=free)
        if not (isinstance(record_every, int) and record_every >= 1):
            raise InputError(f"Simulation: record_every must be an int >= 1, got "
                             f"{record_every!r}")
        for ob in observers:
            if not callable(getattr(ob, "on_step", None)):
                raise InputError(f"Simulation: observer {ob!r} has no on_step(sim, record)")
        density, _ = air_properties(model)
        if not math.isclose(coeffs.density, density, rel_tol=1e-12):
            coeffs = coeffs.rescaled(coeffs.planform, density)
        self.model = model
        self.data = mujoco.MjData(model)
        self.fixed_body = not free
        self.kinematics = kinematics
        self.coeffs = coeffs
        self.actuation = Actuation(model, kinematics, kinematics_left)
        self.injector = AeroInjector(model, self.data, coeffs, actuation=self.actuation,
                                     wind=wind)
        self.observers = tuple(observers)
        self.record_every = record_every
        self.injector._ip[I_EVERY] = record_every
        #: run() takes the compiled chunked path when it can (see :meth:`advance`)
        self.chunked = True
        n0 = 1 + model.nq + model.nv
        #: columns of a recorded row (:meth:`recorded`): time, qpos, qvel, reference
        #: angle and rate of the six hinges, loads (2 * N_OUT, layout of
        #: :attr:`AeroInjector.out`), ctrl applied during the step, act after it
        self.layout = {"time": slice(0, 1), "qpos": slice(1, 1 + model.nq),
                       "qvel": slice(1 + model.nq, n0), "target": slice(n0, n0 + 6),
                       "target_rate": slice(n0 + 6, n0 + 12),
                       "loads": slice(n0 + 12, n0 + 12 + 2 * N_OUT),
                       "ctrl": slice(n0 + 12 + 2 * N_OUT, n0 + 12 + 2 * N_OUT + model.nu),
                       "act": slice(n0 + 12 + 2 * N_OUT + model.nu,
                                    n0 + 12 + 2 * N_OUT + model.nu + model.na)}
        self._ncol = n0 + 12 + 2 * N_OUT + model.nu + model.na
        self._key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOVER_KEY)
        self._thorax = model.body(THORAX).id
        self.reset()

    # ------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def steps_per_wingbeat(self) -> float:
        return self.kinematics.period / self.model.opt.timestep

    def reset(self) -> None:
        """Hover keyframe (if any), wings on the reference at t = 0, body at
        rest; warnings cleared; accelerations made consistent with the loads
        (two mj_forward passes) and the trajectory emptied."""
        m, d = self.model, self.data
        if self._key >= 0:
            mujoco.mj_resetDataKeyframe(m, d, self._key)
        else:
            mujoco.mj_resetData(m, d)
        self.actuation.reset(d, 0.0)
        d.warning.number[:] = 0
        d.xfrc_applied[:] = 0.0
        mujoco.mj_forward(m, d)
        for _ in range(2):
            self.injector.prime()
            self.injector.compute(0.0)
            mujoco.mj_forward(m, d)
        self.injector.prime()
        self.step_count = 0
        self._rec = np.zeros((1024, self._ncol))
        self._stepper = self.step = self._make_stepper()  # type: ignore[method-assign]

    def _grow(self, rows: int) -> None:
        if rows > self._rec.shape[0]:
            new = np.zeros((max(rows, 2 * self._rec.shape[0]), self._ncol))
            new[: self._rec.shape[0]] = self._rec
            self._rec = new

    def step(self) -> None:
        """Advance one timestep (mj_step1, controls + loads, mj_step2). (Replaced
        per instance by the bound closure of :meth:`_make_stepper`.)"""
        self._stepper()

    def _make_stepper(self) -> Callable[[], None]:
        """The per-step function, with everything it touches bound to locals
        (attribute look-ups cost more than the aerodynamics)."""
        m, d = self.model, self.data
        step1, step2, kernel = mujoco.mj_step1, mujoco.mj_step2, _step_kernel
        inj = self.injector
        buf, warn, ip, fp, ws = inj._buf, inj._warn, inj._ip, inj._fp, inj._ws
        act = self.actuation
        slow_act = None if act.fast else act.apply
        every, dt = self.record_every, float(m.opt.timestep)
        observers = bool(self.observers)
        act_cols = self.layout["act"] if m.na else None
        rec = self._rec
        cap = rec.shape[0] * every
        k = self.step_count
        t = float(d.time)  # advanced exactly as MuJoCo does (time += timestep)

        def step() -> None:
            nonlocal k, t, rec, cap
            if k >= cap:
                self._grow(k // every + 1)
                rec = self._rec
                cap = rec.shape[0] * every
            step1(m, d)
            if slow_act is not None:
                slow_act(d, t)
                ws[W_ACT:W_ACT + 3, 0:6] = act._out
            status = kernel(t, k, buf, warn, ip, fp, ws, rec)
            if status:
                self._fail(status)
            step2(m, d)
            if act_cols is not None and k % every == 0:
                rec[k // every, act_cols] = d.act  # act after the step
            k += 1
            t0, t = t, t + dt
            self.step_count = k
            if observers:
                self._notify(k - 1, t0)

        return step

    def _notify(self, k: int, t: float) -> None:
        out = self.injector.out
        rec = StepRecord(step=k, time=float(t),
                         qpos=self._row_state(k, "qpos"), qvel=self._row_state(k, "qvel"),
                         force=out[:, O_FORCE:O_FORCE + 3].copy(),
                         torque=out[:, O_TORQUE:O_TORQUE + 3].copy(),
                         power=out[:, O_POWER].copy(),
                         joint_target=self.injector.reference_targets[0].copy(),
                         data=self.data)
        for ob in self.observers:
            ob.on_step(self, rec)

    def _row_state(self, k: int, what: str) -> np.ndarray:
        m = self.model
        if k % self.record_every == 0:
            row = self._rec[k // self.record_every]
            return (row[1:1 + m.nq] if what == "qpos" else row[1 + m.nq:1 + m.nq + m.nv]).copy()
        return np.full(m.nq if what == "qpos" else m.nv, np.nan)  # not kept this step

    def _fail(self, status: int) -> None:
        """Raise for a kernel status found at the start of step ``step_count``."""
        k = self.step_count
        if status >= ST_WARNING:
            name = mujoco.mjtWarning(status - ST_WARNING).name
            count = int(self.data.warning.number[status - ST_WARNING])
            why = f"MuJoCo warning {name} (count {count}; MuJoCo may have reset the data)"
            k -= 1  # raised while integrating the previous step
        elif status == ST_STATE:
            why = "non-finite qpos, qvel or qacc"
            k -= 1
        else:
            why = "non-finite aerodynamic loads (coefficients or state out of range)"
        k = max(k, 0)
        t = k * self.model.opt.timestep
        raise SimulationError(f"simulation diverged in step {k} (sim time {t:.6g} s): {why}; "
                              "the trajectory up to the last good step is in err.partial",
                              partial=self.trajectory())

    def check(self) -> None:
        """Raise :class:`SimulationError` if the current state is bad (used after
        the last step of a run; otherwise the next step's kernel checks it)."""
        d = self.data
        w = d.warning.number
        if np.any(w > 0):
            self._fail(ST_WARNING + int(np.argmax(w > 0)))
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            self._fail(ST_STATE)

    def run(self, wingbeats: float, *,
            progress: Callable[[float], None] | None = None) -> Trajectory:
        """Advance ``wingbeats`` wingbeats of the right wing from the current state;
        returns the trajectory since the last :meth:`reset`. ``progress`` gets the
        fraction done about every 1 %."""
        if not (math.isfinite(wingbeats) and wingbeats > 0):
            raise InputError(f"Simulation.run: wingbeats must be > 0, got {wingbeats!r}")
        n = int(round(wingbeats * self.steps_per_wingbeat))
        self.advance(n, progress=progress)
        self.check()
        return self.trajectory()

    def fast_path(self) -> str:
        """Why :meth:`advance` (and :meth:`run`) would step in Python, one step at
        a time; "" when it takes the compiled chunked path."""
        if not self.chunked:
            return "chunked stepping switched off (sim.chunked = False)"
        if not self.actuation.fast:
            return "kinematics are not Fourier series (actuation evaluated in Python)"
        api = step_functions()
        if isinstance(api, str):
            return api
        for name in CALLBACKS:
            if getattr(mujoco, "get_" + name)() is not None:
                return f"a MuJoCo callback {name} is installed"
        for ob in self.observers:
            if not callable(getattr(ob, "on_chunk", None)):
                return f"observer {ob!r} has no on_chunk(sim, start, stop)"
            ok = getattr(ob, "chunk_ok", None)
            if ok is not None and not ok(self):
                return f"observer {ob!r} needs per-step calls with this simulation"
        return ""

    def advance(self, steps: int, *, progress: Callable[[float], None] | None = None) -> None:
        """Advance ``steps`` steps. Compiled chunked path when :meth:`fast_path`
        allows: the whole loop (``mj_step1``, controls + loads, ``mj_step2``,
        recording, divergence checks) runs in one numba function calling
        MuJoCo's C API, chunks of steps at a time, bit-identical to stepping
        with :meth:`step`. Between chunks, observers get ``on_chunk(sim, start,
        stop)`` (steps start..stop-1 are recorded, :meth:`recorded`); a chunk
        ends where ``progress`` is due (about every 1 %) or an observer's
        ``chunk_boundary(sim)`` (steps until it wants the next call) says.
        Otherwise :meth:`step` is called ``steps`` times (observers get
        ``on_step``)."""
        n = int(steps)
        if n <= 0:
            return
        self._grow((self.step_count + n) // self.record_every + 1)
        pchunk = max(1, n // 100) if progress else n
        why = self.fast_path()
        if why:
            self._stepper = self.step = self._make_stepper()  # type: ignore[method-assign]
            step = self._stepper
            done = 0
            while done < n:
                for _ in range(min(pchunk, n - done)):
                    step()
                done += min(pchunk, n - done)
                if progress:
                    progress(done / n)
            return
        fns = step_functions()
        inj = self.injector
        mptr, dptr = self.model._address, self.data._address
        buf, warn, ip, fp, ws, rec = inj._buf, inj._warn, inj._ip, inj._fp, inj._ws, self._rec
        hints = [h for h in (getattr(ob, "chunk_boundary", None) for ob in self.observers) if h]
        chunk_obs = [ob.on_chunk for ob in self.observers]
        done, due = 0, pchunk
        try:
            while done < n:
                todo = min(n, due) - done
                for h in hints:
                    todo = min(todo, max(1, int(h(self))))
                k0 = self.step_count
                did, _, status = _run_steps(fns, mptr, dptr, float(self.data.time), k0, todo,
                                            buf, warn, ip, fp, ws, rec)
                self.step_count = k0 + did
                done += did
                if did:
                    for cb in chunk_obs:
                        cb(self, k0, k0 + did)
                if status:
                    self._fail(status)
                if progress and done >= due:
                    progress(done / n)
                    due = min(n, due + pchunk)
        finally:  # per-step calls continue from here
            self._stepper = self.step = self._make_stepper()  # type: ignore[method-assign]

    def recorded(self, start: int, stop: int) -> np.ndarray:
        """Raw recorded rows (a view, columns :attr:`layout`) of the steps
        start..stop-1 that were kept (every ``record_every``-th)."""
        e = self.record_every
        return self._rec[-(-start // e):-(-stop // e)]

    def trajectory(self) -> Trajectory:
        """The recorded steps so far (copies)."""
        m = self.model
        rows = (self.step_count + self.record_every - 1) // self.record_every
        rec = self._rec[:rows]
        n = 1
        qpos = rec[:, n:n + m.nq]
        n += m.nq
        qvel = rec[:, n:n + m.nv]
        n += m.nv
        target, target_rate = rec[:, n:n + 6], rec[:, n + 6:n + 12]
        n += 12
        loads = rec[:, n:n + 2 * N_OUT].reshape(rows, 2, N_OUT)
        return Trajectory(
            time=rec[:, 0].copy(), qpos=qpos.copy(), qvel=qvel.copy(),
            force=loads[:, :, O_FORCE:O_FORCE + 3].copy(),
            torque=loads[:, :, O_TORQUE:O_TORQUE + 3].copy(),
            power=loads[:, :, O_POWER].copy(),
            force_terms=loads[:, :, O_FORCE_TERMS:O_FORCE_TERMS + 15].reshape(rows, 2, 5, 3),
            torque_terms=loads[:, :, O_TORQUE_TERMS:O_TORQUE_TERMS + 15].reshape(rows, 2, 5, 3),
            power_terms=loads[:, :, O_POWER_TERMS:O_POWER_TERMS + 5].copy(),
            joint_target=target.copy(), joint_target_rate=target_rate.copy(),
            joint_qpos_adr=self.actuation.qpos_adr.copy(), timestep=float(m.opt.timestep),
            frequency=float(self.kinematics.frequency),
            meta={"kinematics": self.kinematics.name, "coefficients": self.coeffs.name,
                  "wind_m_s": self.injector.wind.tolist(), "fixed_body": self.fixed_body,
                  "record_every": self.record_every, "terms": list(GROUP_NAMES),
                  "joints": list(WING_JOINTS)})

    # ------------------------------------------------------------------
    def body_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Thorax position [m] and linear velocity [m/s], world frame."""
        m, d = self.model, self.data
        if self.fixed_body:
            return d.xpos[self._thorax].copy(), np.zeros(3)
        j = m.joint(ROOT_JOINT).id
        qa, va = m.jnt_qposadr[j], m.jnt_dofadr[j]
        return d.qpos[qa:qa + 3].copy(), d.qvel[va:va + 3].copy()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc) -> None:
        self.observers = ()


# --------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------


def _held_spec(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """Remove the free root joint (the thorax becomes welded at its pose) and
    drop its entries from the keyframes."""
    root = spec.joint(ROOT_JOINT)
    if root is None:
        return spec
    spec.delete(root)
    for key in spec.keys:
        if len(key.qpos) >= 7:
            key.qpos = list(key.qpos)[7:]
        if len(key.qvel) >= 6:
            key.qvel = list(key.qvel)[6:]
    return spec


def held_model(model_path: str | Path | None = None) -> mujoco.MjModel:
    """The insect model with its body held still (welded to the world at the
    model's thorax pose), from a file or the default hawkmoth."""
    from mjflap.sim.model import build_spec
    from mjflap.sim.morphology import hawkmoth_morphology

    if model_path is None:
        spec = build_spec(hawkmoth_morphology(), free=False)
    else:
        path = Path(model_path)
        if not path.is_file():
            raise InputError(f"load_simulation: no model file at {str(path)!r}")
        try:
            spec = _held_spec(mujoco.MjSpec.from_file(str(path)))
        except ValueError as exc:
            raise InputError(f"load_simulation: MuJoCo could not load {str(path)!r}: {exc}"
                             ) from exc
    return spec.compile()


def load_simulation(model_path: str | Path | None = None, kinematics: str | WingKinematics =
                    "hawkmoth-hover", aero: str | CoefficientSet = "bem", *,
                    wind: Sequence[float] = (0.0, 0.0, 0.0), fixed_body: bool = False,
                    observers: Sequence = (), record_every: int = 1) -> Simulation:
    """A :class:`Simulation` from names: model file (default the packaged
    hawkmoth), kinematics preset, coefficients (``bem``, a built-in CIQSM set
    name or a coefficient JSON file; rescaled onto the hawkmoth planform and
    the model's air density)."""
    from mjflap.core import coefficients
    from mjflap.core.kinematics import preset
    from mjflap.core.wing import hawkmoth_planform
    from mjflap.sim.model import load_model

    model = held_model(model_path) if fixed_body else load_model(model_path)
    check_model(model)
    kin = preset(kinematics) if isinstance(kinematics, str) else kinematics
    density, _ = air_properties(model)
    cs = (coefficients.load(aero, planform=hawkmoth_planform(), density=density)
          if isinstance(aero, str) else aero)
    return Simulation(model, kin, cs, wind=wind, fixed_body=fixed_body or None,
                      observers=observers, record_every=record_every)


def wall_clock() -> float:
    return _time.perf_counter()
