"""Recover a damaged bag: keep every intact message, write a valid bag, report exactly what was lost.

A writer killed mid-file leaves an MCAP without summary and footer, usually
ending inside a chunk; a disk or copy error flips bytes inside a chunk; a
transfer appends garbage. Each ``.mcap`` is scanned record by record from the
start, and every chunk whose zstd stream and CRC check out is kept:

* **Definitions from everywhere.** Schemas and channels come from the summary
  section (found through the footer, or by scanning past the data end), from
  records outside chunks, from every intact chunk and, for a channel whose schema
  is gone, from the type named in ``metadata.yaml`` and the installed ``.msg``
  files. A corrupt first chunk therefore costs only that chunk, also for bags of
  writers that keep channel records inside chunks.
* **Resynchronisation.** After a corrupt record the scan looks for the next
  record that is consistent (a chunk header whose sizes add up, or the chunk
  offsets of the summary), so a flipped length field does not end the scan.
* **Exact accounting.** Per topic: messages kept and their time span; lost
  messages from the summary statistics, else from the message-index records
  that follow each corrupt chunk, else from ``metadata.yaml``. A file without a
  footer (writer killed) always reports its unfinished tail as lost: the chunk
  the writer still held in memory is gone, whatever could be salvaged from the
  partly written one.

The result is a new bag directory (``metadata.yaml`` + ``.mcap``) readable by
any rosbag2/MCAP tool, written under a temporary name and renamed at the end:
an unwritable or full destination leaves nothing behind.
"""

from __future__ import annotations

import mmap
import os
import shutil
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import yaml
import zstandard

from regen_suspension.bags.mcap_file import (
    _FOOTER,
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    BagFormatError,
    ChannelInfo,
    SchemaInfo,
    _read_str,
    decompress_chunk,
    iter_records,
    parse_channel,
    parse_schema,
)
from regen_suspension.bags.reader import bag_files
from regen_suspension.bags.writer import BagWriter
from regen_suspension.errors import UserError

__all__ = ["FileScan", "RecoveryReport", "TopicSurvival", "recover_bag", "scan_mcap"]

_MAX_OP = 0x0F  # highest opcode of MCAP v0 (data end)
_COMPRESSIONS = (b"", b"zstd", b"lz4")
_CHUNK_ERRORS = (BagFormatError, struct.error, UnicodeDecodeError, zstandard.ZstdError, ValueError, MemoryError)


@dataclass
class TopicSurvival:
    """What survived of one topic."""

    kept: int = 0
    start_ns: int = 0
    end_ns: int = 0
    lost: int = 0  # known exactly (statistics, message indexes of corrupt chunks, metadata.yaml)
    lost_unknown: bool = False  # plus an unknown number in an unfinished tail

    def add(self, log_time: int) -> None:
        if self.kept == 0 or log_time < self.start_ns:
            self.start_ns = log_time
        if log_time > self.end_ns:
            self.end_ns = log_time
        self.kept += 1


