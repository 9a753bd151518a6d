"""Flight logs: a simulated flight written to an MCAP file as it runs.

    with FlightLog("flight.mcap", sim) as log:      # sim: mjflap.sim.Simulation
        sim.observers.append(log)                  # or Simulation(..., observers=[log])
        sim.run(20)

What the file holds (``mjflap replay FILE`` reads it back, :mod:`mjflap.logs.replay`):

* numeric channels, one message per logged step, ``ros2msg`` schemas
  (``mjflap_msgs/msg/...``) and ``cdr`` messages of float64 fields only, so every
  value is stored bit-exactly and the fields plot directly in Foxglove:

  ``/mjflap/state``       time, qpos, qvel, act, ctrl (full MuJoCo state)
  ``/mjflap/wings``       per wing joint: angle and servo target angle
  ``/mjflap/aero/right``  force, torque, power and their five eq 2.3 terms (tc td rc am rd)
  ``/mjflap/aero/left``   the same for the left wing
  ``/mjflap/power``       aerodynamic power: total, per wing
  ``/mjflap/body``        thorax position and quaternion

* Foxglove channels (JSON messages with the Foxglove JSON schemas), decimated
  to ``scene_rate`` frames per second: ``/tf`` (``foxglove.FrameTransforms``:
  world -> thorax -> wing_right / wing_left), ``/scene/forces``
  (``foxglove.SceneUpdate``: one arrow per wing along its aerodynamic force,
  ``force_scale`` m/N long) and ``/scene/model`` (the body ellipsoid and the wing
  meshes as primitives in the moving frames, repeated once per chunk);
* metadata ``mjflap`` (versions, integrator, timestep, wind, fixed-body flag,
  channel layout) and ``initial_state`` (time, qpos, qvel, act, ctrl, full
  integration state, qacc and the lag state ``qvel_lag`` of the first step's
  accelerations, as Python float reprs: exact);
* attachments ``model.xml`` (the compiled model, ``mj_saveLastXML`` or the
  text given), ``coefficients.json`` (:meth:`CoefficientSet.to_dict`),
  ``kinematics.json`` (preset names and every Fourier coefficient / spline
  sample, :func:`kinematics_to_dict`) and ``simulation.json`` (the settings a
  rebuild needs).

Why ``cdr`` and not JSON for the per-step channels: Python's float repr costs
~0.2-0.7 us per number, and a step carries ~200 numbers, ten times the
~20 us of a simulated step; CDR of fixed float64 fields is a memory copy, so a
whole block of steps is encoded by one compiled, GIL-free function
(:func:`_encode_chunk`: message records with unaligned 8-byte stores, the
Foxglove JSON from fixed-width templates, poses by ``mj_kinematics`` called
from compiled code, the message indexes) into a preallocated buffer that is
written with one unbuffered ``write``. Chunk CRC32s are on by default, so
replay detects corrupted data (``crc=False`` writes MCAP's 0 = "not computed"
and saves ~120 us per wingbeat of background-thread time); compression is off
by default (``compression="zstd"`` halves the file but costs ~1.3 ms per
wingbeat, more than the simulation itself).
The files are checked with the ``mcap`` library's readers and with the
TypeScript ``@mcap/core`` reader (tests/js).

With :meth:`mjflap.sim.Simulation.run` the log is fed by ``on_chunk``: the
compiled stepping loop fills the simulation's record buffer, the log hands a
view of a whole chunk's rows to the writer (its ``chunk_boundary`` ends the
simulation's chunk exactly where a log chunk is full; partial chunks are
copied) and :func:`_encode_chunk` encodes them (same bytes as the per-step
observer route, tested).

Crash safety: the per-step data is buffered for ``chunk_steps`` steps (about one
wingbeat), then written as one chunk and flushed to the operating system. With
``background=False`` that happens before the next chunk is simulated, so a
killed process loses at most the chunk being simulated; with the default
background writer the main thread hands chunk i to the worker only once chunk
i-1 is on disk, so at most the chunk being written and the one being
simulated are lost. Leaving the ``with`` block by an exception still writes
the summary and footer.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import struct
import time as _time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import llvmlite.ir as ir
import mujoco
import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from numba import types
from numba.extending import intrinsic

from mjflap._version import __version__
from mjflap.core.kinematics import FourierSeries, PeriodicSpline, WingKinematics
from mjflap.errors import InputError
from mjflap.jit import njit
from mjflap.sim.libmujoco import call_void_pp, mujoco_function_address
from mjflap.sim.model import (
    FEEDFORWARD_ACTUATORS,
    POSITION_ACTUATORS,
    ROOT_JOINT,
    THORAX,
    VELOCITY_ACTUATORS,
    WING_BODIES,
    WING_JOINTS,
)

try:  # zstandard comes with mcap (its dependency); fall back to no compression
    import zstandard
except ImportError:  # pragma: no cover
    zstandard = None

__all__ = [
    "AERO_FIELDS", "AERO_TERMS", "ChannelSpec", "FlightLog", "FlightMetadata", "McapWriter",
    "PROFILE", "kinematics_from_dict", "kinematics_to_dict", "numeric_channels",
]

#: MCAP header profile of mjflap logs ("" would mean no profile; this names ours)
PROFILE = "mjflap"
LIBRARY = f"mjflap {__version__} (numpy chunk writer on mcap.records)"
FORMAT_VERSION = 1
MAGIC = b"\x89MCAP0\r\n"
CDR_HEADER = b"\x00\x01\x00\x00"  # CDR little-endian encapsulation, options 0
SCHEMA_PACKAGE = "mjflap_msgs/msg/"
AERO_TERMS = ("tc", "td", "rc", "am", "rd")  # eq 2.3, same order as aero.GROUP_NAMES
SIDES = ("right", "left")
#: Foxglove /tf and /scene/forces frames per simulated second (default)
DEFAULT_SCENE_RATE = 500.0
#: /mjflap/body: the thorax pose, (w x y z) quaternion
BODY_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz")


def _aero_fields() -> tuple[str, ...]:
    xyz = ("x", "y", "z")
    names = [f"force_{a}" for a in xyz] + [f"torque_{a}" for a in xyz] + ["power"]
    for kind in ("force", "torque"):
        names += [f"{kind}_{t}_{a}" for t in AERO_TERMS for a in xyz]
    names += [f"power_{t}" for t in AERO_TERMS]
    return tuple(names)


#: The 42 per-wing aerodynamic fields, in buffer order: force (3) [N], torque
#: about the pivot (3) [N m], power [W], then the five terms of force, torque, power.
AERO_FIELDS = _aero_fields()


# --------------------------------------------------------------------------
# Channel layouts
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelSpec:
    """A numeric channel: float64 fields, each a scalar (width 1) or a fixed array.

    ``ros2msg`` gives the schema text (``float64 name`` / ``float64[N] name``
    lines); a message is the 4-byte CDR header and the fields in order, 8 bytes each.
    """

    topic: str
    schema_name: str
    fields: tuple[tuple[str, int, bool], ...]  # (name, width, is_array)
    description: str = ""

    @property
    def width(self) -> int:
        return sum(w for _, w, _ in self.fields)

    @property
    def message_size(self) -> int:
        return len(CDR_HEADER) + 8 * self.width

    def ros2msg(self) -> str:
        lines = [f"# {self.schema_name}: {self.description}", "# units: SI (m, rad, s, N, W)"]
        for name, w, arr in self.fields:
            lines.append(f"float64[{w}] {name}" if arr else f"float64 {name}")
        return "\n".join(lines) + "\n"

    def columns(self) -> dict[str, slice]:
        out, i = {}, 0
        for name, w, _ in self.fields:
            out[name] = slice(i, i + w)
            i += w
        return out


def _scalars(names: Sequence[str]) -> tuple[tuple[str, int, bool], ...]:
    return tuple((n, 1, False) for n in names)


def parse_ros2msg(text: str) -> tuple[tuple[str, int, bool], ...]:
    """Fields of a flat float64 ros2msg schema (the ones :class:`ChannelSpec` writes)."""
    fields = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        typ, name = line.split()
        if typ == "float64":
            fields.append((name, 1, False))
        elif typ.startswith("float64[") and typ.endswith("]"):
            fields.append((name, int(typ[8:-1]), True))
        else:
            raise InputError(f"schema field {line!r}: only float64 fields are supported")
    return tuple(fields)


def numeric_channels(model: mujoco.MjModel) -> tuple[ChannelSpec, ...]:
    """The numeric channels for ``model`` (array sizes follow nq, nv, na, nu)."""
    state = [("time", 1, False), ("qpos", model.nq, True), ("qvel", model.nv, True)]
    if model.na:
        state.append(("act", model.na, True))
    if model.nu:
        state.append(("ctrl", model.nu, True))
    wing = []
    for j in WING_JOINTS:
        wing += [j, f"{j}_target"]
    power = ["total", "right", "left"]
    return (
        ChannelSpec("/mjflap/state", SCHEMA_PACKAGE + "SimState", tuple(state),
                    "MuJoCo state at the start of the step (bit-exact); ctrl is what that "
                    "step applied (servo targets, target rates, feedforward torques)"),
        ChannelSpec("/mjflap/wings", SCHEMA_PACKAGE + "WingJoints", _scalars(wing),
                    "wing hinge angles [rad] and servo target angles [rad] (rates and "
                    "feedforward torques: /mjflap/state ctrl)"),
        *(ChannelSpec(f"/mjflap/aero/{s}", SCHEMA_PACKAGE + "WingAero",
                      _scalars(AERO_FIELDS),
                      "aerodynamic force [N] (world frame), torque about the pivot [N m] "
                      "and power [W] of one wing, with the eq 2.3 terms tc td rc am rd")
          for s in SIDES),
        ChannelSpec("/mjflap/power", SCHEMA_PACKAGE + "AeroPower", _scalars(power),
                    "aerodynamic power [W]: total and per wing (per eq 2.3 term: "
                    "/mjflap/aero/<side> power_<term>)"),
        ChannelSpec("/mjflap/body", SCHEMA_PACKAGE + "BodyPose", _scalars(BODY_FIELDS),
                    "thorax position [m] and quaternion (w x y z), world frame"),
    )


# --------------------------------------------------------------------------
# Kinematics and metadata
# --------------------------------------------------------------------------


def _series_to_dict(s) -> dict:
    if isinstance(s, FourierSeries):
        return {"type": "fourier", "name": s.name, "a0": s.a0, "a": list(s.a), "b": list(s.b)}
    if isinstance(s, PeriodicSpline):
        return {"type": "periodic_spline", "name": s.name, "tau": list(s.tau),
                "values": list(s.values)}
    raise InputError(f"kinematics: cannot serialise angle series of type {type(s).__name__}")


def _series_from_dict(d: dict):
    if d.get("type") == "fourier":
        return FourierSeries(a0=float(d["a0"]), a=tuple(d["a"]), b=tuple(d["b"]),
                             name=d.get("name", "angle"))
    if d.get("type") == "periodic_spline":
        return PeriodicSpline(tau=tuple(d["tau"]), values=tuple(d["values"]),
                              name=d.get("name", "angle"))
    raise InputError(f"kinematics: unknown angle series type {d.get('type')!r}")


def kinematics_to_dict(kin: WingKinematics) -> dict:
    """JSON-ready, exact (float reprs) description of one wing's kinematics."""
    return {"name": kin.name, "frequency_hz": kin.frequency,
            "stroke_plane_angle_rad": kin.stroke_plane_angle,
            "positional": _series_to_dict(kin.positional),
            "elevation": _series_to_dict(kin.elevation),
            "feathering": _series_to_dict(kin.feathering)}


