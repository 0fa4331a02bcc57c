<?xml version="1.0"?>
<!-- A rod hanging from a motorised pivot: theta = 0 hangs down, rotation about y. -->
<robot name="pendulum">
  <link name="world"/>
  <link name="rod">
    <inertial>
      <origin xyz="0 0 -0.4" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0267" iyy="0.0267" izz="0.0004" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual><geometry><mesh filename="package://pendulum/meshes/rod.stl"/></geometry></visual>
  </link>
  <joint name="theta" type="continuous">
    <parent link="world"/>
    <child link="rod"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="5.0" velocity="20.0"/>
    <dynamics damping="0.02" friction="0.0"/>
  </joint>
  <transmission name="theta_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="theta"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="theta_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
