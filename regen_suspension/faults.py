"""The fault table: codes, names and ``fault_flags`` bits of ``regen_suspension_msgs/Fault``.

One place for the fault codes (a test checks them against ``Fault.msg`` and the
generated ``regen_suspension_msgs.msg.Fault`` constants). Pure Python, no ROS
import. A fault's bit in a ``fault_flags`` word is ``1 << code``.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = [
    "FAULT_CODES",
    "FAULT_DESCRIPTIONS",
    "FAULT_NAMES",
    "INJECT_NODE_STALL",
    "STATE_MACHINE_FAULTS",
    "FaultCode",
    "fault_bit",
    "fault_code",
    "flag_names",
]


class FaultCode(IntEnum):
    """Fault codes of ``Fault.msg`` (also the bit index in ``fault_flags``)."""

    OVERCURRENT = 0
    OVERTEMPERATURE = 1
    DC_OVERVOLTAGE = 2
    DC_UNDERVOLTAGE = 3
    EXCITATION_TIMEOUT = 4
    SENSOR_FAULT = 5
    OVERPRESSURE = 6
    CAVITATION = 7
    NODE_LOST = 8
    BATTERY_FULL = 9


#: name -> code
FAULT_CODES: dict[str, int] = {c.name: int(c) for c in FaultCode}
#: code -> name
FAULT_NAMES: dict[int, str] = {int(c): c.name for c in FaultCode}
#: code -> one-line description (the comments of ``Fault.msg``)
FAULT_DESCRIPTIONS: dict[int, str] = {
    FaultCode.OVERCURRENT: "phase current above limit",
    FaultCode.OVERTEMPERATURE: "winding or magnet above its limit",
    FaultCode.DC_OVERVOLTAGE: "bus voltage above limit",
    FaultCode.DC_UNDERVOLTAGE: "bus voltage below limit",
    FaultCode.EXCITATION_TIMEOUT: "a corner did not get an excitation in time",
    FaultCode.SENSOR_FAULT: "Hall / current / stroke sensor implausible",
    FaultCode.OVERPRESSURE: "circuit pressure at the relief setting",
    FaultCode.CAVITATION: "a chamber reached vapour pressure",
    FaultCode.NODE_LOST: "a node stopped answering (lockstep deadline missed)",
    FaultCode.BATTERY_FULL: "battery full, corners switched to the dissipative load",
}
#: ``InjectFault.Request.NODE_STALL``: the injection that makes a corner stop answering (not a Fault.msg code)
INJECT_NODE_STALL = 255

#: Faults the corner state machine trips on (they turn the bridge off, Table 5.1).
STATE_MACHINE_FAULTS: tuple[FaultCode, ...] = (
    FaultCode.OVERCURRENT,
    FaultCode.OVERTEMPERATURE,
    FaultCode.DC_OVERVOLTAGE,
    FaultCode.SENSOR_FAULT,
)


def fault_code(fault: str | int) -> FaultCode:
    """The code of a fault given by name (case-insensitive) or number.

    Raises
    ------
    ValueError
        Unknown name or number (the message lists the known names).
    """
    if isinstance(fault, str):
        try:
            return FaultCode[fault.upper()]
        except KeyError:
            raise ValueError(f"code: unknown fault {fault!r} (known: {', '.join(FAULT_CODES)})") from None
    try:
        return FaultCode(int(fault))
    except (TypeError, ValueError):
        raise ValueError(f"code: unknown fault number {fault!r} (known: 0..{len(FaultCode) - 1})") from None


def fault_bit(fault: str | int) -> int:
    """The fault's bit in a ``fault_flags`` word, ``1 << code``."""
    return 1 << int(fault_code(fault))


def flag_names(flags: int) -> tuple[str, ...]:
    """Names of the faults set in a ``fault_flags`` word, in code order (unknown bits ignored)."""
    return tuple(c.name for c in FaultCode if flags >> int(c) & 1)
