<?xml version="1.0"?>
<!-- The 3-DOF planar arm of seed 000 (MODELS.md A), as URDF: link lengths h = 0.43, 0.43,
     0.20 m; centres of mass c = h - l = 0.13, 0.13, 0.10 m from each joint; masses 22, 14,
     8 kg; inertias about the centre of mass J = 1.2, 0.7, 0.2 kg m^2 about the joint axis.
     The paper's plane is x-y with gravity along -y; here it is the x-z plane with gravity
     along -z (URDF's convention), so every axis is -y: q > 0 turns +x towards +z, as the
     paper's q turns +x towards +y. The paper takes g = 9.8 m/s^2 (the tests set it).
     ixx and izz only matter out of the plane: a slender link, ixx small, izz = iyy.
     Limits are config/robots/arm3/safety.toml's. -->
<robot name="arm3">
  <!-- <visual> elements: for viewers only (Foxglove's 3D panel, MCAP exports of spine logs);
       spine and the dynamics ignore them -->
  <link name="base">
    <visual><geometry><box size="0.1 0.1 0.05"/></geometry></visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.13 0 0" rpy="0 0 0"/>
      <mass value="22"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.2" iyz="0" izz="1.2"/>
    </inertial>
    <visual>
      <origin xyz="0.215 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.43"/></geometry>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.13 0 0"/>
      <mass value="14"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.7" iyz="0" izz="0.7"/>
    </inertial>
    <visual>
      <origin xyz="0.215 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.43"/></geometry>
    </visual>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.10 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry>
    </visual>
  </link>
  <link name="hand"/>
  <joint name="q1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.3" upper="6.3" effort="600" velocity="10"/>
  </joint>
  <joint name="q2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.43 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.3" upper="6.3" effort="400" velocity="10"/>
  </joint>
  <joint name="q3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.43 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.3" upper="6.3" effort="150" velocity="15"/>
  </joint>
  <joint name="hand_fixed" type="fixed">
    <parent link="link3"/>
    <child link="hand"/>
    <origin xyz="0.20 0 0"/>
  </joint>
</robot>
