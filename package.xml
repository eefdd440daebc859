<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>zeppelin_swarm</name>
  <version>0.1.0</version>
  <description>Multi-UAV formation flight: semi-global leader-following output consensus with
    position- and rate-limited actuators (Zhou and Chen), IRIS regions shared between peers,
    a PSO-MPC virtual leader on a navigation function, and template formations.</description>
  <maintainer email="dev@zeppelin-swarm.invalid">zeppelin_swarm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>zeppelin_swarm_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Not in rosdep's Debian keys: installed with pip (see README). -->
  <!-- ruckig, cvxpy, clarabel, osqp, pymavlink, cflib, mcap, mcap-ros2-support -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
