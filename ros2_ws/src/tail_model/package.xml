<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tail_model</name>
  <version>0.2.0</version>
  <description>ROS-free model of the twin tails: the ODE, the fixed-step and batch integrators, the simulated measurement chain, the sample-by-sample rig core and the lockstep simulation.</description>
  <maintainer email="testbed@example.org">Twin-tail testbed team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tail_common</exec_depend>
  <exec_depend>tail_excitation</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
