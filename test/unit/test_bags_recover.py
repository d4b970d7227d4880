"""``bag recover`` on a corpus of damaged bags, checked against an independent reader.

Every case damages a copy of a known bag (truncation at several offsets, flipped
bytes in the first/middle/last chunk or in a chunk header, garbage appended, an
empty file, a foreign-schema bag from the ``mcap`` library) and asserts:

* the messages kept are exactly those the ``mcap`` library (with CRC checks) can
  still decode from the intact chunks of the damaged file, plus at most a prefix
  of the one chunk cut by a truncation (salvaged, byte-identical to the original);
* the report counts them per topic, with their time span, and its losses add up
  (the unflushed tail of a file without footer is never "lost: nothing");
* the result opens in our reader and in the ``mcap`` library.
"""

from __future__ import annotations

import io
import json
import shutil
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from regen_suspension.bags.reader import Bag
from regen_suspension.bags.recover import recover_bag
from regen_suspension.bags.writer import BagWriter
from regen_suspension.cli import main as cli_main

TYPES = {
    "/a": "std_msgs/msg/String",
    "/b": "std_msgs/msg/String",
    "/c": "sensor_msgs/msg/BatteryState",
    "/never": "std_msgs/msg/String",  # declared, no message
}
N = {"/a": 600, "/b": 600, "/c": 60, "/never": 0}


def _payload(topic: str, i: int) -> bytes:
    return f"{topic}:{i}:".encode() * (3 + i % 5)


def _write_ours(d: Path) -> None:
    w = BagWriter(d, chunk_size=6000)
    for t, ty in TYPES.items():
        w.add_topic(t, ty)
    for i in range(600):
        for t in ("/a", "/b"):
            w.write(t, 10**18 + i * 1_000_000 + (t == "/b"), _payload(t, i))
        if i % 10 == 0:
            w.write("/c", 10**18 + i * 1_000_000 + 2, _payload("/c", i))
    w.close()


def _write_foreign(path: Path) -> None:
    """A bag of another writer: JSON schema, channels only inside the first chunk (mcap library)."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f, chunk_size=4000)
        w.start(profile="", library="test")
        sid = w.register_schema("Point", "jsonschema", json.dumps({"type": "object"}).encode())
        cids = [w.register_channel(f"/p{k}", "json", sid) for k in range(2)]
        for i in range(400):
            for k, cid in enumerate(cids):
                w.add_message(cid, 5_000 + i * 10 + k, json.dumps({"x": i, "k": k}).encode(), 5_000 + i * 10 + k)
        w.finish()


@pytest.fixture(scope="module")
def originals(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("orig")
    _write_ours(base / "ours")
    _write_foreign(base / "foreign.mcap")
    return {"ours": base / "ours" / "ours_0.mcap", "foreign": base / "foreign.mcap"}


def _layout(path: Path) -> tuple[list[tuple[int, int]], dict[int, str], Counter[str]]:
    """Chunk (offset, length) list, channel id -> topic, counts per topic (intact original, mcap library)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    chunks = sorted((ci.chunk_start_offset, ci.chunk_length) for ci in summary.chunk_indexes)
    topics = {cid: ch.topic for cid, ch in summary.channels.items()}
    counts = Counter({topics[c]: n for c, n in summary.statistics.channel_message_counts.items()})
    return chunks, topics, counts


def _chunk_messages(data: bytes, offset: int, length: int, topics: dict[int, str]) -> list[tuple[str, int, bytes]]:
    """The messages of the chunk record at ``offset`` (mcap library, CRC checked); raises if damaged."""
    stream = ReadDataStream(io.BytesIO(data[offset + 9 : offset + length]))
    chunk = Chunk.read(stream)
    return [
        (topics[r.channel_id], r.log_time, r.data)
        for r in breakup_chunk(chunk, validate_crc=True)
        if isinstance(r, Message)
    ]


def _independent(
    damaged: bytes, original: bytes, chunks: list[tuple[int, int]], topics: dict[int, str]
) -> tuple[Counter[tuple[str, int, bytes]], list[tuple[str, int, bytes]]]:
    """What the mcap library still decodes from the damaged file's chunks, and the messages of a cut chunk."""
    intact: Counter[tuple[str, int, bytes]] = Counter()
    cut: list[tuple[str, int, bytes]] = []
    for off, length in chunks:
        if off + length <= len(damaged):
            try:
                intact.update(_chunk_messages(damaged, off, length, topics))
            except Exception:  # any failure of the independent reader means "damaged"
                pass
        elif off < len(damaged):
            cut = sorted(_chunk_messages(original, off, length, topics), key=lambda m: m[1])
    return intact, cut


