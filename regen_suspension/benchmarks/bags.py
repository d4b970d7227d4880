"""Bag benchmarks: logger throughput and memory over real DDS, analysis of a one-hour bag.

- ``bags.logger_rate``: the bag_logger records the full vehicle topic mix published
  as fast as one Python publisher can, next to a plain raw rclpy subscriber
  (EventsExecutor, counting only) on the same stream in the same run; a second,
  paced run at the default rates must lose nothing.
- ``bags.logger_memory``: RSS of the logger over a long recording at default rates
  must stay flat (growth after warm-up), next to the counting subscriber's.
- ``bags.analysis_1h``: ``regen-suspension analyze`` of a one-hour bag recorded at
  default rates (generated synthetically once, cached in ``bench-results/cache``)
  in under 30 s and 2 GB peak memory; the reference is the bare zstd decompression
  of every chunk (the I/O floor).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from regen_suspension.benchmarks.harness import Check, Measurement, benchmark

__all__ = ["analysis_one_hour", "logger_memory", "logger_rate"]

REPO = Path(__file__).resolve().parents[2]
CACHE = REPO / "bench-results" / "cache"
PUBLISHER = REPO / "test" / "graph" / "bag_peers" / "vehicle_publisher.py"
BIN = Path(sys.executable).parent

_COUNTER = r"""
import sys, time, json, rclpy
from rclpy.experimental import EventsExecutor
from regen_suspension import topics as T
rclpy.init()
node = rclpy.create_node("raw_counter")
import importlib
n = {"count": 0, "first": 0.0, "last": 0.0}
def cb(msg):
    t = time.perf_counter()
    if not n["count"]:
        n["first"] = t
    n["count"] += 1
    n["last"] = t
subs = {}
ex = EventsExecutor()
ex.add_node(node)
print("READY", flush=True)
end = time.monotonic() + float(sys.argv[1])
rss = []
next_rss = time.monotonic()
while time.monotonic() < end and rclpy.ok():
    for topic, types in node.get_topic_names_and_types():
        if topic in subs or topic.startswith((T.ROSOUT, T.PARAMETER_EVENTS)):  # the graph's own, not the vehicle's
            continue
        if not node.get_publishers_info_by_topic(topic):
            continue
        pkg, kind, name = types[0].split("/")
        cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
        subs[topic] = node.create_subscription(cls, topic, cb, 1000, raw=True)
    t_end = time.monotonic() + 0.25
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
    if time.monotonic() >= next_rss:
        with open("/proc/self/status") as f:
            rss.append(next(int(l.split()[1]) for l in f if l.startswith("VmRSS")))
        next_rss += 1.0
