<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tail_security</name>
  <version>0.2.0</version>
  <description>DDS-Security for the rig's graph (SROS2 layout): the keystore command (a CA, one enclave per node, signed governance and least-privilege permissions from tail_common.access_policy), keystore checks, the plugin check and the secure bring-up's environment.</description>
  <maintainer email="testbed@example.org">Twin-tail testbed team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tail_common</exec_depend>
  <exec_depend>python3-cryptography</exec_depend>
  <test_depend>rclpy</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
