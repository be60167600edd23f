<?xml version="1.0"?>
<robot name="scara">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.3"/></geometry>
      <material name="base"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.091 0 0" rpy="0 0 0"/>
      <mass value="23.902"/>
      <inertia ixx="1.266" iyy="1.266" izz="1.266" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.225 0 0" rpy="0 0 0"/>
      <geometry><box size="0.45 0.06 0.04"/></geometry>
      <material name="link1"><color rgba="0.16 0.38 0.67 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
      <material name="link1"><color rgba="0.16 0.38 0.67 1"/></material>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.048 0 0" rpy="0 0 0"/>
      <mass value="3.88"/>
      <inertia ixx="0.093" iyy="0.093" izz="0.093" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.225 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.45 0.06 0.04"/></geometry>
      <material name="link2"><color rgba="0.85 0.45 0.12 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
      <material name="link2"><color rgba="0.85 0.45 0.12 1"/></material>
    </visual>
  </link>
  <link name="tool">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.015" length="0.12"/></geometry>
      <material name="tool"><color rgba="0.2 0.2 0.2 1"/></material>
    </visual>
  </link>
  <joint name="joint1" type="continuous">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="400" velocity="8"/>
    <dynamics damping="2.288" friction="7.17"/>
  </joint>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="200" velocity="8"/>
    <dynamics damping="0.175" friction="1.734"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
  </joint>
</robot>
