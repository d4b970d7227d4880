"""Open bags (a rosbag2 directory or a bare ``.mcap``) and read them fast.

:class:`Bag` lists topics with types, counts, times and QoS from the MCAP
summaries (no message is read for that), iterates raw messages in global time
order with bounded memory (for replay), and decodes chosen fields of a topic
into numpy arrays with :mod:`.cdr` (for analysis and export).

Every problem with the input (missing path, not an MCAP, killed writer,
corrupt chunk, unknown topic or field) raises :class:`BagError`, a
:class:`~regen_suspension.errors.UserError`, with one readable line.
"""

from __future__ import annotations

import heapq
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from regen_suspension.bags.cdr import decode_fields, field_paths
from regen_suspension.bags.mcap_file import OP_MESSAGE, BagFormatError, McapFile, iter_records
from regen_suspension.bags.msgdefs import MessageDefinitionError, parse_definition

__all__ = ["Bag", "BagError", "TopicInfo", "bag_files"]

BagError = BagFormatError


@dataclass
class TopicInfo:
    """One topic across the files of a bag."""

    name: str
    type: str
    count: int = 0
    start_ns: int = 0
    end_ns: int = 0
    qos: str = ""
    definition: str = ""
    channels: list[tuple[int, int]] = field(default_factory=list)  # (file index, channel id)

    @property
    def rate_hz(self) -> float:
        """Mean message rate over the topic's own time span [Hz]."""
        span = (self.end_ns - self.start_ns) * 1e-9
        return (self.count - 1) / span if self.count > 1 and span > 0 else float("nan")


