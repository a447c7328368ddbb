<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hvroc_ros</name>
  <version>0.2.0</version>
  <description>
    Human-Variability-Respecting Optimal Control (HVROC) haptic study: LQS human model, HVROC
    automation synthesis, identification from MCAP bags, and the ROS 2 node graph of the study.
  </description>
  <maintainer email="hvroc@example.org">hvroc_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>example-robot-data</exec_depend>
  <!-- mcap, mcap-ros2-support, rosbags and pygame-ce (Debian's python3-pygame is the other
       pygame) have no rosdep keys: pip install them (docs/getting_started.md). -->
  <exec_depend>python3-pil</exec_depend>
  <!-- hvroc cohort / hvroc power: pip install "dask[distributed]==2026.8.0" (requirements.txt;
       Debian's python3-dask-distributed is older than the pinned version). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
