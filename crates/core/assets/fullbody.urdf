<?xml version="1.0"?>
<!--
  lgekf built-in full-body skeleton: a template adult of about 1.75 m, written for this project
  from typical segment proportions (not scaled to any subject).

  Joints as in the paper's eq. (4): the pelvis is a free SE(3) base, lumbar, neck, hips and
  shoulders are spherical SO(3) joints, knees, elbows, ankles and wrists are SO(2) hinges.

  Frames: world z up, the subject faces +x, left is +y. Every link frame is parallel to the world
  at the zero pose (no origin rotation anywhere), which is upright, arms hanging at the sides,
  forearms in the neutral position (thumbs forward, palms facing the thighs), feet flat.
  Hinge axes make the positive angle the anatomical flexion (knee, elbow, wrist) or
  dorsiflexion (ankle).

  Standing at the zero rotation, the pelvis origin is 1.00 m above the floor: hip centres
  0.92 m, knees 0.49 m, ankles 0.07 m, lumbar joint 1.10 m, shoulders 1.42 m, elbows 1.13 m,
  wrists 0.86 m, neck (C7/T1) 1.52 m.

  Markers and IMUs are not here: assets/fullbody_layout.json (CMU 41-marker set and one IMU per
  segment) and assets/fullbody_opensim_layout.json (OpenSim/Hamner full-body running set).
-->
<robot name="lgekf_fullbody">
  <link name="world"/>
  <link name="pelvis"/>
  <link name="torso"/>
  <link name="head"/>
  <link name="upperarm_l"/>
  <link name="forearm_l"/>
  <link name="hand_l"/>
  <link name="upperarm_r"/>
  <link name="forearm_r"/>
  <link name="hand_r"/>
  <link name="thigh_l"/>
  <link name="shank_l"/>
  <link name="foot_l"/>
  <link name="thigh_r"/>
  <link name="shank_r"/>
  <link name="foot_r"/>

  <!-- Free base: the pelvis pose in the world. -->
  <joint name="pelvis" type="floating">
    <parent link="world"/>
    <child link="pelvis"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Spine: lumbar (about L5/S1, behind the pelvis origin) and neck (C7/T1). -->
  <joint name="lumbar" type="spherical">
    <parent link="pelvis"/>
    <child link="torso"/>
    <origin xyz="-0.03 0 0.10" rpy="0 0 0"/>
  </joint>
  <joint name="neck" type="spherical">
    <parent link="torso"/>
    <child link="head"/>
    <origin xyz="0 0 0.42" rpy="0 0 0"/>
  </joint>

  <!-- Left arm: glenohumeral ball, elbow hinge (axis -y: flexion brings the hand forward),
       wrist hinge in the neutral forearm (axis -x: flexion turns the fingers medially). -->
  <joint name="shoulder_l" type="spherical">
    <parent link="torso"/>
    <child link="upperarm_l"/>
    <origin xyz="-0.01 0.165 0.32" rpy="0 0 0"/>
  </joint>
  <joint name="elbow_l" type="revolute">
    <parent link="upperarm_l"/>
    <child link="forearm_l"/>
    <origin xyz="0 0 -0.29" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.2" upper="2.7" effort="0" velocity="0"/>
  </joint>
  <joint name="wrist_l" type="revolute">
    <parent link="forearm_l"/>
    <child link="hand_l"/>
    <origin xyz="0 0 -0.27" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-1.3" upper="1.4" effort="0" velocity="0"/>
  </joint>

  <!-- Right arm: mirror of the left (the wrist axis mirrors to +x). -->
  <joint name="shoulder_r" type="spherical">
    <parent link="torso"/>
    <child link="upperarm_r"/>
    <origin xyz="-0.01 -0.165 0.32" rpy="0 0 0"/>
  </joint>
  <joint name="elbow_r" type="revolute">
    <parent link="upperarm_r"/>
    <child link="forearm_r"/>
    <origin xyz="0 0 -0.29" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.2" upper="2.7" effort="0" velocity="0"/>
  </joint>
  <joint name="wrist_r" type="revolute">
    <parent link="forearm_r"/>
    <child link="hand_r"/>
    <origin xyz="0 0 -0.27" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.3" upper="1.4" effort="0" velocity="0"/>
  </joint>

  <!-- Left leg: hip ball, knee hinge (axis +y: flexion brings the foot backward), ankle hinge
       (axis -y: dorsiflexion lifts the toes). -->
  <joint name="hip_l" type="spherical">
    <parent link="pelvis"/>
    <child link="thigh_l"/>
    <origin xyz="0 0.09 -0.08" rpy="0 0 0"/>
  </joint>
  <joint name="knee_l" type="revolute">
    <parent link="thigh_l"/>
    <child link="shank_l"/>
    <origin xyz="0 0 -0.43" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="2.6" effort="0" velocity="0"/>
  </joint>
  <joint name="ankle_l" type="revolute">
    <parent link="shank_l"/>
    <child link="foot_l"/>
    <origin xyz="0 0 -0.42" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.9" upper="0.6" effort="0" velocity="0"/>
  </joint>

  <!-- Right leg: mirror of the left. -->
  <joint name="hip_r" type="spherical">
    <parent link="pelvis"/>
    <child link="thigh_r"/>
    <origin xyz="0 -0.09 -0.08" rpy="0 0 0"/>
  </joint>
  <joint name="knee_r" type="revolute">
    <parent link="thigh_r"/>
    <child link="shank_r"/>
    <origin xyz="0 0 -0.43" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="2.6" effort="0" velocity="0"/>
  </joint>
  <joint name="ankle_r" type="revolute">
    <parent link="shank_r"/>
    <child link="foot_r"/>
    <origin xyz="0 0 -0.42" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.9" upper="0.6" effort="0" velocity="0"/>
  </joint>
</robot>
