"""rosbag2-compatible MCAP bag directories: ``metadata.yaml`` plus ``<name>_<i>.mcap`` files.

:class:`BagWriter` takes serialized messages as received (no re-encoding), splits
into a new file by size or duration on request, keeps per-topic counts and drop
counts, and writes ``metadata.yaml`` (rosbag2 version 9) at every split and at
close. Each ``.mcap`` is complete on its own: embedded schemas, channel QoS
metadata and a ``rosbag2`` metadata record, like ``ros2 bag record -s mcap``.

Every declared topic gets its schema and channel records in every ``.mcap`` at
once (outside chunks), also a topic that never receives a message: tools such as
``rosbags-convert`` expect a channel for each topic ``metadata.yaml`` lists, and
a damaged chunk cannot take a topic's definition with it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from regen_suspension.bags.mcap_file import McapWriter
from regen_suspension.bags.msgdefs import message_definition
from regen_suspension.errors import UserError

__all__ = [
    "INFINITE_DURATION",
    "BagWriter",
    "TopicRecord",
    "bag_metadata",
    "default_qos",
    "dump_qos",
    "existing_bag_error",
    "write_metadata_yaml",
]

# rosbag2 writes "infinite" QoS durations as the largest rmw_time_t.
INFINITE_DURATION = {"sec": 9223372036, "nsec": 854775807}
ROSBAG2_VERSION = 9


def default_qos() -> dict[str, Any]:
    """rclpy's default publisher QoS (reliable, volatile, keep_last 10) in rosbag2 v9 form."""
    return {
        "history": "keep_last",
        "depth": 10,
        "reliability": "reliable",
        "durability": "volatile",
        "deadline": dict(INFINITE_DURATION),
        "lifespan": dict(INFINITE_DURATION),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE_DURATION),
        "avoid_ros_namespace_conventions": False,
    }


