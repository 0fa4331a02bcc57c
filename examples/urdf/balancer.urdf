<?xml version="1.0"?>
<!-- A two-wheeled balancer (the thesis's Segbot).  The root link is the axle, a massless frame
     that the overlay balancer.usmc.toml places on the ground (X, Y, wheel radius R, heading phi);
     the wheels turn about the axle, the body pitches about it (theta = 0 upright). -->
<robot name="balancer">
  <link name="axle"/>
  <link name="wheel_r">
    <inertial>
      <mass value="0.25"/>
      <inertia ixx="0.00064516" iyy="0.00129032" izz="0.00064516" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="wheel_l">
    <inertial>
      <mass value="0.25"/>
      <inertia ixx="0.00064516" iyy="0.00129032" izz="0.00064516" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="body">
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="1.0"/>
      <inertia ixx="0.0094" iyy="0.0079" izz="0.0023" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="psi_r" type="continuous">
    <parent link="axle"/>
    <child link="wheel_r"/>
    <origin xyz="0 -0.075 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="psi_l" type="continuous">
    <parent link="axle"/>
    <child link="wheel_l"/>
    <origin xyz="0 0.075 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="theta" type="continuous">
    <parent link="axle"/>
    <child link="body"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
