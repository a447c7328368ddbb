<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 14 R820 (KUKA id AR7607) for the hvroc_ros simulated haptic interface.

  Written by hand from the lbr_fri_ros2_stack values (lbr-stack/lbr_fri_ros2_stack,
  lbr_description/urdf/iiwa14/iiwa14_description.xacro, inertials included, and
  joint_limits.yaml):
  - frames: every joint origin has rpy = 0 0 0, axes in the parent frame; lbr names
    (lbr_A1..lbr_A7, lbr_link_0..lbr_link_7, lbr_link_ee = link_7 + 0.035 m, the media flange);
  - position and velocity limits: the lbr joint_limits.yaml degrees converted with
    PI = 3.1415926535897931 (the xacro's value), printed with 17 significant digits;
  - effort limits: the KUKA datasheet maximum torques 320/320/176/176/110/40/40 Nm (the drake
    iiwa_description README table, also used by ICube-Robotics/iiwa_ros2), not the lbr
    placeholder of 200 Nm on every joint;
  - dynamics: lbr's simulation values damping 10.0, friction 0.1 (not identified ones);
  - inertias: CAD-derived, scaled by lbr so that the masses add up to 29.9 kg; COM and inertia
    in the link frame (inertial rpy = 0).
  No meshes: there are no visual or collision elements. At q = 0 the flange is at
  z = 0.36 + 0.42 + 0.40 + 0.126 = 1.306 m above the lbr_link_0 origin.
  test/robot/test_urdf.py checks this file against the datasheet.
-->
<robot name="iiwa14">
  <link name="lbr_link_0">
    <inertial>
      <origin xyz="-0.012822 0 0.071507" rpy="0 0 0"/>
      <mass value="7.050378"/>
      <inertia ixx="0.031226" ixy="0" ixz="0.000871" iyy="0.039697" iyz="0" izz="0.043102"/>
    </inertial>
  </link>

  <joint name="lbr_A1" type="revolute">
    <parent link="lbr_link_0"/>
    <child link="lbr_link_1"/>
    <origin xyz="0 0 0.1475" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-170 deg, 85 deg/s -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.4835298641951802"
           effort="320"/>
    <dynamics damping="10.0" friction="0.1"/>
  </joint>

  <link name="lbr_link_1">
    <inertial>
      <origin xyz="0 -0.033795 0.132404" rpy="0 0 0"/>
      <mass value="5.289529"/>
      <inertia ixx="0.042462" ixy="0" ixz="0" iyy="0.042838" iyz="0.006341" izz="0.01587"/>
    </inertial>
  </link>

  <joint name="lbr_A2" type="revolute">
    <parent link="lbr_link_1"/>
    <child link="lbr_link_2"/>
    <origin xyz="0 -0.01 0.2125" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- +-120 deg, 85 deg/s -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.4835298641951802"
           effort="320"/>
    <dynamics damping="10.0" friction="0.1"/>
  </joint>

  <link name="lbr_link_2">
    <inertial>
      <origin xyz="0.000136 0.047548 0.076322" rpy="0 0 0"/>
      <mass value="5.688888"/>
      <inertia ixx="0.055182" ixy="-3.3e-05" ixz="5.6e-05" iyy="0.053983" iyz="0.010034"
               izz="0.016523"/>
    </inertial>
  </link>

  <joint name="lbr_A3" type="revolute">
    <parent link="lbr_link_2"/>
    <child link="lbr_link_3"/>
    <origin xyz="0 0.01 0.228" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-170 deg, 100 deg/s -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.7453292519943295"
           effort="176"/>
    <dynamics damping="10.0" friction="0.1"/>
  </joint>

  <link name="lbr_link_3">
    <inertial>
      <origin xyz="0 0.034913 0.123108" rpy="0 0 0"/>
      <mass value="3.461245"/>
      <inertia ixx="0.02172" ixy="0" ixz="0" iyy="0.02073" iyz="-0.003845" izz="0.007701"/>
    </inertial>
  </link>

  <joint name="lbr_A4" type="revolute">
    <parent link="lbr_link_3"/>
    <child link="lbr_link_4"/>
    <origin xyz="0 0.0105 0.192" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- +-120 deg, 75 deg/s -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.3089969389957472"
           effort="176"/>
    <dynamics damping="10.0" friction="0.1"/>
  </joint>

  <link name="lbr_link_4">
    <inertial>
      <origin xyz="0 -0.039793 0.086944" rpy="0 0 0"/>
      <mass value="4.122995"/>
      <inertia ixx="0.03241" ixy="0" ixz="0" iyy="0.030758" iyz="-0.006022" izz="0.009883"/>
    </inertial>
  </link>

  <joint name="lbr_A5" type="revolute">
    <parent link="lbr_link_4"/>
    <child link="lbr_link_5"/>
    <origin xyz="0 -0.0105 0.2075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-170 deg, 130 deg/s -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.2689280275926285"
           effort="110"/>
    <dynamics damping="10.0" friction="0.1"/>
  </joint>

  <link name="lbr_link_5">
    <inertial>
      <origin xyz="0 -0.029824 0.076267" rpy="0 0 0"/>
      <mass value="1.563756"/>
      <inertia ixx="0.008677" ixy="0" ixz="0" iyy="0.007297" iyz="0.002869" izz="0.003935"/>
    </inertial>
  </link>

  <joint name="lbr_A6" type="revolute">
    <parent link="lbr_link_5"/>
    <child link="lbr_link_6"/>
    <origin xyz="0 -0.0707 0.1925" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- +-120 deg, 135 deg/s -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="2.356194490192345"
           effort="40"/>
    <dynamics damping="10.0" friction="0.1"/>
  </joint>

  <link name="lbr_link_6">
    <inertial>
      <origin xyz="0 0.07102 0.00495" rpy="0 0 0"/>
      <mass value="2.457878"/>
      <inertia ixx="0.007227" ixy="0" ixz="0" iyy="0.006958" iyz="0.000318" izz="0.004734"/>
    </inertial>
  </link>

  <joint name="lbr_A7" type="revolute">
    <parent link="lbr_link_6"/>
    <child link="lbr_link_7"/>
    <origin xyz="0 0.0707 0.091" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-175 deg, 135 deg/s -->
    <limit lower="-3.0543261909900763" upper="3.0543261909900763" velocity="2.356194490192345"
           effort="40"/>
    <dynamics damping="10.0" friction="0.1"/>
  </joint>

  <link name="lbr_link_7">
    <inertial>
      <origin xyz="3.0e-06 -2.0e-06 0.013782" rpy="0 0 0"/>
      <mass value="0.265331"/>
      <inertia ixx="0.000175" ixy="0" ixz="0" iyy="0.000175" iyz="0" izz="0.000306"/>
    </inertial>
  </link>

  <!-- Media flange: 0.126 m from the A6 axis along the last z. A tool or handle adds its own
       fixed joint after lbr_link_ee. -->
  <joint name="lbr_joint_ee" type="fixed">
    <parent link="lbr_link_7"/>
    <child link="lbr_link_ee"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/>
  </joint>

  <link name="lbr_link_ee"/>
</robot>
