<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hop_sim</name>
  <version>0.1.0</version>
  <description>The stand-ins for the robot (the simulator, the emulated CiA 402 drives, the composed nodes) and the height-map calibration.</description>
  <maintainer email="hop@example.org">hop developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hop_vmc</exec_depend>
  <exec_depend>hop_height</exec_depend>
  <exec_depend>hop_driver</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-canopen</exec_depend>
  <!-- sim.engine "mujoco" only (hop_sim/mujoco_plant.py): pip install mujoco (no rosdep key needed for the default) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
