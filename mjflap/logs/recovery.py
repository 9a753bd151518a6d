"""Reading an MCAP file record by record, and recovering what survives damage.

:func:`scan_mcap` walks the records itself (MCAP specification,
https://mcap.dev/spec) instead of through a reader that stops at the first
error:

1. The footer and the summary at the end are read first, when the file ends
   in the magic and the summary's CRC32 checks: the chunk index says where
   every chunk starts and which time range it holds, the statistics how many
   messages there were, the attachment and metadata indexes where those are.
2. The records are then read in order from the start. Every chunk's CRC32
   (when the writer computed one) is checked after decompression, every
   attachment's CRC32 too. A damaged record whose framing (opcode, length) is
   intact is skipped by its length when what follows is a valid record.
   Where the framing itself is broken, reading resumes at the next chunk of
   the chunk index, or without one by resynchronising on record boundaries:
   the next byte offset where a chunk (or attachment) record starts whose
   header is consistent and whose CRC32 checks.
3. Every damaged region that held messages becomes a :class:`LostSpan`: the
   log-time range of the lost messages [s] (exact from the chunk index, the
   damaged chunk's own header or its message index; else bounded by the
   recovered neighbours), how many messages were lost (from the message
   indexes, the per-channel sequence numbers or the statistics) and why, in
   words. Damage that lost no messages (an attachment, the summary) is a
   problem in :attr:`McapScan.problems`.

A writer that was killed leaves a file that ends after its last whole chunk
(no data end, summary or footer): every chunk is recovered and the report
says that nothing after the last message was written.
"""

from __future__ import annotations

import bisect
import mmap
import os
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from mjflap.errors import InputError
from mjflap.logs.mcapfile import (
    ATTACHMENT,
    CHANNEL,
    CHUNK,
    CHUNK_MIN,
    DATA_END,
    FOOTER,
    FOOTER_SIZE,
    HEADER,
    MAGIC,
    MESSAGE,
    MESSAGE_INDEX,
    METADATA,
    RECORD_NAMES,
    SCHEMA,
    ChunkHeader,
    ChunkIndexEntry,
    RecordError,
    RecordFields,
    chunk_messages,
    chunk_records,
    read_channel,
    read_chunk_header,
    read_message,
    read_schema,
    read_summary,
)

__all__ = ["LostSpan", "McapScan", "scan_mcap"]

_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_WINDOW = 1 << 22  # bytes scanned per vectorised resynchronisation step


def _s(t_ns: int | None) -> float | None:
    return None if t_ns is None else t_ns * 1e-9


@dataclass
class LostSpan:
    """A stretch of a log whose messages could not be recovered.

    Parameters
    ----------
    byte_start, byte_end : int
        The damaged bytes ``[byte_start, byte_end)`` (equal where the file
        simply ends: a writer that stopped).
    reason : str
        What is wrong there, in words.
    start_s, end_s : float or None, optional
        With ``exact``: log time of the first and last lost message [s].
        Otherwise exclusive bounds: the recovered messages just before and
        after (None: the file's start, or its end for ``open_end``).
    exact : bool, optional
        Whether ``start_s`` .. ``end_s`` is the lost messages' own time range
        (chunk index, the chunk's header or its message index).
    messages : int or None, optional
        Messages lost (None: unknown, e.g. a cut-off tail without summary).
    chunks : int or None, optional
        Chunks lost (None: unknown).
    open_end : bool, optional
        The file ends in or after this span: whatever the flight held later
        is not in the file.
    """

    byte_start: int
    byte_end: int
    reason: str
    start_s: float | None = None
    end_s: float | None = None
    exact: bool = False
    messages: int | None = None
    chunks: int | None = None
    open_end: bool = False

    def as_dict(self) -> dict:
        """The span, JSON-ready.

        Returns
        -------
        dict
            The fields, plus ``description`` (:meth:`describe`).
        """
        return {"start_s": self.start_s, "end_s": self.end_s, "exact": self.exact,
                "open_end": self.open_end, "messages": self.messages, "chunks": self.chunks,
                "byte_start": self.byte_start, "byte_end": self.byte_end,
                "reason": self.reason, "description": self.describe()}

    def describe(self) -> str:
        """One line: the lost time span [s], how many messages, and why.

        Returns
        -------
        str
            E.g. ``"lost 0.104426-0.125311 s (588 messages in 1 chunk): ..."``.
        """
        def t(x: float | None) -> str:
            return "?" if x is None else f"{x:.6f}"

        if self.exact:
            span = f"lost {t(self.start_s)}-{t(self.end_s)} s"
            if self.open_end:
                span += " and whatever came after it"
        elif self.open_end:
            span = ("lost everything after " + t(self.start_s) + " s" if self.start_s is not None
                    else "lost everything")
        else:
            lo = "the start" if self.start_s is None else f"{t(self.start_s)} s"
            hi = "the end" if self.end_s is None else f"{t(self.end_s)} s"
            span = f"lost the messages between {lo} and {hi}"
        n = "an unknown number of messages" if self.messages is None else \
            f"{self.messages} messages"
        if self.chunks is not None:
            n += f" in {self.chunks} chunk" + ("s" if self.chunks != 1 else "")
        return f"{span} ({n}): {self.reason}"


