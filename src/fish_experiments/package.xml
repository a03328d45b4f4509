<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_experiments</name>
  <version>0.1.0</version>
  <description>The experiments above the start layer: docs/results.md (results), the three-robot study, the verdicts, the benches' shared harness, and the executors their episodes run on (a local pool or Ray).</description>
  <maintainer email="fish-robot@example.org">fish robot control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_core</exec_depend>
  <exec_depend>fish_fdm_sim</exec_depend>
  <exec_depend>fish_gmpc</exec_depend>
  <exec_depend>fish_ilc</exec_depend>
  <exec_depend>fish_emulation</exec_depend>
  <exec_depend>fish_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
