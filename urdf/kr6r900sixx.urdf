<?xml version="1.0"?>
<!--
  KUKA KR6 R900 sixx (KR AGILUS), kinematics only: plain URDF, no xacro, no meshes.
  Joint origins, axes, position and velocity limits after ROS-Industrial kuka_kr6_support
  (kr6r900sixx_macro.xacro) and KUKA's KR AGILUS sixx specification. URDF has no acceleration
  limits: they are in params/kr6r900sixx_limits.yaml, keyed by joint name.

  Frames added for edge_servo:
    tcp                   glue nozzle tip, 0.250 m along tool0 z.
    camera_link           REP 103 body frame of the camera (x along the optical axis), on a bracket
                          clamped to the flange: 0.34 m behind it along the a6 axis and 0.10 m off
                          to its side, pitched so that, with the tool pointing down and the nozzle
                          5 mm above the table, the optical axis meets the table at the nozzle tip
                          from 0.603 m away (0.595 m above the table, 0.10 m to the side).
    camera_optical_frame  z forward, x right, y down (rpy -pi/2 0 -pi/2 from camera_link).
-->
<robot name="kr6r900sixx">
  <link name="base_link"/>
  <link name="base"/>
  <link name="link_1"/>
  <link name="link_2"/>
  <link name="link_3"/>
  <link name="link_4"/>
  <link name="link_5"/>
  <link name="link_6"/>
  <link name="flange"/>
  <link name="tool0"/>
  <link name="tcp"/>
  <link name="camera_link"/>
  <link name="camera_optical_frame"/>

  <joint name="base_link-base" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="base"/>
  </joint>

  <joint name="joint_a1" type="revolute">
    <origin xyz="0 0 0.400" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link_1"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.9671" upper="2.9671" effort="0" velocity="6.2832"/>
  </joint>
  <joint name="joint_a2" type="revolute">
    <origin xyz="0.025 0 0" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.3161" upper="0.7854" effort="0" velocity="5.2360"/>
  </joint>
  <joint name="joint_a3" type="revolute">
    <origin xyz="0.455 0 0" rpy="0 0 0"/>
    <parent link="link_2"/>
    <child link="link_3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.7227" effort="0" velocity="6.2832"/>
  </joint>
  <joint name="joint_a4" type="revolute">
    <origin xyz="0 0 0.035" rpy="0 0 0"/>
    <parent link="link_3"/>
    <child link="link_4"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-3.2289" upper="3.2289" effort="0" velocity="6.6497"/>
  </joint>
  <joint name="joint_a5" type="revolute">
    <origin xyz="0.420 0 0" rpy="0 0 0"/>
    <parent link="link_4"/>
    <child link="link_5"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="0" velocity="6.7719"/>
  </joint>
  <joint name="joint_a6" type="revolute">
    <origin xyz="0.080 0 0" rpy="0 0 0"/>
    <parent link="link_5"/>
    <child link="link_6"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-6.1087" upper="6.1087" effort="0" velocity="10.7338"/>
  </joint>

  <joint name="link_6-flange" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="link_6"/>
    <child link="flange"/>
  </joint>
  <joint name="flange-tool0" type="fixed">
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
    <parent link="flange"/>
    <child link="tool0"/>
  </joint>
  <joint name="tool0-tcp" type="fixed">
    <origin xyz="0 0 0.250" rpy="0 0 0"/>
    <parent link="tool0"/>
    <child link="tcp"/>
  </joint>

  <joint name="flange-camera_link" type="fixed">
    <origin xyz="-0.340 0 -0.100" rpy="0 -0.16651 0"/>
    <parent link="flange"/>
    <child link="camera_link"/>
  </joint>
  <joint name="camera_link-camera_optical_frame" type="fixed">
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
    <parent link="camera_link"/>
    <child link="camera_optical_frame"/>
  </joint>
</robot>
