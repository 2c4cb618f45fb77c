<?xml version="1.0"?>
<!-- Franka Emika Panda arm with its hand, plus tactile pads in the fingertips.

     Derived from pybullet_data/franka_panda/panda.urdf of the pybullet 3.2.7 package (itself
     generated from franka_ros' panda_arm_hand.urdf.xacro), Apache License 2.0: see LICENSE.txt
     in this folder. The meshes in meshes/ are that package's collision meshes, unchanged.
     Changes made for this project (see README.md):
     - mesh paths made relative; the collision meshes also serve as visuals;
     - panda_link8 and the hand get small, plausible masses and inertias (the source gives
       link8 no mass and every link an inertia of 0.1 kg m^2); the fingers too;
     - the finger joints are re-expressed as travel from fully open (0) towards the centre
       (0.04 m), with no mimic: the left finger moves along -y of the hand, the right one
       along +y;
     - added: panda_left_pad / panda_right_pad (16 x 18 mm tactile pads, fixed on the inner
       faces of the fingertips, pad frames as in tactile_core.specs.TactileSensorSpec) and
       panda_tcp (the TCP frame midway between the pad surfaces: fingers along -z, closing
       along x, the left finger on -x); panda_grasptarget removed. -->
<robot name="panda">
  <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="panda_dark"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="pad_black"><color rgba="0.05 0.05 0.05 1"/></material>
  <link name="panda_link0">
    <inertial><origin rpy="0 0 0" xyz="0 0 0.05"/><mass value="2.9"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/link0.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/link0.obj"/></geometry></collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <origin rpy="0 0 0" xyz="0 0 0.333"/>
    <parent link="panda_link0"/><child link="panda_link1"/>
    <axis xyz="0 0 1"/>
    <limit effort="87" lower="-2.9671" upper="2.9671" velocity="2.1750"/>
  </joint>
  <link name="panda_link1">
    <inertial><origin rpy="0 0 0" xyz="0 -0.04 -0.05"/><mass value="2.7"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/link1.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/link1.obj"/></geometry></collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <origin rpy="-1.57079632679 0 0" xyz="0 0 0"/>
    <parent link="panda_link1"/><child link="panda_link2"/>
    <axis xyz="0 0 1"/>
    <limit effort="87" lower="-1.8326" upper="1.8326" velocity="2.1750"/>
  </joint>
  <link name="panda_link2">
    <inertial><origin rpy="0 0 0" xyz="0 -0.04 0.06"/><mass value="2.73"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/link2.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/link2.obj"/></geometry></collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <origin rpy="1.57079632679 0 0" xyz="0 -0.316 0"/>
    <parent link="panda_link2"/><child link="panda_link3"/>
    <axis xyz="0 0 1"/>
    <limit effort="87" lower="-2.9671" upper="2.9671" velocity="2.1750"/>
  </joint>
  <link name="panda_link3">
    <inertial><origin rpy="0 0 0" xyz="0.01 0.01 -0.05"/><mass value="2.04"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/link3.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/link3.obj"/></geometry></collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <origin rpy="1.57079632679 0 0" xyz="0.0825 0 0"/>
    <parent link="panda_link3"/><child link="panda_link4"/>
    <axis xyz="0 0 1"/>
    <limit effort="87" lower="-3.1416" upper="0.0" velocity="2.1750"/>
  </joint>
  <link name="panda_link4">
    <inertial><origin rpy="0 0 0" xyz="-0.03 0.03 0.02"/><mass value="2.08"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/link4.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/link4.obj"/></geometry></collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <origin rpy="-1.57079632679 0 0" xyz="-0.0825 0.384 0"/>
    <parent link="panda_link4"/><child link="panda_link5"/>
    <axis xyz="0 0 1"/>
    <limit effort="12" lower="-2.9671" upper="2.9671" velocity="2.6100"/>
  </joint>
  <link name="panda_link5">
    <inertial><origin rpy="0 0 0" xyz="0 0.04 -0.12"/><mass value="3"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/link5.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/link5.obj"/></geometry></collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <origin rpy="1.57079632679 0 0" xyz="0 0 0"/>
    <parent link="panda_link5"/><child link="panda_link6"/>
    <axis xyz="0 0 1"/>
    <limit effort="12" lower="-0.0873" upper="3.8223" velocity="2.6100"/>
  </joint>
  <link name="panda_link6">
    <inertial><origin rpy="0 0 0" xyz="0.04 0 0"/><mass value="1.3"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/link6.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/link6.obj"/></geometry></collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <origin rpy="1.57079632679 0 0" xyz="0.088 0 0"/>
    <parent link="panda_link6"/><child link="panda_link7"/>
    <axis xyz="0 0 1"/>
    <limit effort="12" lower="-2.9671" upper="2.9671" velocity="2.6100"/>
  </joint>
  <link name="panda_link7">
    <inertial><origin rpy="0 0 0" xyz="0 0 0.08"/><mass value="0.2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/link7.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/link7.obj"/></geometry></collision>
  </link>
  <link name="panda_link8">
    <inertial><origin xyz="0 0 0"/><mass value="0.001"/><inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/></inertial>
  </link>
  <joint name="panda_joint8" type="fixed">
    <origin rpy="0 0 0" xyz="0 0 0.107"/>
    <parent link="panda_link7"/><child link="panda_link8"/>
  </joint>
  <joint name="panda_hand_joint" type="fixed">
    <origin rpy="0 0 -0.785398163397" xyz="0 0 0"/>
    <parent link="panda_link8"/><child link="panda_hand"/>
  </joint>
  <link name="panda_hand">
    <inertial><origin xyz="0 0 0.04"/><mass value="0.81"/><inertia ixx="3.247e-03" ixy="0" ixz="0" iyy="8.147e-04" iyz="0" izz="2.968e-03"/></inertial>
    <visual><geometry><mesh filename="meshes/hand.obj"/></geometry><material name="panda_white"/></visual>
    <collision><geometry><mesh filename="meshes/hand.obj"/></geometry></collision>
  </link>
  <link name="panda_leftfinger">
    <inertial><origin xyz="0 0.01 0.027"/><mass value="0.1"/><inertia ixx="3.0e-05" ixy="0" ixz="0" iyy="2.8e-05" iyz="0" izz="9.4e-06"/></inertial>
    <visual><geometry><mesh filename="meshes/finger.obj"/></geometry><material name="panda_dark"/></visual>
    <collision><geometry><mesh filename="meshes/finger.obj"/></geometry></collision>
  </link>
  <link name="panda_rightfinger">
    <inertial><origin xyz="0 -0.01 0.027"/><mass value="0.1"/><inertia ixx="3.0e-05" ixy="0" ixz="0" iyy="2.8e-05" iyz="0" izz="9.4e-06"/></inertial>
    <visual><origin rpy="0 0 3.14159265359" xyz="0 0 0"/><geometry><mesh filename="meshes/finger.obj"/></geometry><material name="panda_dark"/></visual>
    <collision><origin rpy="0 0 3.14159265359" xyz="0 0 0"/><geometry><mesh filename="meshes/finger.obj"/></geometry></collision>
  </link>
  <joint name="panda_finger_joint1" type="prismatic">
    <origin rpy="0 0 0" xyz="0 0.04 0.0584"/>
    <parent link="panda_hand"/><child link="panda_leftfinger"/>
    <axis xyz="0 -1 0"/>
    <limit effort="20" lower="0.0" upper="0.04" velocity="0.2"/>
  </joint>
  <joint name="panda_finger_joint2" type="prismatic">
    <origin rpy="0 0 0" xyz="0 -0.04 0.0584"/>
    <parent link="panda_hand"/><child link="panda_rightfinger"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" lower="0.0" upper="0.04" velocity="0.2"/>
  </joint>
  <link name="panda_left_pad">
    <inertial><origin xyz="0 0 -0.0015"/><mass value="0.005"/><inertia ixx="1.387e-07" ixy="0" ixz="0" iyy="1.104e-07" iyz="0" izz="2.417e-07"/></inertial>
    <visual><origin xyz="0 0 -0.0015"/><geometry><box size="0.016 0.018 0.003"/></geometry><material name="pad_black"/></visual>
    <collision><origin xyz="0 0 -0.0015"/><geometry><box size="0.016 0.018 0.003"/></geometry></collision>
  </link>
  <joint name="panda_left_pad_joint" type="fixed">
    <origin rpy="-1.5707963268 0 3.1415926536" xyz="0 0 0.0448"/>
    <parent link="panda_leftfinger"/><child link="panda_left_pad"/>
  </joint>
  <link name="panda_right_pad">
    <inertial><origin xyz="0 0 -0.0015"/><mass value="0.005"/><inertia ixx="1.387e-07" ixy="0" ixz="0" iyy="1.104e-07" iyz="0" izz="2.417e-07"/></inertial>
    <visual><origin xyz="0 0 -0.0015"/><geometry><box size="0.016 0.018 0.003"/></geometry><material name="pad_black"/></visual>
    <collision><origin xyz="0 0 -0.0015"/><geometry><box size="0.016 0.018 0.003"/></geometry></collision>
  </link>
  <joint name="panda_right_pad_joint" type="fixed">
    <origin rpy="-1.5707963268 0 0" xyz="0 0 0.0448"/>
    <parent link="panda_rightfinger"/><child link="panda_right_pad"/>
  </joint>
  <link name="panda_tcp">
    <inertial><origin xyz="0 0 0"/><mass value="0.001"/><inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/></inertial>
  </link>
  <joint name="panda_tcp_joint" type="fixed">
    <origin rpy="3.1415926536 0 -1.5707963268" xyz="0 0 0.1032"/>
    <parent link="panda_hand"/><child link="panda_tcp"/>
  </joint>
</robot>
