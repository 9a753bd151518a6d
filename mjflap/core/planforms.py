"""Named wing planforms: hawkmoth, bumblebee and housefly.

All three are :class:`mjflap.core.wing.Planform` strip descriptions in the wing frame of
eq 2.1: ``r`` along the feathering axis from the pivot (hinge), x chordwise, positive
toward the leading edge, the feathering axis at x = 0.

hawkmoth
    :func:`mjflap.core.wing.hawkmoth_planform` (SI units, R = 48.3 mm, mean chord 18.3 mm;
    Nakata et al. 2015 Table 1 with Ellington's beta-distributed chord, r1 = 0.44,
    r2 = 0.51, axis at quarter chord).

bumblebee (WABBIT case ``bumblebee_forward``; units of the wing length, R = 1)
    Source: ``data/wabbit/bumblebee_forward/bumblebee_wing_shape.ini``, the outline the
    WABBIT solver used (adaptive-cfd/QSM-insects, GPL-3.0). WABBIT's ``type=fourier``
    wing is a polar curve about the centre (x0w, y0w) of the wing frame:
    ``R(theta) = a0/2 + sum_k ai_k cos(k (theta + pi)) + bi_k sin(k (theta + pi))``
    with ``theta = atan2(y_w - y0w, x_w - x0w)`` in [-pi, pi] (the Fortran
    ``Radius_Fourier`` shifts atan2 by +pi; note the historic halving of a0, checked:
    without it the outline would reach y_w = 1.29). In WABBIT's wing frame **y_w is
    spanwise** (the feathering axis, pivot at the origin) and x_w chordwise, positive
    toward the leading edge: the outline spans y_w = 0.0527 .. 1.0003 (so the tip lands
    on R = 1 to 3e-4) and x_w = -0.341 .. 0.134, with the straight, smooth edge on
    +x_w. The planform is r = y_w, x_le = max x_w, x_te = min x_w of the outline at that
    span (every chordwise line cuts the outline exactly twice). Strip edges come from
    averaging the outline over sub-samples of each strip. Area 0.3033 R^2 (shoelace on
    the outline), mean chord 0.3033 R (= area / 1.0003), AR = R^2/S = 3.30.

housefly (WABBIT cases ``musca_*``; units of the wing length, R = 1)
    Source: ``data/wabbit/musca_phi129.76_phim10.34_dTau0.00/WING_musca_noAlula_bwmask.png``
    (2226 x 1103 RGB black/white mask, identical in both musca folders). WABBIT's own
    ``WING_musca_noAlula.ini`` is not published, so the planform is reconstructed from
    the mask under these assumptions:

    * wing pixels: mean of the RGB channels > 127 (the mask is one connected region;
      the 295 intermediate grey pixels are anti-aliasing on the outline);
    * span axis = image horizontal (the mask lies with its long axis along the image
      rows), root on the left: the narrow end with the notched proximal trailing edge
      where the alula and calypters were cut off; the tip is the rounded right end;
    * leading edge = image top: the nearly straight (costal-vein) edge;
    * hinge = the leftmost wing pixel column, at the middle of its pixel run (pixel
      row 231.0 counting pixel edges), i.e. the proximal end of the leading edge;
    * feathering axis = the line through the hinge parallel to the span axis
      (WABBIT puts the wing-frame origin at the hinge with the span axis through it);
    * span R = 1 is the mask's horizontal extent, 1996 px, from the hinge to the tip.

    Each strip's x_le / x_te is the column average of the outermost wing pixels
    (19 columns have a one-pixel notch at the top edge; counting it as wing adds
    1.5e-5 of the area). Area 0.3198 R^2, mean chord 0.3198 R, AR = R^2/S = 3.13, a
    plausible per-wing value for a fly (two-wing AR = 4R^2/S of about 6-7; an order-of-
    magnitude plausibility check, not a measured Musca value).

    What the companion ``WING_musca_noAlula_bwmask_inertia.ini`` can and cannot check:
    it lists Jx, Jy, Jz = Jx + Jy (thin plate, holds to 1e-7) and Jxy of the real wing
    mass (68.8 ug, R = 6.27 mm implied by the normalised values). Its radii of gyration,
    sqrt(Jx/m) = 0.376 R spanwise and sqrt(Jy/m) = 0.077 R chordwise, are smaller than
    the mask's uniform-density values 0.558 R and 0.164 R, so the mass is not uniform
    over the membrane (it is concentrated in the root and leading-edge veins) or its
    length unit is not the mask span; either way the inertia data cannot fix the hinge
    or the axis. Under uniform density the three moments are reproduced only with the
    origin at the root end (0.01-0.03 R proximal of the leftmost pixel) and a length
    unit of 1.5 mask spans, which at least agrees with a hinge at the root. The sign of
    Jxy (> 0) matches the mask (area product int x y dA = -0.019 R^4 < 0 with this axis)
    only if Jxy is the tensor element -int x y dm; with the opposite convention it needs
    mass ahead of the axis (the leading-edge veins). Not verifiable from the files.

:func:`scaled_planform` draws a named outline to a case's wing length and mean chord
(span and chord stretched, refused beyond 1 % of aspect-ratio disagreement), as the
plain case format does with ``"planform": "<name>"``.

The PNG is decoded by :func:`read_png` (zlib and the five PNG scanline filters, 8-bit
greyscale / RGB / grey+alpha / RGBA, non-interlaced) so that no imaging library is
needed.
"""

