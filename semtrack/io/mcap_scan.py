"""A tolerant, data-only walk of an MCAP file's records (semtrack recordings and ROS 2 bags alike).

``scan_mcap`` never uses the summary section to find data: it walks the records in file order
itself, so a truncated file yields every complete chunk; chunk CRCs are checked and a damaged
chunk is skipped and reported, with a resynchronisation on the next valid chunk if the damage hit
a record length. What it recovers comes back as raw records (``RawSchema``, ``RawChannel``,
``RawMessage``) in a ``ScanResult``, with a report of what was lost; decoding the messages is the
reader's job (``semtrack.io.mcap_reader``, ``semtrack.io.ros2``).
"""

from __future__ import annotations

import io
import mmap
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TypedDict

from ..errors import ReplayError

MAGIC = b"\x89MCAP0\r\n"

#: Largest chunk (uncompressed) and attachment a reader accepts, bytes.
MAX_CHUNK_BYTES = 512 * 2**20

#: What a reader reads: a path or the bytes of a file.
Source = str | os.PathLike[str] | bytes | bytearray | memoryview
#: The bytes a record is parsed from.
Buffer = bytes | mmap.mmap | memoryview
#: The whole file a scan walks: in memory or mapped (``bytes.find`` / ``mmap.find`` search it).
FileBuffer = bytes | mmap.mmap


class _Bad(Exception):
    """A record's bytes do not parse."""


class _Cur:
    """Bounds-checked little-endian reads from ``buf[pos:end]``."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: Buffer, pos: int = 0, end: int | None = None):
        self.buf, self.pos, self.end = buf, pos, len(buf) if end is None else end

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise _Bad(f"record field runs past its record ({n} bytes at {self.pos})")
        b = self.buf[self.pos : self.pos + n]
        self.pos += n
        return bytes(b)

    def u16(self) -> int:
        return struct.unpack("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        try:
            return self.take(self.u32()).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise _Bad(f"string is not UTF-8 ({exc})") from None

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        if end > self.end:
            raise _Bad("map runs past its record")
        out = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        return out

    @property
    def left(self) -> int:
        return self.end - self.pos


@dataclass
class RawSchema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class RawChannel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class RawMessage:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


class Damage(TypedDict):
    """One damaged record of a scan: where it starts, how long it claims to be, what and why."""

    offset: int
    bytes: int
    record: str
    reason: str


class _ScanReportBase(TypedDict):
    file_bytes: int
    chunks_read: int
    chunks_damaged: int
    damaged: list[Damage]  # the first hundred
    truncated: bool
    bytes_unreadable: int
    footer_reached: bool  # the walk reached the footer
    complete: bool  # the footer reached and nothing lost: no damaged chunk, record or byte, no message missing
    summary_schemas_used: int


class ScanReport(_ScanReportBase, total=False):
    """What a scan read and lost; the keys below are present only where they apply."""

    damaged_records: int
    attachments_damaged: list[str]
    messages_read: int
    messages_expected: int
    messages_lost: int
    messages_lost_estimate: int


def _new_report(file_bytes: int) -> ScanReport:
    return {
        "file_bytes": file_bytes,
        "chunks_read": 0,
        "chunks_damaged": 0,
        "damaged": [],
        "truncated": False,
        "bytes_unreadable": 0,
        "footer_reached": False,
        "complete": False,
        "summary_schemas_used": 0,
    }


@dataclass
class ScanResult:
    """Everything a file-order walk of an MCAP file recovered, and what it could not."""

    profile: str = ""
    library: str = ""
    schemas: dict[int, RawSchema] = field(default_factory=dict)
    channels: dict[int, RawChannel] = field(default_factory=dict)
    messages: list[RawMessage] = field(default_factory=list)
    attachments: dict[str, bytes] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    report: ScanReport = field(default_factory=lambda: _new_report(0))

    def topic_channels(self) -> dict[str, RawChannel]:
        out: dict[str, RawChannel] = {}
        for c in sorted(self.channels.values(), key=lambda c: c.id):
            out.setdefault(c.topic, c)
        return out


_KNOWN = {0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0A, 0x0B, 0x0C, 0x0D, 0x0E, 0x0F}


def _decompress(comp: str, data: bytes, size: int) -> bytes:
    if size > MAX_CHUNK_BYTES:
        raise _Bad(f"chunk claims {size} uncompressed bytes (limit {MAX_CHUNK_BYTES})")
    if comp == "":
        out = data
    elif comp == "zstd":
        import zstandard

        # A stream reader bounds the output by the size the chunk claims, whatever the frame says.
        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True) as r:
            out = r.read(size + 1)
    elif comp == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
    else:
        raise _Bad(f"unsupported chunk compression {comp!r}")
    if len(out) != size:
        raise _Bad(f"chunk decompressed to {len(out)} bytes, header says {size}")
    return out


def _parse_chunk(body: Buffer, validate_crcs: bool) -> tuple[bytes, bool]:
    """A chunk's decompressed records section (CRC checked) and whether it carried a CRC."""
    c = _Cur(body)
    c.u64(), c.u64()  # message start / end time (not trusted)
    size = c.u64()
    crc = c.u32()
    comp = c.string()
    n = c.u64()
    data = c.take(n)
    raw = _decompress(comp, data, size)
    if validate_crcs and crc != 0 and zlib.crc32(raw) != crc:
        raise _Bad(f"chunk CRC mismatch (stored {crc:#010x}, computed {zlib.crc32(raw):#010x})")
    return raw, crc != 0


