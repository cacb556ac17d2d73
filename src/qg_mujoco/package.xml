<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>qg_mujoco</name>
  <version>0.1.0</version>
  <description>A MuJoCo stage from an MJCF file (one joint, one actuator, named or not) as the plant of the qg graph: the plant node's loop, topics and episodes around MuJoCo's own stepping.</description>
  <maintainer email="qg@example.com">qg developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>qg_common</exec_depend>
  <exec_depend>qg_plant_sim</exec_depend>
  <!-- mujoco: pip (requirements/python.txt), no rosdep key here -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
