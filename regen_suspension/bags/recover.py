"""Recover a bag whose writer was killed: keep every complete chunk, write a valid bag, report the loss.

A writer killed mid-file leaves an MCAP without summary and footer, usually
ending inside a chunk. The file is scanned record by record from the start
(schemas, channels, chunks, loose messages); every complete chunk is kept. The
unfinished last chunk is salvaged as far as its zstd stream decodes, so the
loss is at most that one chunk (usually less). The result is a new bag
directory (``metadata.yaml`` + ``.mcap``) readable by any rosbag2/MCAP tool.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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


def scan_mcap(
    path: Path,
) -> tuple[dict[int, SchemaInfo], dict[int, ChannelInfo], list[tuple[int, int, int, bytes]], dict[str, int]]:
    """Read every complete record of a possibly truncated MCAP.

    Returns ``(schemas, channels, messages, stats)`` with messages as
    ``(channel_id, log_time, publish_time, data)`` in file order.
    """
    data = path.read_bytes()
    if data[:8] != MAGIC:
        raise BagFormatError(f"{path}: not an MCAP file (bad magic)")
    schemas: dict[int, SchemaInfo] = {}
    channels: dict[int, ChannelInfo] = {}
    messages: list[tuple[int, int, int, bytes]] = []
    stats = {"complete_chunks": 0, "partial_chunks": 0, "salvaged": 0, "corrupt_chunks": 0, "bytes_lost": 0}
    view = memoryview(data)

    def inner(buf: bytes, partial: bool) -> int:
        n = 0
        for op, a, b in iter_records(buf):
            c = memoryview(buf)[a:b]
            if op == OP_SCHEMA:
                s = parse_schema(c)
                schemas[s.id] = s
            elif op == OP_CHANNEL:
                ch = parse_channel(c)
                channels[ch.id] = ch
            elif op == OP_MESSAGE:
                cid, _, lt, pt = struct.unpack_from("<HIQQ", buf, a)
                messages.append((cid, lt, pt, bytes(buf[a + 22 : b])))
                n += 1
        return n

    pos = 8
    end_of_data = len(data)
    for op, a, b in iter_records(view, 8):
        pos = b
        if op == OP_CHUNK:
            try:
                _, _, raw = decompress_chunk(view[a:b])
            except (BagFormatError, struct.error):
                stats["corrupt_chunks"] += 1
                continue
            inner(raw, False)
            stats["complete_chunks"] += 1
        elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
            inner(bytes(view[a - 9 : b]), False)
        elif op in (OP_DATA_END, OP_FOOTER):
            end_of_data = pos
            break
    if pos < end_of_data:
        # an unfinished record at the end: salvage what a chunk's stream still decodes
        tail = view[pos:]
        stats["bytes_lost"] = len(tail)
        if len(tail) > 9 + 40 and tail[0] == OP_CHUNK:
            raw = _partial_zstd(tail[9:])
            got = inner(raw, True)
            if got:
                stats["partial_chunks"] += 1
                stats["salvaged"] = got
    return schemas, channels, messages, stats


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
            schemas, channels, messages, stats = scan_mcap(f)
            report.files += 1
            report.complete_chunks += stats["complete_chunks"]
            report.partial_chunks += stats["partial_chunks"]
            report.messages_salvaged += stats["salvaged"]
            report.corrupt_chunks += stats["corrupt_chunks"]
            report.bytes_lost += stats["bytes_lost"]
            if not stats["bytes_lost"] and not stats["corrupt_chunks"]:
                report.was_complete.append(f.name)
            for ch in channels.values():
                schema = schemas.get(ch.schema_id)
                if schema is None:
                    continue
                meta = old_meta.get(ch.topic, {})
                try:
                    qos = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "") or "[]") or None
                except yaml.YAMLError:
                    qos = None
                writer.add_topic(
                    ch.topic,
                    schema.name,
                    qos if isinstance(qos, list) else None,
                    definition=(schema.data.decode("utf-8", "replace"), str(meta.get("type_description_hash", ""))),
                )
            for cid, lt, pt, data in sorted(messages, key=lambda m: m[1]):
                found = channels.get(cid)
                if found is None or found.topic not in writer.topics:
                    continue
                writer.write(found.topic, lt, data, pt)
                report.messages_kept += 1
                report.per_topic[found.topic] = report.per_topic.get(found.topic, 0) + 1
    finally:
        writer.close()
    return report
