<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drdmp_ros</name>
  <version>0.1.0</version>
  <description>rclpy nodes for dimensionality-reduced DMP learning on two (simulated or real) Barrett WAM arms: simulated backend, trajectory executor, vision reward, learner, MCAP record and replay.</description>
  <maintainer email="drdmp-maintainers@users.noreply.github.com">drdmp maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key is a Jazzy package or a rosdep key; tests/test_packaging.py compares this list
       with the imports of drdmp_ros/ and launch/ (and checks the keys against a list verified
       in rosdistro's jazzy/distribution.yaml and rosdep/*.yaml). -->
  <exec_depend>drdmp_core</exec_depend>
  <exec_depend>drdmp_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <!-- bag/_cdr.py: the exact CDR size of a message from its rosidl field types -->
  <exec_depend>rosidl_parser</exec_depend>
  <!-- launch/sim_learning.launch.py -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- the mcap and mcap_ros2 Python packages: rosdep installs mcap-ros2-support (and with it
       mcap) with pip; rosbag2_storage_mcap is not needed -->
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- an independent rosbag2 reader the bag tests compare with -->
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
