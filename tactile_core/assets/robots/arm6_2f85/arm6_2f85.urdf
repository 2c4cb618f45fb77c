<?xml version="1.0"?>
<!-- Six-joint arm with the project's 2F-85-like gripper, written for this project (primitive
     geometry only, no mesh files). Base frame "base_link" at the arm's foot, z up. The gripper
     part (palm, left/right_finger, left/right_pad and their joints) is identical to
     gripper_2f85/gripper_2f85.urdf; the "palm" frame is the TCP frame (fingers along -z,
     closing along x). All links stacked along +z at zero joint angles. MIT licence. -->
<robot name="arm6_2f85">
  <material name="arm_grey"><color rgba="0.7 0.72 0.75 1"/></material>
  <material name="arm_blue"><color rgba="0.2 0.35 0.6 1"/></material>
  <link name="base_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="4"/><inertia ixx="8.2333e-03" ixy="0" ixz="0" iyy="8.2333e-03" iyz="0" izz="9.8000e-03"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.07" length="0.1"/></geometry><material name="arm_blue"/></visual>
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.07" length="0.1"/></geometry></collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="150" velocity="2"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="2"/><inertia ixx="3.4667e-03" ixy="0" ixz="0" iyy="3.4667e-03" iyz="0" izz="3.6000e-03"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.06" length="0.1"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.06" length="0.1"/></geometry></collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="150" velocity="2"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="upper_arm_link">
    <inertial><origin xyz="0 0 0.175"/><mass value="2"/><inertia ixx="2.1217e-02" ixy="0" ixz="0" iyy="2.1217e-02" iyz="0" izz="1.6000e-03"/></inertial>
    <visual><origin xyz="0 0 0.175"/><geometry><cylinder radius="0.04" length="0.35"/></geometry><material name="arm_blue"/></visual>
    <collision><origin xyz="0 0 0.175"/><geometry><cylinder radius="0.04" length="0.35"/></geometry></collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="0 0 0.35" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.8" upper="2.8" effort="100" velocity="2.5"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="forearm_link">
    <inertial><origin xyz="0 0 0.15"/><mass value="1.2"/><inertia ixx="9.3675e-03" ixy="0" ixz="0" iyy="9.3675e-03" iyz="0" izz="7.3500e-04"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.035" length="0.3"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.035" length="0.3"/></geometry></collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="30" velocity="3"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 0 0.025"/><mass value="0.4"/><inertia ixx="1.7333e-04" ixy="0" ixz="0" iyy="1.7333e-04" iyz="0" izz="1.8000e-04"/></inertial>
    <visual><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.03" length="0.05"/></geometry><material name="arm_blue"/></visual>
    <collision><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.03" length="0.05"/></geometry></collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="30" velocity="3"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0 0.025"/><mass value="0.4"/><inertia ixx="1.7333e-04" ixy="0" ixz="0" iyy="1.7333e-04" iyz="0" izz="1.8000e-04"/></inertial>
    <visual><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.03" length="0.05"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.03" length="0.05"/></geometry></collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="flange"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="30" velocity="3"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="flange">
    <inertial><origin xyz="0 0 0.01"/><mass value="0.2"/><inertia ixx="5.1667e-05" ixy="0" ixz="0" iyy="5.1667e-05" iyz="0" izz="9.0000e-05"/></inertial>
    <visual><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.03" length="0.02"/></geometry><material name="arm_blue"/></visual>
    <collision><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.03" length="0.02"/></geometry></collision>
  </link>
  <joint name="gripper_mount_joint" type="fixed">
    <parent link="flange"/><child link="palm"/>
    <origin xyz="0 0 0.125" rpy="0 3.14159265359 0"/>
  </joint>
  <link name="palm">
    <inertial><origin xyz="0 0 0.06"/><mass value="0.4"/><inertia ixx="6.000e-05" ixy="0" ixz="0" iyy="5.933e-04" iyz="0" izz="5.933e-04"/></inertial>
    <visual><origin xyz="0 0 0.06"/><geometry><box size="0.13 0.03 0.03"/></geometry><material name="dark"><color rgba="0.2 0.2 0.22 1"/></material></visual>
    <collision><origin xyz="0 0 0.06"/><geometry><box size="0.13 0.03 0.03"/></geometry></collision>
    <visual><origin xyz="0 0 0.09"/><geometry><box size="0.04 0.04 0.03"/></geometry><material name="dark"><color rgba="0.2 0.2 0.22 1"/></material></visual>
    <collision><origin xyz="0 0 0.09"/><geometry><box size="0.04 0.04 0.03"/></geometry></collision>
  </link>
  <link name="left_finger">
    <inertial><origin xyz="-0.008 0 0.01"/><mass value="0.05"/><inertia ixx="2.243e-05" ixy="0" ixz="0" iyy="2.083e-05" iyz="0" izz="2.433e-06"/></inertial>
    <visual><origin xyz="-0.008 0 0.01"/><geometry><box size="0.01 0.022 0.07"/></geometry><material name="grey"><color rgba="0.55 0.55 0.6 1"/></material></visual>
    <collision><origin xyz="-0.008 0 0.01"/><geometry><box size="0.01 0.022 0.07"/></geometry></collision>
  </link>
  <link name="left_pad">
    <inertial><origin xyz="0 0 -0.0015"/><mass value="0.01"/><inertia ixx="1.341e-06" ixy="0" ixz="0" iyy="3.408e-07" iyz="0" izz="1.667e-06"/></inertial>
    <visual><origin xyz="0 0 -0.0015"/><geometry><box size="0.02 0.04 0.003"/></geometry><material name="black"><color rgba="0.05 0.05 0.05 1"/></material></visual>
    <collision><origin xyz="0 0 -0.0015"/><geometry><box size="0.02 0.04 0.003"/></geometry></collision>
  </link>
  <link name="right_finger">
    <inertial><origin xyz="0.008 0 0.01"/><mass value="0.05"/><inertia ixx="2.243e-05" ixy="0" ixz="0" iyy="2.083e-05" iyz="0" izz="2.433e-06"/></inertial>
    <visual><origin xyz="0.008 0 0.01"/><geometry><box size="0.01 0.022 0.07"/></geometry><material name="grey"><color rgba="0.55 0.55 0.6 1"/></material></visual>
    <collision><origin xyz="0.008 0 0.01"/><geometry><box size="0.01 0.022 0.07"/></geometry></collision>
  </link>
  <link name="right_pad">
    <inertial><origin xyz="0 0 -0.0015"/><mass value="0.01"/><inertia ixx="1.341e-06" ixy="0" ixz="0" iyy="3.408e-07" iyz="0" izz="1.667e-06"/></inertial>
    <visual><origin xyz="0 0 -0.0015"/><geometry><box size="0.02 0.04 0.003"/></geometry><material name="black"><color rgba="0.05 0.05 0.05 1"/></material></visual>
    <collision><origin xyz="0 0 -0.0015"/><geometry><box size="0.02 0.04 0.003"/></geometry></collision>
  </link>
  <joint name="left_finger_joint" type="prismatic">
    <parent link="palm"/><child link="left_finger"/>
    <origin xyz="-0.0425 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.0425" effort="200" velocity="0.5"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="left_pad_joint" type="fixed">
    <parent link="left_finger"/><child link="left_pad"/>
    <origin xyz="0 0 0" rpy="1.5707963268 0 1.5707963268"/>
  </joint>
  <joint name="right_finger_joint" type="prismatic">
    <parent link="palm"/><child link="right_finger"/>
    <origin xyz="0.0425 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.0425" effort="200" velocity="0.5"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="right_pad_joint" type="fixed">
    <parent link="right_finger"/><child link="right_pad"/>
    <origin xyz="0 0 0" rpy="1.5707963268 0 -1.5707963268"/>
  </joint>
</robot>
