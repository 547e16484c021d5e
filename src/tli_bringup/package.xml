<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tli_bringup</name>
  <version>0.1.0</version>
  <description>Runs the TLI graph (separate processes or composed), records the bag, demo and experiments.</description>
  <maintainer email="dev@tli-robotics.org">TLI developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>tli_msgs</exec_depend>
  <exec_depend>tli_common</exec_depend>
  <exec_depend>tli_sim</exec_depend>
  <exec_depend>tli_perception</exec_depend>
  <exec_depend>tli_learning</exec_depend>
  <exec_depend>tli_thinking</exec_depend>
  <exec_depend>tli_memory</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
