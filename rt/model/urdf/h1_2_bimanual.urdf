<?xml version="1.0"?>
<!-- bdg model of the Unitree H1-2 upper body (torso, two 7-DoF arms) with two Inspire RH56DFTP hands.
     Written for this project from the facts of Unitree's h1_2_with_FTP_hand.urdf (unitree_ros, BSD-3-Clause):
     joint origins, axes, limits, mimic ratios and link inertials. Geometry is our own: every link is one box
     (the bounding box of the vendor part), which is what the simulator collides and the camera sees.
     Tactile pads (*_force_sensor_*) are thin boxes; the simulator maps their contacts onto taxel grids.
     The torso is the root: the legs and pelvis are not modelled (the robot stands; arms work in the torso frame). -->
<robot name="bdg_h1_2_bimanual">
  <link name="torso_link">
    <inertial>
      <origin xyz="0.000489 0.002797 0.20484" rpy="0 0 0"/>
      <mass value="23.789"/>
      <inertia ixx="0.4873" ixy="-0.00053763" ixz="0.0020276" iyy="0.40963" iyz="-0.00074582" izz="0.12785"/>
    </inertial>
    <visual>
      <origin xyz="0.0261 0.0000 0.3789" rpy="0 0 0"/>
      <geometry><box size="0.1982 0.3180 0.7618"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0261 0.0000 0.3789" rpy="0 0 0"/>
      <geometry><box size="0.1982 0.3180 0.7618"/></geometry>
    </collision>
  </link>
  <link name="left_shoulder_pitch_link">
    <inertial>
      <origin xyz="0.003053 0.06042 -0.0059" rpy="0 0 0"/>
      <mass value="1.327"/>
      <inertia ixx="0.00058661" ixy="-2.0157E-05" ixz="2.985E-06" iyy="0.0003989" iyz="2.238E-05" izz="0.00052936"/>
    </inertial>
    <visual>
      <origin xyz="-0.0028 0.0507 -0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0744 0.1145 0.0920"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0028 0.0507 -0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0744 0.1145 0.0920"/></geometry>
    </collision>
  </link>
  <link name="left_shoulder_roll_link">
    <inertial>
      <origin xyz="-0.030932 -1E-06 -0.10609" rpy="0 0 0"/>
      <mass value="1.393"/>
      <inertia ixx="0.0018408" ixy="3.98E-07" ixz="-0.00048324" iyy="0.001934638" iyz="1.61E-07" izz="0.000617733"/>
    </inertial>
    <visual>
      <origin xyz="-0.0340 0.0000 -0.0508" rpy="0 0 0"/>
      <geometry><box size="0.0920 0.0920 0.1896"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0340 0.0000 -0.0508" rpy="0 0 0"/>
      <geometry><box size="0.0920 0.0920 0.1896"/></geometry>
    </collision>
  </link>
  <link name="left_shoulder_yaw_link">
    <inertial>
      <origin xyz="0.004583 0.001128 -0.001128" rpy="0 0 0"/>
      <mass value="1.505"/>
      <inertia ixx="0.004199" ixy="-1.7786E-05" ixz="0.00018372" iyy="0.0043139" iyz="9.278E-05" izz="0.00065755"/>
    </inertial>
    <visual>
      <origin xyz="0.0062 -0.0000 -0.1125" rpy="0 0 0"/>
      <geometry><box size="0.0920 0.0800 0.2310"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0062 -0.0000 -0.1125" rpy="0 0 0"/>
      <geometry><box size="0.0920 0.0800 0.2310"/></geometry>
    </collision>
  </link>
  <link name="left_elbow_link">
    <inertial>
      <origin xyz="0.077092 -0.028751 -0.009714" rpy="0 0 0"/>
      <mass value="0.691"/>
      <inertia ixx="0.000318491" ixy="0.000224554" ixz="6.62076E-05" iyy="0.000861224" iyz="-2.3329E-05" izz="0.000897899"/>
    </inertial>
    <visual>
      <origin xyz="0.0399 -0.0294 -0.0000" rpy="0 0 0"/>
      <geometry><box size="0.1675 0.0730 0.0880"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0399 -0.0294 -0.0000" rpy="0 0 0"/>
      <geometry><box size="0.1675 0.0730 0.0880"/></geometry>
    </collision>
  </link>
  <link name="left_wrist_roll_link">
    <inertial>
      <origin xyz="0.035281 -0.002320 0.000337" rpy="0 0 0"/>
      <mass value="0.683"/>
      <inertia ixx="0.000313275" ixy="0.000016521" ixz="-0.000002501" iyy="0.000310412" iyz="0.000005435" izz="0.000345998"/>
    </inertial>
    <visual>
      <origin xyz="0.0500 -0.0008 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.1000 0.0716 0.0660"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0500 -0.0008 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.1000 0.0716 0.0660"/></geometry>
    </collision>
  </link>
  <link name="left_wrist_pitch_link">
    <inertial>
      <origin xyz="0.020395 0.000036 -0.002973" rpy="0 0 0"/>
      <mass value="0.484"/>
      <inertia ixx="0.000071364" ixy="0.000000308" ixz="0.000001485" iyy="0.000069915" iyz="-0.000000088" izz="0.000070702"/>
    </inertial>
    <visual>
      <origin xyz="0.0200 0.0000 0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0660 0.0700 0.0607"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0200 0.0000 0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0660 0.0700 0.0607"/></geometry>
    </collision>
  </link>
  <link name="left_wrist_yaw_link">
    <inertial>
      <origin xyz="0.027967 0.000096 0.000739" rpy="0 0 0"/>
      <mass value="0.124"/>
      <inertia ixx="137.3e-6" ixy="-0.171e-6" ixz="2.942e-6" iyy="169.998e-6" iyz="-0.025e-6" izz="84.808e-6"/>
    </inertial>
    <visual>
      <origin xyz="0.0215 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.0830 0.0560 0.0850"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0215 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.0830 0.0560 0.0850"/></geometry>
    </collision>
  </link>
  <link name="right_shoulder_pitch_link">
    <inertial>
      <origin xyz="0.003053 -0.06042 -0.0059" rpy="0 0 0"/>
      <mass value="1.327"/>
      <inertia ixx="0.00058661" ixy="2.0157E-05" ixz="2.985E-06" iyy="0.0003989" iyz="-2.238E-05" izz="0.00052936"/>
    </inertial>
    <visual>
      <origin xyz="-0.0028 -0.0507 -0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0744 0.1145 0.0920"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0028 -0.0507 -0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0744 0.1145 0.0920"/></geometry>
    </collision>
  </link>
  <link name="right_shoulder_roll_link">
    <inertial>
      <origin xyz="-0.030932 1E-06 -0.10609" rpy="0 0 0"/>
      <mass value="1.393"/>
      <inertia ixx="0.0018408" ixy="-3.98E-07" ixz="-0.00048324" iyy="0.001934638" iyz="-1.61E-07" izz="0.000617733"/>
    </inertial>
    <visual>
      <origin xyz="-0.0340 -0.0000 -0.0508" rpy="0 0 0"/>
      <geometry><box size="0.0920 0.0920 0.1896"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0340 -0.0000 -0.0508" rpy="0 0 0"/>
      <geometry><box size="0.0920 0.0920 0.1896"/></geometry>
    </collision>
  </link>
  <link name="right_shoulder_yaw_link">
    <inertial>
      <origin xyz="0.004583 -0.001128 -0.001128" rpy="0 0 0"/>
      <mass value="1.505"/>
      <inertia ixx="0.004199" ixy="1.7786E-05" ixz="0.00018372" iyy="0.0043139" iyz="-9.278E-05" izz="0.00065755"/>
    </inertial>
    <visual>
      <origin xyz="0.0062 0.0000 -0.1125" rpy="0 0 0"/>
      <geometry><box size="0.0920 0.0800 0.2310"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0062 0.0000 -0.1125" rpy="0 0 0"/>
      <geometry><box size="0.0920 0.0800 0.2310"/></geometry>
    </collision>
  </link>
  <link name="right_elbow_link">
    <inertial>
      <origin xyz="0.077092 0.028751 -0.009714" rpy="0 0 0"/>
      <mass value="0.691"/>
      <inertia ixx="0.000318491" ixy="-0.000224554" ixz="6.62076E-05" iyy="0.000861224" iyz="2.3329E-05" izz="0.000897899"/>
    </inertial>
    <visual>
      <origin xyz="0.0399 0.0294 -0.0000" rpy="0 0 0"/>
      <geometry><box size="0.1675 0.0730 0.0880"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0399 0.0294 -0.0000" rpy="0 0 0"/>
      <geometry><box size="0.1675 0.0730 0.0880"/></geometry>
    </collision>
  </link>
  <link name="right_wrist_roll_link">
    <inertial>
      <origin xyz="0.035281 -0.002320 0.000337" rpy="0 0 0"/>
      <mass value="0.683"/>
      <inertia ixx="0.000313275" ixy="0.000016521" ixz="-0.000002501" iyy="0.000310412" iyz="0.000005435" izz="0.000345998"/>
    </inertial>
    <visual>
      <origin xyz="0.0500 0.0008 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.1000 0.0716 0.0660"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0500 0.0008 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.1000 0.0716 0.0660"/></geometry>
    </collision>
  </link>
  <link name="right_wrist_pitch_link">
    <inertial>
      <origin xyz="0.020395 0.000036 -0.002973" rpy="0 0 0"/>
      <mass value="0.484"/>
      <inertia ixx="0.000071364" ixy="0.000000308" ixz="0.000001485" iyy="0.000069915" iyz="-0.000000088" izz="0.000070702"/>
    </inertial>
    <visual>
      <origin xyz="0.0200 0.0000 0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0660 0.0700 0.0607"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0200 0.0000 0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0660 0.0700 0.0607"/></geometry>
    </collision>
  </link>
  <link name="right_wrist_yaw_link">
    <inertial>
      <origin xyz="0.027967 -0.000096 0.000739" rpy="0 0 0"/>
      <mass value="0.124"/>
      <inertia ixx="137.3e-6" ixy="0.171e-6" ixz="2.942e-6" iyy="169.998e-6" iyz="0.025e-6" izz="84.808e-6"/>
    </inertial>
    <visual>
      <origin xyz="0.0215 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.0830 0.0560 0.0850"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0215 0.0000 0.0000" rpy="0 0 0"/>
      <geometry><box size="0.0830 0.0560 0.0850"/></geometry>
    </collision>
  </link>
  <link name="camera_link">
  </link>
  <link name="left_base_link">
    <inertial>
      <origin xyz="-0.000129826516506615 -0.00373209820390109 0.0826860453890524" rpy="0 0 0"/>
      <mass value="3.02266"/>
      <inertia ixx="0.000221307823686699" ixy="1.16490748163886E-06" ixz="-5.80325306205011E-07" iyy="0.00026513454780435" iyz="1.55187520961687E-05" izz="0.000132311385681939"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 -0.0123 0.0805" rpy="0 0 0"/>
      <geometry><box size="0.0893 0.0455 0.1610"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 -0.0123 0.0805" rpy="0 0 0"/>
      <geometry><box size="0.0893 0.0455 0.1610"/></geometry>
    </collision>
  </link>
  <link name="left_palm_force_sensor">
    <inertial>
      <origin xyz="-0.000120093335198468 0.000717297413647363 -0.000692889069965119" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.79237847416137E-07" ixy="-3.62335250998281E-10" ixz="2.06838829668637E-10" iyy="5.01887324843558E-07" iyz="-4.23537057624967E-10" izz="6.80017237748533E-07"/>
    </inertial>
    <visual>
      <origin xyz="-0.0001 0.0006 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0500 0.0301 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0001 0.0006 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0500 0.0301 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_thumb_1">
    <inertial>
      <origin xyz="0.000892587008927997 0.000344904925262568 0.00159994421521059" rpy="0 0 0"/>
      <mass value="0.00746"/>
      <inertia ixx="1.2983519872666E-07" ixy="5.71160209319418E-09" ixz="-1.48758983716317E-08" iyy="1.11222049064813E-07" iyz="-2.10520897820255E-09" izz="7.03400599726425E-08"/>
    </inertial>
    <visual>
      <origin xyz="0.0040 0.0012 0.0003" rpy="0 0 0"/>
      <geometry><box size="0.0212 0.0202 0.0307"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0040 0.0012 0.0003" rpy="0 0 0"/>
      <geometry><box size="0.0212 0.0202 0.0307"/></geometry>
    </collision>
  </link>
  <link name="left_thumb_2">
    <inertial>
      <origin xyz="-0.0138338557330702 0.0119064253484683 -0.00884568682807551" rpy="0 0 0"/>
      <mass value="0.04264"/>
      <inertia ixx="1.06992620749386E-06" ixy="7.73895281587509E-08" ixz="-1.82300078409443E-09" iyy="9.94179895508654E-07" iyz="-2.14768595156751E-09" izz="1.3509537005286E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0151 0.0113 -0.0089" rpy="0 0 0"/>
      <geometry><box size="0.0457 0.0405 0.0217"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0151 0.0113 -0.0089" rpy="0 0 0"/>
      <geometry><box size="0.0457 0.0405 0.0217"/></geometry>
    </collision>
  </link>
  <link name="left_thumb_force_sensor_1">
    <inertial>
      <origin xyz="1.66858232989106E-05 -1.15630711571557E-05 -0.00107124647646149" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="9.01122065715071E-09" ixy="2.06673401316216E-14" ixz="-2.31198472922296E-12" iyy="4.94557964402789E-09" iyz="-1.1789230357668E-11" izz="1.35651342806704E-08"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 -0.0000 -0.0010" rpy="0 0 0"/>
      <geometry><box size="0.0117 0.0158 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 -0.0000 -0.0010" rpy="0 0 0"/>
      <geometry><box size="0.0117 0.0158 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_thumb_3">
    <inertial>
      <origin xyz="-0.0108800191783186 0.00425952831010942 -0.0076501712330704" rpy="0 0 0"/>
      <mass value="0.01501"/>
      <inertia ixx="5.19553148414743E-07" ixy="1.00409055606659E-07" ixz="-1.22260512341586E-10" iyy="5.03386725498716E-07" iyz="2.62527191934887E-11" izz="5.33624332749317E-07"/>
    </inertial>
    <visual>
      <origin xyz="-0.0095 0.0034 -0.0077" rpy="0 0 0"/>
      <geometry><box size="0.0377 0.0316 0.0208"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0095 0.0034 -0.0077" rpy="0 0 0"/>
      <geometry><box size="0.0377 0.0316 0.0208"/></geometry>
    </collision>
  </link>
  <link name="left_thumb_force_sensor_2">
    <inertial>
      <origin xyz="2.43332410831479E-05 -5.44992472824302E-05 -0.00109137310434532" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.34748296277895E-10" ixy="3.77358736112024E-14" ixz="-3.52273723202259E-13" iyy="3.35821649138781E-10" iyz="-1.08964939417375E-12" izz="5.88578470286886E-10"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 -0.0000 -0.0010" rpy="0 0 0"/>
      <geometry><box size="0.0063 0.0062 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 -0.0000 -0.0010" rpy="0 0 0"/>
      <geometry><box size="0.0063 0.0062 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_thumb_4">
    <inertial>
      <origin xyz="-0.0163213563394194 0.00521928641987035 -0.00735104436106706" rpy="0 0 0"/>
      <mass value="0.00972"/>
      <inertia ixx="5.94897206401284E-07" ixy="2.54251361887254E-07" ixz="5.54085992162471E-11" iyy="7.79202349429445E-07" iyz="8.89651119807489E-11" izz="8.99824190088835E-07"/>
    </inertial>
    <visual>
      <origin xyz="-0.0153 0.0039 -0.0074" rpy="0 0 0"/>
      <geometry><box size="0.0374 0.0315 0.0204"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0153 0.0039 -0.0074" rpy="0 0 0"/>
      <geometry><box size="0.0374 0.0315 0.0204"/></geometry>
    </collision>
  </link>
  <link name="left_thumb_force_sensor_3">
    <inertial>
      <origin xyz="-1.23189696923445E-05 0.000195538975680837 -0.000792005365136905" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="5.41173490291494E-09" ixy="-4.87700447907193E-13" ixz="6.30024679424638E-13" iyy="2.55896079923591E-09" iyz="-3.82351468308955E-11" izz="7.82764624814665E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0105 0.0152 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0105 0.0152 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_thumb_force_sensor_4">
    <inertial>
      <origin xyz="-8.78777579448042E-07 -0.000270130629645191 -0.00100448285176212" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="8.13578898809676E-11" ixy="-2.5551631994433E-14" ixz="-2.01520896001797E-14" iyy="1.70778531226233E-10" iyz="3.77224272937059E-12" izz="2.11644262323665E-10"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 -0.0002 -0.0008" rpy="0 0 0"/>
      <geometry><box size="0.0060 0.0039 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 -0.0002 -0.0008" rpy="0 0 0"/>
      <geometry><box size="0.0060 0.0039 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_index_1">
    <inertial>
      <origin xyz="-0.00219464981659673 0.0127400599495518 0.00664960432625117" rpy="0 0 0"/>
      <mass value="0.02841"/>
      <inertia ixx="1.13152958548118E-06" ixy="7.34320814628761E-08" ixz="-7.01592854910693E-12" iyy="5.50274101364838E-07" iyz="-5.17537867778651E-11" izz="1.17474430240968E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0019 0.0122 0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0019 0.0122 0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </collision>
  </link>
  <link name="left_index_force_sensor_1">
    <inertial>
      <origin xyz="-4.39980862962375E-06 0.000116492429592427 -0.000567426247601172" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.38062498899254E-09" ixy="5.06878020530947E-11" ixz="2.18895973514027E-13" iyy="1.96425205496783E-09" iyz="-5.52626408641062E-12" izz="5.28129594144099E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0114 0.0147 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0114 0.0147 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_index_2">
    <inertial>
      <origin xyz="0.000533233960149537 0.0253408354610482 0.00609265194430511" rpy="0 0 0"/>
      <mass value="0.01218"/>
      <inertia ixx="2.11152230822014E-06" ixy="3.78378590330555E-07" ixz="4.18043982623951E-10" iyy="3.70467679203513E-07" iyz="-2.78705792669554E-09" izz="2.14356971717263E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0001 0.0226 0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0231 0.0621 0.0168"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0001 0.0226 0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0231 0.0621 0.0168"/></geometry>
    </collision>
  </link>
  <link name="left_index_force_sensor_2">
    <inertial>
      <origin xyz="-3.92383751107728E-06 0.000206469730308023 -0.000722888601662641" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="4.7987768166369E-09" ixy="8.64189585169657E-11" ixz="1.5042180282212E-12" iyy="2.43957953886802E-09" iyz="-3.05164404848786E-11" izz="7.12568463704975E-09"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0112 0.0156 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0112 0.0156 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_index_force_sensor_3">
    <inertial>
      <origin xyz="2.48712002496876E-05 -0.000345284176963695 -0.00133798867886123" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.31976081706364E-10" ixy="-5.65097989610319E-12" ixz="-7.80109914730126E-13" iyy="2.53434470713008E-10" iyz="9.12174625129574E-12" izz="2.80536896961268E-10"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 -0.0002 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0062 0.0041 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 -0.0002 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0062 0.0041 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_middle_1">
    <inertial>
      <origin xyz="-0.00219464961590674 0.0127400600036114 0.00664960428412462" rpy="0 0 0"/>
      <mass value="0.02841"/>
      <inertia ixx="1.13152961123076E-06" ixy="7.34320803088484E-08" ixz="-7.00900732439941E-12" iyy="5.50274106824469E-07" iyz="-5.1746667485507E-11" izz="1.17474433485984E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0019 0.0122 0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0019 0.0122 0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </collision>
  </link>
  <link name="left_middle_force_sensor_1">
    <inertial>
      <origin xyz="-2.38805233421235E-07 0.00011657525419928 -0.00056742615707274" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.3824362190208E-09" ixy="2.84614711222461E-14" ixz="2.15581663153013E-14" iyy="1.96244127906411E-09" iyz="-5.53035966625832E-12" izz="5.28129636598898E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0109 0.0143 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0109 0.0143 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_middle_2">
    <inertial>
      <origin xyz="-9.24135364655104E-05 0.0270345152816558 0.00610059049321496" rpy="0 0 0"/>
      <mass value="0.01561"/>
      <inertia ixx="2.58658045501346E-06" ixy="4.53262710230316E-07" ixz="5.55107506223743E-12" iyy="4.10327347278853E-07" iyz="-8.43741266162475E-12" izz="2.62954290013629E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0008 0.0244 0.0061" rpy="0 0 0"/>
      <geometry><box size="0.0237 0.0656 0.0168"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0008 0.0244 0.0061" rpy="0 0 0"/>
      <geometry><box size="0.0237 0.0656 0.0168"/></geometry>
    </collision>
  </link>
  <link name="left_middle_force_sensor_2">
    <inertial>
      <origin xyz="6.77351601335863E-07 2.94313228783732E-05 -0.000722425776846891" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="5.04148765936938E-09" ixy="1.87053180733141E-13" ixz="-1.92198399914336E-14" iyy="2.56777987860697E-09" iyz="3.47150599586572E-12" izz="7.49457837348363E-09"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0001 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0108 0.0154 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0001 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0108 0.0154 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_middle_force_sensor_3">
    <inertial>
      <origin xyz="-8.06940798625533E-08 -0.000365444698807449 -0.0012768401530425" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.27227716200634E-10" ixy="-8.96643675852261E-15" ixz="-8.77104798931372E-15" iyy="2.43691020872239E-10" iyz="7.61276541489738E-12" izz="2.75875028961867E-10"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 -0.0003 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0060 0.0039 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 -0.0003 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0060 0.0039 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_ring_1">
    <inertial>
      <origin xyz="-0.0021946507104972 0.0127400598730178 0.00664960488600091" rpy="0 0 0"/>
      <mass value="0.02841"/>
      <inertia ixx="1.13152930818392E-06" ixy="7.34320393902882E-08" ixz="-7.09830398426667E-12" iyy="5.5027409300137E-07" iyz="-5.18112001740641E-11" izz="1.17474396570232E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0019 0.0122 0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0019 0.0122 0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </collision>
  </link>
  <link name="left_ring_force_sensor_1">
    <inertial>
      <origin xyz="6.00203522563292E-06 0.000116421389792051 -0.000567426346187727" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.37837011170993E-09" ixy="-7.58787529691318E-11" ixz="-2.74580424569921E-13" iyy="1.96650618264834E-09" iyz="-5.5239313808051E-12" izz="5.28129521919661E-09"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0116 0.0148 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0116 0.0148 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_ring_2">
    <inertial>
      <origin xyz="0.000533229899902066 0.0253408208152093 0.00609266034565059" rpy="0 0 0"/>
      <mass value="0.01281"/>
      <inertia ixx="2.1115233491356E-06" ixy="3.78378772885265E-07" ixz="4.17646101514074E-10" iyy="3.70467946466243E-07" iyz="-2.78928238418106E-09" izz="2.14357084931758E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0001 0.0226 0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0231 0.0621 0.0168"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0001 0.0226 0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0231 0.0621 0.0168"/></geometry>
    </collision>
  </link>
  <link name="left_ring_force_sensor_2">
    <inertial>
      <origin xyz="1.52347834254662E-05 0.000205944196161212 -0.000722888366336771" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="4.79445247032036E-09" ixy="-1.3285644247951E-10" ixz="-1.33138092915199E-12" iyy="2.4439035683217E-09" iyz="-3.05245097947678E-11" izz="7.12568419691745E-09"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0115 0.0158 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0115 0.0158 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_ring_force_sensor_3">
    <inertial>
      <origin xyz="-1.45503931299751E-05 -0.000345866634044262 -0.00133798468297447" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.32269553548932E-10" ixy="8.21009755146655E-12" ixz="2.62881721966879E-13" iyy="2.53144226946973E-10" iyz="9.1509694836668E-12" izz="2.80539791710119E-10"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 -0.0002 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0062 0.0043 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 -0.0002 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0062 0.0043 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_little_1">
    <inertial>
      <origin xyz="-0.00219465215954852 0.0127400596467728 0.00664960556534563" rpy="0 0 0"/>
      <mass value="0.02841"/>
      <inertia ixx="1.13152896112829E-06" ixy="7.34320008846131E-08" ixz="-7.19963310286909E-12" iyy="5.50274069155466E-07" iyz="-5.18880133640373E-11" izz="1.17474354144948E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0019 0.0122 0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0019 0.0122 0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </collision>
  </link>
  <link name="left_little_force_sensor_1">
    <inertial>
      <origin xyz="1.22242688521124E-05 0.00011593285335415 -0.000567426208209446" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.36621610386636E-09" ixy="-1.50896082439178E-10" ixz="-5.69773688179133E-13" iyy="1.97866156369579E-09" iyz="-5.50105752380674E-12" izz="5.28129655313466E-09"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0123 0.0154 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0123 0.0154 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_little_2">
    <inertial>
      <origin xyz="0.00142964313557047 0.0206393899153543 0.00609979950240341" rpy="0 0 0"/>
      <mass value="0.00957"/>
      <inertia ixx="1.14691427718982E-06" ixy="2.22236329962831E-07" ixz="-2.32987903099089E-11" iyy="2.66171126920969E-07" iyz="2.77893420116946E-11" izz="1.15054232943374E-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0010 0.0176 0.0061" rpy="0 0 0"/>
      <geometry><box size="0.0211 0.0522 0.0167"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0010 0.0176 0.0061" rpy="0 0 0"/>
      <geometry><box size="0.0211 0.0522 0.0167"/></geometry>
    </collision>
  </link>
  <link name="left_little_force_sensor_2">
    <inertial>
      <origin xyz="-1.80617029852947E-05 -0.000118388090627967 -0.000773722865239856" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="5.36044739120519E-09" ixy="-2.90383767214614E-10" ixz="4.21250470372021E-12" iyy="2.78880843363446E-09" iyz="3.60559683863613E-11" izz="8.00957473963534E-09"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0124 0.0165 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0124 0.0165 0.0030"/></geometry>
    </collision>
  </link>
  <link name="left_little_force_sensor_3">
    <inertial>
      <origin xyz="-6.37037929382966E-05 -0.000437210532086563 -0.00112816117341033" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.11591596284104E-10" ixy="1.4892328691308E-11" ixz="1.18294492342107E-12" iyy="2.17206534672885E-10" iyz="8.0788357087695E-12" izz="2.52052305204087E-10"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 -0.0003 -0.0009" rpy="0 0 0"/>
      <geometry><box size="0.0065 0.0047 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 -0.0003 -0.0009" rpy="0 0 0"/>
      <geometry><box size="0.0065 0.0047 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_base_link">
    <inertial>
      <origin xyz="4.56066702604653E-05 -0.003106244650993 0.0721752784828355" rpy="0 0 0"/>
      <mass value="3.02266"/>
      <inertia ixx="0.000238088630601122" ixy="-1.16726665812887E-06" ixz="5.77609124558337E-07" iyy="0.00028210406583092" iyz="1.55368683899448E-05" izz="0.000154836898082308"/>
    </inertial>
    <!-- vendor mesh of this part is absent: mirror of left_base_link -->
    <visual>
      <origin xyz="-0.0000 -0.0123 0.0805" rpy="0 0 0"/>
      <geometry><box size="0.0893 0.0455 0.1610"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 -0.0123 0.0805" rpy="0 0 0"/>
      <geometry><box size="0.0893 0.0455 0.1610"/></geometry>
    </collision>
  </link>
  <link name="right_palm_force_sensor">
    <inertial>
      <origin xyz="0.000120426871221421 0.000717269582936034 -0.0006928935004962" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.792409847502E-07" ixy="3.5297874278755E-10" ixz="-2.06007907879908E-10" iyy="5.01925280756008E-07" iyz="-4.23310809567535E-10" izz="6.80058307355101E-07"/>
    </inertial>
    <visual>
      <origin xyz="0.0001 0.0006 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0500 0.0301 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0001 0.0006 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0500 0.0301 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_thumb_1">
    <inertial>
      <origin xyz="-0.000892586815740379 0.000344905600937098 0.00159994421661698" rpy="0 0 0"/>
      <mass value="0.00746"/>
      <inertia ixx="1.29835194524364E-07" ixy="-5.71160730713237E-09" ixz="1.48758957374632E-08" iyy="1.11222050936534E-07" iyz="-2.10521827472609E-09" izz="7.03400601569091E-08"/>
    </inertial>
    <visual>
      <origin xyz="-0.0040 0.0012 0.0003" rpy="0 0 0"/>
      <geometry><box size="0.0212 0.0202 0.0307"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0040 0.0012 0.0003" rpy="0 0 0"/>
      <geometry><box size="0.0212 0.0202 0.0307"/></geometry>
    </collision>
  </link>
  <link name="right_thumb_2">
    <inertial>
      <origin xyz="0.0138310184561186 0.0119153040965892 -0.0066040787609158" rpy="0 0 0"/>
      <mass value="0.04264"/>
      <inertia ixx="1.07086820134242E-06" ixy="-7.72811128729268E-08" ixz="1.6492356088499E-09" iyy="9.9489890406106E-07" iyz="-1.72519450001931E-09" izz="1.35184010899012E-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0151 0.0113 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0457 0.0405 0.0217"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0151 0.0113 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0457 0.0405 0.0217"/></geometry>
    </collision>
  </link>
  <link name="right_thumb_3">
    <inertial>
      <origin xyz="0.0108798353899717 0.0042597051968735 -0.00764637401672714" rpy="0 0 0"/>
      <mass value="0.01501"/>
      <inertia ixx="5.19560132472211E-07" ixy="-1.00415069131876E-07" ixz="-9.80140512897539E-11" iyy="5.03378983794322E-07" iyz="-1.59532488112783E-10" izz="5.33618730069293E-07"/>
    </inertial>
    <visual>
      <origin xyz="0.0095 0.0034 -0.0076" rpy="0 0 0"/>
      <geometry><box size="0.0377 0.0316 0.0208"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0095 0.0034 -0.0076" rpy="0 0 0"/>
      <geometry><box size="0.0377 0.0316 0.0208"/></geometry>
    </collision>
  </link>
  <link name="right_thumb_force_sensor_2">
    <inertial>
      <origin xyz="2.43300294987259E-05 5.45016031029619E-05 -0.00109137669633625" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.34747183285769E-10" ixy="-3.83618671521233E-14" ixz="-3.52155403886961E-13" iyy="3.3582079154486E-10" iyz="1.08928107999936E-12" izz="5.8857712310973E-10"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0000 -0.0010" rpy="0 0 0"/>
      <geometry><box size="0.0063 0.0062 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0000 -0.0010" rpy="0 0 0"/>
      <geometry><box size="0.0063 0.0062 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_thumb_4">
    <inertial>
      <origin xyz="0.0163213285767181 0.00521948646562768 -0.00735105906992692" rpy="0 0 0"/>
      <mass value="0.00972"/>
      <inertia ixx="5.94898170313626E-07" ixy="-2.54243319254154E-07" ixz="-3.85279480113408E-11" iyy="7.79213727447204E-07" iyz="1.05044609120841E-10" izz="8.99837239850073E-07"/>
    </inertial>
    <visual>
      <origin xyz="0.0153 0.0039 -0.0073" rpy="0 0 0"/>
      <geometry><box size="0.0374 0.0315 0.0204"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0153 0.0039 -0.0073" rpy="0 0 0"/>
      <geometry><box size="0.0374 0.0315 0.0204"/></geometry>
    </collision>
  </link>
  <link name="right_thumb_force_sensor_3">
    <inertial>
      <origin xyz="-1.23775059738263E-05 -0.000195169652742258 -0.000791740559016839" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="5.41310691342173E-09" ixy="6.87296172207439E-13" ixz="6.30644149217552E-13" iyy="2.55911790350329E-09" iyz="3.82480948255569E-11" izz="7.82908815507693E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 -0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0105 0.0152 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 -0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0105 0.0152 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_thumb_force_sensor_4">
    <inertial>
      <origin xyz="-7.92360954363081E-07 0.000270176676441192 -0.00100449430451509" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="8.13571079919818E-11" ixy="2.58693510294188E-14" ixz="-1.96984280101514E-14" iyy="1.7077491736553E-10" iyz="-3.77214180289288E-12" izz="2.11640709143909E-10"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0002 -0.0008" rpy="0 0 0"/>
      <geometry><box size="0.0060 0.0039 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0002 -0.0008" rpy="0 0 0"/>
      <geometry><box size="0.0060 0.0039 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_thumb_force_sensor_1">
    <inertial>
      <origin xyz="1.67085981274823E-05 1.15915239991271E-05 -0.00107125254163185" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="9.01126285102489E-09" ixy="-2.19183765993572E-15" ixz="-2.32024611820209E-12" iyy="4.94554439784859E-09" iyz="1.17775921788887E-11" izz="1.35651458253969E-08"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0000 -0.0010" rpy="0 0 0"/>
      <geometry><box size="0.0117 0.0158 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0000 -0.0010" rpy="0 0 0"/>
      <geometry><box size="0.0117 0.0158 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_index_1">
    <inertial>
      <origin xyz="-0.00219417482969622 0.0127409366565626 -0.00664941200246505" rpy="0 0 0"/>
      <mass value="0.02841"/>
      <inertia ixx="1.13161497176563E-06" ixy="7.33862739323413E-08" ixz="1.02122975969852E-11" iyy="5.50297969803493E-07" iyz="2.465893504551E-11" izz="1.17483803325344E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0019 0.0122 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0019 0.0122 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </collision>
  </link>
  <link name="right_index_2">
    <inertial>
      <origin xyz="0.00053282674431529 0.0253434850963997 -0.00609291472256712" rpy="0 0 0"/>
      <mass value="0.01218"/>
      <inertia ixx="2.11107718074946E-06" ixy="3.78350673743143E-07" ixz="-4.27563147991044E-10" iyy="3.7048516715658E-07" iyz="2.82151424550267E-09" izz="2.14315437386293E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0001 0.0226 -0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0231 0.0621 0.0168"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0001 0.0226 -0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0231 0.0621 0.0168"/></geometry>
    </collision>
  </link>
  <link name="right_index_force_sensor_2">
    <inertial>
      <origin xyz="3.91105790090857E-06 0.000206428506730846 -0.000722888656592813" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="4.79878645065383E-09" ixy="-8.64076408119868E-11" ixz="-1.50330115198978E-12" iyy="2.43958893457374E-09" iyz="-3.05132448820234E-11" izz="7.12570334555721E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0112 0.0156 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0112 0.0156 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_index_force_sensor_3">
    <inertial>
      <origin xyz="-2.48722057788475E-05 -0.000345285689256153 -0.00133800038179009" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.31974821284448E-10" ixy="5.65060068039544E-12" ixz="7.79117122469869E-13" iyy="2.53430134807533E-10" iyz="9.12198063131294E-12" izz="2.8053351791299E-10"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 -0.0002 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0062 0.0041 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 -0.0002 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0062 0.0041 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_index_force_sensor_1">
    <inertial>
      <origin xyz="4.50639917342482E-06 0.000116571661332499 -0.000567443126962358" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.38028798502951E-09" ixy="-5.04640338896759E-11" ixz="-2.15701714440087E-13" iyy="1.96412698995832E-09" iyz="-5.48195334354584E-12" izz="5.28079732652296E-09"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0114 0.0147 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0114 0.0147 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_middle_1">
    <inertial>
      <origin xyz="-0.00219417478814514 0.0127409366268324 -0.00664941207814898" rpy="0 0 0"/>
      <mass value="0.02841"/>
      <inertia ixx="1.1316149557554E-06" ixy="7.33862743651549E-08" ixz="1.02132031162304E-11" iyy="5.50297969652712E-07" iyz="2.46615051816588E-11" izz="1.17483802522199E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0019 0.0122 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0019 0.0122 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </collision>
  </link>
  <link name="right_middle_2">
    <inertial>
      <origin xyz="-9.21583803522863E-05 0.0270332758922563 -0.00610054154137712" rpy="0 0 0"/>
      <mass value="0.01561"/>
      <inertia ixx="2.58635805719435E-06" ixy="4.53231180080783E-07" ixz="-7.60066680662939E-12" iyy="4.10296161873934E-07" iyz="7.98220547148583E-11" izz="2.62934430889061E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0008 0.0244 -0.0061" rpy="0 0 0"/>
      <geometry><box size="0.0237 0.0656 0.0168"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0008 0.0244 -0.0061" rpy="0 0 0"/>
      <geometry><box size="0.0237 0.0656 0.0168"/></geometry>
    </collision>
  </link>
  <link name="right_middle_force_sensor_2">
    <inertial>
      <origin xyz="-3.55652627983399E-07 2.88666331397097E-05 -0.000722235489778011" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="5.0422606271269E-09" ixy="3.96627458520336E-13" ixz="-3.26041478715661E-14" iyy="2.56807850635636E-09" iyz="3.53736208701199E-12" izz="7.49563436241948E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0001 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0108 0.0154 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0001 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0108 0.0154 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_middle_force_sensor_3">
    <inertial>
      <origin xyz="6.04731043574169E-08 -0.00036544534557964 -0.00127683945630336" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.27227764572837E-10" ixy="1.00476590749141E-14" ixz="8.57880628295176E-15" iyy="2.43691164484046E-10" iyz="7.61272996067342E-12" izz="2.7587517056304E-10"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 -0.0003 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0060 0.0039 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 -0.0003 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0060 0.0039 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_middle_force_sensor_1">
    <inertial>
      <origin xyz="3.42843697213185E-07 0.000116657509605197 -0.000567442695803486" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.38208410519618E-09" ixy="1.8756957436983E-13" ixz="-1.99647221364603E-14" iyy="1.96233204624223E-09" iyz="-5.48580562274466E-12" izz="5.2807983995112E-09"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0109 0.0143 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0109 0.0143 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_ring_1">
    <inertial>
      <origin xyz="-0.00219417465246989 0.0127409362160862 -0.0066494113506478" rpy="0 0 0"/>
      <mass value="0.02841"/>
      <inertia ixx="1.13161521046633E-06" ixy="7.33862976638613E-08" ixz="1.02299251281265E-11" iyy="5.50298017624686E-07" iyz="2.46423372584933E-11" izz="1.17483820891763E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0019 0.0122 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0019 0.0122 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </collision>
  </link>
  <link name="right_ring_2">
    <inertial>
      <origin xyz="0.000532825578113461 0.02534346612146 -0.00609293344206238" rpy="0 0 0"/>
      <mass value="0.01281"/>
      <inertia ixx="2.1110771068108E-06" ixy="3.78350047415621E-07" ixz="-4.27359495460949E-10" iyy="3.70485089846105E-07" iyz="2.82233622984192E-09" izz="2.14315369799671E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0001 0.0226 -0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0231 0.0621 0.0168"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0001 0.0226 -0.0060" rpy="0 0 0"/>
      <geometry><box size="0.0231 0.0621 0.0168"/></geometry>
    </collision>
  </link>
  <link name="right_ring_force_sensor_2">
    <inertial>
      <origin xyz="-1.52436836100122E-05 0.000205901966578506 -0.000722888420897932" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="4.79446001367797E-09" ixy="1.32867587230544E-10" ixz="1.3319969497832E-12" iyy="2.44391505492957E-09" iyz="-3.05212434039785E-11" izz="7.12570290551646E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0115 0.0158 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0115 0.0158 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_ring_force_sensor_3">
    <inertial>
      <origin xyz="1.45480090249107E-05 -0.000345868489067203 -0.00133799622683203" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.32268380918037E-10" ixy="-8.21005557691383E-12" ixz="-2.63863504125309E-13" iyy="2.53139740379503E-10" iyz="9.1510626727994E-12" izz="2.80536239837899E-10"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 -0.0002 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0062 0.0043 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 -0.0002 -0.0011" rpy="0 0 0"/>
      <geometry><box size="0.0062 0.0043 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_ring_force_sensor_1">
    <inertial>
      <origin xyz="-5.90327958142033E-06 0.000116509445804644 -0.000567443259521572" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.37799540185096E-09" ixy="7.60796091703617E-11" ixz="2.73854397843076E-13" iyy="1.96641957767428E-09" iyz="-5.47947431188363E-12" izz="5.28079735826682E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0116 0.0148 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0116 0.0148 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_little_1">
    <inertial>
      <origin xyz="-0.00219418424084009 0.0127409391731467 -0.00664940009923338" rpy="0 0 0"/>
      <mass value="0.02841"/>
      <inertia ixx="1.13161476879442E-06" ixy="7.33861803205532E-08" ixz="9.70201262730489E-12" iyy="5.50297118553785E-07" iyz="2.47668324333468E-11" izz="1.17483808711618E-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0019 0.0122 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0019 0.0122 -0.0067" rpy="0 0 0"/>
      <geometry><box size="0.0243 0.0473 0.0184"/></geometry>
    </collision>
  </link>
  <link name="right_little_2">
    <inertial>
      <origin xyz="0.00142962322858008 0.0206390061213492 -0.00609937271859847" rpy="0 0 0"/>
      <mass value="0.00957"/>
      <inertia ixx="1.1469386346846E-06" ixy="2.22234007983847E-07" ixz="3.68343779413029E-11" iyy="2.66181840844389E-07" iyz="-2.048922749441E-11" izz="1.15056368955352E-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0010 0.0176 -0.0061" rpy="0 0 0"/>
      <geometry><box size="0.0211 0.0522 0.0167"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0010 0.0176 -0.0061" rpy="0 0 0"/>
      <geometry><box size="0.0211 0.0522 0.0167"/></geometry>
    </collision>
  </link>
  <link name="right_little_force_sensor_2">
    <inertial>
      <origin xyz="1.83850807690782E-05 -0.000118792499944516 -0.00077353663965421" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="5.36105565367509E-09" ixy="2.9087102385881E-10" ixz="-4.23704440233772E-12" iyy="2.78924633862048E-09" iyz="3.60734545957644E-11" izz="8.01055296833179E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0124 0.0165 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0000 -0.0006" rpy="0 0 0"/>
      <geometry><box size="0.0124 0.0165 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_little_force_sensor_3">
    <inertial>
      <origin xyz="6.36863053951123E-05 -0.000437236774208316 -0.00112814037373121" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.11592356002466E-10" ixy="-1.48925479775264E-11" ixz="-1.18387481927136E-12" iyy="2.17209112811676E-10" iyz="8.07880135891967E-12" izz="2.52055535156648E-10"/>
    </inertial>
    <visual>
      <origin xyz="0.0000 -0.0003 -0.0009" rpy="0 0 0"/>
      <geometry><box size="0.0065 0.0047 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0000 -0.0003 -0.0009" rpy="0 0 0"/>
      <geometry><box size="0.0065 0.0047 0.0030"/></geometry>
    </collision>
  </link>
  <link name="right_little_force_sensor_1">
    <inertial>
      <origin xyz="-1.2130080955873E-05 0.000116026903212899 -0.00056744299424992" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.3658199564233E-09" ixy="1.51080971417152E-10" ixz="5.66657100478518E-13" iyy="1.97859528185445E-09" iyz="-5.45672948532754E-12" izz="5.28079755559196E-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0123 0.0154 0.0030"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0000 0.0001 -0.0004" rpy="0 0 0"/>
      <geometry><box size="0.0123 0.0154 0.0030"/></geometry>
    </collision>
  </link>
  <joint name="left_shoulder_pitch_joint" type="revolute">
    <origin xyz="0 0.14806 0.42333" rpy="0.2618 0 0"/>
    <parent link="torso_link"/>
    <child link="left_shoulder_pitch_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="1.57" effort="40" velocity="9"/>
  </joint>
  <joint name="left_shoulder_roll_joint" type="revolute">
    <origin xyz="0.0342 0.061999 -0.0060011" rpy="-0.2618 0 0"/>
    <parent link="left_shoulder_pitch_link"/>
    <child link="left_shoulder_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.38" upper="3.4" effort="40" velocity="9"/>
  </joint>
  <joint name="left_shoulder_yaw_joint" type="revolute">
    <origin xyz="-0.0342 0 -0.1456" rpy="0 0 0"/>
    <parent link="left_shoulder_roll_link"/>
    <child link="left_shoulder_yaw_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.66" upper="3.01" effort="18" velocity="20"/>
  </joint>
  <joint name="left_elbow_joint" type="revolute">
    <origin xyz="0.006 0.0329 -0.182" rpy="0 0 0"/>
    <parent link="left_shoulder_yaw_link"/>
    <child link="left_elbow_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.95" upper="3.18" effort="18" velocity="20"/>
  </joint>
  <joint name="left_wrist_roll_joint" type="revolute">
    <origin xyz="0.121 -0.0329 -0.011" rpy="0 0 0"/>
    <parent link="left_elbow_link"/>
    <child link="left_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.01" upper="2.75" effort="19" velocity="31.4"/>
  </joint>
  <joint name="left_wrist_pitch_joint" type="revolute">
    <origin xyz="0.087 0 0" rpy="0 0 0"/>
    <parent link="left_wrist_roll_link"/>
    <child link="left_wrist_pitch_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.4625" upper="0.4625" effort="19" velocity="31.4"/>
  </joint>
  <joint name="left_wrist_yaw_joint" type="revolute">
    <origin xyz="0.020 0 0" rpy="0 0 0"/>
    <parent link="left_wrist_pitch_link"/>
    <child link="left_wrist_yaw_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.27" upper="1.27" effort="19" velocity="31.4"/>
  </joint>
  <joint name="right_shoulder_pitch_joint" type="revolute">
    <origin xyz="0 -0.14806 0.42333" rpy="-0.2618 0 0"/>
    <parent link="torso_link"/>
    <child link="right_shoulder_pitch_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="1.57" effort="40" velocity="9"/>
  </joint>
  <joint name="right_shoulder_roll_joint" type="revolute">
    <origin xyz="0.0342 -0.061999 -0.0060011" rpy="0.2618 0 0"/>
    <parent link="right_shoulder_pitch_link"/>
    <child link="right_shoulder_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.4" upper="0.38" effort="40" velocity="9"/>
  </joint>
  <joint name="right_shoulder_yaw_joint" type="revolute">
    <origin xyz="-0.0342 0 -0.1456" rpy="0 0 0"/>
    <parent link="right_shoulder_roll_link"/>
    <child link="right_shoulder_yaw_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.01" upper="2.66" effort="18" velocity="20"/>
  </joint>
  <joint name="right_elbow_joint" type="revolute">
    <origin xyz="0.006 -0.0329 -0.182" rpy="0 0 0"/>
    <parent link="right_shoulder_yaw_link"/>
    <child link="right_elbow_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.95" upper="3.18" effort="18" velocity="20"/>
  </joint>
  <joint name="right_wrist_roll_joint" type="revolute">
    <origin xyz="0.121 0.0329 -0.011" rpy="0 0 0"/>
    <parent link="right_elbow_link"/>
    <child link="right_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.75" upper="3.01" effort="19" velocity="31.4"/>
  </joint>
  <joint name="right_wrist_pitch_joint" type="revolute">
    <origin xyz="0.087 0 0" rpy="0 0 0"/>
    <parent link="right_wrist_roll_link"/>
    <child link="right_wrist_pitch_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.4625" upper="0.4625" effort="19" velocity="31.4"/>
  </joint>
  <joint name="right_wrist_yaw_joint" type="revolute">
    <origin xyz="0.020 0 0" rpy="0 0 0"/>
    <parent link="right_wrist_pitch_link"/>
    <child link="right_wrist_yaw_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.27" upper="1.27" effort="19" velocity="31.4"/>
  </joint>
  <joint name="camera_joint" type="fixed">
    <origin xyz="0.11109 0.01750 0.68789" rpy="0 0.8859291283123216 0"/>
    <parent link="torso_link"/>
    <child link="camera_link"/>
  </joint>
  <joint name="left_base_joint" type="fixed">
    <origin xyz="0.0415 0 0" rpy="3.1415926535 -1.5707963267 0"/>
    <parent link="left_wrist_yaw_link"/>
    <child link="left_base_link"/>
  </joint>
  <joint name="left_palm_force_sensor_joint" type="fixed">
    <origin xyz="0.00036819 0.012296 0.1196" rpy="1.5708 0 3.1416"/>
    <parent link="left_base_link"/>
    <child link="left_palm_force_sensor"/>
  </joint>
  <joint name="left_thumb_1_joint" type="revolute">
    <origin xyz="0.0269 0.02101 0.0689" rpy="0 0 0"/>
    <parent link="left_base_link"/>
    <child link="left_thumb_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.1641" effort="10" velocity="1"/>
  </joint>
  <joint name="left_thumb_2_joint" type="revolute">
    <origin xyz="0.0073431 0.011232 0.0052" rpy="1.5708 0 -2.8798"/>
    <parent link="left_thumb_1"/>
    <child link="left_thumb_2"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.5864" effort="10" velocity="1"/>
  </joint>
  <joint name="left_thumb_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.0087121 0.026305 -0.0089605" rpy="1.2213 -1.5708 -3.14"/>
    <parent link="left_thumb_2"/>
    <child link="left_thumb_force_sensor_1"/>
  </joint>
  <joint name="left_thumb_3_joint" type="revolute">
    <origin xyz="-0.031403 0.021069 -0.001299" rpy="0 0 0"/>
    <parent link="left_thumb_2"/>
    <child link="left_thumb_3"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.5" effort="10" velocity="1"/>
    <mimic joint="left_thumb_2_joint" multiplier="0.8024" offset="0"/>
  </joint>
  <joint name="left_thumb_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.011771 0.01699 -0.0077514" rpy="-1.8405 -1.5705 0"/>
    <parent link="left_thumb_3"/>
    <child link="left_thumb_force_sensor_2"/>
  </joint>
  <joint name="left_thumb_4_joint" type="revolute">
    <origin xyz="-0.021903 0.012816 -0.0003" rpy="0 0 0"/>
    <parent link="left_thumb_3"/>
    <child link="left_thumb_4"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="left_thumb_3_joint" multiplier="0.9487" offset="0"/>
  </joint>
  <joint name="left_thumb_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.014598 0.014721 -0.0073103" rpy="0.18602 -1.5708 -2.2971"/>
    <parent link="left_thumb_4"/>
    <child link="left_thumb_force_sensor_3"/>
  </joint>
  <joint name="left_thumb_force_sensor_4_joint" type="fixed">
    <origin xyz="-0.028987 0.017301 -0.0073513" rpy="2.0775 1.5708 -2.12"/>
    <parent link="left_thumb_4"/>
    <child link="left_thumb_force_sensor_4"/>
  </joint>
  <joint name="left_index_1_joint" type="revolute">
    <origin xyz="0.038679 0.00056467 0.1564" rpy="1.5359 0 -1.5708"/>
    <parent link="left_base_link"/>
    <child link="left_index_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.4381" effort="10" velocity="1"/>
  </joint>
  <joint name="left_index_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.012046 0.019649 0.006651" rpy="1.5708 -1.5351 -1.7829"/>
    <parent link="left_index_1"/>
    <child link="left_index_force_sensor_1"/>
  </joint>
  <joint name="left_index_2_joint" type="revolute">
    <origin xyz="-0.0034259 0.032596 0.00055" rpy="0 0 0"/>
    <parent link="left_index_1"/>
    <child link="left_index_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="left_index_1_joint" multiplier="1.0843" offset="0"/>
  </joint>
  <joint name="left_index_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.0081655 0.037446 0.0060795" rpy="1.5708 -1.5337 -1.222"/>
    <parent link="left_index_2"/>
    <child link="left_index_force_sensor_2"/>
  </joint>
  <joint name="left_index_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.0086237 0.052572 0.0060954" rpy="1.5708 -1.5252 -2.2692"/>
    <parent link="left_index_2"/>
    <child link="left_index_force_sensor_3"/>
  </joint>
  <joint name="left_middle_1_joint" type="revolute">
    <origin xyz="0.0171 0.00056467 0.157" rpy="1.5708 0 -1.5708"/>
    <parent link="left_base_link"/>
    <child link="left_middle_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.4381" effort="10" velocity="1"/>
  </joint>
  <joint name="left_middle_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.012046 0.019649 0.006651" rpy="0.73473 -1.5708 -0.94682"/>
    <parent link="left_middle_1"/>
    <child link="left_middle_force_sensor_1"/>
  </joint>
  <joint name="left_middle_2_joint" type="revolute">
    <origin xyz="-0.0034259 0.032596 0.00055" rpy="0 0 0"/>
    <parent link="left_middle_1"/>
    <child link="left_middle_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="left_middle_1_joint" multiplier="1.0843" offset="0"/>
  </joint>
  <joint name="left_middle_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.009086 0.040962 0.0061003" rpy="1.8942 -1.5708 -1.5214"/>
    <parent link="left_middle_2"/>
    <child link="left_middle_force_sensor_2"/>
  </joint>
  <joint name="left_middle_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.0098294 0.056051 0.0061006" rpy="0.84662 -1.5708 -1.521"/>
    <parent link="left_middle_2"/>
    <child link="left_middle_force_sensor_3"/>
  </joint>
  <joint name="left_ring_1_joint" type="revolute">
    <origin xyz="-0.0045302 0.00056467 0.15683" rpy="1.6232 0 -1.5708"/>
    <parent link="left_base_link"/>
    <child link="left_ring_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.4381" effort="10" velocity="1"/>
  </joint>
  <joint name="left_ring_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.012046 0.019649 0.006651" rpy="-1.5708 -1.5172 1.3587"/>
    <parent link="left_ring_1"/>
    <child link="left_ring_force_sensor_1"/>
  </joint>
  <joint name="left_ring_2_joint" type="revolute">
    <origin xyz="-0.0034259 0.032596 0.00055" rpy="0 0 0"/>
    <parent link="left_ring_1"/>
    <child link="left_ring_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="left_ring_1_joint" multiplier="1.0843" offset="0"/>
  </joint>
  <joint name="left_ring_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.0081655 0.037446 0.0060795" rpy="-1.5708 -1.5151 1.9196"/>
    <parent link="left_ring_2"/>
    <child link="left_ring_force_sensor_2"/>
  </joint>
  <joint name="left_ring_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.0086237 0.052572 0.0060954" rpy="-1.5708 -1.5025 0.87237"/>
    <parent link="left_ring_2"/>
    <child link="left_ring_force_sensor_3"/>
  </joint>
  <joint name="left_little_1_joint" type="revolute">
    <origin xyz="-0.025916 0.00056467 0.15365" rpy="1.6755 0 -1.5708"/>
    <parent link="left_base_link"/>
    <child link="left_little_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.4381" effort="10" velocity="1"/>
  </joint>
  <joint name="left_little_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.012046 0.019649 0.006651" rpy="-1.5708 -1.4637 1.3587"/>
    <parent link="left_little_1"/>
    <child link="left_little_force_sensor_1"/>
  </joint>
  <joint name="left_little_2_joint" type="revolute">
    <origin xyz="-0.0034259 0.032596 0.00055" rpy="0 0 0"/>
    <parent link="left_little_1"/>
    <child link="left_little_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="left_little_1_joint" multiplier="1.0843" offset="0"/>
  </joint>
  <joint name="left_little_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.0064514 0.027683 0.0061172" rpy="-1.5708 -1.4597 1.9127"/>
    <parent link="left_little_2"/>
    <child link="left_little_force_sensor_2"/>
  </joint>
  <joint name="left_little_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.0063973 0.042707 0.0061154" rpy="-1.5708 -1.4336 0.86551"/>
    <parent link="left_little_2"/>
    <child link="left_little_force_sensor_3"/>
  </joint>
  <joint name="right_base_joint" type="fixed">
    <origin xyz="0.0415 0 0" rpy="0 1.5707963267 0"/>
    <parent link="right_wrist_yaw_link"/>
    <child link="right_base_link"/>
  </joint>
  <joint name="right_palm_force_sensor_joint" type="fixed">
    <origin xyz="-0.00036819 0.012296 0.1196" rpy="1.5708 0 -3.1416"/>
    <parent link="right_base_link"/>
    <child link="right_palm_force_sensor"/>
  </joint>
  <joint name="right_thumb_1_joint" type="revolute">
    <origin xyz="-0.0269 0.02101 0.0689" rpy="0 0 0"/>
    <parent link="right_base_link"/>
    <child link="right_thumb_1"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="1.1641" effort="10" velocity="1"/>
  </joint>
  <joint name="right_thumb_2_joint" type="revolute">
    <origin xyz="-0.0079252 0.0090599 0.0052" rpy="1.5708 0 2.8798"/>
    <parent link="right_thumb_1"/>
    <child link="right_thumb_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.5864" effort="10" velocity="1"/>
  </joint>
  <joint name="right_thumb_3_joint" type="revolute">
    <origin xyz="0.031403 0.021069 0.00095" rpy="0 0 0"/>
    <parent link="right_thumb_2"/>
    <child link="right_thumb_3"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.5" effort="10" velocity="1"/>
    <mimic joint="right_thumb_2_joint" multiplier="0.8024" offset="0"/>
  </joint>
  <joint name="right_thumb_force_sensor_2_joint" type="fixed">
    <origin xyz="0.011771 0.01699 -0.0077514" rpy="1.8405 -1.5705 3.1416"/>
    <parent link="right_thumb_3"/>
    <child link="right_thumb_force_sensor_2"/>
  </joint>
  <joint name="right_thumb_4_joint" type="revolute">
    <origin xyz="0.021903 0.012816 -0.0003" rpy="0 0 0"/>
    <parent link="right_thumb_3"/>
    <child link="right_thumb_4"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="right_thumb_3_joint" multiplier="0.9487" offset="0"/>
  </joint>
  <joint name="right_thumb_force_sensor_3_joint" type="fixed">
    <origin xyz="0.014598 0.01472 -0.0073103" rpy="-0.20892 -1.5708 -0.81953"/>
    <parent link="right_thumb_4"/>
    <child link="right_thumb_force_sensor_3"/>
  </joint>
  <joint name="right_thumb_force_sensor_4_joint" type="fixed">
    <origin xyz="0.028987 0.017301 -0.0073512" rpy="1.6795 1.5708 2.7448"/>
    <parent link="right_thumb_4"/>
    <child link="right_thumb_force_sensor_4"/>
  </joint>
  <joint name="right_thumb_force_sensor_1_joint" type="fixed">
    <origin xyz="0.0087121 0.026305 -0.0067115" rpy="-1.5728 -1.5708 0.35156"/>
    <parent link="right_thumb_2"/>
    <child link="right_thumb_force_sensor_1"/>
  </joint>
  <joint name="right_index_1_joint" type="revolute">
    <origin xyz="-0.038679 0.00056467 0.1564" rpy="1.6057 0 -1.5708"/>
    <parent link="right_base_link"/>
    <child link="right_index_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.4381" effort="10" velocity="1"/>
  </joint>
  <joint name="right_index_2_joint" type="revolute">
    <origin xyz="-0.0034259 0.032596 -0.00055" rpy="0 0 0"/>
    <parent link="right_index_1"/>
    <child link="right_index_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="right_index_1_joint" multiplier="1.0843" offset="0"/>
  </joint>
  <joint name="right_index_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.0081655 0.037446 -0.0060795" rpy="-1.5708 -1.5337 1.9196"/>
    <parent link="right_index_2"/>
    <child link="right_index_force_sensor_2"/>
  </joint>
  <joint name="right_index_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.0086237 0.052572 -0.0060954" rpy="-1.5708 -1.5252 0.87237"/>
    <parent link="right_index_2"/>
    <child link="right_index_force_sensor_3"/>
  </joint>
  <joint name="right_index_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.012046 0.019649 -0.006651" rpy="-1.5708 -1.5351 1.3587"/>
    <parent link="right_index_1"/>
    <child link="right_index_force_sensor_1"/>
  </joint>
  <joint name="right_middle_1_joint" type="revolute">
    <origin xyz="-0.0171 0.00056467 0.157" rpy="1.5708 0 -1.5708"/>
    <parent link="right_base_link"/>
    <child link="right_middle_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.4381" effort="10" velocity="1"/>
  </joint>
  <joint name="right_middle_2_joint" type="revolute">
    <origin xyz="-0.0034259 0.032596 -0.00055" rpy="0 0 0"/>
    <parent link="right_middle_1"/>
    <child link="right_middle_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="right_middle_1_joint" multiplier="1.0843" offset="0"/>
  </joint>
  <joint name="right_middle_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.0090859 0.040963 -0.0061003" rpy="2.7687 -1.5708 3.885"/>
    <parent link="right_middle_2"/>
    <child link="right_middle_force_sensor_2"/>
  </joint>
  <joint name="right_middle_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.0098294 0.056051 -0.0061006" rpy="2.4672 -1.5708 3.14"/>
    <parent link="right_middle_2"/>
    <child link="right_middle_force_sensor_3"/>
  </joint>
  <joint name="right_middle_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.012046 0.019649 -0.006651" rpy="2.9295 -1.5708 3.14"/>
    <parent link="right_middle_1"/>
    <child link="right_middle_force_sensor_1"/>
  </joint>
  <joint name="right_ring_1_joint" type="revolute">
    <origin xyz="0.0045302 0.00056467 0.15683" rpy="1.5184 0 -1.5708"/>
    <parent link="right_base_link"/>
    <child link="right_ring_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.4381" effort="10" velocity="1"/>
  </joint>
  <joint name="right_ring_2_joint" type="revolute">
    <origin xyz="-0.0034259 0.032596 -0.00055" rpy="0 0 0"/>
    <parent link="right_ring_1"/>
    <child link="right_ring_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="right_ring_1_joint" multiplier="1.0843" offset="0"/>
  </joint>
  <joint name="right_ring_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.00816549212353353 0.0374457610846523 -0.00607949056508933" rpy="1.57079632679487 -1.51508890383765 -1.22202982373572"/>
    <parent link="right_ring_2"/>
    <child link="right_ring_force_sensor_2"/>
  </joint>
  <joint name="right_ring_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.00862372785817732 0.0525719273258207 -0.00609538761271226" rpy="1.57079632679487 -1.50247215376038 -2.26922737493233"/>
    <parent link="right_ring_2"/>
    <child link="right_ring_force_sensor_3"/>
  </joint>
  <joint name="right_ring_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.0120461582060112 0.019648547178991 -0.00665098451502209" rpy="1.57079632679491 -1.51723862304532 -1.78288465285967"/>
    <parent link="right_ring_1"/>
    <child link="right_ring_force_sensor_1"/>
  </joint>
  <joint name="right_little_1_joint" type="revolute">
    <origin xyz="0.025916 0.00056467 0.15365" rpy="1.4661 0 -1.5708"/>
    <parent link="right_base_link"/>
    <child link="right_little_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.4381" effort="10" velocity="1"/>
  </joint>
  <joint name="right_little_2_joint" type="revolute">
    <origin xyz="-0.0034259 0.032596 -0.00055" rpy="0 0 0"/>
    <parent link="right_little_1"/>
    <child link="right_little_2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.14" effort="10" velocity="1"/>
    <mimic joint="right_little_1_joint" multiplier="1.0843" offset="0"/>
  </joint>
  <joint name="right_little_force_sensor_2_joint" type="fixed">
    <origin xyz="-0.00645123763174135 0.0276833479200767 -0.00611719352979621" rpy="1.57079632679488 -1.45969392221055 -1.22888814145719"/>
    <parent link="right_little_2"/>
    <child link="right_little_force_sensor_2"/>
  </joint>
  <joint name="right_little_force_sensor_3_joint" type="fixed">
    <origin xyz="-0.00639723214432697 0.042706921918282 -0.00611537168168175" rpy="1.5707963267949 -1.43362674619531 -2.2760856926538"/>
    <parent link="right_little_2"/>
    <child link="right_little_force_sensor_3"/>
  </joint>
  <joint name="right_little_force_sensor_1_joint" type="fixed">
    <origin xyz="-0.0120461582060113 0.0196485471789908 -0.00665098451502223" rpy="1.5707963267949 -1.4636944932668 -1.78288465285966"/>
    <parent link="right_little_1"/>
    <child link="right_little_force_sensor_1"/>
  </joint>
</robot>
