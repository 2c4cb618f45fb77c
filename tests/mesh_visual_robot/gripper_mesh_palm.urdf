<?xml version="1.0"?>
<!-- Robotiq-2F-85-like parallel gripper: 85 mm stroke, prismatic jaws, a tactile pad in
     each fingertip. Frame of link "palm" = TCP frame: midway between the pads, fingers
     along -z, closing along x. Pad link frames: origin at the pad surface centre, +z the
     outward normal (towards the other jaw), +y towards the palm. Written for this project. -->
<!-- Test copy of gripper_2f85.urdf whose palm is drawn by one mesh visual (palm.obj, scaled,
     turned by its origin) instead of two boxes; the collision geometry is unchanged. -->
<robot name="gripper_mesh_palm">
  <link name="palm">
    <inertial><origin xyz="0 0 0.06"/><mass value="0.4"/><inertia ixx="6.000e-05" ixy="0" ixz="0" iyy="5.933e-04" iyz="0" izz="5.933e-04"/></inertial>
    <visual><origin xyz="0 0 0.07" rpy="0 0 0.3"/><geometry><mesh filename="palm.obj" scale="0.08 0.02 0.03"/></geometry></visual>
    <collision><origin xyz="0 0 0.06"/><geometry><box size="0.13 0.03 0.03"/></geometry></collision>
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
