"""Reading mjflap flight logs back: recovery, verification, export, plots, video.

:func:`read_log` scans the file record by record with the ``mcap`` library's
:class:`mcap.stream_reader.StreamReader` (CRCs checked), so a log whose writer
was killed (no data end, summary or footer) still yields every message up to its
last complete chunk; the :class:`LogReport` says what was recovered and what
was lost. A file that is not MCAP, truncated or corrupted raises
:class:`mjflap.errors.InputError` with a one-line reason, never a traceback.

:func:`verify` rebuilds the simulation from the log's own attachments
(model XML, kinematics, coefficients, wind, flags), re-simulates and compares
step by step with the logged states; :func:`export`, :func:`plot` and
:func:`render` turn a log into tables, a figure and frames or an mp4.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjflap.errors import InputError
from mjflap.logs.flightlog import (
    CDR_HEADER,
    PROFILE,
    FlightMetadata,
    kinematics_from_dict,
    parse_ros2msg,
)

__all__ = ["FlightRecord", "LogReport", "export", "plot", "read_log", "render", "verify",
           "write_png"]


@dataclass
class LogReport:
    """What :func:`read_log` found: complete (footer and summary read), messages
    per topic, and, for a damaged file, where and why reading stopped."""

    path: str
    size: int
    complete: bool = False
    messages: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    chunks: int = 0
    bytes_read: int = 0
    stopped: str = ""
    expected_messages: int | None = None

    @property
    def lost_bytes(self) -> int:
        return self.size - self.bytes_read

    def as_dict(self) -> dict:
        return {"path": self.path, "size": self.size, "complete": self.complete,
                "messages": self.messages, "per_topic": self.per_topic, "chunks": self.chunks,
                "bytes_recovered": self.bytes_read, "bytes_lost": self.lost_bytes,
                "stopped": self.stopped, "expected_messages": self.expected_messages}


@dataclass
class FlightRecord:
    """A decoded log: numeric channels as (N, width) float64 tables with field
    layouts, JSON channels as lists of (log_time ns, dict), attachments,
    metadata and the :class:`LogReport`."""

    tables: dict[str, np.ndarray]
    fields: dict[str, tuple[tuple[str, int, bool], ...]]
    times: dict[str, np.ndarray]
    json_messages: dict[str, list[tuple[int, bytes]]]
    attachments: dict[str, bytes]
    metadata: dict[str, dict[str, str]]
    report: LogReport

    def column(self, topic: str, name: str) -> np.ndarray:
        """One field of a numeric channel, (N,) or (N, width)."""
        i = 0
        for n, w, arr in self.fields[topic]:
            if n == name:
                col = self.tables[topic][:, i:i + w]
                return col if arr else col[:, 0]
            i += w
        raise KeyError(f"{topic} has no field {name!r}")

    def flight_metadata(self) -> FlightMetadata:
        return FlightMetadata.from_records(self.attachments)


def _decode_cdr(payloads: list[bytes], fields, topic: str) -> np.ndarray:
    width = sum(w for _, w, _ in fields)
    size = len(CDR_HEADER) + 8 * width
    if not payloads:
        return np.zeros((0, width))
    bad = [i for i, p in enumerate(payloads) if len(p) != size]
    if bad:
        raise InputError(f"{topic}: message {bad[0]} has {len(payloads[bad[0]])} bytes, the "
                         f"schema needs {size}")
    raw = np.frombuffer(b"".join(payloads), np.uint8).reshape(len(payloads), size)
    return raw[:, 4:].copy().view("<f8")


def read_log(path: str | os.PathLike) -> FlightRecord:
    """Read every message that can be recovered from an mjflap MCAP log."""
    from mcap.exceptions import McapError
    from mcap.records import (
        Attachment,
        Channel,
        Chunk,
        DataEnd,
        Footer,
        Message,
        Metadata,
        Schema,
        Statistics,
    )
    from mcap.stream_reader import StreamReader, breakup_chunk

    path = Path(path)
    if not path.is_file():
        raise InputError(f"replay: no file at {str(path)!r}")
    size = path.stat().st_size
    report = LogReport(path=str(path), size=size)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    payloads: dict[int, list[bytes]] = {}
    logtimes: dict[int, list[int]] = {}
    attachments: dict[str, bytes] = {}
    metadata: dict[str, dict[str, str]] = {}
    header_ok = False
    with open(path, "rb") as f:
        reader = StreamReader(f, emit_chunks=True, validate_crcs=True,
                              record_size_limit=max(size, 1 << 20))
        try:
            for rec in reader.records:
                header_ok = True
                if isinstance(rec, Chunk):
                    inner = breakup_chunk(rec, validate_crc=True)
                    report.chunks += 1
                else:
                    inner = [rec]
                for r in inner:
                    if isinstance(r, Message):
                        payloads.setdefault(r.channel_id, []).append(r.data)
                        logtimes.setdefault(r.channel_id, []).append(r.log_time)
                    elif isinstance(r, Schema):
                        schemas[r.id] = r
                    elif isinstance(r, Channel):
                        channels[r.id] = r
                    elif isinstance(r, Attachment):
                        attachments[r.name] = r.data
                    elif isinstance(r, Metadata):
                        metadata[r.name] = dict(r.metadata)
                    elif isinstance(r, Statistics):
                        report.expected_messages = r.message_count
                    elif isinstance(r, DataEnd | Footer):
                        pass
                report.bytes_read = reader._stream.count
            report.complete = reader._footer is not None
            report.bytes_read = size if report.complete else report.bytes_read
        except (McapError, struct.error, ValueError, EOFError, OSError, MemoryError,
                UnicodeDecodeError, KeyError, IndexError) as e:
            why = type(e).__name__ + (f": {e}" if str(e) else "")
            if not header_ok:
                raise InputError(f"replay: {str(path)!r} is not a readable MCAP file ({why})"
                                 ) from None
            report.stopped = (f"reading stopped at byte {report.bytes_read} of {size} "
                              f"({why}); the rest is lost")
        except Exception as e:  # noqa: BLE001 - any decoder failure is a damaged file
            why = type(e).__name__ + (f": {e}" if str(e) else "")
            if not header_ok:
                raise InputError(f"replay: {str(path)!r} is not a readable MCAP file ({why})"
                                 ) from None
            report.stopped = f"reading stopped at byte {report.bytes_read} of {size} ({why})"
    if not report.complete and not report.stopped:
        report.stopped = "file ends without footer (writer did not finish)"
    tables, fields, times, jsons = {}, {}, {}, {}
    for cid, ch in channels.items():
        data = payloads.get(cid, [])
        report.per_topic[ch.topic] = len(data)
        report.messages += len(data)
        sch = schemas.get(ch.schema_id)
        t = np.array(logtimes.get(cid, []), np.uint64)
        if ch.message_encoding == "cdr" and sch is not None and sch.encoding == "ros2msg":
            try:
                flds = parse_ros2msg(sch.data.decode())
            except (InputError, ValueError, UnicodeDecodeError) as e:
                raise InputError(f"replay: channel {ch.topic}: unreadable schema ({e})") from None
            fields[ch.topic] = flds
            tables[ch.topic] = _decode_cdr(data, flds, ch.topic)
            times[ch.topic] = t
        else:
            jsons[ch.topic] = list(zip(t.tolist(), data, strict=True))
    if not tables and not attachments:
        raise InputError(f"replay: {str(path)!r} holds no mjflap flight data "
                         f"({report.stopped or 'no channels'})")
    if report.complete and metadata.get("mjflap", {}).get("format") != "mjflap-flightlog":
        pass  # a foreign MCAP file: still readable, verify will say what is missing
    return FlightRecord(tables=tables, fields=fields, times=times, json_messages=jsons,
                        attachments=attachments, metadata=metadata, report=report)


# --------------------------------------------------------------------------
# Verification
# --------------------------------------------------------------------------


def logged_model(md: FlightMetadata):
    """The logged model: the exact binary (model.mjb) when this MuJoCo reads it,
    else the XML."""
    import mujoco

    from mjflap.logs.flightlog import model_from_binary

    if md.model_mjb:
        try:
            return model_from_binary(md.model_mjb)
        except Exception:  # noqa: BLE001 - other MuJoCo version: fall back to the XML
            pass
    try:
        return mujoco.MjModel.from_xml_string(md.model_xml)
    except ValueError as e:
        raise InputError(f"replay: the logged model.xml does not compile: {e}") from None


def rebuild_simulation(rec: FlightRecord):
    """A :class:`mjflap.sim.Simulation` from the log's attachments, reset to its
    initial state. Returns (sim, exact) where ``exact`` says whether the reset
    state equals the logged initial state bit for bit."""
    import mujoco

    from mjflap.core.coefficients import CoefficientSet
    from mjflap.sim.simulation import Simulation

    md = rec.flight_metadata()
    if md.kinematics is None or md.coefficients is None:
        raise InputError("replay --verify: the log lacks kinematics.json or coefficients.json")
    model = logged_model(md)
    right = kinematics_from_dict(md.kinematics["right"])
    left = md.kinematics.get("left")
    cs = CoefficientSet.from_dict(md.coefficients, "coefficients.json")
    sim = Simulation(model, right, cs,
                     kinematics_left=None if left is None else kinematics_from_dict(left),
                     wind=md.wind, fixed_body=True if md.fixed_body else None)
    init = md.initial_state
    d = sim.data
    exact = (np.array_equal(d.qpos, init["qpos"]) and np.array_equal(d.qvel, init["qvel"])
             and np.array_equal(d.act, init["act"]) and np.array_equal(d.ctrl, init["ctrl"])
             and float(d.time) == init["time"])
    if not exact:  # not the keyframe (e.g. a periodic-trim orbit, or opened mid-run)
        spec = int(init.get("integration_spec", mujoco.mjtState.mjSTATE_INTEGRATION))
        mujoco.mj_setState(model, d, np.array(init["integration"]), spec)
        mujoco.mj_forward(model, d)
        if "qvel_lag" in init:
            d.qacc[:] = _qacc_for_lag(d.qvel, np.array(init["qvel_lag"]),
                                      np.array(init.get("qacc", d.qacc)), model.opt.timestep)
        sim.injector.prime()  # the lagged acceleration of the first step's loads
    return sim, exact


def _qacc_for_lag(qvel: np.ndarray, lag: np.ndarray, qacc: np.ndarray, dt: float) -> np.ndarray:
    """A qacc for which ``AeroInjector.prime`` (qvel - dt * qacc) gives ``lag``
    bit for bit: the logged qacc when it does, else per component the float
    nearest (qvel - lag) / dt that does (searched over a few ulps)."""
    qacc = np.array(qacc, float)
    if np.array_equal(qvel - dt * qacc, lag):
        return qacc
    for i in range(len(qacc)):
        if qvel[i] - dt * qacc[i] == lag[i]:
            continue
        x = (qvel[i] - lag[i]) / dt
        for _ in range(64):
            r = qvel[i] - dt * x
            if r == lag[i]:
                break
            x = np.nextafter(x, np.inf if r > lag[i] else -np.inf)
        qacc[i] = x
    return qacc


def verify(rec: FlightRecord) -> dict:
    """Re-simulate the logged flight and compare it with the log.

    Returns JSON-ready ``messages`` (recovered), ``steps`` (re-simulated and
    compared), ``max_qpos_deviation``, ``max_qvel_deviation``,
    ``max_force_deviation`` and ``identical`` (qpos, qvel and loads bit-equal).
    """
    if "/mjflap/state" not in rec.tables:
        raise InputError("replay --verify: the log has no /mjflap/state channel")
    sim, exact = rebuild_simulation(rec)
    md = rec.metadata.get("mjflap", {})
    dec = int(md.get("decimation", "1"))
    t_log = rec.column("/mjflap/state", "time")
    q_log = rec.column("/mjflap/state", "qpos")
    v_log = rec.column("/mjflap/state", "qvel")
    rows = len(t_log)
    steps = (rows - 1) * dec + 1 if rows else 0
    sim.advance(steps)  # from data.time (the logged initial time), compiled when it can
    traj = sim.trajectory()
    q_sim = traj.qpos[::dec][:rows]
    v_sim = traj.qvel[::dec][:rows]
    f_sim = traj.force[::dec][:rows]
    n = min(len(q_sim), rows)
    dq = float(np.max(np.abs(q_sim[:n] - q_log[:n]))) if n else 0.0
    dv = float(np.max(np.abs(v_sim[:n] - v_log[:n]))) if n else 0.0
    out = {"messages": rec.report.messages, "steps": steps, "compared_rows": n,
           "max_qpos_deviation": dq, "max_qvel_deviation": dv}
    identical = (n == rows and np.array_equal(q_sim[:n], q_log[:n])
                 and np.array_equal(v_sim[:n], v_log[:n]))
    out["max_time_deviation"] = float(np.max(np.abs(traj.time[::dec][:n] - t_log[:n]))) \
        if n else 0.0
    if "/mjflap/aero/right" in rec.tables:
        f_log = np.stack([rec.tables["/mjflap/aero/right"][:, 0:3],
                          rec.tables["/mjflap/aero/left"][:, 0:3]], 1)[:n]
        out["max_force_deviation"] = float(np.max(np.abs(f_sim[:n] - f_log))) if n else 0.0
        identical = identical and np.array_equal(f_sim[:n], f_log)
    out["identical"] = bool(identical)
    out["initial_state_reproduced_by_reset"] = bool(exact)
    out["complete_log"] = rec.report.complete
    versions = {k[8:]: v for k, v in md.items() if k.startswith("version_")}
    if versions:
        from mjflap.logs.flightlog import _versions

        here = _versions()
        out["versions_differ"] = {k: [v, here.get(k)] for k, v in versions.items()
                                  if k in ("mjflap", "mujoco", "numpy") and here.get(k) != v}
    return out


# --------------------------------------------------------------------------
# Export and plots
# --------------------------------------------------------------------------


def _flat_columns(rec: FlightRecord) -> tuple[list[str], np.ndarray]:
    """Every numeric channel side by side at the state rate (channels are
    logged together), with names ``topic.field[i]``."""
    names, cols = [], []
    n = min(len(t) for t in rec.tables.values()) if rec.tables else 0
    for topic, table in rec.tables.items():
        short = topic.removeprefix("/mjflap/").replace("/", "_")
        for name, w, arr in rec.fields[topic]:
            names += [f"{short}.{name}[{i}]" for i in range(w)] if arr else [f"{short}.{name}"]
        cols.append(table[:n])
    return names, np.concatenate(cols, 1) if cols else np.zeros((0, 0))


def export(rec: FlightRecord, path: str | os.PathLike) -> dict:
    """Write the numeric channels as ``.csv`` (one wide table, full precision)
    or ``.npz`` (one array per channel plus ``<channel>__fields``)."""
    path = Path(path)
    if path.suffix == ".csv":
        names, table = _flat_columns(rec)
        with open(path, "w") as f:
            f.write(",".join(names) + "\n")
            for row in table.tolist():
                f.write(",".join(map(repr, row)) + "\n")
        return {"export": str(path), "rows": int(table.shape[0]), "columns": len(names)}
    if path.suffix == ".npz":
        arrays = {}
        for topic, table in rec.tables.items():
            key = topic.removeprefix("/mjflap/").replace("/", "_")
            arrays[key] = table
            arrays[key + "__fields"] = np.array(
                [f"{n}[{i}]" if a else n for n, w, a in rec.fields[topic] for i in range(w)])
            arrays[key + "__log_time_ns"] = rec.times[topic]
        np.savez_compressed(path, **arrays)
        return {"export": str(path), "arrays": sorted(arrays)}
    raise InputError(f"replay --export: use a .csv or .npz file name, got {str(path)!r}")


def plot(rec: FlightRecord, path: str | os.PathLike) -> dict:
    """Forces, power and body trajectory over time (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = rec.column("/mjflap/state", "time")
    fig, (a, b, c) = plt.subplots(3, 1, sharex=True, figsize=(8, 8))
    for side, style in (("right", "-"), ("left", "--")):
        topic = f"/mjflap/aero/{side}"
        if topic in rec.tables:
            for ax_name in "xyz":
                a.plot(t, rec.column(topic, f"force_{ax_name}") * 1e3, style, lw=0.8,
                       label=f"{side} F{ax_name}")
    a.set_ylabel("aerodynamic force [mN]")
    a.legend(fontsize=7, ncol=3)
    if "/mjflap/power" in rec.tables:
        for name in ("total", "right", "left"):
            b.plot(t, rec.column("/mjflap/power", name) * 1e3, lw=0.8, label=name)
        b.legend(fontsize=7)
    b.set_ylabel("aerodynamic power [mW]")
    if "/mjflap/body" in rec.tables:
        for name in "xyz":
            p = rec.column("/mjflap/body", name)
            c.plot(t, (p - p[0]) * 1e3, lw=1, label=f"{name} - {name}0")
        c.legend(fontsize=7)
    c.set_ylabel("body position change [mm]")
    c.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"plot": str(path)}


