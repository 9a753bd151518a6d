"""The compiled per-step kernel of the MuJoCo layer and its data layout.

:func:`step_kernel` is one step's actuation, aerodynamic loads and injection
(see :mod:`mjflap.sim.simulation` for the physics: eq 2.1-2.14 of Nakata, Liu &
Bomphrey 2015 fed from the MuJoCo state); :func:`run_steps` is the whole
stepping loop (``mj_step1`` -> kernel -> ``mj_step2``) in compiled code, calling
MuJoCo's C API. Both are compiled without numba's reference counting
(``_nrt=False``: they only take views of arrays they are given, never
allocate); with it, every argument and view costs an atomic incref/decref pair
per step, a third of the kernel's time (measured). Their inputs are packed by
:class:`mjflap.sim.injection.AeroInjector` into few arrays (each argument costs
~65 ns to unbox): a float64 view over the mjData arrays, integer and float
parameters, a work array, and the trajectory rows. This module defines those
layouts:

* ``O_*``: a wing's row of loads (world frame), ``N_OUT`` columns;
* ``I_*``: integer parameters (mjData offsets, sizes, switches, actuator ids,
  per-wing body/site/dof ids), ``N_IPAR`` entries;
* ``F_*``: float parameters (wind, coefficients, strip weights), then the packed
  actuation series (:data:`mjflap.sim.actuation.SERIES_FREQ` layout) and the
  timestep;
* ``W_*``: rows of the work array;
* ``ST_*``: kernel status codes.

The shared physics is inlined from its one source: the Fourier actuation
(:func:`mjflap.sim.actuation.fourier_controls`), the regressors
(:func:`mjflap.core.regressors.sample_regressors`) and the term accumulation
(:func:`mjflap.core.regressors.accumulate_loads`). State is read into
registers once per wing.
"""

from __future__ import annotations

import math

from mjflap.core.regressors import UNIT_SCALE, accumulate_loads, sample_regressors
from mjflap.jit import njit
from mjflap.sim.actuation import fourier_controls, scatter_controls
from mjflap.sim.libmujoco import call_void_pp

__all__ = [
    "F_LF", "F_LRT", "F_LTT", "F_STRIPS", "F_WIND", "I_ACT", "I_ACTFAST", "I_AH", "I_AIDX",
    "I_ASAME", "I_ASERIES", "I_CDOF", "I_CDOFDOT", "I_CTRL", "I_CVEL", "I_DT", "I_EVERY",
    "I_NA", "I_NQ", "I_NSTRIP", "I_NU", "I_NV", "I_QACC", "I_QPOS", "I_QVEL", "I_SIDE",
    "I_SITE", "I_STILL", "I_SUBCOM", "I_XFRC", "I_XIPOS", "I_XMAT", "N_IPAR", "N_OUT",
    "O_FORCE", "O_FORCE_TERMS", "O_POWER", "O_POWER_TERMS", "O_TORQUE", "O_TORQUE_TERMS",
    "SIDE_STRIDE", "ST_LOADS", "ST_OK", "ST_STATE", "ST_WARNING", "W_ACT", "W_KF", "W_KT",
    "W_OUT", "W_QA", "W_QV", "W_ROWS", "W_VEC", "run_steps", "step_kernel",
]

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
I_ASERIES, I_AH = 19, 20  # actuation series: fp offset, harmonics
I_DT = 21  # fp offset of the timestep
I_AIDX = 22  # (3, 6) actuator ids of the position, velocity, feedforward controls
I_ASAME = 40  # both sides follow the same series (Actuation.same_sides): evaluated once
I_SIDE = 41  # per side: body, site, pitch dof, root body, ndof, dofs[...]
SIDE_STRIDE = 24
I_ACT, I_NA = I_SIDE + 2 * SIDE_STRIDE, I_SIDE + 2 * SIDE_STRIDE + 1  # act offset (-1: none), na
N_IPAR = I_NA + 1

