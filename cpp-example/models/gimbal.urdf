<?xml version="1.0"?>
<!-- DESIGN §5.1 (paper IV.A): one ball joint written as the revolute triple x, y, z that KDL and
     every Euler-angle tool use. lgekf fuses the triple into one SO(3) joint (Lie mode) or keeps
     the three angles (Euler mode, R = Rx(a)·Ry(b)·Rz(c)). -->
<robot name="gimbal">
  <link name="base"/>
  <link name="ball_f1"/>
  <link name="ball_f2"/>
  <link name="body"/>
  <joint name="ball_rotx" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <parent link="base"/><child link="ball_f1"/>
  </joint>
  <joint name="ball_roty" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <parent link="ball_f1"/><child link="ball_f2"/>
  </joint>
  <joint name="ball_rotz" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <parent link="ball_f2"/><child link="body"/>
  </joint>
</robot>
