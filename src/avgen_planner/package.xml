<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>avgen_planner</name>
  <version>0.1.0</version>
  <description>Planner of AV-GeN: shortest paths on the occupancy lattice from a waypoint to discrete motion commands; planner node.</description>
  <maintainer email="maintainers@avgen.dev">AV-GeN maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>avgen_msgs</exec_depend>
  <exec_depend>avgen_ros</exec_depend>
  <exec_depend>avgen_perception</exec_depend>
  <exec_depend>avgen_sim</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
