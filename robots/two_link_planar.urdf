<?xml version="1.0"?>
<!-- Description: Two-link planar arm of Palli, Melchiorri, De Luca, ICRA 2008 (Sec. V, Table I), vertical x-z plane -->
<!--
  Provenance: G. Palli, C. Melchiorri, A. De Luca, "On the Feedback Linearization of
  Robots with Variable Joint Stiffness", ICRA 2008, Section V and Table I ("Parameters
  of the 2-link planar manipulator"). The paper states that the two links are identical.

  Conventions: links along +x of their own frames, both revolute joint axes along +y
  (normal to the plane of motion x-z), so Pinocchio's default gravity (-9.81 m/s^2
  along world z) lies in the plane of motion: the arm moves in a vertical plane.
  q = 0 is the arm stretched horizontally along +x; a positive angle turns the link
  from +x towards -z (right-hand rule about +y).

  Inertia: Table I gives one "joint inertia" J_j = 1.15e-2 kg m^2, used here as the
  link's inertia about its centre of mass around the joint axis (iyy). The paper's
  model is planar and needs no other component; Pinocchio needs a full tensor, so we
  give plausible values for a slender link (not from the paper): izz = iyy (a link
  symmetric about its long axis), ixx = 5e-4 kg m^2 (about the long axis, small), no
  products of inertia. They do not enter the planar dynamics.

  Visual geometry is illustrative only (primitive shapes, no meshes, no mass).
-->
<robot name="two_link_planar">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="link_blue"><color rgba="0.20 0.45 0.80 1.0"/></material>
  <material name="link_orange"><color rgba="0.90 0.55 0.15 1.0"/></material>
  <material name="joint_dark"><color rgba="0.10 0.10 0.10 1.0"/></material>
  <material name="tip_red"><color rgba="0.85 0.10 0.10 1.0"/></material>

  <!-- Fixed base: the root link is welded to the world by Pinocchio (no root joint). -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.12"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <!-- Joint 1 at the world origin. -->
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <!-- Axis normal to the x-z plane of motion (vertical plane, gravity in the plane). -->
    <axis xyz="0 1 0"/>
    <!-- Limits are not given in the paper: unbounded angle (any limit of 1e6 or more is "no limit"
         to vsc, which reports +-inf); effort 0 / velocity 0 mean "unspecified". -->
    <limit lower="-1e9" upper="1e9" effort="0" velocity="0"/>
  </joint>

  <link name="link1">
    <inertial>
      <!-- Link centre of mass l_c = 0.085 m from the joint along the link (Table I). -->
      <origin xyz="0.085 0 0" rpy="0 0 0"/>
      <!-- Joint mass m_j = 0.541 kg (Table I). -->
      <mass value="0.541"/>
      <!-- iyy = J_j = 1.15e-2 kg m^2 (Table I); izz = iyy and ixx = 5e-4 are plausible
           slender-link values (not from the paper, see the header). -->
      <inertia ixx="5e-4" ixy="0" ixz="0" iyy="1.15e-2" iyz="0" izz="1.15e-2"/>
    </inertial>
    <visual>
      <!-- A cylinder of the link length l = 0.3 m (Table I) along +x. -->
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.3"/></geometry>
      <material name="link_blue"/>
    </visual>
    <visual>
      <!-- The joint 1 housing, a cylinder along the joint axis y. -->
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <!-- Joint 2 at the end of link 1: link length l = 0.3 m (Table I). -->
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1e9" upper="1e9" effort="0" velocity="0"/>
  </joint>

  <link name="link2">
    <inertial>
      <!-- Identical links (Sec. V): l_c = 0.085 m (Table I). -->
      <origin xyz="0.085 0 0" rpy="0 0 0"/>
      <!-- m_j = 0.541 kg (Table I). -->
      <mass value="0.541"/>
      <!-- iyy = J_j = 1.15e-2 kg m^2 (Table I); izz, ixx as for link 1. -->
      <inertia ixx="5e-4" ixy="0" ixz="0" iyy="1.15e-2" iyz="0" izz="1.15e-2"/>
    </inertial>
    <visual>
      <!-- l = 0.3 m (Table I). -->
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.3"/></geometry>
      <material name="link_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.025" length="0.045"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>

  <!-- The end effector: a massless frame at the tip of link 2, l = 0.3 m (Table I). -->
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="tip_red"/>
    </visual>
  </link>
</robot>
