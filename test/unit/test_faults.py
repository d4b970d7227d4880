"""The fault table equals regen_suspension_msgs/Fault (file and generated constants)."""

from __future__ import annotations

import os

import pytest

from regen_suspension.faults import (
    FAULT_CODES,
    FAULT_DESCRIPTIONS,
    FAULT_NAMES,
    FaultCode,
    fault_bit,
    fault_code,
    flag_names,
)

MSG = os.path.join(os.path.dirname(__file__), "..", "..", "regen_suspension_msgs", "msg", "Fault.msg")


def _msg_codes() -> dict[str, int]:
    out = {}
    with open(MSG) as f:
        for line in f:
            decl = line.split("#", 1)[0].strip()
            if "=" in decl and not decl.split()[1].startswith("SEVERITY_"):
                name, value = decl.split()[1].split("=")
                out[name] = int(value)
    return out


def test_table_equals_the_message_file() -> None:
    assert _msg_codes() == FAULT_CODES
    assert set(FAULT_DESCRIPTIONS) == set(FAULT_NAMES)


def test_table_equals_the_generated_message_constants() -> None:
    msg = pytest.importorskip("regen_suspension_msgs.msg")
    generated = {
        n: getattr(msg.Fault, n) for n in dir(msg.Fault) if n.isupper() and not n.startswith(("SEVERITY_", "SLOT_"))
    }
    assert generated == FAULT_CODES


def test_lookups() -> None:
    assert fault_code("cavitation") is FaultCode.CAVITATION
    assert fault_code(6) is FaultCode.OVERPRESSURE
    assert fault_bit("OVERPRESSURE") == 1 << 6
    assert flag_names((1 << 7) | (1 << 0) | (1 << 30)) == ("OVERCURRENT", "CAVITATION")
    with pytest.raises(ValueError, match="unknown fault"):
        fault_code("MELTDOWN")
    with pytest.raises(ValueError, match="unknown fault number"):
        fault_code(42)


def test_node_stall_is_the_service_constant() -> None:
    from regen_suspension.commands.command import FAULT_CODES as CLI_FAULTS
    from regen_suspension.faults import INJECT_NODE_STALL, STATE_MACHINE_FAULTS

    srv = pytest.importorskip("regen_suspension_msgs.srv")
    assert srv.InjectFault.Request.NODE_STALL == INJECT_NODE_STALL
    # the CLI injects exactly the state machine's faults and the stall
    assert CLI_FAULTS == {**{c.name.lower(): int(c) for c in STATE_MACHINE_FAULTS}, "node_stall": INJECT_NODE_STALL}