@dataclass
class RecoveryReport:
    """What a recovery kept and lost."""

    output: Path
    files: int = 0
    complete_chunks: int = 0
    messages_kept: int = 0
    messages_salvaged: int = 0  # from the unfinished chunk
    partial_chunks: int = 0
    bytes_lost: int = 0
    corrupt_chunks: int = 0
    unfinished: list[str] = field(default_factory=list)  # files without footer
    trailing_garbage: int = 0
    unknown_channels: dict[int, int] = field(default_factory=dict)  # channel id -> messages without definition
    skipped_files: list[str] = field(default_factory=list)
    topics: dict[str, TopicSurvival] = field(default_factory=dict)
    was_complete: list[str] = field(default_factory=list)

    @property
    def per_topic(self) -> dict[str, int]:
        """Messages kept per topic."""
        return {t: s.kept for t, s in self.topics.items()}

    @property
    def messages_lost(self) -> int:
        """Messages known to be lost (a lower bound if :attr:`lost_unknown`)."""
        return sum(s.lost for s in self.topics.values()) + sum(self.unknown_channels.values())

    @property
    def lost_unknown(self) -> bool:
        """True if an unknown number of messages is lost too (a file without footer)."""
        return bool(self.unfinished)

    @property
    def nothing_lost(self) -> bool:
        return not (
            self.messages_lost
            or self.lost_unknown
            or self.corrupt_chunks
            or self.bytes_lost
            or self.skipped_files
            or self.partial_chunks
        )

    def summary(self) -> str:
        """Human-readable: totals, then one line per topic."""
        t0 = min((s.start_ns for s in self.topics.values() if s.kept), default=0)
        lines = [
            f"recovered {self.messages_kept} messages on {len(self.topics)} topics from {self.files} file(s) "
            f"into {self.output}",
            f"  kept {self.complete_chunks} complete chunk(s)"
            + (
                f"; salvaged {self.messages_salvaged} message(s) from {self.partial_chunks} unfinished chunk(s)"
                if self.partial_chunks
                else ""
            ),
        ]
        if self.nothing_lost:
            lines.append("  lost: nothing")
        else:
            parts = []
            if self.messages_lost:
                parts.append(f"{self.messages_lost} message(s)" + (" at least" if self.lost_unknown else ""))
            if self.lost_unknown:
                parts.append(
                    f"the unflushed tail of {', '.join(self.unfinished)} (no footer: the writer was killed; "
                    "the messages it still held are gone, their number is unknown)"
                )
            if self.corrupt_chunks:
                parts.append(f"{self.corrupt_chunks} corrupt chunk(s) skipped")
            if self.bytes_lost:
                parts.append(f"{self.bytes_lost} unreadable byte(s)")
            if self.unknown_channels:
                parts.append(
                    f"{sum(self.unknown_channels.values())} message(s) on channel id(s) "
                    f"{', '.join(map(str, sorted(self.unknown_channels)))} whose definition did not survive"
                )
            if self.skipped_files:
                parts.append(f"unreadable file(s): {', '.join(self.skipped_files)}")
            lines.append("  lost: " + "; ".join(parts))
        if self.trailing_garbage:
            lines.append(f"  ignored {self.trailing_garbage} byte(s) of garbage after the footer")
        for name in sorted(self.topics):
            s = self.topics[name]
            span = f"t {(s.start_ns - t0) * 1e-9:.3f}..{(s.end_ns - t0) * 1e-9:.3f} s" if s.kept else "no messages kept"
            lost = f", lost {s.lost}" if s.lost else ""
            if s.lost_unknown:
                lost += " + unflushed tail" if s.lost else ", lost: unflushed tail"
            lines.append(f"  {name}: kept {s.kept} ({span}){lost}")
        if self.was_complete:
            lines.append(f"  already complete (copied): {', '.join(self.was_complete)}")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "output": str(self.output),
            "messages_kept": self.messages_kept,
            "messages_lost": self.messages_lost,
            "lost_unknown_tail": self.lost_unknown,
            "corrupt_chunks": self.corrupt_chunks,
            "topics": {
                t: {"kept": s.kept, "start_ns": s.start_ns, "end_ns": s.end_ns, "lost": s.lost}
                for t, s in self.topics.items()
            },
        }


def _partial_zstd(content: memoryview) -> bytes:
    """Whatever a truncated chunk's stream decodes to (complete zstd blocks only)."""
    try:
        comp, pos = _read_str(content, 28)
    except (struct.error, UnicodeDecodeError):
        return b""
    data = bytes(content[pos + 8 :])
    if comp == "":
        return data
    if comp != "zstd":
        return b""
    d = zstandard.ZstdDecompressor().decompressobj()
    try:
        return d.decompress(data)
    except zstandard.ZstdError:
        return b""