from __future__ import annotations

import re
import struct
import zlib
from functools import lru_cache
from importlib import resources

import numpy as np

from mjflap.core.wing import HAWKMOTH_WING_LENGTH, Planform, hawkmoth_planform
from mjflap.errors import InputError

__all__ = [
    "KNOWN_PLANFORMS",
    "NOMINAL_WING_LENGTH",
    "SCALE_TOLERANCE",
    "WABBIT_CASES",
    "bumblebee_outline",
    "bumblebee_planform",
    "housefly_mask",
    "housefly_planform",
    "planform",
    "planform_for_wabbit",
    "read_png",
    "scaled_planform",
]

_BUMBLEBEE_INI = ("bumblebee_forward", "bumblebee_wing_shape.ini")
_MUSCA_PNG = ("musca_phi129.76_phim10.34_dTau0.00", "WING_musca_noAlula_bwmask.png")

#: WABBIT case folder -> planform name.
WABBIT_CASES = {
    "bumblebee_forward": "bumblebee",
    "musca_phi129.76_phim10.34_dTau0.00": "housefly",
    "musca_phi120.00_phim20.00_dTau0.05": "housefly",
}


def _data_file(case: str, name: str):
    """Traversable of a packaged WABBIT file ``mjflap/data/wabbit/<case>/<name>``."""
    path = resources.files("mjflap").joinpath("data", "wabbit", case, name)
    if not path.is_file():
        raise InputError(f"packaged data file mjflap/data/wabbit/{case}/{name} is missing")
    return path


# --------------------------------------------------------------------------
# Bumblebee: WABBIT Fourier outline
# --------------------------------------------------------------------------

def _ini_values(text: str, key: str, source: str) -> np.ndarray:
    """Numbers of ``key=...;`` in a WABBIT ini text (scalars or ``(/ ... /)`` vectors)."""
    match = re.search(rf"^\s*{re.escape(key)}\s*=\s*([^;\n]*)", text, re.MULTILINE)
    if match is None:
        raise InputError(f"{source}: key {key!r} not found")
    body = match.group(1).replace("(/", " ").replace("/)", " ")
    try:
        return np.array(body.split(), float)
    except ValueError as exc:
        raise InputError(f"{source}: key {key!r} is not numeric: {match.group(1)!r}") from exc