def kinematics_from_dict(d: dict) -> WingKinematics:
    """Inverse of :func:`kinematics_to_dict`."""
    try:
        return WingKinematics(frequency=float(d["frequency_hz"]),
                              stroke_plane_angle=float(d["stroke_plane_angle_rad"]),
                              positional=_series_from_dict(d["positional"]),
                              elevation=_series_from_dict(d["elevation"]),
                              feathering=_series_from_dict(d["feathering"]),
                              name=d.get("name", "custom"))
    except KeyError as e:
        raise InputError(f"kinematics: missing field {e.args[0]!r}") from None


def _versions() -> dict[str, str]:
    import mcap

    return {"mjflap": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
            "mcap": getattr(mcap, "__version__", "?"), "python": platform.python_version(),
            "platform": platform.platform(), "machine": platform.machine()}


def _model_xml(model: mujoco.MjModel) -> str:
    """XML of the last compiled model if that is ``model`` (checked by
    recompiling it and comparing sizes and body frames); '' otherwise."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "model.xml")
        try:
            mujoco.mj_saveLastXML(path, model)
            # MuJoCo 4's writer emits <statistic meaninertia=...>, which its own
            # parser then reports as deprecated ("does not affect simulation")
            xml = re.sub(r'\s+meaninertia="[^"]*"', "", Path(path).read_text())
            again = mujoco.MjModel.from_xml_string(xml)
        except Exception:  # noqa: BLE001 - any failure means "not available"
            return ""
    same = (again.nq, again.nv, again.nu, again.nbody, again.ngeom) == (
        model.nq, model.nv, model.nu, model.nbody, model.ngeom) and np.allclose(
        again.body_pos, model.body_pos) and np.allclose(again.body_quat, model.body_quat)
    if same and (again.opt.timestep != model.opt.timestep
                 or again.opt.integrator != model.opt.integrator):
        # a copy of the compiled model with other options (e.g. the periodic
        # trim's timestep T / steps): the XML must say what was simulated
        try:
            spec = mujoco.MjSpec.from_string(xml)
            spec.option.timestep = float(model.opt.timestep)
            spec.option.integrator = int(model.opt.integrator)
            xml = spec.to_xml()
        except Exception:  # noqa: BLE001
            return ""
    return xml if same else ""


def model_binary(model: mujoco.MjModel) -> bytes:
    """The compiled model as MuJoCo's binary MJB (exact; same MuJoCo version)."""
    buf = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


def model_from_binary(data: bytes) -> mujoco.MjModel:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "model.mjb")
        Path(path).write_bytes(data)
        return mujoco.MjModel.from_binary_path(path)


@dataclass(frozen=True, kw_only=True)
class FlightMetadata:
    """What a replay needs to rebuild and re-run a flight.

    model_xml: MJCF text of the model; kinematics: {"right": ..., "left": ...}
    (:func:`kinematics_to_dict`, "left" None when mirrored), plus preset names;
    coefficients: :meth:`CoefficientSet.to_dict` or None; wind (3,) [m/s] world
    frame; initial_state: {"time", "qpos", "qvel", "act", "ctrl", "integration"}
    lists of floats; simulation: further keyword settings of the run.
    """

    model_xml: str
    timestep: float
    model_mjb: bytes = field(default=b"", repr=False)
    integrator: str
    initial_state: dict
    kinematics: dict | None = None
    coefficients: dict | None = None
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fixed_body: bool = False
    simulation: dict = field(default_factory=dict)
    versions: dict = field(default_factory=_versions)

    @staticmethod
    def initial_state_of(model: mujoco.MjModel, data: mujoco.MjData) -> dict:
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        full = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, full, spec)
        return {"time": float(data.time), "qpos": data.qpos.tolist(),
                "qvel": data.qvel.tolist(), "act": data.act.tolist(),
                "ctrl": data.ctrl.tolist(), "integration": full.tolist(),
                "integration_spec": int(spec), "qacc": data.qacc.tolist(),
                # the lagged acceleration of the first step's loads is
                # (qvel - qvel_lag) / dt (mjflap.sim); after AeroInjector.prime()
                # qvel_lag = qvel - dt qacc
                "qvel_lag": (data.qvel - model.opt.timestep * data.qacc).tolist()}

    @classmethod
    def from_model(cls, model: mujoco.MjModel, data: mujoco.MjData, *,
                   model_xml: str | None = None, **kw) -> FlightMetadata:
        xml = model_xml if model_xml is not None else _model_xml(model)
        integ = mujoco.mjtIntegrator(model.opt.integrator).name
        if not xml:
            spec = getattr(model, "_mjflap_spec", None)
            xml = spec.to_xml() if spec is not None else ""
        return cls(model_xml=xml, timestep=float(model.opt.timestep), integrator=integ,
                   model_mjb=model_binary(model),
                   initial_state=cls.initial_state_of(model, data), **kw)

    @classmethod
    def from_simulation(cls, sim: Any) -> FlightMetadata:
        """Read model, data, kinematics, coefficients, wind and flags off a
        :class:`mjflap.sim.Simulation` (attribute names tolerated: see code)."""
        model, data = sim.model, sim.data
        kin = getattr(sim, "kinematics", None)
        act = getattr(sim, "actuation", None)
        if act is not None and getattr(act, "kinematics", None) is not None:
            kin = act.kinematics
        kin_d = None
        if kin is not None:
            if isinstance(kin, WingKinematics):
                right, left = kin, None
            else:
                right, left = kin
            kin_d = {"right": kinematics_to_dict(right),
                     "left": None if left is None or left is right else kinematics_to_dict(left),
                     "presets": [right.name] + ([] if left is None else [left.name])}
        coeffs = getattr(sim, "coeffs", None) or getattr(sim, "coefficients", None)
        wind = getattr(sim, "wind", None)
        wind = (0.0, 0.0, 0.0) if wind is None else tuple(float(x) for x in np.ravel(wind))
        settings = getattr(sim, "settings", None)
        settings = settings() if callable(settings) else (settings or {})
        xml = getattr(sim, "model_xml", None)
        md = cls.from_model(model, data, model_xml=xml, kinematics=kin_d,
                              coefficients=None if coeffs is None else coeffs.to_dict(),
                              wind=wind, fixed_body=bool(getattr(sim, "fixed_body", False)),
                              simulation=dict(settings))
        k = int(getattr(sim, "step_count", 0) or 0)
        md.initial_state["steps_before_log"] = k
        if k > 0 and callable(getattr(sim, "recorded", None)):
            # opened mid-run: the lag state is the previous step's starting qvel
            e = int(getattr(sim, "record_every", 1))
            lay = getattr(sim, "layout", None)
            if lay is not None and (k - 1) % e == 0:
                row = sim.recorded(k - 1, k)
                if len(row):
                    md.initial_state["qvel_lag"] = row[-1, lay["qvel"]].tolist()
        return md

    def metadata_record(self) -> dict[str, str]:
        return {"format": "mjflap-flightlog", "format_version": str(FORMAT_VERSION),
                "timestep": repr(self.timestep), "integrator": self.integrator,
                "wind": json.dumps(list(self.wind)), "fixed_body": json.dumps(self.fixed_body),
                "kinematics_presets": json.dumps((self.kinematics or {}).get("presets", [])),
                "coefficients": (self.coefficients or {}).get("name", ""),
                "simulation": json.dumps(self.simulation),
                **{f"version_{k}": v for k, v in self.versions.items()}}

    def attachments(self) -> list[tuple[str, str, bytes]]:
        out = [("model.xml", "application/xml", self.model_xml.encode())]
        if self.model_mjb:
            out.append(("model.mjb", "application/octet-stream", self.model_mjb))
        if self.coefficients is not None:
            out.append(("coefficients.json", "application/json",
                        json.dumps(self.coefficients, indent=1).encode()))
        if self.kinematics is not None:
            out.append(("kinematics.json", "application/json",
                        json.dumps(self.kinematics, indent=1).encode()))
        sim = {"timestep": self.timestep, "integrator": self.integrator,
               "wind": list(self.wind), "fixed_body": self.fixed_body,
               "initial_state": self.initial_state, "simulation": self.simulation,
               "versions": self.versions}
        out.append(("simulation.json", "application/json", json.dumps(sim, indent=1).encode()))
        return out

    @classmethod
    def from_records(cls, attachments: dict[str, bytes]) -> FlightMetadata:
        """Rebuild from the attachments of a log (inverse of :meth:`attachments`)."""
        if "simulation.json" not in attachments or "model.xml" not in attachments:
            raise InputError("flight log lacks the model.xml / simulation.json attachments")
        sim = json.loads(attachments["simulation.json"])
        kin = json.loads(attachments["kinematics.json"]) if "kinematics.json" in attachments \
            else None
        coeffs = json.loads(attachments["coefficients.json"]) \
            if "coefficients.json" in attachments else None
        return cls(model_xml=attachments["model.xml"].decode(), timestep=sim["timestep"],
                   model_mjb=attachments.get("model.mjb", b""),
                   integrator=sim["integrator"], initial_state=sim["initial_state"],
                   kinematics=kin, coefficients=coeffs, wind=tuple(sim["wind"]),
                   fixed_body=sim["fixed_body"], simulation=sim.get("simulation", {}),
                   versions=sim.get("versions", {}))


