"""Design-space sweeps (``regen-suspension study sweep``): chunks of variants, in-process or on Dask.

A validated :class:`~regen_suspension.studies.sweep_spec.SweepSpec` is split into
chunks of ``chunk`` variants (in variant order). Each chunk is a task:
:func:`~regen_suspension.studies.sweep_run.run_chunk` runs its variants through
the plant's run loop. The chunks run

* in this process (``workers=0``, no Dask involved),
* on a ``dask.distributed`` LocalCluster of ``workers`` processes with one thread
  each (``workers=N``), or
* on an existing cluster (``scheduler="tcp://host:8786"``).

Each finished chunk is written at once to ``OUT/chunks/chunk-NNNN.parquet``
(temporary name, then an atomic rename), and ``OUT/results.parquet`` (one row per
variant, in variant order) is assembled from the chunk files at the end. A sweep
that was killed and is started again with the same spec and output directory skips
the chunks already on disk; ``OUT/sweep.json`` holds the spec's hash and the chunk
size, so a resume with another spec is refused (naming the directory) instead of
mixing results. ``OUT/sweep.log`` gets one line per chunk computed.

A variant's row depends only on its values (the road is seeded by its ``seed``
factor, random/LHS samples are drawn once from the spec's seed), so the results are
identical whatever the chunking or the number of workers; only ``wall_time_s``
differs. No rclpy here.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from regen_suspension.errors import UserError
from regen_suspension.studies.sweep_run import SETTINGS_KEYS, run_chunk
from regen_suspension.studies.sweep_spec import SweepSpec

__all__ = [
    "DEFAULT_CHUNK",
    "OutPlan",
    "SweepResult",
    "chunk_path",
    "chunks_of",
    "default_chunk",
    "plan_out",
    "prepare_out",
    "read_results",
    "run_sweep",
    "settings_of",
]

DEFAULT_CHUNK = 4  # the smallest default chunk [variants]
_MAX_DEFAULT_CHUNK = 64


def default_chunk(n_variants: int) -> int:
    """Variants per chunk when neither ``--chunk`` nor the spec says: about 16 chunks, 4 to 64 variants each.

    Enough chunks to keep the workers of a cluster busy and resume at a fine grain,
    and batches large enough that the batched corner's per-step overhead is shared
    (a chunk of the fast corner is one batched run).
    """
    return min(_MAX_DEFAULT_CHUNK, max(DEFAULT_CHUNK, -(-int(n_variants) // 16)))


MANIFEST = "sweep.json"
RESULTS = "results.parquet"


def settings_of(spec: SweepSpec) -> dict[str, Any]:
    """The run settings a chunk task needs (plain data, picklable)."""
    return {k: getattr(spec, k) for k in SETTINGS_KEYS}


def chunks_of(spec: SweepSpec, chunk: int) -> list[list[tuple[int, dict[str, Any]]]]:
    """The variants ``[(index, values), ...]`` split into chunks of ``chunk`` in variant order."""
    items = [(v.index, dict(v.values)) for v in spec.variants]
    return [items[i : i + chunk] for i in range(0, len(items), chunk)]


def chunk_path(out: Path, i: int) -> Path:
    """File of chunk ``i``."""
    return out / "chunks" / f"chunk-{i:04d}.parquet"


@dataclass
class SweepResult:
    """What a sweep did: the results file, the chunks computed and skipped, timings."""

    out: Path
    results_path: Path
    n_variants: int
    n_chunks: int
    chunk: int
    computed: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    wall_s: float = 0.0
    setup_s: float = 0.0
    dashboard: str | None = None
    workers: int = 0


def _write_rows(rows: list[dict[str, Any]], path: Path) -> None:
    """Rows to Parquet under a temporary name, then renamed (a reader never sees half a file)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    pq.write_table(pa.Table.from_pylist(rows), tmp)
    os.replace(tmp, path)