def bag_files(path: str | os.PathLike[str]) -> tuple[Path | None, list[Path]]:
    """``(bag directory or None, .mcap files in order)`` for a directory or a file.

    Raises
    ------
    BagError
        Missing path, a directory without ``.mcap`` files, or a non-MCAP file.
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f"no such bag: {p}")
    if p.is_dir():
        meta = p / "metadata.yaml"
        files: list[Path] = []
        if meta.is_file():
            try:
                info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
                listed = info.get("relative_file_paths", []) or []
                if not isinstance(listed, list) or not all(isinstance(f, str) for f in listed):
                    raise TypeError("relative_file_paths is not a list of paths")
            except (yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError, OSError) as exc:
                raise BagError(f"{meta}: not a rosbag2 metadata file ({type(exc).__name__})") from None
            if info.get("storage_identifier", "mcap") != "mcap":
                raise BagError(f"{p}: storage {info.get('storage_identifier')!r} is not supported (only mcap)")
            files = _listed_files(p, meta, listed)
            files = [f for f in files if f.exists()] or sorted(p.glob("*.mcap"), key=_split_index)
        else:
            files = sorted(p.glob("*.mcap"), key=_split_index)
        if not files:
            raise BagError(f"{p}: no .mcap files in this directory")
        return p, files
    with open(p, "rb") as f:
        head = f.read(8)
    if head != b"\x89MCAP0\r\n":
        raise BagError(f"{p}: not an MCAP file or bag directory")
    return None, [p]


def _listed_files(directory: Path, meta: Path, listed: list[str]) -> list[Path]:
    """The files ``metadata.yaml`` lists, each once, all inside the bag directory.

    A path escaping the directory (``../other.mcap``, an absolute path, a symlink
    pointing out) is refused: a bag names its own files, never others.
    """
    root = directory.resolve()
    out: list[Path] = []
    seen: set[Path] = set()
    for name in listed:
        f = directory / name
        real = f.resolve()
        if Path(name).is_absolute() or not real.is_relative_to(root) or real == root:
            raise BagError(f"{meta}: relative_file_paths entry {name!r} is outside the bag directory; refused")
        if real in seen:
            continue  # listed twice: read once (counts, exports and replay are not doubled)
        seen.add(real)
        out.append(f)
    return out


def _split_index(p: Path) -> tuple[int, str]:
    stem = p.stem
    tail = stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else 0, stem)


class Bag:
    """A bag opened for reading (all its ``.mcap`` files)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.directory, paths = bag_files(path)
        self.files: list[McapFile] = []
        try:
            for p in paths:
                self.files.append(McapFile(p))
        except BagError:
            self.close()
            raise
        self.topics: dict[str, TopicInfo] = {}
        self._defs: dict[str, Any] = {}
        for i, f in enumerate(self.files):
            for cid, ch in f.channels.items():
                schema = f.schemas.get(ch.schema_id)
                typename = schema.name if schema else ""
                t = self.topics.get(ch.topic)
                if t is None:
                    t = self.topics[ch.topic] = TopicInfo(
                        ch.topic,
                        typename,
                        qos=ch.metadata.get("offered_qos_profiles", ""),
                        definition=schema.data.decode("utf-8", "replace") if schema else "",
                        start_ns=2**63,
                    )
                t.channels.append((i, cid))
        self._times()

    def _times(self) -> None:
        for f in self.files:
            for cid, ch in f.channels.items():
                self.topics[ch.topic].count += f.channel_counts.get(cid, 0)
        # per-topic first/last times from the message indexes of the first and last chunk holding it
        for t in self.topics.values():
            first, last = 2**63, 0
            for i, cid in t.channels:
                f = self.files[i]
                chunks = [c for c in f.chunks if cid in c.index_offsets]
                for c in chunks[:1] + chunks[-1:]:
                    idx = f.message_index(c, {cid}).get(cid)
                    if idx is not None and idx.size:
                        first = min(first, int(idx[:, 0].min()))
                        last = max(last, int(idx[:, 0].max()))
            t.start_ns, t.end_ns = (first, last) if last else (0, 0)

    @property
    def start_ns(self) -> int:
        """Earliest log time [ns]."""
        s = [f.start_time for f in self.files if f.message_count]
        return min(s) if s else 0

    @property
    def end_ns(self) -> int:
        """Latest log time [ns]."""
        e = [f.end_time for f in self.files if f.message_count]
        return max(e) if e else 0

    @property
    def message_count(self) -> int:
        """Messages in all files."""
        return sum(f.message_count for f in self.files)

    def close(self) -> None:
        """Close every file."""
        for f in self.files:
            f.close()

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def metadata_yaml(self) -> dict[str, Any] | None:
        """``rosbag2_bagfile_information`` of ``metadata.yaml`` (None for a bare .mcap)."""
        if self.directory is None or not (self.directory / "metadata.yaml").is_file():
            return None
        data = yaml.safe_load((self.directory / "metadata.yaml").read_text(encoding="utf-8"))
        info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
        return info if isinstance(info, dict) else None

    # -- definitions --------------------------------------------------------
    def definitions(self, topic: str) -> Any:
        """Parsed field definitions of a topic's type (from the embedded schema)."""
        t = self.topic(topic)
        if t.type not in self._defs:
            if not t.definition:
                raise BagError(f"{topic}: the bag holds no message definition for {t.type or 'this topic'}")
            try:
                self._defs[t.type] = parse_definition(t.type, t.definition)
            except MessageDefinitionError as exc:
                raise BagError(f"{topic}: {exc}") from None
        return self._defs[t.type]

    def topic(self, name: str) -> TopicInfo:
        """Info of one topic; a clear error naming the topics there are if it is absent."""
        if name not in self.topics:
            have = ", ".join(sorted(self.topics)) or "none"
            raise BagError(f"topic {name} is not in {self.path} (topics: {have})")
        return self.topics[name]

    def fields(self, topic: str) -> list[tuple[str, str]]:
        """Decodable field paths of a topic with their kinds."""
        t = self.topic(topic)
        return field_paths(self.definitions(topic), _norm(t.type))

    # -- reading --------------------------------------------------------------
    def read_fields(self, topic: str, paths: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """Decode fields of every message of ``topic``; ``"log_time"`` [ns] is always included.

        Parameters
        ----------
        paths
            Dotted field paths (all leaves if None).
        """
        return self.read_topics({topic: None if paths is None else list(paths)})[topic]

    def read_topics(self, spec: dict[str, list[str] | None]) -> dict[str, dict[str, np.ndarray]]:
        """Decode fields of several topics in one pass (each chunk decompressed once).

        ``spec`` maps topic to field paths (None: all leaves). Each result holds
        ``"log_time"`` [ns] and the fields, sorted by log time.
        """
        plan: dict[str, tuple[Any, str, list[str] | None]] = {}
        for topic, paths in spec.items():
            t = self.topic(topic)
            defs = self.definitions(topic)
            typename = _norm(t.type)
            if paths is not None:
                known = {p for p, _ in field_paths(defs, typename)}
                for p in paths:
                    if p not in known:
                        raise BagError(f"{topic} ({t.type}) has no field {p!r}; fields: {', '.join(sorted(known))}")
            plan[topic] = (defs, typename, paths)
        # columns are preallocated from the message counts of the summary and filled chunk by chunk,
        # so memory peaks at the size of the result (no list of pieces to concatenate)
        cols: dict[str, dict[str, np.ndarray]] = {topic: {} for topic in spec}
        fill: dict[str, int] = dict.fromkeys(spec, 0)
        extra: dict[str, dict[str, list[np.ndarray]]] = {topic: {} for topic in spec}
        for fi, f in enumerate(self.files):
            by_cid = {cid: topic for topic in spec for i, cid in self.topics[topic].channels if i == fi}
            if not by_cid:
                continue
            for raw, idx in f.channel_payloads(set(by_cid)):
                buf = np.frombuffer(raw, dtype=np.uint8)
                for cid, (lt, st, ln) in idx.items():
                    topic = by_cid[cid]
                    defs, typename, paths = plan[topic]
                    if int((st + ln).max()) > buf.size or int(ln.min()) < 0:
                        raise BagError(f"{f.path}: message index points outside its chunk (corrupt file)")
                    try:
                        out = decode_fields(defs, typename, buf, st, ln, paths)
                    except BagError as exc:
                        raise BagError(f"{topic}: {exc}") from None
                    c = cols[topic]
                    n = lt.size
                    cap = self.topics[topic].count
                    i0 = fill[topic]
                    if i0 + n > cap:  # more messages than the summary said: keep the rest aside
                        ex = extra[topic]
                        ex.setdefault("log_time", []).append(lt)
                        for k, v in out.items():
                            ex.setdefault(k, []).append(v)
                        continue
                    if "log_time" not in c:
                        c["log_time"] = np.empty(cap, dtype=np.int64)
                    c["log_time"][i0 : i0 + n] = lt
                    for k, v in out.items():
                        if k not in c:
                            c[k] = np.empty((cap, *v.shape[1:]), dtype=v.dtype)
                        c[k][i0 : i0 + n] = v
                    fill[topic] = i0 + n
        result: dict[str, dict[str, np.ndarray]] = {}
        for topic, c in cols.items():
            if fill[topic] == 0 and not extra[topic]:
                empty: dict[str, np.ndarray] = {"log_time": np.zeros(0, dtype=np.int64)}
                for p in plan[topic][2] or []:
                    empty[p] = np.zeros(0)
                result[topic] = empty
                continue
            res = {k: v[: fill[topic]] for k, v in c.items()}
            for k, pieces in extra[topic].items():
                res[k] = np.concatenate([res[k], *pieces]) if k in res else np.concatenate(pieces)
            order = np.argsort(res["log_time"], kind="stable")
            if not np.all(order[:-1] < order[1:]):
                res = {k: v[order] for k, v in res.items()}
            result[topic] = res
        return result

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, int, bytes]]:
        """Yield ``(topic, log_time_ns, publish_time_ns, cdr bytes)`` in log-time order (all files)."""
        wanted = set(self.topics) if topics is None else set(topics)
        for name in wanted:
            self.topic(name)
        heap: list[tuple[int, int, str, int, bytes]] = []
        seq = 0
        for f in self.files:
            ids = {cid: ch.topic for cid, ch in f.channels.items() if ch.topic in wanted}
            if not ids:
                continue
            chunks = f.chunks
            for k, chunk in enumerate(chunks):
                if chunk.index_offsets and not (set(ids) & set(chunk.index_offsets)):
                    continue
                raw = f.read_chunk(chunk)
                for op, a, b in iter_records(raw):
                    if op == OP_MESSAGE:
                        cid, _, lt, pt = struct.unpack_from("<HIQQ", raw, a)
                        if cid in ids:
                            heapq.heappush(heap, (lt, seq, ids[cid], pt, raw[a + 22 : b]))
                            seq += 1
                horizon = chunks[k + 1].start if k + 1 < len(chunks) else 2**64
                while heap and heap[0][0] < horizon:
                    lt, _, topic, pt, data = heapq.heappop(heap)
                    yield topic, lt, pt, data
            while heap:
                lt, _, topic, pt, data = heapq.heappop(heap)
                yield topic, lt, pt, data


def _norm(typename: str) -> str:
    parts = typename.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else typename
