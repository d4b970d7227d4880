"""regen_suspension: regenerative electro-hydrostatic shock absorbers on ROS 2 Jazzy.

Sub-packages
------------
physics    pure numpy/scipy models (road, vehicle, hydraulics, machine, FOC, corner, thermal, metrics)
control    damping laws and the corner state machine (pure)
nodes      thin rclpy adapters, one node per file
bags       MCAP writing, reading, replay and analysis
studies    virtual test benches and quarter-car studies
commands   the sub-commands of the ``regen-suspension`` CLI
benchmarks the benchmark harness and the registered benchmarks
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