def read_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a results (or chunk) Parquet file."""
    import pyarrow.parquet as pq

    return list(pq.read_table(path).to_pylist())


class OutPlan(NamedTuple):
    """What ``--out`` holds for a spec: the chunk size to use and the chunks already done."""

    chunk: int
    resumed: bool
    done: tuple[int, ...]


def plan_out(spec: SweepSpec, out: Path, chunk: int | None) -> OutPlan:
    """Check ``out`` against ``spec`` without writing anything (what :func:`prepare_out` and a dry run need).

    Raises
    ------
    UserError
        ``out`` holds another spec's sweep, or was started with another ``chunk``.
    """
    manifest = out / MANIFEST
    digest = spec.digest()
    if not manifest.exists():
        if out.exists() and not out.is_dir():
            raise UserError(f"--out: {out} is a file, not a directory")
        return OutPlan(chunk or spec.chunk or default_chunk(len(spec.variants)), False, ())
    try:
        old = json.loads(manifest.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"--out: {manifest} is unreadable ({exc}); use another directory") from None
    if old.get("spec_hash") != digest:
        raise UserError(
            f"--out: {out} holds a sweep of another spec (hash {old.get('spec_hash')}, this spec {digest}); "
            "use another directory or delete it"
        )
    used = int(old["chunk"])
    if chunk is not None and chunk != used:
        raise UserError(f"--chunk: {out} was started with --chunk {used}; resume with that (or omit --chunk)")
    n_chunks = len(chunks_of(spec, used))
    return OutPlan(used, True, tuple(i for i in range(n_chunks) if chunk_path(out, i).exists()))


def prepare_out(spec: SweepSpec, out: Path, chunk: int | None) -> OutPlan:
    """Create or check ``out`` (same spec hash as a previous run); the plan (:func:`plan_out`)."""
    plan = plan_out(spec, out, chunk)
    if plan.resumed:
        return plan
    manifest = out / MANIFEST
    digest = spec.digest()
    size = plan.chunk
    try:
        (out / "chunks").mkdir(parents=True, exist_ok=True)
        tmp = out / f".{MANIFEST}.tmp"
        doc = {
            "spec_hash": digest,
            "chunk": size,
            "n_variants": len(spec.variants),
            "source": spec.source,
            "spec": spec.raw,
        }
        tmp.write_text(json.dumps(doc, indent=2, default=str) + "\n")
        os.replace(tmp, manifest)
    except OSError as exc:
        raise UserError(f"--out: cannot write to {out}: {exc.strerror}") from None
    return plan


def _log(out: Path, text: str) -> None:
    with open(out / "sweep.log", "a", encoding="utf-8") as f:
        f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {text}\n")


def _in_process(
    settings: dict[str, Any], pending: list[tuple[int, list[Any]]], bump: Callable[[float], None]
) -> Iterator[tuple[int, list[dict[str, Any]]]]:
    for i, items in pending:
        yield i, run_chunk(settings, items, progress=bump)


def _on_dask(
    client: Any, settings: dict[str, Any], pending: list[tuple[int, list[Any]]], digest: str
) -> Iterator[tuple[int, list[dict[str, Any]]]]:
    from distributed import as_completed

    futures = {}
    for i, items in pending:
        fut = client.submit(run_chunk, settings, items, key=f"sweep-{digest}-chunk-{i:04d}", pure=False)
        futures[fut] = i
    for fut in as_completed(list(futures)):
        yield futures[fut], fut.result()


def _start_cluster(workers: int, scheduler: str | None) -> tuple[Any, Any, str | None]:
    """(client, cluster or None, dashboard address or None)."""
    import logging

    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise UserError(f"--scheduler: cannot reach {scheduler!r}: {exc}") from None
        return client, None, client.dashboard_link
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address="127.0.0.1:0",  # a free port: never clashes with another sweep's dashboard
        host="127.0.0.1",
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    return client, cluster, cluster.dashboard_link


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike[str],
    *,
    workers: int = 0,
    scheduler: str | None = None,
    chunk: int | None = None,
    progress: Callable[[float, str], None] | None = None,
    on_dashboard: Callable[[str | None], None] | None = None,
    client: Any = None,
) -> SweepResult:
    """Run ``spec`` into directory ``out`` (see the module docstring).

    Parameters
    ----------
    workers
        0: in this process; N: a LocalCluster of N single-threaded worker processes.
    scheduler
        Address of an existing Dask scheduler (instead of ``workers``).
    chunk
        Variants per chunk (default: the spec's ``chunk``, else :func:`default_chunk`;
        a resumed sweep keeps its first chunk size).
    progress
        ``progress(sim_seconds_done, text)`` as chunks (in-process: variants) finish.
    on_dashboard
        Called with the Dask dashboard address once a cluster is up.
    client
        An existing ``distributed.Client`` to use (tests, benchmarks); not closed here.

    Raises
    ------
    UserError
        ``out`` holds another spec's sweep, cannot be written, or the scheduler is unreachable.
    """
    t0 = time.perf_counter()
    outp = Path(out)
    plan = prepare_out(spec, outp, chunk)
    size = plan.chunk
    chunks = chunks_of(spec, size)
    done = list(plan.done)
    done_set = set(done)
    pending = [(i, items) for i, items in enumerate(chunks) if i not in done_set]
    res = SweepResult(outp, outp / RESULTS, len(spec.variants), len(chunks), size, skipped=done)
    total = spec.sim_seconds()
    sim_done = sum(float(v["duration_s"]) for i in done for _, v in chunks[i])
    state = {"sim": sim_done}

    def bump(sim_s: float) -> None:
        state["sim"] += sim_s
        if progress is not None:
            progress(state["sim"], f"{len(res.computed) + len(done)}/{len(chunks)} chunks")

    if progress is not None:
        progress(sim_done, f"{len(done)}/{len(chunks)} chunks (skipped {len(done)} done)")
    settings = settings_of(spec)
    own_client = None
    cluster = None
    try:
        if pending and client is None and (workers > 0 or scheduler):
            own_client, cluster, res.dashboard = _start_cluster(workers, scheduler)
            if on_dashboard is not None:
                on_dashboard(res.dashboard)
        use = client if client is not None else own_client
        res.setup_s = time.perf_counter() - t0
        if use is not None:
            res.workers = len(use.scheduler_info().get("workers", {}))
            stream = _on_dask(use, settings, pending, spec.digest())
        else:
            stream = _in_process(settings, pending, lambda s: bump(s))
        for i, rows in stream:
            _write_rows(rows, chunk_path(outp, i))
            _log(outp, f"chunk {i} computed ({len(rows)} variants)")
            res.computed.append(i)
            if use is not None:
                bump(sum(float(v["duration_s"]) for _, v in chunks[i]))
    finally:
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()
    rows = [r for i in range(len(chunks)) for r in read_results(chunk_path(outp, i))]
    rows.sort(key=lambda r: int(r["variant"]))
    _write_rows(rows, res.results_path)
    res.wall_s = time.perf_counter() - t0
    if progress is not None:
        progress(total, f"{len(chunks)}/{len(chunks)} chunks")
    return res