@dataclass
class McapScan:
    """Everything :func:`scan_mcap` recovered from a file, and what it lost.

    Parameters
    ----------
    size : int
        File size [bytes].
    profile : str, optional
        The header's profile ('' when the header was lost).
    schemas : dict, optional
        Schema id -> ``(name, encoding, data)``.
    channels : dict, optional
        Channel id -> ``(topic, message_encoding, schema_id, metadata)``.
    payloads : dict, optional
        Channel id -> message payloads, in file order.
    logtimes : dict, optional
        Channel id -> message log times [ns], in file order.
    attachments : dict, optional
        Attachment name -> data (only those whose CRC32 checks).
    attachment_problems : dict, optional
        Attachment name -> what is wrong with it (corrupted attachments are
        left out of ``attachments``).
    metadata : dict, optional
        Metadata record name -> its string map.
    chunks : int, optional
        Chunks recovered.
    expected_chunks, expected_messages : int or None, optional
        Chunk and message counts of the summary, when it was read.
    footer : bool, optional
        Whether the footer and summary were read (CRC checked).
    data_end : bool, optional
        Whether the data section's end was reached (the writer finished it).
    lost : list of LostSpan, optional
        Every stretch whose messages are lost.
    problems : list of str, optional
        Every damage found, in words (the lost spans' included).
    damaged_bytes : int, optional
        Bytes in damaged regions.
    """

    size: int
    profile: str = ""
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    payloads: dict = field(default_factory=dict)
    logtimes: dict = field(default_factory=dict)
    attachments: dict = field(default_factory=dict)
    attachment_problems: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    chunks: int = 0
    expected_chunks: int | None = None
    expected_messages: int | None = None
    footer: bool = False
    data_end: bool = False
    lost: list = field(default_factory=list)
    problems: list = field(default_factory=list)
    damaged_bytes: int = 0

    @property
    def complete(self) -> bool:
        """Whether the file is whole: footer and summary read, nothing damaged."""
        return self.footer and self.data_end and not self.problems

    @property
    def messages(self) -> int:
        """Messages recovered."""
        return sum(len(v) for v in self.payloads.values())


