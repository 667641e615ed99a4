<mujoco model="widowx_mk2">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default>
    <geom contype="0" conaffinity="0" density="0"/>
  </default>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0.6 0.6 0.01" rgba="0.9 0.9 0.9 1"/>
    <body name="goal" mocap="true" pos="0.14 0 0.26">
      <geom name="goal_marker" type="sphere" size="0.008" rgba="0 1 0 0.8"/>
    </body>
    <body name="arm_base_link" pos="0 0 0">
      <inertial pos="0 0 0.0445" mass="0.55" diaginertia="0.002017629167 0.002017629167 0.003309166667"/>
      <geom name="arm_base_link_geom" type="box" size="0.095 0.095 0.0445" pos="0 0 0.0445" rgba="0.2 0.2 0.2 1"/>
      <body name="shoulder_link" pos="0 0 0.125" euler="0 0 0">
        <joint name="joint_1" type="hinge" axis="0 0 1" range="-2.617 2.617" armature="0.003"/>
        <inertial pos="0 0 -0.01" mass="0.176" diaginertia="7.626666667e-05 6.013333333e-05 8.946666667e-05"/>
        <geom name="shoulder_link_geom" type="box" size="0.025 0.03 0.02" pos="0 0 -0.01" rgba="0.15 0.15 0.15 1"/>
        <body name="biceps_link" pos="0 0 0" euler="0 0 0">
          <joint name="joint_2" type="hinge" axis="0 1 0" range="-1.571 1.571" armature="0.006"/>
          <inertial pos="0.024 0 0.071" mass="0.186" diaginertia="0.00047275 0.0004821895 5.90395e-05"/>
          <geom name="biceps_link_geom" type="box" size="0.0235 0.02 0.085" pos="0.024 0 0.071" rgba="0.8 0.8 0.8 1"/>
          <body name="forearm_link" pos="0.04825 0 0.14203" euler="0 1.570796327 0">
            <joint name="joint_3" type="hinge" axis="0 1 0" range="-1.571 1.571" armature="0.006"/>
            <inertial pos="0 0 0.071" mass="0.112" diaginertia="0.0002481266667 0.0002498066667 3.781866667e-05"/>
            <geom name="forearm_link_geom" type="box" size="0.023 0.022 0.0785" pos="0 0 0.071" rgba="0.8 0.8 0.8 1"/>
            <body name="wrist_1_link" pos="0 0 0.14203" euler="0 0 0">
              <joint name="joint_4" type="hinge" axis="0 1 0" range="-1.745 1.745" armature="0.003"/>
              <inertial pos="0 0 0.036" mass="0.075" diaginertia="3.8125e-05 3.015625e-05 2.328125e-05"/>
              <geom name="wrist_1_link_geom" type="box" size="0.0175 0.025 0.03" pos="0 0 0.036" rgba="0.15 0.15 0.15 1"/>
              <body name="wrist_2_link" pos="0 0 0.0715" euler="0 0 0">
                <joint name="joint_5" type="hinge" axis="0 0 1" range="-2.617 2.617" armature="0.0015"/>
                <inertial pos="0 0 0.021" mass="0.075" diaginertia="2.328125e-05 1.765625e-05 2.5625e-05"/>
                <geom name="wrist_2_link_geom" type="box" size="0.02 0.025 0.0175" pos="0 0 0.021" rgba="0.15 0.15 0.15 1"/>
                <body name="gripper_rail_link" pos="0 0 0.043" euler="0 0 0">
                  <inertial pos="0 0 0" mass="0.02" diaginertia="1.083333333e-05 8.333333333e-07 1.133333333e-05"/>
                  <geom name="gripper_rail_link_geom" type="box" size="0.01 0.04 0.005" pos="0 0 0" rgba="0.3 0.3 0.3 1"/>
                  <site name="ee" pos="0 0 0" size="0.005" rgba="1 0 0 1"/>
                  <body name="gripper_1_link" pos="0 0 0">
                    <joint name="gripper_prismatic_joint_1" type="slide" axis="0 -1 0" range="0 0.027" damping="0.5" armature="0.001"/>
                    <inertial pos="0 -0.005 0.015" mass="0.01" diaginertia="7.708333333e-07 8.333333333e-07 1.041666667e-07"/>
                    <geom name="gripper_1_link_geom" type="box" size="0.005 0.0025 0.015" pos="0 -0.005 0.015" rgba="0.9 0.4 0.1 1"/>
                  </body>
                  <body name="gripper_2_link" pos="0 0 0">
                    <joint name="gripper_prismatic_joint_2" type="slide" axis="0 1 0" range="0 0.027" damping="0.5" armature="0.001"/>
                    <inertial pos="0 0.005 0.015" mass="0.01" diaginertia="7.708333333e-07 8.333333333e-07 1.041666667e-07"/>
                    <geom name="gripper_2_link_geom" type="box" size="0.005 0.0025 0.015" pos="0 0.005 0.015" rgba="0.9 0.4 0.1 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint joint1="gripper_prismatic_joint_2" joint2="gripper_prismatic_joint_1" polycoef="0 1 0 0 0"/>
  </equality>
  <contact>
    <exclude body1="gripper_1_link" body2="gripper_2_link"/>
  </contact>
  <actuator>
    <position name="joint_1" joint="joint_1" kp="80.0" kv="1.497" ctrlrange="-2.617 2.617" forcerange="-1.249 1.249"/>
    <position name="joint_2" joint="joint_2" kp="150.0" kv="2.449" ctrlrange="-1.571 1.571" forcerange="-2.997 2.997"/>
    <position name="joint_3" joint="joint_3" kp="150.0" kv="2.449" ctrlrange="-1.571 1.571" forcerange="-2.997 2.997"/>
    <position name="joint_4" joint="joint_4" kp="80.0" kv="1.497" ctrlrange="-1.745 1.745" forcerange="-1.249 1.249"/>
    <position name="joint_5" joint="joint_5" kp="40.0" kv="0.9381" ctrlrange="-2.617 2.617" forcerange="-0.7493 0.7493"/>
    <position name="gripper" joint="gripper_prismatic_joint_1" kp="200.0" kv="2" ctrlrange="0 0.027" forcerange="-5 5"/>
  </actuator>
</mujoco>
