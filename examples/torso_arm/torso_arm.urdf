<?xml version="1.0"?>
<!-- A mobile manipulator's torso lift and 7-joint arm, for calib_ros's 8-joint twin: a prismatic
     first joint, then revolute joints with alternating pitch and roll axes, the joint origins
     of a typical service robot of this kind (metres, radians). It is written for the twin,
     not copied from a maker; the hand point is the measured target. -->
<robot name="torso_arm">
  <link name="base_link"/>
  <link name="torso_lift_link"/>
  <link name="shoulder_pan_link"/>
  <link name="shoulder_lift_link"/>
  <link name="upperarm_roll_link"/>
  <link name="elbow_flex_link"/>
  <link name="forearm_roll_link"/>
  <link name="wrist_flex_link"/>
  <link name="wrist_roll_link"/>
  <link name="hand_point"/>
  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/><child link="torso_lift_link"/>
    <origin xyz="-0.086875 0 0.37743" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.38615" effort="450" velocity="0.1"/>
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/><child link="shoulder_pan_link"/>
    <origin xyz="0.119525 0 0.34858" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.6056" upper="1.6056" effort="33.82" velocity="1.256"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_pan_link"/><child link="shoulder_lift_link"/>
    <origin xyz="0.117 0 0.06" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.221" upper="1.518" effort="131.76" velocity="1.454"/>
  </joint>
  <joint name="upperarm_roll_joint" type="revolute">
    <parent link="shoulder_lift_link"/><child link="upperarm_roll_link"/>
    <origin xyz="0.219 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="76.94" velocity="1.571"/>
  </joint>
  <joint name="elbow_flex_joint" type="revolute">
    <parent link="upperarm_roll_link"/><child link="elbow_flex_link"/>
    <origin xyz="0.133 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.251" upper="2.251" effort="66.18" velocity="1.521"/>
  </joint>
  <joint name="forearm_roll_joint" type="revolute">
    <parent link="elbow_flex_link"/><child link="forearm_roll_link"/>
    <origin xyz="0.197 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="29.35" velocity="1.571"/>
  </joint>
  <joint name="wrist_flex_joint" type="revolute">
    <parent link="forearm_roll_link"/><child link="wrist_flex_link"/>
    <origin xyz="0.1245 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.16" upper="2.16" effort="25.7" velocity="2.268"/>
  </joint>
  <joint name="wrist_roll_joint" type="revolute">
    <parent link="wrist_flex_link"/><child link="wrist_roll_link"/>
    <origin xyz="0.1385 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="7.36" velocity="2.268"/>
  </joint>
  <joint name="hand_point_joint" type="fixed">
    <parent link="wrist_roll_link"/><child link="hand_point"/>
    <origin xyz="0.16645 0 0" rpy="0 0 0"/>
  </joint>
</robot>
