"""Bag writing, reading, vectorised decoding, recovery and export (no ROS graph)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from regen_suspension.bags.cdr import decode_fields
from regen_suspension.bags.drops import IndexGapCounter, SequenceGapCounter
from regen_suspension.bags.export import bag_info, export_topics
from regen_suspension.bags.mcap_file import BagFormatError, McapFile
from regen_suspension.bags.reader import Bag
from regen_suspension.bags.recover import recover_bag
from regen_suspension.bags.writer import BagWriter
from regen_suspension.cli import main as cli_main
from test.msgfill import fill

TYPES = {
    "/fl/state": "regen_suspension_msgs/msg/CornerState",
    "/fl/excitation": "regen_suspension_msgs/msg/CornerExcitation",
    "/fl/damper_force": "regen_suspension_msgs/msg/DamperForce",
    "/front/power": "regen_suspension_msgs/msg/AxlePower",
    "/vehicle/state": "regen_suspension_msgs/msg/VehicleState",
    "/faults": "regen_suspension_msgs/msg/Fault",
    "/vehicle/battery": "sensor_msgs/msg/BatteryState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}


def _cls(typename: str) -> type:
    import importlib

    pkg, kind, name = typename.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _messages(n: int) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    for j, (topic, t) in enumerate(TYPES.items()):
        msgs = []
        for i in range(n):
            m = fill(_cls(t)(), 1 + 1000 * j + i)
            if topic == "/diagnostics":
                from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

                m.status = [DiagnosticStatus(name=f"s{i}", values=[KeyValue(key="a", value="b")] * (i % 3))] * (
                    1 + i % 2
                )
            msgs.append(serialize_message(m))
        out[topic] = msgs
    return out


def _write(path: Path, n: int = 50, **kw: object) -> dict[str, list[bytes]]:
    msgs = _messages(n)
    w = BagWriter(path, chunk_size=8192, **kw)  # type: ignore[arg-type]
    for topic, t in TYPES.items():
        w.add_topic(topic, t)
    for i in range(n):
        for k, topic in enumerate(TYPES):
            w.write(topic, 1_000_000_000 + i * 10_000_000 + k, msgs[topic][i])
    w.close()
    return msgs


def test_bag_opens_in_rosbags_mcap_ros2_and_ours(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "run"
    msgs = _write(bag)
    assert (bag / "metadata.yaml").is_file()
    mcap = bag / "run_0.mcap"
    with AnyReader([bag]) as r:
        counts: dict[str, int] = {}
        for c, _, raw in r.messages():
            r.deserialize(raw, c.msgtype)
            counts[c.topic] = counts.get(c.topic, 0) + 1
        assert all(c.ext.offered_qos_profiles for c in r.connections)
    assert counts == {t: 50 for t in TYPES}
    n = 0
    with open(mcap, "rb") as f:  # the mcap project's own ROS 2 decoder
        for _, _, _, ros_msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            assert ros_msg is not None
            n += 1
    assert n == 50 * len(TYPES)
    with Bag(mcap) as b:  # the .mcap alone
        assert {t: i.count for t, i in b.topics.items()} == counts
        got = [d for t, _, _, d in b.messages() if t == "/fl/state"]
    assert got == msgs["/fl/state"]


@pytest.mark.parametrize("topic", list(TYPES))
def test_vectorised_decoding_matches_rclpy(tmp_path: Path, topic: str) -> None:
    msgs = _write(tmp_path / "b", n=20)
    cls = _cls(TYPES[topic])
    with Bag(tmp_path / "b") as b:
        cols = b.read_fields(topic)
    assert len(cols["log_time"]) == 20
    for i in (0, 7, 19):
        ref = deserialize_message(msgs[topic][i], cls)
        for path, v in cols.items():
            if path == "log_time":
                continue
            x = ref
            for part in path.split("."):
                x = getattr(x, part)
            assert np.array_equal(np.asarray(x), np.asarray(v[i])), (path, x, v[i])


def test_decoding_many_messages_is_vectorised(tmp_path: Path) -> None:
    import time

    from regen_suspension_msgs.msg import CornerState

    raw = serialize_message(fill(CornerState(), 3))
    n = 20000
    buf = np.frombuffer(raw * n, dtype=np.uint8)
    starts = np.arange(n, dtype=np.int64) * len(raw)
    from regen_suspension.bags.msgdefs import message_definition, parse_definition

    defs = parse_definition(
        "regen_suspension_msgs/msg/CornerState", message_definition("regen_suspension_msgs/msg/CornerState")[0]
    )
    t0 = time.perf_counter()
    out = decode_fields(defs, "regen_suspension_msgs/msg/CornerState", buf, starts, np.full(n, len(raw)))
    dt = time.perf_counter() - t0
    assert out["power_dc"].shape == (n,) and (out["power_dc"] == out["power_dc"][0]).all()
    assert dt < 1.0  # ~100x faster than per-message decoding


def test_split_by_size_and_duration(tmp_path: Path) -> None:
    _write(tmp_path / "s", n=200, max_bytes=20_000)
    with Bag(tmp_path / "s") as b:
        assert len(b.files) > 2
        assert b.message_count == 200 * len(TYPES)
        meta = b.metadata_yaml()
        assert meta is not None and len(meta["relative_file_paths"]) == len(b.files)
    _write(tmp_path / "d", n=200, max_duration_s=0.5)
    with Bag(tmp_path / "d") as b:
        assert len(b.files) == 4  # 2 s of log time
        assert sum(t.count for t in b.topics.values()) == 200 * len(TYPES)


def test_sequence_gap_counter() -> None:
    g = SequenceGapCounter()
    for s in [1, 2, 3, 5, 6, 9]:
        g.update(s)
    assert g.lost == 3
    g2 = SequenceGapCounter()  # two publishers interleaved, B loses 3 and 4
    for s in [1, 1, 2, 2, 3, 5, 4]:
        g2.update(s, 2)
    assert g2.lost == 2
    g3 = SequenceGapCounter()  # a second publisher that matched late is not a gap
    for s, pubs in [(1, 1), (2, 1), (40, 2), (3, 2), (41, 2)]:
        g3.update(s, pubs)
    assert g3.lost == 0


def test_index_gap_counter_counts_the_values_of_lost_clock_records() -> None:
    """The road vehicle's ClockRecords (10 /clock values each, a running index): a lost record is 10 lost values."""
    g = IndexGapCounter()
    assert [g.update(i, n) for i, n in [(0, 10), (10, 10), (30, 10), (40, 3)]] == [0, 0, 10, 0]
    assert g.next_index == 43
    assert g.update(40, 3) == 0 and g.update(0, 10) == 0  # seen again: nothing lost, nothing added
    assert g.update(43, 1) == 0 and g.update(50, 0) == 6 and g.next_index == 50
    assert IndexGapCounter().update(5, 1) == 5  # the first values of the run lost


