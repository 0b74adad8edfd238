<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tail_studies</name>
  <version>0.2.0</version>
  <description>Parameter studies at scale on Dask: grids and random designs over the model, the laws, the excitation and the seeds, measured per point (attractor class, steady amplitudes, voltage, power, identification estimates) into Parquet; basin maps, gain maps, interval coverage. dask, distributed, pandas and pyarrow come from requirements.txt.</description>
  <maintainer email="testbed@example.org">Twin-tail testbed team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tail_common</exec_depend>
  <exec_depend>tail_model</exec_depend>
  <exec_depend>tail_excitation</exec_depend>
  <exec_depend>tail_controllers</exec_depend>
  <exec_depend>tail_analysis</exec_depend>
  <exec_depend>tail_identification</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pandas</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