def _recovered(out: Path) -> Counter[tuple[str, int, bytes]]:
    got: Counter[tuple[str, int, bytes]] = Counter()
    for f in sorted(out.glob("*.mcap")):
        with open(f, "rb") as fh:
            for _, ch, msg in make_reader(fh).iter_messages():
                got[(ch.topic, msg.log_time, msg.data)] += 1
    return got


def _flip(
    where: Callable[[list[tuple[int, int]]], int], n: int = 16
) -> Callable[[bytes, list[tuple[int, int]]], bytes]:
    def damage(data: bytes, chunks: list[tuple[int, int]]) -> bytes:
        b = bytearray(data)
        at = where(chunks)
        for k in range(at, at + n):
            b[k] ^= 0xA5
        return bytes(b)

    return damage


def _cut(where: Callable[[list[tuple[int, int]], int], int]) -> Callable[[bytes, list[tuple[int, int]]], bytes]:
    return lambda data, chunks: data[: where(chunks, len(data))]


DAMAGE: dict[str, Callable[[bytes, list[tuple[int, int]]], bytes]] = {
    "flip_first_chunk": _flip(lambda c: c[0][0] + c[0][1] // 2),
    "flip_middle_chunk": _flip(lambda c: c[len(c) // 2][0] + 60),
    "flip_last_chunk": _flip(lambda c: c[-1][0] + c[-1][1] - 40),
    "flip_chunk_header_length": _flip(lambda c: c[1][0] + 2, 3),
    "flip_chunk_header_compression": _flip(lambda c: c[2][0] + 42, 2),
    "cut_in_first_chunk": _cut(lambda c, n: c[0][0] + c[0][1] // 3),
    "cut_in_middle_chunk": _cut(lambda c, n: c[len(c) // 2][0] + c[len(c) // 2][1] * 2 // 3),
    "cut_after_chunk": _cut(lambda c, n: c[3][0] + c[3][1]),
    "cut_in_chunk_header": _cut(lambda c, n: c[4][0] + 20),
    "cut_in_summary": _cut(lambda c, n: c[-1][0] + c[-1][1] + (n - c[-1][0] - c[-1][1]) // 2),
    "cut_one_byte": _cut(lambda c, n: n - 1),
    "garbage_appended": lambda data, chunks: data + b"\x06garbage" * 300,
    "intact": lambda data, chunks: data,
}


@pytest.mark.parametrize("kind", ["ours", "foreign"])
@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_recover_keeps_exactly_the_intact_messages(
    originals: dict[str, Path], tmp_path: Path, kind: str, case: str
) -> None:
    src = originals[kind]
    original = src.read_bytes()
    chunks, topics, counts = _layout(src)
    assert len(chunks) >= 6
    damaged = DAMAGE[case](original, chunks)
    if kind == "ours":
        bag = tmp_path / "bag"
        shutil.copytree(src.parent, bag)
        (bag / src.name).write_bytes(damaged)
    else:
        bag = tmp_path / "foreign.mcap"
        bag.write_bytes(damaged)
    intact, cut = _independent(damaged, original, chunks, topics)
    report = recover_bag(bag, tmp_path / "out")
    got = _recovered(tmp_path / "out")

    salvaged = got - intact
    assert intact - got == Counter(), f"{case}: intact messages missing"
    assert sum(salvaged.values()) == report.messages_salvaged
    assert list(salvaged.elements()) == [] or sorted(salvaged.elements(), key=lambda m: m[1]) == cut[: len(salvaged)]
    assert report.messages_kept == sum(got.values())
    per_topic = Counter(m[0] for m in got.elements())
    for topic, n in per_topic.items():
        s = report.topics[topic]
        assert s.kept == n
        times = [m[1] for m in got.elements() if m[0] == topic]
        assert (s.start_ns, s.end_ns) == (min(times), max(times))
    footer = damaged.endswith(b"\x89MCAP0\r\n") or case == "garbage_appended"
    data_end_kept = len(damaged) > chunks[-1][0] + chunks[-1][1] + 9
    if got == Counter(original_messages(original, chunks, topics)):
        assert report.messages_lost == 0
    if kind == "ours" or footer:  # statistics or metadata.yaml know the true counts
        for topic, n in counts.items():
            assert report.topics[topic].kept + report.topics[topic].lost == n, (case, topic)
    if not footer and not data_end_kept:
        assert report.lost_unknown and "lost: nothing" not in report.summary()
        assert "unflushed tail" in report.summary()
    if case == "intact" or case == "garbage_appended":
        assert report.nothing_lost and "lost: nothing" in report.summary()
    # every topic the source declared is in the result, with its channel (also /never)
    with Bag(tmp_path / "out") as b:
        if kind == "ours":
            assert set(b.topics) == set(TYPES)
        assert b.message_count == report.messages_kept


def original_messages(
    data: bytes, chunks: list[tuple[int, int]], topics: dict[int, str]
) -> list[tuple[str, int, bytes]]:
    return [m for off, length in chunks for m in _chunk_messages(data, off, length, topics)]


def test_corrupt_first_chunk_costs_only_that_chunk(originals: dict[str, Path], tmp_path: Path) -> None:
    src = originals["ours"]
    chunks, topics, counts = _layout(src)
    bag = tmp_path / "bag"
    shutil.copytree(src.parent, bag)
    (bag / src.name).write_bytes(DAMAGE["flip_first_chunk"](src.read_bytes(), chunks))
    report = recover_bag(bag, tmp_path / "out")
    first = Counter(m[0] for m in _chunk_messages(src.read_bytes(), *chunks[0], topics))
    assert report.corrupt_chunks == 1
    for topic, n in counts.items():
        assert report.topics[topic].lost == first.get(topic, 0)
        assert report.topics[topic].kept == n - first.get(topic, 0)
    assert "lost: nothing" not in report.summary()


def test_killed_writer_reports_the_tail(tmp_path: Path) -> None:
    """A writer that never closed: the open chunk is gone and the report says so."""
    w = BagWriter(tmp_path / "k", chunk_size=4000)
    w.add_topic("/a", "std_msgs/msg/String")
    for i in range(500):
        w.write("/a", 1000 + i, _payload("/a", i))
    w.flush()
    for i in range(500, 520):
        w.write("/a", 1000 + i, _payload("/a", i))  # still in memory when "killed"
    w._writer._f.flush()  # type: ignore[union-attr]
    report = recover_bag(tmp_path / "k", tmp_path / "out")
    assert report.messages_kept == 500
    assert report.lost_unknown
    assert "unflushed tail" in report.summary() and "lost: nothing" not in report.summary()


def test_recover_rosbags_reads_result_with_empty_topic(originals: dict[str, Path], tmp_path: Path) -> None:
    """A topic without messages still has schema and channel (rosbags refuses a topic without channel)."""
    from rosbags.rosbag2 import Reader

    with Reader(originals["ours"].parent) as r:
        assert {c.topic for c in r.connections} == set(TYPES)
    recover_bag(originals["ours"].parent, tmp_path / "out")
    with Reader(tmp_path / "out") as r:
        assert {c.topic for c in r.connections} == set(TYPES)
        assert sum(1 for _ in r.messages()) == sum(N.values())


@pytest.mark.parametrize("content", [b"", b"\x89MCAP0\r\n", b"\x89MCAP0\r\n" + b"\x00" * 3, b"not a bag"])
def test_recover_empty_or_foreign_file_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes
) -> None:
    f = tmp_path / "x.mcap"
    f.write_bytes(content)
    code = cli_main(["bag", "recover", str(f), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    if code == 0:  # the magic alone is an (empty) MCAP: nothing to keep, and the tail is reported lost
        assert content.startswith(b"\x89MCAP")
    else:
        assert code == 2 and err.count("\n") == 1 and "internal error" not in err, err
        assert not (tmp_path / "out").exists()
    assert not list(tmp_path.glob(".out.*"))


@pytest.mark.parametrize("where", ["proc", "file_parent", "disk_full"])
def test_recover_onto_unwritable_dir_leaves_nothing(
    originals: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    where: str,
) -> None:
    import errno

    from regen_suspension.bags import mcap_file

    parent = tmp_path / "dest"
    parent.mkdir()
    out = parent / "out"
    if where == "proc":
        out = Path("/proc/nope/out")
    elif where == "file_parent":
        (parent / "f").write_text("x")
        out = parent / "f" / "out"
    else:
        real = mcap_file.McapWriter._flush_chunk

        def full(self: mcap_file.McapWriter) -> None:
            if self._chunk:
                raise OSError(errno.ENOSPC, "No space left on device")
            real(self)

        monkeypatch.setattr(mcap_file.McapWriter, "_flush_chunk", full)
    code = cli_main(["bag", "recover", str(originals["ours"].parent), "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--output" in err and "internal" not in err, err
    assert list(parent.iterdir()) == ([parent / "f"] if where == "file_parent" else [])
