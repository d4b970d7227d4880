"""Bag summaries and exports of chosen topics/fields to CSV or Parquet."""

from __future__ import annotations

import csv
import datetime as _dt
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from regen_suspension.bags.reader import Bag, BagError

__all__ = ["STAMP_FIELDS", "bag_info", "export_topics", "format_info", "stamp_spans", "table_columns"]

# The message's own time, where its first field carries one: std_msgs/Header (header.stamp), or
# rosgraph_msgs/Clock (clock). Sim time on the vehicle's graph.
STAMP_FIELDS: tuple[tuple[str, str], ...] = (
    ("header.stamp.sec", "header.stamp.nanosec"),
    ("clock.sec", "clock.nanosec"),
)


def _stamp_fields(bag: Bag, topic: str) -> tuple[str, str] | None:
    try:
        known = {p for p, _ in bag.fields(topic)}
    except BagError:  # no definition in the bag: no stamp to read
        return None
    return next((pair for pair in STAMP_FIELDS if set(pair) <= known), None)


def stamp_spans(bag: Bag) -> dict[str, tuple[str, int, int]]:
    """Per topic with messages: ``(time base, first, last)`` [ns] of the messages' own times.

    The time base is ``header`` or ``clock`` (the stamp inside the message, sim time on the
    vehicle's graph) and else ``publish`` (the publish times the recorder wrote). Stamped
    topics are decoded in one pass over the chunks (only their stamp fields).
    """
    spec: dict[str, list[str] | None] = {}
    bases: dict[str, str] = {}
    for name, t in bag.topics.items():
        if not t.count:
            continue
        pair = _stamp_fields(bag, name)
        if pair is not None:
            spec[name] = list(pair)
            bases[name] = pair[0].split(".")[0]
    data = bag.read_topics(spec) if spec else {}
    out: dict[str, tuple[str, int, int]] = {}
    for name, t in bag.topics.items():
        if not t.count:
            continue
        if name in data:
            d = data[name]
            sec, nsec = (np.asarray(d[f], dtype=np.int64) for f in spec[name] or ())
            ns = sec * 1_000_000_000 + nsec
            if ns.size:
                out[name] = (bases[name], int(ns.min()), int(ns.max()))
                continue
        out[name] = ("publish", *_publish_span(bag, name))
    return out


def _publish_span(bag: Bag, topic: str) -> tuple[int, int]:
    lo, hi = 2**63 - 1, 0
    for _, _, pt, _ in bag.messages([topic]):
        lo, hi = min(lo, pt), max(hi, pt)
    return (lo, hi) if hi else (0, 0)


def _rate(count: int, lo: int, hi: int) -> float:
    span = (hi - lo) * 1e-9
    return (count - 1) / span if count > 1 and span > 0 else float("nan")


def bag_info(bag: Bag) -> dict[str, Any]:
    """Summary of a bag as plain data (what ``bag info --json`` prints).

    Per topic, ``rate_hz`` is over the messages' own times (``time_base``: the header or
    clock stamp, sim time on the vehicle's graph, else the publish time) and
    ``wall_rate_hz`` over the receive (log) times beside it; ``sim_duration_s`` is the
    span of ``/clock`` when the bag has one.
    """
    from regen_suspension.bags.drops import dropped_messages
    from regen_suspension.bags.params import is_sim_stamp, parameter_changes
    from regen_suspension.topics import CLOCK

    spans = stamp_spans(bag)
    files = []
    for f in bag.files:
        files.append({"path": str(f.path), "bytes": os.path.getsize(f.path), "messages": f.message_count})
    start, end = bag.start_ns, bag.end_ns
    meta = bag.metadata_yaml() or {}
    custom = meta.get("custom_data") or {}
    clock = spans.get(CLOCK)
    return {
        "path": str(bag.path),
        "files": files,
        "bytes": sum(f["bytes"] for f in files),
        "storage": "mcap",
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) * 1e-9 if end > start else 0.0,
        "sim_duration_s": (clock[2] - clock[1]) * 1e-9 if clock and clock[0] == "clock" else None,
        "messages": bag.message_count,
        "dropped_messages": dropped_messages(bag),
        # parameters set while recording: sim time of the change when the node stamped sim time, else
        # the wall time since the bag's start
        "parameter_changes": [
            {
                "node": c["node"],
                "parameter": c["parameter"],
                "value": c["value"],
                "change": c["change"],
                "sim_time_s": c["stamp_ns"] * 1e-9 if is_sim_stamp(c["stamp_ns"]) else None,
                "wall_offset_s": (c["log_time_ns"] - start) * 1e-9,
            }
            for c in parameter_changes(bag, 0, False)
        ],
        "custom_data": custom,
        "topics": [
            {
                "name": t.name,
                "type": t.type,
                "count": t.count,
                "rate_hz": _rate(t.count, *spans[t.name][1:]) if t.name in spans else float("nan"),
                "time_base": spans[t.name][0] if t.name in spans else None,
                "wall_rate_hz": t.rate_hz,
                "start_ns": t.start_ns,
                "end_ns": t.end_ns,
            }
            for t in sorted(bag.topics.values(), key=lambda t: t.name)
        ],
    }