def _chunk_header_ok(buf: Any, p: int, size: int) -> bool:
    """Is there a plausible chunk record at ``p`` (its sizes add up; it may run past the end)?"""
    if p + 9 + 32 > size or buf[p] != OP_CHUNK:
        return False
    (n,) = struct.unpack_from("<Q", buf, p + 1)
    start, end, _, _, clen = struct.unpack_from("<QQQII", buf, p + 9)
    if clen > 4 or p + 9 + 32 + clen + 8 > size or start > end:
        return False
    if bytes(buf[p + 41 : p + 41 + clen]) not in _COMPRESSIONS:
        return False
    (csize,) = struct.unpack_from("<Q", buf, p + 41 + clen)
    return bool(32 + clen + 8 + csize == n)


def _implied_chunk_end(buf: Any, p: int, size: int) -> int | None:
    """End of a chunk at ``p`` computed from its own content sizes (for a corrupt record length)."""
    if p + 9 + 32 > size or buf[p] != OP_CHUNK:
        return None
    (clen,) = struct.unpack_from("<I", buf, p + 37)
    if clen > 4 or p + 49 + clen > size or bytes(buf[p + 41 : p + 41 + clen]) not in _COMPRESSIONS:
        return None
    (csize,) = struct.unpack_from("<Q", buf, p + 41 + clen)
    end = p + 49 + clen + csize
    return end if end <= size else None


def _index_ok(buf: Any, p: int, size: int) -> bool:
    """Is there a plausible message-index record at ``p``?"""
    if p + 15 > size or buf[p] != OP_MESSAGE_INDEX:
        return False
    (n,) = struct.unpack_from("<Q", buf, p + 1)
    (m,) = struct.unpack_from("<I", buf, p + 11)
    return bool(n == 6 + m and m % 16 == 0 and p + 9 + n <= size)


