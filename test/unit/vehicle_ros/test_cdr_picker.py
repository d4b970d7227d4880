"""``CornerStateCodec.picker``: the axle ECU's decoder of a few CornerState fields equals the full decode."""

from __future__ import annotations

import pytest


def test_picker_equals_the_full_decode() -> None:
    from regen_suspension.nodes._cdr import CornerStateCodec

    codec = CornerStateCodec()
    values: list[float | int | bool] = []
    for i, (code, _size) in enumerate(codec.kinds):
        values.append(bool(i % 2) if code == "?" else (i * 7 + 3) if code in "QIB" else 0.25 * i - 3.0)
    names = ("step", "energy_dc", "energy_damper", "fault_flags", "pump_speed", "current_q_ref")
    for frame, mode in (("fl", "constant_ceq"), ("rear_right", "skyhook"), ("", "")):
        buf = codec.encode(12, 345_000_000, frame, 3, 2, mode, values)
        sec, nsec, _f, _c, cs, _m, full = codec.decode(buf)
        pick = codec.picker(names)
        assert pick(buf) == (sec, nsec, cs, tuple(full[codec.names.index(n)] for n in names))
        assert codec.picker(("pump_speed",))(buf)[3] == (full[codec.names.index("pump_speed")],)
    with pytest.raises(KeyError, match="no_such_field"):
        codec.picker(("no_such_field",))