class _Scanner:
    def __init__(self, buf, size: int) -> None:
        self.buf = buf
        self.size = size
        self.arr = np.frombuffer(buf, np.uint8) if size else np.zeros(0, np.uint8)
        self.out = McapScan(size=size)
        self.limit = size
        self.summary_ok = False
        self.stats_messages: int | None = None
        self.index: list[ChunkIndexEntry] = []
        self.att_index: list[tuple[int, int, str]] = []
        self.meta_index: list[tuple[int, int, str]] = []
        self.sum_schemas: dict = {}
        self.sum_channels: dict = {}
        self.good: list[tuple[int, int, int, int]] = []  # offset, end, first, last time [ns]
        self.bad_heads: dict[int, ChunkHeader] = {}
        self.regions: list[tuple[int, int, str]] = []
        self.msg_index: dict[int, dict[int, tuple[int, int, int]]] = {}
        self.seqs: dict[int, list[tuple[int, int, int, int]]] = {}
        self.last_chunk: int | None = None
        self.data_end_at: int | None = None

    # ---- small readers ---------------------------------------------------
    def u64(self, p: int) -> int:
        return _U64.unpack_from(self.buf, p)[0]

    def u64s(self, pos: np.ndarray) -> np.ndarray:
        """uint64 at every byte offset in ``pos`` (each + 8 <= size)."""
        if not len(pos):
            return np.zeros(0, np.uint64)
        raw = self.arr[pos[:, None] + np.arange(8)]
        return np.ascontiguousarray(raw).view("<u8")[:, 0]

    # ---- the tail --------------------------------------------------------
    def read_tail(self) -> None:
        buf, size = self.buf, self.size
        f = size - len(MAGIC) - FOOTER_SIZE
        if f < len(MAGIC) or bytes(buf[size - len(MAGIC):size]) != MAGIC:
            return
        if buf[f] != FOOTER or self.u64(f + 1) != 20:
            self.out.problems.append("the file ends in the MCAP magic but without a footer")
            return
        start, offsets, crc = struct.unpack_from("<QQI", buf, f + 9)
        if start == 0:  # a valid file without summary
            self.out.footer = True
            self.limit = f
            return
        if not (len(MAGIC) < start <= f and (offsets == 0 or start <= offsets <= f)):
            self.out.problems.append(f"the footer points outside the file (summary at byte "
                                     f"{start}); the summary is not used")
            return
        if crc and zlib.crc32(buf[start:f + 25]) != crc:
            self.out.problems.append("the summary's CRC32 does not match (it is damaged); its "
                                     "chunk index is not used")
            return
        try:
            summ = read_summary(buf, start, f)
        except RecordError as e:
            self.out.problems.append(f"the summary is unreadable ({e.reason}); not used")
            return
        self.sum_schemas, self.sum_channels = summ.schemas, summ.channels
        self.stats_messages = self.out.expected_messages = summ.messages
        self.out.expected_chunks = summ.chunks
        self.index, self.att_index, self.meta_index = (summ.chunk_index, summ.attachments,
                                                       summ.metadata)
        self.summary_ok = self.out.footer = True
        self.limit = start


    # ---- the records in order -------------------------------------------
    def run(self) -> None:
        buf, size = self.buf, self.size
        if size < len(MAGIC) or bytes(buf[:len(MAGIC)]) != MAGIC:
            if not (size > len(MAGIC) + 9 and buf[len(MAGIC)] == HEADER):
                raise InputError("it does not start with the MCAP magic")
            self.out.problems.append("the MCAP magic at the start of the file is damaged")
        self.read_tail()
        pos = len(MAGIC)
        while pos < self.limit:
            if pos == self.size - len(MAGIC) and bytes(buf[pos:]) == MAGIC:
                break  # the closing magic (met in order when the summary was not used)
            pos = self.record(pos)
        self.finish()

    def record(self, pos: int) -> int:
        buf, limit = self.buf, self.limit
        if pos + 9 > limit:
            return self.lose(pos, f"{limit - pos} bytes at byte {pos} are too few for a record"
                             + ("; the file is cut off" if limit == self.size else ""))
        op, n = buf[pos], self.u64(pos + 1)
        if op not in RECORD_NAMES:
            return self.lose(pos, f"no valid record at byte {pos} (0x{op:02x} is not an MCAP "
                             "record type)")
        end = pos + 9 + n
        name = RECORD_NAMES[op]
        if end > limit:
            if op == CHUNK:
                head = self.chunk_head(pos, tolerant=True)
                if head is not None:
                    self.bad_heads[pos] = head
                    if end > self.size and limit == self.size:
                        return self.lose(pos, f"the file is cut off inside the {head.label()}: "
                                         f"{self.size - pos} of its {end - pos} bytes are there")
            cut = "; the file is cut off" if limit == self.size else ""
            return self.lose(pos, f"the {name} record at byte {pos} claims {n} bytes, past "
                             f"the end of the data{cut}")
        try:
            self.handle(op, pos, end)
        except RecordError as e:
            reason = f"{name} record at byte {pos}: {e.reason}"
            if op == CHUNK and pos in self.bad_heads:
                reason = f"{self.bad_heads[pos].label()}: {e.reason}"
            if e.framing_ok and self.plausible(end):
                self.regions.append((pos, end, reason))
                return end
            return self.lose(pos, reason)
        return end

    def lose(self, pos: int, reason: str) -> int:
        """A damaged region from ``pos`` to where reading can resume."""
        nxt = self.resync(pos + 1)
        self.regions.append((pos, nxt, reason))
        return nxt

    def handle(self, op: int, pos: int, end: int) -> None:
        out, buf = self.out, self.buf
        r = RecordFields(buf, pos + 9, end)
        if op == HEADER:
            out.profile = r.string()
            r.string()
        elif op == SCHEMA:
            sid, sch = read_schema(r)
            out.schemas[sid] = sch
        elif op == CHANNEL:
            cid, ch = read_channel(r)
            out.channels[cid] = ch
        elif op == MESSAGE:
            self.add_messages([read_message(buf, pos, end)])
        elif op == CHUNK:
            self.chunk(pos, end)
        elif op == MESSAGE_INDEX:
            self.message_index(pos, end, self.last_chunk)
        elif op == ATTACHMENT:
            self.attachment(pos, end)
        elif op == METADATA:
            name = r.string()
            out.metadata[name] = r.string_map()
        elif op == DATA_END:
            out.data_end = True
            self.data_end_at = pos
        elif op == FOOTER:
            out.problems.append(f"a footer at byte {pos} is not at the end of the file")
        # summary records met in order (the summary could not be checked): skipped

    def add_messages(self, msgs: list) -> None:
        pay, times = self.out.payloads, self.out.logtimes
        for cid, _, t, data in msgs:
            if cid not in pay:
                pay[cid], times[cid] = [], []
            pay[cid].append(data)
            times[cid].append(t)

    # ---- chunks -----------------------------------------------------------
    def chunk_head(self, p: int, tolerant: bool = False) -> ChunkHeader | None:
        """The chunk header at ``p`` (``tolerant``: None instead of an error,
        and the record may run past the data)."""
        try:
            return read_chunk_header(self.buf, p, self.size, None if tolerant else self.limit)
        except RecordError:
            if tolerant:
                return None
            raise

    def chunk(self, pos: int, end: int) -> None:
        self.last_chunk = None  # a chunk with broken framing owns no message index
        h = self.chunk_head(pos)
        self.last_chunk = pos
        try:
            data, a, b = chunk_records(self.buf, h)
            msgs, other = chunk_messages(data, a, b)
            if any(not (h.t_lo <= t <= h.t_hi) for _, _, t, _ in msgs):
                raise RecordError("message times outside its header's time range", True)
        except RecordError:
            self.bad_heads[pos] = h
            raise
        for op, d, p, e in other:
            r = RecordFields(d, p + 9, e)
            if op == SCHEMA:
                sid, sch = read_schema(r)
                self.out.schemas[sid] = sch
            else:
                cid, ch = read_channel(r)
                self.out.channels[cid] = ch
        self.add_messages(msgs)
        self.out.chunks += 1
        if msgs:
            ts = [t for _, _, t, _ in msgs]
            self.good.append((pos, end, min(ts), max(ts)))
            per: dict[int, list[int]] = {}
            for cid, seq, _, _ in msgs:
                per.setdefault(cid, []).append(seq)
            for cid, s in per.items():
                self.seqs.setdefault(cid, []).append((pos, s[0], s[-1], len(s)))

    def message_index(self, pos: int, end: int, chunk: int | None) -> None:
        r = RecordFields(self.buf, pos + 9, end)
        cid, n = r.u16(), r.u32()
        if n % 16 or pos + 15 + n != end:
            raise RecordError("its entries do not fill it", True)
        if chunk is None or not n:
            return
        times = self.u64s(np.arange(pos + 15, end, 16))
        self.msg_index.setdefault(chunk, {})[cid] = (n // 16, int(times.min()), int(times.max()))

    def attachment(self, pos: int, end: int) -> None:
        r = RecordFields(self.buf, pos + 9, end)
        r.u64(), r.u64()
        name, _ = r.string(), r.string()
        data = r.raw(r.u64())
        crc = r.u32()
        r.done()
        if crc and zlib.crc32(memoryview(self.buf)[pos + 9:end - 4]) != crc:
            self.out.attachment_problems[name] = (f"attachment {name!r} at byte {pos}: CRC32 "
                                                  "mismatch (its data is corrupted)")
            self.out.attachments.pop(name, None)
            return
        self.out.attachments[name] = data
        self.out.attachment_problems.pop(name, None)

    # ---- resynchronisation -----------------------------------------------
    def plausible(self, p: int) -> bool:
        """Whether a valid record (or the end of the data) starts at ``p``."""
        if p in (self.limit, self.size):
            return True
        if p + 9 > self.limit:
            return False
        op, n = self.buf[p], self.u64(p + 1)
        if op not in RECORD_NAMES or p + 9 + n > self.limit:
            return False
        if op == CHUNK:
            return self.chunk_head(p, tolerant=True) is not None
        if op == MESSAGE_INDEX:
            return n >= 6 and (n - 6) % 16 == 0 and _U32.unpack_from(self.buf, p + 11)[0] == n - 6
        return True

    def resync(self, lo: int) -> int:
        """The next offset >= lo where reading can resume: the next chunk of the
        chunk index, or an earlier chunk or attachment whose CRC checks."""
        hi = self.limit
        offs = [c.offset for c in self.index]
        i = bisect.bisect_left(offs, lo)
        if i < len(offs):
            hi = min(hi, offs[i])
        found = self.byte_scan(lo, hi)
        return hi if found is None else found

    def byte_scan(self, lo: int, hi: int) -> int | None:
        arr, size = self.arr, self.size
        for a in range(lo, hi, _WINDOW):
            seg = arr[a:min(hi, a + _WINDOW)]
            cand = np.flatnonzero((seg == CHUNK) | (seg == ATTACHMENT)).astype(np.int64) + a
            cand = cand[cand + CHUNK_MIN <= min(size, self.limit)]
            if not len(cand):
                continue
            n = self.u64s(cand + 1)
            room = (self.limit - cand - 9).astype(np.uint64)
            ok = (n <= room) & (n >= 36)
            chunk = arr[cand] == CHUNK
            clen = self.u64s(cand + 37) & np.uint64(0xFFFFFFFF)
            fits = ok & chunk & ((clen == 0) | (clen == 4))
            fits &= cand + 49 + clen.astype(np.int64) <= size
            rlen = np.zeros(len(cand), np.uint64)
            if fits.any():
                rlen[fits] = self.u64s(cand[fits] + 41 + clen[fits].astype(np.int64))
            ok &= ~chunk | (fits & (n == np.uint64(40) + clen + rlen))
            for p in cand[ok]:
                if self.valid_at(int(p)):
                    return int(p)
        return None

    def valid_at(self, p: int) -> bool:
        """Whether a chunk (CRC checked, or its records parse) or an attachment
        (CRC checked) starts at ``p``."""
        try:
            if self.buf[p] == CHUNK:
                h = self.chunk_head(p)
                data, a, b = chunk_records(self.buf, h)
                if not h.crc:
                    msgs, _ = chunk_messages(data, a, b)
                    return bool(msgs) and all(h.t_lo <= t <= h.t_hi for _, _, t, _ in msgs)
                return True
            end = p + 9 + self.u64(p + 1)
            r = RecordFields(self.buf, p + 9, end)
            r.u64(), r.u64(), r.string(), r.string()
            r.raw(r.u64())
            crc = r.u32()
            r.done()
            return crc != 0 and zlib.crc32(memoryview(self.buf)[p + 9:end - 4]) == crc
        except RecordError:
            return False

    # ---- the report ------------------------------------------------------
    def finish(self) -> None:
        out = self.out
        if self.summary_ok:
            for sid, s in self.sum_schemas.items():
                out.schemas.setdefault(sid, s)
            for cid, c in self.sum_channels.items():
                out.channels.setdefault(cid, c)
            for off, length, name in self.att_index:
                if name not in out.attachments and name not in out.attachment_problems:
                    self.indexed(off, length, ATTACHMENT, self.attachment, f"attachment {name!r}")
            for off, length, name in self.meta_index:
                if name not in out.metadata:
                    self.indexed(off, length, METADATA, self.metadata_at, f"metadata {name!r}")
            out.data_end = True  # the writer finished: a summary follows the data section
        out.problems[:0] = list(out.attachment_problems.values())
        good = {g[0] for g in self.good} | set(self.bad_heads)
        for c in self.index:
            if c.offset not in good and not any(a <= c.offset < b for a, b, _ in self.regions):
                self.regions.append((c.offset, c.end, f"the chunk at byte {c.offset} of the "
                                     "chunk index is not where the index says"))
        spans = [s for s in map(self.span, self.merged()) if s is not None]
        if not out.data_end and not self.regions_reach_end():
            spans.append(self.writer_stopped())
        self.count_with_statistics(spans)
        out.lost = spans
        out.damaged_bytes = sum(b - a for a, b, _ in self.regions)
        out.problems += [s.describe() for s in spans]

    def indexed(self, off: int, length: int, op: int, parse, what: str) -> None:
        if off + length > self.size or length < 9 or self.buf[off] != op \
                or self.u64(off + 1) != length - 9:
            self.out.problems.append(f"{what}: no valid record where the summary puts it "
                                     f"(byte {off}); it is lost")
            return
        try:
            parse(off, off + length)
        except RecordError as e:
            self.out.problems.append(f"{what} at byte {off}: {e.reason}; it is lost")

    def metadata_at(self, pos: int, end: int) -> None:
        r = RecordFields(self.buf, pos + 9, end)
        name = r.string()
        self.out.metadata[name] = r.string_map()

    def merged(self) -> list[tuple[int, int, str]]:
        """The damaged regions, neighbours without a recovered chunk between
        them joined (one loss, one count)."""
        out: list[list] = []
        starts = sorted(g[0] for g in self.good)
        for a, b, why in sorted(self.regions):
            if out:
                i = bisect.bisect_left(starts, out[-1][1])
                if i == len(starts) or starts[i] >= a:  # no recovered chunk in between
                    out[-1][1] = max(out[-1][1], b)
                    out[-1][2] += f"; {why}"
                    continue
            out.append([a, b, why])
        return [tuple(r) for r in out]

    def regions_reach_end(self) -> bool:
        return bool(self.regions) and self.regions[-1][1] >= self.limit

    def writer_stopped(self) -> LostSpan:
        last = max((g[3] for g in self.good), default=None)
        return LostSpan(self.size, self.size, f"the file ends at byte {self.size} after its "
                        "last whole record, without data end, summary or footer: the writer "
                        "stopped (killed or crashed) and nothing later was written",
                        start_s=_s(last), open_end=True)

    def neighbours(self, a: int, b: int) -> tuple[int | None, int | None]:
        """Log times [ns] of the last recovered message before byte a and the
        first one after byte b."""
        before = [g[3] for g in self.good if g[1] <= a]
        after = [g[2] for g in self.good if g[0] >= b]
        return (max(before) if before else None), (min(after) if after else None)

    def span(self, region: tuple[int, int, str]) -> LostSpan | None:
        a, b, reason = region
        open_end = b >= self.limit and not self.out.data_end
        after_data = self.data_end_at is not None and a > self.data_end_at
        if after_data:
            self.out.problems.append(f"the summary after the data section is damaged or cut "
                                     f"off at bytes {a}-{b} ({reason}); no messages lost")
            return None
        prev, nxt = self.neighbours(a, b)
        good = {g[0] for g in self.good}
        if self.summary_ok:
            lost = [c for c in self.index if c.offset < b and c.end > a and c.offset not in good]
            if not lost:
                self.out.problems.append(f"bytes {a}-{b} are damaged ({reason}); no chunk of "
                                         "the chunk index is there: no messages lost")
                return None
            heads = [(c.offset, c.t_lo, c.t_hi) for c in lost]
            for c in lost:  # message indexes the scan did not reach
                if c.offset not in self.msg_index:
                    self.indexes_at(c)
            exact = True
        else:
            heads = [(h.offset, h.t_lo, h.t_hi) for off, h in sorted(self.bad_heads.items())
                     if a <= off < b]
            heads = [x for x in heads if (prev is None or x[1] > prev)
                     and (nxt is None or x[2] < nxt)]  # a header damaged itself: not used
            exact = self.covered([off for off, _, _ in heads], a, b)
        n = self.count(heads, a, b, open_end)
        if n == 0 and not heads:
            self.out.problems.append(f"bytes {a}-{b} are damaged ({reason}); no messages lost")
            return None
        if heads and (exact or open_end):
            times = [x for off, _, _ in heads for x in self.index_times(off)]
            lo = min([t for _, t, _ in heads] + times)
            hi = max([t for _, _, t in heads] + times)
            return LostSpan(a, b, reason, _s(lo), _s(hi), True, n,
                            len(heads) if exact and not open_end else None, open_end)
        return LostSpan(a, b, reason, _s(prev), None if open_end else _s(nxt), False, n,
                        None, open_end)

    def covered(self, offs: list[int], a: int, b: int) -> bool:
        """Whether [a, b) is exactly the chunks at ``offs`` with their message
        index records."""
        p = a
        for off in offs:
            if off != p:
                return False
            p = self.bad_heads[off].end
            while p < b and p + 9 <= self.limit and self.buf[p] == MESSAGE_INDEX \
                    and self.plausible(p):
                p += 9 + self.u64(p + 1)
        return bool(offs) and p >= b

    def indexes_at(self, c: ChunkIndexEntry) -> None:
        for cid, off in c.msg_index.items():
            try:
                if off + 15 > self.limit or self.buf[off] != MESSAGE_INDEX:
                    raise RecordError("not there")
                end = off + 9 + self.u64(off + 1)
                if end > self.limit:
                    raise RecordError("cut off")
                self.message_index(off, end, c.offset)
                got = self.msg_index.get(c.offset, {}).get(cid)
                if got is not None and not (c.t_lo <= got[1] <= got[2] <= c.t_hi):
                    raise RecordError("times outside the chunk")
            except RecordError:
                self.msg_index.get(c.offset, {}).pop(cid, None)
                self.msg_index.setdefault(c.offset, {})[-1] = (0, 0, 0)  # incomplete

    def index_times(self, off: int) -> list[int]:
        idx = self.msg_index.get(off, {})
        return [x for cid, (n, lo, hi) in idx.items() if cid >= 0 and n for x in (lo, hi)]

    def count(self, heads: list, a: int, b: int, open_end: bool) -> int | None:
        """Messages lost in [a, b): from the lost chunks' message indexes, else
        from the gaps in the per-channel sequence numbers."""
        if heads and all(off in self.msg_index and -1 not in self.msg_index[off]
                         for off, _, _ in heads) and not open_end:
            return sum(n for off, _, _ in heads for n, _, _ in self.msg_index[off].values())
        if open_end:
            return None
        total = 0
        for ranges in self.seqs.values():
            if any(last - first + 1 != k for _, first, last, k in ranges):
                return None  # sequence numbers not consecutive: no count from them
            before = [r for r in ranges if r[0] < a]
            after = [r for r in ranges if r[0] >= b]
            if not after:
                return None
            last = before[-1][2] if before else (-1 if self.out.profile == "mjflap" else None)
            if last is None or after[0][1] <= last:
                return None
            total += after[0][1] - last - 1
        return total if self.seqs else None

    def count_with_statistics(self, spans: list[LostSpan]) -> None:
        """Fill in the one unknown count from the summary's statistics; say so
        where the counts disagree."""
        if self.stats_messages is None:
            return
        missing = self.stats_messages - self.out.messages
        unknown = [s for s in spans if s.messages is None]
        known = sum(s.messages for s in spans if s.messages is not None)
        if len(unknown) == 1 and missing - known >= 0:
            unknown[0].messages = missing - known
        elif not unknown and missing != known:
            self.out.problems.append(f"the statistics count {self.stats_messages} messages: "
                                     f"{self.out.messages} recovered and {known} counted as "
                                     f"lost leave {missing - known} unaccounted for")


def scan_mcap(path: str | os.PathLike) -> McapScan:
    """Every record that can be recovered from an MCAP file, and what was lost.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    McapScan
        Schemas, channels, messages, attachments, metadata, and the lost
        spans and problems in words.

    Raises
    ------
    InputError
        The file cannot be read or is not MCAP (no magic and no header).
    """
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
    except OSError as e:
        raise InputError(f"{str(path)!r}: cannot read it ({e.strerror or e})") from None
    s = _Scanner(buf, size)
    try:
        s.run()
    except InputError as e:
        raise InputError(f"{str(path)!r} is not a readable MCAP file ({e})") from None
    out = s.out
    del s
    if isinstance(buf, mmap.mmap):
        try:
            buf.close()
        except BufferError:  # pragma: no cover - a view still alive: closed when collected
            pass
    return out
