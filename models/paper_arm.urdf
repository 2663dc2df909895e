<?xml version="1.0"?>
<!-- The paper's 2-DOF arm (Ahmed et al. 2023, Section 5, Table 1) with the textbook inertia model
     (M11 = m1 r1^2 + m2 (l1^2 + r2^2) + 2 m2 l1 r2 cos q2 + J1 + J2; the printed M11 is no rigid body's).
     The arm moves in the vertical x-z plane: q = 0 points along x, positive q lifts the arm (axis -y).
     J1, J2 are the links' inertias about their centres of mass, about every axis. Table 1's g is 9.8 m/s^2:
     set the model's gravity to (0, 0, -9.8) to reproduce the closed form (URDF's default is 9.81). -->
<robot name="paper_arm">
  <link name="base" />
  <joint name="joint1" type="continuous">
    <parent link="base" />
    <child link="link1" />
    <origin xyz="0 0 0" rpy="0 0 0" />
    <axis xyz="0 -1 0" />
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0" />
      <mass value="0.4" />
      <inertia ixx="5" ixy="0" ixz="0" iyy="5" iyz="0" izz="5" />
    </inertial>
  </link>
  <joint name="joint2" type="continuous">
    <parent link="link1" />
    <child link="link2" />
    <origin xyz="1 0 0" rpy="0 0 0" />
    <axis xyz="0 -1 0" />
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.85 0 0" rpy="0 0 0" />
      <mass value="1.2" />
      <inertia ixx="5" ixy="0" ixz="0" iyy="5" iyz="0" izz="5" />
    </inertial>
  </link>
</robot>