# --------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------


def write_png(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """A minimal PNG writer (8-bit RGB, zlib), so frames need no imaging library."""
    rgb = np.ascontiguousarray(rgb, np.uint8)
    h, w, _ = rgb.shape
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rgb.reshape(h, w * 3)], 1).tobytes()

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + tag + data
                + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    Path(path).write_bytes(png)


def _add_scene(spec) -> None:
    """Light, floor, skybox and haze of models/scene.xml into ``spec`` (render only)."""
    import mujoco

    vis = spec.visual
    vis.headlight.diffuse = [0.6, 0.6, 0.6]
    vis.headlight.ambient = [0.3, 0.3, 0.3]
    vis.headlight.specular = [0.0, 0.0, 0.0]
    vis.rgba.haze = [0.15, 0.25, 0.35, 1.0]
    vis.map.znear = 0.01
    spec.add_texture(name="mjflap_skybox", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.3, 0.5, 0.7],
                     rgb2=[0.0, 0.0, 0.0], width=512, height=3072)
    spec.add_texture(name="mjflap_ground", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, mark=mujoco.mjtMark.mjMARK_EDGE,
                     rgb1=[0.2, 0.3, 0.4], rgb2=[0.1, 0.2, 0.3], markrgb=[0.8, 0.8, 0.8],
                     width=300, height=300)
    mat = spec.add_material(name="mjflap_ground", texuniform=True, texrepeat=[5, 5],
                            reflectance=0.2)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "mjflap_ground"
    light = spec.worldbody.add_light(name="mjflap_sun", pos=[0.0, 0.0, 1.5], dir=[0.0, 0.0, -1.0])
    if hasattr(mujoco, "mjtLightType"):
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    else:  # pragma: no cover - MuJoCo < 3.3
        light.directional = True
    spec.worldbody.add_geom(name="mjflap_floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[0.0, 0.0, 0.05], material="mjflap_ground",
                            contype=0, conaffinity=0)


