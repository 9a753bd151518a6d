"""Property-based tests of the case readers (issue 9, item 4; hypothesis).

* Random valid cases -- random eq 2.1 kinematics and quasi-steady loads
  (:func:`mjflap.cases.synthetic_case`), one or two wings, 1-3 wingbeats,
  20-200 samples per wingbeat -- round-trip through ``save_plain`` /
  ``load_case``: time, loads and total power exactly, the wing rotation to
  1e-12, the angular velocity (cubic-spline rates) against the exact one of
  the kinematics, and a second round trip reproduces the first.
* Random corruptions of such a case's files (NaN/inf/huge values, truncated
  rows or files, wrong units, swapped or missing fields and columns, ragged
  rows, non-numeric text) end in :class:`~mjflap.errors.InputError` naming the
  file -- never another exception type, never a silent result: the reader
  refuses them, or (a record shorter than the declared wingbeat, which cannot
  show a wrong frequency) the fit's :func:`~mjflap.cases.fitting.prepare` does.
* The same for corrupted copies of the packaged WABBIT housefly run.

Examples are derandomised (reproducible in CI) and few (the suite budget).
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjflap.cases import synthetic_case
from mjflap.cases.fitting import prepare
from mjflap.cases.loading import load_case
from mjflap.cases.plain import save_plain
from mjflap.cases.wabbit import DATA_DIR, load_wabbit
from mjflap.core.coefficients import bem
from mjflap.core.kinematics import FourierSeries, WingKinematics
from mjflap.core.planforms import planform
from mjflap.errors import InputError

COEFFS = bem(planform("hawkmoth", strips=20), 1.225)
SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])


@st.composite
def kinematics(draw) -> WingKinematics:
    """Flapping kinematics whose whole motion has period 1/f (the stroke's
    fundamental dominates)."""
    u = st.floats
    stroke = FourierSeries(a0=draw(u(-0.3, 0.3)), a=(draw(u(0.4, 1.2)), draw(u(-0.1, 0.1))),
                           b=(draw(u(-0.3, 0.3)), 0.0), name="phi")
    elevation = FourierSeries(a0=draw(u(-0.2, 0.2)), a=(0.0, draw(u(0.05, 0.2))),
                              b=(draw(u(-0.1, 0.1)), 0.0), name="theta")
    feathering = FourierSeries(a0=draw(u(-0.3, 0.3)), a=(draw(u(-0.3, 0.3)), 0.0),
                               b=(draw(u(0.4, 1.0)), draw(u(-0.1, 0.1))), name="alpha")
    return WingKinematics(frequency=draw(u(5.0, 200.0)), stroke_plane_angle=draw(u(-0.8, 0.8)),
                          positional=stroke, elevation=elevation, feathering=feathering,
                          name="random")


@st.composite
def cases(draw):
    kin = draw(kinematics())
    case = synthetic_case(kin, COEFFS, cycles=draw(st.integers(1, 3)),
                          samples_per_cycle=draw(st.integers(20, 200)),
                          noise=draw(st.sampled_from([0.0, 0.02])), seed=draw(st.integers(0, 9)),
                          name="random")
    if draw(st.booleans()):  # a left wing: the mirror image of the right one
        right = case.wings[0]
        case = replace(case, wings=(right, replace(right, side="left")),
                       power=2 * case.power)
    return kin, case


def _omega_error(loaded, kin) -> float:
    """Interior max |omega - exact| / max |exact| of every wing (spline rates)."""
    exact = kin.evaluate(loaded.time).angular_velocity
    inner = slice(3, -3)
    return max(float(np.abs(w.angular_velocity - exact)[inner].max() / np.abs(exact).max())
               for w in loaded.wings)


@settings(max_examples=60, **SETTINGS)
@given(cases())
def test_valid_cases_round_trip(drawn):
    kin, case = drawn
    with tempfile.TemporaryDirectory() as tmp:
        _, json_path = save_plain(case, Path(tmp) / "case",
                                  stroke_plane_angle=kin.stroke_plane_angle)
        loaded = load_case(json_path)
        np.testing.assert_array_equal(loaded.time, case.time)
        np.testing.assert_array_equal(loaded.power, case.power)
        assert [w.side for w in loaded.wings] == [w.side for w in case.wings]
        for a, b in zip(case.wings, loaded.wings, strict=True):
            np.testing.assert_array_equal(b.force, a.force)
            np.testing.assert_array_equal(b.moment, a.moment)
            np.testing.assert_allclose(b.rotation, a.rotation, atol=1e-12)
            np.testing.assert_array_equal(b.pivot_velocity, 0.0)
        for key in ("density", "wing_length", "mean_chord", "frequency"):
            assert getattr(loaded, key) == getattr(case, key)
        assert loaded.planform.name == case.planform.name
        # cubic-spline rates of the written angles against the exact eq 2.2
        per_cycle = len(case.time) / case.cycles
        assert _omega_error(loaded, kin) < (2e-3 if per_cycle >= 60 else 3e-2)
        # the loaded case is a fixed point of save + load
        _, again_json = save_plain(loaded, Path(tmp) / "again",
                                   stroke_plane_angle=kin.stroke_plane_angle)
        again = load_case(again_json)
        for a, b in zip(loaded.wings, again.wings, strict=True):
            for key in ("rotation", "angular_velocity", "angular_acceleration", "force"):
                ref = getattr(a, key)
                np.testing.assert_allclose(getattr(b, key), ref, rtol=1e-9,
                                           atol=1e-9 * np.abs(ref).max())


# --------------------------------------------------------------------------
# corrupted plain files
# --------------------------------------------------------------------------

_REQUIRED = ("density_kg_m3", "wing_length_m", "mean_chord_m", "frequency_hz",
             "stroke_plane_angle_rad", "sides")


def _corrupt_plain(rng: np.random.Generator, kind: str, header: list[str],
                   rows: list[list[str]], meta: dict) -> str | None:
    """Damage the parsed files in place; returns text to write as the JSON
    file instead of ``meta`` (invalid JSON) or None."""
    n, m = len(rows), len(header)
    r, c = int(rng.integers(n)), int(rng.integers(m))
    column = [float(x[c]) for x in rows]
    if kind == "non-finite":
        rows[r][c] = str(rng.choice(["nan", "inf", "-inf", "NaN"]))
    elif kind == "huge":  # far beyond anything the column holds, in any column
        scale = float(np.abs(column).max()) + 1.0
        rows[r][c] = repr(float(rng.choice([-1, 1]) * scale * 10.0 ** rng.integers(3, 30)))
    elif kind == "text":
        rows[r][c] = str(rng.choice(["abc", "1.2.3", "--", "0x1f", "e5"]))
    elif kind == "ragged":
        if rng.random() < 0.5:
            rows[r].append("0.0")
        else:
            del rows[r][int(rng.integers(m))]
    elif kind == "truncated":  # the file cut inside a row: that row is short, the rest gone
        del rows[r + 1:]
        del rows[r][int(rng.integers(1, m)):]
    elif kind == "time-ms":
        for x in rows:
            x[0] = repr(1000.0 * float(x[0]))
    elif kind == "time-ks":
        for x in rows:
            x[0] = repr(float(x[0]) / 1000.0)
    elif kind == "degrees":
        side = str(rng.choice(meta["sides"]))
        for j, h in enumerate(header):
            if h.startswith(side) and h.endswith("_rad"):
                for x in rows:
                    x[j] = repr(math.degrees(float(x[j])))
    elif kind == "frequency-units":
        meta["frequency_hz"] *= float(rng.choice([2 * math.pi, 1000.0, 2.0, 0.5, 1e-3]))
    elif kind == "swap-fields":
        other = str(rng.choice(["density_kg_m3", "wing_length_m", "mean_chord_m"]))
        meta["frequency_hz"], meta[other] = meta[other], meta["frequency_hz"]
    elif kind == "swap-columns":
        j = int(rng.integers(1, m))
        header[0], header[j] = header[j], header[0]
    elif kind == "missing-field":
        del meta[str(rng.choice(_REQUIRED))]
    elif kind == "missing-column":
        j = int(rng.integers(m - 1))  # not power_W (optional)
        del header[j]
        for x in rows:
            del x[j]
    elif kind == "field-text":
        meta[str(rng.choice(_REQUIRED[:5]))] = str(rng.choice(["fast", "1,2", "", "NaN"]))
    elif kind == "bad-json":
        text = json.dumps(meta)
        return text[: int(rng.integers(1, len(text) - 1))]
    return None


PLAIN_CORRUPTIONS = ("non-finite", "huge", "text", "ragged", "truncated", "time-ms",
                     "time-ks", "degrees", "frequency-units", "swap-fields", "swap-columns",
                     "missing-field", "missing-column", "field-text", "bad-json")


@settings(max_examples=150, **SETTINGS)
@given(cases(), st.sampled_from(PLAIN_CORRUPTIONS), st.integers(0, 2**32 - 1))
def test_corrupted_plain_files_are_refused_naming_the_file(drawn, kind, seed):
    kin, case = drawn
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        csv_path, json_path = save_plain(case, Path(tmp) / "case",
                                         stroke_plane_angle=kin.stroke_plane_angle)
        lines = csv_path.read_text().splitlines()
        header, rows = lines[0].split(","), [x.split(",") for x in lines[1:]]
        meta = json.loads(json_path.read_text())
        text = _corrupt_plain(rng, kind, header, rows, meta)
        csv_path.write_text("\n".join([",".join(header)] + [",".join(x) for x in rows]) + "\n")
        json_path.write_text(json.dumps(meta) if text is None else text)
        with pytest.raises(InputError) as err:
            # a record shorter than one declared wingbeat cannot show a wrong frequency
            # (e.g. frequency_hz swapped with wing_length_m on one wingbeat): the fit refuses
            # what the reader had to accept, naming the files too
            prepare(load_case(json_path), skip_cycles=0)
        assert "case.csv" in str(err.value) or "case.json" in str(err.value), str(err.value)


# --------------------------------------------------------------------------
# corrupted copies of a packaged WABBIT run
# --------------------------------------------------------------------------

RUN = DATA_DIR / "musca_phi129.76_phim10.34_dTau0.00"
RUN_FILES = ("kinematics.t", "forces_rightwing.t", "moments_rightwing.t", "aero_power.t")
#: columns of each file that the case uses (right wing only: the run flaps one wing)
USED = {"kinematics.t": list(range(1, 8)) + [11, 12, 13, 17, 18, 19, 23, 24, 25],
        "forces_rightwing.t": [0, 1, 2, 3], "moments_rightwing.t": [0, 1, 2, 3],
        "aero_power.t": [0, 1]}


def _split(path: Path) -> tuple[list[str], list[list[str]]]:
    lines = path.read_text().splitlines()
    head = [x for x in lines if x.lstrip().startswith("%")]
    return head, [x.split() for x in lines if x.strip() and not x.lstrip().startswith("%")]


def _join(path: Path, head: list[str], rows: list[list[str]]) -> None:
    path.write_text("\n".join(head + [" ".join(x) for x in rows]) + "\n")


def _corrupt_run(rng: np.random.Generator, kind: str, run: Path) -> str:
    """Damage one file of the run copy; returns the name the error must mention."""
    name = str(rng.choice(RUN_FILES))
    path = run / name
    head, rows = _split(path)
    n = len(rows)
    r = int(rng.integers(1, n - 2))
    c = int(rng.choice(USED[name]))
    if kind == "non-finite":
        rows[r][int(rng.integers(len(rows[r])))] = str(rng.choice(["NaN", "Infinity", "-inf"]))
    elif kind == "huge":
        rows[r][c] = repr(float(rng.choice([-1, 1]) * 10.0 ** rng.integers(4, 30)))
    elif kind == "text":
        rows[r][c] = str(rng.choice(["abc", "1.0E", "*****"]))
    elif kind == "ragged":
        del rows[r][-1]
    elif kind == "cut":  # the file ends early (80 % in the example)
        del rows[int(n * rng.uniform(0.5, 0.97)):]
    elif kind == "late-start":
        del rows[: int(n * rng.uniform(0.03, 0.5))]
    elif kind == "missing-row":
        del rows[r]
    elif kind == "swapped-rows":
        rows[r], rows[r + 1] = rows[r + 1], rows[r]
    elif kind == "missing-column":
        for x in rows:
            del x[len(USED[name]) - 1 if name != "kinematics.t" else -1]
    elif kind == "time-ms":
        for f in RUN_FILES:
            h, rr = _split(run / f)
            for x in rr:
                x[0] = repr(1000.0 * float(x[0]))
            _join(run / f, h, rr)
        return "kinematics.t"
    elif kind == "missing-file":
        path.unlink()
        return name
    elif kind == "params":
        p = run / "PARAMS.ini"
        text = p.read_text()
        key = str(rng.choice(["eta0=", "yawpitchroll_0=", "u_mean_set=", "BodyMotion="]))
        start = text.index(key)
        end = text.index("\n", start)
        p.write_text(text[:start] + key + str(rng.choice(["abc", "", "1 2 3 4"]))
                     + ";" + text[end:])
        return "PARAMS.ini"
    _join(path, head, rows)
    return name


RUN_CORRUPTIONS = ("non-finite", "huge", "text", "ragged", "cut", "late-start", "missing-row",
                   "swapped-rows", "missing-column", "time-ms", "missing-file", "params")


@cache
def _run_files() -> tuple[tuple[str, bytes], ...]:
    return tuple((p.name, p.read_bytes()) for p in RUN.iterdir() if p.is_file())


@settings(max_examples=40, **SETTINGS)
@given(kind=st.sampled_from(RUN_CORRUPTIONS), seed=st.integers(0, 2**32 - 1))
def test_corrupted_wabbit_runs_are_refused_naming_the_file(kind, seed):
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        run.mkdir()
        for name, data in _run_files():
            (run / name).write_bytes(data)
        named = _corrupt_run(rng, kind, run)
        with pytest.raises(InputError) as err:
            load_wabbit(run)
        msg = str(err.value)
        assert named in msg or (kind in ("cut", "late-start", "missing-row", "swapped-rows")
                                and ".t" in msg), msg


def test_uncorrupted_copy_loads():
    """The corruption test's base run is itself valid (and is what load_case reads)."""
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        shutil.copytree(RUN, run)
        case = load_case(run)
        assert case.cycles == pytest.approx(2.0, abs=1e-3)