def test_update_many_counts_what_the_per_message_updates_count() -> None:
    """The recorder's per-pass accounting (fast path for one stream, else message by message)."""
    rng = np.random.default_rng(3)
    cases: list[tuple[list[int | None], int]] = [
        ([1, 2, 3, 5, 6, 9, 10, 11, 14], 1),  # gaps, one publisher
        ([1, 1, 2, 2, 3, 5, 4, 6, 6], 2),  # two publishers interleaved
        ([1, 2, 40, 3, 41, 42, 4], 2),  # a second publisher that matched late
        ([5, 6, 7, 1, 2, 3, 9], 1),  # a restarted publisher
        ([None, None, 3, 4, None, 8], 1),  # an rmw without sequence numbers, then with
        ([7, 7, 8, 10], 1),  # a repeated number
    ]
    for _ in range(30):
        seqs = np.cumsum(rng.integers(1, 4, size=int(rng.integers(5, 200)))).tolist()
        cases.append((seqs, 1))
    for seqs, pubs in cases:
        ref = SequenceGapCounter()
        found = [ref.update(s, pubs) for s in seqs]
        for cut in (1, 2, 3, 7, len(seqs)):
            g = SequenceGapCounter()
            got = [g.update_many(seqs[i : i + cut], pubs) for i in range(0, len(seqs), cut)]
            assert g.lost == ref.lost and g.received == ref.received, (seqs, cut)
            assert sum(got) == sum(found), (seqs, cut)


