"""Wing orientation in the forms solvers write, converted to the eq 2.1 angles.

The plain case format (:mod:`mjflap.cases.plain`) takes a wing's orientation
per sample as the eq 2.1 angles, as span and chord unit vectors, as a
quaternion or as a rotation matrix (:data:`ORIENTATION_FORMS`). All but the
angles describe the *physical* wing in the lab frame through the wing frame of
eq 2.1 (x chordwise toward the leading edge, z along the span from the pivot
to the tip, y = z x x); :func:`stored_rotation` turns that into the rotation a
:class:`~mjflap.cases.case.WingRecord` stores (a left wing as its mirror
image, ``S R D`` with ``S`` the lab mirror and ``D = diag(1, -1, 1)``), and
:func:`eq21_from_rotation` inverts eq 2.1, ``T_w-g = R_X(theta_sp) R_Z(phi)
R_Y(theta) P R_z(alpha)``, with a reconstruction check.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjflap.cases.case import eq21_angles
from mjflap.core.kinematics import stroke_plane_rotation, wing_rotation
from mjflap.errors import InputError

__all__ = [
    "ORIENTATION_FORMS",
    "RECONSTRUCTION_TOLERANCE",
    "UNIT_TOLERANCE",
    "WING_NORMAL_FLIP",
    "eq21_from_rotation",
    "orientation_columns",
    "physical_rotation",
    "quaternion_from_rotation",
    "rotation_from_matrix",
    "rotation_from_quaternion",
    "rotation_from_vectors",
    "stored_rotation",
]

#: the orientation forms of a plain-format CSV, in the order they are looked for
ORIENTATION_FORMS = ("angles", "vectors", "quaternion", "matrix")
#: largest element error of ``wing_rotation(angles)`` against the rotation it
#: was extracted from (eq 2.1 inverted), before a row is refused
RECONSTRUCTION_TOLERANCE = 1e-9
#: largest departure from unit length / orthogonality of given vectors,
#: quaternions or matrices (they are then projected onto an exact rotation)
UNIT_TOLERANCE = 1e-5
#: ``D``: a physical left wing's frame (y = z x x) and its mirror image differ
#: by the sign of the wing normal y (a reflection turns z x x into -(z x x))
WING_NORMAL_FLIP = np.diag([1.0, -1.0, 1.0])


def orientation_columns(side: str) -> dict[str, tuple[str, ...]]:
    """The CSV columns of each orientation form for one wing.

    Parameters
    ----------
    side : str
        ``"right"`` or ``"left"``.

    Returns
    -------
    dict of str to tuple of str
        Form name (:data:`ORIENTATION_FORMS`) -> its column names:
        ``<side>_{phi,theta,alpha}_rad``; ``<side>_span_{x,y,z}`` then
        ``<side>_chord_{x,y,z}``; ``<side>_q{w,x,y,z}``; ``<side>_R11`` ..
        ``<side>_R33`` (row i: lab X, Y, Z; column j: wing x, y, z).
    """
    return {
        "angles": tuple(f"{side}_{a}_rad" for a in ("phi", "theta", "alpha")),
        "vectors": tuple(f"{side}_{v}_{x}" for v in ("span", "chord") for x in "xyz"),
        "quaternion": tuple(f"{side}_q{x}" for x in "wxyz"),
        "matrix": tuple(f"{side}_R{i}{j}" for i in "123" for j in "123"),
    }


def _refuse(origin: str, what: str, bad: np.ndarray, value: np.ndarray,
            rows: Sequence[str] | None) -> None:
    """Raise for the first True of ``bad``, naming the row and the value."""
    i = int(np.flatnonzero(bad)[0])
    at = rows[i] if rows is not None else f"sample {i}"
    raise InputError(f"{origin}: {at}: {what} (got {float(value[i]):.9g}; tolerance "
                     f"{UNIT_TOLERANCE:g}); {int(np.count_nonzero(bad))} row(s) in all")


def rotation_from_vectors(span: np.ndarray, chord: np.ndarray, *, origin: str = "vectors",
                          rows: Sequence[str] | None = None) -> np.ndarray:
    """The wing frame from span and chord unit vectors.

    Parameters
    ----------
    span : ndarray, shape (N, 3)
        Unit vector from the pivot to the tip, lab frame (wing z).
    chord : ndarray, shape (N, 3)
        Unit vector from the leading edge to the trailing edge, lab frame
        (wing -x), perpendicular to ``span``.
    origin : str, optional
        File and column names, for error messages.
    rows : list of str or None, optional
        How each sample is named in messages (e.g. ``"row 17 (t = 0.01 s)"``).

    Returns
    -------
    ndarray, shape (N, 3, 3)
        Columns x = -chord, y = z x x, z = span in the lab frame: a proper
        rotation wing -> lab, ``chord`` first made exactly perpendicular to
        ``span`` (Gram-Schmidt).

    Raises
    ------
    InputError
        If a vector's length departs from 1, or span . chord from 0, by more
        than :data:`UNIT_TOLERANCE`, naming the row.
    """
    span, chord = np.asarray(span, float), np.asarray(chord, float)
    for name, v in (("span", span), ("chord", chord)):
        norm = np.linalg.norm(v, axis=1)
        bad = np.abs(norm - 1.0) > UNIT_TOLERANCE
        if bad.any():
            _refuse(origin, f"the {name} vector is not of unit length", bad, norm, rows)
    dot = np.einsum("ni,ni->n", span, chord)
    bad = np.abs(dot) > UNIT_TOLERANCE
    if bad.any():
        _refuse(origin, "span and chord vectors are not perpendicular (span . chord)", bad,
                dot, rows)
    z = span / np.linalg.norm(span, axis=1)[:, None]
    x = -(chord - np.einsum("ni,ni->n", chord, z)[:, None] * z)
    x /= np.linalg.norm(x, axis=1)[:, None]
    return np.stack([x, np.cross(z, x), z], axis=-1)


def rotation_from_quaternion(q: np.ndarray, *, origin: str = "quaternion",
                             rows: Sequence[str] | None = None) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    q : ndarray, shape (N, 4)
        ``(w, x, y, z)``, scalar first, Hamilton convention, the rotation
        that takes wing-frame vectors to the lab frame (``v_lab = q v q*``);
        ``q`` and ``-q`` are the same rotation.
    origin : str, optional
        File and column names, for error messages.
    rows : list of str or None, optional
        How each sample is named in messages.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        Wing -> lab, of the normalised quaternion.

    Raises
    ------
    InputError
        If ``|q|`` departs from 1 by more than :data:`UNIT_TOLERANCE`.
    """
    q = np.asarray(q, float)
    norm = np.linalg.norm(q, axis=1)
    bad = np.abs(norm - 1.0) > UNIT_TOLERANCE
    if bad.any():
        _refuse(origin, "the quaternion is not of unit length", bad, norm, rows)
    w, x, y, z = (q / norm[:, None]).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def rotation_from_matrix(m: np.ndarray, *, origin: str = "matrix",
                         rows: Sequence[str] | None = None) -> np.ndarray:
    """Proper rotations from given (nearly orthonormal) matrices.

    Parameters
    ----------
    m : ndarray, shape (N, 3, 3)
        Wing -> lab: column j is wing axis j (x, y, z) in the lab frame.
    origin : str, optional
        File and column names, for error messages.
    rows : list of str or None, optional
        How each sample is named in messages.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        The nearest rotation (polar factor ``U V^T`` of the SVD).

    Raises
    ------
    InputError
        If ``m^T m`` departs from the identity by more than
        :data:`UNIT_TOLERANCE` or ``det m < 0``.
    """
    m = np.asarray(m, float)
    gram = np.abs(np.einsum("nki,nkj->nij", m, m) - np.eye(3)).max(axis=(1, 2))
    bad = gram > UNIT_TOLERANCE
    if bad.any():
        _refuse(origin, "the matrix is not orthonormal (max |R^T R - I|)", bad, gram, rows)
    det = np.linalg.det(m)
    bad = det < 0
    if bad.any():
        _refuse(origin, "the matrix is a reflection (det < 0), not a rotation", bad, det,
                rows)
    u, _, vt = np.linalg.svd(m)
    return u @ vt