print(json.dumps({"count": n["count"], "span_s": n["last"] - n["first"], "rss_kB": rss}), flush=True)
ex.shutdown(); node.destroy_node(); rclpy.try_shutdown()
"""


def _env(domain: int) -> dict[str, str]:
    from regen_suspension.ros_env import ros_child_env

    env = ros_child_env(domain)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _wait_line(p: subprocess.Popen[str], text: str, timeout: float = 30.0) -> None:
    assert p.stdout is not None
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = p.stdout.readline()
        if text in line:
            return
        if not line and p.poll() is not None:
            break
    raise RuntimeError(f"child did not print {text!r}")


def _rss_kB(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS"))


def _record(
    steps: int, fast: bool, seconds_budget: float, sample_rss: bool = False, dt: float = 0.002
) -> dict[str, Any]:
    """Publisher + bag_logger + raw counter in one isolated domain; returns counts, rates and RSS samples."""
    from regen_suspension.bags.reader import Bag
    from regen_suspension.ros_env import claim_domain_id

    tmp = Path(tempfile.mkdtemp(prefix="bagbench-"))
    procs: list[subprocess.Popen[str]] = []
    try:
        with claim_domain_id(preferred=os.getpid() % 100 + 1) as claim:
            env = _env(claim.domain_id)

            def start(args: list[str]) -> subprocess.Popen[str]:
                p = subprocess.Popen(
                    args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
                )
                procs.append(p)
                return p

            logger = start([str(BIN / "bag_logger"), "--ros-args", "-p", f"output:={tmp / 'bag'}"])
            _wait_line(logger, "recording to")
            counter = start([sys.executable, "-c", _COUNTER, str(seconds_budget)])
            _wait_line(counter, "READY")
            pub_args = [
                sys.executable,
                str(PUBLISHER),
                str(steps),
                "--wait-subscribers",
                "--subscribers",
                "2",
                "--dt",
                str(dt),
            ]
            pub = start(pub_args + (["--fast"] if fast else []))
            rss: list[int] = []
            while pub.poll() is None:
                if sample_rss:
                    rss.append(_rss_kB(logger.pid))
                time.sleep(1.0)
            out, err = pub.communicate()
            if pub.returncode != 0:
                raise RuntimeError(f"publisher failed: {err[-500:]}")
            published = json.loads(out.strip().splitlines()[-1])
            c_out, _ = counter.communicate(timeout=seconds_budget + 30)
            counted = json.loads(c_out.strip().splitlines()[-1])
            os.killpg(logger.pid, signal.SIGINT)
            l_out, _ = logger.communicate(timeout=30)
        with Bag(tmp / "bag") as bag:
            vehicle = set(published["counts"])
            recorded = {t: i.count for t, i in bag.topics.items() if t in vehicle}
            lost = sum(max(0, n - recorded.get(t, 0)) for t, n in published["counts"].items())
            span = max((bag.topics[t].end_ns for t in recorded), default=0) - min(
                (bag.topics[t].start_ns for t in recorded), default=0
            )
        return {
            "dt_s": dt,
            "published_rate": sum(published["counts"].values()) / max(published["elapsed_s"], 1e-9),
            "published": sum(published["counts"].values()),
            "publish_s": published["elapsed_s"],
            "recorded": sum(recorded.values()),
            "lost": lost,
            "logger_rate": sum(recorded.values()) / max(span * 1e-9, 1e-9),
            "counter_count": counted["count"],
            "counter_rate": counted["count"] / max(counted["span_s"], 1e-9),
            "logger_rss_kB": rss,
            "counter_rss_kB": counted["rss_kB"],
            "logger_summary": l_out.strip().splitlines()[-1] if l_out.strip() else "",
        }
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            for s in (p.stdout, p.stderr):
                if s:
                    s.close()
        shutil.rmtree(tmp, ignore_errors=True)


@benchmark(
    "bags.logger_rate",
    description="bag_logger sustained msg/s with zero loss (vehicle topic mix, paced at rising step rates) "
    "vs a raw counting subscriber on the same stream",
    target_ratio=0.95,
)
def logger_rate(quick: bool) -> Measurement:
    runs = []
    best: dict[str, Any] | None = None
    for dt in (0.002, 0.001, 0.0005) if not quick else (0.002, 0.001):
        steps = int((1.5 if quick else 3.0) / dt)
        r = _record(steps, fast=False, seconds_budget=steps * dt + 20, dt=dt)
        runs.append({k: v for k, v in r.items() if "rss" not in k})
        if r["lost"] == 0:
            best = r
        else:
            break
    fast = _record(2000 if quick else 6000, fast=True, seconds_budget=25 if quick else 40)
    default = runs[0]
    chosen = best or default
    return Measurement(
        value=chosen["logger_rate"],
        reference=chosen["counter_rate"],
        unit="msg/s",
        reference_name="raw rclpy subscriber (EventsExecutor, counting) in the same run",
        extra_checks=[
            Check("messages lost at the default rates (500 Hz vehicle step)", default["lost"], "<=", 0),
            Check("sustained zero-loss rate [msg/s]", chosen["logger_rate"], ">=", 4000.0),
        ],
        details={
            "paced_runs": runs,
            "unpaced": {k: v for k, v in fast.items() if "rss" not in k},
            "note": "unpaced: one Python publisher as fast as it can; losses there are the publisher outrunning DDS",
            "load_average": os.getloadavg(),
        },
    )


@benchmark(
    "bags.logger_memory",
    description="bag_logger RSS growth after warm-up over a long recording at default rates vs the counter's",
)
def logger_memory(quick: bool) -> Measurement:
    steps = 500 * (20 if quick else 90)  # 20 s or 90 s at 500 Hz (~4,600 msg/s)
    r = _record(steps, fast=False, seconds_budget=steps / 500 + 20, sample_rss=True)
    rss = r["logger_rss_kB"]
    crss = r["counter_rss_kB"]
    k = max(1, len(rss) // 4)
    growth_mb = (max(rss[k:]) - rss[k]) / 1024 if len(rss) > k else float("nan")
    kc = max(1, len(crss) // 4)
    c_growth = (max(crss[kc:]) - crss[kc]) / 1024 if len(crss) > kc else float("nan")
    return Measurement(
        value=growth_mb,
        reference=max(c_growth, 0.1),
        unit="MB",
        reference_name="raw counting subscriber RSS growth",
        higher_is_better=False,
        extra_checks=[
            Check("logger RSS growth after warm-up [MB]", growth_mb, "<=", 8.0),
            # losses under CPU starvation hit any subscriber: compare with the bare one on the same stream
            Check(
                "logger loss minus raw-subscriber loss (fraction)",
                (r["lost"] - max(0, r["published"] - r["counter_count"])) / max(r["published"], 1),
                "<=",
                1e-3,
            ),
        ],
        details={
            "logger_rss_MB": [x / 1024 for x in rss],
            "recorded": r["recorded"],
            "lost": r["lost"],
            "raw_subscriber_lost": max(0, r["published"] - r["counter_count"]),
            "seconds": steps / 500,
            "load_average": os.getloadavg(),
            "logger_summary": r["logger_summary"],
        },
    )


def one_hour_bag() -> Path:
    """The cached one-hour synthetic bag at default rates (generated on first use, ~2 min)."""
    from regen_suspension.bags.synthetic import SyntheticRun, write_synthetic_bag

    path = CACHE / "one_hour_bag"
    marker = CACHE / "one_hour_bag.complete"
    if marker.is_file() and (path / "metadata.yaml").is_file():
        return path
    shutil.rmtree(path, ignore_errors=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    truth = write_synthetic_bag(path, SyntheticRun(duration_s=3600.0, full=True))
    marker.write_text(json.dumps(truth, indent=2) + "\n")
    return path


_ANALYZE = r"""
import resource, sys, time, json
from regen_suspension.cli import main
t0 = time.perf_counter()
code = main(["analyze", sys.argv[1], "--out", sys.argv[2]])
dt = time.perf_counter() - t0
print(json.dumps({"code": code, "seconds": dt, "peak_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


@benchmark(
    "bags.analysis_1h",
    description="analyze a one-hour bag at default rates (18 M messages): seconds vs bare chunk decompression",
    target_ratio=0.05,
)
def analysis_one_hour(quick: bool) -> Measurement:
    from regen_suspension.bags.mcap_file import McapFile

    bag = one_hour_bag()
    t0 = time.perf_counter()
    n_bytes = 0
    for f in sorted(bag.glob("*.mcap")):
        with McapFile(f) as m:
            for c in m.chunks:
                n_bytes += len(m.read_chunk(c))
    floor = time.perf_counter() - t0
    out = Path(tempfile.mkdtemp(prefix="analysis-"))
    try:
        r = subprocess.run(
            [sys.executable, "-c", _ANALYZE, str(bag), str(out)],
            capture_output=True,
            text=True,
            timeout=600,
            env={**os.environ, "PYTHONPATH": str(REPO)},
        )
        if r.returncode != 0:
            raise RuntimeError(r.stderr[-800:])
        res = json.loads(r.stdout.strip().splitlines()[-1])
        doc = json.loads((out / "analysis.json").read_text())
    finally:
        shutil.rmtree(out, ignore_errors=True)
    with McapFile(next(iter(sorted(bag.glob("*.mcap"))))) as m:
        messages = m.message_count
    return Measurement(
        value=res["seconds"],
        reference=floor,
        unit="s",
        reference_name="zstd decompression of every chunk",
        higher_is_better=False,
        extra_checks=[
            Check("analysis time [s]", res["seconds"], "<=", 30.0),
            Check("analysis peak memory [MB]", res["peak_MB"], "<=", 2048.0),
            Check("identified class is C", 1.0 if doc.get("road_class") == "C" else 0.0, ">=", 1.0),
        ],
        details={
            "messages": messages,
            "uncompressed_bytes": n_bytes,
            "bag_bytes": sum(f.stat().st_size for f in bag.glob("*.mcap")),
            "peak_MB": res["peak_MB"],
            "G_r": doc.get("G_r"),
        },
    )
