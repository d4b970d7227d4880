"""``regen-suspension command NODE enable|idle|reset`` and ``... inject CODE``: corner services.

``enable``/``idle``/``reset`` call ``<corner>/command`` (CornerCommand: ENABLE,
FORCE_IDLE, FAULT_RESET, thesis Table 5.1); ``inject`` calls
``<corner>/inject_fault``. Needs the vehicle's ROS_DOMAIN_ID.
"""

from __future__ import annotations

import argparse

from regen_suspension.faults import INJECT_NODE_STALL, STATE_MACHINE_FAULTS

__all__ = ["FAULT_CODES", "register", "run"]

COMMANDS = {"enable": 1, "idle": 2, "reset": 3}
#: what ``inject`` takes: the state machine's faults (faults.py, from Fault.msg) and the node stall
FAULT_CODES = {
    **{c.name.lower(): int(c) for c in STATE_MACHINE_FAULTS},
    "node_stall": INJECT_NODE_STALL,
}
_STATES = {1: "READY", 2: "EXECUTING", 3: "FAULT"}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "command",
        help="send ENABLE/FORCE_IDLE/FAULT_RESET to a corner, or inject a fault",
        description="Call a corner's command service (enable = ENABLE S1->S2, idle = FORCE_IDLE S2->S1, "
        "reset = FAULT_RESET S3->S1 when no fault remains; thesis Table 5.1) or its inject_fault service "
        "(inject overcurrent|overtemperature|dc_overvoltage|sensor_fault|node_stall --duration S). NODE is "
        "fl, fr, rl, rr, /fl/corner_controller or a namespaced corner (/car1/fl/corner_controller, "
        "/car1/fl). Exit status 1 if the request is rejected.",
    )
    p.add_argument("node", metavar="NODE")
    p.add_argument("action", choices=(*COMMANDS, "inject"))
    p.add_argument("fault", nargs="?", choices=tuple(FAULT_CODES), help="fault to inject (with 'inject')")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="sim seconds the fault persists")
    p.add_argument("--value", type=float, default=0.0, help="value to report (A, degC, V); 0 = just over the limit")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from regen_suspension import topics
    from regen_suspension.commands._graph import resolve_node, temporary_node, wait_future, wait_ready
    from regen_suspension.errors import UserError
    from regen_suspension.nodes._runtime import service_qos
    from regen_suspension_msgs.srv import CornerCommand, InjectFault

    fqn = resolve_node(args.node)
    if fqn.rsplit("/", 1)[-1] in topics.CORNERS:
        fqn += "/corner_controller"  # a corner's namespace (/car1/fl) names its controller
    ns = fqn.rsplit("/", 1)[0]
    try:
        topics.vehicle_prefix(ns, topics.CORNERS)
    except ValueError:
        raise UserError(
            f"{fqn} is not a corner_controller (commands go to fl, fr, rl or rr, or /car1/fl under a namespace)"
        ) from None
    with temporary_node("regen_command") as node:
        if args.action == "inject":
            if args.fault is None:
                raise UserError("command inject: name the fault (" + ", ".join(FAULT_CODES) + ")")
            client = node.create_client(InjectFault, f"{ns}/{topics.CORNER_INJECT_FAULT}", qos_profile=service_qos())
            wait_ready(node, client.service_is_ready, args.timeout, f"service {ns}/{topics.CORNER_INJECT_FAULT}")
            req = InjectFault.Request(code=FAULT_CODES[args.fault], duration=args.duration, value=args.value)
            res = wait_future(node, client.call_async(req), args.timeout, "inject_fault")
            print(f"{'accepted' if res.accepted else 'rejected'}: {res.message}")
            return 0 if res.accepted else 1
        cmd_client = node.create_client(CornerCommand, f"{ns}/{topics.CORNER_COMMAND}", qos_profile=service_qos())
        wait_ready(node, cmd_client.service_is_ready, args.timeout, f"service {ns}/{topics.CORNER_COMMAND}")
        res = wait_future(
            node, cmd_client.call_async(CornerCommand.Request(command=COMMANDS[args.action])), args.timeout, "command"
        )
        print(
            f"{'accepted' if res.accepted else 'rejected'}: state {_STATES.get(res.state.value, res.state.value)}: {res.message}"
        )
        return 0 if res.accepted else 1
