<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>edge_servo</name>
  <version>0.1.0</version>
  <description>
    Camera-guided edge following for industrial robots with impedance-based path smoothing
    (Lange, Frommberger, Hirzinger): the nodes sim_joint_state, sim_camera, edge_extractor,
    impedance_trajectory and joint_feedforward (Rust, on ros2-client), the edge_servo tool, and
    the message edge_servo/msg/EdgeObservation.
  </description>
  <maintainer email="dev@edge-servo.invalid">edge_servo dev</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <!-- The nodes are Rust: CMakeLists.txt runs `cargo build` (rustup / cargo must be on PATH). -->
  <buildtool_depend>cargo</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <!-- Types the nodes publish and subscribe to (the Rust nodes carry their own definitions;
       these are what the rest of the graph needs to talk to them). -->
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- launch/edge_servo.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
