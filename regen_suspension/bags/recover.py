"""Recover a bag whose writer was killed: keep every complete chunk, write a valid bag, report the loss.

A writer killed mid-file leaves an MCAP without summary and footer, usually
ending inside a chunk. The file is scanned record by record from the start
(schemas, channels, chunks, loose messages); every complete chunk is kept. The
unfinished last chunk is salvaged as far as its zstd stream decodes, so the
loss is at most that one chunk (usually less). The result is a new bag
directory (``metadata.yaml`` + ``.mcap``) readable by any rosbag2/MCAP tool.
"""

from __future__ import annotations

import mmap
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import yaml
import zstandard

from regen_suspension.bags.mcap_file import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_SCHEMA,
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

__all__ = ["RecoveryReport", "recover_bag", "scan_mcap"]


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
    per_topic: dict[str, int] = field(default_factory=dict)
    was_complete: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """Human-readable, a few lines."""
        lines = [
            f"recovered {self.messages_kept} messages on {len(self.per_topic)} topics from {self.files} file(s) "
            f"into {self.output}",
            f"  kept {self.complete_chunks} complete chunk(s)"
            + (
                f"; salvaged {self.messages_salvaged} message(s) from {self.partial_chunks} unfinished chunk(s)"
                if self.partial_chunks
                else ""
            ),
        ]
        if self.bytes_lost or self.corrupt_chunks:
            lost = f"  lost: {self.bytes_lost} byte(s) of an unfinished record at the end"
            if self.corrupt_chunks:
                lost += f", {self.corrupt_chunks} corrupt chunk(s) skipped"
            lines.append(lost)
        else:
            lines.append("  lost: nothing")
        if self.was_complete:
            lines.append(f"  already complete (copied): {', '.join(self.was_complete)}")
        return "\n".join(lines)


def _partial_zstd(content: memoryview) -> bytes:
    """Whatever a truncated zstd chunk decodes to."""
    try:
        comp, pos = _read_str(content, 28)
    except struct.error:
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


class _Sink(Protocol):
    def schema(self, s: SchemaInfo) -> None: ...
    def channel(self, ch: ChannelInfo) -> None: ...
    def messages(self, msgs: list[tuple[int, int, int, bytes]]) -> None: ...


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

    def messages(self, msgs: list[tuple[int, int, int, bytes]]) -> None:
        self.msgs.extend(msgs)


def scan_mcap(path: Path, sink: _Sink | None = None) -> tuple[_Collect | None, dict[str, int]]:
    """Stream every complete record of a possibly truncated MCAP into ``sink``.

    Schemas and channels are passed as they appear (always before their
    messages); messages chunk by chunk as ``(channel_id, log_time, publish_time,
    data)``, time-sorted within the chunk. The file is memory-mapped, so memory
    stays at one chunk whatever the file size. Without a sink everything is
    collected and returned.
    """
    collect = _Collect() if sink is None else None
    out: _Sink = collect if collect is not None else sink  # type: ignore[assignment]
    stats = {"complete_chunks": 0, "partial_chunks": 0, "salvaged": 0, "corrupt_chunks": 0, "bytes_lost": 0}
    with open(path, "rb") as f:
        if f.read(8) != MAGIC:
            raise BagFormatError(f"{path}: not an MCAP file (bad magic)")
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    try:

        def inner(buf: bytes | memoryview) -> int:
            msgs = []
            for op, a, b in iter_records(buf):
                if op == OP_SCHEMA:
                    out.schema(parse_schema(buf[a:b]))
                elif op == OP_CHANNEL:
                    out.channel(parse_channel(buf[a:b]))
                elif op == OP_MESSAGE:
                    cid, _, lt, pt = struct.unpack_from("<HIQQ", buf, a)
                    msgs.append((cid, lt, pt, bytes(buf[a + 22 : b])))
            msgs.sort(key=lambda m: m[1])
            out.messages(msgs)
            return len(msgs)

        pos = 8
        size = len(mm)
        end_of_data = size
        for op, a, b in iter_records(mm, 8):
            pos = b
            if op == OP_CHUNK:
                try:
                    _, _, raw = decompress_chunk(memoryview(mm)[a:b])
                except (BagFormatError, struct.error):
                    stats["corrupt_chunks"] += 1
                    continue
                inner(raw)
                stats["complete_chunks"] += 1
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                inner(mm[a - 9 : b])
            elif op in (OP_DATA_END, OP_FOOTER):
                end_of_data = pos
                break
        if pos < end_of_data:
            # an unfinished record at the end: salvage what a chunk's stream still decodes
            tail = mm[pos:]
            stats["bytes_lost"] = len(tail)
            if len(tail) > 9 + 40 and tail[0] == OP_CHUNK:
                got = inner(_partial_zstd(memoryview(tail)[9:]))
                if got:
                    stats["partial_chunks"] += 1
                    stats["salvaged"] = got
    finally:
        mm.close()
    return collect, stats


