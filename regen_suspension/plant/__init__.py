"""The plant layer: the drive, the corner and the one run loop every way of running the car uses.

``physics/`` holds pure models (road, vehicle, hydraulics, machine, thermal,
battery, metrics); ``control/`` holds pure control algorithms (damping laws,
state machine). This package assembles them into the objects that are stepped:

- :mod:`~regen_suspension.plant.drive`: machine + FOC (fast and detailed),
- :mod:`~regen_suspension.plant.corner`: hydraulics + drive + state machine + thermal,
- :mod:`~regen_suspension.plant.corner_unit`: a corner with everything a controller
  adds around it (velocity observer, fault schedule, dissipative routing),
- :mod:`~regen_suspension.plant.lockstep`: the lockstep coordinator (replies, deadline, fail-safe),
- :mod:`~regen_suspension.plant.run`: run configuration, the vehicle plant, the run loop
  and the summary, shared by the ROS nodes, ``up --batch``, studies and benchmarks.

Nothing here imports rclpy.
"""
