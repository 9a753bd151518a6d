"""Slow, obvious per-strip blade-element model written from eq 2.4 directly.

Pure numpy and Python loops, deliberately independent of mjflap.core.regressors and
of the lumped coefficients of mjflap.core.coefficients.bem: only the planform strips
and the BEMParameters curves (eq 2.5) are shared. Used by tests/test_aero.py to
check the compiled regressor kernel.

Wing frame (eq 2.1): x chordwise toward the leading edge, y normal, z span from
the pivot. A chordwise strip at radius r on the feathering axis moves, relative
to the air, with u = V + omega x (0, 0, r) = V + r (omega_y, -omega_x, 0).
Per strip (width dr, chord c, mid-chord x_mid):

* translational lift, magnitude 1/2 rho C_L(AoA) c |u|^2 dr, perpendicular to u
  in the chord-normal plane, its normal component pointing like the normal force
  (opposite to the normal velocity u_y); AoA = atan2(|u_y|, |u_x|);
* translational drag 1/2 rho C_D(AoA) c |u|^2 dr along -u;
* rotational circulation rho C_RL c^2 dalpha |u| dr along +y (eq 2.4c; +y is
  the Kramer direction for a pitch-up with the +x edge leading);
* added mass (flat-plate 2-D added mass m_a = rho pi c^2 / 4 per unit span),
  normal force -m_a (a_y - dalpha u_x) - m_a x_mid ddalpha, where a_y is the
  normal component of the inertial acceleration of the axis point (0, 0, r)
  (A + domega x p + omega x (omega x p)) and -dalpha u_x removes the rotation of
  the frame (body-frame derivative of the normal velocity, Kirchhoff); the
  x_mid ddalpha term carries the acceleration from the axis to mid-chord
  (eq 2.4d's pi/16 c^3 for an axis at quarter chord);
* rotational drag on spanwise blades: the element at chordwise x moves normal
  with dalpha x and feels -1/2 rho C_RD (dalpha x)|dalpha x| dx dr along y.

The translational torque about the pivot is sum over strips of (0, 0, r) x dF.
"""

from __future__ import annotations

import math

import numpy as np


def _gauss_x_abs_x(a: float, b: float) -> float:
    """int_a^b x |x| dx by 2-point Gauss-Legendre on each side of x = 0 (exact)."""
    nodes, weights = np.polynomial.legendre.leggauss(2)
    total = 0.0
    for lo, hi in ((a, min(b, 0.0)), (max(a, 0.0), b)):
        if hi <= lo:
            continue
        x = 0.5 * (hi - lo) * nodes + 0.5 * (hi + lo)
        total += 0.5 * (hi - lo) * float(np.sum(weights * x * np.abs(x)))
    return total


def strip_bem(planform, density, params, omega, domega, dalpha, ddalpha,
              pivot_velocity=None, pivot_acceleration=None):
    """Force and translational torque (N, 3) in the wing frame [N, N m].

    omega, domega: (N, 3) wing-frame angular velocity/acceleration; dalpha,
    ddalpha: (N,) feathering rate/acceleration; pivot_velocity (relative to the
    air) and pivot_acceleration: (N, 3) wing frame or None (at rest).
    """
    omega = np.asarray(omega, float)
    n = omega.shape[0]
    vel = np.zeros((n, 3)) if pivot_velocity is None else np.asarray(pivot_velocity, float)
    acc = np.zeros((n, 3)) if pivot_acceleration is None else np.asarray(pivot_acceleration,
                                                                          float)
    rho = density
    c_rd = params.rotational_drag
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    ey = np.array([0.0, 1.0, 0.0])
    for k in range(n):
        w, wd = omega[k], np.asarray(domega[k], float)
        da, dda = float(dalpha[k]), float(ddalpha[k])
        for i in range(planform.r.size):
            r, dr = float(planform.r[i]), float(planform.dr[i])
            le, te = float(planform.x_le[i]), float(planform.x_te[i])
            c, xm = le - te, 0.5 * (le + te)
            p = np.array([0.0, 0.0, r])
            u = vel[k] + np.cross(w, p)
            u[2] = 0.0  # chordwise blades see only the chord-normal plane velocity
            speed = math.hypot(u[0], u[1])
            df = np.zeros(3)
            if speed > 0:
                aoa = math.atan2(abs(u[1]), abs(u[0]))
                q = 0.5 * rho * c * dr * speed**2
                uhat = u / speed
                e_lift = np.array([-uhat[1], uhat[0], 0.0])
                if e_lift[1] * (-u[1]) < 0:
                    e_lift = -e_lift
                df += q * float(params.lift(aoa)) * e_lift
                df += q * float(params.drag(aoa)) * (-uhat)
                df += rho * params.c_rl * c**2 * da * speed * dr * ey
            a = acc[k] + np.cross(wd, p) + np.cross(w, np.cross(w, p))
            m_a = rho * math.pi / 4 * c**2 * dr
            df += (-m_a * (a[1] - da * u[0]) - m_a * xm * dda) * ey
            df += -0.5 * rho * c_rd * da * abs(da) * _gauss_x_abs_x(te, le) * dr * ey
            force[k] += df
            torque[k] += np.cross(p, df)
    return force, torque


