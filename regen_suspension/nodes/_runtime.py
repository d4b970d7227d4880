"""Shared plumbing of the vehicle nodes: parameters with descriptors, spinning, clean shutdown.

* :class:`ParamSpec` declares a parameter with a
  :class:`~rcl_interfaces.msg.ParameterDescriptor` (units in the description,
  integer/floating-point range, read-only flag).
* :func:`spin_nodes` runs nodes on one ``EventsExecutor`` until SIGINT/SIGTERM.
  rclpy's signal handler shuts the context down; ``spin_once`` then raises
  ``ExternalShutdownException`` and a publisher may raise
  ``RCLError: publisher's context is invalid`` (both handled). The
  EventsExecutor's ``spin()`` of rclpy 7.1 does not return on shutdown, so it
  spins in slices (``spin_until_future_complete`` of a future that never
  completes, :data:`SPIN_SLICE_S`), the flags looked at between them.
"""

from __future__ import annotations

import contextlib
import faulthandler
import math
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future

from regen_suspension.errors import UserError
from regen_suspension.process import SHUTDOWN_WATCHDOG_SIGNAL, exit_process

__all__ = [
    "PUBLISH_DEPTH",
    "RELEASE_SPIN_S",
    "SERVICE_DEPTH",
    "SHUTDOWN_WATCHDOG_S",
    "SPIN_SLICE_S",
    "ListenedPublisher",
    "ParamSpec",
    "declare_all",
    "defer_responses",
    "diagnostic_array",
    "diagnostics_qos",
    "drop_clock_subscription",
    "exit_process",
    "fault_qos",
    "init_ros",
    "is_shutdown_error",
    "main_for",
    "make_executor",
    "reject",
    "release_executor",
    "reliable_qos",
    "service_qos",
    "shutdown_watchdog",
    "spin_nodes",
    "stamp_to_s",
    "stop_requested",
]


