<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>qg_stack</name>
  <version>0.1.0</version>
  <description>The qg graph put together: nodes started as separate processes (no launch), one run of the graph, the cases of run_stack, the sweep, the in-process closed loop of plant and controller cores.</description>
  <maintainer email="qg@example.com">qg developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>qg_msgs</exec_depend>
  <exec_depend>qg_common</exec_depend>
  <exec_depend>qg_plant_sim</exec_depend>
  <exec_depend>qg_mujoco</exec_depend>
  <exec_depend>qg_controller</exec_depend>
  <exec_depend>qg_recording</exec_depend>
  <exec_depend>qg_tuner</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
