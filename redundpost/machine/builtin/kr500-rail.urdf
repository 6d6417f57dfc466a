<?xml version="1.0"?>
<!--
  Built-in machine kr500-rail: KUKA KR 500 R2830 on a linear rail along +x.
  Kinematics and collision shapes (no inertias, no meshes): boxes, cylinders and capsules
  (a cylinder with a sphere at each end) sized from the kinematics and the data sheets' outlines,
  each link's comment says from what; an outline not public is a machine setting, sized generously. Joint values equal KUKA axis values A1..A6.
  Arm chain: modified-DH table of the KR 500 R2830 (SaltworkerMLU/robotkinematicscatalogue, numbers
  from RoboDK's robot library; numbers only), as written out in shared/reference/robot-kr500-rail.md.
  Rail: prismatic joint along +x, 8.5 m stroke (KUKA KL 4000 size class; stroke not public, a machine
  setting); carriage top at z = 0 (carriage height not public, a machine setting).
-->
<robot name="kr500-rail">
  <link name="world">
    <!-- rail bed: 10 m x 1.2 m x 0.25 m below the carriage (bed not public: a machine setting, sized to carry the 8.5 m stroke with the 1.4 m carriage) -->
    <collision><origin xyz="4.25 0 -0.325" rpy="0 0 0"/><geometry><box size="10.0 1.2 0.25"/></geometry></collision>
  </link>
  <link name="carriage">
    <!-- carriage plate 1.4 x 1.2 x 0.2 m under the carriage top z = 0 (KL 4000 class outline, not public) -->
    <collision><origin xyz="0 0 -0.1" rpy="0 0 0"/><geometry><box size="1.4 1.2 0.2"/></geometry></collision>
  </link>
  <link name="base_link">
    <!-- fixed base of the KR 500: cylinder r 0.5 m, 0.45 m high (data sheet footprint about 1.05 m) -->
    <collision><origin xyz="0 0 0.225" rpy="0 0 0"/><geometry><cylinder radius="0.5" length="0.45"/></geometry></collision>
  </link>
  <link name="link_1">
    <!-- rotating column: cylinder r 0.45 m from the base top to 0.1 m below A2, and the shoulder housing at A2 (sphere r 0.35 m); A2 is 0.5 m out and 1.045 m up (DH table) -->
    <collision><origin xyz="0 0 -0.35" rpy="0 0 0"/><geometry><cylinder radius="0.45" length="0.5"/></geometry></collision>
    <collision><origin xyz="0.5 0 0" rpy="0 0 0"/><geometry><sphere radius="0.35"/></geometry></collision>
  </link>
  <link name="link_2">
    <!-- lower arm A2 -> A3, 1.3 m (DH): capsule r 0.22 m -->
    <collision><origin xyz="0.65 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.22" length="1.3"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.22"/></geometry></collision>
    <collision><origin xyz="1.3 0 0" rpy="0 0 0"/><geometry><sphere radius="0.22"/></geometry></collision>
  </link>
  <link name="link_3">
    <!-- forearm A3 -> wrist (1.025 m, 0.055 m down, DH): capsule r 0.2 m from 0.3 m behind A3 (the A3/A4
         motors) to 0.65 m; the forearm narrows towards the wrist housing (link_5), so the flange
         clears it at A5 +-120 deg -->
    <collision><origin xyz="0.175 0 -0.045" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.2" length="0.95"/></geometry></collision>
    <collision><origin xyz="-0.3 0 -0.045" rpy="0 0 0"/><geometry><sphere radius="0.2"/></geometry></collision>
    <collision><origin xyz="0.65 0 -0.045" rpy="0 0 0"/><geometry><sphere radius="0.2"/></geometry></collision>
  </link>
  <link name="link_4"/>
  <link name="link_5">
    <!-- wrist housing at the wrist centre: sphere r 0.17 m (A6 flange 0.29 m ahead, DH) -->
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.17"/></geometry></collision>
  </link>
  <link name="link_6">
    <!-- flange (ISO 9409-1-200: 200 mm across) and the A6 drive behind it: sphere r 0.1 m about the
         flange centre, 0.02 m behind the face (a sphere rather than a disc: its distance bound is
         exact, see redundpost/machine/collision.py) -->
    <collision><origin xyz="-0.02 0 0" rpy="0 0 0"/><geometry><sphere radius="0.1"/></geometry></collision>
  </link>
  <link name="flange">
    <!-- milling spindle: capsule r 0.09 m along the flange's z, its nose 0.25 m out; the last 0.1 m to the
         TCP (0.35 m) is the cutter, not checked: it is meant to touch the part -->
    <collision><origin xyz="0 0 0.08" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.16"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.09"/></geometry></collision>
    <collision><origin xyz="0 0 0.16" rpy="0 0 0"/><geometry><sphere radius="0.09"/></geometry></collision>
  </link>
  <link name="tcp"/>
  <link name="workpiece"/>

  <!-- E1: linear unit. Speed 2.5 m/s from the only public rail model (KUKA KL 100-2, kroshu). -->
  <joint name="rail_e1" type="prismatic">
    <parent link="world"/><child link="carriage"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.0" upper="8.5" velocity="2.5" effort="1e5"/>
  </joint>
  <joint name="robot_mount" type="fixed">
    <parent link="carriage"/><child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- A1..A6: KR 500 R2830 (ranges from the reference table; speeds of the sister model
       KR 500 R2800-2, kroshu/kuka_robot_descriptions: 100, 79.5, 90, 90, 100, 163 deg/s). -->
  <joint name="a1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 1.045" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-3.2288591161895095" upper="3.2288591161895095" velocity="1.7453292519943295" effort="1e5"/>
  </joint>
  <joint name="a2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.2689280275926285" upper="0.3490658503988659" velocity="1.387536755335492" effort="1e5"/>
  </joint>
  <joint name="a3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="1.3 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.7453292519943295" upper="2.5132741228718345" velocity="1.5707963267948966" effort="1e5"/>
  </joint>
  <joint name="a4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="1.025 0 -0.055" rpy="0 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-6.1086523819801535" upper="6.1086523819801535" velocity="1.5707963267948966" effort="1e5"/>
  </joint>
  <joint name="a5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.7453292519943295" effort="1e5"/>
  </joint>
  <joint name="a6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0.29 0 0" rpy="0 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-6.1086523819801535" upper="6.1086523819801535" velocity="2.8448866807507573" effort="1e5"/>
  </joint>
  <!-- KUKA $FLANGE: frame after A6 rotated by rpy (0, pi/2, 0), z out of the flange. -->
  <joint name="flange_fixed" type="fixed">
    <parent link="link_6"/><child link="flange"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <!-- Milling spindle: TCP 350 mm out of the flange along its z (a machine setting). -->
  <joint name="tool_fixed" type="fixed">
    <parent link="flange"/><child link="tcp"/>
    <origin xyz="0 0 0.35" rpy="0 0 0"/>
  </joint>
  <!-- Workpiece (wing edge) frame: x along the rail, 2.0 m to the robot's right (-y), 0.6 m above
       the carriage top; a 6 m edge from x = 0 to 6000 mm lies within reach along the rail. -->
  <joint name="workpiece_fixed" type="fixed">
    <parent link="world"/><child link="workpiece"/>
    <origin xyz="1.0 -2.0 0.6" rpy="0 0 0"/>
  </joint>
</robot>
