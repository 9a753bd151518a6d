"""MuJoCo simulation: quasi-steady wing loads injected at every step.

Each step of :class:`Simulation` is ``mj_step1`` (kinematics and velocities of
the current state) -> actuation + aerodynamics (one compiled kernel,
:func:`mjflap.sim.kernel.step_kernel`) -> ``mj_step2`` (actuation, dynamics,
integration), so the loads of step k are computed from the state at t_k, as
MuJoCo documents for forces that depend on the current state. What the
kernel computes, from which MuJoCo quantities, and how the lagged
accelerations of the added-mass terms are formed, is in
:mod:`mjflap.sim.injection` (eq 2.1-2.14 of Nakata, Liu & Bomphrey 2015).

The simulation owns its state: :meth:`Simulation.set_state` sets qpos, qvel,
act, time and optionally the previous step's joint accelerations, and primes
the lagged accelerations so that the loads are consistent with them;
:meth:`Simulation.reset` is the hover keyframe through it. Observers are
added and removed with :meth:`Simulation.add_observer` /
:meth:`Simulation.remove_observer` and take effect at the next step.

RK4 is refused: ``mj_step2`` integrates it as Euler with one force evaluation,
which would silently change the integrator. Divergence (MuJoCo warnings such
as mjWARN_BADQACC, non-finite state or loads) raises :class:`SimulationError`
carrying the trajectory up to the last good step.

Speed: the actuation is evaluated once when both sides follow the same series
(the default mirror image), with the feedforward truncated to the harmonics it
needs (:data:`mjflap.sim.actuation.FEEDFORWARD_TOLERANCE`). Per step
(hawkmoth, free body, 12 strips; ``scripts/bench_step.py --components``):
actuation ~0.2 us, strips ~0.55 us (one atan2 per strip and wing, ~11 ns each,
shared by the force and torque sums), the rest ~0.3 us.

:meth:`Simulation.run` (and ``mjflap fly``) takes the compiled chunked path
:meth:`Simulation.advance` when it can (:meth:`Simulation.fast_path` says why
not): the stepping loop itself runs in numba
(:func:`mjflap.sim.kernel.run_steps`), calling ``mj_step1``/``mj_step2`` of the
libmujoco the bindings loaded (:mod:`mjflap.sim.libmujoco`) on
``model._address``/``data._address``, chunks of steps between
observer/progress points, bit-identical to :meth:`Simulation.step` (the same
kernel and operations; tested). Observers need ``on_chunk(sim, start, stop)``
for it (per-step ``on_step`` observers keep the Python path). Caveats: a
MuJoCo *error* (mju_error, not a warning) inside the compiled loop cannot be
turned into a Python exception; installed ``mjcb_*`` callbacks and
non-Fourier kinematics select the per-step path.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mjflap.core.coefficients import CoefficientSet
from mjflap.core.kinematics import WingKinematics
from mjflap.errors import InputError, SimulationError
from mjflap.sim.actuation import Actuation
from mjflap.sim.injection import AeroInjector
from mjflap.sim.kernel import (
    F_WIND,
    N_OUT,
    O_FORCE,
    O_POWER,
    O_TORQUE,
    ST_STATE,
    ST_WARNING,
    W_ACT,
    run_steps,
    step_kernel,
)
from mjflap.sim.libmujoco import CALLBACKS, step_functions
from mjflap.sim.model import (
    HOVER_KEY,
    ROOT_JOINT,
    THORAX,
    air_properties,
    check_model,
)
from mjflap.sim.trajectory import WINDOW_ROWS, StepRecord, Trajectory, trajectory_from_rows

__all__ = ["Simulation", "held_model", "load_simulation"]


def _vector(value: Any, size: int, what: str) -> np.ndarray:
    """``value`` as a finite float64 vector of ``size`` entries, or an InputError."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise InputError(f"Simulation.set_state: {what} must be {size} finite numbers, got "
                         f"{value!r}")
    return arr


