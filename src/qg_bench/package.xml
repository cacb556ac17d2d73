<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>qg_bench</name>
  <version>0.1.0</version>
  <description>Benchmarks of the qg node graph: the lockstep and real-time loops, the cores in one process, the tuner, the recorder, each process's memory (scripts/bench.py).</description>
  <maintainer email="qg@example.com">qg developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>qg_msgs</exec_depend>
  <exec_depend>qg_common</exec_depend>
  <exec_depend>qg_plant_sim</exec_depend>
  <exec_depend>qg_controller</exec_depend>
  <exec_depend>qg_recording</exec_depend>
  <exec_depend>qg_tuner</exec_depend>
  <exec_depend>qg_stack</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
