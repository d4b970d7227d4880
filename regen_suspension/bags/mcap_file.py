"""A streaming MCAP writer and a fast, index-based MCAP reader (pure Python + numpy).

The writer produces what ``ros2 bag record -s mcap`` produces: profile ``ros2``,
``ros2msg`` schemas, ``cdr`` channels with ``offered_qos_profiles`` metadata,
zstd-compressed chunks each followed by its message-index records, and a full
summary (schemas, channels, statistics, chunk indexes, metadata index, summary
offsets). Schema and channel records are written in the data section outside
chunks (the MCAP spec allows it), the moment they are registered: a damaged
chunk never takes the definitions of its topics with it. Each finished chunk is flushed to the OS at once, so a writer killed
with SIGKILL loses at most the chunk it was filling (:mod:`.recover` rewrites
the rest into a valid file).

The reader uses the summary and the message indexes to find every message of a
channel without parsing records one by one: a chunk is decompressed once and
the message offsets from its index are turned into numpy arrays
(:meth:`McapFile.channel_payloads`), which :mod:`.cdr` then decodes vectorised.

Record layouts follow the MCAP specification (https://mcap.dev/spec).
"""

from __future__ import annotations

import mmap
import os
import struct
import sys
import zlib
from array import array
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import zstandard

from regen_suspension.errors import UserError

__all__ = [
    "MAGIC",
    "BagFormatError",
    "ChannelInfo",
    "ChunkInfo",
    "McapFile",
    "McapWriter",
    "SchemaInfo",
    "decompress_chunk",
    "iter_records",
    "parse_channel",
    "parse_schema",
]

if sys.byteorder != "little":  # pragma: no cover - MCAP is little-endian and so is every target here
    raise ImportError("regen_suspension.bags needs a little-endian host")

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

_REC = struct.Struct("<BQ")  # opcode, record length
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel id, sequence, log time, publish time
_MSG_OVERHEAD = _MSG_HEAD.size  # 31 bytes before the payload
_FOOTER = struct.Struct("<BQQQI")


class BagFormatError(UserError):
    """A file is not a (readable) MCAP bag; the message says what and where."""