def render_model(md: FlightMetadata):
    """(model, note): the logged model inside a scene (light, floor, skybox),
    compiled from the logged XML for rendering only -- verification keeps the
    exact logged model. Falls back to the logged model with a brighter
    headlight when the XML cannot be extended."""
    import mujoco

    base = logged_model(md)
    try:
        spec = mujoco.MjSpec.from_string(md.model_xml)
        _add_scene(spec)
        model = spec.compile()
        if (model.nq, model.nbody) != (base.nq, base.nbody):
            raise ValueError("scene model differs from the logged model")
        return model, "logged model.xml + light, floor, skybox"
    except Exception as e:  # noqa: BLE001 - render the bare model, lit by the headlight
        base.vis.headlight.ambient[:] = 0.4
        base.vis.headlight.diffuse[:] = 0.7
        return base, f"logged model, headlight only ({type(e).__name__}: {e})"


def render(rec: FlightRecord, *, video: str | None = None, frames: str | None = None,
           frame_dt: float = 5e-4, fps: int = 30, width: int = 640, height: int = 480) -> dict:
    """Render the logged states with :class:`mujoco.Renderer` (headless: set
    ``MUJOCO_GL=egl`` or ``osmesa`` before MuJoCo is imported), one frame every
    ``frame_dt`` of simulated time, tracking the thorax. ``video``: mp4 through
    ffmpeg; ``frames``: a folder of PNGs (also the fallback without ffmpeg)."""
    import mujoco

    md = rec.flight_metadata()
    model, scene_note = render_model(md)
    data = mujoco.MjData(model)
    t = rec.column("/mjflap/state", "time")
    qpos = rec.column("/mjflap/state", "qpos")
    if len(t) == 0:
        raise InputError("replay: no states to render")
    picks = np.searchsorted(t, np.arange(t[0], t[-1] + 1e-12, frame_dt))
    picks = np.unique(np.clip(picks, 0, len(t) - 1))
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as e:  # noqa: BLE001 - no GL backend: say how to get one
        raise InputError(f"replay: cannot create an OpenGL context ({type(e).__name__}: {e}); "
                         "run headless with MUJOCO_GL=egl (libegl1) or MUJOCO_GL=osmesa "
                         "(libosmesa6)") from None
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "thorax")
    cam.distance, cam.azimuth, cam.elevation = 0.15, 120.0, -20.0
    out: dict = {"frames": int(len(picks)), "frame_dt_s": frame_dt, "scene": scene_note}
    ffmpeg = shutil.which("ffmpeg") if video else None
    proc = None
    if video and ffmpeg:
        proc = subprocess.Popen(
            [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
             "-s", f"{width}x{height}", "-r", str(fps), "-i", "-", "-c:v", "libx264",
             "-pix_fmt", "yuv420p", str(video)], stdin=subprocess.PIPE)
    folder = Path(frames) if frames else (Path(str(video) + "_frames") if video and not ffmpeg
                                          else None)
    if folder:
        folder.mkdir(parents=True, exist_ok=True)
    try:
        for k, i in enumerate(picks):
            data.qpos[:] = qpos[i]
            data.time = t[i]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, cam)
            img = renderer.render()
            if proc is not None:
                proc.stdin.write(img.tobytes())
            if folder:
                write_png(folder / f"frame_{k:05d}.png", img)
    finally:
        renderer.close()
        if proc is not None:
            proc.stdin.close()
            rc = proc.wait()
            if rc:
                raise InputError(f"replay --video: ffmpeg failed (exit {rc})")
    if video and ffmpeg:
        out["video"] = str(video)
    elif video:
        out["video"] = None
        out["note"] = "ffmpeg not found: wrote PNG frames instead"
    if folder:
        out["frames_dir"] = str(folder)
    return out


def summary(rec: FlightRecord) -> dict:
    """Channels, counts and the recovery report (the default of ``mjflap replay``)."""
    md = rec.metadata.get("mjflap", {})
    t = rec.times.get("/mjflap/state", np.zeros(0, np.uint64))
    return {**rec.report.as_dict(), "profile_ok": md.get("format") == "mjflap-flightlog",
            "expected_profile": PROFILE,
            "time_span_s": [float(t[0]) * 1e-9, float(t[-1]) * 1e-9] if len(t) else None,
            "attachments": sorted(rec.attachments), "metadata": sorted(rec.metadata),
            "integrator": md.get("integrator"), "timestep": md.get("timestep"),
            "versions": {k[8:]: v for k, v in md.items() if k.startswith("version_")},
            "kinematics_presets": json.loads(md.get("kinematics_presets", "[]"))}
