<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tail_bringup</name>
  <version>0.2.0</version>
  <description>Bring-up of the twin-tail rig's node graph: typed graph specs, in-process and multi-process graphs, recorded runs, experiments and their presets, the main job and launch files.</description>
  <maintainer email="testbed@example.org">Twin-tail testbed team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tail_common</exec_depend>
  <exec_depend>tail_model</exec_depend>
  <exec_depend>tail_excitation</exec_depend>
  <exec_depend>tail_plant_sim</exec_depend>
  <exec_depend>tail_controllers</exec_depend>
  <exec_depend>tail_bags</exec_depend>
  <exec_depend>tail_identification</exec_depend>
  <exec_depend>tail_analysis</exec_depend>
  <exec_depend>tail_security</exec_depend>
  <exec_depend>tail_rig_bridge</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
