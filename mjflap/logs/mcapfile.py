"""The records of an MCAP file: written around the compiled chunks, and read back.

:class:`McapWriter` writes the magic, header, schemas, channels, attachments
and metadata with the ``mcap`` library's record classes (:mod:`mcap.records`),
then the chunks that :func:`mjflap.logs.encoder.encode_chunk` encoded (chunk
header in front, optionally zstd compressed, CRC32 of the records), and at the
end the data end, the summary (schemas, channels, statistics, chunk /
attachment / metadata indexes), the summary offsets and the footer (MCAP
specification, https://mcap.dev/spec). The files are checked with the
``mcap`` library's readers and with the TypeScript ``@mcap/core`` reader
(tests/js).

Reading: :func:`read_chunk_header`, :func:`chunk_records` (decompressed, CRC32
checked), :func:`chunk_messages`, :func:`read_summary` and
:class:`RecordFields` parse single records and raise :class:`RecordError`
with the reason in words; :mod:`mjflap.logs.recovery` walks a file with them
and recovers what survives damage.
"""

from __future__ import annotations

import struct
import time as _time
import zlib
from dataclasses import dataclass, field
from typing import BinaryIO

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

from mjflap._version import __version__
from mjflap.errors import InputError
from mjflap.logs.encoder import CHUNK_HEADER_SIZE

try:  # zstandard comes with mcap (its dependency); fall back to no compression
    import zstandard
except ImportError:  # pragma: no cover
    zstandard = None
try:
    import lz4.frame as lz4frame
except ImportError:  # pragma: no cover
    lz4frame = None

__all__ = ["CHUNK_MIN", "FOOTER_SIZE", "LIBRARY", "MAGIC", "PROFILE", "RECORD_NAMES",
           "ChunkHeader", "ChunkIndexEntry", "McapWriter", "RecordError", "RecordFields",
           "SummaryRecords", "chunk_messages", "chunk_records", "read_channel",
           "read_chunk_header", "read_message", "read_schema", "read_summary"]

#: MCAP header profile of mjflap logs ("" would mean no profile; this names ours)
PROFILE = "mjflap"
#: MCAP header library string
LIBRARY = f"mjflap {__version__} (numpy chunk writer on mcap.records)"
#: MCAP magic bytes, at the start and the end of the file
MAGIC = b"\x89MCAP0\r\n"