def strip_rotational_torque(planform, density, params, omega, domega, dalpha, ddalpha):
    """Span-axis (wing z) torque per eq 2.3 term, pivot at rest in still air:
    dict term -> (N,) [N m], T_z = int x dF_y over the chord (the normal force
    acting at chordwise x; (x, 0, r) x (0, dF_y, 0) has z component x dF_y).

    * tc, td: the strip's translational lift/drag normal component at the
      Dickson centre of pressure x_cp = x_le - c (cop_offset + cop_slope AoA/pi);
    * rc, am: at mid-chord (the strip force of :func:`strip_bem`; the added
      mass's x_mid ddalpha part at mid-chord too, giving -m_a x_mid^2 ddalpha);
    * rd: -1/2 rho C_RD dalpha|dalpha| int x (x|x|) dx dr (each chordwise element
      at its own x).
    """
    omega = np.asarray(omega, float)
    n = omega.shape[0]
    rho = density
    out = {k: np.zeros(n) for k in ("tc", "td", "rc", "am", "rd")}
    for k in range(n):
        w, wd = omega[k], np.asarray(domega[k], float)
        da, dda = float(dalpha[k]), float(ddalpha[k])
        for i in range(planform.r.size):
            r, dr = float(planform.r[i]), float(planform.dr[i])
            le, te = float(planform.x_le[i]), float(planform.x_te[i])
            c, xm = le - te, 0.5 * (le + te)
            p = np.array([0.0, 0.0, r])
            u = np.cross(w, p)
            u[2] = 0.0
            speed = math.hypot(u[0], u[1])
            if speed > 0:
                aoa = math.atan2(abs(u[1]), abs(u[0]))
                q = 0.5 * rho * c * dr * speed**2
                uhat = u / speed
                e_lift = np.array([-uhat[1], uhat[0], 0.0])
                if e_lift[1] * (-u[1]) < 0:
                    e_lift = -e_lift
                x_cp = le - c * (params.cop_offset + params.cop_slope * aoa / math.pi)
                out["tc"][k] += x_cp * q * float(params.lift(aoa)) * e_lift[1]
                out["td"][k] += x_cp * q * float(params.drag(aoa)) * (-uhat[1])
                out["rc"][k] += xm * rho * params.c_rl * c**2 * da * speed * dr
            a = np.cross(wd, p) + np.cross(w, np.cross(w, p))
            m_a = rho * math.pi / 4 * c**2 * dr
            out["am"][k] += xm * (-m_a * (a[1] - da * u[0]) - m_a * xm * dda)
            nodes, weights = np.polynomial.legendre.leggauss(2)
            moment = 0.0  # int x * x|x| dx, exact by 2-point Gauss on each side of 0
            for lo, hi in ((te, min(le, 0.0)), (max(te, 0.0), le)):
                if hi > lo:
                    x = 0.5 * (hi - lo) * nodes + 0.5 * (hi + lo)
                    moment += 0.5 * (hi - lo) * float(np.sum(weights * x * x * np.abs(x)))
            out["rd"][k] += -0.5 * rho * params.rotational_drag * da * abs(da) * moment * dr
    return out