def test_write_batch_records_what_single_writes_record(tmp_path: Path) -> None:
    """The logger's block writes: same messages, log and publish times, sequence numbers and
    per-topic counts as one write() per message, in a file mcap and rosbags read."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    msgs = _messages(40)
    bags = {}
    for how in ("single", "batch"):
        w = BagWriter(tmp_path / how, chunk_size=4096)
        for topic, t in TYPES.items():
            w.add_topic(topic, t)
        for block in range(0, 40, 7):
            for k, topic in enumerate(TYPES):
                idx = range(block, min(block + 7, 40))
                lt = [1_000_000_000 + i * 10_000_000 + k for i in idx]
                pt = [0 if i % 3 == 0 else t - 500 for i, t in zip(idx, lt, strict=True)]
                data = [msgs[topic][i] for i in idx]
                if how == "single":
                    for a, d, b in zip(lt, data, pt, strict=True):
                        w.write(topic, a, d, b)
                else:
                    w.write_batch(topic, lt, data, pt)
        w.close()
        with open(tmp_path / how / f"{how}_0.mcap", "rb") as f:
            rows = sorted(
                (c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
                for _, c, m in make_reader(f).iter_messages()
            )
        with AnyReader([tmp_path / how]) as r:
            n_rosbags = sum(1 for _ in r.messages())
        meta = Bag(tmp_path / how).metadata_yaml()
        assert meta is not None
        bags[how] = (rows, n_rosbags, [t["message_count"] for t in meta["topics_with_message_count"]])
    assert bags["batch"] == bags["single"]
    assert len(bags["batch"][0]) == 40 * len(TYPES) == bags["batch"][1]


def test_truncated_bag_is_refused_then_recovered(tmp_path: Path) -> None:
    _write(tmp_path / "t", n=300)
    mcap = tmp_path / "t" / "t_0.mcap"
    with McapFile(mcap) as f:
        total = f.message_count
        chunk_bytes = max(c.uncompressed_size for c in f.chunks)
        n_chunks = len(f.chunks)
        cut = f.chunks[n_chunks // 2].offset + f.chunks[n_chunks // 2].length // 2  # inside a chunk
    data = mcap.read_bytes()
    mcap.write_bytes(data[:cut])
    with pytest.raises(BagFormatError, match="recover"):
        Bag(tmp_path / "t")
    report = recover_bag(tmp_path / "t", tmp_path / "fixed")
    assert report.complete_chunks == n_chunks // 2
    with Bag(tmp_path / "fixed") as b:
        kept = b.message_count
        for t in b.topics:
            b.read_fields(t)
    per_chunk = total / n_chunks
    assert kept == report.messages_kept
    assert total / 2 - 1.5 * per_chunk <= kept <= total / 2 + per_chunk
    assert chunk_bytes <= 8192 + 2000


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = cli_main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _write(tmp_path / "ok", n=100)
    foreign = tmp_path / "notes.mcap"
    foreign.write_text("hello\n")
    empty = tmp_path / "empty"
    empty.mkdir()
    trunc = tmp_path / "trunc.mcap"
    trunc.write_bytes((tmp_path / "ok" / "ok_0.mcap").read_bytes()[:5000])
    corrupt = tmp_path / "corrupt"
    shutil.copytree(tmp_path / "ok", corrupt)
    c = corrupt / "ok_0.mcap"
    with McapFile(c) as f:
        ch = f.chunks[1]
    data = bytearray(c.read_bytes())
    for k in range(ch.offset + 80, ch.offset + 120):
        data[k] ^= 0x5A
    c.write_bytes(bytes(data))
    cases = [
        ("bag", "info", str(tmp_path / "missing")),
        ("bag", "info", str(foreign)),
        ("bag", "info", str(empty)),
        ("bag", "info", str(trunc)),
        ("bag", "export", str(corrupt), "-t", "/fl/state", "-o", str(tmp_path / "x")),
        ("bag", "export", str(tmp_path / "ok"), "-t", "/nope", "-o", str(tmp_path / "x")),
        ("bag", "export", str(tmp_path / "ok"), "-t", "/fl/state", "-f", "nofield", "-o", str(tmp_path / "x")),
        ("bag", "recover", str(foreign)),
    ]
    for args in cases:
        code, _, err = _cli(capsys, *args)
        assert code == 2, (args, err)
        assert err.count("\n") == 1 and "Traceback" not in err and "error:" in err, (args, err)


def test_info_and_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import pyarrow.parquet as pq

    _write(tmp_path / "e", n=40)
    code, out, _ = _cli(capsys, "bag", "info", str(tmp_path / "e"), "--json")
    assert code == 0
    info = json.loads(out)
    assert {t["name"]: t["count"] for t in info["topics"]} == {t: 40 for t in TYPES}
    assert info["topics"][0]["wall_rate_hz"] == pytest.approx(100.0, rel=0.01)
    code, out, _ = _cli(capsys, "bag", "info", str(tmp_path / "e"))
    assert "CornerState" in out and "Duration" in out
    with Bag(tmp_path / "e") as b:
        assert bag_info(b)["messages"] == 40 * len(TYPES)
        paths = export_topics(b, ["/vehicle/state"], tmp_path / "x", fields=["speed", "stroke"], fmt="parquet")
        table = pq.read_table(paths[0])
        assert table.column_names == [
            "log_time_ns", "t_s", "receive_time_s", "speed", "stroke[0]", "stroke[1]", "stroke[2]", "stroke[3]"
        ]  # fmt: skip
        assert table.num_rows == 40
    code, out, _ = _cli(
        capsys, "bag", "export", str(tmp_path / "e"), "-t", "/fl/state", "-f", "force", "-o", str(tmp_path / "c")
    )
    assert code == 0
    lines = (tmp_path / "c" / "fl__state.csv").read_text().splitlines()
    assert lines[0] == "log_time_ns,t_s,receive_time_s,force" and len(lines) == 41
