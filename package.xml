<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>theodolite_comp</name>
  <version>0.1.0</version>
  <description>Regression and compensation of ship-attitude errors for a shipboard theodolite: segmented dual regression, a regression database indexed by sea state, a pre-mission calibration service and live/offline compensation (SHENG Lei et al., Opt. Precision Eng. 22(9), 2014).</description>
  <maintainer email="theodolite-comp@example.invalid">theodolite_comp developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>theodolite_comp_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-sqlalchemy</exec_depend>
  <exec_depend>python3-psycopg</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-filterpy</exec_depend>
  <!-- rosdep's key for pymap3d installs it from PyPI. -->
  <exec_depend>pymap3d-pip</exec_depend>
  <!-- rosbags (bag tools) has no rosdep key: pip install rosbags (README). Declaring
       an unknown key would make `rosdep install` fail for the whole workspace. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>ament_index_python</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
