<!-- Laelaps II quadruped (NTUA Control Systems Lab), primitive shapes, SI units.

Frame: x forward, y left, z up; every leg joint turns about +y (Laelaps II has no hip abduction). A positive
joint angle swings a downward link backward. Per leg: hip hinge (actuated) -> femur (0.25 m) -> knee hinge (passive)
-> tibia -> ankle hinge (passive, tendon spring) -> foot with the toe sphere; and the knee drive: transmission arm
coaxial with the hip (actuated: the knee motor) -> rod -> tibia crank, the loop closed by an equality constraint.

Drivetrain attributes (armature, damping, frictionloss, ctrlrange/forcerange) and the ankle-spring rest length are
rewritten from laelaps_dmc/drivetrain.py by laelaps_dmc.robot.Laelaps; the values here are the defaults, so that
the file also loads on its own in the MuJoCo viewer.
Sources of every number: BUILD_NOTES.md, "Model parameters". -->
<mujoco model="laelaps">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="laelaps">
      <joint type="hinge" axis="0 1 0"/>
      <geom contype="0" conaffinity="0" group="2" density="0"/>
      <site group="4" size="0.004"/>
      <default class="hip">
        <joint range="-1.25 1.25" armature="0.13095" damping="0.1" frictionloss="0.6"/>
        <motor ctrlrange="-70.21 70.21" forcerange="-70.21 70.21"/>
      </default>
      <default class="knee_motor">
        <joint range="-1.25 1.25" armature="0.52053" damping="0.1" frictionloss="0.6"/>
      </default>
      <default class="knee">
        <joint range="0 1.57" damping="0.0"/>
        <motor ctrlrange="-109.76 109.76" forcerange="-109.76 109.76"/>
      </default>
      <default class="pin">
        <joint limited="false" damping="0.0"/>
      </default>
      <default class="ankle">
        <joint range="-0.44 0" damping="0.05" solreflimit="0.002 1"/>
      </default>
      <default class="ankle_spring">
        <tendon stiffness="26480" damping="0.1" width="0.004" rgba="0.9 0.7 0.1 1"/>
      </default>
      <default class="knee_loop">
        <equality solref="0.0004 1" solimp="0.99 0.999 0.001 0.5 2"/>
      </default>
      <default class="visual_light">
        <geom rgba="0.75 0.75 0.78 1"/>
      </default>
      <default class="visual_dark">
        <geom rgba="0.25 0.25 0.28 1"/>
      </default>
      <default class="toe">
        <geom type="sphere" size="0.017" contype="1" conaffinity="0" condim="3" friction="1.0 0.005 0.0001"
              solref="0.005 1" group="2" rgba="0.9 0.35 0.1 1"/>
      </default>
      <default class="collision">
        <geom contype="1" conaffinity="0" condim="3" group="3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" childclass="laelaps" pos="0 0 0.522">
      <!-- The free joint is for plain MuJoCo users (assets/scene.xml); the composer Entity removes it, as composer's
           add_free_entity gives the attached robot its own. -->
      <freejoint name="root"/>
      <!-- mass is set so that the whole robot weighs 40 kg (paper 2.1); inertia from the URDF (0.6x0.5x0.1 m box) -->
      <inertial pos="0 0 0" mass="33.8654" diaginertia="0.87 1.23 2.03"/>
      <geom name="trunk" class="collision" type="box" size="0.3 0.14 0.05" rgba="0.2 0.35 0.6 1" group="2"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <camera name="tracking" mode="trackcom" pos="0 -1.6 -0.04" xyaxes="1 0 0 0 0.12 1"/>
      <camera name="front" mode="trackcom" pos="2.2 0 0.15" xyaxes="0 1 0 -0.1 0 1"/>
      <camera name="egocentric" pos="0.31 0 0.04" xyaxes="0 -1 0 0 0 1"/>

    <!-- RF leg. Knee drive: the arm (knee motor) turns about the hip axis; its crank pin drives the rod, whose
         far end is pinned to the tibia crank by the equality RF_knee_loop. Arm, rod, femur and tibia crank form
         a parallelogram, so the tibia's absolute angle equals the arm angle. -->
    <body name="RF_arm" pos="0.29 -0.165 0" childclass="laelaps">
      <joint name="RF_knee_motor" class="knee_motor"/>
      <inertial pos="0 0 0" mass="0.243583" diaginertia="0.000238 0.000326 0.000238"/>
      <geom name="RF_arm_disc" class="visual_dark" type="cylinder" size="0.045 0.012" zaxis="0 1 0"/>
      <geom name="RF_arm_crank" class="visual_dark" type="capsule" size="0.01" fromto="0 0 0 -0.03536 0 -0.03536"/>
      <body name="RF_rod" pos="-0.03536 0 -0.03536">
        <joint name="RF_rod_pin" class="pin"/>
        <inertial pos="0 0 -0.125" mass="0.1" diaginertia="0.00052 0.00052 0.000001"/>
        <geom name="RF_rod" class="visual_light" type="capsule" size="0.006" fromto="0 0 0 0 0 -0.25"/>
        <site name="RF_rod_end" pos="0 0 -0.25"/>
      </body>
    </body>
    <body name="RF_femur" pos="0.29 -0.2 0" childclass="laelaps">
      <joint name="RF_hip" class="hip"/>
      <inertial pos="0 0 -0.109" mass="0.321675" diaginertia="0.0030216 0.0030174 0.0000606"/>
      <geom name="RF_femur" class="visual_light" type="capsule" size="0.019" fromto="0 0 0 0 0 -0.25"/>
      <body name="RF_tibia" pos="0 0 -0.25">
        <joint name="RF_knee" class="knee"/>
        <!-- tibia 0.583068 kg + spring part A 0.05 kg (lumped) -->
        <inertial pos="-0.0343 0 -0.1132" mass="0.633068" diaginertia="0.0069971 0.0080248 0.00113"/>
        <geom name="RF_tibia" class="visual_light" type="capsule" size="0.015" fromto="0 0 0 -0.0996 0 -0.300"/>
        <geom name="RF_tibia_crank" class="visual_dark" type="capsule" size="0.008" fromto="0 0.035 0 -0.03536 0.035 -0.03536"/>
        <site name="RF_tibia_crank" pos="-0.03536 0.035 -0.03536"/>
        <site name="RF_spring_tibia" pos="-0.0514 0 -0.060"/>
        <body name="RF_foot" pos="-0.0996 0 -0.300">
          <joint name="RF_ankle" class="ankle"/>
          <!-- foot 0.185259 kg + spring part B 0.05 kg (lumped); COM at the ankle (URDF) -->
          <inertial pos="0 0 0" mass="0.235259" diaginertia="0.000039 0.000974 0.000946"/>
          <geom name="RF_foot" class="visual_dark" type="capsule" size="0.008" fromto="-0.0804 0 0.055 0.0996 0 -0.033"/>
          <geom name="RF_toe" class="toe" pos="0.0996 0 -0.033"/>
          <site name="RF_toe" pos="0.0996 0 -0.050" size="0.005"/>
          <site name="RF_spring_heel" pos="-0.0804 0 0.055"/>
        </body>
      </body>
    </body>
    <!-- RH leg. Knee drive: the arm (knee motor) turns about the hip axis; its crank pin drives the rod, whose
         far end is pinned to the tibia crank by the equality RH_knee_loop. Arm, rod, femur and tibia crank form
         a parallelogram, so the tibia's absolute angle equals the arm angle. -->
    <body name="RH_arm" pos="-0.29 -0.165 0" childclass="laelaps">
      <joint name="RH_knee_motor" class="knee_motor"/>
      <inertial pos="0 0 0" mass="0.243583" diaginertia="0.000238 0.000326 0.000238"/>
      <geom name="RH_arm_disc" class="visual_dark" type="cylinder" size="0.045 0.012" zaxis="0 1 0"/>
      <geom name="RH_arm_crank" class="visual_dark" type="capsule" size="0.01" fromto="0 0 0 -0.03536 0 -0.03536"/>
      <body name="RH_rod" pos="-0.03536 0 -0.03536">
        <joint name="RH_rod_pin" class="pin"/>
        <inertial pos="0 0 -0.125" mass="0.1" diaginertia="0.00052 0.00052 0.000001"/>
        <geom name="RH_rod" class="visual_light" type="capsule" size="0.006" fromto="0 0 0 0 0 -0.25"/>
        <site name="RH_rod_end" pos="0 0 -0.25"/>
      </body>
    </body>
    <body name="RH_femur" pos="-0.29 -0.2 0" childclass="laelaps">
      <joint name="RH_hip" class="hip"/>
      <inertial pos="0 0 -0.109" mass="0.321675" diaginertia="0.0030216 0.0030174 0.0000606"/>
      <geom name="RH_femur" class="visual_light" type="capsule" size="0.019" fromto="0 0 0 0 0 -0.25"/>
      <body name="RH_tibia" pos="0 0 -0.25">
        <joint name="RH_knee" class="knee"/>
        <!-- tibia 0.583068 kg + spring part A 0.05 kg (lumped) -->
        <inertial pos="-0.0343 0 -0.1132" mass="0.633068" diaginertia="0.0069971 0.0080248 0.00113"/>
        <geom name="RH_tibia" class="visual_light" type="capsule" size="0.015" fromto="0 0 0 -0.0996 0 -0.300"/>
        <geom name="RH_tibia_crank" class="visual_dark" type="capsule" size="0.008" fromto="0 0.035 0 -0.03536 0.035 -0.03536"/>
        <site name="RH_tibia_crank" pos="-0.03536 0.035 -0.03536"/>
        <site name="RH_spring_tibia" pos="-0.0514 0 -0.060"/>
        <body name="RH_foot" pos="-0.0996 0 -0.300">
          <joint name="RH_ankle" class="ankle"/>
          <!-- foot 0.185259 kg + spring part B 0.05 kg (lumped); COM at the ankle (URDF) -->
          <inertial pos="0 0 0" mass="0.235259" diaginertia="0.000039 0.000974 0.000946"/>
          <geom name="RH_foot" class="visual_dark" type="capsule" size="0.008" fromto="-0.0804 0 0.055 0.0996 0 -0.033"/>
          <geom name="RH_toe" class="toe" pos="0.0996 0 -0.033"/>
          <site name="RH_toe" pos="0.0996 0 -0.050" size="0.005"/>
          <site name="RH_spring_heel" pos="-0.0804 0 0.055"/>
        </body>
      </body>
    </body>
    <!-- LF leg. Knee drive: the arm (knee motor) turns about the hip axis; its crank pin drives the rod, whose
         far end is pinned to the tibia crank by the equality LF_knee_loop. Arm, rod, femur and tibia crank form
         a parallelogram, so the tibia's absolute angle equals the arm angle. -->
    <body name="LF_arm" pos="0.29 0.165 0" childclass="laelaps">
      <joint name="LF_knee_motor" class="knee_motor"/>
      <inertial pos="0 0 0" mass="0.243583" diaginertia="0.000238 0.000326 0.000238"/>
      <geom name="LF_arm_disc" class="visual_dark" type="cylinder" size="0.045 0.012" zaxis="0 1 0"/>
      <geom name="LF_arm_crank" class="visual_dark" type="capsule" size="0.01" fromto="0 0 0 -0.03536 0 -0.03536"/>
      <body name="LF_rod" pos="-0.03536 0 -0.03536">
        <joint name="LF_rod_pin" class="pin"/>
        <inertial pos="0 0 -0.125" mass="0.1" diaginertia="0.00052 0.00052 0.000001"/>
        <geom name="LF_rod" class="visual_light" type="capsule" size="0.006" fromto="0 0 0 0 0 -0.25"/>
        <site name="LF_rod_end" pos="0 0 -0.25"/>
      </body>
    </body>
    <body name="LF_femur" pos="0.29 0.2 0" childclass="laelaps">
      <joint name="LF_hip" class="hip"/>
      <inertial pos="0 0 -0.109" mass="0.321675" diaginertia="0.0030216 0.0030174 0.0000606"/>
      <geom name="LF_femur" class="visual_light" type="capsule" size="0.019" fromto="0 0 0 0 0 -0.25"/>
      <body name="LF_tibia" pos="0 0 -0.25">
        <joint name="LF_knee" class="knee"/>
        <!-- tibia 0.583068 kg + spring part A 0.05 kg (lumped) -->
        <inertial pos="-0.0343 0 -0.1132" mass="0.633068" diaginertia="0.0069971 0.0080248 0.00113"/>
        <geom name="LF_tibia" class="visual_light" type="capsule" size="0.015" fromto="0 0 0 -0.0996 0 -0.300"/>
        <geom name="LF_tibia_crank" class="visual_dark" type="capsule" size="0.008" fromto="0 -0.035 0 -0.03536 -0.035 -0.03536"/>
        <site name="LF_tibia_crank" pos="-0.03536 -0.035 -0.03536"/>
        <site name="LF_spring_tibia" pos="-0.0514 0 -0.060"/>
        <body name="LF_foot" pos="-0.0996 0 -0.300">
          <joint name="LF_ankle" class="ankle"/>
          <!-- foot 0.185259 kg + spring part B 0.05 kg (lumped); COM at the ankle (URDF) -->
          <inertial pos="0 0 0" mass="0.235259" diaginertia="0.000039 0.000974 0.000946"/>
          <geom name="LF_foot" class="visual_dark" type="capsule" size="0.008" fromto="-0.0804 0 0.055 0.0996 0 -0.033"/>
          <geom name="LF_toe" class="toe" pos="0.0996 0 -0.033"/>
          <site name="LF_toe" pos="0.0996 0 -0.050" size="0.005"/>
          <site name="LF_spring_heel" pos="-0.0804 0 0.055"/>
        </body>
      </body>
    </body>
    <!-- LH leg. Knee drive: the arm (knee motor) turns about the hip axis; its crank pin drives the rod, whose
         far end is pinned to the tibia crank by the equality LH_knee_loop. Arm, rod, femur and tibia crank form
         a parallelogram, so the tibia's absolute angle equals the arm angle. -->
    <body name="LH_arm" pos="-0.29 0.165 0" childclass="laelaps">
      <joint name="LH_knee_motor" class="knee_motor"/>
      <inertial pos="0 0 0" mass="0.243583" diaginertia="0.000238 0.000326 0.000238"/>
      <geom name="LH_arm_disc" class="visual_dark" type="cylinder" size="0.045 0.012" zaxis="0 1 0"/>
      <geom name="LH_arm_crank" class="visual_dark" type="capsule" size="0.01" fromto="0 0 0 -0.03536 0 -0.03536"/>
      <body name="LH_rod" pos="-0.03536 0 -0.03536">
        <joint name="LH_rod_pin" class="pin"/>
        <inertial pos="0 0 -0.125" mass="0.1" diaginertia="0.00052 0.00052 0.000001"/>
        <geom name="LH_rod" class="visual_light" type="capsule" size="0.006" fromto="0 0 0 0 0 -0.25"/>
        <site name="LH_rod_end" pos="0 0 -0.25"/>
      </body>
    </body>
    <body name="LH_femur" pos="-0.29 0.2 0" childclass="laelaps">
      <joint name="LH_hip" class="hip"/>
      <inertial pos="0 0 -0.109" mass="0.321675" diaginertia="0.0030216 0.0030174 0.0000606"/>
      <geom name="LH_femur" class="visual_light" type="capsule" size="0.019" fromto="0 0 0 0 0 -0.25"/>
      <body name="LH_tibia" pos="0 0 -0.25">
        <joint name="LH_knee" class="knee"/>
        <!-- tibia 0.583068 kg + spring part A 0.05 kg (lumped) -->
        <inertial pos="-0.0343 0 -0.1132" mass="0.633068" diaginertia="0.0069971 0.0080248 0.00113"/>
        <geom name="LH_tibia" class="visual_light" type="capsule" size="0.015" fromto="0 0 0 -0.0996 0 -0.300"/>
        <geom name="LH_tibia_crank" class="visual_dark" type="capsule" size="0.008" fromto="0 -0.035 0 -0.03536 -0.035 -0.03536"/>
        <site name="LH_tibia_crank" pos="-0.03536 -0.035 -0.03536"/>
        <site name="LH_spring_tibia" pos="-0.0514 0 -0.060"/>
        <body name="LH_foot" pos="-0.0996 0 -0.300">
          <joint name="LH_ankle" class="ankle"/>
          <!-- foot 0.185259 kg + spring part B 0.05 kg (lumped); COM at the ankle (URDF) -->
          <inertial pos="0 0 0" mass="0.235259" diaginertia="0.000039 0.000974 0.000946"/>
          <geom name="LH_foot" class="visual_dark" type="capsule" size="0.008" fromto="-0.0804 0 0.055 0.0996 0 -0.033"/>
          <geom name="LH_toe" class="toe" pos="0.0996 0 -0.033"/>
          <site name="LH_toe" pos="0.0996 0 -0.050" size="0.005"/>
          <site name="LH_spring_heel" pos="-0.0804 0 0.055"/>
        </body>
      </body>
    </body>
    </body>
  </worldbody>

  <tendon>
    <spatial name="RF_ankle_spring" class="ankle_spring">
      <site site="RF_spring_tibia"/>
      <site site="RF_spring_heel"/>
    </spatial>
    <spatial name="RH_ankle_spring" class="ankle_spring">
      <site site="RH_spring_tibia"/>
      <site site="RH_spring_heel"/>
    </spatial>
    <spatial name="LF_ankle_spring" class="ankle_spring">
      <site site="LF_spring_tibia"/>
      <site site="LF_spring_heel"/>
    </spatial>
    <spatial name="LH_ankle_spring" class="ankle_spring">
      <site site="LH_spring_tibia"/>
      <site site="LH_spring_heel"/>
    </spatial>
  </tendon>

  <equality>
    <connect name="RF_knee_loop" class="knee_loop" site1="RF_rod_end" site2="RF_tibia_crank"/>
    <connect name="RH_knee_loop" class="knee_loop" site1="RH_rod_end" site2="RH_tibia_crank"/>
    <connect name="LF_knee_loop" class="knee_loop" site1="LF_rod_end" site2="LF_tibia_crank"/>
    <connect name="LH_knee_loop" class="knee_loop" site1="LH_rod_end" site2="LH_tibia_crank"/>
  </equality>

  <actuator>
    <motor name="RF_hip" class="hip" joint="RF_hip"/>
    <motor name="RF_knee" class="knee" joint="RF_knee_motor"/>
    <motor name="RH_hip" class="hip" joint="RH_hip"/>
    <motor name="RH_knee" class="knee" joint="RH_knee_motor"/>
    <motor name="LF_hip" class="hip" joint="LF_hip"/>
    <motor name="LF_knee" class="knee" joint="LF_knee_motor"/>
    <motor name="LH_hip" class="hip" joint="LH_hip"/>
    <motor name="LH_knee" class="knee" joint="LH_knee_motor"/>
  </actuator>

  <sensor>
    <velocimeter name="imu_velocity" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accelerometer" site="imu"/>
    <framequat name="imu_orientation" objtype="site" objname="imu"/>
  </sensor>
</mujoco>
