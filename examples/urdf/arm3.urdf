<?xml version="1.0"?>
<!-- A three-joint arm with offsets: a waist about z, a shoulder and an elbow about y, the elbow
     offset sideways, its axis tilted, and a tool rigidly attached by a fixed joint. -->
<robot name="arm3">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.08"/>
      <mass value="2.0"/>
      <inertia ixx="0.006" iyy="0.006" izz="0.004" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.02 0.01 0.15" rpy="0.1 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.012" iyy="0.011" izz="0.002" ixy="0.0002" ixz="-0.0004" iyz="0.0001"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.12"/>
      <mass value="0.8"/>
      <inertia ixx="0.004" iyy="0.004" izz="0.0006" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="tool">
    <inertial>
      <origin xyz="0 0 0.02"/>
      <mass value="0.3"/>
      <inertia ixx="0.0002" iyy="0.0002" izz="0.0001" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="waist" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.05"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="20" velocity="3"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.03 0 0.16" rpy="0 0 0.1"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="30" velocity="3"/>
    <dynamics damping="0.05"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0.05 0.3" rpy="0.05 0 0"/>
    <axis xyz="0 0.96 0.28"/>
    <limit lower="-2.5" upper="2.5" effort="12" velocity="4"/>
    <dynamics damping="0.02"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0 0 0.25" rpy="0 0.3 0"/>
  </joint>
  <transmission name="t_waist">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="waist"/>
    <actuator name="m_waist"><mechanicalReduction>50</mechanicalReduction></actuator>
  </transmission>
  <transmission name="t_shoulder">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"/>
    <actuator name="m_shoulder"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="t_elbow" type="transmission_interface/SimpleTransmission">
    <joint name="elbow"/>
    <actuator name="m_elbow"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
</robot>