@lru_cache(maxsize=4)
def bumblebee_outline(points: int = 8192) -> tuple[np.ndarray, np.ndarray]:
    """The closed WABBIT bumblebee wing outline (Fourier polar curve).

    Parameters
    ----------
    points : int, optional
        Samples of theta in [-pi, pi), as WABBIT / QSM-insects evaluate it.

    Returns
    -------
    x, y : ndarray, shape (points,)
        WABBIT wing frame: x_w chordwise toward the leading edge, y_w spanwise
        [R]; read-only (cached).

    Raises
    ------
    InputError
        If the packaged ini is missing, not ``type=fourier`` or malformed.
    """
    source = "mjflap/data/wabbit/bumblebee_forward/bumblebee_wing_shape.ini"
    text = _data_file(*_BUMBLEBEE_INI).read_text()
    wtype = re.search(r"^\s*type\s*=\s*([A-Za-z]+)", text, re.MULTILINE)
    if wtype is None or wtype.group(1).lower() != "fourier":
        raise InputError(f"{source}: expected type=fourier, got {wtype and wtype.group(1)!r}")
    a0 = float(_ini_values(text, "a0_wings", source)[0])
    ai = _ini_values(text, "ai_wings", source)
    bi = _ini_values(text, "bi_wings", source)
    x0 = float(_ini_values(text, "x0w", source)[0])
    y0 = float(_ini_values(text, "y0w", source)[0])
    if ai.shape != bi.shape:
        raise InputError(f"{source}: ai_wings has {ai.size} values, bi_wings {bi.size}")
    theta = np.linspace(-np.pi, np.pi, points, endpoint=False)
    k = np.arange(1, ai.size + 1)
    phase = np.outer(theta + np.pi, k)
    radius = 0.5 * a0 + np.cos(phase) @ ai + np.sin(phase) @ bi
    if np.any(radius <= 0):
        raise InputError(f"{source}: Fourier radius is not positive everywhere")
    x, y = x0 + radius * np.cos(theta), y0 + radius * np.sin(theta)
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


