<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tail_identification</name>
  <version>0.2.0</version>
  <description>Identification of the twin-tail model from bags or live runs: free decays, impact FRFs, force-response and coupling fits with 95 % intervals; the identification node and the identify_parameters command.</description>
  <maintainer email="testbed@example.org">Twin-tail testbed team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tail_common</exec_depend>
  <exec_depend>tail_analysis</exec_depend>
  <exec_depend>tail_bags</exec_depend>
  <exec_depend>tail_excitation</exec_depend>
  <exec_depend>tail_model</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
