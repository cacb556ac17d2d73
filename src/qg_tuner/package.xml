<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>qg_tuner</name>
  <version>0.1.0</version>
  <description>Offline tuner of the injected step of Section IV, the friction identification and the friction-table time offset, from any recording of an axis.</description>
  <maintainer email="qg@example.com">qg developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>qg_msgs</exec_depend>
  <exec_depend>qg_common</exec_depend>
  <exec_depend>qg_recording</exec_depend>
  <exec_depend>qg_controller</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
