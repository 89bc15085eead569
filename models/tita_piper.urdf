<?xml version="1.0"?>
<!--
  TITA-PiPER: DirectDrive Tech TITA two-wheeled-legged base with an AgileX PiPER 6-DOF arm.

  This file is the project's single source of truth for the robot's geometry, masses and joint
  ranges. It is written by hand from published numbers; no vendor file was copied.

  Sources (cited per block below):
   [P]  Guo & Sun, "Whole-Body Motion Planning for a Two-Wheeled-Legged Single-Arm Robot:
        A QP-Based Approach", AIRR 2026, 15(1):138-145, Tables 1 and 2.
   [T]  DDTRobot/TITA_Description, tita/urdf/robot.urdf (joint placement, masses, ranges).
   [A]  agilexrobotics/piper_ros, piper_description (2025+ joint table, masses).
   [S]  agilexrobotics/piper_sdk, piper_param_manager.py (vendor joint limits).
   [M]  agilexrobotics/Piper_ros_moveit, joint_limits.yaml (arm velocity limits).

  Conventions: SI units, radians; Z up, x forward. The root link `base_link` is the torso frame
  Sigma_b with its origin at the torso's geometric centre.

  Choices not fixed by the sources (documented in README.md, "Robot model"):
   * Hip abduction joints sit in the torso's horizontal mid-plane at x = 0.
   * Both legs use +y pitch axes, so equal joint angles give the same leg posture on both sides.
     With leg_1 = 0 and knee = -2 hip, the wheel is straight under the hip at z = -0.4 cos(hip).
   * Leg ranges are the intersection of [T] and [P] Table 2; arm ranges the tighter of [S] and
     [P] Table 2 (as the vendor's own limits are tighter).
   * The PiPER base is mounted on the torso's top face (z = +0.095 m) at x = +0.15 m, facing
     forward. `tcp` is the gripper centre, 0.1358 m along link6's z axis [A].
   * The gripper: two prismatic fingers (`joint7` along gripper_base's +y, `joint8` along its
     -y), 0..0.035 m each, so the opening (their sum) strokes 0..0.07 m [A]; closed, their inner
     faces meet on the tool's axis. 40 N is the gripping force at full effort [P] Table 1; the
     fingers' velocity limit (0.1 m/s) is an estimate.
   * Centre-of-mass positions of the leg and arm links are estimates (mid-link); the arm inertias
     are about the centre of mass (the vendor file's large terms are about the link origin).
   * Collision shapes: the torso box and one ball per wheel (a ball gives one steady contact
     point); the arm's links, the gripper and its fingers have one primitive each (their visual
     shape) so the simulator sees the arm touch the robot or the ground; the legs carry inertia
     only.
   * Effort limits: legs 120 N m and wheels 48 N m [P]; arm efforts are estimates (see config).
   * Visual shapes are simple primitives along each link (torso box, cylinders, wheel discs) for
     viewers only (Foxglove's 3-D panel); no simulation or planning code reads them.
-->
<robot name="tita_piper">

  <!-- Colours of the visual shapes. -->
  <material name="body"><color rgba="0.25 0.27 0.3 1"/></material>
  <material name="leg"><color rgba="0.55 0.57 0.6 1"/></material>
  <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="arm"><color rgba="0.85 0.85 0.88 1"/></material>

  <!-- ===================== TITA torso [T] (mass, COM, inertia), [P] Table 1 ============== -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.47 0.3 0.19"/></geometry>
      <material name="body"/>
    </visual>
    <inertial>
      <origin xyz="0.0205 0 0.0187" rpy="0 0 0"/>
      <mass value="13.2"/>
      <inertia ixx="0.0619" ixy="0" ixz="0" iyy="0.0369" iyz="0" izz="0.0712"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.47 0.3 0.19"/></geometry>
    </collision>
  </link>

  <!-- ===================== left leg [T]: leg_1 at y = +0.0895, leg_2 0.1426 further out ===== -->
  <joint name="left_leg_1" type="revolute">
    <parent link="base_link"/>
    <child link="left_leg_1_link"/>
    <origin xyz="0 0.0895 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.785398" upper="0.785398" effort="120" velocity="20"/>
  </joint>
  <link name="left_leg_1_link">
    <visual>
      <origin xyz="0 0.0713 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.03" length="0.1426"/></geometry>
      <material name="leg"/>
    </visual>
    <inertial>
      <origin xyz="0 0.07 0" rpy="0 0 0"/>
      <mass value="2.064"/>
      <inertia ixx="0.0030" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0030"/>
    </inertial>
</link>
  <joint name="left_leg_2" type="revolute">
    <parent link="left_leg_1_link"/>
    <child link="left_leg_2_link"/>
    <origin xyz="0 0.1426 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.919862" upper="1.6" effort="120" velocity="20"/>
  </joint>
  <link name="left_leg_2_link">
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry>
      <material name="leg"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="3.098"/>
      <inertia ixx="0.0120" ixy="0" ixz="0" iyy="0.0120" iyz="0" izz="0.0030"/>
    </inertial>
</link>
  <joint name="left_leg_3" type="revolute">
    <parent link="left_leg_2_link"/>
    <child link="left_leg_3_link"/>
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.670354" upper="-0.698132" effort="120" velocity="20"/>
  </joint>
  <link name="left_leg_3_link">
    <visual>
      <origin xyz="0 0.0257 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.2"/></geometry>
      <material name="leg"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <mass value="0.572"/>
      <inertia ixx="0.0019" ixy="0" ixz="0" iyy="0.0019" iyz="0" izz="0.0002"/>
    </inertial>
</link>
  <joint name="left_leg_4" type="continuous">
    <parent link="left_leg_3_link"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.0514 -0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="48" velocity="30"/>
  </joint>
  <link name="left_wheel">
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.0925" length="0.034"/></geometry>
      <material name="tyre"/>
    </visual>
    <!-- radius 0.0925 m, width 0.034 m [T]; inertia re-ordered for the y spin axis -->
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.509"/>
      <inertia ixx="0.00355" ixy="0" ixz="0" iyy="0.00690" iyz="0" izz="0.00351"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0925"/></geometry>
    </collision>
  </link>

  <!-- ===================== right leg [T]: mirror placement in y, same axes ================= -->
  <joint name="right_leg_1" type="revolute">
    <parent link="base_link"/>
    <child link="right_leg_1_link"/>
    <origin xyz="0 -0.0895 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.785398" upper="0.785398" effort="120" velocity="20"/>
  </joint>
  <link name="right_leg_1_link">
    <visual>
      <origin xyz="0 -0.0713 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.03" length="0.1426"/></geometry>
      <material name="leg"/>
    </visual>
    <inertial>
      <origin xyz="0 -0.07 0" rpy="0 0 0"/>
      <mass value="2.064"/>
      <inertia ixx="0.0030" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0030"/>
    </inertial>
</link>
  <joint name="right_leg_2" type="revolute">
    <parent link="right_leg_1_link"/>
    <child link="right_leg_2_link"/>
    <origin xyz="0 -0.1426 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.919862" upper="1.6" effort="120" velocity="20"/>
  </joint>
  <link name="right_leg_2_link">
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry>
      <material name="leg"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="3.098"/>
      <inertia ixx="0.0120" ixy="0" ixz="0" iyy="0.0120" iyz="0" izz="0.0030"/>
    </inertial>
</link>
  <joint name="right_leg_3" type="revolute">
    <parent link="right_leg_2_link"/>
    <child link="right_leg_3_link"/>
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.670354" upper="-0.698132" effort="120" velocity="20"/>
  </joint>
  <link name="right_leg_3_link">
    <visual>
      <origin xyz="0 -0.0257 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.2"/></geometry>
      <material name="leg"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <mass value="0.572"/>
      <inertia ixx="0.0019" ixy="0" ixz="0" iyy="0.0019" iyz="0" izz="0.0002"/>
    </inertial>
</link>
  <joint name="right_leg_4" type="continuous">
    <parent link="right_leg_3_link"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.0514 -0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="48" velocity="30"/>
  </joint>
  <link name="right_wheel">
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.0925" length="0.034"/></geometry>
      <material name="tyre"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.509"/>
      <inertia ixx="0.00355" ixy="0" ixz="0" iyy="0.00690" iyz="0" izz="0.00351"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0925"/></geometry>
    </collision>
  </link>

  <!-- ===================== PiPER arm [A] (2025+ joint table), limits [S] ==================== -->
  <joint name="arm_mount" type="fixed">
    <parent link="base_link"/>
    <child link="arm_base"/>
    <origin xyz="0.15 0 0.095" rpy="0 0 0"/>
  </joint>
  <link name="arm_base">
    <visual>
      <origin xyz="0 0 0.0615" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.123"/></geometry>
      <material name="arm"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="1.02"/>
      <inertia ixx="0.0015" ixy="0" ixz="0" iyy="0.0015" iyz="0" izz="0.0010"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="arm_base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.123" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6179939" upper="2.6179939" effort="30" velocity="5"/>
  </joint>
  <link name="link1">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="arm"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="0.71"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5708 -0.1359 -3.1416"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.1415926" effort="30" velocity="5"/>
  </joint>
  <link name="link2">
    <visual>
      <origin xyz="0.1425 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.03" length="0.285"/></geometry>
      <material name="arm"/>
    </visual>
    <inertial>
      <origin xyz="0.14 0 0" rpy="0 0 0"/>
      <mass value="1.16"/>
      <inertia ixx="0.00103" ixy="0" ixz="0" iyy="0.0122" iyz="0" izz="0.0121"/>
    </inertial>
    <collision>
      <origin xyz="0.1425 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.03" length="0.285"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.28503 0 0" rpy="0 0 -1.7939"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597" upper="0" effort="30" velocity="5"/>
  </joint>
  <link name="link3">
    <visual>
      <origin xyz="-0.011 -0.1254 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.025" length="0.2517"/></geometry>
      <material name="arm"/>
    </visual>
    <inertial>
      <origin xyz="-0.01 -0.12 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00251" ixy="0" ixz="0" iyy="0.000264" iyz="0" izz="0.00247"/>
    </inertial>
    <collision>
      <origin xyz="-0.011 -0.1254 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.025" length="0.2517"/></geometry>
    </collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="-0.021984 -0.25075 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7453292" upper="1.7453292" effort="10" velocity="5"/>
  </joint>
  <link name="link4">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="arm"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="0.38"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0002"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0" rpy="-1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.2217304" upper="1.2217304" effort="10" velocity="5"/>
  </joint>
  <link name="link5">
    <visual>
      <origin xyz="0 -0.0455 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.03" length="0.091"/></geometry>
      <material name="arm"/>
    </visual>
    <inertial>
      <origin xyz="0 -0.04 0" rpy="0 0 0"/>
      <mass value="0.383"/>
      <inertia ixx="0.000294" ixy="0" ixz="0" iyy="0.000177" iyz="0" izz="0.000285"/>
    </inertial>
    <collision>
      <origin xyz="0 -0.0455 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.03" length="0.091"/></geometry>
    </collision>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="8.8259e-05 -0.091 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951" upper="2.0943951" effort="10" velocity="3"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.007"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
  </link>
  <joint name="gripper_mount" type="fixed">
    <parent link="link6"/>
    <child link="gripper_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_base">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.06 0.08 0.1"/></geometry>
      <material name="arm"/>
    </visual>
    <!-- gripper base 0.45 kg [A]; a uniform box -->
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000615" ixy="0" ixz="0" iyy="0.00051" iyz="0" izz="0.000375"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.06 0.08 0.1"/></geometry>
    </collision>
  </link>
  <joint name="tcp_joint" type="fixed">
    <parent link="gripper_base"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.1358" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
  <!-- ===================== PiPER gripper fingers [A], [P] Table 1 =====================
       Each finger's frame has its x axis along the tool's approach (gripper_base's z), so the
       smallest moment of its inertia is about x: rapier's URDF loader (its glamx 0.3 eigen
       solver) loses the principal axes of a tensor this small (entries below about 1e-5
       kg m^2) unless the smallest moment is about x; tests/tests/physics.rs checks the result
       against pinocchio. -->
  <joint name="joint7" type="prismatic">
    <parent link="gripper_base"/>
    <child link="link7"/>
    <origin xyz="0 0 0.1" rpy="0 -1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.035" effort="40" velocity="0.1"/>
  </joint>
  <link name="link7">
    <visual>
      <origin xyz="0.03 0.006 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.012 0.02"/></geometry>
      <material name="arm"/>
    </visual>
    <!-- one finger 0.025 kg [A]; a uniform box -->
    <inertial>
      <origin xyz="0.03 0.006 0" rpy="0 0 0"/>
      <mass value="0.025"/>
      <inertia ixx="1.1333e-6" ixy="0" ixz="0" iyy="8.3333e-6" iyz="0" izz="7.8e-6"/>
    </inertial>
    <collision>
      <origin xyz="0.03 0.006 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.012 0.02"/></geometry>
    </collision>
  </link>
  <joint name="joint8" type="prismatic">
    <parent link="gripper_base"/>
    <child link="link8"/>
    <origin xyz="0 0 0.1" rpy="0 -1.5707963267948966 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.035" effort="40" velocity="0.1"/>
  </joint>
  <link name="link8">
    <visual>
      <origin xyz="0.03 -0.006 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.012 0.02"/></geometry>
      <material name="arm"/>
    </visual>
    <inertial>
      <origin xyz="0.03 -0.006 0" rpy="0 0 0"/>
      <mass value="0.025"/>
      <inertia ixx="1.1333e-6" ixy="0" ixz="0" iyy="8.3333e-6" iyz="0" izz="7.8e-6"/>
    </inertial>
    <collision>
      <origin xyz="0.03 -0.006 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.012 0.02"/></geometry>
    </collision>
  </link>
</robot>
