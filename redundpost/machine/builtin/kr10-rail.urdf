<?xml version="1.0"?>
<!--
  Draft machine kr10-rail: KUKA KR 10 R1100 sixx (KR AGILUS) on a linear rail along +x.
  Kinematics and collision shapes (no inertias, no meshes): boxes, cylinders and capsules
  (a cylinder with a sphere at each end) sized from the kinematics and the data sheets' outlines,
  each link's comment says from what; an outline not public is a machine setting, sized generously.
  Joint values equal KUKA axis values A1..A6
  (radians here, degrees on the controller; no offsets, no sign flips).

  Arm chain: numbers from ROS-Industrial kuka_experimental,
    ros-industrial/kuka_experimental@e78bbd15edb2b39c9053ff3b963ef2947e10a531:
    kuka_kr10_support/urdf/kr10r1100sixx_macro.xacro
    (file last changed in e906e76700cec944c3f04728157f487b771cf399; velocity limits from
    PR #186, commit 38e5dbf29388b1dbaed88b406b58fd7305435a5d; limits per "Spez KR AGILUS sixx V12,
    26.03.2015" according to kuka_kr10_support/package.xml). BSD-licensed; numbers only.
  Rail: KUKA KL 100-2 model of kroshu/kuka_robot_descriptions@7766e92afcfd71c06d98cd5e54cbb857eabd015d:
    kuka_kl_support/urdf/kl100_2_macro.xacro (Apache-2.0): prismatic along +x, 2.5 m/s,
    carriage -> robot base 0.356 m up. Its stroke (+-1 m) is a placeholder there; the stroke
    here (0 .. 3 m) is a machine setting.
  The tool (spindle) and the program frame (table) are settings of kr10-rail.toml (tool, base).
-->
<robot name="kr10-rail">
  <link name="world">
    <!-- rail bed 3.8 m x 0.5 m x 0.15 m below the carriage (KL 100-2 outline class; not public, a machine setting) -->
    <collision><origin xyz="1.5 0 -0.075" rpy="0 0 0"/><geometry><box size="3.8 0.5 0.15"/></geometry></collision>
  </link>
  <link name="carriage">
    <!-- carriage with its riser: 0.5 x 0.5 m, 0.356 m up to $ROBROOT (kroshu kl100_2_macro.xacro) -->
    <collision><origin xyz="0 0 0.178" rpy="0 0 0"/><geometry><box size="0.5 0.5 0.356"/></geometry></collision>
  </link>
  <link name="base_link">
    <!-- KR 10 fixed base: cylinder r 0.14 m, 0.2 m high (data sheet footprint 0.32 m) -->
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.14" length="0.2"/></geometry></collision>
  </link>
  <link name="link_1">
    <!-- rotating column: cylinder r 0.13 m from the base top to A2's height (A2 0.4 m up, 0.025 m out, xacro), the shoulder housing sphere r 0.1 m at A2 -->
    <collision><origin xyz="0 0 -0.1" rpy="0 0 0"/><geometry><cylinder radius="0.13" length="0.2"/></geometry></collision>
    <collision><origin xyz="0.025 0 0" rpy="0 0 0"/><geometry><sphere radius="0.1"/></geometry></collision>
  </link>
  <link name="link_2">
    <!-- lower arm A2 -> A3, 0.56 m (xacro): capsule r 0.07 m from A2 to 0.44 m; the elbow housing (link_3) covers the last 0.12 m -->
    <collision><origin xyz="0.22 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.07" length="0.44"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.07"/></geometry></collision>
    <collision><origin xyz="0.44 0 0" rpy="0 0 0"/><geometry><sphere radius="0.07"/></geometry></collision>
  </link>
  <link name="link_3">
    <!-- elbow housing at A3 (A4 0.035 m above): sphere r 0.085 m -->
    <collision><origin xyz="0 0 0.02" rpy="0 0 0"/><geometry><sphere radius="0.085"/></geometry></collision>
  </link>
  <link name="link_4">
    <!-- forearm A4 -> A5, 0.515 m (xacro): capsule r 0.055 m from 0.1 m to 0.38 m, between the elbow and
         the wrist housing (link_5), short enough for the flange to clear it at A5 +-120 deg -->
    <collision><origin xyz="0.24 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.055" length="0.28"/></geometry></collision>
    <collision><origin xyz="0.1 0 0" rpy="0 0 0"/><geometry><sphere radius="0.055"/></geometry></collision>
    <collision><origin xyz="0.38 0 0" rpy="0 0 0"/><geometry><sphere radius="0.055"/></geometry></collision>
  </link>
  <link name="link_5">
    <!-- wrist housing at A5: sphere r 0.06 m (A6 flange 0.08 m ahead, xacro) -->
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.06"/></geometry></collision>
  </link>
  <link name="link_6">
    <!-- flange and the A6 drive behind it: sphere r 0.035 m about the flange centre, 0.005 m behind the
         face (a sphere rather than a disc: its distance bound is exact, see redundpost/machine/collision.py) -->
    <collision><origin xyz="-0.005 0 0" rpy="0 0 0"/><geometry><sphere radius="0.035"/></geometry></collision>
  </link>
  <link name="flange">
    <!-- small spindle: capsule r 0.035 m along the flange's z, its nose 0.09 m out; the last 60 mm to the
         TCP (tool 150 mm, kr10-rail.toml) is the cutter, not checked: it is meant to touch the part -->
    <collision><origin xyz="0 0 0.0275" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.055"/></geometry></collision>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.035"/></geometry></collision>
    <collision><origin xyz="0 0 0.055" rpy="0 0 0"/><geometry><sphere radius="0.035"/></geometry></collision>
  </link>

  <!-- E1: linear unit (KL 100-2 model, kroshu): along +x, 2.5 m/s. Stroke 3 m: machine setting. -->
  <joint name="rail_e1" type="prismatic">
    <parent link="world"/><child link="carriage"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.0" upper="3.0" velocity="2.5" effort="1e4"/>
  </joint>
  <!-- Carriage top -> KUKA $ROBROOT: 0.356 m (kroshu kl100_2_macro.xacro, joint rail-robot_base). -->
  <joint name="robot_mount" type="fixed">
    <parent link="carriage"/><child link="base_link"/>
    <origin xyz="0 0 0.356" rpy="0 0 0"/>
  </joint>
  <!-- A1..A6: kr10r1100sixx_macro.xacro (origins, axes, ranges, speeds 300/225/225/381/311/492 deg/s). -->
  <joint name="a1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="5.235987755982989" effort="1e3"/>
  </joint>
  <joint name="a2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.025 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.3161255787892263" upper="0.7853981633974483" velocity="3.9269908169872414" effort="1e3"/>
  </joint>
  <joint name="a3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0.56 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.722713633111154" velocity="3.9269908169872414" effort="1e3"/>
  </joint>
  <joint name="a4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-3.2288591161895095" upper="3.2288591161895095" velocity="6.649704450098396" effort="1e3"/>
  </joint>
  <joint name="a5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0.515 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="5.427973973702365" effort="1e3"/>
  </joint>
  <joint name="a6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0.08 0 0" rpy="0 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-6.1086523819801535" upper="6.1086523819801535" velocity="8.587019919812102" effort="1e3"/>
  </joint>
  <!-- KUKA $FLANGE: link_6 rotated by rpy (0, pi/2, 0), z out of the flange face. This is the
       ROS-I "tool0" transform (flange-tool0, rpy 0 90deg 0) of the same macro. -->
  <joint name="flange_fixed" type="fixed">
    <parent link="link_6"/><child link="flange"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