class McapWriter:
    """The records of an MCAP file around the compiled chunks.

    Header, schemas, channels, attachments, metadata, summary and footer are
    written with :mod:`mcap.records`; :meth:`write_chunk` writes one chunk and
    its message indexes encoded by :func:`mjflap.logs.encoder.encode_chunk`
    (optionally zstd compressed and CRC'd). The stream should be unbuffered
    (``open(path, 'wb', buffering=0)``): each chunk then goes to the OS in one
    ``write`` call that releases the GIL.

    Parameters
    ----------
    stream : binary file
        Where the records go (opened for writing, ideally unbuffered).
    compression : {"", "zstd"}, optional
        Chunk compression ("" none; "zstd" falls back to none without the
        ``zstandard`` package).
    level : int, optional
        zstd compression level.
    crc : bool, optional
        Compute each chunk's CRC32 (False writes MCAP's 0 = "not computed").

    Raises
    ------
    InputError
        An unknown ``compression``.
    """

    def __init__(self, stream: BinaryIO, *, compression: str = "", level: int = 1,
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
        """Write all of ``data``; returns its offset in the file."""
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
        """The bytes of one MCAP record (opcode, length, body)."""
        b = RecordBuilder()
        rec.write(b)
        return bytes(b.end())

    def start(self, profile: str = PROFILE, library: str = LIBRARY) -> None:
        """Write the magic and the header record.

        Parameters
        ----------
        profile : str, optional
            Header profile (:data:`PROFILE`).
        library : str, optional
            Header library string (:data:`LIBRARY`).
        """
        self._write(MAGIC)
        self._write(self._record(Header(profile=profile, library=library)))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Write a schema record.

        Parameters
        ----------
        name : str
            Schema name, e.g. ``"mjflap_msgs/msg/SimState"``.
        encoding : str
            Schema encoding, e.g. ``"ros2msg"`` or ``"jsonschema"``.
        data : bytes
            Schema text.

        Returns
        -------
        int
            The schema id (1, 2, ... in order).
        """
        sid = len(self.schemas) + 1
        self.schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._write(self._record(self.schemas[sid]))
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str] | None = None) -> int:
        """Write a channel record.

        Parameters
        ----------
        topic : str
            Channel topic, e.g. ``"/mjflap/state"``.
        message_encoding : str
            Message encoding, e.g. ``"cdr"`` or ``"json"``.
        schema_id : int
            Id from :meth:`add_schema`.
        metadata : dict of str to str or None, optional
            Channel metadata.

        Returns
        -------
        int
            The channel id (1, 2, ... in order).
        """
        cid = len(self.channels) + 1
        self.channels[cid] = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                     schema_id=schema_id, metadata=metadata or {})
        self._write(self._record(self.channels[cid]))
        self.counts[cid] = 0
        return cid

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0) -> None:
        """Write an attachment record (create time: now) and remember its index.

        Parameters
        ----------
        name : str
            Attachment name, e.g. ``"model.xml"``.
        media_type : str
            MIME type, e.g. ``"application/json"``.
        data : bytes
            Contents.
        log_time : int, optional
            Log time [ns].
        """
        now = _time.time_ns()
        rec = self._record(Attachment(create_time=now, log_time=log_time, name=name,
                                      media_type=media_type, data=data))
        off = self._write(rec)
        self.attachment_indexes.append(AttachmentIndex(
            offset=off, length=len(rec), create_time=now, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record and remember its index.

        Parameters
        ----------
        name : str
            Record name, e.g. ``"mjflap"``.
        data : dict of str to str
            Key -> value.
        """
        rec = self._record(Metadata(name=name, metadata=data))
        off = self._write(rec)
        self.metadata_indexes.append(MetadataIndex(offset=off, length=len(rec), name=name))

    def write_chunk(self, buf: np.ndarray, end: int, idx_end: int, t_lo: int, t_hi: int,
                    index: dict[int, tuple[int, int]]) -> None:
        """Write one chunk encoded by :func:`mjflap.logs.encoder.encode_chunk`.

        Without compression the chunk header is put in front of the records
        (into the free bytes at the start of ``buf``) and chunk and indexes
        are written with one call.

        Parameters
        ----------
        buf : ndarray of uint8
            The encoder's buffer: records at ``buf[CHUNK_HEADER_SIZE:end]``,
            message index records at ``buf[end:idx_end]``.
        end : int
            End of the records in ``buf``.
        idx_end : int
            End of the message index records in ``buf``.
        t_lo, t_hi : int
            First and last message log time [ns].
        index : dict of int to (int, int)
            Channel id -> (offset of its message index record from ``end``,
            message count) (:func:`mjflap.logs.encoder.message_index_layout`).
        """
        records = buf[CHUNK_HEADER_SIZE:end]
        crc = zlib.crc32(records) if self.crc else 0
        comp = self.compression.encode()
        data = self._zstd.compress(records) if self._zstd else records
        head = struct.pack(f"<BQQQQII{len(comp)}sQ", Opcode.CHUNK,
                           8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(data), t_lo, t_hi,
                           len(records), crc, len(comp), comp, len(data))
        if not comp:
            buf[:CHUNK_HEADER_SIZE] = np.frombuffer(head, np.uint8)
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

    def write_messages(self, messages: list[tuple[int, int, int, bytes]]) -> None:
        """Write messages of any encoding as one chunk with its message indexes.

        Parameters
        ----------
        messages : list of (int, int, int, bytes)
            (channel id, sequence, log time [ns], data), in time order (e.g.
            the JSON controller channels of ``mjflap hover``).
        """
        if not messages:
            return
        recs, index = bytearray(), {}
        for cid, seq, t, data in messages:
            index.setdefault(cid, []).append((t, len(recs)))
            recs += struct.pack("<BQHIQQ", Opcode.MESSAGE, 22 + len(data), cid, seq, t, t)
            recs += data
        idx, layout = bytearray(), {}
        for cid, rows in index.items():
            layout[cid] = (len(idx), len(rows))
            idx += struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + 16 * len(rows), cid,
                               16 * len(rows))
            idx += b"".join(struct.pack("<QQ", t, o) for t, o in rows)
        buf = np.frombuffer(bytes(CHUNK_HEADER_SIZE) + bytes(recs) + bytes(idx), np.uint8).copy()
        end = CHUNK_HEADER_SIZE + len(recs)
        self.write_chunk(buf, end, end + len(idx), messages[0][2], messages[-1][2], layout)

    def finish(self) -> None:
        """Write the data end, summary (schemas, channels, statistics, indexes),
        summary offsets, footer and closing magic; then flush (idempotent)."""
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
# Reading records back (used by mjflap.logs.recovery, which adds the damage
# handling): every reader raises RecordError with a reason in words.
# --------------------------------------------------------------------------

(HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX, ATTACHMENT,
 ATTACHMENT_INDEX, STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END) = range(1, 16)
#: Record type names by opcode (MCAP specification), as the reports say them
RECORD_NAMES = {HEADER: "header", FOOTER: "footer", SCHEMA: "schema", CHANNEL: "channel",
                MESSAGE: "message", CHUNK: "chunk", MESSAGE_INDEX: "message index",
                CHUNK_INDEX: "chunk index", ATTACHMENT: "attachment",
                ATTACHMENT_INDEX: "attachment index", STATISTICS: "statistics",
                METADATA: "metadata", METADATA_INDEX: "metadata index",
                SUMMARY_OFFSET: "summary offset", DATA_END: "data end"}
#: Bytes of the footer record (opcode, length, summary start, summary offset start, crc)
FOOTER_SIZE = 1 + 8 + 20
#: Bytes of a chunk record without compression name or records
CHUNK_MIN = 49
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MSG = struct.Struct("<BQHIQQ")  # message record header: 31 bytes
_CHUNK_HEAD = struct.Struct("<BQQQQII")  # up to the compression name: 41 bytes


class RecordError(Exception):
    """A damaged record.

    Parameters
    ----------
    reason : str
        What is wrong, in words.
    framing_ok : bool, optional
        Whether the record's opcode and length can be trusted (so reading
        can go on right after it).
    """

    def __init__(self, reason: str, framing_ok: bool = False) -> None:
        super().__init__(reason)
        self.reason = reason
        self.framing_ok = framing_ok