def _human_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} GiB"


def _stamp(ns: int) -> str:
    return _dt.datetime.fromtimestamp(ns * 1e-9, tz=_dt.UTC).strftime("%Y-%m-%d %H:%M:%S.%f UTC") if ns else "-"


def format_info(info: dict[str, Any]) -> str:
    """``ros2 bag info``-like text."""
    lines = [
        f"Files:             {', '.join(Path(f['path']).name for f in info['files'])}",
        f"Bag size:          {_human_bytes(info['bytes'])}",
        "Storage id:        mcap",
        f"Duration:          {info['duration_s']:.3f} s wall"
        + (f", {info['sim_duration_s']:.3f} s sim (/clock)" if info.get("sim_duration_s") is not None else ""),
        f"Start:             {_stamp(info['start_ns'])}",
        f"End:               {_stamp(info['end_ns'])}",
        f"Messages:          {info['messages']}",
    ]
    drops = info.get("dropped_messages")
    lost = {t: n for t, n in (drops or {}).items() if n}
    lines.append(
        "Dropped:           "
        + (
            "unknown (no metadata.yaml: a bare .mcap or an unfinished recording)"
            if drops is None
            else ", ".join(f"{t} {n}" for t, n in lost.items())
            if lost
            else "none"
        )
    )
    changes = info.get("parameter_changes") or []
    lines.append(f"Parameter changes: {len(changes) or 'none'}" + (" (while recording)" if changes else ""))
    for c in changes:
        when = (
            f"{c['sim_time_s']:.2f} s sim"
            if c.get("sim_time_s") is not None
            else f"{c['wall_offset_s']:.2f} s wall after the start"
        )
        what = "deleted" if c["change"] == "deleted" else f"= {c['value']}"
        lines.append(f"  {when}  {c['node']} {c['parameter']} {what}")
    w_name = max([len(t["name"]) for t in info["topics"]] + [5])
    w_type = max([len(t["type"]) for t in info["topics"]] + [4])
    lines.append("Topic information (rate over the messages' own stamps: header/clock = sim time, else publish time;")
    lines.append("wall: over the receive times, start-up and pauses included):")
    lines.append(
        f"  {'topic':<{w_name}}  {'type':<{w_type}}  {'count':>9}  {'rate [Hz]':>10}  {'stamp':<7}  {'wall [Hz]':>10}"
    )

    def hz(x: Any) -> str:
        return f"{x:.1f}" if isinstance(x, float | int) and x == x else "-"

    for t in info["topics"]:
        lines.append(
            f"  {t['name']:<{w_name}}  {t['type']:<{w_type}}  {t['count']:>9}  {hz(t['rate_hz']):>10}  "
            f"{t.get('time_base') or '-':<7}  {hz(t.get('wall_rate_hz')):>10}"
        )
    return "\n".join(lines)


