<?xml version="1.0"?>
<!-- ABB IRB 4600-40/2.55: written by make_urdf.py from assets/irb4600/README.md.
     Joint origins, axes, limits and speeds: ABB product specification (via ROS-Industrial
     abb_irb4600_support). MASSES, CENTRES OF MASS AND INERTIAS ARE ESTIMATES (no public
     per-link data exists): boxes of the stated size and mass. EFFORT LIMITS ARE ESTIMATES
     too: peak torques that hold the estimated arm with 40 kg at full reach. -->
<robot name="abb_irb4600_40_255">
  <link name="base_link">
    <inertial>
      <origin xyz="-0.0500 0.0000 0.2000" rpy="0 0 0"/>
      <mass value="110.0"/>
      <inertia ixx="4.7667" ixy="0" ixz="0" iyy="4.7667" iyz="0" izz="6.6000"/>
    </inertial>
    <visual>
      <origin xyz="-0.0500 0.0000 0.2000" rpy="0 0 0"/>
      <geometry><box size="0.600 0.600 0.400"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0500 0.0000 0.2000" rpy="0 0 0"/>
      <geometry><box size="0.600 0.600 0.400"/></geometry>
    </collision>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0.0600 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="135.0"/>
      <inertia ixx="5.6250" ixy="0" ixz="0" iyy="5.6250" iyz="0" izz="5.6250"/>
    </inertial>
    <visual>
      <origin xyz="0.0600 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.500 0.500 0.500"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0600 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.500 0.500 0.500"/></geometry>
    </collision>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0.0000 0.0000 0.4489" rpy="0 0 0"/>
      <mass value="65.0"/>
      <inertia ixx="9.4224" ixy="0" ixz="0" iyy="9.3006" iyz="0" izz="0.5552"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0000 0.4489" rpy="0 0 0"/>
      <geometry><box size="0.200 0.250 1.295"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0000 0.4489" rpy="0 0 0"/>
      <geometry><box size="0.200 0.250 1.295"/></geometry>
    </collision>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="0.1000 0.0000 0.1000" rpy="0 0 0"/>
      <mass value="75.0"/>
      <inertia ixx="1.3281" ixy="0" ixz="0" iyy="2.3281" iyz="0" izz="2.1250"/>
    </inertial>
    <visual>
      <origin xyz="0.1000 0.0000 0.1000" rpy="0 0 0"/>
      <geometry><box size="0.500 0.300 0.350"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.1000 0.0000 0.1000" rpy="0 0 0"/>
      <geometry><box size="0.500 0.300 0.350"/></geometry>
    </collision>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0.5461 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="35.0"/>
      <inertia ixx="0.2333" ixy="0" ixz="0" iyy="4.1093" iyz="0" izz="4.1093"/>
    </inertial>
    <visual>
      <origin xyz="0.5461 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="1.170 0.200 0.200"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.5461 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="1.170 0.200 0.200"/></geometry>
    </collision>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0.0500 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="12.0"/>
      <inertia ixx="0.0288" ixy="0" ixz="0" iyy="0.0369" iyz="0" izz="0.0369"/>
    </inertial>
    <visual>
      <origin xyz="0.0500 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.150 0.120 0.120"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0500 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.150 0.120 0.120"/></geometry>
    </collision>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="0.0200 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0050" ixy="0" ixz="0" iyy="0.0029" iyz="0" izz="0.0029"/>
    </inertial>
    <visual>
      <origin xyz="0.0200 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.040 0.100 0.100"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0200 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.040 0.100 0.100"/></geometry>
    </collision>
  </link>
  <link name="flange"/>
  <link name="tool0"/>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.495" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141593" upper="3.141593" effort="2500" velocity="3.054326"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.175 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.570796" upper="2.617994" effort="4000" velocity="3.054326"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 1.095" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141593" upper="1.308997" effort="2000" velocity="3.054326"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.175" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.981317" upper="6.981317" effort="600" velocity="4.363323"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="1.270 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.181662" upper="2.094395" effort="600" velocity="4.363323"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.135 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.981317" upper="6.981317" effort="300" velocity="6.283185"/>
  </joint>
  <joint name="joint_6-flange" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="link_6-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 1.570796327 0"/>
  </joint>
</robot>