def _str(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _bytes(b: bytes) -> bytes:
    return struct.pack("<I", len(b)) + b


def _map_str(d: Mapping[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


def _record(op: int, content: bytes) -> bytes:
    return _REC.pack(op, len(content)) + content


@dataclass
class SchemaInfo:
    """An MCAP schema record: id, type name, encoding (``ros2msg``) and definition text."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class ChannelInfo:
    """An MCAP channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str] = field(default_factory=dict)


@dataclass
class ChunkInfo:
    """What a chunk index says about one chunk."""

    start: int
    end: int
    offset: int
    length: int
    index_offsets: dict[int, int]
    index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


class McapWriter:
    """Write an MCAP file message by message with bounded memory.

    Parameters
    ----------
    path
        File to create (must not exist).
    chunk_size
        Uncompressed bytes after which a chunk is closed, compressed and flushed.
    compression
        ``"zstd"`` or ``""`` (none).
    library
        Written into the header record.

    Notes
    -----
    Memory is one chunk buffer plus ~100 bytes per finished chunk (its index).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = 1 << 20,
        compression: str = "zstd",
        zstd_level: int = 3,
        library: str = "regen_suspension",
    ) -> None:
        if compression not in ("zstd", ""):
            raise ValueError(f"compression must be 'zstd' or '', got {compression!r}")
        self.path = Path(path)
        self._f: BinaryIO = open(self.path, "xb")
        self._f.write(MAGIC)
        self._f.write(_record(OP_HEADER, _str("ros2") + _str(library)))
        self.chunk_size = int(chunk_size)
        self.compression = compression
        self._zstd = zstandard.ZstdCompressor(level=zstd_level) if compression == "zstd" else None
        self._chunk = bytearray()
        self._chunk_start = 2**64 - 1
        self._chunk_end = 0
        self._chunk_index: dict[int, array[int]] = {}
        self._schema_records: list[bytes] = []
        self._channel_records: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._seq: dict[int, int] = {}
        self.message_count = 0
        self.start_time = 2**64 - 1
        self.end_time = 0
        self._next_schema = 1
        self._next_channel = 0
        self._closed = False

    # -- registration ------------------------------------------------------
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; returns its id.

        The record is written at once in the data section, outside any chunk (before
        the chunk holding the first message that uses it), and again in the summary.
        """
        sid = self._next_schema
        self._next_schema += 1
        rec = _record(OP_SCHEMA, struct.pack("<H", sid) + _str(name) + _str(encoding) + _bytes(data))
        self._schema_records.append(rec)
        self._f.write(rec)
        return sid

    def add_channel(self, topic: str, schema_id: int, message_encoding: str, metadata: Mapping[str, str]) -> int:
        """Register a channel (``schema_id`` 0: no schema); returns its id.

        Written at once outside chunks, like :meth:`add_schema`.
        """
        cid = self._next_channel
        self._next_channel += 1
        rec = _record(
            OP_CHANNEL, struct.pack("<HH", cid, schema_id) + _str(topic) + _str(message_encoding) + _map_str(metadata)
        )
        self._channel_records.append(rec)
        self._f.write(rec)
        self._counts[cid] = 0
        self._seq[cid] = 0
        return cid

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record (e.g. ``rosbag2``) in the data section, indexed in the summary."""
        self._flush_chunk()
        offset = self._f.tell()
        rec = _record(OP_METADATA, _str(name) + _map_str(data))
        self._f.write(rec)
        self._metadata_indexes.append(
            _record(OP_METADATA_INDEX, struct.pack("<QQ", offset, len(rec)) + _str(name)),
        )

    # -- messages ----------------------------------------------------------
    def write(
        self, channel_id: int, log_time: int, data: bytes | bytearray | memoryview, publish_time: int = 0
    ) -> None:
        """Append one serialized message (bytes as received, not re-encoded)."""
        chunk = self._chunk
        seq = self._seq[channel_id] = self._seq[channel_id] + 1
        idx = self._index_of(channel_id)
        idx.append(log_time)
        idx.append(len(chunk))
        chunk += _MSG_HEAD.pack(
            OP_MESSAGE, 22 + len(data), channel_id, seq & 0xFFFFFFFF, log_time, publish_time or log_time
        )
        chunk += data
        self._close_block(channel_id, 1, log_time, log_time)

    def write_batch(
        self,
        channel_id: int,
        log_times: Sequence[int],
        payloads: Sequence[bytes | bytearray | memoryview],
        publish_times: Sequence[int] | None = None,
    ) -> None:
        """Append several serialized messages of one channel (what a recorder took in one pass).

        The same records as that many :meth:`write` calls (one chunk-size check for the block,
        so a chunk may exceed ``chunk_size`` by one block); a publish time of 0 is the log time.
        """
        n = len(log_times)
        if n == 0:
            return
        if len(payloads) != n or (publish_times is not None and len(publish_times) != n):
            raise ValueError("write_batch: log_times, payloads and publish_times differ in length")
        chunk = self._chunk
        seq = self._seq[channel_id]
        put = self._index_of(channel_id).append
        pack = _MSG_HEAD.pack
        pts = publish_times if publish_times is not None else log_times
        for lt, pt, data in zip(log_times, pts, payloads, strict=True):
            seq += 1
            put(lt)
            put(len(chunk))
            chunk += pack(OP_MESSAGE, 22 + len(data), channel_id, seq & 0xFFFFFFFF, lt, pt or lt)
            chunk += data
        self._seq[channel_id] = seq
        self._close_block(channel_id, n, min(log_times), max(log_times))

    def _index_of(self, channel_id: int) -> array[int]:
        """The open chunk's message index of a channel (log time, offset pairs)."""
        idx = self._chunk_index.get(channel_id)
        if idx is None:
            idx = self._chunk_index[channel_id] = array("Q")
        return idx

    def _close_block(self, channel_id: int, n: int, lo: int, hi: int) -> None:
        """Book ``n`` messages appended to the open chunk with log times in ``[lo, hi]``; close a full chunk."""
        self._counts[channel_id] += n
        self.message_count += n
        if lo < self._chunk_start:
            self._chunk_start = lo
        if hi > self._chunk_end:
            self._chunk_end = hi
        if len(self._chunk) >= self.chunk_size:
            self._flush_chunk()

    def write_many(self, channel_id: int, log_times: np.ndarray, payloads: np.ndarray) -> None:
        """Append ``n`` messages of one channel at once: ``payloads`` is an ``(n, L)`` uint8 matrix.

        Vectorised (synthetic bags, conversions). Chunks stay near ``chunk_size``.
        """
        n, width = payloads.shape
        rec_len = _MSG_OVERHEAD + width
        per_chunk = max(1, self.chunk_size // rec_len)
        head_t = np.dtype([("op", "u1"), ("len", "<u8"), ("cid", "<u2"), ("seq", "<u4"), ("lt", "<u8"), ("pt", "<u8")])
        i = 0
        while i < n:
            room = max(1, (self.chunk_size - len(self._chunk)) // rec_len)
            k = min(n - i, room if self._chunk else per_chunk)
            lt = np.asarray(log_times[i : i + k], dtype=np.uint64)
            head = np.zeros(k, dtype=head_t)
            head["op"] = OP_MESSAGE
            head["len"] = 22 + width
            head["cid"] = channel_id
            seq0 = self._seq[channel_id]
            head["seq"] = (np.arange(seq0 + 1, seq0 + k + 1) & 0xFFFFFFFF).astype(np.uint32)
            head["lt"] = lt
            head["pt"] = lt
            rec = np.empty((k, rec_len), dtype=np.uint8)
            rec[:, :_MSG_OVERHEAD] = head.view(np.uint8).reshape(k, _MSG_OVERHEAD)
            rec[:, _MSG_OVERHEAD:] = payloads[i : i + k]
            offsets = len(self._chunk) + np.arange(k, dtype=np.uint64) * rec_len
            self._index_of(channel_id).frombytes(np.column_stack([lt, offsets]).astype("<u8").tobytes())
            self._chunk += rec.tobytes()
            self._seq[channel_id] = seq0 + k
            i += k
            self._close_block(channel_id, k, int(lt.min()), int(lt.max()))

    @property
    def bytes_written(self) -> int:
        """Bytes in the file so far plus the open chunk (uncompressed)."""
        return self._f.tell() + len(self._chunk)

    def _flush_chunk(self) -> None:
        if not self._chunk:
            return
        raw = bytes(self._chunk)
        data = self._zstd.compress(raw) if self._zstd is not None else raw
        start, end = self._chunk_start, self._chunk_end
        offset = self._f.tell()
        content = (
            struct.pack("<QQQI", start, end, len(raw), zlib.crc32(raw))
            + _str(self.compression)
            + struct.pack("<Q", len(data))
        )
        head = _REC.pack(OP_CHUNK, len(content) + len(data))
        f = self._f
        f.write(head)
        f.write(content)
        f.write(data)
        length = f.tell() - offset
        index_offsets = []
        index_start = f.tell()
        for cid in sorted(self._chunk_index):
            entries = self._chunk_index[cid].tobytes()
            index_offsets.append(struct.pack("<HQ", cid, f.tell()))
            f.write(_record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(entries)) + entries))
        index_length = f.tell() - index_start
        offs = b"".join(index_offsets)
        self._chunk_indexes.append(
            _record(
                OP_CHUNK_INDEX,
                struct.pack("<QQQQ", start, end, offset, length)
                + struct.pack("<I", len(offs))
                + offs
                + struct.pack("<Q", index_length)
                + _str(self.compression)
                + struct.pack("<QQ", len(data), len(raw)),
            )
        )
        f.flush()  # into the OS: survives a SIGKILL of this process
        self.start_time = min(self.start_time, start)
        self.end_time = max(self.end_time, end)
        self._chunk.clear()
        self._chunk_index = {}
        self._chunk_start, self._chunk_end = 2**64 - 1, 0

    def flush(self) -> None:
        """Close the open chunk now (smaller chunks, less to lose on a crash)."""
        self._flush_chunk()
        self._f.flush()

    def close(self) -> None:
        """Write the last chunk, the summary and the footer."""
        if self._closed:
            return
        self._flush_chunk()
        f = self._f
        f.write(_record(OP_DATA_END, struct.pack("<I", 0)))
        summary_start = f.tell()
        groups: list[tuple[int, int, int]] = []

        def group(op: int, records: list[bytes]) -> None:
            if records:
                start = f.tell()
                for r in records:
                    f.write(r)
                groups.append((op, start, f.tell() - start))

        group(OP_SCHEMA, self._schema_records)
        group(OP_CHANNEL, self._channel_records)
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in sorted(self._counts.items()))
        start_time = self.start_time if self.message_count else 0
        stats = struct.pack(
            "<QHIIIIQQ",
            self.message_count,
            len(self._schema_records),
            len(self._channel_records),
            0,
            len(self._metadata_indexes),
            len(self._chunk_indexes),
            start_time,
            self.end_time,
        ) + struct.pack("<I", len(counts))
        group(OP_STATISTICS, [_record(OP_STATISTICS, stats + counts)])
        group(OP_CHUNK_INDEX, self._chunk_indexes)
        group(OP_METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = f.tell()
        for op, start, length in groups:
            f.write(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length)))
        f.write(_FOOTER.pack(OP_FOOTER, 20, summary_start, summary_offset_start, 0))
        f.write(MAGIC)
        f.close()
        self._closed = True

    def abort(self) -> None:
        """Close the file without a summary (what a crash leaves)."""
        if not self._closed:
            self._f.close()
            self._closed = True


