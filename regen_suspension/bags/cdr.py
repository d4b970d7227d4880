"""Vectorised decoding of ROS 2 CDR messages (little-endian XCDR1, as rmw_fastrtps sends them).

Decodes chosen fields of many messages of one type at once: the payloads of one
chunk are gathered into a byte matrix per payload length and the type's fields
are walked once, with one offset per message (a numpy array), so the cost is a
few numpy operations per field rather than Python work per message. Fixed-layout
types (numbers, fixed arrays, constant strings such as ``frame_id``) reduce to
column slices of that matrix.

Field paths are dotted (``header.stamp.sec``, ``linear_acceleration.z``);
fixed arrays come back as ``(n, N)`` arrays, strings as object arrays, numeric
sequences as object arrays of 1-D arrays. Sequences of messages are skipped
(walked, not returned).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from regen_suspension.bags.mcap_file import BagFormatError

__all__ = ["PRIMITIVES", "BatchEncoder", "decode_fields", "field_paths"]

PRIMITIVES: dict[str, str] = {
    "bool": "u1",
    "byte": "u1",
    "char": "u1",
    "uint8": "u1",
    "int8": "i1",
    "uint16": "<u2",
    "int16": "<i2",
    "uint32": "<u4",
    "int32": "<i4",
    "float32": "<f4",
    "uint64": "<u8",
    "int64": "<i8",
    "float64": "<f8",
}

Defs = Mapping[str, list[tuple[str, Any]]]


def _nodetype(desc: Any) -> int:
    return int(desc[0])  # rosbags Nodetype: BASE=1, NAME=2, ARRAY=3, SEQUENCE=4


def field_paths(defs: Defs, typename: str, prefix: str = "") -> list[tuple[str, str]]:
    """Every decodable leaf path of ``typename`` with its kind (primitive name, ``string``, ``array:T``, ``sequence:T``)."""
    out: list[tuple[str, str]] = []
    for name, desc in defs[typename]:
        path = f"{prefix}{name}"
        nt = _nodetype(desc)
        if nt == 1:
            out.append((path, desc[1][0]))
        elif nt == 2:
            out.extend(field_paths(defs, desc[1], path + "."))
        else:
            sub, _ = desc[1]
            if _nodetype(sub) == 1:
                out.append((path, ("array:" if nt == 3 else "sequence:") + sub[1][0]))
    return out


class _Walker:
    """Walks one type over a matrix of payloads (rows: messages, columns: bytes after the 4-byte header)."""

    def __init__(self, defs: Defs, buf: np.ndarray, base: np.ndarray, width: int, wanted: set[str] | None) -> None:
        self.defs = defs
        self.buf = buf  # uint8 bytes holding the payloads
        self.base = base  # (n,) offset of each payload's first byte after the 4-byte header
        self.width = width  # bytes per payload after the header (same for all rows)
        self.n = base.shape[0]
        self.wanted = wanted
        self.out: dict[str, np.ndarray] = {}
        # replayable plan: ("check", pos, value) for length fields, ("out", path, pos, dtype, count)
        self.trace: list[tuple[Any, ...]] | None = []

    def row_bytes(self, i: int, start: int, stop: int) -> np.ndarray:
        b = int(self.base[i])
        return self.buf[b + start : b + stop]

    def want(self, path: str) -> bool:
        if self.wanted is None:
            return True
        return path in self.wanted

    def want_prefix(self, path: str) -> bool:
        if self.wanted is None:
            return True
        p = path + "."
        return any(w == path or w.startswith(p) or w.startswith(path + "[") for w in self.wanted)

    def read(self, pos: np.ndarray | int, size: int, count: int = 1) -> np.ndarray:
        """(n, size*count) bytes at pos for every row."""
        width = size * count
        if isinstance(pos, int):
            if pos + width > self.width:
                raise BagFormatError("message shorter than its type (truncated or wrong type)")
            return self.buf[(self.base + pos)[:, None] + np.arange(width)]
        if pos.size and int(pos.max()) + width > self.width:
            raise BagFormatError("message shorter than its type (truncated or wrong type)")
        self.trace = None  # positions depend on the data: no fixed plan
        return self.buf[(self.base + pos)[:, None] + np.arange(width)]

    def _count(self, pos: np.ndarray | int) -> np.ndarray:
        """uint32 length/count field at pos, recorded in the plan when it is the same in every row."""
        cnt = self.read(pos, 4).copy().view("<u4").ravel().astype(np.int64)
        if self.trace is not None:
            if isinstance(pos, int) and cnt.size and (cnt == cnt[0]).all():
                self.trace.append(("check", pos, int(cnt[0])))
            else:
                self.trace = None
        return cnt

    def _emit(self, path: str, pos: np.ndarray | int, dt: np.dtype[Any], count: int, is_bool: bool) -> None:
        if self.trace is not None and isinstance(pos, int):
            self.trace.append(("out", path, pos, dt, count, is_bool))
        else:
            self.trace = None

    @staticmethod
    def align(pos: np.ndarray | int, a: int) -> np.ndarray | int:
        if a <= 1:
            return pos
        return (pos + (a - 1)) & ~(a - 1)

    @staticmethod
    def uniform(pos: np.ndarray | int) -> np.ndarray | int:
        if isinstance(pos, np.ndarray) and pos.size and (pos == pos[0]).all():
            return int(pos[0])
        return pos

    def walk(
        self, typename: str, pos: np.ndarray | int, prefix: str, mask: np.ndarray | None = None
    ) -> np.ndarray | int:
        for name, desc in self.defs[typename]:
            path = f"{prefix}{name}"
            pos = self.field(desc, pos, path, mask)
        return pos

    def field(self, desc: Any, pos: np.ndarray | int, path: str, mask: np.ndarray | None) -> np.ndarray | int:
        nt = _nodetype(desc)
        if nt == 1:
            kind = desc[1][0]
            if kind in ("string", "wstring"):
                return self.string(pos, path, mask, wide=kind == "wstring")
            dt = np.dtype(PRIMITIVES[kind])
            pos = self.align(pos, dt.itemsize)
            if mask is None and self.want(path):
                self.out[path] = self.read(pos, dt.itemsize).copy().view(dt).ravel()
                if kind == "bool":
                    self.out[path] = self.out[path].astype(bool)
                self._emit(path, pos, dt, 1, kind == "bool")
            return pos + dt.itemsize
        if nt == 2:
            if mask is None and not self.want_prefix(path) and self._fixed_size(desc[1]) is not None:
                size, a = self._fixed_size(desc[1])  # type: ignore[misc]
                return self.align(pos, a) + size
            return self.walk(desc[1], pos, path + ".", mask)
        sub, count = desc[1]
        if nt == 3:  # fixed array
            if _nodetype(sub) == 1 and sub[1][0] not in ("string", "wstring"):
                dt = np.dtype(PRIMITIVES[sub[1][0]])
                pos = self.align(pos, dt.itemsize)
                if mask is None and self.want(path):
                    v = self.read(pos, dt.itemsize, count).copy().view(dt).reshape(self.n, count)
                    self.out[path] = v.astype(bool) if sub[1][0] == "bool" else v
                    self._emit(path, pos, dt, count, sub[1][0] == "bool")
                return pos + dt.itemsize * count
            for k in range(count):
                pos = self.field(sub, pos, f"{path}[{k}]", mask)
            return pos
        # sequence: uint32 count, then the elements
        pos = self.align(pos, 4)
        cnt = self._count(pos)
        pos = pos + 4
        if _nodetype(sub) == 1 and sub[1][0] not in ("string", "wstring"):
            dt = np.dtype(PRIMITIVES[sub[1][0]])
            start = self.align(pos, dt.itemsize)
            if mask is None and self.want(path):
                self.trace = None
                vals = np.empty(self.n, dtype=object)
                s = np.broadcast_to(np.asarray(start), (self.n,))
                for i in range(self.n):
                    b = self.row_bytes(i, int(s[i]), int(s[i] + cnt[i] * dt.itemsize))
                    vals[i] = b.copy().view(dt)
                self.out[path] = vals
            newpos = np.where(cnt > 0, start + cnt * dt.itemsize, pos)
            return self.uniform(newpos)
        # sequence of strings or messages: walk element j for the rows that have one
        self.trace = None
        posa = np.broadcast_to(np.asarray(pos, dtype=np.int64), (self.n,)).copy()
        base = mask if mask is not None else np.ones(self.n, dtype=bool)
        top = int(cnt[base].max()) if base.any() else 0
        for j in range(top):
            sel = base & (cnt > j)
            sub_w = _Walker(self.defs, self.buf, self.base[sel], self.width, set())
            p = sub_w.field(sub, posa[sel], f"{path}[{j}]", None)
            posa[sel] = p
        return self.uniform(posa)

    def string(self, pos: np.ndarray | int, path: str, mask: np.ndarray | None, wide: bool) -> np.ndarray | int:
        pos = self.align(pos, 4)
        n = self._count(pos)
        unit = 4 if wide else 1
        start = pos + 4
        if mask is None and self.want(path):
            self.trace = None
            s = np.broadcast_to(np.asarray(start), (self.n,))
            vals = np.empty(self.n, dtype=object)
            for i in range(self.n):
                raw = bytes(self.row_bytes(i, int(s[i]), int(s[i] + n[i] * unit)))
                vals[i] = raw.decode("utf-32-le" if wide else "utf-8", "replace").rstrip("\x00")
            self.out[path] = vals
        return self.uniform(start + n * unit)

    def _fixed_size(self, typename: str) -> tuple[int, int] | None:
        """(size, alignment) of a type with no variable-length part, else None (first field aligned)."""
        size = 0
        first_align = 1
        max_align = 1
        for i, (_, desc) in enumerate(self.defs[typename]):
            nt = _nodetype(desc)
            if nt == 1:
                if desc[1][0] in ("string", "wstring"):
                    return None
                a = np.dtype(PRIMITIVES[desc[1][0]]).itemsize
                w = a
            elif nt == 3 and _nodetype(desc[1][0]) == 1 and desc[1][0][1][0] not in ("string", "wstring"):
                a = np.dtype(PRIMITIVES[desc[1][0][1][0]]).itemsize
                w = a * desc[1][1]
            else:
                return None
            if i == 0:
                first_align = a
            elif size % a:
                return None  # inner padding: walk it instead
            max_align = max(max_align, a)
            size += w
        if max_align > first_align:
            return None  # padding would depend on where the struct starts
        return size, first_align


_PLANS: dict[tuple[Any, ...], tuple[Any, list[tuple[Any, ...]]]] = {}


def _replay_plan(plan: list[tuple[Any, ...]], buf: np.ndarray, base: np.ndarray) -> dict[str, np.ndarray] | None:
    """Outputs of a recorded fixed-layout plan, or None if a length field differs (walk instead)."""
    out: dict[str, np.ndarray] = {}
    for step in plan:
        if step[0] == "check":
            _, pos, value = step
            got = buf[(base + pos)[:, None] + np.arange(4)].copy().view("<u4").ravel()
            if (got != value).any():
                return None
        else:
            _, path, pos, dt, count, is_bool = step
            raw = buf[(base + pos)[:, None] + np.arange(dt.itemsize * count)].copy().view(dt)
            v = raw.ravel() if count == 1 else raw.reshape(base.size, count)
            out[path] = v.astype(bool) if is_bool else v
    return out


def decode_fields(
    defs: Defs,
    typename: str,
    buf: np.ndarray,
    starts: np.ndarray,
    lengths: np.ndarray,
    wanted: Iterable[str] | None = None,
) -> dict[str, np.ndarray]:
    """Decode fields of ``n`` messages of ``typename`` found at ``buf[starts[i]:starts[i]+lengths[i]]``.

    Parameters
    ----------
    defs
        Field definitions (:func:`regen_suspension.bags.msgdefs.parse_definition`).
    buf
        uint8 array holding the payloads (e.g. one decompressed chunk).
    starts, lengths
        Payload offsets and sizes, shape ``(n,)``; payloads include the 4-byte CDR header.
    wanted
        Paths to return (all leaves if None).

    Returns
    -------
    dict
        ``path -> array`` in the order of ``starts``.

    Raises
    ------
    BagFormatError
        Big-endian or non-CDR payloads, or payloads too short for the type.
    """
    want = None if wanted is None else set(wanted)
    n = len(starts)
    if n == 0:
        return {}
    if int(lengths.min()) < 4:
        raise BagFormatError(f"{typename}: payload shorter than the CDR header")
    kind = buf[starts + 1]
    if (buf[starts] != 0).any() or ((kind != 1) & (kind != 3)).any():
        raise BagFormatError(f"{typename}: payload is not little-endian CDR (unsupported encapsulation)")
    order = np.argsort(lengths, kind="stable")
    sorted_len = lengths[order]
    bounds = np.flatnonzero(np.diff(sorted_len)) + 1
    groups = np.split(order, bounds)
    parts: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []
    for g in groups:
        length = int(lengths[g[0]])
        base = np.asarray(starts[g] + 4, dtype=np.int64)
        key = (id(defs), typename, length, None if want is None else frozenset(want))
        cached = _PLANS.get(key)
        out = _replay_plan(cached[1], buf, base) if cached is not None else None
        if out is None:
            w = _Walker(defs, buf, base, length - 4, want)
            w.walk(typename, 0, "")
            out = w.out
            if w.trace is not None:
                if len(_PLANS) > 512:
                    _PLANS.clear()
                _PLANS[key] = (defs, w.trace)  # defs kept alive so its id stays unique
        parts.append((g, out))
    if len(parts) == 1:
        g, out = parts[0]
        inv = np.empty(n, dtype=np.int64)
        inv[g] = np.arange(n)
        return {k: v[inv] for k, v in out.items()} if not np.array_equal(g, np.arange(n)) else out
    result: dict[str, np.ndarray] = {}
    keys = parts[0][1].keys()
    for k in keys:
        first = parts[0][1][k]
        arr = np.empty((n, *first.shape[1:]), dtype=first.dtype)
        for g, out in parts:
            arr[g] = out[k]
        result[k] = arr
    return result


class _OffsetWalker(_Walker):
    """Records where each primitive leaf sits in one template payload."""

    def __init__(self, defs: Defs, payload: np.ndarray) -> None:
        super().__init__(defs, payload, np.array([0], dtype=np.int64), payload.size, set())
        self.offsets: dict[str, tuple[int, np.dtype[Any], int]] = {}

    def field(self, desc: Any, pos: np.ndarray | int, path: str, mask: np.ndarray | None) -> np.ndarray | int:
        nt = _nodetype(desc)
        if isinstance(pos, int) and nt == 1 and desc[1][0] in PRIMITIVES:
            dt = np.dtype(PRIMITIVES[desc[1][0]])
            p = int(self.align(pos, dt.itemsize))
            self.offsets[path] = (p, dt, 1)
            return p + dt.itemsize
        if isinstance(pos, int) and nt == 3 and _nodetype(desc[1][0]) == 1 and desc[1][0][1][0] in PRIMITIVES:
            dt = np.dtype(PRIMITIVES[desc[1][0][1][0]])
            p = int(self.align(pos, dt.itemsize))
            self.offsets[path] = (p, dt, int(desc[1][1]))
            return p + dt.itemsize * int(desc[1][1])
        if nt == 2:
            return self.walk(desc[1], pos, path + ".", mask)
        return super().field(desc, pos, path, mask)


class BatchEncoder:
    """Encode many messages of one type that differ only in numeric fields (vectorised).

    Parameters
    ----------
    defs, typename
        Field definitions of the type.
    template
        One serialized message (CDR with its 4-byte header) giving every other field.

    Notes
    -----
    Fields after a variable-length part keep their offsets because every message
    shares the template's strings and sequences.
    """

    def __init__(self, defs: Defs, typename: str, template: bytes) -> None:
        self.template = np.frombuffer(template, dtype=np.uint8)
        w = _OffsetWalker(defs, self.template[4:])
        w.walk(typename, 0, "")
        self.offsets = w.offsets

    def encode(self, n: int, values: Mapping[str, np.ndarray | float]) -> np.ndarray:
        """``(n, len(template))`` uint8 matrix of payloads with ``values[path]`` filled in."""
        m = np.tile(self.template, (n, 1))
        for path, v in values.items():
            if path not in self.offsets:
                raise KeyError(f"no numeric field {path!r}")
            off, dt, count = self.offsets[path]
            arr = np.broadcast_to(np.asarray(v, dtype=dt), (n, count) if count > 1 else (n,))
            cols = m[:, 4 + off : 4 + off + dt.itemsize * count]
            cols[...] = np.ascontiguousarray(arr).reshape(n, -1).view(np.uint8).reshape(n, -1)
        return m