# --------------------------------------------------------------------------
# MCAP writer; chunks encoded by one compiled, GIL-free function
# --------------------------------------------------------------------------

#: Message record header: opcode u8, length u64, channel u16, sequence u32,
#: log_time u64, publish_time u64 (MCAP spec, "Message").
_MSG_HEADER = 1 + 8 + 2 + 4 + 8 + 8
#: Chunk record up to its records (opcode, length, start, end, uncompressed
#: size, uncompressed crc, compression string length, records length)
_CHUNK_HEADER = 1 + 8 + 8 + 8 + 8 + 4 + 4 + 8
#: width of a number in the Foxglove JSON templates (padded with spaces)
_FLOAT_W, _INT_W = 16, 10
_FLOAT_SLOT, _INT_SLOT = "\x01", "\x02"


def _mj_kinematics_address() -> int:
    """Address of ``mj_kinematics`` in the libmujoco the bindings loaded (0 if
    it cannot be found: the scene poses are then computed in Python)."""
    address = mujoco_function_address("mj_kinematics")
    return 0 if isinstance(address, str) else address


@njit(inline="always")
def _put(out, p, value, nbytes):  # pragma: no cover - compiled
    """Little-endian unsigned integer into out[p:p + nbytes]."""
    v = np.uint64(value)
    for b in range(nbytes):
        out[p + b] = np.uint8((v >> np.uint64(8 * b)) & np.uint64(0xFF))


@njit(inline="always")
def _put_int(out, p, v):  # pragma: no cover - compiled
    """Non-negative integer, right-aligned in _INT_W characters (JSON whitespace)."""
    v = max(int(v), 0)
    for j in range(10):
        out[p + 9 - j] = 48 + v % 10 if (v > 0 or j == 0) else 32
        v //= 10


