<?xml version="1.0"?>
<!-- Unimation PUMA 560, from the classic standard-DH parameters (Craig; Corke & Armstrong-Helouvry 1994,
     as in Corke's Robotics Toolbox "Puma560": d1 = 26.45 in, a2 = 0.4318, a3 = 0.0203, d3 = 0.15005,
     d4 = 0.4318) and Corke's joint limits. Written with every link frame parallel to the base frame at
     q = 0 (Corke's "qz": upper arm horizontal along +x, forearm vertical), so each joint axis is a unit
     vector and no origin needs an rpy. Flange: d6 = 0.0563 m beyond the wrist centre. Collision
     geometry: conservative cylinders (read as capsules) sized from the arm's outline; see robots/README.md. -->
<robot name="puma560">
  <link name="base_link">
    <!-- pedestal: floor to just under the shoulder housing -->
    <collision>
      <origin xyz="0 0 0.26" rpy="0 0 0"/>
      <geometry><cylinder radius="0.10" length="0.52"/></geometry>
    </collision>
  </link>
  <link name="link_1">
    <!-- trunk / shoulder housing, turns with joint 1 -->
    <collision>
      <origin xyz="0 0 0.60" rpy="0 0 0"/>
      <geometry><cylinder radius="0.10" length="0.16"/></geometry>
    </collision>
  </link>
  <link name="link_2">
    <!-- upper arm, shoulder to elbow, beside the trunk -->
    <collision>
      <origin xyz="0.2159 -0.06 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.08" length="0.4318"/></geometry>
    </collision>
  </link>
  <link name="link_3">
    <!-- forearm, elbow to just below the wrist centre -->
    <collision>
      <origin xyz="0.0203 -0.15005 0.17" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.38"/></geometry>
    </collision>
  </link>
  <link name="link_4"/>
  <link name="link_5">
    <!-- wrist ball around the wrist centre -->
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <link name="link_6">
    <!-- flange plate -->
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.0526"/></geometry>
    </collision>
  </link>
  <link name="tool0"/>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="2.792526803190927" effort="97.6" velocity="1.4"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0 0 0.67183" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7853981633974483" upper="3.9269908169872414" effort="186.4" velocity="1.4"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.9269908169872414" upper="0.7853981633974483" effort="89.4" velocity="1.4"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0.0203 -0.15005 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9198621771937625" upper="2.9670597283903604" effort="24.2" velocity="2.0"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0 0 0.4318" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" effort="20.1" velocity="2.0"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.642575810304916" upper="4.642575810304916" effort="21.3" velocity="2.0"/>
  </joint>
  <joint name="joint_6-tool0" type="fixed">
    <parent link="link_6"/><child link="tool0"/>
    <origin xyz="0 0 0.0563" rpy="0 0 0"/>
  </joint>
</robot>
