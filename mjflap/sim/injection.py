"""Aerodynamic injection: quasi-steady wing loads written into MuJoCo's data.

:class:`AeroInjector` packs, once, what the compiled per-step kernel
(:func:`mjflap.sim.kernel.step_kernel`) needs, and runs it on the current state.
The aerodynamics is the shared evaluation path of :mod:`mjflap.core.regressors`
(regressors x coefficients, eq 2.6-2.14 of Nakata, Liu & Bomphrey 2015), fed
from the MuJoCo state:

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
  against central differences, tests), explicit treatment of the added mass:
  stable only while the wing is heavy against its added mass. For the
  packaged hawkmoth, scaling the wing's mass properties down, the flight
  diverges (mjWARN_BADQACC) at 0.376x and holds at 0.379x: a margin of 2.6x
  (``scripts/moth_studies.py``, ``tests/test_periodic.py``; the wing's normal
  added mass (pi rho / 4) int c^2 dr is 0.37 of its mass). Gravity is not
  included (MuJoCo's ``cacc`` carries a -g offset; the air sees the true
  acceleration). The feathering rate and acceleration are ``qvel`` and
  ``qacc_eff`` of the pitch hinge. After editing the state by hand call
  :meth:`mjflap.sim.Simulation.set_state` (or :meth:`AeroInjector.prime`,
  which takes ``data.qacc`` of an ``mj_forward``);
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

The kernel reads one float64 view spanning the mjData arrays it needs (all
live in MuJoCo's single ``buffer`` allocation; offsets are checked at
construction). :func:`reference_loads` is the slow numpy reference the kernel
is tested against.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np

from mjflap.core import aero
from mjflap.core.coefficients import CoefficientSet
from mjflap.core.regressors import StripWeights
from mjflap.errors import InputError, SimulationError
from mjflap.sim.actuation import Actuation, series_size
from mjflap.sim.kernel import (
    I_ACT,
    I_ACTFAST,
    I_AH,
    I_AIDX,
    I_ASAME,
    I_ASERIES,
    I_CDOF,
    I_CDOFDOT,
    I_CTRL,
    I_CVEL,
    I_DT,
    I_EVERY,
    I_NA,
    I_NQ,
    I_NSTRIP,
    I_NU,
    I_NV,
    I_QACC,
    I_QPOS,
    I_QVEL,
    I_SIDE,
    I_SITE,
    I_STILL,
    I_SUBCOM,
    I_XFRC,
    I_XIPOS,
    I_XMAT,
    N_IPAR,
    N_OUT,
    O_FORCE,
    O_FORCE_TERMS,
    O_POWER,
    O_POWER_TERMS,
    O_TORQUE,
    O_TORQUE_TERMS,
    SIDE_STRIDE,
    W_ACT,
    W_OUT,
    W_QA,
    W_QV,
    W_ROWS,
    step_kernel,
)
from mjflap.sim.model import (
    JOINT_KINDS,
    MIRROR,
    PIVOT_SITES,
    SIDES,
    WING_BODIES,
    check_model,
)

__all__ = ["AeroInjector", "KernelArgs", "STRIPS", "reference_loads"]

#: Strips of the resampled planform used when the pivot moves relative to the
#: air (body motion or wind). 12 strips keep the per-step cost low; the strip
#: sums are normalised so that with the pivot at rest they equal the lumped
#: eq 2.6 forms exactly (mjflap.core.regressors). Quadrature error against 400
#: strips (cycle-mean force / power, both wings, bem and CIQSM sets,
#: hawkmoth-hover and table2): <= 0.06 % / 0.04 % in 0.5 m/s wind, up to
#: 0.31 % / 0.18 % at 3 m/s (8 strips: 0.51 % / 0.37 %; 100: 0.004 %).
STRIPS = 12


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


class KernelArgs(NamedTuple):
    """The packed inputs of :func:`mjflap.sim.kernel.step_kernel` (views, not copies).

    Parameters
    ----------
    buf : ndarray, float64
        View spanning the mjData arrays the kernel reads and writes.
    warn : ndarray, int32
        ``data.warning.number``.
    ip : ndarray, int64, shape (N_IPAR,)
        Integer parameters (layout ``I_*`` of :mod:`mjflap.sim.kernel`).
    fp : ndarray, float64
        Float parameters (layout ``F_*``, then the packed actuation series
        and the timestep).
    ws : ndarray, float64, shape (W_ROWS, max(N_OUT, nv))
        Work array (layout ``W_*``): loads, actuation reference, scratch, lag state.
    """

    buf: np.ndarray
    warn: np.ndarray
    ip: np.ndarray
    fp: np.ndarray
    ws: np.ndarray


class AeroInjector:
    """Per-step actuation + quasi-steady loads + injection into ``data.xfrc_applied``.

    :meth:`compute` must run on up-to-date kinematics (after ``mj_step1`` or
    ``mj_forward``); it writes ``data.ctrl`` (with an actuation),
    ``data.xfrc_applied`` of both wings and :attr:`out` (2, 42): per wing
    force (0:3), torque about the pivot (3:6), power (6) and per-term force
    (7:22), torque (22:37), power (37:42), world frame (layout ``O_*`` of
    :mod:`mjflap.sim.kernel`).

    Parameters
    ----------
    model : mujoco.MjModel
        An mjflap insect model (checked with :func:`mjflap.sim.model.check_model`).
    data : mujoco.MjData
        Its data (the kernel maps its arrays once, here).
    coeffs : CoefficientSet
        Dimensional coefficients for the model's planform and air density.
    actuation : Actuation, optional
        Whose controls are composed into the same kernel (None: controls are
        left alone).
    wind : sequence of 3 float
        Uniform, steady air velocity, world frame [m/s].
    strips : int
        Planform strips of the moving-pivot path (:data:`STRIPS`).
    still : bool, optional
        Use the lumped still-air forms of eq 2.6 (pivot at rest, no wind);
        default: when the model has no free joint and the wind is zero.
    record_every : int
        Record every n-th step in the trajectory rows (the kernel's ``I_EVERY``).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, coeffs: CoefficientSet, *,
                 actuation: Actuation | None = None, wind: Sequence[float] = (0.0, 0.0, 0.0),
                 strips: int = STRIPS, still: bool | None = None,
                 record_every: int = 1) -> None:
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
        if not (isinstance(record_every, int) and record_every >= 1):
            raise InputError(f"AeroInjector: record_every must be an int >= 1, got "
                             f"{record_every!r}")
        if actuation is not None:
            series, nh, act_ids = actuation.series, actuation.harmonics, actuation.actuator_ids
        else:
            series, nh = np.zeros(series_size(1)), 1
            act_ids = np.zeros((3, 6), dtype=np.int64)
        parts = [wind_arr, coeffs.force, coeffs.torque[:9], coeffs.torque[9:], w.r, w.a_force,
                 w.a_torque, w.b_force, w.b_torque]
        n_aero = sum(p.size for p in parts)
        self._fp = np.concatenate(parts + [series, [model.opt.timestep]])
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
        ip[I_EVERY] = record_every
        ip[I_ASERIES], ip[I_AH] = n_aero, nh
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
        self._args = KernelArgs(self._buf, self._warn, ip, self._fp, self._ws)

    @property
    def kernel_args(self) -> KernelArgs:
        """The packed inputs of :func:`mjflap.sim.kernel.step_kernel` (views: do not
        resize; writable, because numba's dispatcher takes a slow path for
        read-only arrays)."""
        return self._args

    @property
    def record_every(self) -> int:
        """Every n-th step is recorded in the trajectory rows."""
        return int(self._ip[I_EVERY])

    def prime(self) -> None:
        """Take ``data.qacc`` as the previous step's joint accelerations.

        The lagged added-mass terms of the next :meth:`compute` use
        ``qacc_eff = (qvel - qvel_lag) / dt``; this sets the lag state
        ``qvel_lag = data.qvel - dt data.qacc`` (e.g. after ``mj_forward``). Call
        after resetting or editing the state (:meth:`mjflap.sim.Simulation.set_state`
        does).
        """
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
        """Controls, loads and injection for the current state (one kernel call, no step).

        Parameters
        ----------
        t : float, optional
            Time of the state [s]; default ``data.time``.

        Returns
        -------
        int
            The kernel status (0: fine; ``ST_*`` of :mod:`mjflap.sim.kernel`).
        """
        t = self.data.time if t is None else t
        if self.actuation is not None and not self.actuation.fast:
            self.actuation.apply(self.data, t, out=self._ws[W_ACT:W_ACT + 3, 0:6])
        return step_kernel(t, -1, self._buf, self._warn, self._ip, self._fp, self._ws,
                           self._no_rec)

    def reference(self) -> dict[str, np.ndarray]:
        """Slow numpy reference of :attr:`out` and the injected wrench (data unchanged).

        Returns
        -------
        dict
            As :func:`reference_loads`: ``out`` (2, N_OUT) and ``xfrc`` (2, 6).
        """
        return reference_loads(self.model, self.data, self.coeffs, self.weights, self.wind,
                               still=self.still, qacc=self.qacc)


