"""The node's kernel corner loads numba's on-disk cache without the compile lock.

Four corner nodes of a bring-up start together: when the kernel is cached they load it side
by side (``kernel_corner._on_disk`` reads the cache index as the dispatcher does); only a miss
takes the lock, so a cold cache compiles once. ``_on_disk`` reads numba internals, and answers
False (the locked path) on any surprise: this test notices when a numba upgrade makes it
always False.
"""

from __future__ import annotations

import numpy as np

from regen_suspension.plant import _batch_kernels as K
from regen_suspension.plant import kernel_corner as KC
from regen_suspension.plant.corner import Corner


def test_a_cached_kernel_is_found_on_disk_and_an_uncompiled_signature_is_not() -> None:
    KC.KernelCorner(Corner.from_config("prototype", "fast"))  # compiles or loads, and caches
    d = K.run_lanes
    sig = next(iter(d.overloads))  # the signature the corner uses
    assert KC._on_disk(d, sig)
    other = tuple(d.typeof_pyval(np.zeros(3, dtype=np.float32)) for _ in sig)  # never compiled
    assert not KC._on_disk(d, other)