def _find_next(buf: Any, p: int, size: int, known: list[int]) -> int | None:
    """The next offset >= ``p`` where a consistent chunk (or message index) record starts."""
    cands = [k for k in known if k >= p and _chunk_header_ok(buf, k, size)]
    best = min(cands) if cands else None
    for comp in (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4"):
        q = p + 37
        while True:
            hit = buf.find(comp, q, best + 37 if best is not None else size)
            if hit < 0:
                break
            c = hit - 37
            if c >= p and _chunk_header_ok(buf, c, size):
                best = c if best is None else min(best, c)
                break
            q = hit + 1
    # uncompressed chunks have no marker to look for: try every chunk opcode byte (bounded)
    q = p
    limit = best if best is not None else size
    while q < limit:
        hit = buf.find(b"\x06", q, limit)
        if hit < 0:
            break
        if _chunk_header_ok(buf, hit, size) and buf[hit + 37 : hit + 41] == b"\x00\x00\x00\x00":
            best = hit
            break
        q = hit + 1
    return best


class _Sink(Protocol):
    def schema(self, s: SchemaInfo) -> None: ...
    def channel(self, ch: ChannelInfo) -> None: ...
    def messages(self, msgs: list[tuple[int, int, int, bytes]], salvaged: bool = False) -> None: ...


class _Collect:
    """A sink that keeps everything (tests, small files)."""

    def __init__(self) -> None:
        self.schemas: dict[int, SchemaInfo] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self.msgs: list[tuple[int, int, int, bytes]] = []

    def schema(self, s: SchemaInfo) -> None:
        self.schemas[s.id] = s

    def channel(self, ch: ChannelInfo) -> None:
        self.channels[ch.id] = ch

    def messages(self, msgs: list[tuple[int, int, int, bytes]], salvaged: bool = False) -> None:
        self.msgs.extend(msgs)


@dataclass
class FileScan:
    """What the scan of one ``.mcap`` found besides its messages."""

    complete_chunks: int = 0
    corrupt_chunks: int = 0
    partial_chunks: int = 0
    salvaged: int = 0
    bytes_lost: int = 0
    footer: bool = False
    data_end: bool = False
    trailing_garbage: int = 0
    expected: dict[int, int] | None = None  # per channel, from the statistics record
    lost_in_corrupt: dict[int, int] = field(default_factory=dict)  # per channel, from message indexes
    kept: dict[int, int] = field(default_factory=dict)  # per channel

    @property
    def complete(self) -> bool:
        return self.footer and not (self.corrupt_chunks or self.bytes_lost or self.partial_chunks)


def _summary_records(buf: Any, size: int, sink: _Sink, scan: FileScan) -> list[int]:
    """Parse the summary found through an intact footer; returns the chunk offsets it indexes."""
    offsets: list[int] = []
    if size < 8 + 9 + _FOOTER.size + 8 or bytes(buf[size - 8 :]) != MAGIC:
        return offsets
    fpos = size - 8 - _FOOTER.size
    if buf[fpos] != OP_FOOTER:
        return offsets
    _, _, summary_start, _, _ = _FOOTER.unpack_from(buf, fpos)
    if not 8 <= summary_start < fpos:
        return offsets
    for op, a, b in iter_records(buf, summary_start, fpos):
        _summary_record(op, memoryview(buf)[a:b], sink, scan, offsets)
    return offsets


def _summary_record(op: int, c: memoryview, sink: _Sink, scan: FileScan, offsets: list[int]) -> None:
    try:
        if op == OP_SCHEMA:
            sink.schema(parse_schema(c))
        elif op == OP_CHANNEL:
            sink.channel(parse_channel(c))
        elif op == OP_STATISTICS:
            (n,) = struct.unpack_from("<I", c, 42)
            counts = {}
            for k in range(n // 10):
                cid, cnt = struct.unpack_from("<HQ", c, 46 + 10 * k)
                counts[cid] = cnt
            scan.expected = counts
        elif op == OP_CHUNK_INDEX:
            (off,) = struct.unpack_from("<Q", c, 16)
            offsets.append(int(off))
    except (struct.error, UnicodeDecodeError, ValueError):
        pass  # a damaged summary record: the data section still has what matters


def scan_mcap(path: Path, sink: _Sink | None = None) -> tuple[_Collect | None, FileScan]:
    """Stream every intact record of a possibly damaged MCAP into ``sink``.

    Schemas and channels are passed as they are found (the summary's first);
    messages chunk by chunk as ``(channel_id, log_time, publish_time, data)``,
    time-sorted within the chunk. The file is memory-mapped, so memory stays at
    one chunk whatever the file size. Without a sink everything is collected
    and returned.
    """
    collect = _Collect() if sink is None else None
    out: _Sink = collect if collect is not None else sink  # type: ignore[assignment]
    scan = FileScan()
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise BagFormatError(f"{path}: cannot read: {exc.strerror}") from None
    with f:
        if os.fstat(f.fileno()).st_size == 0:
            raise BagFormatError(f"{path}: empty file (not an MCAP file)")
        if f.read(8) != MAGIC:
            raise BagFormatError(f"{path}: not an MCAP file (bad magic)")
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    try:
        _scan(mm, out, scan)
    finally:
        mm.close()
    return collect, scan


def _scan(mm: mmap.mmap, out: _Sink, scan: FileScan) -> None:
    size = len(mm)
    known = _summary_records(mm, size, out, scan)

    def inner(buf: bytes | memoryview, salvaged: bool = False) -> int:
        msgs = []
        for op, a, b in iter_records(buf):
            try:
                if op == OP_SCHEMA:
                    out.schema(parse_schema(buf[a:b]))
                elif op == OP_CHANNEL:
                    out.channel(parse_channel(buf[a:b]))
                elif op == OP_MESSAGE and b - a >= 22:
                    cid, _, lt, pt = struct.unpack_from("<HIQQ", buf, a)
                    msgs.append((cid, lt, pt, bytes(buf[a + 22 : b])))
            except (struct.error, UnicodeDecodeError, ValueError):
                continue
        msgs.sort(key=lambda m: m[1])
        for m in msgs:
            scan.kept[m[0]] = scan.kept.get(m[0], 0) + 1
        out.messages(msgs, salvaged)
        return len(msgs)

    pos = 8
    after_corrupt = False  # message indexes right after a corrupt chunk count what it held
    while pos < size:
        if pos + 9 > size:
            if not (scan.footer or scan.data_end):
                scan.bytes_lost += size - pos
            break
        op, n = struct.unpack_from("<BQ", mm, pos)
        end = pos + 9 + n
        if op == OP_CHUNK and not _chunk_header_ok(mm, pos, size):
            # a damaged length field: the chunk's own sizes say where it ends (its CRC still decides)
            implied = _implied_chunk_end(mm, pos, size)
            if implied is not None:
                try:
                    content = memoryview(mm)[pos + 9 : implied]
                    _, _, raw = decompress_chunk(content)
                except _CHUNK_ERRORS:
                    pass
                else:
                    inner(raw)
                    scan.complete_chunks += 1
                    after_corrupt = False
                    pos = implied
                    continue
        if op == 0 or op > _MAX_OP or end > size:
            nxt = _find_next(mm, pos + 1, size, known)
            if nxt is None:
                if scan.footer:
                    scan.trailing_garbage = size - pos
                elif scan.data_end:
                    pass  # a truncated summary: rebuilt anyway, no message lost
                elif op == OP_CHUNK and end > size and _chunk_header_ok(mm, pos, size):
                    # the chunk the writer was writing when it died: salvage what its stream decodes
                    scan.bytes_lost += size - pos
                    got = inner(_partial_zstd(memoryview(mm)[pos + 9 :]), salvaged=True)
                    if got:
                        scan.partial_chunks += 1
                        scan.salvaged += got
                else:
                    scan.bytes_lost += size - pos
                break
            if not scan.data_end:
                scan.bytes_lost += nxt - pos
            pos = nxt
            after_corrupt = False
            continue
        content = memoryview(mm)[pos + 9 : end]
        if op == OP_CHUNK:
            try:
                _, _, raw = decompress_chunk(content)
            except _CHUNK_ERRORS:
                scan.corrupt_chunks += 1
                after_corrupt = True
                if not (end == size or _index_ok(mm, end, size) or _chunk_header_ok(mm, end, size)):
                    # its length may be what is corrupt: look for the next consistent record
                    nxt = _find_next(mm, pos + 1, size, known)
                    if nxt is not None and nxt < end:
                        scan.bytes_lost += nxt - pos
                        pos = nxt
                        continue
                scan.bytes_lost += end - pos
                pos = end
                continue
            inner(raw)
            scan.complete_chunks += 1
            after_corrupt = False
        elif op == OP_MESSAGE_INDEX:
            if after_corrupt and _index_ok(mm, pos, size):
                (cid,) = struct.unpack_from("<H", mm, pos + 9)
                (m,) = struct.unpack_from("<I", mm, pos + 11)
                scan.lost_in_corrupt[cid] = scan.lost_in_corrupt.get(cid, 0) + m // 16
        elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
            inner(mm[pos:end])
            after_corrupt = False
        elif op == OP_DATA_END:
            scan.data_end = True
            after_corrupt = False
        elif op == OP_FOOTER:
            scan.footer = True
            pos = end + 8
            if pos < size:
                scan.trailing_garbage = size - pos
            break
        else:
            # summary records reached by scanning (footer lost or garbage appended)
            _summary_record(op, content, out, scan, known)
            after_corrupt = False
        pos = end


class _WriterSink:
    """Writes what the scan finds straight into the new bag, holding messages whose channel is not known yet."""

    def __init__(self, writer: BagWriter, old_meta: dict[str, Any], report: RecoveryReport, fname: str) -> None:
        self.writer = writer
        self.old_meta = old_meta
        self.report = report
        self.fname = fname
        self.schemas: dict[int, SchemaInfo] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self.ready: dict[int, str] = {}  # channel id -> topic in the new bag
        self.pending: dict[int, list[tuple[int, int, int, bytes]]] = {}
        self.refused: dict[int, str] = {}

    def schema(self, s: SchemaInfo) -> None:
        if s.id not in self.schemas:
            self.schemas[s.id] = s
            for ch in list(self.channels.values()):
                if ch.schema_id == s.id and ch.id not in self.ready:
                    self._declare(ch)

    def channel(self, ch: ChannelInfo) -> None:
        if ch.id in self.channels:
            return
        self.channels[ch.id] = ch
        self._declare(ch)

    def _declare(self, ch: ChannelInfo) -> None:
        from regen_suspension.bags.msgdefs import MessageDefinitionError, message_definition

        meta = self.old_meta.get(ch.topic, {})
        schema = self.schemas.get(ch.schema_id)
        if ch.schema_id != 0 and schema is None:
            # the schema record is gone: the type named in metadata.yaml and its installed definition
            typename = str(meta.get("type", ""))
            if not typename or ch.message_encoding != "cdr":
                return  # maybe it turns up later in the file
            try:
                text, _ = message_definition(typename)
            except (MessageDefinitionError, ValueError, OSError):
                return
            schema = SchemaInfo(ch.schema_id, typename, "ros2msg", text.encode())
        have = self.writer.topics.get(ch.topic)
        name = schema.name if schema is not None else ""
        if have is not None:
            if have.type != name or have.message_encoding != ch.message_encoding:
                self.refused[ch.id] = f"{ch.topic}: type {name!r} differs from {have.type!r} in an earlier file"
                return
        else:
            try:
                qos = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "") or "[]") or None
            except yaml.YAMLError:
                qos = None
            self.writer.add_topic(
                ch.topic,
                name,
                qos if isinstance(qos, list) and all(isinstance(q, dict) for q in qos) else None,
                definition=(
                    schema.data.decode("utf-8", "replace") if schema is not None else "",
                    str(meta.get("type_description_hash", "")),
                ),
                schema_encoding=schema.encoding if schema is not None else "",
                message_encoding=ch.message_encoding,
            )
        self.ready[ch.id] = ch.topic
        self.report.topics.setdefault(ch.topic, TopicSurvival())
        held = self.pending.pop(ch.id, None)
        if held:
            self._write(ch.topic, held)

    def _write(self, topic: str, msgs: list[tuple[int, int, int, bytes]]) -> None:
        surv = self.report.topics[topic]
        for _, lt, pt, data in msgs:
            self.writer.write(topic, lt, data, pt)
            surv.add(lt)
        self.report.messages_kept += len(msgs)

    def messages(self, msgs: list[tuple[int, int, int, bytes]], salvaged: bool = False) -> None:
        by_topic: dict[str, list[tuple[int, int, int, bytes]]] = {}
        for m in msgs:
            topic = self.ready.get(m[0])
            if topic is None:
                self.pending.setdefault(m[0], []).append(m)
            else:
                by_topic.setdefault(topic, []).append(m)
        for topic, ms in by_topic.items():
            self._write(topic, ms)