class RecordFields:
    """The fields of one record body ``buf[p:e]``, read in order.

    Parameters
    ----------
    buf : bytes-like
        The file (or a decompressed chunk).
    p, e : int
        Start and end of the body.
    """

    __slots__ = ("buf", "p", "e")

    def __init__(self, buf, p: int, e: int) -> None:
        self.buf, self.p, self.e = buf, p, e

    def take(self, n: int) -> int:
        """Advance by ``n`` bytes; returns where they start."""
        p = self.p
        if n < 0 or p + n > self.e:
            raise RecordError("a field runs past the end of its record")
        self.p = p + n
        return p

    def u16(self) -> int:
        """uint16."""
        return _U16.unpack_from(self.buf, self.take(2))[0]

    def u32(self) -> int:
        """uint32."""
        return _U32.unpack_from(self.buf, self.take(4))[0]

    def u64(self) -> int:
        """uint64."""
        return _U64.unpack_from(self.buf, self.take(8))[0]

    def raw(self, n: int) -> bytes:
        """``n`` bytes."""
        p = self.take(n)
        return bytes(self.buf[p:p + n])

    def string(self) -> str:
        """A uint32-prefixed UTF-8 string."""
        try:
            return self.raw(self.u32()).decode()
        except UnicodeDecodeError:
            raise RecordError("a text field is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        """A uint32-prefixed map of strings to strings."""
        n = self.u32()
        sub = RecordFields(self.buf, self.take(n), self.p)
        out = {}
        while sub.p < sub.e:
            k = sub.string()
            out[k] = sub.string()
        return out

    def id_map(self) -> dict[int, int]:
        """A uint32-prefixed map of uint16 to uint64."""
        n = self.u32()
        if n % 10:
            raise RecordError("a map of ids has a length that is not a multiple of its entries")
        p = self.take(n)
        return {_U16.unpack_from(self.buf, q)[0]: _U64.unpack_from(self.buf, q + 2)[0]
                for q in range(p, p + n, 10)}

    def done(self) -> None:
        """Check that every byte of the body was read."""
        if self.p != self.e:
            raise RecordError(f"{self.e - self.p} bytes after its last field")


@dataclass
class ChunkHeader:
    """The header of a chunk record (times [ns], sizes [bytes], offsets in the file).

    Parameters
    ----------
    offset, end : int
        Where the record starts and ends.
    t_lo, t_hi : int
        Its first and last message log time [ns], as the header says.
    usize : int
        Size of its records uncompressed.
    crc : int
        CRC32 of the records (0: not computed).
    compression : str
        "", "zstd" or "lz4".
    rstart : int
        Where its (compressed) records start.
    """

    offset: int
    end: int
    t_lo: int
    t_hi: int
    usize: int
    crc: int
    compression: str
    rstart: int

    def label(self) -> str:
        """``"chunk at byte N"`` (its time range is the lost span's)."""
        return f"chunk at byte {self.offset}"


@dataclass
class ChunkIndexEntry:
    """A chunk index record of the summary.

    Parameters
    ----------
    t_lo, t_hi : int
        First and last message log time of the chunk [ns].
    offset, length : int
        Where the chunk record starts, and its size [bytes].
    msg_index : dict of int to int
        Channel id -> offset of the chunk's message index record.
    """

    t_lo: int
    t_hi: int
    offset: int
    length: int
    msg_index: dict

    @property
    def end(self) -> int:
        """Where the chunk record ends."""
        return self.offset + self.length


def read_chunk_header(buf, p: int, size: int, limit: int | None = None) -> ChunkHeader:
    """The chunk header at byte ``p``, checked for consistency.

    Parameters
    ----------
    buf : bytes-like
        The file.
    p : int
        Where the chunk record starts.
    size : int
        File size.
    limit : int or None, optional
        Where the data section ends (None: the record may run past it, e.g.
        to describe a cut-off chunk).

    Returns
    -------
    ChunkHeader
        The header.

    Raises
    ------
    RecordError
        Cut off, or lengths, compression name or times inconsistent.
    """
    if p + CHUNK_MIN > size:
        raise RecordError("the chunk header is cut off")
    _, n, t_lo, t_hi, usize, crc, clen = _CHUNK_HEAD.unpack_from(buf, p)
    if clen > 16 or p + CHUNK_MIN + clen > size:
        raise RecordError("the chunk header is inconsistent (compression name)")
    try:
        comp = bytes(buf[p + 41:p + 41 + clen]).decode()
    except UnicodeDecodeError:
        raise RecordError("the chunk header is inconsistent (compression name)") from None
    rlen = _U64.unpack_from(buf, p + 41 + clen)[0]
    if n != 40 + clen + rlen or t_lo > t_hi:
        raise RecordError("the chunk header is inconsistent (lengths or times)")
    if limit is not None and p + 9 + n > limit:
        raise RecordError("the chunk runs past the end of the data")
    return ChunkHeader(p, p + 9 + n, t_lo, t_hi, usize, crc, comp, p + 49 + clen)


def chunk_records(buf, h: ChunkHeader):
    """A chunk's records, decompressed and CRC checked.

    Parameters
    ----------
    buf : bytes-like
        The file.
    h : ChunkHeader
        The chunk's header.

    Returns
    -------
    data : bytes-like
        ``buf`` itself (uncompressed chunk) or the decompressed records.
    start, stop : int
        Where the records are in ``data``.

    Raises
    ------
    RecordError
        CRC32 mismatch, wrong size, data that does not decompress or an
        unknown compression (``framing_ok``: the record can be skipped).
    """
    if h.compression == "":
        a, b = h.rstart, h.end
        if b - a != h.usize:
            raise RecordError(f"its records are {b - a} bytes, its header says {h.usize}", True)
        if h.crc and zlib.crc32(memoryview(buf)[a:b]) != h.crc:
            raise RecordError("CRC32 mismatch: its records are corrupted", True)
        return buf, a, b
    raw = buf[h.rstart:h.end]
    try:
        if h.compression == "zstd" and zstandard is not None:
            data = zstandard.ZstdDecompressor().decompress(raw, max_output_size=h.usize)
        elif h.compression == "lz4" and lz4frame is not None:
            data = lz4frame.decompress(raw)
        else:
            raise RecordError(f"compression {h.compression!r} cannot be read here", True)
    except RecordError:
        raise
    except Exception:  # noqa: BLE001 - any decompressor failure is corrupted data
        raise RecordError(f"its {h.compression} data does not decompress (corrupted)",
                          True) from None
    if len(data) != h.usize:
        raise RecordError(f"it decompresses to {len(data)} bytes, its header says {h.usize}",
                          True)
    if h.crc and zlib.crc32(data) != h.crc:
        raise RecordError("CRC32 mismatch: its records are corrupted", True)
    return data, 0, len(data)


def read_message(data, p: int, e: int) -> tuple[int, int, int, bytes]:
    """(channel id, sequence, log time [ns], payload) of the message record data[p:e].

    Parameters
    ----------
    data : bytes-like
        File or decompressed chunk.
    p, e : int
        Start and end of the record.

    Returns
    -------
    tuple
        Channel id, sequence number, log time [ns], payload bytes.
    """
    if e - p < 31:
        raise RecordError("a message record is shorter than its header", True)
    _, _, cid, seq, t, _ = _MSG.unpack_from(data, p)
    return cid, seq, t, bytes(data[p + 31:e])


def chunk_messages(data, p: int, n: int) -> tuple[list, list]:
    """The records inside a chunk: messages and schema / channel records.

    Parameters
    ----------
    data : bytes-like
        File or decompressed chunk (:func:`chunk_records`).
    p, n : int
        Start and end of the records.

    Returns
    -------
    messages : list of tuple
        :func:`read_message` of each message record.
    other : list of tuple
        ``(opcode, data, start, end)`` of each schema or channel record.

    Raises
    ------
    RecordError
        A record cut off, or of a type chunks cannot hold.
    """
    msgs, other = [], []
    u64 = _U64.unpack_from
    while p < n:
        if p + 9 > n:
            raise RecordError("a record inside it is cut off", True)
        op = data[p]
        e = p + 9 + u64(data, p + 1)[0]
        if e > n:
            raise RecordError("a record inside it runs past its end", True)
        if op == MESSAGE:
            msgs.append(read_message(data, p, e))
        elif op in (SCHEMA, CHANNEL):
            other.append((op, data, p, e))
        else:
            raise RecordError(f"it holds a record of type 0x{op:02x}, which chunks cannot "
                              "hold", True)
        p = e
    return msgs, other


@dataclass
class SummaryRecords:
    """What the summary section holds (:func:`read_summary`).

    Parameters
    ----------
    schemas : dict
        Schema id -> ``(name, encoding, data)``.
    channels : dict
        Channel id -> ``(topic, message_encoding, schema_id, metadata)``.
    messages, chunks : int or None
        Message and chunk counts of the statistics record.
    chunk_index : list of ChunkIndexEntry
        By offset.
    attachments, metadata : list of (int, int, str)
        ``(offset, length, name)`` of every attachment / metadata record.
    """

    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    messages: int | None = None
    chunks: int | None = None
    chunk_index: list = field(default_factory=list)
    attachments: list = field(default_factory=list)
    metadata: list = field(default_factory=list)


def read_schema(r: RecordFields) -> tuple[int, tuple[str, str, bytes]]:
    """(id, (name, encoding, data)) of a schema record body."""
    sid, name, enc = r.u16(), r.string(), r.string()
    return sid, (name, enc, r.raw(r.u32()))


def read_channel(r: RecordFields) -> tuple[int, tuple[str, str, int, dict]]:
    """(id, (topic, message_encoding, schema_id, metadata)) of a channel record body."""
    cid, sid, topic, enc = r.u16(), r.u16(), r.string(), r.string()
    return cid, (topic, enc, sid, r.string_map())


def read_summary(buf, p: int, e: int) -> SummaryRecords:
    """The records of the summary section ``buf[p:e]``.

    Parameters
    ----------
    buf : bytes-like
        The file.
    p, e : int
        Start of the summary and of the footer.

    Returns
    -------
    SummaryRecords
        Schemas, channels, statistics and the indexes.

    Raises
    ------
    RecordError
        A record is cut off or unreadable.
    """
    out = SummaryRecords()
    while p < e:
        if p + 9 > e:
            raise RecordError("a record is cut off")
        op, n = buf[p], _U64.unpack_from(buf, p + 1)[0]
        q = p + 9 + n
        if q > e:
            raise RecordError(f"a {RECORD_NAMES.get(op, 'unknown')} record runs past the footer")
        r = RecordFields(buf, p + 9, q)
        if op == SCHEMA:
            sid, sch = read_schema(r)
            out.schemas[sid] = sch
        elif op == CHANNEL:
            cid, ch = read_channel(r)
            out.channels[cid] = ch
        elif op == STATISTICS:
            out.messages = r.u64()
            r.u16(), r.u32(), r.u32(), r.u32()
            out.chunks = r.u32()
        elif op == CHUNK_INDEX:
            t_lo, t_hi, off, length = r.u64(), r.u64(), r.u64(), r.u64()
            out.chunk_index.append(ChunkIndexEntry(t_lo, t_hi, off, length, r.id_map()))
        elif op == ATTACHMENT_INDEX:
            off, length = r.u64(), r.u64()
            r.u64(), r.u64(), r.u64()
            out.attachments.append((off, length, r.string()))
        elif op == METADATA_INDEX:
            off, length = r.u64(), r.u64()
            out.metadata.append((off, length, r.string()))
        p = q
    out.chunk_index.sort(key=lambda c: c.offset)
    return out