class _WriterSink:
    """Writes what the scan finds straight into the new bag."""

    def __init__(self, writer: BagWriter, old_meta: dict[str, Any], report: RecoveryReport) -> None:
        self.writer = writer
        self.old_meta = old_meta
        self.report = report
        self.schemas: dict[int, SchemaInfo] = {}
        self.channels: dict[int, ChannelInfo] = {}

    def schema(self, s: SchemaInfo) -> None:
        self.schemas[s.id] = s

    def channel(self, ch: ChannelInfo) -> None:
        self.channels[ch.id] = ch
        schema = self.schemas.get(ch.schema_id)
        if schema is None or ch.topic in self.writer.topics:
            return
        meta = self.old_meta.get(ch.topic, {})
        try:
            qos = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "") or "[]") or None
        except yaml.YAMLError:
            qos = None
        self.writer.add_topic(
            ch.topic,
            schema.name,
            qos if isinstance(qos, list) else None,
            definition=(schema.data.decode("utf-8", "replace"), str(meta.get("type_description_hash", ""))),
        )

    def messages(self, msgs: list[tuple[int, int, int, bytes]]) -> None:
        for cid, lt, pt, data in msgs:
            ch = self.channels.get(cid)
            if ch is None or ch.topic not in self.writer.topics:
                continue
            self.writer.write(ch.topic, lt, data, pt)
            self.report.messages_kept += 1
            self.report.per_topic[ch.topic] = self.report.per_topic.get(ch.topic, 0) + 1


def recover_bag(path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None) -> RecoveryReport:
    """Rewrite a (possibly truncated) bag into a valid new bag directory.

    Parameters
    ----------
    path
        Bag directory or ``.mcap`` file.
    output
        New bag directory (default: ``<input>-recovered`` next to the input).
    """
    p = Path(path)
    directory, files = bag_files(p)
    out = Path(output) if output is not None else p.with_name(p.name.removesuffix(".mcap") + "-recovered")
    old_meta: dict[str, Any] = {}
    if directory is not None and (directory / "metadata.yaml").is_file():
        try:
            info = yaml.safe_load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            for t in info.get("topics_with_message_count") or []:
                old_meta[t["topic_metadata"]["name"]] = t["topic_metadata"]
        except (yaml.YAMLError, KeyError, TypeError):
            old_meta = {}
    report = RecoveryReport(out)
    writer = BagWriter(out, custom_data={"recovered_from": str(p)})
    try:
        for f in files:
            sink = _WriterSink(writer, old_meta, report)
            _, stats = scan_mcap(f, sink)
            report.files += 1
            report.complete_chunks += stats["complete_chunks"]
            report.partial_chunks += stats["partial_chunks"]
            report.messages_salvaged += stats["salvaged"]
            report.corrupt_chunks += stats["corrupt_chunks"]
            report.bytes_lost += stats["bytes_lost"]
            if not stats["bytes_lost"] and not stats["corrupt_chunks"]:
                report.was_complete.append(f.name)
    finally:
        writer.close()
    return report
