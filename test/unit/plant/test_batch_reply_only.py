"""The batched loop's lean correction (``BatchCorner.correct(..., reply_only=True)``) is the correction.

It writes of the outputs only what the coupled reply reads (force_mean, power_damper, power_dc,
step) and skips what only the other outputs need; the lanes' state must be the full correction's,
bit for bit, so every later step is too.
"""

from __future__ import annotations

import numpy as np

from regen_suspension.plant import _batch_kernels as K
from regen_suspension.plant.batch_corner import OUTPUT_FIELDS, BatchCorner
from test.unit.plant.batch_helpers import DT, law_runs


def test_reply_only_correction_keeps_the_state_and_the_reply_fields() -> None:
    n = 260  # past a thermal step (thermal_update_s) and the faults below
    runs, templates = law_runs(n, 50)
    lanes = [0, 3, 8, 1, 7, 4, 2, 6, 5, 0, 8]
    full = BatchCorner.from_corners(templates, lanes)
    lean = BatchCorner.from_corners(templates, lanes)
    lean.reuse_outputs(3)  # as the batched loop: the lean outputs' other columns hold stale numbers
    # lanes 1 and 9 trip (overcurrent: S3, the body diodes, the FINISH pass), lane 4 has a corner fault
    faults = {60: [(1, "OVERCURRENT", 0.02), (4, "EXCITATION_TIMEOUT", 0.05)], 150: [(9, "OVERCURRENT", 0.0)]}
    for k in range(n - 1):
        for lane, code, dur in faults.get(k, []):
            full.inject_fault(lane, code, dur)
            lean.inject_fault(lane, code, dur)
        e = [runs[t][k] for t in lanes]
        nxt = [runs[t][k + 1] for t in lanes]
        cols = {name: np.array([x[name] for x in e]) for name in ("x", "v", "zs", "zu", "a")}
        vbar = np.array([(b["x"] - a["x"]) / DT for a, b in zip(e, nxt, strict=True)])
        a = full.step_corrected(cols["x"], cols["v"], DT, cols["zs"], cols["zu"], cols["a"])
        b = lean.step_corrected(cols["x"], cols["v"], DT, cols["zs"], cols["zu"], cols["a"])
        for f in OUTPUT_FIELDS:
            np.testing.assert_array_equal(a[f], b[f], err_msg=f"step {k}: {f}")
        fa = full.correct(vbar)
        fb = lean.correct(vbar, reply_only=True)
        for f in ("force_mean", "power_damper", "power_dc", "step"):
            np.testing.assert_array_equal(fa[f], fb[f], err_msg=f"correction {k}: {f}")
    np.testing.assert_array_equal(full.fa[:, K.NPF : K.NPF + K.NSF], lean.fa[:, K.NPF : K.NPF + K.NSF])
    np.testing.assert_array_equal(full.ia[:, K.NPI : K.NPI + K.NSI], lean.ia[:, K.NPI : K.NPI + K.NSI])
    np.testing.assert_array_equal(full.rise, lean.rise)
    assert {int(full.sm_state[j]) for j in (1, 9)} == {3}