def quaternion_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternions of rotation matrices (inverse of
    :func:`rotation_from_quaternion`).

    Parameters
    ----------
    rotation : ndarray, shape (N, 3, 3)
        Proper rotations.

    Returns
    -------
    ndarray, shape (N, 4)
        ``(w, x, y, z)`` with ``w >= 0`` (Shepperd's method: the largest of
        the four squared components is taken first, for accuracy).
    """
    m = np.asarray(rotation, float)
    tr = np.einsum("nii->n", m)
    diag = np.einsum("nii->ni", m)
    squares = np.stack([1 + tr, 1 + 2 * diag[:, 0] - tr, 1 + 2 * diag[:, 1] - tr,
                        1 + 2 * diag[:, 2] - tr], 1) / 4
    pick = np.argmax(squares, axis=1)
    q = np.empty((len(m), 4))
    skew = np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0],
                     m[:, 1, 0] - m[:, 0, 1]], 1)
    sym = np.stack([m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0],
                    m[:, 1, 2] + m[:, 2, 1]], 1)
    for k in range(4):
        sel = pick == k
        if not sel.any():
            continue
        big = np.sqrt(squares[sel, k])
        s, y = skew[sel], sym[sel]
        if k == 0:
            q[sel] = np.stack([big, s[:, 0] / (4 * big), s[:, 1] / (4 * big),
                               s[:, 2] / (4 * big)], 1)
        elif k == 1:
            q[sel] = np.stack([s[:, 0] / (4 * big), big, y[:, 0] / (4 * big),
                               y[:, 1] / (4 * big)], 1)
        elif k == 2:
            q[sel] = np.stack([s[:, 1] / (4 * big), y[:, 0] / (4 * big), big,
                               y[:, 2] / (4 * big)], 1)
        else:
            q[sel] = np.stack([s[:, 2] / (4 * big), y[:, 1] / (4 * big),
                               y[:, 2] / (4 * big), big], 1)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def stored_rotation(physical: np.ndarray, mirror: np.ndarray, side: str) -> np.ndarray:
    """The rotation a :class:`~mjflap.cases.case.WingRecord` stores.

    Parameters
    ----------
    physical : ndarray, shape (N, 3, 3)
        The physical wing's frame in the lab (x toward the leading edge,
        z to the tip, y = z x x), wing -> lab.
    mirror : ndarray, shape (3, 3)
        The case's lab-frame reflection ``S`` (``Case.mirror``).
    side : str
        ``"right"`` (returned as is) or ``"left"`` (its mirror image
        ``S R D``, :data:`WING_NORMAL_FLIP`).

    Returns
    -------
    ndarray, shape (N, 3, 3)
        A proper rotation; for a left wing that of its mirror image in the
        mirrored lab frame, which the right-wing code evaluates.
    """
    if side == "right":
        return physical
    return mirror @ physical @ WING_NORMAL_FLIP


def physical_rotation(stored: np.ndarray, mirror: np.ndarray, side: str) -> np.ndarray:
    """Inverse of :func:`stored_rotation`.

    Parameters
    ----------
    stored : ndarray, shape (N, 3, 3)
        ``WingRecord.rotation``.
    mirror : ndarray, shape (3, 3)
        ``Case.mirror``.
    side : str
        ``"right"`` or ``"left"``.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        The physical wing's frame in the lab, wing -> lab.
    """
    return stored_rotation(stored, mirror, side)  # S and D are involutions


def eq21_from_rotation(rotation: np.ndarray, stroke_plane_angle: float, *,
                       origin: str = "orientation", rows: Sequence[str] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The eq 2.1 angles of sampled wing rotations, checked by reconstruction.

    Parameters
    ----------
    rotation : ndarray, shape (N, 3, 3)
        ``T_w-g`` of eq 2.1 (wing -> lab; a left wing's mirror image).
    stroke_plane_angle : float
        theta_sp [rad]: the angles are those of ``R_X(theta_sp)^T rotation``.
    origin : str, optional
        File and column names, for error messages.
    rows : list of str or None, optional
        How each sample is named in messages.

    Returns
    -------
    phi, theta, alpha : ndarray, shape (N,)
        Stroke, deviation, feathering [rad] (:func:`~mjflap.cases.case.eq21_angles`:
        phi and alpha unwrapped along the samples, theta in [-pi/2, pi/2]).

    Raises
    ------
    InputError
        If ``R_X(theta_sp) wing_rotation(phi, theta, alpha)`` misses a row's
        rotation by more than :data:`RECONSTRUCTION_TOLERANCE` (the span
        within ~1e-7 rad of the stroke-plane normal, where eq 2.1's angles
        are singular), naming the row.
    """
    local = stroke_plane_rotation(float(stroke_plane_angle)).T @ np.asarray(rotation, float)
    phi, theta, alpha = eq21_angles(local)
    error = np.abs(wing_rotation(phi, theta, alpha) - local).max(axis=(1, 2))
    bad = ~(error <= RECONSTRUCTION_TOLERANCE)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        at = rows[i] if rows is not None else f"sample {i}"
        raise InputError(
            f"{origin}: {at}: the orientation is not reproduced by eq 2.1 angles to "
            f"{RECONSTRUCTION_TOLERANCE:g} (max element error {error[i]:.3g}, theta = "
            f"{theta[i]:.12g} rad): the span lies along the stroke-plane normal, where "
            "phi and alpha are undefined; tilt stroke_plane_angle_rad")
    return phi, theta, alpha
