<!--
  Assembler: holonomic mobile manipulator for truss construction (trussim).

  Kinematic chain (robot frame: x forward, z up, origin on the ground at the base centre):
    base (slides base_x, base_y in the world, hinge base_yaw) -> lift_carriage (slide lift, z)
    -> shoulder_link (hinge shoulder_yaw, z) -> upper_arm (hinge shoulder_pitch, y)
    -> forearm (hinge elbow, y) -> wrist (hinge wrist_pitch, y) -> hand (hinge wrist_roll, x)
    -> finger_left / finger_right (slides, coupled by an equality).
  At qpos = 0 the arm points straight forward (+x) and horizontally; positive pitch turns it
  down. Reach from the shoulder axis to grasp_site: 0.50 + 0.45 + 0.15 = 1.10 m.

  grasp_site frame (on body "hand", between the finger tips):
    z = approach direction (points out of the palm, towards the part),
    x = axis along which a grasped round link lies (perpendicular to the approach),
    y = finger closing axis (finger_left moves along -y of the site frame when opening).
  A grasped part's centre coincides with grasp_site.

  Collision bits (contype = own category, conaffinity = categories it touches):
    bit 0 (1) robot chassis (base, mast); bit 1 (2) ground; bit 2 (4) parts;
    bit 3 (8) robot arm (carriage, links, hand, fingers).
    chassis: contype 1, conaffinity 7 (chassis of other robots, ground, parts);
    arm:     contype 8, conaffinity 6 (ground, parts) - no arm-arm, no arm-chassis contact,
    so a robot never collides with itself; robot-robot contact is chassis against chassis.
    The <exclude> pairs below also keep the arm off its own base, so OR-ing bit 0 into the
    arm's conaffinity gives arm-vs-other-robot contact without self-contact.
  Decorative geoms (class asm_visual): group 2, no contact, no mass.

  Gravity: the lift and arm bodies use gravcomp="1" with actuatorgravcomp on their joints,
  i.e. the joint controllers feed forward the arm's own weight (counted against the joint
  actuatorfrcrange); a carried part (up to 1.5 kg) is held by the position servo gains.
