"""What a simulation records: the trajectory of a run and the per-step record.

:class:`Trajectory` holds the recorded steps of a :class:`mjflap.sim.Simulation`
(state at the start of each step, the eq 2.1 references of the hinges and the
quasi-steady loads applied during the step, split into the eq 2.3 terms), and
reads and writes itself as ``.npz``. :class:`StepRecord` is what a per-step
observer receives. SI units, radians, MuJoCo's world frame.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from mjflap.errors import InputError

__all__ = ["StepRecord", "Trajectory", "load_trajectory"]


@dataclass(frozen=True, kw_only=True)
class Trajectory:
    """Recorded simulation, N samples.

    One sample per recorded step: the state at the start of the step and the
    loads applied during it. SI units, radians, world frame.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Time t_k at the start of each recorded step [s].
    qpos : ndarray, shape (N, nq)
        Generalised positions at t_k (MuJoCo's qpos).
    qvel : ndarray, shape (N, nv)
        Generalised velocities at t_k.
    force : ndarray, shape (N, 2, 3)
        Aerodynamic force of the right and left wing, world frame [N] (eq 2.3).
    torque : ndarray, shape (N, 2, 3)
        Aerodynamic torque about each wing's pivot, world frame [N m] (eq 2.12).
    power : ndarray, shape (N, 2)
        Aerodynamic power of each wing, eq 2.14 [W].
    force_terms, torque_terms : ndarray, shape (N, 2, 5, 3)
        ``force`` and ``torque`` split into the eq 2.3 terms
        (:data:`mjflap.core.regressors.GROUP_NAMES` order).
    power_terms : ndarray, shape (N, 2, 5)
        ``power`` split into the same terms [W].
    joint_target, joint_target_rate : ndarray, shape (N, 6)
        Reference angle [rad] and rate [rad/s] of the hinges, in
        :data:`mjflap.sim.model.WING_JOINTS` order (eq 2.1 phi, theta, alpha
        of the right, then the left wing).
    joint_qpos_adr : ndarray of int, shape (6,)
        qpos addresses of those hinges.
    timestep : float
        Simulation timestep [s].
    frequency : float
        Wingbeat frequency of the right wing [Hz].
    meta : dict
        Provenance (kinematics and coefficient names, wind, body held, ...).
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
        """Samples within a time window (half-open, so whole wingbeats select whole periods).

        Parameters
        ----------
        start, stop : float
            Window start and end [s]; a sample at t is selected when
            start <= t < stop (to a thousandth of a timestep).

        Returns
        -------
        ndarray of bool, shape (N,)
            The selection mask.
        """
        eps = 1e-3 * self.timestep
        return (self.time >= start - eps) & (self.time < stop - eps)

    def save(self, path: str | Path) -> None:
        """Write the trajectory as a compressed ``.npz``.

        Parameters
        ----------
        path : str or Path
            File to write (read it back with :func:`load_trajectory`).
        """
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        np.savez_compressed(path, **arrays, timestep=self.timestep, frequency=self.frequency,
                            meta=np.array(json.dumps(self.meta)))

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The ``.npz`` file.

        Returns
        -------
        Trajectory
            The stored trajectory.

        Raises
        ------
        InputError
            If the file is missing or lacks a field.
        """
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
    """Read a trajectory written by :meth:`Trajectory.save`.

    Parameters
    ----------
    path : str or Path
        The ``.npz`` file.

    Returns
    -------
    Trajectory
        The stored trajectory.
    """
    return Trajectory.load(path)


@dataclass(frozen=True)
class StepRecord:
    """What a per-step observer receives after each step (copies, safe to keep).

    Parameters
    ----------
    step : int
        Index k of the step.
    time : float
        Time t_k at its start [s].
    qpos, qvel : ndarray, shape (nq,), (nv,)
        State at t_k (NaN when the step was not recorded, ``record_every`` > 1).
    force, torque : ndarray, shape (2, 3)
        Aerodynamic force [N] and torque about each pivot [N m] of the right
        and left wing, applied during the step, world frame.
    power : ndarray, shape (2,)
        Aerodynamic power of each wing, eq 2.14 [W].
    joint_target : ndarray, shape (6,)
        Reference angle of the hinges during the step [rad]
        (:data:`mjflap.sim.model.WING_JOINTS` order).
    data : mujoco.MjData
        The live data after the step (state t_k + dt; do not modify).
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
