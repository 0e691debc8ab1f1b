<?xml version="1.0"?>
<!-- The 2-DOF arm of seed 002 (MODELS.md B), as URDF. The paper gives only the lumped
     parameters theta1..theta5 (kg m^2 and N m); this is one physical arm that has exactly
     those, at g = 9.81 m/s^2: link 2 of mass 0.5 kg with its centre of mass lc2 from joint 2
     fixes lc2 and I2 by theta5 and theta3, and l1 by theta2; link 1's centre of mass at
     lc1 = 0.4 m then fixes m1 and I1 by theta4 and theta1. Values to 17 digits, so that the
     generic dynamics reproduce the closed form to rounding:
       m1 = 9.23808649267591 kg, lc1 = 0.4 m, I1 = 0.6689670474019159 kg m^2,
       l1 = 0.45152876712328777 m, m2 = 0.5 kg, lc2 = 0.3720693170234454 m,
       I2 = 0.03278221166485343 kg m^2.
     Angles are from the downward vertical (both links hang along -z at q = 0) and both axes
     are +y. Viscous friction theta6, theta7 is <dynamics damping>. URDF has one Coulomb
     level per joint, so joint 1 carries the paper's level for positive velocity
     (theta8+ = 7.170 N m; theta8- = 8.049 N m cannot be expressed); joint 2 theta9 = 1.724.
     Limits are config/robots/arm2/safety.toml's. -->
<robot name="arm2">
  <!-- <visual> elements: for viewers only (Foxglove's 3D panel, MCAP exports of spine logs);
       spine and the dynamics ignore them -->
  <link name="base">
    <visual><geometry><box size="0.1 0.1 0.05"/></geometry></visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.4"/>
      <mass value="9.23808649267591"/>
      <inertia ixx="0.6689670474019159" ixy="0" ixz="0" iyy="0.6689670474019159" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.22576438356164389" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.45152876712328777"/></geometry>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.3720693170234454"/>
      <mass value="0.5"/>
      <inertia ixx="0.03278221166485343" ixy="0" ixz="0" iyy="0.03278221166485343" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.5"/></geometry>
    </visual>
  </link>
  <joint name="q1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 1 0"/>
    <limit lower="-8" upper="8" effort="1500" velocity="30"/>
    <dynamics damping="2.288" friction="7.170"/>
  </joint>
  <joint name="q2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.45152876712328777"/>
    <axis xyz="0 1 0"/>
    <limit lower="-8" upper="8" effort="600" velocity="30"/>
    <dynamics damping="0.175" friction="1.724"/>
  </joint>
</robot>
