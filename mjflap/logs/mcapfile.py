"""The records of an MCAP file around the compiled chunks.

:class:`McapWriter` writes the magic, header, schemas, channels, attachments
and metadata with the ``mcap`` library's record classes (:mod:`mcap.records`),
then the chunks that :func:`mjflap.logs.encoder.encode_chunk` encoded (chunk
header in front, optionally zstd compressed, CRC32 of the records), and at the
end the data end, the summary (schemas, channels, statistics, chunk /
attachment / metadata indexes), the summary offsets and the footer (MCAP
specification, https://mcap.dev/spec). The files are checked with the
``mcap`` library's readers and with the TypeScript ``@mcap/core`` reader
(tests/js).
"""

from __future__ import annotations

import struct
import time as _time
import zlib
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

__all__ = ["LIBRARY", "MAGIC", "PROFILE", "McapWriter"]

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
