"""Benchmark of the interface package: CDR serialisation of the largest message.

CornerState (the 100 Hz per-corner state) against a std_msgs/Float64MultiArray
carrying the same number of float64 values, in the same run: the custom message
must not cost much more than the plainest array of the same payload.
"""

from __future__ import annotations

from regen_suspension.benchmarks.harness import Measurement, benchmark, timed_rate

__all__ = ["corner_state_serialisation"]


@benchmark(
    "interfaces.corner_state_roundtrip",
    description="CornerState serialize+deserialize per second vs Float64MultiArray of equal payload",
    target_ratio=0.15,  # per-field Python conversion of 54 fields vs one array
)
def corner_state_serialisation(quick: bool) -> Measurement:
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from regen_suspension_msgs.msg import CornerState

    msg = CornerState()
    floats = [n for n, t in msg.get_fields_and_field_types().items() if t == "double"]
    for i, name in enumerate(floats):
        setattr(msg, name, float(i) + 0.5)
    ref = Float64MultiArray(data=[float(i) + 0.5 for i in range(len(floats))])
    batch = 2000
    seconds = 0.3 if quick else 1.5

    def work(m: object, kind: type) -> int:
        for _ in range(batch):
            deserialize_message(serialize_message(m), kind)
        return batch

    rate = timed_rate(lambda: work(msg, CornerState), seconds)
    ref_rate = timed_rate(lambda: work(ref, Float64MultiArray), seconds)
    return Measurement(
        value=rate,
        reference=ref_rate,
        unit="msg/s",
        reference_name=f"Float64MultiArray[{len(floats)}]",
        details={"float64_fields": len(floats), "bytes": len(serialize_message(msg))},
    )
