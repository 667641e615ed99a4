<?xml version="1.0"?>
<robot name="widowx_mk2">
  <link name="arm_base_link">
    <inertial><origin xyz="0 0 0.0445" rpy="0 0 0"/><mass value="0.55"/><inertia ixx="0.00201763" ixy="0" ixz="0" iyy="0.00201763" iyz="0" izz="0.00330917"/></inertial>
    <visual><origin xyz="0 0 0.0445" rpy="0 0 0"/><geometry><box size="0.19 0.19 0.089"/></geometry></visual>
    <collision><origin xyz="0 0 0.0445" rpy="0 0 0"/><geometry><box size="0.19 0.19 0.089"/></geometry></collision>
  </link>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0 -0.01" rpy="0 0 0"/><mass value="0.176"/><inertia ixx="7.62667e-05" ixy="0" ixz="0" iyy="6.01333e-05" iyz="0" izz="8.94667e-05"/></inertial>
    <visual><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><box size="0.05 0.06 0.04"/></geometry></visual>
    <collision><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><box size="0.05 0.06 0.04"/></geometry></collision>
  </link>
  <link name="biceps_link">
    <inertial><origin xyz="0.024 0 0.071" rpy="0 0 0"/><mass value="0.186"/><inertia ixx="0.00047275" ixy="0" ixz="0" iyy="0.00048219" iyz="0" izz="5.90395e-05"/></inertial>
    <visual><origin xyz="0.024 0 0.071" rpy="0 0 0"/><geometry><box size="0.047 0.04 0.17"/></geometry></visual>
    <collision><origin xyz="0.024 0 0.071" rpy="0 0 0"/><geometry><box size="0.047 0.04 0.17"/></geometry></collision>
  </link>
  <link name="forearm_link">
    <inertial><origin xyz="0 0 0.071" rpy="0 0 0"/><mass value="0.112"/><inertia ixx="0.000248127" ixy="0" ixz="0" iyy="0.000249807" iyz="0" izz="3.78187e-05"/></inertial>
    <visual><origin xyz="0 0 0.071" rpy="0 0 0"/><geometry><box size="0.046 0.044 0.157"/></geometry></visual>
    <collision><origin xyz="0 0 0.071" rpy="0 0 0"/><geometry><box size="0.046 0.044 0.157"/></geometry></collision>
  </link>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 0 0.036" rpy="0 0 0"/><mass value="0.075"/><inertia ixx="3.8125e-05" ixy="0" ixz="0" iyy="3.01562e-05" iyz="0" izz="2.32813e-05"/></inertial>
    <visual><origin xyz="0 0 0.036" rpy="0 0 0"/><geometry><box size="0.035 0.05 0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0.036" rpy="0 0 0"/><geometry><box size="0.035 0.05 0.06"/></geometry></collision>
  </link>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0 0.021" rpy="0 0 0"/><mass value="0.075"/><inertia ixx="2.32813e-05" ixy="0" ixz="0" iyy="1.76562e-05" iyz="0" izz="2.5625e-05"/></inertial>
    <visual><origin xyz="0 0 0.021" rpy="0 0 0"/><geometry><box size="0.04 0.05 0.035"/></geometry></visual>
    <collision><origin xyz="0 0 0.021" rpy="0 0 0"/><geometry><box size="0.04 0.05 0.035"/></geometry></collision>
  </link>
  <link name="gripper_rail_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.02"/><inertia ixx="1.08333e-05" ixy="0" ixz="0" iyy="8.33333e-07" iyz="0" izz="1.13333e-05"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.02 0.08 0.01"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.02 0.08 0.01"/></geometry></collision>
  </link>
  <link name="gripper_1_link">
    <inertial><origin xyz="0 -0.005 0.015" rpy="0 0 0"/><mass value="0.01"/><inertia ixx="7.70833e-07" ixy="0" ixz="0" iyy="8.33333e-07" iyz="0" izz="1.04167e-07"/></inertial>
    <visual><origin xyz="0 -0.005 0.015" rpy="0 0 0"/><geometry><box size="0.01 0.005 0.03"/></geometry></visual>
    <collision><origin xyz="0 -0.005 0.015" rpy="0 0 0"/><geometry><box size="0.01 0.005 0.03"/></geometry></collision>
  </link>
  <link name="gripper_2_link">
    <inertial><origin xyz="0 0.005 0.015" rpy="0 0 0"/><mass value="0.01"/><inertia ixx="7.70833e-07" ixy="0" ixz="0" iyy="8.33333e-07" iyz="0" izz="1.04167e-07"/></inertial>
    <visual><origin xyz="0 0.005 0.015" rpy="0 0 0"/><geometry><box size="0.01 0.005 0.03"/></geometry></visual>
    <collision><origin xyz="0 0.005 0.015" rpy="0 0 0"/><geometry><box size="0.01 0.005 0.03"/></geometry></collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="arm_base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.125" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.617" upper="2.617" effort="1.249" velocity="6"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="shoulder_link"/><child link="biceps_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.571" upper="1.571" effort="2.997" velocity="6"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="biceps_link"/><child link="forearm_link"/>
    <origin xyz="0.04825 0 0.14203" rpy="0 1.570796327 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.571" upper="1.571" effort="2.997" velocity="6"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="0 0 0.14203" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.745" upper="1.745" effort="1.249" velocity="6"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0 0.0715" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.617" upper="2.617" effort="0.7493" velocity="6"/>
  </joint>
  <joint name="joint_6" type="fixed">
    <parent link="wrist_2_link"/><child link="gripper_rail_link"/>
    <origin xyz="0 0 0.043" rpy="0 0 0"/>
  </joint>
  <joint name="gripper_prismatic_joint_1" type="prismatic">
    <parent link="gripper_rail_link"/><child link="gripper_1_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.027" effort="0.7493" velocity="6"/>
  </joint>
  <joint name="gripper_prismatic_joint_2" type="prismatic">
    <parent link="gripper_rail_link"/><child link="gripper_2_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.027" effort="0.7493" velocity="6"/>
    <mimic joint="gripper_prismatic_joint_1" multiplier="1" offset="0"/>
  </joint>
</robot>