# ---- float parameters --------------------------------------------------------
F_WIND, F_LF, F_LTT, F_LRT, F_STRIPS = 0, 3, 12, 21, 30  # then the actuation series

# ---- kernel status -----------------------------------------------------------
ST_OK, ST_STATE, ST_LOADS, ST_WARNING = 0, 1, 2, 100

#: rows of the kernel's work array ws (W_ROWS, max(N_OUT, nv)): loads of the right
#: and left wing (0-1), actuation reference angle/rate/feedforward (2-4,
#: columns 0-5), scratch: kf (5-6), kt (7-8), wing-frame omega, domega, V, A of
#: the last wing evaluated (9-12); qvel at the start of the previous step (13)
#: and the effective acceleration of that step (14)
W_OUT, W_ACT, W_KF, W_KT, W_VEC, W_QV, W_QA, W_ROWS = 0, 2, 5, 7, 9, 13, 14, 15


@njit()
def _cross(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


# One function, over 120 lines: it is the compiled per-step kernel. Splitting it
# into non-inlined calls would cost a call and a reload of the state per part
# (measured: the kernel reads every input into registers once, and the stores
# into ws/buf would force reloads across calls); the shared physics it uses
# (actuation series, regressors, term accumulation) are inlined from their one
# source in mjflap.sim.actuation and mjflap.core.regressors.
@njit(_nrt=False)
def step_kernel(t, k, buf, warn, ip, fp, ws, rec):  # pragma: no cover - compiled
    """One step's controls, aerodynamic loads and injection (compiled).

    Reads the state of ``mj_step1`` (kinematics and velocities at t_k), writes
    ``data.ctrl`` (Fourier actuation, :func:`mjflap.sim.actuation.fourier_controls`),
    the loads of both wings (:func:`mjflap.core.regressors.sample_regressors`,
    :func:`mjflap.core.regressors.accumulate_loads`; eq 2.3-2.14) into ``ws``
    and their wrench into ``data.xfrc_applied`` (world frame, at each wing's
    centre of mass), and records row ``k // every`` of ``rec``. Few arguments:
    each costs ~65 ns to unbox.

    Parameters
    ----------
    t : float
        Time t_k at the start of the step [s].
    k : int
        Index of the step; < 0: a probe (:meth:`AeroInjector.compute`), which
        neither records nor updates the lagged velocity.
    buf : ndarray, float64
        View over the mjData arrays (offsets in ``ip``, see
        :class:`mjflap.sim.injection.AeroInjector`).
    warn : ndarray, int32
        ``data.warning.number``.
    ip, fp : ndarray
        Integer and float parameters (layouts ``I_*``, ``F_*`` of this module;
        the packed actuation series at ``fp[ip[I_ASERIES]:]``).
    ws : ndarray, shape (W_ROWS, max(N_OUT, nv))
        Loads of both wings (world frame, row layout ``O_*``), actuation
        reference and scratch (layout ``W_*``).
    rec : ndarray, shape (rows, columns)
        Trajectory rows (:attr:`mjflap.sim.Simulation.layout`); row
        ``k // every`` is written when ``k % every == 0`` and it fits.

    Returns
    -------
    int
        ``ST_OK``; ``ST_STATE`` (non-finite qpos, qvel or lagged qacc),
        ``ST_LOADS`` (non-finite loads) or ``ST_WARNING + i`` (MuJoCo warning i).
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
        fourier_controls(t, fp[ip[I_ASERIES]:], ip[I_AH], ip[I_ASAME] != 0, aout)
        scatter_controls(buf[ip[I_CTRL]:], ip[I_AIDX:I_AIDX + 18], aout)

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
    # coefficients read once (both wings use them)
    lf = (fp[F_LF], fp[F_LF + 1], fp[F_LF + 2], fp[F_LF + 3], fp[F_LF + 4], fp[F_LF + 5],
          fp[F_LF + 6], fp[F_LF + 7], fp[F_LF + 8])
    lt = (fp[F_LTT], fp[F_LTT + 1], fp[F_LTT + 2], fp[F_LTT + 3], fp[F_LTT + 4],
          fp[F_LTT + 5], fp[F_LTT + 6], fp[F_LTT + 7], fp[F_LTT + 8])
    lr = (fp[F_LRT], fp[F_LRT + 1], fp[F_LRT + 2], fp[F_LRT + 3], fp[F_LRT + 4],
          fp[F_LRT + 5], fp[F_LRT + 6], fp[F_LRT + 7], fp[F_LRT + 8])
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
        cx, cy, cz = _cross(w0, w1, w2, dx, dy, dz)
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
        cx, cy, cz = _cross(e0, e1, e2, dx, dy, dz)
        c2x, c2y, c2z = _cross(w0, w1, w2, vx, vy, vz)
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
        sample_regressors(om, dom, buf[ov + pdof], qacc[pdof], vel, acc, r, aw, at, bw, bt, kf,
                          kt, still)
        # regressors x coefficients per eq 2.3 term, rotated to the world frame with
        # the wing's own R; the mirror image's loads are mapped back on the way
        # (F = D F', T = -D T': flip -1)
        o = ws[W_OUT + s]
        f0, f1, f2, q0, q1, q2, p_tot = accumulate_loads(
            kf, kt, lf, lt, lr, (r00, r01, r02, r10, r11, r12, r20, r21, r22), (om0, om1, om2),
            -1.0 if s == 1 else 1.0, UNIT_SCALE, UNIT_SCALE, 1.0,
            o[O_FORCE_TERMS:O_FORCE_TERMS + 15], o[O_TORQUE_TERMS:O_TORQUE_TERMS + 15],
            o[O_POWER_TERMS:O_POWER_TERMS + 5])
        o[O_FORCE], o[O_FORCE + 1], o[O_FORCE + 2] = f0, f1, f2
        o[O_TORQUE], o[O_TORQUE + 1], o[O_TORQUE + 2] = q0, q1, q2
        o[O_POWER] = p_tot
        if not (math.isfinite(f0) and math.isfinite(f1) and math.isfinite(f2)
                and math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2)
                and math.isfinite(p_tot)):
            return ST_LOADS
        x = oxi + 3 * b
        cx, cy, cz = _cross(px - buf[x], py - buf[x + 1], pz - buf[x + 2], f0, f1, f2)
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
def run_steps(fns, mptr, dptr, t, k, n, buf, warn, ip, fp, ws, rec):  # pragma: no cover
    """``n`` whole steps (mj_step1, :func:`step_kernel`, mj_step2) in compiled code.

    MuJoCo is called through its C API (:func:`mjflap.sim.libmujoco.call_void_pp`).
    The same operations in the same order as the per-step Python path
    (:meth:`mjflap.sim.Simulation.step`), so the trajectories are
    bit-identical. Releases the GIL (a flight log's writer thread runs meanwhile).

    Parameters
    ----------
    fns : ndarray of int64, shape (2,)
        Addresses of ``mj_step1`` and ``mj_step2``
        (:func:`mjflap.sim.libmujoco.step_functions`).
    mptr, dptr : int
        Addresses of the mjModel and mjData (``model._address``, ``data._address``).
    t : float
        Time at the start of the first step [s].
    k : int
        Index of the first step.
    n : int
        Steps to run.
    buf, warn, ip, fp, ws, rec
        As :func:`step_kernel`.

    Returns
    -------
    tuple of (int, float, int)
        Steps done, time after them [s], status (0, or the :func:`step_kernel`
        status that stopped the loop: the step that found it has run mj_step1
        only, as in the per-step path).
    """
    step1, step2 = fns[0], fns[1]
    dt = fp[ip[I_DT]]
    every = ip[I_EVERY]
    oa, na = ip[I_ACT], ip[I_NA]
    c_act = rec.shape[1] - na
    for i in range(n):
        call_void_pp(step1, mptr, dptr)
        status = step_kernel(t, k, buf, warn, ip, fp, ws, rec)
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
