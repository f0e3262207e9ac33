<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>avgen_common</name>
  <version>0.1.0</version>
  <description>What every AV-GeN package shares without ROS: the configuration system (frozen dataclasses from YAML and ROS parameters) and the user-input error.</description>
  <maintainer email="maintainers@avgen.dev">AV-GeN maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
