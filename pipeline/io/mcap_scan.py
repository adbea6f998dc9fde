"""Scanning MCAP logs: a validating record scanner that also recovers what precedes damage.

The scanner walks the file's data section record by record, in file order, without the
summary or the chunk index (which is what makes ``--recover`` possible and the common case
fast); inside a complete chunk, the MessageIndex records that follow it locate the messages
where they explain the chunk's records exactly (:func:`_indexed_starts`), else the chunk's
records are walked one by one too:

- the leading and trailing magic, every record's length against the bytes left and a sane
  limit (:data:`MAX_RECORD_BYTES`, checked *before* anything is read or decompressed, so a
  hostile chunk header cannot exhaust memory), every chunk's ``uncompressed_crc``, the data
  section CRC and the summary CRC (where the writer stored them) are validated;
- in strict mode the data section must end in a DataEnd record, the footer and the trailing
  magic must be intact and the summary's message count (Statistics record) must equal the
  number of messages read, so a record whose opcode was damaged cannot vanish silently;
- in recover mode the walk stops at the first damage and keeps every complete message before
  it (a truncated chunk is decompressed as far as it goes, its complete records kept); a
  complete chunk whose CRC fails is dropped and the walk goes on after it. :class:`Damage`
  says where and what. The summary's Statistics record (when readable) is read in both modes,
  so a recovered file still says how many messages, per channel, it could not salvage
  (:meth:`McapScan.lost_by_channel`) even when the damaged record was skipped as unknown.

Every exception the bytes can provoke (struct, zstd, lz4, UTF-8, ...) is caught here, at the
reading boundary, and re-raised as :class:`pipeline.errors.IngestError` naming the file. The
scanner yields raw payloads per channel (:class:`Batch`); :mod:`pipeline.io.mcap_decode` turns
them into columns (docs/ingest.md).
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt

from pipeline.errors import IngestError

MAGIC = b"\x89MCAP0\r\n"
#: Largest record (or decompressed chunk) accepted [bytes]; larger lengths are treated as damage.
MAX_RECORD_BYTES = 256 * 1024 * 1024
#: zstd chunks are inflated this many bytes at a time, up to their declared size [bytes]
_INFLATE_STEP = 1 << 20

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
_KNOWN_OPS = frozenset(range(0x01, 0x10))

_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class _Bad(Exception):
    """Internal: damage found while scanning (turned into IngestError or Damage)."""


@dataclass(frozen=True)
class Schema:
    """An MCAP schema record."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    """An MCAP channel record, with its schema (None for schema id 0)."""

    id: int
    topic: str
    message_encoding: str
    schema: Schema | None


@dataclass(frozen=True)
class Damage:
    """Where a damaged file stops being readable.

    Attributes:
        offset: byte offset at which the damage was found [bytes].
        size: file size [bytes].
        what: plain-words description.
    """

    offset: int
    size: int
    what: str

    @property
    def lost_fraction(self) -> float:
        """Fraction of the file's bytes from the damage on (upper bound of the data lost)."""
        return (self.size - self.offset) / self.size if self.size else 1.0


@dataclass
class Batch:
    """The messages of one chunk (or of a run of unchunked messages), grouped by channel id.

    ``messages[channel_id] = (log_times [ns], payloads)``, both in file order.
    """

    messages: dict[int, tuple[list[int], list[bytes]]] = field(default_factory=dict)

    def count(self) -> int:
        """Number of messages in the batch."""
        return sum(len(v[0]) for v in self.messages.values())


# --------------------------------------------------------------------------------------------
# Primitive parsing
# --------------------------------------------------------------------------------------------