def reference_loads(model: mujoco.MjModel, data: mujoco.MjData, coeffs: CoefficientSet,
                    weights: StripWeights, wind: np.ndarray | None = None, *,
                    still: bool = False, qacc: np.ndarray | None = None
                    ) -> dict[str, np.ndarray]:
    """Pure-numpy reference of the injected loads (the kernel's slow, obvious twin).

    From MuJoCo's own velocity and acceleration queries and
    :func:`mjflap.core.aero.evaluate`, on a copy of ``data`` (its qpos, qvel,
    ctrl and ``qacc`` or data.qacc). Velocity: ``mj_objectVelocity`` of the wing
    body at its frame origin, the pivot; acceleration: ``mj_rnePostConstraint``
    + ``mj_objectAcceleration`` with the gravity offset removed. The left wing
    is evaluated as the mirror image (R' = S R D, omega' = -S omega, v' = S v,
    in world) and its loads mirrored back with
    :meth:`mjflap.core.aero.AeroResult.mirrored`.

    Parameters
    ----------
    model : mujoco.MjModel
        An mjflap insect model.
    data : mujoco.MjData
        Its data (not modified).
    coeffs : CoefficientSet
        Dimensional coefficients.
    weights : StripWeights
        Strip weights of the moving-pivot path.
    wind : ndarray, shape (3,), optional
        Uniform air velocity, world frame [m/s] (default still air).
    still : bool
        Use the lumped still-air forms of eq 2.6.
    qacc : ndarray, shape (nv,), optional
        Joint accelerations of the acceleration query (default ``data.qacc``).

    Returns
    -------
    dict
        ``out`` (2, N_OUT): loads of both wings in the layout of
        :attr:`AeroInjector.out` (world frame); ``xfrc`` (2, 6): the wrench
        written to ``xfrc_applied`` of each wing (force [N], torque [N m] at
        the wing's centre of mass).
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
