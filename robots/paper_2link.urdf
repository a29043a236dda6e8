<?xml version="1.0" encoding="utf-8"?>
<!--
  paper_2link: the two-link direct-drive arm of the paper's Appendix B (the "Pelican" arm of
  Kelly, Santibanez and Loria, "Control of Robot Manipulators in Joint Space", Springer 2005).
  Every number is explained in robots/README.md.

  Frames: the plane of motion is the world x-z plane; the paper's y1 is world x (horizontal),
  y2 is world z (vertical, up). Gravity (0, 0, -9.81) acts along -y2. At q = 0 both links hang
  straight down (-z). Both joint axes are (0, -1, 0), so a positive joint angle swings the arm
  towards +x:  h(q) = [l1 sin q1 + l2 sin(q1+q2),  -l1 cos q1 - l2 cos(q1+q2)].

  Inertias: iyy (about the joint axis, normal to the plane) is the paper's I1 / I2 about the
  centre of mass. ixx (the other axis normal to the link) equals iyy and izz (about the link's
  long axis) is 1 % of it: a slender link, physically consistent (triangle inequality). Neither
  ixx nor izz enters the planar dynamics.
-->
<robot name="paper_2link">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="motor_black"><color rgba="0.08 0.08 0.10 1.0"/></material>
  <material name="link1_blue"><color rgba="0.12 0.40 0.75 1.0"/></material>
  <material name="link2_orange"><color rgba="0.93 0.55 0.14 1.0"/></material>
  <material name="tip_red"><color rgba="0.85 0.10 0.10 1.0"/></material>

  <!-- Fixed base: the shoulder axis passes through the world origin. -->
  <link name="base_link">
    <visual>
      <!-- pedestal behind the plane of motion (+y side), so the links swing in front of it -->
      <origin xyz="0 0.07 0.10" rpy="0 0 0"/>
      <geometry><box size="0.08 0.04 0.28"/></geometry>
      <material name="base_grey"/>
    </visual>
    <visual>
      <!-- shoulder motor housing, axis along y -->
      <origin xyz="0 0.03 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.05"/></geometry>
      <material name="motor_black"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150.0" velocity="6.283185307179586"/>
    <dynamics damping="0.2741" friction="0.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.0983" rpy="0 0 0"/>
      <mass value="6.5225"/>
      <inertia ixx="0.1213" ixy="0" ixz="0" iyy="0.1213" iyz="0" izz="0.001213"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.13" rpy="0 0 0"/>
      <geometry><box size="0.04 0.02 0.26"/></geometry>
      <material name="link1_blue"/>
    </visual>
    <visual>
      <!-- elbow motor housing at the end of link 1, axis along y -->
      <origin xyz="0 0.02 -0.26" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.03" length="0.04"/></geometry>
      <material name="motor_black"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.26" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="15.0" velocity="6.283185307179586"/>
    <dynamics damping="0.1713" friction="0.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.0229" rpy="0 0 0"/>
      <mass value="2.0458"/>
      <inertia ixx="0.0116" ixy="0" ixz="0" iyy="0.0116" iyz="0" izz="0.000116"/>
    </inertial>
    <visual>
      <!-- in front of link 1 (-y side) so the two links never overlap on screen -->
      <origin xyz="0 -0.02 -0.13" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.26"/></geometry>
      <material name="link2_orange"/>
    </visual>
  </link>

  <!-- End-effector frame: the tip of link 2, where the paper's y = h(q) is measured. -->
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.26" rpy="0 0 0"/>
  </joint>

  <link name="tip">
    <visual>
      <origin xyz="0 -0.02 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
      <material name="tip_red"/>
    </visual>
  </link>
</robot>
