<?xml version="1.0"?>
<!-- fk_compare's own small model: everything a URDF joint can do to forward kinematics.
     A prismatic root on a rotated origin; a revolute triple whose intermediate origins rotate
     about the previous axis (lgekf fuses it into one SO(3) joint with folded axes and a fixed
     post-rotation); revolute joints about oblique, non-unit axes; a continuous joint; fixed
     joints with rotated origins; a second branch with a ZXY triple and a 2-dof chain. -->
<robot name="fk_arm">
  <link name="base"/>
  <link name="torso"/>
  <link name="shoulder_f1"/>
  <link name="shoulder_f2"/>
  <link name="upper_arm"/>
  <link name="fore_arm"/>
  <link name="hand"/>
  <link name="tool"/>
  <link name="hip_f1"/>
  <link name="hip_f2"/>
  <link name="thigh"/>
  <link name="shank"/>
  <link name="foot"/>
  <link name="sole"/>

  <joint name="slide" type="prismatic">
    <origin xyz="0.1 -0.05 0.3" rpy="0.1 0.2 -0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
    <parent link="base"/><child link="torso"/>
  </joint>

  <joint name="shoulder_rotx" type="revolute">
    <origin xyz="0.02 -0.2 0.4" rpy="0.3 -0.2 0.5"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="torso"/><child link="shoulder_f1"/>
  </joint>
  <joint name="shoulder_roty" type="revolute">
    <origin xyz="0 0 0" rpy="0.4 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="shoulder_f1"/><child link="shoulder_f2"/>
  </joint>
  <joint name="shoulder_rotz" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0.7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="shoulder_f2"/><child link="upper_arm"/>
  </joint>
  <joint name="elbow" type="revolute">
    <origin xyz="0 0.01 -0.3" rpy="0.1 0 0"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="upper_arm"/><child link="fore_arm"/>
  </joint>
  <joint name="wrist" type="continuous">
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="1 1 0"/>
    <parent link="fore_arm"/><child link="hand"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <origin xyz="0.05 0 -0.1" rpy="0 1.2 0.3"/>
    <parent link="hand"/><child link="tool"/>
  </joint>

  <joint name="hip_rotz" type="revolute">
    <origin xyz="0 0.1 -0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="torso"/><child link="hip_f1"/>
  </joint>
  <joint name="hip_rotx" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="hip_f1"/><child link="hip_f2"/>
  </joint>
  <joint name="hip_roty" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="hip_f2"/><child link="thigh"/>
  </joint>
  <joint name="knee" type="revolute">
    <origin xyz="0 0 -0.45" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="thigh"/><child link="shank"/>
  </joint>
  <joint name="ankle" type="revolute">
    <origin xyz="0 0 -0.4" rpy="0 0 0.2"/>
    <axis xyz="0.3 1 0"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
    <parent link="shank"/><child link="foot"/>
  </joint>
  <joint name="sole_mount" type="fixed">
    <origin xyz="0.08 0 -0.06" rpy="0.2 0 -0.1"/>
    <parent link="foot"/><child link="sole"/>
  </joint>
</robot>
