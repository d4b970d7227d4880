<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>regen_suspension</name>
  <version>0.1.0</version>
  <description>Simulation and control of a vehicle with regenerative electro-hydrostatic (EHA) shock absorbers: corner controllers with FOC damping control, axle ECUs, ISO 8608 road and full-car dynamics, MCAP logging and road-test analysis.</description>
  <maintainer email="dev@regen-suspension.org">regen_suspension developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages the nodes, the CLI and launch/vehicle.launch.py import -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>regen_suspension_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- Python libraries, by rosdep key (rosdistro's python.yaml; the four rosdistro lacks are
       defined in rosdep/regen_suspension.yaml: add it to rosdep's sources, README.md) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <exec_depend>python3-numba-pip</exec_depend>
  <exec_depend>python3-setproctitle</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