-->
<mujoco model="assembler">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="assembler">
      <joint damping="0" armature="0"/>
      <geom contype="8" conaffinity="6" condim="3" friction="1 0.005 0.0001" group="0"/>
      <site group="4"/>
      <default class="asm_visual">
        <geom contype="0" conaffinity="0" group="2" mass="0" density="0"/>
      </default>
      <default class="asm_chassis">
        <geom contype="1" conaffinity="7" rgba="0.25 0.27 0.30 1"/>
      </default>
      <default class="asm_link">
        <geom rgba="0.93 0.55 0.12 1"/>
      </default>
      <default class="asm_joint_housing">
        <geom rgba="0.20 0.20 0.22 1"/>
      </default>
      <default class="asm_base_dof">
        <joint limited="false" damping="0" armature="0"/>
        <velocity forcerange="-600 600" ctrlrange="-1 1" kv="800"/>
      </default>
      <default class="asm_lift">
        <joint type="slide" axis="0 0 1" range="0 1.4" damping="20" armature="4"
          actuatorfrcrange="-1000 1000" actuatorgravcomp="true"/>
        <position kp="50000" kv="1800" ctrlrange="0 1.4" forcerange="-800 800"/>
      </default>
      <default class="asm_shoulder_yaw">
        <joint axis="0 0 1" range="-2.9671 2.9671" damping="2" armature="0.5"
          actuatorfrcrange="-150 150" actuatorgravcomp="true"/>
        <position kp="3000" kv="200" ctrlrange="-2.9671 2.9671" forcerange="-120 120"/>
      </default>
      <default class="asm_shoulder_pitch">
        <joint axis="0 1 0" range="-2.0 2.0" damping="2" armature="1.0"
          actuatorfrcrange="-200 200" actuatorgravcomp="true"/>
        <position kp="8000" kv="350" ctrlrange="-2.0 2.0" forcerange="-150 150"/>
      </default>
      <default class="asm_elbow">
        <joint axis="0 1 0" range="-2.6 2.6" damping="1" armature="0.5"
          actuatorfrcrange="-120 120" actuatorgravcomp="true"/>
        <position kp="5000" kv="140" ctrlrange="-2.6 2.6" forcerange="-100 100"/>
      </default>
      <default class="asm_wrist_pitch">
        <joint axis="0 1 0" range="-2.2 2.2" damping="0.2" armature="0.05"
          actuatorfrcrange="-40 40" actuatorgravcomp="true"/>
        <position kp="1000" kv="16" ctrlrange="-2.2 2.2" forcerange="-30 30"/>
      </default>
      <default class="asm_wrist_roll">
        <joint axis="1 0 0" range="-3.1416 3.1416" damping="0.05" armature="0.02"
          actuatorfrcrange="-15 15" actuatorgravcomp="true"/>
        <position kp="300" kv="5" ctrlrange="-3.1416 3.1416" forcerange="-10 10"/>
      </default>
      <default class="asm_finger">
        <joint type="slide" range="0 0.04" damping="2" armature="0.01"
          actuatorfrcrange="-80 80" actuatorgravcomp="true"/>
        <geom type="box" size="0.02 0.006 0.016" rgba="0.15 0.15 0.15 1" friction="1.5 0.01 0.0001"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="assembler">
      <joint name="base_x" class="asm_base_dof" type="slide" axis="1 0 0"/>
      <joint name="base_y" class="asm_base_dof" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" class="asm_base_dof" type="hinge" axis="0 0 1"/>
      <!-- 45 kg chassis (drives, batteries) floating 3 cm above the ground: the base joints
           carry its weight, so it never rubs the floor. -->
      <geom name="chassis" class="asm_chassis" type="cylinder" size="0.3 0.14" pos="0 0 0.17"
        mass="45"/>
      <geom name="mast" class="asm_chassis" type="box" size="0.05 0.06 0.8" pos="0.15 0 1.11"
        mass="6" rgba="0.55 0.57 0.60 1"/>
      <geom name="bumper" class="asm_visual" type="cylinder" size="0.305 0.025" pos="0 0 0.07"
        rgba="0.1 0.1 0.1 1"/>
      <geom name="wheel_fl" class="asm_visual" type="cylinder" size="0.05 0.02" pos="0.18 0.18 0.05"
        zaxis="0 1 0" rgba="0.05 0.05 0.05 1"/>
      <geom name="wheel_fr" class="asm_visual" type="cylinder" size="0.05 0.02" pos="0.18 -0.18 0.05"
        zaxis="0 1 0" rgba="0.05 0.05 0.05 1"/>
      <geom name="wheel_rl" class="asm_visual" type="cylinder" size="0.05 0.02" pos="-0.18 0.18 0.05"
        zaxis="0 1 0" rgba="0.05 0.05 0.05 1"/>
      <geom name="wheel_rr" class="asm_visual" type="cylinder" size="0.05 0.02" pos="-0.18 -0.18 0.05"
        zaxis="0 1 0" rgba="0.05 0.05 0.05 1"/>
      <geom name="heading_marker" class="asm_visual" type="box" size="0.04 0.02 0.005"
        pos="-0.2 0 0.315" rgba="0.93 0.55 0.12 1"/>
      <geom name="mast_cap" class="asm_visual" type="box" size="0.055 0.065 0.02" pos="0.15 0 1.93"
        rgba="0.2 0.2 0.22 1"/>
      <site name="base_site" pos="0 0 0"/>

      <body name="lift_carriage" pos="0.235 0 0.42" gravcomp="1">
        <joint name="lift" class="asm_lift"/>
        <geom name="carriage" class="asm_joint_housing" type="box" size="0.035 0.085 0.08"
          mass="3"/>

        <body name="shoulder_link" pos="0.06 0 0" gravcomp="1">
          <joint name="shoulder_yaw" class="asm_shoulder_yaw"/>
          <geom name="shoulder_housing" class="asm_joint_housing" type="cylinder"
            size="0.06 0.065" mass="1.5"/>

          <body name="upper_arm" gravcomp="1">
            <joint name="shoulder_pitch" class="asm_shoulder_pitch"/>
            <geom name="upper_arm_link" class="asm_link" type="capsule" size="0.045"
              fromto="0.06 0 0 0.44 0 0" mass="2.6"/>
            <geom name="shoulder_pitch_housing" class="asm_joint_housing" type="cylinder"
              size="0.055 0.06" zaxis="0 1 0" mass="0.4"/>

            <body name="forearm" pos="0.5 0 0" gravcomp="1">
              <joint name="elbow" class="asm_elbow"/>
              <geom name="elbow_housing" class="asm_joint_housing" type="cylinder"
                size="0.048 0.055" zaxis="0 1 0" mass="0.4"/>
              <geom name="forearm_link" class="asm_link" type="capsule" size="0.035"
                fromto="0.05 0 0 0.40 0 0" mass="1.4"/>

              <body name="wrist" pos="0.45 0 0" gravcomp="1">
                <joint name="wrist_pitch" class="asm_wrist_pitch"/>
                <geom name="wrist_housing" class="asm_joint_housing" type="cylinder"
                  size="0.035 0.04" zaxis="0 1 0" mass="0.4"/>
                <geom name="wrist_link" class="asm_link" type="cylinder" size="0.03 0.02"
                  pos="0.04 0 0" zaxis="1 0 0" mass="0.2"/>

                <body name="hand" pos="0.06 0 0" gravcomp="1">
                  <joint name="wrist_roll" class="asm_wrist_roll"/>
                  <geom name="palm" class="asm_joint_housing" type="box" size="0.02 0.055 0.03"
                    pos="0.02 0 0" mass="0.5"/>
                  <geom name="palm_marker" class="asm_visual" type="box" size="0.021 0.01 0.031"
                    pos="0.02 0.035 0" rgba="0.93 0.55 0.12 1"/>
                  <!-- z: approach, x: grasped link axis, y: finger closing axis. -->
                  <site name="grasp_site" pos="0.09 0 0" xyaxes="0 0 1 0 -1 0" size="0.01"
                    rgba="1 0 0 1"/>

                  <body name="finger_left" gravcomp="1">
                    <joint name="finger_left" class="asm_finger" axis="0 1 0"/>
                    <geom name="finger_left_pad" class="asm_finger" pos="0.07 0.01 0" mass="0.1"/>
                  </body>
                  <body name="finger_right" gravcomp="1">
                    <joint name="finger_right" class="asm_finger" axis="0 -1 0"/>
                    <geom name="finger_right_pad" class="asm_finger" pos="0.07 -0.01 0"
                      mass="0.1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- The arm never touches its own base, whatever the bits (lets the world OR bit 0 into
         the arm's conaffinity for arm-vs-other-robot contact without self-contact). -->
    <exclude name="base_shoulder" body1="base" body2="shoulder_link"/>
    <exclude name="base_upper_arm" body1="base" body2="upper_arm"/>
    <exclude name="base_forearm" body1="base" body2="forearm"/>
    <exclude name="base_wrist" body1="base" body2="wrist"/>
    <exclude name="base_hand" body1="base" body2="hand"/>
    <exclude name="base_finger_left" body1="base" body2="finger_left"/>
    <exclude name="base_finger_right" body1="base" body2="finger_right"/>
  </contact>

  <tendon>
    <fixed name="gripper_split">
      <joint joint="finger_left" coef="0.5"/>
      <joint joint="finger_right" coef="0.5"/>
    </fixed>
  </tendon>

  <equality>
    <joint name="finger_coupling" joint1="finger_left" joint2="finger_right"
      solref="0.005 1" solimp="0.95 0.99 0.001"/>
  </equality>

  <actuator>
    <velocity name="base_x_vel" class="asm_base_dof" joint="base_x"/>
    <velocity name="base_y_vel" class="asm_base_dof" joint="base_y"/>
    <velocity name="base_yaw_vel" class="asm_base_dof" joint="base_yaw" kv="80"
      ctrlrange="-1.5 1.5" forcerange="-150 150"/>
    <position name="lift_pos" class="asm_lift" joint="lift"/>
    <position name="shoulder_yaw_pos" class="asm_shoulder_yaw" joint="shoulder_yaw"/>
    <position name="shoulder_pitch_pos" class="asm_shoulder_pitch" joint="shoulder_pitch"/>
    <position name="elbow_pos" class="asm_elbow" joint="elbow"/>
    <position name="wrist_pitch_pos" class="asm_wrist_pitch" joint="wrist_pitch"/>
    <position name="wrist_roll_pos" class="asm_wrist_roll" joint="wrist_roll"/>
    <!-- ctrl = opening of each finger in m (0 closed, 0.04 fully open: 8 cm gap). -->
    <position name="gripper" class="asm_finger" tendon="gripper_split" kp="400" kv="12"
      ctrlrange="0 0.04" forcerange="-60 60"/>
  </actuator>

  <keyframe>
    <!-- Arm folded up in front of the mast, gripper open and pointing down. -->
    <key name="home"
      qpos="0 0 0  0.3  0 -1.35 2.5 0.42 0  0.03 0.03"
      ctrl="0 0 0  0.3  0 -1.35 2.5 0.42 0  0.03"/>
  </keyframe>
</mujoco>
