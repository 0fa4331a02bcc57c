<?xml version="1.0"?>
<!-- A cart on a rail (x, along the world x axis) carrying a pole (theta about y, 0 upright). -->
<robot name="cart-pole-urdf">
  <link name="rail"/>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.02" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0408" iyy="0.0408" izz="0.0002" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="x" type="prismatic">
    <parent link="rail"/>
    <child link="cart"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="40" velocity="5"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="theta" type="continuous">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0.05"/>
    <axis xyz="0 1 0"/>
  </joint>
  <transmission name="cart_drive">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="x"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="belt_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
