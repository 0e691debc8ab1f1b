<?xml version="1.0"?>
<!-- Universal Robots UR5e, written for spine from the manufacturer's published parameters:
     "DH Parameters for calculations of kinematics and dynamics", Universal Robots support
     article (universal-robots.com/articles/ur/application-installation/
     dh-parameters-for-calculations-of-kinematics-and-dynamics/): standard DH
       a     = 0, -0.425, -0.3922, 0, 0, 0 m
       d     = 0.1625, 0, 0, 0.1333, 0.0997, 0.0996 m
       alpha = pi/2, 0, 0, pi/2, -pi/2, 0 rad
     link masses 3.761, 8.058, 2.846, 1.37, 1.3, 0.365 kg and centres of mass (in each DH
     link frame) (0, -0.02561, 0.00193), (0.2125, 0, 0.11336), (0.15, 0, 0.0265),
     (0, -0.0018, 0.01634), (0, 0.0018, 0.01634), (0, 0, -0.001159) m; joint torque limits
     150, 150, 150, 28, 28, 28 N m and speed limits 180 deg/s (shoulder, elbow) and 360 deg/s
     (wrists) from the UR5e technical specifications; position limits +-2 pi.
     The article gives no inertia tensors. Here each link is a solid cylinder of its mass and
     radius 0.06 m about its centre of mass: the upper arm and forearm along their length
     (|a| = 0.425, 0.3922 m, the DH x axis), the other links along the DH z axis with length
     0.12 m.
     DH to URDF: link i's URDF frame is DH frame i-1 turned by the joint (Rz(q_i)); the fixed
     part Tz(d_i) Tx(a_i) Rx(alpha_i) is joint i+1's <origin xyz="a_i 0 d_i" rpy="alpha_i 0 0">,
     and link i's inertial origin is the same transform applied to the published centre
     of mass (rpy turns the DH-frame inertia). Joint i is about z: q = 0 is the DH zero.
     No friction: the simulated plant takes <dynamics> from here when a file gives it. -->
<robot name="ur5e">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.0 -0.00193 0.13689" rpy="1.5707963267948966 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="0.0078981" ixy="0" ixz="0" iyy="0.0078981" iyz="0" izz="0.0067698"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="-0.2125 0.0 0.11336" rpy="0.0 0 0"/>
      <mass value="8.058"/>
      <inertia ixx="0.0145044" ixy="0" ixz="0" iyy="0.1285418875" iyz="0" izz="0.1285418875"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="-0.2422 0.0 0.0265" rpy="0.0 0 0"/>
      <mass value="2.846"/>
      <inertia ixx="0.0051228" ixy="0" ixz="0" iyy="0.039042575887" iyz="0" izz="0.039042575887"/>
    </inertial>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0.0 -0.01634 0.1315" rpy="1.5707963267948966 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="0.002877" ixy="0" ixz="0" iyy="0.002877" iyz="0" izz="0.002466"/>
    </inertial>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0.0 0.01634 0.0979" rpy="-1.5707963267948966 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.00273" ixy="0" ixz="0" iyy="0.00273" iyz="0" izz="0.00234"/>
    </inertial>
  </link>
  <link name="link6">
    <inertial>
      <origin xyz="0.0 0.0 0.098441" rpy="0.0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="0.0007665" ixy="0" ixz="0" iyy="0.0007665" iyz="0" izz="0.000657"/>
    </inertial>
  </link>
  <link name="tool0"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.14"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.14"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="-0.425 0 0.0" rpy="0.0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.14"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="-0.3922 0 0.0" rpy="0.0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="6.28"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="6.28"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="6.28"/>
  </joint>
  <joint name="tool0_fixed" type="fixed">
    <parent link="link6"/>
    <child link="tool0"/>
    <origin xyz="0.0 0 0.0996" rpy="0.0 0 0"/>
  </joint>
</robot>