def _records(buf: bytes) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each record of a chunk's records section; raises _Bad on overrun."""
    pos, n = 0, len(buf)
    while pos < n:
        if n - pos < 9:
            raise _Bad("chunk records end mid-record")
        op = buf[pos]
        length = struct.unpack_from("<Q", buf, pos + 1)[0]
        end = pos + 9 + length
        if end > n:
            raise _Bad("chunk record runs past the chunk")
        yield op, buf[pos + 9 : end]
        pos = end


def _schema(body: Buffer) -> RawSchema:
    c = _Cur(body)
    sid = c.u16()
    name = c.string()
    enc = c.string()
    data = c.take(c.u32())
    return RawSchema(sid, name, enc, data)


def _channel(body: Buffer) -> RawChannel:
    c = _Cur(body)
    cid, sid = c.u16(), c.u16()
    topic = c.string()
    enc = c.string()
    meta = c.string_map()
    return RawChannel(cid, sid, topic, enc, meta)


#: Log times at or above this (2^63 ns, year 2262) are damage, not time.
_MAX_TIME = 2**63


def _message(body: Buffer) -> RawMessage:
    if len(body) < 22:
        raise _Bad("message record shorter than its header")
    cid, seq, lt, pt = struct.unpack_from("<HIQQ", body, 0)
    if lt >= _MAX_TIME:
        raise _Bad(f"message log time {lt} ns is out of range")
    return RawMessage(cid, seq, lt, min(pt, _MAX_TIME - 1), bytes(body[22:]))


def _attachment(body: Buffer, validate_crcs: bool) -> tuple[str, str, bytes]:
    c = _Cur(body)
    c.u64(), c.u64()
    name = c.string()
    media = c.string()
    data = c.take(c.u64())
    crc = c.u32()
    if validate_crcs and crc != 0 and zlib.crc32(bytes(body[: c.pos - 4])) != crc:
        raise _Bad(f"attachment {name!r} CRC mismatch")
    return name, media, data


def _statistics(body: Buffer) -> dict[str, int]:
    c = _Cur(body)
    msg_count = c.u64()
    c.u16(), c.u32(), c.u32(), c.u32()
    chunk_count = c.u32()
    return {"message_count": msg_count, "chunk_count": chunk_count}


def _find_next_chunk(buf: FileBuffer, start: int, n: int, validate_crcs: bool) -> int | None:
    """Offset of the next record at or after ``start`` that is a chunk parsing cleanly (with a
    matching CRC), or None. Used to resynchronise after a damaged record length."""
    pos = start
    while True:
        pos = buf.find(b"\x06", pos, n - 9)
        if pos < 0:
            return None
        length = struct.unpack_from("<Q", buf, pos + 1)[0]
        if 40 <= length <= n - pos - 9 and length <= MAX_CHUNK_BYTES:
            try:
                _, had_crc = _parse_chunk(buf[pos + 9 : pos + 9 + length], validate_crcs)
                if had_crc or not validate_crcs:
                    return pos
            except Exception:
                pass
        pos += 1