@njit(inline="always")
def _put_float(out, p, x):  # pragma: no cover - compiled
    """``x`` as a JSON number in _FLOAT_W characters: ' -1.23456789e-005'
    style (9 significant digits, space padded); non-finite values as 0."""
    for j in range(16):
        out[p + j] = 32
    if not math.isfinite(x) or abs(x) < 1e-300:
        out[p + 15] = 48
        return
    a = abs(x)
    e = int(math.floor(math.log10(a)))
    m = int(round(a * 10.0 ** (8 - e))) if e < 300 else int(round(a / 10.0 ** (e - 8)))
    if m >= 1000000000:
        m = (m + 5) // 10
        e += 1
    elif m < 100000000:
        m *= 10
        e -= 1
    if x < 0:
        out[p] = 45
    out[p + 1] = 48 + m // 100000000
    out[p + 2] = 46
    for j in range(8):
        out[p + 10 - j] = 48 + m % 10
        m //= 10
    out[p + 11] = 101
    out[p + 12] = 45 if e < 0 else 43
    e = abs(e)
    out[p + 13] = 48 + (e // 100) % 10
    out[p + 14] = 48 + (e // 10) % 10
    out[p + 15] = 48 + e % 10


@intrinsic
def _st64(typingctx, out, p, bits):  # pragma: no cover - compiled
    """One unaligned little-endian 8-byte store of the u8 ``bits`` into the u1
    array ``out`` at byte ``p`` (no bounds check: callers size ``out``)."""
    sig = types.void(out, p, bits)

    def codegen(context, builder, signature, args):
        arr, pos, val = args
        ary = context.make_array(signature.args[0])(context, builder, arr)
        ptr = builder.gep(ary.data, [pos])
        i64p = ir.IntType(64).as_pointer()
        st = builder.store(val, builder.bitcast(ptr, i64p))
        st.align = 1
        return context.get_dummy_value()

    return sig, codegen


@njit(inline="always")
def _put_header(out, p, cid, seq, t, size):  # pragma: no cover - compiled
    """Message record header (opcode, length, channel, sequence, log and
    publish time) at out[p:p + 31] by overlapping 8-byte stores, in order."""
    out[p] = 0x05  # Opcode.MESSAGE
    _st64(out, p + 1, np.uint64(2 + 4 + 8 + 8 + size))
    _st64(out, p + 9, np.uint64(cid) | (np.uint64(seq) << np.uint64(16)))
    _st64(out, p + 15, t)
    _st64(out, p + 23, t)


@njit(inline="always")
def _fill(out, p, tmpl, slots, meta, which, vals):  # pragma: no cover - compiled
    """Template ``which`` (meta: start, length, first slot, slots) into out[p:],
    its number slots (offset, kind 0 float / 1 int) filled with ``vals``;
    returns the message length."""
    t0, n, s0, ns = meta[which, 0], meta[which, 1], meta[which, 2], meta[which, 3]
    out[p:p + n] = tmpl[t0:t0 + n]
    for j in range(ns):
        o = p + slots[s0 + j, 0]
        if slots[s0 + j, 1] == 0:
            _put_float(out, o, vals[j])
        else:
            _put_int(out, o, vals[j])
    return n


@njit(nogil=True)
def _encode_chunk(rows, k0, gsrc, gconst, nf, cids, seq, start, scene_every, tmpl, slots,
                  meta, kin, kq, kxpos, kxquat, kxipos, pre, fscale, out, idx_t, idx_o,
                  idx_n):  # pragma: no cover - compiled
    """Every message of one chunk into out[start:], then its message indexes.

    rows (n, ncol): logged rows; k0: index of the first among all logged rows;
    gsrc (F, 2) / gconst (F,): numeric field f of a row is rows[gsrc[f, 0]]
    (+ rows[gsrc[f, 1]] when >= 0) or gconst[f] when gsrc[f, 0] < 0; nf (C,):
    fields per numeric channel; cids/seq (C + 3,): channel ids and next sequence
    numbers (updated) of the numeric channels, /tf, /scene/forces, /scene/model;
    scene_every: Foxglove frames on rows k0 + i divisible by it (0: none);
    tmpl/slots/meta: the three JSON templates (:func:`_fill`); kin: mj_kinematics
    address (0: poses precomputed in ``pre``), model and data addresses, time
    column, qpos column, loads column, loads width, thorax, right, left wing
    body, nq; kq/kxpos/kxquat/kxipos: qpos, xpos, xquat, xipos of the scratch
    data; pre (ns, 27): thorax, right, left pos+quat (21), wing coms (6);
    idx_t/idx_o/idx_n: message index (times, offsets from ``start``, counts).
    Returns (end of records, end of indexes, first time, last time)."""
    n = rows.shape[0]
    nc = nf.shape[0]
    tcol, qcol, lcol, lw = kin[3], kin[4], kin[5], kin[6]
    tb, wr, wl, nq = kin[7], kin[8], kin[9], kin[10]
    nmax = 0
    for c in range(nc):
        nmax = max(nmax, nf[c])
    v = np.empty(1)
    vu = v.view(np.uint64)
    vals = np.zeros(64)
    for c in range(nc + 3):
        idx_n[c] = 0
    p = start
    t_lo = np.uint64(0)
    t_hi = np.uint64(0)
    ks = 0
    for i in range(n):
        t = np.uint64(np.rint(rows[i, tcol] * 1e9))
        if i == 0:
            t_lo = t
        t_hi = max(t_hi, t)
        if i == 0 and scene_every > 0:  # the model once per chunk (frame-locked entities)
            c = nc + 2
            size = meta[2, 1]
            _put_header(out, p, cids[c], seq[c], t, size)
            nent = meta[2, 3] // 2
            for j in range(nent):
                vals[2 * j] = t // np.uint64(1000000000)
                vals[2 * j + 1] = t % np.uint64(1000000000)
            _fill(out, p + _MSG_HEADER, tmpl, slots, meta, 2, vals)
            idx_t[c, idx_n[c]] = t
            idx_o[c, idx_n[c]] = p - start
            idx_n[c] += 1
            seq[c] += 1
            p += _MSG_HEADER + size
        f0 = 0
        for c in range(nc):
            w = nf[c]
            for j in range(w):
                f = f0 + j
                s0 = gsrc[f, 0]
                x = gconst[f] if s0 < 0 else rows[i, s0]
                s1 = gsrc[f, 1]
                if s1 >= 0:
                    x = x + rows[i, s1]
                v[0] = x
                _st64(out, p + 35 + 8 * j, vu[0])
            f0 += w
            size = 4 + 8 * w
            _put_header(out, p, cids[c], seq[c], t, size)
            # CDR little-endian encapsulation 00 01 00 00 (the 4 bytes after it
            # are the first value's, stored again below)
            v[0] = rows[i, gsrc[f0 - w, 0]] if gsrc[f0 - w, 0] >= 0 else gconst[f0 - w]
            if gsrc[f0 - w, 1] >= 0:
                v[0] = v[0] + rows[i, gsrc[f0 - w, 1]]
            _st64(out, p + 31, np.uint64(0x100))
            _st64(out, p + 35, vu[0])
            q = p + 35
            idx_t[c, idx_n[c]] = t
            idx_o[c, idx_n[c]] = p - start
            idx_n[c] += 1
            seq[c] += 1
            p = q + 8 * w
        if scene_every > 0 and (k0 + i) % scene_every == 0:
            # poses: thorax (world), wings relative to the thorax, wing coms
            px = np.empty((3, 3))
            qx = np.empty((3, 4))
            com = np.empty((2, 3))
            if kin[0] != 0:
                for j in range(nq):
                    kq[j] = rows[i, qcol + j]
                call_void_pp(kin[0], kin[1], kin[2])
                for b in range(3):
                    bid = tb if b == 0 else (wr if b == 1 else wl)
                    for a in range(3):
                        px[b, a] = kxpos[bid, a]
                    for a in range(4):
                        qx[b, a] = kxquat[bid, a]
                for a in range(3):
                    com[0, a] = kxipos[wr, a]
                    com[1, a] = kxipos[wl, a]
            else:
                for b in range(3):
                    for a in range(3):
                        px[b, a] = pre[ks, 7 * b + a]
                    for a in range(4):
                        qx[b, a] = pre[ks, 7 * b + 3 + a]
                for a in range(3):
                    com[0, a] = pre[ks, 21 + a]
                    com[1, a] = pre[ks, 24 + a]
            ks += 1
            sec = t // np.uint64(1000000000)
            nsec = t % np.uint64(1000000000)
            # /tf: stamp, thorax translation, rotation (x y z w); per wing the same
            # relative to the thorax: conj(q_t) (p_w - p_t), conj(q_t) q_w
            vals[0], vals[1] = sec, nsec
            vals[2], vals[3], vals[4] = px[0, 0], px[0, 1], px[0, 2]
            vals[5], vals[6], vals[7], vals[8] = qx[0, 1], qx[0, 2], qx[0, 3], qx[0, 0]
            aw, ax, ay, az = qx[0, 0], -qx[0, 1], -qx[0, 2], -qx[0, 3]
            for s in range(2):
                o = 9 + 9 * s
                dx = px[1 + s, 0] - px[0, 0]
                dy = px[1 + s, 1] - px[0, 1]
                dz = px[1 + s, 2] - px[0, 2]
                # rotate d by (aw, ax, ay, az): d + 2 w (u x d) + 2 u x (u x d)
                cx = ay * dz - az * dy
                cy = az * dx - ax * dz
                cz = ax * dy - ay * dx
                rx = dx + 2 * (aw * cx + ay * cz - az * cy)
                ry = dy + 2 * (aw * cy + az * cx - ax * cz)
                rz = dz + 2 * (aw * cz + ax * cy - ay * cx)
                bw, bx, by, bz = qx[1 + s, 0], qx[1 + s, 1], qx[1 + s, 2], qx[1 + s, 3]
                vals[o], vals[o + 1] = sec, nsec
                vals[o + 2], vals[o + 3], vals[o + 4] = rx, ry, rz
                vals[o + 5] = aw * bx + ax * bw + ay * bz - az * by
                vals[o + 6] = aw * by - ax * bz + ay * bw + az * bx
                vals[o + 7] = aw * bz + ax * by - ay * bx + az * bw
                vals[o + 8] = aw * bw - ax * bx - ay * by - az * bz
            c = nc
            size = meta[0, 1]
            _put_header(out, p, cids[c], seq[c], t, size)
            _fill(out, p + _MSG_HEADER, tmpl, slots, meta, 0, vals)
            idx_t[c, idx_n[c]] = t
            idx_o[c, idx_n[c]] = p - start
            idx_n[c] += 1
            seq[c] += 1
            p += _MSG_HEADER + size
            # /scene/forces: one arrow per wing from its com along its force
            vals[0], vals[1] = sec, nsec
            for s in range(2):
                o = 2 + 9 * s
                fx = rows[i, lcol + lw * s]
                fy = rows[i, lcol + lw * s + 1]
                fz = rows[i, lcol + lw * s + 2]
                norm = math.sqrt(fx * fx + fy * fy + fz * fz)
                qw, qxx, qy, qz = 1.0, 0.0, 0.0, 0.0
                if norm > 0:
                    ux, uy, uz = fx / norm, fy / norm, fz / norm
                    qw, qy, qz = 1.0 + ux, -uz, uy
                    if qw < 1e-12:
                        qw, qxx, qy, qz = 0.0, 0.0, 0.0, 1.0
                    qn = math.sqrt(qw * qw + qxx * qxx + qy * qy + qz * qz)
                    qw, qxx, qy, qz = qw / qn, qxx / qn, qy / qn, qz / qn
                length = norm * fscale
                vals[o], vals[o + 1], vals[o + 2] = com[s, 0], com[s, 1], com[s, 2]
                vals[o + 3], vals[o + 4], vals[o + 5], vals[o + 6] = qxx, qy, qz, qw
                vals[o + 7] = 0.8 * length
                vals[o + 8] = 0.2 * length
            c = nc + 1
            size = meta[1, 1]
            _put_header(out, p, cids[c], seq[c], t, size)
            _fill(out, p + _MSG_HEADER, tmpl, slots, meta, 1, vals)
            idx_t[c, idx_n[c]] = t
            idx_o[c, idx_n[c]] = p - start
            idx_n[c] += 1
            seq[c] += 1
            p += _MSG_HEADER + size
    end = p
    for c in range(nc + 3):  # message index records (times already ascending)
        m = idx_n[c]
        if m == 0:
            continue
        out[p] = 0x07  # Opcode.MESSAGE_INDEX
        _put(out, p + 1, 2 + 4 + 16 * m, 8)
        _put(out, p + 9, cids[c], 2)
        _put(out, p + 11, 16 * m, 4)
        p += 15
        for j in range(m):
            _st64(out, p, idx_t[c, j])
            _st64(out, p + 8, idx_o[c, j])
            p += 16
    return end, p, t_lo, t_hi


def _compile_template(text: str) -> tuple[bytes, list[tuple[int, int]]]:
    """A JSON text with _FLOAT_SLOT / _INT_SLOT characters -> bytes with blank
    fixed-width fields and their (offset, kind) list."""
    out, slots, pos = [], [], 0
    for piece in re.split(f"([{_FLOAT_SLOT}{_INT_SLOT}])", text):
        if piece == _FLOAT_SLOT:
            slots.append((pos, 0))
            out.append(" " * _FLOAT_W)
            pos += _FLOAT_W
        elif piece == _INT_SLOT:
            slots.append((pos, 1))
            out.append(" " * _INT_W)
            pos += _INT_W
        else:
            b = piece.encode()
            out.append(piece)
            pos += len(b)
    return "".join(out).encode(), slots


class McapWriter:
    """The records of an MCAP file around the compiled chunks.

    Header, schemas, channels, attachments, metadata, summary and footer are
    written with :mod:`mcap.records`; :meth:`write_chunk` writes one chunk and
    its message indexes encoded by :func:`_encode_chunk` (optionally zstd
    compressed and CRC'd). The stream should be unbuffered (``open(path, 'wb',
    buffering=0)``): each chunk then goes to the OS in one ``write`` call that
    releases the GIL.
    """

    def __init__(self, stream, *, compression: str = "", level: int = 1,
                 crc: bool = True) -> None:
        if compression not in ("zstd", ""):
            raise InputError(f"McapWriter: compression must be 'zstd' or '', got "
                             f"{compression!r}")
        if compression == "zstd" and zstandard is None:  # pragma: no cover
            compression = ""
        self.stream = stream
        self.compression = compression
        self.crc = bool(crc)
        self._zstd = zstandard.ZstdCompressor(level=level) if compression else None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunk_indexes: list[ChunkIndex] = []
        self.attachment_indexes: list[AttachmentIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self.counts: dict[int, int] = {}
        self.start_time: int | None = None
        self.end_time = 0
        self.bytes_written = 0
        self.finished = False

    def _write(self, data) -> int:
        offset = self.bytes_written
        view = memoryview(data).cast("B")
        while len(view):
            k = self.stream.write(view)
            if k is None:  # pragma: no cover - non-blocking stream
                continue
            view = view[k:]
        self.bytes_written += len(memoryview(data).cast("B"))
        return offset

    @staticmethod
    def _record(rec) -> bytes:
        b = RecordBuilder()
        rec.write(b)
        return bytes(b.end())

    def start(self, profile: str = PROFILE, library: str = LIBRARY) -> None:
        self._write(MAGIC)
        self._write(self._record(Header(profile=profile, library=library)))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self.schemas) + 1
        self.schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._write(self._record(self.schemas[sid]))
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str] | None = None) -> int:
        cid = len(self.channels) + 1
        self.channels[cid] = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                     schema_id=schema_id, metadata=metadata or {})
        self._write(self._record(self.channels[cid]))
        self.counts[cid] = 0
        return cid

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0) -> None:
        now = _time.time_ns()
        rec = self._record(Attachment(create_time=now, log_time=log_time, name=name,
                                      media_type=media_type, data=data))
        off = self._write(rec)
        self.attachment_indexes.append(AttachmentIndex(
            offset=off, length=len(rec), create_time=now, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        rec = self._record(Metadata(name=name, metadata=data))
        off = self._write(rec)
        self.metadata_indexes.append(MetadataIndex(offset=off, length=len(rec), name=name))

    def write_chunk(self, buf: np.ndarray, end: int, idx_end: int, t_lo: int, t_hi: int,
                    index: dict[int, tuple[int, int]]) -> None:
        """One chunk whose records are buf[_CHUNK_HEADER:end] and whose message
        index records are buf[end:idx_end]; ``index``: channel -> (offset of its
        message index record from ``end``, message count). With neither
        compression nor CRC the chunk header is put in front of the records and
        everything is written with one call."""
        records = buf[_CHUNK_HEADER:end]
        crc = zlib.crc32(records) if self.crc else 0
        comp = self.compression.encode()
        data = self._zstd.compress(records) if self._zstd else records
        head = struct.pack(f"<BQQQQII{len(comp)}sQ", Opcode.CHUNK,
                           8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(data), t_lo, t_hi,
                           len(records), crc, len(comp), comp, len(data))
        if not comp:
            buf[:_CHUNK_HEADER] = np.frombuffer(head, np.uint8)
            chunk_off = self._write(buf[:idx_end])
        else:
            chunk_off = self._write(head)
            self._write(data)
            self._write(buf[end:idx_end])
        chunk_len = len(head) + len(data)
        idx_off = chunk_off + chunk_len
        offsets = {}
        for cid, (rel, count) in index.items():
            offsets[cid] = idx_off + rel
            self.counts[cid] += count
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=t_lo, message_end_time=t_hi, chunk_start_offset=chunk_off,
            chunk_length=chunk_len, message_index_offsets=offsets,
            message_index_length=idx_end - end, compression=self.compression,
            compressed_size=len(data), uncompressed_size=len(records)))
        self.start_time = t_lo if self.start_time is None else min(self.start_time, t_lo)
        self.end_time = max(self.end_time, t_hi)

    def finish(self) -> None:
        """Data end, summary (schemas, channels, statistics, indexes), offsets, footer."""
        if self.finished:
            return
        self.finished = True
        self._write(self._record(DataEnd(data_section_crc=0)))
        summary_start = self.bytes_written
        groups: list[tuple[int, list]] = [
            (Opcode.SCHEMA, list(self.schemas.values())),
            (Opcode.CHANNEL, list(self.channels.values())),
            (Opcode.STATISTICS, [Statistics(
                message_count=sum(self.counts.values()), schema_count=len(self.schemas),
                channel_count=len(self.channels),
                attachment_count=len(self.attachment_indexes),
                metadata_count=len(self.metadata_indexes),
                chunk_count=len(self.chunk_indexes),
                message_start_time=self.start_time or 0, message_end_time=self.end_time,
                channel_message_counts=dict(self.counts))]),
            (Opcode.CHUNK_INDEX, self.chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self.attachment_indexes),
            (Opcode.METADATA_INDEX, self.metadata_indexes),
        ]
        summary = RecordBuilder()
        offsets = []
        for opcode, records in groups:
            if not records:
                continue
            start = summary.count
            for r in records:
                r.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=summary.count - start))
        offset_start = summary_start + summary.count
        for o in offsets:
            o.write(summary)
        data = bytes(summary.end())
        crc = zlib.crc32(data)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), crc)
        self._write(data)
        self._write(self._record(Footer(summary_start=summary_start,
                                        summary_offset_start=offset_start, summary_crc=crc)))
        self._write(MAGIC)
        self.stream.flush()