# -- reading ----------------------------------------------------------------
def _read_str(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    return bytes(buf[pos + 4 : pos + 4 + n]).decode(), pos + 4 + n


def _read_map(buf: bytes | memoryview, pos: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    pos += 4
    out = {}
    while pos < end:
        k, pos = _read_str(buf, pos)
        v, pos = _read_str(buf, pos)
        out[k] = v
    return out, end


def parse_schema(content: bytes | memoryview) -> SchemaInfo:
    """Decode a schema record's content."""
    (sid,) = struct.unpack_from("<H", content, 0)
    name, pos = _read_str(content, 2)
    enc, pos = _read_str(content, pos)
    (n,) = struct.unpack_from("<I", content, pos)
    return SchemaInfo(sid, name, enc, bytes(content[pos + 4 : pos + 4 + n]))


def parse_channel(content: bytes | memoryview) -> ChannelInfo:
    """Decode a channel record's content."""
    cid, sid = struct.unpack_from("<HH", content, 0)
    topic, pos = _read_str(content, 4)
    enc, pos = _read_str(content, pos)
    meta, _ = _read_map(content, pos)
    return ChannelInfo(cid, sid, topic, enc, meta)


def iter_records(
    buf: bytes | memoryview | mmap.mmap, pos: int = 0, end: int | None = None
) -> Iterator[tuple[int, int, int]]:
    """Yield ``(opcode, content_start, content_end)`` for the records in ``buf[pos:end]``.

    Stops at the first incomplete record (a truncated file) without raising.
    """
    end = len(buf) if end is None else end
    while pos + 9 <= end:
        op, n = _REC.unpack_from(buf, pos)
        if pos + 9 + n > end:
            return
        yield op, pos + 9, pos + 9 + n
        pos += 9 + n


_DCTX = zstandard.ZstdDecompressor()


def decompress_chunk(content: bytes | memoryview) -> tuple[int, int, bytes]:
    """Decode a chunk record's content: ``(start_time, end_time, uncompressed records)``.

    Raises
    ------
    BagFormatError
        Unknown compression, corrupt data or a size/CRC mismatch.
    """
    start, end, usize, crc = struct.unpack_from("<QQQI", content, 0)
    comp, pos = _read_str(content, 28)
    (csize,) = struct.unpack_from("<Q", content, pos)
    data = content[pos + 8 : pos + 8 + csize]
    if comp == "":
        raw = bytes(data)
    elif comp == "zstd":
        try:
            raw = _DCTX.decompress(data, max_output_size=usize)
        except zstandard.ZstdError as exc:
            raise BagFormatError(f"corrupt zstd chunk: {exc}") from None
    elif comp == "lz4":
        import lz4.frame

        raw = lz4.frame.decompress(bytes(data))
    else:
        raise BagFormatError(f"unsupported chunk compression {comp!r}")
    if len(raw) != usize:
        raise BagFormatError(f"chunk size mismatch: expected {usize} bytes, got {len(raw)}")
    if crc and zlib.crc32(raw) != crc:
        raise BagFormatError("chunk checksum mismatch (corrupt data)")
    return start, end, raw


class McapFile:
    """An MCAP file opened through its summary (schemas, channels, statistics, chunk index).

    Parameters
    ----------
    path
        An ``.mcap`` file with a summary section (any writer that indexes chunks:
        rosbag2, rosbags, the mcap library, this module). A file without a summary
        (killed writer) raises :class:`BagFormatError` pointing at ``bag recover``.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        try:
            self._f = open(self.path, "rb")
        except OSError as exc:
            raise BagFormatError(f"cannot open {self.path}: {exc.strerror}") from None
        try:
            self._open()
        except BagFormatError:
            self._f.close()
            raise
        except (struct.error, UnicodeDecodeError, ValueError) as exc:
            self._f.close()
            raise BagFormatError(f"{self.path}: corrupt MCAP summary ({exc})") from None

    def _open(self) -> None:
        f = self._f
        size = os.fstat(f.fileno()).st_size
        head = f.read(8)
        if head != MAGIC:
            raise BagFormatError(f"{self.path}: not an MCAP file (bad magic)")
        if size < 8 + 9 + _FOOTER.size + 8:
            raise BagFormatError(f"{self.path}: truncated MCAP file (run 'regen-suspension bag recover')")
        f.seek(size - 8 - _FOOTER.size)
        tail = f.read()
        if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
            raise BagFormatError(
                f"{self.path}: MCAP file has no footer (writer killed or file truncated); "
                "run 'regen-suspension bag recover' on it"
            )
        _, _, summary_start, _, _ = _FOOTER.unpack_from(tail, 0)
        if summary_start == 0 or summary_start >= size:
            raise BagFormatError(f"{self.path}: MCAP file has no summary section; run 'regen-suspension bag recover'")
        f.seek(summary_start)
        summary = f.read(size - 8 - _FOOTER.size - summary_start)
        self.schemas: dict[int, SchemaInfo] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self.chunks: list[ChunkInfo] = []
        self.metadata_offsets: list[tuple[int, int, str]] = []
        self.message_count = 0
        self.channel_counts: dict[int, int] = {}
        self.start_time = 0
        self.end_time = 0
        have_stats = False
        for op, a, b in iter_records(summary):
            c = memoryview(summary)[a:b]
            if op == OP_SCHEMA:
                s = parse_schema(c)
                self.schemas[s.id] = s
            elif op == OP_CHANNEL:
                ch = parse_channel(c)
                self.channels[ch.id] = ch
            elif op == OP_STATISTICS:
                have_stats = True
                (self.message_count, _, _, _, _, _, self.start_time, self.end_time) = struct.unpack_from(
                    "<QHIIIIQQ", c, 0
                )
                (n,) = struct.unpack_from("<I", c, 42)
                for k in range(n // 10):
                    cid, cnt = struct.unpack_from("<HQ", c, 46 + 10 * k)
                    self.channel_counts[cid] = cnt
            elif op == OP_CHUNK_INDEX:
                start, end, off, length = struct.unpack_from("<QQQQ", c, 0)
                (n,) = struct.unpack_from("<I", c, 32)
                offsets = {}
                for k in range(n // 10):
                    cid, o = struct.unpack_from("<HQ", c, 36 + 10 * k)
                    offsets[cid] = o
                pos = 36 + n
                (ilen,) = struct.unpack_from("<Q", c, pos)
                comp, pos = _read_str(c, pos + 8)
                csize, usize = struct.unpack_from("<QQ", c, pos)
                self.chunks.append(ChunkInfo(start, end, off, length, offsets, ilen, comp, csize, usize))
            elif op == OP_METADATA_INDEX:
                off, length = struct.unpack_from("<QQ", c, 0)
                name, _ = _read_str(c, 16)
                self.metadata_offsets.append((off, length, name))
        if not self.channels and self.chunks:
            raise BagFormatError(f"{self.path}: MCAP summary lists no channels")
        if not have_stats:
            self.channel_counts = {}
            for ci in self.chunks:
                for cid in ci.index_offsets:
                    self.channel_counts[cid] = self.channel_counts.get(cid, 0)
            self.message_count = sum(self.channel_counts.values())
            if self.chunks:
                self.start_time = min(c.start for c in self.chunks)
                self.end_time = max(c.end for c in self.chunks)
        self.chunks.sort(key=lambda c: c.offset)
        self._size = size

    def close(self) -> None:
        """Close the file."""
        self._f.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def metadata(self, name: str) -> dict[str, str] | None:
        """The first metadata record called ``name`` (``rosbag2`` holds serialized_metadata)."""
        for off, length, n in self.metadata_offsets:
            if n == name:
                self._f.seek(off)
                rec = self._f.read(length)
                _, pos = _read_str(rec, 9)
                data, _ = _read_map(rec, pos)
                return data
        return None

    def read_chunk(self, chunk: ChunkInfo) -> bytes:
        """Decompressed records of one chunk."""
        self._f.seek(chunk.offset)
        rec = self._f.read(chunk.length)
        if len(rec) != chunk.length or rec[0] != OP_CHUNK:
            raise BagFormatError(f"{self.path}: chunk at byte {chunk.offset} is missing or corrupt")
        try:
            return decompress_chunk(memoryview(rec)[9:])[2]
        except BagFormatError as exc:
            raise BagFormatError(f"{self.path}: chunk at byte {chunk.offset}: {exc}") from None

    def message_index(self, chunk: ChunkInfo, channel_ids: set[int] | None = None) -> dict[int, np.ndarray]:
        """Per channel, an ``(n, 2)`` uint64 array of (log_time, offset in chunk) from the message indexes."""
        out: dict[int, np.ndarray] = {}
        if not chunk.index_offsets:
            return out
        first = min(chunk.index_offsets.values())
        self._f.seek(first)
        blob = self._f.read(chunk.index_length)
        for op, a, _ in iter_records(blob):
            if op != OP_MESSAGE_INDEX:
                continue
            (cid,) = struct.unpack_from("<H", blob, a)
            if channel_ids is not None and cid not in channel_ids:
                continue
            (n,) = struct.unpack_from("<I", blob, a + 2)
            arr = np.frombuffer(blob, dtype="<u8", count=n // 8, offset=a + 6).reshape(-1, 2)
            out[cid] = arr
        return out

    def channel_payloads(
        self, channel_ids: set[int]
    ) -> Iterator[tuple[bytes, dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]]]:
        """Per chunk: ``(chunk bytes, {channel: (log_times, payload_starts, payload_lengths)})``.

        Vectorised: offsets come from the message indexes; no per-message Python work.
        Chunks without message indexes are scanned record by record instead.
        """
        from concurrent.futures import ThreadPoolExecutor

        chunks = [c for c in self.chunks if not c.index_offsets or (channel_ids & set(c.index_offsets))]

        def load(chunk: ChunkInfo) -> tuple[bytes, dict[int, np.ndarray]]:
            # file read, zstd and CRC release the GIL: the next chunk loads while this one decodes
            raw = self.read_chunk(chunk)
            index = self.message_index(chunk, channel_ids) if chunk.index_offsets else _scan_index(raw, channel_ids)
            return raw, index

        with ThreadPoolExecutor(max_workers=1) as pool:
            pending = pool.submit(load, chunks[0]) if chunks else None
            for k in range(len(chunks)):
                assert pending is not None
                raw, index = pending.result()
                pending = pool.submit(load, chunks[k + 1]) if k + 1 < len(chunks) else None
                yield from self._payloads(raw, index)

    @staticmethod
    def _payloads(
        raw: bytes, index: dict[int, np.ndarray]
    ) -> Iterator[tuple[bytes, dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]]]:
        buf = np.frombuffer(raw, dtype=np.uint8)
        out = {}
        for cid, arr in index.items():
            if arr.size == 0:
                continue
            offs = arr[:, 1].astype(np.int64)
            # record length is the u64 after the opcode; payload follows the 31-byte head
            lens = _gather_u64(buf, offs + 1).astype(np.int64) - 22
            out[cid] = (arr[:, 0].astype(np.int64), offs + _MSG_OVERHEAD, lens)
        yield raw, out

    def iter_messages(self, channel_ids: set[int] | None = None) -> Iterator[tuple[int, int, int, bytes]]:
        """Yield ``(channel_id, log_time, publish_time, payload)`` in file order (per chunk, time-sorted)."""
        ids = set(self.channels) if channel_ids is None else channel_ids
        for chunk in self.chunks:
            raw = self.read_chunk(chunk)
            msgs = []
            for op, a, b in iter_records(raw):
                if op == OP_MESSAGE:
                    cid, _, lt, pt = struct.unpack_from("<HIQQ", raw, a)
                    if cid in ids:
                        msgs.append((lt, cid, pt, raw[a + 22 : b]))
            msgs.sort(key=lambda m: m[0])
            for lt, cid, pt, data in msgs:
                yield cid, lt, pt, data


def _gather_u64(buf: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    idx = offsets[:, None] + np.arange(8)
    return buf[idx].copy().view("<u8").ravel()


def _scan_index(raw: bytes, channel_ids: set[int]) -> dict[int, np.ndarray]:
    found: dict[int, list[tuple[int, int]]] = {}
    for op, a, _ in iter_records(raw):
        if op == OP_MESSAGE:
            cid, _, lt = struct.unpack_from("<HIQ", raw, a)
            if cid in channel_ids:
                found.setdefault(cid, []).append((lt, a - 9))
    return {c: np.array(v, dtype=np.uint64).reshape(-1, 2) for c, v in found.items()}
