"""Physics models as plain numpy/scipy (and one numba-compiled recursion, the IIR filter of physics/iir.py). Nothing in
this package imports rclpy."""
