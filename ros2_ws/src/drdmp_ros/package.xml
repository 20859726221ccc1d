<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drdmp_ros</name>
  <version>0.1.0</version>
  <description>rclpy nodes for dimensionality-reduced DMP learning on two (simulated or real) Barrett WAM arms: simulated backend, trajectory executor, vision reward, learner, MCAP record and replay.</description>
  <maintainer email="drdmp-maintainers@users.noreply.github.com">drdmp maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>drdmp_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the mcap Python package (pip: mcap); rosbag2_storage_mcap is not needed -->
  <exec_depend>python3-mcap</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
