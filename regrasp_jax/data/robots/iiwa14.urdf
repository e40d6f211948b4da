<?xml version="1.0" encoding="utf-8"?>
<!-- KUKA LBR iiwa 14 R820, written from KUKA's published kinematic parameters (KUKA, "LBR iiwa 7 R800,
     LBR iiwa 14 R820 Specification": the dimension drawing's 0.36 m base to shoulder, 0.42 m shoulder to
     elbow, 0.40 m elbow to wrist, 0.126 m wrist to flange; the axis data's ranges of motion in degrees and
     speeds in degrees per second; the maximum torques in N m), the axes' directions at the zero pose (the
     arm straight up) those of the DH table d = (0.36, 0, 0.42, 0, 0.40, 0, 0.126), alpha = (-pi/2, pi/2,
     pi/2, -pi/2, -pi/2, pi/2, 0), a = 0, written here in the modified (Craig) form, each joint's origin
     Rx(alpha) Tz(d) as xyz = (0, -sin(alpha) d, cos(alpha) d), rpy = (alpha, 0, 0). Axes 1, 2, 3 meet at
     the shoulder, 5, 6, 7 at the wrist (the SRS family, kinematics.srs). Limits and speeds in rad and
     rad/s (the degrees times pi/180). iiwa_link_ee: the media flange; tool0: where the gripper files
     mount, the flange itself. Collision geometry: conservative cylinders (read as capsules) sized by us
     from the link offsets and the arm's outline, not vendor CAD. Every number: robots/README.md. -->
<robot name="iiwa14">
  <link name="iiwa_link_0">
    <!-- base, up to the joint 1 housing -->
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.16"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_1">
    <!-- joint 1 column, from the base to the shoulder (z = 0) -->
    <collision>
      <origin xyz="0 0 -0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.18"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_2">
    <!-- joint 2 housing along its axis (z) -->
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.14"/></geometry>
    </collision>
    <!-- upper arm, lower half, along -y towards the elbow -->
    <collision>
      <origin xyz="0 -0.1 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_3">
    <!-- upper arm, upper half, along axis 3 (z) below the elbow -->
    <collision>
      <origin xyz="0 0 -0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
    </collision>
    <!-- joint 4 housing along axis 4 (y) -->
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_4">
    <!-- forearm, lower half, along +y towards the wrist -->
    <collision>
      <origin xyz="0 0.1 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_5">
    <!-- forearm, upper half, along axis 5 (z) below the wrist point -->
    <collision>
      <origin xyz="0 0 -0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.16"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_6">
    <!-- joint 6 housing along its axis (z) -->
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_7">
    <!-- joint 7 housing, along axis 7 (z) up to the flange (z = 0.126) -->
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.06"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_ee"/>
  <link name="tool0"/>

  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/><child link="iiwa_link_1"/>
    <origin xyz="0 0 0.36" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="320.0" velocity="1.4835298641951802"/>
  </joint>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/><child link="iiwa_link_2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="320.0" velocity="1.4835298641951802"/>
  </joint>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/><child link="iiwa_link_3"/>
    <origin xyz="0 -0.42 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="176.0" velocity="1.7453292519943295"/>
  </joint>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/><child link="iiwa_link_4"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="176.0" velocity="1.3089969389957472"/>
  </joint>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/><child link="iiwa_link_5"/>
    <origin xyz="0 0.4 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="110.0" velocity="2.2689280275926285"/>
  </joint>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/><child link="iiwa_link_6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="40.0" velocity="2.356194490192345"/>
  </joint>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/><child link="iiwa_link_7"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261909900767" upper="3.0543261909900767" effort="40.0" velocity="2.356194490192345"/>
  </joint>
  <joint name="iiwa_joint_ee" type="fixed">
    <parent link="iiwa_link_7"/><child link="iiwa_link_ee"/>
    <origin xyz="0 0 0.126" rpy="0 0 0"/>
  </joint>
  <joint name="iiwa_link_ee-tool0" type="fixed">
    <parent link="iiwa_link_ee"/><child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