def _old_metadata(directory: Path | None) -> tuple[dict[str, Any], dict[str, int]]:
    """Topic metadata and message counts from a bag's ``metadata.yaml`` (empty if unreadable)."""
    meta: dict[str, Any] = {}
    counts: dict[str, int] = {}
    if directory is None or not (directory / "metadata.yaml").is_file():
        return meta, counts
    try:
        info = yaml.safe_load((directory / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        for t in info.get("topics_with_message_count") or []:
            tm = t["topic_metadata"]
            meta[str(tm["name"])] = tm
            counts[str(tm["name"])] = int(t.get("message_count", 0) or 0)
    except (yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError, OSError, UnicodeDecodeError):
        return {}, {}
    return meta, counts


def recover_bag(path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None) -> RecoveryReport:
    """Rewrite a (possibly damaged) bag into a valid new bag directory.

    Parameters
    ----------
    path
        Bag directory or ``.mcap`` file.
    output
        New bag directory (default: ``<input>-recovered`` next to the input); must not exist.

    Raises
    ------
    UserError
        The input is no bag, nothing in it is readable, or the output cannot be written
        (nothing is left behind then).
    """
    p = Path(path)
    directory, files = bag_files(p)
    out = Path(output) if output is not None else p.with_name(p.name.removesuffix(".mcap") + "-recovered")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(f"--output: {out} exists already; not overwriting")
    old_meta, old_counts = _old_metadata(directory)
    report = RecoveryReport(out)
    parent = out.parent if str(out.parent) else Path(".")
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=parent))
    except OSError as exc:
        raise UserError(f"--output: cannot create {out}: {exc.strerror or exc}") from None
    try:
        _recover_into(tmp, p, files, old_meta, old_counts, report)
        _rename_files(tmp, out.name)
        if out.is_dir():
            out.rmdir()  # an empty directory the user made: replaced by the result
        os.replace(tmp, out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise UserError(f"--output: cannot write {out}: {exc.strerror or exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return report


def _rename_files(tmp: Path, final_name: str) -> None:
    """The bag was written as ``<tmp>/<tmp>_<i>.mcap``: give the files and metadata.yaml the final name."""
    meta = tmp / "metadata.yaml"
    text = meta.read_text(encoding="utf-8")
    for f in sorted(tmp.glob(f"{tmp.name}_*.mcap")):
        os.replace(f, f.with_name(final_name + f.name[len(tmp.name) :]))
    text = text.replace(tmp.name, final_name)
    tmp_meta = tmp / "metadata.yaml.tmp"
    tmp_meta.write_text(text, encoding="utf-8")
    os.replace(tmp_meta, meta)


def _recover_into(
    tmp: Path,
    src: Path,
    files: list[Path],
    old_meta: dict[str, Any],
    old_counts: dict[str, int],
    report: RecoveryReport,
) -> None:
    writer = BagWriter(tmp, custom_data={"recovered_from": str(src)})
    errors: list[str] = []
    try:
        for f in files:
            sink = _WriterSink(writer, old_meta, report, f.name)
            try:
                _, scan = scan_mcap(f, sink)
            except BagFormatError as exc:
                report.skipped_files.append(f.name)
                errors.append(str(exc))
                continue
            report.files += 1
            report.complete_chunks += scan.complete_chunks
            report.partial_chunks += scan.partial_chunks
            report.messages_salvaged += scan.salvaged
            report.corrupt_chunks += scan.corrupt_chunks
            report.bytes_lost += scan.bytes_lost
            report.trailing_garbage += scan.trailing_garbage
            if not scan.footer and not scan.data_end:
                report.unfinished.append(f.name)
            for cid, held in sink.pending.items():
                report.unknown_channels[cid] = report.unknown_channels.get(cid, 0) + len(held)
            _account(sink, scan, report)
            if scan.complete:
                report.was_complete.append(f.name)
    finally:
        writer.close()
    if report.files == 0:
        raise BagFormatError("; ".join(errors) or f"{src}: no readable .mcap file")
    # metadata.yaml counted what the writer had flushed: more than we found means more is lost
    for topic, n in old_counts.items():
        s = report.topics.setdefault(topic, TopicSurvival())
        if n > s.kept + s.lost:
            s.lost = n - s.kept
    for s in report.topics.values():
        if report.unfinished:
            s.lost_unknown = True


def _account(sink: _WriterSink, scan: FileScan, report: RecoveryReport) -> None:
    """Per-topic losses of one file: statistics when the summary survived, else the corrupt chunks' indexes."""
    for cid, ch in sink.channels.items():
        if cid not in sink.ready:
            continue
        s = report.topics.setdefault(ch.topic, TopicSurvival())
        kept = scan.kept.get(cid, 0)
        if scan.expected is not None and cid in scan.expected:
            s.lost += max(0, scan.expected[cid] - kept)
        else:
            s.lost += scan.lost_in_corrupt.get(cid, 0)
