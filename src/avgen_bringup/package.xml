<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>avgen_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of AV-GeN: parameter files, running and supervising the node graph, replay of bags, the demo.</description>
  <maintainer email="maintainers@avgen.dev">AV-GeN maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>avgen_common</exec_depend>
  <exec_depend>avgen_msgs</exec_depend>
  <exec_depend>avgen_ros</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>avgen_sim</exec_depend>
  <exec_depend>avgen_perception</exec_depend>
  <exec_depend>avgen_planner</exec_depend>
  <exec_depend>avgen_policy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