def table_columns(bag: Bag, topic: str, fields: Sequence[str] | None) -> dict[str, np.ndarray]:
    """Decode a topic into flat columns: ``log_time_ns``, ``t_s`` and one column per scalar.

    ``t_s`` is the header stamp [s] for stamped messages (sim time on the vehicle's graph;
    ``receive_time_s``, the log time since the bag start, beside it), else the log time
    since the bag start.

    Fixed arrays become ``name[0]``, ``name[1]``, ...; numeric sequences become
    space-separated text (CSV) or lists (Parquet).
    """
    known = dict(bag.fields(topic))
    if fields:
        for f in fields:
            base = f.split("[")[0]
            if base not in known:
                raise BagError(f"{topic} has no field {f!r}; fields: {', '.join(sorted(known))}")
    paths = sorted({f.split("[")[0] for f in fields}) if fields else list(known)
    stamped = "header.stamp.sec" in known and "header.stamp.nanosec" in known
    read = paths + [p for p in ("header.stamp.sec", "header.stamp.nanosec") if stamped and p not in paths]
    data = bag.read_fields(topic, read)
    t0 = bag.start_ns
    receive_s = (data["log_time"] - t0) * 1e-9
    cols: dict[str, np.ndarray] = {"log_time_ns": data["log_time"]}
    if stamped:
        # one time base: t_s is the message's own stamp (sim time on the vehicle's graph), the
        # receive time since the bag start stays beside it
        sec = np.asarray(data["header.stamp.sec"], dtype=np.int64)
        nsec = np.asarray(data["header.stamp.nanosec"], dtype=np.int64)
        cols["t_s"] = sec + 1e-9 * nsec
        cols["receive_time_s"] = receive_s
    else:
        cols["t_s"] = receive_s
    order = list(fields) if fields else paths
    for f in order:
        base, _, idx = f.partition("[")
        v = data[base]
        if idx:
            k = int(idx.rstrip("]"))
            if v.ndim != 2 or k >= v.shape[1]:
                raise BagError(f"{topic}: {f!r} is out of range")
            cols[f] = v[:, k]
        elif v.ndim == 2:
            for k in range(v.shape[1]):
                cols[f"{f}[{k}]"] = v[:, k]
        else:
            cols[f] = v
    return cols


def _safe_name(topic: str) -> str:
    return topic.strip("/").replace("/", "__") or "root"


def export_topics(
    bag: Bag,
    topics: Sequence[str],
    out_dir: str | os.PathLike[str],
    *,
    fields: Sequence[str] | Mapping[str, Sequence[str]] | None = None,
    fmt: str = "csv",
) -> list[Path]:
    """Write one CSV or Parquet file per topic into ``out_dir``; returns the paths.

    ``fields``: the same fields for every topic, or ``{topic: fields}`` (topics not in it: all
    fields). Every topic and field is checked before anything is written.
    """
    if fmt not in ("csv", "parquet"):
        raise BagError(f"unknown export format {fmt!r} (csv or parquet)")
    out = Path(out_dir)
    tables = {}
    for topic in topics:  # decode (and validate topics and fields) before anything is created
        chosen = fields.get(topic) if isinstance(fields, Mapping) else fields
        tables[topic] = table_columns(bag, topic, chosen)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for topic, cols in tables.items():
        final = out / f"{_safe_name(topic)}.{fmt}"
        path = final.with_name(f".{final.name}.tmp")  # renamed when complete: no half-written file
        if fmt == "parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            arrays = {}
            for k, v in cols.items():
                if v.dtype == object and len(v) and isinstance(v[0], np.ndarray):
                    arrays[k] = pa.array([x.tolist() for x in v])
                else:
                    arrays[k] = pa.array(v.tolist() if v.dtype == object else v)
            try:
                pq.write_table(pa.table(arrays), path, compression="zstd")
            except BaseException:
                path.unlink(missing_ok=True)
                raise
        else:
            names = list(cols)
            n = len(cols["log_time_ns"])
            text_cols = []
            for k in names:
                v = cols[k]
                if v.dtype == object and n and isinstance(v[0], np.ndarray):
                    text_cols.append([" ".join(repr(float(x)) for x in a) for a in v])
                elif v.dtype.kind == "f":
                    text_cols.append([repr(float(x)) for x in v])
                else:
                    text_cols.append(v.tolist())
            try:
                with open(path, "w", newline="", encoding="utf-8") as fh:
                    w = csv.writer(fh)
                    w.writerow(names)
                    w.writerows(zip(*text_cols, strict=True))
            except BaseException:
                path.unlink(missing_ok=True)
                raise
        os.replace(path, final)
        written.append(final)
    return written
