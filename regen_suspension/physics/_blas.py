"""Keep numpy's OpenBLAS single-threaded while batched steppers run.

The steppers multiply tall arrays by tiny matrices (inner dimension 4–22). OpenBLAS
threads such products, which only costs time on the 2-core machines here (10× slower
when other processes load the cores). :func:`single_threaded_blas` sets numpy's bundled
OpenBLAS to one thread for the duration of a ``with`` block and restores it after; it
does nothing when that library cannot be found (another BLAS, or none).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["single_threaded_blas"]


@functools.lru_cache(maxsize=1)
def _openblas() -> tuple[Any, Any] | None:
    import numpy as np

    libdir = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    for path in sorted(glob.glob(os.path.join(libdir, "libscipy_openblas*.so*"))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for getter, setter in (
            ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
            ("openblas_get_num_threads", "openblas_set_num_threads"),
        ):
            get = getattr(lib, getter, None)
            put = getattr(lib, setter, None)
            if get is not None and put is not None:
                get.restype = ctypes.c_int
                put.argtypes = [ctypes.c_int]
                return get, put
    return None


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with numpy's OpenBLAS on one thread (restored afterwards)."""
    fns = _openblas()
    if fns is None:
        yield
        return
    get, put = fns
    before = int(get())
    if before != 1:
        put(1)
    try:
        yield
    finally:
        if before != 1:
            put(before)
