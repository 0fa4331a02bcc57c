<?xml version="1.0"?>
<!-- Furuta (rotary) pendulum: an arm turned about the vertical by a motor, a pendulum swinging
     in the plane normal to the arm.  The pendulum's joint frame is rotated by rpy so that its
     axis z points along the arm; the inertials have rotated principal frames. -->
<robot name="furuta">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <origin xyz="0.08 0.0 0.01" rpy="0 1.5707963267948966 0.2"/>
      <mass value="0.3"/>
      <inertia ixx="0.00065" iyy="0.00065" izz="0.00002" ixy="0.00001" ixz="0" iyz="0.000005"/>
    </inertial>
  </link>
  <link name="pendulum">
    <inertial>
      <origin xyz="0 0.12 0.005" rpy="0.3 -0.2 0.5"/>
      <mass value="0.1"/>
      <inertia ixx="0.00048" iyy="0.00001" izz="0.00048" ixy="0.000002" ixz="0.000001" iyz="0"/>
    </inertial>
  </link>
  <joint name="alpha" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="1.5" velocity="30"/>
    <dynamics damping="0.0005"/>
  </joint>
  <joint name="beta" type="continuous">
    <parent link="arm"/>
    <child link="pendulum"/>
    <origin xyz="0.16 0 0.02" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.00002"/>
  </joint>
  <transmission name="arm_motor">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="alpha"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
