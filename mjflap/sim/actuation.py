"""Prescribed-kinematics wing actuation: per-step controls for the wing servos.

Every wing hinge of the model built by :mod:`mjflap.sim.model` carries three
actuators: a position servo ``<joint>`` (kp), a velocity servo ``<joint>_vel``
(kv) and a torque motor ``<joint>_ff``. :class:`Actuation` sets, at time t,

* ``<joint>``     <- q_ref(t)      (eq 2.1 angle phi, theta or alpha) [rad]
* ``<joint>_vel`` <- dq_ref/dt(t)  [rad/s]
* ``<joint>_ff``  <- tau_ff(t)     inverse-dynamics feedforward [N m]

so the joint torque is kp (q_ref - q) + kv (dq_ref - dq) + tau_ff. The joints
are driven by these forces only (qpos is never written), so the wings'
inertial reactions act on the body.

The feedforward is the joint torque that makes the wings follow the reference
with the body held still in its hover keyframe attitude: ``mj_inverse`` on
samples of one wingbeat, projected on a Fourier series truncated to the
harmonics it needs (:data:`FEEDFORWARD_TOLERANCE`). With the body free the
residual (body-motion coupling, aerodynamic loads) is left to the servos.

Fourier-series kinematics (:class:`mjflap.core.kinematics.FourierSeries`, e.g. the
``table2`` and ``hawkmoth-hover`` presets) are evaluated by a compiled kernel
(numba) with one sin/cos per side and angle-addition (complex rotation)
recurrences for the harmonics, once when both sides follow the same series
(:attr:`Actuation.same_sides`, the default mirror image); other series
(periodic splines) take a slower numpy path.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjflap.core.kinematics import FourierSeries, WingKinematics
from mjflap.errors import InputError
from mjflap.jit import njit
from mjflap.sim.model import (
    FEEDFORWARD_ACTUATORS,
    HOVER_KEY,
    POSITION_ACTUATORS,
    VELOCITY_ACTUATORS,
    WING_JOINTS,
    check_model,
)

#: Most harmonics of the feedforward torque series, and samples per wingbeat used
#: to fit it.
FEEDFORWARD_HARMONICS = 32
FEEDFORWARD_SAMPLES = 1024
#: The feedforward series keeps the fewest harmonics (at most
#: :data:`FEEDFORWARD_HARMONICS`) whose largest deviation from the sampled
#: inverse-dynamics torque is at most this fraction of the torque's peak (per
#: joint and side). Measured against ``mj_inverse`` off the samples (largest
#: error / largest torque): hawkmoth-hover keeps 24 harmonics, 1.2e-5 (20: 2.1e-4,
#: 32: 3.6e-8); table2 14, 7e-6. The joint tracking is set by the servos, not by
#: this residual: 0.036 deg RMS worst joint with 12, 24 or 32 harmonics (free
#: body, disturbed; the requirement is 0.1 deg).
FEEDFORWARD_TOLERANCE = 1e-5

_TWO_PI = 2.0 * math.pi


@njit()
def _evaluate(t, freq, c0, coef, out, same):  # pragma: no cover - compiled
    """Reference angles, rates and feedforward at time t.

    freq (2,) [Hz]; c0 (2, 3, 2) constant terms (angle, torque); coef
    (2, H, 3, 4) harmonic k+1 coefficients (a_q, b_q, a_ff, b_ff); out (3, 6):
    rows angle, rate, torque; columns right (phi, theta, alpha), left (...).
    same: both sides have the same frequency and coefficients (the default
    mirror image): the left columns are copies of the right ones.

    The harmonics come from one sin/cos per side by the angle-addition
    (complex rotation) recurrence; the sums run in registers.
    """
    nh = coef.shape[1]
    for s in range(1 if same else 2):
        phase = freq[s] * t
        phase -= math.floor(phase)
        th = _TWO_PI * phase
        c1 = math.cos(th)
        s1 = math.sin(th)
        w = _TWO_PI * freq[s]
        q0, q1, q2 = c0[s, 0, 0], c0[s, 1, 0], c0[s, 2, 0]
        r0 = r1 = r2 = 0.0
        u0, u1, u2 = c0[s, 0, 1], c0[s, 1, 1], c0[s, 2, 1]
        ck = 1.0
        sk = 0.0
        for k in range(nh):
            ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
            wk = w * (k + 1)
            aq, bq = coef[s, k, 0, 0], coef[s, k, 0, 1]
            q0 += aq * ck + bq * sk
            r0 += wk * (bq * ck - aq * sk)
            u0 += coef[s, k, 0, 2] * ck + coef[s, k, 0, 3] * sk
            aq, bq = coef[s, k, 1, 0], coef[s, k, 1, 1]
            q1 += aq * ck + bq * sk
            r1 += wk * (bq * ck - aq * sk)
            u1 += coef[s, k, 1, 2] * ck + coef[s, k, 1, 3] * sk
            aq, bq = coef[s, k, 2, 0], coef[s, k, 2, 1]
            q2 += aq * ck + bq * sk
            r2 += wk * (bq * ck - aq * sk)
            u2 += coef[s, k, 2, 2] * ck + coef[s, k, 2, 3] * sk
        j = 3 * s
        out[0, j], out[0, j + 1], out[0, j + 2] = q0, q1, q2
        out[1, j], out[1, j + 1], out[1, j + 2] = r0, r1, r2
        out[2, j], out[2, j + 1], out[2, j + 2] = u0, u1, u2
    if same:
        for r in range(3):
            for j in range(3):
                out[r, 3 + j] = out[r, j]


@njit()
def _apply(ctrl, t, freq, c0, coef, out, act, same):  # pragma: no cover - compiled
    """:func:`_evaluate` and scatter into ``ctrl`` by ``act`` (3, 6) actuator ids."""
    _evaluate(t, freq, c0, coef, out, same)
    for r in range(3):
        for i in range(6):
            ctrl[act[r, i]] = out[r, i]


def feedforward_harmonics(tau: np.ndarray, c0: np.ndarray, ab: np.ndarray,
                          tolerance: float = FEEDFORWARD_TOLERANCE) -> int:
    """Fewest harmonics (1..len(ab)) of the series c0 + sum_k a_k cos + b_k sin
    whose largest deviation from the uniform samples ``tau`` (n, 3) of one
    period is at most ``tolerance`` times each joint's peak |tau|."""
    n = tau.shape[0]
    th = _TWO_PI * np.arange(n) / n
    k = np.arange(1, ab.shape[0] + 1)
    cos, sin = np.cos(np.outer(th, k)), np.sin(np.outer(th, k))
    peak = np.maximum(np.abs(tau).max(0), np.finfo(float).tiny)
    series = np.broadcast_to(c0, tau.shape).copy()
    for h in range(ab.shape[0]):
        series += np.outer(cos[:, h], ab[h, :, 0]) + np.outer(sin[:, h], ab[h, :, 1])
        if np.all(np.abs(series - tau).max(0) <= tolerance * peak):
            return h + 1
    return ab.shape[0]


