<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drdmp_core</name>
  <version>0.1.0</version>
  <description>ROS-free library: DMPs, coordination matrices (PCA, CMU, MCMU, IDR, pDR, EM), REPS, benchmarks and the dual-WAM cloth simulation of Colome and Torras (T-RO 2018).</description>
  <maintainer email="drdmp-maintainers@users.noreply.github.com">drdmp maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>pinocchio</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