def scan_mcap(source: Source, validate_crcs: bool = True, resync: bool = True) -> ScanResult:
    """Walk an MCAP file's records in file order and recover what is intact.

    ``source`` is a path or bytes. Never raises on damage after the magic: a truncated tail, a chunk
    that fails to decompress or whose CRC does not match, a record that does not parse are skipped
    and described in ``result.report``. Raises ReplayError if the source is not MCAP at all.
    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        return _scan(bytes(source), "<bytes>", validate_crcs, resync)
    where = str(source)
    try:
        f = open(source, "rb")
    except OSError as exc:
        raise ReplayError(f"{where}: cannot open ({exc.strerror or exc})") from None
    try:
        try:
            size = os.fstat(f.fileno()).st_size
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
        except (OSError, ValueError) as exc:
            raise ReplayError(f"{where}: cannot read ({exc})") from None
        try:
            return _scan(buf, where, validate_crcs, resync)
        finally:
            if isinstance(buf, mmap.mmap):
                buf.close()
    finally:
        f.close()


def _scan(buf: FileBuffer, where: str, validate_crcs: bool, resync: bool) -> ScanResult:
    if len(buf) < 8 or bytes(buf[:8]) != MAGIC:
        raise ReplayError(f"{where}: not an MCAP file (missing the MCAP magic bytes)")
    scanner = _Scanner(buf, validate_crcs, resync)
    scanner.walk()
    return scanner.finish()


class _Scanner:
    """The state of one file-order walk: what was recovered so far and the damage report."""

    def __init__(self, buf: FileBuffer, validate_crcs: bool, resync: bool) -> None:
        self.buf, self.n = buf, len(buf)
        self.validate_crcs, self.resync = validate_crcs, resync
        self.res = ScanResult()
        self.rep = _new_report(self.n)
        self.res.report = self.rep
        self.in_summary = False
        self.summary_schemas: dict[int, RawSchema] = {}
        self.summary_channels: dict[int, RawChannel] = {}
        self.stats: dict[str, int] | None = None
        self.good_chunk_bytes = 0

    def damage(self, at: int, length: int, what: str, reason: str) -> None:
        rep = self.rep
        rep["damaged_records"] = rep.get("damaged_records", 0) + 1
        if len(rep["damaged"]) < 100:  # the first hundred in detail, all counted
            rep["damaged"].append({"offset": at, "bytes": length, "record": what, "reason": reason})

    def walk(self) -> None:
        """Every record from the magic to the footer (or to where the file stops making sense)."""
        buf, n, pos = self.buf, self.n, 8
        while pos < n:
            if n - pos < 9:
                self.rep["truncated"] = True
                self.rep["bytes_unreadable"] += n - pos
                return
            op = buf[pos]
            length = struct.unpack_from("<Q", buf, pos + 1)[0]
            end = pos + 9 + length
            if (op not in _KNOWN and op < 0x80) or end > n:
                nxt = self._resynchronise(pos, op, end)
                if nxt is None:
                    return
                pos = nxt
                continue
            if self._record(op, pos, end):
                return
            pos = end

    def _resynchronise(self, pos: int, op: int, end: int) -> int | None:
        """After a record header that cannot be right: the offset of the next valid chunk, or None
        (with the rest of the file reported unreadable)."""
        n, rep = self.n, self.rep
        can_resync = self.resync and not self.in_summary
        nxt = _find_next_chunk(self.buf, pos + 1, n, self.validate_crcs) if can_resync else None
        if nxt is None:
            # The rest cannot be read: a cut file (the usual case) or damage we cannot skip.
            rep["truncated"] = True
            rep["bytes_unreadable"] += n - pos
            if op in _KNOWN and end > n:
                self.damage(pos, n - pos, _opname(op), "record cut off by the end of the file")
            else:
                self.damage(pos, n - pos, f"opcode {op:#04x}", "unreadable record header; no valid chunk after it")
            return None
        self.damage(pos, nxt - pos, f"opcode {op:#04x}", "damaged record header; resynchronised on the next chunk")
        rep["bytes_unreadable"] += nxt - pos
        rep["chunks_damaged"] += 1
        return nxt

    def _record(self, op: int, pos: int, end: int) -> bool:
        """Read the record at ``pos``; True at the footer (the end of the walk)."""
        res = self.res
        body = self.buf[pos + 9 : end]
        try:
            if op == 0x06:
                self._chunk(body, pos, end)
            elif op == 0x05:
                res.messages.append(_message(body))
            elif op == 0x03:
                s = _schema(body)
                (self.summary_schemas if self.in_summary else res.schemas).setdefault(s.id, s)
            elif op == 0x04:
                ch = _channel(body)
                (self.summary_channels if self.in_summary else res.channels).setdefault(ch.id, ch)
            elif op == 0x01:
                c = _Cur(body)
                res.profile, res.library = c.string(), c.string()
            elif op == 0x09:
                try:
                    name, _media, data = _attachment(body, self.validate_crcs)
                    res.attachments.setdefault(name, data)
                except _Bad as exc:
                    self.damage(pos, end - pos, "attachment", str(exc))
                    self.rep.setdefault("attachments_damaged", []).append(str(exc))
            elif op == 0x0C:
                c = _Cur(body)
                name = c.string()
                res.metadata.setdefault(name, c.string_map())
            elif op == 0x0B:
                self.stats = _statistics(body)
            elif op == 0x0F:
                self.in_summary = True
            elif op == 0x02:
                self.rep["footer_reached"] = True
                return True
        except _Bad as exc:
            self.damage(pos, end - pos, _opname(op), str(exc))
        return False

    def _chunk(self, body: Buffer, pos: int, end: int) -> None:
        """A chunk's schemas, channels and messages; a chunk that does not decompress or check is
        skipped and reported."""
        rep, res = self.rep, self.res
        try:
            raw, _ = _parse_chunk(body, self.validate_crcs)
        except Exception as exc:  # zstd errors, CRC mismatch, bad header fields
            rep["chunks_damaged"] += 1
            rep["bytes_unreadable"] += end - pos
            self.damage(pos, end - pos, "chunk", str(exc) or type(exc).__name__)
            return
        inner: list[tuple[int, bytes]] = []
        try:
            for rec in _records(raw):
                inner.append(rec)
        except _Bad as exc:
            # Only possible when no CRC vouched for the chunk: keep the records before the
            # damage (a CRC-checked chunk never gets here).
            rep["chunks_damaged"] += 1
            self.damage(pos, end - pos, "chunk", f"{exc}; {len(inner)} records before it kept")
        rep["chunks_read"] += 1
        self.good_chunk_bytes += end - pos
        for iop, ibody in inner:
            try:
                if iop == 0x05:
                    res.messages.append(_message(ibody))
                elif iop == 0x03:
                    s = _schema(ibody)
                    res.schemas.setdefault(s.id, s)
                elif iop == 0x04:
                    ch = _channel(ibody)
                    res.channels.setdefault(ch.id, ch)
            except _Bad as exc:  # cannot happen with a good CRC; possible without one
                self.damage(pos, end - pos, f"{_opname(iop)} in chunk", str(exc))

    def finish(self) -> ScanResult:
        """Fill in from the summary what damaged chunks took away, and count what was lost."""
        res, rep = self.res, self.rep
        # Schemas and channels repeated in the summary fill what damaged chunks took away.
        for sid, s in self.summary_schemas.items():
            if sid not in res.schemas:
                res.schemas[sid] = s
                rep["summary_schemas_used"] += 1
        for cid, ch in self.summary_channels.items():
            res.channels.setdefault(cid, ch)
        rep["messages_read"] = len(res.messages)
        stats = self.stats
        if stats is not None and rep["footer_reached"]:
            rep["messages_expected"] = stats["message_count"]
            rep["messages_lost"] = max(0, stats["message_count"] - len(res.messages))
        elif res.messages and self.good_chunk_bytes:
            per = self.good_chunk_bytes / len(res.messages)
            rep["messages_lost_estimate"] = int(round(rep["bytes_unreadable"] / per)) if rep["bytes_unreadable"] else 0
        rep["complete"] = is_complete(rep)
        return res


def is_complete(rep: object) -> bool:
    """Whether a scan report says the file was read whole: the walk reached the footer and nothing
    was lost (no damaged chunk, record, attachment or byte, no message missing or estimated lost)."""
    if not isinstance(rep, dict):
        return False
    lost = ("chunks_damaged", "bytes_unreadable", "damaged_records", "messages_lost", "messages_lost_estimate")
    return (
        bool(rep.get("footer_reached"))
        and not rep.get("truncated")
        and not rep.get("damaged")
        and not rep.get("attachments_damaged")
        and all(not rep.get(k) for k in lost)
    )


def _opname(op: int) -> str:
    try:
        from mcap.opcode import Opcode

        return Opcode(op).name.lower()
    except ValueError:
        return f"opcode {op:#04x}"