def _fourier_coefficients(kin: WingKinematics) -> tuple[np.ndarray, np.ndarray] | None:
    """(a0 (3,), ab (H, 3, 2)) of the three angles, or None if not all Fourier."""
    series = (kin.positional, kin.elevation, kin.feathering)
    if not all(isinstance(s, FourierSeries) for s in series):
        return None
    nh = max(len(s.a) for s in series)
    a0 = np.array([s.a0 for s in series])
    ab = np.zeros((nh, 3, 2))
    for j, s in enumerate(series):
        ab[: len(s.a), j, 0] = s.a
        ab[: len(s.b), j, 1] = s.b
    return a0, ab


class Actuation:
    """Controls that make the wing hinges track prescribed kinematics.

    model: an mjflap insect model (checked with :func:`mjflap.sim.model.check_model`).
    kinematics_right: eq 2.1 kinematics of the right wing.
    kinematics_left: of the left wing; default the mirror image of the right
        (same joint angles, which the model's mirrored axes turn into a mirror
        motion).
    feedforward: add the inverse-dynamics torque (recommended).
    """

    def __init__(self, model: mujoco.MjModel, kinematics_right: WingKinematics,
                 kinematics_left: WingKinematics | None = None, *,
                 feedforward: bool = True) -> None:
        if not isinstance(kinematics_right, WingKinematics):
            raise InputError(f"Actuation: kinematics_right must be WingKinematics, "
                             f"got {type(kinematics_right)}")
        if kinematics_left is not None and not isinstance(kinematics_left, WingKinematics):
            raise InputError(f"Actuation: kinematics_left must be WingKinematics or None, "
                             f"got {type(kinematics_left)}")
        check_model(model)
        self.model = model
        self.kinematics = (kinematics_right, kinematics_left or kinematics_right)
        self.feedforward = feedforward
        name2id = mujoco.mj_name2id
        act = mujoco.mjtObj.mjOBJ_ACTUATOR
        self._act = np.array(
            [[name2id(model, act, n) for n in names]
             for names in (POSITION_ACTUATORS, VELOCITY_ACTUATORS, FEEDFORWARD_ACTUATORS)],
            dtype=np.int64)
        jid = [name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in WING_JOINTS]
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in jid], dtype=np.int64)
        self.dof_adr = np.array([model.jnt_dofadr[j] for j in jid], dtype=np.int64)
        self._freq = np.array([k.frequency for k in self.kinematics])

        fourier = [_fourier_coefficients(k) for k in self.kinematics]
        self.fast = all(f is not None for f in fourier)
        nh_kin = max((f[1].shape[0] for f in fourier if f is not None), default=0)
        ff = [self._fit_feedforward(s) for s in range(2)] if feedforward else []
        #: harmonics kept in the feedforward series (:data:`FEEDFORWARD_TOLERANCE`)
        self.feedforward_harmonics = max((ab.shape[0] for _, ab in ff), default=0)
        nh = max(nh_kin, self.feedforward_harmonics, 1)
        self._c0 = np.zeros((2, 3, 2))
        self._coef = np.zeros((2, nh, 3, 4))
        for s, f in enumerate(fourier):
            if f is not None:
                self._c0[s, :, 0] = f[0]
                self._coef[s, : f[1].shape[0], :, 0:2] = f[1]
        for s, (c0, ab) in enumerate(ff):
            self._c0[s, :, 1] = c0
            self._coef[s, :ab.shape[0], :, 2:4] = ab
        #: both sides follow the same series (the default mirror image): evaluated once
        self.same_sides = bool(self._freq[0] == self._freq[1]
                               and np.array_equal(self._c0[0], self._c0[1])
                               and np.array_equal(self._coef[0], self._coef[1]))
        self._out = np.zeros((3, 6))
        self._data_cache: tuple[mujoco.MjData, np.ndarray] | None = None
        _apply(np.zeros(model.nu), 0.0, self._freq, self._c0, self._coef, self._out, self._act,
               self.same_sides)

    # ------------------------------------------------------------------
    def _reference(self, side: int, time: np.ndarray):
        state = self.kinematics[side].evaluate(time)
        return (np.stack(state.angles, -1), np.stack(state.rates, -1),
                np.stack(state.accelerations, -1))

    def _fit_feedforward(self, side: int) -> tuple[np.ndarray, np.ndarray]:
        """Fourier fit of the fixed-body inverse-dynamics torque of one side:
        (c0 (3,), ab (H, 3, 2)), H the fewest harmonics within
        :data:`FEEDFORWARD_TOLERANCE` of the samples (at most
        :data:`FEEDFORWARD_HARMONICS`)."""
        model = self.model
        data = mujoco.MjData(model)
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOVER_KEY)
        if key >= 0:
            mujoco.mj_resetDataKeyframe(model, data, key)
        n = FEEDFORWARD_SAMPLES
        time = np.arange(n) / (n * self._freq[side])
        q, qd, qdd = self._reference(side, time)
        cols = slice(3 * side, 3 * side + 3)
        tau = np.zeros((n, 3))
        data.qvel[:] = 0.0
        for i in range(n):
            data.qpos[self.qpos_adr[cols]] = q[i]
            data.qvel[self.dof_adr[cols]] = qd[i]
            data.qacc[:] = 0.0
            data.qacc[self.dof_adr[cols]] = qdd[i]
            mujoco.mj_inverse(model, data)
            tau[i] = data.qfrc_inverse[self.dof_adr[cols]]
        spec = np.fft.rfft(tau, axis=0) / n
        c0 = spec[0].real
        h = FEEDFORWARD_HARMONICS
        ab = np.zeros((h, 3, 2))
        ab[:, :, 0] = 2.0 * spec[1 : h + 1].real
        ab[:, :, 1] = -2.0 * spec[1 : h + 1].imag
        return c0, ab[:feedforward_harmonics(tau, c0, ab)]

    # ------------------------------------------------------------------
    def evaluate(self, t: float) -> np.ndarray:
        """(3, 6) array: reference angle [rad], rate [rad/s] and feedforward
        torque [N m] of the six joints (right phi, theta, alpha, left ...)."""
        out = np.zeros((3, 6))
        _evaluate(float(t), self._freq, self._c0, self._coef, out, self.same_sides)
        if not self.fast:
            self._slow_kinematics(float(t), out)
        return out

    def targets(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, qdot) reference of the six joints at time t [s], shapes (6,)."""
        out = self.evaluate(t)
        return out[0].copy(), out[1].copy()

    def _slow_kinematics(self, t: float, out: np.ndarray) -> None:
        for s in range(2):
            q, qd, _ = self._reference(s, np.array([t]))
            out[0, 3 * s : 3 * s + 3] = q[0]
            out[1, 3 * s : 3 * s + 3] = qd[0]

    def apply(self, data: mujoco.MjData, t: float | None = None) -> None:
        """Write the controls for time ``t`` (default ``data.time``) into ``data.ctrl``."""
        cache = self._data_cache
        if cache is None or cache[0] is not data:
            cache = self._data_cache = (data, data.ctrl)
        ctrl = cache[1]
        t = data.time if t is None else t
        _apply(ctrl, t, self._freq, self._c0, self._coef, self._out, self._act,
               self.same_sides)
        if not self.fast:
            self._slow_kinematics(float(t), self._out)
            ctrl[self._act[0]] = self._out[0]
            ctrl[self._act[1]] = self._out[1]

    def reset(self, data: mujoco.MjData, t: float = 0.0) -> None:
        """Put the wing joints on the reference at time ``t`` (positions and
        rates) and set the controls; for initialising a run, not per step."""
        out = self.evaluate(t)
        data.qpos[self.qpos_adr] = out[0]
        data.qvel[self.dof_adr] = out[1]
        data.time = t
        self.apply(data, t)
