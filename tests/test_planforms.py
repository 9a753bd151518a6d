"""Named planforms against independent truths (outline polygons, pixel counts,
beta-distribution moments, a hand-made PNG)."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from mjflap.core.planforms import (
    WABBIT_CASES,
    bumblebee_outline,
    bumblebee_planform,
    housefly_mask,
    housefly_planform,
    planform,
    planform_for_wabbit,
    read_png,
)
from mjflap.core.wing import HAWKMOTH_MEAN_CHORD, HAWKMOTH_R1, HAWKMOTH_R2, HAWKMOTH_WING_LENGTH
from mjflap.errors import InputError


def _shoelace(x: np.ndarray, y: np.ndarray) -> float:
    return 0.5 * abs(float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))


def _radius_moment(p, k: int) -> float:
    """Non-dimensional radius of the k-th moment of area, r_k = (int c r^k dr / S R^k)^(1/k)."""
    return (p.integral(k, 1) / (p.area * p.length**k)) ** (1.0 / k)


# ---- PNG decoder -----------------------------------------------------------

def _paeth(a: int, b: int, c: int) -> int:
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    return a if pa <= pb and pa <= pc else (b if pb <= pc else c)


def _filter_row(ftype: int, row: bytes, prev: bytes, bpp: int) -> bytes:
    """Forward PNG filter, written from the spec (independent of the decoder)."""
    out = bytearray(len(row))
    for j, v in enumerate(row):
        a = row[j - bpp] if j >= bpp else 0
        b = prev[j]
        c = prev[j - bpp] if j >= bpp else 0
        pred = (0, a, b, (a + b) // 2, _paeth(a, b, c))[ftype]
        out[j] = (v - pred) % 256
    return bytes(out)


def _chunk(kind: bytes, body: bytes) -> bytes:
    return (struct.pack(">I", len(body)) + kind + body
            + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))


def _make_png(pixels: np.ndarray, colour: int, filters: list[int]) -> bytes:
    h, w = pixels.shape[:2]
    bpp = 1 if pixels.ndim == 2 else pixels.shape[2]
    flat = pixels.reshape(h, w * bpp).astype(np.uint8)
    raw, prev = bytearray(), bytes(w * bpp)
    for i in range(h):
        row = flat[i].tobytes()
        f = filters[i % len(filters)]
        raw += bytes([f]) + _filter_row(f, row, prev, bpp)
        prev = row
    ihdr = struct.pack(">IIBBBBB", w, h, 8, colour, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr)
            + _chunk(b"IDAT", zlib.compress(bytes(raw))) + _chunk(b"IEND", b""))


@pytest.mark.parametrize("colour,channels", [(2, 3), (0, 1), (6, 4)])
def test_png_decoder_all_filters(colour, channels):
    rng = np.random.default_rng(colour)
    shape = (10, 7, channels) if channels > 1 else (10, 7)
    pixels = rng.integers(0, 256, size=shape, dtype=np.uint8)
    png = _make_png(pixels, colour, filters=[0, 1, 2, 3, 4])
    decoded = read_png(png)
    assert decoded.shape == (10, 7, channels)
    np.testing.assert_array_equal(decoded, pixels.reshape(10, 7, channels))


def test_png_decoder_known_pixels():
    """A 2x3 RGB image with hand-set pixels: white top-left, red bottom-right."""
    pixels = np.zeros((2, 3, 3), np.uint8)
    pixels[0, 0] = 255
    pixels[1, 2] = (255, 0, 0)
    decoded = read_png(_make_png(pixels, 2, filters=[4, 1]))
    assert decoded[0, 0].tolist() == [255, 255, 255]
    assert decoded[1, 2].tolist() == [255, 0, 0]
    assert decoded.sum() == 4 * 255


def test_png_decoder_rejects_unsupported():
    with pytest.raises(InputError, match="not a PNG"):
        read_png(b"GIF89a....")
    png = bytearray(_make_png(np.zeros((2, 2), np.uint8), 0, [0]))
    png[24] = 16  # bit depth byte of IHDR -> 16-bit
    with pytest.raises(InputError, match="8-bit"):
        read_png(bytes(png))


# ---- hawkmoth --------------------------------------------------------------

def test_hawkmoth_table1_and_beta_moments():
    p = planform("hawkmoth", strips=2000)
    assert p.length == pytest.approx(HAWKMOTH_WING_LENGTH, rel=1e-12)
    assert p.length == pytest.approx(48.3e-3, rel=1e-12)
    assert p.mean_chord == pytest.approx(18.3e-3, rel=1e-12)
    assert HAWKMOTH_MEAN_CHORD == 18.3e-3
    # the beta model recovers its own moment radii by quadrature
    assert _radius_moment(p, 1) == pytest.approx(HAWKMOTH_R1, abs=2e-4)
    assert _radius_moment(p, 2) == pytest.approx(HAWKMOTH_R2, abs=2e-4)
    coarse = planform("hawkmoth")
    assert _radius_moment(coarse, 1) == pytest.approx(0.44, abs=1e-3)
    assert _radius_moment(coarse, 2) == pytest.approx(0.51, abs=1e-3)


# ---- bumblebee -------------------------------------------------------------

def test_bumblebee_area_matches_outline_polygon():
    x, y = bumblebee_outline(20000)
    polygon_area = _shoelace(x, y)
    p = bumblebee_planform(100)
    assert p.area == pytest.approx(polygon_area, rel=2e-4)
    assert p.mean_chord == pytest.approx(polygon_area / float(y.max()), rel=2e-4)
    assert p.area == pytest.approx(0.3033, abs=2e-4)


def test_bumblebee_geometry_in_wabbit_frame():
    p = bumblebee_planform(100)
    assert p.length == pytest.approx(1.0, abs=1e-3)  # tip at y_w = 1.0003
    x, y = bumblebee_outline()
    assert p.r[0] - 0.5 * p.dr[0] == pytest.approx(float(y.min()))
    # pivot at the frame origin: axis x = 0 runs inside the wing, nearer the leading edge
    assert np.all(p.x_le > 0) and np.all(p.x_te < 0)
    assert np.mean(p.x_le) < -np.mean(p.x_te)
    assert float(x.max()) == pytest.approx(p.x_le.max(), abs=5e-3)
    assert float(x.min()) == pytest.approx(p.x_te.min(), abs=5e-3)
    assert 3.0 < p.length**2 / p.area < 3.6


# ---- housefly --------------------------------------------------------------

def test_housefly_span_area_aspect_ratio():
    p = housefly_planform(100)
    mask = housefly_mask()
    cols = np.flatnonzero(mask.any(axis=0))
    span_px = cols[-1] + 1 - cols[0]
    assert p.length == pytest.approx(1.0, abs=1e-12)
    assert p.r[0] - 0.5 * p.dr[0] == pytest.approx(0.0, abs=1e-12)  # hinge at the root
    assert p.area > 0
    # independent truth: pixel count / span^2 (the planform only counts 19 notch px extra)
    assert p.area == pytest.approx(mask.sum() / span_px**2, rel=1e-4)
    # Musca: two-wing AR 4R^2/S about 6-7 (Ellington 1984 dipterans) -> 2.5-3.5 per wing
    assert 2.5 < p.length**2 / p.area < 3.5
    # leading edge (image top) ahead of the axis through the hinge, most area behind it
    assert np.mean(p.x_le) > 0 > np.mean(p.x_mid)


def test_housefly_strips_converge():
    fine, coarse = housefly_planform(400), housefly_planform(20)
    assert coarse.area == pytest.approx(fine.area, rel=1e-9)  # area-exact strip averaging


# ---- registry --------------------------------------------------------------

def test_wabbit_cases_and_unknown_names():
    assert planform_for_wabbit("bumblebee_forward").name == "bumblebee"
    for case in ("musca_phi129.76_phim10.34_dTau0.00", "musca_phi120.00_phim20.00_dTau0.05"):
        assert planform_for_wabbit(case).name == "housefly"
    assert set(WABBIT_CASES) == {"bumblebee_forward", "musca_phi129.76_phim10.34_dTau0.00",
                                 "musca_phi120.00_phim20.00_dTau0.05"}
    with pytest.raises(InputError, match="bumblebee.*hawkmoth.*housefly"):
        planform("dragonfly")
    with pytest.raises(InputError, match="bumblebee_forward"):
        planform_for_wabbit("drosophila_hover")