def dump_qos(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` string rosbag2 stores in channel metadata (YAML list)."""
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False, sort_keys=False).strip()


@dataclass
class TopicRecord:
    """One recorded topic and its counters."""

    name: str
    type: str
    qos: list[dict[str, Any]]
    type_hash: str = ""
    count: int = 0
    dropped: int = 0
    channel_id: int | None = None  # in the current file
    schema_encoding: str = "ros2msg"  # "" with no schema
    message_encoding: str = "cdr"


@dataclass
class _FileRecord:
    path: str
    start: int = 2**63 - 1
    end: int = 0
    count: int = 0


def bag_metadata(
    topics: Sequence[TopicRecord],
    files: Sequence[_FileRecord],
    *,
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (rosbag2 version 9, storage mcap)."""
    starts = [f.start for f in files if f.count]
    ends = [f.end for f in files if f.count]
    start = min(starts) if starts else 0
    duration = max(ends) - start if ends else 0
    return {
        "version": ROSBAG2_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(sum(t.count for t in topics)),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": t.message_encoding,
                    "offered_qos_profiles": t.qos,
                    "type_description_hash": t.type_hash,
                },
                "message_count": int(t.count),
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [
            {
                "path": f.path,
                "starting_time": {"nanoseconds_since_epoch": int(f.start if f.count else 0)},
                "duration": {"nanoseconds": int(f.end - f.start if f.count else 0)},
                "message_count": int(f.count),
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": "jazzy",
    }


# libyaml's emitter when PyYAML has it (the same YAML, ~10x faster than the pure-Python one: a
# recorder rewrites metadata.yaml every few seconds while it records)
_DUMPER: Any = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _yaml_text(data: Any) -> str:
    return str(yaml.dump(data, Dumper=_DUMPER, default_flow_style=False, sort_keys=False))


def write_metadata_yaml(directory: str | os.PathLike[str], info: Mapping[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically (temp file, then rename)."""
    d = Path(directory)
    tmp = d / "metadata.yaml.tmp"
    text = _yaml_text({"rosbag2_bagfile_information": dict(info)})
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, d / "metadata.yaml")


class _Target(NamedTuple):
    """Where a block of one topic's messages goes: its record, file, channel and MCAP writer."""

    rec: TopicRecord
    file: _FileRecord
    channel_id: int
    writer: McapWriter

    def book(self, n: int, lo: int, hi: int) -> None:
        """Count ``n`` messages with log times in ``[lo, hi]`` [ns] for the topic and the file."""
        self.rec.count += n
        f = self.file
        f.count += n
        if lo < f.start:
            f.start = lo
        if hi > f.end:
            f.end = hi


def existing_bag_error(directory: str | Path) -> str | None:
    """Why ``directory`` cannot take a new bag (it exists and is a file or not empty), or None.

    :class:`BagWriter` refuses such a directory; ``up --bag`` asks before it starts any node.
    """
    d = Path(directory)
    if d.exists() and (not d.is_dir() or any(d.iterdir())):
        return f"bag directory {d} exists already; not overwriting"
    return None


class BagWriter:
    """Write a rosbag2 MCAP bag directory from serialized messages.

    Parameters
    ----------
    directory
        Bag directory to create; must not exist (or be empty).
    max_bytes
        Start a new ``.mcap`` once the current one reaches this size (0: never).
    max_duration_s
        Start a new ``.mcap`` once the current one spans this much log time (0: never).
    chunk_size
        Uncompressed chunk size [bytes]; a killed writer loses at most one chunk.
    compression
        ``"zstd"`` (default) or ``""``.
    zstd_level
        zstd compression level of the chunks (the recorder uses 1: a third less CPU per
        chunk than 3, files ~2 % larger; any level reads the same).
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        *,
        max_bytes: int = 0,
        max_duration_s: float = 0.0,
        chunk_size: int = 1 << 20,
        compression: str = "zstd",
        zstd_level: int = 3,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.directory = Path(directory)
        taken = existing_bag_error(self.directory)
        if taken:
            raise UserError(taken)
        created = not self.directory.exists()
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create bag directory {self.directory}: {exc.strerror or exc}") from None
        self.max_bytes = int(max_bytes)
        self.max_duration_ns = int(max_duration_s * 1e9)
        self.chunk_size = chunk_size
        self.compression = compression
        self.zstd_level = int(zstd_level)
        self.custom_data = dict(custom_data or {})
        self.topics: dict[str, TopicRecord] = {}
        self.files: list[_FileRecord] = []
        self._writer: McapWriter | None = None
        self._schema_ids: dict[str, int] = {}
        self._defs: dict[str, tuple[str, str]] = {}
        self._closed = False
        try:
            self._open_next()
        except OSError as exc:
            if self._writer is not None:
                self._writer.abort()
            if created:
                import shutil

                shutil.rmtree(self.directory, ignore_errors=True)
            raise UserError(f"cannot write bag directory {self.directory}: {exc.strerror or exc}") from None

    # -- files ---------------------------------------------------------------
    def _open_next(self) -> None:
        name = f"{self.directory.name}_{len(self.files)}.mcap"
        self._writer = McapWriter(
            self.directory / name, chunk_size=self.chunk_size, compression=self.compression, zstd_level=self.zstd_level
        )
        self.files.append(_FileRecord(name))
        self._schema_ids = {}
        for t in self.topics.values():
            t.channel_id = None
            self._channel(t)
        self._write_metadata()

    def _close_current(self) -> None:
        w = self._writer
        if w is None:
            return
        info = bag_metadata(list(self.topics.values()), self.files, custom_data=self.custom_data)
        w.add_metadata("rosbag2", {"serialized_metadata": _yaml_text(info)})
        w.close()
        self._writer = None

    def _write_metadata(self) -> None:
        write_metadata_yaml(
            self.directory, bag_metadata(list(self.topics.values()), self.files, custom_data=self.custom_data)
        )

    @property
    def current_file(self) -> Path:
        """The ``.mcap`` being written."""
        return self.directory / self.files[-1].path

    # -- topics --------------------------------------------------------------
    def add_topic(
        self,
        name: str,
        msgtype: str,
        qos: Sequence[Mapping[str, Any]] | None = None,
        *,
        definition: tuple[str, str] | None = None,
        schema_encoding: str = "ros2msg",
        message_encoding: str = "cdr",
    ) -> TopicRecord:
        """Declare a topic; its schema and channel records are written at once.

        ``definition`` is ``(schema text, RIHS01 hash)``; by default it is looked
        up from the installed ``.msg`` files (:func:`.msgdefs.message_definition`).
        ``schema_encoding`` and ``message_encoding`` default to rosbag2's
        ``ros2msg``/``cdr``; :mod:`.recover` passes a foreign bag's own encodings
        (``schema_encoding=""``: a channel without schema).
        """
        if name in self.topics:
            return self.topics[name]
        if definition is not None:
            text, type_hash = definition
        elif schema_encoding:
            text, type_hash = message_definition(msgtype)
        else:
            text, type_hash = "", ""
        rec = TopicRecord(
            name,
            msgtype,
            [dict(q) for q in (qos or [default_qos()])],
            type_hash,
            schema_encoding=schema_encoding,
            message_encoding=message_encoding,
        )
        self._defs[f"{schema_encoding}:{msgtype}"] = (text, type_hash)
        self.topics[name] = rec
        if self._writer is not None:
            self._channel(rec)
        return rec

    def _channel(self, rec: TopicRecord) -> int:
        w = self._writer
        assert w is not None
        key = f"{rec.schema_encoding}:{rec.type}"
        if not rec.schema_encoding:
            sid = 0
        elif key in self._schema_ids:
            sid = self._schema_ids[key]
        else:
            text, _ = self._defs[key]
            sid = self._schema_ids[key] = w.add_schema(rec.type, rec.schema_encoding, text.encode())
        rec.channel_id = w.add_channel(rec.name, sid, rec.message_encoding, {"offered_qos_profiles": dump_qos(rec.qos)})
        return rec.channel_id

    # -- messages --------------------------------------------------------------
    def write(
        self, topic: str, log_time_ns: int, data: bytes | bytearray | memoryview, publish_time_ns: int = 0
    ) -> None:
        """Append one serialized message of a declared topic."""
        t = self._target(topic, log_time_ns)
        t.writer.write(t.channel_id, log_time_ns, data, publish_time_ns)
        t.book(1, log_time_ns, log_time_ns)

    def write_batch(
        self,
        topic: str,
        log_times_ns: Sequence[int],
        payloads: Sequence[bytes | bytearray | memoryview],
        publish_times_ns: Sequence[int] | None = None,
    ) -> None:
        """Append several serialized messages of one topic (a recorder's take of one pass).

        The same records as one :meth:`write` per message; a split by size or duration
        happens before the block (a file may run one block past ``max_bytes`` or
        ``max_duration_s``).
        """
        n = len(log_times_ns)
        if n == 0:
            return
        t = self._target(topic, log_times_ns[0])
        t.writer.write_batch(t.channel_id, log_times_ns, payloads, publish_times_ns)
        t.book(n, min(log_times_ns), max(log_times_ns))

    def write_many(self, topic: str, log_times_ns: Any, payloads: Any) -> None:
        """Append a block of messages of one topic: ``payloads`` is an ``(n, L)`` uint8 matrix."""
        import numpy as np

        lt = np.asarray(log_times_ns, dtype=np.int64)
        if lt.size == 0:
            return
        t = self._target(topic, int(lt[0]))
        t.writer.write_many(t.channel_id, lt, payloads)
        t.book(int(lt.size), int(lt.min()), int(lt.max()))

    def _target(self, topic: str, first_log_time_ns: int) -> _Target:
        """The topic's record, the file a block starting at ``first_log_time_ns`` goes to (split
        first when the current one is full by size or duration) and the topic's channel there."""
        rec = self.topics[topic]
        f = self.files[-1]
        if f.count and (
            (self.max_bytes and self._writer is not None and self._writer.bytes_written >= self.max_bytes)
            or (self.max_duration_ns and first_log_time_ns - f.start >= self.max_duration_ns)
        ):
            self.split()
            f = self.files[-1]
        cid = rec.channel_id if rec.channel_id is not None else self._channel(rec)
        assert self._writer is not None
        return _Target(rec, f, cid, self._writer)

    def note_dropped(self, topic: str, n: int) -> None:
        """Count ``n`` messages of ``topic`` known lost before they reached the writer."""
        if topic in self.topics and n > 0:
            self.topics[topic].dropped += n

    def split(self) -> None:
        """Finish the current ``.mcap`` and continue in a new one."""
        self._close_current()
        self._open_next()

    def flush(self) -> None:
        """Close the open chunk and refresh ``metadata.yaml``."""
        if self._writer is not None:
            self._writer.flush()
        self._write_metadata()

    @property
    def dropped(self) -> dict[str, int]:
        """Messages known lost per topic (only topics with losses)."""
        return {t.name: t.dropped for t in self.topics.values() if t.dropped}

    def close(self) -> dict[str, Any]:
        """Finish the bag; returns the metadata written to ``metadata.yaml``."""
        if self._closed:
            return bag_metadata(list(self.topics.values()), self.files, custom_data=self.custom_data)
        drops = self.dropped
        if drops:
            self.custom_data["dropped_messages"] = yaml.safe_dump(drops, default_flow_style=True).strip()
        self.custom_data.setdefault("closed_utc", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
        self._close_current()
        self._closed = True
        info = bag_metadata(list(self.topics.values()), self.files, custom_data=self.custom_data)
        write_metadata_yaml(self.directory, info)
        return info

    def abort(self) -> None:
        """Close the current file without summary (after a write error); ``bag recover`` repairs it."""
        if self._writer is not None:
            try:
                self._writer.abort()
            except OSError:
                pass
            self._writer = None
        self._closed = True

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
