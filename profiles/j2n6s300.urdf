<?xml version="1.0"?>
<!--
  Kinova JACO2 6-DOF, non-spherical 60-degree wrist, 3-finger hand (model j2n6s300), holding the
  hapex sensing tool, mounted on the mobile robot body.

  Written from the facts in docs/hardware.md section 2 (joint origins, axes and types of
  kinova-ros kinova_description j2n6s300.xacro; limits and speeds of the JACO2 specification).
  Every arm joint turns about its local z; the joint origin is applied first, then Rz(q). Joint
  values are the Kinova API angles in radians, with no offsets.

  Base frame (base_link): x forward, y left, z up; metres, radians.

  Collision geometry: one cylinder per link, along the segment between the link's joint axes,
  sized to enclose the real link shells and actuator housings (radii are envelopes, not CAD).
  hapex turns each cylinder into a capsule (same axis segment and radius, plus the profile's
  [arm] link_margin_m), so the collision model encloses each link with a few cm of margin.
  No visual meshes: hapex needs none.

  The sensing tool (handle, OptoForce sensor, stick) and the robot body box are written here
  with the default values of hapex/config.py ToolConfig and BodyConfig. hapex rewrites the
  elements marked "from the profile" from the profile's [tool] and [body] sections before it
  builds the model, so this file stays a valid URDF with the defaults.
-->
<robot name="j2n6s300">

  <!-- Arm base: the fixed link bolted to the robot; joint_1 sits on top of it. -->
  <link name="base_link">
    <collision>
      <origin xyz="0 0 0.078375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.050" length="0.15675"/></geometry>
    </collision>
  </link>

  <!-- Shoulder: from joint_1 (its frame has z pointing down) to the joint_2 axis. -->
  <link name="link_1">
    <collision>
      <origin xyz="0 0 -0.059375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.050" length="0.11875"/></geometry>
    </collision>
  </link>

  <!-- Upper arm: from the joint_2 axis to the joint_3 axis, 0.410 m along -y. -->
  <link name="link_2">
    <collision>
      <origin xyz="0 -0.205 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.410"/></geometry>
    </collision>
  </link>

  <!-- Forearm: from the joint_3 axis to the joint_4 actuator, 0.2073 m along +y. -->
  <link name="link_3">
    <collision>
      <origin xyz="0 0.10365 -0.0057" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.040" length="0.2073"/></geometry>
    </collision>
  </link>

  <!-- First wrist link: 0.0741 m along (0, -1/2, -sqrt(3)/2) to joint_5. -->
  <link name="link_4">
    <collision>
      <origin xyz="0 -0.018515 -0.03207" rpy="2.6179938779914944 0 0"/>
      <geometry><cylinder radius="0.040" length="0.0741"/></geometry>
    </collision>
  </link>

  <!-- Second wrist link: 0.0741 m along (0, -1/2, -sqrt(3)/2) to joint_6. -->
  <link name="link_5">
    <collision>
      <origin xyz="0 -0.018515 -0.03207" rpy="2.6179938779914944 0 0"/>
      <geometry><cylinder radius="0.040" length="0.0741"/></geometry>
    </collision>
  </link>

  <!-- Hand with the three fingers closed on the tool handle: 0.160 m along -z. -->
  <link name="link_6">
    <collision>
      <origin xyz="0 0 -0.080" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.160"/></geometry>
    </collision>
  </link>

  <link name="end_effector"/>

  <joint name="joint_1" type="continuous">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.15675" rpy="0 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="40" velocity="0.6283185307179586"/>
  </joint>

  <!-- 47..313 deg -->
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0.0016 -0.11875" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.8203047484373349" upper="5.462880558742252" effort="80"
           velocity="0.6283185307179586"/>
  </joint>

  <!-- 19..341 deg -->
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 -0.410 0" rpy="0 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.3316125578789226" upper="5.951572749300664" effort="40"
           velocity="0.6283185307179586"/>
  </joint>

  <joint name="joint_4" type="continuous">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0.2073 -0.0114" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" velocity="0.8377580409572781"/>
  </joint>

  <joint name="joint_5" type="continuous">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 -0.03703 -0.06414" rpy="1.0471975511965976 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" velocity="0.8377580409572781"/>
  </joint>

  <joint name="joint_6" type="continuous">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 -0.03703 -0.06414" rpy="1.0471975511965976 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" velocity="0.8377580409572781"/>
  </joint>

  <joint name="end_effector_joint" type="fixed">
    <parent link="link_6"/>
    <child link="end_effector"/>
    <origin xyz="0 0 -0.1600" rpy="3.141592653589793 0 1.5707963267948966"/>
  </joint>

  <!--
    The sensing tool, fixed to the end-effector frame, everything along its +z axis (out of the
    hand). From the profile's [tool]: the handle spans z = sensor_offset_m - handle_length_m ..
    sensor_offset_m; the sensor sits at z = sensor_offset_m; the stick runs from the sensor to
    the tip at z = sensor_offset_m + stick_length_m. tool_sensor and tool_tip have the
    end-effector orientation: z along the stick, pointing out.
  -->
  <link name="tool_handle">
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.1"/></geometry>
    </collision>
  </link>

  <link name="tool_sensor">
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.03"/></geometry>
    </collision>
  </link>

  <link name="tool_stick">
    <collision>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.3"/></geometry>
    </collision>
  </link>

  <link name="tool_tip"/>

  <joint name="tool_handle_joint" type="fixed">
    <parent link="end_effector"/>
    <child link="tool_handle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="tool_sensor_joint" type="fixed">
    <parent link="end_effector"/>
    <child link="tool_sensor"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>

  <joint name="tool_stick_joint" type="fixed">
    <parent link="tool_sensor"/>
    <child link="tool_stick"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="tool_tip_joint" type="fixed">
    <parent link="tool_sensor"/>
    <child link="tool_tip"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
  </joint>

  <!-- The mobile robot body, a box in the base frame (from the profile's [body]). -->
  <link name="robot_body">
    <collision>
      <origin xyz="-0.25 0 -0.185" rpy="0 0 0"/>
      <geometry><box size="0.9 0.6 0.33"/></geometry>
    </collision>
  </link>

  <joint name="robot_body_joint" type="fixed">
    <parent link="base_link"/>
    <child link="robot_body"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

</robot>