def _chord_crossings(xc: np.ndarray, yc: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Max and min chordwise crossing of the closed polygon (xc, yc) at spans ``s``."""
    x1, y1 = xc, yc
    x2, y2 = np.roll(xc, -1), np.roll(yc, -1)
    lo, hi = np.minimum(y1, y2), np.maximum(y1, y2)
    sc = s[:, None]
    hit = (sc >= lo) & (sc < hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x1 + (sc - y1) * (x2 - x1) / (y2 - y1)
    count = hit.sum(axis=1)
    if np.any(count != 2):
        raise InputError("bumblebee outline: a chordwise line does not cut the outline "
                         f"exactly twice (counts {sorted(set(count.tolist()))})")
    x_le = np.where(hit, xs, -np.inf).max(axis=1)
    x_te = np.where(hit, xs, np.inf).min(axis=1)
    return x_le, x_te


def bumblebee_planform(strips: int = 100) -> Planform:
    """The bumblebee wing of the WABBIT ``bumblebee_forward`` case.

    r = WABBIT y_w (span from the pivot), x = WABBIT x_w (toward the leading
    edge); the strips run from the outline's root (y_w = 0.0527) to its tip
    (y_w = 1.0003). Each strip's edges average 16 sub-samples of the outline.

    Parameters
    ----------
    strips : int, optional
        Number of equal strips, >= 1.

    Returns
    -------
    Planform
        Units of the wing length, R = 1 (area 0.3033 R^2).

    Raises
    ------
    InputError
        If ``strips < 1`` or the outline is not cut exactly twice by a
        chordwise line.
    """
    if strips < 1:
        raise InputError(f"bumblebee_planform: strips must be >= 1, got {strips!r}")
    xc, yc = bumblebee_outline()
    root, tip = float(yc.min()), float(yc.max())
    edges = np.linspace(root, tip, strips + 1)
    sub = 16  # sub-samples per strip, averaged: strip chord = strip area / dr
    u = (np.arange(sub) + 0.5) / sub
    s = (edges[:-1, None] + np.diff(edges)[:, None] * u[None, :]).ravel()
    x_le, x_te = _chord_crossings(xc, yc, s)
    return Planform(r=0.5 * (edges[1:] + edges[:-1]), dr=np.diff(edges),
                    x_le=x_le.reshape(strips, sub).mean(axis=1),
                    x_te=x_te.reshape(strips, sub).mean(axis=1), name="bumblebee",
                    source="WABBIT bumblebee_wing_shape.ini (adaptive-cfd/QSM-insects, "
                    "GPL-3.0), Fourier outline; units of R")


# --------------------------------------------------------------------------
# Minimal PNG decoder (no imaging library)
# --------------------------------------------------------------------------

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}  # colour type -> samples per pixel


def _unfilter_row(ftype: int, line: np.ndarray, prev: np.ndarray, bpp: int) -> np.ndarray:
    """Undo one PNG scanline filter (types 0-4, RFC 2083 section 6)."""
    if ftype == 0:
        return line
    if ftype == 1:  # Sub: running sum per channel, modulo 256
        return (np.cumsum(line.reshape(-1, bpp), axis=0, dtype=np.int64) % 256
                ).astype(np.uint8).ravel()
    if ftype == 2:  # Up
        return ((line.astype(np.int64) + prev) % 256).astype(np.uint8)
    if ftype not in (3, 4):
        raise InputError(f"PNG: unknown scanline filter type {ftype}")
    cur = bytearray(line.tobytes())
    up = prev.tobytes()
    for j in range(len(cur)):
        a = cur[j - bpp] if j >= bpp else 0
        b = up[j]
        if ftype == 3:  # Average
            cur[j] = (cur[j] + ((a + b) >> 1)) & 0xFF
        else:  # Paeth
            c = up[j - bpp] if j >= bpp else 0
            pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
            pred = a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
            cur[j] = (cur[j] + pred) & 0xFF
    return np.frombuffer(bytes(cur), np.uint8)


def read_png(data: bytes, source: str = "PNG") -> np.ndarray:
    """Decode an 8-bit, non-interlaced greyscale/RGB(A) PNG.

    Parameters
    ----------
    data : bytes
        The PNG file's bytes.
    source : str, optional
        Name used in error messages.

    Returns
    -------
    ndarray of uint8, shape (H, W, C)
        Pixels, C = 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA).

    Raises
    ------
    InputError
        If the file is not such a PNG or is truncated or corrupt.
    """
    if data[:8] != _PNG_SIGNATURE:
        raise InputError(f"{source}: not a PNG file (bad signature)")
    pos, header, idat = 8, None, []
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        ctype, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        if len(body) != length:
            raise InputError(f"{source}: truncated {ctype!r} chunk")
        pos += 12 + length
        if ctype == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif ctype == b"IDAT":
            idat.append(body)
        elif ctype == b"IEND":
            break
    if header is None or not idat:
        raise InputError(f"{source}: missing IHDR or IDAT chunk")
    width, height, depth, colour, compression, filtering, interlace = header
    if depth != 8 or colour not in _PNG_CHANNELS or interlace != 0 or compression != 0 \
            or filtering != 0:
        raise InputError(f"{source}: only 8-bit non-interlaced greyscale/RGB(A) PNGs are "
                         f"supported, got bit depth {depth}, colour type {colour}, "
                         f"interlace {interlace}")
    bpp = _PNG_CHANNELS[colour]
    stride = width * bpp
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as exc:
        raise InputError(f"{source}: corrupt image data ({exc})") from exc
    if len(raw) != height * (stride + 1):
        raise InputError(f"{source}: image data has {len(raw)} bytes, expected "
                         f"{height * (stride + 1)} for {width}x{height}x{bpp}")
    rows = np.frombuffer(raw, np.uint8).reshape(height, stride + 1)
    out = np.empty((height, stride), np.uint8)
    prev = np.zeros(stride, np.uint8)
    for i in range(height):
        prev = out[i] = _unfilter_row(int(rows[i, 0]), rows[i, 1:], prev, bpp)
    return out.reshape(height, width, bpp)


# --------------------------------------------------------------------------
# Housefly: planform from the WABBIT black-and-white mask
# --------------------------------------------------------------------------

@lru_cache(maxsize=1)
def housefly_mask() -> np.ndarray:
    """The housefly wing mask of the WABBIT ``musca`` cases.

    Returns
    -------
    ndarray of bool, shape (1103, 2226)
        Wing pixels (mean RGB > 127); rows are image rows top-down, columns
        left to right; read-only (cached).
    """
    case, name = _MUSCA_PNG
    image = read_png(_data_file(case, name).read_bytes(),
                     source=f"mjflap/data/wabbit/{case}/{name}")
    mask = image[..., :3].mean(axis=2) > 127.0 if image.shape[2] >= 3 else image[..., 0] > 127
    if not mask.any():
        raise InputError(f"{name}: no wing pixels found")
    mask.setflags(write=False)
    return mask


def housefly_planform(strips: int = 100) -> Planform:
    """The housefly (Musca) wing, reconstructed from the WABBIT mask.

    Span = image columns from the hinge (leftmost wing column) to the tip;
    leading edge = image top; feathering axis = the image row through the
    hinge (assumptions: module docstring). Strip edges are area-exact column
    averages.

    Parameters
    ----------
    strips : int, optional
        Number of equal strips, >= 1.

    Returns
    -------
    Planform
        Units of the wing length, R = 1 (area 0.3198 R^2).

    Raises
    ------
    InputError
        If ``strips < 1`` or the mask is not one connected span.
    """
    if strips < 1:
        raise InputError(f"housefly_planform: strips must be >= 1, got {strips!r}")
    mask = housefly_mask()
    cols = np.flatnonzero(mask.any(axis=0))
    c0, c1 = int(cols[0]), int(cols[-1]) + 1  # pixel-edge span extent
    sub = mask[:, c0:c1]
    if not sub.any(axis=0).all():
        raise InputError("housefly mask: the wing is not one connected span (empty column)")
    nrow = mask.shape[0]
    top = sub.argmax(axis=0).astype(float)                       # first wing row (edge)
    bottom = nrow - sub[::-1].argmax(axis=0).astype(float)       # last wing row + 1
    length_px = float(c1 - c0)
    hinge_row = 0.5 * (top[0] + bottom[0])
    le_px, te_px = (hinge_row - top) / length_px, (hinge_row - bottom) / length_px
    # area-exact strip averages: cumulative integrals over the 1-px columns
    u = np.arange(c1 - c0 + 1) / length_px
    cum_le = np.concatenate([[0.0], np.cumsum(le_px)]) / length_px
    cum_te = np.concatenate([[0.0], np.cumsum(te_px)]) / length_px
    edges = np.linspace(0.0, 1.0, strips + 1)
    dr = np.diff(edges)
    x_le = np.diff(np.interp(edges, u, cum_le)) / dr
    x_te = np.diff(np.interp(edges, u, cum_te)) / dr
    return Planform(r=0.5 * (edges[1:] + edges[:-1]), dr=dr, x_le=x_le, x_te=x_te,
                    name="housefly",
                    source="WABBIT WING_musca_noAlula_bwmask.png (adaptive-cfd/QSM-insects, "
                    "GPL-3.0); hinge at the root end of the leading edge, axis along the "
                    "image rows; units of R")


# --------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------

KNOWN_PLANFORMS = {
    "hawkmoth": hawkmoth_planform,
    "bumblebee": bumblebee_planform,
    "housefly": housefly_planform,
}


def planform(name: str, strips: int = 100) -> Planform:
    """A named planform.

    Parameters
    ----------
    name : str
        ``"hawkmoth"`` (SI units [m]), ``"bumblebee"`` or ``"housefly"``
        (units of R = 1); see :data:`KNOWN_PLANFORMS`.
    strips : int, optional
        Number of strips.

    Returns
    -------
    Planform
        The wing in the eq 2.1 wing frame.

    Raises
    ------
    InputError
        If ``name`` is unknown.
    """
    try:
        factory = KNOWN_PLANFORMS[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown planform {name!r}; known: "
                         f"{', '.join(sorted(KNOWN_PLANFORMS))}") from None
    return factory(strips)


#: The wing length each named planform is drawn to [m or units of R]: the
#: length its case normalises by (the WABBIT outlines' R = 1, although the
#: bumblebee outline reaches 1.0003; the hawkmoth's Table 1 R = 48.3 mm). Its
#: nominal mean chord is ``area / NOMINAL_WING_LENGTH``.
NOMINAL_WING_LENGTH = {"hawkmoth": HAWKMOTH_WING_LENGTH, "bumblebee": 1.0, "housefly": 1.0}
#: Largest relative disagreement between a wing's outline and a case's
#: declared wing length / mean chord that is accepted (:func:`scaled_planform`).
SCALE_TOLERANCE = 0.01


def scaled_planform(name: str, wing_length: float, mean_chord: float,
                    strips: int = 100) -> Planform:
    """A named planform drawn to a case's wing length and mean chord.

    The outline is stretched by ``wing_length / R_nominal`` along the span and
    by ``mean_chord / c_nominal`` along the chord (``c_nominal = area /
    R_nominal``, :data:`NOMINAL_WING_LENGTH`); a factor within 1e-12 of 1 is
    not applied, so a case drawn at the outline's own size gets it bit for bit.

    Parameters
    ----------
    name : str
        A key of :data:`KNOWN_PLANFORMS`.
    wing_length : float
        The case's wing length R [m].
    mean_chord : float
        The case's mean chord c_m = S / R [m].
    strips : int, optional
        Number of strips.

    Returns
    -------
    Planform
        The wing at the case's size, eq 2.1 wing frame [m].

    Raises
    ------
    InputError
        If ``name`` is unknown, or the outline's aspect ratio disagrees with
        ``wing_length / mean_chord`` by more than :data:`SCALE_TOLERANCE`
        (the message names both mean chords).
    """
    base = planform(name, strips)
    r_nominal = NOMINAL_WING_LENGTH[name]
    span = wing_length / r_nominal
    c_nominal = base.area / r_nominal
    chord = mean_chord / c_nominal
    if abs(chord / span - 1.0) > SCALE_TOLERANCE:
        raise InputError(
            f"planform {name!r} scaled to wing_length_m = {wing_length:.6g} m has mean chord "
            f"{c_nominal * span:.6g} m, but mean_chord_m = {mean_chord:.6g} m "
            f"({abs(chord / span - 1.0):.2%} apart, more than {SCALE_TOLERANCE:.0%}); give "
            "the wing as a planform table or correct mean_chord_m")
    span = 1.0 if abs(span - 1.0) <= 1e-12 else span
    chord = 1.0 if abs(chord - 1.0) <= 1e-12 else chord
    if span == 1.0 and chord == 1.0:
        return base
    return base.stretched(span, chord)


def planform_for_wabbit(case_name: str, strips: int = 100) -> Planform:
    """The planform of a bundled WABBIT case.

    Parameters
    ----------
    case_name : str
        A WABBIT case folder name, a key of :data:`WABBIT_CASES`.
    strips : int, optional
        Number of strips.

    Returns
    -------
    Planform
        In units of R = 1.

    Raises
    ------
    InputError
        If no planform is known for ``case_name``.
    """
    try:
        name = WABBIT_CASES[case_name]
    except (KeyError, TypeError):
        raise InputError(f"no planform for WABBIT case {case_name!r}; known cases: "
                         f"{', '.join(sorted(WABBIT_CASES))}") from None
    return planform(name, strips)