def _string(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise _Bad("string runs past its record")
    return bytes(buf[pos + 4 : end]).decode("utf-8"), end


def _parse_schema(buf: bytes | memoryview) -> Schema:
    (sid,) = _U16.unpack_from(buf, 0)
    name, pos = _string(buf, 2)
    enc, pos = _string(buf, pos)
    (n,) = _U32.unpack_from(buf, pos)
    if pos + 4 + n > len(buf):
        raise _Bad("schema data runs past its record")
    return Schema(sid, name, enc, bytes(buf[pos + 4 : pos + 4 + n]))


def _parse_channel(
    buf: bytes | memoryview, schemas: dict[int, Schema]
) -> tuple[int, int, str, str]:
    cid, sid = struct.unpack_from("<HH", buf, 0)
    topic, pos = _string(buf, 4)
    enc, pos = _string(buf, pos)
    if sid != 0 and sid not in schemas:
        raise _Bad(f"channel {topic!r} refers to unknown schema id {sid}")
    return cid, sid, topic, enc


def _zstd_whole(data: bytes, size: int) -> bytes | None:
    """A zstd chunk decompressed in one call when its frame header declares exactly the
    chunk's ``size`` (so the one buffer allocated is the size already checked, and a frame
    that would inflate beyond it fails): the bytes the piecewise read gives, without its
    copies. None for anything else (no or another declared size, an error, another length):
    the piecewise read then decides, with its own errors."""
    import zstandard

    try:
        if zstandard.frame_content_size(data) != size:
            return None
        out: bytes = zstandard.ZstdDecompressor().decompress(data)
    except zstandard.ZstdError:
        return None
    return out if len(out) == size else None


def _decompress(compression: str, data: bytes, size: int, partial: bool) -> bytes:
    """Decompress a chunk's records; never produces more than ``size`` bytes."""
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        whole = None if partial else _zstd_whole(data, size)
        if whole is not None:
            return whole
        # Read at most size + 1 bytes, a piece at a time: a small chunk whose data inflates
        # far beyond its header's claim (a decompression bomb) is refused, never inflated.
        reader = zstandard.ZstdDecompressor().stream_reader(data)
        parts: list[bytes] = []
        got = 0
        while got <= size:
            piece = reader.read(min(_INFLATE_STEP, size + 1 - got))
            if not piece:
                break
            parts.append(piece)
            got += len(piece)
        out: bytes = b"".join(parts)
    elif compression == "lz4":
        import lz4.frame

        dec = lz4.frame.LZ4FrameDecompressor()
        out = dec.decompress(data, max_length=size + 1)
    else:
        raise _Bad(f"unsupported chunk compression {compression!r}")
    if len(out) > size or (not partial and len(out) != size):
        raise _Bad(f"chunk decompresses to {len(out)} bytes, header says {size}")
    return out


def _peek_message_index(f: BinaryIO, pos: int, size: int) -> IntArray | None:
    """The message offsets listed by the MessageIndex records that follow a chunk at ``pos``.

    A hint only, for :func:`_indexed_starts`: read ahead without validating anything (the walk
    reads and checks these records in turn) and ``f`` put back at ``pos``; None when no
    MessageIndex follows or one is malformed.
    """
    parts: list[IntArray] = []
    at = pos
    try:
        while at + 9 <= size:
            head = f.read(9)
            if len(head) < 9:
                break
            op, length = _REC.unpack(head)
            if op != OP_MESSAGE_INDEX or length > min(MAX_RECORD_BYTES, size - at - 9):
                break
            body = f.read(length)
            at += 9 + length
            if len(body) != length or length < 6:
                return None
            (n,) = _U32.unpack_from(body, 2)
            if n % 16 or 6 + n > length:
                return None
            pairs = np.frombuffer(body, "<u8", count=n // 8, offset=6)
            offsets = pairs[1::2]
            if offsets.size and int(offsets.max()) > MAX_RECORD_BYTES:
                return None
            parts.append(offsets.astype(np.int64))
    except OSError:
        return None
    finally:
        f.seek(pos)
    return np.concatenate(parts) if parts else None


def _gap_records(
    data: bytes, a: int, b: int, messages: list[int], definitions: list[tuple[int, int, int]]
) -> bool:
    """Walk the records of ``data[a:b]`` (a stretch the index does not list), noting message
    starts and ``(opcode, start, stop)`` of schema and channel records; False when they do
    not tile the stretch exactly or one would stop the walk (:meth:`McapScan._walk_records`)."""
    pos = a
    while pos < b:
        if pos + 9 > b:
            return False
        op, length = _REC.unpack_from(data, pos)
        stop = pos + 9 + length
        if stop > b:
            return False
        if op == OP_MESSAGE:
            messages.append(pos)
        elif op in (OP_SCHEMA, OP_CHANNEL):
            definitions.append((op, pos, stop))
        elif op not in _KNOWN_OPS and op < 0x80:
            return False
        pos = stop
    return True


def _indexed_starts(
    data: bytes, index: IntArray
) -> tuple[IntArray, list[tuple[int, int, int]]] | None:
    """Message starts of a complete decompressed chunk from its MessageIndex offsets.

    The offsets, sorted, are taken only where they are the walk's own result: each is a
    Message record whose end is the next one's start, and every stretch between them (or
    before the first, after the last) is walked record by record (:func:`_gap_records`) and
    ends exactly where the next listed message starts; the records then tile the chunk from
    byte 0 to its end just as the walk steps through them. Returns the message starts (in
    file order, unlisted ones found in the stretches included) and the schema and channel
    records met, or None for anything else (a stale, partial or damaged index, a record the
    walk would stop at), which the walk then handles as always.
    """
    end = len(data)
    at = np.sort(index)  # a repeated offset fails the tiling below
    if at.size == 0 or int(at[0]) < 0 or int(at[-1]) + 9 > end:
        return None
    u8 = np.frombuffer(data, np.uint8)
    if not bool((u8[at] == OP_MESSAGE).all()):
        return None
    length = np.ascontiguousarray(u8[at[:, None] + np.arange(1, 9)]).view("<u8").ravel()
    if int(length.max()) > end:
        return None
    stop = at + 9 + length.astype(np.int64)
    nxt = np.append(at[1:], end)
    if bool((stop > nxt).any()):
        return None
    holes = [(0, int(at[0]))] if at[0] > 0 else []
    holes += [(int(stop[g]), int(nxt[g])) for g in np.flatnonzero(stop < nxt)]
    messages: list[int] = []
    definitions: list[tuple[int, int, int]] = []
    for a, b in holes:
        if not _gap_records(data, a, b, messages, definitions):
            return None
    if messages:
        at = np.sort(np.concatenate([at, np.asarray(messages, dtype=np.int64)]))
    return at, definitions


# --------------------------------------------------------------------------------------------
# The scanner
# --------------------------------------------------------------------------------------------


class ScanTotals:
    """What a scan yielded against what its summary lists, for :class:`McapScan` and a
    rosbag2 directory's scan (:mod:`pipeline.io.rosbag2`): the subclass keeps
    ``n_messages``, ``channel_counts`` (channel id -> messages yielded) and the summary's
    ``summary_message_count`` and ``summary_channel_counts`` (None where it has none)."""

    n_messages: int
    channel_counts: dict[int, int]
    summary_message_count: int | None
    summary_channel_counts: dict[int, int] | None

    @property
    def n_missing(self) -> int:
        """Messages the summary lists but the scan did not yield (0 without a summary)."""
        if self.summary_message_count is None:
            return 0
        return max(0, self.summary_message_count - self.n_messages)

    def lost_by_channel(self) -> dict[int, int]:
        """Channel id -> messages the summary's channel statistics list but the scan did not
        yield (only channels with a loss; empty without per-channel statistics)."""
        listed, got = self.summary_channel_counts, self.channel_counts
        if not listed:
            return {}
        return {c: n - got.get(c, 0) for c, n in sorted(listed.items()) if n > got.get(c, 0)}


class McapScan(ScanTotals):
    """Validating scan of one MCAP file's data section, yielding :class:`Batch` per chunk.

    Use as an iterator; ``channels`` fills as channel records are met. After iteration,
    ``n_messages`` holds the number of messages yielded, ``damage`` the damage met in recover
    mode (None when the file is intact) and ``summary_message_count`` the count stored in the
    summary's Statistics record (None when absent or unreadable).

    Args:
        path: the MCAP file.
        recover: keep what precedes damage instead of raising.

    Raises:
        IngestError: "<file>: <what>" for any damage (strict mode) or a file that is not MCAP
            at all (both modes).
    """

    def __init__(self, path: str | Path, recover: bool = False) -> None:
        self.path = Path(path)
        self.recover = recover
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.n_messages = 0
        self.n_chunks_dropped = 0
        self.damage: Damage | None = None
        self.summary_message_count: int | None = None
        #: the summary's per-channel message counts (None when absent or unreadable)
        self.summary_channel_counts: dict[int, int] | None = None
        #: messages yielded per channel id
        self.channel_counts: dict[int, int] = {}
        #: byte offsets of the chunks dropped in recover mode (bad CRC, failing decompression)
        self.dropped_offsets: list[int] = []
        self.size = 0
        self._rec_start = 0
        #: channel ids whose Channel record the data section held before their first message
        self._defined: set[int] = set()
        #: recover mode: the first message on a channel known only from the summary (a strict
        #: scan refuses it: e.g. chunks swapped so a channel's messages precede its definition)
        self.undefined_use: Damage | None = None

    def first_damage(self) -> Damage | None:
        """The first damage a strict scan refuses: the stop point, a dropped chunk or a
        summary count the data section does not match (None for an intact file)."""
        found: list[Damage] = []
        if self.damage is not None:
            found.append(self.damage)
        if self.undefined_use is not None:
            found.append(self.undefined_use)
        if self.dropped_offsets:
            n = len(self.dropped_offsets)
            found.append(
                Damage(
                    self.dropped_offsets[0],
                    self.size,
                    f"{n} chunk(s) damaged (bad CRC or failing decompression), dropped",
                )
            )
        if not found and self.n_missing:
            found.append(
                Damage(
                    len(MAGIC),
                    self.size,
                    f"summary lists {self.summary_message_count} messages but the data "
                    f"section holds {self.n_messages} (a damaged record was skipped)",
                )
            )
        return min(found, key=lambda d: d.offset) if found else None

    # -- public -------------------------------------------------------------------------------

    def __iter__(self) -> Iterator[Batch]:
        name = self.path.name
        try:
            f = open(self.path, "rb")  # noqa: SIM115 - closed in finally
        except OSError as err:
            raise IngestError(f"{self.path}: cannot open: {err.strerror or err}") from err
        try:
            self.size = self.path.stat().st_size
            if self.size == 0:
                raise IngestError(f"{name}: empty file (not an MCAP log)")
            head = f.read(len(MAGIC))
            if head != MAGIC:
                raise IngestError(f"{name}: not an MCAP file (bad magic at offset 0)")
            if self.recover:
                self._preload_definitions(f)
                f.seek(len(MAGIC))
            yield from self._walk(f)
        finally:
            f.close()

    # -- internals ----------------------------------------------------------------------------

    def _preload_definitions(self, f: BinaryIO) -> None:
        """Recover mode: schemas and channels from an intact summary, if there is one.

        A damaged chunk may hold the only data-section copy of a channel record; the summary's
        copy keeps the later chunks of that channel readable. Best effort: any inconsistency
        and the summary is ignored.
        """
        tail = len(MAGIC) + 9 + 20
        if self.size < 2 * len(MAGIC) + tail:
            return
        try:
            f.seek(self.size - tail)
            foot = f.read(tail)
            if foot[-len(MAGIC) :] != MAGIC or foot[0] != OP_FOOTER:
                return
            start = _U64.unpack_from(foot, 9)[0]
            if not len(MAGIC) < start < self.size - tail or self.size - start > MAX_RECORD_BYTES:
                return
            f.seek(start)
            summary = f.read(self.size - tail - start)
            p = 0
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            stats: tuple[int, dict[int, int] | None] | None = None
            while p + 9 <= len(summary):
                op, length = _REC.unpack_from(summary, p)
                body = summary[p + 9 : p + 9 + length]
                if op == OP_STATISTICS:
                    stats = _parse_statistics(body)
                elif op == OP_SCHEMA:
                    sc = _parse_schema(body)
                    schemas[sc.id] = sc
                elif op == OP_CHANNEL:
                    cid, sid, topic, enc = _parse_channel(body, schemas)
                    channels[cid] = Channel(cid, topic, enc, schemas.get(sid))
                p += 9 + length
        except (_Bad, struct.error, UnicodeDecodeError, OSError):
            return
        self.schemas.update(schemas)
        self.channels.update(channels)
        if stats is not None:
            self.summary_message_count, self.summary_channel_counts = stats

    def _fail(self, offset: int, what: str) -> None:
        if self.recover:
            self.damage = Damage(offset, self.size, what)
            return
        raise IngestError(f"{self.path.name}: {what} (at byte {offset} of {self.size})")

    def _walk(self, f: BinaryIO) -> Iterator[Batch]:
        crc = zlib.crc32(MAGIC)
        pos = len(MAGIC)
        pending = Batch()  # unchunked messages
        saw_header = False
        while True:
            rec_start = pos
            head = f.read(9)
            if len(head) < 9:
                if pending.messages:
                    yield pending
                self._fail(rec_start, "file is truncated (no DataEnd record)")
                return
            op, length = _REC.unpack(head)
            if op not in _KNOWN_OPS and op < 0x80:
                if pending.messages:
                    yield pending
                self._fail(rec_start, f"unknown record opcode 0x{op:02x} (corrupted)")
                return
            if length > MAX_RECORD_BYTES or rec_start + 9 + length > self.size:
                if pending.messages:
                    yield pending
                if rec_start + 9 + length > self.size and length <= MAX_RECORD_BYTES:
                    what = "file ends inside a record (truncated, or a corrupted length)"
                    if op == OP_CHUNK and self.recover:
                        body = f.read(length)
                        part = self._partial_chunk(body)
                        if part is not None and part.messages:
                            yield part
                else:
                    what = f"record of {length} bytes is implausibly long (corrupted)"
                self._fail(rec_start, what)
                return
            body = f.read(length)
            pos = rec_start + 9 + length
            self._rec_start = rec_start
            if op == OP_DATA_END:
                if pending.messages:
                    yield pending
                (stored,) = _U32.unpack_from(body, 0) if length >= 4 else (0,)
                if stored and stored != crc:
                    self._fail(rec_start, "data section CRC mismatch (corrupted)")
                    return
                self._finish(f, pos)
                return
            crc = zlib.crc32(head, crc)
            crc = zlib.crc32(body, crc)
            try:
                if op == OP_HEADER:
                    saw_header = True
                elif not saw_header:
                    raise _Bad("first record is not a Header")
                elif op == OP_MESSAGE:
                    self._message(body, pending)
                elif op in (OP_SCHEMA, OP_CHANNEL):
                    self._definition(op, body)
                elif op == OP_CHUNK:
                    if pending.messages:
                        yield pending
                        pending = Batch()
                    batch = self._chunk(body, _peek_message_index(f, pos, self.size))
                    if batch is not None:
                        yield batch
                elif op == OP_FOOTER:
                    raise _Bad("footer before DataEnd")
            except IngestError:
                raise
            except (_Bad, struct.error, UnicodeDecodeError, ValueError, KeyError) as err:
                if pending.messages:
                    yield pending
                self._fail(rec_start, f"corrupted record (opcode 0x{op:02x}): {err}")
                return
            except Exception as err:  # zstd / lz4 errors have no common base class
                if pending.messages:
                    yield pending
                self._fail(rec_start, f"corrupted chunk: {type(err).__name__}: {err}")
                return

    def _message(self, body: bytes | memoryview, batch: Batch) -> None:
        cid, _seq, log_time = _MSG.unpack_from(body, 0)
        if cid not in self.channels:
            raise _Bad(f"message on unknown channel id {cid}")
        if cid not in self._defined:
            self._undefined(cid)
        entry = batch.messages.get(cid)
        if entry is None:
            entry = batch.messages[cid] = ([], [])
        entry[0].append(log_time)
        entry[1].append(bytes(body[22:]))
        self.n_messages += 1
        self.channel_counts[cid] = self.channel_counts.get(cid, 0) + 1

    def _definition(self, op: int, body: bytes | memoryview) -> None:
        if op == OP_SCHEMA:
            s = _parse_schema(body)
            if s.id == 0:
                raise _Bad("schema with reserved id 0")
            self.schemas[s.id] = s
        else:
            cid, sid, topic, enc = _parse_channel(body, self.schemas)
            self.channels[cid] = Channel(cid, topic, enc, self.schemas.get(sid))
            self._defined.add(cid)

    def _undefined(self, cid: int) -> None:
        """A message on a channel the data section has not defined yet: only the summary's
        copy (recover mode) made it readable; remembered as what a strict scan refuses."""
        if self.undefined_use is None:
            self.undefined_use = Damage(
                self._rec_start,
                self.size,
                f"message on channel id {cid} before its Channel record (chunks out of order?)",
            )

    def _walk_records(self, data: bytes, partial: bool) -> list[int]:
        """The record walk of a decompressed chunk: where each message starts [bytes]; schema
        and channel records are read on the way. The one step that must be sequential."""
        pos, end = 0, len(data)
        mv = memoryview(data)
        unpack_rec = _REC.unpack_from
        starts: list[int] = []
        add = starts.append
        while pos < end:
            if pos + 9 > end:
                if partial:
                    break
                raise _Bad("chunk ends inside a record header")
            op, length = unpack_rec(data, pos)
            stop = pos + 9 + length
            if stop > end:
                if partial:
                    break
                raise _Bad("record runs past the end of its chunk")
            if op == OP_MESSAGE:
                add(pos)
            elif op in (OP_SCHEMA, OP_CHANNEL):
                self._definition(op, mv[pos + 9 : stop])
            elif op not in _KNOWN_OPS and op < 0x80:
                raise _Bad(f"unknown record opcode 0x{op:02x} inside a chunk")
            pos = stop
        return starts

    def _chunk_records(self, data: bytes, partial: bool, index: IntArray | None = None) -> Batch:
        """Group a decompressed chunk's messages by channel.

        The message starts come from the record walk (:meth:`_walk_records`), or, for a
        complete chunk whose MessageIndex records (``index``: the offsets they list) chain
        its records end to end, from the index (:func:`_indexed_starts`: the same starts and
        definitions the walk finds, without a Python step per message; anything the index
        does not explain exactly and the walk runs). Channel ids, log times and lengths are
        then gathered with numpy.
        """
        fast = None if partial or index is None else _indexed_starts(data, index)
        if fast is None:
            at = np.asarray(self._walk_records(data, partial), dtype=np.int64)
        else:
            at, definitions = fast
            mv = memoryview(data)
            for op, a, b in definitions:  # in file order, as the walk reads them
                self._definition(op, mv[a + 9 : b])
        batch = Batch()
        if not at.size:
            return batch
        u8 = np.frombuffer(data, np.uint8)

        def gather(offset: int, width: int) -> npt.NDArray[Any]:
            idx = at[:, None] + (offset + np.arange(width))
            return np.ascontiguousarray(u8[idx]).view(f"<u{width}").ravel()

        length = gather(1, 8)
        if int(length.min()) < 22:
            raise _Bad("message record shorter than its header")
        cid = gather(9, 2)
        log_time = gather(15, 8).astype(np.int64)
        stop_at = at + 9 + length.astype(np.int64)
        for c in np.flatnonzero(np.bincount(cid)).tolist():  # sorted channel ids
            if c not in self.channels:
                raise _Bad(f"message on unknown channel id {c}")
            if c not in self._defined:
                self._undefined(c)
            sel = np.flatnonzero(cid == c)
            a = (at[sel] + 31).tolist()
            b = stop_at[sel].tolist()
            batch.messages[c] = (
                log_time[sel].tolist(),
                [data[x:y] for x, y in zip(a, b, strict=True)],
            )
        self.n_messages += int(at.size)
        for c, (lt, _p) in batch.messages.items():
            self.channel_counts[c] = self.channel_counts.get(c, 0) + len(lt)
        return batch

    def _chunk_header(self, body: bytes) -> tuple[int, int, str, int, int]:
        _t0, _t1, usize, ucrc = _CHUNK_HEAD.unpack_from(body, 0)
        compression, pos = _string(body, 28)
        (rlen,) = _U64.unpack_from(body, pos)
        if usize > MAX_RECORD_BYTES:
            raise _Bad(f"chunk claims {usize} uncompressed bytes (implausible)")
        return usize, ucrc, compression, pos + 8, rlen

    def _chunk(self, body: bytes, index: IntArray | None = None) -> Batch | None:
        if not self.recover:
            return self._verified_chunk(body, index)
        try:  # recover: a damaged chunk whose framing is intact is dropped, the walk goes on
            return self._verified_chunk(body, index)
        except Exception:  # whatever the damaged bytes provoke (zstd, lz4, struct, ...)
            self.n_chunks_dropped += 1
            self.dropped_offsets.append(self._rec_start)
            return None

    def _verified_chunk(self, body: bytes, index: IntArray | None = None) -> Batch:
        usize, ucrc, compression, start, rlen = self._chunk_header(body)
        if start + rlen != len(body):
            raise _Bad("chunk record length does not match its contents")
        data = _decompress(compression, body[start:], usize, partial=False)
        if ucrc and zlib.crc32(data) != ucrc:
            raise _Bad("chunk CRC mismatch")
        n_before = self.n_messages
        try:
            return self._chunk_records(data, partial=False, index=index)
        except BaseException:
            self.n_messages = n_before
            raise

    def _partial_chunk(self, body: bytes) -> Batch | None:
        """Complete records of a truncated chunk (recover mode; unverifiable by CRC)."""
        try:
            usize, _ucrc, compression, start, _rlen = self._chunk_header(body)
            data = _decompress(compression, body[start:], usize, partial=True)
            return self._chunk_records(data, partial=True)
        except Exception:  # whatever the torn bytes provoke: nothing salvageable
            return None

    def _finish(self, f: BinaryIO, pos: int) -> None:
        """Validate the summary, footer and trailing magic after DataEnd."""
        rest_len = self.size - pos
        if rest_len > MAX_RECORD_BYTES:
            self._fail(pos, "summary section implausibly long (corrupted)")
            return
        rest = f.read(rest_len)
        tail = len(MAGIC) + 9 + 20
        if len(rest) < tail or rest[-len(MAGIC) :] != MAGIC:
            self._fail(pos, "file is truncated (footer or closing magic missing)")
            return
        foot = rest[-tail:]
        if foot[0] != OP_FOOTER:
            self._fail(self.size - tail, "footer record is damaged")
            return
        summary_start, _sos, summary_crc = struct.unpack_from("<QQI", foot, 9)
        if summary_start:
            rel = summary_start - pos
            if not 0 <= rel <= len(rest) - tail:
                self._fail(self.size - tail, "footer points outside the file (corrupted)")
                return
            if summary_crc and zlib.crc32(rest[rel : -len(MAGIC) - 4]) != summary_crc:
                self._fail(summary_start, "summary CRC mismatch (corrupted)")
                return
            self._read_statistics(rest[rel : len(rest) - tail], summary_start)

    def _read_statistics(self, summary: bytes, base: int) -> None:
        p = 0
        try:
            while p + 9 <= len(summary):
                op, length = _REC.unpack_from(summary, p)
                if op == OP_STATISTICS:
                    stats = _parse_statistics(summary[p + 9 : p + 9 + length])
                    self.summary_message_count, self.summary_channel_counts = stats
                p += 9 + length
        except struct.error:
            self._fail(base + p, "summary section is corrupted")
            return
        if (
            not self.recover
            and self.summary_message_count is not None
            and self.summary_message_count != self.n_messages
        ):
            self._fail(
                base,
                f"summary lists {self.summary_message_count} messages but the data section "
                f"holds {self.n_messages} (corrupted)",
            )


_STATS_HEAD = struct.Struct("<QHIIIIQQ")


def _parse_statistics(body: bytes | memoryview) -> tuple[int, dict[int, int] | None]:
    """(message count, per-channel counts or None) of a Statistics record.

    Raises:
        struct.error: the record is shorter than its fixed fields.
    """
    total = int(_U64.unpack_from(body, 0)[0])
    pos = _STATS_HEAD.size
    if pos + 4 > len(body):
        return total, None
    (n,) = _U32.unpack_from(body, pos)
    pos += 4
    if n % 10 or pos + n > len(body):
        return total, None
    per = {}
    for cid, cnt in struct.iter_unpack("<HQ", bytes(body[pos : pos + n])):
        per[int(cid)] = int(cnt)
    if sum(per.values()) != total:  # inconsistent statistics: trust only the total
        return total, None
    return total, per


def read_summary_count(path: str | Path) -> int | None:
    """Message count from the summary's Statistics record, or None if unreadable."""
    try:
        with open(path, "rb") as f:
            f.seek(0, io.SEEK_END)
            size = f.tell()
            tail = len(MAGIC) + 9 + 20
            if size < 2 * len(MAGIC) + tail:
                return None
            f.seek(size - tail)
            foot = f.read(tail)
            if foot[-len(MAGIC) :] != MAGIC or foot[0] != OP_FOOTER:
                return None
            summary_start = _U64.unpack_from(foot, 9)[0]
            if not 0 < summary_start < size - tail:
                return None
            f.seek(summary_start)
            summary = f.read(size - tail - summary_start)
        p = 0
        while p + 9 <= len(summary):
            op, length = _REC.unpack_from(summary, p)
            if op == OP_STATISTICS:
                return int(_U64.unpack_from(summary, p + 9)[0])
            p += 9 + length
    except (OSError, struct.error):
        return None
    return None