# --------------------------------------------------------------------------
# Foxglove schemas (JSON Schema of the published foxglove.* message types)
# --------------------------------------------------------------------------


def _obj(title: str, props: dict, description: str = "") -> dict:
    return {"title": title, "description": description, "type": "object", "properties": props}


_NUM = {"type": "number"}
_TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0},
    "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_DURATION = {"type": "object", "title": "duration", "properties": {
    "sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0,
                                         "maximum": 999999999}}}
_VEC3 = _obj("foxglove.Vector3", {"x": _NUM, "y": _NUM, "z": _NUM}, "A vector in 3D space")
_POINT3 = _obj("foxglove.Point3", {"x": _NUM, "y": _NUM, "z": _NUM}, "A point in 3D space")
_QUAT = _obj("foxglove.Quaternion", {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM},
             "A quaternion (x, y, z, w)")
_POSE = _obj("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT},
             "A position and orientation in 3D space")
_COLOR = _obj("foxglove.Color", {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM},
              "A color in RGBA format, components in [0, 1]")


def _arr(item: dict) -> dict:
    return {"type": "array", "items": item}


_FRAME_TRANSFORM = _obj("foxglove.FrameTransform", {
    "timestamp": _TIME, "parent_frame_id": {"type": "string"},
    "child_frame_id": {"type": "string"}, "translation": _VEC3, "rotation": _QUAT},
    "A transform between two reference frames in 3D space")
FRAME_TRANSFORMS_SCHEMA = _obj("foxglove.FrameTransforms",
                               {"transforms": _arr(_FRAME_TRANSFORM)},
                               "An array of FrameTransform messages")
_ARROW = _obj("foxglove.ArrowPrimitive", {
    "pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM, "head_length": _NUM,
    "head_diameter": _NUM, "color": _COLOR}, "A primitive representing an arrow")
_CUBE = _obj("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR},
             "A primitive representing a cube or rectangular prism")
_SPHERE = _obj("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR},
               "A primitive representing a sphere or ellipsoid")
_CYLINDER = _obj("foxglove.CylinderPrimitive", {
    "pose": _POSE, "size": _VEC3, "bottom_scale": _NUM, "top_scale": _NUM, "color": _COLOR},
    "A primitive representing a cylinder, elliptic cylinder, or truncated cone")
_TRIANGLES = _obj("foxglove.TriangleListPrimitive", {
    "pose": _POSE, "points": _arr(_POINT3), "color": _COLOR, "colors": _arr(_COLOR),
    "indices": _arr({"type": "integer", "minimum": 0})},
    "A primitive representing a set of triangles or a surface tiled by triangles")
_KEYVALUE = _obj("foxglove.KeyValuePair", {"key": {"type": "string"},
                                           "value": {"type": "string"}},
                 "A key with its associated value")