class Simulation:
    """An mjflap insect in MuJoCo with prescribed wing kinematics and
    quasi-steady aerodynamics injected at every step.

    Parameters
    ----------
    model : mujoco.MjModel
        Insect model (checked: missing joints, sites, actuators are listed).
    kinematics : WingKinematics
        Eq 2.1 kinematics of the right wing.
    coeffs : CoefficientSet
        BEM or CIQSM coefficients for the model's wing planform (rescaled to
        the model's air density if that differs).
    kinematics_left : WingKinematics, optional
        Of the left wing (default: mirror image of the right).
    wind : sequence of 3 float
        Uniform air velocity, world frame [m/s].
    fixed_body : bool, optional
        The model holds the body still (no free joint); None infers it from
        the model, True with a free-joint model is an error (build the held
        model with ``build_spec(morph, free=False)`` or :func:`load_simulation`).
    observers : sequence
        Objects with ``on_step(sim, record: StepRecord)``, called after every
        step (nothing is built for them when there are none); more can be
        added later with :meth:`add_observer`.
    record_every : int
        Keep every n-th step in the trajectory.

    Attributes
    ----------
    keep_trajectory : bool
        True (default): every recorded row since the last :meth:`reset` /
        :meth:`set_state` stays in memory (:meth:`trajectory`). False: a
        bounded window of :data:`~mjflap.sim.trajectory.WINDOW_ROWS` rows
        that observers drain per chunk (``on_chunk`` / :meth:`recorded`);
        before rows are overwritten each observer's ``release_rows(sim)`` is
        called (if it has one), so memory does not grow with the flight.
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
        observers = tuple(observers)
        for ob in observers:
            self._check_observer(ob)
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
                                     wind=wind, record_every=record_every)
        self._observers = observers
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
        self._keep = True
        self.reset()

    # ------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulation time of the current state [s] (``data.time``)."""
        return float(self.data.time)

    @property
    def steps_per_wingbeat(self) -> float:
        """Timesteps per wingbeat of the right wing (period / timestep)."""
        return self.kinematics.period / self.model.opt.timestep

    @property
    def wind(self) -> np.ndarray:
        """Uniform air velocity, world frame [m/s] (a copy; settable: from the next step on)."""
        return self.injector.wind.copy()

    @wind.setter
    def wind(self, wind: Sequence[float]) -> None:
        w = np.asarray(wind, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)) or (self.injector.still and w.any()):
            raise InputError(f"Simulation.wind: need 3 finite numbers [m/s], got {wind!r}")
        self.injector.wind[:] = self.injector.kernel_args.fp[F_WIND:F_WIND + 3] = w

    def set_kinematics(self, kinematics: WingKinematics | Actuation,
                       kinematics_left: WingKinematics | None = None) -> None:
        """Fly other wing kinematics from the next step on (phase f t of sim time goes on).

        Parameters
        ----------
        kinematics : WingKinematics or Actuation
            Right wing's (eq 2.1) or an :class:`Actuation` of :attr:`model` (built: ~33 ms).
        kinematics_left : WingKinematics, optional
            Left wing's (default the right's mirror image).
        """
        i, act = self.injector, (kinematics if isinstance(kinematics, Actuation) else
                                 Actuation(self.model, kinematics, kinematics_left))
        self.injector = AeroInjector(self.model, self.data, self.coeffs, wind=i.wind.copy(),
                                     actuation=act, record_every=i.record_every, still=i.still)
        self.injector.kernel_args.ws[:] = i.kernel_args.ws  # the lag state carries over
        self.actuation, self.kinematics = act, act.kinematics[0]
        self._bind()

    @property
    def record_every(self) -> int:
        """Every n-th step is kept in the trajectory (set at construction)."""
        return self.injector.record_every

    @property
    def keep_trajectory(self) -> bool:
        """Whether every recorded row is kept (else a bounded, streamed window)."""
        return self._keep

    @keep_trajectory.setter
    def keep_trajectory(self, keep: bool) -> None:
        self._keep = bool(keep)
        if not self._keep and self._rec.shape[0] > WINDOW_ROWS:
            self._rebase()
            self._rec = self._rec[:WINDOW_ROWS].copy()
            self._bind()

    # ---- observers ------------------------------------------------------
    @staticmethod
    def _check_observer(observer: Any) -> None:
        if not callable(getattr(observer, "on_step", None)):
            raise InputError(f"Simulation: observer {observer!r} has no on_step(sim, record)")

    @property
    def observers(self) -> tuple:
        """The observers, in call order (a tuple; change it with
        :meth:`add_observer` / :meth:`remove_observer`)."""
        return self._observers

    def add_observer(self, observer: Any) -> None:
        """Call ``observer`` after every following step.

        Per-step observers get ``on_step(sim, record)``; on the compiled chunked
        path (:meth:`advance`) ``on_chunk(sim, start, stop)`` instead, if they
        define it (``chunk_boundary(sim)`` and ``chunk_ok(sim)`` are optional).

        Parameters
        ----------
        observer : object
            Has ``on_step(sim, record: StepRecord)``; may be added once.

        Raises
        ------
        InputError
            If it has no ``on_step`` or is already observing.
        """
        self._check_observer(observer)
        if any(ob is observer for ob in self._observers):
            raise InputError(f"Simulation.add_observer: {observer!r} is already observing")
        self._observers = (*self._observers, observer)
        self._bind()

    def remove_observer(self, observer: Any) -> None:
        """Stop calling ``observer``.

        Parameters
        ----------
        observer : object
            An observer added before (compared by identity).

        Raises
        ------
        InputError
            If it is not observing.
        """
        kept = tuple(ob for ob in self._observers if ob is not observer)
        if len(kept) == len(self._observers):
            raise InputError(f"Simulation.remove_observer: {observer!r} is not observing")
        self._observers = kept
        self._bind()

    # ---- state ------------------------------------------------------------
    def reset(self) -> None:
        """Back to the start: the hover keyframe (if any), wings on the reference at t = 0.

        The body at rest in the keyframe pose, then :meth:`set_state` (controls
        at t = 0, warnings cleared, accelerations made consistent with the loads,
        trajectory emptied).
        """
        m, d = self.model, self.data
        if self._key >= 0:
            mujoco.mj_resetDataKeyframe(m, d, self._key)
        else:
            mujoco.mj_resetData(m, d)
        self.actuation.reset(d, 0.0)
        self.set_state()

    def set_state(self, *, qpos: Any = None, qvel: Any = None, act: Any = None,
                  time: float | None = None, qacc: Any = None) -> None:
        """Set the state and prime the lagged accelerations; the trajectory restarts here.

        Writes the given parts of the state (None keeps the value in
        :attr:`data`, e.g. after ``mujoco.mj_setState``), sets the controls for
        ``time``, clears MuJoCo's warnings and the wings' rows of
        ``xfrc_applied`` (other bodies' applied forces are kept), and primes the
        loads: ``mj_forward``, then twice :meth:`AeroInjector.prime` ->
        :meth:`AeroInjector.compute` -> ``mj_forward`` (so that the accelerations
        of the added-mass terms, lagged by one step, are consistent with the
        loads they produce), then the previous step's accelerations: ``qacc``
        if given, else those of the last ``mj_forward``
        (:meth:`AeroInjector.prime`). The step counter and the trajectory
        restart at this state.

        Parameters
        ----------
        qpos : array_like, shape (nq,), optional
            Generalised positions (MuJoCo's qpos: free joint position [m] and
            quaternion, hinge angles [rad]).
        qvel : array_like, shape (nv,), optional
            Generalised velocities [m/s, rad/s].
        act : array_like, shape (na,), optional
            Actuator activations.
        time : float, optional
            Simulation time [s] (the kinematics' phase).
        qacc : array_like, shape (nv,), optional
            Joint accelerations of the previous step [m/s^2, rad/s^2]: the next
            step's lagged added-mass terms use
            ``(qvel - (qvel - dt qacc)) / dt``. To continue a run bit for bit,
            pass a qacc for which ``qvel - dt qacc`` equals the starting qvel
            of the previous step exactly (as a flight-log replay does).

        Raises
        ------
        InputError
            For a part of the wrong size or with non-finite entries.
        """
        m, d = self.model, self.data
        parts = [(_vector(v, n, name), name) for v, n, name in
                 ((qpos, m.nq, "qpos"), (qvel, m.nv, "qvel"), (act, m.na, "act"))
                 if v is not None]
        lag = None if qacc is None else _vector(qacc, m.nv, "qacc")
        if time is not None and not math.isfinite(time):
            raise InputError(f"Simulation.set_state: time must be finite [s], got {time!r}")
        for arr, name in parts:
            getattr(d, name)[:] = arr
        if time is not None:
            d.time = float(time)
        t = float(d.time)
        inj = self.injector
        self.actuation.apply(d, t)
        d.warning.number[:] = 0
        d.xfrc_applied[inj.wing_ids] = 0.0
        mujoco.mj_forward(m, d)
        for _ in range(2):
            inj.prime()
            inj.compute(t)
            mujoco.mj_forward(m, d)
        if lag is not None:
            d.qacc[:] = lag
        inj.prime()
        self.step_count = 0
        self._base = 0  # first step of the recording buffer (a record_every multiple)
        self._rec = np.zeros((1024 if self._keep else WINDOW_ROWS, self._ncol))
        self._bind()

    # ---- stepping ---------------------------------------------------------
    def _bind(self) -> None:
        """Bind what :meth:`step` touches into one tuple (attribute look-ups cost
        more than the aerodynamics); called whenever one of them changes."""
        m, d = self.model, self.data
        args = self.injector.kernel_args
        act = self.actuation
        self._cap = self._base + self._rec.shape[0] * self.record_every
        self._hot = (mujoco.mj_step1, mujoco.mj_step2, step_kernel, m, d, args.buf, args.warn,
                     args.ip, args.fp, args.ws, None if act.fast else act.apply,
                     args.ws[W_ACT:W_ACT + 3, 0:6], self.layout["act"] if m.na else None,
                     self._observers, self.record_every)

    def _grow(self, rows: int) -> None:
        if not self._keep:
            return  # a fixed window (_rebase)
        if rows > self._rec.shape[0]:
            size = max(rows, 2 * self._rec.shape[0])
            try:
                new = np.zeros((size, self._ncol))
            except MemoryError:
                raise InputError(f"Simulation: keeping {size} recorded steps needs "
                                 f"{size * self._ncol * 8 / 2**30:.3g} GiB; record fewer "
                                 "(record_every) or stream them (keep_trajectory = False)"
                                 ) from None
            new[: self._rec.shape[0]] = self._rec
            self._rec = new
            self._bind()

    def _rebase(self) -> None:
        """Start the window at the current step (keep_trajectory False): the
        observers release the rows they were given, the row of the window's
        new first step is carried over."""
        e = self.record_every
        base = self.step_count // e * e
        if base == self._base:
            return
        for ob in self._observers:
            release = getattr(ob, "release_rows", None)
            if release is not None:
                release(self)
        r = (base - self._base) // e
        if r < self._rec.shape[0]:
            self._rec[0] = self._rec[r]
        self._base = base
        self._bind()

    def reserve(self, steps: int) -> None:
        """Make room in the trajectory buffer for ``steps`` more steps.

        :meth:`advance` does this itself; call it before timing per-step
        :meth:`step` calls so that no reallocation falls inside.

        Parameters
        ----------
        steps : int
            Steps beyond :attr:`step_count` (with ``keep_trajectory`` False
            the window is fixed: nothing to reserve).
        """
        self._grow((self.step_count + int(steps) - self._base) // self.record_every + 1)

    def step(self) -> None:
        """Advance one timestep: ``mj_step1``, controls + loads (the kernel), ``mj_step2``.

        Observers get ``on_step`` after it. Raises :class:`SimulationError` on
        divergence (MuJoCo warning, non-finite state or loads).
        """
        (step1, step2, kernel, m, d, buf, warn, ip, fp, ws, slow_act, ref, act_cols,
         observers, every) = self._hot
        k = self.step_count
        if k >= self._cap:
            self._grow((k - self._base) // every + 1) if self._keep else self._rebase()
        rec = self._rec
        kb = k - self._base  # the kernel's step index within the buffer (same k % every)
        t = d.time  # advanced by MuJoCo (time += timestep)
        step1(m, d)
        if slow_act is not None:
            slow_act(d, t, out=ref)
        status = kernel(t, kb, buf, warn, ip, fp, ws, rec)
        if status:
            self._fail(status)
        step2(m, d)
        if act_cols is not None and k % every == 0:
            rec[kb // every, act_cols] = d.act  # act after the step
        self.step_count = k + 1
        if observers:
            self._notify(k, t)

    def _notify(self, k: int, t: float) -> None:
        out = self.injector.out
        rec = StepRecord(step=k, time=float(t),
                         qpos=self._row_state(k, "qpos"), qvel=self._row_state(k, "qvel"),
                         force=out[:, O_FORCE:O_FORCE + 3].copy(),
                         torque=out[:, O_TORQUE:O_TORQUE + 3].copy(),
                         power=out[:, O_POWER].copy(),
                         joint_target=self.injector.reference_targets[0].copy(),
                         data=self.data)
        for ob in self._observers:
            ob.on_step(self, rec)

    def _row_state(self, k: int, what: str) -> np.ndarray:
        m = self.model
        if k % self.record_every == 0:
            row = self._rec[(k - self._base) // self.record_every]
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
        kept = "" if self._keep else f" (the recording window from step {self._base})"
        t = k * self.model.opt.timestep
        raise SimulationError(f"simulation diverged in step {k} (sim time {t:.6g} s): {why}; "
                              f"the trajectory up to the last good step{kept} is in err.partial",
                              partial=self.trajectory())

    def check(self) -> None:
        """Raise :class:`SimulationError` if the current state is bad.

        Used after the last step of a run; otherwise the next step's kernel checks it.
        """
        d = self.data
        w = d.warning.number
        if np.any(w > 0):
            self._fail(ST_WARNING + int(np.argmax(w > 0)))
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            self._fail(ST_STATE)

    def run(self, wingbeats: float, *,
            progress: Callable[[float], None] | None = None) -> Trajectory:
        """Advance whole or fractional wingbeats from the current state.

        Parameters
        ----------
        wingbeats : float
            Wingbeats of the right wing (rounded to whole steps).
        progress : callable, optional
            Gets the fraction done, about every 1 %.

        Returns
        -------
        Trajectory
            The trajectory since the last :meth:`reset` / :meth:`set_state`.
        """
        if not (math.isfinite(wingbeats) and wingbeats > 0):
            raise InputError(f"Simulation.run: wingbeats must be > 0, got {wingbeats!r}")
        n = int(round(wingbeats * self.steps_per_wingbeat))
        self.advance(n, progress=progress)
        self.check()
        return self.trajectory()

    def fast_path(self) -> str:
        """Why :meth:`advance` (and :meth:`run`) would step in Python, one step at a time.

        Returns
        -------
        str
            The reason, or "" when they take the compiled chunked path.
        """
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
        for ob in self._observers:
            if not callable(getattr(ob, "on_chunk", None)):
                return f"observer {ob!r} has no on_chunk(sim, start, stop)"
            ok = getattr(ob, "chunk_ok", None)
            if ok is not None and not ok(self):
                return f"observer {ob!r} needs per-step calls with this simulation"
        return ""

    def advance(self, steps: int, *, progress: Callable[[float], None] | None = None) -> None:
        """Advance a number of steps, in compiled chunks when :meth:`fast_path` allows.

        On the chunked path the whole loop (``mj_step1``, controls + loads,
        ``mj_step2``, recording, divergence checks) runs in one numba function
        calling MuJoCo's C API, chunks of steps at a time, bit-identical to
        stepping with :meth:`step`. With ``keep_trajectory`` False a chunk
        also ends where the recording window is full. Between chunks, observers get
        ``on_chunk(sim, start, stop)`` (steps start..stop-1 are recorded,
        :meth:`recorded`); a chunk ends where ``progress`` is due (about every
        1 %) or an observer's ``chunk_boundary(sim)`` (steps until it wants the
        next call) says. Otherwise :meth:`step` is called ``steps`` times
        (observers get ``on_step``).

        Parameters
        ----------
        steps : int
            Steps to advance (nothing for <= 0).
        progress : callable, optional
            Gets the fraction done, about every 1 %.
        """
        n = int(steps)
        if n <= 0:
            return
        self.reserve(n)
        pchunk = max(1, n // 100) if progress else n
        if self.fast_path():
            step = self.step
            done = 0
            while done < n:
                for _ in range(min(pchunk, n - done)):
                    step()
                done += min(pchunk, n - done)
                if progress:
                    progress(done / n)
            return
        fns = step_functions()
        mptr, dptr = self.model._address, self.data._address
        buf, warn, ip, fp, ws = self.injector.kernel_args
        hints = [h for h in (getattr(ob, "chunk_boundary", None) for ob in self._observers) if h]
        chunk_obs = [ob.on_chunk for ob in self._observers]
        done, due = 0, pchunk
        while done < n:
            todo = min(n, due) - done
            for h in hints:
                todo = min(todo, max(1, int(h(self))))
            k0 = self.step_count
            if not self._keep and k0 + todo > self._cap:  # the window is full: start anew
                self._rebase()
                todo = min(todo, self._cap - k0)
            did, _, status = run_steps(fns, mptr, dptr, float(self.data.time), k0 - self._base,
                                       todo, buf, warn, ip, fp, ws, self._rec)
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

    # ---- results ------------------------------------------------------------
    def recorded(self, start: int, stop: int) -> np.ndarray:
        """Raw recorded rows of a range of steps.

        Parameters
        ----------
        start, stop : int
            Steps start..stop-1; only the kept ones (every ``record_every``-th)
            have rows.

        Returns
        -------
        ndarray, shape (rows, columns)
            A view of the recording buffer, columns :attr:`layout`.

        Raises
        ------
        InputError
            For steps no longer kept (``keep_trajectory`` False: before the window).
        """
        e = self.record_every
        b = self._base // e
        if -(-start // e) < b:
            raise InputError(f"Simulation.recorded: step {start} is no longer kept (the "
                             f"streamed recording window starts at step {self._base})")
        return self._rec[-(-start // e) - b:-(-stop // e) - b]

    def trajectory(self) -> Trajectory:
        """The recorded steps so far.

        Returns
        -------
        Trajectory
            Copies of the rows recorded since the last :meth:`reset` /
            :meth:`set_state` (with ``keep_trajectory`` False: those of the
            current window, from step ``meta["first_step"]``).
        """
        e = self.record_every
        rec = self._rec[:-(-self.step_count // e) - self._base // e]
        return trajectory_from_rows(
            rec, self.model.nq, self.model.nv, self.actuation.qpos_adr,
            timestep=float(self.model.opt.timestep), frequency=float(self.kinematics.frequency),
            meta={"kinematics": self.kinematics.name, "coefficients": self.coeffs.name,
                  "wind_m_s": self.injector.wind.tolist(), "fixed_body": self.fixed_body,
                  "record_every": e} | ({"first_step": self._base} if self._base else {}))

    def body_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Thorax position and linear velocity.

        Returns
        -------
        position, velocity : ndarray, shape (3,)
            World frame [m], [m/s] (zero velocity with the body held).
        """
        m, d = self.model, self.data
        if self.fixed_body:
            return d.xpos[self._thorax].copy(), np.zeros(3)
        j = m.joint(ROOT_JOINT).id
        qa, va = m.jnt_qposadr[j], m.jnt_dofadr[j]
        return d.qpos[qa:qa + 3].copy(), d.qvel[va:va + 3].copy()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc) -> None:
        self._observers = ()
        self._bind()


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
    """The insect model with its body held still (welded to the world at the thorax pose).

    Parameters
    ----------
    model_path : str or Path, optional
        An mjflap model file; default the hawkmoth built from its morphology.

    Returns
    -------
    mujoco.MjModel
        The model without its free root joint (keyframes trimmed to match).

    Raises
    ------
    InputError
        If the file is missing or MuJoCo cannot load it.
    """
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
    """A :class:`Simulation` from names: the front door of the MuJoCo layer.

    Parameters
    ----------
    model_path : str or Path, optional
        Model file (default the packaged hawkmoth).
    kinematics : str or WingKinematics
        A kinematics preset name (:func:`mjflap.core.kinematics.preset`) or kinematics.
    aero : str or CoefficientSet
        ``bem``, a built-in CIQSM set name or a coefficient JSON file (rescaled
        onto the hawkmoth planform and the model's air density), or a set.
    wind : sequence of 3 float
        Uniform air velocity, world frame [m/s].
    fixed_body : bool
        Hold the body still (:func:`held_model`).
    observers : sequence
        Per-step observers (see :class:`Simulation`).
    record_every : int
        Keep every n-th step in the trajectory.

    Returns
    -------
    Simulation
        Reset to the hover keyframe at t = 0.
    """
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