@dataclass(frozen=True)
class ParamSpec:
    """A node parameter: name, default (its type is the parameter's type), unit, description, range.

    ``choices`` lists allowed string values (checked by :meth:`check`).
    """

    name: str
    default: Any
    description: str
    unit: str = ""
    min_value: float | None = None
    max_value: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()

    def descriptor(self) -> ParameterDescriptor:
        unit = f" [{self.unit}]" if self.unit else ""
        text = f"{self.description}{unit}"
        if self.choices:
            text += f"; one of: {', '.join(self.choices)}"
        d = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.min_value is not None and self.max_value is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(self.min_value), to_value=int(self.max_value), step=0)]
            elif isinstance(self.default, float):
                d.floating_point_range = [
                    FloatingPointRange(from_value=float(self.min_value), to_value=float(self.max_value), step=0.0)
                ]
        d.additional_constraints = self.constraints()
        return d

    def constraints(self) -> str:
        parts = []
        if self.unit:
            parts.append(f"unit: {self.unit}")
        if self.min_value is not None:
            parts.append(f"min: {self.min_value:g}")
        if self.max_value is not None:
            parts.append(f"max: {self.max_value:g}")
        if self.choices:
            parts.append(f"choices: {', '.join(self.choices)}")
        return "; ".join(parts)

    def check(self, value: Any) -> str | None:
        """Reason ``value`` is not acceptable, or None (type, NaN, range, choices)."""
        if isinstance(self.default, bool):
            if not isinstance(value, bool):
                return f"{self.name}: expected a bool, got {value!r}"
            return None
        if isinstance(self.default, float):
            if isinstance(value, bool) or not isinstance(value, float):
                return f"{self.name}: expected a double, got {type(value).__name__} {value!r}"
            if not math.isfinite(value):
                return f"{self.name}: must be finite, got {value!r}"
        elif isinstance(self.default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                return f"{self.name}: expected an integer, got {value!r}"
        elif isinstance(self.default, str):
            if not isinstance(value, str):
                return f"{self.name}: expected a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"{self.name}: unknown value {value!r} (known: {', '.join(self.choices)})"
            return None
        if self.min_value is not None and value < self.min_value:
            return f"{self.name}: must be >= {self.min_value:g} {self.unit}, got {value!r}".replace("  ", " ")
        if self.max_value is not None and value > self.max_value:
            return f"{self.name}: must be <= {self.max_value:g} {self.unit}, got {value!r}".replace("  ", " ")
        return None


def declare_all(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every spec (values from the parameter files override defaults); check them.

    An integer given for a double parameter (``ceq: 5`` in a parameter file) is taken as
    that double, as the ``param set`` command does.

    Raises
    ------
    UserError
        A value from a parameter file is invalid (the reason names the parameter).
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    values: dict[str, Any] = {}
    overrides: dict[str, Parameter] = node._parameter_overrides
    for s in specs:
        given = overrides.get(s.name)
        if isinstance(s.default, float) and given is not None and given.type_ == Parameter.Type.INTEGER:
            # a parameter file's 5 for a double is 5.0 (ROS users write integers; rclpy alone refuses the type)
            overrides[s.name] = Parameter(s.name, Parameter.Type.DOUBLE, float(given.value))
        try:
            p = node.declare_parameter(s.name, s.default, s.descriptor())
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise UserError(f"{node.get_fully_qualified_name()}: parameter {s.name}: {exc}") from None
        v = p.value
        reason = s.check(v)
        if reason:
            raise UserError(f"{node.get_fully_qualified_name()}: parameter {reason}")
        values[s.name] = v
    return values


def defer_responses(service: Any) -> None:
    """Let ``service``'s callback answer later: it may return a ``rclpy.task.Future`` of the response.

    The response is sent when that future is done (from whatever callback completes
    it, e.g. a client's answer), so the callback returns at once and the executor
    never waits in it: a server it calls on the same executor still gets to answer.
    The EventsExecutor takes no coroutine as a service callback; both it and
    rclpy's own executors send the callback's return value through
    ``service.send_response``, which is wrapped here.
    """
    from rclpy.task import Future

    send = service.send_response

    def send_response(response: Any, header: Any) -> None:
        if not isinstance(response, Future):
            send(response, header)
            return

        def done(f: Any) -> None:
            try:
                send(f.result(), header)
            except Exception as exc:  # the node was destroyed meanwhile: nobody to answer
                if not is_shutdown_error(exc) and "InvalidHandle" not in type(exc).__name__:
                    raise

        response.add_done_callback(done)

    service.send_response = send_response


def diagnostic_array(node: Node, hardware_id: str, level: bytes, message: str, values: Mapping[str, str]) -> Any:
    """A ``DiagnosticArray`` with this node's one status (name = fully qualified node name).

    The caller stamps ``header.stamp`` (node clock or sim time) and publishes it.
    """
    st = DiagnosticStatus(name=node.get_fully_qualified_name(), hardware_id=hardware_id, level=level, message=message)
    st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.status = [st]
    return arr


def drop_clock_subscription(node: Node) -> None:
    """Remove the ``/clock`` subscription rclpy made for ``use_sim_time``; the node sets its clock itself.

    The corners and ECUs take sim time from the lockstep's own messages (excitation,
    CornerState stamps) and set their node clock with ``set_ros_time_override``:
    ``/clock`` at 500 Hz would wake each of their processes once more per step
    (docs/performance.md). ``use_sim_time`` stays what the parameter files say, so
    ``get_clock().now()`` is sim time; setting the parameter again re-subscribes.
    """
    ts = node._time_source
    sub = getattr(ts, "_clock_sub", None)
    if sub is not None:
        node.destroy_subscription(sub)
        ts._clock_sub = None


class ListenedPublisher:
    """A publisher's ``publish`` that skips the write while the topic has no subscriber.

    The subscriber count is looked up at each of the first ``startup`` publications (a run's
    start, while the bag logger and other readers still match: each gets every message from
    its match on, as from a plain publisher), then every ``every`` publications (a lookup
    costs about as much as a publish to nobody, 4–8 µs): a subscriber that joins later gets
    the messages from at most ``every`` publications after its match on. For the per-step
    topics whose regular reader is gone (``/clock`` without sim-time nodes, the lockstep
    topics of ``--single-process``) and the outputs nobody may read (``/vehicle/state``, the
    ECUs' power, the corners' ``state`` beside their in-process ECUs). With ``every=1,
    startup=0`` every publication looks its readers up: a plain publisher's semantics, for a
    message that is only built when someone reads it (the corners' ``state`` over DDS).
    """

    __slots__ = ("_countdown", "_every", "_live", "_startup", "pub")

    def __init__(self, pub: Any, every: int = 50, startup: int = 500) -> None:
        self.pub = pub
        self._every = int(every)
        self._startup = int(startup)
        self._countdown = 0
        self._live = True

    def publish(self, data: Any) -> None:
        if self.ready():
            self.pub.publish(data)

    def ready(self) -> bool:
        """Count one publication as :meth:`publish` does; True if it is to be written (``pub.publish``).

        For callers that build the message only when someone listens.
        """
        self._countdown -= 1
        if self._countdown <= 0:
            if self._startup > 0:
                self._startup -= 1
                self._countdown = 1
            else:
                self._countdown = self._every
            self._live = self.pub.get_subscription_count() > 0
        return self._live

    def get_subscription_count(self) -> int:
        return int(self.pub.get_subscription_count())


# History of every publisher (RELIABLE, KEEP_LAST). A subscriber that falls behind,
# such as the bag logger on a loaded machine, loses whatever overflows this queue:
# 200 samples are 0.4 s of the 500 Hz lockstep topics and 2 s of the 100 Hz states.
PUBLISH_DEPTH = 200


def reliable_qos(depth: int = PUBLISH_DEPTH) -> Any:
    """Reliable, volatile QoS with a history of ``depth`` samples (default :data:`PUBLISH_DEPTH`)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


# Requests a service keeps until its executor takes them. rclpy's default for services is 10:
# of 40 concurrent CornerCommand calls to a corner of a running vehicle only 12-16 were
# answered, the others overwritten in the queue. The parameter services keep 1000.
SERVICE_DEPTH = 1000


def service_qos() -> Any:
    """QoS of the nodes' own services: reliable, volatile, :data:`SERVICE_DEPTH` requests kept."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=SERVICE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def fault_qos() -> Any:
    """QoS of ``/faults``: reliable and transient-local (depth 100), so that a late subscriber
    (the ``up`` monitor, a test probe, a bag) still gets the faults raised before it joined."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def diagnostics_qos(depth: int = 10) -> Any:
    """QoS of the nodes' ``/diagnostics``: reliable and transient-local (``depth`` 10: 10 s of sim at
    1 Hz), so that a subscriber discovered late (``up``'s monitor, created before the nodes, is
    found by them only at its next periodic DDS announcement) still gets each node's last reports,
    the corners' loss-split energies among them. A volatile subscriber matches it as before."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reject(reason: str) -> SetParametersResult:
    """A rejected set-parameters result with ``reason``."""
    return SetParametersResult(successful=False, reason=reason)


def stamp_to_s(stamp: Any) -> float:
    """builtin_interfaces/Time to seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def is_shutdown_error(exc: BaseException) -> bool:
    """True for the errors rclpy raises while its context shuts down."""
    text = str(exc)
    return "context is invalid" in text or "context is not valid" in text or "rcl_shutdown already called" in text


def make_executor() -> Any:
    """The EventsExecutor (ARCHITECTURE.md: ~26k msg/s against ~4k for the default one)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


_stop_requested: list[int] = []
# wall time the executor spins before spin_nodes looks at the stop flag again [s]
SPIN_SLICE_S = 0.1


def _request_stop(signum: int, frame: Any) -> None:
    _stop_requested.append(signum)


def stop_requested() -> bool:
    """SIGINT/SIGTERM arrived (:func:`init_ros`): a task that queues itself again must not, so that
    the executor runs dry and :func:`spin_nodes` sees the flag (a busy EventsExecutor slice does not
    return at its timeout while tasks keep coming)."""
    return bool(_stop_requested)


def init_ros(args: list[str] | None) -> None:
    """``rclpy.init`` with this package's SIGINT/SIGTERM handling.

    rclpy's own handler shuts the context down at once (a callback running at that
    moment then fails with ``publisher's context is invalid``); here the signal only
    sets a flag that :func:`spin_nodes` checks between its 0.1 s slices of spinning, so nodes finish
    the callback in progress, run their ``finish()`` and are destroyed cleanly.
    """
    from rclpy.signals import SignalHandlerOptions

    from regen_suspension.ros_env import local_discovery_default

    local_discovery_default()  # local unless the user set ROS_AUTOMATIC_DISCOVERY_RANGE
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    _stop_requested.clear()
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    faulthandler.register(signal.SIGUSR1, all_threads=True)


def spin_nodes(nodes: Sequence[Node], on_exit: Callable[[], None] | None = None) -> None:
    """Spin ``nodes`` on one EventsExecutor until SIGINT/SIGTERM; then finish, destroy, shut down."""
    executor = make_executor()
    for n in nodes:
        executor.add_node(n)
    # spin in slices of 0.1 s: the events are dispatched inside the executor without a return to
    # Python per event (≈ 2 µs each); the stop flag and rclpy.ok() are looked at between slices
    never = Future()
    spin = executor.spin_until_future_complete
    try:
        while not _stop_requested and rclpy.ok():
            spin(never, timeout_sec=SPIN_SLICE_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        if not is_shutdown_error(exc):
            raise
    finally:
        if on_exit is not None:
            on_exit()
        for n in nodes:
            finish = getattr(n, "finish", None)
            if callable(finish):
                try:
                    finish()
                except Exception as exc:  # pragma: no cover - best effort at exit
                    if not is_shutdown_error(exc):
                        print(f"{n.get_name()}: error at shutdown: {exc}", file=sys.stderr)
        with shutdown_watchdog():
            release_executor(executor, nodes)
            for n in nodes:
                n.destroy_node()
            rclpy.try_shutdown()


#: wall time a node process may take to take its nodes down once their work is done (the bag
#: closed, the summary written) before :func:`shutdown_watchdog` ends it [s]
SHUTDOWN_WATCHDOG_S = 5.0


@contextlib.contextmanager
def shutdown_watchdog(timeout_s: float = SHUTDOWN_WATCHDOG_S) -> Iterator[None]:
    """End the process if the block takes longer than ``timeout_s``: destroying the nodes and shutting
    rclpy down, after the work is done. Every thread's stack goes into its log first (faulthandler's
    own thread, at ``timeout_s``); half a second later :data:`~regen_suspension.process.SHUTDOWN_WATCHDOG_SIGNAL`
    at its default action ends the process, so ``up`` sees a status no other ending gives. Both act
    whatever the main thread holds (the GIL included). Main thread only (it sets a signal disposition).

    Rarely (about one distributed ``up`` in 150, session 18) an axle ECU's ``destroy_node`` never returns,
    inside rcl's node destruction (``Node.destroy_when_not_in_use``: the DDS participant's deletion);
    ``up`` waited 13 s for SIGINT and SIGTERM before killing it, before this watchdog.
    """
    faulthandler.dump_traceback_later(timeout_s, exit=False)
    previous = signal.signal(SHUTDOWN_WATCHDOG_SIGNAL, signal.SIG_DFL)
    t0 = time.monotonic()
    outer_delay, outer_interval = signal.setitimer(signal.ITIMER_REAL, timeout_s + WATCHDOG_DUMP_S)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        faulthandler.cancel_dump_traceback_later()
        if previous is not None:
            signal.signal(SHUTDOWN_WATCHDOG_SIGNAL, previous)
        if outer_delay > 0.0:  # someone else's timer (an embedding process's): what is left of it
            signal.setitimer(signal.ITIMER_REAL, max(outer_delay - (time.monotonic() - t0), 1e-6), outer_interval)


#: time the watchdog's stack dump gets before the process is ended [s]
WATCHDOG_DUMP_S = 0.5


#: wall time the executor gets to drop the entities of removed nodes at shutdown [s]
RELEASE_SPIN_S = 0.05


def release_executor(executor: Any, nodes: Sequence[Node]) -> None:
    """Take ``nodes`` off ``executor`` and shut it down while the nodes' entities still exist.

    The EventsExecutor drops the subscriptions, timers and QoS event handlers of a removed node
    only when it next spins; one destroyed with them still tracked releases them from its
    destructor, after ``destroy_node``, and a corner was seen hanging there at exit, in a QoS
    event handler's ``__exit__`` under the executor's destruction, killed after SIGTERM (about
    one distributed run in 30 under a CPU hog; its faulthandler stack in the log). Spinning once
    after the removal lets the executor unregister everything from live entities; it then holds
    nothing when it is shut down and destroyed.
    """
    for n in nodes:
        executor.remove_node(n)
    try:
        executor.spin_once(timeout_sec=RELEASE_SPIN_S)
    except ExternalShutdownException:
        pass  # the context is already shut down: the update ran, the spin only reports it
    except Exception as exc:
        if not is_shutdown_error(exc):
            raise
    executor.shutdown()


def main_for(factory: Callable[[], Node], prog: str, args: list[str] | None = None) -> int:
    """``main()`` of a one-node console script: init, build, spin, exit status."""
    init_ros(sys.argv if args is None else args)
    try:
        node = factory()
    except UserError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    spin_nodes([node])
    return 0