_ENTITY = _obj("foxglove.SceneEntity", {
    "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
    "lifetime": _DURATION, "frame_locked": {"type": "boolean"},
    "metadata": _arr(_KEYVALUE), "arrows": _arr(_ARROW), "cubes": _arr(_CUBE),
    "spheres": _arr(_SPHERE), "cylinders": _arr(_CYLINDER), "lines": _arr({"type": "object"}),
    "triangles": _arr(_TRIANGLES), "texts": _arr({"type": "object"}),
    "models": _arr({"type": "object"})},
    "A visual element in a 3D scene. An entity may be composed of multiple primitives which "
    "all share the same frame of reference.")
_DELETION = _obj("foxglove.SceneEntityDeletion", {
    "timestamp": _TIME, "type": {"title": "foxglove.SceneEntityDeletionType", "oneOf": [
        {"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
    "id": {"type": "string"}}, "Command to remove previously published entities")
SCENE_UPDATE_SCHEMA = _obj("foxglove.SceneUpdate", {"deletions": _arr(_DELETION),
                                                    "entities": _arr(_ENTITY)},
                           "An update to the entities displayed in a 3D scene")


def _stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _pose(p, q_wxyz) -> dict:
    return {"position": {"x": p[0], "y": p[1], "z": p[2]},
            "orientation": {"x": q_wxyz[1], "y": q_wxyz[2], "z": q_wxyz[3], "w": q_wxyz[0]}}


_IDENTITY = _pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
_WING_COLOR = {"right": {"r": 0.9, "g": 0.3, "b": 0.2, "a": 1.0},
               "left": {"r": 0.2, "g": 0.5, "b": 0.9, "a": 1.0}}


def _quat_x_to(v: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) rotating +x onto the direction of ``v``."""
    n = float(np.linalg.norm(v))
    if n == 0.0:
        return (1.0, 0.0, 0.0, 0.0)
    u = v / n
    w = 1.0 + u[0]
    if w < 1e-12:  # opposite to +x
        return (0.0, 0.0, 0.0, 1.0)
    q = np.array([w, 0.0, -u[2], u[1]])
    q /= np.linalg.norm(q)
    return tuple(float(x) for x in q)


def model_scene_entities(model: mujoco.MjModel, t_ns: int) -> list[dict]:
    """SceneEntity per body with geoms (thorax, wings): ellipsoid, box, cylinder
    and mesh geoms as Foxglove primitives in the body's frame (frame_locked)."""
    entities = []
    data_rgba = model.geom_rgba
    for b in range(1, model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        ent = {"timestamp": _stamp(t_ns), "frame_id": name, "id": f"body/{name}",
               "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True, "metadata": [],
               "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
               "triangles": [], "texts": [], "models": []}
        for g in np.flatnonzero(model.geom_bodyid == b):
            if model.geom_group[g] >= 3:  # collision / hidden geoms
                continue
            typ = mujoco.mjtGeom(int(model.geom_type[g]))
            size = model.geom_size[g]
            mat = model.geom_matid[g]
            rgba = model.mat_rgba[mat] if mat >= 0 else data_rgba[g]
            color = {"r": float(rgba[0]), "g": float(rgba[1]), "b": float(rgba[2]),
                     "a": float(max(rgba[3], 0.3))}
            pose = _pose(model.geom_pos[g].tolist(), model.geom_quat[g].tolist())
            T = mujoco.mjtGeom
            if typ in (T.mjGEOM_ELLIPSOID, T.mjGEOM_SPHERE):
                s = size if typ == T.mjGEOM_ELLIPSOID else np.repeat(size[0], 3)
                ent["spheres"].append({"pose": pose, "size": dict(zip("xyz", (2 * s).tolist(),
                                                                      strict=True)),
                                       "color": color})
            elif typ == T.mjGEOM_BOX:
                ent["cubes"].append({"pose": pose, "size": dict(zip("xyz", (2 * size).tolist(),
                                                                    strict=True)),
                                     "color": color})
            elif typ in (T.mjGEOM_CYLINDER, T.mjGEOM_CAPSULE):
                ent["cylinders"].append({"pose": pose, "size": {
                    "x": 2 * float(size[0]), "y": 2 * float(size[0]), "z": 2 * float(size[1])},
                    "bottom_scale": 1.0, "top_scale": 1.0, "color": color})
            elif typ == T.mjGEOM_MESH:
                m = model.geom_dataid[g]
                v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
                f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
                # MuJoCo stores mesh vertices in the mesh frame (centred and
                # aligned); geom_pos/quat place that frame in the body
                verts = model.mesh_vert[v0:v0 + nv]
                faces = model.mesh_face[f0:f0 + nf].ravel()
                ent["triangles"].append({
                    "pose": pose,
                    "points": [{"x": x, "y": y, "z": z} for x, y, z in verts.tolist()],
                    "color": color, "colors": [], "indices": faces.tolist()})
        if any(ent[k] for k in ("spheres", "cubes", "cylinders", "triangles")):
            entities.append(ent)
    return entities



# --------------------------------------------------------------------------
# The flight log
# --------------------------------------------------------------------------


def row_layout(model: mujoco.MjModel) -> dict[str, slice]:
    """Columns of a logged row when there is no simulation record buffer
    (:meth:`FlightLog.capture`, ``on_step``): the layout of
    :attr:`mjflap.sim.Simulation.layout`."""
    n0 = 1 + model.nq + model.nv
    lo = n0 + 12 + 2 * len(AERO_FIELDS)
    return {"time": slice(0, 1), "qpos": slice(1, 1 + model.nq), "qvel": slice(1 + model.nq, n0),
            "target": slice(n0, n0 + 6), "target_rate": slice(n0 + 6, n0 + 12),
            "loads": slice(n0 + 12, lo), "ctrl": slice(lo, lo + model.nu),
            "act": slice(lo + model.nu, lo + model.nu + model.na)}


def _layout_key(layout: dict[str, slice]) -> tuple:
    return tuple(sorted((k, s.start, s.stop) for k, s in layout.items()))


_TF_TEXT = ('{"transforms":[' + ",".join(
    '{"timestamp":{"sec":\x02,"nsec":\x02},'
    f'"parent_frame_id":"{parent}","child_frame_id":"{child}",'
    '"translation":{"x":\x01,"y":\x01,"z":\x01},"rotation":{"x":\x01,"y":\x01,"z":\x01,"w":\x01}}'
    for parent, child in [("world", THORAX)] + [(THORAX, WING_BODIES[s]) for s in SIDES])
    + "]}")


def _arrow_text(force_scale: float) -> str:
    arrows = []
    for s in SIDES:
        c = _WING_COLOR[s]
        arrows.append(
            '{"pose":{"position":{"x":\x01,"y":\x01,"z":\x01},'
            '"orientation":{"x":\x01,"y":\x01,"z":\x01,"w":\x01}},'
            '"shaft_length":\x01,"shaft_diameter":0.0015,"head_length":\x01,'
            f'"head_diameter":0.003,"color":{{"r":{c["r"]},"g":{c["g"]},"b":{c["b"]},'
            f'"a":{c["a"]}}}}}')
    return ('{"deletions":[],"entities":[{"timestamp":{"sec":\x02,"nsec":\x02},'
            '"frame_id":"world","id":"aero_forces","lifetime":{"sec":0,"nsec":0},'
            '"frame_locked":false,"metadata":[{"key":"scale_m_per_N","value":"'
            + repr(force_scale) + '"}],"arrows":[' + ",".join(arrows)
            + '],"cubes":[],"spheres":[],"cylinders":[],"lines":[],"triangles":[],'
            '"texts":[],"models":[]}]}')


_MARK_NS = 1234567890 * 1_000_000_000 + 987654321


def _model_text(model: mujoco.MjModel) -> str:
    ents = model_scene_entities(model, _MARK_NS)
    text = json.dumps({"deletions": [], "entities": ents}, separators=(",", ":"))
    n = len(ents)
    text = text.replace('"sec":1234567890', '"sec":\x02').replace('"nsec":987654321',
                                                                   '"nsec":\x02')
    if text.count("\x02") != 2 * n:  # pragma: no cover - a marker inside the data
        raise RuntimeError("flight log: scene model template")
    return text


class FlightLog:
    """Context manager writing a flight to MCAP; also a :class:`Simulation` observer.

    path: output file; source: a Simulation (everything is read off it) or a
    :class:`FlightMetadata` together with ``model=``. decimation: log every N-th
    step (1: every step). chunk_steps: logged steps per chunk (default: about one
    wingbeat, else 512). scene_rate: Foxglove frames per second of simulated
    time (0: none). force_scale: arrow length per newton [m/N]. compression:
    "" (default) or "zstd". crc: compute the chunk CRC32 (default off: MCAP's
    0 = "not computed"; readers then skip the check). background: encode and
    write chunks in a worker thread.

    Row k of the numeric channels: the state at the start of logged step k
    (time t_k, qpos, qvel; as in :class:`mjflap.sim.Trajectory`), the controls
    and aerodynamic loads applied during that step, act after it.
    """

    def __init__(self, path: str | os.PathLike, source: Any, *, decimation: int = 1,
                 chunk_steps: int | None = None, scene_rate: float = DEFAULT_SCENE_RATE,
                 force_scale: float = 2.0, compression: str = "", crc: bool = True,
                 background: bool = True, model: mujoco.MjModel | None = None) -> None:
        if isinstance(decimation, bool) or int(decimation) != decimation or decimation < 1:
            raise InputError(f"FlightLog: decimation must be an integer >= 1, got {decimation!r}")
        if not (scene_rate >= 0):
            raise InputError(f"FlightLog: scene_rate must be >= 0 [Hz], got {scene_rate!r}")
        if compression not in ("", "zstd"):
            raise InputError(f"FlightLog: compression must be '' or 'zstd', got {compression!r}")
        self.path = Path(path)
        layout = None
        if isinstance(source, FlightMetadata):
            if model is None:
                raise InputError("FlightLog: give model= with a FlightMetadata source")
            self.metadata = source
        else:
            self.metadata = FlightMetadata.from_simulation(source)
            model = source.model
            layout = getattr(source, "layout", None)
        self.model = model
        self.decimation = int(decimation)
        self.force_scale = float(force_scale)
        self.compression = compression
        self.crc = bool(crc)
        self.background = background
        dt = model.opt.timestep * self.decimation
        if chunk_steps is None:
            freq = ((self.metadata.kinematics or {}).get("right") or {}).get("frequency_hz")
            chunk_steps = int(math.ceil(1.0 / (freq * dt))) if freq else 512
        self.chunk_steps = max(int(chunk_steps), 1)
        self.scene_every = max(int(round(1.0 / (scene_rate * dt))), 1) if scene_rate else 0
        self.specs = numeric_channels(model)
        self._layout = dict(layout) if layout else row_layout(model)
        self._ncol = max(s.stop for s in self._layout.values())
        self._buf = np.zeros((self.chunk_steps, self._ncol))
        self._spare = None  # the second row buffer (background writing)
        self._n = 0
        self._calls = 0
        self.steps_logged = 0
        self._file = None
        self._writer: McapWriter | None = None
        self._queue = None
        self._thread = None
        self._error: BaseException | None = None
        self._scratch = mujoco.MjData(model)
        self._gathers: dict[tuple, tuple] = {}
        self._ids()

    def _ids(self) -> None:
        m = self.model
        obj = mujoco.mjtObj
        jid = [mujoco.mj_name2id(m, obj.mjOBJ_JOINT, j) for j in WING_JOINTS]
        self._wq = np.array([m.jnt_qposadr[j] for j in jid])
        act = [[mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, a) for a in names]
               for names in (POSITION_ACTUATORS, VELOCITY_ACTUATORS, FEEDFORWARD_ACTUATORS)]
        self._act = np.array(act)
        root = mujoco.mj_name2id(m, obj.mjOBJ_JOINT, ROOT_JOINT)
        self._free = bool(root >= 0 and m.jnt_type[root] == mujoco.mjtJoint.mjJNT_FREE)
        self._root_q = int(m.jnt_qposadr[root]) if self._free else 0
        self._thorax = mujoco.mj_name2id(m, obj.mjOBJ_BODY, THORAX)
        self._wing_body = [mujoco.mj_name2id(m, obj.mjOBJ_BODY, WING_BODIES[s]) for s in SIDES]
        d = self._scratch
        mujoco.mj_kinematics(m, d)
        self._fixed_pose = np.concatenate([d.xpos[self._thorax], d.xquat[self._thorax]])

    def _gather(self, layout: dict[str, slice]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gsrc, gconst, fields per channel) of :func:`_encode_chunk` for rows
        with columns ``layout``: where each numeric field comes from."""
        key = _layout_key(layout)
        if key in self._gathers:
            return self._gathers[key]
        m = self.model
        col = {k: s.start for k, s in layout.items()}
        nl = layout["loads"].stop - layout["loads"].start
        if nl != 2 * len(AERO_FIELDS):
            raise InputError(f"FlightLog: the record layout has {nl} load columns, "
                             f"expected {2 * len(AERO_FIELDS)}")
        src: list[tuple[int, int, float]] = []
        for spec in self.specs:
            for name, w, _ in spec.fields:
                if spec.topic == "/mjflap/state":
                    src += [(col[name] + j, -1, 0.0) for j in range(w)]
                elif spec.topic == "/mjflap/wings":
                    j = WING_JOINTS.index(name.removesuffix("_target"))
                    if not name.endswith("_target"):
                        src.append((col["qpos"] + int(self._wq[j]), -1, 0.0))
                    elif layout.get("target") is not None and \
                            layout["target"].stop - layout["target"].start == 6:
                        src.append((col["target"] + j, -1, 0.0))
                    elif m.nu:
                        src.append((col["ctrl"] + int(self._act[0, j]), -1, 0.0))
                    else:
                        src.append((-1, -1, 0.0))
                elif spec.topic.startswith("/mjflap/aero/"):
                    s = SIDES.index(spec.topic.rsplit("/", 1)[1])
                    src.append((col["loads"] + len(AERO_FIELDS) * s + AERO_FIELDS.index(name),
                                -1, 0.0))
                elif spec.topic == "/mjflap/power":
                    p = col["loads"] + AERO_FIELDS.index("power")
                    nxt = p + len(AERO_FIELDS)
                    src.append({"total": (p, nxt, 0.0), "right": (p, -1, 0.0),
                                "left": (nxt, -1, 0.0)}[name])
                elif spec.topic == "/mjflap/body":
                    j = BODY_FIELDS.index(name)
                    src.append((col["qpos"] + self._root_q + j, -1, 0.0) if self._free
                               else (-1, -1, float(self._fixed_pose[j])))
                else:  # pragma: no cover
                    raise KeyError(spec.topic)
        gsrc = np.array([(a, b) for a, b, _ in src], np.int64)
        gconst = np.array([c for _, _, c in src])
        nf = np.array([spec.width for spec in self.specs], np.int64)
        self._gathers[key] = (gsrc, gconst, nf)
        return self._gathers[key]

    # ---- context manager -------------------------------------------------
    def __enter__(self) -> FlightLog:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Create the file: header, metadata, attachments, schemas, channels."""
        if self._writer is not None:
            return
        self._file = open(self.path, "wb", buffering=0)  # noqa: SIM115 - closed in close()
        w = self._writer = McapWriter(self._file, compression=self.compression, crc=self.crc)
        w.start()
        md = self.metadata
        w.add_metadata("mjflap", md.metadata_record() | {
            "decimation": str(self.decimation), "chunk_steps": str(self.chunk_steps),
            "scene_every": str(self.scene_every), "force_scale_m_per_N": repr(self.force_scale),
            "chunk_crc": json.dumps(self.crc), "compression": self.compression,
            "row_semantics": "state at the start of the step; ctrl and loads applied during it"})
        w.add_metadata("initial_state", {k: json.dumps(v) for k, v in md.initial_state.items()})
        for name, media, data in md.attachments():
            w.add_attachment(name, media, data)
        cids = []
        for spec in self.specs:
            sid = w.add_schema(spec.schema_name, "ros2msg", spec.ros2msg().encode())
            cids.append(w.add_channel(spec.topic, "cdr", sid, {"description": spec.description}))
        tf = w.add_schema("foxglove.FrameTransforms", "jsonschema",
                          json.dumps(FRAME_TRANSFORMS_SCHEMA).encode())
        su = w.add_schema("foxglove.SceneUpdate", "jsonschema",
                          json.dumps(SCENE_UPDATE_SCHEMA).encode())
        cids += [w.add_channel("/tf", "json", tf), w.add_channel("/scene/forces", "json", su),
                 w.add_channel("/scene/model", "json", su)]
        self._cids = np.array(cids, np.int64)
        self._seq = np.zeros(len(cids), np.int64)
        # the three JSON templates, concatenated
        parts = [_compile_template(t) for t in (_TF_TEXT, _arrow_text(self.force_scale),
                                                 _model_text(self.model))]
        self._tmpl = np.frombuffer(b"".join(p[0] for p in parts), np.uint8).copy()
        slots, meta, t0 = [], [], 0
        for text, sl in parts:
            meta.append((t0, len(text), len(slots), len(sl)))
            slots += sl
            t0 += len(text)
        self._slots = np.array(slots, np.int64).reshape(-1, 2)
        self._meta = np.array(meta, np.int64)
        m, d = self.model, self._scratch
        kaddr = _mj_kinematics_address()
        self._kin_base = [kaddr, m._address, d._address, 0, 0, 0, len(AERO_FIELDS),
                          self._thorax, *self._wing_body, m.nq]
        self._kin_arrays = (d.qpos, d.xpos, d.xquat, d.xipos)
        self._out = np.zeros(0, np.uint8)
        if self.background:
            import queue
            import threading

            self._queue = queue.Queue(maxsize=1)
            self._thread = threading.Thread(target=self._worker, name="mjflap-flightlog",
                                            daemon=True)
            self._thread.start()

    def _worker(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if self._error is None:
                    self._write_block(*item)
            except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
                self._error = e
            finally:
                self._queue.task_done()

    def _raise_worker_error(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise OSError(f"flight log {str(self.path)!r}: writing failed: {err}") from err

    def close(self) -> None:
        """Write what is buffered, the summary and the footer; close the file."""
        if self._writer is None or self._file is None:
            return
        try:
            self.flush()
        finally:
            try:
                if self._thread is not None:
                    self._queue.put(None)
                    self._thread.join()
                    self._thread = None
                    self._queue = None
                self._raise_worker_error()
            finally:
                try:
                    self._writer.finish()
                finally:
                    self._file.close()
                    self._file = None

    @property
    def bytes_written(self) -> int:
        return self._writer.bytes_written if self._writer else 0

    # ---- capture ---------------------------------------------------------
    def _row(self) -> np.ndarray:
        """The next row of the own buffer (flushed when full by the caller)."""
        return self._buf[self._n]

    def _advance_row(self) -> None:
        self._n += 1
        if self._n == self.chunk_steps:
            self.flush()

    def on_step(self, sim: Any, record: Any) -> None:
        """Observer hook (:class:`mjflap.sim.Simulation`): the state at the start
        of the step (``record``), the controls and ``sim.injector.out`` loads."""
        k = self._calls
        self._calls = k + 1
        if k % self.decimation:
            return
        d = record.data
        inj = getattr(sim, "injector", None)
        lay = self._layout
        r = self._row()
        r[:] = 0.0
        r[lay["time"]] = record.time
        r[lay["qpos"]] = record.qpos
        r[lay["qvel"]] = record.qvel
        if inj is not None:
            r[lay["loads"]] = np.asarray(inj.out).ravel()
            ref = np.asarray(inj.reference_targets)
            r[lay["target"]] = ref[0]
            r[lay["target_rate"]] = ref[1]
        elif self.model.nu:
            r[lay["target"]] = d.ctrl[self._act[0]]
        r[lay["ctrl"]] = d.ctrl
        r[lay["act"]] = d.act
        self._advance_row()

    def on_chunk(self, sim: Any, start: int, stop: int) -> None:
        """Chunk hook (:meth:`mjflap.sim.Simulation.advance`): steps start..stop-1
        were simulated; their rows are read from the simulation's record
        buffer (:meth:`~mjflap.sim.Simulation.recorded`, no per-step work). A
        whole log chunk is handed to the writer as a view of that buffer (rows
        of finished steps are never written again), no copy."""
        d = self.decimation
        first = start + (-self._calls) % d
        self._calls += stop - start
        if first >= stop:
            return
        e = sim.record_every
        rec = sim.recorded(0, stop)
        lay = sim.layout
        ks = np.arange(first, stop, d) if (d != 1 or e != 1) else None
        i0, total = first, len(range(first, stop, d))
        while total:
            i = self._n
            m = min(total, self.chunk_steps - i)
            if ks is None:
                rows = rec[i0:i0 + m]
                i0 += m
            else:
                rows = rec[ks[:m] // e]
                ks = ks[m:]
            total -= m
            if i == 0 and m == self.chunk_steps:
                self._hand_over(rows, lay)  # zero copy
                continue
            buf = self._buf[i:i + m]
            if lay is self._layout or _layout_key(lay) == _layout_key(self._layout):
                buf[:, :rows.shape[1]] = rows
            else:
                for key, s in lay.items():
                    if key in self._layout:
                        buf[:, self._layout[key]] = rows[:, s]
            self._n = i + m
            if self._n == self.chunk_steps:
                self.flush()

    def chunk_boundary(self, sim: Any) -> int:
        """Steps until the next chunk of the log is full (the simulation ends its
        compiled chunk there, so each log chunk is written as soon as it is
        simulated)."""
        d = self.decimation
        j0 = -(-self._calls // d) * d  # next logged step, in steps seen
        return j0 + (self.chunk_steps - self._n - 1) * d - self._calls + 1

    def chunk_ok(self, sim: Any) -> bool:
        """Whether every step to log is kept in the simulation's record buffer."""
        e = sim.record_every
        return e == 1 or (self.decimation % e == 0 and (sim.step_count - self._calls) % e == 0)

    def capture(self, time: float, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray,
                ctrl: np.ndarray, aero: np.ndarray | None = None) -> None:
        """Log one step without a Simulation: state at its start, ``act`` and
        ``ctrl``, ``aero`` (2, 42) in :data:`AERO_FIELDS` order (zeros if None)."""
        k = self._calls
        self._calls = k + 1
        if k % self.decimation:
            return
        lay = self._layout
        r = self._row()
        r[:] = 0.0
        r[lay["time"]] = float(time)
        r[lay["qpos"]] = qpos
        r[lay["qvel"]] = qvel
        r[lay["act"]] = act
        r[lay["ctrl"]] = ctrl
        if self.model.nu:
            r[lay["target"]] = np.asarray(ctrl, float)[self._act[0]]
        if aero is not None:
            r[lay["loads"]] = np.asarray(aero, float).ravel()
        self._advance_row()

    # ---- encoding --------------------------------------------------------
    def flush(self) -> None:
        """Hand the buffered rows to the writer (the worker thread when
        ``background``) as one chunk."""
        n = self._n
        if n == 0 or self._writer is None:
            return
        self._n = 0
        rows = self._buf[:n]
        if self._queue is not None:  # the worker owns this buffer now
            if self._spare is None:
                self._spare = np.zeros_like(self._buf)
            self._spare, self._buf = self._buf, self._spare
        self._hand_over(rows, self._layout)

    def _hand_over(self, rows: np.ndarray, layout: dict[str, slice]) -> None:
        self._raise_worker_error()
        k0 = self.steps_logged
        self.steps_logged += len(rows)
        gather = self._gather(layout)
        if self._queue is None:
            self._write_block(rows, gather, layout, k0)
            return
        # the previous chunk is on disk first (so at most the chunk being
        # written and the one being simulated are not yet in the file)
        self._queue.join()
        self._raise_worker_error()
        self._queue.put((rows, gather, layout, k0))

    def _scene_poses(self, rows: np.ndarray, layout: dict[str, slice], k0: int) -> np.ndarray:
        """(ns, 27) thorax / wing poses and wing coms of the scene rows, through
        MuJoCo's Python bindings (only when mj_kinematics is not reachable
        from compiled code)."""
        if not self.scene_every or self._kin_base[0]:
            return np.zeros((0, 27))
        m, d = self.model, self._scratch
        sel = np.flatnonzero(np.arange(k0, k0 + len(rows)) % self.scene_every == 0)
        out = np.zeros((len(sel), 27))
        ids = [self._thorax, *self._wing_body]
        for r, i in enumerate(sel):
            d.qpos[:] = rows[i, layout["qpos"]]
            mujoco.mj_kinematics(m, d)
            out[r, :21] = np.concatenate([d.xpos[ids], d.xquat[ids]], 1).ravel()
            out[r, 21:] = d.xipos[self._wing_body].ravel()
        return out

    def _write_block(self, rows: np.ndarray, gather: tuple, layout: dict[str, slice],
                     k0: int) -> None:
        """Encode logged rows k0.. as one chunk (compiled, GIL released) and
        write it."""
        gsrc, gconst, nf = gather
        n = len(rows)
        nc = len(nf)
        ns = (-(-(k0 + n) // self.scene_every) - -(-k0 // self.scene_every)) \
            if self.scene_every else 0
        need = (_CHUNK_HEADER + n * int(sum(_MSG_HEADER + 4 + 8 * w + 16 for w in nf))
                + ns * (2 * _MSG_HEADER + int(self._meta[0, 1] + self._meta[1, 1]) + 32)
                + _MSG_HEADER + int(self._meta[2, 1]) + 16 + 15 * (nc + 3))
        if len(self._out) < need:
            self._out = np.zeros(int(need * 1.25), np.uint8)
        kin = np.array(self._kin_base, np.int64)
        kin[3] = layout["time"].start
        kin[4] = layout["qpos"].start
        kin[5] = layout["loads"].start
        nidx = max(n, 1)
        idx_t = np.empty((nc + 3, nidx), np.uint64)
        idx_o = np.empty((nc + 3, nidx), np.uint64)
        idx_n = np.zeros(nc + 3, np.int64)
        pre = self._scene_poses(rows, layout, k0)
        kq, kx, kxq, kxi = self._kin_arrays
        end, idx_end, t_lo, t_hi = _encode_chunk(
            rows, k0, gsrc, gconst, nf, self._cids, self._seq, _CHUNK_HEADER,
            self.scene_every, self._tmpl, self._slots, self._meta, kin, kq, kx, kxq, kxi, pre,
            self.force_scale, self._out, idx_t, idx_o, idx_n)
        index, off = {}, 0
        for c in range(nc + 3):
            k = int(idx_n[c])
            if k:
                index[int(self._cids[c])] = (off, k)
                off += 15 + 16 * k
        self._writer.write_chunk(self._out, int(end), int(idx_end), int(t_lo), int(t_hi), index)
